//! `vvsim check`: validates a scene or an architecture file (with `--set` overrides).

use crate::{fail, Fail};
use std::path::Path;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

/// The longer image side of the range analysis (`check --scene`): small enough to take about
/// a second on every shipped scene and architecture, large enough that every datapath sees
/// the words of a whole frame (every subdivision level down to pixels, every leaf rule).
pub(crate) const ANALYSIS_SIZE: u32 = 64;

/// What `check` takes a file for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Scene,
    Arch,
}

/// Where a parse error is, for comparing how far two parses got (a success is furthest).
fn reached(e: &vv_scene::SceneError) -> (usize, usize) {
    match e {
        vv_scene::SceneError::Parse { line, col, .. }
        | vv_scene::SceneError::Invalid { line, col, .. } => (*line, *col),
        vv_scene::SceneError::Io { .. } => (0, 0),
    }
}

/// Decides what `src` is by parsing it as both: the kind that parses wins; when neither
/// does, the one whose error comes later in the file (it got further), a scene on a tie.
/// A word in a comment or a name never decides.
pub(crate) fn classify(src: &str, file: &str) -> (Kind, Option<String>) {
    let scene = vv_scene::parse_def(src, file).err();
    let Some(se) = scene else {
        return (Kind::Scene, None);
    };
    let arch = vv_scene::parse_ron::<ArchConfig>(src, file).err();
    let Some(ae) = arch else {
        return (Kind::Arch, None);
    };
    // Said only when the two parses got equally far: then the choice is a guess.
    let note = (reached(&ae) == reached(&se)).then(|| {
        " (it parses neither as a scene nor as an architecture file; reported as a scene: pass --arch or --scene-file to choose)".to_string()
    });
    if reached(&ae) > reached(&se) {
        (Kind::Arch, None)
    } else {
        (Kind::Scene, note)
    }
}

/// Checks `file`: as `kind`, or as what parsing it says ([`classify`]). With `scene`, also
/// runs the range analysis of the architecture on that scene. A scene is checked without
/// building its textures.
pub(crate) fn check(
    file: &Path,
    kind: Option<Kind>,
    set: &[String],
    scene: Option<&Path>,
) -> Result<(), Fail> {
    let src = vv_scene::input::read_text(file)?;
    let name = file.display().to_string();
    let (kind, note) = match kind {
        Some(k) => (k, None),
        None if scene.is_some() || !set.is_empty() => {
            // --scene and --set only make sense for an architecture: judge it as one unless it
            // is plainly a scene.
            match classify(&src, &name) {
                (Kind::Scene, None) => (Kind::Scene, None),
                _ => (Kind::Arch, None),
            }
        }
        None => classify(&src, &name),
    };
    let with_note =
        |e: vv_scene::SceneError| -> Fail { fail(format!("{e}{}", note.as_deref().unwrap_or(""))) };
    if kind == Kind::Arch {
        let a = ArchConfig::parse(&src, &name)
            .map_err(with_note)?
            .with_overrides(set)?;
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
        let base = file.parent().map(Path::to_path_buf).unwrap_or_default();
        Scene::check(&src, &name, &base).map_err(with_note)?;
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
    let src = vv_scene::input::read_text(scene)?;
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
    for f in vv_pipeline::stability::findings(&r.fixed_point, a) {
        println!("\noverflow: {f}");
    }
    Ok(())
}
