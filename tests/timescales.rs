//! `swell-hpc info`: the paper's time scales (Sweijen et al. 2020, Sect. 3.3, Eqs. 13-18) of a case.
//!
//! Expected physics:
//! - tau_flow = l mu / (rho_w g K) (Eq. 14), with l the z extent of the case's box (its packing
//!   file's, or `[box]` for a random placement), mu the case's `flow.viscosity`, rho_w g =
//!   1000 x 9.81 Pa/m, and K the permeability along z of the case's own initial packing: the same K
//!   (to 1e-6, the bound of `tests/permeability.rs` between solvers and rank counts) as a
//!   permeameter run of that packing (water on z_min and z_max), whatever flow walls the case
//!   itself has (here a two-phase drainage), and the same on 1 and 2 ranks;
//! - tau_abs = 1 / (f_w k0) with f_w = 1 (Eq. 13), tau_def = (D/2) sqrt(rho / E) (Eq. 15); infinite
//!   without swelling and in a rigid scene;
//! - the ratios of Eqs. 16-18 and their regimes (i-vi, factor-10 band) follow from the three times;
//! - a case whose packing file is missing still gets its other figures, and tau_flow says why it is
//!   unknown.
//!
//! The paper's own coefficients (1.15 s, 7.3e-5 s, 1.6e4) are unit tests of `swell::timescales`.

mod common;

use common::{packing, write_packing};
use serde_json::Value;

/// rho_w g [Pa/m] of Eq. 14.
const RHO_G: f64 = 1000.0 * 9.81;

/// Relative agreement of two K or two times computed from the same K: the saturated solves stop at
/// a relative residual of 1e-12 (the permeameter's and the runs' below); 1e-6 is the bound
/// `tests/permeability.rs` puts on K between solvers and rank counts.
const K_TOL: f64 = 1e-6;

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

fn info_json(case: &std::path::Path) -> Value {
    let (ok, out, err) = common::run_bin(&["info", case.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {out}"))
}

fn summary(dir: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The permeability of a permeameter run (water at 10 Pa on z_min, 0 on z_max) of `case`.
fn run_permeameter(case: &std::path::Path, out: &std::path::Path) -> f64 {
    let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    summary(out)["permeability_m2"].as_f64().unwrap()
}

const PERMEAMETER: &str = "[flow]\nfloating = \"exclude\"\nwalls.z_min = { kind = \"water\", pressure = 10.0 }\n\
     walls.z_max = { kind = \"water\", pressure = 0.0 }\nsolver = { tolerance = 1e-12 }\n";

#[test]
fn tau_flow_comes_from_the_cases_own_permeability() {
    let dir = tempfile::tempdir().unwrap();
    let p = packing(400, 21);
    let pk = dir.path().join("packing.txt");
    write_packing(&pk, &p);
    let l = p.walls.0[5] - p.walls.0[4];
    // The case: a dynamic drainage (air on top, a water reservoir below at a suction), water twice
    // as viscous as the default, no swelling, rigid.
    let mu = 2e-3;
    let drain = common::rigid_case(
        dir.path(),
        "drain",
        &pk,
        "halo_diameters = 3",
        &format!(
            "[flow]\nmodel = \"dynamic\"\nviscosity = {mu}\nwalls.z_max = {{ kind = \"air\", pressure = 0.0 }}\n\
             walls.z_min = {{ kind = \"water\", pressure = -5000.0 }}\n"
        ),
    );
    let perm = common::rigid_case(dir.path(), "perm", &pk, "halo_diameters = 3", PERMEAMETER);
    let k_run = run_permeameter(&perm, &dir.path().join("perm"));

    let v = info_json(&drain);
    let t = &v["time_scales"];
    let f = &t["flow"];
    let k = f["permeability_m2"].as_f64().unwrap();
    let tau_flow = t["tau_flow"]["seconds"].as_f64().unwrap();
    println!("K: info {k:.9e}, permeameter run {k_run:.9e}; l = {l:.6e} m; tau_flow = {tau_flow:.6e} s");
    assert!(rel(k, k_run) < K_TOL, "info K {k} vs the run's {k_run}");
    assert!(rel(f["bed_height_m"].as_f64().unwrap(), l) < 1e-12, "l: {}", f["bed_height_m"]);
    assert_eq!(f["viscosity_pa_s"].as_f64().unwrap(), mu);
    // Eq. 14 with the run's K: the case's viscosity, the packing's height.
    let expected = l * mu / (RHO_G * k_run);
    assert!(rel(tau_flow, expected) < K_TOL, "tau_flow {tau_flow} vs {expected}");
    // No swelling, rigid: tau_abs and tau_def infinite, with the reason.
    for (key, why) in [("tau_abs", "no swelling"), ("tau_def", "rigid: no DEM")] {
        assert_eq!(t[key]["infinite"], true, "{key}: {}", t[key]);
        assert!(t[key]["seconds"].is_null() && t[key]["note"].as_str().unwrap().contains(why), "{key}: {}", t[key]);
    }
    // tau_def's note still gives Eq. 15 for D = 2e-4 m, rho = 1000, E = 10 kPa: 1e-4 sqrt(0.1).
    assert!(t["tau_def"]["note"].as_str().unwrap().contains(&format!("{:.4e} s", 1e-4 * 0.1f64.sqrt())), "{}", t["tau_def"]);
    // Eqs. 16-18: flow/abs = 0 (i), def/abs = inf/inf (no regime), flow/def = 0 (v).
    let c = t["comparisons"].as_array().unwrap();
    assert_eq!((c[0]["ratio"].as_f64(), c[0]["regime"].as_str()), (Some(0.0), Some("i")));
    assert_eq!((&c[1]["ratio"], c[1]["relation"].as_str()), (&Value::Null, Some("undefined")));
    assert_eq!(c[2]["regime"], "v");
    assert!(t["fig5"].as_str().unwrap().starts_with("no swelling"), "{}", t["fig5"]);

    // The text block (and --json FILE writes the same figures beside it).
    let jf = dir.path().join("info.json");
    let (ok, out, err) = common::run_bin(&["info", drain.to_str().unwrap(), "--json", jf.to_str().unwrap()]);
    assert!(ok, "{err}");
    for w in ["critical time step", &format!("tau_flow                {tau_flow:.6e} s"), "tau_abs                 inf", "regime i:", "Fig. 5"] {
        assert!(out.contains(w), "no `{w}` in:\n{out}");
    }
    let w: Value = serde_json::from_str(&std::fs::read_to_string(&jf).unwrap()).unwrap();
    assert_eq!(w["time_scales"]["tau_flow"], t["tau_flow"]);

    // The same K on 2 ranks.
    let Some((ok, out, err)) = common::mpirun(2, &["info", drain.to_str().unwrap(), "--json"]) else {
        eprintln!("mpirun not found: 2-rank part skipped");
        return;
    };
    assert!(ok, "{err}");
    let v2: Value = serde_json::from_str(&out).unwrap();
    let k2 = v2["time_scales"]["flow"]["permeability_m2"].as_f64().unwrap();
    println!("K on 2 ranks {k2:.9e} ({:.1e} from 1 rank)", rel(k2, k));
    assert!(rel(k2, k) < K_TOL, "2 ranks {k2} vs 1 rank {k}");
}

/// A random placement of 200 grains of 0.2 mm in a 1.6 x 1.6 x 2.4 mm box, then `rest`.
fn random_case(dir: &std::path::Path, name: &str, max_steps: u64, rest: &str) -> std::path::PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let text = format!(
        "[run]\nname = \"{name}\"\nmax_steps = {max_steps}\nseed = 5\n[grains]\ncount = 200\ndiameter = 2e-4\ndensity = 1200.0\n\
         young_modulus = 20e3\npoisson_ratio = 0.3\n[box]\nsize = [1.6e-3, 1.6e-3, 2.4e-3]\n[dem]\ngravity = [0.0, 0.0, 0.0]\n\
         [output]\nfinal_packing = false\n{rest}\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_swelling_bed_has_all_three_times_and_its_regimes() {
    let dir = tempfile::tempdir().unwrap();
    let k0 = 2.5;
    let swell = random_case(dir.path(), "swell", 10, &format!("[swelling]\nk0 = {k0}\n"));
    // The same placement (same seed, grains and box), rigid, in a permeameter.
    let perm = random_case(dir.path(), "perm", 0, &format!("[pores]\n{PERMEAMETER}"));
    let k_run = run_permeameter(&perm, &dir.path().join("perm"));

    let v = info_json(&swell);
    let t = &v["time_scales"];
    let secs = |k: &str| t[k]["seconds"].as_f64().unwrap_or_else(|| panic!("{k}: {}", t[k]));
    let (abs, def, flow) = (secs("tau_abs"), secs("tau_def"), secs("tau_flow"));
    let k = t["flow"]["permeability_m2"].as_f64().unwrap();
    println!("tau_abs {abs:.6e} s, tau_def {def:.6e} s, tau_flow {flow:.6e} s; K info {k:.9e}, run {k_run:.9e}");
    // Eq. 13 with f_w = 1; Eq. 15: (D/2) sqrt(rho/E) = 1e-4 sqrt(1200 / 2e4) = 2.449490e-5 s.
    assert_eq!(t["wetted_fraction"], 1.0);
    assert!(rel(abs, 1.0 / k0) < 1e-15, "{abs}");
    assert!(rel(def, 1e-4 * (1200.0f64 / 20e3).sqrt()) < 1e-15 && (def - 2.449490e-5).abs() < 1e-11, "{def}");
    // Eq. 14: the box's height, the default viscosity 1e-3 Pa s, the placement's own K.
    assert!(rel(k, k_run) < K_TOL, "info K {k} vs the run's {k_run}");
    assert!(rel(flow, 2.4e-3 * 1e-3 / (RHO_G * k_run)) < K_TOL, "{flow}");
    // Eqs. 16-18 and their regimes, from the three times with the factor-10 band.
    let regime = |r: f64, lo: &str, mid: &str, hi: &str| if r < 0.1 { lo.to_string() } else if r > 10.0 { hi.to_string() } else { mid.to_string() };
    let c = t["comparisons"].as_array().unwrap();
    for (i, (r, want)) in [
        (flow / abs, regime(flow / abs, "i", "i-ii", "ii")),
        (def / abs, regime(def / abs, "iii", "iii-iv", "iv")),
        (flow / def, regime(flow / def, "v", "v-vi", "vi")),
    ]
    .into_iter()
    .enumerate()
    {
        assert!(rel(c[i]["ratio"].as_f64().unwrap(), r) < 1e-12, "{}: {r}", c[i]);
        assert_eq!(c[i]["regime"].as_str().unwrap(), want, "{}", c[i]);
    }
    // Contacts relax 1e4 times faster than the grains swell: an expanding packing.
    assert_eq!(c[1]["regime"], "iii");
    assert!(t["fig5"].as_str().unwrap().starts_with("expanding packing (iii)"), "{}", t["fig5"]);
}

#[test]
fn without_its_packing_file_info_says_why_tau_flow_is_unknown() {
    let dir = tempfile::tempdir().unwrap();
    let case = common::rigid_case(dir.path(), "lost", &dir.path().join("missing.txt"), "", PERMEAMETER);
    let (ok, out, err) = common::run_bin(&["info", case.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("critical time step") && out.contains("tau_flow                unknown"), "{out}");
    assert!(err.contains("tau_flow not computed") && err.contains("missing.txt"), "{err}");
    let v = info_json(&case);
    let t = &v["time_scales"]["tau_flow"];
    assert_eq!((&t["seconds"], &t["infinite"]), (&Value::Null, &Value::Bool(false)), "{t}");
    assert_eq!(v["time_scales"]["comparisons"][0]["relation"], "undefined");
}
