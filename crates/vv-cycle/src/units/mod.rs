//! The hardware units, one file each. They talk only through links (`vv_sim` FIFOs) and read
//! the frame's read-only host setup (`vv_pipeline::functional::Setup`), whose step functions
//! are the same ones the bit-true functional model chains.

pub mod accumulator;
pub mod evaluator;
pub mod memory;
pub mod setup;
pub mod shader;
pub mod subdivision;
pub mod texture;

use vv_sim::Tick;

/// Folds what a tick did into its outcome: progress wins, then a refused push, then waiting.
pub(crate) fn outcome(progress: bool, stalled: bool, waiting_on_time: bool) -> Tick {
    if progress {
        Tick::Busy
    } else if stalled {
        Tick::StalledOutput
    } else if waiting_on_time {
        Tick::Idle
    } else {
        Tick::StarvedInput
    }
}
