//! Hostile input (issue 11): every reproducer of the issue is refused by `swell-hpc check` (or the
//! run) with a message that names the key, or the packing file and its line, and says what works;
//! nothing panics, hangs or continues silently.
//!
//! Expected: the ranges are those of `docs/case-reference.md`: the time step at most 0.4 of the
//! Rayleigh critical step (the shipped dry packing no longer converges at 0.45 and diverges at
//! 0.8 and 1.0), speeds, stresses and
//! weights no larger than what presses a grain into a wall by 10 % of its radius, a free wall at
//! least as heavy as one layer of the smallest grains, pressures within 1e8 Pa, checkpoint
//! intervals no shorter than the time step, packing files with their box and every grain in it,
//! checkpoints restarted only by the case that wrote them, memory within `run.max_memory_gb` or
//! the node's available memory.

mod common;
use common::*;
use std::path::{Path, PathBuf};

/// A small valid case; each test appends or replaces keys.
const BASE: &str = "[run]\nname = \"t\"\nmax_steps = 200\n[grains]\ncount = 50\n[box]\nsize = [0.005, 0.005, 0.005]\n";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `swell-hpc check` on `text`: (accepted, stdout + stderr).
fn check(text: &str) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "case.toml", text);
    let (ok, out, err) = run_bin(&["check", p.to_str().unwrap()]);
    (ok, format!("{out}{err}"))
}

/// Asserts that `text` is refused by `check` (not by a panic) with a message holding every word.
fn refused(text: &str, words: &[&str]) -> String {
    let (ok, msg) = check(text);
    assert!(!ok, "accepted:\n{text}\n{msg}");
    assert!(!msg.contains("panicked"), "a panic, not a refusal:\n{text}\n{msg}");
    for w in words {
        assert!(msg.contains(w), "the message for\n{text}\nlacks `{w}`:\n{msg}");
    }
    msg
}

/// `BASE` with the `[section]` table extended by `keys` (a new section is appended).
fn with(section: &str, keys: &str) -> String {
    let header = format!("[{section}]\n");
    match BASE.find(&header) {
        Some(i) => {
            let at = i + header.len();
            format!("{}{keys}\n{}", &BASE[..at], &BASE[at..])
        }
        None => format!("{BASE}{header}{keys}\n"),
    }
}

#[test]
fn the_base_case_passes() {
    let (ok, msg) = check(BASE);
    assert!(ok, "{msg}");
    assert!(msg.contains("x the Rayleigh critical step") && msg.contains("memory estimate"), "{msg}");
}

// ---- 1. Validation from the physics ----

#[test]
fn time_steps_above_the_measured_stable_bound_are_refused_with_the_value_that_works() {
    for s in ["0.8", "1.0", "0.45"] {
        refused(&with("dem", &format!("time_step_safety = {s}")), &["dem.time_step_safety", s, "a safety <= 0.4"]);
    }
    // 11 x critical, as `info` shows it.
    let m = refused(&with("dem", "time_step = 4e-3"), &["dem.time_step", "4e-3", "a time step <= "]);
    assert!(m.contains("10.0") || m.contains("x the Rayleigh critical step"), "{m}");
    // Near the bound: accepted with a warning.
    let (ok, msg) = check(&with("dem", "time_step_safety = 0.35"));
    assert!(ok && msg.contains("close to the measured limit"), "{msg}");
    // p-wave steps are 5.5 x shorter: safety 1 is 0.18 of the Rayleigh step.
    let (ok, msg) = check(&with("dem", "critical_step = \"p_wave\"\ntime_step_safety = 1.0"));
    assert!(ok, "{msg}");
    // Found by the fuzz harness: a subnormal safety gave a time step of 0 s and was accepted.
    refused(&with("dem", "time_step_safety = 5e-324"), &["dem.time_step_safety", "[1e-5, 1]"]);
    refused(&with("dem", "critical_step = \"p_wave\"\ntime_step_safety = 2e-5"), &["dem.time_step_safety", "a safety >= "]);
    refused(&with("dem", "time_step = 1e-300"), &["dem.time_step", "a time step >= "]);
}

#[test]
fn extreme_material_and_size_values_are_refused_not_panicking() {
    refused(&with("grains", "diameter = 1e-300"), &["grains.diameter", "1e-300", "[1e-6, 1e0] m"]);
    refused(&with("grains", "diameter = 1e300"), &["grains.diameter", "1e300"]);
    // A grain wider than the box is blamed on the diameter, not on the grain count.
    let m = refused(&with("grains", "diameter = 0.006"), &["grains.diameter", "smaller than the smallest box edge", "works"]);
    assert!(!m.contains("grains.count"), "{m}");
    refused(&with("grains", "density = 1e-300"), &["grains.density", "1e-300"]);
    refused(&with("grains", "young_modulus = 1e300"), &["grains.young_modulus", "1e300"]);
    refused(&with("grains", "diameter_spread = 0.999999999"), &["grains.diameter_spread", "a spread <="]);
    refused(&BASE.replace("size = [0.005, 0.005, 0.005]", "size = [1e300, 0.01, 0.01]"), &["box.size[0]", "1e300"]);
    refused(&BASE.replace("size = [0.005, 0.005, 0.005]", "size = [0.005, 0.005, 0.005]\norigin = [1e9, 0.0, 0.0]"), &["box.origin[0]", "coordinates must stay within"]);
    refused(&with("box", "wall_young_modulus = 1e300"), &["box.wall_young_modulus"]);
}

#[test]
fn loads_that_would_press_grains_beyond_hertz_are_refused_with_the_bound() {
    // SAP: E* = 5495 Pa, rho = 1000: v_max = sqrt(4/(5 pi) 0.1^2.5 E*/rho) = 0.066 m/s.
    refused(&with("grains", "initial_speed = 1e3"), &["grains.initial_speed", "must be <=", "m/s"]);
    let (ok, msg) = check(&with("grains", "initial_speed = 0.05"));
    assert!(ok, "a brisk stir is fine: {msg}");
    refused(&with("dem", "gravity = [0.0, 0.0, -1e12]"), &["dem.gravity", "|g| must be <="]);
    let (ok, msg) = check(&with("dem", "gravity = [0.0, 0.0, -9.81]"));
    assert!(ok, "{msg}");
    let walls = |z_max: &str| format!("{BASE}[box.walls]\nz_max = {z_max}\n");
    refused(&walls("{ mode = \"free\", mass = 1e-300, load = 0.0 }"), &["box.walls.z_max.mass", "must be >=", "kg"]);
    refused(&walls("{ mode = \"free\", mass = 1.0, load = 1e300 }"), &["box.walls.z_max.load", "|load| <="]);
    let (ok, msg) = check(&walls("{ mode = \"free\", mass = 1e-3, load = 1e-4 }"));
    assert!(ok, "{msg}");
    refused(&walls("{ mode = \"servo\", stress = 1e300 }"), &["box.walls.z_max.stress", "must be <="]);
    let compaction = format!("{BASE}[box.walls]\nz_max = {{ mode = \"servo\", stress = 10.0 }}\n[protocol.procedure]\nkind = \"compaction\"\nmax_wall_speed = 1e3\n");
    refused(&compaction, &["protocol.procedure.max_wall_speed", "must be <="]);
}

#[test]
fn checkpoint_intervals_shorter_than_the_time_step_are_refused() {
    // Once a hang before the first step, deaf to SIGTERM.
    refused(&with("checkpoint", "every_steps = 0\nsim_interval = 1e-20"), &["checkpoint.sim_interval", "1e-20", ">= the time step"]);
    let (ok, msg) = check(&with("checkpoint", "sim_interval = 1e-3"));
    assert!(ok, "{msg}");
}

#[test]
fn flow_pressures_beyond_1e8_pa_are_refused_naming_the_wall() {
    let dir = tempfile::tempdir().unwrap();
    let pk = dir.path().join("p.txt");
    write_packing(&pk, &packing(300, 7));
    let flow = "[flow]\nwalls.z_min = { kind = \"water\", pressure = 1e300 }\nwalls.z_max = { kind = \"water\", pressure = 0.0 }";
    let c = rigid_case(dir.path(), "f", &pk, "", flow);
    let (ok, _, err) = run_bin(&["check", c.to_str().unwrap()]);
    assert!(!ok && err.contains("flow.walls.z_min.pressure") && err.contains("1e8"), "{err}");
    let c = rigid_case(dir.path(), "f2", &pk, "", &flow.replace("1e300", "1e5"));
    let (ok, _, err) = run_bin(&["check", c.to_str().unwrap()]);
    assert!(ok, "{err}");
}

/// A rigid pore case on the packing text `body` (written to a file in `dir`); returns the case.
fn packing_case(dir: &Path, body: &str) -> PathBuf {
    let pk = write(dir, "packing.txt", body);
    rigid_case(dir, "pk", &pk, "", "")
}

fn check_file(case: &Path) -> (bool, String) {
    let (ok, out, err) = run_bin(&["check", case.to_str().unwrap()]);
    (ok, format!("{out}{err}"))
}

#[test]
fn packing_files_must_state_their_box_and_hold_their_grains() {
    let dir = tempfile::tempdir().unwrap();
    let good = "# box 0 0 0 0.002 0.002 0.002\n0.0005 0.0005 0.0005 0.0002\n0.0015 0.0015 0.0015 0.0002\n";
    let (ok, msg) = check_file(&packing_case(dir.path(), good));
    assert!(ok, "{msg}");
    let pk = dir.path().join("packing.txt");
    let pk = pk.display().to_string();

    // No box line: once the 10 mm default box, silently.
    let (ok, msg) = check_file(&packing_case(dir.path(), "0.0005 0.0005 0.0005 0.0002\n0.0015 0.0015 0.0015 0.0002\n"));
    assert!(!ok && msg.contains(&pk) && msg.contains("line 1") && msg.contains("# box"), "{msg}");
    // A grain outside the box: once a porosity of 27.
    let (ok, msg) = check_file(&packing_case(dir.path(), &format!("{good}0.0030 0.0010 0.0010 0.0002\n")));
    assert!(!ok && msg.contains(&pk) && msg.contains("line 4") && msg.contains("outside") && msg.contains("x_max"), "{msg}");
    // A grain larger than the box: once 2999 hidden grains.
    let (ok, msg) = check_file(&packing_case(dir.path(), &format!("{good}0.001 0.001 0.001 0.0011\n")));
    assert!(!ok && msg.contains(&pk) && msg.contains("line 4") && msg.contains("not smaller than the box"), "{msg}");
    // A path that does not exist.
    std::fs::remove_file(&pk).unwrap();
    let c = rigid_case(dir.path(), "missing", Path::new(&pk), "", "");
    let (ok, msg) = check_file(&c);
    assert!(!ok && msg.contains("protocol.initial.path") && msg.contains(&pk) && msg.contains("existing packing file"), "{msg}");
}

#[test]
fn a_checkpoint_continues_only_the_case_that_wrote_it() {
    let dir = tempfile::tempdir().unwrap();
    let case = with("checkpoint", "every_steps = 100\nwall_interval_s = 0.0");
    let a = write(dir.path(), "a.toml", &case);
    let out = dir.path().join("out");
    let (ok, _, err) = run_bin(&[a.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let ckpt = out.join("checkpoint.h5");
    assert!(ckpt.exists());
    // Another grain count, seed or modulus: refused, naming the key and both values.
    for (from, to, key) in [
        ("count = 50", "count = 40", "grains.count"),
        ("name = \"t\"", "name = \"t\"\nseed = 7", "run.seed"),
        ("[grains]\n", "[grains]\nyoung_modulus = 2e4\n", "grains.young_modulus"),
    ] {
        let b = write(dir.path(), "b.toml", &case.replace(from, to));
        let o = dir.path().join("other");
        let (ok, _, err) = run_bin(&[b.to_str().unwrap(), "--out", o.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
        assert!(!ok && err.contains("written by another case") && err.contains(key), "{key}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Its own case with a longer run, another name and output: continued.
    let c = write(dir.path(), "c.toml", &case.replace("max_steps = 200", "max_steps = 300").replace("name = \"t\"", "name = \"t\"\nend_time = 10.0"));
    let (ok, _, err) = run_bin(&[c.to_str().unwrap(), "--out", out.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
    assert!(ok, "{err}");
}

// ---- 2. Strict input ----

#[test]
fn unknown_keys_in_inline_tables_and_tagged_choices_are_refused() {
    let cases: &[(String, &[&str])] = &[
        (with("protocol", "initial = { kind = \"random\", bogus = 1 }"), &["protocol.initial", "unknown field `bogus`"]),
        (format!("{BASE}[box.walls]\nx_min = {{ mode = \"fixed\", stress = 10 }}\n"), &["box.walls.x_min", "unknown field `stress`", "mode = \"fixed\""]),
        (format!("{BASE}[box.walls]\nx_min = {{ mode = \"open\", mass = 1.0 }}\n"), &["box.walls.x_min", "unknown field `mass`"]),
        (format!("{BASE}[box.walls]\nx_min = {{ mode = \"servo\" }}\n"), &["box.walls.x_min", "missing field `stress`"]),
        (with("dem", "damping = { model = \"none\", fraction = 0.3 }"), &["dem.damping", "unknown field `fraction`"]),
        (with("dem", "damping = { model = \"viscous\", fraction = 0.3 }"), &["dem.damping", "unknown field `fraction`"]),
        (with("protocol.procedure", "kind = \"dynamics\"\nstress_tolerance = 0.01"), &["protocol.procedure", "unknown field `stress_tolerance`"]),
        (with("protocol.procedure", "kind = \"compaction\"\nservo_gian = 0.5"), &["protocol.procedure.servo_gian", "unknown field"]),
    ];
    for (text, words) in cases {
        refused(text, words);
    }
    // The flow's tables, on a rigid pore case.
    let dir = tempfile::tempdir().unwrap();
    let pk = dir.path().join("p.txt");
    write_packing(&pk, &packing(300, 7));
    for (flow, words) in [
        ("[flow]\nsolver = { method = { type = \"pcg\", bogus = 1 } }", &["flow.solver.method", "unknown field `bogus`"][..]),
        ("[flow]\nsolver = { method = { type = \"pcg\", restart = 10 } }", &["flow.solver.method", "unknown field `restart`"][..]),
        ("[flow]\nwalls.z_min = { kind = \"no_flow\", pressure = 1.0 }", &["flow.walls.z_min", "unknown field `pressure`"][..]),
        ("[flow]\nwalls.z_min = { kind = \"water\", pressure = 1.0, colour = 2 }", &["flow.walls.z_min.colour", "unknown field"][..]),
        ("[flow]\nwalls.z_min = { kind = \"water\", table = [[0.0, 1.0, 2.0]] }", &["flow.walls.z_min.table", "row 0"][..]),
    ] {
        let c = rigid_case(dir.path(), "f", &pk, "", flow);
        let (ok, msg) = check_file(&c);
        assert!(!ok, "accepted {flow}");
        for w in words {
            assert!(msg.contains(w), "{flow}: lacks `{w}`: {msg}");
        }
    }
}

#[test]
fn arrays_of_three_must_have_three_numbers() {
    refused(&BASE.replace("size = [0.005, 0.005, 0.005]", "size = [0.005, 0.005, 0.005, 0.005]"), &["box.size", "exactly 3", "found 4"]);
    refused(&BASE.replace("size = [0.005, 0.005, 0.005]", "size = [0.005, 0.005]"), &["box.size", "exactly 3", "found 2"]);
    refused(&with("box", "origin = [0.0, 0.0, 0.0, 1.0]"), &["box.origin", "exactly 3"]);
    refused(&with("dem", "gravity = [0.0, 0.0, -9.81, 0.0]"), &["dem.gravity", "exactly 3"]);
}

#[test]
fn run_names_cannot_leave_the_output_folder() {
    for name in ["../../escape", "", "a/b", "..", ".hidden", "a\\\\b"] {
        refused(&BASE.replace("name = \"t\"", &format!("name = \"{name}\"")), &["run.name", "plain file name"]);
    }
    let (ok, msg) = check(&BASE.replace("name = \"t\"", "name = \"dry-packing_2.v3\""));
    assert!(ok, "{msg}");
}

#[test]
fn type_errors_name_the_dotted_key_even_inside_tagged_tables() {
    let proc = |k: &str| format!("{BASE}[box.walls]\nz_max = {{ mode = \"servo\", stress = 10.0 }}\n[protocol.procedure]\nkind = \"compaction\"\n{k}\n");
    refused(&proc("servo_gain = \"x\""), &["protocol.procedure.servo_gain", "invalid type"]);
    refused(&proc("check_interval = -1"), &["protocol.procedure.check_interval"]);
    refused(&proc("stress_tolerance = 2.0"), &["protocol.procedure.stress_tolerance", "(0, 1)"]);
    refused(&format!("{BASE}[box.walls]\nz_max = {{ mode = \"servo\", stress = \"high\" }}\n"), &["box.walls.z_max.stress", "invalid type"]);
    refused(&BASE.replace("count = 50", "count = \"many\""), &["grains.count", "invalid type", "line 5"]);
    refused(&BASE.replace("size = [0.005, 0.005, 0.005]", "size = [0.005, \"x\", 0.005]"), &["box.size[1]", "invalid type"]);
}

// ---- 3. Resource limits ----

#[test]
fn a_case_that_does_not_fit_in_memory_is_refused_before_it_starts() {
    // 5 million grains sent to the pore-unit assembly: once 24 GB and a kill without a message.
    let big = "[run]\nname = \"big\"\nmax_steps = 0\nmax_memory_gb = 8.0\n[grains]\ncount = 5000000\n[box]\nsize = [0.1, 0.1, 0.1]\n[pores]\n";
    refused(big, &["memory", "run.max_memory_gb = 8", "GB", "5000000 grains"]);
    // The estimate is per rank and no rank gathers the network (the merge is distributed): on 64
    // ranks the same case fits.
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "big.toml", big);
    let (ok, out, err) = run_bin(&["check", p.to_str().unwrap(), "--ranks", "64"]);
    assert!(ok, "{out}{err}");
    // Without the key the run (not `check`, which may run elsewhere) compares with the node.
    let p = write(dir.path(), "big2.toml", &big.replace("max_memory_gb = 8.0\n", "").replace("5000000", "50000000").replace("0.1, 0.1, 0.1", "0.3, 0.3, 0.3"));
    let t = std::time::Instant::now();
    let (ok, _, err) = run_bin(&[p.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()]);
    assert!(!ok && err.contains("available memory") && err.contains("MemAvailable"), "{err}");
    assert!(t.elapsed().as_secs() < 10, "refused before placing the grains");
    // A DEM-only case of the same size fits in a larger limit; the estimate scales with the ranks.
    let dem = big.replace("max_steps = 0", "max_steps = 10").replace("[pores]\n", "").replace("8.0", "20.0");
    let (ok, msg) = check(&dem);
    assert!(ok, "{msg}");
}

#[test]
fn a_too_thin_triangulation_halo_names_the_value_that_works() {
    // A loose random bed (solid fraction 0.25) on two ranks: its large cells reach beyond a halo of
    // 4 diameters. The message once said only "raise pores.halo_diameters".
    let dir = tempfile::tempdir().unwrap();
    let l = (3000.0 * 5.0965e-11 / 0.25f64).cbrt();
    let c = write(
        dir.path(),
        "halo.toml",
        &format!("[run]\nname = \"h\"\nmax_steps = 0\n[grains]\ncount = 3000\n[box]\nsize = [{l}, {l}, {l}]\n[pores]\n[output]\nfinal_packing = false\n"),
    );
    let Some((ok, _, err)) = mpirun(2, &[c.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()]) else {
        eprintln!("mpirun not found: skipped");
        return;
    };
    assert!(!ok, "{err}");
    assert!(err.contains("`pores.halo_diameters` = 4 is too thin") && err.contains("13.5 works"), "{err}");
}
