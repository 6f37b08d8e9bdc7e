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

/// The scene: the file given, or the built-in one, at the size the flags say. Before any
/// texture or model memory is allocated, the run's memory is estimated for `models` on
/// `arch` and refused over the budget (`--memory-limit`).
pub(crate) fn load_scene(
    args: &SceneArgs,
    arch: &ArchConfig,
    models: Models,
) -> Result<Scene, Fail> {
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
            vv_scene::input::read_text(p)?,
            p.display().to_string(),
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (
            DEFAULT_SCENE.to_string(),
            DEFAULT_SCENE_NAME.to_string(),
            PathBuf::new(),
        ),
    };
    let mut def = vv_scene::parse_def(&src, &name)?;
    // Resolve a one-sided override against the file's own size.
    let size = size.map(|(w, h)| {
        (
            w.unwrap_or(def.camera.width),
            h.unwrap_or(def.camera.height),
        )
    });
    if let Some((w, h)) = size {
        (def.camera.width, def.camera.height) = (w, h);
    }
    // A size out of range is the validation's message (located), not an estimate.
    let sized = (1..=vv_scene::MAX_RESOLUTION).contains(&def.camera.width)
        && (1..=vv_scene::MAX_RESOLUTION).contains(&def.camera.height);
    if sized {
        check_memory(&def, &base, arch, models)?;
    }
    Ok(Scene::parse(&src, &name, &base, size)?)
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

/// The memory budget of this process's runs, bytes (`--memory-limit`; `None`: no limit).
static MEMORY_LIMIT: std::sync::Mutex<Option<Option<u64>>> = std::sync::Mutex::new(None);

/// Sets the memory budget from `--memory-limit` (`None`: the default).
pub(crate) fn set_memory_limit(arg: Option<&str>) -> Result<(), Fail> {
    let v = match arg {
        None => default_memory_limit(),
        Some(s) => parse_size(s).ok_or_else(|| {
            fail(format!(
                "--memory-limit {s}: expected a size such as 512M, 4G or 1.5G (bytes without a suffix), or `off`"
            ))
        })?,
    };
    *MEMORY_LIMIT.lock().unwrap_or_else(|e| e.into_inner()) = Some(v);
    Ok(())
}

fn memory_limit() -> Option<u64> {
    let set = *MEMORY_LIMIT.lock().unwrap_or_else(|e| e.into_inner());
    set.unwrap_or_else(default_memory_limit)
}

/// `512M`, `4G`, `1.5G`, `100000` (bytes), `off` (no limit: `Some(None)`).
pub(crate) fn parse_size(s: &str) -> Option<Option<u64>> {
    let t = s.trim();
    if t.eq_ignore_ascii_case("off") || t.eq_ignore_ascii_case("none") {
        return Some(None);
    }
    let (num, mult) = match t.char_indices().last()? {
        (i, 'k' | 'K') => (&t[..i], 1u64 << 10),
        (i, 'm' | 'M') => (&t[..i], 1 << 20),
        (i, 'g' | 'G') => (&t[..i], 1 << 30),
        (i, 't' | 'T') => (&t[..i], 1 << 40),
        _ => (t, 1),
    };
    let v: f64 = num.trim().parse().ok()?;
    (v.is_finite() && v > 0.0 && v * (mult as f64) < 1.8e19)
        .then_some(Some((v * mult as f64) as u64))
}

/// The default budget: half the machine's memory (`MemTotal` of /proc/meminfo), and at most
/// three quarters of the address-space limit (`ulimit -v`) when one is set; no limit when
/// neither can be read.
pub(crate) fn default_memory_limit() -> Option<u64> {
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        m.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
            .map(|kb| kb * 1024 / 2)
    });
    let rlimit = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|m| {
            m.lines()
                .find(|l| l.starts_with("Max address space"))
                .and_then(|l| l.split_whitespace().nth(3)?.parse::<u64>().ok())
                .map(|b| b / 4 * 3)
        });
    match (total, rlimit) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Which models a command runs (for the memory estimate).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Models {
    pub(crate) cycle: bool,
    pub(crate) fixed: bool,
    pub(crate) float: bool,
    pub(crate) truth: bool,
}

/// Bytes per pixel of each model's working memory at its peak, and of the images a run keeps
/// while the next model runs. Measured peak resident memory (`/usr/bin/time -f %M`) over
/// 256² to 1024² pixels, 1 to 8 pipelines, then about a fifth added (docs/RELIABILITY.md).
const BPP_CYCLE_BASE: u64 = 40;
const BPP_CYCLE_PER_PIPELINE: u64 = 95;
const BPP_FIXED: u64 = 140;
const BPP_FLOAT: u64 = 100;
const BPP_TRUTH: u64 = 60;
const BPP_KEPT_IMAGE: u64 = 28;
/// Memory of the program itself, its tables and small buffers.
const FIXED_OVERHEAD: u64 = 32 << 20;

/// An estimate, in bytes, of the peak memory of running `models` on this scene and
/// architecture: each model's per-pixel working memory (the cycle model's grows with the
/// pipelines: each has its accumulator state, done flags and frame-buffer tiles of the whole
/// frame), the images kept between models, the MIP pyramids of the used textures (the
/// scene's, 12 bytes a texel, and the texel words of the bit-true and the cycle model's
/// setups, `TEXEL_WORD_BYTES` a texel each) and the program.
pub(crate) fn memory_estimate(
    def: &vv_scene::SceneDef,
    base: &Path,
    arch: &ArchConfig,
    m: Models,
) -> u64 {
    let px = def.camera.width as u64 * def.camera.height as u64;
    let p = arch.cycle.pipelines as u64;
    let phases = [
        (m.cycle, BPP_CYCLE_BASE + BPP_CYCLE_PER_PIPELINE * p),
        (m.fixed, BPP_FIXED),
        (m.float, BPP_FLOAT),
        (m.truth, BPP_TRUTH),
    ];
    let peak = phases
        .iter()
        .filter(|x| x.0)
        .map(|x| x.1)
        .max()
        .unwrap_or(0);
    let kept = phases.iter().filter(|x| x.0).count() as u64 * BPP_KEPT_IMAGE;
    let textures: u64 = def
        .used_texture_dims(base)
        .into_iter()
        .map(|d| {
            let bytes = vv_scene::Texture::pyramid_bytes(d);
            let texels = bytes / std::mem::size_of::<[f32; 3]>() as u64;
            let words = vv_pipeline::datapath::texture::TEXEL_WORD_BYTES as u64;
            bytes.saturating_add(texels.saturating_mul(2 * words))
        })
        .sum();
    px.saturating_mul(peak + kept)
        .saturating_add(textures)
        .saturating_add(FIXED_OVERHEAD)
}

/// Refuses (exit 2, with the estimate) a run whose estimated memory exceeds the budget.
pub(crate) fn check_memory(
    def: &vv_scene::SceneDef,
    base: &Path,
    arch: &ArchConfig,
    m: Models,
) -> Result<(), Fail> {
    let Some(limit) = memory_limit() else {
        return Ok(());
    };
    let need = memory_estimate(def, base, arch, m);
    if need > limit {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        return Err(fail(format!(
            "this run would need about {:.2} GiB of memory ({}×{} pixels, {} pipeline(s)), over the budget of {:.2} GiB; make the image smaller (--width/--height), use fewer pipelines, or raise the budget with --memory-limit (e.g. --memory-limit {:.0}G)",
            gib(need),
            def.camera.width,
            def.camera.height,
            arch.cycle.pipelines,
            gib(limit),
            gib(need).ceil() + 1.0
        )));
    }
    Ok(())
}

/// Naive ticking (`cycle.skips.smart_ticking=false`) is a debugging mode: the same cycles,
/// statistics and image, at a host time that grows with units × cycles (a configuration that
/// takes 0.06 s smart can take minutes). Said on stderr whenever a run uses it.
pub(crate) fn warn_naive_ticking(arch: &ArchConfig) {
    if !arch.cycle.skips.smart_ticking {
        eprintln!(
            "warning: cycle.skips.smart_ticking is false: naive ticking is a debugging mode (same cycles and image, every unit ticked every cycle: far slower; Ctrl-C stops the run)"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("512M"), Some(Some(512 << 20)));
        assert_eq!(parse_size("1.5G"), Some(Some(3 << 29)));
        assert_eq!(parse_size("100000"), Some(Some(100_000)));
        assert_eq!(parse_size("off"), Some(None));
        for bad in ["", "abc", "-1G", "0", "1e30T", "NaN"] {
            assert_eq!(parse_size(bad), None, "{bad}");
        }
    }

    #[test]
    fn the_estimate_grows_with_pixels_pipelines_and_textures() {
        let src = include_str!("../../../configs/scenes/figure4.ron");
        let mut def = vv_scene::parse_def(src, "f").unwrap();
        let all = Models {
            cycle: true,
            fixed: true,
            float: true,
            truth: true,
        };
        let base = ArchConfig::baseline();
        let mut wide = base.clone();
        wide.cycle.pipelines = 8;
        let p = Path::new(".");
        let e1 = memory_estimate(&def, p, &base, all);
        assert!(memory_estimate(&def, p, &wide, all) > e1);
        (def.camera.width, def.camera.height) = (8192, 8192);
        let big = memory_estimate(&def, p, &base, all);
        // The figure: 8192² takes several GiB; the estimate must say so.
        assert!(big > 8 << 30, "{big}");
        let textured = def.used_texture_dims(p);
        assert_eq!(textured.len(), 1, "figure4 has one used texture");
    }
}
