//! Design-space sweeps of vvsim (`vvsim sweep`, `docs/EXPLORATION.md`).
//!
//! - [`file`]: the sweep file (`configs/sweeps/*.ron`): its model, its validation with
//!   located errors (`file:line:col: field: message`) and its expansion into points;
//! - [`id`]: stable, readable point ids;
//! - [`metric`]: report fields by dotted path;
//! - [`pareto`]: the non-dominated points of a table;
//! - [`table`]: `results.csv`, `results.json`, `pareto.csv`;
//! - [`plot`]: SVG and PNG plots (plotters; the PNG text uses an embedded DejaVu font);
//! - [`search`]: the word-length search (narrow each datapath in turn while constraints hold);
//! - [`manifest`]: `DIR/sweep.json`, what a sweep folder was made by, and what changed.
//!
//! Nothing here runs a model: the CLI (`crates/vvsim/src/cmd_sweep.rs`) runs the points.

pub mod file;
pub mod id;
pub mod manifest;
pub mod metric;
pub mod pareto;
pub mod plot;
pub mod search;
pub mod table;

pub use file::{Objective, Point, Sense, Sweep, SweepFile};
