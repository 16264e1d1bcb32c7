//! The paper's dry SAP packing (Sect. 3.1), run through the binary exactly as a user would.
//!
//! Expected: 3000 beads of 460 um compacted isotropically by six servo walls to 10 Pa reach the
//! paper's porosity 0.38 +- 0.02, with every wall stress within 1 % of 10 Pa and an unbalanced-force
//! ratio below 0.01. With 3000 beads at porosity 0.38 the box edge is about 6.27 mm, not the paper's
//! 5.4 mm (see docs/paper-consistency.md).

mod common;
use common::*;

#[test]
fn dry_packing_reaches_porosity_0_38() {
    let dir = tempfile::tempdir().unwrap();
    let case = root().join("cases/dry-packing.toml");
    let t = std::time::Instant::now();
    let (ok, _out, err) = run_bin(&[case.to_str().unwrap(), "--out", dir.path().to_str().unwrap()]);
    let wall = t.elapsed().as_secs_f64();
    assert!(ok, "{err}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    let porosity = s["porosity"].as_f64().unwrap();
    let edges: Vec<f64> = s["box_size_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    eprintln!(
        "dry packing: porosity {porosity:.4}, box {:.3} x {:.3} x {:.3} mm, {} steps, coordination {:.2}, run time {wall:.1} s",
        edges[0] * 1e3,
        edges[1] * 1e3,
        edges[2] * 1e3,
        s["steps"],
        s["coordination_number"].as_f64().unwrap()
    );
    assert_eq!(s["converged"], serde_json::Value::Bool(true));
    // The band, 0.38 +- 0.02.
    assert!((0.36..=0.40).contains(&porosity), "porosity {porosity}");
    for st in s["wall_stress_pa"].as_array().unwrap() {
        let st = st.as_f64().unwrap();
        assert!((st / 10.0 - 1.0).abs() < 0.01, "wall stress {st}");
    }
    assert!(s["unbalanced_force_ratio"].as_f64().unwrap() < 0.01);
    // Box edge from the porosity: (V_solid / (1 - n))^(1/3) = 6.27 mm at n = 0.38, +- 2 % over the band.
    for e in &edges {
        assert!((6.0e-3..6.6e-3).contains(e), "box edge {e}");
    }
    // The final packing and the HDF5/XDMF pair exist and are listed.
    let files: Vec<String> = s["files"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
    for f in &files {
        assert!(std::path::Path::new(f).exists(), "{f}");
    }
    assert!(files.iter().any(|f| f.ends_with("packing.txt")) && files.iter().any(|f| f.ends_with(".xmf")));
}
