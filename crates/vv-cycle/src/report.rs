//! The cycle model's part of `report.json`: cycles and rates, per-unit occupancy, handshakes,
//! work and bound, per-link statistics, work, what each skip saved, the bound and the
//! bottleneck. Every field is defined with its unit in `docs/REPORTS.md`.

use crate::{CycleRun, Work};
use serde::Serialize;
use std::collections::BTreeMap;
use vv_pipeline::functional::FixedPointSummary;
use vv_pipeline::timing::CycleConfig;

#[derive(Debug, Clone, Serialize)]
pub struct UnitReport {
    /// Cycles the unit's datapath held work (an operation issued or in flight).
    pub busy: u64,
    /// Cycles a finished item had no room downstream and nothing was in flight.
    pub stalled: u64,
    /// Cycles with nothing to do and nothing in flight, waiting for input.
    pub starved: u64,
    /// Cycles after the unit was done for the frame.
    pub idle: u64,
    /// busy / cycles (occupancy).
    pub utilization: f64,
    /// Items popped from its inputs and pushed on its outputs (handshakes).
    pub items_in: u64,
    pub items_out: u64,
    /// Operations performed, in `work_unit`.
    pub work: u64,
    pub work_unit: &'static str,
    /// Cycles `work` needs at the unit's peak rate (docs/ARCHITECTURES.md).
    pub bound_cycles: u64,
    /// Its declared statistics.
    pub stats: BTreeMap<&'static str, u64>,
    /// tick calls executed (smart ticking skips sleeping units).
    pub ticks: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct FifoReport {
    /// Words.
    pub capacity: u32,
    pub latency: u32,
    /// Words per cycle.
    pub width: u32,
    pub pushes: u64,
    /// Words pushed.
    pub words: u64,
    pub refused: u64,
    /// Words.
    pub max_occupancy: u32,
    pub mean_occupancy: f64,
}

/// The unit whose work-derived bound is highest.
#[derive(Debug, Clone, Serialize)]
pub struct Bottleneck {
    pub unit: String,
    pub bound_cycles: u64,
    pub work_unit: &'static str,
    /// Its occupancy (busy / cycles).
    pub utilization: f64,
}

/// One skip: whether it was on and what it saved, in event counts.
#[derive(Debug, Clone, Serialize)]
pub struct Skip {
    pub enabled: bool,
    /// Named counts of what the skip avoided (see docs/REPORTS.md).
    pub saved: BTreeMap<&'static str, u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CycleReport {
    pub cycles: u64,
    pub clock_mhz: f64,
    /// Frames per second at `clock_mhz`.
    pub fps: f64,
    pub pipelines: u32,
    /// Per pipeline, the cycle its subdivision stage sent its end of frame: how evenly the
    /// tile-to-pipeline mapping shared the work.
    pub pipeline_finish: Vec<u64>,
    /// The largest bound over the units (cycles), and cycles ÷ that bound.
    pub bound: Bottleneck,
    pub cycles_over_bound: f64,
    pub units: BTreeMap<String, UnitReport>,
    pub fifos: BTreeMap<String, FifoReport>,
    pub work: Work,
    pub skips: BTreeMap<&'static str, Skip>,
    /// Fixed-point events counted by the cycle model's own units in this run.
    pub fixed_point: FixedPointSummary,
    /// Unit ticks executed, and what ticking every unit every cycle would have executed.
    pub unit_ticks: u64,
    pub naive_unit_ticks: u64,
}

impl CycleReport {
    pub fn new(
        run: &CycleRun,
        cfg: &CycleConfig,
        early_termination: bool,
        uniform_segments: bool,
    ) -> CycleReport {
        let s = &run.stats;
        let cycles = run.cycles.max(1);
        let units: BTreeMap<String, UnitReport> = s
            .units
            .iter()
            .map(|u| {
                let r = &run.units[&u.name];
                (
                    u.name.clone(),
                    UnitReport {
                        busy: u.cycles.busy,
                        stalled: u.cycles.stalled_output,
                        starved: u.cycles.starved_input,
                        idle: u.cycles.idle,
                        utilization: u.cycles.busy as f64 / cycles as f64,
                        items_in: u.items_in,
                        items_out: u.items_out,
                        work: r.bound.work,
                        work_unit: r.bound.unit,
                        bound_cycles: r.bound.bound_cycles,
                        stats: r.stats.clone(),
                        ticks: u.ticks,
                    },
                )
            })
            .collect();
        let fifos = s
            .fifos
            .iter()
            .map(|f| {
                (
                    f.name.clone(),
                    FifoReport {
                        capacity: f.capacity,
                        latency: f.latency,
                        width: f.width,
                        pushes: f.pushes,
                        words: f.words,
                        refused: f.refused_pushes,
                        max_occupancy: f.max_occupancy,
                        mean_occupancy: f.mean_occupancy,
                    },
                )
            })
            .collect();
        // The unit that bounds throughput: the highest work-derived bound (ties: first by
        // name), with its occupancy beside it.
        let bound = units
            .iter()
            .fold(None::<(&String, &UnitReport)>, |best, (n, u)| match best {
                Some((_, b)) if b.bound_cycles >= u.bound_cycles => best,
                _ => Some((n, u)),
            })
            .map_or(
                Bottleneck {
                    unit: String::new(),
                    bound_cycles: 0,
                    work_unit: "",
                    utilization: 0.0,
                },
                |(n, u)| Bottleneck {
                    unit: n.clone(),
                    bound_cycles: u.bound_cycles,
                    work_unit: u.work_unit,
                    utilization: u.utilization,
                },
            );
        let w = &run.work;
        let naive = s.units.len() as u64 * run.cycles;
        let skip = |enabled: bool, saved: &[(&'static str, u64)]| Skip {
            enabled,
            saved: saved.iter().copied().collect(),
        };
        let mut skips = BTreeMap::new();
        skips.insert(
            "setup_culling",
            skip(
                cfg.skips.setup_culling,
                &[("objects_culled", w.setup_culled_objects)],
            ),
        );
        skips.insert(
            "bound_test_culling",
            skip(
                cfg.skips.bound_test_culling,
                &[
                    ("nodes_culled", w.culled_empty),
                    ("objects_dropped", w.nodes.objects_dropped),
                ],
            ),
        );
        skips.insert(
            "uniform_segments",
            skip(
                uniform_segments,
                &[("uniform_segments", w.nodes.uniform_segments)],
            ),
        );
        skips.insert(
            "early_termination",
            skip(
                early_termination,
                &[
                    ("pixels_terminated", w.nodes.early_terminated_pixels),
                    ("nodes_culled_by_done", w.nodes.culled_by_done),
                ],
            ),
        );
        skips.insert(
            "texture_bypass",
            skip(
                cfg.skips.texture_bypass,
                &[("items_bypassed", w.texture.bypassed)],
            ),
        );
        skips.insert(
            "smart_ticking",
            skip(
                cfg.skips.smart_ticking,
                &[("unit_ticks_saved", naive.saturating_sub(s.unit_ticks))],
            ),
        );
        let pipeline_finish = (0..cfg.pipelines)
            .map(|i| {
                units
                    .get(&format!("p{i}.subdivision"))
                    .and_then(|u| u.stats.get("finished_at").copied())
                    .unwrap_or(0)
            })
            .collect();
        CycleReport {
            pipeline_finish,
            cycles: run.cycles,
            clock_mhz: cfg.clock_mhz,
            fps: cfg.clock_mhz * 1e6 / cycles as f64,
            pipelines: cfg.pipelines,
            cycles_over_bound: run.cycles as f64 / bound.bound_cycles.max(1) as f64,
            bound,
            units,
            fifos,
            work: run.work.clone(),
            skips,
            fixed_point: FixedPointSummary::of(&run.fixed_point),
            unit_ticks: s.unit_ticks,
            naive_unit_ticks: naive,
        }
    }

    /// The per-unit table of report.md: occupancy, handshakes, work, bound.
    pub fn markdown_units(&self) -> String {
        let mut s = String::from(
            "| unit | busy | stalled | starved | idle | occupancy | items in / out | work | bound cycles | cycles ÷ bound |\n|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for (n, u) in &self.units {
            s += &format!(
                "| {n} | {} | {} | {} | {} | {:.1}% | {} / {} | {} {} | {} | {} |\n",
                u.busy,
                u.stalled,
                u.starved,
                u.idle,
                u.utilization * 100.0,
                u.items_in,
                u.items_out,
                u.work,
                u.work_unit,
                u.bound_cycles,
                if u.bound_cycles == 0 {
                    "-".to_string()
                } else {
                    format!("{:.2}", self.cycles as f64 / u.bound_cycles as f64)
                }
            );
        }
        s
    }
}
