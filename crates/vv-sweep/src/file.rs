//! The sweep file (`configs/sweeps/*.ron`, format in `docs/EXPLORATION.md`): a base design,
//! axes over field paths, the metrics to tabulate and the objectives of the Pareto front, and
//! optionally a word-length search. Unknown keys are errors; every other error names the
//! field (`axes[1].values[2]`) and where it is written (`file:line:col`).

use crate::id::{fnv1a, point_id};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};
use vv_pipeline::overrides::Override;
use vv_pipeline::ArchConfig;
use vv_scene::{Invalid, SceneError, Seg};

/// Most points one sweep may have.
pub const MAX_POINTS: usize = 100_000;

/// A whole sweep file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    pub base: Base,
    /// Combined as a product in file order (the first axis varies slowest), except axes that
    /// share a `zip` tag, which advance together.
    #[serde(default)]
    pub axes: Vec<Axis>,
    /// Report fields to tabulate, by dotted path into `report.json`.
    #[serde(default)]
    pub metrics: Vec<String>,
    /// Objectives of the Pareto front (their paths are tabulated too).
    #[serde(default)]
    pub objectives: Vec<Objective>,
    /// A word-length search instead of only the grid (`Some((...))`).
    #[serde(default)]
    pub search: Option<SearchDef>,
}

/// What every point starts from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Base {
    /// Scene file, relative to the sweep file.
    pub scene: String,
    /// Architecture file, relative to the sweep file; empty: the built-in baseline.
    #[serde(default)]
    pub arch: String,
    /// Image size (overrides the scene's camera).
    pub width: u32,
    pub height: u32,
    /// `PATH=VALUE` overrides of the architecture applied to every point, before the axes.
    #[serde(default)]
    pub set: Vec<String>,
    /// Run the ground truth (cached per scene and size: it does not depend on the
    /// architecture).
    #[serde(default)]
    pub truth: bool,
    /// Write every image of each point; otherwise only `thumb.png`.
    #[serde(default)]
    pub images: bool,
}

/// One axis: a field path and its values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// A field of the architecture (`cycle.pipelines`, as for `--set`), or `scene` (a scene
    /// file relative to the sweep file), `width`, `height` or `size` (both).
    pub path: String,
    /// The axis' name in ids and tables; default: the path without a leading `datapath.`,
    /// `cycle.units.`, `cycle.` or `algorithm.`.
    #[serde(default)]
    pub name: String,
    pub values: Values,
    /// Axes with the same non-empty tag are zipped: they must have as many values, and
    /// advance together as one axis of the product.
    #[serde(default)]
    pub zip: String,
}

/// The values of an axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Values {
    /// Each value as it would be written in the file at that place: `1`, `0.5`, `true`, or
    /// a string holding RON (`"HalfEven"`, `"(index_bits: 6, entry_bits: 16, interpolate: false)"`,
    /// a scene path).
    List(Vec<Scalar>),
    /// `from`, `from + step`, … up to `to` inclusive; integers when all three are.
    Range { from: f64, to: f64, step: f64 },
}

/// One value of a list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Scalar {
    Bool(bool),
    Int(i64),
    Float(f64),
    Text(String),
}

impl Scalar {
    /// The value as RON text (what `--set PATH=VALUE` takes).
    pub fn text(&self) -> String {
        match self {
            Scalar::Bool(b) => b.to_string(),
            Scalar::Int(i) => i.to_string(),
            Scalar::Float(f) => fmt_float(*f),
            Scalar::Text(s) => s.clone(),
        }
    }
}

fn fmt_float(f: f64) -> String {
    let r = (f * 1e12).round() / 1e12;
    let s = format!("{r}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// An objective of the Pareto front: a report field by path, minimised or maximised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Objective {
    Min(String),
    Max(String),
}

/// Whether smaller or larger is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    Min,
    Max,
}

impl Objective {
    pub fn path(&self) -> &str {
        match self {
            Objective::Min(p) | Objective::Max(p) => p,
        }
    }
    pub fn sense(&self) -> Sense {
        match self {
            Objective::Min(_) => Sense::Min,
            Objective::Max(_) => Sense::Max,
        }
    }
}

/// The word-length search: from the base formats, narrow each datapath in turn by one
/// fraction bit (total_bits − 1, frac_bits − 1: the integer bits, set by range, stay) while
/// every constraint holds on every point of the grid; keep the narrowest that held and go on
/// to the next datapath from there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchDef {
    /// Datapath names (`coeff`, `depth`, …: the formats of the arch's `datapath` section).
    pub datapaths: Vec<String>,
    pub constraints: Vec<Constraint>,
    /// Fewest total bits tried (default 2).
    #[serde(default = "default_min_bits")]
    pub min_bits: u8,
}

fn default_min_bits() -> u8 {
    2
}

/// A constraint on a report field: `AtMost("error.fixed_vs_float.mean_abs", 1.0)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Constraint {
    AtMost(String, f64),
    AtLeast(String, f64),
}

impl Constraint {
    pub fn path(&self) -> &str {
        match self {
            Constraint::AtMost(p, _) | Constraint::AtLeast(p, _) => p,
        }
    }
    /// Whether `v` satisfies the constraint (a missing value does not).
    pub fn holds(&self, v: Option<f64>) -> bool {
        match (self, v) {
            (Constraint::AtMost(_, lim), Some(v)) => v <= *lim,
            (Constraint::AtLeast(_, lim), Some(v)) => v >= *lim,
            _ => false,
        }
    }
    pub fn describe(&self) -> String {
        match self {
            Constraint::AtMost(p, l) => format!("{p} ≤ {l}"),
            Constraint::AtLeast(p, l) => format!("{p} ≥ {l}"),
        }
    }
}

/// One design point of the grid (or of a search).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Point {
    /// Position in the grid (the order of `--list`, `--shard` and the tables).
    pub index: usize,
    pub id: String,
    /// (axis name, value text) in axis order.
    pub axes: Vec<(String, String)>,
    /// The architecture overrides: `base.set`, then one per architecture axis.
    pub sets: Vec<String>,
    /// The scene file as written in the sweep file (relative to it).
    pub scene: String,
    pub width: u32,
    pub height: u32,
    /// How the point's cycles are found (a `mode` axis, [`parse_mode`]): `full` (every
    /// model, the default, not written in `point.json`), `bound` or `sample F [seed N]`.
    #[serde(default = "full_mode", skip_serializing_if = "is_full_mode")]
    pub mode: String,
}

fn full_mode() -> String {
    "full".to_string()
}

fn is_full_mode(m: &String) -> bool {
    m == "full"
}

/// How a point's cycles are found: the full cycle model, or a fast mode of `vvsim run`
/// (docs/PERFORMANCE.md, "Fast modes").
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Every model, as `vvsim run`.
    Full,
    /// `--estimate bound`.
    Bound,
    /// `--sample FRACTION --seed SEED`.
    Sample { fraction: f64, seed: u64 },
}

/// A `mode` axis value: `full`, `bound`, `sample F` or `sample F seed N` (F in (0, 1], N a
/// whole number; the seed defaults to 1).
pub fn parse_mode(s: &str) -> Result<Mode, String> {
    let w: Vec<&str> = s.split_whitespace().collect();
    let want = "`full`, `bound`, `sample F` or `sample F seed N`";
    match w.as_slice() {
        ["full"] => Ok(Mode::Full),
        ["bound"] => Ok(Mode::Bound),
        ["sample", f, rest @ ..] => {
            let fraction: f64 = f
                .parse()
                .map_err(|_| format!("`{s}`: `{f}` is not a fraction in (0, 1]"))?;
            if !(fraction.is_finite() && fraction > 0.0 && fraction <= 1.0) {
                return Err(format!("`{s}`: the fraction must be in (0, 1]"));
            }
            let seed = match rest {
                [] => 1,
                ["seed", n] => n
                    .parse()
                    .map_err(|_| format!("`{s}`: the seed `{n}` is not a whole number"))?,
                _ => return Err(format!("`{s}`: expected {want}")),
            };
            Ok(Mode::Sample { fraction, seed })
        }
        _ => Err(format!("`{s}`: a mode is {want}")),
    }
}

/// A loaded, validated sweep: the file, its base architecture and its points.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file as given.
    pub path: PathBuf,
    pub src: String,
    pub file: SweepFile,
    /// The architecture of `base` with `base.set` applied.
    pub base_arch: ArchConfig,
    pub arch_name: String,
    /// Axis names, in order.
    pub axis_names: Vec<String>,
    /// The grid's points.
    pub points: Vec<Point>,
    /// The tabulated report fields: `metrics`, then objective and constraint paths not
    /// already among them.
    pub metrics: Vec<String>,
    /// What decides whether an existing folder was made by this sweep (`DIR/sweep.json`):
    /// the base (with a hash of the scene and arch files' contents), the axes and the search.
    pub definition: Value,
}

fn field(segs: &[Seg], name: &str) -> Vec<Seg> {
    let mut v = segs.to_vec();
    v.push(Seg::Field(name.into()));
    v
}

fn index(segs: &[Seg], i: usize) -> Vec<Seg> {
    let mut v = segs.to_vec();
    v.push(Seg::Index(i));
    v
}

fn f(path: &[&str]) -> Vec<Seg> {
    path.iter().map(|s| Seg::Field(s.to_string())).collect()
}

fn invalid(path: Vec<Seg>, msg: impl Into<String>) -> Invalid {
    Invalid {
        path,
        msg: msg.into(),
    }
}

/// The default name of an axis from its path.
pub fn default_name(path: &str) -> String {
    for pre in ["datapath.", "cycle.units.", "cycle.", "algorithm."] {
        if let Some(rest) = path.strip_prefix(pre) {
            if !rest.is_empty() {
                return rest.to_string();
            }
        }
    }
    path.to_string()
}

/// Pseudo-paths that are not architecture fields.
pub const SPECIAL_PATHS: [&str; 5] = ["scene", "width", "height", "size", "mode"];

impl Sweep {
    /// Reads, parses and validates a sweep file.
    pub fn load(path: &Path) -> Result<Sweep, SceneError> {
        let src = vv_scene::input::read_text(path)?;
        Sweep::parse(&src, path)
    }

    /// Parses and validates sweep text; `path` names it in errors and relative paths resolve
    /// against its folder.
    pub fn parse(src: &str, path: &Path) -> Result<Sweep, SceneError> {
        let name = path.display().to_string();
        let file: SweepFile = vv_scene::parse_ron(src, &name)?;
        let here = path.parent().map(Path::to_path_buf).unwrap_or_default();
        build(src, path, &here, file).map_err(|e| match e {
            Build::Invalid(i) => vv_scene::locate_error(src, &name, i),
            Build::Scene(e) => e,
        })
    }

    /// A file referred to by the sweep (scene, arch), resolved against the sweep file's folder.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        let p = Path::new(rel);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path
                .parent()
                .map(|d| d.join(p))
                .unwrap_or_else(|| p.to_path_buf())
        }
    }

    /// The `file:line:col: field: message` error of a field of this file.
    pub fn error_at(&self, path: Vec<Seg>, msg: String) -> SceneError {
        vv_scene::locate_error(
            &self.src,
            &self.path.display().to_string(),
            invalid(path, msg),
        )
    }

    /// The objectives' senses.
    pub fn senses(&self) -> Vec<Sense> {
        self.file.objectives.iter().map(Objective::sense).collect()
    }
}

enum Build {
    Invalid(Invalid),
    /// An error of a file the sweep refers to, located in that file.
    Scene(SceneError),
}

impl From<Invalid> for Build {
    fn from(i: Invalid) -> Self {
        Build::Invalid(i)
    }
}

fn resolve_in(here: &Path, rel: &str) -> PathBuf {
    let p = Path::new(rel);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        here.join(p)
    }
}

/// Checks that a scene file reads and parses at the given size.
fn check_scene(here: &Path, rel: &str, at: Vec<Seg>, w: u32, h: u32) -> Result<u64, Build> {
    let p = resolve_in(here, rel);
    let text = std::fs::read_to_string(&p)
        .map_err(|e| invalid(at.clone(), format!("{}: {e}", p.display())))?;
    let base = p.parent().map(Path::to_path_buf).unwrap_or_default();
    vv_scene::Scene::parse(&text, &p.display().to_string(), &base, Some((w, h)))
        .map_err(Build::Scene)?;
    Ok(fnv1a(text.as_bytes()))
}

/// The keys of `tree` along `path`, or the message saying which segment is unknown.
fn check_path(tree: &Value, path: &str) -> Result<(), String> {
    let mut v = tree;
    let segs: Vec<&str> = path.split('.').collect();
    for (i, seg) in segs.iter().enumerate() {
        match v {
            Value::Object(m) => match m.get(*seg) {
                Some(next) => v = next,
                None => {
                    let at = if i == 0 {
                        "the top level of the architecture".to_string()
                    } else {
                        format!("`{}`", segs[..i].join("."))
                    };
                    let keys: Vec<&str> = m.keys().map(String::as_str).collect();
                    return Err(format!(
                        "unknown field `{seg}` at {at} (expected one of: {}{})",
                        keys.join(", "),
                        if i == 0 {
                            ", or scene, width, height, size"
                        } else {
                            ""
                        }
                    ));
                }
            },
            _ => {
                return Err(format!(
                    "`{}` is a value, not a section: it has no field `{seg}`",
                    segs[..i].join(".")
                ))
            }
        }
    }
    Ok(())
}

fn axis_texts(a: &Axis, at: &[Seg]) -> Result<Vec<String>, Invalid> {
    let vals_at = field(at, "values");
    match &a.values {
        Values::List(v) => {
            if v.is_empty() {
                return Err(invalid(vals_at, "an axis needs at least one value"));
            }
            Ok(v.iter().map(Scalar::text).collect())
        }
        Values::Range { from, to, step } => {
            if !(from.is_finite() && to.is_finite() && step.is_finite()) || *step <= 0.0 {
                return Err(invalid(
                    vals_at,
                    "a range needs finite bounds and a step > 0",
                ));
            }
            if to < from {
                return Err(invalid(
                    vals_at,
                    format!("range from {from} to {to}: `to` is below `from`"),
                ));
            }
            let n = ((to - from) / step + 1e-9).floor() as usize + 1;
            if n > MAX_POINTS {
                return Err(invalid(
                    vals_at,
                    format!("the range has {n} values (most: {MAX_POINTS})"),
                ));
            }
            let ints = [from, to, step].iter().all(|x| x.fract() == 0.0);
            Ok((0..n)
                .map(|i| {
                    let v = from + i as f64 * step;
                    if ints {
                        format!("{}", v as i64)
                    } else {
                        fmt_float(v)
                    }
                })
                .collect())
        }
    }
}

fn build(src: &str, path: &Path, here: &Path, file: SweepFile) -> Result<Sweep, Build> {
    let _ = src;
    let b = &file.base;
    let max = vv_scene::MAX_RESOLUTION;
    for (k, v) in [("width", b.width), ("height", b.height)] {
        if v == 0 || v > max {
            return Err(invalid(f(&["base", k]), format!("must be in 1..={max}, got {v}")).into());
        }
    }
    let scene_hash = check_scene(here, &b.scene, f(&["base", "scene"]), b.width, b.height)?;
    let (arch, arch_name, arch_hash) = if b.arch.is_empty() {
        (
            ArchConfig::baseline(),
            "<built-in baseline.ron>".to_string(),
            0,
        )
    } else {
        let p = resolve_in(here, &b.arch);
        let text = std::fs::read_to_string(&p)
            .map_err(|e| invalid(f(&["base", "arch"]), format!("{}: {e}", p.display())))?;
        let a = ArchConfig::parse(&text, &p.display().to_string()).map_err(Build::Scene)?;
        (a, p.display().to_string(), fnv1a(text.as_bytes()))
    };
    for (i, s) in b.set.iter().enumerate() {
        vv_pipeline::overrides::apply(&arch, &[s])
            .map_err(|e| invalid(index(&f(&["base", "set"]), i), e.to_string()))?;
    }
    let base_arch = arch
        .with_overrides(&b.set)
        .map_err(|e| invalid(f(&["base", "set"]), e.to_string()))?;
    let tree = serde_json::to_value(&base_arch).expect("an architecture serialises");

    // Axes: names, values, checks.
    let mut names: Vec<String> = Vec::new();
    let mut texts: Vec<Vec<String>> = Vec::new();
    let mut scene_hashes: Vec<(String, u64)> = Vec::new();
    for (i, a) in file.axes.iter().enumerate() {
        let at = index(&[Seg::Field("axes".into())], i);
        let name = if a.name.is_empty() {
            default_name(&a.path)
        } else {
            a.name.clone()
        };
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
        {
            return Err(invalid(
                field(&at, if a.name.is_empty() { "path" } else { "name" }),
                format!("`{name}`: an axis name is letters, digits, `.`, `_` and `-`"),
            )
            .into());
        }
        if names.contains(&name) {
            return Err(invalid(
                field(&at, "name"),
                format!("two axes are named `{name}` (give one a `name`)"),
            )
            .into());
        }
        if file.axes[..i].iter().any(|o| o.path == a.path) {
            return Err(invalid(
                field(&at, "path"),
                format!("`{}` is already an axis", a.path),
            )
            .into());
        }
        let vals = axis_texts(a, &at)?;
        let special = SPECIAL_PATHS.contains(&a.path.as_str());
        if !special {
            check_path(&tree, &a.path).map_err(|m| invalid(field(&at, "path"), m))?;
        }
        for (j, v) in vals.iter().enumerate() {
            let vat = if matches!(a.values, Values::List(_)) {
                index(&field(&at, "values"), j)
            } else {
                field(&at, "values")
            };
            match a.path.as_str() {
                "scene" => {
                    let h = check_scene(here, v, vat, b.width, b.height)?;
                    scene_hashes.push((v.clone(), h));
                }
                "width" | "height" | "size" => match v.parse::<u32>() {
                    Ok(n) if n >= 1 && n <= max => {}
                    _ => return Err(invalid(vat, format!("`{v}`: a size in 1..={max}")).into()),
                },
                "mode" => {
                    parse_mode(v).map_err(|m| invalid(vat, m))?;
                }
                p => {
                    let o = Override::parse(&format!("{p}={v}"))
                        .map_err(|e| invalid(vat.clone(), e.msg))?;
                    o.apply_to(&base_arch).map_err(|m| invalid(vat, m))?;
                }
            }
        }
        names.push(name);
        texts.push(vals);
    }
    // Zip groups: each group is one factor of the product, at its first axis' position.
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, a) in file.axes.iter().enumerate() {
        let g = if a.zip.is_empty() {
            None
        } else {
            groups.iter().position(|g| file.axes[g[0]].zip == a.zip)
        };
        match g {
            Some(k) => {
                let first = groups[k][0];
                if texts[i].len() != texts[first].len() {
                    return Err(invalid(
                        field(&index(&[Seg::Field("axes".into())], i), "values"),
                        format!(
                            "zipped with axes[{first}] (`{}`), which has {} values; this one has {}",
                            file.axes[first].zip,
                            texts[first].len(),
                            texts[i].len()
                        ),
                    )
                    .into());
                }
                groups[k].push(i);
            }
            None => groups.push(vec![i]),
        }
    }
    let total = groups
        .iter()
        .try_fold(1usize, |acc, g| acc.checked_mul(texts[g[0]].len()))
        .filter(|&n| n <= MAX_POINTS);
    let Some(total) = total else {
        return Err(invalid(f(&["axes"]), format!("more than {MAX_POINTS} points")).into());
    };

    // Metrics and objectives.
    let mut metrics: Vec<String> = Vec::new();
    for (i, m) in file.metrics.iter().enumerate() {
        if m.trim().is_empty() {
            return Err(invalid(index(&f(&["metrics"]), i), "an empty path").into());
        }
        if metrics.contains(m) {
            return Err(
                invalid(index(&f(&["metrics"]), i), format!("`{m}` is listed twice")).into(),
            );
        }
        metrics.push(m.clone());
    }
    for (i, o) in file.objectives.iter().enumerate() {
        if o.path().trim().is_empty() {
            return Err(invalid(index(&f(&["objectives"]), i), "an empty path").into());
        }
        if !metrics.iter().any(|m| m == o.path()) {
            metrics.push(o.path().to_string());
        }
    }

    // The search.
    if let Some(s) = &file.search {
        let at = f(&["search"]);
        if s.datapaths.is_empty() {
            return Err(invalid(field(&at, "datapaths"), "name at least one datapath").into());
        }
        for (i, d) in s.datapaths.iter().enumerate() {
            let dat = index(&field(&at, "datapaths"), i);
            if check_path(&tree, &format!("datapath.{d}.total_bits")).is_err() {
                let keys: Vec<String> = tree["datapath"]
                    .as_object()
                    .map(|m| {
                        m.iter()
                            .filter(|(_, v)| v.get("total_bits").is_some())
                            .map(|(k, _)| k.clone())
                            .collect()
                    })
                    .unwrap_or_default();
                return Err(invalid(
                    dat,
                    format!(
                        "`{d}` is not a datapath format (expected one of: {})",
                        keys.join(", ")
                    ),
                )
                .into());
            }
            if s.datapaths[..i].contains(d) {
                return Err(invalid(dat, format!("`{d}` is listed twice")).into());
            }
            if let Some(a) = file
                .axes
                .iter()
                .position(|a| a.path.starts_with(&format!("datapath.{d}")))
            {
                return Err(invalid(dat, format!("`{d}` is searched and also axes[{a}]")).into());
            }
        }
        if s.constraints.is_empty() {
            return Err(invalid(field(&at, "constraints"), "name at least one constraint").into());
        }
        for (i, c) in s.constraints.iter().enumerate() {
            if c.path().trim().is_empty() {
                return Err(invalid(index(&field(&at, "constraints"), i), "an empty path").into());
            }
            if !metrics.iter().any(|m| m == c.path()) {
                metrics.push(c.path().to_string());
            }
        }
        if s.min_bits < 1 {
            return Err(invalid(field(&at, "min_bits"), "must be ≥ 1").into());
        }
    }

    // Expand the product: the first group varies slowest.
    let sizes: Vec<usize> = groups.iter().map(|g| texts[g[0]].len()).collect();
    let mut points = Vec::with_capacity(total);
    for n in 0..total {
        let mut rem = n;
        let mut pick = vec![0usize; file.axes.len()];
        for (g, &size) in groups.iter().zip(&sizes).rev() {
            let k = rem % size;
            rem /= size;
            for &i in g {
                pick[i] = k;
            }
        }
        let mut p = Point {
            index: n,
            id: String::new(),
            axes: Vec::new(),
            sets: b.set.clone(),
            scene: b.scene.clone(),
            width: b.width,
            height: b.height,
            mode: full_mode(),
        };
        for (i, a) in file.axes.iter().enumerate() {
            let v = &texts[i][pick[i]];
            let shown = match a.path.as_str() {
                "scene" => {
                    p.scene = v.clone();
                    Path::new(v)
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_else(|| v.clone())
                }
                "width" => {
                    p.width = v.parse().unwrap_or(p.width);
                    v.clone()
                }
                "height" => {
                    p.height = v.parse().unwrap_or(p.height);
                    v.clone()
                }
                "size" => {
                    p.width = v.parse().unwrap_or(p.width);
                    p.height = p.width;
                    v.clone()
                }
                "mode" => {
                    p.mode = v.split_whitespace().collect::<Vec<_>>().join(" ");
                    p.mode.clone()
                }
                path => {
                    p.sets.push(format!("{path}={v}"));
                    v.clone()
                }
            };
            p.axes.push((names[i].clone(), shown));
        }
        p.id = point_id(&p.axes);
        points.push(p);
    }
    let mut ids: Vec<(&str, usize)> = points.iter().map(|p| (p.id.as_str(), p.index)).collect();
    ids.sort();
    if let Some(w) = ids.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(invalid(
            f(&["axes"]),
            format!(
                "points {} and {} have the same id `{}` (two values written alike?)",
                w[0].1, w[1].1, w[0].0
            ),
        )
        .into());
    }
    let definition = serde_json::json!({
        "base": {
            "scene": b.scene,
            "scene_hash": format!("{scene_hash:016x}"),
            "arch": b.arch,
            "arch_hash": format!("{arch_hash:016x}"),
            "width": b.width,
            "height": b.height,
            "set": b.set,
            "truth": b.truth,
            "images": b.images,
        },
        "scene_hashes": scene_hashes.iter().map(|(s, h)| serde_json::json!([s, format!("{h:016x}")])).collect::<Vec<_>>(),
        "axes": file.axes.iter().zip(&names).zip(&texts).map(|((a, n), t)| serde_json::json!({
            "path": a.path, "name": n, "values": t, "zip": a.zip,
        })).collect::<Vec<_>>(),
        "search": file.search.as_ref().map(|s| serde_json::to_value(s).expect("serialises")),
    });
    Ok(Sweep {
        path: path.to_path_buf(),
        src: src.to_string(),
        file,
        base_arch,
        arch_name,
        axis_names: names,
        points,
        metrics,
        definition,
    })
}
