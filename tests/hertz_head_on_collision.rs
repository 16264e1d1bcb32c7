//! Head-on collision of two equal SAP beads.
//!
//! Expected physics: without damping the collision is elastic (restitution 1) and lasts the Hertz
//! contact time t_c = tau_c (m*/k_h)^(2/5) v^(-1/5), k_h = (4/3) E* sqrt(R*), m* = m/2, v the
//! approach speed, where tau_c = 2 (5/4)^(2/5) I and I = int_0^1 du / sqrt(1 - u^(5/2)) (Johnson
//! 1985, Sect. 11.4). I is computed here by quadrature, independently of the code's own calibration.
//! With viscous damping calibrated to restitution e, the rebound speed is e times the approach speed
//! whatever the speed.

mod common;
use common::*;
use nalgebra::Vector3;
use swell_hpc::case::DampingSpec;
use swell_hpc::dem::Grains;

/// Hertz scaled contact time 2 (5/4)^(2/5) int_0^1 du / sqrt(1 - u^(5/2)), by Simpson's rule after
/// u = 1 - w^2, which removes the endpoint singularity.
fn hertz_tau_c() -> f64 {
    let f = |w: f64| {
        if w == 0.0 {
            2.0 / 2.5f64.sqrt()
        } else {
            2.0 * w / (1.0 - (1.0 - w * w).powf(2.5)).sqrt()
        }
    };
    let n = 20000;
    let h = 1.0 / n as f64;
    let mut s = f(0.0) + f(1.0);
    for k in 1..n {
        s += f(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    2.0 * 1.25f64.powf(0.4) * s * h / 3.0
}

struct Outcome {
    duration: f64,
    restitution: f64,
}

fn collide(damping: DampingSpec, approach: f64) -> Outcome {
    let mut g = Grains::default();
    g.push(0, Vector3::new(0.0, 0.0, 0.0), R, RHO, 0);
    g.push(1, Vector3::new(2.0 * R + 1e-6, 0.0, 0.0), R, RHO, 0);
    g.vel[0].x = 0.5 * approach;
    g.vel[1].x = -0.5 * approach;
    // 0.05 x Rayleigh: about 60 steps per contact; the velocity-Verlet error is O((dt/t_c)^2) ~ 3e-4.
    let mut w = World::new(g, open_walls(), params(sap(0.0), damping, 0.05, Vector3::zeros()));
    let overlap = |w: &World| 2.0 * R - (w.g.pos[1] - w.g.pos[0]).norm();
    let dt = w.p.dt;
    let (mut t, mut start, mut end) = (0.0, None, None);
    let mut prev = overlap(&w);
    for _ in 0..200_000 {
        w.step();
        t += dt;
        let o = overlap(&w);
        // Crossings of zero overlap, interpolated linearly inside the step (error O(dt^2)).
        if prev <= 0.0 && o > 0.0 && start.is_none() {
            start = Some(t - dt + dt * (-prev) / (o - prev));
        }
        if prev > 0.0 && o <= 0.0 && start.is_some() {
            end = Some(t - dt + dt * prev / (prev - o));
            break;
        }
        prev = o;
    }
    // A few more steps in free flight.
    for _ in 0..10 {
        w.step();
    }
    let sep = w.g.vel[1].x - w.g.vel[0].x;
    Outcome { duration: end.expect("separated") - start.expect("touched"), restitution: sep / approach }
}

#[test]
fn undamped_collision_has_hertz_duration_and_restitution_one() {
    let tau = hertz_tau_c();
    assert!((tau - 3.2181).abs() < 1e-3, "quadrature of the Hertz time: {tau}");
    let e_star = e_star_sap();
    let r_star = 0.5 * R;
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let k_h = 4.0 / 3.0 * e_star * r_star.sqrt();
    for v in [0.002, 0.01, 0.05] {
        let out = collide(DampingSpec::None, v);
        let theory = tau * (0.5 * m / k_h).powf(0.4) * v.powf(-0.2);
        eprintln!("undamped v = {v} m/s: t_c = {:.6e} s, Hertz {theory:.6e} s, rel. err {:.2e}, e - 1 = {:.2e}",
            out.duration, out.duration / theory - 1.0, out.restitution - 1.0);
        // Issue tolerance 1 %; the integrator error at 60 steps per contact is ~3e-4.
        assert!((out.duration / theory - 1.0).abs() < 0.01, "v = {v}: t_c = {} vs Hertz {theory}", out.duration);
        // Elastic: Verlet is time-reversible, the remaining error is the O(dt^2) energy wobble at
        // contact entry and exit, far below the 1e-3 bound.
        assert!((out.restitution - 1.0).abs() < 1e-3, "v = {v}: e = {}", out.restitution);
    }
}

#[test]
fn damped_collision_rebounds_with_the_set_restitution() {
    for e in [0.5, 0.8] {
        for v in [0.005, 0.05] {
            let out = collide(DampingSpec::Viscous { restitution: e }, v);
            eprintln!("damped e = {e}, v = {v} m/s: measured e = {:.5}, rel. err {:.2e}", out.restitution, out.restitution / e - 1.0);
            // Issue tolerance 2 %: the calibration is exact for the continuous law, so the residual
            // is the time discretisation (~1e-3 at 60 steps per contact).
            assert!((out.restitution / e - 1.0).abs() < 0.02, "set e = {e}, v = {v}: measured {}", out.restitution);
        }
    }
}
