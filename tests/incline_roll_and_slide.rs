//! A bead on an inclined plane: Coulomb limit and the roll/slide transition.
//!
//! The incline is a flat floor with gravity tilted by theta. A solid sphere (I = 2/5 m R^2) released
//! at rest rolls without slipping while tan(theta) <= (7/2) mu, with acceleration (5/7) g sin(theta)
//! and a friction force below mu N; beyond that it slides with acceleration g (sin(theta) - mu cos(theta)),
//! its spin growing at (5/2) mu g cos(theta) / R (e.g. Goldstein; any dynamics text). With mu = 0.2
//! the transition is at theta = atan(0.7) = 35.0 deg.
//!
//! A soft bead touches the floor at the lever arm a = R - delta, not at R (delta/R is about 1 % for
//! the 10 kPa SAP bead under its own weight), and the model applies friction there. So the rigid
//! formulas are evaluated with that lever arm: rolling a_x = g sin(theta) / (1 + I / (m a^2)) and
//! sliding spin rate mu N a / I; with a = R they are the textbook ones.

mod common;
use common::*;
use nalgebra::Vector3;
use swell_hpc::case::DampingSpec;
use swell_hpc::dem::Grains;

const MU: f64 = 0.2;
const G: f64 = 9.81;

struct Run {
    accel: f64,
    slip_ratio: f64,
    spin_accel: f64,
    /// Lever arm of the contact, R - delta [m].
    lever: f64,
}

fn release(theta_deg: f64) -> Run {
    let th = theta_deg.to_radians();
    let gravity = Vector3::new(G * th.sin(), 0.0, -G * th.cos());
    let mut g = Grains::default();
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    // Start at the static overlap under the normal part of gravity, so no bounce disturbs the test.
    let delta = (3.0 * m * G * th.cos() / (4.0 * e_star_sap() * R.sqrt())).powf(2.0 / 3.0);
    g.push(0, Vector3::new(0.0, 0.0, R - delta), R, RHO, 0);
    let mut w = World::new(g, floor_only(), params(sap(MU), DampingSpec::Viscous { restitution: 0.5 }, 0.1, gravity));
    let steps = 20_000;
    for _ in 0..steps {
        w.step();
    }
    let t = steps as f64 * w.p.dt;
    let v = w.g.vel[0].x;
    let spin = w.g.angvel[0].y;
    // Contact-point speed over centre speed: 0 when rolling, growing when sliding.
    let lever = R - (R - w.g.pos[0].z);
    Run { accel: 2.0 * w.g.pos[0].x / (t * t), slip_ratio: (v - spin * lever) / v, spin_accel: spin / t, lever }
}

#[test]
fn below_the_limit_the_bead_rolls() {
    let theta: f64 = 20.0;
    let run = release(theta);
    let theory = G * theta.to_radians().sin() / (1.0 + 0.4 * R * R / (run.lever * run.lever));
    eprintln!("theta = {theta} deg: a = {:.6} m/s^2, rolling theory {theory:.6}, slip ratio {:.2e}", run.accel, run.slip_ratio);
    // 1 % (the bound): the tangential spring's start-up transient (a few contact periods out
    // of ~300) is all that separates the DEM from rigid rolling; seen: 1e-4.
    assert!((run.accel / theory - 1.0).abs() < 0.01, "a = {}, theory {theory}", run.accel);
    assert!(run.slip_ratio.abs() < 0.01, "rolling without slip: slip ratio {}", run.slip_ratio);
}

#[test]
fn beyond_the_limit_the_bead_slides_at_the_coulomb_force() {
    for theta in [40.0f64, 60.0] {
        let th = theta.to_radians();
        let run = release(theta);
        let theory = G * (th.sin() - MU * th.cos());
        let spin_theory = 2.5 * MU * G * th.cos() * run.lever / (R * R);
        eprintln!(
            "theta = {theta} deg: a = {:.6} m/s^2, sliding theory {theory:.6}; spin accel {:.4e} vs {spin_theory:.4e}; slip ratio {:.3}",
            run.accel, run.spin_accel, run.slip_ratio
        );
        // Sliding friction is exactly mu N once the spring saturates (within the first few steps):
        // 0.5 % covers the transient.
        assert!((run.accel / theory - 1.0).abs() < 0.005, "a = {}, theory {theory}", run.accel);
        assert!((run.spin_accel / spin_theory - 1.0).abs() < 0.005, "spin accel {} vs {spin_theory}", run.spin_accel);
        assert!(run.slip_ratio > 0.1, "sliding: slip ratio {}", run.slip_ratio);
    }
}

#[test]
fn transition_sits_at_tan_theta_equal_seven_halves_mu() {
    let crit = (3.5 * MU).atan().to_degrees();
    let below = release(crit - 2.0);
    let above = release(crit + 2.0);
    eprintln!("critical {crit:.2} deg: slip ratio below {:.2e}, above {:.3}", below.slip_ratio, above.slip_ratio);
    assert!(below.slip_ratio.abs() < 0.01);
    assert!(above.slip_ratio > 0.02);
}
