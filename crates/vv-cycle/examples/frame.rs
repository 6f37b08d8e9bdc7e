//! Profiling aid: renders one scene `N` times with the cycle model (host setup included) or
//! the bit-true functional model, in one thread, and prints the cycles or nodes, so that an
//! instruction count of `N = 2` minus `N = 1` under cachegrind is one frame's cost without
//! the program's start (docs/PERFORMANCE.md, "Allocations").
//!
//! ```text
//! cargo build --release -p vv-cycle --example frame
//! ./target/release/examples/frame cycle|fixed N [SCENE.ron [ARCH.ron [SIZE]]]
//! ```
//!
//! Defaults: `configs/scenes/figure4.ron`, `configs/arch/baseline.ron`, the scene's own size.

use std::path::Path;
use vv_pipeline::functional::Setup;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: frame cycle|fixed N [SCENE.ron [ARCH.ron [SIZE]]]";
    let model = args.get(1).expect(usage).as_str();
    let n: u32 = args.get(2).and_then(|s| s.parse().ok()).expect(usage);
    let scene_path = args
        .get(3)
        .map_or("configs/scenes/figure4.ron", String::as_str);
    let arch_path = args
        .get(4)
        .map_or("configs/arch/baseline.ron", String::as_str);
    let size = args.get(5).map(|s| {
        let v: u32 = s.parse().expect(usage);
        (v, v)
    });
    let src = std::fs::read_to_string(scene_path).expect("scene file");
    let p = Path::new(scene_path);
    let scene = Scene::parse(&src, scene_path, p.parent().unwrap(), size).expect("scene");
    let arch = ArchConfig::load(Path::new(arch_path)).expect("architecture");
    for _ in 0..n {
        match model {
            "cycle" => {
                let mut reg = vv_fixed::DatapathRegistry::new();
                let setup = Setup::new(&scene, &arch, &mut reg).expect("setup");
                let r = vv_cycle::run(&setup).expect("the cycle model runs");
                println!("{} cycles", r.cycles);
            }
            "fixed" => {
                let r = vv_pipeline::render(&scene, &arch).expect("the bit-true model runs");
                println!("{} nodes", r.counters.nodes_visited);
            }
            _ => panic!("{usage}"),
        }
    }
}
