//! What a user looks at: the run file explains itself (every dataset has `units` and a
//! `description`, counts and ids are integers), `swell-hpc plot` draws the paper's Figs. 5-11 and
//! the section maps from a real coupled run on 2 ranks, the plotted series are the run's own (the
//! last point of Fig. 9 is the run's final saturation and absorption ratio), the Eq. 22 fit lands
//! in `summary.json`, the Python example of `docs/postprocessing.md` runs, and bad input gets a
//! message and no image.

mod common;

use common::coupled_bed::{case, summary};
use std::path::{Path, PathBuf};

/// The small coupled bed (252 grains, k0 = 5 1/s, moving) with flow snapshots every 0.001 of Sw (it moves by about 0.004),
/// run on 2 ranks (1 if there is no mpirun).
fn coupled_run(dir: &Path) -> PathBuf {
    let c = case(dir, "swell", 1_000_000, 5.0, 0.002);
    let text = std::fs::read_to_string(&c).unwrap().replace("[output]\n", "[output]\nflow_snapshot_saturation = 0.001\n");
    std::fs::write(&c, text).unwrap();
    let out = dir.join("swell");
    let args = [c.to_str().unwrap(), "--out", out.to_str().unwrap()];
    let (ok, _, err) = common::mpirun(2, &args).unwrap_or_else(|| common::run_bin(&args));
    assert!(ok, "{err}");
    out
}

/// Width and height from a PNG's IHDR chunk, after checking its signature.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
    assert_eq!(&b[12..16], b"IHDR");
    let be = |k: usize| u32::from_be_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]);
    (be(16), be(20))
}

fn plot(args: &[&str]) -> (bool, String, String) {
    let mut a = vec!["plot"];
    a.extend_from_slice(args);
    common::run_bin(&a)
}

#[test]
fn the_figures_of_a_coupled_run_come_from_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = coupled_run(dir.path());
    let s0 = summary(&run);
    assert!(s0["time_scales"]["tau_flow"]["seconds"].as_f64().unwrap() > 0.0, "the run records its time scales");

    // The run file: units and a description on every dataset, integers where they count.
    let f = hdf5::File::open(run.join("swell.h5")).unwrap();
    let mut seen = 0;
    let mut stack = vec![f.group("/").unwrap()];
    while let Some(g) = stack.pop() {
        for n in g.member_names().unwrap() {
            if let Ok(sub) = g.group(&n) {
                stack.push(sub);
                continue;
            }
            let ds = g.dataset(&n).unwrap();
            let name = ds.name();
            let units: hdf5::types::VarLenUnicode = ds.attr("units").and_then(|a| a.read_scalar()).unwrap_or_else(|e| panic!("{name}: no units: {e}"));
            let desc: hdf5::types::VarLenUnicode = ds.attr("description").and_then(|a| a.read_scalar()).unwrap_or_else(|e| panic!("{name}: no description: {e}"));
            assert!(units.as_str() != "?" && !desc.as_str().is_empty() && desc.as_str() != "?", "{name}: the attribute table does not know it");
            seen += 1;
        }
    }
    assert!(seen > 60, "{seen} datasets");
    for (path, is_int) in [
        ("pores/throat_units", true),
        ("pores/unit_cells", true),
        ("pores/unit_n", true),
        ("pores/throat_facets", true),
        ("pores/unit_walls", true),
        ("flow_snapshots/f000000/phase", true),
        ("pores/unit_volume", false),
    ] {
        let ty = f.dataset(path).unwrap().dtype().unwrap();
        assert_eq!(ty.is::<u64>() || ty.is::<u8>(), is_int, "{path}");
    }
    let flow_snaps = f.group("flow_snapshots").unwrap().member_names().unwrap().len();
    let sw_end = s0["final_saturation"].as_f64().unwrap();
    assert!(flow_snaps >= 3, "{flow_snaps} flow snapshots: Sw moved by 0.001 at least once (to {sw_end})");
    drop(f);

    let figs = dir.path().join("figs");
    let (ok, stdout, err) = plot(&[run.to_str().unwrap(), "--out", figs.to_str().unwrap()]);
    assert!(ok, "{err}");
    // Sw moves by about 0.004 in this short run: too little of f_w(S) for Eq. 22, and the output
    // says so (the fit itself: the synthetic run below).
    assert!(stdout.contains("no alpha_exp") && stdout.contains("span only"), "{stdout}");
    for stem in ["fig05-regime-map", "fig06-pc-saturation", "fig07-swelling-rate", "fig08-interfacial-area", "fig09-saturation", "fig10-bed-height", "fig11-wetted-fraction", "water-balance"] {
        assert_eq!(png_size(&figs.join(format!("{stem}.png"))), (900, 650), "{stem}");
        let svg = std::fs::read_to_string(figs.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{stem}.svg");
    }
    for field in ["saturation", "pressure"] {
        let (w, h) = png_size(&figs.join(format!("section-swell-{field}.png")));
        assert!(w > 300 && h == 660, "section map {field}: {w} x {h}");
    }
    // The last point of Fig. 9 is the run's end: final Sw against final absorption ratio.
    let s = summary(&run);
    let csv = std::fs::read_to_string(figs.join("fig09-saturation.csv")).unwrap();
    let last: Vec<f64> = csv.lines().last().unwrap().split(',').skip(1).map(|v| v.parse().unwrap()).collect();
    let (q, sw) = (s["final_absorption_ratio"].as_f64().unwrap(), s["final_saturation"].as_f64().unwrap());
    assert!((last[0] - q).abs() <= 1e-9 * q && (last[1] - sw).abs() <= 1e-9, "Fig. 9 ends at {last:?}, the run at ({q}, {sw})");
    assert!(s.get("alpha_exp").is_none(), "no fit, no alpha_exp");

    // The Python example of docs/postprocessing.md, as printed there.
    let doc = std::fs::read_to_string(common::root().join("docs/postprocessing.md")).unwrap();
    let code = doc.split("```python\n").nth(1).and_then(|b| b.split("```").next()).expect("a python block in docs/postprocessing.md");
    let py = Path::new("/usr/bin/python3");
    let has_h5py = std::process::Command::new(py).args(["-c", "import h5py, matplotlib"]).output().is_ok_and(|o| o.status.success());
    if !has_h5py {
        eprintln!("python3 with h5py and matplotlib not found (jobs/install-deps.sh installs them): the example was not run");
        return;
    }
    let script = dir.path().join("example.py");
    std::fs::write(&script, code).unwrap();
    let png = dir.path().join("example.png");
    let o = std::process::Command::new(py).arg(&script).arg(&run).arg(&png).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h) = png_size(&png);
    assert!(w > 100 && h > 100);
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(printed.contains("final saturation"), "{printed}");
}

/// A run folder written by hand: `summary.json` and a run file whose `/coupled_series` holds
/// f_w(S) on Eq. 22 with alpha = 3 (and the absorption ratio), nothing else.
fn synthetic_run(dir: &Path, alpha: f64) -> PathBuf {
    let run = dir.join("synthetic");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("summary.json"), "{\"case\": \"synthetic\", \"final_saturation\": 0.0}\n").unwrap();
    let n = 200;
    let sw: Vec<f64> = (0..n).map(|i| 1.0 - i as f64 / (n - 1) as f64).collect();
    let fw: Vec<f64> = sw.iter().map(|&s| (-(-alpha * s).exp_m1()) / (-(-alpha).exp_m1())).collect();
    let q: Vec<f64> = sw.iter().map(|&s| 0.6 * (1.0 - s)).collect();
    let f = hdf5::File::create(run.join("synthetic.h5")).unwrap();
    let g = f.create_group("coupled_series").unwrap();
    for (name, v) in [("saturation", &sw), ("wetted_fraction", &fw), ("absorption_ratio", &q)] {
        g.new_dataset_builder().with_data(v.as_slice()).create(name).unwrap();
    }
    run
}

#[test]
fn the_fit_of_a_run_lands_in_its_summary() {
    let dir = tempfile::tempdir().unwrap();
    let run = synthetic_run(dir.path(), 3.0);
    let figs = dir.path().join("figs");
    let (ok, stdout, err) = plot(&[run.to_str().unwrap(), "--out", figs.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(stdout.contains("synthetic: alpha_exp = 3.0000"), "{stdout}");
    let s = summary(&run);
    let (a, e) = (s["alpha_exp"].as_f64().unwrap(), s["alpha_exp_stderr"].as_f64().unwrap());
    assert!((a - 3.0).abs() < 1e-6 && (0.0..1e-6).contains(&e), "alpha_exp {a} +- {e}");
    assert_eq!(s["alpha_exp_points"], 200);
    assert_eq!(s["final_saturation"], 0.0, "the rest of the summary is kept");
    // The figures it has the series for are drawn; the others are left out with a note, not empty.
    assert_eq!(png_size(&figs.join("fig11-wetted-fraction.png")), (900, 650));
    assert_eq!(png_size(&figs.join("fig09-saturation.png")), (900, 650));
    assert!(!figs.join("fig06-pc-saturation.png").exists() && err.contains("fig06-pc-saturation: no run has the series"), "{err}");
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(figs.join("plot.json")).unwrap()).unwrap();
    assert!((manifest["alpha_exp"][0]["alpha_exp"].as_f64().unwrap() - 3.0).abs() < 1e-6);
}

#[test]
fn bad_input_gets_a_message_and_no_image() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("figs");
    let pngs = |d: &Path| std::fs::read_dir(d).map(|r| r.filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png")).count()).unwrap_or(0);

    // Not a run.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let (ok, _, err) = plot(&[empty.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("is not a run folder") && err.contains("summary.json"), "{err}");
    let (ok, _, err) = plot(&[dir.path().join("missing").to_str().unwrap()]);
    assert!(!ok && err.contains("is not a directory"), "{err}");

    // A run without the series the figures need: a DEM-only run file.
    let dem = dir.path().join("dem");
    std::fs::create_dir(&dem).unwrap();
    std::fs::write(dem.join("summary.json"), "{\"case\": \"dem\", \"files\": [\"/elsewhere/dem.h5\"]}").unwrap();
    {
        let f = hdf5::File::create(dem.join("dem.h5")).unwrap();
        let g = f.create_group("timeseries").unwrap();
        g.new_dataset_builder().with_data(&[0.0, 1.0]).create("time").unwrap();
    }
    let (ok, _, err) = plot(&[dem.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("nothing to plot") && err.contains("/coupled_series"), "{err}");

    // A section outside the bed, on a real run.
    let run = dir.path().join("run");
    let c = case(dir.path(), "short", 0, 5.0, 0.0005);
    let (ok, _, err) = common::run_bin(&[c.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, _, err) = plot(&[run.to_str().unwrap(), "--out", out.to_str().unwrap(), "--section-at", "0.5"]);
    assert!(!ok && err.contains("--section-at") && err.contains("outside the bed"), "{err}");
    let (ok, _, err) = plot(&[run.to_str().unwrap(), "--out", out.to_str().unwrap(), "--section-axis", "z"]);
    assert!(!ok && err.contains("section-axis"), "{err}");
    assert_eq!(pngs(&out), 0, "no image from bad input");
    // And the same run with good options draws.
    let (ok, _, err) = plot(&[run.to_str().unwrap(), "--out", out.to_str().unwrap(), "--section-axis", "x", "--panels", "2"]);
    assert!(ok, "{err}");
    assert!(pngs(&out) >= 9, "{} images", pngs(&out));
}
