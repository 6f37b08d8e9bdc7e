//! `vvsim sweep FILE --out DIR`: every point of a sweep file (`docs/EXPLORATION.md`), each
//! written atomically under `DIR/points/ID/` (complete when its `report.json`, or for a
//! failure its `failure.json`, is there), then the tables, plots and `report.md` of everything
//! in `DIR`. The sweep file's model, ids, front, tables and plots are `vv-sweep`'s; this file
//! runs points (`simulate.rs`), in parallel with `--jobs`, resumes, selects shards.

use crate::failure::check_bit_exact;
use crate::io::{guard_output, write_atomic};
use crate::simulate::{simulate, PointInputs, Simulated, Truth};
use crate::{fail, Fail};
use rayon::prelude::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;
use vv_scene::{Frame, Seg};
use vv_sweep::file::{Mode, Sweep};
use vv_sweep::manifest::{differences, Manifest, MANIFEST};
use vv_sweep::plot::{self, Plot, Pt};
use vv_sweep::search::SearchResult;
use vv_sweep::table::{Outcome, Table};
use vv_sweep::{Point, Sense};

/// Exit code of a sweep in which some points failed (each is recorded with its own code).
pub(crate) const EXIT_POINTS_FAILED: u8 = 5;

/// The options of `vvsim sweep`.
pub(crate) struct SweepArgs {
    pub(crate) file: PathBuf,
    pub(crate) out: Option<PathBuf>,
    pub(crate) jobs: usize,
    pub(crate) list: bool,
    pub(crate) points: Vec<String>,
    pub(crate) shard: Option<String>,
}

/// `I/N` (1 ≤ I ≤ N), from `--shard` or, when absent, from Slurm's job-array variables.
fn shard(arg: Option<&str>) -> Result<Option<(usize, usize)>, Fail> {
    let parse = |s: &str, what: &str| -> Result<(usize, usize), Fail> {
        let bad = || {
            fail(format!(
                "{what} {s}: expected I/N with 1 ≤ I ≤ N, e.g. --shard 2/16"
            ))
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (i, n): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if i == 0 || n == 0 || i > n {
            return Err(bad());
        }
        Ok((i, n))
    };
    if let Some(s) = arg {
        return parse(s, "--shard").map(Some);
    }
    let var = |k: &str| std::env::var(k).ok().filter(|v| !v.trim().is_empty());
    match (var("SLURM_ARRAY_TASK_ID"), var("SLURM_ARRAY_TASK_COUNT")) {
        (Some(id), Some(count)) => {
            let num = |k: &str, v: &str| -> Result<usize, Fail> {
                v.trim()
                    .parse()
                    .map_err(|_| fail(format!("{k}={v}: not a whole number")))
            };
            let id = num("SLURM_ARRAY_TASK_ID", &id)?;
            let min = match var("SLURM_ARRAY_TASK_MIN") {
                Some(m) => num("SLURM_ARRAY_TASK_MIN", &m)?,
                None => 1,
            };
            let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
            if id < min {
                return Err(fail(format!(
                    "SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"
                )));
            }
            let s = format!("{}/{count}", id - min + 1);
            parse(&s, "SLURM_ARRAY_TASK_ID/COUNT").map(Some)
        }
        _ => Ok(None),
    }
}

/// The folder of one point.
pub(crate) fn point_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join("points").join(id)
}

/// What is on disk for a point: `None` while it is incomplete.
pub(crate) fn read_outcome(dir: &Path, point: &Point) -> Option<Outcome> {
    let d = point_dir(dir, &point.id);
    let read = |f: &str| -> Option<Value> {
        serde_json::from_str(&std::fs::read_to_string(d.join(f)).ok()?).ok()
    };
    let report = read("report.json");
    let failure = read("failure.json");
    if report.is_none() && failure.is_none() {
        return None;
    }
    let (exit_code, message) = match &failure {
        Some(f) => (
            f["exit_code"].as_u64().unwrap_or(1) as u8,
            f["message"].as_str().unwrap_or_default().to_string(),
        ),
        None => (0, String::new()),
    };
    Some(Outcome {
        point: point.clone(),
        report,
        exit_code,
        message,
    })
}

/// The ground truth of one scene at one size: computed once per sweep folder
/// (`DIR/truth/STEM-WxH.png` and `.json`), since it does not depend on the architecture.
struct TruthCache {
    dir: PathBuf,
    done: Mutex<BTreeMap<(String, u32, u32), CachedTruth>>,
}

/// A truth and the seconds it took.
type CachedTruth = std::sync::Arc<(vv_truth::Render, f64)>;

impl TruthCache {
    fn key_name(scene: &Path, w: u32, h: u32) -> String {
        let stem = scene
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let hash = vv_sweep::id::fnv1a(scene.display().to_string().as_bytes()) as u16;
        format!("{stem}-{w}x{h}-{hash:04x}")
    }

    fn get(&self, scene: &vv_scene::Scene, path: &Path) -> Result<CachedTruth, Fail> {
        let (w, h) = (scene.camera.width, scene.camera.height);
        let key = (path.display().to_string(), w, h);
        // Held while a truth is computed: two points of one scene must not both compute it
        // (nor write the same files at once).
        let mut done = self.done.lock().expect("truth cache");
        if let Some(t) = done.get(&key) {
            return Ok(t.clone());
        }
        let name = Self::key_name(path, w, h);
        let png = self.dir.join(format!("{name}.png"));
        let json = self.dir.join(format!("{name}.json"));
        let cached = || -> Option<(vv_truth::Render, f64)> {
            let meta: Value = serde_json::from_str(&std::fs::read_to_string(&json).ok()?).ok()?;
            let counters = serde_json::from_value(meta["counters"].clone()).ok()?;
            let img = image::open(&png).ok()?.to_rgb8();
            if img.dimensions() != (w, h) {
                return None;
            }
            let mut f = Frame::new(w, h);
            for (px, p) in f.rgb.iter_mut().zip(img.pixels()) {
                *px = p.0.map(|c| c as f64 / 255.0);
            }
            Some((
                vv_truth::Render { image: f, counters },
                meta["seconds"].as_f64()?,
            ))
        };
        let t = match cached() {
            Some(t) => t,
            None => {
                let t0 = Instant::now();
                let r = vv_truth::render(scene, &vv_truth::TruthConfig::default());
                let s = t0.elapsed().as_secs_f64();
                std::fs::create_dir_all(&self.dir)
                    .map_err(|e| fail(format!("{}: {e}", self.dir.display())))?;
                r.image.write_png(&png)?;
                let meta = serde_json::json!({"scene": key.0, "width": w, "height": h,
                    "counters": r.counters, "seconds": s});
                write_atomic(&json, &serde_json::to_string_pretty(&meta)?)?;
                // Read back as the 8-bit image every later point sees.
                (
                    vv_truth::Render {
                        image: {
                            let mut f = Frame::new(w, h);
                            for (px, c) in f.rgb.iter_mut().zip(r.image.to_rgb8().chunks_exact(3)) {
                                *px = [c[0], c[1], c[2]].map(|c| c as f64 / 255.0);
                            }
                            f
                        },
                        counters: r.counters,
                    },
                    s,
                )
            }
        };
        let t = std::sync::Arc::new(t);
        done.insert(key, t.clone());
        Ok(t)
    }
}

/// Everything a point run needs.
struct Ctx<'a> {
    sweep: &'a Sweep,
    dir: &'a Path,
    truth: Option<TruthCache>,
}

/// A thumbnail of the cycle model's image: at most 64 pixels on its longer side (nearest).
fn thumbnail(f: &Frame) -> Frame {
    let side = f.width.max(f.height);
    let k = side.div_ceil(64).max(1);
    let (w, h) = (f.width.div_ceil(k), f.height.div_ceil(k));
    let mut t = Frame::new(w, h);
    for y in 0..h {
        for x in 0..w {
            t.rgb[(y * w + x) as usize] = f.rgb[((y * k) * f.width + x * k) as usize];
        }
    }
    t
}

fn run_point(ctx: &Ctx<'_>, p: &Point) -> Result<Outcome, Fail> {
    let d = point_dir(ctx.dir, &p.id);
    std::fs::create_dir_all(&d).map_err(|e| fail(format!("{}: {e}", d.display())))?;
    for stale in ["failure.json", "report.json"] {
        let _ = std::fs::remove_file(d.join(stale));
    }
    write_atomic(&d.join("point.json"), &serde_json::to_string_pretty(p)?)?;
    let s = ctx.sweep;
    let mode = vv_sweep::file::parse_mode(&p.mode).map_err(fail)?;
    if mode != Mode::Full {
        return run_fast_point(ctx, p, &d, mode);
    }
    let result = (|| -> Result<Simulated, Fail> {
        let (arch, scene, path) = point_inputs(s, p)?;
        let truth = match &ctx.truth {
            Some(c) => Some(c.get(&scene, &path)?),
            None => None,
        };
        simulate(PointInputs {
            scene: &scene,
            scene_name: path.display().to_string(),
            arch: &arch,
            arch_name: s.arch_name.clone(),
            overrides: &p.sets,
            truth: match &truth {
                Some(t) => Truth::Given(&t.0, t.1),
                None => Truth::None,
            },
        })
    })();
    let failure = |code: u8, msg: &str| -> Result<(), Fail> {
        let j = serde_json::json!({"id": p.id, "exit_code": code, "message": msg});
        write_atomic(&d.join("failure.json"), &serde_json::to_string_pretty(&j)?)
    };
    match result {
        Ok(sim) => {
            write_atomic(&d.join("config.ron"), &sim.config_ron)?;
            thumbnail(&sim.image).write_png(&d.join("thumb.png"))?;
            if s.file.base.images {
                sim.image.write_png(&d.join("image.png"))?;
                sim.fixed.write_png(&d.join("fixed.png"))?;
                sim.float.write_png(&d.join("float.png"))?;
            }
            let report = serde_json::to_value(&sim.report)?;
            let (code, msg) = match check_bit_exact(&sim.image, &sim.fixed) {
                Ok(()) => (0, String::new()),
                Err(f) => {
                    failure(f.code, &f.msg)?;
                    (f.code, f.msg)
                }
            };
            write_atomic(
                &d.join("report.json"),
                &serde_json::to_string_pretty(&report)?,
            )?;
            Ok(Outcome {
                point: p.clone(),
                report: Some(report),
                exit_code: code,
                message: msg,
            })
        }
        Err(f) => {
            let msg = f.msg.lines().collect::<Vec<_>>().join(" ");
            failure(f.code, &msg)?;
            Ok(Outcome {
                point: p.clone(),
                report: None,
                exit_code: f.code,
                message: msg,
            })
        }
    }
}

/// A point's architecture (every override applied), scene (at the point's size) and the
/// scene's path.
fn point_inputs(
    s: &Sweep,
    p: &Point,
) -> Result<(vv_pipeline::ArchConfig, vv_scene::Scene, PathBuf), Fail> {
    let arch = s
        .base_arch
        .with_overrides(&p.sets[s.file.base.set.len()..])?;
    let path = s.resolve(&p.scene);
    let text = vv_scene::input::read_text(&path)?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let scene = vv_scene::Scene::parse(
        &text,
        &path.display().to_string(),
        &base,
        Some((p.width, p.height)),
    )?;
    Ok((arch, scene, path))
}

/// A point of a `mode` axis other than `full`: the fast mode of `vvsim run` (`bound` or
/// `sample F [seed N]`; no truth, golden or cycle image), its `report.json` that of
/// `vvsim run --estimate`/`--sample`, `thumb.png` from the bit-true image.
fn run_fast_point(ctx: &Ctx<'_>, p: &Point, d: &Path, mode: Mode) -> Result<Outcome, Fail> {
    let s = ctx.sweep;
    let args = match mode {
        Mode::Sample { fraction, seed } => crate::fast::FastArgs {
            estimate: None,
            sample: Some(fraction),
            seed: Some(seed),
        },
        _ => crate::fast::FastArgs {
            estimate: Some(crate::fast::EstimateKind::Bound),
            sample: None,
            seed: None,
        },
    };
    let result = (|| -> Result<(crate::fast::FastRun, String), Fail> {
        let (arch, scene, path) = point_inputs(s, p)?;
        let config = crate::simulate::config_ron(&scene, &arch, &p.sets)?;
        let run = crate::fast::run_fast(
            &args,
            &scene,
            path.display().to_string(),
            &arch,
            s.arch_name.clone(),
            &p.sets,
        )?;
        Ok((run, config))
    })();
    match result {
        Ok((run, config)) => {
            write_atomic(&d.join("config.ron"), &config)?;
            thumbnail(&run.fixed).write_png(&d.join("thumb.png"))?;
            if s.file.base.images {
                run.fixed.write_png(&d.join("fixed.png"))?;
            }
            let report = serde_json::to_value(&run.report)?;
            write_atomic(
                &d.join("report.json"),
                &serde_json::to_string_pretty(&report)?,
            )?;
            Ok(Outcome {
                point: p.clone(),
                report: Some(report),
                exit_code: 0,
                message: String::new(),
            })
        }
        Err(f) => {
            let msg = f.msg.lines().collect::<Vec<_>>().join(" ");
            let j = serde_json::json!({"id": p.id, "exit_code": f.code, "message": msg});
            write_atomic(&d.join("failure.json"), &serde_json::to_string_pretty(&j)?)?;
            Ok(Outcome {
                point: p.clone(),
                report: None,
                exit_code: f.code,
                message: msg,
            })
        }
    }
}

/// Progress on stderr: a bar on a terminal, one plain line per point otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    done: AtomicUsize,
    failed: AtomicUsize,
    running: AtomicUsize,
    total: usize,
}

impl Progress {
    fn new(total: usize) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} points, {msg}, ETA {eta}",
                )
                .expect("a valid template"),
            );
            b
        });
        Progress {
            bar,
            done: AtomicUsize::new(0),
            failed: AtomicUsize::new(0),
            running: AtomicUsize::new(0),
            total,
        }
    }

    fn msg(&self) -> String {
        format!(
            "{} running, {} failed",
            self.running.load(Ordering::Relaxed),
            self.failed.load(Ordering::Relaxed)
        )
    }

    fn start(&self) {
        self.running.fetch_add(1, Ordering::Relaxed);
        if let Some(b) = &self.bar {
            b.set_message(self.msg());
        }
    }

    fn end(&self, o: &Outcome) {
        self.running.fetch_sub(1, Ordering::Relaxed);
        if o.exit_code != 0 {
            self.failed.fetch_add(1, Ordering::Relaxed);
        }
        let n = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        match &self.bar {
            Some(b) => {
                b.set_message(self.msg());
                b.inc(1);
            }
            None => {
                let what = if o.exit_code == 0 {
                    "done".to_string()
                } else {
                    format!("failed (exit code {}): {}", o.exit_code, o.message)
                };
                eprintln!("[{n}/{}] {}: {what}", self.total, o.point.id);
            }
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Runs the points that are not complete in `DIR` (in parallel on the pool) and returns
/// every point's outcome in order, with how many were run now.
fn run_points(
    ctx: &Ctx<'_>,
    pool: &rayon::ThreadPool,
    points: &[Point],
) -> Result<(Vec<Outcome>, usize), Fail> {
    let mut have: Vec<Option<Outcome>> = points.iter().map(|p| read_outcome(ctx.dir, p)).collect();
    let todo: Vec<usize> = (0..points.len()).filter(|&i| have[i].is_none()).collect();
    let progress = Progress::new(todo.len());
    let ran: Vec<Result<Outcome, Fail>> = pool.install(|| {
        todo.par_iter()
            .map(|&i| {
                progress.start();
                let o = run_point(ctx, &points[i]);
                if let Ok(o) = &o {
                    progress.end(o);
                }
                o
            })
            .collect()
    });
    progress.finish();
    for (&i, o) in todo.iter().zip(ran) {
        have[i] = Some(o?);
    }
    Ok((have.into_iter().flatten().collect(), todo.len()))
}

/// Creates `dir` for `m`, or checks that it was made by the same sweep (then updates what to
/// tabulate). Refuses a folder made by another sweep, naming what changed, and a non-empty
/// folder that is not a sweep's.
pub(crate) fn prepare_dir(dir: &Path, m: &Manifest, what: &str) -> Result<(), Fail> {
    let mpath = dir.join(MANIFEST);
    if mpath.exists() {
        let old: Manifest = serde_json::from_str(
            &std::fs::read_to_string(&mpath)
                .map_err(|e| fail(format!("{}: {e}", mpath.display())))?,
        )
        .map_err(|e| fail(format!("{}: {e}", mpath.display())))?;
        let diff = differences(&old.definition, &m.definition);
        if !diff.is_empty() {
            return Err(fail(format!(
                "{}: made by a different sweep ({}); {what} changed: {}; use another --out or delete the folder",
                dir.display(),
                old.sweep_file,
                diff.iter().take(4).cloned().collect::<Vec<_>>().join("; ")
            )));
        }
    } else if dir.exists()
        && std::fs::read_dir(dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(fail(format!(
            "{}: not empty and not a sweep folder (no {MANIFEST}): refusing to write into it",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir.join("points"))
        .map_err(|e| fail(format!("{}: {e}", dir.display())))?;
    write_atomic(&mpath, &serde_json::to_string_pretty(m)?)
}

/// `vvsim sweep`.
pub(crate) fn sweep(a: &SweepArgs) -> Result<(), Fail> {
    let s = Sweep::load(&a.file)?;
    let shard = shard(a.shard.as_deref())?;
    let searching = s.file.search.is_some();
    if searching && (a.list || !a.points.is_empty() || shard.is_some()) {
        return Err(fail(format!(
            "{}: a search decides its next point from the last; --list, --point and --shard (or Slurm array variables) need a grid sweep",
            a.file.display()
        )));
    }
    if !a.points.is_empty() && shard.is_some() {
        return Err(fail(
            "--point and --shard (or Slurm array variables) exclude each other".into(),
        ));
    }
    let selected: Vec<Point> = if !a.points.is_empty() {
        let mut v = Vec::new();
        for id in &a.points {
            match s.points.iter().find(|p| &p.id == id) {
                Some(p) => v.push(p.clone()),
                None => {
                    return Err(fail(format!(
                        "--point {id}: no such point in {} (`vvsim sweep {} --list` lists them)",
                        a.file.display(),
                        a.file.display()
                    )))
                }
            }
        }
        v
    } else {
        s.points
            .iter()
            .filter(|p| shard.is_none_or(|(i, n)| p.index % n == i - 1))
            .cloned()
            .collect()
    };
    if a.list {
        for p in &selected {
            println!("{}", p.id);
        }
        return Ok(());
    }
    if a.jobs == 0 {
        return Err(fail("--jobs 0: must be at least 1".into()));
    }
    let dir = a.out.clone().unwrap_or_else(|| {
        let stem = a
            .file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        PathBuf::from("out/sweeps").join(stem)
    });
    for f in [
        MANIFEST,
        "sweep.ron",
        "results.csv",
        "results.json",
        "pareto.csv",
        "report.md",
    ] {
        guard_output(&dir.join(f), &[a.file.as_path()])?;
    }
    let manifest = Manifest::of(&s);
    prepare_dir(&dir, &manifest, "the sweep file")?;
    write_atomic(&dir.join("sweep.ron"), &s.src)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
        .build()
        .map_err(|e| fail(format!("--jobs {}: {e}", a.jobs)))?;
    let ctx = Ctx {
        sweep: &s,
        dir: &dir,
        truth: s.file.base.truth.then(|| TruthCache {
            dir: dir.join("truth"),
            done: Mutex::new(BTreeMap::new()),
        }),
    };
    let start = Instant::now();
    let (outcomes, ran, search) = if searching {
        let mut ran = 0;
        let mut all = Vec::new();
        let mut err = None;
        let result = vv_sweep::search::run(&s, |pts| {
            if err.is_some() {
                return Vec::new();
            }
            match run_points(&ctx, &pool, pts) {
                Ok((o, n)) => {
                    ran += n;
                    all.extend(o.iter().cloned());
                    o
                }
                Err(e) => {
                    err = Some(e);
                    Vec::new()
                }
            }
        });
        if let Some(e) = err {
            return Err(e);
        }
        (all, ran, Some(result))
    } else {
        let (o, n) = run_points(&ctx, &pool, &selected)?;
        (o, n, None)
    };
    let failed = outcomes.iter().filter(|o| o.exit_code != 0).count();
    // The tables cover every point in DIR (other shards' too).
    let everything = if searching {
        outcomes.clone()
    } else {
        s.points
            .iter()
            .filter_map(|p| read_outcome(&dir, p))
            .collect()
    };
    let missing: Vec<&Point> = if searching {
        Vec::new()
    } else {
        s.points
            .iter()
            .filter(|p| !everything.iter().any(|o| o.point.id == p.id))
            .collect()
    };
    let locate = |metric: &str, msg: String| -> Fail {
        let at = s
            .file
            .metrics
            .iter()
            .position(|m| m == metric)
            .map(|i| vec![Seg::Field("metrics".into()), Seg::Index(i)])
            .or_else(|| {
                s.file
                    .objectives
                    .iter()
                    .position(|o| o.path() == metric)
                    .map(|i| vec![Seg::Field("objectives".into()), Seg::Index(i)])
            })
            .unwrap_or_else(|| {
                vec![
                    Seg::Field("search".into()),
                    Seg::Field("constraints".into()),
                ]
            });
        fail(s.error_at(at, msg).to_string())
    };
    let axis_names = if searching {
        vv_sweep::search::axis_names(&s)
    } else {
        s.axis_names.clone()
    };
    write_results(
        &dir,
        &Tabulate {
            title: &a.file.display().to_string(),
            axis_names: &axis_names,
            metrics: &s.metrics,
            objectives: &manifest.objectives,
            outcomes: &everything,
            missing: &missing,
            search: search.as_ref(),
            one_axis: !searching && s.axis_names.len() == 1,
        },
        &locate,
    )?;
    println!(
        "sweep        {}: {} point(s) selected, {} run now, {} already complete, {} failed ({:.1} s, --jobs {})",
        a.file.display(),
        if searching { outcomes.len() } else { selected.len() },
        ran,
        outcomes.len() - ran,
        failed,
        start.elapsed().as_secs_f64(),
        a.jobs
    );
    if !missing.is_empty() {
        println!(
            "missing      {} point(s) of the sweep are not in {} yet",
            missing.len(),
            dir.display()
        );
    }
    if let Some(r) = &search {
        for d in &r.datapaths {
            println!(
                "narrowest    {}: {}.{} (from {}.{})",
                d.datapath, d.narrowest.0, d.narrowest.1, d.start.0, d.start.1
            );
        }
    }
    println!("wrote        {}", dir.display());
    if failed > 0 {
        return Err(Fail {
            msg: format!(
                "{failed} of {} point(s) failed (each recorded in {}/points/ID/failure.json and results.csv)",
                outcomes.len(),
                dir.display()
            ),
            code: EXIT_POINTS_FAILED,
        });
    }
    Ok(())
}

/// What `write_results` tabulates.
pub(crate) struct Tabulate<'a> {
    pub(crate) title: &'a str,
    pub(crate) axis_names: &'a [String],
    pub(crate) metrics: &'a [String],
    pub(crate) objectives: &'a [vv_sweep::Objective],
    pub(crate) outcomes: &'a [Outcome],
    pub(crate) missing: &'a [&'a Point],
    pub(crate) search: Option<&'a SearchResult>,
    pub(crate) one_axis: bool,
}

fn file_name(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// `results.csv`, `results.json`, `pareto.csv`, `plots/*.svg|png` and `report.md` in `dir`.
/// A metric that no report has is refused (`locate` names it in its file).
pub(crate) fn write_results(
    dir: &Path,
    t: &Tabulate<'_>,
    locate: &dyn Fn(&str, String) -> Fail,
) -> Result<(), Fail> {
    let reports: Vec<&Value> = t
        .outcomes
        .iter()
        .filter_map(|o| o.report.as_ref())
        .collect();
    if let Some(first) = reports.first() {
        for m in t.metrics {
            if !reports
                .iter()
                .any(|r| vv_sweep::metric::lookup(r, m).is_some())
            {
                return Err(locate(
                    m,
                    format!(
                        "`{m}` is in no point's report.json (its top-level fields: {})",
                        vv_sweep::metric::top_keys(first).join(", ")
                    ),
                ));
            }
        }
    }
    let table = Table::new(t.axis_names, t.metrics, t.outcomes);
    let objectives: Vec<(String, Sense)> = t
        .objectives
        .iter()
        .map(|o| (o.path().to_string(), o.sense()))
        .collect();
    let front = table.front(&objectives);
    write_atomic(&dir.join("results.csv"), &table.csv())?;
    let mut json = table.json();
    json["pareto"] =
        serde_json::json!(front.iter().map(|&i| &table.rows[i].id).collect::<Vec<_>>());
    json["missing"] = serde_json::json!(t.missing.iter().map(|p| &p.id).collect::<Vec<_>>());
    if let Some(s) = t.search {
        json["search"] = serde_json::to_value(s)?;
    }
    write_atomic(
        &dir.join("results.json"),
        &serde_json::to_string_pretty(&json)?,
    )?;
    write_atomic(&dir.join("pareto.csv"), &table.csv_of(&front))?;
    // Plots.
    let pdir = dir.join("plots");
    std::fs::create_dir_all(&pdir).map_err(|e| fail(format!("{}: {e}", pdir.display())))?;
    let mut plots: Vec<(String, String)> = Vec::new();
    let label = |i: usize| table.rows[i].index.to_string();
    for (a, (xa, xs)) in objectives.iter().enumerate() {
        for (ya, ys) in objectives.iter().skip(a + 1) {
            // The front of this pair of objectives.
            let pair = table.front(&[(xa.clone(), *xs), (ya.clone(), *ys)]);
            let pts: Vec<Pt> = (0..table.rows.len())
                .map(|i| Pt {
                    x: table.number(&table.rows[i], xa),
                    y: table.number(&table.rows[i], ya),
                    label: label(i),
                })
                .collect();
            let name = format!("{}-vs-{}", file_name(ya), file_name(xa));
            plot::write(
                &pdir.join(&name),
                &Plot {
                    title: &format!(
                        "{ya} against {xa} (red: their Pareto front; labels: point index)"
                    ),
                    x_label: xa,
                    y_label: ya,
                    points: &pts,
                    front: &pair,
                    line: false,
                },
            )
            .map_err(fail)?;
            plots.push((name, format!("{ya} against {xa}")));
        }
    }
    if t.one_axis {
        let axis = &t.axis_names[0];
        let xs: Vec<f64> = table
            .rows
            .iter()
            .enumerate()
            .map(|(i, r)| r.axes[0].1.parse::<f64>().unwrap_or(i as f64))
            .collect();
        for m in t.metrics {
            let pts: Vec<Pt> = (0..table.rows.len())
                .map(|i| Pt {
                    x: xs[i],
                    y: table.number(&table.rows[i], m),
                    label: table.rows[i].axes[0].1.clone(),
                })
                .collect();
            if !pts.iter().any(|p| p.y.is_finite()) {
                continue;
            }
            let name = format!("{}-vs-{}", file_name(m), file_name(axis));
            plot::write(
                &pdir.join(&name),
                &Plot {
                    title: &format!("{m} against {axis}"),
                    x_label: axis,
                    y_label: m,
                    points: &pts,
                    front: &[],
                    line: true,
                },
            )
            .map_err(fail)?;
            plots.push((name, format!("{m} against {axis}")));
        }
    }
    write_atomic(&dir.join("report.md"), &markdown(t, &table, &front, &plots))
}

fn markdown(
    t: &Tabulate<'_>,
    table: &Table,
    front: &[usize],
    plots: &[(String, String)],
) -> String {
    use std::fmt::Write;
    let mut m = String::new();
    let failed: Vec<&vv_sweep::table::Row> =
        table.rows.iter().filter(|r| r.exit_code != 0).collect();
    let _ = writeln!(m, "# Sweep `{}`\n", t.title);
    let _ = writeln!(
        m,
        "{} point(s) in this folder, {} failed, {} missing. Every column: `results.csv` \
         (docs/REPORTS.md, \"Sweep folders\").\n",
        table.rows.len(),
        failed.len(),
        t.missing.len()
    );
    if let Some(s) = t.search {
        let _ = writeln!(
            m,
            "## Narrowest formats (total.frac bits; {} candidates)\n\n| datapath | start | narrowest | bits saved | stopped by |\n|---|---|---|---|---|",
            s.candidates
        );
        for d in &s.datapaths {
            let _ = writeln!(
                m,
                "| {} | {}.{} | {}.{} | {} | {} |",
                d.datapath,
                d.start.0,
                d.start.1,
                d.narrowest.0,
                d.narrowest.1,
                d.start.0 - d.narrowest.0,
                d.stopped_by.replace('|', "\\|")
            );
        }
        let _ = writeln!(m, "\nAs overrides: `--set {}`\n", s.sets.join(" --set "));
    }
    if !t.objectives.is_empty() {
        let obj: Vec<String> = t
            .objectives
            .iter()
            .map(|o| match o {
                vv_sweep::Objective::Min(p) => format!("minimise `{p}`"),
                vv_sweep::Objective::Max(p) => format!("maximise `{p}`"),
            })
            .collect();
        let _ = writeln!(m, "## Pareto front ({})\n", obj.join(", "));
        let mut head = vec!["index".to_string(), "id".to_string()];
        head.extend(t.axis_names.iter().cloned());
        head.extend(t.objectives.iter().map(|o| o.path().to_string()));
        let _ = writeln!(
            m,
            "| {} |\n|{}",
            head.join(" | "),
            "---|".repeat(head.len())
        );
        for &i in front {
            let r = &table.rows[i];
            let mut cells = vec![r.index.to_string(), format!("`{}`", r.id)];
            cells.extend(r.axes.iter().map(|(_, v)| v.clone()));
            cells.extend(t.objectives.iter().map(|o| {
                r.metrics
                    .iter()
                    .find(|(k, _)| k == o.path())
                    .map(|(_, v)| v.to_string())
                    .unwrap_or_default()
            }));
            let _ = writeln!(m, "| {} |", cells.join(" | "));
        }
        let _ = writeln!(m);
    }
    if !plots.is_empty() {
        let _ = writeln!(m, "## Plots\n");
        for (f, what) in plots {
            let _ = writeln!(m, "![{what}](plots/{f}.svg) ([PNG](plots/{f}.png))\n");
        }
    }
    if !failed.is_empty() {
        let _ = writeln!(
            m,
            "## Failed points\n\n| index | id | exit code | message |\n|---|---|---|---|"
        );
        for r in failed {
            let _ = writeln!(
                m,
                "| {} | `{}` | {} | {} |",
                r.index,
                r.id,
                r.exit_code,
                r.message.replace('|', "\\|")
            );
        }
        let _ = writeln!(m);
    }
    if !t.missing.is_empty() {
        let _ = writeln!(
            m,
            "## Missing points (not run yet, or in another shard's folder)\n"
        );
        for p in t.missing {
            let _ = writeln!(m, "- {} `{}`", p.index, p.id);
        }
        let _ = writeln!(m);
    }
    m
}
