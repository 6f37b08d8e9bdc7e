//! The word-length search (`search: Some((datapaths: [...], constraints: [...]))`): from the
//! base formats, narrow each datapath in turn by one fraction bit at a time (total_bits − 1,
//! frac_bits − 1; the integer bits, which range decides, stay) while every constraint holds
//! on every point of the grid (typically one per scene); keep the narrowest that held and go
//! on to the next datapath from there. A candidate fails when a constraint does not hold on
//! some grid point, or when a point fails (e.g. the architecture refuses the format). Each
//! accepted candidate includes every earlier narrowing, so the last one accepted is the
//! combination found, and it was run.
//!
//! Candidates' points carry the searched datapaths as axes (`coeff=24.16`: total.frac bits);
//! their ids name only the datapaths narrowed so far (and the grid's axes).

use crate::file::{Point, Sweep};
use crate::id::point_id;
use crate::metric::{as_number, lookup};
use crate::table::Outcome;
use serde::Serialize;

/// One datapath's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Narrowest {
    pub datapath: String,
    /// (total_bits, frac_bits) at the start and the narrowest that held.
    pub start: (i64, i64),
    pub narrowest: (i64, i64),
    /// Why narrowing stopped: the first failed candidate (its id and what failed), or the
    /// `min_bits` floor.
    pub stopped_by: String,
}

/// The search's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SearchResult {
    pub datapaths: Vec<Narrowest>,
    /// `PATH=VALUE` overrides of the formats found (to paste into `--set` or an arch file).
    pub sets: Vec<String>,
    /// Candidates evaluated (each on every grid point).
    pub candidates: usize,
}

/// The formats (total, frac) of the searched datapaths in the base architecture.
pub fn start_formats(s: &Sweep) -> Vec<(String, (i64, i64))> {
    let tree = serde_json::to_value(&s.base_arch).expect("an architecture serialises");
    let Some(def) = &s.file.search else {
        return Vec::new();
    };
    def.datapaths
        .iter()
        .map(|d| {
            let f = &tree["datapath"][d];
            let t = f["total_bits"].as_i64().unwrap_or(0);
            let fr = f["frac_bits"].as_i64().unwrap_or(0);
            (d.clone(), (t, fr))
        })
        .collect()
}

/// The axis names of a search's table: the searched datapaths, then the grid's axes.
pub fn axis_names(s: &Sweep) -> Vec<String> {
    let mut n: Vec<String> = s
        .file
        .search
        .iter()
        .flat_map(|d| d.datapaths.iter().cloned())
        .collect();
    n.extend(s.axis_names.iter().cloned());
    n
}

fn fmt(f: (i64, i64)) -> String {
    format!("{}.{}", f.0, f.1)
}

/// The points of one candidate (`formats`, in datapath order) over the grid; `number` is
/// the candidate's position in the walk.
pub fn candidate_points(
    s: &Sweep,
    start: &[(String, (i64, i64))],
    formats: &[(i64, i64)],
    number: usize,
) -> Vec<Point> {
    let n = s.points.len();
    s.points
        .iter()
        .map(|g| {
            let mut changed = Vec::new();
            let mut axes = Vec::new();
            let mut sets = s.file.base.set.clone();
            for ((d, st), f) in start.iter().zip(formats) {
                axes.push((d.clone(), fmt(*f)));
                if f != st {
                    changed.push((d.clone(), fmt(*f)));
                    sets.push(format!("datapath.{d}.total_bits={}", f.0));
                    sets.push(format!("datapath.{d}.frac_bits={}", f.1));
                }
            }
            sets.extend(g.sets[s.file.base.set.len()..].iter().cloned());
            changed.extend(g.axes.iter().cloned());
            axes.extend(g.axes.iter().cloned());
            let id = if changed.is_empty() {
                "start".to_string()
            } else {
                point_id(&changed)
            };
            Point {
                index: number * n + g.index,
                id,
                axes,
                sets,
                scene: g.scene.clone(),
                width: g.width,
                height: g.height,
                mode: g.mode.clone(),
            }
        })
        .collect()
}

/// Why a candidate's outcomes fail the constraints (`None`: they hold everywhere).
pub fn failure(s: &Sweep, outcomes: &[Outcome]) -> Option<String> {
    let def = s.file.search.as_ref()?;
    for o in outcomes {
        if o.exit_code != 0 {
            return Some(format!(
                "{}: exit code {}: {}",
                o.point.id, o.exit_code, o.message
            ));
        }
        for c in &def.constraints {
            let v = o
                .report
                .as_ref()
                .and_then(|r| as_number(lookup(r, c.path())));
            if !c.holds(v) {
                let shown = v.map_or("absent".to_string(), |v| format!("{v}"));
                return Some(format!(
                    "{}: {} = {shown}, needs {}",
                    o.point.id,
                    c.path(),
                    c.describe()
                ));
            }
        }
    }
    None
}

/// Runs the search; `eval` runs the points of one candidate and returns their outcomes in
/// order. Deterministic when `eval` is.
pub fn run<E: FnMut(&[Point]) -> Vec<Outcome>>(s: &Sweep, mut eval: E) -> SearchResult {
    let start = start_formats(s);
    let min_bits = s.file.search.as_ref().map_or(2, |d| d.min_bits as i64);
    let mut formats: Vec<(i64, i64)> = start.iter().map(|(_, f)| *f).collect();
    let mut number = 0;
    let mut out = Vec::new();
    // The start itself must hold, or nothing narrower is meaningful.
    let first = eval(&candidate_points(s, &start, &formats, number));
    number += 1;
    let start_fails = failure(s, &first);
    for (k, (d, st)) in start.iter().enumerate() {
        let stopped_by = if let Some(why) = &start_fails {
            format!("the start fails: {why}")
        } else {
            loop {
                let cur = formats[k];
                if cur.0 - 1 < min_bits {
                    break format!("min_bits ({min_bits})");
                }
                let mut cand = formats.clone();
                cand[k] = (cur.0 - 1, cur.1 - 1);
                let pts = candidate_points(s, &start, &cand, number);
                number += 1;
                let res = eval(&pts);
                match failure(s, &res) {
                    None => formats = cand,
                    Some(why) => break format!("{}: {why}", fmt(cand[k])),
                }
            }
        };
        out.push(Narrowest {
            datapath: d.clone(),
            start: *st,
            narrowest: formats[k],
            stopped_by,
        });
    }
    let sets = start
        .iter()
        .zip(&formats)
        .filter(|((_, st), f)| st != *f)
        .flat_map(|((d, _), f)| {
            [
                format!("datapath.{d}.total_bits={}", f.0),
                format!("datapath.{d}.frac_bits={}", f.1),
            ]
        })
        .collect();
    SearchResult {
        datapaths: out,
        sets,
        candidates: number,
    }
}
