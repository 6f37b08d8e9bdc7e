//! `DIR/sweep.json`: what a sweep folder was made by (the sweep's definition: base, axes,
//! search), its points and what to tabulate. A folder is resumed only by a sweep with the same
//! definition; otherwise [`differences`] names what changed.

use crate::file::{Objective, Point, Sweep};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The file name of the manifest in a sweep folder.
pub const MANIFEST: &str = "sweep.json";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// 1.
    pub format: u32,
    /// The sweep file as given when the folder was made.
    pub sweep_file: String,
    /// Base, axes and search: equal definitions make the same points.
    pub definition: Value,
    pub axis_names: Vec<String>,
    pub metrics: Vec<String>,
    pub objectives: Vec<Objective>,
    /// The grid's points (a search adds its own as it goes; each point's folder has its
    /// `point.json`).
    pub points: Vec<Point>,
    pub search: bool,
}

impl Manifest {
    pub fn of(s: &Sweep) -> Manifest {
        Manifest {
            format: 1,
            sweep_file: s.path.display().to_string(),
            definition: s.definition.clone(),
            axis_names: s.axis_names.clone(),
            metrics: s.metrics.clone(),
            objectives: s.file.objectives.clone(),
            points: s.points.clone(),
            search: s.file.search.is_some(),
        }
    }
}

fn show(v: Option<&Value>) -> String {
    match v {
        None => "absent".into(),
        Some(v) => {
            let s = v.to_string();
            if s.chars().count() > 60 {
                format!("{}…", s.chars().take(60).collect::<String>())
            } else {
                s
            }
        }
    }
}

/// The fields that differ between two definitions, as `path: was X, now Y` (depth first, in
/// key order; `scene_hash` / `arch_hash` differ when a file's contents changed).
pub fn differences(old: &Value, new: &Value) -> Vec<String> {
    let mut out = Vec::new();
    diff(old, new, String::new(), &mut out);
    out
}

fn diff(a: &Value, b: &Value, at: String, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let p = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => diff(u, v, p, out),
                    (u, v) => out.push(format!("{p}: was {}, now {}", show(u), show(v))),
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                diff(u, v, format!("{at}[{i}]"), out);
            }
        }
        _ if a != b => out.push(format!(
            "{at}: was {}, now {}",
            show(Some(a)),
            show(Some(b))
        )),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn differences_name_the_changed_fields() {
        let a = json!({"base": {"width": 32, "set": []}, "axes": [{"values": ["1", "2"]}]});
        let b = json!({"base": {"width": 16, "set": []}, "axes": [{"values": ["1", "4"]}]});
        assert_eq!(
            differences(&a, &b),
            vec![
                "axes[0].values[1]: was \"2\", now \"4\"",
                "base.width: was 32, now 16"
            ]
        );
        assert!(differences(&a, &a).is_empty());
        let c = json!({"axes": []});
        assert_eq!(
            differences(&json!({"axes": [1]}), &c),
            vec!["axes: was [1], now []"]
        );
    }
}
