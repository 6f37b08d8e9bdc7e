//! `vvsim run`: the main job. All four models on one scene, the images, the resolved
//! configuration and the report.

use crate::failure::check_bit_exact;
use crate::io::{check_writable, guard_output, write_atomic};
use crate::load::{
    fixed_arch, golden_config, input_files, load_arch, load_scene, warn_naive_ticking, Models,
    DEFAULT_SCENE_NAME,
};
use crate::report::markdown;
use crate::simulate::{simulate, PointInputs, Truth};
use crate::{fail, ArchArgs, Fail, GoldenArgs, SceneArgs};
use std::path::{Path, PathBuf};

/// `vvsim run`: cycle, bit-true, float golden and (unless `no_truth`) ground-truth models
/// on one scene, written into the folder `out`. A deadlock is exit code 3; an engine error or
/// a cycle image that is not bit exact is a model bug, exit code 4 (after the outputs are
/// written).
pub(crate) fn run(
    args: &SceneArgs,
    out: &Path,
    no_truth: bool,
    allow_overflow: bool,
    arch_args: &ArchArgs,
    g: &GoldenArgs,
    fast: &crate::fast::FastArgs,
) -> Result<(), Fail> {
    let (arch, arch_name) = load_arch(arch_args)?;
    // The fast modes run the bit-true model and (--sample) cycle-model runs on a part of
    // the frame only (crate::fast).
    let models = Models {
        cycle: fast.sample.is_some() || !fast.active(),
        fixed: true,
        float: !fast.active(),
        truth: !no_truth && !fast.active(),
    };
    let scene = load_scene(args, &arch, models)?;
    warn_naive_ticking(&arch);
    let cfg = golden_config(arch.algorithm, g)?;
    let arch = fixed_arch(&arch, cfg)?;
    // Up front: a datapath that overflows on this scene and camera refuses the run (exit 2)
    // unless the user asked to see the overflowed image (vv_pipeline::stability).
    let base = args
        .scene
        .as_ref()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_default();
    let findings = overflow_findings(&scene, &base, &arch)?;
    if let (Some(f), false) = (findings.first(), allow_overflow) {
        // One line: the first finding, and how many more `vvsim check --scene` lists.
        let more = match findings.len() - 1 {
            0 => String::new(),
            n => format!(" (and {n} more datapath(s): vvsim check --arch A --scene S lists them)"),
        };
        return Err(fail(format!("refused: {f}{more}")));
    }
    for f in &findings {
        eprintln!("warning: {f}");
    }
    // Nothing this command reads (scene, architecture, texture layers) may be overwritten.
    let files = input_files(args, arch_args, &scene);
    let inputs: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
    let full_outputs = [
        "image.png",
        "float.png",
        "fixed.png",
        "truth.png",
        "error.png",
        "cost.png",
        "config.ron",
        "report.json",
        "report.md",
        "completion.png",
        "utilization.svg",
        "occupancy.svg",
        "throughput.svg",
        "report.html",
    ];
    let fast_outputs = ["fixed.png", "config.ron", "report.json", "report.md"];
    let outputs: &[&str] = if fast.active() {
        &fast_outputs
    } else {
        &full_outputs
    };
    // Every output path is checked before any model runs; a folder this run created is
    // removed again when a check fails.
    let created = !out.exists();
    std::fs::create_dir_all(out).map_err(|e| fail(format!("{}: {e}", out.display())))?;
    if created {
        // Removed by the Ctrl-C handler if it is still empty.
        vv_scene::frame::pending()
            .created_dirs
            .push(out.to_path_buf());
    }
    let checked = outputs.iter().try_for_each(|f| {
        let p = out.join(f);
        guard_output(&p, &inputs)?;
        check_writable(&p)
    });
    if let Err(e) = checked {
        if created {
            let _ = std::fs::remove_dir(out);
        }
        return Err(e);
    }
    let (w, h) = (scene.camera.width, scene.camera.height);
    let name = args
        .scene
        .as_ref()
        .map_or(DEFAULT_SCENE_NAME.to_string(), |p| p.display().to_string());
    if fast.active() {
        let run = crate::fast::run_fast(fast, &scene, name, &arch, arch_name, &arch_args.set)
            .inspect_err(|_| {
                if created {
                    let _ = std::fs::remove_dir(out);
                }
            })?;
        let config_ron = crate::simulate::config_ron(&scene, &arch, &arch_args.set)?;
        return crate::fast::write(out, &run, &config_ron);
    }
    let sim = simulate(PointInputs {
        scene: &scene,
        scene_name: name,
        arch: &arch,
        arch_name,
        overrides: &arch_args.set,
        truth: if no_truth {
            Truth::None
        } else {
            Truth::Compute
        },
    })
    .inspect_err(|_| {
        // Refused before anything was written (e.g. a node stack too small for the root's
        // children): the folder this run created goes again (remove_dir leaves a full one).
        if created {
            let _ = std::fs::remove_dir(out);
        }
    })?;
    sim.image.write_png(&out.join("image.png"))?;
    crate::plots::write_cost(&out.join("cost.png"), &sim.cost, w, h)?;
    sim.fixed.write_png(&out.join("fixed.png"))?;
    sim.float.write_png(&out.join("float.png"))?;
    let (fa, fb) = (sim.float.to_rgb8(), sim.fixed.to_rgb8());
    crate::plots::write_error(&out.join("error.png"), &fa, &fb, w, h)?;
    if let Some(t) = &sim.truth {
        t.write_png(&out.join("truth.png"))?;
    }
    write_atomic(&out.join("config.ron"), &sim.config_ron)?;
    let report = &sim.report;
    write_atomic(
        &out.join("report.json"),
        &serde_json::to_string_pretty(report)?,
    )?;
    let md = markdown(report);
    write_atomic(&out.join("report.md"), &md)?;
    // The maps, plots and the page (once per run; docs/REPORTS.md).
    let views = crate::trace_args::take_views();
    crate::plots::write_run_plots(out, &report.cycle.units, views.as_ref(), w, h)?;
    crate::html::write_report(
        out,
        &report.scene,
        &md,
        &sim.config_ron,
        sim.truth.is_some(),
    )?;
    let cycle_s = report.host.cycle_s;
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
    check_bit_exact(&sim.image, &sim.fixed)
}

/// The up-front overflow check: the bit-true model on `scene` at the probe size
/// (`vv_pipeline::stability`).
pub(crate) fn overflow_findings(
    scene: &vv_scene::Scene,
    base: &Path,
    arch: &vv_pipeline::ArchConfig,
) -> Result<Vec<vv_pipeline::stability::Finding>, Fail> {
    let mut def = scene.def.clone();
    let (w, h) = vv_pipeline::stability::probe_size(scene.camera.width, scene.camera.height);
    def.camera.width = w;
    def.camera.height = h;
    let small = vv_scene::Scene::from_def(def, base)
        .map_err(|e| fail(format!("the overflow probe's scene: {}", e.msg)))?;
    Ok(vv_pipeline::stability::probe(&small, arch)?)
}
