//! `summary.json`: the key figures of a run, for scripted studies. A JSON object built up by each
//! stage (later stages add their own keys) and written atomically at the end of the run.

use super::{atomic_write, IoError};
use serde_json::{Map, Value};
use std::path::Path;

/// Key figures of a run, in insertion order.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    map: Map<String, Value>,
}

impl Summary {
    /// Sets `key` to `value` (any serialisable value; numbers in SI units, key names carry the unit).
    pub fn set(&mut self, key: &str, value: impl serde::Serialize) {
        self.map.insert(key.to_string(), serde_json::to_value(value).unwrap_or(Value::Null));
    }

    /// Adds every key of `other` (replacing keys already set).
    pub fn merge(&mut self, other: Summary) {
        self.map.extend(other.map);
    }

    pub fn get(&self, key: &str) -> Option<&Value> {
        self.map.get(key)
    }

    /// The summary as one JSON object.
    pub fn to_value(&self) -> Value {
        Value::Object(self.map.clone())
    }

    /// Writes the summary as pretty JSON to `path`, atomically.
    pub fn write(&self, path: &Path) -> Result<(), IoError> {
        let text = serde_json::to_string_pretty(&self.map).map_err(|e| IoError::file(path, e))?;
        atomic_write(path, (text + "\n").as_bytes())
    }
}
