//! Calibration micro-scenes (`configs/scenes/calib/`): tiny frames whose whole cycle count
//! follows by hand from the documented cost formulas (`docs/ARCHITECTURES.md`, "Cost of each
//! unit"), each on an architecture built here from `configs/arch/baseline.ron` with the
//! parameters that make one unit the bottleneck. Every test states its derivation, computes
//! the hand figure from the architecture's parameters (so the same derivation gives the figure
//! after a parameter moves) and asserts the model within 2 % of it; the parameter-move tests
//! assert that the model's figure moves by the hand-derived amount, within 2 % of that amount.
//! Today every figure here is met to the cycle; the tolerance leaves room for harmless
//! one-cycle changes, not for a cost that stops following its formula.
//!
//! Shared arithmetic (baseline links: latency 1 except the done feedback's 2):
//! - `hop(w, link)`: an item of w words pushed on an idle link of width W and latency l is
//!   visible ⌈w / W⌉ − 1 + l cycles later.
//! - The root: setup spends objects × (transform + cull) cycles (cycles 0 .. S − 1) and pushes
//!   the root at S; it reaches the subdivision stage after one hop, is issued at once and
//!   reaches the evaluator after another; its b bounds take ⌈b / lanes⌉ cycles, its classes
//!   leave `latency` cycles after the last and hop back: `root_back`.
//! - A leaf written back by the subdivision stage at W: a segment goes around the texture
//!   stage (bypass, one cycle) and through the shader (one cycle): with one-cycle hops it
//!   enters the accumulator at W + 5; the end of frame, sent behind the last leaf, enters one
//!   cycle after it.
//! - `frame_end(eof)`: the pipeline has drained at eof + accumulator latency; the tiles (all on
//!   chip here) are resolved one after another at `resolve_pixels_per_cycle`; the last tile's
//!   write-out (its pixels × `pixel_out_bytes`) is requested in its last resolve cycle, hops
//!   to memory, takes its bus cycles, is acknowledged `memory.latency` cycles after the last
//!   one and hops back; the accumulator is done then and the frame ends one cycle later.

mod support;
use support::*;

use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::Setup;
use vv_pipeline::timing::{
    AccumulatorParams, EvaluatorParams, LinkConfig, Mapping, MemoryParams, ShaderParams,
    SkipsConfig, SubdivisionParams, TextureParams,
};
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

/// `configs/arch/baseline.ron` with every timing parameter the derivations use set to the
/// value they assume (the baseline's own when this was written), so that the figures pin the
/// cost formulas rather than the file: one pipeline, 16-pixel tiles; setup 16 + 2 cycles per
/// object; 160 coefficient updates a cycle, issue 2 nodes a cycle, 8 outstanding; 4 evaluator
/// lanes of latency 4; texture latency 4, 4 taps a cycle; shader latency 6, a hit a cycle;
/// accumulator latency 4 without forwarding, 4 pixels resolved a cycle, 16 tiles on chip, 4
/// bytes out per pixel; memory latency 100, 64 bytes a cycle; links of latency 1 (the done
/// feedback 2), 64 words wide to and from the evaluator and from setup, 8 to the texture unit,
/// 16 after it, one word to and from memory. Every skip on.
fn baseline() -> ArchConfig {
    let mut a = ArchConfig::load(&root().join("configs/arch/baseline.ron")).unwrap();
    let c = &mut a.cycle;
    c.pipelines = 1;
    c.tile_size = 16;
    c.mapping = Mapping::Diagonal;
    c.skips = SkipsConfig {
        setup_culling: true,
        bound_test_culling: true,
        texture_bypass: true,
        smart_ticking: true,
    };
    let u = &mut c.units;
    u.setup.transform_cycles_per_object = 16;
    u.setup.cull_cycles_per_object = 2;
    u.subdivision = SubdivisionParams {
        stack_words: 32768,
        coeff_updates_per_cycle: 160,
        centre_evals_per_cycle: 1,
        issue_width: 2,
        outstanding: 8,
        issue_window: 48,
        leaf_buffer: 16,
    };
    u.evaluator = EvaluatorParams {
        lanes: 4,
        latency: 4,
        result_buffer: 8,
    };
    u.texture = TextureParams {
        latency: 4,
        taps_per_cycle: 4,
        cache_banks: 4,
        outstanding_misses: 8,
        queue: 16,
        texel_bytes: 4,
        cache_lines: 256,
        cache_line_texels: 16,
        cache_ways: 4,
    };
    u.shader = ShaderParams {
        latency: 6,
        cycles_per_hit: 1,
        queue: 8,
    };
    u.accumulator = AccumulatorParams {
        latency: 4,
        forwarding: false,
        done_buffer: 64,
        resolve_pixels_per_cycle: 4,
        tile_buffer_tiles: 16,
        pixel_state_bytes: 8,
        pixel_out_bytes: 4,
    };
    u.memory = MemoryParams {
        latency: 100,
        bytes_per_cycle: 64,
        max_in_flight: 64,
    };
    let link = |capacity, latency, width| LinkConfig {
        capacity,
        latency,
        width,
    };
    let l = &mut c.links;
    l.setup_to_subdivision = link(1024, 1, 64);
    l.subdivision_to_evaluator = link(1024, 1, 64);
    l.evaluator_to_subdivision = link(1024, 1, 64);
    l.subdivision_to_texture = link(64, 1, 8);
    l.texture_to_shader = link(128, 1, 16);
    l.shader_to_accumulator = link(128, 1, 16);
    l.done_feedback = link(32, 2, 1);
    l.memory_request = link(16, 1, 1);
    l.memory_response = link(16, 1, 1);
    l.accumulator_to_memory = link(16, 1, 1);
    l.memory_to_accumulator = link(16, 1, 1);
    a
}

/// A calibration scene, at its own size or at `size`×`size`.
fn calib(name: &str, size: Option<u32>) -> Scene {
    let path = root().join(format!("configs/scenes/calib/{name}.ron"));
    let src = std::fs::read_to_string(&path).unwrap();
    Scene::parse(&src, name, path.parent().unwrap(), size.map(|s| (s, s))).unwrap()
}

fn run(s: &Scene, a: &ArchConfig) -> vv_cycle::CycleRun {
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(s, a, &mut reg).unwrap();
    vv_cycle::run(&setup).unwrap()
}

/// A unit's declared statistic.
fn stat(r: &vv_cycle::CycleRun, unit: &str, name: &str) -> u64 {
    r.units[unit].stats[name]
}

/// The model's figure is within 2 % of the hand figure.
fn within_2pc(what: &str, model: i64, hand: i64) {
    eprintln!("{what}: hand {hand}, model {model}");
    let tol = (hand.abs() as f64 * 0.02).max(1.0);
    assert!(
        ((model - hand) as f64).abs() <= tol,
        "{what}: model {model} vs hand {hand} (more than 2 % apart)"
    );
}

/// Cycles from pushing an item of `words` words on an idle link to its visibility.
fn hop(words: u64, l: LinkConfig) -> u64 {
    words.div_ceil(l.width.into()) - 1 + u64::from(l.latency)
}

/// The cycle the root's classes reach the subdivision stage (see the module comment).
fn root_back(a: &ArchConfig, objects: u64, root_words: u64, bounds: u64, result: u64) -> u64 {
    let c = &a.cycle;
    let (su, ev, l) = (c.units.setup, c.units.evaluator, c.links);
    let per = su.transform_cycles_per_object
        + if c.skips.setup_culling {
            su.cull_cycles_per_object
        } else {
            0
        };
    objects * u64::from(per)
        + hop(root_words, l.setup_to_subdivision)
        + hop(root_words, l.subdivision_to_evaluator)
        + bounds.div_ceil(ev.lanes.into())
        - 1
        + u64::from(ev.latency)
        + hop(result, l.evaluator_to_subdivision)
}

/// Cycles from a segment's write-back to its accumulator entry (bypass and one shader cycle).
fn segment_path(a: &ArchConfig) -> u64 {
    let l = a.cycle.links;
    // A segment is 4 words, 9 once the texture unit added its medium.
    hop(4, l.subdivision_to_texture)
        + 1
        + hop(9, l.texture_to_shader)
        + 1
        + hop(9, l.shader_to_accumulator)
}

/// The frame's last cycle + 1 when the end of frame entered the accumulator at `eof` (one
/// pipeline, every tile on chip; see the module comment).
fn frame_end(a: &ArchConfig, w: u32, h: u32, eof: u64) -> u64 {
    let c = &a.cycle;
    let (acc, m, t) = (c.units.accumulator, c.units.memory, c.tile_size);
    assert!(c.pipelines == 1 && (w.div_ceil(t) * h.div_ceil(t)) <= acc.tile_buffer_tiles);
    let mut tiles = Vec::new();
    for ty in 0..h.div_ceil(t) {
        for tx in 0..w.div_ceil(t) {
            tiles.push(u64::from(t.min(w - tx * t) * t.min(h - ty * t)));
        }
    }
    let resolve: u64 = tiles
        .iter()
        .map(|px| px.div_ceil(acc.resolve_pixels_per_cycle.into()))
        .sum();
    let bytes = tiles.last().unwrap() * u64::from(acc.pixel_out_bytes);
    eof + u64::from(acc.latency) + resolve - 1
        + hop(1, c.links.accumulator_to_memory)
        + bytes.div_ceil(m.bytes_per_cycle.into())
        - 1
        + u64::from(m.latency)
        + hop(1, c.links.memory_to_accumulator)
        + 1
}

/// Nodes of a full quadtree over a side × side image: Σ 4^l for l = 0 ..= log2 side.
fn quadtree_nodes(side: u64) -> u64 {
    (4 * side * side - 1) / 3
}

// ---------------------------------------------------------------------------------------------

/// `slab` — a uniform translucent medium filling the view volume, on the calibration
/// baseline: the subdivision-bound figure.
///
/// The root (1 object, 1 quadric: 4 + 1 + 10 = 15 words) is tested once (1 bound) and found
/// inside; from then on no node carries coefficients, so each of the side² pixels' quadtree
/// nodes, E = (4·side² − 1)/3, expands in max(1, 0 + 0) = 1 cycle, back to back, and nothing
/// else is ever tested. Root classes (5 words) back at
/// F = 1 × (16 + 2) + 1 + 1 + 0 + 4 + 1 = 25; expansions F .. F + E − 1; the last pixel's
/// segment is written back at F + E and enters the accumulator 5 cycles later, the end of frame
/// at F + E + 6. 16 × 16 (one 16-pixel tile): E = 341, end of frame at 372, drained at 376,
/// resolve 256 / 4 = 64 cycles (376 .. 439), write-out of 256 × 4 bytes requested at 439, at
/// memory at 440, 16 bus cycles (440 .. 455), acknowledged at 555, back at 556: 557 cycles.
/// 32 × 32 (four tiles): E = 1365, end of frame at 1396, resolve 4 × 64 = 256, the last tile's
/// write-out as before: 1396 + 4 + 256 − 1 + 1 + 16 − 1 + 100 + 1 + 1 = 1773.
#[test]
fn slab_is_subdivision_bound_one_cycle_per_node() {
    let a = baseline();
    for side in [16u32, 32] {
        let r = run(&calib("slab", Some(side)), &a);
        let e = quadtree_nodes(side.into());
        assert_eq!(stat(&r, "p0.subdivision", "expansions"), e);
        assert_eq!(stat(&r, "p0.subdivision", "expand_cycles"), e);
        assert_eq!(r.work.nodes.quadric_bounds, 1);
        assert_eq!(r.work.nodes.uniform_segments, u64::from(side * side));
        let f = root_back(&a, 1, 15, 1, 5);
        assert_eq!(f, 25);
        let hand = frame_end(&a, side, side, f + e + segment_path(&a) + 1);
        within_2pc(&format!("slab {side}x{side}"), r.cycles as i64, hand as i64);
        assert_eq!(hand, if side == 16 { 557 } else { 1773 });
    }
}

/// `fog-wall` — the slab made dense: every pixel's one segment drives T below ε, so every
/// pixel sends a done message back (one a cycle at most, as segments enter one a cycle: the
/// one-word feedback link never fills). The pixels are already behind the subdivision stage,
/// so the messages save nothing and cost nothing: the slab's 557 cycles.
#[test]
fn fog_wall_done_messages_cost_nothing() {
    let a = baseline();
    let r = run(&calib("fog-wall", None), &a);
    assert_eq!(r.work.nodes.early_terminated_pixels, 256);
    assert_eq!(r.work.dropped_in_flight, 0);
    let hand = frame_end(
        &a,
        16,
        16,
        root_back(&a, 1, 15, 1, 5) + 341 + segment_path(&a) + 1,
    );
    within_2pc("fog-wall 16x16", r.cycles as i64, hand as i64);
}

/// The slab's resolve: halving `resolve_pixels_per_cycle` (4 → 2) doubles the resolve of its
/// one tile, 64 → 128 cycles, and the frame takes 64 more (557 → 621).
#[test]
fn slab_resolve_rate_moves_the_frame_end_by_the_resolve_cycles() {
    let a = baseline();
    let mut b = a.clone();
    b.cycle.units.accumulator.resolve_pixels_per_cycle = 2;
    let s = calib("slab", None);
    let (ra, rb) = (run(&s, &a), run(&s, &b));
    let eof = root_back(&a, 1, 15, 1, 5) + 341 + segment_path(&a) + 1;
    let (ha, hb) = (frame_end(&a, 16, 16, eof), frame_end(&b, 16, 16, eof));
    assert_eq!(hb - ha, 64);
    within_2pc(
        "slab resolve 4 -> 2 px/cycle: extra cycles",
        rb.cycles as i64 - ra.cycles as i64,
        (hb - ha) as i64,
    );
    within_2pc("slab resolve 2 px/cycle", rb.cycles as i64, hb as i64);
}

// ---------------------------------------------------------------------------------------------

/// The slab with `uniform_segments` off and `depth_bits` 5 (16 × 16 pixels, so 2^4 subdivision
/// levels): the medium's interior is split in depth as well, an octree down to pixels of depth
/// range 2 (1 + 8 + 64 + 512 + 4096 nodes), each of which splits into 2 one-step segments of
/// its pixel (8192 leaves, 32 per pixel): E = 12 873 expansions of one cycle. Early
/// termination off (it could not fire at density 0.01 anyway).
fn pairs_arch(latency: u32, forwarding: bool) -> ArchConfig {
    let mut a = baseline();
    a.algorithm.uniform_segments = false;
    a.algorithm.depth_bits = 5;
    a.algorithm.early_termination = false;
    a.cycle.units.accumulator.latency = latency;
    a.cycle.units.accumulator.forwarding = forwarding;
    a
}

/// Hand figure of the pairs frame: accumulator-bound without forwarding (for L ≥ 4: the
/// subdivision stage needs about 3.1 cycles per pair, 12 873 / 4096, and its buffers fill),
/// subdivision-bound with forwarding.
///
/// Accumulator-bound: the two segments of a pixel-level node arrive back to back; the second
/// reads the T the first writes, so it enters L cycles after it, and the next pair (another
/// pixel: a pixel's next pair comes 3 pairs later, > L cycles) one cycle after that: L + 1
/// cycles per pair. The first segment is written back after 6 expansions (the root, sides 8, 4
/// and 2, the pixel node, its front half) at F + 6 = 31 and enters at 36; the N = 4096 pairs end with the last second
/// segment at 36 + (L + 1)(N − 1) + L, and the end of frame enters one cycle later.
///
/// Subdivision-bound (forwarding: one item a cycle): the last leaf is written back at F + E.
fn pairs_hand(a: &ArchConfig) -> u64 {
    let acc = a.cycle.units.accumulator;
    let f = root_back(a, 1, 15, 1, 5);
    let (e, n) = (12_873, 4096);
    let eof = if acc.forwarding {
        f + e + segment_path(a) + 1
    } else {
        let l = u64::from(acc.latency);
        assert!(l >= 4, "accumulator-bound");
        f + 6 + segment_path(a) + (l + 1) * (n - 1) + l + 1
    };
    frame_end(a, 16, 16, eof)
}

/// `slab` with 32 segments per pixel, accumulator latency 8 without forwarding: the
/// accumulator-bound figure, 36 + 9 × 4095 + 8 + 1 = 36 900 for the end of frame, drained at
/// 36 908, then the one tile as in the slab: 37 089 cycles (the accumulator's items bound is
/// only 8192: it is the read-after-write hazard that binds).
#[test]
fn slab_pairs_are_accumulator_bound_by_the_hazard() {
    let a = pairs_arch(8, false);
    let r = run(&calib("slab", None), &a);
    assert_eq!(stat(&r, "p0.subdivision", "expansions"), 12_873);
    assert_eq!(r.work.nodes.leaf_segments, 8192);
    let hand = pairs_hand(&a);
    assert_eq!(hand, 37_089);
    within_2pc(
        "slab pairs, accumulator latency 8",
        r.cycles as i64,
        hand as i64,
    );
}

/// Moving the accumulator: latency 8 → 4 saves 4 cycles per pair and 4 of drain: 4 × 4096 + 4
/// = 16 388 (37 089 → 20 701); forwarding (latency 8) removes the hazard and the frame
/// becomes subdivision-bound: F + E = 12 898 for the last write-back, end of frame 12 904,
/// drained at 12 912: 13 093 cycles.
#[test]
fn slab_pairs_move_with_accumulator_latency_and_forwarding() {
    let s = calib("slab", None);
    let (a8, a4, fw) = (
        pairs_arch(8, false),
        pairs_arch(4, false),
        pairs_arch(8, true),
    );
    let (r8, r4, rf) = (run(&s, &a8), run(&s, &a4), run(&s, &fw));
    let saved = pairs_hand(&a8) - pairs_hand(&a4);
    assert_eq!(saved, 4 * 4096 + 4);
    within_2pc(
        "slab pairs, accumulator latency 8 -> 4: cycles saved",
        r8.cycles as i64 - r4.cycles as i64,
        saved as i64,
    );
    within_2pc(
        "slab pairs, latency 4",
        r4.cycles as i64,
        pairs_hand(&a4) as i64,
    );
    assert_eq!(pairs_hand(&fw), 13_093);
    within_2pc(
        "slab pairs, forwarding",
        rf.cycles as i64,
        pairs_hand(&fw) as i64,
    );
}

// ---------------------------------------------------------------------------------------------

/// Hand figure of `opaque-fill` with the shader taking a hit every c cycles, c ≥ 2 (the
/// subdivision stage delivers a hit every 341 / 256 ≈ 1.33 cycles, so the hits queue and the
/// shader never waits after its first): the first pixel's hit is written back after 5
/// expansions at F + 5 = 30, goes around the texture stage (3 words: hops of 1) and reaches
/// the shader at 33; hit k enters Phong at 33 + c·k; the last (k = 255) leaves `latency`
/// cycles after it entered, enters the accumulator one hop later (6 words), the end of frame
/// one cycle after.
fn fill_hand(a: &ArchConfig) -> u64 {
    let (sh, l) = (a.cycle.units.shader, a.cycle.links);
    let c = u64::from(sh.cycles_per_hit);
    assert!(c >= 2, "shader-bound");
    let first = root_back(a, 1, 15, 1, 5)
        + 5
        + hop(3, l.subdivision_to_texture)
        + 1
        + hop(3, l.texture_to_shader);
    let eof = first + c * 255 + u64::from(sh.latency) + hop(6, l.shader_to_accumulator) + 1;
    frame_end(a, 16, 16, eof)
}

/// `opaque-fill` — an opaque medium filling the view volume: every pixel one hit at depth 0,
/// the same 341 one-cycle expansions as the slab, 256 hits through Phong. With
/// `cycles_per_hit` 4 the shader's bound is 1024 cycles against the subdivision's 341: the
/// shader-bound figure, 33 + 4 × 255 + 6 + 1 + 1 = 1061 for the end of frame, 1246 cycles.
#[test]
fn opaque_fill_is_shader_bound() {
    let mut a = baseline();
    a.cycle.units.shader.cycles_per_hit = 4;
    let r = run(&calib("opaque-fill", None), &a);
    assert_eq!(r.work.shaded_hits, 256);
    assert_eq!(stat(&r, "p0.subdivision", "expansions"), 341);
    let hand = fill_hand(&a);
    assert_eq!(hand, 1246);
    within_2pc(
        "opaque-fill, 4 cycles per hit",
        r.cycles as i64,
        hand as i64,
    );
}

/// The frame ends at the last write's acknowledgement (docs/ARCHITECTURES.md), not when the
/// shader's Phong datapath would next be free. With `cycles_per_hit` 1000 the last hit enters
/// Phong at 33 + 255 × 1000 = 255 033 and leaves 6 cycles later; the frame should end at
/// `fill_hand` = 255 226. The model ends it at 256 034 = 255 033 + 1000 + 1: after the last
/// hit has left, the shader still asks to be woken when Phong is free (`wake_at(phong_free)`
/// in `Shader::tick`, with nothing waiting for it), and a pending wake keeps the run alive, so
/// the frame is charged max(its end, last hit + cycles_per_hit + 1). It shows whenever
/// `cycles_per_hit` exceeds what follows the last hit (here about 190 cycles): at 200, 51 234
/// instead of 51 226.
#[test]
fn opaque_fill_ends_with_its_last_write_not_when_phong_is_next_free() {
    let mut a = baseline();
    a.cycle.units.shader.cycles_per_hit = 1000;
    let r = run(&calib("opaque-fill", None), &a);
    let hand = fill_hand(&a);
    assert_eq!(hand, 255_226);
    assert_eq!(r.cycles, hand);
}

/// Halving the shader's `cycles_per_hit` (4 → 2) saves 2 cycles for each of the 255 hits after
/// the first: 510 (1246 → 736).
#[test]
fn opaque_fill_moves_with_cycles_per_hit() {
    let s = calib("opaque-fill", None);
    let mut a4 = baseline();
    a4.cycle.units.shader.cycles_per_hit = 4;
    let mut a2 = a4.clone();
    a2.cycle.units.shader.cycles_per_hit = 2;
    let (r4, r2) = (run(&s, &a4), run(&s, &a2));
    let saved = fill_hand(&a4) - fill_hand(&a2);
    assert_eq!(saved, 510);
    within_2pc(
        "opaque-fill, cycles per hit 4 -> 2: cycles saved",
        r4.cycles as i64 - r2.cycles as i64,
        saved as i64,
    );
    within_2pc(
        "opaque-fill, 2 cycles per hit",
        r2.cycles as i64,
        fill_hand(&a2) as i64,
    );
}

// ---------------------------------------------------------------------------------------------

/// `textured-slab` with a texel cache of one line of one texel and one miss slot, LOD forced
/// to level 0 (`lod_bias` −20): neighbouring pixels read different texels, so each of the 256
/// segments misses, and a miss is requested only once the previous fill is back. The texture
/// unit's own time (one stage cycle, latency 4) hides under the memory's.
fn textured_arch(memory_latency: u32) -> ArchConfig {
    let mut a = baseline();
    a.algorithm.lod_bias = -20.0;
    let t = &mut a.cycle.units.texture;
    t.cache_lines = 1;
    t.cache_ways = 1;
    t.cache_line_texels = 1;
    t.outstanding_misses = 1;
    a.cycle.units.memory.latency = memory_latency;
    a
}

/// Hand figure of the textured slab: the first segment reaches the texture unit at
/// F + 5 + 1 = 31 and requests its line at once; a line (1 texel × 4 bytes: one bus cycle)
/// hops to memory (1), is ready `latency` cycles after its bus cycle and its fill hops back
/// (1): P = 1 + 100 + 1 = 102 cycles per miss, serialised by the one miss slot (the next
/// request leaves the cycle the fill is back). Fill k is back at 31 + P·k; the last segment
/// leaves with the 256th fill and enters the accumulator 3 cycles later (shader hop, shader
/// cycle, hop), the end of frame one after.
fn textured_hand(a: &ArchConfig) -> u64 {
    let (c, l) = (&a.cycle, a.cycle.links);
    let line_bytes = u64::from(c.units.texture.cache_line_texels * c.units.texture.texel_bytes);
    let m = c.units.memory;
    let p = hop(1, l.memory_request) + line_bytes.div_ceil(m.bytes_per_cycle.into()) - 1
        + u64::from(m.latency)
        + hop(1, l.memory_response);
    let first = root_back(a, 1, 15, 1, 5) + 5 + hop(4, l.subdivision_to_texture);
    let eof =
        first + p * 256 + hop(9, l.texture_to_shader) + 1 + hop(9, l.shader_to_accumulator) + 1;
    frame_end(a, 16, 16, eof)
}

/// `textured-slab` at memory latency 100: the memory-latency-bound figure: 31 + 102 × 256 =
/// 26 143 for the last fill, end of frame at 26 147, 26 332 cycles (the memory's bandwidth
/// bound is 16 cycles: it is the latency that binds).
#[test]
fn textured_slab_is_memory_latency_bound() {
    let a = textured_arch(100);
    let r = run(&calib("textured-slab", None), &a);
    assert_eq!(r.work.texture.cache_misses, 256);
    assert_eq!(r.work.memory_lines, 256);
    let hand = textured_hand(&a);
    assert_eq!(hand, 26_332);
    within_2pc(
        "textured-slab, memory latency 100",
        r.cycles as i64,
        hand as i64,
    );
}

/// Halving the memory latency (100 → 50) saves 50 cycles on each of the 256 serialised
/// misses and 50 on the final write-out's acknowledgement: 257 × 50 = 12 850 (26 332 →
/// 13 482).
#[test]
fn textured_slab_moves_with_memory_latency() {
    let s = calib("textured-slab", None);
    let (slow, fast) = (textured_arch(100), textured_arch(50));
    let (rs, rf) = (run(&s, &slow), run(&s, &fast));
    let saved = textured_hand(&slow) - textured_hand(&fast);
    assert_eq!(saved, 257 * 50);
    within_2pc(
        "textured-slab, memory latency 100 -> 50: cycles saved",
        rs.cycles as i64 - rf.cycles as i64,
        saved as i64,
    );
    within_2pc(
        "textured-slab, memory latency 50",
        rf.cycles as i64,
        textured_hand(&fast) as i64,
    );
}

// ---------------------------------------------------------------------------------------------

/// `empty-objects` with setup culling and bound-test culling off and `lanes` evaluator lanes.
fn empty_arch(lanes: u32) -> ArchConfig {
    let mut a = baseline();
    a.cycle.skips.setup_culling = false;
    a.cycle.skips.bound_test_culling = false;
    a.cycle.units.evaluator.lanes = lanes;
    a
}

/// Hand figure of `empty-objects` (16 × 16) on 1 or 2 lanes: evaluator-bound, with the
/// evaluator idle only in the round trips depth-first order cannot hide.
///
/// Work: 9 objects, setup 9 × 16 = 144 cycles; the root (4 + 9 + 90 = 103 words: two cycles of
/// a 64-word port, hops of 2) reaches the evaluator at 148 and costs 9 bounds; every other
/// node of the quadtree (340) tests the 8 empty objects again: 8 bounds, T = ⌈8 / lanes⌉
/// cycles, and is 4 + 9 + 80 = 93 words (hops of 2). Evaluator busy B = ⌈9 / lanes⌉ + 340·T
/// cycles. An internal node's 4 children cost 4 × 8 × 10 = 320 coefficient updates: 2 cycles
/// at 160 a cycle; a pixel's expansion 1 cycle.
///
/// Idle: nodes are tested in issue order and a node's children are issued when it is written
/// back. The siblings of a front child are tested while it makes its round trip (3T ≥ 9), so
/// the evaluator only waits when every node on the stack is tested: after the root (its
/// classes 4 + 2 cycles after its last bound, 2 cycles of expansion, its front child 2 cycles
/// to the evaluator: idle 4 + 2 + 2 + 2 − 1 = 9 cycles), and after each side-2 node's four
/// pixels but the last (the last pixel's round trip, its 1-cycle expansion, then the next
/// tested node on the stack is expanded, 2 cycles, and its front child issued: idle
/// 4 + 2 + 1 + 2 + 2 − 1 = 10 cycles, 63 times). The last bound is at 148 + B + 9 + 630 − 1; the last
/// pixel is written back 4 + 2 + 1 cycles later; its segment and the end of frame follow.
fn empty_hand(a: &ArchConfig) -> u64 {
    let c = &a.cycle;
    let (ev, l) = (c.units.evaluator, c.links);
    let lanes = u64::from(ev.lanes);
    assert!(lanes <= 2, "the siblings hide a front child's round trip");
    let lat = u64::from(ev.latency);
    let (d_in, d_out) = (
        hop(93, l.subdivision_to_evaluator),
        hop(93, l.evaluator_to_subdivision),
    );
    let expand = (4 * 8 * 10u64).div_ceil(c.units.subdivision.coeff_updates_per_cycle.into());
    let first = 9 * u64::from(c.units.setup.transform_cycles_per_object)
        + hop(103, l.setup_to_subdivision)
        + hop(103, l.subdivision_to_evaluator);
    let busy = 9u64.div_ceil(lanes) + 340 * 8u64.div_ceil(lanes);
    let root_idle = lat + d_out + expand + d_in - 1;
    let group_idle = lat + d_out + 1 + expand + d_in - 1;
    let last_bound = first + busy + root_idle + 63 * group_idle - 1;
    let written_back = last_bound + lat + d_out + 1;
    frame_end(a, 16, 16, written_back + segment_path(a) + 1)
}

/// `empty-objects` — eight empty objects (−(z − 4)²: a negative constant in screen space, found
/// outside exactly by every test) kept in every node's mask, on 1 lane: the evaluator-bound
/// figure. B = 9 + 340 × 8 = 2729; last bound at 148 + 2729 + 9 + 630 − 1 = 3515; last
/// write-back at 3522, end of frame at 3528: 3713 cycles (the evaluator's bound is 2729,
/// the subdivision's 426).
#[test]
fn empty_objects_are_evaluator_bound() {
    let a = empty_arch(1);
    let r = run(&calib("empty-objects", None), &a);
    assert_eq!(r.work.nodes.quadric_bounds, 2729);
    assert_eq!(r.units["p0.evaluator"].bound.bound_cycles, 2729);
    assert_eq!(stat(&r, "p0.subdivision", "expand_cycles"), 85 * 2 + 256);
    let hand = empty_hand(&a);
    assert_eq!(hand, 3713);
    within_2pc("empty-objects, 1 lane", r.cycles as i64, hand as i64);
}

/// Halving the evaluator's lanes (2 → 1) raises the frame by the evaluator's bound difference,
/// 2729 − 1365 = 1364 cycles (2349 → 3713): the idle round trips do not depend on the lanes.
#[test]
fn empty_objects_move_with_evaluator_lanes_by_the_bound_difference() {
    let s = calib("empty-objects", None);
    let (one, two) = (empty_arch(1), empty_arch(2));
    let (r1, r2) = (run(&s, &one), run(&s, &two));
    let bound = |r: &vv_cycle::CycleRun| r.units["p0.evaluator"].bound.bound_cycles as i64;
    assert_eq!(bound(&r1) - bound(&r2), 1364);
    let raised = empty_hand(&one) - empty_hand(&two);
    assert_eq!(raised, 1364);
    within_2pc(
        "empty-objects, lanes 2 -> 1: extra cycles",
        r1.cycles as i64 - r2.cycles as i64,
        raised as i64,
    );
    within_2pc(
        "empty-objects, 2 lanes",
        r2.cycles as i64,
        empty_hand(&two) as i64,
    );
}
