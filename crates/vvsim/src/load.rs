//! Loading the inputs of a command: the scene (with size overrides), the architecture (with
//! `--set` overrides) and the algorithm parameters (with their flags).

use crate::{fail, ArchArgs, Fail, GoldenArgs, SceneArgs};
use std::path::{Path, PathBuf};
use vv_pipeline::ArchConfig;
use vv_ref::GoldenConfig;
use vv_scene::Scene;

/// The built-in default scene (the paper's Figure 4), so `vvsim run` needs no file.
pub(crate) const DEFAULT_SCENE: &str = include_str!("../../../configs/scenes/figure4.ron");
pub(crate) const DEFAULT_SCENE_NAME: &str = "<built-in figure4.ron>";
/// The built-in default architecture.
pub(crate) const DEFAULT_ARCH_NAME: &str = "<built-in baseline.ron>";

/// The scene: the file given, or the built-in one, at the size the flags say.
pub(crate) fn load_scene(args: &SceneArgs) -> Result<Scene, Fail> {
    let size = match (args.width, args.height) {
        (None, None) => None,
        (w, h) => {
            for (name, v) in [("--width", w), ("--height", h)] {
                if let Some(v) = v {
                    if v == 0 || v > vv_scene::MAX_RESOLUTION {
                        return Err(fail(format!(
                            "{name} {v}: must be in 1..={}",
                            vv_scene::MAX_RESOLUTION
                        )));
                    }
                }
            }
            Some((w, h))
        }
    };
    let (src, name, base) = match &args.scene {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| fail(format!("{}: {e}", p.display())))?,
            p.display().to_string(),
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (
            DEFAULT_SCENE.to_string(),
            DEFAULT_SCENE_NAME.to_string(),
            PathBuf::new(),
        ),
    };
    // Resolve a one-sided override against the file's own size.
    let size = match size {
        None => None,
        Some((w, h)) => {
            let def = vv_scene::parse_def(&src, &name)?;
            Some((
                w.unwrap_or(def.camera.width),
                h.unwrap_or(def.camera.height),
            ))
        }
    };
    Ok(Scene::parse(&src, &name, &base, size)?)
}

/// Whether a config text is an arch file (it has a `datapath:` key outside comments).
pub(crate) fn looks_like_arch(src: &str) -> bool {
    src.lines().any(|l| {
        let code = l.split("//").next().unwrap_or("");
        code.trim_start().starts_with("datapath:") || code.contains("(datapath:")
    })
}

/// The architecture: the file given, or the built-in baseline, with the `--set` overrides
/// applied and validated.
pub(crate) fn load_arch(args: &ArchArgs) -> Result<(ArchConfig, String), Fail> {
    let (arch, name) = match &args.arch {
        Some(p) => (ArchConfig::load(p)?, p.display().to_string()),
        None => (ArchConfig::baseline(), DEFAULT_ARCH_NAME.to_string()),
    };
    Ok((arch.with_overrides(&args.set)?, name))
}

/// The algorithm parameters: `base` (an arch file's) overridden by the flags given.
pub(crate) fn golden_config(base: GoldenConfig, a: &GoldenArgs) -> Result<GoldenConfig, Fail> {
    let depth_bits = a.depth_bits.unwrap_or(base.depth_bits);
    let epsilon = a.epsilon.unwrap_or(base.epsilon);
    let lod_bias = a.lod_bias.unwrap_or(base.lod_bias);
    if depth_bits == 0 || depth_bits > 24 {
        return Err(fail(format!(
            "--depth-bits {depth_bits}: must be in 1..=24"
        )));
    }
    if !(epsilon.is_finite() && (0.0..1.0).contains(&epsilon)) {
        return Err(fail(format!("--epsilon {epsilon}: must be in [0, 1)")));
    }
    if !lod_bias.is_finite() {
        return Err(fail("--lod-bias must be finite".into()));
    }
    Ok(GoldenConfig {
        depth_bits,
        epsilon,
        early_termination: base.early_termination && !a.no_early_termination,
        uniform_segments: base.uniform_segments && !a.no_uniform_segments,
        lod_bias,
        w_mode: if a.w_centre {
            vv_ref::WMode::Centre
        } else {
            base.w_mode
        },
    })
}

/// The arch with its algorithm section replaced by the resolved one, re-validated (a flag can
/// make ε unrepresentable in the arch's transparency format).
pub(crate) fn fixed_arch(arch: &ArchConfig, cfg: GoldenConfig) -> Result<ArchConfig, Fail> {
    let a = ArchConfig {
        algorithm: cfg,
        ..arch.clone()
    };
    a.validate().map_err(|e| {
        fail(format!(
            "{}: {} (after command-line overrides)",
            vv_scene::locate::path_string(&e.path),
            e.msg
        ))
    })?;
    Ok(a)
}

/// Every file an invocation on this scene and architecture reads: the scene file, the
/// architecture file and the scene's texture layers.
pub(crate) fn input_files(args: &SceneArgs, arch: &ArchArgs, scene: &Scene) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = args.scene.iter().cloned().collect();
    v.extend(arch.arch.iter().cloned());
    let base = args
        .scene
        .as_ref()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_default();
    v.extend(scene.layer_files(&base));
    v
}
