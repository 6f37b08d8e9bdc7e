//! `vvsim bench`: the simulator's own speed. Per shipped scene (at a fixed size, 128² by
//! default) and per model (float golden, bit-true, cycle) it measures the host time of one
//! frame as the running thread's CPU time, repeated and reduced to the median, with the
//! spread of the repeats as the noise; then simulated cycles per second, engine unit ticks
//! per second and the ratios bit-true ÷ golden and cycle ÷ bit-true. `--json FILE` writes the
//! figures; `--compare OLD.json` prints the change of every figure against an earlier run and
//! flags the regressions beyond noise (docs/PERFORMANCE.md, "Benchmark suite"). It also
//! counts heap allocations (the program's counting allocator, `alloc_count.rs`): per node
//! visited of a bit-true render and per simulated cycle of a cycle-model run, setup
//! included.

use crate::io::write_atomic;
use crate::load::load_arch;
use crate::simulate::thread_cpu_s;
use crate::{fail, ArchArgs, Fail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vv_scene::Scene;

/// The flags of `vvsim bench`.
#[derive(clap::Args, Clone)]
pub(crate) struct BenchArgs {
    /// Scene files to measure (repeatable) [default: every configs/scenes/*.ron].
    #[arg(long = "scene")]
    scenes: Vec<PathBuf>,
    /// Image size: every scene is rendered at SIZE×SIZE.
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Runs per model and scene; the median is reported, the spread is the noise.
    #[arg(long, default_value_t = 3)]
    repeats: u32,
    /// Write the figures as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// An earlier `--json` output: print the change of every figure and flag regressions.
    #[arg(long, value_name = "OLD.json")]
    compare: Option<PathBuf>,
    /// Smallest relative change that can be flagged, whatever the noise.
    #[arg(long, default_value_t = 0.05)]
    min_change: f64,
    #[command(flatten)]
    arch: ArchArgs,
}

/// One measured quantity: the median of the repeats and their relative spread
/// ((max − min) ÷ median, 0 for one repeat).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub(crate) struct Figure {
    pub(crate) median: f64,
    pub(crate) spread: f64,
}

/// Whether a larger value of a figure is better (rates) or worse (times, ratios of times).
fn higher_is_better(name: &str) -> bool {
    name.ends_with("_per_s")
}

/// The figures of one scene.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneBench {
    pub(crate) scene: String,
    pub(crate) width: u32,
    pub(crate) height: u32,
    /// Simulated cycles of the frame (deterministic).
    pub(crate) cycles: u64,
    /// Engine unit ticks of the frame (deterministic).
    pub(crate) unit_ticks: u64,
    /// The bound-only estimate of the frame's cycles (`estimate.rs`, deterministic) and its
    /// error: estimate ÷ cycles − 1.
    pub(crate) bound_cycles: u64,
    pub(crate) bound_error: f64,
    /// `float_s`, `fixed_s`, `cycle_s` (CPU s per frame), `cycles_per_s`,
    /// `unit_ticks_per_s`, `fixed_over_float`, `cycle_over_fixed`; `fixed_allocs_per_node`
    /// (heap allocations of a bit-true render, its host setup included, per node visited)
    /// and `cycle_allocs_per_cycle` (of a cycle-model run, host setup, wiring and results
    /// included, per simulated cycle): deterministic, spread 0.
    pub(crate) figures: BTreeMap<String, Figure>,
}

/// The whole `--json` file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BenchReport {
    /// Format version of this file.
    pub(crate) version: u32,
    pub(crate) arch: String,
    pub(crate) size: u32,
    pub(crate) repeats: u32,
    /// `nproc` and the CPU model of the machine (from /proc/cpuinfo when readable).
    pub(crate) machine: String,
    pub(crate) scenes: Vec<SceneBench>,
}

/// The median and relative spread of samples (not empty).
fn figure(mut v: Vec<f64>) -> Figure {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    };
    let spread = if n > 1 && median != 0.0 {
        ((v[n - 1] - v[0]) / median).abs()
    } else {
        0.0
    };
    Figure { median, spread }
}

pub(crate) fn machine() -> String {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cpus} CPU(s), {model}")
}

/// The shipped scenes: every `configs/scenes/*.ron`, sorted.
fn shipped_scenes() -> Result<Vec<PathBuf>, Fail> {
    let dir = Path::new("configs/scenes");
    let rd = std::fs::read_dir(dir).map_err(|e| {
        fail(format!(
            "{}: {e} (run from the workspace root or give --scene)",
            dir.display()
        ))
    })?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    v.sort();
    Ok(v)
}

/// Runs one model `repeats` times and returns the CPU seconds of each run and the last
/// result.
fn repeat<T>(repeats: u32, mut f: impl FnMut() -> Result<T, Fail>) -> Result<(Vec<f64>, T), Fail> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let t0 = thread_cpu_s();
        let r = f()?;
        times.push(thread_cpu_s() - t0);
        last = Some(r);
    }
    Ok((times, last.expect("at least one repeat")))
}

fn bench_scene(
    path: &Path,
    size: u32,
    repeats: u32,
    arch: &vv_pipeline::ArchConfig,
) -> Result<SceneBench, Fail> {
    let src =
        std::fs::read_to_string(path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    let name = path.display().to_string();
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let scene = Scene::parse(&src, &name, &base, Some((size, size)))?;
    let cfg = arch.algorithm;
    let (float, _) = repeat(repeats, || Ok(vv_ref::render(&scene, &cfg)))?;
    let allocs = crate::alloc_count::thread_allocations;
    let (fixed, (fx, fixed_allocs)) = repeat(repeats, || {
        let a0 = allocs();
        let r = vv_pipeline::render(&scene, arch)?;
        Ok((r, allocs() - a0))
    })?;
    let (cycle, (run, cycle_allocs)) = repeat(repeats, || {
        let a0 = allocs();
        let mut reg = vv_fixed::DatapathRegistry::new();
        let setup = vv_pipeline::functional::Setup::new(&scene, arch, &mut reg)?;
        let r = vv_cycle::run(&setup).map_err(crate::failure::sim_failure)?;
        Ok((r, allocs() - a0))
    })?;
    let per = |t: &[f64], x: f64| t.iter().map(|s| x / s.max(1e-9)).collect::<Vec<_>>();
    let ratio = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x / y.max(1e-9))
            .collect::<Vec<_>>()
    };
    let mut figures = BTreeMap::new();
    figures.insert("float_s".into(), figure(float.clone()));
    figures.insert("fixed_s".into(), figure(fixed.clone()));
    figures.insert("cycle_s".into(), figure(cycle.clone()));
    figures.insert(
        "cycles_per_s".into(),
        figure(per(&cycle, run.cycles as f64)),
    );
    figures.insert(
        "unit_ticks_per_s".into(),
        figure(per(&cycle, run.stats.unit_ticks as f64)),
    );
    figures.insert("fixed_over_float".into(), figure(ratio(&fixed, &float)));
    figures.insert("cycle_over_fixed".into(), figure(ratio(&cycle, &fixed)));
    let exact = |v: f64| Figure {
        median: v,
        spread: 0.0,
    };
    figures.insert(
        "fixed_allocs_per_node".into(),
        exact(fixed_allocs as f64 / fx.counters.nodes_visited.max(1) as f64),
    );
    figures.insert(
        "cycle_allocs_per_cycle".into(),
        exact(cycle_allocs as f64 / run.cycles.max(1) as f64),
    );
    let est = crate::estimate::bound(
        &fx.counters,
        arch,
        u64::from(scene.camera.width) * u64::from(scene.camera.height),
        scene.objects.len() as u64,
    )
    .against(run.cycles);
    Ok(SceneBench {
        bound_cycles: est.cycles,
        bound_error: est.error_vs_cycles.unwrap_or(0.0),
        scene: name,
        width: scene.camera.width,
        height: scene.camera.height,
        cycles: run.cycles,
        unit_ticks: run.stats.unit_ticks,
        figures,
    })
}

/// One line of `--compare`: the change of a figure and whether it is a regression, i.e.
/// worse by more than the noise: more than max(min_change, 2 × the larger of both runs'
/// spreads).
pub(crate) fn compare_figure(
    old: &Figure,
    new: &Figure,
    name: &str,
    min_change: f64,
) -> (f64, bool) {
    let change = if old.median != 0.0 {
        new.median / old.median - 1.0
    } else {
        0.0
    };
    let noise = (2.0 * old.spread.max(new.spread)).max(min_change);
    let worse = if higher_is_better(name) {
        -change
    } else {
        change
    };
    (change, worse > noise)
}

fn compare(old: &BenchReport, new: &BenchReport, min_change: f64) -> String {
    use std::fmt::Write;
    let mut m = String::new();
    let mut flagged = 0;
    let _ = writeln!(
        m,
        "{:<40} {:<18} {:>12} {:>12} {:>8}",
        "scene", "figure", "old", "new", "change"
    );
    for s in &new.scenes {
        let Some(o) = old.scenes.iter().find(|o| o.scene == s.scene) else {
            let _ = writeln!(m, "{:<40} (not in the old file)", s.scene);
            continue;
        };
        for (name, f) in &s.figures {
            let Some(of) = o.figures.get(name) else {
                continue;
            };
            let (change, bad) = compare_figure(of, f, name, min_change);
            flagged += bad as usize;
            let _ = writeln!(
                m,
                "{:<40} {:<18} {:>12.4e} {:>12.4e} {:>+7.1}%{}",
                s.scene,
                name,
                of.median,
                f.median,
                change * 100.0,
                if bad { "  REGRESSION" } else { "" }
            );
        }
        if o.cycles != s.cycles {
            let _ = writeln!(
                m,
                "{:<40} cycles changed: {} → {} (the model changed, not only its speed)",
                s.scene, o.cycles, s.cycles
            );
        }
    }
    let _ = writeln!(
        m,
        "{flagged} regression(s) beyond noise (noise: max({:.0} %, 2 × the larger spread of the repeats))",
        min_change * 100.0
    );
    m
}

/// `vvsim bench`.
pub(crate) fn bench(a: &BenchArgs) -> Result<(), Fail> {
    if a.size == 0 || a.size > vv_scene::MAX_RESOLUTION {
        return Err(fail(format!(
            "--size {}: must be in 1..={}",
            a.size,
            vv_scene::MAX_RESOLUTION
        )));
    }
    if !(a.min_change.is_finite() && a.min_change >= 0.0) {
        return Err(fail(format!("--min-change {}: must be ≥ 0", a.min_change)));
    }
    // Read the old file first: a bad one is exit 2 before anything is measured.
    let old: Option<BenchReport> =
        match &a.compare {
            Some(p) => {
                let s = std::fs::read_to_string(p)
                    .map_err(|e| fail(format!("{}: {e}", p.display())))?;
                Some(serde_json::from_str(&s).map_err(|e| {
                    fail(format!("{}:{}:{}: {e}", p.display(), e.line(), e.column()))
                })?)
            }
            None => None,
        };
    let (arch, arch_name) = load_arch(&a.arch)?;
    let scenes = if a.scenes.is_empty() {
        shipped_scenes()?
    } else {
        a.scenes.clone()
    };
    let mut out = Vec::new();
    // The last column: the bound-only estimate's error against the cycle model.
    println!(
        "{:<40} {:>9} {:>9} {:>9} {:>10} {:>10} {:>7} {:>7} {:>9} {:>10}",
        "scene",
        "float s",
        "fixed s",
        "cycle s",
        "Mcycles/s",
        "Mticks/s",
        "fx/fl",
        "cy/fx",
        "bound err",
        "allocs/cyc"
    );
    for p in &scenes {
        let s = bench_scene(p, a.size, a.repeats, &arch)?;
        let g = |k: &str| s.figures[k].median;
        println!(
            "{:<40} {:>9.4} {:>9.4} {:>9.4} {:>10.2} {:>10.2} {:>7.2} {:>7.2} {:>+8.1}% {:>10.2e}",
            s.scene,
            g("float_s"),
            g("fixed_s"),
            g("cycle_s"),
            g("cycles_per_s") / 1e6,
            g("unit_ticks_per_s") / 1e6,
            g("fixed_over_float"),
            g("cycle_over_fixed"),
            s.bound_error * 100.0,
            g("cycle_allocs_per_cycle")
        );
        out.push(s);
    }
    let report = BenchReport {
        version: 1,
        arch: arch_name,
        size: a.size,
        repeats: a.repeats.max(1),
        machine: machine(),
        scenes: out,
    };
    if let Some(p) = &a.json {
        write_atomic(p, &serde_json::to_string_pretty(&report)?)?;
    }
    if let Some(old) = &old {
        print!("{}", compare(old, &report, a.min_change));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_spread() {
        let f = figure(vec![3.0, 1.0, 2.0]);
        assert_eq!(f.median, 2.0);
        assert_eq!(f.spread, 1.0);
        assert_eq!(figure(vec![4.0, 2.0]).median, 3.0);
        assert_eq!(figure(vec![5.0]).spread, 0.0);
    }

    #[test]
    fn regressions_beyond_noise() {
        let old = Figure {
            median: 1.0,
            spread: 0.02,
        };
        let slower = Figure {
            median: 1.2,
            spread: 0.02,
        };
        let noisy = Figure {
            median: 1.2,
            spread: 0.15,
        };
        assert!(compare_figure(&old, &slower, "fixed_s", 0.05).1);
        // within twice the spread: not flagged
        assert!(!compare_figure(&old, &noisy, "fixed_s", 0.05).1);
        // a faster time is no regression, a lower rate is
        assert!(!compare_figure(&slower, &old, "fixed_s", 0.05).1);
        assert!(compare_figure(&slower, &old, "cycles_per_s", 0.05).1);
    }
}
