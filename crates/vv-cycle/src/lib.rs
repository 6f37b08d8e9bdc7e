//! The cycle model of the Voxel-Volumes pipeline (in progress).

pub mod cache;
