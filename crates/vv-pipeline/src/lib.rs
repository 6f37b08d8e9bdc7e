//! The Voxel-Volumes pipeline in fixed point.
//!
//! * [`arch`] — the architecture config (`configs/arch/*.ron`): word lengths and LUTs of every
//!   datapath plus the algorithm parameters, validated with located errors.
//! * [`cull`] — setup culling: a conservative world-space test of each object against the
//!   view volume (and, per tile, against a tile's sub-frustum).
//! * [`datapath`] — one module per hardware unit's maths, as pure functions of explicit inputs
//!   and an event sink. The bit-true functional model calls them, and so will the cycle model,
//!   so the two cannot drift.
//! * [`functional`] — the bit-true functional model: the golden model's traversal
//!   (`vv_ref::golden`) executed with those functions.
//! * [`overrides`] — `--set PATH=VALUE`: one field of an architecture replaced by its dotted
//!   serde path, then the whole validated again.

pub mod arch;
pub mod area;
pub mod cull;
pub mod datapath;
pub mod functional;
pub mod overrides;
pub mod stability;
pub mod timing;

pub use arch::{ArchConfig, DatapathConfig, BASELINE_RON, NARROW_RON};
pub use datapath::Units;
pub use functional::{render, render_observed, render_per_tile, Render};
pub use overrides::{Override, OverrideError};
pub use timing::CycleConfig;
