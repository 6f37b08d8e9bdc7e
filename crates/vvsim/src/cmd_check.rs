//! `vvsim check`: validates a scene or an architecture file (with `--set` overrides).

use crate::load::looks_like_arch;
use crate::{fail, Fail};
use std::path::Path;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

/// The longer image side of the range analysis (`check --scene`): small enough to take about
/// a second on every shipped scene and architecture, large enough that every datapath sees
/// the words of a whole frame (every subdivision level down to pixels, every leaf rule).
pub(crate) const ANALYSIS_SIZE: u32 = 64;

/// Checks `file`: an architecture file with `--arch` or when it has a `datapath:` key, else a
/// scene. With `scene`, also runs the range analysis of the architecture on that scene.
pub(crate) fn check(
    file: &Path,
    arch: bool,
    set: &[String],
    scene: Option<&Path>,
) -> Result<(), Fail> {
    let is_arch = arch
        || std::fs::read_to_string(file)
            .map(|s| looks_like_arch(&s))
            .unwrap_or(false);
    if is_arch {
        let a = ArchConfig::load(file)?.with_overrides(set)?;
        if let Some(sc) = scene {
            return range_analysis(file, &a, set, sc);
        }
    } else if scene.is_some() {
        return Err(fail(format!(
            "--scene: {} is a scene; the range analysis takes an architecture file (check --arch FILE --scene SCENE)",
            file.display()
        )));
    } else {
        if let Some(s) = set.first() {
            return Err(fail(format!(
                "--set {s}: {} is a scene; --set overrides fields of an architecture file (check --arch FILE)",
                file.display()
            )));
        }
        Scene::load(file)?;
    }
    if set.is_empty() {
        println!("{}: ok", file.display());
    } else {
        println!("{} with --set {}: ok", file.display(), set.join(" --set "));
    }
    Ok(())
}

/// `check --arch A --scene S`: the bit-true model renders S at [`ANALYSIS_SIZE`] (the scene's
/// aspect kept, never enlarged) and the range analysis of every datapath is printed.
fn range_analysis(file: &Path, a: &ArchConfig, set: &[String], scene: &Path) -> Result<(), Fail> {
    let src =
        std::fs::read_to_string(scene).map_err(|e| fail(format!("{}: {e}", scene.display())))?;
    let name = scene.display().to_string();
    let def = vv_scene::parse_def(&src, &name)?;
    let (w, h) = (def.camera.width, def.camera.height);
    let side = w.max(h).max(1);
    let (w, h) = if side > ANALYSIS_SIZE {
        let f = |v: u32| ((v as u64 * ANALYSIS_SIZE as u64).div_ceil(side as u64) as u32).max(1);
        (f(w), f(h))
    } else {
        (w, h)
    };
    let base = scene.parent().map(Path::to_path_buf).unwrap_or_default();
    let s = Scene::parse(&src, &name, &base, Some((w, h)))?;
    let r = vv_pipeline::render(&s, a)?;
    let sum = r.summary();
    let sets = if set.is_empty() {
        String::new()
    } else {
        format!(" with --set {}", set.join(" --set "))
    };
    println!("{}{sets}: ok", file.display());
    println!(
        "range analysis: {} at {w}×{h} pixels (bit-true model), {} overflows ({} saturations, {} wraps)\n",
        scene.display(),
        sum.overflows,
        sum.saturations,
        sum.wraps
    );
    print!("{}", crate::report::range_table(&r.fixed_point));
    for f in vv_pipeline::stability::findings(&r.fixed_point) {
        println!("\noverflow: {f}");
    }
    Ok(())
}
