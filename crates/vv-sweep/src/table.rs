//! The tables of a sweep: `results.csv` and `results.json` (one row per point), `pareto.csv`
//! (the rows on the front). Columns, in this order: `index`, `id`, every axis, every metric,
//! `wall_s` (host seconds of the point: the only column that is not deterministic),
//! `exit_code` (0, or the point's failure: 2 bad input, 3 deadlock, 4 model bug) and
//! `message` (the failure's one line, empty on success).

use crate::file::{Point, Sense};
use crate::metric::{as_number, lookup};
use crate::pareto;
use serde::Serialize;
use serde_json::Value;

/// One point's outcome.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub point: Point,
    /// `report.json`, when written (a point that is not bit exact has one and fails).
    pub report: Option<Value>,
    /// 0 on success.
    pub exit_code: u8,
    pub message: String,
}

/// One row.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub index: usize,
    pub id: String,
    /// Axis name → value, in axis order.
    pub axes: Vec<(String, String)>,
    /// Metric path → value (`null` when absent or null in the report).
    pub metrics: Vec<(String, Value)>,
    pub wall_s: Option<f64>,
    pub exit_code: u8,
    pub message: String,
}

/// A sweep's table.
#[derive(Debug, Clone)]
pub struct Table {
    pub axis_names: Vec<String>,
    pub metric_names: Vec<String>,
    pub rows: Vec<Row>,
}

impl Table {
    /// The rows of `outcomes` (in the order given) with `metrics` looked up in each report.
    pub fn new(axis_names: &[String], metrics: &[String], outcomes: &[Outcome]) -> Table {
        let rows = outcomes
            .iter()
            .map(|o| {
                let get = |p: &str| o.report.as_ref().and_then(|r| lookup(r, p)).cloned();
                Row {
                    index: o.point.index,
                    id: o.point.id.clone(),
                    axes: axis_names
                        .iter()
                        .map(|n| {
                            let v = o
                                .point
                                .axes
                                .iter()
                                .find(|(k, _)| k == n)
                                .map(|(_, v)| v.clone())
                                .unwrap_or_default();
                            (n.clone(), v)
                        })
                        .collect(),
                    metrics: metrics
                        .iter()
                        .map(|m| (m.clone(), get(m).unwrap_or(Value::Null)))
                        .collect(),
                    wall_s: get("host.wall_s").and_then(|v| v.as_f64()),
                    exit_code: o.exit_code,
                    message: o.message.clone(),
                }
            })
            .collect();
        Table {
            axis_names: axis_names.to_vec(),
            metric_names: metrics.to_vec(),
            rows,
        }
    }

    /// The metric of a row as a number (see [`as_number`]); NaN for a failed point.
    pub fn number(&self, row: &Row, metric: &str) -> f64 {
        if row.exit_code != 0 {
            return f64::NAN;
        }
        let v = row
            .metrics
            .iter()
            .find(|(k, _)| k == metric)
            .map(|(_, v)| v);
        as_number(v).unwrap_or(f64::NAN)
    }

    /// The rows on the Pareto front of `objectives`, in table order.
    pub fn front(&self, objectives: &[(String, Sense)]) -> Vec<usize> {
        let rows: Vec<Vec<f64>> = self
            .rows
            .iter()
            .map(|r| objectives.iter().map(|(p, _)| self.number(r, p)).collect())
            .collect();
        let senses: Vec<Sense> = objectives.iter().map(|(_, s)| *s).collect();
        if senses.is_empty() {
            return Vec::new();
        }
        pareto::front(&rows, &senses)
    }

    fn header(&self) -> Vec<String> {
        let mut h = vec!["index".to_string(), "id".to_string()];
        h.extend(self.axis_names.iter().cloned());
        h.extend(self.metric_names.iter().cloned());
        h.extend(["wall_s", "exit_code", "message"].map(String::from));
        h
    }

    fn csv_row(r: &Row) -> Vec<String> {
        let mut c = vec![r.index.to_string(), r.id.clone()];
        c.extend(r.axes.iter().map(|(_, v)| v.clone()));
        c.extend(r.metrics.iter().map(|(_, v)| match v {
            Value::Null => String::new(),
            Value::String(s) => s.clone(),
            // A fast-mode point's estimated figure: its estimate (`low`, `high` by path).
            Value::Object(_) if as_number(Some(v)).is_some() => {
                as_number(Some(v)).map_or(String::new(), |x| x.to_string())
            }
            v => v.to_string(),
        }));
        c.push(r.wall_s.map(|s| format!("{s:.3}")).unwrap_or_default());
        c.push(r.exit_code.to_string());
        c.push(r.message.clone());
        c
    }

    /// CSV of the given rows (RFC 4180 quoting).
    pub fn csv_of(&self, rows: &[usize]) -> String {
        let mut out = line(&self.header());
        for &i in rows {
            out.push_str(&line(&Table::csv_row(&self.rows[i])));
        }
        out
    }

    /// `results.csv`.
    pub fn csv(&self) -> String {
        self.csv_of(&(0..self.rows.len()).collect::<Vec<_>>())
    }

    /// `results.json`: `{"axes": [...], "metrics": [...], "rows": [{index, id, axes: {..},
    /// metrics: {..}, wall_s, exit_code, message}]}`.
    pub fn json(&self) -> Value {
        let rows: Vec<Value> = self
            .rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "index": r.index,
                    "id": r.id,
                    "axes": r.axes.iter().map(|(k, v)| (k.clone(), Value::String(v.clone()))).collect::<serde_json::Map<_, _>>(),
                    "metrics": r.metrics.iter().cloned().collect::<serde_json::Map<_, _>>(),
                    "wall_s": r.wall_s,
                    "exit_code": r.exit_code,
                    "message": r.message,
                })
            })
            .collect();
        serde_json::json!({"axes": self.axis_names, "metrics": self.metric_names, "rows": rows})
    }
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn line(cells: &[String]) -> String {
    let mut s = cells.iter().map(|c| quote(c)).collect::<Vec<_>>().join(",");
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn point(i: usize, v: &str) -> Point {
        Point {
            index: i,
            id: format!("a={v}"),
            axes: vec![("a".into(), v.into())],
            sets: vec![],
            scene: "s.ron".into(),
            width: 8,
            height: 8,
            mode: "full".into(),
        }
    }

    #[test]
    fn csv_has_stable_columns_and_quotes() {
        let o = vec![
            Outcome {
                point: point(0, "1"),
                report: Some(
                    json!({"cycles": 10, "bound": {"unit": "p0.evaluator"}, "host": {"wall_s": 0.5}}),
                ),
                exit_code: 0,
                message: String::new(),
            },
            Outcome {
                point: point(1, "2"),
                report: None,
                exit_code: 3,
                message: "deadlocked: p0, \"stack\"".into(),
            },
        ];
        let t = Table::new(&["a".into()], &["cycles".into(), "bound.unit".into()], &o);
        assert_eq!(
            t.csv(),
            "index,id,a,cycles,bound.unit,wall_s,exit_code,message\n\
             0,a=1,1,10,p0.evaluator,0.500,0,\n\
             1,a=2,2,,,,3,\"deadlocked: p0, \"\"stack\"\"\"\n"
        );
        assert!(t.number(&t.rows[1], "cycles").is_nan());
        assert_eq!(t.front(&[("cycles".into(), Sense::Min)]), vec![0]);
        assert_eq!(t.json()["rows"][0]["metrics"]["cycles"], json!(10));
    }
}
