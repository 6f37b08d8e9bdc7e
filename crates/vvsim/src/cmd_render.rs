//! `vvsim render`: one model's image and, beside it, a .json of its work counters.

use crate::io::{guard_output, write_atomic};
use crate::load::{
    fixed_arch, golden_config, input_files, load_arch, load_scene, Models, DEFAULT_SCENE_NAME,
};
use crate::{fail, ArchArgs, Fail, GoldenArgs, Model, SceneArgs};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vv_truth::TruthConfig;

#[derive(Serialize)]
struct RenderReport<'a, C: Serialize> {
    model: &'static str,
    scene: String,
    /// The `--set` options applied to the architecture, as given.
    overrides: &'a [String],
    width: u32,
    height: u32,
    wall_s: f64,
    counters: C,
}

/// `vvsim render`: one model's image into `out` (a .png) and its counters beside it (.json).
pub(crate) fn render(
    args: &SceneArgs,
    model: Model,
    out: &Path,
    arch_args: &ArchArgs,
    g: &GoldenArgs,
) -> Result<(), Fail> {
    if out.extension().and_then(|e| e.to_str()) != Some("png") {
        return Err(fail(format!("--out {}: must end in .png", out.display())));
    }
    let (arch, arch_name) = load_arch(arch_args)?;
    let overrides = arch_args.set.as_slice();
    let models = Models {
        cycle: false,
        fixed: model == Model::Fixed,
        float: model == Model::Float,
        truth: model == Model::Truth,
    };
    let scene = load_scene(args, &arch, models)?;
    // Nothing this command reads (scene, architecture, texture layers) may be overwritten.
    let files = input_files(args, arch_args, &scene);
    let inputs: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
    guard_output(out, &inputs)?;
    let json_path = out.with_extension("json");
    guard_output(&json_path, &inputs)?;
    let cfg = golden_config(arch.algorithm, g)?;
    let name = args
        .scene
        .as_ref()
        .map_or(DEFAULT_SCENE_NAME.to_string(), |p| p.display().to_string());
    let start = Instant::now();
    let (w, h) = (scene.camera.width, scene.camera.height);
    let json = match model {
        Model::Float => {
            let r = vv_ref::render(&scene, &cfg);
            r.image.write_png(out)?;
            serde_json::to_string_pretty(&RenderReport {
                model: "float",
                scene: name,
                overrides,
                width: w,
                height: h,
                wall_s: start.elapsed().as_secs_f64(),
                counters: r.counters,
            })?
        }
        Model::Truth => {
            let r = vv_truth::render(&scene, &TruthConfig::default());
            r.image.write_png(out)?;
            serde_json::to_string_pretty(&RenderReport {
                model: "truth",
                scene: name,
                overrides,
                width: w,
                height: h,
                wall_s: start.elapsed().as_secs_f64(),
                counters: r.counters,
            })?
        }
        Model::Fixed => {
            let arch = fixed_arch(&arch, cfg)?;
            let r = vv_pipeline::render(&scene, &arch)?;
            r.image.write_png(out)?;
            #[derive(Serialize)]
            struct FixedReport<'a> {
                model: &'static str,
                scene: String,
                arch: String,
                overrides: &'a [String],
                width: u32,
                height: u32,
                wall_s: f64,
                counters: &'a vv_ref::Counters,
                fixed_point: vv_pipeline::functional::FixedPointSummary,
            }
            serde_json::to_string_pretty(&FixedReport {
                model: "fixed",
                scene: name,
                arch: arch_name,
                overrides,
                width: w,
                height: h,
                wall_s: start.elapsed().as_secs_f64(),
                counters: &r.counters,
                fixed_point: r.summary(),
            })?
        }
    };
    write_atomic(&json_path, &json)?;
    println!("wrote {} and {}", out.display(), json_path.display());
    Ok(())
}
