//! Errors are structured data (and serialisable) so a driver can print them,
//! store them next to statistics, or assert on them in tests.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::engine::Tick;

/// Problems in how the model was put together; found before or when the run
/// starts, never by panicking.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error, Serialize)]
pub enum ConfigError {
    /// A link parameter is out of range (capacity, latency and width must be ≥ 1).
    #[error("fifo `{fifo}`: invalid {what} {value} (must be >= 1 and capacity <= 2^20)")]
    InvalidFifo {
        /// FIFO name.
        fifo: String,
        /// Which parameter.
        what: &'static str,
        /// Offending value.
        value: u32,
    },
    /// A FifoId that this engine did not hand out.
    #[error("unit `{unit}`: unknown fifo id {fifo}")]
    UnknownFifo {
        /// Unit name.
        unit: String,
        /// Raw id.
        fifo: u32,
    },
    /// A FIFO got a second writer or reader.
    #[error("fifo `{fifo}` already has a {role} (`{existing}`), cannot attach `{unit}`")]
    PortTaken {
        /// FIFO name.
        fifo: String,
        /// "writer" or "reader".
        role: &'static str,
        /// Unit already attached.
        existing: String,
        /// Unit refused.
        unit: String,
    },
    /// A FIFO without writer or reader when the run starts.
    #[error("fifo `{fifo}` has no {role}")]
    Unconnected {
        /// FIFO name.
        fifo: String,
        /// "writer" or "reader".
        role: &'static str,
    },
    /// Configuration values that make no sense (e.g. `sample_every = 0`).
    #[error("invalid engine configuration: {0}")]
    InvalidConfig(String),
}

/// Which port operation was misused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PortOp {
    /// Push to a FIFO the unit does not write.
    Push,
    /// Peek or pop on a FIFO the unit does not read.
    Pop,
}

/// Why a run stopped abnormally.
#[derive(Debug, Clone, thiserror::Error, Serialize)]
pub enum SimError {
    /// Bad model configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The watchdog fired.
    #[error("{0}")]
    Deadlock(Box<DeadlockReport>),
    /// A unit used a FIFO it is not attached to (a bug in the unit).
    #[error(
        "cycle {cycle}: unit `{unit}` used fifo `{fifo}` for {op:?} without being attached to it"
    )]
    PortMisuse {
        /// Cycle of the misuse.
        cycle: u64,
        /// Unit name.
        unit: String,
        /// FIFO name (or raw id if unknown).
        fifo: String,
        /// Operation.
        op: PortOp,
    },
}

/// State of one unit when the watchdog fired.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnitReport {
    /// Unit name.
    pub name: String,
    /// Outcome of its last tick.
    pub state: Tick,
    /// Whether it reported pending work.
    pub has_work: bool,
    /// Unit-provided detail ([`crate::Unit::describe`]).
    pub detail: String,
}

/// A FIFO that was full or empty when the watchdog fired.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FifoReport {
    /// FIFO name.
    pub name: String,
    /// Items in it.
    pub occupancy: u32,
    /// Capacity.
    pub capacity: u32,
}

impl FifoReport {
    /// Full FIFOs are the usual culprits of a deadlock.
    pub fn is_full(&self) -> bool {
        self.occupancy >= self.capacity
    }
}

/// What the watchdog saw: every unit's state, every full or empty FIFO.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DeadlockReport {
    /// Cycle at which the watchdog fired.
    pub cycle: u64,
    /// First cycle of the progress-free stretch.
    pub stalled_since: u64,
    /// All units, in registration order.
    pub units: Vec<UnitReport>,
    /// FIFOs that are full.
    pub full_fifos: Vec<FifoReport>,
    /// FIFOs that are empty.
    pub empty_fifos: Vec<FifoReport>,
}

impl fmt::Display for DeadlockReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "deadlock: no unit made progress from cycle {} to cycle {} while work remains",
            self.stalled_since, self.cycle
        )?;
        writeln!(f, "units:")?;
        for u in &self.units {
            write!(
                f,
                "  {}: {}{}",
                u.name,
                u.state.label(),
                if u.has_work { " (has work)" } else { "" }
            )?;
            if !u.detail.is_empty() {
                write!(f, " - {}", u.detail)?;
            }
            writeln!(f)?;
        }
        for (label, list) in [("full", &self.full_fifos), ("empty", &self.empty_fifos)] {
            if list.is_empty() {
                continue;
            }
            writeln!(f, "{label} fifos:")?;
            for q in list {
                writeln!(f, "  {} ({}/{})", q.name, q.occupancy, q.capacity)?;
            }
        }
        Ok(())
    }
}
