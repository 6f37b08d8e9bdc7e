//! The hardware units, one file each. They talk only through links (`vv_sim` FIFOs) and read
//! the frame's read-only host setup (`vv_pipeline::functional::Setup`), whose step functions
//! are the same ones the bit-true functional model chains.
//!
//! Every unit declares, once, its ports, its statistics (name, unit, description) and its
//! work-derived bound ([`HwUnit`]); the model's wiring and report are folds over that.

pub mod accumulator;
pub mod evaluator;
pub mod memory;
pub mod setup;
pub mod shader;
pub mod subdivision;
pub mod texture;

use vv_fixed::DatapathRegistry;
use vv_ref::Counters;
use vv_sim::{FifoId, StatDesc, Tick};

/// A unit's links: what it pops from and pushes to.
#[derive(Debug, Clone, Default)]
pub struct Ports {
    pub inputs: Vec<FifoId>,
    pub outputs: Vec<FifoId>,
}

/// The work a unit did and the cycles that work needs at the unit's peak rate: no run can
/// take fewer cycles than `bound_cycles` (asserted in tests for every unit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Bound {
    /// Operations performed, in `unit`.
    pub work: u64,
    /// What `work` counts (coefficient updates, quadric bounds, taps, bytes, ...).
    pub unit: &'static str,
    /// Cycles the work needs at peak rate (the formula in docs/ARCHITECTURES.md).
    pub bound_cycles: u64,
}

/// What every hardware unit declares once.
pub trait HwUnit {
    /// Its statistics, in [`HwUnit::stat_values`] order.
    const STATS: &'static [StatDesc];
    fn stat_values(&self) -> Vec<u64>;
    fn ports(&self) -> Ports;
    fn bound(&self) -> Bound;
    /// Node counters with the functional model's meanings, where the unit does that work.
    fn counters(&self) -> Option<&Counters> {
        None
    }
    /// The unit's own fixed-point event counts.
    fn registry(&self) -> Option<&DatapathRegistry> {
        None
    }
}

/// Folds what a tick did into its outcome. `work`: the datapath did something this cycle
/// (or state changed without a handshake); `in_flight`: it holds work that is not finished;
/// `stalled`: a finished item was refused downstream; `finished`: done for the frame.
pub(crate) fn outcome(work: bool, in_flight: bool, stalled: bool, finished: bool) -> Tick {
    if work {
        Tick::Busy
    } else if in_flight {
        Tick::Occupied
    } else if stalled {
        Tick::StalledOutput
    } else if finished {
        Tick::Idle
    } else {
        Tick::StarvedInput
    }
}

/// A stat descriptor (shorthand for the units' tables).
pub(crate) const fn stat(
    name: &'static str,
    unit: &'static str,
    description: &'static str,
) -> StatDesc {
    StatDesc {
        name,
        unit,
        description,
    }
}

/// Slot-time arithmetic shared by every resource that serves `rate` units of work per cycle
/// (evaluator lanes, a memory bus, a link port): time is counted in slots, `cycle · rate +
/// k`. `start` is the first free slot; returns (slot after the last one used, the cycle of
/// the last slot).
#[inline]
pub(crate) fn serve(free: u64, now: u64, rate: u64, amount: u64) -> (u64, u64) {
    let start = free.max(now.saturating_mul(rate));
    let end = start.saturating_add(amount.max(1));
    (end, (end - 1) / rate)
}

impl<U: HwUnit> HwUnit for Box<U> {
    const STATS: &'static [StatDesc] = U::STATS;
    fn stat_values(&self) -> Vec<u64> {
        (**self).stat_values()
    }
    fn ports(&self) -> Ports {
        (**self).ports()
    }
    fn bound(&self) -> Bound {
        (**self).bound()
    }
    fn counters(&self) -> Option<&Counters> {
        (**self).counters()
    }
    fn registry(&self) -> Option<&DatapathRegistry> {
        (**self).registry()
    }
}
