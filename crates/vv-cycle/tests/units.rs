//! Single-unit calibration: each hardware unit driven alone on a `vv_sim::Engine`, between a
//! scripted source and a recording sink, with real items of a real frame setup (nodes from
//! `Setup::root` and `Setup::expand`, leaves from the functional traversal). Every expected
//! cycle is derived by hand from the unit's documented cost formula (its module comment and
//! `docs/ARCHITECTURES.md`, "Cost of each unit") and the link rules of `vv_sim` (an item of w
//! words occupies a write port of width W for w / W cycles, fractions carrying over, and is
//! visible `latency` cycles after the cycle of its last word; the reader pops at most W words
//! a cycle, always at least one item). The comments give each derivation.
//!
//! Conventions of the rigs below: the source pushes at cycle 0 whatever its links accept;
//! links have latency 1 and are wide (256 words a cycle) unless a test says otherwise, so an
//! item pushed at cycle t is visible at t + 1; the sink pops everything visible, so it records
//! each item at the cycle it became visible. A run ends one cycle after the last cycle in
//! which any unit had work (`docs/ENGINE.md`).

use std::collections::VecDeque;
use std::path::Path;
use vv_cycle::msg::{Msg, Work};
use vv_cycle::share::{Mapping, Share};
use vv_cycle::units::accumulator::{self, Accumulator};
use vv_cycle::units::evaluator::Evaluator;
use vv_cycle::units::memory::Memory;
use vv_cycle::units::setup::SetupUnit;
use vv_cycle::units::shader::Shader;
use vv_cycle::units::subdivision::{self, Subdivision};
use vv_cycle::units::texture::TextureUnit;
use vv_cycle::units::HwUnit;
use vv_cycle::Hw;
use vv_fixed::{DatapathRegistry, NoCount};
use vv_pipeline::functional::{Leaf, Node, Setup, Tested};
use vv_pipeline::timing::{
    AccumulatorParams, EvaluatorParams, MemoryParams, SetupParams, ShaderParams, SubdivisionParams,
    TextureParams,
};
use vv_pipeline::ArchConfig;
use vv_ref::Counters;
use vv_scene::{Filter, Scene};
use vv_sim::{Ctx, Engine, EngineConfig, FifoId, FifoSpec, Tick, Unit, UnitId};

// ---------------------------------------------------------------------------------------------
// The rig: a unit of the model between scripted sources and recording sinks.

/// Pushes its items in order, as early as the link accepts them (never before an item's own
/// cycle); records the cycle of each push.
struct Source {
    out: FifoId,
    items: VecDeque<(u64, Msg)>,
    pushed: Vec<u64>,
}

impl Unit<Msg> for Source {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        let mut pushed = false;
        while let Some(&(at, _)) = self.items.front() {
            if at > now {
                ctx.wake_at(at);
                break;
            }
            let (at, m) = self.items.pop_front().expect("front exists");
            let words = m.words();
            match ctx.push_words(self.out, m, words) {
                Ok(()) => {
                    self.pushed.push(now);
                    pushed = true;
                }
                Err(r) => {
                    self.items.push_front((at, r.item));
                    break;
                }
            }
        }
        if pushed {
            Tick::Busy
        } else if self.items.is_empty() {
            Tick::Idle
        } else {
            Tick::StalledOutput
        }
    }

    fn has_work(&self) -> bool {
        !self.items.is_empty()
    }
}

/// Pops everything visible from cycle `from` on; records (cycle, item).
struct Sink {
    input: FifoId,
    from: u64,
    got: Vec<(u64, Msg)>,
}

impl Unit<Msg> for Sink {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        if now < self.from {
            ctx.wake_at(self.from);
            return Tick::StarvedInput;
        }
        let mut took = false;
        while let Some(m) = ctx.pop(self.input) {
            self.got.push((now, m));
            took = true;
        }
        if took {
            Tick::Busy
        } else {
            Tick::StarvedInput
        }
    }

    fn has_work(&self) -> bool {
        false
    }
}

/// A stand-in for the evaluator in front of the subdivision stage: answers every node the
/// cycle it arrives, with `Setup::test`.
struct Oracle<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    output: FifoId,
    held: VecDeque<Msg>,
}

impl Unit<Msg> for Oracle<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let mut busy = false;
        while let Some(Msg::Test { slot, mut node }) = ctx.pop(self.input) {
            let mut n = Counters::default();
            let result = self.setup.test(&mut node, &mut NoCount, &mut n);
            self.held.push_back(Msg::Tested { slot, node, result });
            busy = true;
        }
        while let Some(m) = self.held.pop_front() {
            let words = m.words();
            if let Err(r) = ctx.push_words(self.output, m, words) {
                self.held.push_front(r.item);
                break;
            }
            busy = true;
        }
        if busy {
            Tick::Busy
        } else {
            Tick::StarvedInput
        }
    }

    fn has_work(&self) -> bool {
        !self.held.is_empty()
    }
}

/// The engine hosts one unit type: the model's units, and the rig's.
enum U<'s, 'a> {
    Hw(Hw<'s, 'a>),
    Source(Source),
    Sink(Sink),
    Oracle(Oracle<'s, 'a>),
}

impl Unit<Msg> for U<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        match self {
            U::Hw(u) => u.tick(ctx),
            U::Source(u) => u.tick(ctx),
            U::Sink(u) => u.tick(ctx),
            U::Oracle(u) => u.tick(ctx),
        }
    }

    fn has_work(&self) -> bool {
        match self {
            U::Hw(u) => u.has_work(),
            U::Source(u) => u.has_work(),
            U::Sink(u) => u.has_work(),
            U::Oracle(u) => u.has_work(),
        }
    }
}

struct Rig<'s, 'a> {
    e: Engine<Msg, U<'s, 'a>>,
}

/// (capacity, latency, width) of a rig link.
type LinkSpec = (u32, u32, u32);

/// The rig's default link: 4096 words, latency 1, 256 words a cycle.
const WIDE: LinkSpec = (4096, 1, 256);

impl<'s, 'a> Rig<'s, 'a> {
    fn new() -> Self {
        Rig {
            e: Engine::new(EngineConfig {
                watchdog_cycles: 100_000,
                ..EngineConfig::default()
            }),
        }
    }

    fn link(&mut self, name: &str, (capacity, latency, width): LinkSpec) -> FifoId {
        self.e
            .add_fifo(FifoSpec::new(name, capacity, latency, width))
            .unwrap()
    }

    /// A source pushing `items` (each at cycle 0 or later) on `out`.
    fn source(&mut self, out: FifoId, items: Vec<(u64, Msg)>) -> UnitId {
        let name = format!("source{}", out.0);
        let s = Source {
            out,
            items: items.into(),
            pushed: Vec::new(),
        };
        self.e.add_unit(name, U::Source(s), &[], &[out]).unwrap()
    }

    /// A source pushing `items` on `out` from cycle 0.
    fn feed(&mut self, out: FifoId, items: Vec<Msg>) -> UnitId {
        self.source(out, items.into_iter().map(|m| (0, m)).collect())
    }

    fn sink(&mut self, input: FifoId) -> UnitId {
        self.sink_from(input, 0)
    }

    /// A sink that starts popping at cycle `from`.
    fn sink_from(&mut self, input: FifoId, from: u64) -> UnitId {
        let name = format!("sink{}", input.0);
        let s = Sink {
            input,
            from,
            got: Vec::new(),
        };
        self.e.add_unit(name, U::Sink(s), &[input], &[]).unwrap()
    }

    fn unit(&mut self, hw: Hw<'s, 'a>, inputs: &[FifoId], outputs: &[FifoId]) -> UnitId {
        self.e.add_unit("unit", U::Hw(hw), inputs, outputs).unwrap()
    }

    fn run(&mut self) -> u64 {
        self.e.run().unwrap()
    }

    fn got(&self, sink: UnitId) -> &[(u64, Msg)] {
        match self.e.unit(sink) {
            Some(U::Sink(s)) => &s.got,
            _ => panic!("not a sink"),
        }
    }

    /// The cycles at which the sink's items became visible.
    fn arrivals(&self, sink: UnitId) -> Vec<u64> {
        self.got(sink).iter().map(|g| g.0).collect()
    }

    fn pushed(&self, source: UnitId) -> Vec<u64> {
        match self.e.unit(source) {
            Some(U::Source(s)) => s.pushed.clone(),
            _ => panic!("not a source"),
        }
    }

    fn hw(&self, id: UnitId) -> &Hw<'s, 'a> {
        match self.e.unit(id) {
            Some(U::Hw(h)) => h,
            _ => panic!("not a unit of the model"),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Scenes, setups and real items.

fn repo(rel: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// A scene of `configs/scenes/` (e.g. "sphere", "calib/slab") at its own size.
fn scene(name: &str) -> Scene {
    let path = repo(&format!("configs/scenes/{name}.ron"));
    let src = std::fs::read_to_string(&path).unwrap();
    Scene::parse(&src, name, path.parent().unwrap(), None).unwrap()
}

fn baseline() -> ArchConfig {
    ArchConfig::load(&repo("configs/arch/baseline.ron")).unwrap()
}

fn setup<'a>(s: &'a Scene, a: &ArchConfig) -> Setup<'a> {
    Setup::new(s, a, &mut DatapathRegistry::new()).unwrap()
}

/// Every leaf of the frame in the functional model's order (depth first, front to back,
/// no done-culling: the scenes used here give each pixel its leaves regardless).
fn leaves(s: &Setup<'_>) -> Vec<Leaf> {
    let mut n = Counters::default();
    let mut stack = vec![s.root(&mut NoCount)];
    let (mut kids, mut out) = (Vec::new(), Vec::new());
    while let Some(mut node) = stack.pop() {
        let crossing = match s.test(&mut node, &mut NoCount, &mut n) {
            Tested::Empty => continue,
            Tested::Kept { crossing } => crossing,
        };
        s.expand(
            node,
            crossing,
            |_, _, _| true,
            &mut NoCount,
            &mut n,
            &mut kids,
            &mut out,
        );
        stack.extend(kids.drain(..).rev());
    }
    out
}

fn work(leaf: &Leaf) -> Msg {
    Msg::Work(Work::new(leaf.clone()))
}

/// `calib/empty-objects` with setup and bound-test culling off: the root carries the medium
/// and eight empty objects of one quadric each (9 bounds to test); once tested, the medium is
/// inside (no coefficients) and the empty objects stay in the mask, outside, and are tested
/// again by every node: a child costs 8 bounds.
fn empty_objects_arch() -> ArchConfig {
    let mut a = baseline();
    a.cycle.skips.setup_culling = false;
    a.cycle.skips.bound_test_culling = false;
    a
}

/// A child of the tested root of `calib/empty-objects` keeping the medium and `b` of the
/// empty objects: a node of b bounds, 4 + (1 + b) + 10·b words.
fn node_of(s: &Setup<'_>, b: usize) -> Node {
    let mut root = s.root(&mut NoCount);
    let Tested::Kept { crossing } = s.test(&mut root, &mut NoCount, &mut Counters::default())
    else {
        panic!("the root keeps the medium");
    };
    let (mut kids, mut out) = (Vec::new(), Vec::new());
    s.expand(
        root,
        crossing,
        |_, _, _| true,
        &mut NoCount,
        &mut Counters::default(),
        &mut kids,
        &mut out,
    );
    let mut n = kids.swap_remove(0);
    n.objs.truncate(1 + b);
    assert_eq!(n.test_cost(), b as u64);
    assert_eq!(n.words() as usize, 5 + 11 * b);
    n
}

fn test_msg(slot: u64, node: Node) -> Msg {
    Msg::Test { slot, node }
}

/// The root as the setup unit sends it under a static mapping.
fn root_msg(root: &Node) -> Msg {
    Msg::Root {
        node: std::sync::Arc::new(root.clone()),
        tile: None,
    }
}

/// One pipeline's share of the screen: all of it, in tiles of `tile` pixels.
fn whole_screen(tile: u32) -> Share<'static> {
    Share {
        index: 0,
        count: 1,
        tile,
        mapping: Mapping::Diagonal,
        current: None,
        sample: None,
    }
}

// ---------------------------------------------------------------------------------------------
// Links.

/// Items of 15 words (the slab's root node: 4 + 1 object + 10 for its quadric) on a link of
/// width 8 and latency 1, pushed as fast as the write port allows. The k-th item's words take
/// slots [15(k−1), 15k) of the port (the fractions carry over), so it is pushed in the cycle
/// of its first slot, ⌊15(k−1)/8⌋, and visible at ⌊(15k − 1)/8⌋ + 1: 2, 4, 6, 8, 10, 12, 14,
/// 15 (eight items, 120 words, in 15 cycles: 8 words a cycle). The sink pops one a cycle: the
/// reader takes at most 8 words a cycle but always one item.
#[test]
fn link_serialises_an_item_of_w_words_at_width_words_per_cycle() {
    let s = scene("calib/slab");
    let a = baseline();
    let st = setup(&s, &a);
    let root = st.root(&mut NoCount);
    assert_eq!(root.words(), 15);
    let mut rig = Rig::new();
    let l = rig.link("l", (4096, 1, 8));
    let src = rig.feed(l, (0..8).map(|_| root_msg(&root)).collect());
    let sink = rig.sink(l);
    rig.run();
    assert_eq!(rig.pushed(src), [0, 1, 3, 5, 7, 9, 11, 13]);
    assert_eq!(rig.arrivals(sink), [2, 4, 6, 8, 10, 12, 14, 15]);
}

/// Latency counts from the cycle of the last word: the same 15-word items at width 8 and
/// latency 3 arrive 2 cycles later than at latency 1. Capacity counts words: with 20 words of
/// capacity only one 15-word item fits, so the next is pushed the cycle after the sink popped
/// the previous one (room freed by a pop is seen next cycle): item 1 pushed at 0, visible at
/// 1 + 3 = 4 and popped; item 2 pushed at 5, its words in slots 40..54 (cycles 5 and 6),
/// visible 6 + 3 = 9; item 3 pushed at 10, visible 14.
#[test]
fn link_latency_follows_the_last_word_and_capacity_counts_words() {
    let s = scene("calib/slab");
    let a = baseline();
    let st = setup(&s, &a);
    let root = st.root(&mut NoCount);
    let mut rig = Rig::new();
    let l = rig.link("l", (4096, 3, 8));
    rig.feed(l, (0..3).map(|_| root_msg(&root)).collect());
    let sink = rig.sink(l);
    let mut small = Rig::new();
    let m = small.link("m", (20, 3, 8));
    let src = small.feed(m, (0..3).map(|_| root_msg(&root)).collect());
    let small_sink = small.sink(m);
    rig.run();
    small.run();
    assert_eq!(rig.arrivals(sink), [4, 6, 8]);
    assert_eq!(small.pushed(src), [0, 5, 10]);
    assert_eq!(small.arrivals(small_sink), [4, 9, 14]);
}

/// The read port: six one-word done messages on a link of width 2 are pushed two a cycle
/// (0, 0, 1, 1, 2, 2) and visible at 1, 1, 2, 2, 3, 3; a reader that starts at 10 finds all six
/// waiting but takes at most 2 words a cycle: 10, 10, 11, 11, 12, 12.
#[test]
fn link_reader_takes_at_most_width_words_a_cycle() {
    let mut rig = Rig::new();
    let l = rig.link("l", (16, 1, 2));
    let src = rig.feed(l, (0..6).map(|x| Msg::Done { x, y: 0 }).collect());
    let sink = rig.sink_from(l, 10);
    rig.run();
    assert_eq!(rig.pushed(src), [0, 0, 1, 1, 2, 2]);
    assert_eq!(rig.arrivals(sink), [10, 10, 11, 11, 12, 12]);
}

// ---------------------------------------------------------------------------------------------
// Evaluator: b lane slots per node at `lanes` a cycle (slot time = cycle · lanes + lane), classes
// `latency` cycles after the cycle of the last bound, in order, at most `result_buffer` inside.

fn evaluator_rig(p: EvaluatorParams, nodes: Vec<Node>, out: LinkSpec) -> (Vec<u64>, u64) {
    let s = scene("calib/empty-objects");
    let a = empty_objects_arch();
    let st = setup(&s, &a);
    let mut rig = Rig::new();
    let (i, o) = (rig.link("in", WIDE), rig.link("out", out));
    rig.feed(
        i,
        nodes
            .into_iter()
            .enumerate()
            .map(|(k, n)| test_msg(k as u64, n))
            .collect(),
    );
    let ev = rig.unit(Hw::Evaluator(Evaluator::new(&st, i, o, p)), &[i], &[o]);
    let sink = rig.sink(o);
    let cycles = rig.run();
    // Results leave in acceptance order.
    let slots: Vec<u64> = rig
        .got(sink)
        .iter()
        .map(|(_, m)| match m {
            Msg::Tested { slot, .. } => *slot,
            _ => panic!("not a result"),
        })
        .collect();
    assert!(slots.windows(2).all(|w| w[0] < w[1]), "{slots:?}");
    let Hw::Evaluator(e) = rig.hw(ev) else {
        unreachable!()
    };
    let bounds: u64 = e.stat_values()[1];
    assert_eq!(e.bound().bound_cycles, bounds.div_ceil(p.lanes.into()));
    (rig.arrivals(sink), cycles)
}

/// Nodes of `calib/empty-objects` of the given bounds each (`node_of`).
fn nodes(bounds: &[usize]) -> Vec<Node> {
    let s = scene("calib/empty-objects");
    let a = empty_objects_arch();
    let st = setup(&s, &a);
    bounds.iter().map(|&b| node_of(&st, b)).collect()
}

fn ev(lanes: u32, latency: u32, result_buffer: u32) -> EvaluatorParams {
    EvaluatorParams {
        lanes,
        latency,
        result_buffer,
    }
}

/// Lanes 4, latency 4: six nodes of 1 bound arrive at cycle 1. Slots of cycle 1 are 4..7: the
/// first four nodes take one each and start in cycle 1, their classes leave at 1 + 4 = 5 and
/// reach the sink at 6; nodes 5 and 6 take slots 8 and 9 (cycle 2): sink at 7.
#[test]
fn evaluator_starts_several_small_nodes_in_one_cycle() {
    let (at, _) = evaluator_rig(ev(4, 4, 8), nodes(&[1; 6]), WIDE);
    assert_eq!(at, [6, 6, 6, 6, 7, 7]);
}

/// Lanes 4: a node of 2 × 4 = 8 bounds takes slots 4..11, cycles 1 and 2; its classes leave
/// at 2 + 4 = 6 (sink 7). The lanes are busy until slot 12, so the next node (1 bound) starts
/// at cycle 3 (slot 12): sink at 3 + 4 + 1 = 8.
#[test]
fn evaluator_node_of_twice_the_lanes_takes_two_cycles() {
    let (at, _) = evaluator_rig(ev(4, 4, 8), nodes(&[8, 1]), WIDE);
    assert_eq!(at, [7, 8]);
}

/// Lanes 4, three nodes of 3 bounds: node 1 takes slots 4..6 (cycle 1); slot 7 is still free in
/// cycle 1, so node 2 starts there too and takes slots 7..9, ending in cycle 2; node 3 starts
/// at cycle 2 (slot 10 < 12) and takes 10..12, ending in cycle 3. Classes leave 4 cycles after
/// each last slot's cycle: 5, 6, 7; sink at 6, 7, 8.
#[test]
fn evaluator_node_may_start_in_a_cycle_and_end_in_the_next() {
    let (at, _) = evaluator_rig(ev(4, 4, 8), nodes(&[3, 3, 3]), WIDE);
    assert_eq!(at, [6, 7, 8]);
}

/// Lanes 1, latency 3: ⌈b / lanes⌉ cycles per node, back to back. Node of 2 bounds: slots
/// (= cycles) 1 and 2, classes at 2 + 3 = 5, sink 6; node of 1: cycle 3, sink 7; node of 3:
/// cycles 4..6, sink 10. The frame ends the cycle after the sink's last pop: 11.
#[test]
fn evaluator_one_lane_serialises_bounds() {
    let (at, cycles) = evaluator_rig(ev(1, 3, 8), nodes(&[2, 1, 3]), WIDE);
    assert_eq!(at, [6, 7, 10]);
    assert_eq!(cycles, 11);
}

/// Result buffer 2: nodes 1 and 2 (1 bound each) start at cycle 1 and fill it; nodes 3 and 4
/// wait until the first two leave at 5, then start in cycle 5 (slots 20, 21): classes at 9,
/// sink at 10.
#[test]
fn evaluator_result_buffer_limits_nodes_inside() {
    let (at, _) = evaluator_rig(ev(4, 4, 2), nodes(&[1; 4]), WIDE);
    assert_eq!(at, [6, 6, 10, 10]);
}

/// The output link serialises results: lanes 32, four nodes of 8 bounds (93 words each) all
/// start in cycle 1 (slots 32..63) and are ready at 5. On a 64-word output link node 1 takes
/// port slots 320..412 (cycles 5 and 6, visible at 7); node 2 is refused at 5 (the port is
/// used up), pushed at 6 into slots 413..505 (visible 8); node 3 at 7 into 506..598 (visible
/// 10); node 4, refused at 7 and 8, at 9 into 599..691 (visible 11).
#[test]
fn evaluator_results_serialise_on_a_narrow_link() {
    let (at, _) = evaluator_rig(ev(32, 4, 8), nodes(&[8; 4]), (4096, 1, 64));
    assert_eq!(at, [7, 8, 10, 11]);
    // On the rig's 256-word link, cycle 5's port slots 1280..1535 take nodes 1 and 2 whole
    // (visible 6) and the start of node 3 (slots 1466..1558, visible 7); node 4 goes at 6
    // (slots 1559..1651, visible 7).
    let (at, _) = evaluator_rig(ev(32, 4, 8), nodes(&[8; 4]), WIDE);
    assert_eq!(at, [6, 6, 7, 7]);
}

// ---------------------------------------------------------------------------------------------
// Shader: a hit enters Phong when it is free (one every `cycles_per_hit`), leaves `latency`
// later; other items pass in one cycle; in order; at most `queue` inside.

/// Hits of `calib/opaque-fill` (one per pixel) and segments of `calib/slab` (one per pixel).
fn hits_and_segments() -> (Vec<Leaf>, Vec<Leaf>) {
    let a = baseline();
    let (h, s) = (scene("calib/opaque-fill"), scene("calib/slab"));
    let hits = leaves(&setup(&h, &a));
    let segs = leaves(&setup(&s, &a));
    assert!(hits.iter().all(|l| matches!(l, Leaf::Hit { .. })));
    assert!(segs.iter().all(|l| matches!(l, Leaf::Segment { .. })));
    assert_eq!((hits.len(), segs.len()), (256, 256));
    (hits, segs)
}

fn shader_rig(p: ShaderParams, items: Vec<Msg>) -> Vec<(u64, bool)> {
    let s = scene("calib/opaque-fill");
    let a = baseline();
    let st = setup(&s, &a);
    let mut rig = Rig::new();
    let (i, o) = (rig.link("in", WIDE), rig.link("out", WIDE));
    rig.feed(i, items);
    rig.unit(Hw::Shader(Shader::new(&st, i, o, p)), &[i], &[o]);
    let sink = rig.sink(o);
    rig.run();
    rig.got(sink)
        .iter()
        .map(|(t, m)| match m {
            Msg::Work(w) => (*t, w.shaded()),
            _ => panic!("not work"),
        })
        .collect()
}

/// cycles_per_hit 3, latency 6: four hits visible at 1 enter Phong at 1, 4, 7, 10, leave 6
/// later (7, 10, 13, 16) and reach the sink one cycle after: 8, 11, 14, 17.
#[test]
fn shader_takes_a_hit_every_cycles_per_hit_for_latency_cycles() {
    let (hits, _) = hits_and_segments();
    let p = ShaderParams {
        latency: 6,
        cycles_per_hit: 3,
        queue: 8,
    };
    let got = shader_rig(p, hits[..4].iter().map(work).collect());
    assert_eq!(got, [(8, true), (11, true), (14, true), (17, true)]);
}

/// cycles_per_hit 2, latency 5, items segment, hit, segment, segment, hit (all visible at 1).
/// At 1: segment 1 passes (ready 2), hit 1 enters Phong (ready 6, Phong free at 3), segments 2
/// and 3 enter behind it (ready 2, but in order), hit 2 waits for Phong. At 2 segment 1 leaves
/// (sink 3). At 3 hit 2 enters (ready 8). At 6 hit 1 and segments 2 and 3 leave (sink 7); at 8
/// hit 2 (sink 9).
#[test]
fn shader_passes_segments_in_one_cycle_and_keeps_order() {
    let (hits, segs) = hits_and_segments();
    let p = ShaderParams {
        latency: 5,
        cycles_per_hit: 2,
        queue: 8,
    };
    let items = vec![
        work(&segs[0]),
        work(&hits[0]),
        work(&segs[1]),
        work(&segs[2]),
        work(&hits[1]),
    ];
    let got = shader_rig(p, items);
    assert_eq!(
        got,
        [(3, false), (7, true), (7, false), (7, false), (9, true)]
    );
}

/// Queue 2, cycles_per_hit 1, latency 6: hits 1 and 2 enter at 1 and 2 (ready 7, 8) and fill
/// the queue; hit 3 enters at 7 when hit 1 leaves (ready 13), hit 4 at 8 (ready 14). Sink: 8,
/// 9, 14, 15.
#[test]
fn shader_queue_limits_items_inside() {
    let (hits, _) = hits_and_segments();
    let p = ShaderParams {
        latency: 6,
        cycles_per_hit: 1,
        queue: 2,
    };
    let got = shader_rig(p, hits[..4].iter().map(work).collect());
    let at: Vec<u64> = got.iter().map(|g| g.0).collect();
    assert_eq!(at, [8, 9, 14, 15]);
}

// ---------------------------------------------------------------------------------------------
// Memory: requests round robin; a line of `line_bytes` takes bus slots at `bytes_per_cycle`
// (slot time = cycle · bytes_per_cycle + byte); its fill is ready `latency` cycles after the
// cycle of its last byte; at most `max_in_flight` accepted and not returned.

fn line_requests(n: u64) -> Vec<Msg> {
    (0..n).map(|line| Msg::LineRequest { line }).collect()
}

/// One requester; returns the cycles its fills reach the sink, in order.
fn memory_rig(
    p: MemoryParams,
    line_bytes: u32,
    requests: Vec<Msg>,
    req: LinkSpec,
    resp: LinkSpec,
) -> Vec<u64> {
    let mut rig = Rig::new();
    let (i, o) = (rig.link("req", req), rig.link("resp", resp));
    rig.feed(i, requests);
    let mem = Memory::new(vec![i], vec![o], p, line_bytes);
    rig.unit(Hw::Memory(mem), &[i], &[o]);
    let sink = rig.sink(o);
    rig.run();
    let lines: Vec<u64> = rig
        .got(sink)
        .iter()
        .map(|(_, m)| match m {
            Msg::LineResponse { line } => *line,
            _ => panic!("not a fill"),
        })
        .collect();
    assert!(lines.windows(2).all(|w| w[0] < w[1]), "in order: {lines:?}");
    rig.arrivals(sink)
}

fn mem(latency: u32, bytes_per_cycle: u32, max_in_flight: u32) -> MemoryParams {
    MemoryParams {
        latency,
        bytes_per_cycle,
        max_in_flight,
    }
}

/// Lines of 256 bytes at 64 bytes a cycle, latency 10, four requests on a one-word request
/// link (pushed at 0..3, visible at 1..4). Request 1 takes bus slots 64..319, cycles 1..4: its
/// fill is ready at 4 + 10 = 14 and reaches the sink at 15. The bus is busy until slot 320, so
/// request 2 is accepted at 5 (cycles 5..8, ready 18), request 3 at 9 (ready 22), request 4 at
/// 13 (ready 26): sink 15, 19, 23, 27, one line per 256 / 64 = 4 cycles.
#[test]
fn memory_bus_takes_line_bytes_over_bytes_per_cycle() {
    let at = memory_rig(mem(10, 64, 64), 256, line_requests(4), (16, 1, 1), WIDE);
    assert_eq!(at, [15, 19, 23, 27]);
}

/// Lines of 16 bytes at 64 bytes a cycle: four requests visible together at 1 (request link 4
/// words wide) take slots 64..127, all in cycle 1: every fill is ready at 1 + 10 = 11. On a
/// wide response link all four arrive at 12; on a one-word link one a cycle, 12..15.
#[test]
fn memory_small_lines_share_a_bus_cycle() {
    let at = memory_rig(mem(10, 64, 64), 16, line_requests(4), (16, 1, 4), WIDE);
    assert_eq!(at, [12; 4]);
    let at = memory_rig(
        mem(10, 64, 64),
        16,
        line_requests(4),
        (16, 1, 4),
        (16, 1, 1),
    );
    assert_eq!(at, [12, 13, 14, 15]);
}

/// max_in_flight 2, lines of 64 bytes (one bus cycle), latency 10, four requests visible at 1.
/// Request 1 is accepted at 1 (ready 11), request 2 at 2 (the bus's next cycle; ready 12);
/// then two are in flight. Request 3 is accepted at 11, once fill 1 has left (ready 21), and
/// request 4 at 12 (ready 22). Sink: 12, 13, 22, 23.
#[test]
fn memory_max_in_flight_limits_requests() {
    let at = memory_rig(mem(10, 64, 2), 64, line_requests(4), (16, 1, 4), WIDE);
    assert_eq!(at, [12, 13, 22, 23]);
    // Without the limit: 12, 13, 14, 15.
    let at = memory_rig(mem(10, 64, 64), 64, line_requests(4), (16, 1, 4), WIDE);
    assert_eq!(at, [12, 13, 14, 15]);
}

/// Two requesters, two requests each, lines of 32 bytes at 64 bytes a cycle (two per cycle),
/// latency 10: round robin takes A1 and B1 in cycle 1 (ready 11), A2 and B2 in cycle 2 (ready
/// 12). Each requester's fills reach its sink at 12 and 13.
#[test]
fn memory_serves_requesters_round_robin() {
    let mut rig = Rig::new();
    let (ra, rb) = (rig.link("req a", (16, 1, 4)), rig.link("req b", (16, 1, 4)));
    let (oa, ob) = (rig.link("resp a", WIDE), rig.link("resp b", WIDE));
    rig.feed(ra, line_requests(2));
    rig.feed(rb, line_requests(2));
    let m = Memory::new(vec![ra, rb], vec![oa, ob], mem(10, 64, 64), 32);
    rig.unit(Hw::Memory(m), &[ra, rb], &[oa, ob]);
    let (sa, sb) = (rig.sink(oa), rig.sink(ob));
    rig.run();
    assert_eq!(rig.arrivals(sa), [12, 13]);
    assert_eq!(rig.arrivals(sb), [12, 13]);
}

// ---------------------------------------------------------------------------------------------
// Setup: Σ objects × (transform + cull with setup culling on), then the root to every
// pipeline.

fn setup_rig(name: &str, culling: bool, p: SetupParams, pipelines: usize) -> (Vec<u64>, u32) {
    let s = scene(name);
    let mut a = baseline();
    a.cycle.skips.setup_culling = culling;
    let st = setup(&s, &a);
    let mut rig = Rig::new();
    let outs: Vec<FifoId> = (0..pipelines)
        .map(|i| rig.link(&format!("root{i}"), (1024, 1, 64)))
        .collect();
    rig.unit(
        Hw::Setup(SetupUnit::new(&st, outs.clone(), Vec::new(), p)),
        &[],
        &outs,
    );
    let sinks: Vec<UnitId> = outs.iter().map(|&o| rig.sink(o)).collect();
    rig.run();
    let words = match &rig.got(sinks[0])[0].1 {
        Msg::Root { node, .. } => node.words(),
        _ => panic!("not a root"),
    };
    (sinks.iter().flat_map(|&k| rig.arrivals(k)).collect(), words)
}

/// `calib/slab` (1 object), transform 16 and cull 2: busy cycles 0..17, the root (15 words on
/// a 64-word link) pushed at 18 to both pipelines, visible at 19. Setup culling off: 16
/// cycles, root at 17. `calib/empty-objects` (9 objects) with culling off: 9 × 16 = 144; its
/// root carries 9 objects of one quadric, 4 + 9 + 90 = 103 words, two cycles of the 64-word
/// port (144 and 145): visible at 146.
#[test]
fn setup_costs_objects_times_transform_and_cull() {
    let p = SetupParams {
        transform_cycles_per_object: 16,
        cull_cycles_per_object: 2,
        dispatch_cycles_per_tile: 4,
    };
    assert_eq!(setup_rig("calib/slab", true, p, 2), ([19, 19].to_vec(), 15));
    assert_eq!(setup_rig("calib/slab", false, p, 1), ([17].to_vec(), 15));
    assert_eq!(
        setup_rig("calib/empty-objects", false, p, 1),
        ([146].to_vec(), 103)
    );
}

/// The dynamic mapping's tile queue: `calib/slab` at 32 × 32 (four 16-pixel tiles), two
/// pipelines each asking for three tiles at cycle 0 (visible at 1). Setup takes 18 cycles
/// (0..17); from 18 the queue hands out one tile every 4 cycles, round robin: tile 0 to
/// pipeline 0 at 18, tile 1 to pipeline 1 at 22, tile 2 to 0 at 26, tile 3 to 1 at 30 (each
/// root visible one cycle later); then "no more tiles", which takes no dispatch time, to
/// pipeline 0 at 34 and to pipeline 1 at 35 (one answer a cycle).
#[test]
fn setup_hands_out_a_tile_every_dispatch_cycles_round_robin() {
    let s = {
        let path = repo("configs/scenes/calib/slab.ron");
        let src = std::fs::read_to_string(&path).unwrap();
        Scene::parse(&src, "slab", path.parent().unwrap(), Some((32, 32))).unwrap()
    };
    let mut a = baseline();
    a.cycle.mapping = Mapping::Dynamic;
    a.cycle.tile_size = 16;
    a.cycle.pipelines = 2;
    let st = setup(&s, &a);
    let p = SetupParams {
        transform_cycles_per_object: 16,
        cull_cycles_per_object: 2,
        dispatch_cycles_per_tile: 4,
    };
    let mut rig = Rig::new();
    let outs = [rig.link("root0", WIDE), rig.link("root1", WIDE)];
    let reqs = [rig.link("req0", (16, 1, 4)), rig.link("req1", (16, 1, 4))];
    for r in reqs {
        rig.feed(
            r,
            vec![Msg::TileRequest, Msg::TileRequest, Msg::TileRequest],
        );
    }
    rig.unit(
        Hw::Setup(SetupUnit::new(&st, outs.to_vec(), reqs.to_vec(), p)),
        &reqs,
        &outs,
    );
    let sinks = [rig.sink(outs[0]), rig.sink(outs[1])];
    rig.run();
    let seen = |k: UnitId| -> Vec<(u64, Option<u32>)> {
        rig.got(k)
            .iter()
            .map(|(t, m)| match m {
                Msg::Root { tile, .. } => (*t, *tile),
                Msg::NoMoreTiles => (*t, None),
                _ => panic!("not a tile"),
            })
            .collect()
    };
    assert_eq!(seen(sinks[0]), [(19, Some(0)), (27, Some(2)), (35, None)]);
    assert_eq!(seen(sinks[1]), [(23, Some(1)), (31, Some(3)), (36, None)]);
}

// ---------------------------------------------------------------------------------------------
// Texture unit: a textured item holds the address/filter stage max(⌈taps / taps_per_cycle⌉,
// bank cycles, 1) cycles and is ready latency − 1 cycles after the stage, once its lines are
// filled; misses need one of `outstanding_misses` slots; items leave in order; untextured
// items go around the stage in one cycle with the bypass, else take the stage for a cycle and
// the full latency. Driven with the real memory behind it (pinned above).

struct TexOut {
    /// Cycle each item reached the sink.
    at: Vec<u64>,
    /// The unit's statistics: textured, bypassed, taps, lookups, cache hits, misses, merged
    /// misses, stage cycles.
    stats: Vec<u64>,
}

/// The texture unit of `s` at `a` with parameters `p`, the real memory `m` behind it (lines of
/// `cache_line_texels × texel_bytes` bytes) over 64-word links, so all of an item's requests
/// leave in one cycle and fills return together.
fn texture_rig(
    s: &Scene,
    a: &ArchConfig,
    p: TextureParams,
    bypass: bool,
    m: MemoryParams,
    items: &[Msg],
) -> TexOut {
    let mut a = a.clone();
    a.cycle.units.texture = p;
    let st = setup(s, &a);
    let mut rig = Rig::new();
    let (i, o) = (rig.link("in", WIDE), rig.link("out", WIDE));
    let (req, resp) = (rig.link("req", (64, 1, 64)), rig.link("resp", (64, 1, 64)));
    rig.feed(i, items.to_vec());
    let tex = TextureUnit::new(&st, i, o, (req, resp), p, bypass);
    let t = rig.unit(Hw::Texture(Box::new(tex)), &[i, resp], &[o, req]);
    let line_bytes = p.cache_line_texels * p.texel_bytes;
    let memory = Memory::new(vec![req], vec![resp], m, line_bytes);
    rig.unit(Hw::Memory(memory), &[req], &[resp]);
    let sink = rig.sink(o);
    rig.run();
    let Hw::Texture(tex) = rig.hw(t) else {
        unreachable!()
    };
    TexOut {
        at: rig.arrivals(sink),
        stats: tex.stat_values(),
    }
}

/// One texel per line, so a line is one texel address.
fn tex_params(taps_per_cycle: u32, cache_banks: u32, outstanding_misses: u32) -> TextureParams {
    TextureParams {
        latency: 4,
        taps_per_cycle,
        cache_banks,
        outstanding_misses,
        queue: 16,
        texel_bytes: 4,
        cache_lines: 256,
        cache_line_texels: 1,
        cache_ways: 4,
    }
}

/// Untextured segments of `calib/slab`, all visible at 1. With the bypass they go around the
/// stage: ready at 2, sink 3. Without it each takes the stage for one cycle (1, 2, 3) and the
/// full latency 4 from it: ready at 1 + 1 − 1 + 4 = 5, 6, 7; sink 6, 7, 8.
#[test]
fn texture_bypass_takes_one_cycle_and_no_bypass_the_full_latency() {
    let (s, a) = (scene("calib/slab"), baseline());
    let items: Vec<Msg> = leaves(&setup(&s, &a))[..3].iter().map(work).collect();
    let p = tex_params(4, 4, 8);
    let on = texture_rig(&s, &a, p, true, mem(10, 64, 64), &items);
    assert_eq!(on.at, [3, 3, 3]);
    assert_eq!(on.stats[1], 3, "bypassed");
    let off = texture_rig(&s, &a, p, false, mem(10, 64, 64), &items);
    assert_eq!(off.at, [6, 7, 8]);
    assert_eq!(off.stats[7], 3, "stage cycles");
}

/// Nearest reads of `calib/textured-slab` (one tap, one line each; the first three pixels read
/// three different texels), memory latency 20, lines of 4 bytes (one bus cycle). With one miss
/// slot: item 1 enters at 1 and requests its line at 1; memory takes it at 2, ready 22, the
/// fill is back at 23 and the item (ready since 1 + 1 − 1 + 4 = 5) leaves: sink 24. Item 2's
/// miss waits for the slot: requested at 23, back at 45, sink 46; item 3 at 68. With three
/// slots: items enter at 1, 2, 3 (one stage cycle each), request at 1, 2, 3, fills back at 23,
/// 24, 25, sink 24, 25, 26.
#[test]
fn texture_misses_wait_for_a_miss_slot() {
    let s = scene("calib/textured-slab");
    let mut a = baseline();
    a.algorithm.lod_bias = -20.0;
    let items: Vec<Msg> = leaves(&setup(&s, &a))[..3].iter().map(work).collect();
    let run = |p| texture_rig(&s, &a, p, true, mem(20, 64, 64), &items);
    let one = run(tex_params(4, 4, 1));
    assert_eq!(one.stats[5], 3, "three misses");
    assert_eq!(one.at, [24, 46, 68]);
    assert_eq!(run(tex_params(4, 4, 3)).at, [24, 25, 26]);
}

/// A read of a line still being filled waits for that fill; a read after it hits. Pixel (0, 0)'s
/// nearest read three times (one miss slot, memory latency 20): the first misses at 1 (fill
/// back at 23, sink 24); the second, entering at 2 while the line is in flight, is a merged
/// miss: no request of its own, it leaves with the fill (ready at 2 + 4 = 6, sink 24); the
/// third, pushed at 30 (visible 31), finds the line filled: ready 31 + 1 − 1 + 4 = 35, sink 36.
#[test]
fn texture_read_of_a_line_in_flight_waits_for_its_fill_then_hits() {
    let s = scene("calib/textured-slab");
    let mut a = baseline();
    a.algorithm.lod_bias = -20.0;
    let first = work(&leaves(&setup(&s, &a))[0]);
    let mut a2 = a.clone();
    let p = tex_params(4, 4, 1);
    a2.cycle.units.texture = p;
    let st = setup(&s, &a2);
    let mut rig = Rig::new();
    let (i, o) = (rig.link("in", WIDE), rig.link("out", WIDE));
    let (req, resp) = (rig.link("req", (64, 1, 64)), rig.link("resp", (64, 1, 64)));
    rig.source(i, vec![(0, first.clone()), (0, first.clone()), (30, first)]);
    let tex = TextureUnit::new(&st, i, o, (req, resp), p, true);
    let t = rig.unit(Hw::Texture(Box::new(tex)), &[i, resp], &[o, req]);
    let memory = Memory::new(vec![req], vec![resp], mem(20, 64, 64), 4);
    rig.unit(Hw::Memory(memory), &[req], &[resp]);
    let sink = rig.sink(o);
    rig.run();
    assert_eq!(rig.arrivals(sink), [24, 24, 36]);
    let Hw::Texture(tex) = rig.hw(t) else {
        unreachable!()
    };
    // lookups, hits, misses, merged misses.
    assert_eq!(&tex.stat_values()[3..7], [3, 1, 1, 1]);
}

/// Bilinear reads (the texture of `calib/textured-slab` switched to Bilinear): 4 taps, 4
/// texels (x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1) of a 64-texel-wide level; with one
/// texel per line, the line is the texel address and its bank is address mod banks. With 4
/// banks the two texels of a column share a bank (64 ≡ 0 mod 4): 2 bank cycles; with 1 bank,
/// 4. Memory latency 1: an item's four misses leave together and are back 3 cycles after it
/// entered, before its latency is over, so only the stage matters. Three items visible at 1:
/// - taps_per_cycle 1, 4 banks: max(4, 2, 1) = 4 cycles each: enter 1, 5, 9, ready
///   1 + 4 − 1 + 4 = 8, 12, 16, sink 9, 13, 17;
/// - taps_per_cycle 4, 4 banks: max(1, 2, 1) = 2: enter 1, 3, 5, sink 7, 9, 11;
/// - taps_per_cycle 4, 1 bank: max(1, 4, 1) = 4: sink 9, 13, 17.
#[test]
fn texture_stage_holds_an_item_for_taps_or_bank_conflicts() {
    let mut s = scene("calib/textured-slab");
    s.textures[0].filter = Filter::Bilinear;
    let mut a = baseline();
    a.algorithm.lod_bias = -20.0;
    let items: Vec<Msg> = leaves(&setup(&s, &a))[..3].iter().map(work).collect();
    let run = |p| texture_rig(&s, &a, p, true, mem(1, 64, 64), &items);
    let taps = run(tex_params(1, 4, 16));
    assert_eq!((taps.stats[2], taps.stats[3]), (12, 12), "taps, lookups");
    assert_eq!(taps.at, [9, 13, 17]);
    assert_eq!(taps.stats[7], 12, "stage cycles");
    let banks = run(tex_params(4, 4, 16));
    assert_eq!(banks.at, [7, 9, 11]);
    assert_eq!(banks.stats[7], 6, "stage cycles");
    assert_eq!(run(tex_params(4, 1, 16)).at, [9, 13, 17]);
}

// ---------------------------------------------------------------------------------------------
// Accumulator: one item enters the `latency`-stage pipeline per cycle, in order; an item of a
// pixel enters `latency` cycles after that pixel's previous item (1 with forwarding); the done
// message of an ε-terminated pixel leaves when T is written, `latency − 1` cycles after entry;
// the frame buffer lives in tiles, `tile_buffer_tiles` on chip; at frame end, once the
// pipeline has drained (the end-of-frame marker entered plus `latency`), each own tile is
// resolved at `resolve_pixels_per_cycle` and written out, and the frame ends when memory has
// acknowledged the last write.

/// Leaves of `calib/fog-wall` (one dense uniform segment per pixel) by pixel (x, y).
struct Fog {
    scene: Scene,
    leaves: Vec<Leaf>,
}

impl Fog {
    fn new() -> Fog {
        let scene = scene("calib/fog-wall");
        let leaves = leaves(&setup(&scene, &baseline()));
        assert_eq!(leaves.len(), 256);
        Fog { scene, leaves }
    }

    fn leaf(&self, x: u32, y: u32) -> &Leaf {
        self.leaves.iter().find(|l| l.xy() == (x, y)).unwrap()
    }
}

/// How an item of the accumulator test is made.
#[derive(Clone, Copy)]
enum Item {
    /// A segment with no medium (its media have no density there): it accumulates nothing
    /// but takes its pipeline slot and its pixel's hazard like any item.
    Empty(u32, u32),
    /// The pixel's dense segment with its medium (the texture unit's step): T falls below ε,
    /// the pixel is done and a done message goes back.
    Dense(u32, u32),
}

struct AccOut {
    /// Cycles the done messages reached the sink, with their pixels.
    done: Vec<(u64, (u32, u32))>,
    cycles: u64,
    /// items, segments, dropped_in_flight, order_violations, resolved_pixels, tiles_allocated,
    /// tile_loads, tile_writebacks.
    stats: Vec<u64>,
}

fn acc(latency: u32, forwarding: bool, tile_buffer_tiles: u32) -> AccumulatorParams {
    AccumulatorParams {
        latency,
        forwarding,
        done_buffer: 64,
        resolve_pixels_per_cycle: 64,
        tile_buffer_tiles,
        pixel_state_bytes: 8,
        pixel_out_bytes: 4,
    }
}

/// The accumulator of `calib/fog-wall` (16 × 16 pixels, one pipeline, tiles of `tile` pixels)
/// fed `items` then the end of frame, all visible at 1; its done messages over a feedback link
/// of latency 2 and width 1 (the baseline's), and the real memory `m` over one-word links of
/// latency 1.
fn accumulator_rig(
    fog: &Fog,
    p: AccumulatorParams,
    tile: u32,
    m: MemoryParams,
    items: &[Item],
) -> AccOut {
    let a = baseline();
    let st = setup(&fog.scene, &a);
    let mut rig = Rig::new();
    let input = rig.link("in", WIDE);
    let done = rig.link("done", (32, 2, 1));
    let (req, resp) = (
        rig.link("fb req", (16, 1, 1)),
        rig.link("fb resp", (16, 1, 1)),
    );
    let mut msgs: Vec<Msg> = items
        .iter()
        .map(|&it| {
            let (x, y, dense) = match it {
                Item::Empty(x, y) => (x, y, false),
                Item::Dense(x, y) => (x, y, true),
            };
            let leaf = fog.leaf(x, y);
            let mut w = Work::new(leaf.clone());
            if dense {
                w.set_medium(st.sample_media(leaf, &mut NoCount));
                assert!(w.has_medium());
            }
            Msg::Work(w)
        })
        .collect();
    msgs.push(Msg::EndOfFrame);
    rig.feed(input, msgs);
    let links = accumulator::Links {
        input,
        done,
        mem_req: req,
        mem_resp: resp,
    };
    let unit = Accumulator::new(&st, links, p, whole_screen(tile));
    let u = rig.unit(
        Hw::Accumulator(Box::new(unit)),
        &[input, resp],
        &[done, req],
    );
    rig.unit(
        Hw::Memory(Memory::new(vec![req], vec![resp], m, 64)),
        &[req],
        &[resp],
    );
    let sink = rig.sink(done);
    let cycles = rig.run();
    let Hw::Accumulator(unit) = rig.hw(u) else {
        unreachable!()
    };
    AccOut {
        done: rig
            .got(sink)
            .iter()
            .map(|(t, m)| match m {
                Msg::Done { x, y } => (*t, (*x, *y)),
                _ => panic!("not a done message"),
            })
            .collect(),
        cycles,
        stats: unit.stat_values(),
    }
}

/// Memory for the accumulator tests: latency 10, 1024 bytes a cycle (the 16 × 16 frame's
/// 1024-byte write-out takes one bus cycle).
const FB_MEM: MemoryParams = MemoryParams {
    latency: 10,
    bytes_per_cycle: 1024,
    max_in_flight: 64,
};

/// The frame end with one 16 × 16 tile, resolve 64 pixels a cycle, memory `FB_MEM`: the end
/// of frame enters at e, the pipeline has drained at e + L; the tile's 256 pixels take 4
/// cycles (e + L .. e + L + 3); its write-out (256 × 4 bytes) is pushed in the last of them,
/// reaches memory 1 cycle later (e + L + 4), takes one bus cycle, is acknowledged 10 cycles
/// after it (e + L + 14) and the acknowledgement is back at e + L + 15: the accumulator is
/// done then, and the frame ends one cycle later, e + L + 16.
fn frame_end(e: u64, latency: u64) -> u64 {
    e + latency + 4 + 1 + 10 + 1
}

/// Latency 4, no forwarding: pixel (0, 0) receives three empty segments and its dense one,
/// all visible at 1. They enter at 1, 5, 9, 13 (each waits for the previous one's T, written
/// 4 cycles after its entry); the dense one's T is written at 13 + 3 = 16, its done message
/// leaves then and arrives 2 cycles later, at 18. The end of frame enters at 14: the frame
/// ends at 14 + 4 + 16 = 34.
#[test]
fn accumulator_items_of_one_pixel_wait_for_t_without_forwarding() {
    let fog = Fog::new();
    let items = [
        Item::Empty(0, 0),
        Item::Empty(0, 0),
        Item::Empty(0, 0),
        Item::Dense(0, 0),
    ];
    let r = accumulator_rig(&fog, acc(4, false, 64), 16, FB_MEM, &items);
    assert_eq!(r.done, [(18, (0, 0))]);
    assert_eq!(r.cycles, frame_end(14, 4));
    assert_eq!(r.cycles, 34);
    // items, segments, dropped, resolved pixels (the four copies of one leaf also count as
    // order violations: each starts at the depth the previous one ended).
    let st = &r.stats;
    assert_eq!([st[0], st[1], st[2], st[4]], [4, 4, 0, 256]);
}

/// The same items with forwarding enter at 1, 2, 3, 4: done message at 4 + 3 + 2 = 9; the
/// end of frame enters at 5, the frame ends at 5 + 4 + 16 = 25.
#[test]
fn accumulator_forwarding_takes_one_item_of_a_pixel_per_cycle() {
    let fog = Fog::new();
    let items = [
        Item::Empty(0, 0),
        Item::Empty(0, 0),
        Item::Empty(0, 0),
        Item::Dense(0, 0),
    ];
    let r = accumulator_rig(&fog, acc(4, true, 64), 16, FB_MEM, &items);
    assert_eq!(r.done, [(9, (0, 0))]);
    assert_eq!(r.cycles, 25);
}

/// Items of four different pixels, latency 4, no forwarding: one a cycle, entering at 1..4;
/// done messages leave at 4..7 and arrive at 6..9 (the feedback link carries one a cycle).
/// Interleaving two pixels, (0, 0), (1, 0), (0, 0), (1, 0): the second item of each pixel waits
/// for its T: entries 1, 2, 5, 6, done messages at 5 + 3 + 2 = 10 and 11, end of frame at 7,
/// frame end 27.
#[test]
fn accumulator_items_of_different_pixels_enter_one_per_cycle() {
    let fog = Fog::new();
    let four = [
        Item::Dense(0, 0),
        Item::Dense(1, 0),
        Item::Dense(0, 1),
        Item::Dense(1, 1),
    ];
    let r = accumulator_rig(&fog, acc(4, false, 64), 16, FB_MEM, &four);
    let at: Vec<u64> = r.done.iter().map(|d| d.0).collect();
    assert_eq!(at, [6, 7, 8, 9]);
    assert_eq!(r.cycles, 25);
    let two = [
        Item::Empty(0, 0),
        Item::Empty(1, 0),
        Item::Dense(0, 0),
        Item::Dense(1, 0),
    ];
    let r = accumulator_rig(&fog, acc(4, false, 64), 16, FB_MEM, &two);
    assert_eq!(r.done, [(10, (0, 0)), (11, (1, 0))]);
    assert_eq!(r.cycles, 27);
}

/// An item for a pixel already done is dropped, but it still entered the pipeline behind the
/// previous item of its pixel: dense (0, 0) at 1 (done message at 1 + 3 + 2 = 6), an empty
/// segment of (0, 0) at 5 (dropped), end of frame at 6, frame end 26. Latency 8 instead: the
/// done message at 1 + 7 + 2 = 10, the dropped item at 9, end of frame 10, frame end 10 + 8 +
/// 16 = 34.
#[test]
fn accumulator_drops_items_of_done_pixels_after_their_hazard() {
    let fog = Fog::new();
    let items = [Item::Dense(0, 0), Item::Empty(0, 0)];
    let r = accumulator_rig(&fog, acc(4, false, 64), 16, FB_MEM, &items);
    assert_eq!(r.done, [(6, (0, 0))]);
    assert_eq!(r.cycles, 26);
    assert_eq!(&r.stats[..3], [2, 1, 1], "items, segments, dropped");
    let r = accumulator_rig(&fog, acc(8, false, 64), 16, FB_MEM, &items);
    assert_eq!(r.done, [(10, (0, 0))]);
    assert_eq!(r.cycles, 34);
}

/// The resolve takes ⌈tile pixels / resolve_pixels_per_cycle⌉ cycles per tile and the write-out
/// ⌈tile pixels × pixel_out_bytes / bytes_per_cycle⌉ bus cycles. One item (1 cycle), end of
/// frame at 2, drained at 6:
/// - 4 pixels a cycle: 256 / 4 = 64 resolve cycles (6..69), the write request reaches memory at
///   70, 1024 bytes at 64 a cycle take 16 bus cycles (70..85), the acknowledgement is ready at
///   95 and back at 96: frame end 97;
/// - 64 pixels a cycle, 1024 bytes a cycle: 4 + 1 bus cycle: frame end 6 + 4 + 1 + 10 + 1 = 22.
#[test]
fn accumulator_resolve_and_write_out_follow_their_rates() {
    let fog = Fog::new();
    let items = [Item::Empty(0, 0)];
    let mut p = acc(4, false, 64);
    p.resolve_pixels_per_cycle = 4;
    let slow = MemoryParams {
        bytes_per_cycle: 64,
        ..FB_MEM
    };
    assert_eq!(accumulator_rig(&fog, p, 16, slow, &items).cycles, 97);
    let r = accumulator_rig(&fog, acc(4, false, 64), 16, FB_MEM, &items);
    assert_eq!(r.cycles, frame_end(2, 4));
    assert_eq!(r.cycles, 22);
}

/// Frame-buffer tiles: 8 × 8-pixel tiles (4 in the frame, tile t = 2·⌊y/8⌋ + ⌊x/8⌋), one on
/// chip, 8 bytes of state per pixel (512 per tile), 4 per pixel out (256 per tile); memory of
/// latency 10 at 256 bytes a cycle (a tile's state: 2 bus cycles); latency 4, no forwarding.
/// Items: empty (0, 0) (tile 0), empty (8, 0) (tile 1), dense (1, 0) (tile 0 again).
/// - 1: (0, 0) enters; tile 0 is touched for the first time: on chip at once.
/// - 2: (8, 0) enters; tile 1 takes the one place: tile 0 is written back (request at 2,
///   bus cycles 3 and 4, acknowledged at 14, back at 15).
/// - 3: (1, 0) needs tile 0, written back: tile 1 is written back and tile 0 read again. The two
///   requests share the one-word link: the write at 3, the read at 4. Memory: the write gets
///   the bus at 5 and 6 (ready 16), the read at 7 and 8 (ready 18, back at 19).
/// - 19: tile 0 is on chip, (1, 0) enters; its done message leaves at 22 and arrives at 24.
/// - 20: the end of frame enters; drained at 24. Resolve order: on-chip tiles (0), untouched
///   ones (2, 3), written-back ones (1). 24: tile 0 resolved (64 pixels in one cycle), its
///   write-out (256 bytes) requested: memory at 25, ready 35. 25: tile 1 is read ahead into
///   the freed place (request at 25), tile 2 resolved (write-out pushed at 26: one word a
///   cycle). 26: tile 3 resolved (write-out pushed at 27). Memory: read of tile 1 at 26 and 27
///   (ready 37, back at 38), write-outs of tiles 2 and 3 at 28 and 29 (ready 38 and 39).
/// - 38: tile 1 is back and resolved; its write-out reaches memory at 39, ready 49, back at 50:
///   the last acknowledgement; the frame ends at 51.
#[test]
fn accumulator_tile_buffer_writes_back_reads_again_and_resolves_in_order() {
    let fog = Fog::new();
    let m = MemoryParams {
        latency: 10,
        bytes_per_cycle: 256,
        max_in_flight: 64,
    };
    let items = [Item::Empty(0, 0), Item::Empty(8, 0), Item::Dense(1, 0)];
    let r = accumulator_rig(&fog, acc(4, false, 1), 8, m, &items);
    assert_eq!(r.done, [(24, (1, 0))]);
    assert_eq!(r.cycles, 51);
    // Tiles started on chip: 0 and 1; read back: 0 (for the item) and 1 (to resolve);
    // written back: 0 and 1.
    assert_eq!(&r.stats[5..], [2, 2, 2]);
}

// ---------------------------------------------------------------------------------------------
// Subdivision: expanding a node takes max(1, ⌈u / coeff_updates_per_cycle⌉ + ⌈e /
// centre_evals_per_cycle⌉) cycles (u = 10 × quadrics of every child made, e = centre
// evaluations), results written back when it ends; a culled node costs one cycle; nodes with
// something to test go to the evaluator first (here a stand-in answering at once).

struct SubOut {
    /// Cycles the leaves reached the sink (the end of frame excluded).
    leaves: Vec<u64>,
    /// The end of frame's cycle.
    eof: u64,
    cycles: u64,
    /// expansions, coeff_updates, centre_evals, expand_cycles, discards, ...
    stats: Vec<u64>,
}

fn subdivision_rig(
    s: &Scene,
    a: &ArchConfig,
    root: Node,
    p: SubdivisionParams,
    done: Vec<(u64, Msg)>,
) -> SubOut {
    let st = setup(s, a);
    let mut rig = Rig::new();
    let from_setup = rig.link("root", WIDE);
    let (to_ev, from_ev) = (rig.link("to ev", WIDE), rig.link("from ev", WIDE));
    let to_tex = rig.link("to tex", (64, 1, 8));
    let done_link = rig.link("done", (32, 1, 4));
    let tile_request = rig.link("tile request", WIDE);
    rig.feed(from_setup, vec![root_msg(&root)]);
    rig.source(done_link, done);
    let links = subdivision::Links {
        from_setup,
        to_evaluator: to_ev,
        from_evaluator: from_ev,
        to_texture: to_tex,
        done: done_link,
        tile_request,
    };
    let share = whole_screen(16);
    let sub = Subdivision::new(&st, links, share, p, a.cycle.skips.bound_test_culling);
    let u = rig.unit(
        Hw::Subdivision(Box::new(sub)),
        &[from_setup, from_ev, done_link],
        &[to_ev, to_tex, tile_request],
    );
    // The static mapping never asks for a tile.
    let tile_sink = rig.sink(tile_request);
    let oracle = Oracle {
        setup: &st,
        input: to_ev,
        output: from_ev,
        held: VecDeque::new(),
    };
    rig.e
        .add_unit("oracle", U::Oracle(oracle), &[to_ev], &[from_ev])
        .unwrap();
    let sink = rig.sink(to_tex);
    let cycles = rig.run();
    assert!(rig.got(tile_sink).is_empty());
    let got = rig.got(sink);
    let (last, rest) = got.split_last().unwrap();
    assert!(matches!(last.1, Msg::EndOfFrame));
    assert!(rest.iter().all(|g| matches!(g.1, Msg::Work(_))));
    let Hw::Subdivision(sub) = rig.hw(u) else {
        unreachable!()
    };
    SubOut {
        leaves: rest.iter().map(|g| g.0).collect(),
        eof: last.0,
        cycles,
        stats: sub.stat_values(),
    }
}

/// The baseline's subdivision stage (stated here: the figures below assume these values) with
/// `coeff_updates_per_cycle` adders.
fn sub_params(coeff_updates_per_cycle: u32) -> SubdivisionParams {
    SubdivisionParams {
        stack_words: 32768,
        coeff_updates_per_cycle,
        centre_evals_per_cycle: 1,
        issue_width: 2,
        outstanding: 8,
        issue_window: 48,
        leaf_buffer: 16,
    }
}

/// The root of `s` after its test (the evaluator's step done ahead).
fn tested_root(st: &Setup<'_>) -> Node {
    let mut root = st.root(&mut NoCount);
    st.test(&mut root, &mut NoCount, &mut Counters::default());
    root
}

/// Leaf k (in depth-first order) of a 16 × 16 quadtree whose every expansion takes one cycle,
/// root visible at 1: node i of the depth-first order is expanded at cycle 1 + i and written
/// back at 2 + i, its leaf visible at 3 + i. Before pixel k come k pixels and the internal
/// nodes whose subtree starts at or before it: the root, ⌊k/64⌋ + 1 nodes of side 8, ⌊k/16⌋ + 1
/// of side 4, ⌊k/4⌋ + 1 of side 2. So leaf k arrives at k + 7 + ⌊k/64⌋ + ⌊k/16⌋ + ⌊k/4⌋.
fn quadtree_leaf(k: u64) -> u64 {
    k + 7 + k / 64 + k / 16 + k / 4
}

/// `calib/slab`'s tested root: the medium inside, nothing to test or carry, so every one of
/// the 341 expansions takes one cycle (max(1, 0 + 0)) and nothing goes to the evaluator. The
/// 256 leaves arrive at `quadtree_leaf(k)`, the first at 7, the last at 343; the end of frame
/// leaves with the last leaf; the frame ends at 344.
#[test]
fn subdivision_expands_one_node_per_cycle_without_coefficients() {
    let (s, a) = (scene("calib/slab"), baseline());
    let root = tested_root(&setup(&s, &a));
    assert!(!root.needs_test());
    let r = subdivision_rig(&s, &a, root, sub_params(160), vec![]);
    let want: Vec<u64> = (0..256).map(quadtree_leaf).collect();
    assert_eq!(r.leaves, want);
    assert_eq!((r.eof, r.cycles), (343, 344));
    assert_eq!(&r.stats[..5], [341, 0, 0, 341, 0]);
}

/// A node culled by the done-mask costs one cycle: pixels (0, 0), (1, 0), (0, 1), (1, 1) are
/// done (messages visible at 1). The first side-2 node is discarded at 4 instead of taking 5
/// expansions (itself and its four pixels): every later leaf arrives 4 cycles earlier, the
/// first of them (k = 4) at 12 − 4 = 8, the last at 339.
#[test]
fn subdivision_discards_a_culled_node_in_one_cycle() {
    let (s, a) = (scene("calib/slab"), baseline());
    let root = tested_root(&setup(&s, &a));
    let done = [(0, 0), (1, 0), (0, 1), (1, 1)]
        .into_iter()
        .map(|(x, y)| (0, Msg::Done { x, y }))
        .collect();
    let r = subdivision_rig(&s, &a, root, sub_params(160), done);
    let want: Vec<u64> = (4..256).map(|k| quadtree_leaf(k) - 4).collect();
    assert_eq!(r.leaves, want);
    assert_eq!(r.eof, 339);
    assert_eq!((r.stats[0], r.stats[4]), (336, 1), "expansions, discards");
}

/// Coefficient updates: `calib/empty-objects` (bound-test culling off) keeps eight empty
/// objects of one quadric in every node, so a node's four children cost 4 × 8 × 10 = 320
/// updates: ⌈320 / 160⌉ = 2 cycles at the default rate, ⌈320 / 40⌉ = 8 at 40. Every node
/// needs a test: issued when written back, at the stand-in the next cycle, its result back
/// the cycle after (2 cycles). The root (visible and issued at 1) is back at 3; each of the 4
/// levels above the pixels then takes 2 + e cycles to the write-back of its front child, so
/// the first side-2 node is written back at 1 + 4 (2 + e); its front pixel is back 2 cycles
/// later, expanded in one cycle (a leaf: no child, no centre evaluation), written back and
/// visible 2 cycles after that: the first leaf arrives at 4e + 13: 21 at e = 2, 45 at e = 8.
#[test]
fn subdivision_expansion_costs_coefficient_updates_over_their_rate() {
    let (s, a) = (scene("calib/empty-objects"), empty_objects_arch());
    let root = setup(&s, &a).root(&mut NoCount);
    let run = |cpc| subdivision_rig(&s, &a, root.clone(), sub_params(cpc), vec![]);
    let fast = run(160);
    assert_eq!(fast.leaves[0], 21);
    // 85 internal nodes × 2 cycles + 256 pixels × 1, over 27 200 updates.
    assert_eq!(&fast.stats[..4], [341, 27_200, 0, 85 * 2 + 256]);
    let slow = run(40);
    assert_eq!(slow.leaves[0], 45);
    assert_eq!(slow.stats[3], 85 * 8 + 256);
}
