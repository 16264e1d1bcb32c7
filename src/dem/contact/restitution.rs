//! Calibration of the viscous damping ratio from a coefficient of restitution.
//!
//! With the dashpot c = 2 zeta sqrt(m* k_n) on the Hertz tangent stiffness k_n = 2 E* sqrt(R* delta),
//! a head-on collision obeys m* delta'' = -(4/3) E* sqrt(R*) delta^(3/2) - c(delta) delta'. Scaling
//! delta = delta_0 x and t = t_0 tau with t_0 = (m* / k_h)^(2/5) v^(-1/5), k_h = (4/3) E* sqrt(R*),
//! removes every parameter but zeta:
//!
//!   x'' = -max(0, x^(3/2) + 2 sqrt(3/2) zeta x^(1/4) x'),  x(0) = 0, x'(0) = 1,
//!
//! so the restitution e = -x'(end) depends on zeta alone, independent of impact velocity, size and
//! stiffness (Tsuji et al. 1992; Antypov and Elliott 2011). Tsuji's closed form
//! zeta ~ -sqrt(5/6) ln e / sqrt(ln^2 e + pi^2) is a linearisation that is off by several per cent;
//! here the scaled equation is integrated and zeta found by bisection, so the set restitution is met
//! to the integrator's accuracy (better than 1e-6), which the validation test checks in the full DEM.

/// Restitution of the scaled damped Hertz collision for damping ratio `zeta` [-], and the scaled
/// contact duration tau_c (contact time in units of t_0).
pub fn restitution_and_duration(zeta: f64) -> (f64, f64) {
    let c = 2.0 * (1.5f64).sqrt() * zeta;
    let accel = |x: f64, v: f64| -> f64 {
        if x <= 0.0 {
            return 0.0;
        }
        -(x.powf(1.5) + c * x.powf(0.25) * v).max(0.0)
    };
    // RK4 in scaled time; the undamped contact lasts about 3.2 units.
    let h = 2.0e-5;
    let (mut x, mut v, mut t) = (0.0f64, 1.0f64, 0.0f64);
    loop {
        let (k1x, k1v) = (v, accel(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, accel(x + h * k3x, v + h * k3v));
        let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if xn <= 0.0 && t > 0.0 {
            // Interpolate the exit crossing linearly inside the last step.
            let f = x / (x - xn);
            return (-(v + f * (vn - v)), t + f * h);
        }
        x = xn;
        v = vn;
        t += h;
        if t > 100.0 {
            // Overdamped: the grains stick (the clamp at zero force leaves them at rest in contact).
            return (0.0, t);
        }
    }
}

/// Damping ratio zeta [-] that gives restitution `e` in (0, 1] (1 gives 0).
pub fn damping_ratio(e: f64) -> f64 {
    assert!(e > 0.0 && e <= 1.0, "restitution must be in (0, 1], validated at set-up");
    if e == 1.0 {
        return 0.0;
    }
    // e(zeta) falls monotonically from 1 at zeta = 0; bracket then bisect.
    let (mut lo, mut hi) = (0.0f64, 0.5f64);
    while restitution_and_duration(hi).0 > e {
        hi *= 2.0;
    }
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if restitution_and_duration(mid).0 > e {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-9 {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undamped_collision_is_elastic_with_hertz_duration() {
        let (e, tau) = restitution_and_duration(0.0);
        assert!((e - 1.0).abs() < 1e-8, "{e}");
        // Scaled Hertz duration: 2 (5/4)^(2/5) * (2/5) B(2/5, 1/2) = 3.21 (Johnson 1985, Eq. 11.24:
        // t_c = 2.94 (5 m*/(4 E*... )) in scaled form 2.9432 * 1.25^0.4 = 3.2181).
        assert!((tau - 3.2181).abs() < 2e-3, "{tau}");
    }

    #[test]
    fn calibration_round_trip() {
        for e in [0.9, 0.7, 0.5, 0.3] {
            let z = damping_ratio(e);
            let (back, _) = restitution_and_duration(z);
            assert!((back - e).abs() < 1e-6, "e = {e}: zeta = {z} gives {back}");
        }
    }

    #[test]
    fn tsuji_linearisation_is_close_but_not_exact() {
        let e: f64 = 0.5;
        let tsuji = -(5.0f64 / 6.0).sqrt() * e.ln() / (e.ln().powi(2) + std::f64::consts::PI.powi(2)).sqrt();
        let z = damping_ratio(e);
        assert!((z - tsuji).abs() / z < 0.25, "calibrated {z}, Tsuji {tsuji}");
    }
}
