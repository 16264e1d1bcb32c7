//! Stiff and extreme scenes (issue 13), small versions of `cases/stress/` on the 252-grain coupled
//! bed of the tests, each a variation of the moving Table 1 scene: k0 = 100 1/s, E = 1 kPa and
//! E = 1 MPa, a thousand times slower flow (viscosity for narrow throats), an initial suction of
//! 1e5 Pa, a top whose units start below every entry pressure (no air enters at first).
//!
//! Expected: each runs to its end with the water balance within 1e-8, no non-finite figure and
//! every saturation in [0, 1]; or it stops with an error that names its cause, with
//! `summary.json` saying so (`end = "error"`). Either way `summary.json` has `water_balance_error`,
//! `min_saturation`, `max_saturation` and `end`.

mod common;

use common::coupled_bed::{case, check_balances, summary};

/// Runs the moving bed with the text replacements `edits` applied to its case file; returns the
/// summary and whether the run succeeded.
fn scene(name: &str, k0: f64, edits: &[(&str, &str)]) -> (serde_json::Value, bool, String) {
    scene_on(name, k0, edits, |_| {})
}

/// [`scene`] with the bed file changed by `bed` (given its path) first.
fn scene_on(name: &str, k0: f64, edits: &[(&str, &str)], bed: impl Fn(&std::path::Path)) -> (serde_json::Value, bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), name, 1_000_000, k0, 0.002);
    bed(&dir.path().join("bed.txt"));
    let mut text = std::fs::read_to_string(&c).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: `{from}` not in the case");
        text = text.replace(from, to);
    }
    std::fs::write(&c, text).unwrap();
    let o = dir.path().join("out");
    let (ok, _, err) = common::run_bin(&[c.to_str().unwrap(), "--out", o.to_str().unwrap()]);
    assert!(o.join("summary.json").exists(), "{name}: no summary.json; the run said: {err}");
    let s = summary(&o);
    for k in ["water_balance_error", "min_saturation", "max_saturation", "end"] {
        assert!(!s[k].is_null(), "{name}: summary key {k}: {s}");
    }
    if ok {
        check_balances(&s);
        for k in ["final_absorption_ratio", "final_saturation", "bed_height_final_m", "kinetic_energy_j"] {
            assert!(s[k].as_f64().is_some_and(f64::is_finite), "{name}: {k} = {}", s[k]);
        }
    } else {
        assert_eq!(s["end"], "error", "{name}: {err}");
        assert!(s["water_balance_error"].as_f64().unwrap() <= 1e-8, "{name}");
        let (lo, hi) = (s["min_saturation"].as_f64().unwrap(), s["max_saturation"].as_f64().unwrap());
        assert!((0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi), "{name}: saturation range [{lo}, {hi}]");
    }
    println!(
        "{name}: {} ({}), absorption {} g/g, Sw {}, water balance {}, intervals {}, flow steps {}",
        s["end"],
        s["end_cause"].as_str().or(s["error"].as_str()).unwrap_or(""),
        s["final_absorption_ratio"],
        s["final_saturation"],
        s["water_balance_error"],
        s["coupled_intervals"],
        s["flow_steps"]
    );
    // STRESS_KEEP=1 keeps the scene's folder to look into.
    if std::env::var_os("STRESS_KEEP").is_some() {
        #[allow(deprecated)]
        let kept = dir.into_path();
        println!("{name}: kept in {}", kept.display());
    }
    (s, ok, err)
}

#[test]
fn fast_swelling_k0_100() {
    let (s, ok, err) = scene("k0-100", 100.0, &[]);
    assert!(ok, "{err}");
    assert!(s["final_absorption_ratio"].as_f64().unwrap() > 0.0);
}

#[test]
fn soft_grains_1_kpa() {
    // The top at 5 Pa: 10 Pa would press these grains into it beyond Hertz's range (refused).
    let (_, ok, err) = scene("soft", 5.0, &[("young_modulus = 10e3", "young_modulus = 1e3"), ("stress = 10.0", "stress = 5.0")]);
    assert!(ok, "{err}");
}

#[test]
fn stiff_grains_1_mpa() {
    let (_, ok, err) = scene("stiff", 5.0, &[("young_modulus = 10e3", "young_modulus = 1e6")]);
    assert!(ok, "{err}");
}

#[test]
fn a_thousand_times_slower_flow() {
    let (_, ok, err) = scene("narrow", 5.0, &[("[flow]\n", "[flow]\nviscosity = 1.0\n")]);
    assert!(ok, "{err}");
}

#[test]
fn an_initial_suction_of_1e5_pa() {
    let (s, ok, err) = scene("suction", 5.0, &[("initial_pc = 2500.0", "initial_pc = 1e5")]);
    assert!(ok, "{err}");
    // The top drains at once at that suction.
    assert!(s["final_saturation"].as_f64().unwrap() < 1.0);
}

#[test]
fn a_top_below_every_entry_pressure() {
    let (s, ok, err) = scene("no-air", 5.0, &[("initial_pc = 2500.0", "initial_pc = 10.0")]);
    assert!(ok, "{err}");
    // The grains' uptake raises the suction until air enters.
    assert!(s["invasions"].as_u64().unwrap() > 0, "air came in: {}", s["invasions"]);
}

/// A water reservoir below the bed, at -500 Pa: water enough for the grains to grow beyond what
/// their pores held. Index of `z_min` in `water_out_m3` (x_min, x_max, y_min, y_max, z_min, z_max).
const RESERVOIR: (&str, &str) = ("[flow]\n", "[flow]\nwalls.z_min = { kind = \"water\", pressure = -500.0 }\n");
const Z_MIN: usize = 4;

#[test]
fn growth_towards_r_max_from_a_water_reservoir() {
    let (s, ok, err) = scene("r-max", 100.0, &[RESERVOIR, ("end_time = 0.002", "end_time = 0.004")]);
    assert!(ok, "{err}");
    let came_in = -s["water_out_m3"][Z_MIN].as_f64().unwrap();
    let (absorbed, initial) = (s["absorbed_water_m3"].as_f64().unwrap(), s["initial_water_m3"].as_f64().unwrap());
    println!("came in {came_in:e} m^3, absorbed {absorbed:e}, initial pore water {initial:e}, R/R0 {}", s["final_mean_radius_ratio"]);
    assert!(came_in > 0.0 && absorbed > initial, "the grains took more than their pores held");
}

#[test]
fn a_rigid_bed_closes_its_pores_from_a_water_reservoir() {
    // Rigid grains growing in place from a reservoir close the pores until three grains share a
    // point: pairwise lenses then no longer give the solid volume, and the run stops on the
    // geometry's cross-check, naming three such grains (docs/accuracy.md).
    let (s, ok, err) = scene("closing", 100.0, &[RESERVOIR, ("max_steps = 1000000", "max_steps = 0"), ("end_time = 0.002", "end_time = 0.05")]);
    assert!(!ok, "the pores closed with no triple overlap: {}", s["porosity_final"]);
    let e = s["error"].as_str().unwrap();
    assert!(e.contains("cross-check") && e.contains("have a common point"), "{e}");
    assert!(err.contains("have a common point"), "{err}");
}

/// Rewrites the bed file `bed` with its grains (centre, radius) changed by `grains`.
fn edit_bed(bed: &std::path::Path, grains: impl Fn(&mut Vec<[f64; 4]>)) {
    let text = std::fs::read_to_string(bed).unwrap();
    let (head, body) = text.split_once('\n').unwrap();
    let mut g: Vec<[f64; 4]> = body
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect();
    grains(&mut g);
    let lines: String = g.iter().map(|p| format!("{:.9e} {:.9e} {:.9e} {:e}\n", p[0], p[1], p[2], p[3])).collect();
    std::fs::write(bed, format!("{head}\n{lines}")).unwrap();
}

/// Grain 0 crosses the bottom wall by 0.3 of its radius and grain 5 (the last of the first row)
/// touches the wall x_max.
fn into_walls(bed: &std::path::Path) {
    edit_bed(bed, |g| {
        g[0][2] = 0.7 * g[0][3];
        g[5][0] = 6.0 * 2.04 * common::coupled_bed::R0 - g[5][3];
    });
}

#[test]
fn grains_touching_and_crossing_walls() {
    // The moving bed: the walls push the crossing grain back in.
    let (s, ok, err) = scene_on("walls", 5.0, &[], into_walls);
    assert!(ok, "{err}");
    assert!(s["final_absorption_ratio"].as_f64().unwrap() > 0.0);
    // The rigid bed keeps it there: its cap beyond the wall is no solid of the box.
    let (_, ok, err) = scene_on("walls-rigid", 5.0, &[("max_steps = 1000000", "max_steps = 0")], into_walls);
    assert!(ok, "{err}");
    // Beyond half its radius a grain is refused, with the line and the wall named.
    let (ok, err) = refused(|g| g[0][2] = 0.4 * g[0][3]);
    assert!(!ok && err.contains("crosses wall z_min") && err.contains("at most half its radius"), "{err}");
}

/// Runs the moving bed with `grains` applied; (success, stderr) for a case refused before the run.
fn refused(grains: impl Fn(&mut Vec<[f64; 4]>)) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "refused", 1_000_000, 5.0, 0.002);
    edit_bed(&dir.path().join("bed.txt"), grains);
    let o = dir.path().join("out");
    let (ok, _, err) = common::run_bin(&[c.to_str().unwrap(), "--out", o.to_str().unwrap()]);
    (ok, err)
}

#[test]
fn a_polydisperse_bed_radii_1_to_4() {
    // A dry packing of 150 grains with diameters d (1 +- 0.6), the largest four times the
    // smallest, by the protocol of cases/dry-packing.toml; then the moving scene on it.
    let dir = tempfile::tempdir().unwrap();
    let pack_dir = dir.path().join("pack");
    let d = 2.0 * common::coupled_bed::R0;
    let side = 1.6e-3;
    let servo: String = ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"].iter().map(|w| format!("{w} = {{ mode = \"servo\", stress = 10.0 }}\n")).collect();
    let pack = dir.path().join("pack.toml");
    std::fs::write(
        &pack,
        format!(
            "[run]\nname = \"pack\"\nseed = 4\nmax_steps = 400000\n[grains]\ncount = 150\ndiameter = {d:e}\ndiameter_spread = 0.6\ndensity = 1000.0\n\
             young_modulus = 10e3\npoisson_ratio = 0.3\nfriction_deg = 5.5\n[box]\nsize = [{side}, {side}, {side}]\nwall_friction_deg = 0.0\n\
             [box.walls]\n{servo}[dem]\ntime_step_safety = 0.2\ngravity = [0.0, 0.0, 0.0]\ndamping = {{ model = \"local\", fraction = 0.3 }}\n\
             [protocol]\ninitial = {{ kind = \"random\" }}\n[protocol.procedure]\nkind = \"compaction\"\nstress_tolerance = 0.01\n\
             unbalanced_tolerance = 0.01\ntarget_porosity = 0.38\ncheck_interval = 100\nservo_gain = 0.5\nmax_wall_speed = 0.02\n\
             [output]\ndir = \"{}\"\nfinal_packing = true\n",
            pack_dir.display()
        ),
    )
    .unwrap();
    let (ok, _, err) = common::run_bin(&[pack.to_str().unwrap()]);
    assert!(ok, "{err}");
    let packing = pack_dir.join("packing.txt");
    let radii: Vec<f64> = std::fs::read_to_string(&packing).unwrap().lines().filter(|l| !l.starts_with('#')).map(|l| l.split_whitespace().nth(3).unwrap().parse().unwrap()).collect();
    let (lo, hi) = radii.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
    println!("polydisperse packing: {} grains, radii {lo:e} to {hi:e} ({:.2}:1)", radii.len(), hi / lo);
    assert!(hi / lo > 2.5, "a spread of radii: {}", hi / lo);
    // The moving scene on it, on 1 and on 2 ranks.
    let c = case(dir.path(), "poly", 1_000_000, 5.0, 0.002);
    std::fs::write(&c, std::fs::read_to_string(&c).unwrap().replace("count = 252", "count = 150")).unwrap();
    std::fs::copy(&packing, dir.path().join("bed.txt")).unwrap();
    let one = dir.path().join("one");
    common::coupled_bed::run(&c, &one);
    let s = summary(&one);
    check_balances(&s);
    assert!(s["final_absorption_ratio"].as_f64().unwrap() > 0.0);
    // No grain is hidden: the wall vertices of large grains once hid small grains beside the wall
    // (their weight is now capped, src/pore/cells.rs), and the cross-check stopped the run.
    assert_eq!(s["hidden_grains"], 0);
    let Some((ok, _, err)) = common::mpirun(2, &[c.to_str().unwrap(), "--out", dir.path().join("two").to_str().unwrap()]) else {
        eprintln!("no mpirun: the 2-rank half is skipped");
        return;
    };
    assert!(ok, "{err}");
    let s2 = summary(&dir.path().join("two"));
    check_balances(&s2);
    assert_eq!(s2["hidden_grains"], 0);
    // The same pore network: the first interval's void volume agrees to round-off; the final
    // absorption within 1 %.
    let q = (s["final_absorption_ratio"].as_f64().unwrap(), s2["final_absorption_ratio"].as_f64().unwrap());
    println!("polydisperse bed: final absorption {q:?} g/g on 1 and 2 ranks");
    assert!((q.0 - q.1).abs() <= 0.01 * q.0, "final absorption on 1 and 2 ranks {q:?}");
    let h1 = common::coupled_bed::series(&one.join("poly.h5"), "void_volume");
    let h2 = common::coupled_bed::series(&dir.path().join("two").join("poly.h5"), "void_volume");
    assert!((h1[0] - h2[0]).abs() <= 1e-12 * h1[0], "first void volume {} vs {}", h1[0], h2[0]);
}
