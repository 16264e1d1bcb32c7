//! Two-phase drainage of small random packings through the binary (1 and 2 ranks).
//!
//! Expected physics and numerics:
//! - water is conserved to round-off in every run (initial = in pores + out + truncated);
//! - the dynamic model gives the same saturation history on 1 and 2 ranks: the ranks' pressures
//!   differ by the solver's round-off only (1e-10), the entry test has a margin of 1 % that keeps
//!   every decision clear of it, so the events are the same and Sw(t) agrees to 1e-8;
//! - a restart from a checkpoint continues the run exactly (same rank count: bit for bit);
//! - a dynamic drainage whose suction rises slowly stays close to capillary equilibrium, so its
//!   Sw(pc) follows the quasi-static curve without trapping (in the dynamic model trapped water
//!   drains through the films);
//! - the reference code's time-step rule and the accuracy-controlled default give the same Sw(t).

mod common;

use common::{packing, write_packing};

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn series(h5: &std::path::Path, name: &str) -> Vec<f64> {
    let f = hdf5::File::open(h5).unwrap();
    f.dataset(&format!("flow_series/{name}")).unwrap().read_raw::<f64>().unwrap()
}

fn curve(h5: &std::path::Path, name: &str) -> Vec<f64> {
    let f = hdf5::File::open(h5).unwrap();
    f.dataset(&format!("flow_curve/{name}")).unwrap().read_raw::<f64>().unwrap()
}

/// A drainage case on a 300-grain packing: air at the top, water at the bottom (`water`), two-phase
/// `model` with the extra flow keys `flow`.
fn case(dir: &std::path::Path, name: &str, model: &str, water: &str, flow: &str, run: &str) -> std::path::PathBuf {
    let pk = dir.join("packing.txt");
    if !pk.exists() {
        write_packing(&pk, &packing(300, 17));
    }
    let text = std::fs::read_to_string(common::rigid_case(
        dir,
        name,
        &pk,
        "halo_diameters = 3",
        &format!(
            "[flow]\nmodel = \"{model}\"\nwalls.z_max = {{ kind = \"air\", pressure = 0.0 }}\nwalls.z_min = {{ kind = \"water\", {water} }}\n\
             initial_pc = 2500.0\nsolver = {{ tolerance = 1e-10 }}\n{flow}\n"
        ),
    ))
    .unwrap();
    let text = text.replace("[run]\n", &format!("[run]\n{run}\n"));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn run(case: &std::path::Path, out: &std::path::Path) {
    let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
}

#[test]
fn dynamic_drainage_agrees_on_one_and_two_ranks_and_restarts_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "dyn", "dynamic", "pressure = -4000.0", "[flow.dynamic]\nmax_steps = 400", "end_time = 1.0");
    // Checkpoints every 200 steps (each starts a new AMG setup of the flow's solves).
    std::fs::write(&c, std::fs::read_to_string(&c).unwrap() + "[checkpoint]\nevery_steps = 200\n").unwrap();
    let (o1, o2) = (dir.path().join("one"), dir.path().join("two"));
    run(&c, &o1);
    let s1 = summary(&o1);
    println!(
        "1 rank: {} flow steps, Sw {}, {} invasions, water balance {}, water in the cells against the units {}, cross-checks {}",
        s1["flow_steps"], s1["final_saturation"], s1["invasions"], s1["water_balance_error"], s1["water_in_cells_max_difference"], s1["cross_check_max_difference"]
    );
    assert!(s1["water_balance_error"].as_f64().unwrap() < 1e-10);
    // The run stops beyond 1e-9 (docs/method.md §9.7, §6.9); the figures sit at round-off.
    assert!(s1["water_in_cells_max_difference"].as_f64().unwrap() < 1e-12);
    assert!(s1["cross_check_max_difference"].as_f64().unwrap() < 1e-13);
    let (smin, smax) = (s1["min_saturation"].as_f64().unwrap(), s1["max_saturation"].as_f64().unwrap());
    assert!(smin >= 0.0 && smax <= 1.0, "saturations in [0, 1]: {smin} {smax}");
    assert!(s1["invasions"].as_u64().unwrap() > 10, "the air must advance");
    let Some((ok, _, err)) = common::mpirun(2, &[c.to_str().unwrap(), "--out", o2.to_str().unwrap()]) else {
        eprintln!("mpirun not found: skipped");
        return;
    };
    assert!(ok, "{err}");
    let s2 = summary(&o2);
    assert_eq!(s2["ranks"], 2);
    assert_eq!(s1["invasions"], s2["invasions"], "the same events on 1 and 2 ranks");
    assert_eq!(s1["flow_steps"], s2["flow_steps"]);
    let (t1, t2) = (series(&o1.join("dyn.h5"), "time"), series(&o2.join("dyn.h5"), "time"));
    let (w1, w2) = (series(&o1.join("dyn.h5"), "saturation"), series(&o2.join("dyn.h5"), "saturation"));
    assert_eq!(t1.len(), t2.len());
    let dt = t1.iter().zip(&t2).map(|(a, b)| (a - b).abs() / a.abs().max(1e-30)).fold(0.0, f64::max);
    let dw = w1.iter().zip(&w2).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    println!("1 vs 2 ranks: {} rows, largest relative time difference {dt:.1e}, largest Sw difference {dw:.1e}", t1.len());
    assert!(dw < 1e-8 && dt < 1e-6, "Sw(t) differs by {dw:e} (times by {dt:e})");
    assert!(s2["water_balance_error"].as_f64().unwrap() < 1e-10);
    assert!(s2["water_in_cells_max_difference"].as_f64().unwrap() < 1e-12);

    // Restart: a run stopped by its step cap at 200 steps with a checkpoint there, continued to
    // 400, gives the straight run's series bit for bit.
    let straight = std::fs::read_to_string(&c).unwrap();
    let text = straight.replace("max_steps = 400", "max_steps = 200");
    let c2 = dir.path().join("dyn-200.toml");
    std::fs::write(&c2, text).unwrap();
    let o3 = dir.path().join("restart");
    run(&c2, &o3);
    let ckpt = o3.join("checkpoint.h5");
    assert!(ckpt.exists(), "a checkpoint at step 200");
    let (ok, _, err) = common::run_bin(&[c.to_str().unwrap(), "--out", o3.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (t3, w3) = (series(&o3.join("dyn.h5"), "time"), series(&o3.join("dyn.h5"), "saturation"));
    assert_eq!(t3.len(), t1.len(), "the restarted file holds every row once");
    assert!(t3.iter().zip(&t1).all(|(a, b)| a.to_bits() == b.to_bits()) && w3.iter().zip(&w1).all(|(a, b)| a.to_bits() == b.to_bits()), "restart = straight run");
    assert_eq!(summary(&o3)["water_balance_error"], s1["water_balance_error"]);
    assert_eq!(summary(&o3)["water_in_cells_max_difference"], s1["water_in_cells_max_difference"]);
}

#[test]
fn slow_dynamic_drainage_follows_the_quasi_static_curve() {
    let dir = tempfile::tempdir().unwrap();
    let qs = case(dir.path(), "qs", "quasi_static", "pressure = 0.0", "quasi_static = { steps = \"events\", trapping = false }", "");
    let oq = dir.path().join("qs");
    run(&qs, &oq);
    let (pcq, swq) = (curve(&oq.join("qs.h5"), "pc"), curve(&oq.join("qs.h5"), "saturation"));
    let sq = summary(&oq);
    println!(
        "quasi-static: {} points, pc(Sw = 0.5) = {:.1} Pa, residual {:.3}, water in the cells against the units {}",
        pcq.len(),
        sq["pc_at_sw_half_pa"],
        sq["residual_saturation"],
        sq["water_in_cells_max_difference"]
    );
    assert!(sq["water_in_cells_max_difference"].as_f64().unwrap() < 1e-12);
    // The bottom suction rises from 1250 Pa (just above the lowest entry at the top) to 4000 Pa
    // over 10 s, run for 6 s (to 2900 Pa): much slower than the drainage of a unit (milliseconds),
    // so the state stays near equilibrium.
    let dy = case(dir.path(), "dy", "dynamic", "table = [[0.0, -1250.0], [10.0, -4000.0]]", "[flow.dynamic]\nsteady_rate = 1e-12", "end_time = 6.0");
    let text = std::fs::read_to_string(&dy).unwrap().replace("initial_pc = 2500.0", "initial_pc = 1250.0");
    std::fs::write(&dy, text).unwrap();
    let od = dir.path().join("dy");
    run(&dy, &od);
    let h5 = od.join("dy.h5");
    let (t, sw) = (series(&h5, "time"), series(&h5, "saturation"));
    let pc = |t: f64| 1250.0 + (4000.0 - 1250.0) * t / 10.0;
    // The suction at which each model first reaches Sw <= level: the curves are flat in pc over
    // much of Sw (a small suction step drains many units), so pc at a given Sw is the
    // well-conditioned comparison.
    let first = |pairs: Vec<(f64, f64)>, level: f64| pairs.into_iter().find(|&(_, w)| w <= level).map(|(p, _)| p);
    let mut worst = 0.0f64;
    for level in [0.9, 0.8, 0.6, 0.5, 0.4, 0.3] {
        let pq = first(pcq.iter().copied().zip(swq.iter().copied()).collect(), level).expect("the quasi-static curve reaches it");
        let pd = first(t.iter().map(|&x| pc(x)).zip(sw.iter().copied()).collect(), level).expect("the dynamic run reaches it");
        println!("Sw {level}: quasi-static pc {pq:.0} Pa, slow dynamic {pd:.0} Pa");
        worst = worst.max((pd - pq).abs() / pq);
    }
    println!("slow dynamic drainage ({} rows): largest relative pc difference at equal Sw {worst:.3}", t.len());
    // The dynamic front lags the rising suction by the viscous pressure drop of the water still
    // draining (measured 1-2 %); 5 % still fails a model that drains at the wrong pc.
    assert!(worst < 0.05, "{worst}");
    assert!(summary(&od)["water_balance_error"].as_f64().unwrap() < 1e-10);
}

#[test]
fn reference_time_step_and_the_default_give_the_same_history() {
    let dir = tempfile::tempdir().unwrap();
    let acc = case(dir.path(), "acc", "dynamic", "pressure = -4000.0", "[flow.dynamic]\nmax_saturation_change = 0.02", "end_time = 2e-3");
    let rf = case(dir.path(), "ref", "dynamic", "pressure = -4000.0", "[flow.dynamic]\ntime_step = \"reference\"\nmax_time_step = 1e-4", "end_time = 2e-3");
    let (oa, or) = (dir.path().join("acc"), dir.path().join("ref"));
    run(&acc, &oa);
    run(&rf, &or);
    let (ta, wa) = (series(&oa.join("acc.h5"), "time"), series(&oa.join("acc.h5"), "saturation"));
    let (tr, wr) = (series(&or.join("ref.h5"), "time"), series(&or.join("ref.h5"), "saturation"));
    let at = |t: &[f64], w: &[f64], x: f64| {
        let k = t.partition_point(|&y| y < x).min(t.len() - 1);
        if k == 0 {
            return w[0];
        }
        w[k - 1] + (w[k] - w[k - 1]) * (x - t[k - 1]) / (t[k] - t[k - 1])
    };
    let mut worst = 0.0f64;
    for i in 1..=20 {
        let x = 2e-3 * i as f64 / 20.0;
        worst = worst.max((at(&ta, &wa, x) - at(&tr, &wr, x)).abs());
    }
    let (sa, sr) = (summary(&oa), summary(&or));
    println!("accuracy {} steps vs reference {} steps; largest |Sw_acc - Sw_ref| = {worst:.4}", sa["flow_steps"], sr["flow_steps"]);
    // Both resolve the same drainage; they differ by the time discretisation of each (first order,
    // measured 1e-2): 0.03.
    assert!(worst < 0.03, "{worst}");
}

#[test]
fn bad_two_phase_input_is_refused_with_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let check = |flow: &str, expect: &[&str]| {
        let c = case(dir.path(), "bad", "dynamic", "pressure = -4000.0", flow, "");
        let (ok, _, err) = common::run_bin(&["check", c.to_str().unwrap()]);
        assert!(!ok, "accepted: {flow}");
        for e in expect {
            assert!(err.contains(e), "`{flow}`: {err}");
        }
    };
    check("[flow.dynamic]\nresidual_saturation = -0.1", &["flow.dynamic.residual_saturation", "(0, 0.5)"]);
    check("[flow.dynamic]\nmax_saturation_change = 0.0", &["flow.dynamic.max_saturation_change"]);
    let c = case(dir.path(), "bad", "dynamic", "pressure = -4000.0", "", "");
    let text = std::fs::read_to_string(&c).unwrap().replace("initial_pc = 2500.0", "initial_pc = -5.0");
    std::fs::write(&c, text).unwrap();
    let (ok, _, err) = common::run_bin(&["check", c.to_str().unwrap()]);
    assert!(!ok && err.contains("flow.initial_pc"), "{err}");
    check("walls.x_min = { kind = \"water\" }", &["flow.walls.x_min", "pressure"]);
    check("walls.x_min = { kind = \"water\", table = [[1.0, 0.0], [0.5, 1.0]] }", &["flow.walls.x_min.table", "increase"]);
    check("walls.x_min = { kind = \"air\", pressure = 10.0 }", &["flow.walls", "one pressure"]);
    // A unit touching a water and an air reservoir is refused with its id when the run starts.
    let c = case(dir.path(), "meet", "dynamic", "pressure = -4000.0", "walls.x_min = { kind = \"water\", pressure = 0.0 }", "");
    let (ok, _, err) = common::run_bin(&[c.to_str().unwrap(), "--out", dir.path().join("meet").to_str().unwrap()]);
    assert!(!ok && err.contains("touches both a water reservoir") && err.contains("x_min"), "{err}");
    // An initial capillary pressure below every threshold at the top is refused with the lowest.
    let c = case(dir.path(), "low", "dynamic", "pressure = -4000.0", "", "");
    let text = std::fs::read_to_string(&c).unwrap().replace("initial_pc = 2500.0", "initial_pc = 10.0");
    std::fs::write(&c, text).unwrap();
    let (ok, _, err) = common::run_bin(&[c.to_str().unwrap(), "--out", dir.path().join("low").to_str().unwrap()]);
    assert!(!ok && err.contains("flow.initial_pc") && err.contains("the lowest is"), "{err}");
}

#[test]
fn a_suction_of_a_megapascal_drains_to_the_floor_without_leaving_the_bounds() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "mpa", "dynamic", "pressure = -1e6", "[flow.dynamic]\nmax_steps = 3000", "end_time = 10.0");
    let o = dir.path().join("mpa");
    run(&c, &o);
    let s = summary(&o);
    println!(
        "1 MPa suction: {} steps, Sw {}, {} drained to the floor, s in [{}, {}], balance {}, water in the cells {}, end {}",
        s["flow_steps"], s["final_saturation"], s["drained_to_floor"], s["min_saturation"], s["max_saturation"], s["water_balance_error"], s["water_in_cells_max_difference"], s["end"]
    );
    assert!(s["water_in_cells_max_difference"].as_f64().unwrap() < 1e-12);
    assert!(s["water_balance_error"].as_f64().unwrap() < 1e-10);
    assert!(s["min_saturation"].as_f64().unwrap() >= 0.0 && s["max_saturation"].as_f64().unwrap() <= 1.0);
    assert!(s["final_saturation"].as_f64().unwrap().is_finite());
}
