//! Bad case files are refused before any work, with a message naming the key, the value and what
//! is allowed, and a non-zero exit.

mod common;
use common::*;

const GOOD: &str = r#"
[run]
name = "t"
[grains]
count = 50
[box]
size = [0.005, 0.005, 0.005]
"#;

fn check_text(text: &str) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("case.toml");
    std::fs::write(&p, text).unwrap();
    let (ok, _out, err) = run_bin(&["check", p.to_str().unwrap()]);
    (ok, err)
}

#[test]
fn a_good_file_passes_check() {
    let (ok, err) = check_text(GOOD);
    assert!(ok, "{err}");
}

/// Every shipped case passes `check`. The cases that read the `packing.txt` another shipped case
/// writes are refused, naming the path, until that case has run; they are then checked on a
/// packing of their own, written for the test.
#[test]
fn shipped_cases_pass_check() {
    let dir = tempfile::tempdir().unwrap();
    let pk = dir.path().join("packing.txt");
    write_packing(&pk, &packing(300, 7));
    for f in std::fs::read_dir(root().join("cases")).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let (ok, _, err) = run_bin(&["check", p.to_str().unwrap()]);
            if ok {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            // The packing another shipped case writes: `path = "../out/CASE/packing.txt"`.
            let produced = text
                .split('"')
                .find(|s| s.starts_with("../out/") && s.ends_with("/packing.txt"))
                .unwrap_or_else(|| panic!("{}: {err}", p.display()));
            assert!(err.contains("protocol.initial.path") && err.contains(&produced[3..]), "{}: {err}", p.display());
            let copy = dir.path().join(p.file_name().unwrap());
            // A free plate's load is set for the section of the case's own packing (10 Pa on it);
            // on the test's smaller packing the same force would press the grains beyond Hertz's
            // range, so the copy takes a light one.
            let own = text.replace(produced, pk.to_str().unwrap());
            let light_plate = |l: &str| match (l.contains("mode = \"free\""), l.find("load = ")) {
                (true, Some(i)) => {
                    let rest = &l[i + 7..];
                    let end = rest.find([' ', ',', '}']).unwrap_or(rest.len());
                    format!("{}1e-6{}", &l[..i + 7], &rest[end..])
                }
                _ => l.to_string(),
            };
            let own = own.lines().map(light_plate).collect::<Vec<_>>().join("\n");
            std::fs::write(&copy, own).unwrap();
            let (ok, _, err) = run_bin(&["check", copy.to_str().unwrap()]);
            assert!(ok, "{} on a packing of its own: {err}", p.display());
        }
    }
}

#[test]
fn each_bad_value_is_refused_with_key_value_and_range() {
    // (replacement TOML, words the message must contain)
    let cases: &[(&str, &[&str])] = &[
        ("[grains]\ncount = 50\ncolour = 3\n", &["unknown field", "colour"]),
        ("[grains]\ncount = \"many\"\n", &["count", "invalid type"]),
        ("[grains]\ncount = 50\ndiameter = -1.0\n", &["grains.diameter", "-1", "> 0"]),
        ("[grains]\ncount = 50\ndiameter = 0.0\n", &["grains.diameter", "0", "> 0"]),
        ("[grains]\ncount = 50\npoisson_ratio = 0.5\n", &["grains.poisson_ratio", "0.5", "(0, 0.5)"]),
        ("[grains]\ncount = 50\npoisson_ratio = 0.0\n", &["grains.poisson_ratio", "(0, 0.5)"]),
        ("[grains]\ncount = 50\nfriction_deg = 90.0\n", &["grains.friction_deg", "90", "[0, 90)"]),
        ("[grains]\ncount = 50\nfriction_deg = -1.0\n", &["grains.friction_deg", "[0, 90)"]),
        ("[grains]\ncount = 50\nyoung_modulus = nan\n", &["grains.young_modulus", "NaN"]),
        ("[grains]\ncount = 50\ndensity = inf\n", &["grains.density", "inf"]),
        ("[grains]\ncount = 5000000\n", &["grains.count", "5000000", "too many grains"]),
        ("[grains]\ncount = 50\n[dem]\ntime_step_safety = 1.5\n", &["dem.time_step_safety", "1.5", "[1e-5, 1]"]),
        ("[grains]\ncount = 50\n[dem]\ndamping = { model = \"viscous\", restitution = 1.2 }\n", &["dem.damping.restitution", "1.2"]),
        ("[grains]\ncount = 50\n[dem]\ndamping = { model = \"sticky\" }\n", &["unknown variant", "sticky"]),
        ("[grains]\ncount = 50\n[forces]\nfluid = true\ninterface = \"bishop\"\n", &["forces.interface", "bishop", "water", "wetted", "full"]),
        ("[grains]\ncount = 50\n[forces]\ndem_step_halvings = 21\n", &["forces.dem_step_halvings", "21", "[0, 20]"]),
        ("[grains]\ncount = 50\n[box.walls]\nz_max = { mode = \"servo\", stress = -10.0 }\n", &["box.walls.z_max.stress", "-10"]),
        ("[grains]\ncount = 50\n[box.walls]\nz_max = { mode = \"servo\", stres = 10.0 }\n", &["stres"]),
        ("[grains]\ncount = 50\n[protocol.procedure]\nkind = \"compaction\"\n", &["protocol.procedure.kind", "servo"]),
    ];
    for (text, words) in cases {
        let full = format!("[run]\nname = \"t\"\n[box]\nsize = [0.005, 0.005, 0.005]\n{text}");
        // Sections may repeat [box] above; TOML forbids that, so put box keys inline when needed.
        let full = if text.contains("[box.walls]") { full.replace("[box]\nsize = [0.005, 0.005, 0.005]\n", "") } else { full };
        let (ok, err) = check_text(&full);
        assert!(!ok, "accepted a bad file:\n{full}");
        for w in *words {
            assert!(err.contains(w), "message for\n{full}\nlacks `{w}`: {err}");
        }
    }
}

#[test]
fn missing_file_is_a_clear_error() {
    let (ok, _, err) = run_bin(&["check", "/nonexistent/case.toml"]);
    assert!(!ok);
    assert!(err.contains("/nonexistent/case.toml"), "{err}");
}
