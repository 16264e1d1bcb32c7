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
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), name, 1_000_000, k0, 0.002);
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
