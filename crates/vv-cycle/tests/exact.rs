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
