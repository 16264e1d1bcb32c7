//! The saturated pressure system on the pore units (Eq. 3) and the permeameter.
//!
//! Expected: with a pressure drop between the bottom and top walls of a packing and impermeable
//! sides, hypre on 1 rank, hypre on 2 ranks and the direct (faer Cholesky) solve give the same
//! pressures (1e-8 of the drop) and the same K (1e-6); every free pore unit balances its fluxes to
//! solver tolerance and the inflow equals the outflow; a system without any imposed pressure, or
//! one the solver cannot converge, is a clear error, never a NaN result. (Exact solutions on chains
//! and lattices, where the pressure is linear, are in `tests/linear_solvers.rs`.)

mod common;

use common::{packing, write_packing};

fn case(dir: &std::path::Path, name: &str, packing: &std::path::Path, flow: &str) -> std::path::PathBuf {
    common::rigid_case(dir, name, packing, "halo_diameters = 3", &format!("[flow]\nfloating = \"exclude\"\n{flow}"))
}

const PERMEAMETER: &str = r#"walls.z_min = { kind = "water", pressure = 10.0 }
walls.z_max = { kind = "water", pressure = 0.0 }"#;

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn pressure(h5: &std::path::Path) -> Vec<f64> {
    let f = hdf5::File::open(h5).unwrap();
    f.dataset("flow/pressure").unwrap().read_raw::<f64>().unwrap()
}

#[test]
fn hypre_one_and_two_ranks_and_direct_agree_and_conserve_mass() {
    let dir = tempfile::tempdir().unwrap();
    let p = packing(400, 21);
    let pk = dir.path().join("packing.txt");
    write_packing(&pk, &p);
    let amg = case(dir.path(), "amg", &pk, &format!("{PERMEAMETER}\nsolver = {{ tolerance = 1e-13 }}"));
    let direct = case(dir.path(), "direct", &pk, &format!("{PERMEAMETER}\nsolver = {{ method = {{ type = \"direct\" }} }}"));
    let (o1, o2, od) = (dir.path().join("one"), dir.path().join("two"), dir.path().join("direct"));
    let (ok, _, err) = common::run_bin(&[amg.to_str().unwrap(), "--out", o1.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, _, err) = common::run_bin(&[direct.to_str().unwrap(), "--out", od.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (s1, sd) = (summary(&o1), summary(&od));
    let k1 = s1["permeability_m2"].as_f64().unwrap();
    let kd = sd["permeability_m2"].as_f64().unwrap();
    println!("K: hypre {k1:.9e}, direct {kd:.9e}; {} units, {} iterations, residual {:.2e}, imbalance {:.2e}", s1["flow_units"], s1["solver"]["iterations"], s1["solver"]["relative_residual"].as_f64().unwrap(), s1["max_unit_imbalance_rel"].as_f64().unwrap());
    // A loose random packing (porosity about 0.5) of 0.2 mm grains with open channels along the walls.
    assert!(k1 > 1e-11 && k1 < 1e-7, "K: {k1}");
    assert!((k1 / kd - 1.0).abs() < 1e-6, "hypre {k1} vs direct {kd}");
    // Mass conservation: inflow = outflow and every free unit balances.
    for s in [&s1, &sd] {
        let (qin, qout) = (s["inflow_m3_s"].as_f64().unwrap(), s["flow_rate_m3_s"].as_f64().unwrap());
        assert!(((qin - qout) / qout).abs() < 1e-6, "in {qin} out {qout}");
        assert!(s["max_unit_imbalance_rel"].as_f64().unwrap() < 1e-6);
    }
    let (p1, pd) = (pressure(&o1.join("amg.h5")), pressure(&od.join("direct.h5")));
    let dev = p1.iter().zip(&pd).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / 10.0;
    println!("pressures: hypre vs direct max |dp| / dP = {dev:.2e}");
    assert!(dev < 1e-8);
    assert!(p1.iter().all(|x| x.is_finite() && *x >= -1e-9 && *x <= 10.0 + 1e-9), "pressures between the wall values");
    let Some((ok, _, err)) = common::mpirun(2, &[amg.to_str().unwrap(), "--out", o2.to_str().unwrap()]) else {
        eprintln!("mpirun not found: skipped");
        return;
    };
    assert!(ok, "{err}");
    let s2 = summary(&o2);
    assert_eq!(s2["ranks"], 2);
    let k2 = s2["permeability_m2"].as_f64().unwrap();
    let p2 = pressure(&o2.join("amg.h5"));
    let dev2 = p1.iter().zip(&p2).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / 10.0;
    println!("2 ranks: K {k2:.9e}, max |dp| / dP vs 1 rank {dev2:.2e}");
    assert!((k2 / k1 - 1.0).abs() < 1e-6);
    assert!(dev2 < 1e-8);
}

#[test]
fn unsolvable_systems_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = packing(300, 7);
    let pk = dir.path().join("packing.txt");
    write_packing(&pk, &p);
    // No imposed pressure anywhere: the system is singular.
    let none = case(dir.path(), "none", &pk, "");
    let (ok, _, err) = common::run_bin(&[none.to_str().unwrap(), "--out", dir.path().join("a").to_str().unwrap()]);
    assert!(!ok && err.contains("no wall has an imposed pressure"), "{err}");
    // A solver that cannot reach its tolerance stops with the residual, not with a NaN result.
    let starved = case(dir.path(), "starved", &pk, &format!("{PERMEAMETER}\nsolver = {{ tolerance = 1e-14, max_iterations = 2 }}"));
    let (ok, _, err) = common::run_bin(&[starved.to_str().unwrap(), "--out", dir.path().join("b").to_str().unwrap()]);
    assert!(!ok && err.contains("did not converge") && err.contains("residual"), "{err}");
    // Floating clusters are an error by default when there are any; with the policy "exclude" the
    // count is reported instead. Either way no NaN reaches the output.
    let strict = dir.path().join("strict.toml");
    let text = std::fs::read_to_string(case(dir.path(), "s", &pk, PERMEAMETER)).unwrap().replace("floating = \"exclude\"", "floating = \"error\"");
    std::fs::write(&strict, text).unwrap();
    let (ok, _, err) = common::run_bin(&[strict.to_str().unwrap(), "--out", dir.path().join("c").to_str().unwrap()]);
    if ok {
        let s = summary(&dir.path().join("c"));
        assert_eq!(s["flow_excluded_units"], 0, "a run that succeeds under `error` has no floating unit");
    } else {
        assert!(err.contains("no path to a wall"), "{err}");
    }
    // Bad input: a negative viscosity names the key.
    let bad = case(dir.path(), "bad", &pk, &format!("{PERMEAMETER}\nviscosity = -1.0"));
    let (ok, _, err) = common::run_bin(&["check", bad.to_str().unwrap()]);
    assert!(!ok && err.contains("flow.viscosity"), "{err}");
}

