//! The cycle model end to end: bit exactness, determinism, the paper's texture claim, what
//! each skip changes, bad architecture files and the watchdog.

mod support;
use support::*;

use std::path::Path;
use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::Setup;
use vv_pipeline::ArchConfig;
use vv_scene::{Frame, Scene};

fn baseline() -> ArchConfig {
    ArchConfig::load(&root().join("configs/arch/baseline.ron")).unwrap()
}

struct Out {
    image: Frame,
    cycles: u64,
    work: vv_cycle::Work,
    ticks: u64,
    /// Per unit: busy, stalled, starved, idle.
    units: Vec<[u64; 4]>,
    names: Vec<String>,
    /// Frame-buffer bytes read and written.
    fb_bytes: u64,
}

fn cycle(s: &Scene, a: &ArchConfig) -> Out {
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(s, a, &mut reg).unwrap();
    let r = vv_cycle::run(&setup).unwrap();
    Out {
        image: r.image,
        cycles: r.cycles,
        work: r.work,
        ticks: r.stats.unit_ticks,
        units: r
            .stats
            .units
            .iter()
            .map(|u| {
                let c = u.cycles;
                [c.busy, c.stalled_output, c.starved_input, c.idle]
            })
            .collect(),
        names: r.stats.units.iter().map(|u| u.name.clone()).collect(),
        fb_bytes: r.units["memory"].stats["fb_read_bytes"]
            + r.units["memory"].stats["fb_write_bytes"],
    }
}

#[test]
fn textured_cloud_costs_at_most_15_percent_more() {
    let a = baseline();
    let t = cycle(&scene("figure4", 64), &a);
    let u = cycle(&scene("figure4-untextured", 64), &a);
    let ratio = t.cycles as f64 / u.cycles as f64;
    eprintln!(
        "figure4 textured {} / untextured {} = {ratio:.4}",
        t.cycles, u.cycles
    );
    assert!(t.work.texture.texels_fetched > 0 && u.work.texture.texels_fetched == 0);
    assert!(ratio <= 1.15, "textured / untextured = {ratio}");
    // And it is a real cost, not a free ride: the textured frame does fetch and miss.
    assert!(t.work.texture.cache_misses > 0);
}

/// Busy cycles of the units whose name ends with `unit`, summed over pipelines.
fn busy(o: &Out, unit: &str) -> u64 {
    o.names
        .iter()
        .zip(&o.units)
        .filter(|(n, _)| n.ends_with(unit))
        .map(|(_, u)| u[0])
        .sum()
}

#[test]
fn skips_save_strictly_what_they_claim_and_keep_the_image() {
    let base = baseline();
    let fig = scene("figure4", 48);
    let fog = scene("fog", 48);
    let on_fig = cycle(&fig, &base);
    let on_fog = cycle(&fog, &base);
    let with = |f: &dyn Fn(&mut ArchConfig)| {
        let mut a = base.clone();
        f(&mut a);
        a
    };
    // Setup culling: on the off-screen scene the culled objects never reach the pipeline;
    // off, the evaluator tests them at every level where its interval test cannot drop them.
    let off_scene = scene("offscreen", 48);
    let on = cycle(&off_scene, &base);
    let off = cycle(&off_scene, &with(&|a| a.cycle.skips.setup_culling = false));
    assert_eq!(off.image, on.image);
    assert!(
        on.work.setup_culled_objects >= 6,
        "{}",
        on.work.setup_culled_objects
    );
    assert_eq!(off.work.setup_culled_objects, 0);
    assert!(off.cycles > on.cycles, "{} vs {}", off.cycles, on.cycles);
    assert!(
        off.work.nodes.quadric_bounds > on.work.nodes.quadric_bounds,
        "evaluator work {} vs {}",
        off.work.nodes.quadric_bounds,
        on.work.nodes.quadric_bounds
    );
    assert_eq!(on_fig.work.setup_culled_objects, 0);
    // Bound-test culling: off, outside objects stay in the mask and are carried and tested
    // again at every level.
    let off = cycle(&fig, &with(&|a| a.cycle.skips.bound_test_culling = false));
    assert_eq!(off.image, on_fig.image);
    assert!(
        off.cycles > on_fig.cycles,
        "{} vs {}",
        off.cycles,
        on_fig.cycles
    );
    assert!(off.work.nodes.quadric_bounds > on_fig.work.nodes.quadric_bounds);
    assert!(off.work.nodes.coeff_updates > on_fig.work.nodes.coeff_updates);
    // Texture bypass: off, hits and untextured segments take the texture pipeline.
    let off = cycle(&fig, &with(&|a| a.cycle.skips.texture_bypass = false));
    assert_eq!(off.image, on_fig.image);
    assert!(
        busy(&off, "texture") > busy(&on_fig, "texture"),
        "texture busy {} vs {}",
        busy(&off, "texture"),
        busy(&on_fig, "texture")
    );
    assert_eq!(off.work.texture.bypassed, 0);
    assert!(on_fig.work.texture.bypassed > 0);
    // Smart ticking: the same timing and statistics, far fewer ticks.
    let off = cycle(&fig, &with(&|a| a.cycle.skips.smart_ticking = false));
    assert_eq!(off.image, on_fig.image);
    assert_eq!(
        off.cycles, on_fig.cycles,
        "smart ticking must not change timing"
    );
    assert_eq!(off.units, on_fig.units, "nor any unit's statistics");
    assert!(
        off.ticks > 2 * on_fig.ticks,
        "{} vs {}",
        off.ticks,
        on_fig.ticks
    );
    // ε termination: fewer cycles with it, and no pixel moves by more than ε.
    let off = cycle(&fog, &with(&|a| a.algorithm.early_termination = false));
    assert!(
        off.cycles > on_fog.cycles,
        "{} vs {}",
        off.cycles,
        on_fog.cycles
    );
    assert!(on_fog.work.nodes.early_terminated_pixels > 0);
    let eps_levels = (base.algorithm.epsilon * 255.0).ceil() as u8 + 1;
    assert!(max_level_diff(&off.image, &on_fog.image) <= eps_levels);
    // Uniform segments: far fewer cycles; the image moves by less than the algorithmic error
    // the golden model already has against the ground truth.
    // (With the depth window off: with it the golden model is within 1 level of the truth
    // here, while the fixed accumulator's per-segment roundings over the window's ~4× finer
    // depth cells add up to 12 levels when every cell is its own segment; docs/FIXED_POINT.md,
    // "Stability over cameras".)
    let cloud = {
        let mut d = scene("cloud", 32).def;
        d.camera.fit_depth = false;
        vv_scene::Scene::from_def(d, &root().join("configs/scenes")).unwrap()
    };
    let on = cycle(&cloud, &base);
    let off = cycle(&cloud, &with(&|a| a.algorithm.uniform_segments = false));
    assert!(
        off.cycles > 2 * on.cycles,
        "{} vs {}",
        off.cycles,
        on.cycles
    );
    let truth = vv_truth::render(&cloud, &vv_truth::TruthConfig::default());
    let golden = vv_ref::render(&cloud, &base.algorithm);
    let bound = max_level_diff(&golden.image, &truth.image).max(1);
    let moved = max_level_diff(&off.image, &on.image);
    assert!(
        moved <= bound,
        "uniform segments moved a pixel by {moved} > {bound} levels"
    );
}

#[test]
fn more_hardware_is_faster() {
    let s = scene("figure4", 48);
    let load = |n: &str| ArchConfig::load(&root().join(format!("configs/arch/{n}.ron"))).unwrap();
    let min = cycle(&s, &load("minimal"));
    let base = cycle(&s, &load("baseline"));
    let wide = cycle(&s, &load("wide"));
    assert_eq!(min.image, base.image);
    assert_eq!(wide.image, base.image);
    assert!(
        min.cycles > base.cycles && base.cycles > wide.cycles,
        "{} {} {}",
        min.cycles,
        base.cycles,
        wide.cycles
    );
    // More evaluator lanes shorten an evaluator-bound frame.
    let mut a = load("baseline");
    a.cycle.units.evaluator.lanes = 1;
    let one = cycle(&s, &a);
    assert!(one.cycles > base.cycles);
}

fn strip_host(mut v: serde_json::Value) -> serde_json::Value {
    v.as_object_mut().unwrap().remove("host");
    v
}

#[test]
fn run_reports_are_reproducible_and_complete() {
    let (a, b) = (tmpdir("a"), tmpdir("b"));
    for d in [&a, &b] {
        let o = vvsim(&[
            "run",
            "--out",
            d.to_str().unwrap(),
            "--width",
            "32",
            "--height",
            "32",
            "--no-truth",
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap()
    };
    let (ra, rb) = (read(&a), read(&b));
    assert_eq!(strip_host(ra.clone()), strip_host(rb));
    for k in [
        "cycles",
        "clock_mhz",
        "fps",
        "pixels",
        "units",
        "fifos",
        "work",
        "skips",
        "fixed_point",
        "bound",
        "cycles_over_bound",
        "pipeline_finish",
        "area",
        "area_breakdown",
        "area_datapaths",
        "error",
        "bit_exact_vs_functional",
        "host",
    ] {
        assert!(ra.get(k).is_some(), "report.json lacks {k}");
    }
    assert_eq!(ra["bit_exact_vs_functional"], true);
    let cycles = ra["cycles"].as_u64().unwrap();
    for (name, u) in ra["units"].as_object().unwrap() {
        let sum: u64 = ["busy", "stalled", "starved", "idle"]
            .iter()
            .map(|k| u[k].as_u64().unwrap())
            .sum();
        assert_eq!(sum, cycles, "unit {name}");
        for k in [
            "items_in",
            "items_out",
            "work",
            "work_unit",
            "bound_cycles",
            "stats",
        ] {
            assert!(u.get(k).is_some(), "unit {name} lacks {k}");
        }
        assert!(u["bound_cycles"].as_u64().unwrap() <= cycles, "unit {name}");
    }
    for k in [
        "nodes_visited",
        "tests",
        "culled_by_test",
        "culled_by_done",
        "uniform_segments",
        "leaf_segments",
        "hits",
        "early_terminated_pixels",
        "dropped_in_flight",
        "texels_fetched",
        "cache_hits",
        "cache_misses",
    ] {
        assert!(ra["work"].get(k).is_some(), "work lacks {k}");
    }
    for f in [
        "image.png",
        "float.png",
        "fixed.png",
        "error.png",
        "cost.png",
        "config.ron",
        "report.md",
    ] {
        assert!(a.join(f).exists(), "{f}");
    }
    // The resolved configuration is a loadable architecture again.
    let cfg = std::fs::read_to_string(a.join("config.ron")).unwrap();
    assert!(cfg.contains("cycle") && cfg.contains("evaluator:") && cfg.contains("lanes: 4"));
}

#[test]
fn bad_arch_files_exit_2_and_deadlocks_exit_3() {
    let base = std::fs::read_to_string(root().join("configs/arch/baseline.ron")).unwrap();
    let d = tmpdir("arch");
    for (from, to, field) in [
        (
            "subdivision_to_evaluator: (capacity: 1024",
            "subdivision_to_evaluator: (capacity: 0",
            "cycle.links.subdivision_to_evaluator.capacity",
        ),
        (
            "evaluator: (lanes: 4",
            "evaluator: (lanes: 0",
            "cycle.units.evaluator.lanes",
        ),
        (
            "accumulator: (latency: 4",
            "accumulator: (latency: 4, turbo: 1",
            "turbo",
        ),
        ("pipelines: 1", "pipelines: 1, turbo: true", "turbo"),
        ("tile_size: 16", "tile_size: 12", "cycle.tile_size"),
    ] {
        assert!(base.contains(from), "{from}");
        let f = d.join("bad.ron");
        std::fs::write(&f, base.replacen(from, to, 1)).unwrap();
        let o = vvsim(&["check", "--arch", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("bad.ron:") && err.contains(field),
            "{field}: {err}"
        );
        let key = from.split(':').next().unwrap().trim();
        let line = base
            .lines()
            .position(|l| l.trim_start().starts_with(key))
            .unwrap()
            + 1;
        assert!(
            err.contains(&format!("bad.ron:{line}:")),
            "line {line}: {err}"
        );
    }
    let dl = root().join("tests/data/deadlock-arch.ron");
    let out = d.join("out");
    let o = vvsim(&[
        "run",
        "--arch",
        dl.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "32",
        "--no-truth",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("deadlock") && err.contains("p0.subdivision") && err.contains("node stack"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn setup_and_resolve_take_their_cycles() {
    let s = scene("sphere", 32);
    let base = baseline();
    let r = cycle(&s, &base);
    let mut a = base.clone();
    a.cycle.units.accumulator.resolve_pixels_per_cycle = 1;
    let slow = cycle(&s, &a);
    // 1024 pixels at 1 per cycle instead of 4 per cycle: 768 more cycles at the frame's end.
    assert_eq!(slow.cycles, r.cycles + 1024 - 256);
    let mut a = base.clone();
    a.cycle.units.setup.transform_cycles_per_object = 116;
    let slow = cycle(&s, &a);
    assert_eq!(
        slow.cycles,
        r.cycles + 100,
        "one object, 100 more setup cycles"
    );
    assert_eq!(slow.image, r.image);
}

#[test]
fn statistics_move_when_they_should() {
    let base = baseline();
    let fig = scene("figure4", 48);
    let on = cycle(&fig, &base);
    assert_eq!(on.work.memory_lines, on.work.texture.cache_misses);
    // A tiny texel cache misses more, and waiting on memory costs cycles.
    let mut a = base.clone();
    a.cycle.units.texture.cache_lines = 4;
    a.cycle.units.texture.cache_ways = 1;
    a.cycle.units.memory.latency = 400;
    let small = cycle(&fig, &a);
    assert!(small.work.texture.cache_misses > 2 * on.work.texture.cache_misses);
    assert!(
        small.cycles > on.cycles,
        "{} vs {}",
        small.cycles,
        on.cycles
    );
    assert_eq!(small.image, on.image);
    // A smaller on-chip frame buffer writes tiles back and reads them again: more memory
    // traffic, more cycles, the same image.
    let mut a = base.clone();
    a.cycle.units.accumulator.tile_buffer_tiles = 2;
    let small_fb = cycle(&fig, &a);
    assert!(
        small_fb.cycles > on.cycles,
        "{} vs {}",
        small_fb.cycles,
        on.cycles
    );
    assert!(
        small_fb.fb_bytes > on.fb_bytes,
        "{} vs {}",
        small_fb.fb_bytes,
        on.fb_bytes
    );
    assert_eq!(small_fb.image, on.image);
    // A slow done-mask feedback lets more work for finished pixels through: dropped in
    // flight at the accumulator, never in the image.
    let fog = scene("fog", 48);
    let quick = cycle(&fog, &base);
    let mut a = base.clone();
    a.cycle.links.done_feedback.latency = 500;
    a.cycle.links.done_feedback.capacity = 2048;
    let slow = cycle(&fog, &a);
    assert!(slow.work.dropped_in_flight > quick.work.dropped_in_flight);
    // ... and more nodes tested before the news arrives.
    assert!(
        slow.work.nodes.tests > quick.work.nodes.tests,
        "{} vs {}",
        slow.work.nodes.tests,
        quick.work.nodes.tests
    );
    assert_eq!(slow.image, quick.image);
}
