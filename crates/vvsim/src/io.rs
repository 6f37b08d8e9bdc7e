//! Output files: the guard against overwriting an input, atomic writes, PNG reading and the
//! error heatmap of `vvsim compare` (the maps of `vvsim run`, with colour bars: `plots.rs`).

use crate::{fail, Fail};
use std::path::Path;

/// The identity of an existing file: its canonical path (symlinks resolved) and, on Unix, its
/// device and inode (hard links).
fn identity(p: &Path) -> Option<(std::path::PathBuf, Option<(u64, u64)>)> {
    let canon = std::fs::canonicalize(p).ok()?;
    #[cfg(unix)]
    let inode = {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(&canon).ok().map(|m| (m.dev(), m.ino()))
    };
    #[cfg(not(unix))]
    let inode = None;
    Some((canon, inode))
}

/// Refuses to write an output over any file the invocation reads (scene, architecture,
/// texture layers, sweep files), compared by canonical path and by inode, so neither a
/// symlink nor a hard link can make an output overwrite an input.
pub(crate) fn guard_output(out: &Path, inputs: &[&Path]) -> Result<(), Fail> {
    let Some((o, oi)) = identity(out) else {
        // Nothing exists there yet: it cannot be an input.
        return Ok(());
    };
    for i in inputs {
        if let Some((c, ci)) = identity(i) {
            if c == o || (oi.is_some() && ci == oi) {
                return Err(fail(format!(
                    "{}: refusing to overwrite an input file ({})",
                    out.display(),
                    i.display()
                )));
            }
        }
    }
    Ok(())
}

/// Checks, before any model runs, that an output can be written at `path`: not a folder,
/// and its folder takes a file (a probe, removed at once).
pub(crate) fn check_writable(path: &Path) -> Result<(), Fail> {
    if path.is_dir() {
        return Err(fail(format!(
            "{}: is a directory, not an output file",
            path.display()
        )));
    }
    let probe = vv_scene::frame::tmp_path(path);
    std::fs::write(&probe, b"")
        .map_err(|e| fail(format!("{}: cannot be written: {e}", path.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes text atomically: a temporary sibling, then a rename; the temporary file does not
/// outlive a failure.
pub(crate) fn write_atomic(path: &Path, text: &str) -> Result<(), Fail> {
    vv_scene::frame::write_atomic_with(path, |tmp| {
        std::fs::write(tmp, text).map_err(|e| e.to_string())
    })
    .map_err(fail)
}

pub(crate) fn read_png(p: &Path) -> Result<image::RgbImage, Fail> {
    Ok(image::open(p)
        .map_err(|e| fail(format!("{}: {e}", p.display())))?
        .to_rgb8())
}

/// Per pixel, the largest channel difference of two 8-bit RGB images, colour-mapped:
/// black (0) → red → yellow → white (16 levels or more).
fn heatmap_rgb(a: &[u8], b: &[u8]) -> Vec<u8> {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .flat_map(|(p, q)| {
            let d = (0..3).map(|k| p[k].abs_diff(q[k])).max().unwrap_or(0);
            ramp(d as f64 / 16.0)
        })
        .collect()
}

pub(crate) fn write_heatmap(path: &Path, a: &[u8], b: &[u8], w: u32, h: u32) -> Result<(), Fail> {
    let img = image::RgbImage::from_raw(w, h, heatmap_rgb(a, b))
        .ok_or_else(|| fail("heatmap size mismatch".into()))?;
    save_png(&img, path)
}

/// Saves a PNG atomically; the temporary file does not outlive a failure.
pub(crate) fn save_png(img: &image::RgbImage, path: &Path) -> Result<(), Fail> {
    vv_scene::frame::write_atomic_with(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png)
            .map_err(|e| e.to_string())
    })
    .map_err(fail)
}

/// The colour ramp of heatmaps: t ∈ [0, 1] from black through red and yellow to white.
pub(crate) fn ramp(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = |lo: f64| (((t - lo) * 3.0).clamp(0.0, 1.0) * 255.0).round() as u8;
    [r(0.0), r(1.0 / 3.0), r(2.0 / 3.0)]
}
