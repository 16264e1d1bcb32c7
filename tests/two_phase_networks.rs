//! The dynamic two-phase model (IMPES with Picard iterations) on hand-made networks, in-process on
//! one rank (a test file of its own: MPI initialised in a test process would leak into the
//! `mpirun` children of other tests).
//!
//! Expected physics:
//! - two interface units joined by a throat, with no other way out, exchange water until their
//!   capillary pressures are equal: pc_1(s_1) = pc_2(s_2) with s_1 V_1 + s_2 V_2 unchanged;
//! - an interface unit draining through a chain of saturated units into a water reservoir loses
//!   water at the flux of the chain, Q = k_eff (p(s) - p_res) with 1/k_eff = sum 1/k_i, so its
//!   saturation follows the ODE V ds/dt = -k_eff (p(s) - p_res), integrated here by RK4;
//! - in both, the water balance closes to round-off and every saturation stays in [0, 1].

use swell_hpc::case::FlowSection;
use swell_hpc::dem::WallMask;
use swell_hpc::flow::{DynamicFlow, FlowNetwork, Sources, UnitPhase};
use swell_hpc::par::Comm;
use swell_hpc::pore::shape::PcS;
use swell_hpc::pore::{PoreUnit, Throat};

fn mpi_once() {
    static INIT: std::sync::Once = std::sync::Once::new();
    INIT.call_once(|| std::mem::forget(mpi::initialize().expect("MPI initialises once")));
}

const GAMMA: f64 = 0.0728;
const Z_MAX: usize = 5;
const Z_MIN: usize = 4;

fn unit(gid: u64, volume: f64, n: u32, walls: WallMask, z: f64) -> PoreUnit {
    let law = PcS::new(volume, n, GAMMA).unwrap();
    PoreUnit {
        gid,
        position: [0.0, 0.0, z],
        refc: z,
        volume,
        cells: 1,
        n,
        body_radius: law.body_radius,
        threshold_pressure: law.p_thr,
        threshold_saturation: law.s_thr,
        walls,
        wall_area: [0.0; 6],
    }
}

fn throat(a: u64, b: u64, k: f64, entry: f64) -> Throat {
    // conductance_factor = k mu with mu = 1e-3.
    Throat { units: [a, b], radius: 1e-5, entry_pressure: entry, fluid_area: 1e-9, conductance_factor: k * 1e-3, facets: 1 }
}

fn flow(extra: &str) -> FlowSection {
    toml::from_str(&format!(
        "model = \"dynamic\"\nviscosity = 1e-3\ninitial_pc = 1e4\nwalls.z_max = {{ kind = \"air\", pressure = 0.0 }}\n{extra}\nsolver = {{ tolerance = 1e-12 }}\n[dynamic]\nmax_time_step = 1.0\n"
    ))
    .unwrap()
}

/// Sets unit i to an interface at saturation s, its pressure on its curve.
fn set_interface(d: &mut DynamicFlow, i: usize, s: f64) {
    let law = d.tp.law[i].unwrap();
    let v = d.tp.net.units[i].volume;
    let st = &mut d.tp.state;
    st.phase[i] = UnitPhase::Interface;
    st.saturation[i] = s;
    st.water[i] = s * v;
    st.pressure[i] = -law.pc(s);
}

#[test]
fn two_interface_units_reach_capillary_equilibrium() {
    mpi_once();
    let comm = Comm::local();
    // Two tetrahedral units of different size (P_thr 2780 and 3500 Pa), one touching the air
    // reservoir, one throat; the water they hold puts the equilibrium at pc ~ 4000 Pa, inside both
    // curves (neither fills).
    let (v1, v2) = (2e-12, 1e-12);
    let units = vec![unit(0, v1, 4, WallMask::single(Z_MAX), 1.0), unit(1, v2, 4, WallMask::NONE, 0.0)];
    let throats = vec![throat(0, 1, 1e-12, 1e12)];
    let net = FlowNetwork::from_parts(units, 2, throats, 1, &comm);
    let mut d = DynamicFlow::new(net, &flow(""), GAMMA, &comm).unwrap();
    set_interface(&mut d, 0, 0.5);
    set_interface(&mut d, 1, 0.149);
    d.book.initial = d.tp.water_in_pores(&comm);
    let w0 = d.book.initial;
    let src = Sources::default();
    while d.time < 5.0 {
        d.step(&src, &comm).unwrap();
        d.check_balance(&comm);
        for i in 0..2 {
            let s = d.tp.state.saturation[i];
            assert!((0.0..=1.0).contains(&s), "s = {s}");
        }
    }
    let (l1, l2) = (d.tp.law[0].unwrap(), d.tp.law[1].unwrap());
    // The analytic equilibrium: s_1 with pc_1(s_1) = pc_2((W - s_1 V_1) / V_2), by bisection.
    let f = |s1: f64| l1.pc(s1) - l2.pc((w0 - s1 * v1) / v2);
    let (mut lo, mut hi) = (((w0 - v2) / v1).max(0.0) + 1e-12, (w0 / v1).min(1.0));
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let s1 = 0.5 * (lo + hi);
    let s2 = (w0 - s1 * v1) / v2;
    let (g1, g2) = (d.tp.state.saturation[0], d.tp.state.saturation[1]);
    println!(
        "equilibrium: s1 {g1:.9} (analytic {s1:.9}), s2 {g2:.9} (analytic {s2:.9}); pc {:.3} / {:.3} Pa; {} steps, water balance {:.1e}",
        l1.pc(g1),
        l2.pc(g2),
        d.steps,
        d.book.max_error
    );
    // The state relaxes exponentially; after 5 s (about 40 relaxation times C V / k) the gap is far
    // below the Picard tolerance (1e-3 in s and p/P_thr), which sets the accuracy: 2e-3.
    assert!(s2 < 0.99 && s1 < 0.99, "the equilibrium must lie inside both curves: {s1} {s2}");
    assert!((g1 - s1).abs() < 2e-3 && (g2 - s2).abs() < 2e-3);
    assert!((l1.pc(g1) / l2.pc(g2) - 1.0).abs() < 1e-2, "equal capillary pressures");
    assert!(d.book.max_error < 1e-12, "water balance {:e}", d.book.max_error);
}

#[test]
fn interface_unit_drains_through_a_chain_at_the_chain_flux() {
    mpi_once();
    let comm = Comm::local();
    // Unit 0: a large interface unit at the top; units 1..=4: a saturated chain (tiny volumes,
    // entry pressures out of reach); unit 5: touches the water reservoir at -3000 Pa.
    let p_res = -3000.0;
    let ks = [2e-13, 5e-13, 1e-12, 4e-13, 3e-13];
    let mut units = vec![unit(0, 2e-11, 8, WallMask::single(Z_MAX), 5.0)];
    for i in 1..=4 {
        units.push(unit(i, 1e-13, 4, WallMask::NONE, 5.0 - i as f64));
    }
    units.push(unit(5, 1e-13, 4, WallMask::single(Z_MIN), 0.0));
    let throats: Vec<Throat> = (0..5).map(|i| throat(i as u64, i as u64 + 1, ks[i], 1e12)).collect();
    let net = FlowNetwork::from_parts(units, 6, throats, 5, &comm);
    let f = flow(&format!("walls.z_min = {{ kind = \"water\", pressure = {p_res} }}"));
    let mut d = DynamicFlow::new(net, &f, GAMMA, &comm).unwrap();
    set_interface(&mut d, 0, 0.95);
    d.book.initial = d.tp.water_in_pores(&comm);
    let law = d.tp.law[0].unwrap();
    let v = 2e-11;
    let k_eff = 1.0 / ks.iter().map(|k| 1.0 / k).sum::<f64>();
    // Reference: RK4 on V ds/dt = -k_eff (p(s) - p_res), p(s) = -pc(s).
    let rate = |s: f64| -k_eff * (-law.pc(s) - p_res) / v;
    let t_end = 0.5;
    let (mut s, mut t, h) = (0.95, 0.0, 1e-5);
    while t < t_end - 1e-15 {
        let k1 = rate(s);
        let k2 = rate(s + 0.5 * h * k1);
        let k3 = rate(s + 0.5 * h * k2);
        let k4 = rate(s + h * k3);
        s += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        t += h;
    }
    let src = Sources::default();
    let mut first_flux = None;
    while d.time < t_end - 1e-15 {
        if d.time + d.dt > t_end {
            d.dt = t_end - d.time;
        }
        let before = d.tp.state.water[0];
        let rep = d.step(&src, &comm).unwrap();
        d.check_balance(&comm);
        first_flux.get_or_insert((before - d.tp.state.water[0]) / rep.dt);
    }
    let q0 = first_flux.unwrap();
    let q_exact = k_eff * (-law.pc(0.95) - p_res);
    let got = d.tp.state.saturation[0];
    println!("chain: first-step outflow {q0:.6e} (chain flux at t = 0: {q_exact:.6e}); s(0.5 s) = {got:.6} vs RK4 {s:.6}; {} steps", d.steps);
    // The first step is short (1e-6 s), so its mean outflow is the t = 0 flux to about 1e-5.
    assert!((q0 / q_exact - 1.0).abs() < 1e-4, "{q0} vs {q_exact}");
    // Backward Euler with steps bounded by ds <= 0.05: the error in s after the drainage is
    // O(ds) of the curvature of the rate, measured 1e-4; 2e-3 is the tolerance of the scheme.
    assert!((got - s).abs() < 2e-3, "{got} vs {s}");
    assert!(d.book.max_error < 1e-12);
}

#[test]
fn a_non_finite_unit_state_is_named() {
    mpi_once();
    let comm = Comm::local();
    let units = vec![unit(0, 2e-12, 4, WallMask::single(Z_MAX), 1.0), unit(1, 1e-12, 4, WallMask::NONE, 0.0)];
    let net = FlowNetwork::from_parts(units, 2, vec![throat(0, 1, 1e-12, 1e12)], 1, &comm);
    let mut d = DynamicFlow::new(net, &flow(""), GAMMA, &comm).unwrap();
    assert!(d.check_finite(&comm).is_ok());
    d.tp.state.saturation[1] = f64::NAN;
    let e = d.check_finite(&comm).unwrap_err().to_string();
    assert!(e.contains("pore unit 1") && e.contains("saturation"), "{e}");
}
