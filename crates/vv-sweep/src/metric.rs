//! Report fields by dotted path (`cycles`, `error.fixed_vs_float.psnr_db`,
//! `units.p0.evaluator.utilization`). Keys may themselves hold dots (`p0.evaluator`,
//! `p0.subdivision->evaluator`): at each level the longest run of segments that is a key wins.

use serde_json::Value;

/// The value at `path` in `v`, or `None` when some key is missing.
pub fn lookup<'a>(v: &'a Value, path: &str) -> Option<&'a Value> {
    let segs: Vec<&str> = path.split('.').collect();
    walk(v, &segs)
}

fn walk<'a>(v: &'a Value, segs: &[&str]) -> Option<&'a Value> {
    if segs.is_empty() {
        return Some(v);
    }
    match v {
        Value::Object(m) => (1..=segs.len()).rev().find_map(|n| {
            let key = segs[..n].join(".");
            m.get(&key).and_then(|next| walk(next, &segs[n..]))
        }),
        Value::Array(a) => {
            let i: usize = segs[0].parse().ok()?;
            walk(a.get(i)?, &segs[1..])
        }
        _ => None,
    }
}

/// A metric's value as a number for the Pareto front and plots: numbers as they are,
/// booleans 0/1, `null` as +∞ (the only null numbers of a report are `psnr_db` of equal
/// images, which is infinite); an estimated figure of a fast-mode point (`{estimate, low,
/// high}`, docs/REPORTS.md, "Fast modes") as its `estimate`; strings and missing values are
/// `None`.
pub fn as_number(v: Option<&Value>) -> Option<f64> {
    match v? {
        Value::Number(n) => n.as_f64(),
        Value::Object(m) if m.contains_key("low") && m.contains_key("high") => {
            m.get("estimate").and_then(Value::as_f64)
        }
        Value::Bool(b) => Some(*b as u8 as f64),
        Value::Null => Some(f64::INFINITY),
        _ => None,
    }
}

/// The keys at the top level of a report, for error messages.
pub fn top_keys(v: &Value) -> Vec<String> {
    match v {
        Value::Object(m) => m.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn paths_reach_keys_with_dots() {
        let r = json!({"cycles": 10, "units": {"p0.evaluator": {"utilization": 0.5}},
                       "error": {"fixed_vs_float": {"psnr_db": null}}, "list": [1, {"a": 2}]});
        assert_eq!(lookup(&r, "cycles"), Some(&json!(10)));
        assert_eq!(
            lookup(&r, "units.p0.evaluator.utilization"),
            Some(&json!(0.5))
        );
        assert_eq!(lookup(&r, "list.1.a"), Some(&json!(2)));
        assert_eq!(lookup(&r, "units.p1.evaluator"), None);
        assert_eq!(lookup(&r, "area"), None);
        assert_eq!(
            as_number(lookup(&r, "error.fixed_vs_float.psnr_db")),
            Some(f64::INFINITY)
        );
        assert_eq!(as_number(lookup(&r, "units")), None);
        let fast = json!({"cycles": {"estimate": 12.5, "low": 10.0, "high": null}});
        assert_eq!(as_number(lookup(&fast, "cycles")), Some(12.5));
        assert_eq!(as_number(lookup(&fast, "cycles.low")), Some(10.0));
    }
}
