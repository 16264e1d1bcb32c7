//! Pore-unit shape library and the capillary pressure-saturation law of one pore unit (Eq. 1).
//!
//! **Model.** A pore unit (one tetrahedral cell or several merged cells) is idealised as a regular
//! solid picked by its number of throats n: throats sit at the corners of the solid, so n is its
//! number of vertices (tetrahedron 4, octahedron 6, cube 8, icosahedron 12, dodecahedron 20), with
//! a fitted law for other n (docs/method.md §6.5). The solid gives four constants:
//! the shape factor chi = r_insc / V^(1/3) (inscribed radius over the cube root of the volume), the
//! curvature exponent kappa of the pc-s law, the edge count N and the dihedral angle theta (the
//! last two only enter the interfacial area, docs/method.md §11). With the pore-body radius
//! r_b = chi V^(1/3) and the threshold (snap-off) pressure P_thr = 2 gamma / r_b, Eq. 1 of
//! Sweijen et al. (2020) reads
//!
//! pc(s) = P_thr / (1 - exp(-kappa s)),
//!
//! so the water pressure is p = -pc (air at 0), and the law is inverted in closed form
//! (docs/method.md §6.6). The threshold saturation s_thr = 1 - (4 pi / 3) chi^3 is the void fraction left
//! outside the inscribed sphere.
//!
//! **Assumptions.** Zero contact angle; one interface per unit; the unit volume V [m^3] and surface
//! tension gamma [N/m] are positive; saturation s is the water volume fraction of the unit.
//! s_thr is clamped at 1e-3 (docs/method.md §6.8), because the fitted chi makes it negative for
//! n >= 28.
//!
//! **Not for.** Throat entry pressures (docs/method.md §6.7), film conductances (§9) or merging (§6.2); the law
//! describes a unit that already holds an interface, not when air enters it.
//!
//! References: Sweijen, Hassanizadeh and Chareyre (2020) Adv. Water Resour. 140, 103642, Eq. 1;
//! Joekar-Niasar et al. (2010) Water Resour. Res. 46 (the cubic-pore form of the law).

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Edge count reported for the cube (n = 8 throats).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CubeEdges {
    /// 8, as in the reference code (docs/method.md §6.8); use it to reproduce Fig. 8 of Sweijen et al. (2020).
    Code8,
    /// 12, the cube's real edge count. Default: the edge count only enters the interfacial area
    /// (docs/method.md §11), and the first-principles value is the one the formula means.
    #[default]
    Geometric12,
}

/// Shape constants of a pore unit (docs/method.md §6.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shape {
    /// shape factor chi = r_insc / V^(1/3) [-]
    pub chi: f64,
    /// exponent kappa of the pc-s law, Eq. 1 [-]
    pub kappa: f64,
    /// edge count N [-] (fractional for the fitted law)
    pub edges: f64,
    /// dihedral angle theta \[rad\]
    pub dihedral: f64,
}

impl Shape {
    /// Threshold saturation [-]: s_thr = max(1 - (4 pi / 3) chi^3, 1e-3), the void fraction
    /// outside the inscribed sphere (docs/method.md §6.5); the floor [`S_THR_MIN`] is explained in §6.8.
    pub fn threshold_saturation(&self) -> f64 {
        (1.0 - 4.0 * PI / 3.0 * self.chi.powi(3)).max(S_THR_MIN)
    }
}

/// Lower bound of the threshold saturation [-] (docs/method.md §6.8): the fitted chi gives
/// 1 - (4 pi / 3) chi^3 < 0 for n >= 28 throats, which would forbid such a unit from ever
/// invading its neighbours.
pub const S_THR_MIN: f64 = 1e-3;

/// Shape constants for a pore unit with `n_throats` throats, with the default cube edge count
/// ([`CubeEdges::Geometric12`]); see [`shape_with`].
pub fn shape(n_throats: u32) -> Shape {
    shape_with(n_throats, CubeEdges::default())
}

/// Shape constants for a pore unit with `n_throats` throats (docs/method.md §6.5, Sweijen et al. 2020):
///
/// | n | solid | chi | kappa | N | theta \[rad\] |
/// |---|---|---|---|---|---|
/// | 4 | tetrahedron | 0.416 | 3.8716 | 6 | atan(2 sqrt 2) = acos(1/3) |
/// | 6 | octahedron | 0.525 | 8.7067 | 12 | acos(-1/3) |
/// | 8 | cube | 0.500 | 6.7419 | 12 or 8 (`cube_edges`) | pi/2 |
/// | 10 | octahedron + hexahedron | 0.4396 | 5.150 | 12 | pi/4 |
/// | 12 | icosahedron | 0.583 | 24.105 | 30 | acos(-sqrt(5)/3) |
/// | 20 | dodecahedron | 0.565 | 22.866 | 30 | acos(-sqrt(5)/5) |
/// | other | fitted | 0.0893 ln n + 0.326 | 1.2591 n - 1.1041 | 1.63 n | pi/4 |
///
/// n = 0 (a unit with no throat has no shape to fit) is evaluated as n = 1, so the constants
/// stay finite; for n = 1 the fitted kappa is 0.155.
pub fn shape_with(n_throats: u32, cube_edges: CubeEdges) -> Shape {
    let s5 = 5f64.sqrt();
    let (chi, kappa, edges, dihedral) = match n_throats {
        4 => (0.416, 3.8716, 6.0, (1.0f64 / 3.0).acos()),
        6 => (0.525, 8.7067, 12.0, (-1.0f64 / 3.0).acos()),
        8 => {
            let edges = match cube_edges {
                CubeEdges::Code8 => 8.0,
                CubeEdges::Geometric12 => 12.0,
            };
            (0.500, 6.7419, edges, FRAC_PI_2)
        }
        10 => (0.4396, 5.150, 12.0, FRAC_PI_4),
        12 => (0.583, 24.105, 30.0, (-s5 / 3.0).acos()),
        20 => (0.565, 22.866, 30.0, (-s5 / 5.0).acos()),
        n => {
            let n = f64::from(n.max(1));
            (0.0893 * n.ln() + 0.326, 1.2591 * n - 1.1041, 1.63 * n, FRAC_PI_4)
        }
    };
    Shape { chi, kappa, edges, dihedral }
}

/// Laplace pressure \[Pa\] of a meniscus of radius r \[m\]: c gamma / r, with the surface tension
/// gamma [N/m] and the curvature factor c [-] (2 for a spherical cap, the body threshold
/// P_thr = 2 gamma / r_b; the case's `pores.entry_factor` for a throat's entry pressure, 2 by default
/// after the paper's 2 gamma / r, 1 for the Mayer-Stowe-Princen radius). +infinity for r <= 0: a
/// closed throat lets no air in.
pub fn laplace_pressure(factor: f64, surface_tension: f64, radius: f64) -> f64 {
    if radius > 0.0 {
        factor * surface_tension / radius
    } else {
        f64::INFINITY
    }
}

/// The pc-s law (Eq. 1) of one pore unit: all quantities it needs, fixed at construction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PcS {
    /// exponent kappa of Eq. 1 [-]
    pub kappa: f64,
    /// pore-body radius r_b = chi V^(1/3) \[m\]
    pub body_radius: f64,
    /// threshold pressure P_thr = 2 gamma / r_b \[Pa\]
    pub p_thr: f64,
    /// threshold saturation s_thr = max(1 - (4 pi / 3) chi^3, 1e-3) [-]
    pub s_thr: f64,
}

impl PcS {
    /// The law of a unit of void volume V [m^3] with `n_throats` throats and surface tension
    /// gamma [N/m] (docs/method.md §6.4): r_b = chi(n) V^(1/3), P_thr = 2 gamma / r_b,
    /// s_thr = max(1 - (4 pi / 3) chi^3, 1e-3). `None` unless V and gamma are finite and
    /// positive (a cell with non-positive void volume has no pc-s law; the caller decides what
    /// such a unit becomes, see docs/method.md §4.3).
    pub fn new(volume: f64, n_throats: u32, surface_tension: f64) -> Option<Self> {
        Self::from_shape(volume, &shape(n_throats), surface_tension)
    }

    /// As [`PcS::new`], for given shape constants (for example with [`CubeEdges::Code8`], or a
    /// custom solid). `None` unless V, gamma, chi and kappa are finite and positive.
    pub fn from_shape(volume: f64, shape: &Shape, surface_tension: f64) -> Option<Self> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !(ok(volume) && ok(surface_tension) && ok(shape.chi) && ok(shape.kappa)) {
            return None;
        }
        let body_radius = shape.chi * volume.cbrt();
        Some(Self {
            kappa: shape.kappa,
            body_radius,
            p_thr: laplace_pressure(2.0, surface_tension, body_radius),
            s_thr: shape.threshold_saturation(),
        })
    }

    /// Capillary pressure \[Pa\] at saturation s (Eq. 1; docs/method.md §6.6):
    /// pc(s) = P_thr / (1 - exp(-kappa s)) = -P_thr / expm1(-kappa s) (expm1 keeps it accurate at
    /// small s, where pc ~ P_thr / (kappa s)). Decreasing in s, pc(1) = P_thr / (1 - e^-kappa)
    /// (1.021 P_thr for the tetrahedron), pc -> P_thr as s -> inf. Out of range: s <= 0 gives
    /// +infinity (an empty unit holds its water at infinite suction); s > 1 evaluates the same
    /// formula, finite and between P_thr and pc(1). NaN propagates.
    pub fn pc(&self, s: f64) -> f64 {
        if s <= 0.0 {
            return f64::INFINITY;
        }
        -self.p_thr / (-self.kappa * s).exp_m1()
    }

    /// Water pressure \[Pa\] at saturation s, with the air at 0 (docs/method.md §6.6): p(s) = -pc(s)
    /// = -P_thr / (1 - exp(-kappa s)); s <= 0 gives -infinity.
    pub fn water_pressure(&self, s: f64) -> f64 {
        -self.pc(s)
    }

    /// Saturation [-] at capillary pressure pc \[Pa\], the inverse of [`PcS::pc`] (docs/method.md §6.6):
    /// s = -ln(1 - P_thr / pc) / kappa = -ln_1p(-P_thr / pc) / kappa for pc > P_thr, capped at 1.
    ///
    /// For pc <= P_thr Eq. 1 has no solution; the result is 1 (saturated), and the cap makes the
    /// whole branch pc < pc(1) saturated, where the formula would give s > 1. So s(pc) is
    /// continuous and non-increasing, 1 at low suction and the exact inverse on (pc(1), inf):
    /// a unit at a suction it cannot sustain an interface at stays full. The reference code
    /// instead returns s_thr for pc <= P_thr (and s > 1 between P_thr and pc(1)), a jump from
    /// +inf to s_thr at P_thr that puts a unit below its threshold saturation at low suction;
    /// [`PcS::saturation_reference`] keeps that behaviour for comparison. pc = +inf gives 0;
    /// pc <= 0 (water pressure above the air pressure) gives 1; NaN propagates.
    pub fn saturation(&self, pc: f64) -> f64 {
        if pc.is_nan() {
            return f64::NAN;
        }
        if pc <= self.p_thr {
            return 1.0;
        }
        (-(-self.p_thr / pc).ln_1p() / self.kappa).min(1.0)
    }

    /// Saturation [-] at capillary pressure pc \[Pa\] as the reference code computes it
    /// (docs/method.md §6.6): -ln(1 - P_thr / pc) / kappa for pc > P_thr, not capped (it exceeds 1 for
    /// P_thr < pc < pc(1)), and s_thr for pc <= P_thr (here with the 1e-3 floor of §6.8). For
    /// comparison runs only; see [`PcS::saturation`].
    pub fn saturation_reference(&self, pc: f64) -> f64 {
        if pc.is_nan() {
            return f64::NAN;
        }
        if pc <= self.p_thr {
            return self.s_thr;
        }
        -(-self.p_thr / pc).ln_1p() / self.kappa
    }

    /// Derivative of saturation with respect to water pressure, ds/dp [1/Pa], at saturation s
    /// (docs/method.md §6.6, Eq. 7 of Sweijen et al. 2020): with E = exp(-kappa s),
    /// ds/dp = (1 - E)^2 / (kappa P_thr E) = 4 sinh^2(kappa s / 2) / (kappa P_thr),
    /// the second form free of cancellation at small s and of underflow of E at large kappa s.
    /// It is >= 0 (the reference's clip at 0 is never needed), 0 for s <= 0, and s > 1 uses the same
    /// formula. The value itself exceeds the f64 range, and the result is +infinity, for
    /// kappa s > 709 (more than about 560 throats at s = 1). NaN propagates.
    pub fn ds_dp(&self, s: f64) -> f64 {
        if s <= 0.0 {
            return 0.0;
        }
        let sh = (0.5 * self.kappa * s).sinh();
        4.0 * sh * sh / (self.kappa * self.p_thr)
    }
}

/// Air-water interfacial area [m^2] in a pore unit of void volume V [m^3], shape `sh`, body radius
/// r_b \[m\], at saturation s [-] and capillary pressure pc \[Pa\], with surface tension gamma [N/m]
/// and residual floor s_min (docs/method.md §11.1, after the reference implementation of
/// Sweijen et al. 2018):
/// - s_thr <= s < 1 (an air bubble in the body): 4 pi (chi (V (1 - s))^(1/3))^2, the sphere of the
///   air volume scaled by the shape factor;
/// - s_min < s < s_thr (air in the body, water in the corners): 4 pi r_c^2 + 2 N (r_b - r_c) r_c
///   (2 pi - theta), corner spheres and edge cylinders of the menisci of radius r_c = 2 gamma / pc
///   (N edges, dihedral angle theta; the reference's edge term is kept as found);
/// - otherwise (saturated, or drained to the floor) 0.
///
/// The edge term is floored at 0 (r_c > r_b would make it negative).
pub fn interfacial_area(sh: &Shape, volume: f64, body_radius: f64, s: f64, pc: f64, surface_tension: f64, s_min: f64) -> f64 {
    let s_thr = sh.threshold_saturation();
    if !(s < 1.0) || s <= s_min || !(volume > 0.0) {
        return 0.0;
    }
    if s >= s_thr {
        let r = sh.chi * (volume * (1.0 - s)).cbrt();
        return 4.0 * PI * r * r;
    }
    if !(pc > 0.0) {
        return 0.0;
    }
    let rc = 2.0 * surface_tension / pc;
    4.0 * PI * rc * rc + (2.0 * sh.edges * (body_radius - rc) * rc * (2.0 * PI - sh.dihedral)).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interfacial_area_branches_by_hand() {
        let sh = shape(8);
        let (v, gamma) = (1e-12_f64, 0.0728);
        let rb = sh.chi * v.cbrt();
        // Saturated and drained units hold no interface.
        assert_eq!(interfacial_area(&sh, v, rb, 1.0, 2000.0, gamma, 1e-3), 0.0);
        assert_eq!(interfacial_area(&sh, v, rb, 1e-3, 2000.0, gamma, 1e-3), 0.0);
        // Bubble branch: s = 0.9 (above s_thr = 0.476): 4 pi (0.5 (1e-13)^(1/3))^2.
        let r = 0.5 * (1e-13f64).cbrt();
        assert!((interfacial_area(&sh, v, rb, 0.9, 2000.0, gamma, 1e-3) / (4.0 * PI * r * r) - 1.0).abs() < 1e-14);
        // Corner branch: s = 0.2, pc = 2e4 Pa: r_c = 7.28e-6 m.
        let rc = 2.0 * gamma / 2e4;
        let expect = 4.0 * PI * rc * rc + 2.0 * 12.0 * (rb - rc) * rc * (2.0 * PI - FRAC_PI_2);
        assert!((interfacial_area(&sh, v, rb, 0.2, 2e4, gamma, 1e-3) / expect - 1.0).abs() < 1e-14);
    }

    /// (volume, inscribed radius) of the regular solids of edge 1.
    fn solids() -> [(u32, f64, f64); 5] {
        let s5 = 5f64.sqrt();
        [
            (4, 1.0 / (6.0 * 2f64.sqrt()), 6f64.sqrt() / 12.0),
            (6, 2f64.sqrt() / 3.0, 1.0 / 6f64.sqrt()),
            (8, 1.0, 0.5),
            (12, 5.0 * (3.0 + s5) / 12.0, 3f64.sqrt() / 12.0 * (3.0 + s5)),
            (20, (15.0 + 7.0 * s5) / 4.0, 0.5 * ((25.0 + 11.0 * s5) / 10.0).sqrt()),
        ]
    }

    #[test]
    fn chi_is_inscribed_radius_over_cube_root_of_volume() {
        // The table gives 3 decimals: |diff| < 1.5e-3 (tetra 0.41634, octa 0.52456, cube 0.5,
        // icosa 0.58271, dodeca 0.56480).
        for (n, vol, r) in solids() {
            let chi = r / vol.cbrt();
            let table = shape(n).chi;
            assert!((table - chi).abs() < 1.5e-3, "n = {n}: table {table}, geometry {chi}");
        }
        assert_eq!(shape(8).chi, 0.5);
    }

    #[test]
    fn threshold_saturation_hand_values_and_clamp() {
        // 1 - (4 pi/3) 0.416^3 = 0.698444, octahedron 0.393869, cube 1 - pi/6.
        assert!((shape(4).threshold_saturation() - 0.698444).abs() < 1e-6);
        assert!((shape(6).threshold_saturation() - 0.393869).abs() < 1e-6);
        assert!((shape(8).threshold_saturation() - (1.0 - PI / 6.0)).abs() < 1e-15);
        // Fitted chi at n = 28: 0.0893 ln 28 + 0.326 = 0.62357 -> 1 - 1.0156 < 0, clamped; at
        // n = 27 it is 1.56e-4 > 0 but below the floor; at n = 26 it is 0.0164, unclamped.
        assert_eq!(shape(28).threshold_saturation(), S_THR_MIN);
        assert_eq!(shape(27).threshold_saturation(), S_THR_MIN);
        assert!((shape(26).threshold_saturation() - 0.016364).abs() < 1e-6);
    }

    #[test]
    fn dihedral_angles_match_the_solids() {
        // Tetrahedron: the geometric kernel's value for a regular cell.
        let t = [
            nalgebra::Vector3::new(0.0, 0.0, 0.0),
            nalgebra::Vector3::new(1.0, 0.0, 0.0),
            nalgebra::Vector3::new(0.5, 3f64.sqrt() / 2.0, 0.0),
            nalgebra::Vector3::new(0.5, 3f64.sqrt() / 6.0, (2.0f64 / 3.0).sqrt()),
        ];
        let th = crate::pore::geom::dihedral_angles(&t)[0];
        assert!((shape(4).dihedral - th).abs() < 1e-14);
        assert!((shape(4).dihedral - (2.0 * 2f64.sqrt()).atan()).abs() < 1e-15);
        // Octahedron: faces with outward normals (1,1,1) and (1,1,-1) share an edge; the
        // interior angle is pi minus the angle between the normals.
        let octa = PI - (1.0f64 / 3.0).acos();
        assert!((shape(6).dihedral - octa).abs() < 1e-15);
        assert!((shape(6).dihedral - 1.9106).abs() < 1e-4);
        assert!((shape(12).dihedral - 2.4119).abs() < 1e-4);
        assert!((shape(20).dihedral - 2.0344).abs() < 1e-4);
    }

    #[test]
    fn table_fitted_law_and_cube_quirk() {
        let s = shape(10);
        assert_eq!((s.chi, s.kappa, s.edges, s.dihedral), (0.4396, 5.150, 12.0, FRAC_PI_4));
        assert_eq!(shape(12).kappa, 24.105);
        assert_eq!(shape(20).edges, 30.0);
        // Fitted law, n = 7: chi = 0.0893 ln 7 + 0.326 = 0.49977, kappa = 7.7096, N = 11.41.
        let s = shape(7);
        assert!((s.chi - 0.499770).abs() < 1e-6);
        assert!((s.kappa - 7.7096).abs() < 1e-12);
        assert!((s.edges - 11.41).abs() < 1e-12);
        // n = 0 is taken as n = 1.
        assert_eq!(shape(0), shape(1));
        assert!((shape(1).chi - 0.326).abs() < 1e-15);
        // Cube edge count: 12 by default, 8 to reproduce the reference code.
        assert_eq!(shape(8).edges, 12.0);
        assert_eq!(shape_with(8, CubeEdges::Code8).edges, 8.0);
        assert_eq!(shape_with(4, CubeEdges::Code8), shape(4));
    }

    #[test]
    fn pcs_construction_hand_values() {
        // V = 1e-12 m^3, tetrahedron: r_b = 0.416e-4 m, P_thr = 0.1456 / 4.16e-5 = 3500 Pa.
        let law = PcS::new(1e-12, 4, 0.0728).unwrap();
        assert!((law.body_radius - 4.16e-5).abs() < 1e-18);
        assert!((law.p_thr - 3500.0).abs() < 1e-9);
        assert!((law.s_thr - shape(4).threshold_saturation()).abs() < 1e-16);
        assert!(PcS::new(0.0, 4, 0.0728).is_none());
        assert!(PcS::new(-1e-12, 4, 0.0728).is_none());
        assert!(PcS::new(1e-12, 4, 0.0).is_none());
        assert!(PcS::new(f64::NAN, 4, 0.0728).is_none());
    }

    #[test]
    fn pc_at_full_saturation() {
        // pc(1) = P_thr / (1 - e^-kappa) = 1.02127 P_thr for the tetrahedron.
        let law = PcS::new(1e-12, 4, 0.0728).unwrap();
        let ratio = law.pc(1.0) / law.p_thr;
        assert!((ratio - 1.0 / (1.0 - (-3.8716f64).exp())).abs() < 1e-14);
        assert!((ratio - 1.021).abs() < 5e-4, "{ratio}");
        assert_eq!(law.water_pressure(1.0), -law.pc(1.0));
    }

    const NS: [u32; 8] = [4, 6, 8, 10, 12, 20, 7, 33];

    fn grid() -> Vec<f64> {
        // 61 points log-spaced from 1e-3 to 1.
        (0..=60).map(|i| 10f64.powf(-3.0 + 3.0 * i as f64 / 60.0)).collect()
    }

    #[test]
    fn round_trip_s_pc_s() {
        // s -> pc -> s to 1e-12 relative wherever double precision allows it. The inverse has
        // condition number c = (e^(kappa s) - 1) / (kappa s) (relative change of s per relative
        // change of pc), so pc, rounded to eps, fixes s only to about 2 eps c: the tolerance is
        // max(1e-12, 4 eps c). That is 1e-12 on the whole grid for n = 4, 6, 8, 10, 7 (c <= 700);
        // for the icosahedron, dodecahedron and n = 33 (kappa = 22.9 to 40.4) pc(s) is within
        // e^-(kappa s) of P_thr near s = 1 and no f64 pc can resolve s better.
        let eps = f64::EPSILON;
        for n in NS {
            let law = PcS::new(3.7e-13, n, 0.0728).unwrap();
            for s in grid() {
                let x = law.kappa * s;
                let c = x.exp_m1() / x;
                let tol = (4.0 * eps * c).max(1e-12);
                if [4, 6, 8, 10, 7].contains(&n) {
                    assert_eq!(tol, 1e-12, "n = {n}, s = {s}");
                }
                let back = law.saturation(law.pc(s));
                assert!((back - s).abs() <= tol * s, "n = {n}, s = {s}: {back}");
                // The other direction is well conditioned everywhere: pc -> s -> pc to 1e-14.
                let pc = law.pc(s);
                assert!((law.pc(law.saturation(pc)) - pc).abs() <= 1e-14 * pc, "n = {n}, s = {s}");
            }
        }
    }

    #[test]
    fn ds_dp_against_central_difference() {
        // ds/dp = -ds/dpc, central difference in pc with step h = 1e-4 (pc - P_thr) (the
        // curvature scale of s(pc)): truncation ~ h^2/(pc - P_thr)^2 ~ 1e-8 relative. Rounding
        // costs eps e^(kappa s) / 1e-4 relative, so the check is meaningful for kappa s <= 10
        // (<= 5e-8); beyond, pc(s) is too close to P_thr for any difference quotient.
        for n in NS {
            let law = PcS::new(3.7e-13, n, 0.0728).unwrap();
            for s in grid().into_iter().chain([0.999]).filter(|s| law.kappa * s <= 10.0 && *s < 1.0) {
                let pc = law.pc(s);
                let h = 1e-4 * (pc - law.p_thr);
                let fd = (law.saturation(pc - h) - law.saturation(pc + h)) / (2.0 * h);
                let exact = law.ds_dp(s);
                assert!(exact > 0.0);
                assert!((fd - exact).abs() < 1e-6 * exact, "n = {n}, s = {s}: fd {fd} vs {exact}");
                // The closed form as docs/method.md §6.6 writes it.
                let e = (-law.kappa * s).exp();
                let closed = (1.0 - e).powi(2) / (law.kappa * law.p_thr * e);
                assert!((closed - exact).abs() < 1e-12 * exact);
            }
        }
    }

    #[test]
    fn out_of_range_inputs() {
        let law = PcS::new(1e-12, 20, 0.0728).unwrap();
        assert_eq!(law.pc(0.0), f64::INFINITY);
        assert_eq!(law.pc(-0.5), f64::INFINITY);
        assert_eq!(law.water_pressure(0.0), f64::NEG_INFINITY);
        let p2 = law.pc(2.0);
        assert!(p2.is_finite() && p2 >= law.p_thr && p2 <= law.pc(1.0));
        assert_eq!(law.saturation(0.0), 1.0);
        assert_eq!(law.saturation(-10.0), 1.0);
        assert_eq!(law.saturation(law.p_thr), 1.0);
        assert_eq!(law.saturation(f64::INFINITY), 0.0);
        assert!(law.saturation(f64::NAN).is_nan());
        assert_eq!(law.ds_dp(0.0), 0.0);
        assert_eq!(law.ds_dp(-1.0), 0.0);
        assert!(law.ds_dp(1.5).is_finite());
        // The reference-code inverse: s_thr at and below P_thr, above 1 just above it (pc(1)
        // = (1 + 1.2e-10) P_thr for the dodecahedron).
        assert_eq!(law.saturation_reference(law.p_thr), law.s_thr);
        assert!(law.saturation_reference((1.0 + 1e-11) * law.p_thr) > 1.0);
        let pc = law.pc(0.3);
        assert_eq!(law.saturation_reference(pc), law.saturation(pc));
        // Large throat counts: finite constants, clamped threshold, no NaN.
        let big = PcS::new(1e-12, 500, 0.0728).unwrap();
        assert_eq!(big.s_thr, S_THR_MIN);
        assert!(big.ds_dp(1.0).is_finite() && big.pc(1.0).is_finite());
        let huge = PcS::new(1e-12, 1000, 0.0728).unwrap();
        assert_eq!(huge.ds_dp(1.0), f64::INFINITY);
        assert!(huge.ds_dp(0.5).is_finite() && huge.saturation(huge.pc(0.5)).is_finite());
    }
}
