//! Swelling grains (Eq. 12) through the binary.
//!
//! Expected physics:
//! - a single grain wetted all round (f_w = 1) and touching nothing grows as
//!   R(t) = R_max - (R_max - R0) exp(-k0 t); the stage integrates Eq. 12 exactly over a step, so the
//!   radius follows it to round-off (bound 1e-6, the issue's);
//! - a submerged bed (every grain at f_w = 1) grows uniformly: every grain has the analytic radius,
//!   the water taken in is N 4/3 pi (R^3 - R0^3), the absorption ratio (R/R0)^3 - 1, and the bed
//!   pushes its free top wall up;
//! - the DEM is bit-identical on 1 and 2 ranks and the growth is per grain, so the swelling bed is
//!   too;
//! - in a polydisperse bed (radii 1:4) each grain grows from its own dry radius R0 towards 3.6 R0:
//!   at f_w = 1 all keep one R/R0, so the absorption ratio is (R/R0)^3 - 1 as for equal grains.

mod common;

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn series(h5: &std::path::Path, name: &str) -> Vec<f64> {
    let f = hdf5::File::open(h5).unwrap();
    f.dataset(&format!("swelling_series/{name}")).unwrap().read_raw::<f64>().unwrap()
}

const R0: f64 = 1e-4;
const RATIO: f64 = 3.6;

fn analytic(k0: f64, t: f64) -> f64 {
    RATIO - (RATIO - 1.0) * (-k0 * t).exp()
}

#[test]
fn a_single_wetted_grain_follows_the_analytic_growth() {
    let dir = tempfile::tempdir().unwrap();
    let pk = dir.path().join("one.txt");
    std::fs::write(&pk, format!("# box 0 0 0 0.01 0.01 0.01\n0.005 0.005 0.005 {R0}\n")).unwrap();
    let walls: String = ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"].iter().map(|w| format!("{w} = {{ mode = \"fixed\" }}\n")).collect();
    let k0 = 2.0;
    let case = dir.path().join("one.toml");
    std::fs::write(
        &case,
        format!(
            "[run]\nname = \"one\"\nmax_steps = 40000\n[grains]\ncount = 1\ndiameter = {}\ndensity = 1000.0\nyoung_modulus = 10e3\n\
             poisson_ratio = 0.3\nfriction_deg = 5.5\n[box.walls]\n{walls}[dem]\ntime_step = 5e-5\ngravity = [0.0, 0.0, 0.0]\n\
             [protocol]\ninitial = {{ kind = \"file\", path = \"{}\" }}\n[output]\ntimeseries_every = 2000\nfinal_packing = false\n\
             [swelling]\nk0 = {k0}\nmax_radius_ratio = {RATIO}\nwetting = \"submerged\"\n",
            2.0 * R0,
            pk.display()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let h5 = out.join("one.h5");
    let (t, ratio) = (series(&h5, "time"), series(&h5, "mean_radius_ratio"));
    assert_eq!(t.len(), 21, "a row every 2000 steps and the start");
    let mut worst = 0.0f64;
    for (t, r) in t.iter().zip(&ratio) {
        worst = worst.max((r - analytic(k0, *t)).abs() / analytic(k0, *t));
    }
    println!("single grain: R/R0 at t = {:.1} s: {:.12} (analytic {:.12}); largest relative error {worst:.1e}", t[20], ratio[20], analytic(k0, t[20]));
    assert!(worst < 1e-6, "{worst}");
    // The normalised rate (1/(k0 R0)) dR/dt = (R_max - R)/R0 at f_w = 1.
    let rate = series(&h5, "normalised_swelling_rate");
    assert!((rate[20] - (RATIO - ratio[20])).abs() < 1e-12, "{} vs {}", rate[20], RATIO - ratio[20]);
    let s = summary(&out);
    assert!(s["physics"].as_array().unwrap().iter().any(|p| p.as_str().unwrap().starts_with("swelling (submerged")), "{}", s["physics"]);
    assert!(s["stages"].as_array().unwrap().iter().any(|p| p == "growth"));
}

/// A bed of 120 grains in a 1.6 x 1.6 mm column, sides and bottom fixed, the top a servo wall at
/// 10 Pa, submerged, k0 = 10 1/s for `steps` steps.
fn bed_case(dir: &std::path::Path, steps: u64) -> std::path::PathBuf {
    let case = dir.join("bed.toml");
    std::fs::write(
        &case,
        format!(
            "[run]\nname = \"bed\"\nseed = 5\nmax_steps = {steps}\n[grains]\ncount = 120\ndiameter = {}\ndensity = 1000.0\nyoung_modulus = 10e3\n\
             poisson_ratio = 0.3\nfriction_deg = 5.5\n[box]\nsize = [1.6e-3, 1.6e-3, 4e-3]\n[box.walls]\n\
             x_min = {{ mode = \"fixed\" }}\nx_max = {{ mode = \"fixed\" }}\ny_min = {{ mode = \"fixed\" }}\ny_max = {{ mode = \"fixed\" }}\n\
             z_min = {{ mode = \"fixed\" }}\nz_max = {{ mode = \"servo\", stress = 10.0 }}\n\
             [dem]\ntime_step_safety = 0.2\ngravity = [0.0, 0.0, 0.0]\ndamping = {{ model = \"local\", fraction = 0.3 }}\n\
             [protocol]\ninitial = {{ kind = \"random\" }}\n[output]\ntimeseries_every = 200\nfinal_packing = false\n\
             [swelling]\nk0 = 10.0\nmax_radius_ratio = {RATIO}\n",
            2.0 * R0
        ),
    )
    .unwrap();
    case
}

#[test]
fn a_submerged_bed_swells_uniformly_and_lifts_its_top_on_one_and_two_ranks() {
    let dir = tempfile::tempdir().unwrap();
    let case = bed_case(dir.path(), 3000);
    let out1 = dir.path().join("one");
    let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", out1.to_str().unwrap()]);
    assert!(ok, "{err}");
    let s = summary(&out1);
    let t = s["simulated_time_s"].as_f64().unwrap();
    let ratio = analytic(10.0, t);
    let q = s["final_absorption_ratio"].as_f64().unwrap();
    let water = s["absorbed_water_m3"].as_f64().unwrap();
    let expect_water = 120.0 * 4.0 / 3.0 * std::f64::consts::PI * (R0 * R0 * R0) * (ratio.powi(3) - 1.0);
    let (h0, h1) = (s["bed_height_initial_m"].as_f64().unwrap(), s["bed_height_final_m"].as_f64().unwrap());
    println!(
        "submerged bed: t = {t:.4} s, R/R0 = {:.6} (analytic {ratio:.6}), Q = {q:.4} g/g, water {water:.4e} m^3 (expected {expect_water:.4e}), bed {h0:.4e} -> {h1:.4e} m",
        s["final_mean_radius_ratio"]
    );
    assert!((s["final_mean_radius_ratio"].as_f64().unwrap() - ratio).abs() < 1e-9 * ratio);
    assert!((q - (ratio.powi(3) - 1.0)).abs() < 1e-9 * q);
    assert!((water - expect_water).abs() < 1e-9 * expect_water, "{water} vs {expect_water}");
    // The loose random bed first settles under the servo top; then the grains' volume grows
    // (R/R0)^3-fold in a column fixed at the sides, and the bed rises (measured: from 3.18 to 4.27 mm).
    let heights = series(&out1.join("bed.h5"), "bed_height");
    let lowest = heights.iter().copied().fold(f64::INFINITY, f64::min);
    println!("bed height: start {h0:.4e} m, lowest {lowest:.4e} m, end {h1:.4e} m");
    assert!(h1 > 1.25 * lowest && lowest < h0, "bed height {h0} -> lowest {lowest} -> {h1}");
    assert!(s["kinetic_energy_j"].as_f64().unwrap().is_finite());
    // Two ranks: the same state.
    let out2 = dir.path().join("two");
    let Some((ok, _, err)) = common::mpirun(2, &[case.to_str().unwrap(), "--out", out2.to_str().unwrap()]) else {
        eprintln!("mpirun not found: skipped");
        return;
    };
    assert!(ok, "{err}");
    let s2 = summary(&out2);
    for key in ["final_absorption_ratio", "bed_height_final_m", "absorbed_water_m3", "porosity", "kinetic_energy_j"] {
        assert_eq!(s[key], s2[key], "{key}: 1 rank {} vs 2 ranks {}", s[key], s2[key]);
    }
}

#[test]
fn swelling_input_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let case = bed_case(dir.path(), 10);
    let text = std::fs::read_to_string(&case).unwrap();
    for (from, to, key) in [
        ("k0 = 10.0", "k0 = -1.0", "swelling.k0"),
        ("max_radius_ratio = 3.6", "max_radius_ratio = 1.0", "swelling.max_radius_ratio"),
        ("max_steps = 10", "max_steps = 0", "run.max_steps"),
        ("k0 = 10.0", "k0 = 10.0\nbogus = 1", "bogus"),
    ] {
        assert!(text.contains(from), "{from}");
        let bad = dir.path().join("bad.toml");
        std::fs::write(&bad, text.replace(from, to)).unwrap();
        let (ok, _, err) = common::run_bin(&["check", bad.to_str().unwrap()]);
        assert!(!ok && err.contains(key), "{to}: {err}");
    }
}

#[test]
fn a_polydisperse_bed_grows_each_grain_from_its_own_dry_radius() {
    let dir = tempfile::tempdir().unwrap();
    let case = bed_case(dir.path(), 1500);
    // Diameters d (1 +- 0.6): the largest dry grain four times the smallest.
    let text = std::fs::read_to_string(&case).unwrap().replace("diameter = 0.0002\n", "diameter = 0.0002\ndiameter_spread = 0.6\n");
    std::fs::write(&case, text).unwrap();
    let out = dir.path().join("out");
    let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let s = summary(&out);
    let ratio = analytic(10.0, s["simulated_time_s"].as_f64().unwrap());
    let (r, q) = (s["final_mean_radius_ratio"].as_f64().unwrap(), s["final_absorption_ratio"].as_f64().unwrap());
    println!("polydisperse bed: R/R0 = {r:.9} (analytic {ratio:.9}), Q = {q:.6} g/g");
    assert!((r - ratio).abs() < 1e-9 * ratio, "{r} vs {ratio}");
    assert!((q - (ratio.powi(3) - 1.0)).abs() < 1e-9 * q, "{q}");
}
