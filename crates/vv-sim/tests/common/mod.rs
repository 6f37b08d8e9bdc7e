// Shared helpers for the integration tests (included with `mod common;`).
#![allow(dead_code)]

use vv_sim::basic::{BasicUnit, Netlist};
use vv_sim::{EngineConfig, EngineStats, Sample, TickMode};

/// Everything a run produces that must not depend on tick mode or order.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub cycles: u64,
    /// (unit name, received items) for every sink/requester, sorted by name.
    pub outputs: Vec<(String, Vec<(u64, u64)>)>,
    /// (fifo name, pushes, pops, refused, histogram), sorted by name.
    pub fifos: Vec<(String, u64, u64, u64, Vec<u64>)>,
    /// (unit name, busy, stalled, starved, idle), sorted by name.
    pub units: Vec<(String, [u64; 4])>,
    pub stats: EngineStats,
    pub samples: Vec<Sample>,
}

pub fn outcome(
    net: &Netlist,
    mode: TickMode,
    fo: &[usize],
    uo: &[usize],
    sample: Option<u64>,
) -> Outcome {
    let cfg = EngineConfig {
        mode,
        sample_every: sample,
        ..EngineConfig::default()
    };
    let mut e = net.build(cfg, fo, uo).expect("valid netlist");
    let cycles = e.run().expect("run finishes");
    let stats = e.stats();
    assert_eq!(stats.cycles, cycles);
    let mut outputs: Vec<(String, Vec<(u64, u64)>)> = stats
        .units
        .iter()
        .zip(e.units())
        .filter_map(|(s, u): (_, &BasicUnit)| u.received().map(|r| (s.name.clone(), r.to_vec())))
        .collect();
    outputs.sort();
    let mut fifos: Vec<_> = stats
        .fifos
        .iter()
        .map(|f| {
            (
                f.name.clone(),
                f.pushes,
                f.pops,
                f.refused_pushes,
                f.histogram.clone(),
            )
        })
        .collect();
    fifos.sort();
    let mut units: Vec<_> = stats
        .units
        .iter()
        .map(|u| {
            (
                u.name.clone(),
                [
                    u.cycles.busy,
                    u.cycles.stalled_output,
                    u.cycles.starved_input,
                    u.cycles.idle,
                ],
            )
        })
        .collect();
    units.sort();
    // Samples are in registration order; only compare them for identical orders.
    Outcome {
        cycles,
        outputs,
        fifos,
        units,
        stats,
        samples: e.samples().to_vec(),
    }
}

/// Invariants every finished run must satisfy.
pub fn check_invariants(o: &Outcome) {
    for u in &o.stats.units {
        assert_eq!(
            u.cycles.total(),
            o.cycles,
            "unit {} categories must sum to cycles",
            u.name
        );
        if o.stats.mode == TickMode::Naive {
            assert_eq!(u.ticks, o.cycles, "naive ticks every unit every cycle");
            assert_eq!(u.asleep, 0);
        } else {
            assert_eq!(
                u.ticks + u.asleep,
                o.cycles,
                "smart: ticked or asleep, every cycle"
            );
        }
    }
    for f in &o.stats.fifos {
        assert_eq!(
            f.histogram.iter().sum::<u64>(),
            o.cycles,
            "fifo {} histogram",
            f.name
        );
        assert_eq!(
            f.pushes, f.pops,
            "finished run leaves fifo {} empty",
            f.name
        );
        assert!(f.max_occupancy <= f.capacity);
        assert!(f.mean_occupancy <= f.max_occupancy as f64);
    }
}
