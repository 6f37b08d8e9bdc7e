//! Subdivision of the screen cube, front to back, depth first (brief §4).
//!
//! A node is a square of `size` pixels times a depth range [z0, z1) on a grid of 2^depth_bits
//! levels. Above pixel level the node is an octree box; at one pixel wide it becomes the
//! pixel-centre ray (x and y terms dropped), so the image is point-sampled at pixel centres
//! like the ground truth, and only depth keeps halving. Objects fully inside a node are
//! carried without further tests; a node with nothing crossing splits in x and y only, down to
//! pixels, and becomes one uniform segment per pixel however long it is.

use crate::local::LocalQuadric;
use crate::screen::{levels, node_box, screen_objects, w4_at, w4_range, DoneTree, ScreenObject};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use vv_scene::quadric::r_cubed;
use vv_scene::{Frame, Scene};

/// How the w⁴ factor of a perturbation term is handled in screen space (brief §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum WMode {
    /// Bound w over each node: exact and conservative.
    #[default]
    Exact,
    /// One w per perturbation, at its centre: cheaper in hardware, an approximation.
    Centre,
}

/// Algorithm parameters of the golden model (the architecture config supplies them later).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoldenConfig {
    /// Screen depth is subdivided down to 2^depth_bits levels.
    pub depth_bits: u32,
    /// A pixel whose transparency falls below ε is done.
    pub epsilon: f64,
    /// ε early termination (off: only opaque hits end a pixel).
    pub early_termination: bool,
    /// Emit one segment for a node that no surface crosses (off: subdivide to the finest level).
    pub uniform_segments: bool,
    /// Added to the level of detail of every texture read.
    pub lod_bias: f64,
    pub w_mode: WMode,
}

impl Default for GoldenConfig {
    fn default() -> Self {
        GoldenConfig {
            depth_bits: 12,
            epsilon: 1.0 / 256.0,
            early_termination: true,
            uniform_segments: true,
            lod_bias: 0.0,
            w_mode: WMode::Exact,
        }
    }
}

/// Work the golden model did. Every count is a plain number of events.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Nodes taken off the stack (including those then culled).
    pub nodes_visited: u64,
    /// Node×object interval tests: one evaluation of F's range over a node.
    pub tests: u64,
    /// Quadric bounds computed (a free form with k perturbations costs k + 1 per test).
    pub quadric_bounds: u64,
    /// Node×object pairs dropped because the object is outside the node.
    pub objects_dropped: u64,
    /// Nodes culled because every object was outside them.
    pub culled_by_test: u64,
    /// Nodes culled because all their pixels were done (ε feedback or opaque hits).
    pub culled_by_done: u64,
    /// Segments for nodes no surface crosses (any length).
    pub uniform_segments: u64,
    /// Segments at the finest depth level where a translucent surface crosses.
    pub leaf_segments: u64,
    /// Opaque surface hits.
    pub hits: u64,
    /// Pixels ended by ε (transparency below ε without an opaque hit).
    pub early_terminated_pixels: u64,
    /// Child coefficient updates by shifts and adds: ten per quadric of every child made.
    pub coeff_updates: u64,
    /// Free-form evaluations at a leaf node's centre (hit choice and medium weighting).
    pub centre_evals: u64,
}

impl std::ops::AddAssign<&Counters> for Counters {
    /// Sums work done in several places (the cycle model's units and pipelines).
    fn add_assign(&mut self, o: &Counters) {
        self.nodes_visited += o.nodes_visited;
        self.tests += o.tests;
        self.quadric_bounds += o.quadric_bounds;
        self.objects_dropped += o.objects_dropped;
        self.culled_by_test += o.culled_by_test;
        self.culled_by_done += o.culled_by_done;
        self.uniform_segments += o.uniform_segments;
        self.leaf_segments += o.leaf_segments;
        self.hits += o.hits;
        self.early_terminated_pixels += o.early_terminated_pixels;
        self.coeff_updates += o.coeff_updates;
        self.centre_evals += o.centre_evals;
    }
}

pub struct Render {
    pub image: Frame,
    pub counters: Counters,
}

/// Front-to-back accumulation of one segment (eqs. 3.1 and 1): P = 1 − e^(−σ·ΔZ),
/// C += colour·P·T, T *= 1 − P. `sigma` is the extinction per world unit (σ = −ln(1 − Ω)).
pub fn accumulate(t: &mut f64, c: &mut DVec3, colour: DVec3, sigma: f64, len: f64) {
    let p = 1.0 - (-sigma * len).exp();
    *c += colour * (p * *t);
    *t *= 1.0 - p;
}

/// Conservative range of F = q₀ + Σ fᵢ·w⁴·max(qᵢ, 0)³ over a node, from the quadric bounds
/// (R is monotone, so each term's ends follow from its quadric's ends and the sign of fᵢ) and
/// the range `w4(i)` of w⁴ for perturbation i.
pub fn free_form_range(
    q: &[LocalQuadric],
    amplitudes: &[f64],
    w4: impl Fn(usize) -> (f64, f64),
) -> (f64, f64) {
    let (mut lo, mut hi) = q[0].bounds();
    for (i, &amp) in amplitudes.iter().enumerate() {
        let (l, h) = q[i + 1].bounds();
        let (rl, rh) = (r_cubed(l), r_cubed(h));
        let (wl, wh) = w4(i);
        if amp >= 0.0 {
            lo += amp * wl * rl;
            hi += amp * wh * rh;
        } else {
            lo += amp * wh * rh;
            hi += amp * wl * rl;
        }
    }
    (lo, hi)
}

#[derive(Clone)]
struct Entry {
    id: usize,
    inside: bool,
    /// Base then perturbations, in the node's local coordinates (empty when inside).
    q: Vec<LocalQuadric>,
}

struct Node {
    x0: u32,
    y0: u32,
    size: u32,
    z0: u64,
    z1: u64,
    objs: Vec<Entry>,
}

#[derive(Clone, Copy, PartialEq)]
enum Class {
    Outside,
    Inside,
    Crossing,
}

struct Golden<'a> {
    scene: &'a Scene,
    cfg: GoldenConfig,
    objects: Vec<ScreenObject>,
    opaque: Vec<bool>,
    g: glam::DVec4,
    zscale: f64,
    width: u32,
    height: u32,
    t: Vec<f64>,
    c: Vec<DVec3>,
    done: Vec<bool>,
    tree: DoneTree,
    n: Counters,
    /// Centre evaluations (counted through `&self`).
    centre_evals: std::cell::Cell<u64>,
}

/// Renders `scene` with the golden model.
pub fn render(scene: &Scene, cfg: &GoldenConfig) -> Render {
    let cam = &scene.camera;
    let (w, h) = (cam.width, cam.height);
    let levels = levels(w, h);
    let side = 1u32 << levels;
    let objects = screen_objects(scene);
    let n = (w * h) as usize;
    let mut g = Golden {
        scene,
        cfg: *cfg,
        opaque: scene
            .objects
            .iter()
            .map(|o| o.material.is_opaque())
            .collect(),
        objects,
        g: cam.w_row(),
        zscale: 1.0 / (1u64 << cfg.depth_bits) as f64,
        width: w,
        height: h,
        t: vec![1.0; n],
        c: vec![DVec3::ZERO; n],
        done: vec![false; n],
        tree: DoneTree::new(levels, w, h),
        n: Counters::default(),
        centre_evals: std::cell::Cell::new(0),
    };
    let root = g.root(side);
    g.visit(root);
    g.n.centre_evals = g.centre_evals.get();
    let mut image = Frame::new(w, h);
    for i in 0..n {
        let c = g.c[i] + scene.background * g.t[i];
        image.rgb[i] = c.to_array();
    }
    Render {
        image,
        counters: g.n,
    }
}

impl Golden<'_> {
    fn root(&self, side: u32) -> Node {
        let zmax = 1u64 << self.cfg.depth_bits;
        let half = side as f64 / 2.0;
        let (c, h) = (DVec3::new(half, half, 0.5), DVec3::new(half, half, 0.5));
        let objs = self
            .objects
            .iter()
            .enumerate()
            .map(|(id, o)| Entry {
                id,
                inside: false,
                q: o.quadrics
                    .iter()
                    .map(|m| {
                        let l = LocalQuadric::from_screen(m, c, h);
                        if side == 1 {
                            l.centre_ray()
                        } else {
                            l
                        }
                    })
                    .collect(),
            })
            .collect();
        Node {
            x0: 0,
            y0: 0,
            size: side,
            z0: 0,
            z1: zmax,
            objs,
        }
    }

    /// Range of w⁴ over the node (w = 1/g(p), g affine).
    fn w4_range(&self, node: &Node) -> (f64, f64) {
        let (c, h) = self.geometry(node);
        w4_range(self.g, c, h)
    }

    /// Centre and half-extents of a node in screen space (half-extent 0 in x, y on the ray).
    fn geometry(&self, node: &Node) -> (DVec3, DVec3) {
        node_box(node.x0, node.y0, node.size, node.z0, node.z1, self.zscale)
    }

    fn classify(&mut self, e: &Entry, w4: (f64, f64)) -> Class {
        let o = &self.objects[e.id];
        self.n.tests += 1;
        self.n.quadric_bounds += e.q.len() as u64;
        let mode = self.cfg.w_mode;
        let (lo, hi) = free_form_range(&e.q, &o.amplitudes, |i| match mode {
            WMode::Exact => w4,
            WMode::Centre => (o.w4_centre[i], o.w4_centre[i]),
        });
        if lo.is_nan() || hi.is_nan() {
            return Class::Crossing;
        }
        if hi < 0.0 {
            Class::Outside
        } else if lo >= 0.0 {
            Class::Inside
        } else {
            Class::Crossing
        }
    }

    /// F at the node's centre (for the inside-weighting of leaf segments).
    fn centre_value(&self, e: &Entry, node: &Node) -> f64 {
        self.centre_evals.set(self.centre_evals.get() + 1);
        let o = &self.objects[e.id];
        let (c, _) = self.geometry(node);
        let w4c = w4_at(self.g, c);
        let mut f = e.q[0].c;
        for (i, &amp) in o.amplitudes.iter().enumerate() {
            let w4 = match self.cfg.w_mode {
                WMode::Exact => w4c,
                WMode::Centre => o.w4_centre[i],
            };
            f += amp * w4 * r_cubed(e.q[i + 1].c);
        }
        f
    }

    fn pixel(&self, node: &Node) -> usize {
        (node.y0 * self.width + node.x0) as usize
    }

    fn visit(&mut self, mut node: Node) {
        self.n.nodes_visited += 1;
        if self.tree.all_done(node.x0, node.y0, node.size) {
            self.n.culled_by_done += 1;
            return;
        }
        let had_objects = !node.objs.is_empty();
        let w4 = if self.cfg.w_mode == WMode::Exact {
            self.w4_range(&node)
        } else {
            (1.0, 1.0)
        };
        let mut crossing = false;
        let mut kept = Vec::with_capacity(node.objs.len());
        for mut e in std::mem::take(&mut node.objs) {
            if !e.inside {
                match self.classify(&e, w4) {
                    Class::Outside => {
                        self.n.objects_dropped += 1;
                        continue;
                    }
                    Class::Inside => {
                        e.inside = true;
                        e.q.clear();
                    }
                    Class::Crossing => crossing = true,
                }
            }
            kept.push(e);
        }
        node.objs = kept;
        if node.objs.is_empty() {
            if had_objects {
                self.n.culled_by_test += 1;
            }
            return;
        }
        let pixel = node.size == 1;
        let finest = node.z1 - node.z0 == 1;
        let translucent_inside = node.objs.iter().any(|e| e.inside && !self.opaque[e.id]);
        let must_split_z = crossing || (!self.cfg.uniform_segments && translucent_inside);
        if pixel && (finest || !must_split_z) {
            self.leaf(&node, crossing);
            return;
        }
        // Children: (scale, offset) per axis; front z half first, then raster order in xy.
        let zs: &[f64] = if must_split_z && !finest {
            &[-0.5, 0.5]
        } else {
            &[0.0]
        };
        let xys: &[f64] = if pixel { &[0.0] } else { &[-0.5, 0.5] };
        let half_size = if pixel { 1 } else { node.size / 2 };
        for &sz in zs {
            for &sy in xys {
                for &sx in xys {
                    let x0 = node.x0 + if sx > 0.0 { half_size } else { 0 };
                    let y0 = node.y0 + if sy > 0.0 { half_size } else { 0 };
                    if x0 >= self.width || y0 >= self.height {
                        continue;
                    }
                    let (z0, z1) = match sz {
                        s if s < 0.0 => (node.z0, (node.z0 + node.z1) / 2),
                        s if s > 0.0 => ((node.z0 + node.z1) / 2, node.z1),
                        _ => (node.z0, node.z1),
                    };
                    let scale = [
                        if pixel { 1.0 } else { 0.5 },
                        if pixel { 1.0 } else { 0.5 },
                        if sz != 0.0 { 0.5 } else { 1.0 },
                    ];
                    let to_ray = !pixel && half_size == 1;
                    let objs = node
                        .objs
                        .iter()
                        .map(|e| Entry {
                            id: e.id,
                            inside: e.inside,
                            q: e.q
                                .iter()
                                .map(|q| {
                                    let c = q.child(scale, [sx, sy, sz]);
                                    if to_ray {
                                        c.centre_ray()
                                    } else {
                                        c
                                    }
                                })
                                .collect(),
                        })
                        .collect::<Vec<Entry>>();
                    self.n.coeff_updates += 10 * objs.iter().map(|e| e.q.len() as u64).sum::<u64>();
                    self.visit(Node {
                        x0,
                        y0,
                        size: half_size,
                        z0,
                        z1,
                        objs,
                    });
                }
            }
        }
    }

    /// A pixel-level node that is either uniform or at the finest depth level.
    fn leaf(&mut self, node: &Node, crossing: bool) {
        let mut hit: Option<(usize, u64)> = None;
        // An opaque object the node is inside hides everything from z0 on.
        if let Some(e) = node.objs.iter().find(|e| e.inside && self.opaque[e.id]) {
            hit = Some((e.id, node.z0 * 2));
        } else if crossing {
            let cands: Vec<&Entry> = node
                .objs
                .iter()
                .filter(|e| !e.inside && self.opaque[e.id])
                .collect();
            if let Some(e) = cands
                .iter()
                .find(|e| self.centre_value(e, node) >= 0.0)
                .or(cands.first())
            {
                hit = Some((e.id, node.z0 + node.z1));
            }
        }
        // Translucent media present in front of the hit (or over the whole node).
        let media: Vec<usize> = node
            .objs
            .iter()
            .filter(|e| !self.opaque[e.id] && (e.inside || self.centre_value(e, node) >= 0.0))
            .map(|e| e.id)
            .collect();
        // Depths in half-steps of the grid so the node centre is exact.
        let z_end2 = hit.map_or(node.z1 * 2, |(_, z2)| z2);
        if !media.is_empty() && z_end2 > node.z0 * 2 {
            let uniform = !crossing && node.z1 - node.z0 > 1;
            if uniform {
                self.n.uniform_segments += 1;
            } else {
                self.n.leaf_segments += 1;
            }
            self.segment(
                node,
                node.z0 as f64 * self.zscale,
                z_end2 as f64 / 2.0 * self.zscale,
                &media,
            );
        }
        if let Some((id, z2)) = hit {
            self.hit(node, id, z2 as f64 / 2.0 * self.zscale);
        }
    }

    fn segment(&mut self, node: &Node, z0: f64, z1: f64, media: &[usize]) {
        let i = self.pixel(node);
        if self.done[i] {
            return;
        }
        let cam = &self.scene.camera;
        let (sx, sy) = (node.x0 as f64 + 0.5, node.y0 as f64 + 0.5);
        let len = cam.segment_length(sx, sy, z0, z1);
        let mid = (cam.screen_to_world(DVec3::new(sx, sy, z0))
            + cam.screen_to_world(DVec3::new(sx, sy, z1)))
            / 2.0;
        let (mut sigma, mut col) = (0.0, DVec3::ZERO);
        for &id in media {
            let m = &self.scene.objects[id].material;
            let lod = self.scene.lod(m, len, self.cfg.lod_bias);
            let (s, c) = self.scene.medium(m, mid, lod);
            sigma += s;
            col += c * s;
        }
        if sigma <= 0.0 {
            return;
        }
        accumulate(&mut self.t[i], &mut self.c[i], col / sigma, sigma, len);
        if self.cfg.early_termination && self.t[i] < self.cfg.epsilon {
            self.n.early_terminated_pixels += 1;
            self.finish(node);
        }
    }

    fn hit(&mut self, node: &Node, id: usize, sz: f64) {
        let i = self.pixel(node);
        if self.done[i] {
            return;
        }
        self.n.hits += 1;
        let cam = &self.scene.camera;
        let x = cam.screen_to_world(DVec3::new(node.x0 as f64 + 0.5, node.y0 as f64 + 0.5, sz));
        let o = &self.scene.objects[id];
        let n = o.form.normal(x).unwrap_or(-cam.forward);
        let colour = self.scene.shade(&o.material, x, n);
        self.c[i] += colour * self.t[i];
        self.t[i] = 0.0;
        self.finish(node);
    }

    fn finish(&mut self, node: &Node) {
        let i = self.pixel(node);
        if !self.done[i] {
            self.done[i] = true;
            self.tree.mark(node.x0, node.y0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_local() -> impl Strategy<Value = LocalQuadric> {
        (
            prop::array::uniform6(-4.0f64..4.0),
            prop::array::uniform3(-4.0f64..4.0),
            -4.0f64..4.0,
        )
            .prop_map(|(a, b, c)| LocalQuadric { a, b, c })
    }

    proptest! {
        /// The free-form interval test never culls a node holding a surface point: put a zero
        /// of F at a random point of the box and the range must contain 0.
        #[test]
        fn interval_test_keeps_surface(base in arb_local(),
                                       perts in prop::collection::vec((arb_local(), -50.0f64..50.0), 0..4),
                                       u in prop::array::uniform3(-1.0f64..1.0),
                                       w4lo in 0.01f64..2.0, w4span in 0.0f64..2.0, wt in 0.0f64..1.0) {
            let u = glam::DVec3::from(u);
            let w4hi = w4lo + w4span;
            let w4 = w4lo + wt * w4span;
            let mut q = vec![base];
            let mut amps = vec![];
            for (p, a) in &perts {
                q.push(*p);
                amps.push(*a);
            }
            let f = |q: &[LocalQuadric]| q[0].eval(u)
                + amps.iter().enumerate().map(|(i, a)| a * w4 * r_cubed(q[i + 1].eval(u))).sum::<f64>();
            let shift = f(&q);
            q[0].c -= shift;
            prop_assert!(f(&q).abs() < 1e-6 * (1.0 + shift.abs()));
            let (lo, hi) = free_form_range(&q, &amps, |_| (w4lo, w4hi));
            let tol = 1e-6 * (1.0 + shift.abs());
            prop_assert!(lo <= tol && hi >= -tol, "range [{lo}, {hi}] misses the surface");
        }

        /// For a uniform medium, n thin segments accumulate to exactly one thick segment.
        #[test]
        fn thin_segments_equal_one_thick(sigma in 0.0f64..5.0, len in 0.0f64..10.0, n in 1usize..200,
                                         col in prop::array::uniform3(0.0f64..1.0)) {
            let col = DVec3::from(col);
            let (mut t1, mut c1) = (1.0, DVec3::ZERO);
            accumulate(&mut t1, &mut c1, col, sigma, len);
            let (mut tn, mut cn) = (1.0, DVec3::ZERO);
            for _ in 0..n {
                accumulate(&mut tn, &mut cn, col, sigma, len / n as f64);
            }
            prop_assert!((t1 - tn).abs() < 1e-12, "{t1} vs {tn}");
            prop_assert!((c1 - cn).abs().max_element() < 1e-12);
            // And both equal the closed form: C = colour·(1 − T).
            prop_assert!((c1 - col * (1.0 - t1)).abs().max_element() < 1e-12);
        }

        /// T never increases and stays in [0, 1]; C stays within the colours' range.
        #[test]
        fn accumulation_invariants(segs in prop::collection::vec((0.0f64..20.0, 0.0f64..3.0, 0.0f64..1.0), 1..50)) {
            let (mut t, mut c) = (1.0, DVec3::ZERO);
            for (sigma, len, g) in segs {
                let before = t;
                accumulate(&mut t, &mut c, DVec3::splat(g), sigma, len);
                prop_assert!(t <= before && (0.0..=1.0).contains(&t));
                prop_assert!(c.max_element() <= 1.0 - t + 1e-12 && c.min_element() >= 0.0);
            }
        }
    }
}
