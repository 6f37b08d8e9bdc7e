//! Described statistics (gem5 style): every number carries a name, a unit
//! and a description, so plots, reports and later tooling never need a
//! side table to know what a figure means.
//!
//! The per-unit categories are defined so that they are the same in smart and
//! naive ticking (a sleeping unit's skipped cycles are charged to the outcome
//! of the tick that put it to sleep, which is what naive ticking would have
//! observed every one of those cycles). Only `ticks` and `asleep` differ
//! between modes; they exist to show the gain of smart ticking.

use serde::{Deserialize, Serialize};

use crate::engine::TickMode;

/// Name, unit and meaning of one statistic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct StatDesc {
    /// Field name.
    pub name: &'static str,
    /// Unit of measure.
    pub unit: &'static str,
    /// What it counts.
    pub description: &'static str,
}

/// A value of a described statistic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StatValue {
    /// Counter.
    Count(u64),
    /// Ratio or mean.
    Real(f64),
    /// Distribution (histogram buckets).
    Buckets(Vec<u64>),
}

/// One statistic with its full name (`unit.<unit name>.busy`, ...).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stat {
    /// Hierarchical name.
    pub name: String,
    /// Unit of measure.
    pub unit: &'static str,
    /// Meaning.
    pub description: &'static str,
    /// Value.
    pub value: StatValue,
}

/// Cumulative per-unit cycle categories; `busy + stalled_output +
/// starved_input + idle` is the number of cycles simulated so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnitCounters {
    /// Cycles in which the unit's datapath held work (an operation issued or in flight).
    pub busy: u64,
    /// Cycles with a finished item refused downstream and nothing in flight.
    pub stalled_output: u64,
    /// Cycles with nothing to do and nothing in flight, waiting for input.
    pub starved_input: u64,
    /// Cycles after the unit was done for the frame.
    pub idle: u64,
}

impl UnitCounters {
    /// Sum of the four categories.
    pub fn total(&self) -> u64 {
        self.busy + self.stalled_output + self.starved_input + self.idle
    }
}

/// Statistics of one unit.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnitStats {
    /// Unit name.
    pub name: String,
    /// Cycle categories (mode independent).
    pub cycles: UnitCounters,
    /// `tick` calls actually executed (mode dependent).
    pub ticks: u64,
    /// Cycles the unit was not ticked (smart mode only; 0 in naive mode).
    pub asleep: u64,
    /// Items popped from its input links (handshakes in).
    pub items_in: u64,
    /// Items pushed on its output links (handshakes out).
    pub items_out: u64,
}

impl UnitStats {
    /// Descriptions of every per-unit statistic, in [`UnitStats::flatten`] order.
    pub const DESCRIPTORS: [StatDesc; 8] = [
        StatDesc {
            name: "busy",
            unit: "cycles",
            description: "cycles in which the unit's datapath held work (an operation issued this cycle or in flight)",
        },
        StatDesc {
            name: "stalled_output",
            unit: "cycles",
            description: "cycles with a finished item refused by a full downstream link and nothing in flight",
        },
        StatDesc {
            name: "starved_input",
            unit: "cycles",
            description: "cycles with nothing to do and nothing in flight, waiting for an input item",
        },
        StatDesc {
            name: "idle",
            unit: "cycles",
            description: "cycles after the unit was done for the frame",
        },
        StatDesc {
            name: "ticks",
            unit: "ticks",
            description: "tick calls executed (smart ticking skips sleeping units)",
        },
        StatDesc {
            name: "asleep",
            unit: "cycles",
            description: "cycles the unit was skipped by smart ticking",
        },
        StatDesc {
            name: "items_in",
            unit: "items",
            description: "items popped from the unit's input links (handshakes in)",
        },
        StatDesc {
            name: "items_out",
            unit: "items",
            description: "items pushed on the unit's output links (handshakes out)",
        },
    ];

    /// Described statistics of this unit, named `unit.<name>.<field>`.
    pub fn flatten(&self) -> Vec<Stat> {
        let v = [
            self.cycles.busy,
            self.cycles.stalled_output,
            self.cycles.starved_input,
            self.cycles.idle,
            self.ticks,
            self.asleep,
            self.items_in,
            self.items_out,
        ];
        Self::DESCRIPTORS
            .iter()
            .zip(v)
            .map(|(d, v)| Stat {
                name: format!("unit.{}.{}", self.name, d.name),
                unit: d.unit,
                description: d.description,
                value: StatValue::Count(v),
            })
            .collect()
    }
}

/// Statistics of one FIFO. Occupancy is sampled at the end of every cycle
/// (after all units ticked), which is independent of tick order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FifoStats {
    /// FIFO name.
    pub name: String,
    /// Capacity.
    pub capacity: u32,
    /// Latency.
    pub latency: u32,
    /// Width.
    pub width: u32,
    /// Accepted pushes.
    pub pushes: u64,
    /// Words accepted (an item of w words counts w).
    pub words: u64,
    /// Pops.
    pub pops: u64,
    /// Refused push attempts (full or width used up).
    pub refused_pushes: u64,
    /// Largest end-of-cycle occupancy.
    pub max_occupancy: u32,
    /// Mean end-of-cycle occupancy.
    pub mean_occupancy: f64,
    /// `histogram[k]` = cycles that ended with `k` items.
    pub histogram: Vec<u64>,
}

impl FifoStats {
    /// Descriptions of every per-FIFO statistic, in [`FifoStats::flatten`] order.
    pub const DESCRIPTORS: [StatDesc; 11] = [
        StatDesc {
            name: "capacity",
            unit: "words",
            description: "words the FIFO holds at once, in flight plus waiting",
        },
        StatDesc {
            name: "latency",
            unit: "cycles",
            description: "cycles from push to earliest pop",
        },
        StatDesc {
            name: "width",
            unit: "words/cycle",
            description: "words transferred per cycle at each end",
        },
        StatDesc {
            name: "pushes",
            unit: "items",
            description: "accepted pushes",
        },
        StatDesc {
            name: "words",
            unit: "words",
            description: "words accepted",
        },
        StatDesc {
            name: "pops",
            unit: "items",
            description: "items popped by the reader",
        },
        StatDesc {
            name: "refused_pushes",
            unit: "attempts",
            description: "push attempts refused (full or width used up); a stalled sender retrying every cycle counts every cycle",
        },
        StatDesc {
            name: "max_occupancy",
            unit: "words",
            description: "largest occupancy at the end of a cycle",
        },
        StatDesc {
            name: "mean_occupancy",
            unit: "words",
            description: "mean occupancy at the end of a cycle",
        },
        StatDesc {
            name: "histogram",
            unit: "cycles",
            description: "bucket k: cycles that ended with k words in the FIFO",
        },
        StatDesc {
            name: "histogram_total",
            unit: "cycles",
            description: "sum of the histogram (equals the cycle count)",
        },
    ];

    /// Described statistics of this FIFO, named `fifo.<name>.<field>`.
    pub fn flatten(&self) -> Vec<Stat> {
        let v = [
            StatValue::Count(self.capacity.into()),
            StatValue::Count(self.latency.into()),
            StatValue::Count(self.width.into()),
            StatValue::Count(self.pushes),
            StatValue::Count(self.words),
            StatValue::Count(self.pops),
            StatValue::Count(self.refused_pushes),
            StatValue::Count(self.max_occupancy.into()),
            StatValue::Real(self.mean_occupancy),
            StatValue::Buckets(self.histogram.clone()),
            StatValue::Count(self.histogram.iter().sum()),
        ];
        Self::DESCRIPTORS
            .iter()
            .zip(v)
            .map(|(d, v)| Stat {
                name: format!("fifo.{}.{}", self.name, d.name),
                unit: d.unit,
                description: d.description,
                value: v,
            })
            .collect()
    }
}

/// Whole-run statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EngineStats {
    /// Ticking mode used.
    pub mode: TickMode,
    /// Cycles simulated (the cycle count of the run).
    pub cycles: u64,
    /// `tick` calls executed over all units.
    pub unit_ticks: u64,
    /// Per unit, in registration order.
    pub units: Vec<UnitStats>,
    /// Per FIFO, in registration order.
    pub fifos: Vec<FifoStats>,
}

impl EngineStats {
    /// Descriptions of the engine-level statistics.
    pub const DESCRIPTORS: [StatDesc; 2] = [
        StatDesc {
            name: "cycles",
            unit: "cycles",
            description: "cycles simulated",
        },
        StatDesc {
            name: "unit_ticks",
            unit: "ticks",
            description: "tick calls executed over all units",
        },
    ];

    /// Every statistic of the run with name, unit and description.
    pub fn flatten(&self) -> Vec<Stat> {
        let mut out = vec![
            Stat {
                name: "engine.cycles".into(),
                unit: Self::DESCRIPTORS[0].unit,
                description: Self::DESCRIPTORS[0].description,
                value: StatValue::Count(self.cycles),
            },
            Stat {
                name: "engine.unit_ticks".into(),
                unit: Self::DESCRIPTORS[1].unit,
                description: Self::DESCRIPTORS[1].description,
                value: StatValue::Count(self.unit_ticks),
            },
        ];
        for u in &self.units {
            out.extend(u.flatten());
        }
        for f in &self.fifos {
            out.extend(f.flatten());
        }
        out
    }

    /// Statistics of the unit with this name, if any.
    pub fn unit(&self, name: &str) -> Option<&UnitStats> {
        self.units.iter().find(|u| u.name == name)
    }

    /// Statistics of the FIFO with this name, if any.
    pub fn fifo(&self, name: &str) -> Option<&FifoStats> {
        self.fifos.iter().find(|f| f.name == name)
    }
}

/// One point of the sampled time series: the state after `cycle` cycles.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sample {
    /// Cycles completed when the sample was taken.
    pub cycle: u64,
    /// Occupancy of every FIFO (registration order).
    pub fifo_occupancy: Vec<u32>,
    /// Cumulative counters of every unit (registration order).
    pub units: Vec<UnitCounters>,
}
