//! Grain swelling (the paper's Eq. 12, `docs/method.md` §10).
//!
//! A SAP bead takes in water and grows towards its largest radius R_max at a rate set by the
//! fraction f_w of its surface that touches water:
//!
//!   dR/dt = f_w k0 (R_max - R).
//!
//! The law sits behind [`GrowthLaw`], so a user can swap it (a law with a swelling pressure, a
//! second-order kinetics). The step integrates it exactly over a step at constant f_w,
//! R(t + dt) = R_max - (R_max - R(t)) exp(-f_w k0 dt), which is unconditionally stable for any
//! k0 dt and never overshoots R_max; an explicit Euler step (the reference code's) is first-order
//! and overshoots once f_w k0 dt > 1.
//!
//! Water: the bead keeps its density (the swollen bead is the dry bead plus water of the same
//! density), so the water it takes in a step is its volume increase 4/3 pi (R1^3 - R0^3) [m^3].

pub mod coupling;
pub mod regions;
pub mod timescales;

use crate::par::ExactSum;

/// A growth law: the new radius of a grain after a step.
pub trait GrowthLaw {
    /// Radius \[m\] after `dt` \[s\] from radius `r` \[m\] at wetted fraction `f_w` [-] (constant over
    /// the step).
    fn grow(&self, r: f64, f_w: f64, dt: f64) -> f64;
    /// Growth rate dR/dt [m/s] at radius `r` \[m\] and wetted fraction `f_w` [-].
    fn rate(&self, r: f64, f_w: f64) -> f64;
}

/// First-order swelling kinetics (Eq. 12): dR/dt = f_w k0 (R_max - R).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrder {
    /// Rate constant k0 [1/s].
    pub k0: f64,
    /// Largest radius R_max \[m\].
    pub r_max: f64,
}

impl GrowthLaw for FirstOrder {
    fn grow(&self, r: f64, f_w: f64, dt: f64) -> f64 {
        if r >= self.r_max {
            return r;
        }
        // R_max - (R_max - R) e^{-x} = R + (R_max - R)(1 - e^{-x}), with 1 - e^{-x} = -expm1(-x)
        // exact for small x.
        r - (self.r_max - r) * (-f_w * self.k0 * dt).exp_m1()
    }

    fn rate(&self, r: f64, f_w: f64) -> f64 {
        f_w * self.k0 * (self.r_max - r).max(0.0)
    }
}

/// Volume of a sphere of radius `r` [m^3].
fn ball(r: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

/// Water a bead takes in when it grows from `r0` to `r1` [m^3]: its volume increase.
pub fn absorbed_water(r0: f64, r1: f64) -> f64 {
    ball(r1) - ball(r0)
}

/// The swelling figures of a set of beads, for the time series and `summary.json`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SwellingFigures {
    /// Absorption ratio Q = (mass of water taken in) / (dry mass) [g/g]; with one density for dry
    /// and swollen bead, sum (R^3 - R0^3) / sum R0^3.
    pub absorption_ratio: f64,
    /// Mean R / R0 [-].
    pub mean_radius_ratio: f64,
    /// Mean normalised swelling rate (1 / (k0 R0)) dR/dt [-] (0 for k0 = 0).
    pub normalised_rate: f64,
    /// Mean wetted fraction f_w [-].
    pub wetted_fraction: f64,
}

/// Eq. 12 for a bead of dry radius `r0` \[m\]: rate `k0` [1/s], R_max = `ratio` r0.
pub fn law_of(k0: f64, ratio: f64, r0: f64) -> FirstOrder {
    FirstOrder { k0, r_max: ratio * r0 }
}

/// Sums over a rank's beads (radii R and dry radii R0 \[m\]) that give [`SwellingFigures`] once
/// reduced over ranks: sum R^3, sum R / R0, sum of the normalised rates, sum of f_w, the count,
/// sum R0^3 (exact sums, so the figures do not depend on the partition). The law of bead i is
/// [`law_of`]`(k0, ratio, R0_i)`.
pub fn local_sums(radii: &[f64], dry: &[f64], f_w: impl Fn(usize) -> f64, k0: f64, ratio: f64) -> Vec<ExactSum> {
    let mut s = vec![ExactSum::new(); 6];
    for (i, (&r, &r0)) in radii.iter().zip(dry).enumerate() {
        let fw = f_w(i);
        s[0].add(r * r * r);
        s[1].add(r / r0);
        if k0 > 0.0 {
            s[2].add(law_of(k0, ratio, r0).rate(r, fw) / (k0 * r0));
        }
        s[3].add(fw);
        s[4].add(1.0);
        s[5].add(r0 * r0 * r0);
    }
    s
}

/// The figures from the sums of [`local_sums`] over all beads.
pub fn figures(sums: &[ExactSum]) -> SwellingFigures {
    let n = sums[4].value();
    if n == 0.0 {
        return SwellingFigures::default();
    }
    let dry = sums[5].value();
    SwellingFigures {
        absorption_ratio: (sums[0].value() - dry) / dry,
        mean_radius_ratio: sums[1].value() / n,
        normalised_rate: sums[2].value() / n,
        wetted_fraction: sums[3].value() / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_or_many_give_the_analytic_radius() {
        // At constant f_w the exact step composes: n steps of dt equal one of n dt, and both equal
        // R_max - (R_max - R0) exp(-f_w k0 t).
        let law = FirstOrder { k0: 10.0, r_max: 3.6 * 230e-6 };
        let (r0, fw) = (230e-6, 0.7);
        let mut r = r0;
        for _ in 0..1000 {
            r = law.grow(r, fw, 1e-3);
        }
        let exact = law.r_max - (law.r_max - r0) * (-fw * law.k0 * 1.0).exp();
        assert!((r - exact).abs() <= 1e-12 * exact, "{r} vs {exact}");
        assert!((law.grow(r0, fw, 1.0) - exact).abs() <= 1e-15 * exact);
        // Stiff: k0 dt = 1e6 lands on R_max, never beyond.
        assert!(law.grow(r0, 1.0, 1e5) <= law.r_max && law.grow(r0, 1.0, 1e5) > law.r_max * (1.0 - 1e-15));
        // Dry or k0 = 0: no growth.
        assert_eq!(law.grow(r0, 0.0, 1.0), r0);
        assert_eq!(FirstOrder { k0: 0.0, ..law }.grow(r0, 1.0, 1.0), r0);
    }

    #[test]
    fn absorption_ratio_is_the_water_over_the_dry_mass() {
        let radii = [1.0, 2.0f64.cbrt()];
        let f = figures(&local_sums(&radii, &[1.0, 1.0], |_| 1.0, 1.0, 2.0));
        // Dry mass 2 (in R^3 units), water taken 1: Q = 0.5.
        assert!((f.absorption_ratio - 0.5).abs() < 1e-15, "{f:?}");
        assert!((f.mean_radius_ratio - 0.5 * (1.0 + 2.0f64.cbrt())).abs() < 1e-15);
        assert!((f.normalised_rate - 0.5 * (1.0 + (2.0 - 2.0f64.cbrt()))).abs() < 1e-15);
        assert!((absorbed_water(1.0, 2.0f64.cbrt()) - 4.0 / 3.0 * std::f64::consts::PI).abs() < 1e-14);
        // Beads of dry radii 1 and 2, each grown to twice its volume: Q = 1, R/R0 = 2^(1/3) for both.
        let c = 2.0f64.cbrt();
        let f = figures(&local_sums(&[c, 2.0 * c], &[1.0, 2.0], |_| 1.0, 1.0, 3.0));
        assert!((f.absorption_ratio - 1.0).abs() < 1e-15 && (f.mean_radius_ratio - c).abs() < 1e-15, "{f:?}");
        assert!((f.normalised_rate - (3.0 - c)).abs() < 1e-15, "{f:?}");
    }
}
