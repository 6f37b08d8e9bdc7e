//! The fast modes of `vvsim run`, whose cycle figures are estimates with a stated error
//! (docs/PERFORMANCE.md, "Fast modes"; fields in docs/REPORTS.md, "Fast modes"):
//!
//! - `--estimate bound`: no cycle model. The frame's cycles and each unit's busy cycles are
//!   the per-unit bounds of `estimate.rs` (the bit-true model's work counters at the
//!   architecture's peak rates), in the bit-true model's time. The frame's figure is a lower
//!   bound; how far below the cycle model it lands is measured, not modelled.
//! - `--sample FRACTION [--seed N]`: the cycle model on a stratified random sample of the
//!   screen tiles (`cycle.tile_size`), extrapolated with a ratio estimator whose auxiliary
//!   variable is the bit-true model's per-tile work, with a 95 % confidence interval from
//!   random groups (below).
//!
//! What "the cycles of a tile" means here: the cycle model is run on a set S of tiles alone
//! (`vv_cycle::run_tiles`: the tree above tile size is walked as in the full frame, below it
//! only S is made and resolved). Its cycles C(S) are those of the same pipelined machine
//! streaming only S, with the fills, drains and overlaps of such a stream. C(∅), the run with
//! no tile, is the fixed part (setup, the top of the tree, the end of frame).
//! The tile-dependent part C(S) − C(∅) is taken as proportional to the work x(S) of S, with
//! the ratio estimated from the sample: Ĉ = C(∅) + (C(S) − C(∅)) · X / x(S), X the work of
//! every tile (known from the bit-true model). The same for every unit's busy cycles, each
//! with its own auxiliary work (the unit's per-tile bound, its pipeline's tiles only).
//!
//! The sample: per pipeline, tiles sorted by work are cut into H strata of equal size; from
//! each stratum G tiles are drawn without replacement (SplitMix64 from the seed, a fixed
//! order: no hash-map order), the j-th into group j. Each group is then a small stratified
//! sample of its own, simulated in its own run (G + 1 cycle-model runs per pipeline's
//! groups and the empty run). The ratio is pooled over the groups; its variance is the
//! linearised random-group one (Wolter, *Introduction to Variance Estimation*, ch. 2) times
//! the finite-population correction; the interval uses Student's t with G − 1 degrees of
//! freedom. With several pipelines the frame is the slowest pipeline's estimate, each at
//! 1 − 0.05 ÷ P (Bonferroni).

use crate::estimate::{unit_bounds, BoundEstimate};
use crate::io::write_atomic;
use crate::simulate::thread_cpu_s;
use crate::{fail, Fail};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;
use vv_cycle::share::{pipeline_of, Mapping};
use vv_pipeline::ArchConfig;
use vv_ref::Counters;
use vv_scene::Scene;

/// The kinds of `--estimate`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum EstimateKind {
    /// The per-unit bounds of the bit-true model's work at peak rate (no cycle model).
    Bound,
}

/// The fast-mode flags of `vvsim run`.
#[derive(clap::Args, Clone, Debug, Default)]
pub(crate) struct FastArgs {
    /// Skip the cycle model: the frame's cycles and each unit's busy cycles estimated from
    /// the bit-true model's work counters and the architecture's peak rates (a lower bound;
    /// docs/PERFORMANCE.md, "Fast modes"). Writes fixed.png, config.ron, report.json and
    /// report.md only.
    #[arg(long, value_enum, value_name = "KIND", conflicts_with = "sample")]
    pub(crate) estimate: Option<EstimateKind>,
    /// Run the cycle model on a stratified random sample of FRACTION of the screen tiles,
    /// in (0, 1], and extrapolate the frame's cycles and every unit's busy cycles with a 95 %
    /// confidence interval (docs/PERFORMANCE.md, "Fast modes"). Writes fixed.png,
    /// config.ron, report.json and report.md only.
    #[arg(long, value_name = "FRACTION", value_parser = parse_fraction,
          allow_negative_numbers = true)]
    pub(crate) sample: Option<f64>,
    /// The seed that picks the sampled tiles (the same seed, the same tiles) [default: 1].
    #[arg(long, value_name = "N", requires = "sample")]
    pub(crate) seed: Option<u64>,
}

impl FastArgs {
    /// Whether a fast mode was asked for.
    pub(crate) fn active(&self) -> bool {
        self.estimate.is_some() || self.sample.is_some()
    }

    /// The flag's name, for messages.
    fn flag(&self) -> &'static str {
        if self.estimate.is_some() {
            "--estimate"
        } else {
            "--sample"
        }
    }
}

/// A fraction in (0, 1].
pub(crate) fn parse_fraction(s: &str) -> Result<f64, String> {
    let f: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number (a fraction in (0, 1])"))?;
    if f.is_finite() && f > 0.0 && f <= 1.0 {
        Ok(f)
    } else {
        Err(format!("the fraction must be in (0, 1], got {s}"))
    }
}

/// Refuses (exit 2, one line) the outputs a fast mode cannot make: they need the full cycle
/// model.
pub(crate) fn check_exclusive(f: &FastArgs, t: &crate::trace_args::TraceArgs) -> Result<(), Fail> {
    if !f.active() {
        return Ok(());
    }
    let clash = [
        (t.vcd.is_some(), "--vcd"),
        (t.perfetto.is_some(), "--perfetto"),
        (t.capture.is_some(), "--capture"),
        (t.window.is_some(), "--window"),
        (
            t.sample_every != crate::trace_args::DEFAULT_SAMPLE_EVERY,
            "--sample-every",
        ),
    ]
    .into_iter()
    .find(|(on, _)| *on);
    match clash {
        Some((_, name)) => Err(fail(format!(
            "{} cannot be used with {name}: {name} needs the full cycle model, which {} does not run",
            f.flag(),
            f.flag()
        ))),
        None => Ok(()),
    }
}

/// An estimated figure: the estimate and its 95 % confidence interval (`low`, `high`; null
/// when the mode gives none).
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub(crate) struct Interval {
    pub(crate) estimate: f64,
    pub(crate) low: Option<f64>,
    pub(crate) high: Option<f64>,
}

impl Interval {
    fn exact(v: f64) -> Interval {
        Interval {
            estimate: v,
            low: Some(v),
            high: Some(v),
        }
    }

    /// Whether `v` lies inside the interval (an open side counts as unbounded).
    pub(crate) fn contains(&self, v: f64) -> bool {
        self.low.is_none_or(|l| v >= l) && self.high.is_none_or(|h| v <= h)
    }
}

/// One unit's estimated figures.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct UnitEstimate {
    /// Cycles the unit's datapath held work.
    pub(crate) busy: Interval,
}

/// The sample of `--sample` (docs/REPORTS.md).
#[derive(Clone, Debug, Serialize)]
pub(crate) struct SampleInfo {
    /// FRACTION as asked.
    pub(crate) fraction: f64,
    pub(crate) seed: u64,
    /// Screen tiles of the frame and their side in pixels.
    pub(crate) tiles: usize,
    pub(crate) tile_size: u32,
    /// Tiles simulated (strata × groups; all of them in a census).
    pub(crate) tiles_sampled: usize,
    pub(crate) strata: usize,
    /// Random groups, each simulated in its own run.
    pub(crate) groups: usize,
    /// Every tile was sampled: one ordinary cycle-model run, the figures are exact.
    pub(crate) census: bool,
    /// Confidence level of the intervals.
    pub(crate) confidence: f64,
    /// Cycle-model runs made (the groups and the empty run; 1 in a census).
    pub(crate) runs: usize,
    /// Cycles simulated over all those runs.
    pub(crate) simulated_cycles: u64,
    /// The sampled tiles of each group (raster indices).
    pub(crate) group_tiles: Vec<Vec<usize>>,
    /// Cycles of the run with no tile (the fixed part), and of each group's run.
    pub(crate) empty_cycles: u64,
    pub(crate) group_cycles: Vec<u64>,
    /// The auxiliary work of the frame's cycles: each group's, and every tile's together.
    pub(crate) group_work: Vec<u64>,
    pub(crate) total_work: u64,
}

/// Host figures of a fast run.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct FastHost {
    /// Wall-clock seconds of the whole run.
    pub(crate) wall_s: f64,
    /// CPU seconds of the bit-true functional model (with its per-tile split).
    pub(crate) fixed_s: f64,
    /// CPU seconds of the sampled cycle-model runs (0 for `--estimate`).
    pub(crate) cycle_s: f64,
}

/// `report.json` of a fast run (docs/REPORTS.md, "Fast modes").
#[derive(Serialize)]
pub(crate) struct FastReport {
    pub(crate) scene: String,
    pub(crate) arch: String,
    pub(crate) overrides: Vec<String>,
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) pixels: u64,
    /// `estimate-bound` or `sample`.
    pub(crate) mode: &'static str,
    /// Always true: `cycles`, `fps` and `units` are estimates, not a cycle-model run.
    pub(crate) estimated: bool,
    /// What the estimate is, in one sentence.
    pub(crate) method: &'static str,
    pub(crate) clock_mhz: f64,
    pub(crate) pipelines: u32,
    pub(crate) cycles: Interval,
    pub(crate) fps: Interval,
    pub(crate) units: BTreeMap<String, UnitEstimate>,
    pub(crate) sample: Option<SampleInfo>,
    /// The bound-only estimate (`estimate.rs`), in every mode.
    pub(crate) bound: BoundEstimate,
    pub(crate) models: FastModels,
    pub(crate) host: FastHost,
}

#[derive(Serialize)]
pub(crate) struct FastModels {
    pub(crate) fixed: Counters,
    pub(crate) fixed_point: vv_pipeline::functional::FixedPointSummary,
}

/// A deterministic generator (SplitMix64, Steele, Lea and Flood 2014).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n (n > 0).
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next()) * n as u128) >> 64) as usize
    }
}

/// Most random groups (runs) of a sample.
pub(crate) const MAX_GROUPS: usize = 4;

/// Student's t distribution function for 1..=3 degrees of freedom (closed forms).
fn t_cdf(t: f64, df: usize) -> f64 {
    use std::f64::consts::PI;
    match df {
        1 => 0.5 + t.atan() / PI,
        2 => 0.5 + t / (2.0 * (2.0 + t * t).sqrt()),
        _ => {
            let u = t / 3f64.sqrt();
            0.5 + (u / (1.0 + u * u) + u.atan()) / PI
        }
    }
}

/// The p-quantile (p > ½) of Student's t with `df` (1..=3) degrees of freedom, by bisection.
pub(crate) fn t_quantile(p: f64, df: usize) -> f64 {
    let (mut lo, mut hi) = (0.0, 1e6);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The sample's design (G = ⌊n ÷ 2⌋ within 2..=4 groups of H = ⌊n ÷ G⌋ strata, n the
/// tiles asked for, at least 2): the tiles of each random group, or None for a census (the fraction
/// asks for every tile, or the frame has fewer than three tiles). `key[t]` orders tile t
/// for stratification (pipeline, then work).
pub(crate) fn design(
    key: &[(u32, u64)],
    fraction: f64,
    seed: u64,
) -> Option<(usize, Vec<Vec<usize>>)> {
    let n = key.len();
    let target = ((fraction * n as f64).ceil() as usize).max(2);
    if target >= n {
        return None;
    }
    // At least two tiles per group when there are four or more, so that every group spans
    // two strata or more (the groups then stay small stratified samples).
    let g = (target / 2).clamp(2, MAX_GROUPS);
    let h = target / g;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| (key[i], i));
    let mut rng = SplitMix64(seed);
    let mut groups = vec![Vec::with_capacity(h); g];
    for s in 0..h {
        let mut stratum = order[s * n / h..(s + 1) * n / h].to_vec();
        for (j, group) in groups.iter_mut().enumerate() {
            let k = j + rng.below(stratum.len() - j);
            stratum.swap(j, k);
            group.push(stratum[j]);
        }
    }
    for grp in &mut groups {
        grp.sort_unstable();
    }
    Some((h, groups))
}

/// The ratio estimate of one figure from the empty run's value `q0` and, per group, its
/// value `q`, its tiles' auxiliary work `x` and tile count `m` (tiles of the figure's
/// domain: its pipeline's, or all); `big_x`, `big_m` the frame's totals; `f` the sampled
/// fraction; `alpha` one minus the confidence. The ratio is pooled over every group, R = Σ(q − q0) ÷ Σx, and the estimate is
/// q0 + R·X; its variance is the linearised random-group one, (1 − f)·(X ÷ Σx)²·G·s², s² the
/// spread of the group residuals q − q0 − R·x (they add up to zero). Without auxiliary work
/// (a unit with no work in any sampled tile) the tile count stands in. A group without a
/// tile of the domain adds nothing; with fewer than two groups left there is no interval.
pub(crate) fn ratio_estimate(
    q0: f64,
    groups: &[(f64, f64, f64)],
    big_x: f64,
    big_m: f64,
    f: f64,
    alpha: f64,
) -> Interval {
    let gs: Vec<(f64, f64, f64)> = groups.iter().copied().filter(|g| g.2 > 0.0).collect();
    let g = gs.len();
    if g == 0 {
        return Interval {
            estimate: q0,
            low: None,
            high: None,
        };
    }
    let sum_x: f64 = gs.iter().map(|g| g.1).sum();
    let by_work = big_x > 0.0 && sum_x > 0.0;
    let aux = |grp: &(f64, f64, f64)| if by_work { grp.1 } else { grp.2 };
    let big_a = if by_work { big_x } else { big_m };
    let sum_a: f64 = gs.iter().map(aux).sum();
    let sum_y: f64 = gs.iter().map(|grp| grp.0 - q0).sum();
    let r = sum_y / sum_a;
    let estimate = q0 + r * big_a;
    if g < 2 {
        return Interval {
            estimate,
            low: None,
            high: None,
        };
    }
    let s2 = gs
        .iter()
        .map(|grp| (grp.0 - q0 - r * aux(grp)).powi(2))
        .sum::<f64>()
        / (g - 1) as f64;
    let se = ((1.0 - f).max(0.0) * (big_a / sum_a).powi(2) * g as f64 * s2).sqrt();
    let t = t_quantile(1.0 - alpha / 2.0, (g - 1).min(MAX_GROUPS - 1));
    Interval {
        estimate,
        low: Some((estimate - t * se).max(0.0)),
        high: Some(estimate + t * se),
    }
}

/// What one cycle-model run gives the estimator: its cycles and each unit's busy cycles.
struct Observed {
    cycles: u64,
    busy: BTreeMap<String, u64>,
}

fn observe(run: &vv_cycle::CycleRun, arch: &ArchConfig) -> Observed {
    let a = arch.algorithm;
    let r = vv_cycle::report::CycleReport::new(
        run,
        &arch.cycle,
        a.early_termination,
        a.uniform_segments,
    );
    Observed {
        cycles: run.cycles,
        busy: r.units.iter().map(|(k, u)| (k.clone(), u.busy)).collect(),
    }
}

/// The per-tile auxiliary work of a figure: the frame's cycles (`None`) or a unit's busy
/// cycles, and the pipeline whose tiles it covers (None: every tile).
fn auxiliary(
    unit: Option<&str>,
    c: &Counters,
    arch: &ArchConfig,
    pixels: u64,
) -> (u64, Option<u32>) {
    let b = unit_bounds(c, arch, pixels, 0, 1);
    let Some(name) = unit else {
        return (b.values().copied().max().unwrap_or(0), None);
    };
    let (pipe, kind) = match name.split_once('.') {
        Some((p, k)) => (p.strip_prefix('p').and_then(|n| n.parse().ok()), k),
        None => (None, name),
    };
    let segments = c.uniform_segments + c.leaf_segments;
    let x = match kind {
        "texture" => segments,
        "memory" => segments + pixels,
        "setup" => 1,
        k => b.get(k).copied().unwrap_or(c.nodes_visited),
    };
    (x, pipe)
}

/// The figures of a sampled run.
pub(crate) struct Sampled {
    pub(crate) cycles: Interval,
    pub(crate) units: BTreeMap<String, UnitEstimate>,
    pub(crate) info: SampleInfo,
}

/// `--sample FRACTION --seed SEED` on a prepared frame: `per_tile` is the bit-true model's
/// work per tile (`vv_pipeline::render_per_tile`).
pub(crate) fn sampled(
    setup: &vv_pipeline::functional::Setup<'_>,
    per_tile: &[Counters],
    fraction: f64,
    seed: u64,
) -> Result<Sampled, Fail> {
    let arch = &setup.arch;
    let c = &arch.cycle;
    let (w, h) = (setup.width, setup.height);
    let ts = c.tile_size;
    let tiles_x = w.div_ceil(ts);
    let n = per_tile.len();
    let pipe_of = |t: usize| {
        let (tx, ty) = (t as u32 % tiles_x, t as u32 / tiles_x);
        pipeline_of(c.mapping, tx, ty, c.pipelines.max(1))
    };
    let tile_px = |t: usize| {
        let (x0, y0) = ((t as u32 % tiles_x) * ts, (t as u32 / tiles_x) * ts);
        u64::from(((x0 + ts).min(w) - x0) * ((y0 + ts).min(h) - y0))
    };
    let frame_x: Vec<u64> = (0..n)
        .map(|t| auxiliary(None, &per_tile[t], arch, tile_px(t)).0)
        .collect();
    let key: Vec<(u32, u64)> = (0..n).map(|t| (pipe_of(t), frame_x[t])).collect();
    let mut info = SampleInfo {
        fraction,
        seed,
        tiles: n,
        tile_size: ts,
        tiles_sampled: n,
        strata: 1,
        groups: 1,
        census: true,
        confidence: 0.95,
        runs: 1,
        simulated_cycles: 0,
        group_tiles: Vec::new(),
        empty_cycles: 0,
        group_cycles: Vec::new(),
        group_work: Vec::new(),
        total_work: frame_x.iter().sum(),
    };
    let mut units = BTreeMap::new();
    // Each pipeline's tiles are sampled on their own, so every group's run is one
    // pipeline's (docs/PERFORMANCE.md, "Fast modes").
    let pipes = c.pipelines.max(1);
    let mut strata = 0;
    let mut groups: Vec<(u32, Vec<usize>)> = Vec::new();
    let mut census = false;
    for p in 0..pipes {
        let own: Vec<usize> = (0..n).filter(|&t| pipe_of(t) == p).collect();
        let sub: Vec<(u32, u64)> = own.iter().map(|&t| key[t]).collect();
        let mix = seed ^ u64::from(p).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        match design(&sub, fraction, if p == 0 { seed } else { mix }) {
            Some((h, gs)) => {
                strata += h;
                groups.extend(
                    gs.into_iter()
                        .map(|g| (p, g.into_iter().map(|i| own[i]).collect())),
                );
            }
            None if own.is_empty() => {}
            None => census = true,
        }
    }
    if census || groups.is_empty() {
        let run = vv_cycle::run(setup).map_err(crate::failure::sim_failure)?;
        let o = observe(&run, arch);
        info.simulated_cycles = o.cycles;
        for (k, b) in o.busy {
            units.insert(
                k,
                UnitEstimate {
                    busy: Interval::exact(b as f64),
                },
            );
        }
        return Ok(Sampled {
            cycles: Interval::exact(o.cycles as f64),
            units,
            info,
        });
    }
    let empty = vec![false; n];
    let o0 = observe(
        &vv_cycle::run_tiles(setup, &empty).map_err(crate::failure::sim_failure)?,
        arch,
    );
    let mut sim = o0.cycles;
    let mut obs = Vec::with_capacity(groups.len());
    for (_, g) in &groups {
        let mut mask = vec![false; n];
        for &t in g {
            mask[t] = true;
        }
        let run = vv_cycle::run_tiles(setup, &mask).map_err(crate::failure::sim_failure)?;
        sim += run.cycles;
        obs.push(observe(&run, arch));
    }
    let sampled: usize = groups.iter().map(|g| g.1.len()).sum();
    let fr = sampled as f64 / n as f64;
    // One figure: its auxiliary per tile and domain (`pipe` overrides the unit's), then
    // the estimate.
    let figure = |unit: Option<&str>,
                  pipe: Option<u32>,
                  alpha: f64,
                  q0: u64,
                  q: &dyn Fn(&Observed) -> u64| {
        let aux: Vec<(u64, Option<u32>)> = (0..n)
            .map(|t| {
                let (x, p) = auxiliary(unit, &per_tile[t], arch, tile_px(t));
                (x, pipe.or(p))
            })
            .collect();
        let in_domain = |t: usize| aux[t].1.is_none_or(|p| p == pipe_of(t));
        let (mut big_x, mut big_m) = (0.0, 0.0);
        for t in (0..n).filter(|&t| in_domain(t)) {
            big_x += aux[t].0 as f64;
            big_m += 1.0;
        }
        let per_group: Vec<(f64, f64, f64)> = groups
            .iter()
            .zip(&obs)
            .map(|((_, g), o)| {
                let (mut x, mut m) = (0.0, 0.0);
                for &t in g.iter().filter(|&&t| in_domain(t)) {
                    x += aux[t].0 as f64;
                    m += 1.0;
                }
                (q(o) as f64, x, m)
            })
            .collect();
        ratio_estimate(q0 as f64, &per_group, big_x, big_m, fr, alpha)
    };
    // The frame: with several pipelines, the slowest pipeline's estimate, and the interval
    // from every pipeline's at 1 − 0.05 ÷ P (Bonferroni: all P hold together at ≥ 95 %).
    let cycles = if pipes == 1 {
        figure(None, None, 0.05, o0.cycles, &|o| o.cycles)
    } else {
        let per: Vec<Interval> = (0..pipes)
            .map(|p| {
                figure(None, Some(p), 0.05 / f64::from(pipes), o0.cycles, &|o| {
                    o.cycles
                })
            })
            .collect();
        let max_of =
            |v: Vec<Option<f64>>| v.into_iter().try_fold(0.0f64, |a, b| b.map(|b| a.max(b)));
        Interval {
            estimate: per.iter().map(|i| i.estimate).fold(0.0, f64::max),
            low: max_of(per.iter().map(|i| i.low).collect()),
            high: max_of(per.iter().map(|i| i.high).collect()),
        }
    };
    for (k, b0) in &o0.busy {
        let busy = figure(Some(k), None, 0.05, *b0, &|o| {
            o.busy.get(k).copied().unwrap_or(0)
        });
        units.insert(k.clone(), UnitEstimate { busy });
    }
    info.tiles_sampled = sampled;
    info.strata = strata;
    info.groups = groups.len();
    info.census = false;
    info.runs = groups.len() + 1;
    info.simulated_cycles = sim;
    info.empty_cycles = o0.cycles;
    info.group_cycles = obs.iter().map(|o| o.cycles).collect();
    info.group_work = groups
        .iter()
        .map(|(_, g)| g.iter().map(|&t| frame_x[t]).sum())
        .collect();
    info.group_tiles = groups.into_iter().map(|(_, g)| g).collect();
    Ok(Sampled {
        cycles,
        units,
        info,
    })
}

/// What a fast mode computed.
pub(crate) struct FastRun {
    pub(crate) report: FastReport,
    pub(crate) fixed: vv_scene::Frame,
}

/// Runs the fast mode `f` on one resolved point.
pub(crate) fn run_fast(
    f: &FastArgs,
    scene: &Scene,
    scene_name: String,
    arch: &ArchConfig,
    arch_name: String,
    overrides: &[String],
) -> Result<FastRun, Fail> {
    let start = Instant::now();
    let (w, h) = (scene.camera.width, scene.camera.height);
    let pixels = u64::from(w) * u64::from(h);
    let c = &arch.cycle;
    if f.sample.is_some() && c.mapping == Mapping::Dynamic {
        return Err(fail(
            "--sample needs a static tile mapping (cycle.mapping Diagonal, Morton or Hashed): the dynamic mapping hands every tile out at run time".into(),
        ));
    }
    let t0 = thread_cpu_s();
    let (fixed, per_tile) = vv_pipeline::render_per_tile(scene, arch)?;
    let fixed_s = thread_cpu_s() - t0;
    let bound = crate::estimate::bound(&fixed.counters, arch, pixels, scene.objects.len() as u64);
    let clock = c.clock_mhz;
    let fps_of = |cy: &Interval| Interval {
        estimate: clock * 1e6 / cy.estimate.max(1.0),
        low: cy.high.map(|v| clock * 1e6 / v.max(1.0)),
        high: cy.low.map(|v| clock * 1e6 / v.max(1.0)),
    };
    let base = |mode, method| FastReport {
        scene: scene_name.clone(),
        arch: arch_name.clone(),
        overrides: overrides.to_vec(),
        width: w,
        height: h,
        pixels,
        mode,
        estimated: true,
        method,
        clock_mhz: clock,
        pipelines: c.pipelines,
        cycles: Interval::exact(0.0),
        fps: Interval::exact(0.0),
        units: BTreeMap::new(),
        sample: None,
        bound: bound.clone(),
        models: FastModels {
            fixed: fixed.counters.clone(),
            fixed_point: fixed.summary(),
        },
        host: FastHost {
            wall_s: 0.0,
            fixed_s,
            cycle_s: 0.0,
        },
    };
    let mut report = if f.estimate.is_some() {
        let mut r = base(
            "estimate-bound",
            "bound only: the bit-true model's work at the architecture's peak rates, no cycle model; the frame's figure is a lower bound (docs/PERFORMANCE.md, \"Fast modes\")",
        );
        let b = bound.cycles as f64;
        r.cycles = Interval {
            estimate: b,
            low: Some(b),
            high: None,
        };
        for (kind, v) in &bound.units {
            let open = Interval {
                estimate: *v as f64,
                low: None,
                high: None,
            };
            if *kind == "setup" {
                r.units.insert("setup".into(), UnitEstimate { busy: open });
            } else {
                for p in 0..c.pipelines {
                    r.units
                        .insert(format!("p{p}.{kind}"), UnitEstimate { busy: open });
                }
            }
        }
        r
    } else {
        let mut r = base(
            "sample",
            "sampled: the cycle model on a stratified random sample of screen tiles, extrapolated by a ratio estimator on the bit-true model's per-tile work, 95 % confidence intervals from random groups (docs/PERFORMANCE.md, \"Fast modes\")",
        );
        let fraction = f.sample.unwrap_or(1.0);
        let seed = f.seed.unwrap_or(1);
        let t1 = thread_cpu_s();
        let mut reg = vv_fixed::DatapathRegistry::new();
        let setup = vv_pipeline::functional::Setup::new(scene, arch, &mut reg)?;
        if let Some(why) = vv_cycle::stack_shortfall(&setup) {
            return Err(fail(why));
        }
        let s = sampled(&setup, &per_tile, fraction, seed)?;
        r.cycles = s.cycles;
        r.units = s.units;
        r.sample = Some(s.info);
        r.host.cycle_s = thread_cpu_s() - t1;
        r
    };
    report.fps = fps_of(&report.cycles);
    report.host.wall_s = start.elapsed().as_secs_f64();
    Ok(FastRun {
        report,
        fixed: fixed.image,
    })
}

/// `report.md` of a fast run.
pub(crate) fn markdown(r: &FastReport) -> String {
    use std::fmt::Write;
    let opt = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.0}"));
    let mut m = String::new();
    let _ = writeln!(m, "# vvsim run report (estimate: {})\n", r.mode);
    let _ = writeln!(
        m,
        "Scene `{}`, architecture `{}`, {}×{} pixels.\n",
        r.scene, r.arch, r.width, r.height
    );
    let _ = writeln!(
        m,
        "**These cycle figures are estimates, not a cycle-model run.** Mode `{}`: {}.\n",
        r.mode, r.method
    );
    if !r.overrides.is_empty() {
        let sets: Vec<String> = r.overrides.iter().map(|o| format!("`--set {o}`")).collect();
        let _ = writeln!(m, "Architecture overrides: {}.\n", sets.join(", "));
    }
    if let Some(s) = &r.sample {
        if s.census {
            let _ = writeln!(
                m,
                "Sample: fraction {} covers every one of the {} tiles: one full cycle-model run, the figures are exact.\n",
                s.fraction, s.tiles
            );
        } else {
            let _ = writeln!(
                m,
                "Sample: fraction {}, seed {}: {} of {} tiles of {} px in {} strata × {} random groups, {} cycle-model runs ({} cycles simulated); intervals at {:.0} % confidence.\n",
                s.fraction,
                s.seed,
                s.tiles_sampled,
                s.tiles,
                s.tile_size,
                s.strata,
                s.groups,
                s.runs,
                s.simulated_cycles,
                s.confidence * 100.0
            );
        }
    }
    let _ = writeln!(
        m,
        "| figure | estimate | low (95 %) | high (95 %) |\n|---|---|---|---|"
    );
    let _ = writeln!(
        m,
        "| cycles | {:.0} | {} | {} |",
        r.cycles.estimate,
        opt(r.cycles.low),
        opt(r.cycles.high)
    );
    let opt1 = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.1}"));
    let _ = writeln!(
        m,
        "| frames per second at {} MHz | {:.1} | {} | {} |",
        r.clock_mhz,
        r.fps.estimate,
        opt1(r.fps.low),
        opt1(r.fps.high)
    );
    let _ = writeln!(
        m,
        "| bound-only estimate | {} ({}) | | |",
        r.bound.cycles, r.bound.unit
    );
    let _ = writeln!(
        m,
        "\n## Units (busy cycles, estimated)\n\n| unit | estimate | low (95 %) | high (95 %) |\n|---|---|---|---|"
    );
    for (k, u) in &r.units {
        let _ = writeln!(
            m,
            "| {k} | {:.0} | {} | {} |",
            u.busy.estimate,
            opt(u.busy.low),
            opt(u.busy.high)
        );
    }
    let _ = writeln!(
        m,
        "\n| host | {:.3} s (bit-true model {:.3} s, cycle-model runs {:.3} s) |\n|---|---|",
        r.host.wall_s, r.host.fixed_s, r.host.cycle_s
    );
    m
}

/// Writes a fast run's outputs into `out` and prints its summary.
pub(crate) fn write(out: &Path, run: &FastRun, config_ron: &str) -> Result<(), Fail> {
    run.fixed.write_png(&out.join("fixed.png"))?;
    write_atomic(&out.join("config.ron"), config_ron)?;
    let r = &run.report;
    write_atomic(&out.join("report.json"), &serde_json::to_string_pretty(r)?)?;
    write_atomic(&out.join("report.md"), &markdown(r))?;
    println!(
        "scene        {} ({}×{}), arch {}",
        r.scene, r.width, r.height, r.arch
    );
    println!("mode         {} (ESTIMATE, not a cycle-model run)", r.mode);
    let iv = |i: &Interval| match (i.low, i.high) {
        (Some(l), Some(h)) => format!("{:.0} (95 % interval {l:.0} .. {h:.0})", i.estimate),
        (Some(l), None) => format!("{:.0} (a lower bound: at least {l:.0})", i.estimate),
        _ => format!("{:.0}", i.estimate),
    };
    println!("cycles       {}", iv(&r.cycles));
    println!("fps          {:.1} at {} MHz", r.fps.estimate, r.clock_mhz);
    if let Some(s) = &r.sample {
        println!(
            "sample       {} of {} tiles, {} run(s){}",
            s.tiles_sampled,
            s.tiles,
            s.runs,
            if s.census { " (census: exact)" } else { "" }
        );
    }
    println!(
        "host         {:.3} s (bit-true model {:.3} s, cycle-model runs {:.3} s)",
        r.host.wall_s, r.host.fixed_s, r.host.cycle_s
    );
    println!("wrote        {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_t_quantiles_match_the_tables() {
        for (df, want) in [(1, 12.706), (2, 4.303), (3, 3.182)] {
            assert!((t_quantile(0.975, df) - want).abs() < 2e-3, "df {df}");
        }
        // Bonferroni over 4 pipelines: 1 − 0.0125 / 2, three degrees of freedom.
        assert!((t_quantile(0.99375, 3) - 5.392).abs() < 5e-3);
    }

    #[test]
    fn the_design_is_stratified_deterministic_and_seeded() {
        let key: Vec<(u32, u64)> = (0..64).map(|i| (0, (i * 37 % 64) as u64)).collect();
        let (h, g) = design(&key, 0.25, 5).unwrap();
        assert_eq!((h, g.len()), (4, 4), "16 tiles: 4 strata × 4 groups");
        assert_eq!(g, design(&key, 0.25, 5).unwrap().1, "same seed, same tiles");
        assert_ne!(
            g,
            design(&key, 0.25, 6).unwrap().1,
            "another seed, other tiles"
        );
        // Every group holds one tile of each stratum (the work quartiles), none twice.
        let mut all: Vec<usize> = g.iter().flatten().copied().collect();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), 16);
        for grp in &g {
            let mut q: Vec<u64> = grp.iter().map(|&t| key[t].1 / 16).collect();
            q.sort_unstable();
            assert_eq!(q, [0, 1, 2, 3], "{grp:?}");
        }
        assert!(design(&key, 1.0, 5).is_none(), "every tile: a census");
        assert!(design(&key[..2], 0.1, 5).is_none(), "two tiles: a census");
    }

    #[test]
    fn a_figure_proportional_to_its_work_is_estimated_exactly() {
        // q = 100 + 3·x in every group: the estimate is 100 + 3·X with no spread.
        let groups = [
            (100.0 + 3.0 * 40.0, 40.0, 2.0),
            (100.0 + 3.0 * 60.0, 60.0, 2.0),
        ];
        let i = ratio_estimate(100.0, &groups, 1000.0, 20.0, 0.2, 0.05);
        assert!((i.estimate - 3100.0).abs() < 1e-9);
        assert!((i.low.unwrap() - 3100.0).abs() < 1e-9 && (i.high.unwrap() - 3100.0).abs() < 1e-9);
        // A spread widens the interval around the pooled ratio.
        let groups = [
            (100.0 + 2.0 * 50.0, 50.0, 2.0),
            (100.0 + 4.0 * 50.0, 50.0, 2.0),
        ];
        let i = ratio_estimate(100.0, &groups, 1000.0, 20.0, 0.2, 0.05);
        assert!((i.estimate - 3100.0).abs() < 1e-9);
        assert!(i.low.unwrap() < 3100.0 && i.high.unwrap() > 3100.0);
        assert!(i.contains(3100.0) && !i.contains(1e9));
        // One group: an estimate without an interval.
        let i = ratio_estimate(100.0, &groups[..1], 1000.0, 20.0, 0.1, 0.05);
        assert!(i.low.is_none() && i.high.is_none());
    }
}
