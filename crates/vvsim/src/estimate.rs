//! The bound-only estimate of a frame's cycles: the functional model's work counters divided
//! by the architecture's peak rates, per unit, the largest of them (the bottleneck at peak
//! rate). It needs no cycle model, so it costs the bit-true model's time; its error against
//! the cycle model is measured in `vvsim bench` and `docs/PERFORMANCE.md`. The unit formulas
//! are the cycle model's `bound()`s (`crates/vv-cycle/src/units/*.rs`) with the functional
//! model's aggregate counts in place of the unit's own per-item sums, spread evenly over the
//! pipelines; the texture unit and the memory are not estimated (their work depends on the
//! texel cache, which only the cycle model runs).

use serde::Serialize;
use std::collections::BTreeMap;
use vv_pipeline::ArchConfig;
use vv_ref::Counters;

/// `estimate` in report.json (docs/REPORTS.md).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub(crate) struct BoundEstimate {
    /// Estimated cycles of the frame: the largest per-unit bound.
    pub(crate) cycles: u64,
    /// The unit of that bound.
    pub(crate) unit: &'static str,
    /// Per unit (setup, subdivision, evaluator, shader, accumulator), cycles at peak rate.
    pub(crate) units: BTreeMap<&'static str, u64>,
    /// `cycles` ÷ the cycle model's cycles − 1 (negative: the estimate is low), when the
    /// cycle model ran.
    pub(crate) error_vs_cycles: Option<f64>,
}

impl BoundEstimate {
    /// With its error against the cycle model's count.
    pub(crate) fn against(mut self, cycles: u64) -> BoundEstimate {
        self.error_vs_cycles = Some(self.cycles as f64 / cycles.max(1) as f64 - 1.0);
        self
    }
}

/// The estimate from the bit-true functional model's counters `c` of a frame of `pixels`
/// pixels with `objects` objects.
pub(crate) fn bound(c: &Counters, arch: &ArchConfig, pixels: u64, objects: u64) -> BoundEstimate {
    let units = unit_bounds(c, arch, pixels, objects, arch.cycle.pipelines.max(1));
    let (unit, cycles) = units.iter().fold(
        ("setup", 0),
        |b, (k, v)| if *v > b.1 { (*k, *v) } else { b },
    );
    BoundEstimate {
        cycles,
        unit,
        units,
        error_vs_cycles: None,
    }
}

/// Per unit kind, the cycles of work `c` (of `pixels` pixels and `objects` objects) at peak
/// rate, spread evenly over `pipelines` (the setup unit is shared). `vvsim run --sample`
/// uses it per tile, with one pipeline, as the auxiliary variable of its ratio estimator.
pub(crate) fn unit_bounds(
    c: &Counters,
    arch: &ArchConfig,
    pixels: u64,
    objects: u64,
    pipelines: u32,
) -> BTreeMap<&'static str, u64> {
    let u = &arch.cycle.units;
    let p = u64::from(pipelines.max(1));
    let per = |work: u64, rate: u32| work.div_ceil(u64::from(rate.max(1)) * p);
    let mut units = BTreeMap::new();
    units.insert(
        "setup",
        objects * u64::from(u.setup.transform_cycles_per_object + u.setup.cull_cycles_per_object),
    );
    // Every visited node is one expansion or one discard, at least a cycle each.
    let expand = per(c.coeff_updates, u.subdivision.coeff_updates_per_cycle)
        + per(c.centre_evals, u.subdivision.centre_evals_per_cycle);
    units.insert("subdivision", expand.max(c.nodes_visited.div_ceil(p)));
    units.insert("evaluator", per(c.quadric_bounds, u.evaluator.lanes));
    units.insert(
        "shader",
        (c.hits * u64::from(u.shader.cycles_per_hit)).div_ceil(p),
    );
    let items = c.uniform_segments + c.leaf_segments + c.hits;
    units.insert(
        "accumulator",
        items.div_ceil(p) + per(pixels, u.accumulator.resolve_pixels_per_cycle),
    );
    units
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_unit_bound_over_the_pipelines() {
        let mut arch = ArchConfig::baseline();
        let c = Counters {
            nodes_visited: 1000,
            quadric_bounds: 8000,
            coeff_updates: 16000,
            centre_evals: 10,
            hits: 7,
            uniform_segments: 3,
            ..Counters::default()
        };
        let e = bound(&c, &arch, 64, 2);
        let ev = 8000u64.div_ceil(u64::from(arch.cycle.units.evaluator.lanes));
        assert_eq!(e.units["evaluator"], ev);
        assert_eq!(e.cycles, *e.units.values().max().unwrap());
        assert_eq!(e.unit, "evaluator");
        arch.cycle.pipelines = 2;
        let e2 = bound(&c, &arch, 64, 2);
        assert_eq!(e2.units["evaluator"], ev.div_ceil(2));
        assert_eq!(e2.units["setup"], e.units["setup"], "setup is shared");
    }
}
