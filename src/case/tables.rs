//! The case file's model choices as flat tables, fixed-length arrays, and parse errors that name
//! the key.
//!
//! A tagged choice such as `x_min = { mode = "servo", stress = 10.0 }` is read into a flat table
//! that holds the tag and every key any variant has, with unknown keys denied, and then converted to
//! the enum, refusing a key that the chosen variant does not have. serde's internally tagged enums
//! would do the same with less code, but they buffer the table before they look at it, so that an
//! unknown key beside a unit variant (`{ mode = "fixed", stress = 10 }`) passes silently and a bad
//! value inside a variant (`servo_gain = "x"`) is reported at the table header, without its key.
//!
//! serde reads a `[f64; 3]` from the first three elements of a longer array and ignores the rest;
//! [`fixed`] refuses any other length.
//!
//! [`parse_error`] names the dotted key of a TOML error from its position in the file.

use super::{DampingSpec, InitialSpec, ProtocolSpec, WallFlow, WallSpec};
use serde::{Deserialize, Deserializer, Serialize};
use std::path::PathBuf;

/// Refuses the keys in `given` that are set but not among `allowed`, for the variant `tag = value`.
fn only(tag: &str, value: &str, given: &[(&str, bool)], allowed: &[&str]) -> Result<(), String> {
    if let Some((k, _)) = given.iter().find(|(k, set)| *set && !allowed.contains(k)) {
        let expected = allowed.iter().map(|a| format!("`{a}`")).collect::<Vec<_>>().join(", ");
        return Err(format!("unknown field `{k}` for {tag} = \"{value}\", expected {expected}"));
    }
    Ok(())
}

/// The value of a key the variant `tag = value` needs.
fn need<T>(tag: &str, value: &str, key: &str, v: Option<T>) -> Result<T, String> {
    v.ok_or_else(|| format!("missing field `{key}` for {tag} = \"{value}\""))
}

/// Exactly `N` numbers, as `[f64; N]`.
pub fn fixed<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    let n = v.len();
    v.try_into().map_err(|_| serde::de::Error::custom(format!("expected an array of exactly {N} numbers, found {n}")))
}

/// An optional list of rows of exactly two numbers.
fn rows2<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<[f64; 2]>>, D::Error> {
    let Some(rows) = Option::<Vec<Vec<f64>>>::deserialize(d)? else { return Ok(None) };
    rows.into_iter()
        .enumerate()
        .map(|(k, r)| {
            let n = r.len();
            r.try_into().map_err(|_| serde::de::Error::custom(format!("row {k}: expected [time, pressure], found {n} numbers")))
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

// ---- box.walls.* ----

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum WallMode {
    Fixed,
    Servo,
    Free,
    Open,
}

/// `box.walls.*` as read: the mode and every key of any mode.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallTable {
    mode: WallMode,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stress: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mass: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    load: Option<f64>,
}

impl TryFrom<WallTable> for WallSpec {
    type Error = String;
    fn try_from(t: WallTable) -> Result<Self, String> {
        let given = [("stress", t.stress.is_some()), ("mass", t.mass.is_some()), ("load", t.load.is_some())];
        let (name, allowed): (&str, &[&str]) = match t.mode {
            WallMode::Fixed => ("fixed", &["mode"]),
            WallMode::Servo => ("servo", &["mode", "stress"]),
            WallMode::Free => ("free", &["mode", "mass", "load"]),
            WallMode::Open => ("open", &["mode"]),
        };
        only("mode", name, &given, allowed)?;
        Ok(match t.mode {
            WallMode::Fixed => WallSpec::Fixed,
            WallMode::Open => WallSpec::Open,
            WallMode::Servo => WallSpec::Servo { stress: need("mode", name, "stress", t.stress)? },
            WallMode::Free => WallSpec::Free { mass: need("mode", name, "mass", t.mass)?, load: need("mode", name, "load", t.load)? },
        })
    }
}

impl From<WallSpec> for WallTable {
    fn from(w: WallSpec) -> Self {
        let t = |mode| WallTable { mode, stress: None, mass: None, load: None };
        match w {
            WallSpec::Fixed => t(WallMode::Fixed),
            WallSpec::Open => t(WallMode::Open),
            WallSpec::Servo { stress } => WallTable { stress: Some(stress), ..t(WallMode::Servo) },
            WallSpec::Free { mass, load } => WallTable { mass: Some(mass), load: Some(load), ..t(WallMode::Free) },
        }
    }
}

// ---- dem.damping ----

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum DampingModel {
    None,
    Viscous,
    Local,
}

/// `dem.damping` as read.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DampingTable {
    model: DampingModel,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    restitution: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fraction: Option<f64>,
}

impl TryFrom<DampingTable> for DampingSpec {
    type Error = String;
    fn try_from(t: DampingTable) -> Result<Self, String> {
        let given = [("restitution", t.restitution.is_some()), ("fraction", t.fraction.is_some())];
        let (name, allowed): (&str, &[&str]) = match t.model {
            DampingModel::None => ("none", &["model"]),
            DampingModel::Viscous => ("viscous", &["model", "restitution"]),
            DampingModel::Local => ("local", &["model", "fraction"]),
        };
        only("model", name, &given, allowed)?;
        Ok(match t.model {
            DampingModel::None => DampingSpec::None,
            DampingModel::Viscous => DampingSpec::Viscous { restitution: need("model", name, "restitution", t.restitution)? },
            DampingModel::Local => DampingSpec::Local { fraction: need("model", name, "fraction", t.fraction)? },
        })
    }
}

impl From<DampingSpec> for DampingTable {
    fn from(d: DampingSpec) -> Self {
        let t = |model| DampingTable { model, restitution: None, fraction: None };
        match d {
            DampingSpec::None => t(DampingModel::None),
            DampingSpec::Viscous { restitution } => DampingTable { restitution: Some(restitution), ..t(DampingModel::Viscous) },
            DampingSpec::Local { fraction } => DampingTable { fraction: Some(fraction), ..t(DampingModel::Local) },
        }
    }
}

// ---- protocol.initial ----

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum InitialKind {
    Random,
    File,
}

/// `protocol.initial` as read.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialTable {
    kind: InitialKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    path: Option<PathBuf>,
}

impl TryFrom<InitialTable> for InitialSpec {
    type Error = String;
    fn try_from(t: InitialTable) -> Result<Self, String> {
        let given = [("path", t.path.is_some())];
        match t.kind {
            InitialKind::Random => only("kind", "random", &given, &["kind"]).map(|_| InitialSpec::Random),
            InitialKind::File => Ok(InitialSpec::File { path: need("kind", "file", "path", t.path)? }),
        }
    }
}

impl From<InitialSpec> for InitialTable {
    fn from(i: InitialSpec) -> Self {
        match i {
            InitialSpec::Random => InitialTable { kind: InitialKind::Random, path: None },
            InitialSpec::File { path } => InitialTable { kind: InitialKind::File, path: Some(path) },
        }
    }
}

// ---- protocol.procedure ----

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ProcedureKind {
    Dynamics,
    Compaction,
}

/// `[protocol.procedure]` as read.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcedureTable {
    kind: ProcedureKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stress_tolerance: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    unbalanced_tolerance: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    compaction_friction_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    target_porosity: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    check_interval: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    servo_gain: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_wall_speed: Option<f64>,
}

impl TryFrom<ProcedureTable> for ProtocolSpec {
    type Error = String;
    fn try_from(t: ProcedureTable) -> Result<Self, String> {
        match t.kind {
            ProcedureKind::Dynamics => {
                let given = [
                    ("stress_tolerance", t.stress_tolerance.is_some()),
                    ("unbalanced_tolerance", t.unbalanced_tolerance.is_some()),
                    ("compaction_friction_deg", t.compaction_friction_deg.is_some()),
                    ("target_porosity", t.target_porosity.is_some()),
                    ("check_interval", t.check_interval.is_some()),
                ];
                only("kind", "dynamics", &given, &["kind", "servo_gain", "max_wall_speed"]).map(|_| ProtocolSpec::Dynamics {
                    servo_gain: t.servo_gain.unwrap_or(super::default_gain()),
                    max_wall_speed: t.max_wall_speed.unwrap_or(super::default_speed()),
                })
            }
            ProcedureKind::Compaction => Ok(ProtocolSpec::Compaction {
                stress_tolerance: t.stress_tolerance.unwrap_or(super::default_tol()),
                unbalanced_tolerance: t.unbalanced_tolerance.unwrap_or(super::default_tol()),
                compaction_friction_deg: t.compaction_friction_deg,
                target_porosity: t.target_porosity,
                check_interval: t.check_interval.unwrap_or(super::default_check()),
                servo_gain: t.servo_gain.unwrap_or(super::default_gain()),
                max_wall_speed: t.max_wall_speed.unwrap_or(super::default_speed()),
            }),
        }
    }
}

impl From<ProtocolSpec> for ProcedureTable {
    fn from(p: ProtocolSpec) -> Self {
        match p {
            ProtocolSpec::Dynamics { servo_gain, max_wall_speed } => ProcedureTable {
                kind: ProcedureKind::Dynamics,
                stress_tolerance: None,
                unbalanced_tolerance: None,
                compaction_friction_deg: None,
                target_porosity: None,
                check_interval: None,
                servo_gain: Some(servo_gain),
                max_wall_speed: Some(max_wall_speed),
            },
            ProtocolSpec::Compaction {
                stress_tolerance,
                unbalanced_tolerance,
                compaction_friction_deg,
                target_porosity,
                check_interval,
                servo_gain,
                max_wall_speed,
            } => ProcedureTable {
                kind: ProcedureKind::Compaction,
                stress_tolerance: Some(stress_tolerance),
                unbalanced_tolerance: Some(unbalanced_tolerance),
                compaction_friction_deg,
                target_porosity,
                check_interval: Some(check_interval),
                servo_gain: Some(servo_gain),
                max_wall_speed: Some(max_wall_speed),
            },
        }
    }
}

// ---- flow.walls.* ----

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum FlowKind {
    NoFlow,
    Water,
    Air,
}

/// `flow.walls.*` as read.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallFlowTable {
    kind: FlowKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pressure: Option<f64>,
    #[serde(default, deserialize_with = "rows2", skip_serializing_if = "Option::is_none")]
    table: Option<Vec<[f64; 2]>>,
}

impl TryFrom<WallFlowTable> for WallFlow {
    type Error = String;
    fn try_from(t: WallFlowTable) -> Result<Self, String> {
        let given = [("pressure", t.pressure.is_some()), ("table", t.table.is_some())];
        match t.kind {
            FlowKind::NoFlow => only("kind", "no_flow", &given, &["kind"]).map(|_| WallFlow::NoFlow),
            FlowKind::Water => Ok(WallFlow::Water { pressure: t.pressure, table: t.table }),
            FlowKind::Air => {
                only("kind", "air", &given, &["kind", "pressure"])?;
                Ok(WallFlow::Air { pressure: t.pressure.unwrap_or(0.0) })
            }
        }
    }
}

impl From<WallFlow> for WallFlowTable {
    fn from(w: WallFlow) -> Self {
        match w {
            WallFlow::NoFlow => WallFlowTable { kind: FlowKind::NoFlow, pressure: None, table: None },
            WallFlow::Water { pressure, table } => WallFlowTable { kind: FlowKind::Water, pressure, table },
            WallFlow::Air { pressure } => WallFlowTable { kind: FlowKind::Air, pressure: Some(pressure), table: None },
        }
    }
}

// ---- errors ----

/// A TOML or type error of a case file as one line: `line L: `dotted.key`: message`, the key found
/// from the error's position in `text`; toml's own report (with the excerpt) when it has no
/// position or the text does not parse.
pub fn parse_error(text: &str, e: &toml::de::Error) -> String {
    let Some(span) = e.span() else { return e.to_string() };
    let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
    match key_at(text, span.start) {
        Some(key) => format!("line {line}: `{key}`: {}", e.message().trim_end()),
        None => e.to_string(),
    }
}

/// The dotted key whose name or value holds byte `pos` of `text` (the deepest one).
pub fn key_at(text: &str, pos: usize) -> Option<String> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut path = Vec::new();
    let mut best = Vec::new();
    walk_table(doc.as_table(), pos, &mut path, &mut best);
    (!best.is_empty()).then(|| join(&best))
}

fn join(path: &[String]) -> String {
    let mut s = String::new();
    for p in path {
        if !s.is_empty() && !p.starts_with('[') {
            s.push('.');
        }
        s.push_str(p);
    }
    s
}

fn holds(span: Option<std::ops::Range<usize>>, pos: usize) -> bool {
    span.is_some_and(|s| s.start <= pos && pos < s.end.max(s.start + 1))
}

fn note(hit: bool, path: &[String], best: &mut Vec<String>) {
    if hit && path.len() > best.len() {
        *best = path.to_vec();
    }
}

fn walk_table(t: &toml_edit::Table, pos: usize, path: &mut Vec<String>, best: &mut Vec<String>) {
    for (k, item) in t.iter() {
        path.push(k.to_string());
        let key_span = t.key(k).and_then(|k| k.span());
        note(holds(key_span, pos) || holds(item.span(), pos), path, best);
        match item {
            toml_edit::Item::Table(sub) => walk_table(sub, pos, path, best),
            toml_edit::Item::Value(v) => walk_value(v, pos, path, best),
            toml_edit::Item::ArrayOfTables(a) => {
                for (i, sub) in a.iter().enumerate() {
                    path.push(format!("[{i}]"));
                    note(holds(sub.span(), pos), path, best);
                    walk_table(sub, pos, path, best);
                    path.pop();
                }
            }
            toml_edit::Item::None => {}
        }
        path.pop();
    }
}

fn walk_value(v: &toml_edit::Value, pos: usize, path: &mut Vec<String>, best: &mut Vec<String>) {
    match v {
        toml_edit::Value::InlineTable(t) => {
            for (k, sub) in t.iter() {
                path.push(k.to_string());
                let key_span = t.key(k).and_then(|k| k.span());
                note(holds(key_span, pos) || holds(sub.span(), pos), path, best);
                walk_value(sub, pos, path, best);
                path.pop();
            }
        }
        toml_edit::Value::Array(a) => {
            for (i, sub) in a.iter().enumerate() {
                path.push(format!("[{i}]"));
                note(holds(sub.span(), pos), path, best);
                walk_value(sub, pos, path, best);
                path.pop();
            }
        }
        _ => {}
    }
}
