//! The float golden model: the Voxel-Volumes subdivision algorithm (brief §4) exactly as the
//! hardware runs it, in f64. It is the reference the bit-true model is measured against, and
//! it is measured against the ground truth (`vv-truth`), with which it shares no rendering code.

pub mod golden;
pub mod local;
pub mod screen;

pub use golden::{render, Counters, GoldenConfig, Render, WMode};
pub use local::LocalQuadric;
pub use screen::DoneTree;
