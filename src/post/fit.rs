//! The least-squares fit of the paper's Eq. 22 to the wetted fraction of a run,
//! f_w(S) = (1 - exp(-alpha S)) / (1 - exp(-alpha)) (Diersch et al. 2010; Sweijen et al. 2020,
//! Sect. 4.3), a one-parameter curve through (0, 0) and (1, 1): alpha > 0 bends it above the 1:1
//! line (grains stay wetted while the pores drain), alpha < 0 below, alpha = 0 is the line itself.
//!
//! The fit minimises sum_i (f_i - F(S_i; alpha))^2 over the rows of the run's `coupled_series`
//! (every row counts alike, as the paper fits its scatter of Fig. 11). It starts from the best value
//! of a scan over [-[`ALPHA_BOUND`], [`ALPHA_BOUND`]] and refines it by Gauss-Newton steps with
//! halving. The standard error is the usual one of a nonlinear least-squares estimate,
//! sqrt(s^2 / sum_i J_i^2) with s^2 = SSR / (n - 1) and J_i = dF/dalpha at S_i.

/// Largest |alpha| the fit looks at [-]: beyond it, F is a step at S = 0 or 1 to round-off.
pub const ALPHA_BOUND: f64 = 200.0;

/// Below this |alpha| F and dF/dalpha are evaluated from their Taylor series (the closed forms are
/// 0/0 at alpha = 0). The series' first neglected terms are O(alpha^2) and O(alpha^3), far below 1e-12.
const SERIES_BELOW: f64 = 1e-4;

/// Eq. 22: the wetted fraction at saturation `s` for parameter `alpha` [-].
pub fn wetted_fraction(s: f64, alpha: f64) -> f64 {
    if alpha.abs() < SERIES_BELOW {
        // S + S(1-S) alpha/2 + S(S-1)(2S-1) alpha^2/12 + O(alpha^3).
        return s + s * (1.0 - s) * alpha / 2.0 + s * (s - 1.0) * (2.0 * s - 1.0) * alpha * alpha / 12.0;
    }
    (-s * alpha).exp_m1() / (-alpha).exp_m1()
}

/// dF/dalpha of Eq. 22 at saturation `s` [-].
pub fn d_alpha(s: f64, alpha: f64) -> f64 {
    if alpha.abs() < SERIES_BELOW {
        return s * (1.0 - s) / 2.0 + s * (s - 1.0) * (2.0 * s - 1.0) * alpha / 6.0;
    }
    // F = u / v with u = 1 - exp(-S alpha), v = 1 - exp(-alpha): F' = (u' v - u v') / v^2.
    let (u, v) = (-(-s * alpha).exp_m1(), -(-alpha).exp_m1());
    let (du, dv) = (s * (-s * alpha).exp(), (-alpha).exp());
    (du * v - u * dv) / (v * v)
}

/// The fitted alpha_exp of one run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AlphaFit {
    /// alpha_exp of Eq. 22 [-].
    pub alpha: f64,
    /// Its standard error [-] (0 for an exact fit; infinite with a single point).
    pub stderr: f64,
    /// Root-mean-square residual of f_w [-].
    pub rms: f64,
    /// Points fitted.
    pub points: usize,
    /// Whether alpha stopped at +-[`ALPHA_BOUND`]: the data are a step (f_w = 1 down to S = 0, or
    /// 0 up to S = 1) that no finite alpha fits better; alpha_exp is then only a bound.
    pub at_bound: bool,
}

/// Why there is no fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("no point with a finite saturation in [0, 1] and a finite wetted fraction to fit Eq. 22 to")]
    NoData,
    #[error("every point has S = 0 or S = 1, where Eq. 22 holds for any alpha: alpha_exp is not determined")]
    Undetermined,
    #[error("the saturations span only {0:.3} (less than {MIN_SPAN}): too little of the curve to fit Eq. 22 to")]
    NarrowRange(f64),
}

/// Least span of the saturations (max - min) a fit needs [-]: a bed that hardly drains (no
/// swelling, a rigid bed that keeps its water) gives points on a short piece of the curve, which
/// any alpha passes near.
pub const MIN_SPAN: f64 = 0.1;

/// Fits Eq. 22 to the pairs (S_i, f_i); pairs with S outside [0, 1] or a non-finite value are
/// left out.
pub fn fit_alpha(s: &[f64], f: &[f64]) -> Result<AlphaFit, FitError> {
    let pts: Vec<(f64, f64)> = s.iter().zip(f).map(|(&a, &b)| (a, b)).filter(|&(a, b)| (0.0..=1.0).contains(&a) && b.is_finite()).collect();
    if pts.is_empty() {
        return Err(FitError::NoData);
    }
    if pts.iter().all(|&(a, _)| a == 0.0 || a == 1.0) {
        return Err(FitError::Undetermined);
    }
    let (lo, hi) = pts.iter().fold((1.0f64, 0.0f64), |(l, h), &(a, _)| (l.min(a), h.max(a)));
    if hi - lo < MIN_SPAN {
        return Err(FitError::NarrowRange(hi - lo));
    }
    let ssr = |alpha: f64| pts.iter().map(|&(a, b)| (b - wetted_fraction(a, alpha)).powi(2)).sum::<f64>();
    // Scan: 801 values, dense near 0 where the curves differ most per unit of alpha.
    let mut best = (0.0, ssr(0.0));
    for k in -400..=400 {
        let t = k as f64 / 400.0;
        let alpha = ALPHA_BOUND * t * t * t.signum();
        let e = ssr(alpha);
        if e < best.1 {
            best = (alpha, e);
        }
    }
    let (mut alpha, mut e) = best;
    for _ in 0..200 {
        let (mut jr, mut jj) = (0.0, 0.0);
        for &(a, b) in &pts {
            let j = d_alpha(a, alpha);
            jr += j * (b - wetted_fraction(a, alpha));
            jj += j * j;
        }
        if jj == 0.0 {
            break;
        }
        let mut step = jr / jj;
        let mut improved = false;
        for _ in 0..60 {
            let trial = (alpha + step).clamp(-ALPHA_BOUND, ALPHA_BOUND);
            let et = ssr(trial);
            if et <= e {
                improved = trial != alpha;
                alpha = trial;
                e = et;
                break;
            }
            step /= 2.0;
        }
        if !improved || step.abs() <= 1e-14 * (1.0 + alpha.abs()) {
            break;
        }
    }
    let n = pts.len();
    let jj: f64 = pts.iter().map(|&(a, _)| d_alpha(a, alpha).powi(2)).sum();
    let stderr = if n > 1 && jj > 0.0 { (e / (n - 1) as f64 / jj).sqrt() } else { f64::INFINITY };
    Ok(AlphaFit { alpha, stderr, rms: (e / n as f64).sqrt(), points: n, at_bound: alpha.abs() >= ALPHA_BOUND })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curve_passes_through_its_ends_and_the_line_at_zero() {
        for alpha in [-30.0, -1.0, -1e-5, 0.0, 1e-5, 0.85, 4.1, 50.0] {
            assert!((wetted_fraction(0.0, alpha)).abs() < 1e-15, "{alpha}");
            assert!((wetted_fraction(1.0, alpha) - 1.0).abs() < 1e-14, "{alpha}");
        }
        assert_eq!(wetted_fraction(0.3, 0.0), 0.3);
        // Hand value: alpha = 4.1, S = 0.5: (1 - e^-2.05) / (1 - e^-4.1) = 0.871265 / 0.983427 = 0.885948.
        let v = (1.0 - (-2.05f64).exp()) / (1.0 - (-4.1f64).exp());
        assert!((wetted_fraction(0.5, 4.1) - v).abs() < 1e-15);
        assert!((v - 0.885948).abs() < 1e-6, "{v}");
    }

    #[test]
    fn series_and_closed_form_meet() {
        for s in [0.1, 0.5, 0.9] {
            for a in [SERIES_BELOW * 0.999, SERIES_BELOW * 1.001] {
                let (f0, f1) = (wetted_fraction(s, a), wetted_fraction(s, -a));
                let closed = |x: f64| (-s * x).exp_m1() / (-x).exp_m1();
                assert!((f0 - closed(a)).abs() < 1e-12 && (f1 - closed(-a)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn the_derivative_matches_a_difference_quotient() {
        for s in [0.05, 0.4, 0.77] {
            for a in [-7.0, -0.3, 0.0, 0.2, 4.1, 20.0] {
                let h = 1e-6;
                let fd = (wetted_fraction(s, a + h) - wetted_fraction(s, a - h)) / (2.0 * h);
                assert!((d_alpha(s, a) - fd).abs() < 1e-7, "s {s} alpha {a}: {} vs {fd}", d_alpha(s, a));
            }
        }
    }

    #[test]
    fn synthetic_data_give_back_their_alpha() {
        let s: Vec<f64> = (0..=60).map(|i| i as f64 / 60.0).collect();
        for alpha in [-3.0, 0.0, 0.4, 0.85, 4.1, 25.0] {
            let f: Vec<f64> = s.iter().map(|&x| wetted_fraction(x, alpha)).collect();
            let r = fit_alpha(&s, &f).unwrap();
            assert!((r.alpha - alpha).abs() < 1e-6, "{alpha}: {r:?}");
            assert!(r.stderr < 1e-6 && r.rms < 1e-9 && !r.at_bound, "{r:?}");
        }
    }

    #[test]
    fn noise_gives_a_standard_error_that_covers_the_truth() {
        // A fixed pseudo-random noise of amplitude 0.02 (a linear congruential sequence).
        let mut x: u64 = 12345;
        let mut noise = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.04
        };
        let s: Vec<f64> = (0..200).map(|i| (i as f64 + 0.5) / 200.0).collect();
        let f: Vec<f64> = s.iter().map(|&v| wetted_fraction(v, 4.1) + noise()).collect();
        let r = fit_alpha(&s, &f).unwrap();
        assert!(r.stderr > 0.0 && r.stderr < 0.5, "{r:?}");
        assert!((r.alpha - 4.1).abs() < 4.0 * r.stderr, "{r:?}");
    }

    #[test]
    fn a_step_stops_at_the_bound_and_says_so() {
        // Every grain wetted until the last water goes: f_w = 1 for all S > 0.
        let s: Vec<f64> = (0..=20).map(|i| i as f64 / 20.0).collect();
        let f: Vec<f64> = s.iter().map(|&x| if x > 0.0 { 1.0 } else { 0.0 }).collect();
        let r = fit_alpha(&s, &f).unwrap();
        assert!(r.at_bound && r.alpha == ALPHA_BOUND, "{r:?}");
    }

    #[test]
    fn degenerate_data_are_refused() {
        assert_eq!(fit_alpha(&[], &[]), Err(FitError::NoData));
        assert_eq!(fit_alpha(&[1.0, 0.0, 1.0], &[1.0, 0.0, 1.0]), Err(FitError::Undetermined));
        assert_eq!(fit_alpha(&[f64::NAN, 2.0], &[0.5, 0.5]), Err(FitError::NoData));
        assert!(matches!(fit_alpha(&[0.92, 0.925, 0.93], &[0.99, 0.99, 0.99]), Err(FitError::NarrowRange(_))));
    }
}
