//! The coupled step of Fig. 2: grains that swell from the pore water (`swelling.wetting = "pores"`),
//! through the binary, on a small bed of equal grains.
//!
//! Expected physics:
//! - water: initial = in the pores + truncated + absorbed at every flow step (`water_balance_error`
//!   at most 1e-8, the bound), and the water the pores give up equals the grains' volume
//!   increase to round-off (`grain_water_balance_error`);
//! - the grains grow (absorption ratio > 0), the pore water goes down, air enters from the top
//!   (saturation falls), no saturation leaves [0, 1];
//! - a rigid scene (no DEM) runs the same on 1 and 2 ranks: the absorption-ratio and saturation
//!   curves agree to 1e-8 over the first rows;
//! - a scene with k0 = 0 does no swelling work and ends when nothing changes.

mod common;

use common::coupled_bed::{case, check_balances, run, series, summary};

#[test]
fn a_rigid_bed_swells_from_its_pore_water_with_water_held_on_one_and_two_ranks() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "rigid", 0, 5.0, 0.004);
    let o1 = dir.path().join("one");
    run(&c, &o1);
    let s = summary(&o1);
    check_balances(&s);
    for k in ["water_balance_error", "final_absorption_ratio", "final_saturation", "bed_height_initial_m", "bed_height_final_m", "retriangulations", "physics"]
    {
        assert!(!s[k].is_null(), "summary key {k}");
    }
    let q = s["final_absorption_ratio"].as_f64().unwrap();
    let sw = s["final_saturation"].as_f64().unwrap();
    assert!(q > 0.0, "the grains took water: {q}");
    assert!(sw < 1.0, "air came in: Sw = {sw}");
    // The water the grains hold is the water the pores lost (in the pores + absorbed = initial).
    let initial = s["initial_water_m3"].as_f64().unwrap();
    let absorbed = s["absorbed_by_grains_m3"].as_f64().unwrap();
    assert!(absorbed > 0.0 && absorbed < initial);
    assert!(s["physics"].to_string().contains("swelling from the pore water"));
    let h1 = o1.join("rigid.h5");
    let (q1, s1) = (series(&h1, "absorption_ratio"), series(&h1, "saturation"));
    assert!(q1.windows(2).all(|w| w[1] >= w[0]), "absorption never decreases");
    // The intervals follow the flow's step up as well as down (they once could only shrink).
    let iv = series(&h1, "interval");
    assert!(iv.windows(2).any(|w| w[1] > w[0]), "the intervals never grew: {iv:?}");
    let Some((ok, _, err)) = common::mpirun(2, &[c.to_str().unwrap(), "--out", dir.path().join("two").to_str().unwrap()]) else {
        eprintln!("no mpirun: the 2-rank half is skipped");
        return;
    };
    assert!(ok, "{err}");
    let s2j = summary(&dir.path().join("two"));
    check_balances(&s2j);
    let h2 = dir.path().join("two").join("rigid.h5");
    let (q2, s2) = (series(&h2, "absorption_ratio"), series(&h2, "saturation"));
    let (t1, t2) = (series(&h1, "time"), series(&h2, "time"));
    let steps = series(&h1, "flow_steps");
    // The intervals are powers of two of the DEM step: both runs take the same ones, and the curves
    // agree to 1e-8 over the first 100 flow steps (then a unit that fills at the threshold in one
    // run and not the other, at the solver's round-off, parts them at 1e-6).
    let mut done = 0.0;
    let mut k = 0;
    while k < t1.len().min(t2.len()) && done <= 100.0 {
        assert_eq!(t1[k], t2[k], "row {k}: the same interval on 1 and 2 ranks");
        assert!((q1[k] - q2[k]).abs() <= 1e-8 * q1[k].abs().max(1e-12), "row {k}: absorption {} vs {}", q1[k], q2[k]);
        assert!((s1[k] - s2[k]).abs() <= 1e-8, "row {k}: saturation {} vs {}", s1[k], s2[k]);
        done += steps[k];
        k += 1;
    }
    assert!(done > 100.0, "only {done} flow steps compared");
    // The whole absorption curve within 1 %.
    let qf = (s["final_absorption_ratio"].as_f64().unwrap(), s2j["final_absorption_ratio"].as_f64().unwrap());
    assert!((qf.0 - qf.1).abs() <= 0.01 * qf.0, "final absorption {qf:?}");
}

#[test]
fn a_deforming_bed_swells_moves_and_keeps_its_water() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "moving", 1_000_000, 5.0, 0.002);
    let o = dir.path().join("out");
    run(&c, &o);
    let s = summary(&o);
    check_balances(&s);
    assert!(s["final_absorption_ratio"].as_f64().unwrap() > 0.0);
    assert!(s["stages"].to_string().contains("geometry"), "{}", s["stages"]);
    let t = series(&o.join("moving.h5"), "time");
    assert!(t.last().copied().unwrap() >= 0.002 * (1.0 - 1e-9), "ran to its end time: {t:?}");
}

#[test]
fn without_swelling_nothing_changes_and_the_run_ends() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "still", 0, 0.0, 5.0);
    let o = dir.path().join("out");
    run(&c, &o);
    let s = summary(&o);
    check_balances(&s);
    assert_eq!(s["final_absorption_ratio"].as_f64().unwrap(), 0.0);
    assert!(s["end_cause"].as_str().unwrap().contains("nothing changes"), "{}", s["end_cause"]);
    assert!(s["physics"].to_string().contains("no swelling"));
}

#[test]
fn a_coupled_run_restarts_from_its_checkpoint_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let full = case(dir.path(), "moving", 1_000_000, 5.0, 0.002);
    // Checkpoints by simulated time; the shorter run's last one is before its end.
    let text = std::fs::read_to_string(&full).unwrap() + "[checkpoint]\nsim_interval = 0.0005\nwall_interval_s = 0.0\n";
    std::fs::write(&full, &text).unwrap();
    let half = dir.path().join("half.toml");
    std::fs::write(&half, text.replace("end_time = 0.002", "end_time = 0.0014")).unwrap();
    let Some((ok, _, err)) = common::mpirun(2, &[full.to_str().unwrap(), "--out", dir.path().join("straight").to_str().unwrap()]) else {
        eprintln!("no mpirun: skipped");
        return;
    };
    assert!(ok, "{err}");
    let part = dir.path().join("part");
    let (ok, _, err) = common::mpirun(2, &[half.to_str().unwrap(), "--out", part.to_str().unwrap()]).unwrap();
    assert!(ok, "{err}");
    let ckpt = part.join("checkpoint.h5");
    let keep = dir.path().join("keep.h5");
    std::fs::copy(&ckpt, &keep).unwrap();
    let (ok, _, err) = common::mpirun(2, &[full.to_str().unwrap(), "--out", part.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]).unwrap();
    assert!(ok, "{err}");
    let (s0, s1) = (summary(&dir.path().join("straight")), summary(&part));
    check_balances(&s1);
    assert!(s1["restarted_from"].is_string());
    // The checkpoints' rebuilds are counted as such, in both runs alike.
    assert!(s0["retriangulation_reasons"]["checkpoint"].as_u64().unwrap() >= 2, "{}", s0["retriangulation_reasons"]);
    for k in ["final_absorption_ratio", "final_saturation", "bed_height_initial_m", "bed_height_final_m", "retriangulations", "water_balance_error", "absorbed_by_grains_m3", "coupled_intervals", "flow_steps"] {
        assert_eq!(s0[k], s1[k], "{k} after the restart");
    }
    // The continued series equals the straight run's, row by row, bit for bit.
    let (h0, h1) = (dir.path().join("straight").join("moving.h5"), part.join("moving.h5"));
    for name in ["time", "absorption_ratio", "saturation", "bed_height", "water_volume", "truncated_removed"] {
        assert_eq!(series(&h0, name), series(&h1, name), "coupled_series/{name}");
    }
    // The 2-rank checkpoint continued on 1 rank: the same water books, curves close.
    let other = dir.path().join("other");
    run_restart(&full, &other, &keep);
    let s2 = summary(&other);
    check_balances(&s2);
    let q = (s0["final_absorption_ratio"].as_f64().unwrap(), s2["final_absorption_ratio"].as_f64().unwrap());
    assert!((q.0 - q.1).abs() <= 0.01 * q.0, "final absorption {q:?}");
}

fn run_restart(case: &std::path::Path, out: &std::path::Path, ckpt: &std::path::Path) {
    let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
    assert!(ok, "{err}");
}

#[test]
fn a_run_stopped_by_an_error_says_why_in_its_summary() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "short", 1_000_000, 5.0, 0.002);
    // A step floor at the first step: the first redone step falls below it.
    let text = std::fs::read_to_string(&c).unwrap().replace("[flow.dynamic]\n", "[flow.dynamic]\nmin_time_step = 1e-5\ninitial_time_step = 1e-5\n");
    std::fs::write(&c, text).unwrap();
    let o = dir.path().join("out");
    let (ok, _, err) = common::run_bin(&[c.to_str().unwrap(), "--out", o.to_str().unwrap()]);
    assert!(!ok, "the run stops");
    let s = summary(&o);
    assert_eq!(s["end"], "error");
    let e = s["error"].as_str().unwrap();
    assert!(e.contains("min_time_step") || e.contains("minimum"), "{e}");
    assert!(err.contains(e.lines().next().unwrap()), "the same error on stderr: {err}");
    assert!(s["water_balance_error"].as_f64().unwrap() <= 1e-8);
    let (lo, hi) = (s["min_saturation"].as_f64().unwrap(), s["max_saturation"].as_f64().unwrap());
    assert!((0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi), "saturation range [{lo}, {hi}]");
}
