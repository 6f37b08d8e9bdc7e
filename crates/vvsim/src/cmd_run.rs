//! `vvsim run`: the main job. All four models on one scene, the images, the resolved
//! configuration and the report.

use crate::failure::{check_bit_exact, sim_failure};
use crate::io::{guard_output, write_atomic, write_cost_map, write_heatmap};
use crate::load::{fixed_arch, golden_config, load_arch, load_scene, DEFAULT_SCENE_NAME};
use crate::report::{error_between, markdown, ErrorReport, Host, Models, RunReport};
use crate::{fail, ArchArgs, Fail, GoldenArgs, SceneArgs};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vv_pipeline::ArchConfig;
use vv_truth::TruthConfig;

/// `vvsim run`: cycle, bit-true, float golden and (unless `no_truth`) ground-truth models
/// on one scene, written into the folder `out`. A deadlock is exit code 3; an engine error or
/// a cycle image that is not bit exact is a model bug, exit code 4 (after the outputs are
/// written).
pub(crate) fn run(
    args: &SceneArgs,
    out: &Path,
    no_truth: bool,
    arch_args: &ArchArgs,
    g: &GoldenArgs,
) -> Result<(), Fail> {
    let (arch, arch_name) = load_arch(arch_args)?;
    let scene = load_scene(args)?;
    let cfg = golden_config(arch.algorithm, g)?;
    let arch = fixed_arch(&arch, cfg)?;
    let mut inputs: Vec<&Path> = args.scene.iter().map(PathBuf::as_path).collect();
    inputs.extend(arch_args.arch.as_deref());
    let outputs = [
        "image.png",
        "float.png",
        "fixed.png",
        "truth.png",
        "error.png",
        "cost.png",
        "config.ron",
        "report.json",
        "report.md",
    ];
    std::fs::create_dir_all(out).map_err(|e| fail(format!("{}: {e}", out.display())))?;
    for f in outputs {
        guard_output(&out.join(f), &inputs)?;
    }
    let (w, h) = (scene.camera.width, scene.camera.height);
    let start = Instant::now();
    let t0 = Instant::now();
    let mut reg = vv_fixed::DatapathRegistry::new();
    let setup = vv_pipeline::functional::Setup::new(&scene, &arch, &mut reg)?;
    let cycle = vv_cycle::run(&setup).map_err(sim_failure)?;
    let cycle_s = t0.elapsed().as_secs_f64();
    cycle.image.write_png(&out.join("image.png"))?;
    write_cost_map(&out.join("cost.png"), &cycle.cost, w, h)?;
    let t0 = Instant::now();
    let fixed = vv_pipeline::render(&scene, &arch)?;
    let fixed_s = t0.elapsed().as_secs_f64();
    fixed.image.write_png(&out.join("fixed.png"))?;
    let t0 = Instant::now();
    let float = vv_ref::render(&scene, &cfg);
    let float_s = t0.elapsed().as_secs_f64();
    float.image.write_png(&out.join("float.png"))?;
    let (fa, fb) = (float.image.to_rgb8(), fixed.image.to_rgb8());
    write_heatmap(&out.join("error.png"), &fa, &fb, w, h)?;
    let (truth, truth_s) = if no_truth {
        (None, None)
    } else {
        let t0 = Instant::now();
        let t = vv_truth::render(&scene, &TruthConfig::default());
        let s = t0.elapsed().as_secs_f64();
        t.image.write_png(&out.join("truth.png"))?;
        (Some(t), Some(s))
    };
    #[derive(Serialize)]
    struct Resolved<'a> {
        scene: &'a vv_scene::SceneDef,
        /// The architecture with every override (`--set` and the algorithm flags) applied.
        arch: &'a ArchConfig,
        /// The `--set` options, as given (already applied to `arch`).
        overrides: &'a [String],
        truth: TruthConfig,
    }
    let resolved = ron::ser::to_string_pretty(
        &Resolved {
            scene: &scene.def,
            arch: &arch,
            overrides: &arch_args.set,
            truth: TruthConfig::default(),
        },
        ron::ser::PrettyConfig::default(),
    )?;
    write_atomic(&out.join("config.ron"), &resolved)?;
    let name = args
        .scene
        .as_ref()
        .map_or(DEFAULT_SCENE_NAME.to_string(), |p| p.display().to_string());
    let creport = vv_cycle::report::CycleReport::new(
        &cycle,
        &arch.cycle,
        cfg.early_termination,
        cfg.uniform_segments,
    );
    let simulated_s = cycle.cycles as f64 / (arch.cycle.clock_mhz * 1e6);
    let report = RunReport {
        scene: name,
        arch: arch_name,
        overrides: arch_args.set.clone(),
        width: w,
        height: h,
        pixels: w as u64 * h as u64,
        cycle: creport,
        error: ErrorReport {
            fixed_vs_float: error_between(&float.image, &fixed.image),
            float_vs_truth: truth
                .as_ref()
                .map(|t| error_between(&t.image, &float.image)),
            cycle_vs_float: error_between(&float.image, &cycle.image),
        },
        bit_exact_vs_functional: cycle.image == fixed.image,
        models: Models {
            float: float.counters.clone(),
            fixed: fixed.counters.clone(),
            fixed_point: fixed.summary(),
            truth: truth.as_ref().map(|t| t.counters.clone()),
        },
        host: Host {
            wall_s: start.elapsed().as_secs_f64(),
            cycle_s,
            fixed_s,
            float_s,
            truth_s,
            cycles_per_s: cycle.cycles as f64 / cycle_s.max(1e-9),
            slowdown: cycle_s / simulated_s.max(1e-12),
        },
    };
    write_atomic(
        &out.join("report.json"),
        &serde_json::to_string_pretty(&report)?,
    )?;
    write_atomic(&out.join("report.md"), &markdown(&report))?;
    let c = &report.cycle;
    println!(
        "scene        {} ({}×{}), arch {}",
        report.scene, w, h, report.arch
    );
    if !report.overrides.is_empty() {
        println!("overrides    --set {}", report.overrides.join(" --set "));
    }
    println!(
        "cycles       {} ({:.1} fps at {} MHz, {} pipeline(s))",
        c.cycles, c.fps, c.clock_mhz, c.pipelines
    );
    println!(
        "bottleneck   {} ({} cycles of {} at peak rate, {:.1}% occupied; cycles ÷ bound {:.2})",
        c.bound.unit,
        c.bound.bound_cycles,
        c.bound.work_unit,
        c.bound.utilization * 100.0,
        c.cycles_over_bound
    );
    println!(
        "bit exact    {} (cycle model vs bit-true functional model)",
        report.bit_exact_vs_functional
    );
    let e = report.error.fixed_vs_float;
    println!(
        "fixed↔float  PSNR {:.2} dB, max {}, SSIM {:.4}; {} overflows",
        e.psnr_db, e.max_abs, e.ssim, report.cycle.fixed_point.overflows
    );
    if let Some(e) = report.error.float_vs_truth {
        println!(
            "float↔truth  PSNR {:.2} dB, max {}, SSIM {:.4}",
            e.psnr_db, e.max_abs, e.ssim
        );
    }
    println!(
        "host         {:.2} s (cycle model {:.2} s, {:.2} Mcycles/s, slowdown {:.0}×)",
        report.host.wall_s,
        cycle_s,
        report.host.cycles_per_s / 1e6,
        report.host.slowdown
    );
    println!("wrote        {}", out.display());
    // Written and reported first, so the difference can be looked at (image.png vs fixed.png).
    check_bit_exact(&cycle.image, &fixed.image)
}
