//! The cycle model's image equals the bit-true functional model's, bit for bit.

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

#[test]
fn cycle_equals_functional_quick() {
    let s = scene("figure4", 24);
    let a = arch("baseline");
    let f = vv_pipeline::render(&s, &a).unwrap();
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(&s, &a, &mut reg).unwrap();
    let c = vv_cycle::run(&setup).unwrap();
    eprintln!("cycles {} work {:?}", c.cycles, c.work);
    assert_eq!(c.image, f.image);
}

const SCENES: [&str; 7] = [
    "sphere",
    "quadrics",
    "freeform",
    "cloud",
    "figure4",
    "figure4-untextured",
    "fog",
];

#[test]
fn every_scene_every_arch_bit_exact() {
    for a in ["baseline", "narrow", "minimal", "wide"] {
        let arch = arch(a);
        for s in SCENES {
            let sc = scene(s, 20);
            let f = vv_pipeline::render(&sc, &arch).unwrap();
            let mut reg = DatapathRegistry::new();
            let setup = Setup::new(&sc, &arch, &mut reg).unwrap();
            let c = vv_cycle::run(&setup).unwrap();
            assert!(
                c.image == f.image,
                "{s} on {a}: cycle image differs from functional"
            );
            eprintln!(
                "{a:9} {s:20} cycles {:8} dropped {:5} tests {} vs {}",
                c.cycles, c.work.dropped_in_flight, c.work.nodes.tests, f.counters.tests
            );
        }
    }
}

mod random_architectures {
    use super::*;
    use proptest::prelude::*;
    use vv_pipeline::timing::LinkConfig;

    fn link() -> impl Strategy<Value = LinkConfig> {
        (1u32..12, 1u32..6, 1u32..4).prop_map(|(capacity, latency, width)| LinkConfig {
            capacity,
            latency,
            width,
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
        /// Whatever the lanes, latencies, widths, capacities, pipelines, tiles, cache and
        /// memory: the cycle image is the functional image and every pixel gets its leaves in
        /// depth order.
        #[test]
        fn any_timing_is_bit_exact_and_in_order(
            pipelines in 1u32..5, tile_log in 0u32..5, lanes in 1u32..6, ev_lat in 1u32..8,
            issue in 1u32..4, outstanding in 1u32..12, nodes in 1u32..3, tex_lat in 1u32..8,
            misses in 1u32..6, ways_log in 0u32..3, mem_lat in 1u32..300, mem_bw in 1u32..3,
            shader in 1u32..10, links in prop::collection::vec(link(), 8),
            which in 0usize..3, bypass in any::<bool>(), smart in any::<bool>(),
        ) {
            let name = ["figure4", "fog", "freeform"][which];
            let s = scene(name, 18);
            let mut a = arch("baseline");
            let c = &mut a.cycle;
            c.pipelines = pipelines;
            c.tile_size = 1 << tile_log;
            c.units.evaluator_lanes = lanes;
            c.units.evaluator_latency = ev_lat;
            c.units.subdivision_issue_width = issue;
            c.units.subdivision_outstanding = outstanding;
            c.units.subdivision_nodes_per_cycle = nodes;
            c.units.texture_latency = tex_lat;
            c.units.texture_outstanding_misses = misses;
            c.units.texel_cache.lines = 16;
            c.units.texel_cache.ways = 1 << ways_log;
            c.memory.latency = mem_lat;
            c.memory.lines_per_cycle = mem_bw;
            c.units.shader_latency = shader;
            c.skips.texture_bypass = bypass;
            c.skips.smart_ticking = smart;
            let l = &mut c.links;
            for (slot, v) in [
                &mut l.setup_to_subdivision, &mut l.subdivision_to_evaluator,
                &mut l.evaluator_to_subdivision, &mut l.subdivision_to_texture,
                &mut l.texture_to_shader, &mut l.shader_to_accumulator,
                &mut l.done_feedback, &mut l.memory_request,
            ].into_iter().zip(&links) {
                *slot = *v;
            }
            prop_assert!(a.validate().is_ok());
            let f = vv_pipeline::render(&s, &a).unwrap();
            let mut reg = DatapathRegistry::new();
            let setup = Setup::new(&s, &a, &mut reg).unwrap();
            let r = vv_cycle::run(&setup).unwrap();
            prop_assert_eq!(r.work.order_violations, 0);
            prop_assert!(r.image == f.image, "{} differs from the functional image", name);
            let total: u64 = r.stats.units.iter().map(|u| u.cycles.total()).max().unwrap();
            prop_assert_eq!(total, r.cycles);
        }
    }
}
