//! Environment configurations from Python: a preset, with a JSON object merged over it.

use locotouch_env::EnvConfig;
use locotouch_env::distill::student_env;
use pyo3::prelude::*;
use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::errors::{ConfigError, json_err};

/// The presets, by name: what each is, for the docs and the error of an unknown one.
pub const PRESETS: [(&str, &str); 5] = [
    (
        "teacher",
        "the transport teacher's training environment (object state, no skin)",
    ),
    (
        "student",
        "the distillation environment: the teacher's task with the skin on, 10 s episodes, 20-40 ms sensor latency",
    ),
    (
        "transport",
        "the default task with every observation group (object state and skin)",
    ),
    (
        "teacher_no_object",
        "the paper's ablation: the teacher's task, proprioception only in the actor",
    ),
    (
        "locomotion",
        "walking without an object (the authors' locomotion baseline)",
    ),
];

/// The preset `name`'s configuration.
pub fn preset(name: &str) -> PyResult<EnvConfig> {
    Ok(match name.replace('-', "_").as_str() {
        "teacher" => EnvConfig::teacher(),
        "student" => student_env(&EnvConfig::teacher()),
        "transport" | "default" => EnvConfig::default(),
        "teacher_no_object" => EnvConfig::teacher_without_object_state(),
        "locomotion" => EnvConfig::locomotion_only(),
        other => {
            let names: Vec<_> = PRESETS.iter().map(|(n, _)| *n).collect();
            return Err(ConfigError::new_err(format!(
                "unknown preset `{other}`: one of {}",
                names.join(", ")
            )));
        }
    })
}

/// Merges `over` into `base`: objects key by key (recursively), anything else replaced.
pub fn merge(base: &mut Value, over: Value) {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// Reads `value` as a `T`, naming the path of a field that is unknown or of the wrong type.
pub fn from_value<T: DeserializeOwned>(what: &str, value: Value) -> PyResult<T> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let at = if path == "." {
            String::new()
        } else {
            format!(" at `{path}`")
        };
        ConfigError::new_err(format!("{what}{at}: {}", e.into_inner()))
    })
}

/// Parses a JSON text, or an empty object for `None`.
pub fn parse(what: &str, json: Option<&str>) -> PyResult<Value> {
    match json {
        None => Ok(Value::Object(Default::default())),
        Some(text) => serde_json::from_str(text)
            .map_err(|e| ConfigError::new_err(format!("{what}: not JSON: {e}"))),
    }
}

/// `T::default()` with the JSON object `overrides` merged over it.
pub fn defaults_with<T: DeserializeOwned + serde::Serialize + Default>(
    what: &str,
    overrides: Option<&str>,
) -> PyResult<T> {
    let mut base = serde_json::to_value(T::default()).map_err(json_err)?;
    merge(&mut base, parse(what, overrides)?);
    from_value(what, base)
}

/// The environment configuration of `preset` with `overrides` (a JSON object) merged over it.
pub fn resolve(preset_name: &str, overrides: Option<&str>) -> PyResult<EnvConfig> {
    let mut base = serde_json::to_value(preset(preset_name)?).map_err(json_err)?;
    let over = parse("environment config", overrides)?;
    if !over.is_object() {
        return Err(ConfigError::new_err(
            "environment config: expected a JSON object (a dict of fields)",
        ));
    }
    merge(&mut base, over);
    from_value("environment config", base)
}

/// The preset's configuration as JSON (every field, with its default).
#[pyfunction]
pub fn preset_config_json(preset: &str) -> PyResult<String> {
    serde_json::to_string(&self::preset(preset)?).map_err(json_err)
}

/// The configuration `overrides` (JSON) over `preset`, checked, as JSON.
#[pyfunction]
#[pyo3(signature = (preset, overrides=None))]
pub fn resolve_config_json(preset: &str, overrides: Option<&str>) -> PyResult<String> {
    serde_json::to_string(&resolve(preset, overrides)?).map_err(json_err)
}

/// The preset names and what each is.
#[pyfunction]
pub fn preset_names() -> Vec<(&'static str, &'static str)> {
    PRESETS.to_vec()
}
