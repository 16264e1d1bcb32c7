//! Fuzz harness for hostile input (issue 11): generated case files and packing files must never
//! crash, hang or produce silent nonsense.
//!
//! **Inputs.** Case files are mutations of the shipped cases (`cases/*.toml`) and of five small
//! synthetic ones: keys dropped, values replaced by extremes (0, -1, 1e-300, 1e300, NaN, infinity,
//! i64::MAX), NaN-like strings, huge and wrong-length arrays, wrong types, unknown keys added to
//! tables and to inline (tagged) tables, random enum words, keys of the case format set where the
//! seed lacks them, and broken TOML text (inserted, deleted, duplicated lines, truncation, odd
//! number literals). Packing files are a small jittered lattice of grains with a `# box` line,
//! then mutated: random lines, the box line dropped or broken, grains moved outside the box or far
//! from the origin, NaN, huge, tiny, zero and negative radii, duplicate grains, empty files, CRLF,
//! invalid UTF-8.
//!
//! **Properties.** In process, through the library (`Case::from_toml_str`, `packing_txt::read`,
//! `Simulation::derived`):
//! - no panic, and an answer within 10 s;
//! - every refusal names a key (`grains.diameter`, in backticks, as `CaseError` writes it) or a
//!   line (TOML errors say `line N`); a packing file's refusal names the file and a line;
//! - what must be refused is: a key that the parsed case does not hold when written back (an
//!   ignored unknown key, a 4-element 3-vector cut to 3), a `run.name` that leaves the output
//!   folder, a time step that is not a finite positive number or above the critical step.
//!
//! Then a subset of the accepted inputs runs in the binary with tight caps (`run.max_steps <= 20`,
//! at most 400 grains, `flow.dynamic.max_steps <= 20`, a timeout, default 20 s, and 2 GB of
//! resident memory, both enforced by killing the process group): no panic (exit code 101 or
//! "panicked" on stderr), no signal, no hang, an error message on every non-zero exit, a
//! `summary.json` on success without any non-finite number (serde_json writes NaN and infinity as
//! `null`) and with porosities in [0, 1], and no run that silently accepts a packing with grains
//! outside or larger than its box, or without a box line.
//!
//! **Known failures.** The findings of issue 11 that are being fixed elsewhere are listed in
//! [`known`]: they are counted and reported; since the case checks of issue 11 landed they all
//! pass, and they fail the test again unless `SWELL_FUZZ_STRICT=0`.
//! Every other failure fails it, with a shrunk reproducer. `known_reproducers_fail_only_as_known`
//! runs the issue's reproducers and says which are fixed. When a fix lands, run with
//! `SWELL_FUZZ_STRICT=1` and remove its entry.
//!
//! **Knobs** (environment): `SWELL_FUZZ_CASES` (in-process case files, default 200),
//! `SWELL_FUZZ_PACKINGS` (in-process packing files, default 100), `SWELL_FUZZ_RUNS` (binary runs,
//! half cases, half packings, default 10), `SWELL_FUZZ_SEED` (default 11; the default runs are
//! deterministic), `SWELL_FUZZ_TIMEOUT_S` (default 20), `SWELL_FUZZ_SHRINK_RUNS` (binary re-runs
//! allowed to shrink each new finding of a binary run, default 0), `SWELL_FUZZ_STRICT`,
//! `SWELL_FUZZ_REPORT` (a directory: each test writes its counts and reproducers there as
//! markdown). How to run it longer: docs/validation.md, "Fuzz harness (issue 11)".

mod common;
use common::{bin, root};

use proptest::collection::vec;
use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::strategy::ValueTree;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use swell_hpc::case::{Case, InitialSpec};
use swell_hpc::io::packing_txt::{self, TextPacking};
use swell_hpc::sim::Simulation;
use toml::Value;

// ------------------------------------------------------------------------------------------------
// Knobs
// ------------------------------------------------------------------------------------------------

fn knob(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.trim().parse().ok()).unwrap_or(default)
}

/// Known findings fail the test too, unless `SWELL_FUZZ_STRICT=0` (every finding of [`known`] is
/// fixed since the case checks of issue 11 landed; the list stays for findings in progress).
fn strict() -> bool {
    std::env::var("SWELL_FUZZ_STRICT").map_or(true, |v| v.trim() != "0")
}

/// A seeded runner: the same `SWELL_FUZZ_SEED` gives the same inputs. `stream` separates the
/// tests' sequences.
fn seeded_runner(stream: u64) -> TestRunner {
    let seed = knob("SWELL_FUZZ_SEED", 11) ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let mut bytes = [0u8; 32];
    for (k, chunk) in bytes.chunks_mut(8).enumerate() {
        chunk.copy_from_slice(&seed.wrapping_add(k as u64).to_le_bytes());
    }
    TestRunner::new_with_rng(Config::default(), TestRng::from_seed(RngAlgorithm::ChaCha, &bytes))
}

// ------------------------------------------------------------------------------------------------
// Panics in worker threads: the location is kept, the default hook's print is skipped
// ------------------------------------------------------------------------------------------------

thread_local! {
    static WORKER: RefCell<bool> = const { RefCell::new(false) };
    static LAST_PANIC: RefCell<String> = const { RefCell::new(String::new()) };
}

fn install_panic_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if WORKER.with(|w| *w.borrow()) {
                let loc = info.location().map(|l| format!("{}:{}", l.file(), l.line())).unwrap_or_default();
                LAST_PANIC.with(|p| *p.borrow_mut() = format!("panicked at {loc}"));
            } else {
                default(info);
            }
        }));
    });
}

fn payload(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default()
}

/// Runs `f` on a worker thread: `Ok(value)`, `Err(Some(panic message with location))`, or
/// `Err(None)` if it did not answer within `limit` (the thread is then left behind).
fn guarded<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> Result<T, Option<String>> {
    install_panic_hook();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        WORKER.with(|w| *w.borrow_mut() = true);
        let r = catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
            let at = LAST_PANIC.with(|l| l.borrow().clone());
            format!("{at}: {}", payload(&*p))
        });
        let _ = tx.send(r);
    });
    match rx.recv_timeout(limit) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(msg)) => Err(Some(msg)),
        Err(_) => Err(None),
    }
}

// ------------------------------------------------------------------------------------------------
// TOML documents
// ------------------------------------------------------------------------------------------------

type KeyPath = Vec<String>;

fn dotted(p: &[String]) -> String {
    p.join(".")
}

/// Every leaf of a document, with its path; arrays and empty tables are leaves.
fn leaves(v: &Value, prefix: &mut KeyPath, out: &mut Vec<(KeyPath, Value)>) {
    match v {
        Value::Table(t) if !t.is_empty() => {
            for (k, x) in t {
                prefix.push(k.clone());
                leaves(x, prefix, out);
                prefix.pop();
            }
        }
        _ if !prefix.is_empty() => out.push((prefix.clone(), v.clone())),
        _ => {}
    }
}

fn all_leaves(v: &Value) -> Vec<(KeyPath, Value)> {
    let mut out = Vec::new();
    leaves(v, &mut Vec::new(), &mut out);
    out
}

/// Every table of a document (the root first), with its path.
fn tables(v: &Value, prefix: &mut KeyPath, out: &mut Vec<KeyPath>) {
    if let Value::Table(t) = v {
        out.push(prefix.clone());
        for (k, x) in t {
            prefix.push(k.clone());
            tables(x, prefix, out);
            prefix.pop();
        }
    }
}

fn all_tables(v: &Value) -> Vec<KeyPath> {
    let mut out = Vec::new();
    tables(v, &mut Vec::new(), &mut out);
    out
}

/// Every key of a document, leaf or table (not the root).
fn all_keys(v: &Value) -> Vec<KeyPath> {
    let mut out: Vec<KeyPath> = all_tables(v).into_iter().filter(|p| !p.is_empty()).collect();
    out.extend(all_leaves(v).into_iter().map(|(p, _)| p));
    out.sort();
    out.dedup();
    out
}

fn get<'a>(v: &'a Value, p: &[String]) -> Option<&'a Value> {
    p.iter().try_fold(v, |v, k| v.as_table()?.get(k))
}

fn get_f64(v: &Value, p: &str) -> Option<f64> {
    let path: KeyPath = p.split('.').map(String::from).collect();
    num(get(v, &path)?)
}

fn num(v: &Value) -> Option<f64> {
    match v {
        Value::Float(x) => Some(*x),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Sets `p` to `x`, creating (or replacing by) tables on the way.
fn set_at(root: &mut Value, p: &[String], x: Value) {
    let mut cur = root;
    for k in &p[..p.len() - 1] {
        if !cur.is_table() {
            *cur = Value::Table(toml::Table::new());
        }
        cur = cur.as_table_mut().unwrap().entry(k.clone()).or_insert_with(|| Value::Table(toml::Table::new()));
    }
    if !cur.is_table() {
        *cur = Value::Table(toml::Table::new());
    }
    cur.as_table_mut().unwrap().insert(p[p.len() - 1].clone(), x);
}

fn remove_at(root: &mut Value, p: &[String]) {
    let Some((last, parent)) = p.split_last() else { return };
    let mut cur = root;
    for k in parent {
        match cur.as_table_mut().and_then(|t| t.get_mut(k)) {
            Some(next) => cur = next,
            None => return,
        }
    }
    if let Some(t) = cur.as_table_mut() {
        t.remove(last);
    }
}

/// A short form of a value for descriptions.
fn short(v: &Value) -> String {
    match v {
        Value::Array(a) if a.len() > 6 => format!("[{} x {}]", a.len(), a.first().map(short).unwrap_or_default()),
        Value::String(s) if s.chars().count() > 40 => format!("\"{}...\" ({} chars)", s.chars().take(12).collect::<String>(), s.chars().count()),
        _ => v.to_string(),
    }
}

/// Keys whose value selects an enum variant (the tag of an internally tagged table).
const TAGS: [&str; 4] = ["kind", "mode", "model", "type"];

fn is_tagged(t: &Value) -> bool {
    t.as_table().is_some_and(|t| TAGS.iter().any(|k| t.contains_key(*k)))
}

// ------------------------------------------------------------------------------------------------
// The fixture: seeds, the catalog of keys, a valid packing file
// ------------------------------------------------------------------------------------------------

/// Small synthetic seeds (first, so that shrinking ends on them), beside the shipped cases.
/// `PACKING` is replaced by the fixture's packing file.
const SYNTHETIC: &[(&str, &str)] = &[
    ("small-dynamics", "[run]\nname = \"t\"\nmax_steps = 20\n[grains]\ncount = 50\n[box]\nsize = [0.005, 0.005, 0.005]\n"),
    (
        "small-compaction",
        r#"[run]
name = "c"
max_steps = 20
[grains]
count = 50
diameter_spread = 0.2
[box]
size = [0.005, 0.005, 0.005]
[box.walls]
x_min = { mode = "servo", stress = 10.0 }
z_max = { mode = "servo", stress = 10.0 }
[protocol.procedure]
kind = "compaction"
target_porosity = 0.38
check_interval = 5
"#,
    ),
    (
        "small-free-wall",
        r#"[run]
name = "f"
max_steps = 20
end_time = 1.0
[grains]
count = 40
initial_speed = 0.01
[box]
size = [0.004, 0.004, 0.008]
wall_young_modulus = 1e5
[box.walls]
x_min = { mode = "open" }
z_max = { mode = "free", mass = 1e-4, load = 1e-4 }
[dem]
gravity = [0.0, 0.0, -9.81]
damping = { model = "viscous", restitution = 0.5 }
critical_step = "p_wave"
[checkpoint]
every_steps = 10
sim_interval = 1e-3
"#,
    ),
    (
        "rigid-saturated",
        r#"[run]
name = "s"
max_steps = 0
[grains]
diameter = 2e-4
[protocol]
initial = { kind = "file", path = "PACKING" }
[output]
final_packing = false
[pores]
merge = true
[flow]
walls.z_min = { kind = "water", table = [[0.0, 1.0], [1.0, 2.0]] }
walls.z_max = { kind = "water", pressure = 0.0 }
floating = "exclude"
clamp = {}
solver = { method = { type = "gmres", restart = 10 }, tolerance = 1e-10 }
"#,
    ),
    (
        "rigid-dynamic",
        r#"[run]
name = "d"
max_steps = 0
[grains]
diameter = 2e-4
[protocol]
initial = { kind = "file", path = "PACKING" }
[output]
final_packing = false
timeseries_every = 5
[pores]
[flow]
model = "dynamic"
walls.z_max = { kind = "air", pressure = 0.0 }
walls.z_min = { kind = "water", pressure = -5000.0 }
[flow.dynamic]
max_steps = 20
"#,
    ),
];

/// Keys of the case format that the default case does not write: optional keys and the keys of
/// the other enum variants. With the default case (every section present) they make the catalog
/// of keys that `Set` mutations draw from.
const EXTRA_KEYS: &str = r#"
[run]
end_time = 1.0
[box]
wall_young_modulus = 1e4
wall_poisson_ratio = 0.3
wall_friction_deg = 5.0
[box.walls]
x_min = { mode = "servo", stress = 10.0 }
x_max = { mode = "free", mass = 1e-3, load = 0.0 }
[dem]
time_step = 1e-5
damping = { model = "viscous", restitution = 0.5 }
[protocol]
initial = { kind = "file", path = "packing.txt" }
[protocol.procedure]
kind = "compaction"
stress_tolerance = 0.01
unbalanced_tolerance = 0.01
compaction_friction_deg = 1.0
target_porosity = 0.38
check_interval = 100
servo_gain = 0.5
max_wall_speed = 0.02
[checkpoint]
sim_interval = 0.1
[flow]
clamp = { min = 1e-4, max = 1e2 }
walls.x_min = { kind = "water", pressure = 1.0, table = [[0.0, 0.0], [1.0, 1.0]] }
walls.y_min = { kind = "air", pressure = 0.0 }
solver.method = { type = "gmres", restart = 30 }
[flow.quasi_static]
pc_max = 1e4
"#;

/// Grain radius of the generated packings [m] (the 2e-4 m diameter of `tests/common`'s rigid cases).
const R0: f64 = 1e-4;

struct Fixture {
    _tmp: tempfile::TempDir,
    dir: PathBuf,
    seeds: Vec<(String, Value)>,
    /// Every leaf key of the case format, with a value of its type.
    catalog: Vec<(KeyPath, Value)>,
    /// Every key and table of the case format, dotted.
    keys: BTreeSet<String>,
}

impl Fixture {
    fn new() -> Fixture {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        let packing = dir.join("base-packing.txt");
        std::fs::write(&packing, packing_lines(&lattice(64, 7)).join("\n")).unwrap();
        let point_at_packing = |v: &mut Value| {
            if get(v, &["protocol".into(), "initial".into(), "kind".into()]).and_then(Value::as_str) == Some("file") {
                set_at(v, &["protocol".into(), "initial".into(), "path".into()], Value::String(packing.display().to_string()));
            }
        };
        let mut seeds = Vec::new();
        for (name, text) in SYNTHETIC {
            let mut v = Value::Table(toml::from_str(text).unwrap_or_else(|e| panic!("seed {name}: {e}")));
            point_at_packing(&mut v);
            seeds.push((name.to_string(), v));
        }
        let mut shipped: Vec<PathBuf> = std::fs::read_dir(root().join("cases"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        shipped.sort();
        for p in shipped {
            let text = std::fs::read_to_string(&p).unwrap();
            let mut v = Value::Table(toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display())));
            point_at_packing(&mut v);
            seeds.push((format!("cases/{}", p.file_name().unwrap().to_string_lossy()), v));
        }

        let mut full = Case::default();
        full.pores = Some(Default::default());
        full.flow = Some(Default::default());
        let defaults = Value::try_from(&full).expect("the default case serialises");
        let extra = Value::Table(toml::from_str(EXTRA_KEYS).unwrap());
        let mut catalog: Vec<(KeyPath, Value)> = Vec::new();
        for (p, v) in all_leaves(&defaults).into_iter().chain(all_leaves(&extra)) {
            if !catalog.iter().any(|(q, _)| *q == p) {
                catalog.push((p, v));
            }
        }
        let mut keys = BTreeSet::new();
        for doc in std::iter::once(&defaults).chain(std::iter::once(&extra)).chain(seeds.iter().map(|(_, v)| v)) {
            for p in all_keys(doc) {
                keys.insert(dotted(&p));
            }
        }
        Fixture { _tmp: tmp, dir, seeds, catalog, keys }
    }
}

// ------------------------------------------------------------------------------------------------
// Case-file mutations
// ------------------------------------------------------------------------------------------------

/// Enum words of the case format, and hostile strings.
const WORDS: &[&str] = &[
    "random", "file", "fixed", "servo", "free", "open", "none", "viscous", "local", "dynamics", "compaction", "rayleigh",
    "p_wave", "x", "y", "z", "in_network", "excluded", "inscribed", "mayer_stowe_princen", "combine", "first",
    "saturated", "quasi_static", "dynamic", "no_flow", "water", "air", "error", "exclude", "events", "accuracy",
    "reference", "pcg", "gmres", "flexgmres", "direct", "falgout", "pmis", "hmis", "classical", "standard", "ext+i",
    "symmetric-gauss-seidel", "l1-symmetric-gauss-seidel", "l1-jacobi", "chebyshev",
];
const HOSTILE: &[&str] = &[
    "", " ", "NaN", "nan", "inf", "-inf", "1e999", "1e-300", "../../escape", "/tmp/swell-fuzz-absolute", "a/b", "..", ".",
    "Random", "SERVO", "random ", "servo\u{0}", "\u{fffd}\u{1F600}", "0x10",
];

fn extreme_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => select(vec![
            0.0, -0.0, -1.0, 1.0, 1e-300, -1e-300, 1e300, -1e300, 1e-20, 5e-324, f64::MAX, f64::MIN_POSITIVE, f64::NAN,
            f64::INFINITY, f64::NEG_INFINITY, 0.5, 1.0 - 1e-12, 2.0, 1e6, 1e-6, 1e12, 1e-12, 3.0, 100.0,
        ]),
        1 => any::<f64>(),
        1 => -10.0..10.0f64,
    ]
}

fn extreme_i64() -> impl Strategy<Value = i64> {
    prop_oneof![
        4 => select(vec![0i64, -1, 1, 2, 3, 20, i64::MAX, i64::MIN, 1 << 53, 1 << 32, 1_000_000_000_000, 5_000_000]),
        1 => any::<i64>(),
        1 => 0..100i64,
    ]
}

fn word() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => select(WORDS).prop_map(String::from),
        2 => select(HOSTILE).prop_map(String::from),
        1 => proptest::string::string_regex("[a-z_+-]{0,12}").unwrap(),
        1 => Just("x".repeat(5000)),
    ]
}

fn any_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => extreme_f64().prop_map(Value::Float),
        2 => extreme_i64().prop_map(Value::Integer),
        1 => any::<bool>().prop_map(Value::Boolean),
        2 => word().prop_map(Value::String),
        1 => vec(extreme_f64().prop_map(Value::Float), 0..6).prop_map(Value::Array),
        1 => select(vec![10_000usize, 100_000]).prop_map(|n| Value::Array(vec![Value::Float(1.0); n])),
        1 => (select(TAGS.to_vec()), word(), extreme_f64()).prop_map(|(tag, w, x)| {
            let mut t = toml::Table::new();
            t.insert(tag.into(), Value::String(w));
            t.insert("bogus".into(), Value::Float(x));
            Value::Table(t)
        }),
        1 => Just(Value::Table(toml::Table::new())),
        1 => Just(Value::Array(vec![Value::String("a".into()), Value::Integer(1), Value::Table(toml::Table::new())])),
    ]
}

/// A replacement value: of the type of the value it replaces (`typed`), or anything.
#[derive(Debug, Clone)]
struct Repl {
    typed: bool,
    float: f64,
    int: i64,
    word: String,
    array_len: usize,
    any: Value,
}

fn repl() -> impl Strategy<Value = Repl> {
    (
        proptest::bool::weighted(0.7),
        extreme_f64(),
        extreme_i64(),
        word(),
        prop_oneof![6 => Just(3usize), 1 => 0usize..3, 1 => Just(4usize), 1 => Just(10_000usize)],
        any_value(),
    )
        .prop_map(|(typed, float, int, word, array_len, any)| Repl { typed, float, int, word, array_len, any })
}

impl Repl {
    fn value_for(&self, old: Option<&Value>) -> Value {
        if !self.typed {
            return self.any.clone();
        }
        match old {
            Some(Value::Float(_)) => Value::Float(self.float),
            Some(Value::Integer(_)) => Value::Integer(self.int),
            Some(Value::Boolean(b)) => Value::Boolean(!b),
            Some(Value::String(_)) => Value::String(self.word.clone()),
            Some(Value::Array(a)) => {
                let elem = match a.first() {
                    Some(Value::Array(row)) => Value::Array(vec![Value::Float(self.float); row.len()]),
                    _ => Value::Float(self.float),
                };
                let mut out = a.clone();
                if self.array_len == a.len() && !a.is_empty() {
                    out[self.int.unsigned_abs() as usize % a.len()] = elem;
                } else {
                    out.resize(self.array_len, elem);
                }
                Value::Array(out)
            }
            Some(t @ Value::Table(_)) if is_tagged(t) => {
                let tag = TAGS.iter().find(|k| t.as_table().unwrap().contains_key(**k)).unwrap();
                let mut n = toml::Table::new();
                n.insert(tag.to_string(), Value::String(self.word.clone()));
                Value::Table(n)
            }
            _ => self.any.clone(),
        }
    }
}

#[derive(Debug, Clone)]
enum Mutation {
    /// Remove a key (a leaf or a whole table) of the document.
    Drop(Index),
    /// Replace a leaf of the document.
    Replace(Index, Repl),
    /// Set a key of the catalog, creating its tables: how keys absent from a seed get extremes.
    Set(Index, Repl),
    /// Add a key to a table of the document (also an inline or tagged table); mostly unknown keys.
    Add(Index, String, Repl),
}

fn added_key() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => select(vec!["bogus", "colour", "Diameter", "x_mim", "sizes", "fraction", "stress", "restitution", "kind", "path", "pressure", "restart"])
            .prop_map(String::from),
        1 => proptest::string::string_regex("[a-z_]{1,10}").unwrap(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        2 => any::<Index>().prop_map(Mutation::Drop),
        4 => (any::<Index>(), repl()).prop_map(|(i, r)| Mutation::Replace(i, r)),
        3 => (any::<Index>(), repl()).prop_map(|(i, r)| Mutation::Set(i, r)),
        2 => (any::<Index>(), added_key(), repl()).prop_map(|(i, k, r)| Mutation::Add(i, k, r)),
    ]
}

/// Edits of the TOML text after the document is written.
#[derive(Debug, Clone)]
enum TextMut {
    Insert(Index, String),
    Delete(Index),
    Duplicate(Index),
    Truncate(Index),
    /// Replace the k-th number literal.
    Number(Index, &'static str),
}

const INSERTED_LINES: &[&str] = &[
    "[grains]", "[run]", "[[run]]", "x =", "= 1", "diameter = 1e-300", "count = 1e400", "grains.diameter = nan", "[box",
    "size = [1, 2", "\"unterminated", "key = 'a' 'b'", "[protocol.procedure]\nkind = \"bogus\"",
    "walls.x_min = { mode = \"servo\", stress = 10.0, bogus = 1 }", "\u{feff}", "\t", "# comment", "a.b.c.d.e = 1",
];
const NUMBER_LITERALS: &[&str] = &["1e999", "nan", "-inf", "0x10", "1_000", "00", "1e-400", "99999999999999999999999", "-0", "+inf", ".5", "5.", "1e"];

fn text_mut() -> impl Strategy<Value = TextMut> {
    prop_oneof![
        2 => (any::<Index>(), prop_oneof![3 => select(INSERTED_LINES).prop_map(String::from), 1 => proptest::string::string_regex("[ -~]{0,30}").unwrap()])
            .prop_map(|(i, l)| TextMut::Insert(i, l)),
        1 => any::<Index>().prop_map(TextMut::Delete),
        1 => any::<Index>().prop_map(TextMut::Duplicate),
        1 => any::<Index>().prop_map(TextMut::Truncate),
        2 => (any::<Index>(), select(NUMBER_LITERALS)).prop_map(|(i, s)| TextMut::Number(i, s)),
    ]
}

#[derive(Debug, Clone)]
struct CaseInput {
    /// The seed document, modulo the number of seeds.
    seed: usize,
    muts: Vec<Mutation>,
    text: Vec<TextMut>,
}

fn case_input(text_edits: bool) -> BoxedStrategy<CaseInput> {
    let text = if text_edits { prop_oneof![4 => Just(vec![]), 1 => vec(text_mut(), 1..3)].boxed() } else { Just(vec![]).boxed() };
    (any::<usize>(), vec(mutation(), 1..4), text).prop_map(|(seed, muts, text)| CaseInput { seed, muts, text }).boxed()
}

/// A generated case file.
#[derive(Debug, Clone)]
struct Generated {
    seed: String,
    /// The document after the value mutations (before text edits).
    doc: Value,
    text: String,
    /// What was done, in words.
    applied: Vec<String>,
    /// The keys the value mutations touched.
    touched: Vec<String>,
}

impl Generated {
    fn describe(&self) -> String {
        format!("seed `{}`; {}", self.seed, self.applied.join("; "))
    }
}

impl Fixture {
    fn generate(&self, input: &CaseInput) -> Option<Generated> {
        let (name, seed) = &self.seeds[input.seed % self.seeds.len()];
        let mut doc = seed.clone();
        let mut applied = Vec::new();
        let mut touched = Vec::new();
        for m in &input.muts {
            match m {
                Mutation::Drop(i) => {
                    let keys = all_keys(&doc);
                    if keys.is_empty() {
                        continue;
                    }
                    let p = i.get(&keys).clone();
                    remove_at(&mut doc, &p);
                    applied.push(format!("drop `{}`", dotted(&p)));
                    touched.push(dotted(&p));
                }
                Mutation::Replace(i, r) => {
                    let ls = all_leaves(&doc);
                    if ls.is_empty() {
                        continue;
                    }
                    let (p, old) = i.get(&ls).clone();
                    let v = r.value_for(Some(&old));
                    applied.push(format!("replace `{}` = {} by {}", dotted(&p), short(&old), short(&v)));
                    touched.push(dotted(&p));
                    set_at(&mut doc, &p, v);
                }
                Mutation::Set(i, r) => {
                    let (p, example) = i.get(&self.catalog).clone();
                    let old = get(&doc, &p).cloned().unwrap_or(example);
                    let v = r.value_for(Some(&old));
                    applied.push(format!("set `{}` = {}", dotted(&p), short(&v)));
                    touched.push(dotted(&p));
                    set_at(&mut doc, &p, v);
                }
                Mutation::Add(i, key, r) => {
                    let ts = all_tables(&doc);
                    let mut p = i.get(&ts).clone();
                    p.push(key.clone());
                    let v = r.value_for(get(&doc, &p));
                    applied.push(format!("add `{}` = {}", dotted(&p), short(&v)));
                    touched.push(dotted(&p));
                    set_at(&mut doc, &p, v);
                }
            }
        }
        let mut text = toml::to_string(doc.as_table()?).ok()?;
        for t in &input.text {
            let mut lines: Vec<String> = text.lines().map(String::from).collect();
            match t {
                TextMut::Insert(i, l) => {
                    let k = i.index(lines.len() + 1);
                    lines.insert(k, l.clone());
                    applied.push(format!("text: insert line {} `{}`", k + 1, l.escape_debug()));
                }
                TextMut::Delete(i) if !lines.is_empty() => {
                    let k = i.index(lines.len());
                    applied.push(format!("text: delete line {} `{}`", k + 1, lines[k]));
                    lines.remove(k);
                }
                TextMut::Duplicate(i) if !lines.is_empty() => {
                    let k = i.index(lines.len());
                    applied.push(format!("text: duplicate line {} `{}`", k + 1, lines[k]));
                    lines.insert(k, lines[k].clone());
                }
                TextMut::Truncate(i) => {
                    let n = text.chars().count();
                    let k = i.index(n + 1);
                    applied.push(format!("text: truncate at character {k} of {n}"));
                    lines = text.chars().take(k).collect::<String>().lines().map(String::from).collect();
                }
                TextMut::Number(i, lit) => {
                    let spans = number_spans(&text);
                    if spans.is_empty() {
                        continue;
                    }
                    let (a, b) = *i.get(&spans);
                    applied.push(format!("text: number `{}` -> `{lit}`", &text[a..b]));
                    text = format!("{}{lit}{}", &text[..a], &text[b..]);
                    continue;
                }
                _ => continue,
            }
            text = lines.join("\n") + "\n";
        }
        Some(Generated { seed: name.clone(), doc, text, applied, touched })
    }
}

/// Byte spans of the number literals of a TOML text (a digit and what may follow it).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut k = 0;
    while k < b.len() {
        let starts = b[k].is_ascii_digit() && (k == 0 || !(b[k - 1].is_ascii_alphanumeric() || b[k - 1] == b'_' || b[k - 1] == b'"'));
        if starts {
            let a = k;
            while k < b.len() && (b[k].is_ascii_digit() || matches!(b[k], b'.' | b'e' | b'E' | b'+' | b'-' | b'_')) {
                k += 1;
            }
            let a = if a > 0 && b[a - 1] == b'-' { a - 1 } else { a };
            out.push((a, k));
        } else {
            k += 1;
        }
    }
    out
}

// ------------------------------------------------------------------------------------------------
// Packing files
// ------------------------------------------------------------------------------------------------

/// `n` grains of radius R0 on a jittered cubic lattice (spacing 2.2 R0, no overlap), and the box.
fn lattice(n: usize, seed: u64) -> (Vec<[f64; 4]>, [f64; 6]) {
    let k = ((n as f64).cbrt().ceil() as usize).max(1);
    let s = 2.2 * R0;
    let l = k as f64 * s;
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut jitter = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1 * R0
    };
    let mut g = Vec::with_capacity(n);
    'fill: for iz in 0..k {
        for iy in 0..k {
            for ix in 0..k {
                if g.len() == n {
                    break 'fill;
                }
                let c = [ix, iy, iz].map(|i| (i as f64 + 0.5) * s);
                g.push([c[0] + jitter(), c[1] + jitter(), c[2] + jitter(), R0]);
            }
        }
    }
    (g, [0.0, 0.0, 0.0, l, l, l])
}

fn packing_lines((grains, b): &(Vec<[f64; 4]>, [f64; 6])) -> Vec<String> {
    let mut lines = vec!["# swell-hpc packing (fuzz): x y z r [m]".to_string()];
    lines.push(format!("# box {:?} {:?} {:?} {:?} {:?} {:?}", b[0], b[1], b[2], b[3], b[4], b[5]));
    lines.extend(grains.iter().map(|g| format!("{:?} {:?} {:?} {:?}", g[0], g[1], g[2], g[3])));
    lines
}

#[derive(Debug, Clone, Copy)]
enum RadiusKind {
    Huge,
    Tiny,
    Denormal,
    Zero,
    Negative,
    NaN,
    Inf,
    LargerThanBox,
    HalfBox,
}

#[derive(Debug, Clone)]
enum GrainMut {
    /// Move the grain by this many box edges along x.
    Outside(f64),
    Radius(RadiusKind),
    /// Replace one coordinate's text.
    Coord(usize, &'static str),
    /// Make it a copy of another grain.
    CopyOf(Index),
    /// Add a smaller grain at the same centre.
    SameCentre,
}

#[derive(Debug, Clone)]
enum BoxKind {
    Five,
    Reversed,
    NaN,
    Inf,
    Tiny,
    Huge,
    Offset,
    Bare,
    NoSpace,
    Upper,
    Word,
    Twice,
}

#[derive(Debug, Clone)]
enum PackMut {
    DropBox,
    BoxLine(BoxKind),
    Insert(Index, &'static str),
    Delete(Index),
    Grain(Index, GrainMut),
    DuplicateAll,
    Translate(f64),
    Truncate(Index),
    Empty,
    CrLf,
    NonUtf8(Index),
}

const PACKING_LINES: &[&str] = &[
    "nan nan nan nan", "0 0 0", "0 0 0 0 0", "1e300 0 0 1e-4", "0 0 0 1e300", "0 0 0 1e-300", "0 0 0 0", "0 0 0 -1",
    "1e999 0 0 1", "0x10 0 0 1", "\t1e-4\t1e-4\t1e-4\t1e-4", "1e-4,1e-4,1e-4,1e-4", "inf 0 0 1e-4", "-nan 0 0 1e-4",
    "+1e-4 +1e-4 +1e-4 +1e-4", "# box 0 0 0 1 1 1", "#", "   ", "\u{feff}1e-4 1e-4 1e-4 1e-4", "x y z r",
    "1e-4 1e-4 1e-4 1e-4 # comment",
];

fn pack_mut() -> impl Strategy<Value = PackMut> {
    let radius = select(vec![
        RadiusKind::Huge,
        RadiusKind::Tiny,
        RadiusKind::Denormal,
        RadiusKind::Zero,
        RadiusKind::Negative,
        RadiusKind::NaN,
        RadiusKind::Inf,
        RadiusKind::LargerThanBox,
        RadiusKind::HalfBox,
    ]);
    let grain = prop_oneof![
        2 => select(vec![1.5, -0.7, 3.0, 1e3]).prop_map(GrainMut::Outside),
        3 => radius.prop_map(GrainMut::Radius),
        1 => (0usize..3, select(vec!["nan", "inf", "-inf", "1e400", "abc", "", "1e300", "-1e300"])).prop_map(|(a, s)| GrainMut::Coord(a, s)),
        1 => any::<Index>().prop_map(GrainMut::CopyOf),
        1 => Just(GrainMut::SameCentre),
    ];
    let boxes = select(vec![
        BoxKind::Five,
        BoxKind::Reversed,
        BoxKind::NaN,
        BoxKind::Inf,
        BoxKind::Tiny,
        BoxKind::Huge,
        BoxKind::Offset,
        BoxKind::Bare,
        BoxKind::NoSpace,
        BoxKind::Upper,
        BoxKind::Word,
        BoxKind::Twice,
    ]);
    prop_oneof![
        2 => Just(PackMut::DropBox),
        2 => boxes.prop_map(PackMut::BoxLine),
        2 => (any::<Index>(), select(PACKING_LINES)).prop_map(|(i, l)| PackMut::Insert(i, l)),
        1 => any::<Index>().prop_map(PackMut::Delete),
        4 => (any::<Index>(), grain).prop_map(|(i, g)| PackMut::Grain(i, g)),
        1 => Just(PackMut::DuplicateAll),
        1 => select(vec![1e3, 1e6, -1e6]).prop_map(PackMut::Translate),
        1 => any::<Index>().prop_map(PackMut::Truncate),
        1 => Just(PackMut::Empty),
        1 => Just(PackMut::CrLf),
        1 => any::<Index>().prop_map(PackMut::NonUtf8),
    ]
}

#[derive(Debug, Clone)]
struct PackingInput {
    n: usize,
    seed: u64,
    muts: Vec<PackMut>,
    /// The binary-run scenario (see [`SCENARIOS`]).
    scenario: Index,
}

fn packing_input() -> impl Strategy<Value = PackingInput> {
    (prop_oneof![8 => 1usize..150, 1 => Just(2000usize), 1 => Just(0usize)], any::<u64>(), vec(pack_mut(), 1..4), any::<Index>())
        .prop_map(|(n, seed, muts, scenario)| PackingInput { n, seed, muts, scenario })
}

/// A generated packing file.
struct GenPacking {
    bytes: Vec<u8>,
    applied: Vec<String>,
    /// Grains the base lattice had.
    n: usize,
}

fn grain_line_indices(lines: &[String]) -> Vec<usize> {
    (0..lines.len()).filter(|&k| !lines[k].trim().is_empty() && !lines[k].trim_start().starts_with('#')).collect()
}

fn generate_packing(input: &PackingInput) -> GenPacking {
    let base = lattice(input.n, input.seed);
    let l = base.1[3];
    let mut lines = packing_lines(&base);
    let mut applied = vec![format!("{} grains of radius {R0:e} m on a lattice, box edge {l:e} m", input.n)];
    let mut crlf = false;
    let mut non_utf8 = None;
    let mut truncate = None;
    for m in &input.muts {
        match m {
            PackMut::DropBox => {
                lines.retain(|s| !s.starts_with("# box"));
                applied.push("drop the `# box` line".into());
            }
            PackMut::BoxLine(kind) => {
                let line = match kind {
                    BoxKind::Five => format!("# box 0 0 0 {l:?} {l:?}"),
                    BoxKind::Reversed => format!("# box {l:?} {l:?} {l:?} 0 0 0"),
                    BoxKind::NaN => format!("# box 0 0 nan {l:?} {l:?} {l:?}"),
                    BoxKind::Inf => "# box 0 0 0 inf inf inf".to_string(),
                    BoxKind::Tiny => "# box 0 0 0 1e-9 1e-9 1e-9".to_string(),
                    BoxKind::Huge => "# box -1e300 -1e300 -1e300 1e300 1e300 1e300".to_string(),
                    BoxKind::Offset => format!("# box 1e6 1e6 1e6 {:?} {:?} {:?}", 1e6 + l, 1e6 + l, 1e6 + l),
                    BoxKind::Bare => "# box".to_string(),
                    BoxKind::NoSpace => format!("#box 0 0 0 {l:?} {l:?} {l:?}"),
                    BoxKind::Upper => format!("# BOX 0 0 0 {l:?} {l:?} {l:?}"),
                    BoxKind::Word => "# boxes are 1 2 3".to_string(),
                    BoxKind::Twice => format!("# box 0 0 0 {:?} {:?} {:?}", 2.0 * l, 2.0 * l, 2.0 * l),
                };
                applied.push(format!("box line `{line}`"));
                match lines.iter().position(|s| s.starts_with("# box")) {
                    Some(k) if !matches!(kind, BoxKind::Twice) => lines[k] = line,
                    _ => lines.insert(1.min(lines.len()), line),
                }
            }
            PackMut::Insert(i, s) => {
                let k = i.index(lines.len() + 1);
                lines.insert(k, s.to_string());
                applied.push(format!("insert line {} `{}`", k + 1, s.escape_debug()));
            }
            PackMut::Delete(i) if !lines.is_empty() => {
                let k = i.index(lines.len());
                applied.push(format!("delete line {} `{}`", k + 1, lines[k]));
                lines.remove(k);
            }
            PackMut::Grain(i, g) => {
                let idx = grain_line_indices(&lines);
                if idx.is_empty() {
                    continue;
                }
                let k = *i.get(&idx);
                let mut tok: Vec<String> = lines[k].split_whitespace().map(String::from).collect();
                if tok.len() != 4 {
                    continue;
                }
                let val = |s: &str| s.parse::<f64>().unwrap_or(0.0);
                match g {
                    GrainMut::Outside(f) => tok[0] = format!("{:?}", val(&tok[0]) + f * l),
                    GrainMut::Radius(r) => {
                        tok[3] = match r {
                            RadiusKind::Huge => "1e300".into(),
                            RadiusKind::Tiny => "1e-300".into(),
                            RadiusKind::Denormal => "5e-324".into(),
                            RadiusKind::Zero => "0".into(),
                            RadiusKind::Negative => "-1e-4".into(),
                            RadiusKind::NaN => "nan".into(),
                            RadiusKind::Inf => "inf".into(),
                            RadiusKind::LargerThanBox => format!("{:?}", 2.0 * l),
                            RadiusKind::HalfBox => format!("{:?}", 0.6 * l),
                        }
                    }
                    GrainMut::Coord(a, s) => tok[*a] = s.to_string(),
                    GrainMut::CopyOf(j) => {
                        let src = *j.get(&idx);
                        tok = lines[src].split_whitespace().map(String::from).collect();
                    }
                    GrainMut::SameCentre => {
                        let extra = format!("{} {} {} {:?}", tok[0], tok[1], tok[2], 0.5 * val(&tok[3]));
                        applied.push(format!("add a grain at the centre of line {}: `{extra}`", k + 1));
                        lines.insert(k + 1, extra);
                        continue;
                    }
                }
                let new = tok.join(" ");
                applied.push(format!("line {}: `{}` -> `{new}` ({g:?})", k + 1, lines[k]));
                lines[k] = new;
            }
            PackMut::DuplicateAll => {
                let idx = grain_line_indices(&lines);
                let copies: Vec<String> = idx.iter().map(|&k| lines[k].clone()).collect();
                lines.extend(copies);
                applied.push("every grain twice".into());
            }
            PackMut::Translate(d) => {
                for s in lines.iter_mut() {
                    let is_box = s.starts_with("# box");
                    let body = if is_box { &s[5..] } else { s.as_str() };
                    let v: Option<Vec<f64>> = body.split_whitespace().map(|t| t.parse().ok()).collect();
                    match v {
                        Some(v) if is_box && v.len() == 6 => *s = format!("# box {}", v.iter().map(|x| format!("{:?}", x + d)).collect::<Vec<_>>().join(" ")),
                        Some(v) if !is_box && v.len() == 4 => *s = format!("{:?} {:?} {:?} {:?}", v[0] + d, v[1] + d, v[2] + d, v[3]),
                        _ => {}
                    }
                }
                applied.push(format!("translate everything by {d:e} m on each axis"));
            }
            PackMut::Truncate(i) => truncate = Some(*i),
            PackMut::Empty => {
                lines.clear();
                applied.push("empty file".into());
            }
            PackMut::CrLf => crlf = true,
            PackMut::NonUtf8(i) => non_utf8 = Some(*i),
            _ => {}
        }
    }
    let mut bytes = lines.join(if crlf { "\r\n" } else { "\n" }).into_bytes();
    if crlf {
        applied.push("CRLF line ends".into());
    }
    if let Some(i) = truncate {
        let k = i.index(bytes.len() + 1);
        applied.push(format!("truncate at byte {k} of {}", bytes.len()));
        bytes.truncate(k);
    }
    if let Some(i) = non_utf8 {
        let k = i.index(bytes.len() + 1);
        bytes.insert(k, 0xff);
        applied.push(format!("invalid UTF-8 byte 0xff at byte {k}"));
    }
    GenPacking { bytes, applied, n: input.n }
}

/// What an accepted packing holds that a run should not take silently.
#[derive(Debug, Clone, Default)]
struct PackFacts {
    no_box: bool,
    outside: bool,
    larger: bool,
    far: bool,
    duplicate: bool,
    extreme_radius: bool,
}

/// The facts of a packing read with the default box of a case without `[box]` (10 mm cube at 0).
fn pack_facts(p: &TextPacking) -> PackFacts {
    let (lo, hi) = p.bounds.unwrap_or(([0.0; 3], [0.01; 3]));
    let edge_min = (0..3).map(|a| hi[a] - lo[a]).fold(f64::INFINITY, f64::min);
    let edge_max = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    let mut centres: Vec<[u64; 3]> = p.pos.iter().map(|x| [x.x.to_bits(), x.y.to_bits(), x.z.to_bits()]).collect();
    centres.sort();
    PackFacts {
        no_box: p.bounds.is_none(),
        outside: p.pos.iter().any(|x| (0..3).any(|a| x[a] < lo[a] || x[a] > hi[a])),
        larger: p.radius.iter().any(|&r| 2.0 * r >= edge_min),
        far: (0..3).any(|a| lo[a].abs() > 100.0 * edge_max),
        duplicate: centres.windows(2).any(|w| w[0] == w[1]),
        extreme_radius: p.radius.iter().any(|&r| r < 1e-9 * edge_max || r > 1e9 * edge_max),
    }
}

// ------------------------------------------------------------------------------------------------
// Failures, known findings, the report
// ------------------------------------------------------------------------------------------------

#[derive(Debug, Clone)]
struct Failure {
    kind: &'static str,
    /// A hard failure fails the test unless it is known; a soft one is only reported.
    hard: bool,
    /// The key or thing concerned.
    key: String,
    detail: String,
}

fn hard(kind: &'static str, key: impl Into<String>, detail: impl Into<String>) -> Failure {
    Failure { kind, hard: true, key: key.into(), detail: detail.into() }
}

fn soft(kind: &'static str, key: impl Into<String>, detail: impl Into<String>) -> Failure {
    Failure { kind, hard: false, key: key.into(), detail: detail.into() }
}

/// What a known finding is matched against.
struct Ctx<'a> {
    /// The case document (the final text, parsed), if any.
    doc: Option<&'a Value>,
    /// The facts of the packing of a packing run.
    pack: Option<&'a PackFacts>,
}

/// A finding of issue 11 that is being fixed elsewhere.
struct Known {
    id: &'static str,
    /// Who is expected to fix it.
    owner: &'static str,
    what: &'static str,
    applies: fn(&Failure, &Ctx) -> bool,
}

/// A value more than nine decades away from the defaults of the physics, or an explicit time step,
/// or a time-step safety above 0.5: what the range checks from the physics (issue 11, item 1) are
/// to refuse.
fn extreme_physics(doc: &Value) -> bool {
    let f = |k: &str| get_f64(doc, k);
    let far = |k: &str, d: f64| f(k).is_some_and(|x| !(x.abs() < d * 1e9 && x.abs() > d * 1e-9));
    far("grains.diameter", 460e-6)
        || far("grains.density", 1e3)
        || far("grains.young_modulus", 1e4)
        || f("grains.initial_speed").is_some_and(|v| v > 1.0)
        || far("box.wall_young_modulus", 1e4)
        || (0..3usize).any(|a| doc.get("box").and_then(|b| b.get("size")).and_then(|s| s.get(a)).and_then(num).is_some_and(|x| !(x > 1e-6 && x < 1e3)))
        || doc.get("dem").and_then(|d| d.get("gravity")).and_then(Value::as_array).is_some_and(|g| g.iter().filter_map(num).any(|x| x.abs() > 1e3))
        || f("dem.time_step_safety").is_some_and(|s| s > 0.5)
        || f("dem.time_step").is_some()
        || get(doc, &["box".into(), "walls".into()]).and_then(Value::as_table).is_some_and(|w| {
            w.values().any(|t| {
                ["stress", "load"].iter().any(|k| t.get(*k).and_then(num).is_some_and(|x| x.abs() > 1e6))
                    || t.get("mass").and_then(num).is_some_and(|m| m < 1e-9)
            })
        })
        || f("protocol.procedure.max_wall_speed").is_some_and(|v| v > 10.0)
        || get(doc, &["flow".into(), "walls".into()]).and_then(Value::as_table).is_some_and(|w| {
            w.values().any(|t| t.get("pressure").and_then(num).is_some_and(|p| p.abs() > 1e9))
        })
}

fn known() -> Vec<Known> {
    vec![
        Known {
            id: "tagged-table-extra-key",
            owner: "issue 11 (src/case: deny_unknown_fields on every variant)",
            what: "a key inside a tagged inline table that its variant does not have is accepted and ignored \
                   (`initial = { kind = \"random\", bogus = 1 }`, `damping = { model = \"none\", fraction = 0.3 }`, \
                   `x_min = { mode = \"fixed\", stress = 10 }`, solver `method = { type = \"pcg\", restart = 5 }`)",
            applies: |f, c| {
                f.kind == "ignored-key" && {
                    let p: KeyPath = f.key.split('.').map(String::from).collect();
                    c.doc.and_then(|d| get(d, &p[..p.len() - 1])).is_some_and(is_tagged)
                }
            },
        },
        Known {
            id: "array-length",
            owner: "issue 11 (src/case: fixed-length arrays)",
            what: "a 3-vector (`box.size`, `box.origin`, `dem.gravity`) with more than 3 elements is accepted and cut to 3",
            applies: |f, _| f.kind == "altered-value" && f.detail.contains("array of"),
        },
        Known {
            id: "run-name",
            owner: "issue 11 (src/case: output names inside the output folder)",
            what: "`run.name` with a `/`, `..` or empty is accepted (`../../escape` writes outside the output folder)",
            applies: |f, _| f.kind == "unsafe-name",
        },
        Known {
            id: "time-step-range",
            owner: "issue 11 (src/case: time step against the critical step, ranges from the physics)",
            what: "an accepted case whose time step is not a finite positive number, or above the critical step",
            applies: |f, _| f.kind == "bad-time-step",
        },
        Known {
            id: "placement-overflow",
            owner: "issue 11 (src/case: ranges of grains.diameter and box.size)",
            what: "random placement with a tiny diameter or a box many diameters wide: `capacity overflow` panic, or a \
                   failed allocation of the (box / diameter)^3 cell grid (246 GB for a 1 m box of 460 um grains) that \
                   aborts, in `dem/packing.rs`",
            applies: |f, c| {
                matches!(f.kind, "panic" | "crash" | "memory" | "hang")
                    && (f.detail.contains("random_placement") || f.detail.contains("packing.rs") || f.detail.contains("capacity overflow") || c.doc.is_some_and(placement_extreme))
            },
        },
        Known {
            id: "checkpoint-interval",
            owner: "issue 11 (src/case: intervals shorter than the time step refused)",
            what: "`checkpoint.sim_interval` far below the time step: the run hangs before its first step",
            applies: |f, c| f.kind == "hang" && c.doc.and_then(|d| get_f64(d, "checkpoint.sim_interval")).is_some_and(|t| t < 1e-6),
        },
        Known {
            id: "physics-ranges",
            owner: "issue 11 (src/case: every key's range from the physics)",
            what: "allowed extreme settings (density, modulus, box size, gravity, wall mass, load, explicit time \
                   step, safety > 0.5) that blow up or give nonsense in a run",
            applies: |f, c| {
                matches!(f.kind, "non-finite-summary" | "nonsense-porosity" | "hang" | "crash" | "memory")
                    && c.pack.is_none()
                    && c.doc.is_some_and(extreme_physics)
            },
        },
        Known {
            id: "packing-box",
            owner: "issue 11 (sim::preflight: packing file checks)",
            what: "a packing with grains outside the box, larger than the box, far from the origin or without a `# box` \
                   line runs to the end (porosities outside [0, 1])",
            applies: |f, c| {
                c.pack.is_some_and(|p| {
                    matches!(f.kind, "run-accepted-packing" | "nonsense-porosity" | "non-finite-summary")
                        && (p.no_box || p.outside || p.larger || p.far)
                })
            },
        },
    ]
}

/// Random placement asked for a cell grid (one cell per diameter and axis) of more than 1e8
/// cells: 2.4 GB of empty cell lists or more, or an overflow.
fn placement_extreme(doc: &Value) -> bool {
    let random = get(doc, &["protocol".into(), "initial".into(), "kind".into()]).and_then(Value::as_str).is_none_or(|k| k == "random");
    let d = get_f64(doc, "grains.diameter").unwrap_or(460e-6);
    let cells: f64 = (0..3usize).map(|a| doc.get("box").and_then(|b| b.get("size")).and_then(|s| s.get(a)).and_then(num).unwrap_or(0.01) / d).product();
    random && !(cells < 1e8)
}

fn known_id(known: &[Known], f: &Failure, c: &Ctx) -> Option<usize> {
    known.iter().position(|k| (k.applies)(f, c))
}

#[derive(Clone)]
struct Example {
    input: String,
    text: String,
    detail: String,
    shrunk: bool,
}

struct Class {
    kind: &'static str,
    known: Option<usize>,
    hard: bool,
    count: usize,
    example: Example,
}

struct Report {
    name: &'static str,
    counts: BTreeMap<&'static str, usize>,
    classes: BTreeMap<(String, String), Class>,
    /// Soft groups: (kind, group) -> (count, an example, its input).
    notes: BTreeMap<(String, String), (usize, String, String)>,
    started: Instant,
}

impl Report {
    fn new(name: &'static str) -> Self {
        Report { name, counts: BTreeMap::new(), classes: BTreeMap::new(), notes: BTreeMap::new(), started: Instant::now() }
    }

    fn count(&mut self, what: &'static str) {
        *self.counts.entry(what).or_default() += 1;
    }

    fn class_key(f: &Failure, known: Option<usize>, ids: &[Known]) -> (String, String) {
        (f.kind.to_string(), known.map_or("new".to_string(), |k| ids[k].id.to_string()))
    }

    fn is_new(&self, f: &Failure, known: Option<usize>, ids: &[Known]) -> bool {
        f.hard && !self.classes.contains_key(&Self::class_key(f, known, ids))
    }

    fn add(&mut self, f: &Failure, known: Option<usize>, ids: &[Known], example: impl FnOnce() -> Example) {
        if !f.hard {
            let group = f.key.clone();
            let e = self.notes.entry((f.kind.to_string(), group)).or_insert_with(|| (0, f.detail.clone(), example().input));
            e.0 += 1;
            return;
        }
        let key = Self::class_key(f, known, ids);
        match self.classes.get_mut(&key) {
            Some(c) => c.count += 1,
            None => {
                let example = example();
                self.classes.insert(key, Class { kind: f.kind, known, hard: f.hard, count: 1, example });
            }
        }
    }

    /// Prints the report, writes it to `SWELL_FUZZ_REPORT`, and fails on unknown hard failures
    /// (on every hard failure with `SWELL_FUZZ_STRICT=1`).
    fn finish(self, ids: &[Known]) {
        let md = self.markdown(ids);
        println!("{md}");
        if let Ok(dir) = std::env::var("SWELL_FUZZ_REPORT") {
            let dir = PathBuf::from(dir);
            std::fs::create_dir_all(&dir).unwrap();
            let file = dir.join(format!("{}.md", self.name.replace([' ', ','], "-")));
            std::fs::write(&file, &md).unwrap();
        }
        let failing: Vec<&Class> = self.classes.values().filter(|c| c.hard && (c.known.is_none() || strict())).collect();
        assert!(
            failing.is_empty(),
            "{} class(es) of failures{}:\n{}",
            failing.len(),
            if strict() { " (SWELL_FUZZ_STRICT=1: known ones included)" } else { " not listed as known" },
            failing
                .iter()
                .map(|c| format!("- {} ({}): {}\n  input: {}\n  text:\n{}", c.kind, c.count, c.example.detail, c.example.input, c.example.text))
                .collect::<Vec<_>>()
                .join("\n")
        );
    }

    fn markdown(&self, ids: &[Known]) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(s, "## Fuzz: {} (seed {}, {:.1} s)\n", self.name, knob("SWELL_FUZZ_SEED", 11), self.started.elapsed().as_secs_f64());
        let _ = writeln!(s, "{}\n", self.counts.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join(", "));
        if self.classes.is_empty() {
            let _ = writeln!(s, "No failure.\n");
        } else {
            let _ = writeln!(s, "| failure | known as | expected fix by | count |\n| --- | --- | --- | --- |");
            for c in self.classes.values() {
                let (id, owner) = c.known.map_or(("**new**", "-"), |k| (ids[k].id, ids[k].owner));
                let _ = writeln!(s, "| {} | {} | {} | {} |", c.kind, id, owner, c.count);
            }
            let _ = writeln!(s);
            for c in self.classes.values() {
                let id = c.known.map_or("new".to_string(), |k| ids[k].id.to_string());
                let _ = writeln!(s, "### {} ({id}), {} time(s)", c.kind, c.count);
                if let Some(k) = c.known {
                    let _ = writeln!(s, "Known: {}.\n", ids[k].what);
                }
                let _ = writeln!(s, "- what happened: {}", c.example.detail.replace('\n', " "));
                let _ = writeln!(s, "- reproducer{}: {}", if c.example.shrunk { " (shrunk)" } else { "" }, c.example.input);
                let _ = writeln!(s, "\n```\n{}\n```\n", c.example.text.trim_end());
            }
        }
        if !self.notes.is_empty() {
            let _ = writeln!(s, "Reported only (not failures):\n\n| kind | group | count | example | its input |\n| --- | --- | --- | --- | --- |");
            let cell = |t: &str, n: usize| -> String { t.replace('\n', " ").replace('|', "\\|").chars().take(n).collect() };
            for ((kind, group), (n, ex, input)) in &self.notes {
                let _ = writeln!(s, "| {kind} | {} | {n} | {} | {} |", cell(group, 120), cell(ex, 300), cell(input, 400));
            }
        }
        s
    }
}

/// Shrinks `tree` while `fails` still gives an example of the same class (at most `budget` tries).
fn shrink<T: ValueTree>(tree: &mut T, budget: usize, mut fails: impl FnMut(&T::Value) -> Option<Example>) -> Option<(T::Value, Example)> {
    let mut best = None;
    if budget == 0 || !tree.simplify() {
        return None;
    }
    for _ in 0..budget {
        let v = tree.current();
        match fails(&v) {
            Some(ex) => {
                best = Some((v, ex));
                if !tree.simplify() {
                    break;
                }
            }
            None => {
                if !tree.complicate() {
                    break;
                }
            }
        }
    }
    best
}

/// Inputs that can be made smaller by hand: proptest's shrinking moves one value at a time, this
/// drops whole mutations (and tries the smaller seeds), which is what makes a reproducer short.
trait Smaller: Sized {
    fn smaller(&self) -> Vec<Self>;
}

impl Smaller for CaseInput {
    fn smaller(&self) -> Vec<Self> {
        let mut out = Vec::new();
        for k in 0..self.muts.len() {
            let mut c = self.clone();
            c.muts.remove(k);
            out.push(c);
        }
        for k in 0..self.text.len() {
            let mut c = self.clone();
            c.text.remove(k);
            out.push(c);
        }
        for seed in 0..self.seed.min(16) {
            out.push(CaseInput { seed, ..self.clone() });
        }
        out
    }
}

impl Smaller for PackingInput {
    fn smaller(&self) -> Vec<Self> {
        let mut out = Vec::new();
        for k in 0..self.muts.len() {
            let mut c = self.clone();
            c.muts.remove(k);
            out.push(c);
        }
        for n in [1, 2, 8, self.n / 2] {
            if n < self.n {
                out.push(PackingInput { n, ..self.clone() });
            }
        }
        out
    }
}

/// The shortest reproducer of a failure found within `budget` tries: proptest's shrinking, then
/// greedy removal of whole mutations. `fails` gives an example when its input still fails the
/// same way.
fn reduce<T: ValueTree>(tree: &mut T, first: Example, budget: usize, mut fails: impl FnMut(&T::Value) -> Option<Example>) -> Example
where
    T::Value: Smaller,
{
    let (mut cur, mut best) = (tree.current(), first);
    if let Some((v, ex)) = shrink(tree, budget, &mut fails) {
        (cur, best) = (v, ex);
    }
    let mut used = 0;
    'again: while used < budget {
        for c in cur.smaller() {
            used += 1;
            if let Some(ex) = fails(&c) {
                (cur, best) = (c, ex);
                continue 'again;
            }
            if used >= budget {
                break 'again;
            }
        }
        break;
    }
    best
}

// ------------------------------------------------------------------------------------------------
// In-process checks of a case file
// ------------------------------------------------------------------------------------------------

/// Whether a refusal names a key (in backticks, as `CaseError` and serde write keys) or a line.
fn names_key_or_line(msg: &str, keys: &BTreeSet<String>) -> bool {
    has_line(msg) || keys.iter().any(|k| ["`", "[", " ", "."].iter().any(|end| msg.contains(&format!("`{k}{end}"))))
}

fn has_line(msg: &str) -> bool {
    msg.match_indices("line ").any(|(k, _)| msg[k + 5..].chars().next().is_some_and(|c| c.is_ascii_digit() && c != '0'))
}

/// The key a range refusal names (`case file: `KEY` = ...`).
fn blamed_key(msg: &str) -> Option<String> {
    let rest = msg.strip_prefix("case file: `")?;
    let key = &rest[..rest.find('`')?];
    Some(key.split(['[', ' ']).next().unwrap_or(key).to_string())
}

/// Whether two values of a case agree (numbers by value, NaN equal to NaN; an empty input table
/// matches any table).
fn same(input: &Value, output: &Value) -> bool {
    match (input, output) {
        (Value::Table(a), Value::Table(b)) => a.iter().all(|(k, v)| b.get(k).is_some_and(|w| same(v, w))),
        (Value::Array(a), Value::Array(b)) => a.len() == b.len() && a.iter().zip(b).all(|(x, y)| same(x, y)),
        (a, b) => match (num(a), num(b)) {
            (Some(x), Some(y)) => x == y || (x.is_nan() && y.is_nan()),
            _ => a == b,
        },
    }
}

struct CaseCheck {
    accepted: bool,
    parse_error: bool,
    failures: Vec<Failure>,
}

/// `touched`: the keys the mutations set or dropped, to see whether a refusal blames another key
/// (empty when the text itself was edited).
fn check_case(fx: &Fixture, text: &str, touched: &[String]) -> CaseCheck {
    let owned = text.to_string();
    let base = fx.dir.clone();
    let r = guarded(Duration::from_secs(10), move || {
        let t = Instant::now();
        let r = Case::from_toml_str(&owned, &base);
        let derived = r.as_ref().ok().map(Simulation::derived);
        (r, derived, t.elapsed())
    });
    let mut out = CaseCheck { accepted: false, parse_error: false, failures: Vec::new() };
    let (r, derived, elapsed) = match r {
        Ok(x) => x,
        Err(Some(msg)) => {
            out.failures.push(hard("panic", "", format!("in process: {msg}")));
            return out;
        }
        Err(None) => {
            out.failures.push(hard("hang", "", "in process: no answer within 10 s"));
            return out;
        }
    };
    if elapsed > Duration::from_secs(2) {
        out.failures.push(hard("slow-check", "", format!("in process: {:.1} s", elapsed.as_secs_f64())));
    }
    match r {
        Err(e) => {
            let msg = e.to_string();
            out.parse_error = matches!(e, swell_hpc::case::CaseError::Parse(_));
            if !names_key_or_line(&msg, &fx.keys) {
                out.failures.push(hard("refusal-without-key", "", msg.clone()));
            }
            if let Some(k) = blamed_key(&msg) {
                let related = |t: &String| {
                    let (a, b): (Vec<&str>, Vec<&str>) = (t.split('.').collect(), k.split('.').collect());
                    a.iter().zip(&b).take_while(|(x, y)| x == y).count() >= 2.min(a.len()).min(b.len())
                };
                if !touched.is_empty() && !touched.iter().any(related) {
                    out.failures.push(soft("blames-another-key", format!("{} -> {k}", touched.join(", ")), msg));
                }
            }
        }
        Ok(case) => {
            out.accepted = true;
            let input = toml::from_str::<toml::Table>(text).map(Value::Table);
            match (input, Value::try_from(&case)) {
                (Ok(input), Ok(output)) => {
                    let mut ignored: Vec<KeyPath> = Vec::new();
                    for (p, v) in all_leaves(&input) {
                        if dotted(&p) == "protocol.initial.path" {
                            continue;
                        }
                        match get(&output, &p) {
                            None => {
                                // The outermost key the parsed case does not hold.
                                let k = (1..=p.len()).find(|&k| get(&output, &p[..k]).is_none()).unwrap_or(p.len());
                                let top = p[..k].to_vec();
                                if !ignored.contains(&top) {
                                    let what = if top == p { short(&v) } else { "a table".to_string() };
                                    out.failures.push(hard("ignored-key", dotted(&top), format!("`{}` = {what} is accepted and ignored", dotted(&top))));
                                    ignored.push(top);
                                }
                            }
                            Some(w) if !same(&v, w) => {
                                let what = match (&v, w) {
                                    (Value::Array(a), Value::Array(b)) if a.len() != b.len() => format!("array of {} elements read as {}", a.len(), b.len()),
                                    _ => format!("{} read as {}", short(&v), short(w)),
                                };
                                out.failures.push(hard("altered-value", dotted(&p), format!("`{}`: {what}", dotted(&p))));
                            }
                            _ => {}
                        }
                    }
                }
                (_, Err(e)) => out.failures.push(soft("not-serialisable", "", e.to_string())),
                (Err(e), _) => out.failures.push(soft("text-not-toml-but-accepted", "", e.to_string())),
            }
            let name = &case.run.name;
            if name.is_empty() || name.contains('/') || name.contains('\\') || name == "." || name == ".." || name.contains('\0') {
                out.failures.push(hard("unsafe-name", "run.name", format!("`run.name` = {name:?} is accepted")));
            }
            if let Some(d) = derived {
                let ok = |x: f64| x.is_finite() && x > 0.0;
                if !ok(d.critical_time_step) || !ok(d.time_step) {
                    out.failures.push(hard(
                        "bad-time-step",
                        "dem",
                        format!("accepted with critical time step {:e} s and time step {:e} s", d.critical_time_step, d.time_step),
                    ));
                } else if case.protocol.initial == InitialSpec::Random && d.time_step > d.critical_time_step {
                    out.failures.push(hard(
                        "bad-time-step",
                        "dem.time_step",
                        format!("accepted with a time step {:e} s = {:.3} x the critical {:e} s", d.time_step, d.time_step / d.critical_time_step, d.critical_time_step),
                    ));
                }
            }
        }
    }
    out
}

// ------------------------------------------------------------------------------------------------
// Binary runs
// ------------------------------------------------------------------------------------------------

struct RunOutcome {
    code: Option<i32>,
    signal: Option<i32>,
    timed_out: bool,
    mem_killed: bool,
    peak_rss_mb: u64,
    stderr: String,
    summary: Option<String>,
    elapsed: f64,
}

/// The time a binary run may take before it counts as a hang \[s\].
fn timeout_s() -> u64 {
    knob("SWELL_FUZZ_TIMEOUT_S", 20)
}

/// Resident memory [kB] of a process, from /proc.
fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok()))
        .unwrap_or(0)
}

/// Runs `swell-hpc CASE --out OUT` in its own process group, killing the group on timeout or when
/// its resident memory exceeds 2 GB.
fn run_binary(case: &Path, out: &Path) -> RunOutcome {
    use std::os::unix::process::{CommandExt, ExitStatusExt};
    let timeout = Duration::from_secs(timeout_s());
    let limit_kb = 2 * 1024 * 1024;
    let err_path = out.with_extension("stderr");
    let err_file = std::fs::File::create(&err_path).unwrap();
    let t = Instant::now();
    let mut child = std::process::Command::new(bin())
        .arg(case)
        .arg("--out")
        .arg(out)
        .env_remove("SWELL_LOG")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(err_file)
        .process_group(0)
        .spawn()
        .expect("start swell-hpc");
    let pid = child.id();
    let (mut timed_out, mut mem_killed, mut peak) = (false, false, 0u64);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        peak = peak.max(rss_kb(pid));
        if peak > limit_kb {
            mem_killed = true;
        }
        if t.elapsed() > timeout {
            timed_out = true;
        }
        if timed_out || mem_killed {
            // The whole group: the run and anything it started.
            let _ = std::process::Command::new("kill").args(["-KILL", "--", &format!("-{pid}")]).status();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    RunOutcome {
        code: status.code(),
        signal: status.signal(),
        timed_out,
        mem_killed,
        peak_rss_mb: peak / 1024,
        stderr: std::fs::read_to_string(&err_path).unwrap_or_default(),
        summary: std::fs::read_to_string(out.join("summary.json")).ok(),
        elapsed: t.elapsed().as_secs_f64(),
    }
}

fn tail(s: &str, n: usize) -> String {
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Paths of `null` values in a JSON document (serde_json writes NaN and infinity as null).
fn nulls(v: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Null => out.push(prefix.to_string()),
        serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(k, x)| nulls(x, &format!("{prefix}[{k}]"), out)),
        serde_json::Value::Object(m) => m.iter().for_each(|(k, x)| nulls(x, &if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, out)),
        _ => {}
    }
}

/// The properties of one binary run.
fn check_run(o: &RunOutcome, pack: Option<&PackFacts>) -> Vec<Failure> {
    let mut f = Vec::new();
    // The first line that says what went wrong (a panic, a failed allocation, a C library's
    // abort), then the end of stderr.
    let first = o
        .stderr
        .lines()
        .find(|l| ["panicked", "memory allocation", "overflow", "error", "Signal:"].iter().any(|w| l.contains(w)))
        .unwrap_or("");
    let frames: Vec<&str> = o.stderr.lines().filter(|l| l.contains("swell_hpc::")).take(3).map(str::trim).collect();
    let err_tail = format!("{first} [{}] ... {}", frames.join(" <- "), tail(&o.stderr, 2));
    if o.timed_out {
        f.push(hard(
            "hang",
            "",
            format!("no end within {} s (killed, resident memory {} MB); stderr: {err_tail}", timeout_s(), o.peak_rss_mb),
        ));
        return f;
    }
    if o.mem_killed {
        f.push(hard("memory", "", format!("resident memory above 2 GB after {:.1} s (killed); stderr: {err_tail}", o.elapsed)));
        return f;
    }
    if o.code == Some(101) || o.stderr.contains("panicked") {
        let at = o.stderr.lines().find(|l| l.contains("panicked")).unwrap_or("");
        f.push(hard("panic", "", format!("exit {:?}: {at} {}", o.code, tail(&o.stderr, 3))));
        return f;
    }
    if let Some(sig) = o.signal {
        f.push(hard("crash", "", format!("killed by signal {sig}; stderr: {err_tail}")));
        return f;
    }
    match o.code {
        Some(0) => {
            let Some(text) = &o.summary else {
                f.push(hard("no-summary", "", format!("exit 0 without summary.json; stderr: {err_tail}")));
                return f;
            };
            match serde_json::from_str::<serde_json::Value>(text) {
                Err(e) => f.push(hard("bad-summary", "", format!("summary.json does not parse: {e}"))),
                Ok(v) => {
                    let mut n = Vec::new();
                    nulls(&v, "", &mut n);
                    // The unbalanced-force ratio is documented as infinite while there is no
                    // contact (src/sim/measure.rs); JSON has no infinity, so it reads null.
                    if v.get("contacts").and_then(serde_json::Value::as_u64) == Some(0) && n.iter().any(|k| k == "unbalanced_force_ratio") {
                        n.retain(|k| k != "unbalanced_force_ratio");
                        f.push(soft("null-in-summary", "unbalanced_force_ratio with no contact", "unbalanced_force_ratio = null (infinite by definition with no contact)"));
                    }
                    if !n.is_empty() {
                        f.push(hard("non-finite-summary", n.join(", "), format!("summary.json has non-finite values (null) at {}", n.join(", "))));
                    }
                    for k in ["porosity", "porosity_from_cells", "porosity_of_network"] {
                        if let Some(p) = v.get(k).and_then(serde_json::Value::as_f64) {
                            if !(-1e-9..=1.0 + 1e-9).contains(&p) {
                                f.push(hard("nonsense-porosity", k, format!("summary.json: {k} = {p}")));
                            }
                        }
                    }
                }
            }
            if let Some(p) = pack {
                let what: Vec<&str> = [(p.no_box, "no box line"), (p.outside, "a grain outside the box"), (p.larger, "a grain larger than the box")]
                    .iter()
                    .filter(|x| x.0)
                    .map(|x| x.1)
                    .collect();
                if !what.is_empty() {
                    f.push(hard("run-accepted-packing", what.join(", "), format!("the run accepted a packing with {}", what.join(", "))));
                }
            }
        }
        Some(code) => {
            let msg = o.stderr.lines().find(|l| l.contains("swell-hpc: error")).map(str::to_string);
            match msg {
                None => f.push(hard("crash", "", format!("exit {code} without an error message; stderr: {err_tail}"))),
                Some(m) => {
                    // Group runtime errors by their words (digits and quoted values dropped).
                    let group: String = m
                        .trim_start_matches("swell-hpc: error: ")
                        .chars()
                        .map(|c| if c.is_ascii_digit() { '#' } else { c })
                        .collect::<String>()
                        .split_whitespace()
                        .take(8)
                        .collect::<Vec<_>>()
                        .join(" ");
                    f.push(soft("run-error", group, m));
                }
            }
        }
        None => f.push(hard("crash", "", format!("no exit code; stderr: {err_tail}"))),
    }
    f
}

/// Caps a case for a binary run: at most 20 DEM steps, 400 grains, 20 flow steps; a run name that
/// stays in the output folder.
fn cap_for_run(doc: &mut Value) {
    let p = |s: &str| -> KeyPath { s.split('.').map(String::from).collect() };
    let steps = get_f64(doc, "run.max_steps");
    if steps.is_none_or(|s| s > 20.0) {
        set_at(doc, &p("run.max_steps"), Value::Integer(20));
    }
    let random = get(doc, &p("protocol.initial.kind")).and_then(Value::as_str).is_none_or(|k| k == "random");
    if random && get_f64(doc, "grains.count").is_none_or(|n| n > 400.0) {
        set_at(doc, &p("grains.count"), Value::Integer(400));
    }
    if doc.get("flow").is_some_and(Value::is_table) && get_f64(doc, "flow.dynamic.max_steps").is_none_or(|n| n > 20.0) {
        set_at(doc, &p("flow.dynamic.max_steps"), Value::Integer(20));
    }
    let name = get(doc, &p("run.name")).and_then(Value::as_str).map(String::from);
    if name.is_some_and(|n| n.contains('/') || n.contains('\\') || n == ".." || n == "." || n.contains('\0')) {
        set_at(doc, &p("run.name"), Value::String("fuzz".into()));
    }
}

/// The cases a generated packing runs in: (name, text with PACKING for the file).
const SCENARIOS: &[(&str, &str)] = &[
    ("dem-20-steps", "[run]\nname = \"p\"\nmax_steps = 20\n[grains]\ndiameter = 2e-4\n[protocol]\ninitial = { kind = \"file\", path = \"PACKING\" }\n[output]\nfinal_packing = true\n"),
    ("rigid-pores", "[run]\nname = \"p\"\nmax_steps = 0\n[grains]\ndiameter = 2e-4\n[protocol]\ninitial = { kind = \"file\", path = \"PACKING\" }\n[output]\nfinal_packing = false\n[pores]\nwrite_mesh = true\n"),
    (
        "rigid-saturated",
        "[run]\nname = \"p\"\nmax_steps = 0\n[grains]\ndiameter = 2e-4\n[protocol]\ninitial = { kind = \"file\", path = \"PACKING\" }\n[output]\nfinal_packing = false\n[pores]\n[flow]\nwalls.z_min = { kind = \"water\", pressure = 1.0 }\nwalls.z_max = { kind = \"water\", pressure = 0.0 }\nfloating = \"exclude\"\n",
    ),
    (
        "quasi-static",
        "[run]\nname = \"p\"\nmax_steps = 0\n[grains]\ndiameter = 2e-4\n[protocol]\ninitial = { kind = \"file\", path = \"PACKING\" }\n[output]\nfinal_packing = false\n[pores]\n[flow]\nmodel = \"quasi_static\"\nwalls.z_max = { kind = \"air\", pressure = 0.0 }\nwalls.z_min = { kind = \"water\", pressure = 0.0 }\n",
    ),
    (
        "dynamic-20-steps",
        "[run]\nname = \"p\"\nmax_steps = 0\n[grains]\ndiameter = 2e-4\n[protocol]\ninitial = { kind = \"file\", path = \"PACKING\" }\n[output]\nfinal_packing = false\n[pores]\n[flow]\nmodel = \"dynamic\"\nwalls.z_max = { kind = \"air\", pressure = 0.0 }\nwalls.z_min = { kind = \"water\", pressure = -5000.0 }\n[flow.dynamic]\nmax_steps = 20\n",
    ),
];

/// A fresh run directory under the fixture's folder.
fn run_dir(fx: &Fixture, k: usize) -> PathBuf {
    let d = fx.dir.join(format!("run-{k}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs a case text in the binary; returns the failures and the outcome's summary line.
fn run_case_text(fx: &Fixture, k: usize, text: &str, pack: Option<&PackFacts>) -> (Vec<Failure>, RunOutcome) {
    let d = run_dir(fx, k);
    let case = d.join("case.toml");
    std::fs::write(&case, text).unwrap();
    let o = run_binary(&case, &d.join("out"));
    let f = check_run(&o, pack);
    let _ = std::fs::remove_dir_all(&d);
    (f, o)
}

// ------------------------------------------------------------------------------------------------
// The tests
// ------------------------------------------------------------------------------------------------

/// Generated case files through `Case::from_toml_str` (and `Simulation::derived` when accepted).
#[test]
fn fuzz_case_files_in_process() {
    let fx = Fixture::new();
    let ids = known();
    let n = knob("SWELL_FUZZ_CASES", 200);
    let mut runner = seeded_runner(1);
    let strategy = case_input(true);
    let mut rep = Report::new("case files in process");
    for _ in 0..n {
        let mut tree = strategy.new_tree(&mut runner).unwrap();
        let Some(g) = fx.generate(&tree.current()) else {
            rep.count("not writable as TOML (skipped)");
            continue;
        };
        rep.count("generated");
        let touched = if tree.current().text.is_empty() { g.touched.clone() } else { Vec::new() };
        let c = check_case(&fx, &g.text, &touched);
        rep.count(if c.accepted {
            "accepted"
        } else if c.parse_error {
            "refused by the parser"
        } else {
            "refused by the range checks"
        });
        let doc = toml::from_str::<toml::Table>(&g.text).ok().map(Value::Table);
        for f in &c.failures {
            let k = known_id(&ids, f, &Ctx { doc: doc.as_ref(), pack: None });
            let mut ex = Example { input: g.describe(), text: g.text.clone(), detail: f.detail.clone(), shrunk: false };
            if rep.is_new(f, k, &ids) {
                ex = reduce(&mut tree, ex, 300, |input| {
                    let g = fx.generate(input)?;
                    let c = check_case(&fx, &g.text, &g.touched);
                    let doc = toml::from_str::<toml::Table>(&g.text).ok().map(Value::Table);
                    let same_class = c.failures.iter().find(|h| h.kind == f.kind && known_id(&ids, h, &Ctx { doc: doc.as_ref(), pack: None }) == k)?;
                    Some(Example { input: g.describe(), text: g.text.clone(), detail: same_class.detail.clone(), shrunk: true })
                });
            }
            rep.add(f, k, &ids, || ex);
        }
    }
    rep.finish(&ids);
}

/// Generated packing files through `packing_txt::read`.
#[test]
fn fuzz_packing_files_in_process() {
    let fx = Fixture::new();
    let ids = known();
    let n = knob("SWELL_FUZZ_PACKINGS", 100);
    let mut runner = seeded_runner(2);
    let strategy = packing_input();
    let mut rep = Report::new("packing files in process");
    let path = fx.dir.join("packing.txt");
    let check = |bytes: &[u8]| -> (Option<TextPacking>, Vec<Failure>) {
        std::fs::write(&path, bytes).unwrap();
        let p = path.clone();
        let mut f = Vec::new();
        match guarded(Duration::from_secs(10), move || packing_txt::read(&p).map_err(|e| e.to_string())) {
            Err(Some(msg)) => f.push(hard("panic", "", format!("in process: {msg}"))),
            Err(None) => f.push(hard("hang", "", "in process: no answer within 10 s")),
            Ok(Err(msg)) => {
                if !msg.contains(&path.display().to_string()) {
                    f.push(hard("refusal-without-file", "", msg));
                } else if !has_line(&msg) {
                    // A whole-file problem (empty, no grains, not UTF-8) has no line of its own.
                    let group = msg.rsplit(": ").next().unwrap_or("").chars().take(40).collect::<String>();
                    f.push(soft("refusal-without-line", group, msg));
                }
            }
            Ok(Ok(p)) => {
                let facts = pack_facts(&p);
                for (on, what) in [
                    (facts.no_box, "accepted without a `# box` line"),
                    (facts.outside, "accepted with a grain centre outside the box"),
                    (facts.larger, "accepted with a grain larger than the box"),
                    (facts.far, "accepted far from the origin"),
                    (facts.duplicate, "accepted with two grains at one centre"),
                    (facts.extreme_radius, "accepted with a radius nine decades from the box"),
                ] {
                    if on {
                        f.push(soft("packing-accepted", what, what));
                    }
                }
                return (Some(p), f);
            }
        }
        (None, f)
    };
    for _ in 0..n {
        let mut tree = strategy.new_tree(&mut runner).unwrap();
        let g = generate_packing(&tree.current());
        rep.count("generated");
        let (p, failures) = check(&g.bytes);
        rep.count(if p.is_some() { "accepted" } else { "refused" });
        for f in &failures {
            let k = known_id(&ids, f, &Ctx { doc: None, pack: None });
            let mut ex = Example { input: g.applied.join("; "), text: String::from_utf8_lossy(&g.bytes).chars().take(2000).collect(), detail: f.detail.clone(), shrunk: false };
            if rep.is_new(f, k, &ids) {
                ex = reduce(&mut tree, ex, 300, |input| {
                    let g = generate_packing(input);
                    let (_, fs) = check(&g.bytes);
                    let h = fs.iter().find(|h| h.kind == f.kind)?;
                    Some(Example { input: g.applied.join("; "), text: String::from_utf8_lossy(&g.bytes).chars().take(2000).collect(), detail: h.detail.clone(), shrunk: true })
                });
            }
            rep.add(f, k, &ids, || ex);
        }
    }
    rep.finish(&ids);
}

/// Accepted generated case files and packing files, a few capped steps each in the binary.
#[test]
fn fuzz_binary_runs() {
    let fx = Fixture::new();
    let ids = known();
    let n = knob("SWELL_FUZZ_RUNS", 10) as usize;
    let shrink_budget = knob("SWELL_FUZZ_SHRINK_RUNS", 0) as usize;
    let mut rep = Report::new("binary runs");
    let mut k = 0usize;

    // Case files: value mutations only, capped, accepted in process.
    let mut runner = seeded_runner(3);
    let strategy = case_input(false);
    let capped = |input: &CaseInput| -> Option<(Generated, String)> {
        let mut g = fx.generate(input)?;
        cap_for_run(&mut g.doc);
        let text = toml::to_string(g.doc.as_table()?).ok()?;
        check_case(&fx, &text, &g.touched).accepted.then_some((g, text))
    };
    let mut tries = 0;
    while rep.counts.get("case runs").copied().unwrap_or(0) < n.div_ceil(2) && tries < 200 * n.max(1) {
        tries += 1;
        let mut tree = strategy.new_tree(&mut runner).unwrap();
        let Some((g, text)) = capped(&tree.current()) else { continue };
        rep.count("case runs");
        k += 1;
        let (failures, o) = run_case_text(&fx, k, &text, None);
        rep.count(if o.code == Some(0) { "case runs ended ok" } else { "case runs ended with an error" });
        for f in &failures {
            let c = Ctx { doc: Some(&g.doc), pack: None };
            let kn = known_id(&ids, f, &c);
            let mut ex = Example { input: g.describe(), text: text.clone(), detail: f.detail.clone(), shrunk: false };
            if rep.is_new(f, kn, &ids) {
                ex = reduce(&mut tree, ex, shrink_budget, |input| {
                    let (g, text) = capped(input)?;
                    k += 1;
                    let (fs, _) = run_case_text(&fx, k, &text, None);
                    let h = fs.iter().find(|h| h.kind == f.kind && known_id(&ids, h, &Ctx { doc: Some(&g.doc), pack: None }) == kn)?;
                    Some(Example { input: g.describe(), text, detail: h.detail.clone(), shrunk: true })
                });
            }
            rep.add(f, kn, &ids, || ex);
        }
    }

    // Packing files: accepted by the reader, at most 1000 grains, in one of the scenarios.
    let mut runner = seeded_runner(4);
    let strategy = packing_input();
    let packed = |input: &PackingInput, k: usize| -> Option<(String, String, PackFacts, PathBuf)> {
        let g = generate_packing(input);
        if g.n > 1000 {
            return None;
        }
        let file = fx.dir.join(format!("packing-{k}.txt"));
        std::fs::write(&file, &g.bytes).unwrap();
        let p = packing_txt::read(&file).ok()?;
        let (name, scenario) = input.scenario.get(SCENARIOS);
        let text = scenario.replace("PACKING", &file.display().to_string());
        Some((format!("scenario `{name}`; packing: {}", g.applied.join("; ")), text, pack_facts(&p), file))
    };
    let mut tries = 0;
    while rep.counts.get("packing runs").copied().unwrap_or(0) < n / 2 && tries < 200 * n.max(1) {
        tries += 1;
        let mut tree = strategy.new_tree(&mut runner).unwrap();
        k += 1;
        let Some((desc, text, facts, file)) = packed(&tree.current(), k) else { continue };
        rep.count("packing runs");
        let (failures, o) = run_case_text(&fx, k, &text, Some(&facts));
        rep.count(if o.code == Some(0) { "packing runs ended ok" } else { "packing runs ended with an error" });
        let packing_text: String = std::fs::read(&file).map(|b| String::from_utf8_lossy(&b).chars().take(1500).collect()).unwrap_or_default();
        for f in &failures {
            let kn = known_id(&ids, f, &Ctx { doc: None, pack: Some(&facts) });
            let mut ex = Example { input: desc.clone(), text: format!("{text}\n# packing file:\n{packing_text}"), detail: f.detail.clone(), shrunk: false };
            if rep.is_new(f, kn, &ids) {
                ex = reduce(&mut tree, ex, shrink_budget, |input| {
                    k += 1;
                    let (desc, text, facts, file) = packed(input, k)?;
                    let (fs, _) = run_case_text(&fx, k, &text, Some(&facts));
                    let h = fs.iter().find(|h| h.kind == f.kind && known_id(&ids, h, &Ctx { doc: None, pack: Some(&facts) }) == kn)?;
                    let pt: String = std::fs::read(&file).map(|b| String::from_utf8_lossy(&b).chars().take(1500).collect()).unwrap_or_default();
                    Some(Example { input: desc, text: format!("{text}\n# packing file:\n{pt}"), detail: h.detail.clone(), shrunk: true })
                });
            }
            rep.add(f, kn, &ids, || ex);
        }
        let _ = std::fs::remove_file(&file);
    }
    rep.finish(&ids);
}

/// The reproducers of issue 11 and of this harness's own findings, through the same checks (in
/// process, then a capped binary run when accepted). Each must pass (fixed) or fail only as the
/// known finding it is listed under, so that the list of known findings stays true: when a fix
/// lands, its reproducers pass here and its entry in [`known`] can go (`SWELL_FUZZ_STRICT=1` then
/// shows what is left). The table printed says which are fixed.
#[test]
fn known_reproducers_fail_only_as_known() {
    let fx = Fixture::new();
    let ids = known();
    let small = |grains: &str, rest: &str| {
        format!("[run]\nname = \"t\"\nmax_steps = 20\n[grains]\ncount = 50\n{grains}[box]\nsize = [0.005, 0.005, 0.005]\n{rest}")
    };
    let lattice_file = |name: &str, edit: &dyn Fn(&mut Vec<String>)| -> PathBuf {
        let mut lines = packing_lines(&lattice(27, 1));
        edit(&mut lines);
        let p = fx.dir.join(name);
        std::fs::write(&p, lines.join("\n")).unwrap();
        p
    };
    let on_packing = |p: &Path| SCENARIOS[1].1.replace("PACKING", &p.display().to_string());
    // The lattice's box edge is 6.6e-4 m: a grain centred 1e-4 m beyond x_max.
    let outside = lattice_file("outside.txt", &|l| l[5] = "0.00076 0.0003 0.0003 0.0001".into());
    let no_box = lattice_file("no-box.txt", &|l| l.retain(|s| !s.starts_with("# box")));
    let larger = lattice_file("larger.txt", &|l| l[5] = "0.0003 0.0003 0.0003 0.004".into());
    let far_point = lattice_file("far-point.txt", &|l| l[5] = "0.0003 0.0003 -1e300 0.0001".into());
    let cases: Vec<(&str, String, Option<&str>)> = vec![
        ("grains.diameter = 1e-300", small("diameter = 1e-300\n", ""), Some("placement-overflow")),
        ("box.size = [1e300, 0.01, 0.01]", small("", "").replace("[0.005, 0.005, 0.005]", "[1e300, 0.01, 0.01]"), Some("placement-overflow")),
        ("box.size = [1, 1, 1] (a 246 GB cell grid)", small("", "").replace("[0.005, 0.005, 0.005]", "[1.0, 1.0, 1.0]"), Some("placement-overflow")),
        ("checkpoint.sim_interval = 1e-20", small("", "[checkpoint]\nsim_interval = 1e-20\n"), Some("checkpoint-interval")),
        ("dem.time_step = 4e-3 (10 x critical)", small("", "[dem]\ntime_step = 4e-3\n"), Some("time-step-range")),
        ("initial = { kind = \"random\", bogus = 1 }", small("", "[protocol]\ninitial = { kind = \"random\", bogus = 1 }\n"), Some("tagged-table-extra-key")),
        ("damping = { model = \"none\", fraction = 0.3 }", small("", "[dem]\ndamping = { model = \"none\", fraction = 0.3 }\n"), Some("tagged-table-extra-key")),
        ("x_min = { mode = \"fixed\", stress = 10 }", small("", "[box.walls]\nx_min = { mode = \"fixed\", stress = 10.0 }\n"), Some("tagged-table-extra-key")),
        (
            "solver method = { type = \"pcg\", restart = 5 }",
            on_packing(&fx.dir.join("base-packing.txt")) + "[flow]\nwalls.z_min = { kind = \"water\", pressure = 1.0 }\nwalls.z_max = { kind = \"water\", pressure = 0.0 }\nsolver = { method = { type = \"pcg\", restart = 5 } }\n",
            Some("tagged-table-extra-key"),
        ),
        ("box.size with 4 elements", small("", "").replace("[0.005, 0.005, 0.005]", "[0.005, 0.005, 0.005, 0.005]"), Some("array-length")),
        ("run.name = \"../../escape\"", small("", "").replace("\"t\"", "\"../../escape\""), Some("run-name")),
        ("run.name = \"\"", small("", "").replace("\"t\"", "\"\""), Some("run-name")),
        ("packing: a grain outside the box", on_packing(&outside), Some("packing-box")),
        ("packing: no `# box` line", on_packing(&no_box), Some("packing-box")),
        ("packing: a grain larger than the box", on_packing(&larger), Some("packing-box")),
        ("run.name of 5000 characters (fixed: MPI-IO path limit)", small("", "").replace("\"t\"", &format!("\"{}\"", "x".repeat(5000))), None),
        ("packing: a grain at z = -1e300 (fixed: triangulation range)", on_packing(&far_point), Some("packing-box")),
    ];
    let mut table = String::from("| reproducer | expected | result |\n| --- | --- | --- |\n");
    let mut wrong = Vec::new();
    for (k, (what, text, expected)) in cases.into_iter().enumerate() {
        let c = check_case(&fx, &text, &[]);
        let mut failures = c.failures.clone();
        let doc = toml::from_str::<toml::Table>(&text).ok().map(Value::Table);
        let mut facts = None;
        if c.accepted {
            let mut capped = doc.clone().unwrap();
            cap_for_run(&mut capped);
            let file = get(&capped, &["protocol".into(), "initial".into(), "path".into()]).and_then(Value::as_str).map(PathBuf::from);
            facts = file.and_then(|f| packing_txt::read(&f).ok()).map(|p| pack_facts(&p));
            let (f, _) = run_case_text(&fx, 1000 + k, &toml::to_string(capped.as_table().unwrap()).unwrap(), facts.as_ref());
            failures.extend(f);
        }
        let ctx = Ctx { doc: doc.as_ref(), pack: facts.as_ref() };
        let found: Vec<(&str, Option<&str>)> = failures.iter().filter(|f| f.hard).map(|f| (f.kind, known_id(&ids, f, &ctx).map(|i| ids[i].id))).collect();
        let refusal = failures.iter().find(|f| f.kind == "run-error").map(|f| f.detail.chars().take(140).collect::<String>());
        let result = if found.is_empty() {
            match (&refusal, c.accepted) {
                (_, false) => "refused by the case checks (fixed)".to_string(),
                (Some(m), true) => format!("the run stops with `{}`", m.replace('|', "\\|")),
                (None, true) => "runs cleanly (fixed)".to_string(),
            }
        } else {
            found.iter().map(|(kind, id)| format!("{kind} ({})", id.unwrap_or("new"))).collect::<Vec<_>>().join(", ")
        };
        table += &format!("| {what} | {} | {result} |\n", expected.unwrap_or("passes"));
        if found.iter().any(|(_, id)| *id != expected || id.is_none()) {
            wrong.push(format!("{what}: expected {expected:?}, found {result}"));
        }
    }
    println!("{table}");
    if let Ok(dir) = std::env::var("SWELL_FUZZ_REPORT") {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(PathBuf::from(dir).join("known-reproducers.md"), &table).unwrap();
    }
    assert!(wrong.is_empty(), "reproducers that fail in another way than the known one:\n{}\n{table}", wrong.join("\n"));
}
