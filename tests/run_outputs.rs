//! What a run writes: the HDF5 time series and snapshots (readable with any HDF5 reader), the XDMF
//! sidecar pointing at them, the text packing, summary.json; a packing file read back as the initial
//! state reproduces the grains bit for bit; progress and rank handling of the binary.

mod common;
use common::*;

const GAS: &str = r#"
[run]
name = "gas"
seed = 9
max_steps = 600
[grains]
count = 200
[box]
size = [0.006, 0.006, 0.006]
[dem]
gravity = [0.0, 0.0, -9.81]
[output]
snapshot_every = 200
timeseries_every = 50
progress_interval_s = 0.000001
"#;

fn write_case(dir: &std::path::Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("case.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn hdf5_xdmf_text_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), GAS);
    let out = dir.path().join("out");
    let (ok, _, err) = run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    // Progress lines on stderr: step, simulated time, porosity, ETA.
    assert!(err.contains("step ") && err.contains("porosity") && err.contains("ETA"), "{err}");

    let f = hdf5::File::open(out.join("gas.h5")).unwrap();
    let steps: Vec<u64> = f.dataset("timeseries/step").unwrap().read_raw().unwrap();
    assert_eq!(steps, (0..=600).step_by(50).collect::<Vec<u64>>());
    let stress = f.dataset("timeseries/wall_stress").unwrap();
    assert_eq!(stress.shape(), vec![13, 6]);
    let snaps = f.group("snapshots").unwrap().member_names().unwrap();
    // Initial and every 200 steps; the end state at step 600 is one of them, not written twice.
    assert_eq!(snaps.len(), 4, "{snaps:?}");
    let last = f.group(&format!("snapshots/{}", snaps.last().unwrap())).unwrap();
    let ids: Vec<u64> = last.dataset("id").unwrap().read_raw().unwrap();
    assert_eq!(ids, (0..200).collect::<Vec<u64>>(), "rows in id order");
    assert_eq!(last.dataset("position").unwrap().shape(), vec![200, 3]);

    let xmf = std::fs::read_to_string(out.join("gas.xmf")).unwrap();
    assert_eq!(xmf.matches("<Grid Name=\"s0").count(), 4);
    assert!(xmf.contains("gas.h5:/snapshots/s000000/position") && xmf.contains("Name=\"radius\""));

    // The text packing read back as a case's initial state gives the same grains.
    let packing = out.join("packing.txt");
    let again = GAS.replace("[run]", &format!("[protocol]\ninitial = {{ kind = \"file\", path = \"{}\" }}\n[run]", packing.display()));
    let again = again.replace("max_steps = 600", "max_steps = 1");
    let case2 = dir.path().join("again.toml");
    std::fs::write(&case2, again).unwrap();
    let cfg = swell_hpc::case::Case::from_file(&case2).unwrap();
    let sim = swell_hpc::sim::Simulation::from_case(&cfg, &swell_hpc::par::Comm::local()).unwrap();
    let pos: Vec<f64> = last.dataset("position").unwrap().read_raw().unwrap();
    for i in 0..200 {
        for a in 0..3 {
            assert_eq!(sim.grains.pos[i][a], pos[3 * i + a], "grain {i} read back bitwise");
        }
    }

    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in ["porosity", "box_size_m", "steps", "simulated_time_s", "wall_time_s", "grain_steps_per_second", "ranks", "files"] {
        assert!(!s[key].is_null(), "summary lacks {key}");
    }
    assert_eq!(s["steps"], 600);
    assert_eq!(s["ranks"], 1);
}

#[test]
fn same_case_same_result() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), GAS);
    let mut packings = Vec::new();
    for k in 0..2 {
        let out = dir.path().join(format!("o{k}"));
        let (ok, _, err) = run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(ok, "{err}");
        packings.push(std::fs::read_to_string(out.join("packing.txt")).unwrap());
    }
    assert_eq!(packings[0], packings[1], "seeded runs are bitwise reproducible");
}

#[test]
fn info_prints_derived_quantities() {
    let (ok, out, err) = run_bin(&["info", root().join("cases/dry-packing.toml").to_str().unwrap()]);
    assert!(ok, "{err}");
    for w in ["critical time step", "time step used", "solid volume", "expected box"] {
        assert!(out.contains(w), "{out}");
    }
    // Rayleigh step of the 230 um bead: 3.9808e-4 s (hand value in src/dem/timestep.rs).
    assert!(out.contains("3.98083"), "{out}");
    // Expected cube at n = 0.38: (3000 * pi/6 * (460e-6)^3 / 0.62)^(1/3) = 6.271 mm.
    assert!(out.contains("6.2710 mm"), "{out}");
}
