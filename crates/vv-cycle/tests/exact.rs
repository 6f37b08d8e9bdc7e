//! The cycle model's image equals the bit-true functional model's, bit for bit; no unit
//! beats its work-derived bound; smart ticking equals naive ticking in cycles, every
//! statistic and the image.

use std::path::Path;
use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::Setup;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

fn scene(name: &str, size: u32) -> Scene {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/scenes/{name}.ron"));
    let src = std::fs::read_to_string(&path).unwrap();
    Scene::parse(&src, name, path.parent().unwrap(), Some((size, size))).unwrap()
}

fn arch(name: &str) -> ArchConfig {
    ArchConfig::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/arch/{name}.ron")),
    )
    .unwrap()
}

fn cycle(s: &Scene, a: &ArchConfig) -> vv_cycle::CycleRun {
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(s, a, &mut reg).unwrap();
    vv_cycle::run(&setup).unwrap()
}

/// Everything a run reports except how often units were ticked.
fn comparable(r: &vv_cycle::CycleRun) -> String {
    let mut stats = r.stats.clone();
    for u in &mut stats.units {
        u.ticks = 0;
        u.asleep = 0;
    }
    stats.unit_ticks = 0;
    stats.mode = vv_sim::TickMode::Smart;
    format!(
        "{} {:?} {:?} {:?} {:?} {:?}",
        r.cycles, stats, r.work, r.units, r.fixed_point, r.cost
    )
}

/// The invariants every run must hold, whatever the architecture.
fn check(name: &str, r: &vv_cycle::CycleRun, f: &vv_pipeline::functional::Render) {
    assert!(
        r.image == f.image,
        "{name}: cycle image differs from functional"
    );
    assert_eq!(r.work.order_violations, 0, "{name}");
    for (unit, u) in &r.units {
        assert!(
            u.bound.bound_cycles <= r.cycles,
            "{name}: {unit} needs {} cycles at peak rate but the frame took {}",
            u.bound.bound_cycles,
            r.cycles
        );
    }
    for u in &r.stats.units {
        assert_eq!(u.cycles.total(), r.cycles, "{name}: {}", u.name);
    }
}

#[test]
fn cycle_equals_functional_quick() {
    let s = scene("figure4", 24);
    let a = arch("baseline");
    let f = vv_pipeline::render(&s, &a).unwrap();
    let c = cycle(&s, &a);
    check("figure4", &c, &f);
}

const SCENES: [&str; 8] = [
    "sphere",
    "quadrics",
    "freeform",
    "cloud",
    "figure4",
    "figure4-untextured",
    "fog",
    "offscreen",
];

#[test]
fn every_scene_every_arch_bit_exact_bounded_and_smart_equals_naive() {
    for a in ["baseline", "narrow", "minimal", "wide", "lean"] {
        let smart = arch(a);
        let mut naive = smart.clone();
        naive.cycle.skips.smart_ticking = false;
        for s in SCENES {
            let sc = scene(s, 20);
            let f = vv_pipeline::render(&sc, &smart).unwrap();
            let c = cycle(&sc, &smart);
            check(&format!("{s} on {a}"), &c, &f);
            let n = cycle(&sc, &naive);
            assert_eq!(comparable(&c), comparable(&n), "{s} on {a}: smart vs naive");
            assert!(n.stats.unit_ticks >= c.stats.unit_ticks);
        }
    }
}

#[test]
fn cycle_model_counts_its_own_fixed_point_events() {
    let s = scene("figure4", 24);
    let mut a = arch("baseline");
    let f = vv_pipeline::render(&s, &a).unwrap();
    let ops = |m: &std::collections::BTreeMap<String, vv_fixed::DatapathReport>| -> u64 {
        m.values().map(|r| r.counters.ops).sum()
    };
    let one = cycle(&s, &a);
    // One pipeline does at least the functional model's work (plus nodes tested ahead).
    assert!(ops(&one.fixed_point) >= ops(&f.fixed_point));
    // Four pipelines each test the nodes above tile size: strictly more events, counted
    // by the run that produced them.
    a.cycle.pipelines = 4;
    let four = cycle(&s, &a);
    assert!(ops(&four.fixed_point) > ops(&one.fixed_point));
    assert_eq!(
        four.fixed_point.keys().collect::<Vec<_>>(),
        f.fixed_point.keys().collect::<Vec<_>>()
    );
}

#[test]
fn every_mapping_is_bit_exact_and_dynamic_balances_many_pipelines() {
    use vv_pipeline::timing::Mapping;
    let s = scene("figure4", 64);
    let mut a = arch("baseline");
    let f = vv_pipeline::render(&s, &a).unwrap();
    let mut cycles = Vec::new();
    for mapping in [
        Mapping::Diagonal,
        Mapping::Morton,
        Mapping::Hashed,
        Mapping::Dynamic,
    ] {
        for p in [1, 3, 8] {
            a.cycle.mapping = mapping;
            a.cycle.pipelines = p;
            a.cycle.tile_size = 8;
            let r = cycle(&s, &a);
            check(&format!("{mapping:?} x {p}"), &r, &f);
            if p == 8 {
                cycles.push((mapping, r.cycles));
            }
        }
    }
    eprintln!("8 pipelines: {cycles:?}");
    // Handing tiles out at run time keeps every pipeline busy until the queue is empty: on
    // 8 pipelines it beats the diagonal interleave, whose longest diagonal sets the frame.
    let diag = cycles[0].1;
    let dynamic = cycles[3].1;
    assert!(dynamic < diag, "dynamic {dynamic} vs diagonal {diag}");
}

mod random_architectures {
    use super::*;
    use proptest::prelude::*;
    use vv_pipeline::timing::{LinkConfig, Mapping};

    fn link() -> impl Strategy<Value = LinkConfig> {
        (1u32..200, 1u32..6, 1u32..40).prop_map(|(capacity, latency, width)| LinkConfig {
            capacity,
            latency,
            width,
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
        /// Whatever the lanes, rates, latencies, widths, capacities, pipelines, tiles, cache,
        /// memory and skips: the cycle image is the functional image, every pixel gets its
        /// leaves in depth order, no unit beats its bound, and naive ticking gives the same
        /// cycles, statistics and image.
        #[test]
        fn any_timing_is_bit_exact_bounded_and_tick_mode_independent(
            pipelines in 1u32..5, tile_log in 0u32..5, lanes in 1u32..6, ev_lat in 1u32..8,
            issue in 1u32..4, outstanding in 1u32..12, updates in 1u32..200, evals in 1u32..3,
            tex_lat in 1u32..8, taps in 1u32..9, banks in 1u32..5, misses in 1u32..6,
            ways_log in 0u32..3, mem_lat in 1u32..300, mem_bw in 1u32..80, in_flight in 1u32..20,
            shader in 1u32..10, per_hit in 1u32..3, acc_lat in 1u32..6, fwd in any::<bool>(),
            links in prop::collection::vec(link(), 12), fb_tiles in 1u32..6, mapping in 0usize..4,
            dispatch in 1u32..6,
            which in 0usize..3, bypass in any::<bool>(), culling in any::<bool>(),
            bound_culling in any::<bool>(),
        ) {
            let name = ["figure4", "fog", "freeform"][which];
            let s = scene(name, 16);
            let mut a = arch("baseline");
            let c = &mut a.cycle;
            c.pipelines = pipelines;
            c.tile_size = 1 << tile_log;
            c.mapping = [Mapping::Diagonal, Mapping::Morton, Mapping::Hashed, Mapping::Dynamic][mapping];
            c.units.setup.dispatch_cycles_per_tile = dispatch;
            let u = &mut c.units;
            u.evaluator.lanes = lanes;
            u.evaluator.latency = ev_lat;
            u.subdivision.issue_width = issue;
            u.subdivision.outstanding = outstanding;
            u.subdivision.coeff_updates_per_cycle = updates;
            u.subdivision.centre_evals_per_cycle = evals;
            u.texture.latency = tex_lat;
            u.texture.taps_per_cycle = taps;
            u.texture.cache_banks = banks;
            u.texture.outstanding_misses = misses;
            u.texture.cache_lines = 16;
            u.texture.cache_ways = 1 << ways_log;
            u.memory.latency = mem_lat;
            u.memory.bytes_per_cycle = mem_bw;
            u.memory.max_in_flight = in_flight;
            u.shader.latency = shader;
            u.shader.cycles_per_hit = per_hit;
            u.accumulator.latency = acc_lat;
            u.accumulator.forwarding = fwd;
            u.accumulator.tile_buffer_tiles = fb_tiles;
            c.skips.texture_bypass = bypass;
            c.skips.setup_culling = culling;
            c.skips.bound_test_culling = bound_culling;
            let l = &mut c.links;
            for (slot, v) in [
                &mut l.setup_to_subdivision, &mut l.subdivision_to_evaluator,
                &mut l.evaluator_to_subdivision, &mut l.subdivision_to_texture,
                &mut l.texture_to_shader, &mut l.shader_to_accumulator,
                &mut l.done_feedback, &mut l.memory_request, &mut l.memory_response,
                &mut l.tile_request,
                &mut l.accumulator_to_memory, &mut l.memory_to_accumulator,
            ].into_iter().zip(&links) {
                *slot = *v;
            }
            prop_assert!(a.validate().is_ok());
            let f = vv_pipeline::render(&s, &a).unwrap();
            let r = cycle(&s, &a);
            check(name, &r, &f);
            let mut naive = a.clone();
            naive.cycle.skips.smart_ticking = false;
            let n = cycle(&s, &naive);
            prop_assert_eq!(comparable(&r), comparable(&n));
        }
    }
}

#[test]
fn a_legal_long_latency_is_not_a_deadlock() {
    // Links of latency 2^20 are legal; the watchdog (configured at 1 000 cycles) is raised to
    // cover them, so the run ends normally, bit exact.
    let s = scene("sphere", 8);
    let mut a = arch("baseline");
    a.cycle.links.shader_to_accumulator.latency = 1 << 20;
    a.cycle.units.memory.latency = 60_000;
    a.cycle.watchdog_cycles = 1000;
    let f = vv_pipeline::render(&s, &a).unwrap();
    let r = cycle(&s, &a);
    check("long latency", &r, &f);
    assert!(r.cycles > 1 << 20);
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(&s, &a, &mut reg).unwrap();
    assert!(vv_cycle::watchdog_cycles(&setup) > 2 << 20);
}
