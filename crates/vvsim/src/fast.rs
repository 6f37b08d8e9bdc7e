//! The fast modes of `vvsim run`, whose cycle figures are estimates with a stated error
//! (docs/PERFORMANCE.md, "Fast modes"; fields in docs/REPORTS.md, "Fast modes"):
//!
//! - `--estimate bound`: no cycle model. The frame's cycles and each unit's busy cycles are
//!   the per-unit bounds of `estimate.rs` (the bit-true model's work counters at the
//!   architecture's peak rates), in the bit-true model's time. The frame's figure is a lower
//!   bound; how far below the cycle model it lands is measured, not modelled.
//! - `--sample FRACTION [--seed N]`: the cycle model on a stratified random sample of the
//!   screen tiles (`cycle.tile_size`), extrapolated with a ratio estimator whose auxiliary
//!   variable is the bit-true model's per-tile work, with a 95 % confidence interval (below).
//!
//! What "the cycles of a tile" means here: the cycle model is run on a set S of tiles alone
//! (`vv_cycle::run_tiles`: the tree above tile size is walked as in the full frame, below it
//! only S is made and resolved). C(∅), the run with no tile, is the fixed part (setup, the
//! top of the tree, the end of frame). Every sampled tile t is run alone, y_t = C({t}) − C(∅),
//! and each pipeline's sampled tiles once together (the union).
//!
//! The sample: per pipeline, m = max(⌈FRACTION · N⌉, 6) tiles; its tiles sorted by work are
//! cut into ⌊m ÷ 2⌋ strata where the work's own stratified variance is least (alike tiles
//! together: the few heavy tiles in small strata, the many light ones in one) and two tiles
//! drawn from each without replacement (SplitMix64 from the seed, a fixed order: no hash-map
//! order). The estimate is the combined ratio estimator of stratified sampling (Cochran
//! 6.11) on the per-tile work; its interval is the wider of two: the per-stratum variance at
//! the Satterthwaite degrees of freedom, and a pooled one that assumes one coefficient of
//! variation over the strata (two alike tiles drawn from a stratum cannot make it narrow).
//! Tiles run alone need not add up to their stream: two models are computed, the
//! additive one (k = 0) and one with a one-off part k per run measured from the union
//! (Σ y_t − y(S) = (m − 1)·k); the estimate is their mean and the interval spans both. The
//! same for every unit's busy cycles, each with its own auxiliary work (the unit's per-tile
//! bound, its pipeline's tiles only). With several pipelines the frame is the slowest
//! pipeline's estimate, each at 1 − 0.05 ÷ P (Bonferroni). A unit whose cost depends on
//! state the frame's tiles share (the memory; an accumulator whose tile buffer is smaller
//! than its pipeline's tiles) gets its estimate without an interval ([`shared_state`]):
//! tiles run alone never build that state up, so no sample of them can bound the error.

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
    /// Why a sampled run gives `busy` no interval (`low`, `high` null), when it gives none:
    /// the unit's cost depends on on-chip state that the frame's tiles share, which tiles run
    /// alone do not see ([`shared_state`]). The estimate is then the extrapolation of tiles
    /// run alone, not a figure with a known error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) no_interval: Option<&'static str>,
}

/// Why unit `name`'s busy cycles cannot be estimated from tiles run alone, if they cannot:
/// its cost depends on state kept across tiles that a run of a few tiles does not build up.
/// - `memory`: its traffic is texel line fills (a texture unit's cache, warm in the frame
///   from neighbouring tiles, cold in a tile's own run) and frame-buffer tiles (written back
///   and read again once more tiles are touched than the tile buffer holds). Validation at
///   256² (docs/PERFORMANCE.md, "Fast modes"): its intervals held in 19 % of trials, its
///   estimate 60–70 % off either way.
/// - a pipeline's `accumulator` when the pipeline owns more tiles than its tile buffer holds:
///   in the frame it waits on tiles evicted and read back, alone never (estimates 5–8 % low,
///   intervals held in 92 %).
///
/// The texture unit's texel cache is shared across tiles too, but its intervals held in
/// 98.6 % of the same trials (its estimate is up to 13 % high, inside the interval), so it
/// keeps them.
fn shared_state(name: &str, arch: &ArchConfig, tiles: &Tiles) -> Option<&'static str> {
    let (pipe, kind) = match name.split_once('.') {
        Some((p, k)) => (p.strip_prefix('p').and_then(|n| n.parse::<u32>().ok()), k),
        None => (None, name),
    };
    match kind {
        "memory" => Some(
            "memory traffic (texel line fills, frame-buffer tiles) depends on cache and tile-buffer state the frame's tiles share, which tiles run alone do not see",
        ),
        "accumulator" => {
            let own = (0..tiles.n)
                .filter(|&t| pipe.is_none_or(|p| tiles.pipe_of(t) == p))
                .count();
            (own > arch.cycle.units.accumulator.tile_buffer_tiles as usize).then_some(
                "the pipeline owns more tiles than its tile buffer holds: in the frame the accumulator waits on tiles evicted and read back, in a tile's own run never",
            )
        }
        _ => None,
    }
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
    /// Tiles simulated, each in its own run (every tile in a census).
    pub(crate) tiles_sampled: usize,
    /// Strata, summed over pipelines (two tiles drawn from each, three from a pipeline's
    /// last when its sample is odd).
    pub(crate) strata: usize,
    /// Every tile was sampled: one ordinary cycle-model run, the figures are exact.
    pub(crate) census: bool,
    /// Confidence level of the intervals.
    pub(crate) confidence: f64,
    /// Cycle-model runs made: the run with no tile, one per sampled tile and one per
    /// pipeline of its sampled tiles together (1 in a census).
    pub(crate) runs: usize,
    /// Cycles simulated over all those runs.
    pub(crate) simulated_cycles: u64,
    /// The sampled tiles (raster indices), stratum by stratum.
    pub(crate) sampled_tiles: Vec<usize>,
    /// Cycles of the run with no tile (the fixed part).
    pub(crate) empty_cycles: u64,
    /// Cycles of each sampled tile's own run (in `sampled_tiles` order).
    pub(crate) tile_cycles: Vec<u64>,
    /// The auxiliary work of the frame's figure of each sampled tile.
    pub(crate) tile_work: Vec<u64>,
    /// Cycles of each pipeline's sampled tiles run together.
    pub(crate) union_cycles: Vec<u64>,
    /// The measured one-off cycles k of a run with tiles (the largest over pipelines).
    pub(crate) one_off_cycles: f64,
    /// The degrees of freedom of the frame's interval: the Satterthwaite df of the
    /// per-stratum variance, or Σ (n_h − 1) where the pooled variance is the wider (the
    /// fewest over pipelines).
    pub(crate) degrees_of_freedom: f64,
    /// The auxiliary work of the frame's figure over every tile (X).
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

/// Fewest tiles sampled per pipeline: three strata of two tiles. With fewer, the interval rests
/// on one or two degrees of freedom and, at 64² (16 tiles), held the truth in only about 83 %
/// of all possible two-tile samples (docs/PERFORMANCE.md, "Fast modes").
pub(crate) const MIN_TILES: usize = 6;

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The continued fraction of the incomplete beta function (Numerical Recipes, `betacf`).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..300 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        for aa in [
            m * (b - m) * x / ((qam + m2) * (a + m2)),
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
        ] {
            d = 1.0 + aa * d;
            if d.abs() < TINY {
                d = TINY;
            }
            c = 1.0 + aa / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function I_x(a, b).
fn beta_inc(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// Student's t distribution function (t ≥ 0) for `df` > 0 degrees of freedom, not only
/// integers (a Satterthwaite df).
fn t_cdf(t: f64, df: f64) -> f64 {
    1.0 - 0.5 * beta_inc(0.5 * df, 0.5, df / (df + t * t))
}

/// The p-quantile (p > ½) of Student's t with `df` > 0 degrees of freedom, by bisection.
pub(crate) fn t_quantile(p: f64, df: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1e7);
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

/// One stratum of a design: its tiles (raster indices, or indices into the caller's `key`)
/// and the ones drawn from it.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Stratum {
    pub(crate) members: Vec<usize>,
    pub(crate) drawn: Vec<usize>,
}

/// The most work a design's stratum search may do (stratum ends tried, about 4·N²), beyond
/// which the strata are cut at equal tile counts instead: a frame of over about 2 500 tiles
/// per pipeline (the shipped scenes at 256² have 256). It bounds the search's time (about
/// 0.1 s) and its table of cut points (at most 12 MB).
const STRATA_SEARCH_BUDGET: u128 = 25_000_000;

/// Where to cut `x` (sorted ascending) into `takes.len()` strata, stratum h to have
/// `takes[h]` tiles drawn: the cuts that minimise Σ_h N_h (N_h − n_h) ÷ n_h · S²_h, S²_h the
/// spread of x in stratum h, i.e. the variance of the stratified estimate of Σ x itself
/// (dynamic programming over the cut points, exact integer spreads, the first minimum on a
/// tie). A figure that follows x is then estimated from strata of alike tiles: the rare
/// heavy tiles get small strata (or are all drawn) and the many light ones share one. None
/// when the search exceeds the budget.
fn optimal_cuts(x: &[u64], takes: &[usize]) -> Option<Vec<usize>> {
    let (n, h) = (x.len(), takes.len());
    // Longest stratum tried: four times the mean (every stratum fits when n is small).
    let longest = (4 * n).div_ceil(h).max(*takes.iter().max()?).min(n);
    if (h as u128) * (n as u128) * (longest as u128) > STRATA_SEARCH_BUDGET {
        return None;
    }
    let mut s1 = vec![0u128; n + 1];
    let mut s2 = vec![0u128; n + 1];
    for (i, &v) in x.iter().enumerate() {
        s1[i + 1] = s1[i] + u128::from(v);
        s2[i + 1] = s2[i] + u128::from(v) * u128::from(v);
    }
    // The cost of stratum x[i..j] with `take` drawn: (N − n)·(N·Σx² − (Σx)²) ÷ (n·(N − 1)).
    let cost = |i: usize, j: usize, take: usize| -> f64 {
        let big_n = j - i;
        if big_n < take {
            return f64::INFINITY;
        }
        if big_n == take {
            return 0.0;
        }
        let (a, b) = (s1[j] - s1[i], s2[j] - s2[i]);
        let spread = (big_n as u128 * b).saturating_sub(a * a);
        (big_n - take) as f64 * spread as f64 / (take * (big_n - 1)) as f64
    };
    // best[j] (row k): the least cost of cutting x[..j] into k strata; from[k][j]: where the
    // k-th begins.
    let mut prev = vec![f64::INFINITY; n + 1];
    prev[0] = 0.0;
    let mut from = vec![vec![0u32; n + 1]; h + 1];
    for k in 1..=h {
        let mut best = vec![f64::INFINITY; n + 1];
        for j in 1..=n {
            for i in j.saturating_sub(longest)..j {
                let c = prev[i] + cost(i, j, takes[k - 1]);
                if c < best[j] {
                    best[j] = c;
                    from[k][j] = i as u32;
                }
            }
        }
        prev = best;
    }
    if !prev[n].is_finite() {
        return None;
    }
    let mut cuts = vec![n];
    let mut j = n;
    for k in (1..=h).rev() {
        j = from[k][j] as usize;
        cuts.push(j);
    }
    cuts.reverse();
    Some(cuts)
}

/// The sample's design for one pipeline's tiles: m = max(⌈FRACTION · N⌉, MIN_TILES) tiles,
/// sorted by `key[t]` (pipeline, work) and cut into H = ⌊m ÷ 2⌋ strata, two tiles drawn from
/// each without replacement (three from the last, the heaviest, when m is odd), SplitMix64
/// from the seed in a fixed order (the same seed picks the same tiles). The strata are cut
/// where the work's stratified variance is least (`optimal_cuts`), or at equal tile counts
/// past the search budget. None for a census: m reaches N.
pub(crate) fn design(key: &[(u32, u64)], fraction: f64, seed: u64) -> Option<Vec<Stratum>> {
    let n = key.len();
    let m = ((fraction * n as f64).ceil() as usize).max(MIN_TILES);
    if m >= n {
        return None;
    }
    let h = m / 2;
    let takes: Vec<usize> = (0..h)
        .map(|s| if s + 1 == h { m - 2 * (h - 1) } else { 2 })
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| (key[i], i));
    let work: Vec<u64> = order.iter().map(|&i| key[i].1).collect();
    // n > m: equal counts give every stratum more than two tiles' worth (n ÷ h > 2).
    let cuts = optimal_cuts(&work, &takes).unwrap_or_else(|| (0..=h).map(|s| s * n / h).collect());
    let mut rng = SplitMix64(seed);
    let mut strata = Vec::with_capacity(h);
    for (s, &take) in takes.iter().enumerate() {
        let mut st = order[cuts[s]..cuts[s + 1]].to_vec();
        for j in 0..take {
            let k = j + rng.below(st.len() - j);
            st.swap(j, k);
        }
        let mut drawn = st[..take].to_vec();
        drawn.sort_unstable();
        st.sort_unstable();
        strata.push(Stratum { members: st, drawn });
    }
    Some(strata)
}

/// One stratum's observations for `stratified_estimate`: its size N_h, the mean of
/// max(x, 1)² over all its tiles (for the pooled variance), and per drawn tile (y, x).
pub(crate) struct StratumObs {
    pub(crate) size: f64,
    pub(crate) mean_x2: f64,
    pub(crate) drawn: Vec<(f64, f64)>,
}

/// The estimate of one figure (the frame's cycles of one pipeline, or a unit's busy cycles)
/// and the degrees of freedom of its interval.
///
/// `q0` is the figure in the run with no tile; `one_off` its measured one-off part k of a
/// run with tiles (below); `strata` give, per stratum, its size N_h (tiles of the figure's
/// domain), the mean of max(x, 1)² over its tiles and, per drawn tile, (y, x): y the tile's
/// own run's figure minus `q0` and `one_off`, x its auxiliary work; `big_x` the auxiliary
/// work of every tile of the domain; `alpha` one minus the confidence. The combined ratio
/// estimator of stratified sampling (Cochran, *Sampling Techniques*, 6.11):
/// R = Σ N_h ȳ_h ÷ Σ N_h x̄_h, estimate q0 + k + R·X. Its variance two ways, the interval
/// the wider of the two:
///
/// - per stratum: Σ_h N_h²(1 − n_h ÷ N_h)·s²_h ÷ n_h · (X ÷ X̂)², s²_h the spread of the
///   residuals y − R·x in stratum h, Student's t at the Satterthwaite degrees of freedom
///   (v² ÷ Σ a_h² ÷ (n_h − 1), a_h the strata's terms; at most Σ (n_h − 1), at least 1).
///   It assumes nothing about how the spread differs between strata, but two tiles per
///   stratum give it about one degree of freedom each, and two alike tiles drawn from a
///   stratum of unlike ones give it a spread of zero;
/// - pooled: the residuals relative to their work, (y − R·x) ÷ max(x, 1), are assumed to
///   share one spread σ² over the strata (a constant coefficient of variation), estimated
///   from all strata at once with Σ (n_h − 1) degrees of freedom; stratum h's term is
///   N_h²(1 − n_h ÷ N_h)·σ²·mean(max(x, 1)²) ÷ n_h · (X ÷ X̂)².
///
/// Over every possible sample of every shipped scene × architecture at 64² the wider of
/// the two held the true cycles in 98 % of samples, the per-stratum one alone in 95 %
/// (docs/PERFORMANCE.md, "Fast modes"). Without auxiliary work (a unit with no work in the
/// drawn tiles) the tile count stands in. Without a stratum of two drawn tiles there is no
/// interval.
pub(crate) fn stratified_estimate(
    q0: f64,
    one_off: f64,
    strata: &[StratumObs],
    big_x: f64,
    alpha: f64,
) -> (Interval, f64) {
    let x_hat: f64 = strata
        .iter()
        .filter(|s| !s.drawn.is_empty())
        .map(|s| s.size * s.drawn.iter().map(|v| v.1).sum::<f64>() / s.drawn.len() as f64)
        .sum();
    let by_work = big_x > 0.0 && x_hat > 0.0;
    let aux = |v: &(f64, f64)| if by_work { v.1 } else { 1.0 };
    let big_a = if by_work {
        big_x
    } else {
        strata.iter().map(|s| s.size).sum()
    };
    let mean = |o: &[(f64, f64)], f: &dyn Fn(&(f64, f64)) -> f64| {
        o.iter().map(f).sum::<f64>() / o.len() as f64
    };
    let live = || strata.iter().filter(|s| !s.drawn.is_empty());
    let a_hat: f64 = live().map(|s| s.size * mean(&s.drawn, &aux)).sum();
    let y_hat: f64 = live().map(|s| s.size * mean(&s.drawn, &|v| v.0)).sum();
    if a_hat <= 0.0 {
        return (
            Interval {
                estimate: q0 + one_off.max(0.0),
                low: None,
                high: None,
            },
            0.0,
        );
    }
    let r = y_hat / a_hat;
    let estimate = (q0 + one_off + r * big_a).max(0.0);
    let scale = (big_a / a_hat).powi(2);
    let (mut v, mut den, mut dfmax) = (0.0, 0.0, 0.0);
    let (mut pooled_ss, mut pooled_w) = (0.0, 0.0);
    let centred_ss = |e: &[f64]| {
        let mu = e.iter().sum::<f64>() / e.len() as f64;
        e.iter().map(|x| (x - mu).powi(2)).sum::<f64>()
    };
    for s in live().filter(|s| s.drawn.len() >= 2) {
        let (n, o) = (s.size, &s.drawn);
        let k = o.len() as f64;
        let e: Vec<f64> = o.iter().map(|p| p.0 - r * aux(p)).collect();
        let s2 = centred_ss(&e) / (k - 1.0);
        let fpc = n * n * (1.0 - k / n).max(0.0) / k * scale;
        let a = fpc * s2;
        v += a;
        den += a * a / (k - 1.0);
        dfmax += k - 1.0;
        let rel: Vec<f64> = o.iter().zip(&e).map(|(p, e)| e / aux(p).max(1.0)).collect();
        pooled_ss += centred_ss(&rel);
        pooled_w += fpc * if by_work { s.mean_x2 } else { 1.0 };
    }
    if dfmax == 0.0 {
        return (
            Interval {
                estimate,
                low: None,
                high: None,
            },
            0.0,
        );
    }
    let df = if den > 0.0 {
        (v * v / den).clamp(1.0, dfmax)
    } else {
        dfmax
    };
    let per_stratum = t_quantile(1.0 - alpha / 2.0, df) * v.sqrt();
    let pooled = t_quantile(1.0 - alpha / 2.0, dfmax) * (pooled_ss / dfmax * pooled_w).sqrt();
    let (half, df) = if pooled > per_stratum {
        (pooled, dfmax)
    } else {
        (per_stratum, df)
    };
    (
        Interval {
            estimate,
            low: Some((estimate - half).max(0.0)),
            high: Some(estimate + half),
        },
        df,
    )
}

/// What one cycle-model run gives the estimator: its cycles and each unit's busy cycles.
#[derive(Clone)]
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

/// The screen's tiles as the sample sees them: their pixels and pipelines.
struct Tiles {
    w: u32,
    h: u32,
    ts: u32,
    tiles_x: u32,
    pipes: u32,
    mapping: Mapping,
    n: usize,
}

impl Tiles {
    fn new(setup: &vv_pipeline::functional::Setup<'_>, n: usize) -> Self {
        let c = &setup.arch.cycle;
        Tiles {
            w: setup.width,
            h: setup.height,
            ts: c.tile_size,
            tiles_x: setup.width.div_ceil(c.tile_size),
            pipes: c.pipelines.max(1),
            mapping: c.mapping,
            n,
        }
    }

    fn pipe_of(&self, t: usize) -> u32 {
        let (tx, ty) = (t as u32 % self.tiles_x, t as u32 / self.tiles_x);
        pipeline_of(self.mapping, tx, ty, self.pipes)
    }

    fn px(&self, t: usize) -> u64 {
        let (x0, y0) = (
            (t as u32 % self.tiles_x) * self.ts,
            (t as u32 / self.tiles_x) * self.ts,
        );
        u64::from(((x0 + self.ts).min(self.w) - x0) * ((y0 + self.ts).min(self.h) - y0))
    }

    /// Every tile's auxiliary work for the frame's figure.
    fn frame_work(&self, per_tile: &[Counters], arch: &ArchConfig) -> Vec<u64> {
        (0..self.n)
            .map(|t| auxiliary(None, &per_tile[t], arch, self.px(t)).0)
            .collect()
    }

    /// Each pipeline's tiles sampled on their own (every run is one pipeline's: docs/
    /// PERFORMANCE.md, "Fast modes"): the strata with their pipeline, None for a census
    /// (a pipeline whose sample would reach all its tiles).
    fn draw(&self, frame_x: &[u64], fraction: f64, seed: u64) -> Option<Vec<(u32, Stratum)>> {
        let mut strata: Vec<(u32, Stratum)> = Vec::new();
        for p in 0..self.pipes {
            let own: Vec<usize> = (0..self.n).filter(|&t| self.pipe_of(t) == p).collect();
            let sub: Vec<(u32, u64)> = own.iter().map(|&t| (p, frame_x[t])).collect();
            let mix = seed ^ u64::from(p).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            match design(&sub, fraction, if p == 0 { seed } else { mix }) {
                Some(ss) => strata.extend(ss.into_iter().map(|s| {
                    (
                        p,
                        Stratum {
                            members: s.members.into_iter().map(|i| own[i]).collect(),
                            drawn: s.drawn.into_iter().map(|i| own[i]).collect(),
                        },
                    )
                })),
                None if own.is_empty() => {}
                None => return None,
            }
        }
        (!strata.is_empty()).then_some(strata)
    }
}

/// The estimates from one sample's runs.
pub(crate) struct Estimates {
    pub(crate) cycles: Interval,
    pub(crate) units: BTreeMap<String, UnitEstimate>,
    /// The largest one-off part k over pipelines, and the fewest degrees of freedom.
    one_off: f64,
    df: f64,
}

/// The estimator (module comment) on a sample's runs: `o0` the run with no tile, `single`
/// every drawn tile's own run, `union` each pipeline's drawn tiles together.
fn estimate(
    tiles: &Tiles,
    per_tile: &[Counters],
    arch: &ArchConfig,
    strata: &[(u32, Stratum)],
    o0: &Observed,
    single: &BTreeMap<usize, Observed>,
    union: &[Option<Observed>],
) -> Estimates {
    let n = tiles.n;
    let pipes = tiles.pipes;
    let drawn: Vec<usize> = strata.iter().flat_map(|(_, s)| s.drawn.clone()).collect();
    // One figure over the domain `pipe` (None: every pipeline's tiles), with the figure
    // `q` of a run and its auxiliary work per tile. The one-off part k: the drawn tiles' own
    // runs add up to n·k + R·x(S), their union to k + R·x(S) (per pipeline), so
    // k = Σ_p (Σ_{t∈S_p} y_t − y(S_p)) ÷ Σ_p (n_p − 1).
    let figure = |unit: Option<&str>,
                  pipe: Option<u32>,
                  alpha: f64,
                  q: &dyn Fn(&Observed) -> u64|
     -> (Interval, f64, f64) {
        let q0 = q(o0) as f64;
        let aux: Vec<u64> = (0..n)
            .map(|t| auxiliary(unit, &per_tile[t], arch, tiles.px(t)).0)
            .collect();
        let in_domain = |p: u32| pipe.is_none_or(|d| d == p);
        let big_x: f64 = (0..n)
            .filter(|&t| in_domain(tiles.pipe_of(t)))
            .map(|t| aux[t] as f64)
            .sum();
        let (mut gap, mut dof) = (0.0, 0.0);
        for (p, u) in union.iter().enumerate() {
            let Some(u) = u.as_ref().filter(|_| in_domain(p as u32)) else {
                continue;
            };
            let mine: Vec<usize> = drawn
                .iter()
                .copied()
                .filter(|&t| tiles.pipe_of(t) == p as u32)
                .collect();
            let alone: f64 = mine.iter().map(|t| q(&single[t]) as f64 - q0).sum();
            gap += alone - (q(u) as f64 - q0);
            dof += mine.len() as f64 - 1.0;
        }
        let one_off = if dof > 0.0 { gap / dof } else { 0.0 };
        let with = |k: f64| {
            let obs: Vec<StratumObs> = strata
                .iter()
                .filter(|(p, _)| in_domain(*p))
                .map(|(_, s)| StratumObs {
                    size: s.members.len() as f64,
                    mean_x2: s
                        .members
                        .iter()
                        .map(|&t| (aux[t].max(1) as f64).powi(2))
                        .sum::<f64>()
                        / s.members.len() as f64,
                    drawn: s
                        .drawn
                        .iter()
                        .map(|t| (q(&single[t]) as f64 - q0 - k, aux[*t] as f64))
                        .collect(),
                })
                .collect();
            stratified_estimate(q0, k, &obs, big_x, alpha)
        };
        // Two models of how tiles that run alone add up: exactly (k = 0), or with the
        // one-off part k measured from the union. Neither holds everywhere (the frame's
        // cycles add up within about 1 %, a unit's memory traffic pays a cold texel cache
        // per run), so the estimate is their mean and the interval spans both intervals.
        let ((a, da), (b, db)) = (with(0.0), with(one_off));
        let span =
            |x: Option<f64>, y: Option<f64>, f: fn(f64, f64) -> f64| x.zip(y).map(|(x, y)| f(x, y));
        let i = Interval {
            estimate: 0.5 * (a.estimate + b.estimate),
            low: span(a.low, b.low, f64::min),
            high: span(a.high, b.high, f64::max),
        };
        (i, da.min(db), one_off)
    };
    let unit_pipe = |name: &str| {
        name.split_once('.')
            .and_then(|(p, _)| p.strip_prefix('p'))
            .and_then(|p| p.parse::<u32>().ok())
    };
    // The frame: with several pipelines, the slowest pipeline's estimate, and the interval
    // from every pipeline's at 1 − 0.05 ÷ P (Bonferroni: all P hold together at ≥ 95 %).
    let per: Vec<(Interval, f64, f64)> = (0..pipes)
        .map(|p| {
            figure(
                None,
                (pipes > 1).then_some(p),
                0.05 / f64::from(pipes),
                &|o| o.cycles,
            )
        })
        .collect();
    let max_of = |v: Vec<Option<f64>>| v.into_iter().try_fold(0.0f64, |a, b| b.map(|b| a.max(b)));
    let cycles = Interval {
        estimate: per.iter().map(|i| i.0.estimate).fold(0.0, f64::max),
        low: max_of(per.iter().map(|i| i.0.low).collect()),
        high: max_of(per.iter().map(|i| i.0.high).collect()),
    };
    let mut units = BTreeMap::new();
    for k in o0.busy.keys() {
        let (mut busy, _, _) = figure(Some(k), unit_pipe(k), 0.05, &|o| {
            o.busy.get(k).copied().unwrap_or(0)
        });
        let no_interval = shared_state(k, arch, tiles);
        if no_interval.is_some() {
            (busy.low, busy.high) = (None, None);
        }
        units.insert(k.clone(), UnitEstimate { busy, no_interval });
    }
    Estimates {
        cycles,
        units,
        one_off: per.iter().map(|i| i.2).fold(f64::NEG_INFINITY, f64::max),
        df: per.iter().map(|i| i.1).fold(f64::INFINITY, f64::min),
    }
}

/// One cycle-model run of the tiles `set` alone, of a frame of `n` tiles
/// (`vv_cycle::run_tiles`).
fn run_set(
    setup: &vv_pipeline::functional::Setup<'_>,
    n: usize,
    set: impl IntoIterator<Item = usize>,
) -> Result<Observed, Fail> {
    let mut mask = vec![false; n];
    for t in set {
        mask[t] = true;
    }
    let run = vv_cycle::run_tiles(setup, &mask).map_err(crate::failure::sim_failure)?;
    Ok(observe(&run, &setup.arch))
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
    let n = per_tile.len();
    let tiles = Tiles::new(setup, n);
    let frame_x = tiles.frame_work(per_tile, arch);
    let mut info = SampleInfo {
        fraction,
        seed,
        tiles: n,
        tile_size: tiles.ts,
        tiles_sampled: n,
        strata: 1,
        census: true,
        confidence: 0.95,
        runs: 1,
        simulated_cycles: 0,
        sampled_tiles: Vec::new(),
        empty_cycles: 0,
        tile_cycles: Vec::new(),
        tile_work: Vec::new(),
        union_cycles: Vec::new(),
        one_off_cycles: 0.0,
        degrees_of_freedom: 0.0,
        total_work: frame_x.iter().sum(),
    };
    let Some(strata) = tiles.draw(&frame_x, fraction, seed) else {
        let run = vv_cycle::run(setup).map_err(crate::failure::sim_failure)?;
        let o = observe(&run, arch);
        info.simulated_cycles = o.cycles;
        let units = o
            .busy
            .into_iter()
            .map(|(k, b)| {
                (
                    k,
                    UnitEstimate {
                        busy: Interval::exact(b as f64),
                        no_interval: None,
                    },
                )
            })
            .collect();
        return Ok(Sampled {
            cycles: Interval::exact(o.cycles as f64),
            units,
            info,
        });
    };
    let o0 = run_set(setup, n, [])?;
    let mut sim = o0.cycles;
    // Every drawn tile alone, then every pipeline's drawn tiles together (the union, which
    // measures how far tiles run alone do not add up: the one-off part k).
    let drawn: Vec<usize> = strata.iter().flat_map(|(_, s)| s.drawn.clone()).collect();
    let mut single: BTreeMap<usize, Observed> = BTreeMap::new();
    for &t in &drawn {
        let o = run_set(setup, n, [t])?;
        sim += o.cycles;
        single.insert(t, o);
    }
    let mut union: Vec<Option<Observed>> = Vec::with_capacity(tiles.pipes as usize);
    for p in 0..tiles.pipes {
        let mine: Vec<usize> = drawn
            .iter()
            .copied()
            .filter(|&t| tiles.pipe_of(t) == p)
            .collect();
        if mine.is_empty() {
            union.push(None);
            continue;
        }
        let o = run_set(setup, n, mine)?;
        sim += o.cycles;
        union.push(Some(o));
    }
    let e = estimate(&tiles, per_tile, arch, &strata, &o0, &single, &union);
    info.tiles_sampled = drawn.len();
    info.strata = strata.len();
    info.census = false;
    info.runs = 1 + drawn.len() + union.iter().flatten().count();
    info.simulated_cycles = sim;
    info.empty_cycles = o0.cycles;
    info.tile_cycles = drawn.iter().map(|t| single[t].cycles).collect();
    info.tile_work = drawn.iter().map(|&t| frame_x[t]).collect();
    info.union_cycles = union.iter().flatten().map(|o| o.cycles).collect();
    info.one_off_cycles = e.one_off;
    info.degrees_of_freedom = e.df;
    info.sampled_tiles = drawn;
    Ok(Sampled {
        cycles: e.cycles,
        units: e.units,
        info,
    })
}

/// Every tile of a one-pipeline frame run alone, once, so that the sample's estimator can be
/// scored on many designs for the price of about one full run (`vvsim accuracy --resample`,
/// docs/PERFORMANCE.md, "Fast modes"). A design's union run is not made but modelled: the
/// drawn tiles' own runs less the frame's own one-off part per extra tile,
/// C(S) = C(∅) + Σ_{t∈S} y_t − (|S| − 1)·k̄, k̄ = (Σ_all y_t − (C(frame) − C(∅))) ÷ (N − 1)
/// (per figure: the cycles and each unit's busy cycles).
pub(crate) struct TileRuns<'a> {
    tiles: Tiles,
    per_tile: &'a [Counters],
    arch: &'a ArchConfig,
    frame_x: Vec<u64>,
    o0: Observed,
    alone: Vec<Observed>,
    frame: Observed,
}

impl<'a> TileRuns<'a> {
    /// None for a frame of several pipelines (their union runs are not additive across
    /// pipelines) or of one tile.
    pub(crate) fn measure(
        setup: &'a vv_pipeline::functional::Setup<'a>,
        per_tile: &'a [Counters],
        frame: &vv_cycle::CycleRun,
    ) -> Result<Option<Self>, Fail> {
        let arch = &setup.arch;
        let n = per_tile.len();
        let tiles = Tiles::new(setup, n);
        if tiles.pipes > 1 || n < 2 {
            return Ok(None);
        }
        let o0 = run_set(setup, n, [])?;
        let alone = (0..n)
            .map(|t| run_set(setup, n, [t]))
            .collect::<Result<_, _>>()?;
        Ok(Some(TileRuns {
            frame_x: tiles.frame_work(per_tile, arch),
            tiles,
            per_tile,
            arch,
            o0,
            alone,
            frame: observe(frame, arch),
        }))
    }

    /// The sample of FRACTION drawn with SEED, estimated from the recorded runs; None for a
    /// census.
    pub(crate) fn resample(&self, fraction: f64, seed: u64) -> Option<Estimates> {
        let strata = self.tiles.draw(&self.frame_x, fraction, seed)?;
        let drawn: Vec<usize> = strata.iter().flat_map(|(_, s)| s.drawn.clone()).collect();
        let single: BTreeMap<usize, Observed> =
            drawn.iter().map(|&t| (t, self.alone[t].clone())).collect();
        let union = |q: &dyn Fn(&Observed) -> u64| -> u64 {
            let q0 = q(&self.o0) as f64;
            let all: f64 = self.alone.iter().map(|o| q(o) as f64 - q0).sum();
            let k = (all - (q(&self.frame) as f64 - q0)) / (self.tiles.n - 1) as f64;
            let mine: f64 = drawn.iter().map(|&t| q(&self.alone[t]) as f64 - q0).sum();
            (q0 + mine - (drawn.len() - 1) as f64 * k).round().max(0.0) as u64
        };
        let u = Observed {
            cycles: union(&|o| o.cycles),
            busy: self
                .o0
                .busy
                .keys()
                .map(|k| (k.clone(), union(&|o| o.busy.get(k).copied().unwrap_or(0))))
                .collect(),
        };
        Some(estimate(
            &self.tiles,
            self.per_tile,
            self.arch,
            &strata,
            &self.o0,
            &single,
            &[Some(u)],
        ))
    }

    /// The frame's true cycles and units' busy cycles.
    pub(crate) fn truth(&self) -> (u64, &BTreeMap<String, u64>) {
        (self.frame.cycles, &self.frame.busy)
    }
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
                r.units.insert(
                    "setup".into(),
                    UnitEstimate {
                        busy: open,
                        no_interval: None,
                    },
                );
            } else {
                for p in 0..c.pipelines {
                    r.units.insert(
                        format!("p{p}.{kind}"),
                        UnitEstimate {
                            busy: open,
                            no_interval: None,
                        },
                    );
                }
            }
        }
        r
    } else {
        let mut r = base(
            "sample",
            "sampled: the cycle model on a stratified random sample of screen tiles, extrapolated by a ratio estimator on the bit-true model's per-tile work, 95 % confidence intervals from the sampled tiles' own runs (docs/PERFORMANCE.md, \"Fast modes\")",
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
                "Sample: fraction {}, seed {}: {} of {} tiles of {} px from {} strata, each tile in its own run, {} cycle-model runs ({} cycles simulated); intervals at {:.0} % confidence ({:.1} degrees of freedom).\n",
                s.fraction,
                s.seed,
                s.tiles_sampled,
                s.tiles,
                s.tile_size,
                s.strata,
                s.runs,
                s.simulated_cycles,
                s.confidence * 100.0,
                s.degrees_of_freedom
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
    for (k, u) in &r.units {
        if let Some(why) = u.no_interval {
            let _ = writeln!(m, "\n{k}: no interval: {why}.");
        }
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
        for (df, want) in [
            (1.0, 12.706),
            (2.0, 4.303),
            (3.0, 3.182),
            (5.0, 2.571),
            (10.0, 2.228),
            (30.0, 2.042),
        ] {
            assert!((t_quantile(0.975, df) - want).abs() < 2e-3, "df {df}");
        }
        // Bonferroni over 4 pipelines: 1 − 0.0125 / 2, three degrees of freedom.
        assert!((t_quantile(0.99375, 3.0) - 5.392).abs() < 5e-3);
        // A fractional (Satterthwaite) df lies between its neighbours.
        let t = t_quantile(0.975, 2.5);
        assert!(t < 4.303 && t > 3.182, "{t}");
    }

    #[test]
    fn the_design_is_stratified_deterministic_and_seeded() {
        let key: Vec<(u32, u64)> = (0..64).map(|i| (0, (i * 37 % 64) as u64)).collect();
        let s = design(&key, 0.25, 5).unwrap();
        assert_eq!(s.len(), 8, "16 tiles: 8 strata of two");
        assert_eq!(s, design(&key, 0.25, 5).unwrap(), "same seed, same tiles");
        assert_ne!(
            s,
            design(&key, 0.25, 6).unwrap(),
            "another seed, other tiles"
        );
        // Stratum h holds the work octile h; two distinct tiles of it drawn.
        let mut all: Vec<usize> = Vec::new();
        for (h, st) in s.iter().enumerate() {
            assert_eq!((st.members.len(), st.drawn.len()), (8, 2));
            for &t in &st.drawn {
                assert_eq!(key[t].1 / 8, h as u64, "{st:?}");
                all.push(t);
            }
        }
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), 16);
        // A small fraction still draws MIN_TILES (three strata of two); odd: three last.
        let s = design(&key, 0.01, 5).unwrap();
        assert_eq!(s.iter().map(|x| x.drawn.len()).sum::<usize>(), MIN_TILES);
        let s = design(&key, 7.0 / 64.0, 5).unwrap();
        assert_eq!(
            s.iter().map(|x| x.drawn.len()).collect::<Vec<_>>(),
            [2, 2, 3]
        );
        assert!(design(&key, 1.0, 5).is_none(), "every tile: a census");
        assert!(design(&key[..6], 0.1, 5).is_none(), "six tiles: a census");
    }

    fn obs(size: f64, drawn: Vec<(f64, f64)>) -> StratumObs {
        let mean_x2 = drawn.iter().map(|p| p.1.max(1.0).powi(2)).sum::<f64>() / drawn.len() as f64;
        StratumObs {
            size,
            mean_x2,
            drawn,
        }
    }

    #[test]
    fn a_figure_proportional_to_its_work_is_estimated_exactly() {
        // y = 3·x in every tile, one-off part 50 on top of q0 = 100: exact, no spread.
        let st = |v: &[f64]| obs(8.0, v.iter().map(|&x| (3.0 * x, x)).collect());
        let strata = [st(&[10.0, 20.0]), st(&[40.0, 60.0])];
        let (i, df) = stratified_estimate(100.0, 50.0, &strata, 1000.0, 0.05);
        assert!((i.estimate - 3150.0).abs() < 1e-9, "{i:?}");
        assert!((i.low.unwrap() - 3150.0).abs() < 1e-9 && (i.high.unwrap() - 3150.0).abs() < 1e-9);
        assert_eq!(df, 2.0, "no spread: every stratum's df");
        // A spread in one stratum widens the interval; its df is that stratum's alone.
        let strata = [
            st(&[10.0, 20.0]),
            obs(8.0, vec![(2.0 * 50.0, 50.0), (4.0 * 50.0, 50.0)]),
        ];
        let (i, df) = stratified_estimate(100.0, 0.0, &strata, 1000.0, 0.05);
        assert!(i.low.unwrap() < i.estimate && i.high.unwrap() > i.estimate);
        assert!((df - 1.0).abs() < 1e-9, "{df}");
        assert!(i.contains(i.estimate) && !i.contains(1e9));
        // One tile per stratum: an estimate without an interval.
        let strata = [obs(8.0, vec![(30.0, 10.0)]), obs(8.0, vec![(120.0, 40.0)])];
        let (i, _) = stratified_estimate(100.0, 0.0, &strata, 1000.0, 0.05);
        assert!(i.low.is_none() && i.high.is_none());
        assert!((i.estimate - 3100.0).abs() < 1e-9);
    }

    /// Two alike tiles drawn from each heavy stratum give the per-stratum variance a spread
    /// of nearly zero there, and its interval rests on the light stratum's spread at one
    /// degree of freedom; the pooled variance carries that spread, relative to the work, to
    /// the heavy strata: a wider interval at the pooled Σ (n_h − 1) = 3 degrees of freedom.
    #[test]
    fn the_pooled_variance_widens_an_interval_a_lucky_pair_made_narrow() {
        let strata = [
            obs(8.0, vec![(50.0, 100.0), (150.0, 100.0)]),
            obs(8.0, vec![(3000.0, 1000.0), (3000.1, 1000.0)]),
            obs(8.0, vec![(3000.0, 1000.0), (3000.1, 1000.0)]),
        ];
        let (i, df) = stratified_estimate(0.0, 0.0, &strata, 16800.0, 0.05);
        assert_eq!(df, 3.0, "the pooled interval is the wider: {i:?}");
        // The per-stratum half-width: the light stratum's spread (s² = 5 000) at one df.
        let fpc = 64.0 * (1.0 - 2.0 / 8.0) / 2.0;
        let per = t_quantile(0.975, 1.0) * (fpc * 5000.0f64).sqrt();
        let half = i.high.unwrap() - i.estimate;
        assert!(half > 1.5 * per, "{half} {per}");
    }

    /// The strata are cut where alike tiles lie together: twelve light tiles and four heavy
    /// ones, two strata of two drawn plus one of two, give the heavy ones a stratum of
    /// their own instead of mixing two light ones in (equal counts would cut 5 / 5 / 6).
    #[test]
    fn the_strata_gather_alike_tiles() {
        let mut key: Vec<(u32, u64)> = (0..12).map(|i| (0, 100 + i)).collect();
        key.extend((0..4).map(|i| (0, 5000 + i)));
        let s = design(&key, 0.05, 1).unwrap();
        let heavy: Vec<usize> = (12..16).collect();
        assert!(s.iter().any(|st| st.members == heavy), "{s:?}");
        assert_eq!(s.iter().map(|st| st.members.len()).sum::<usize>(), 16);
        assert!(s
            .iter()
            .all(|st| st.drawn.len() == 2 && st.drawn.iter().all(|t| st.members.contains(t))));
        // Evenly spread work: equal counts are the least spread.
        let w: Vec<u64> = (0..20).collect();
        assert_eq!(optimal_cuts(&w, &[2; 4]).unwrap(), [0, 5, 10, 15, 20]);
        // Past the search budget (3 000 tiles, 750 strata): equal counts.
        let key: Vec<(u32, u64)> = (0..3000).map(|i| (0, (i * i) as u64)).collect();
        let takes = [2; 750];
        let sorted: Vec<u64> = key.iter().map(|k| k.1).collect();
        assert!(optimal_cuts(&sorted, &takes).is_none());
        let s = design(&key, 0.5, 1).unwrap();
        assert!(s.iter().all(|st| st.members.len() == 4), "equal counts");
    }
}
