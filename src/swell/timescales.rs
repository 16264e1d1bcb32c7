//! The characteristic times of a swelling, unsaturated bed and the regimes they define (Sweijen,
//! Hassanizadeh and Chareyre 2020, Sect. 3.3, Eqs. 13-18 and Fig. 5; `docs/method.md` §1.5).
//!
//! Three processes compete in a bed of swelling grains with water in its pores:
//!
//! - water absorption (Eq. 13): tau_abs = (R_max - R) / (dR/dt) = 1 / (f_w k0), from the growth law
//!   dR/dt = f_w k0 (R_max - R) (Eq. 12), with f_w the wetted fraction of the grains' surface;
//! - unsaturated flow over the bed (Eq. 14): tau_flow = l / v = l mu / (rho_w g K), the time water
//!   takes to cross the bed height l at the Darcy speed of a unit hydraulic gradient (K the
//!   intrinsic permeability, mu the water viscosity);
//! - deformation (Eq. 15): tau_def = (D / 2) sqrt(rho / E), the time a contact takes to pass on
//!   its elastic energy (a wave crossing a grain radius; D the mean grain diameter).
//!
//! Their ratios (Eqs. 16-18) place a case in one of the regimes i-vi of the paper's Fig. 5, which
//! [`compare`] and [`Comparison`] name with a factor-[`SIMILAR_BAND`] band for "similar".
//!
//! Assumptions: f_w is one number for the whole bed (the paper's reading of Eq. 13 for "the whole
//! particle packing"); the flow is driven by gravity over the bed height (rho_w g, not the
//! capillary pressure); an infinite time (no swelling, a rigid packing) is `f64::INFINITY` and its
//! ratios follow IEEE arithmetic (finite / infinite = 0, infinite / infinite undefined).
//!
//! Not for: choosing a time step or a flow model by itself. The times are orders of magnitude;
//! tau_abs grows as the bed dries (f_w falls) and tau_flow changes as the grains swell.
//!
//! The paper's own numbers (Eqs. 16-18 and Table 1) are checked in the tests below; where they
//! disagree, see `docs/paper-consistency.md` §3.

/// Density of water rho_w [kg/m^3] in Eq. 14.
pub const WATER_DENSITY: f64 = 1000.0;

/// Gravitational acceleration g [m/s^2] in Eq. 14.
pub const GRAVITY: f64 = 9.81;

/// Two times within this factor of each other are "similar"; beyond it one is "much" smaller or
/// larger (`<<`, `>>`) than the other [-]. A factor 10, one decade: the paper calls its runs #2-#4
/// (tau_flow / tau_abs from 0.115 to 11.5) "around unity", and run #4 (11.5) the one where flow
/// cannot keep up.
pub const SIMILAR_BAND: f64 = 10.0;

/// Absorption time tau_abs = 1 / (f_w k0) \[s\] (Eq. 13) of the wetted fraction `f_w` [-] and the
/// rate constant `k0` [1/s]; infinite when f_w k0 = 0 (no swelling).
pub fn tau_abs(f_w: f64, k0: f64) -> f64 {
    let rate = f_w * k0;
    if rate > 0.0 {
        1.0 / rate
    } else {
        f64::INFINITY
    }
}

/// Flow time tau_flow = l mu / (rho_w g K) \[s\] (Eq. 14) over the bed height `l` \[m\], with the
/// water viscosity `mu` [Pa s] and the intrinsic permeability `k` [m^2]; rho_w = [`WATER_DENSITY`],
/// g = [`GRAVITY`].
pub fn tau_flow(l: f64, mu: f64, k: f64) -> f64 {
    l * mu / (WATER_DENSITY * GRAVITY * k)
}

/// Deformation time tau_def = (D / 2) sqrt(rho / E) \[s\] (Eq. 15) of grains of mean diameter `d`
/// \[m\], density `rho` [kg/m^3] and Young's modulus `e` \[Pa\]. The paper writes R-bar / 2 and calls
/// R-bar "the average particle diameter"; its Eq. 17 uses D50 / 2, so the length is the radius.
pub fn tau_def(d: f64, rho: f64, e: f64) -> f64 {
    0.5 * d * (rho / e).sqrt()
}

/// How one time compares with another.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Relation {
    /// Smaller by more than [`SIMILAR_BAND`] (`<<`).
    MuchSmaller,
    /// Within a factor [`SIMILAR_BAND`] either way (`~`).
    Similar,
    /// Larger by more than [`SIMILAR_BAND`] (`>>`).
    MuchLarger,
    /// No comparison: both times infinite, or one unknown (NaN).
    Undefined,
}

impl Relation {
    /// The relation of a ratio a / b [-]: NaN is [`Relation::Undefined`], 0 and infinity are
    /// much smaller and much larger.
    pub fn of_ratio(r: f64) -> Relation {
        if r.is_nan() {
            Relation::Undefined
        } else if r < 1.0 / SIMILAR_BAND {
            Relation::MuchSmaller
        } else if r > SIMILAR_BAND {
            Relation::MuchLarger
        } else {
            Relation::Similar
        }
    }

    /// The symbol: `<<`, `~`, `>>` or `?`.
    pub fn symbol(self) -> &'static str {
        match self {
            Relation::MuchSmaller => "<<",
            Relation::Similar => "~",
            Relation::MuchLarger => ">>",
            Relation::Undefined => "?",
        }
    }
}

/// The three pairs of times of Eqs. 16-18.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Pair {
    /// tau_flow / tau_abs (Eq. 16): regimes i and ii.
    FlowAbs,
    /// tau_def / tau_abs (Eq. 17): regimes iii and iv.
    DefAbs,
    /// tau_flow / tau_def (Eq. 18): regimes v and vi.
    FlowDef,
}

impl Pair {
    /// The ratio in words, `tau_flow/tau_abs` etc.
    pub fn name(self) -> &'static str {
        match self {
            Pair::FlowAbs => "tau_flow/tau_abs",
            Pair::DefAbs => "tau_def/tau_abs",
            Pair::FlowDef => "tau_flow/tau_def",
        }
    }

    /// The paper's equation for the ratio.
    pub fn equation(self) -> u32 {
        match self {
            Pair::FlowAbs => 16,
            Pair::DefAbs => 17,
            Pair::FlowDef => 18,
        }
    }
}

/// One ratio of Eqs. 16-18, its relation and the regime of Fig. 5 it puts the case in.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    pub pair: Pair,
    /// The ratio [-]; infinite when only the denominator's time is finite and zero, NaN when
    /// undefined (both serialise as JSON `null`; `relation` then says which).
    pub ratio: f64,
    pub relation: Relation,
    /// The regime's number in the paper (`"i"` ... `"vi"`), `"i-ii"` etc. between two, or `""`.
    pub regime: &'static str,
    /// What the regime means, after the paper's Sect. 3.3.
    pub meaning: &'static str,
}

/// The ratio `a / b` of two times [`Pair`] `pair`, its relation and regime.
pub fn compare(pair: Pair, a: f64, b: f64) -> Comparison {
    let ratio = a / b;
    let relation = Relation::of_ratio(ratio);
    let (regime, meaning) = match (pair, relation) {
        (Pair::FlowAbs, Relation::MuchSmaller) => {
            ("i", "water in the pores finds equilibrium fast; dynamic effects of unsaturated flow are short-lived: a quasi-static capillarity model suffices")
        }
        (Pair::FlowAbs, Relation::MuchLarger) => {
            ("ii", "water exchange among pores is slow; the lack of water limits the swelling rate, and suction arises even in a saturated bed")
        }
        (Pair::FlowAbs, Relation::Similar) => ("i-ii", "flow and absorption on similar time scales: dynamic unsaturated flow (the paper's runs #2-#4)"),
        (Pair::DefAbs, Relation::MuchSmaller) => ("iii", "contacts dissipate their energy fast; particle movement keeps up with the swelling: an expanding packing"),
        (Pair::DefAbs, Relation::MuchLarger) => {
            ("iv", "swelling outpaces the contacts' relaxation; particle movement is limited and the packing clogs, as in a rigid box")
        }
        (Pair::DefAbs, Relation::Similar) => ("iii-iv", "deformation and absorption on similar time scales"),
        (Pair::FlowDef, Relation::MuchSmaller) => ("v", "water in the pores finds equilibrium fast compared with the grains' motion; dynamic effects are short-lived"),
        (Pair::FlowDef, Relation::MuchLarger) => ("vi", "contacts dissipate their energy fast; the flow of water dominates the kinetics of particle movement"),
        (Pair::FlowDef, Relation::Similar) => ("v-vi", "flow and deformation on similar time scales"),
        (_, Relation::Undefined) => ("", "no comparison: both times infinite, or one unknown"),
    };
    Comparison { pair, ratio, relation, regime, meaning }
}

/// The three comparisons of Eqs. 16-18 for the times `flow`, `abs`, `def` \[s\] (infinite or NaN
/// allowed), in that order.
pub fn comparisons(flow: f64, abs: f64, def: f64) -> [Comparison; 3] {
    [compare(Pair::FlowAbs, flow, abs), compare(Pair::DefAbs, def, abs), compare(Pair::FlowDef, flow, def)]
}

/// The case's place in Fig. 5 in one sentence: whether the packing expands, clogs or is held
/// rigid, and whether the flow is quasi-static capillarity or dynamic unsaturated flow. `abs` and
/// `def` are tau_abs and tau_def \[s\] (infinite: no swelling, a rigid packing).
pub fn fig5_summary(c: &[Comparison; 3], abs: f64, def: f64) -> String {
    if abs.is_infinite() {
        let grains = if def.is_infinite() { "rigid packing" } else { "grains free to move" };
        return format!("no swelling (tau_abs infinite, as the paper's run #5): outside the swelling regimes; {grains}, flow driven by the walls alone");
    }
    let packing = if def.is_infinite() {
        "rigid packing (tau_def infinite, as the paper's run #1: like iv, the grains cannot make room)"
    } else {
        match c[1].relation {
            Relation::MuchSmaller => "expanding packing (iii)",
            Relation::MuchLarger => "clogging packing (iv)",
            Relation::Similar => "expanding packing near clogging (iii-iv)",
            Relation::Undefined => "packing behaviour unknown",
        }
    };
    let flow = match c[0].relation {
        Relation::MuchSmaller => "quasi-static capillarity (i)",
        Relation::MuchLarger => "unsaturated flow limiting the swelling (ii)",
        Relation::Similar => "dynamic unsaturated flow (i-ii)",
        Relation::Undefined => "flow regime unknown (no tau_flow)",
    };
    format!("{packing}; {flow}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// |x - v| <= half a unit of the last digit the paper prints (`ulp`).
    fn rounds_to(x: f64, v: f64, ulp: f64) -> bool {
        (x - v).abs() <= 0.5 * ulp
    }

    // The paper's inputs (Sect. 3.1, 3.3): bed height 5.4 mm, water mu = 1e-3 Pa s, K = 4.8e-10 m^2
    // (their Yade permeameter), D50 = 460 um, rho = 1000 kg/m^3, E = 10 kPa.
    const L: f64 = 5.4e-3;
    const MU: f64 = 1e-3;
    const K: f64 = 4.8e-10;
    const D50: f64 = 460e-6;

    #[test]
    fn eqs_16_to_18_coefficients_from_the_papers_inputs() {
        // Eq. 16: tau_flow / tau_abs = (l mu / (rho_w g K)) f_w k0 = 1.15 s f_w k0.
        // By hand: 5.4e-3 * 1e-3 / (1000 * 9.81 * 4.8e-10) = 5.4e-6 / 4.7088e-6 = 1.14679 s.
        let flow = tau_flow(L, MU, K);
        assert!((flow - 1.146788).abs() < 1e-6, "{flow}");
        assert!(rounds_to(flow, 1.15, 0.01), "{flow}");
        // Eq. 17: tau_def / tau_abs = (D50 / 2) sqrt(rho / E) f_w k0 = 7.3e-5 s f_w k0.
        // By hand: 230e-6 * sqrt(0.1) = 7.27324e-5 s.
        let def = tau_def(D50, 1000.0, 10e3);
        assert!((def - 7.27324e-5).abs() < 1e-10, "{def}");
        assert!(rounds_to(def, 7.3e-5, 0.1e-5), "{def}");
        // Eq. 18: tau_flow / tau_def = 1.6e4 (1.57673e4).
        assert!(rounds_to(flow / def, 1.6e4, 0.1e4), "{}", flow / def);
        // With f_w = 1, k0 = 1 1/s the ratios of Eqs. 16 and 17 are the coefficients.
        let abs = tau_abs(1.0, 1.0);
        assert_eq!(abs, 1.0);
        let c = comparisons(flow, abs, def);
        assert!((c[0].ratio - flow).abs() < 1e-15 && (c[1].ratio - def).abs() < 1e-20);
    }

    #[test]
    fn table_1_values_imply_other_inputs() {
        // Table 1's tau_flow = 1.33 s needs l = 1.33 rho_w g K / mu = 6.26 mm (the 6.27 mm cube that
        // 3000 grains at porosity 0.38 fill), not the 5.4 mm of Sect. 3.1.
        let l = 1.33 * WATER_DENSITY * GRAVITY * K / MU;
        assert!((l - 6.263e-3).abs() < 1e-6, "{l}");
        // Table 1's tau_def = 9.2e-5 s is 1.265 x Eq. 15 at rho = 1000: the ratio squared is 1.6,
        // i.e. rho = 1600 kg/m^3 (a dry SAP density) at the same D and E.
        let f = 9.2e-5 / tau_def(D50, 1000.0, 10e3);
        assert!((f * f - 1.6).abs() < 2e-3, "{}", f * f);
        assert!(rounds_to(tau_def(D50, 1600.0, 10e3), 9.2e-5, 0.1e-5));
        // ... or D = 582 um, or E = 6.25 kPa; or, for tau_flow, mu = 1.16e-3 Pa s at l = 5.4 mm.
        assert!(rounds_to(D50 * f, 582e-6, 1e-6) && rounds_to(10e3 / (f * f), 6.25e3, 0.01e3));
        assert!(rounds_to(1.33 / tau_flow(L, MU, K) * MU, 1.16e-3, 0.01e-3));
        // Table 1's own ratio for Eq. 18 and range for Eq. 16 (k0 = 0.1 to 10).
        assert!(rounds_to(1.33 / 9.2e-5, 1.45e4, 0.01e4) && rounds_to(0.1 * 1.33, 0.133, 0.001));
        // The text's range 0.115-11.5 for k0 = 0.1-10 uses Eq. 16's 1.15 s, not Table 1's 1.33 s.
        let flow = tau_flow(L, MU, K);
        assert!(rounds_to(flow * 0.1, 0.115, 0.001) && rounds_to(flow * 10.0, 11.5, 0.1));
    }

    #[test]
    fn mirnyy_experiment_is_regime_ii() {
        // Sect. 3.3: k0 = 5e-3 1/s, l = 0.20 m, K = 1e-11 m^2 give tau_flow / tau_abs "in the order of
        // 10": 0.2 * 1e-3 / (9810 * 1e-11) = 2038.7 s, times 5e-3 = 10.19.
        let flow = tau_flow(0.2, MU, 1e-11);
        assert!((flow - 2038.74).abs() < 0.01, "{flow}");
        let c = compare(Pair::FlowAbs, flow, tau_abs(1.0, 5e-3));
        assert!((c.ratio - 10.19).abs() < 0.01, "{}", c.ratio);
        assert_eq!((c.relation, c.regime), (Relation::MuchLarger, "ii"));
    }

    #[test]
    fn table_1_runs_fall_in_their_regimes() {
        let (flow, def) = (tau_flow(L, MU, K), tau_def(D50, 1000.0, 10e3));
        // #2-#4: k0 = 0.1, 1, 10: tau_flow / tau_abs = 0.115 (similar, at the band's edge), 1.15
        // (similar), 11.5 (much larger: ii); the grains always keep up (iii), flow is slow against
        // deformation (vi).
        let regimes: Vec<_> = [0.1, 1.0, 10.0].iter().map(|&k0| comparisons(flow, tau_abs(1.0, k0), def)).collect();
        assert_eq!(regimes.iter().map(|c| c[0].regime).collect::<Vec<_>>(), ["i-ii", "i-ii", "ii"]);
        assert!(regimes.iter().all(|c| c[1].regime == "iii" && c[2].regime == "vi"));
        // #1, rigid (tau_def infinite): the packing cannot move (iv: as in a rigid box) and flow is
        // infinitely faster than deformation (v).
        let rigid = comparisons(flow, 1.0, f64::INFINITY);
        assert_eq!([rigid[1].regime, rigid[2].regime], ["iv", "v"]);
        assert!(fig5_summary(&rigid, 1.0, f64::INFINITY).starts_with("rigid packing"));
        assert!(fig5_summary(&comparisons(flow, 1.0, def), 1.0, def) == "expanding packing (iii); dynamic unsaturated flow (i-ii)");
        // #5, no swelling (tau_abs infinite): flow and deformation are both infinitely faster.
        let none = comparisons(flow, tau_abs(1.0, 0.0), def);
        assert_eq!([none[0].regime, none[1].regime, none[2].regime], ["i", "iii", "vi"]);
        assert!(fig5_summary(&none, f64::INFINITY, def).starts_with("no swelling"));
        assert!(fig5_summary(&none, f64::INFINITY, def).ends_with("grains free to move, flow driven by the walls alone"));
        // Rigid and no swelling: deformation against absorption is undefined, not a regime.
        let neither = comparisons(flow, f64::INFINITY, f64::INFINITY);
        assert_eq!((neither[1].relation, neither[1].regime), (Relation::Undefined, ""));
        assert_eq!(neither[2].regime, "v");
        // An unknown tau_flow (NaN) leaves its two comparisons undefined.
        let unknown = comparisons(f64::NAN, 1.0, def);
        assert_eq!([unknown[0].relation, unknown[2].relation], [Relation::Undefined; 2]);
    }

    #[test]
    fn the_band_is_a_factor_ten_either_way() {
        assert_eq!(Relation::of_ratio(0.1), Relation::Similar);
        assert_eq!(Relation::of_ratio(10.0), Relation::Similar);
        assert_eq!(Relation::of_ratio(0.0999), Relation::MuchSmaller);
        assert_eq!(Relation::of_ratio(10.01), Relation::MuchLarger);
        assert_eq!(Relation::of_ratio(0.0), Relation::MuchSmaller);
        assert_eq!(Relation::of_ratio(f64::INFINITY), Relation::MuchLarger);
        assert_eq!(tau_abs(0.0, 1.0), f64::INFINITY);
        assert_eq!(tau_abs(1.0, 0.0), f64::INFINITY);
        assert_eq!(tau_abs(0.5, 4.0), 0.5);
    }
}
