//! Capture and trace-driven replay at the library level: capturing changes no cycle, no
//! statistic and no pixel; replaying a capture with the capturing architecture gives the same
//! image bit for bit, the same frame cycles and the same statistics of every downstream unit
//! and link, on every leaf link, in both ticking modes and with several pipelines.

use std::path::Path;
use vv_cycle::capture::Capture;
use vv_cycle::replay::{check_items, replay, Inject};
use vv_cycle::{vvt, CycleRun};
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

fn header() -> vvt::Header {
    vvt::Header {
        scene_name: String::new(),
        scene_base: String::new(),
        scene_src: String::new(),
        width: 0,
        height: 0,
        arch_name: String::new(),
        arch_ron: String::new(),
        overrides: Vec::new(),
        link: String::new(),
        streams: 0,
        captured_cycles: 0,
        items: 0,
        body_bytes: 0,
    }
}

/// The live run, the captured run and the file.
fn capture(setup: &Setup<'_>, link: &str) -> (CycleRun, CycleRun, Vec<u8>) {
    let live = vv_cycle::run(setup).unwrap();
    let mut cap = Capture::new(link, setup.pixels()).unwrap();
    let captured = vv_cycle::run_with(setup, &mut [&mut cap]).unwrap();
    assert!(cap.unencodable.is_none(), "{:?}", cap.unencodable);
    assert_eq!(cap.streams(), setup.arch.cycle.pipelines);
    let h = vvt::Header {
        width: setup.width,
        height: setup.height,
        ..header()
    };
    (live, captured, cap.file(h))
}

fn replayed(setup: &Setup<'_>, file: &[u8], inject: Inject) -> CycleRun {
    let (h, body) = vvt::read_header(file).unwrap();
    let streams = vvt::read_items(&h, body).unwrap();
    check_items(setup, &streams).unwrap();
    replay(setup, &h.link, streams, inject).unwrap()
}

/// Whether a unit or link is downstream of the captured `subdivision->texture` link (its
/// statistics must replay exactly): texture, shader, accumulator, memory and the links between
/// them, the done feedback and the captured link itself.
fn downstream(name: &str) -> bool {
    let units = ["texture", "shader", "accumulator", "memory"];
    let n = vv_cycle::capture::unprefixed(name);
    match n.split_once("->") {
        Some(_) if n == "subdivision->texture" => true,
        Some((a, b)) => units.contains(&a) && (units.contains(&b) || b == "subdivision(done)"),
        None => units.contains(&n),
    }
}

fn check(name: &str, a: &ArchConfig, link: &str) {
    let s = scene(name, 32);
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(&s, a, &mut reg).unwrap();
    let (live, captured, file) = capture(&setup, link);
    let tag = format!("{name} {link} {} pipeline(s)", a.cycle.pipelines);
    // Capture is read-only.
    assert_eq!(captured.cycles, live.cycles, "{tag}");
    assert!(captured.image == live.image, "{tag}");
    assert_eq!(
        format!("{:?}", captured.stats),
        format!("{:?}", live.stats),
        "{tag}"
    );
    assert_eq!(
        format!("{:?}", captured.units),
        format!("{:?}", live.units),
        "{tag}"
    );
    // Replay with the capturing architecture.
    let r = replayed(&setup, &file, Inject::Recorded);
    assert!(r.image == live.image, "{tag}: replayed image differs");
    if link != "subdivision->texture" {
        // Past the texture unit the shared memory no longer carries texture lines, so the
        // frame-buffer traffic is timed differently: the image and the leaf counts replay,
        // the cycles need not.
        assert_eq!(
            r.units["p0.accumulator"].stats["items"], live.units["p0.accumulator"].stats["items"],
            "{tag}"
        );
        return;
    }
    assert_eq!(r.cycles, live.cycles, "{tag}: frame cycles");
    for u in &live.stats.units {
        if !downstream(&u.name) || u.name.contains("->") {
            continue;
        }
        let got = r
            .stats
            .units
            .iter()
            .find(|v| v.name == u.name)
            .expect(&u.name);
        assert_eq!(
            (got.cycles, got.items_in, got.items_out),
            (u.cycles, u.items_in, u.items_out),
            "{tag}: engine statistics of {}",
            u.name
        );
        assert_eq!(
            format!("{:?}", r.units[&u.name]),
            format!("{:?}", live.units[&u.name]),
            "{tag}: declared statistics of {}",
            u.name
        );
    }
    for f in &live.stats.fifos {
        if !downstream(&f.name) {
            continue;
        }
        let got = r
            .stats
            .fifos
            .iter()
            .find(|g| g.name == f.name)
            .expect(&f.name);
        // The captured link's refusals are its writer's retries (another unit in replay).
        let refused = |x: &vv_sim::FifoStats| {
            if x.name.ends_with(link) {
                0
            } else {
                x.refused_pushes
            }
        };
        assert_eq!(
            (
                got.pushes,
                got.words,
                got.pops,
                got.max_occupancy,
                refused(got)
            ),
            (f.pushes, f.words, f.pops, f.max_occupancy, refused(f)),
            "{tag}: link {}",
            f.name
        );
        assert_eq!(got.histogram, f.histogram, "{tag}: link {}", f.name);
    }
    assert_eq!(
        r.work.dropped_in_flight, live.work.dropped_in_flight,
        "{tag}"
    );
    assert_eq!(r.work.texture, live.work.texture, "{tag}");
    // Eager injection: the same image, never later than the recorded pace.
    let eager = replayed(&setup, &file, Inject::Eager);
    assert!(eager.image == live.image, "{tag}: eager image");
    assert!(
        eager.cycles <= live.cycles,
        "{tag}: eager {} > {}",
        eager.cycles,
        live.cycles
    );
}

#[test]
fn replay_with_the_capturing_architecture_is_exact() {
    let base = arch("baseline");
    for name in ["figure4", "fog", "quadrics"] {
        check(name, &base, "subdivision->texture");
    }
    check("figure4", &base, "texture->shader");
    check("figure4", &base, "shader->accumulator");
}

#[test]
fn replay_is_exact_with_pipelines_mappings_and_naive_ticking() {
    let wide = arch("wide");
    check("figure4", &wide, "subdivision->texture");
    let mut dynamic = wide.clone();
    dynamic.cycle.mapping = vv_pipeline::timing::Mapping::Dynamic;
    check("cloud", &dynamic, "subdivision->texture");
    let mut naive = arch("baseline");
    naive.cycle.skips.smart_ticking = false;
    check("fog", &naive, "subdivision->texture");
}

#[test]
fn a_slower_downstream_takes_longer_and_keeps_the_image() {
    let s = scene("figure4", 32);
    let base = arch("baseline");
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(&s, &base, &mut reg).unwrap();
    let (live, _, file) = capture(&setup, "subdivision->texture");
    let mut slow = base.clone();
    slow.cycle.units.texture.taps_per_cycle = 1;
    slow.cycle.units.memory.latency *= 4;
    let slow = vv_cycle::replay::Stage::Texture.merge(&base, &slow);
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(&s, &slow, &mut reg).unwrap();
    let r = replayed(&setup, &file, Inject::Recorded);
    assert!(r.image == live.image);
    assert!(r.cycles > live.cycles, "{} vs {}", r.cycles, live.cycles);
    let delay = r.units["p0.replay"].stats["delay"];
    assert!(delay > 0, "back-pressure must push the stream back");
}

/// Observers on a replay (the progress bar of `vvsim replay`) are read-only: the same cycles,
/// statistics and image as without them, and the observer does see the replayed items.
#[test]
fn observers_on_a_replay_change_nothing() {
    let s = scene("figure4", 24);
    let a = arch("baseline");
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(&s, &a, &mut reg).unwrap();
    let (_, _, file) = capture(&setup, "subdivision->texture");
    let plain = replayed(&setup, &file, Inject::Recorded);
    let (h, body) = vvt::read_header(&file).unwrap();
    let streams = vvt::read_items(&h, body).unwrap();
    let mut seen = Capture::new("shader->accumulator", setup.pixels()).unwrap();
    let observed =
        vv_cycle::replay::replay_with(&setup, &h.link, streams, Inject::Recorded, &mut [&mut seen])
            .unwrap();
    assert!(seen.items() > 0, "the observer saw no item");
    assert_eq!(observed.cycles, plain.cycles);
    assert_eq!(observed.image, plain.image);
    assert_eq!(
        format!("{:?}", observed.units),
        format!("{:?}", plain.units)
    );
}
