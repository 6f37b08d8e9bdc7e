//! The bit-true functional model: the golden model's traversal (`vv_ref::golden`: same node
//! order, same leaf / uniform / hit rules, same done-tree culling and ε termination, same
//! counters) with every datapath operation done by the `datapath` functions in the arch
//! config's formats. It has no timing; the cycle model must produce the same image.
//!
//! The traversal is written as the steps of the hardware units ([`Setup::test`] for the
//! evaluator, [`Setup::expand`] for the subdivision stage, [`Setup::sample_media`] for the
//! texture unit, [`Setup::shade_hit`] for the shader, [`Setup::accumulate_segment`] and
//! [`Setup::accumulate_hit`] for the accumulator); [`render`] chains them depth first, and the
//! cycle model's units call the very same steps, so the two cannot compute different pixels.
//!
//! Setup runs on the host in f64, as it does in hardware: the screen-space quadrics and their
//! root-node local form, the depth map and the per-pixel 1/cos, the camera's w row and the
//! perturbation amplitudes, each quantised once into its word. Per node everything is fixed
//! point: the range of w⁴ over the node and the factors fᵢ·w⁴ come from the evaluator's w
//! unit (`datapath::w4`), from the node's box as exact integers.

use crate::arch::ArchConfig;
use crate::datapath::accumulator::{self as acc, DepthMap, Pixel};
use crate::datapath::evaluator::{self as ev, Class, FxQuadric, Half};
use crate::datapath::w4::{self, Amp, Factor, W4Range, WRow};
use crate::datapath::{shader, texture, Units};
use glam::DVec3;
use serde::Serialize;
use std::collections::BTreeMap;
use vv_fixed::{DatapathRegistry, DatapathReport, EventSink, FxError};
use vv_ref::screen::{levels, screen_objects, ScreenObject};
pub use vv_ref::DoneTree;
use vv_ref::{Counters, LocalQuadric, WMode};
use vv_scene::{Frame, Scene};

/// A bit-true picture with the work done and where precision ran out.
#[derive(Debug, Clone)]
pub struct Render {
    pub image: Frame,
    pub counters: Counters,
    /// Per-datapath operation, overflow, saturation, wrap and inexact counts.
    pub fixed_point: BTreeMap<String, DatapathReport>,
}

/// The `fixed_point` summary of a report: per datapath counts plus totals.
#[derive(Debug, Clone, Serialize)]
pub struct FixedPointSummary {
    pub overflows: u64,
    pub saturations: u64,
    pub wraps: u64,
    pub datapaths: BTreeMap<String, DatapathReport>,
}

impl Render {
    pub fn summary(&self) -> FixedPointSummary {
        FixedPointSummary::of(&self.fixed_point)
    }
}

impl FixedPointSummary {
    /// Totals over per-datapath counts.
    pub fn of(datapaths: &BTreeMap<String, DatapathReport>) -> FixedPointSummary {
        let (mut o, mut s, mut w) = (0, 0, 0);
        for x in datapaths.values().map(|r| r.counters) {
            o += x.overflows;
            s += x.saturations;
            w += x.wraps;
        }
        FixedPointSummary {
            overflows: o,
            saturations: s,
            wraps: w,
            datapaths: datapaths.clone(),
        }
    }
}

/// An object in a node's mask: known inside (no coefficients), or possibly crossing with its
/// base and perturbation quadrics in the node's local coordinates ([`Node::quadrics`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Entry {
    pub id: usize,
    pub inside: bool,
    /// Found outside by an earlier test but kept in the mask because bound-test culling is
    /// off: its coefficients are still carried and tested, its classes are ignored (outside
    /// a node is outside every part of it).
    pub outside: bool,
    /// Its quadrics in the node's flat list: the first one's index and how many (0 once
    /// known inside).
    start: u32,
    len: u32,
}

impl Entry {
    /// Quadrics carried for this object (1 + perturbations; 0 once known inside).
    #[inline]
    pub fn quadric_count(&self) -> usize {
        self.len as usize
    }

    #[inline]
    fn range(&self) -> std::ops::Range<usize> {
        self.start as usize..(self.start + self.len) as usize
    }
}

/// A node: a square of `size` pixels at (x0, y0) times depths [z0, z1) of the depth grid,
/// with its object mask `objs` and the objects' quadrics in one flat list (two buffers per
/// node whatever its objects, reused through a [`NodePool`]: no allocation per node).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Node {
    pub x0: u32,
    pub y0: u32,
    pub size: u32,
    pub z0: u64,
    pub z1: u64,
    pub objs: Vec<Entry>,
    /// Every entry's quadrics, at its `start..start + len` (an entry found inside leaves
    /// its quadrics unused here until the node is recycled).
    quads: Vec<FxQuadric>,
}

/// Nodes are equal when their boxes and masks are, each object with the same quadrics
/// (wherever they sit in the flat list).
impl PartialEq for Node {
    fn eq(&self, o: &Node) -> bool {
        (self.x0, self.y0, self.size, self.z0, self.z1) == (o.x0, o.y0, o.size, o.z0, o.z1)
            && self.objs.len() == o.objs.len()
            && self.objs.iter().zip(&o.objs).all(|(a, b)| {
                (a.id, a.inside, a.outside) == (b.id, b.inside, b.outside)
                    && self.quadrics(a) == o.quadrics(b)
            })
    }
}

impl Node {
    /// An empty node (no objects) at the given box.
    #[inline]
    pub fn new(x0: u32, y0: u32, size: u32, z0: u64, z1: u64) -> Node {
        Node {
            x0,
            y0,
            size,
            z0,
            z1,
            ..Node::default()
        }
    }

    /// Appends object `id` to the mask with its quadrics `q`.
    #[inline]
    pub fn push_object(&mut self, id: usize, inside: bool, outside: bool, q: &[FxQuadric]) {
        let start = self.quads.len() as u32;
        self.quads.extend_from_slice(q);
        self.objs.push(Entry {
            id,
            inside,
            outside,
            start,
            len: q.len() as u32,
        });
    }

    /// The quadrics the node carries for its entry `e`.
    #[inline]
    pub fn quadrics(&self, e: &Entry) -> &[FxQuadric] {
        &self.quads[e.range()]
    }

    /// Makes this node a copy of `o`, reusing its buffers.
    pub fn copy_from(&mut self, o: &Node) {
        (self.x0, self.y0, self.size, self.z0, self.z1) = (o.x0, o.y0, o.size, o.z0, o.z1);
        self.objs.clear();
        self.objs.extend_from_slice(&o.objs);
        self.quads.clear();
        self.quads.extend_from_slice(&o.quads);
    }

    /// Whether the evaluator has anything to test (some object not known inside).
    #[inline]
    pub fn needs_test(&self) -> bool {
        self.objs.iter().any(|e| !e.inside)
    }

    /// Words of the node on a link or in the node stack: a 4-word header (square, depth
    /// range, tag), one word per object of the mask, ten per quadric carried (A, b, c).
    #[inline]
    pub fn words(&self) -> u32 {
        let q: usize = self.objs.iter().map(Entry::quadric_count).sum();
        (4 + self.objs.len() + 10 * q).min(u32::MAX as usize) as u32
    }

    /// Quadric bounds one test of this node costs (the evaluator's work).
    #[inline]
    pub fn test_cost(&self) -> u64 {
        self.objs
            .iter()
            .filter(|e| !e.inside)
            .map(|e| e.len as u64)
            .sum()
    }
}

/// Spare nodes whose buffers are reused: a model takes its children from here and gives
/// back every node it is done with, so after setup no node allocates (the node stack is a
/// fixed memory in the hardware too). [`Setup::node_pool`] preallocates one sized for the
/// frame; an empty pool works too, allocating until it has seen the most nodes alive.
#[derive(Debug, Default)]
pub struct NodePool {
    free: Vec<Node>,
    /// Scratch of an expansion: the children's shared A' of each quadric of the node
    /// (`evaluator::shared_a`), kept here so that it is allocated once.
    shared: Vec<ev::SharedA>,
}

impl NodePool {
    /// A node with no objects (its buffers from an earlier node when there is one).
    #[inline]
    pub fn take(&mut self) -> Node {
        self.free.pop().unwrap_or_default()
    }

    /// Gives `n`'s buffers back for a later [`NodePool::take`].
    #[inline]
    pub fn give(&mut self, mut n: Node) {
        n.objs.clear();
        n.quads.clear();
        self.free.push(n);
    }

    /// Nodes waiting to be reused.
    #[inline]
    pub fn spare(&self) -> usize {
        self.free.len()
    }
}

/// The objects of a segment as a mask, bit i for object i (a scene has at most
/// [`vv_scene::MAX_OBJECTS`] = 64 objects): the hardware's object mask, and no allocation
/// per segment. Listed in ascending id order, the order of a node's mask.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Media(u64);

const _: () = assert!(vv_scene::MAX_OBJECTS <= 64, "Media is a 64-bit mask");

impl Media {
    /// The mask of `ids` (each below 64).
    pub fn of(ids: &[usize]) -> Media {
        let mut m = Media::default();
        for &i in ids {
            m.insert(i);
        }
        m
    }

    /// Adds object `id` (below 64).
    #[inline]
    pub fn insert(&mut self, id: usize) {
        assert!(id < 64, "object {id} beyond the object mask");
        self.0 |= 1 << id;
    }

    #[inline]
    pub fn contains(&self, id: usize) -> bool {
        id < 64 && self.0 >> id & 1 == 1
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.0.count_ones() as usize
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }

    /// The object ids, ascending.
    #[inline]
    pub fn iter(&self) -> impl Iterator<Item = usize> {
        let mut m = self.0;
        std::iter::from_fn(move || {
            (m != 0).then(|| {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                i
            })
        })
    }
}

/// As the list of object ids.
impl Serialize for Media {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

/// Work for one pixel that leaves the subdivision stage, in depth order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Leaf {
    /// Media `media` between half-step depths z2a and z2b.
    Segment {
        pixel: usize,
        x: u32,
        y: u32,
        z2a: u64,
        z2b: u64,
        media: Media,
    },
    /// An opaque hit of object `id` at half-step depth z2.
    Hit {
        pixel: usize,
        x: u32,
        y: u32,
        id: usize,
        z2: u64,
    },
}

impl Leaf {
    #[inline]
    pub fn pixel(&self) -> usize {
        match *self {
            Leaf::Segment { pixel, .. } | Leaf::Hit { pixel, .. } => pixel,
        }
    }

    #[inline]
    pub fn xy(&self) -> (u32, u32) {
        match *self {
            Leaf::Segment { x, y, .. } | Leaf::Hit { x, y, .. } => (x, y),
        }
    }
}

/// A segment's medium after the texture unit, as raw words: its length (depth word), the
/// extinction σ₂ = Σσ/ln 2 of its media (sigma word) and their density-weighted colour
/// (colour words).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Medium {
    pub len: i128,
    pub sigma2: i128,
    pub colour: [i128; 3],
}

/// The fields of a quadric on a link (`FxQuadric`, raw words), for the test that no link
/// carries a float (`vv-cycle/src/msg.rs`): destructured without `..`, so a new field of
/// `FxQuadric` does not compile until it is listed here.
impl Serialize for FxQuadric {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let FxQuadric { a, b, c, exp, err } = self;
        let mut st = s.serialize_struct("FxQuadric", 5)?;
        st.serialize_field("a", a)?;
        st.serialize_field("b", b)?;
        st.serialize_field("c", c)?;
        st.serialize_field("exp", exp)?;
        st.serialize_field("err", err)?;
        st.end()
    }
}

/// What the evaluator said about a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Tested {
    /// Every object is outside: the node is culled.
    Empty,
    /// Objects remain; `crossing` when a surface may cross the node.
    Kept { crossing: bool },
}

/// Everything the host prepares for a frame, read-only while the frame renders: screen-space
/// objects, the depth map, per-pixel 1/cos, ε and background words, and the datapath units.
pub struct Setup<'a> {
    pub scene: &'a Scene,
    pub arch: ArchConfig,
    pub u: Units,
    objects: Vec<ScreenObject>,
    opaque: Vec<bool>,
    /// The camera's w row in root-local words (the w unit's constants).
    wrow: WRow,
    /// Per object, per perturbation: |fᵢ| rounded down and up (`pert_factor` words).
    amps: Vec<Vec<Amp>>,
    /// Per object, per perturbation: fᵢ·w⁴ at the perturbation's centre (`WMode::Centre`).
    centre_factors: Vec<Vec<(Factor, Factor)>>,
    pub width: u32,
    pub height: u32,
    /// Quadtree levels: the root covers 2^levels pixels.
    pub levels: u32,
    map: DepthMap,
    eps: i128,
    inv_cos: Vec<i128>,
    bg: [i128; 3],
    /// Per texture: its address constants.
    tex: Vec<texture::TexSetup>,
    /// Per texture: its texel words (the texture memory, quantised once).
    texels: Vec<texture::TexelWords>,
    /// Per object: its medium's constants (None for opaque objects).
    media: Vec<Option<texture::MediumConst>>,
    /// The shader's frame constants and per-object constants.
    shade: shader::ShadeConst,
    shade_obj: Vec<shader::ObjShade>,
    /// Per object: dropped by the setup unit's view-volume test.
    culled: Vec<bool>,
    /// The registered datapaths with the events of setup itself: a model that counts its
    /// own events starts from a clone of it (the cycle model gives one to each unit).
    pub registry: DatapathRegistry,
}

impl<'a> Setup<'a> {
    /// Host setup; datapath events of setup (quantising the depth map, 1/cos, background) go
    /// to `reg`, in which the datapaths are registered.
    pub fn new(
        scene: &'a Scene,
        arch: &ArchConfig,
        reg: &mut DatapathRegistry,
    ) -> Result<Setup<'a>, FxError> {
        let cam = &scene.camera;
        let (w, h) = (cam.width, cam.height);
        let levels = levels(w, h);
        let objects = screen_objects(scene);
        let u = Units::new(&arch.datapath, reg)?;
        let map = acc::depth_map(cam, &u, reg);
        let mut inv_cos = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                inv_cos.push(acc::inv_cos(cam, x as f64 + 0.5, y as f64 + 0.5, &u, reg));
            }
        }
        let cfg = arch.algorithm;
        let eps = acc::epsilon_raw(cfg.epsilon, &u);
        let bg = acc::colour(scene.background.to_array(), &u, reg);
        let tex = scene
            .textures
            .iter()
            .map(|t| texture::setup(t, cam, cfg.lod_bias, &u, reg))
            .collect();
        let texels = scene
            .textures
            .iter()
            .map(|t| texture::texel_words(t, &u))
            .collect();
        let media = scene
            .objects
            .iter()
            .map(|o| texture::medium_const(&o.material, &u, reg))
            .collect();
        let wrow = w4::w_row(cam.w_row(), levels, &u, reg);
        let amps = objects
            .iter()
            .map(|o| {
                o.amplitudes
                    .iter()
                    .map(|&a| w4::amplitude(a, &u, reg))
                    .collect()
            })
            .collect();
        let centre_factors = if cfg.w_mode == WMode::Centre {
            objects
                .iter()
                .map(|o| {
                    o.amplitudes
                        .iter()
                        .zip(&o.w4_centre)
                        .map(|(&a, &w)| w4::factors_of_f64(a * w, a * w, &u))
                        .collect()
                })
                .collect()
        } else {
            Vec::new()
        };
        let shade = shader::frame_const(scene, levels, &u, reg);
        let shade_obj = scene
            .objects
            .iter()
            .zip(&objects)
            .map(|(o, so)| shader::object_const(scene, o, so, levels, &u, reg))
            .collect();
        Ok(Setup {
            scene,
            arch: arch.clone(),
            opaque: scene
                .objects
                .iter()
                .map(|o| o.material.is_opaque())
                .collect(),
            objects,
            wrow,
            amps,
            centre_factors,
            width: w,
            height: h,
            levels,
            map,
            eps,
            inv_cos,
            bg,
            tex,
            texels,
            media,
            shade,
            shade_obj,
            culled: if arch.cycle.skips.setup_culling {
                crate::cull::view_culled(scene)
            } else {
                vec![false; scene.objects.len()]
            },
            registry: reg.clone(),
            u,
        })
    }

    #[inline]
    pub fn pixels(&self) -> usize {
        (self.width * self.height) as usize
    }

    /// A fresh accumulator pixel (T = 1, C = 0).
    pub fn pixel_state(&self) -> Pixel {
        Pixel::new(&self.u)
    }

    /// Objects the setup unit's view-volume test drops (all false when setup culling is off).
    #[inline]
    pub fn setup_culled(&self) -> &[bool] {
        &self.culled
    }

    /// The root node: the whole screen cube, every object not culled at setup possibly
    /// crossing.
    pub fn root<S: EventSink>(&self, sink: &mut S) -> Node {
        let side = 1u32 << self.levels;
        let zmax = 1u64 << self.arch.algorithm.depth_bits;
        let half = side as f64 / 2.0;
        let (c, h) = (DVec3::new(half, half, 0.5), DVec3::new(half, half, 0.5));
        let mut node = Node::new(0, 0, side, 0, zmax);
        let mut q = Vec::new();
        for id in (0..self.objects.len()).filter(|&id| !self.culled[id]) {
            q.clear();
            for m in &self.objects[id].quadrics {
                let l = LocalQuadric::from_screen(m, c, h);
                let fx = ev::quantise(&l, &self.u, sink);
                q.push(if side == 1 { ev::centre_ray(&fx) } else { fx });
            }
            node.push_object(id, false, false, &q);
        }
        node
    }

    /// A pool of `nodes` nodes, each with room for every object of the root and its
    /// quadrics (no node below the root carries more), so that a traversal keeping at most
    /// that many nodes alive never allocates one. Fewer are preallocated when that would
    /// take more than 16 MiB (the rest allocate once, on first use).
    pub fn node_pool(&self, nodes: usize) -> NodePool {
        let live: Vec<usize> = (0..self.objects.len())
            .filter(|&id| !self.culled[id])
            .collect();
        let quads: usize = live.iter().map(|&id| self.objects[id].quadrics.len()).sum();
        let bytes = live.len() * std::mem::size_of::<Entry>()
            + quads * std::mem::size_of::<FxQuadric>()
            + std::mem::size_of::<Node>();
        let n = nodes.min((16 << 20) / bytes.max(1)).max(1);
        let mut pool = NodePool {
            free: Vec::with_capacity(nodes),
            shared: Vec::with_capacity(quads),
        };
        for _ in 0..n {
            pool.free.push(Node {
                objs: Vec::with_capacity(live.len()),
                quads: Vec::with_capacity(quads),
                ..Node::default()
            });
        }
        pool
    }

    /// The most nodes a depth-first traversal keeps waiting at once: at most 7 siblings
    /// per level of a path from the root (xy levels and depth levels, each split at most
    /// 8 ways), plus one expansion's 8 children.
    pub fn max_pending_nodes(&self) -> usize {
        let depth = (self.levels + self.arch.algorithm.depth_bits + 1) as usize;
        7 * depth + 8 + 1
    }

    /// The w unit: the range of w⁴ over the node's box (`centre`: at its centre point only,
    /// not widened: a value, not a bound).
    fn w4_range<S: EventSink>(&self, node: &Node, centre: bool, sink: &mut S) -> W4Range {
        let b = w4::local_box(
            node.x0,
            node.y0,
            node.size,
            node.z0,
            node.z1,
            self.levels,
            self.arch.algorithm.depth_bits,
        );
        if centre {
            w4::w4_range(&self.wrow, &w4::centre_of(&b), false, &self.u, sink)
        } else {
            w4::w4_range(&self.wrow, &b, true, &self.u, sink)
        }
    }

    /// The factors fᵢ·w⁴ of object `id` over a node with w⁴ in `w4` (None: `WMode::Centre`,
    /// the constants at each perturbation's centre), into `out`; returns how many.
    #[inline(always)]
    fn factors<S: EventSink>(
        &self,
        id: usize,
        w4: Option<&W4Range>,
        sink: &mut S,
        out: &mut [(Factor, Factor)],
    ) -> usize {
        let amps = &self.amps[id];
        for (i, a) in amps.iter().enumerate() {
            out[i] = match w4 {
                Some(w) => w4::factor_range(a, w, &self.u, sink),
                None => self.centre_factors[id][i],
            };
        }
        amps.len()
    }

    #[allow(clippy::too_many_arguments)]
    fn classify<S: EventSink>(
        &self,
        e: &Entry,
        q: &[FxQuadric],
        w4: Option<&W4Range>,
        widen: bool,
        sink: &mut S,
        n: &mut Counters,
    ) -> Class {
        n.tests += 1;
        n.quadric_bounds += q.len() as u64;
        // On the stack: this runs once per node×object test, so the usual few perturbations
        // take a short array (clearing the longest one cost more than filling it).
        const FEW: usize = 4;
        let (lo, hi) = if self.amps[e.id].len() <= FEW {
            let mut factors = [(Factor::ZERO, Factor::ZERO); FEW];
            let k = self.factors(e.id, w4, sink, &mut factors);
            ev::free_form_range_widened(q, &factors[..k], widen, &self.u, sink)
        } else {
            let mut factors = [(Factor::ZERO, Factor::ZERO); vv_scene::MAX_PERTURBATIONS];
            let k = self.factors(e.id, w4, sink, &mut factors);
            ev::free_form_range_widened(q, &factors[..k], widen, &self.u, sink)
        };
        ev::classify(lo, hi)
    }

    fn centre_value<S: EventSink>(&self, e: &Entry, node: &Node, sink: &mut S) -> i128 {
        let w4 = (self.arch.algorithm.w_mode == WMode::Exact && !self.amps[e.id].is_empty())
            .then(|| self.w4_range(node, true, sink));
        let mut factors = [(Factor::ZERO, Factor::ZERO); vv_scene::MAX_PERTURBATIONS];
        let k = self.factors(e.id, w4.as_ref(), sink, &mut factors);
        let mut lo = [Factor::ZERO; vv_scene::MAX_PERTURBATIONS];
        for i in 0..k {
            lo[i] = factors[i].0;
        }
        ev::free_form_centre(node.quadrics(e), &lo[..k], &self.u, sink)
    }

    /// The evaluator's step: the interval test of every object not known inside; outside
    /// objects leave the mask, inside ones lose their coefficients.
    pub fn test<S: EventSink>(&self, node: &mut Node, sink: &mut S, n: &mut Counters) -> Tested {
        let had_objects = !node.objs.is_empty();
        // The w unit runs once per node, when an object to test has perturbations.
        let w4 = (self.arch.algorithm.w_mode == WMode::Exact
            && node
                .objs
                .iter()
                .any(|e| !e.inside && !self.amps[e.id].is_empty()))
        .then(|| self.w4_range(node, false, sink));
        let mut crossing = false;
        let culling = self.arch.cycle.skips.bound_test_culling;
        // The final decision (a pixel ray's finest depth cell: nothing is subdivided after
        // it, so no surface can be lost below it) takes the nominal range, the others the
        // range widened by the error register (docs/FIXED_POINT.md, "The final decision").
        let widen = !(self.arch.datapath.nominal_final && node.size == 1 && node.z1 - node.z0 == 1);
        let mut live = 0;
        let Node { objs, quads, .. } = node;
        objs.retain_mut(|e| {
            if e.inside {
                live += 1;
                return true;
            }
            let class = self.classify(e, &quads[e.range()], w4.as_ref(), widen, sink, n);
            if e.outside {
                // Tested again (the cost of not culling); still outside.
                return true;
            }
            live += 1;
            match class {
                Class::Outside if culling => {
                    n.objects_dropped += 1;
                    false
                }
                Class::Outside => {
                    n.objects_dropped += 1;
                    e.outside = true;
                    live -= 1;
                    true
                }
                Class::Inside => {
                    e.inside = true;
                    e.len = 0;
                    true
                }
                Class::Crossing => {
                    crossing = true;
                    true
                }
            }
        });
        if live == 0 {
            if had_objects {
                n.culled_by_test += 1;
            }
            return Tested::Empty;
        }
        Tested::Kept { crossing }
    }

    /// The subdivision stage's step for a tested, non-empty node: either its leaf work (at
    /// most a segment then a hit, for one pixel) or its children in front-to-back order,
    /// appended to `leaves` or `children`. Children outside the image are not made;
    /// `keep(x0, y0, size)` can refuse others (a pipeline keeps only its own tiles).
    /// [`Setup::expand_pooled`] without reusing nodes.
    #[allow(clippy::too_many_arguments)]
    pub fn expand<S: EventSink>(
        &self,
        node: Node,
        crossing: bool,
        keep: impl Fn(u32, u32, u32) -> bool,
        sink: &mut S,
        n: &mut Counters,
        children: &mut Vec<Node>,
        leaves: &mut Vec<Leaf>,
    ) {
        let mut pool = NodePool::default();
        self.expand_pooled(node, crossing, keep, sink, n, &mut pool, children, leaves);
    }

    /// [`Setup::expand`] taking the children from `pool` and giving `node` back to it.
    #[allow(clippy::too_many_arguments)]
    pub fn expand_pooled<S: EventSink>(
        &self,
        node: Node,
        crossing: bool,
        keep: impl Fn(u32, u32, u32) -> bool,
        sink: &mut S,
        n: &mut Counters,
        pool: &mut NodePool,
        children: &mut Vec<Node>,
        leaves: &mut Vec<Leaf>,
    ) {
        self.expand_into(&node, crossing, keep, sink, n, pool, children, leaves);
        pool.give(node);
    }

    #[allow(clippy::too_many_arguments)]
    fn expand_into<S: EventSink>(
        &self,
        node: &Node,
        crossing: bool,
        keep: impl Fn(u32, u32, u32) -> bool,
        sink: &mut S,
        n: &mut Counters,
        pool: &mut NodePool,
        children: &mut Vec<Node>,
        leaves: &mut Vec<Leaf>,
    ) {
        let cfg = self.arch.algorithm;
        let pixel = node.size == 1;
        let finest = node.z1 - node.z0 == 1;
        let translucent_inside = node.objs.iter().any(|e| e.inside && !self.opaque[e.id]);
        if !node.objs.iter().any(|e| !e.outside) {
            // Bound-test culling off and every object outside: split in x and y down to
            // pixels, carrying and testing the objects, producing nothing.
            if pixel {
                return;
            }
        }
        let must_split_z = crossing || (!cfg.uniform_segments && translucent_inside);
        if pixel && (finest || !must_split_z) {
            self.leaf(node, crossing, sink, n, leaves);
            return;
        }
        let zs: &[Half] = if must_split_z && !finest {
            &[Half::Lower, Half::Upper]
        } else {
            &[Half::Keep]
        };
        let xys: &[Half] = if pixel {
            &[Half::Keep]
        } else {
            &[Half::Lower, Half::Upper]
        };
        let half_size = if pixel { 1 } else { node.size / 2 };
        // A' = SAS is the same for every child (the halved axes are): rounded once per
        // quadric here, counted by each child as `ev::child` would.
        let halved = [!pixel, !pixel, zs[0] != Half::Keep];
        let mut shared = std::mem::take(&mut pool.shared);
        shared.clear();
        // A counting sink takes the children's coefficient words as one tally (the shared
        // A' words in its range once): `ev::child_tallied`.
        let mut tally = vv_fixed::Tally::default();
        // A pixel node's quadrics are its ray's (`centre_ray`), split in z only: a counting
        // sink takes the ray's three-word update (`ev::ray_child_tallied`), without A'.
        let rays = pixel && S::TALLIES;
        if !rays {
            for e in &node.objs {
                shared.extend(
                    node.quadrics(e)
                        .iter()
                        .map(|q| ev::shared_a(q, halved, &self.u)),
                );
            }
        }
        for &sz in zs {
            for &sy in xys {
                for &sx in xys {
                    let x0 = node.x0 + if sx == Half::Upper { half_size } else { 0 };
                    let y0 = node.y0 + if sy == Half::Upper { half_size } else { 0 };
                    if x0 >= self.width || y0 >= self.height || !keep(x0, y0, half_size) {
                        continue;
                    }
                    let (z0, z1) = match sz {
                        Half::Lower => (node.z0, (node.z0 + node.z1) / 2),
                        Half::Upper => ((node.z0 + node.z1) / 2, node.z1),
                        Half::Keep => (node.z0, node.z1),
                    };
                    let to_ray = !pixel && half_size == 1;
                    let mut child = pool.take();
                    (child.x0, child.y0, child.size, child.z0, child.z1) =
                        (x0, y0, half_size, z0, z1);
                    let mut k = 0;
                    for e in &node.objs {
                        let q = node.quadrics(e);
                        n.coeff_updates += 10 * q.len() as u64;
                        let start = child.quads.len() as u32;
                        for fq in q {
                            let h = [sx, sy, sz];
                            let c = if rays {
                                ev::ray_child_tallied(fq, sz, &self.u, sink, &mut tally)
                            } else if S::TALLIES {
                                ev::child_tallied(fq, &mut shared[k], h, &self.u, sink, &mut tally)
                            } else {
                                ev::child_shared(fq, &shared[k], h, &self.u, sink)
                            };
                            k += 1;
                            child
                                .quads
                                .push(if to_ray { ev::centre_ray(&c) } else { c });
                        }
                        child.objs.push(Entry { start, ..*e });
                    }
                    children.push(child);
                }
            }
        }
        if S::TALLIES {
            for s in &shared {
                ev::record_shared_range(s, &mut tally);
            }
            sink.record_tally(self.u.coeff.id, &tally, self.u.coeff.fmt.overflow);
        }
        pool.shared = shared;
    }

    fn leaf<S: EventSink>(
        &self,
        node: &Node,
        crossing: bool,
        sink: &mut S,
        n: &mut Counters,
        leaves: &mut Vec<Leaf>,
    ) {
        let mut hit: Option<(usize, u64)> = None;
        if let Some(e) = node.objs.iter().find(|e| e.inside && self.opaque[e.id]) {
            hit = Some((e.id, node.z0 * 2));
        } else if crossing {
            let mut first = None;
            let mut chosen = None;
            for e in node
                .objs
                .iter()
                .filter(|e| !e.inside && !e.outside && self.opaque[e.id])
            {
                first.get_or_insert(e.id);
                n.centre_evals += 1;
                if self.centre_value(e, node, sink) >= 0 {
                    chosen = Some(e.id);
                    break;
                }
            }
            if let Some(id) = chosen.or(first) {
                hit = Some((id, node.z0 + node.z1));
            }
        }
        let mut media = Media::default();
        for e in &node.objs {
            if self.opaque[e.id] || e.outside {
                continue;
            }
            if !e.inside {
                n.centre_evals += 1;
            }
            if e.inside || self.centre_value(e, node, sink) >= 0 {
                media.insert(e.id);
            }
        }
        let pixel = (node.y0 * self.width + node.x0) as usize;
        let z_end2 = hit.map_or(node.z1 * 2, |(_, z2)| z2);
        if !media.is_empty() && z_end2 > node.z0 * 2 {
            let uniform = !crossing && node.z1 - node.z0 > 1;
            if uniform {
                n.uniform_segments += 1;
            } else {
                n.leaf_segments += 1;
            }
            leaves.push(Leaf::Segment {
                pixel,
                x: node.x0,
                y: node.y0,
                z2a: node.z0 * 2,
                z2b: z_end2,
                media,
            });
        }
        if let Some((id, z2)) = hit {
            leaves.push(Leaf::Hit {
                pixel,
                x: node.x0,
                y: node.y0,
                id,
                z2,
            });
        }
    }

    /// Whether media `media` of a segment are textured (the texture unit's work), and which
    /// textures they read.
    pub fn textures_of(&self, media: Media) -> impl Iterator<Item = usize> + '_ {
        let objs = &self.scene.objects;
        media.iter().filter_map(move |id| match objs[id].material {
            vv_scene::Material::Translucent { texture, .. } => texture,
            _ => None,
        })
    }

    /// Eye depths of a segment's ends and its world length (depth words).
    fn segment_depths<S: EventSink>(
        &self,
        pixel: usize,
        z2a: u64,
        z2b: u64,
        sink: &mut S,
    ) -> (i128, i128) {
        let bits = self.arch.algorithm.depth_bits;
        // The segment's thirteen depth words, counted together (`datapath::Batch`).
        let (u, mut n) = (&self.u, crate::datapath::Batch::new(&self.u.depth));
        let d0 = acc::eye_depth_in(&self.map, z2a, bits, u, &mut n, sink);
        let d1 = acc::eye_depth_in(&self.map, z2b, bits, u, &mut n, sink);
        let len = acc::segment_length_in(d0, d1, self.inv_cos[pixel], u, &mut n, sink);
        let f = u.depth.fmt;
        let mid = n.count(
            crate::datapath::scaled(d0 + d1, f.frac_bits as i32 + 1, &f),
            sink,
        );
        n.done(sink);
        (mid, len)
    }

    /// The texture unit's step: segment length (eq. 4), each medium's σ and colour with its
    /// texture read once at the LOD of that length, and their density-weighted mix. None
    /// when the media have no density there.
    pub fn sample_media<S: EventSink>(&self, leaf: &Leaf, sink: &mut S) -> Option<Medium> {
        self.sample_media_reads(leaf, sink, |_, _, _, _, _| {})
    }

    /// [`Setup::sample_media`], also handing every texel the filters read to `f` as
    /// (texture, level, x, y, z), in the order they read them (`texture::sample_taps`): the
    /// texture unit takes its texel cache's addresses from here instead of computing them a
    /// second time.
    pub fn sample_media_reads<S: EventSink>(
        &self,
        leaf: &Leaf,
        sink: &mut S,
        mut f: impl FnMut(usize, usize, usize, usize, usize),
    ) -> Option<Medium> {
        let Leaf::Segment {
            pixel,
            x,
            y,
            z2a,
            z2b,
            media,
        } = *leaf
        else {
            return None;
        };
        let (mid, len) = self.segment_depths(pixel, z2a, z2b, sink);
        let mut mix = texture::Mix::default();
        for id in media.iter() {
            let Some(mc) = &self.media[id] else {
                continue;
            };
            let texel = mc.texture.map(|t| {
                let tex = &self.scene.textures[t];
                let (uvw, lod) = texture::address(tex, &self.tex[t], x, y, mid, len, &self.u, sink);
                let words = &self.texels[t];
                texture::sample_taps(tex, words, uvw, lod, &self.u, sink, |l, x, y, z| {
                    f(t, l, x, y, z)
                })
            });
            let (s, c) = texture::medium(mc, texel, &self.u, sink);
            texture::mix_add(&mut mix, s, c, &self.u, sink);
        }
        let (sigma2, colour) = texture::mix_resolve(&mix, &self.u, sink)?;
        Some(Medium {
            len,
            sigma2,
            colour,
        })
    }

    /// The shader's step: Phong colour words of a hit.
    pub fn shade_hit<S: EventSink>(&self, leaf: &Leaf, sink: &mut S) -> [i128; 3] {
        let Leaf::Hit { x, y, id, z2, .. } = *leaf else {
            return [0; 3];
        };
        let bits = self.arch.algorithm.depth_bits;
        // The hit's eye depth is needed only for the vectors to point lights.
        let d = if self.shade.needs_depth() {
            acc::eye_depth(&self.map, z2, bits, &self.u, sink)
        } else {
            0
        };
        let hit = shader::Hit {
            x,
            y,
            z2,
            depth_bits: bits,
            levels: self.levels,
            depth: d,
        };
        shader::shade(&self.shade, &self.shade_obj[id], hit, &self.u, sink)
    }

    /// The accumulator's step for a segment: P = 1 − 2^(−ΔZ·σ₂), C += colour·P·T, T *= 1 − P.
    /// Returns whether the pixel is now done by ε.
    pub fn accumulate_segment<S: EventSink>(
        &self,
        px: &mut Pixel,
        m: &Medium,
        sink: &mut S,
    ) -> bool {
        let tseg = acc::segment_transparency(m.len, m.sigma2, &self.u, sink);
        acc::accumulate(px, m.colour, tseg, &self.u, sink);
        self.arch.algorithm.early_termination && acc::below_epsilon(px, self.eps)
    }

    /// The accumulator's step for a hit: C += colour·T, T = 0 (the pixel is done).
    pub fn accumulate_hit<S: EventSink>(&self, px: &mut Pixel, colour: [i128; 3], sink: &mut S) {
        acc::hit(px, colour, &self.u, sink);
    }

    /// The frame-buffer resolve at frame end: C + background·T.
    pub fn resolve<S: EventSink>(&self, px: &Pixel, sink: &mut S) -> [f64; 3] {
        acc::resolve(px, self.bg, &self.u, sink)
    }
}

/// Renders `scene` with the bit-true model at architecture `arch` (validated by its loader).
pub fn render(scene: &Scene, arch: &ArchConfig) -> Result<Render, FxError> {
    render_observed(scene, arch, &mut vv_fixed::NoCount)
}

/// [`render`], with every datapath event of the frame (after host setup) also given to
/// `observer`: each result word and status, and each function unit's input and output
/// (`EventSink::lut`), e.g. for a test that checks a LUT's error inside the pipeline.
pub fn render_observed<O: EventSink>(
    scene: &Scene,
    arch: &ArchConfig,
    observer: &mut O,
) -> Result<Render, FxError> {
    Ok(render_tiled(scene, arch, observer, None)?.0)
}

/// [`render`], with the work also split by screen tile (`cycle.tile_size`, raster order):
/// element t holds the counters of the nodes of at most tile size inside tile t (and of
/// their leaves); the nodes above tile size, shared by several tiles, are in none of them, so
/// the elements add up to `counters` minus that top of the tree. The same traversal, image
/// and totals as [`render`]; `vvsim run --sample` stratifies tiles by this work.
pub fn render_per_tile(
    scene: &Scene,
    arch: &ArchConfig,
) -> Result<(Render, Vec<Counters>), FxError> {
    let (r, tiles) = render_tiled(
        scene,
        arch,
        &mut vv_fixed::NoCount,
        Some(arch.cycle.tile_size),
    )?;
    Ok((r, tiles.unwrap_or_default()))
}

fn render_tiled<O: EventSink>(
    scene: &Scene,
    arch: &ArchConfig,
    observer: &mut O,
    tile: Option<u32>,
) -> Result<(Render, Option<Vec<Counters>>), FxError> {
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(scene, arch, &mut reg)?;
    let n = setup.pixels();
    let tiles = tile.map(|size| {
        let count = setup.width.div_ceil(size) * setup.height.div_ceil(size);
        PerTile {
            size,
            per: vec![Counters::default(); count as usize],
            inside: false,
        }
    });
    let mut f = Functional {
        px: vec![setup.pixel_state(); n],
        done: vec![false; n],
        tree: DoneTree::new(setup.levels, setup.width, setup.height),
        n: Counters::default(),
        pool: setup.node_pool(setup.max_pending_nodes()),
        stack: Vec::with_capacity(setup.max_pending_nodes()),
        children: Vec::with_capacity(8),
        leaves: Vec::with_capacity(2),
        reg: (reg, observer),
        setup: &setup,
        tiles,
    };
    let root = setup.root(&mut f.reg);
    f.run(root);
    let mut image = Frame::new(setup.width, setup.height);
    for i in 0..n {
        image.rgb[i] = setup.resolve(&f.px[i], &mut f.reg);
    }
    let mut counters = f.n;
    let per = f.tiles.map(|t| t.per);
    for c in per.iter().flatten() {
        counters += c;
    }
    Ok((
        Render {
            image,
            counters,
            fixed_point: f.reg.0.report(),
        },
        per,
    ))
}

/// The per-tile split of [`render_per_tile`]: while a node of at most tile size is visited,
/// the traversal counts into its tile's counters.
struct PerTile {
    size: u32,
    per: Vec<Counters>,
    /// Inside a tile's subtree (its counters are swapped in).
    inside: bool,
}

/// The functional model's state: the accumulator's pixels and the done-tree.
struct Functional<'s, 'a, O: EventSink> {
    setup: &'s Setup<'a>,
    /// The frame's registry and the caller's observer (both see every event).
    reg: (DatapathRegistry, O),
    px: Vec<Pixel>,
    done: Vec<bool>,
    tree: DoneTree,
    n: Counters,
    /// Nodes waiting to be visited, the next on top (the recursion of a depth-first walk).
    stack: Vec<Node>,
    /// Spare nodes: children are taken from here, visited nodes go back.
    pool: NodePool,
    /// Scratch buffers reused by every expansion.
    children: Vec<Node>,
    leaves: Vec<Leaf>,
    tiles: Option<PerTile>,
}

impl<O: EventSink> Functional<'_, '_, O> {
    /// Visits `root` and everything below it, depth first, front to back: a node's leaves
    /// are delivered when it is expanded, then its children are visited in order, each with
    /// everything below it before the next.
    fn run(&mut self, root: Node) {
        self.stack.push(root);
        self.drain(0);
    }

    /// Visits the stack's nodes above `base` and everything below them. With a per-tile
    /// split, a node of at most tile size is the top of its tile's subtree: that whole
    /// subtree is walked (one nested drain) with the tile's counters swapped in.
    fn drain(&mut self, base: usize) {
        while self.stack.len() > base {
            let node = self.stack.pop().expect("above base");
            let tile = self
                .tiles
                .as_mut()
                .filter(|t| !t.inside && node.size <= t.size)
                .map(|t| {
                    let tiles_x = self.setup.width.div_ceil(t.size);
                    let k = ((node.y0 / t.size) * tiles_x + node.x0 / t.size) as usize;
                    t.inside = true;
                    std::mem::swap(&mut self.n, &mut t.per[k]);
                    k
                });
            let below = self.stack.len();
            self.visit(node);
            // Front child on top.
            while let Some(c) = self.children.pop() {
                self.stack.push(c);
            }
            if let Some(k) = tile {
                self.drain(below);
                let t = self.tiles.as_mut().expect("still split");
                std::mem::swap(&mut self.n, &mut t.per[k]);
                t.inside = false;
            }
        }
    }

    /// One node: the done test, its test, and its expansion (leaves delivered, children
    /// left in `children`).
    fn visit(&mut self, mut node: Node) {
        self.n.nodes_visited += 1;
        if self.tree.all_done(node.x0, node.y0, node.size) {
            self.n.culled_by_done += 1;
            self.pool.give(node);
            return;
        }
        let crossing = match self.setup.test(&mut node, &mut self.reg, &mut self.n) {
            Tested::Empty
                if self.setup.arch.cycle.skips.bound_test_culling || node.objs.is_empty() =>
            {
                self.pool.give(node);
                return;
            }
            Tested::Empty => false,
            Tested::Kept { crossing } => crossing,
        };
        self.setup.expand_pooled(
            node,
            crossing,
            |_, _, _| true,
            &mut self.reg,
            &mut self.n,
            &mut self.pool,
            &mut self.children,
            &mut self.leaves,
        );
        let mut leaves = std::mem::take(&mut self.leaves);
        for leaf in leaves.drain(..) {
            self.deliver(&leaf);
        }
        self.leaves = leaves;
    }

    /// Texture unit, shader and accumulator for one leaf, with the done test first.
    fn deliver(&mut self, leaf: &Leaf) {
        let i = leaf.pixel();
        if self.done[i] {
            return;
        }
        let s = self.setup;
        match leaf {
            Leaf::Segment { .. } => {
                let Some(m) = s.sample_media(leaf, &mut self.reg) else {
                    return;
                };
                if s.accumulate_segment(&mut self.px[i], &m, &mut self.reg) {
                    self.n.early_terminated_pixels += 1;
                    self.finish(leaf);
                }
            }
            Leaf::Hit { .. } => {
                self.n.hits += 1;
                let colour = s.shade_hit(leaf, &mut self.reg);
                s.accumulate_hit(&mut self.px[i], colour, &mut self.reg);
                self.finish(leaf);
            }
        }
    }

    fn finish(&mut self, leaf: &Leaf) {
        let i = leaf.pixel();
        if !self.done[i] {
            self.done[i] = true;
            let (x, y) = leaf.xy();
            self.tree.mark(x, y);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use vv_fixed::{DpCounters, DpId, Overflow, Status};

    /// A sink that sees every word (not `TALLIES`): the models then take the word-by-word
    /// paths, each count and range as recorded one by one.
    #[derive(Default)]
    struct EveryWord(BTreeMap<u32, DpCounters>);

    impl EventSink for EveryWord {
        fn record(&mut self, dp: DpId, _: i128, st: Status, mode: Overflow) {
            self.0.entry(dp.0).or_default().record(st, mode);
        }
    }

    fn scene(name: &str) -> Scene {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/scenes")
            .join(name);
        let src = std::fs::read_to_string(&p).unwrap();
        Scene::parse(&src, name, p.parent().unwrap(), Some((24, 24))).unwrap()
    }

    /// The counting sinks' paths (the children's coefficient words as one tally per
    /// expansion, `evaluator::child_tallied`) leave the same datapath report (counts and
    /// ranges), image and work as recording every word, on free forms with perturbations,
    /// baseline and narrow words, with and without renormalisation (the overflow fallback:
    /// `evaluator`'s `tallied_child_equals_child`).
    #[test]
    fn tallied_expansion_equals_every_word() {
        for name in ["freeform.ron", "figure4-untextured.ron"] {
            let s = scene(name);
            for (arch, renorm) in [
                (ArchConfig::baseline(), true),
                (ArchConfig::narrow(), true),
                (ArchConfig::narrow(), false),
            ] {
                let mut arch = arch;
                arch.datapath.renormalise = renorm;
                let a = render(&s, &arch).unwrap();
                let mut every = EveryWord::default();
                let b = render_observed(&s, &arch, &mut every).unwrap();
                assert_eq!(a.image.rgb, b.image.rgb, "{name}");
                assert_eq!(a.counters, b.counters, "{name}");
                assert_eq!(a.fixed_point, b.fixed_point, "{name} renormalise {renorm}");
                // The observer saw every coefficient word one by one.
                let coeff = &a.fixed_point["coeff"].counters;
                let u = Units::new(&arch.datapath, &mut DatapathRegistry::new()).unwrap();
                assert_eq!(every.0[&u.coeff.id.0].ops, coeff.ops, "{name}");
                assert!(coeff.ops > 0);
            }
        }
    }
}
