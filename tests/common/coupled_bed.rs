//! The small coupled swelling bed of the tests (`swelling.wetting = "pores"`): 252 equal grains on
//! a jittered lattice, nearly touching, in their box; its case file, and the checks every coupled
//! run must pass.

use rand::{Rng, SeedableRng};

pub fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

pub fn series(h5: &std::path::Path, name: &str) -> Vec<f64> {
    let f = hdf5::File::open(h5).unwrap();
    f.dataset(&format!("coupled_series/{name}")).unwrap().read_raw::<f64>().unwrap()
}

pub const R0: f64 = 1e-4;

/// A jittered cubic lattice of equal grains, 6 x 6 x 7, nearly touching, in its box.
pub fn bed(path: &std::path::Path) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let a = 2.04 * R0;
    let (nx, ny, nz) = (6, 6, 7);
    let mut text = format!("# box 0 0 0 {} {} {}\n", nx as f64 * a, ny as f64 * a, nz as f64 * a);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let c = [i, j, k].map(|n| (n as f64 + 0.5) * a + rng.gen_range(-0.015..0.015) * R0);
                text.push_str(&format!("{:.9e} {:.9e} {:.9e} {R0:e}\n", c[0], c[1], c[2]));
            }
        }
    }
    std::fs::write(path, text).unwrap();
}

pub fn case(dir: &std::path::Path, name: &str, max_steps: u64, k0: f64, end_time: f64) -> std::path::PathBuf {
    let pk = dir.join("bed.txt");
    bed(&pk);
    // The moving bed's pressure systems are stiffer (units squeezed between moving grains): the
    // Newton corrections are solved to 1e-8 (water is conserved by the flux form at any tolerance).
    let tol = if max_steps > 0 { 1e-8 } else { 1e-10 };
    let top = if max_steps > 0 { "{ mode = \"servo\", stress = 10.0 }" } else { "{ mode = \"fixed\" }" };
    let walls: String = ["x_min", "x_max", "y_min", "y_max", "z_min"].iter().map(|w| format!("{w} = {{ mode = \"fixed\" }}\n")).collect();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "[run]\nname = \"{name}\"\nmax_steps = {max_steps}\nend_time = {end_time}\n[grains]\ncount = 252\ndiameter = {}\n\
             density = 1000.0\nyoung_modulus = 10e3\npoisson_ratio = 0.3\nfriction_deg = 5.5\n[box.walls]\n{walls}z_max = {top}\n\
             [dem]\ntime_step_safety = 0.2\ngravity = [0.0, 0.0, 0.0]\ndamping = {{ model = \"local\", fraction = 0.3 }}\n\
             [protocol]\ninitial = {{ kind = \"file\", path = \"{}\" }}\n[output]\ntimeseries_every = 1\nfinal_packing = false\n\
             [pores]\nsurface_tension = 0.0728\n[flow]\nmodel = \"dynamic\"\nwalls.z_max = {{ kind = \"air\", pressure = 0.0 }}\n\
             initial_pc = 2500.0\nsolver = {{ tolerance = {tol:e} }}\n[flow.dynamic]\nmax_saturation_change = 0.05\n\
             [swelling]\nk0 = {k0}\nmax_radius_ratio = 3.6\nwetting = \"pores\"\nmax_dem_substeps = 50\n",
            2.0 * R0,
            pk.display()
        ),
    )
    .unwrap();
    path
}

pub fn run(case: &std::path::Path, out: &std::path::Path) {
    let (ok, _, err) = super::run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
}

pub fn check_balances(s: &serde_json::Value) {
    let wb = s["water_balance_error"].as_f64().unwrap();
    assert!(wb <= 1e-8, "water balance {wb}");
    let gb = s["grain_water_balance_error"].as_f64().unwrap();
    assert!(gb <= 1e-10, "pores' against grains' water {gb}");
    let (lo, hi) = (s["min_saturation"].as_f64().unwrap(), s["max_saturation"].as_f64().unwrap());
    assert!((0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi), "saturation range [{lo}, {hi}]");
    // The truncation by cause adds up to the truncation booked (removed minus added).
    let net = s["truncated_removed_m3"].as_f64().unwrap() - s["truncated_added_m3"].as_f64().unwrap();
    let by: f64 = s["truncated_by_cause_m3"].as_object().unwrap().values().map(|v| v.as_f64().unwrap()).sum();
    let scale = s["initial_water_m3"].as_f64().unwrap();
    assert!((by - net).abs() <= 1e-12 * scale, "truncation by cause {by} against {net}");
    // Every rejected step has its cause.
    let rej: u64 = s["rejected_flow_steps_by_cause"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(rej, s["rejected_flow_steps"].as_u64().unwrap());
}

