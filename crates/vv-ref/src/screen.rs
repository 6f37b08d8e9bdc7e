//! Screen-space pieces every subdivision model shares (the f64 golden model here, the bit-true
//! model in `vv-pipeline`): the objects' quadrics in screen space, a node's box, the range of
//! w⁴ over it, and the done-tree of the ε feedback. They are host setup and bookkeeping, not
//! datapath arithmetic, so both models use these exact functions.

use glam::{DMat4, DVec3, DVec4};
use vv_scene::Scene;

/// An object's base and perturbation quadrics in screen space.
#[derive(Debug, Clone, PartialEq)]
pub struct ScreenObject {
    /// Base quadric first, then one per perturbation.
    pub quadrics: Vec<DMat4>,
    pub amplitudes: Vec<f64>,
    /// w⁴ at each perturbation's centre (for `WMode::Centre`).
    pub w4_centre: Vec<f64>,
}

/// Every object of the scene in screen space: A_s = C⁻ᵀ A C⁻¹.
pub fn screen_objects(scene: &Scene) -> Vec<ScreenObject> {
    let cam = &scene.camera;
    scene
        .objects
        .iter()
        .map(|o| {
            let mut quadrics = vec![o.form.base.transformed_by_inverse(&cam.c_inv).m];
            let mut amplitudes = Vec::new();
            let mut w4_centre = Vec::new();
            for p in &o.form.perturbations {
                quadrics.push(p.q.transformed_by_inverse(&cam.c_inv).m);
                amplitudes.push(p.amplitude);
                w4_centre.push(cam.world_to_screen(p.centre).1.powi(4));
            }
            ScreenObject {
                quadrics,
                amplitudes,
                w4_centre,
            }
        })
        .collect()
}

/// Quadtree levels for a W×H image: the root covers 2^levels ≥ max(W, H) pixels.
pub fn levels(width: u32, height: u32) -> u32 {
    32 - (width.max(height) - 1).leading_zeros()
}

/// Centre and half-extents in screen space of the node (x0, y0, size) × [z0, z1) on a depth
/// grid of step `zscale`; at one pixel wide the node is its pixel-centre ray (half-extent 0 in
/// x and y).
pub fn node_box(x0: u32, y0: u32, size: u32, z0: u64, z1: u64, zscale: f64) -> (DVec3, DVec3) {
    let s = size as f64 / 2.0;
    let cz = (z0 + z1) as f64 / 2.0 * zscale;
    let hz = (z1 - z0) as f64 / 2.0 * zscale;
    let hxy = if size == 1 { 0.0 } else { s };
    (
        DVec3::new(x0 as f64 + s, y0 as f64 + s, cz),
        DVec3::new(hxy, hxy, hz),
    )
}

/// Range of w⁴ over the box (centre c, half-extents h), where w = 1/g(p) and g (the last row
/// of C⁻¹) is affine; unbounded when g is not positive over the box.
pub fn w4_range(g: DVec4, c: DVec3, h: DVec3) -> (f64, f64) {
    let gc = g.x * c.x + g.y * c.y + g.z * c.z + g.w;
    let spread = g.x.abs() * h.x + g.y.abs() * h.y + g.z.abs() * h.z;
    let (gmin, gmax) = (gc - spread, gc + spread);
    if gmin <= 0.0 {
        return (0.0, f64::INFINITY);
    }
    ((1.0 / gmax).powi(4), (1.0 / gmin).powi(4))
}

/// w⁴ at a screen point.
pub fn w4_at(g: DVec4, c: DVec3) -> f64 {
    (1.0 / (g.x * c.x + g.y * c.y + g.z * c.z + g.w)).powi(4)
}

/// Done counts per quadtree square, so a node whose pixels are all done is culled at once
/// (like a hierarchical z-buffer).
#[derive(Debug, Clone, PartialEq)]
pub struct DoneTree {
    side: u32,
    counts: Vec<Vec<u32>>,
    caps: Vec<Vec<u32>>,
}

impl DoneTree {
    pub fn new(levels: u32, w: u32, h: u32) -> DoneTree {
        let side = 1u32 << levels;
        let mut counts = Vec::new();
        let mut caps = Vec::new();
        for l in 0..=levels {
            let n = (side >> l) as usize;
            let mut cap = vec![0u32; n * n];
            for y in 0..h {
                for x in 0..w {
                    cap[(y >> l) as usize * n + (x >> l) as usize] += 1;
                }
            }
            counts.push(vec![0; n * n]);
            caps.push(cap);
        }
        DoneTree { side, counts, caps }
    }

    /// Records pixel (x, y) as done; call once per pixel.
    pub fn mark(&mut self, x: u32, y: u32) {
        for (l, c) in self.counts.iter_mut().enumerate() {
            let n = (self.side >> l) as usize;
            c[(y >> l) as usize * n + (x >> l) as usize] += 1;
        }
    }

    /// Whether every in-image pixel of the square (x0, y0, size) is done.
    pub fn all_done(&self, x0: u32, y0: u32, size: u32) -> bool {
        let l = size.trailing_zeros() as usize;
        let n = (self.side >> l) as usize;
        let i = (y0 >> l) as usize * n + (x0 >> l) as usize;
        self.caps[l][i] > 0 && self.counts[l][i] == self.caps[l][i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn done_tree_counts_only_pixels_inside_the_image() {
        // A 3×2 image in a 4×4 root.
        let mut t = DoneTree::new(2, 3, 2);
        assert!(!t.all_done(0, 0, 4));
        for (x, y) in [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1)] {
            t.mark(x, y);
        }
        assert!(t.all_done(0, 0, 2) && !t.all_done(2, 0, 2) && !t.all_done(0, 0, 4));
        t.mark(2, 1);
        assert!(t.all_done(2, 0, 2) && t.all_done(0, 0, 4));
        // A square wholly outside the image is never "done" (it has no pixels).
        assert!(!t.all_done(0, 2, 2));
    }

    #[test]
    fn w4_range_brackets_the_corners() {
        let g = DVec4::new(0.01, -0.02, 0.5, 1.0);
        let (c, h) = (DVec3::new(3.0, 4.0, 0.5), DVec3::new(1.0, 2.0, 0.25));
        let (lo, hi) = w4_range(g, c, h);
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    let w4 = w4_at(g, c + h * DVec3::new(sx, sy, sz));
                    assert!(lo <= w4 * (1.0 + 1e-12) && w4 <= hi * (1.0 + 1e-12));
                }
            }
        }
    }
}
