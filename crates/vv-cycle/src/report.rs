//! The cycle model's part of `report.json`: cycles and rates, per-unit and per-link
//! statistics, work, what each skip saved, and the bottleneck. Every field is defined with
//! its unit in `docs/REPORTS.md`.

use crate::{CycleRun, Work};
use serde::Serialize;
use std::collections::BTreeMap;
use vv_pipeline::timing::CycleConfig;

#[derive(Debug, Clone, Serialize)]
pub struct UnitReport {
    /// Cycles the unit made progress.
    pub busy: u64,
    /// Cycles it could not send (downstream full).
    pub stalled: u64,
    /// Cycles it had nothing to work on.
    pub starved: u64,
    /// Cycles it waited for a timer (a latency, a memory response) or had finished.
    pub idle: u64,
    /// busy / cycles.
    pub utilization: f64,
    /// tick calls executed (smart ticking skips sleeping units).
    pub ticks: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct FifoReport {
    pub capacity: u32,
    pub latency: u32,
    pub width: u32,
    pub pushes: u64,
    pub refused: u64,
    pub max_occupancy: u32,
    pub mean_occupancy: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Bottleneck {
    pub unit: String,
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
    pub units: BTreeMap<String, UnitReport>,
    pub fifos: BTreeMap<String, FifoReport>,
    pub work: Work,
    pub skips: BTreeMap<&'static str, Skip>,
    pub bottleneck: Bottleneck,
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
                (
                    u.name.clone(),
                    UnitReport {
                        busy: u.cycles.busy,
                        stalled: u.cycles.stalled_output,
                        starved: u.cycles.starved_input,
                        idle: u.cycles.idle,
                        utilization: u.cycles.busy as f64 / cycles as f64,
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
                        refused: f.refused_pushes,
                        max_occupancy: f.max_occupancy,
                        mean_occupancy: f.mean_occupancy,
                    },
                )
            })
            .collect();
        // The unit that bounds throughput: the busiest one (ties: first by name).
        let bottleneck = units
            .iter()
            .fold(None::<(&String, f64)>, |best, (n, u)| match best {
                Some((_, b)) if b >= u.utilization => best,
                _ => Some((n, u.utilization)),
            })
            .map_or(
                Bottleneck {
                    unit: String::new(),
                    utilization: 0.0,
                },
                |(n, u)| Bottleneck {
                    unit: n.clone(),
                    utilization: u,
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
                &[
                    ("objects_culled", w.setup_culled_objects),
                    (
                        "root_tests_saved",
                        if cfg.skips.setup_culling {
                            (cfg.pipelines as u64).saturating_sub(1)
                        } else {
                            0
                        },
                    ),
                ],
            ),
        );
        skips.insert(
            "bound_test_culling",
            skip(
                cfg.skips.bound_test_culling,
                &[("nodes_culled", w.culled_empty)],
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
                &[("pixels_terminated", w.nodes.early_terminated_pixels)],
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
        CycleReport {
            cycles: run.cycles,
            clock_mhz: cfg.clock_mhz,
            fps: cfg.clock_mhz * 1e6 / cycles as f64,
            pipelines: cfg.pipelines,
            units,
            fifos,
            work: run.work.clone(),
            skips,
            bottleneck,
            unit_ticks: s.unit_ticks,
            naive_unit_ticks: naive,
        }
    }
}
