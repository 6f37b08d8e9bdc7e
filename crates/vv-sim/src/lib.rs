//! The vvsim cycle engine.
//!
//! Hardware models of the image generator (subdivision, evaluator, texture
//! unit, shader, accumulator, ...) will be written as [`Unit`]s that talk only
//! through bounded, latency-carrying FIFOs. This crate owns the clock and
//! nothing else: it knows no rendering. Keeping it separate lets the timing
//! semantics be specified and tested once (see `docs/ENGINE.md`), and lets the
//! rendering crates trust that tick order, tick mode and checkpointing never
//! change a result.
//!
//! Why these choices:
//! * every link has latency ≥ 1 and room freed by a pop is only visible the
//!   next cycle, so the order in which units are ticked inside a cycle cannot
//!   matter;
//! * units report progress, so sleeping units can be skipped (Akita-style
//!   smart ticking) while producing bit-identical results to ticking every
//!   unit every cycle;
//! * all state is plain serde data indexed by `Vec` positions (no hash maps),
//!   so runs are deterministic and a checkpoint is a serialisation.
//!
//! Writing a unit: hold your port ids, do one cycle of work in `tick`, say
//! whether you progressed, and ask for a wake-up when you wait on time.
//!
//! ```
//! use vv_sim::{Ctx, Engine, EngineConfig, FifoId, FifoSpec, Tick, Unit};
//!
//! /// Doubles every item; each takes 3 cycles.
//! struct Doubler { input: FifoId, output: FifoId, held: Option<(u32, u64)> }
//!
//! impl Unit<u32> for Doubler {
//!     fn tick(&mut self, ctx: &mut Ctx<'_, u32>) -> Tick {
//!         if let Some((x, ready)) = self.held {
//!             if ctx.now() < ready {
//!                 ctx.wake_at(ready); // sleep until done, no state change
//!                 return Tick::Idle;
//!             }
//!             if ctx.push(self.output, 2 * x).is_err() {
//!                 return Tick::StalledOutput; // keep the item, retry later
//!             }
//!             self.held = None;
//!             return Tick::Busy;
//!         }
//!         match ctx.pop(self.input) {
//!             Some(x) => { self.held = Some((x, ctx.now() + 3)); Tick::Busy }
//!             None => Tick::StarvedInput,
//!         }
//!     }
//!     fn has_work(&self) -> bool { self.held.is_some() }
//! }
//!
//! /// Feeds 1, 2, 3 and collects results (one unit type per engine: a Box
//! /// or, better for checkpoints, an enum of all units).
//! struct Io { out: FifoId, inp: FifoId, todo: Vec<u32>, got: Vec<u32> }
//!
//! impl Unit<u32> for Io {
//!     fn tick(&mut self, ctx: &mut Ctx<'_, u32>) -> Tick {
//!         let mut busy = false;
//!         if let Some(x) = ctx.pop(self.inp) { self.got.push(x); busy = true; }
//!         if let Some(&x) = self.todo.last() {
//!             if ctx.push(self.out, x).is_ok() { self.todo.pop(); busy = true; }
//!         }
//!         if busy { Tick::Busy } else { Tick::StarvedInput }
//!     }
//!     fn has_work(&self) -> bool { !self.todo.is_empty() }
//! }
//!
//! let mut e: Engine<u32, Box<dyn Unit<u32>>> = Engine::new(EngineConfig::default());
//! let a = e.add_fifo(FifoSpec::new("io->dbl", 2, 1, 1)).unwrap();
//! let b = e.add_fifo(FifoSpec::new("dbl->io", 2, 1, 1)).unwrap();
//! let io = e.add_unit("io", Box::new(Io { out: a, inp: b, todo: vec![3, 2, 1], got: vec![] }), &[b], &[a]).unwrap();
//! e.add_unit("doubler", Box::new(Doubler { input: a, output: b, held: None }), &[a], &[b]).unwrap();
//! let cycles = e.run().unwrap();
//! // Per item: pushed t, popped t+1, pushed back t+4, received t+5; the
//! // doubler takes a new item the cycle after it sends one.
//! assert_eq!(cycles, 14);
//! let s = e.stats();
//! assert!(s.units.iter().all(|u| u.cycles.total() == cycles));
//! # let _ = io;
//! ```

pub mod basic;
mod engine;
mod error;
mod fifo;
pub mod observe;
mod stats;

pub use engine::{Ctx, Engine, EngineConfig, RunStatus, Tick, TickMode, Unit};
pub use error::{ConfigError, DeadlockReport, FifoReport, PortOp, SimError, UnitReport};
pub use fifo::{FifoSpec, PushRefused, RefuseReason};
pub use observe::{Fanout, Interest, Observer, State, StateTracker, Topology};
pub use stats::{
    EngineStats, FifoStats, Sample, Stat, StatDesc, StatValue, UnitCounters, UnitStats,
};

use serde::{Deserialize, Serialize};

/// Typed index of a unit inside one [`Engine`]; returned by
/// [`Engine::add_unit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct UnitId(pub u32);

/// Typed index of a FIFO (link) inside one [`Engine`]; returned by
/// [`Engine::add_fifo`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct FifoId(pub u32);

impl UnitId {
    /// Position of the unit in registration order.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl FifoId {
    /// Position of the FIFO in registration order.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}
