//! `vvsim accuracy`: the simulator's own run time against its cycle error. Per shipped scene
//! × architecture (at SIZE², 64² by default) it runs the full cycle model (the truth), the
//! bound-only estimate (`--estimate bound`) and the sampled estimate (`--sample F --seed S`)
//! at several fractions and seeds, and writes per mode the host time, the cycle error and,
//! for the sampled runs, how often the 95 % interval holds the true cycles (and every unit's
//! true busy cycles): OUT/accuracy.json, OUT/accuracy.md and the plot OUT/accuracy.svg/.png
//! (docs/PERFORMANCE.md, "Fast modes").

use crate::fast::{sampled, Interval, TileRuns};
use crate::io::write_atomic;
use crate::load::load_arch;
use crate::simulate::thread_cpu_s;
use crate::{fail, ArchArgs, Fail};
use serde::Serialize;
use std::path::{Path, PathBuf};
use vv_scene::Scene;

/// The flags of `vvsim accuracy`.
#[derive(clap::Args, Clone)]
pub(crate) struct AccuracyArgs {
    /// Scene files (repeatable) [default: every configs/scenes/*.ron].
    #[arg(long = "scene")]
    scenes: Vec<PathBuf>,
    /// Architecture files (repeatable) [default: every configs/arch/*.ron].
    #[arg(long = "arch")]
    archs: Vec<PathBuf>,
    /// Image size: every scene is rendered at SIZE×SIZE.
    #[arg(long, default_value_t = 64)]
    size: u32,
    /// Sample fractions, each in (0, 1] (comma separated).
    #[arg(long, value_delimiter = ',', value_parser = crate::fast::parse_fraction,
          default_value = "0.05,0.1,0.25,0.5")]
    fractions: Vec<f64>,
    /// Seeds per fraction and point: 1..=SEEDS.
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Also score the sample's estimator on DESIGNS draws per fraction and point (seeds
    /// 1..=DESIGNS) from one recorded run of every tile alone, instead of one sampled run
    /// per draw (one-pipeline points only; docs/PERFORMANCE.md, "Fast modes") [default: 0,
    /// off].
    #[arg(long, value_name = "DESIGNS", default_value_t = 0)]
    resample: u64,
    /// Output folder.
    #[arg(long, default_value = "out/accuracy")]
    out: PathBuf,
}

/// The sample's estimator scored on many draws of one point and fraction (`--resample`).
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Resampled {
    pub(crate) scene: String,
    pub(crate) arch: String,
    pub(crate) fraction: f64,
    /// Draws that were samples (not censuses).
    pub(crate) designs: usize,
    /// Draws whose frame interval holds the true cycles.
    pub(crate) covered: usize,
    /// Units' intervals that hold their true busy cycles, of units' intervals.
    pub(crate) units_covered: (usize, usize),
    /// Mean |estimate ÷ true − 1| and mean half-width ÷ true over the draws.
    pub(crate) mean_abs_error: f64,
    pub(crate) mean_half_width: f64,
}

/// One row of the resampled table: a fraction over every point.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct ResampledRow {
    pub(crate) fraction: f64,
    pub(crate) points: usize,
    pub(crate) designs: usize,
    /// Share of all draws whose interval holds the true cycles, and the lowest share of
    /// one point.
    pub(crate) coverage: f64,
    pub(crate) worst_point: f64,
    pub(crate) unit_coverage: Option<f64>,
    pub(crate) mean_abs_error: f64,
    pub(crate) mean_half_width: f64,
}

/// One estimate against the truth.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Trial {
    pub(crate) scene: String,
    pub(crate) arch: String,
    /// `full`, `bound` or `sample`.
    pub(crate) mode: &'static str,
    pub(crate) fraction: Option<f64>,
    pub(crate) seed: Option<u64>,
    pub(crate) true_cycles: u64,
    pub(crate) cycles: Interval,
    /// estimate ÷ true − 1.
    pub(crate) error: f64,
    /// CPU seconds of the mode (the bit-true model included for bound and sample).
    pub(crate) host_s: f64,
    /// The interval holds the true cycles (sample only).
    pub(crate) covered: Option<bool>,
    /// Units whose interval holds their true busy cycles, of units with an interval.
    pub(crate) units_covered: Option<(usize, usize)>,
    /// Every tile was sampled (an exact census).
    pub(crate) census: bool,
}

/// One row of the table: a mode (and fraction) over every point and seed.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Row {
    pub(crate) mode: String,
    pub(crate) trials: usize,
    /// Mean CPU seconds per frame.
    pub(crate) host_s: f64,
    /// Mean and largest |estimate ÷ true − 1|.
    pub(crate) mean_abs_error: f64,
    pub(crate) max_abs_error: f64,
    /// Share of trials whose 95 % interval holds the true cycles (sample only), and of units.
    pub(crate) coverage: Option<f64>,
    pub(crate) unit_coverage: Option<f64>,
    /// Mean half-width of the interval relative to the estimate (sample only).
    pub(crate) mean_half_width: Option<f64>,
    /// Trials that were censuses (the fraction covered every tile).
    pub(crate) censuses: usize,
}

#[derive(Serialize)]
struct AccuracyReport<'a> {
    size: u32,
    fractions: &'a [f64],
    seeds: u64,
    machine: String,
    rows: &'a [Row],
    trials: &'a [Trial],
    resample: u64,
    resampled_rows: &'a [ResampledRow],
    resampled: &'a [Resampled],
}

fn configs(dir: &str, given: &[PathBuf]) -> Result<Vec<PathBuf>, Fail> {
    if !given.is_empty() {
        return Ok(given.to_vec());
    }
    let rd = std::fs::read_dir(dir).map_err(|e| {
        fail(format!(
            "{dir}: {e} (run from the workspace root or give the files)"
        ))
    })?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    v.sort();
    Ok(v)
}

/// Every trial of one scene × architecture.
fn point(
    scene: &Scene,
    sname: &str,
    arch: &vv_pipeline::ArchConfig,
    aname: &str,
    a: &AccuracyArgs,
) -> Result<(Vec<Trial>, Vec<Resampled>), Fail> {
    let trial = |mode, fraction, seed, truth: u64, cycles: Interval, host_s| Trial {
        scene: sname.to_string(),
        arch: aname.to_string(),
        mode,
        fraction,
        seed,
        true_cycles: truth,
        error: cycles.estimate / truth.max(1) as f64 - 1.0,
        cycles,
        host_s,
        covered: None,
        units_covered: None,
        census: false,
    };
    let t0 = thread_cpu_s();
    let mut reg = vv_fixed::DatapathRegistry::new();
    let setup = vv_pipeline::functional::Setup::new(scene, arch, &mut reg)?;
    if let Some(why) = vv_cycle::stack_shortfall(&setup) {
        return Err(fail(why));
    }
    let run = vv_cycle::run(&setup).map_err(crate::failure::sim_failure)?;
    let full_s = thread_cpu_s() - t0;
    let al = arch.algorithm;
    let truth = vv_cycle::report::CycleReport::new(
        &run,
        &arch.cycle,
        al.early_termination,
        al.uniform_segments,
    );
    let exact = Interval {
        estimate: run.cycles as f64,
        low: Some(run.cycles as f64),
        high: Some(run.cycles as f64),
    };
    let mut out = vec![trial("full", None, None, run.cycles, exact, full_s)];
    let t1 = thread_cpu_s();
    let (fixed, per_tile) = vv_pipeline::render_per_tile(scene, arch)?;
    let fixed_s = thread_cpu_s() - t1;
    let (w, h) = (scene.camera.width, scene.camera.height);
    let b = crate::estimate::bound(
        &fixed.counters,
        arch,
        u64::from(w) * u64::from(h),
        scene.objects.len() as u64,
    );
    let bi = Interval {
        estimate: b.cycles as f64,
        low: Some(b.cycles as f64),
        high: None,
    };
    out.push(trial("bound", None, None, run.cycles, bi, fixed_s));
    for &f in &a.fractions {
        for seed in 1..=a.seeds {
            let t2 = thread_cpu_s();
            let s = sampled(&setup, &per_tile, f, seed)?;
            let host = fixed_s + thread_cpu_s() - t2;
            let mut t = trial("sample", Some(f), Some(seed), run.cycles, s.cycles, host);
            t.covered = Some(s.cycles.contains(run.cycles as f64));
            t.census = s.info.census;
            let with: Vec<bool> = s
                .units
                .iter()
                .filter(|(_, u)| u.busy.low.is_some() && u.busy.high.is_some())
                .map(|(k, u)| {
                    truth
                        .units
                        .get(k)
                        .is_some_and(|tu| u.busy.contains(tu.busy as f64))
                })
                .collect();
            t.units_covered = Some((with.iter().filter(|&&c| c).count(), with.len()));
            out.push(t);
        }
    }
    let mut res = Vec::new();
    if a.resample > 0 {
        if let Some(tr) = TileRuns::measure(&setup, &per_tile, &run)? {
            let (cycles, busy) = tr.truth();
            for &f in &a.fractions {
                let mut r = Resampled {
                    scene: sname.to_string(),
                    arch: aname.to_string(),
                    fraction: f,
                    designs: 0,
                    covered: 0,
                    units_covered: (0, 0),
                    mean_abs_error: 0.0,
                    mean_half_width: 0.0,
                };
                for seed in 1..=a.resample {
                    let Some(e) = tr.resample(f, seed) else {
                        continue;
                    };
                    let truth = cycles as f64;
                    r.designs += 1;
                    r.covered += usize::from(e.cycles.contains(truth));
                    r.mean_abs_error += (e.cycles.estimate / truth.max(1.0) - 1.0).abs();
                    if let (Some(l), Some(h)) = (e.cycles.low, e.cycles.high) {
                        r.mean_half_width += (h - l) / 2.0 / truth.max(1.0);
                    }
                    for (k, u) in &e.units {
                        if u.busy.low.is_some() && u.busy.high.is_some() {
                            r.units_covered.1 += 1;
                            let t = busy.get(k).copied().unwrap_or(0) as f64;
                            r.units_covered.0 += usize::from(u.busy.contains(t));
                        }
                    }
                }
                if r.designs > 0 {
                    r.mean_abs_error /= r.designs as f64;
                    r.mean_half_width /= r.designs as f64;
                    res.push(r);
                }
            }
        }
    }
    Ok((out, res))
}

/// The resampled table's rows, one per fraction.
pub(crate) fn resampled_rows(res: &[Resampled], fractions: &[f64]) -> Vec<ResampledRow> {
    fractions
        .iter()
        .filter_map(|&f| {
            let v: Vec<&Resampled> = res.iter().filter(|r| r.fraction == f).collect();
            let designs: usize = v.iter().map(|r| r.designs).sum();
            if designs == 0 {
                return None;
            }
            let (uc, ut) = v.iter().fold((0, 0), |a, r| {
                (a.0 + r.units_covered.0, a.1 + r.units_covered.1)
            });
            let per_draw = |g: fn(&Resampled) -> f64| {
                v.iter().map(|r| g(r) * r.designs as f64).sum::<f64>() / designs as f64
            };
            Some(ResampledRow {
                fraction: f,
                points: v.len(),
                designs,
                coverage: v.iter().map(|r| r.covered).sum::<usize>() as f64 / designs as f64,
                worst_point: v
                    .iter()
                    .map(|r| r.covered as f64 / r.designs as f64)
                    .fold(1.0, f64::min),
                unit_coverage: (ut > 0).then(|| uc as f64 / ut as f64),
                mean_abs_error: per_draw(|r| r.mean_abs_error),
                mean_half_width: per_draw(|r| r.mean_half_width),
            })
        })
        .collect()
}

/// The resampled table as markdown.
pub(crate) fn resampled_table(rows: &[ResampledRow]) -> String {
    let mut s = String::from(
        "| sample | points | draws | 95 % interval holds the true cycles | worst point | units' intervals hold their busy cycles | mean abs cycle error | mean half-width |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {:.1} % | {:.1} % | {} | {:.2} % | {:.1} % |\n",
            r.fraction,
            r.points,
            r.designs,
            r.coverage * 100.0,
            r.worst_point * 100.0,
            r.unit_coverage
                .map_or("—".to_string(), |x| format!("{:.1} %", x * 100.0)),
            r.mean_abs_error * 100.0,
            r.mean_half_width * 100.0
        );
    }
    s
}

/// The table's rows: full, bound, then each fraction.
pub(crate) fn rows(trials: &[Trial], fractions: &[f64]) -> Vec<Row> {
    type Select = Box<dyn Fn(&Trial) -> bool>;
    let mut keys: Vec<(String, Select)> = vec![
        ("full".into(), Box::new(|t: &Trial| t.mode == "full")),
        (
            "bound (--estimate bound)".into(),
            Box::new(|t: &Trial| t.mode == "bound"),
        ),
    ];
    for &f in fractions {
        keys.push((
            format!("sample {f}"),
            Box::new(move |t: &Trial| t.mode == "sample" && t.fraction == Some(f)),
        ));
    }
    keys.into_iter()
        .filter_map(|(mode, sel)| {
            let v: Vec<&Trial> = trials.iter().filter(|t| sel(t)).collect();
            if v.is_empty() {
                return None;
            }
            let n = v.len() as f64;
            let cov: Vec<bool> = v.iter().filter_map(|t| t.covered).collect();
            let (uc, ut) = v
                .iter()
                .filter_map(|t| t.units_covered)
                .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
            let hw: Vec<f64> = v
                .iter()
                .filter(|t| t.mode == "sample")
                .filter_map(|t| match (t.cycles.low, t.cycles.high) {
                    (Some(l), Some(h)) => Some((h - l) / 2.0 / t.cycles.estimate.max(1.0)),
                    _ => None,
                })
                .collect();
            Some(Row {
                mode,
                trials: v.len(),
                host_s: v.iter().map(|t| t.host_s).sum::<f64>() / n,
                mean_abs_error: v.iter().map(|t| t.error.abs()).sum::<f64>() / n,
                max_abs_error: v.iter().map(|t| t.error.abs()).fold(0.0, f64::max),
                coverage: (!cov.is_empty())
                    .then(|| cov.iter().filter(|&&c| c).count() as f64 / cov.len() as f64),
                unit_coverage: (ut > 0).then(|| uc as f64 / ut as f64),
                mean_half_width: (!hw.is_empty()).then(|| hw.iter().sum::<f64>() / hw.len() as f64),
                censuses: v.iter().filter(|t| t.census).count(),
            })
        })
        .collect()
}

/// The table as markdown.
pub(crate) fn table(rows: &[Row]) -> String {
    let pct = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{:.1} %", x * 100.0));
    let mut s = String::from(
        "| mode | trials | host per frame (CPU ms) | mean abs cycle error | max abs cycle error | 95 % interval holds the true cycles | units' intervals hold their busy cycles | mean half-width | censuses |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.1} | {:.2} % | {:.2} % | {} | {} | {} | {} |\n",
            r.mode,
            r.trials,
            r.host_s * 1e3,
            r.mean_abs_error * 100.0,
            r.max_abs_error * 100.0,
            pct(r.coverage),
            pct(r.unit_coverage),
            pct(r.mean_half_width),
            r.censuses
        );
    }
    s
}

/// `vvsim accuracy`.
pub(crate) fn accuracy(a: &AccuracyArgs) -> Result<(), Fail> {
    if a.seeds == 0 {
        return Err(fail("--seeds must be at least 1".into()));
    }
    if a.size == 0 || a.size > 4096 {
        return Err(fail(format!("--size {}: must be in 1..=4096", a.size)));
    }
    let scenes = configs("configs/scenes", &a.scenes)?;
    let archs = configs("configs/arch", &a.archs)?;
    std::fs::create_dir_all(&a.out).map_err(|e| fail(format!("{}: {e}", a.out.display())))?;
    let mut trials = Vec::new();
    let mut res = Vec::new();
    for sp in &scenes {
        let src =
            std::fs::read_to_string(sp).map_err(|e| fail(format!("{}: {e}", sp.display())))?;
        let sname = sp.display().to_string();
        let base = sp.parent().map(Path::to_path_buf).unwrap_or_default();
        let scene = Scene::parse(&src, &sname, &base, Some((a.size, a.size)))?;
        for ap in &archs {
            let (arch, aname) = load_arch(&ArchArgs {
                arch: Some(ap.clone()),
                set: Vec::new(),
            })?;
            let (t, r) = point(&scene, &sname, &arch, &aname, a)?;
            res.extend(r);
            eprintln!(
                "{sname} × {aname}: {} cycles, {} trials",
                t[0].true_cycles,
                t.len()
            );
            trials.extend(t);
        }
    }
    let rows = rows(&trials, &a.fractions);
    let rrows = resampled_rows(&res, &a.fractions);
    let mut md = format!(
        "# Host time against cycle error\n\n{} scene(s) × {} architecture(s) at {}², seeds 1..={} per fraction; {}.\n\n{}",
        scenes.len(),
        archs.len(),
        a.size,
        a.seeds,
        crate::cmd_bench::machine(),
        table(&rows)
    );
    if !rrows.is_empty() {
        md += &format!(
            "\n## Resampled: {} draws per fraction and one-pipeline point, from every tile's own run\n\n{}",
            a.resample,
            resampled_table(&rrows)
        );
    }
    write_atomic(&a.out.join("accuracy.md"), &md)?;
    write_atomic(
        &a.out.join("accuracy.json"),
        &serde_json::to_string_pretty(&AccuracyReport {
            size: a.size,
            fractions: &a.fractions,
            seeds: a.seeds,
            machine: crate::cmd_bench::machine(),
            rows: &rows,
            trials: &trials,
            resample: a.resample,
            resampled_rows: &rrows,
            resampled: &res,
        })?,
    )?;
    let pts: Vec<vv_sweep::plot::Pt> = rows
        .iter()
        .map(|r| vv_sweep::plot::Pt {
            x: r.host_s * 1e3,
            y: r.mean_abs_error * 100.0,
            label: r.mode.replace(" (--estimate bound)", ""),
        })
        .collect();
    vv_sweep::plot::write(
        &a.out.join("accuracy"),
        &vv_sweep::plot::Plot {
            title: "host time against cycle error (mean over scenes × architectures)",
            x_label: "host CPU time per frame, ms",
            y_label: "mean |cycle error|, %",
            points: &pts,
            front: &[],
            line: false,
        },
    )
    .map_err(fail)?;
    print!("{}", table(&rows));
    if !rrows.is_empty() {
        print!("{}", resampled_table(&rrows));
    }
    println!("wrote        {}", a.out.display());
    Ok(())
}
