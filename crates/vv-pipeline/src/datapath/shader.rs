//! The shader: Phong for opaque hits. It computes in f64 (the scene's own Phong model) and
//! quantises its output colour into the colour format: shading is not where this design's
//! precision questions are (the hit position comes from the fixed-point depth grid, the
//! colour word is what the accumulator receives), and a fixed-point Phong unit can be dropped
//! in here later without touching its callers.

use super::{accumulator, Units};
use glam::DVec3;
use vv_fixed::EventSink;
use vv_scene::{Material, Scene};

/// Shaded colour (colour words) of an opaque surface point `x` with outward normal `n`.
pub fn shade<S: EventSink>(
    scene: &Scene,
    material: &Material,
    x: DVec3,
    n: DVec3,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    accumulator::colour(scene.shade(material, x, n).to_array(), u, sink)
}
