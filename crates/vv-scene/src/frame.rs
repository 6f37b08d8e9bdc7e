//! A rendered picture: linear RGB per pixel, row 0 at the top, and its 8-bit quantisation.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Row-major, row 0 at the top.
    pub rgb: Vec<[f64; 3]>,
}

impl Frame {
    pub fn new(width: u32, height: u32) -> Frame {
        Frame {
            width,
            height,
            rgb: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    /// 8-bit value of a linear component: round(clamp(v, 0, 1) · 255).
    pub fn quantise(v: f64) -> u8 {
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    }

    /// The 8-bit RGB bytes, row-major.
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.rgb
            .iter()
            .flat_map(|p| p.map(Frame::quantise))
            .collect()
    }

    /// Writes an 8-bit PNG atomically (a temporary file in the same folder, then a rename).
    pub fn write_png(&self, path: &Path) -> Result<(), String> {
        let img = image::RgbImage::from_raw(self.width, self.height, self.to_rgb8())
            .ok_or_else(|| "frame size does not match its data".to_string())?;
        write_atomic_with(path, |tmp| {
            img.save_with_format(tmp, image::ImageFormat::Png)
                .map_err(|e| e.to_string())
        })
    }
}

/// What an interruption must clean up: the temporary files of writes in progress (and of
/// trace files being written), and the folders a run created that may still be empty.
#[derive(Debug, Default)]
pub struct Pending {
    pub tmp_files: Vec<PathBuf>,
    pub created_dirs: Vec<PathBuf>,
}

/// The process's [`Pending`] outputs. An atomic write holds this lock from its temporary
/// file's creation to its rename, so an interruption handler that takes it (vvsim's Ctrl-C
/// handler) sees every output either complete or absent, never half-written.
pub static PENDING: Mutex<Pending> = Mutex::new(Pending {
    tmp_files: Vec::new(),
    created_dirs: Vec::new(),
});

/// Locks [`PENDING`] (a poisoned lock is still usable: the list is plain data).
pub fn pending() -> std::sync::MutexGuard<'static, Pending> {
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Writes `path` atomically: `write` fills a temporary sibling, which is then renamed over
/// `path`; on failure the temporary file is removed. Holds [`PENDING`] meanwhile.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), String> {
    let mut g = pending();
    let tmp = tmp_path(path);
    g.tmp_files.push(tmp.clone());
    let done = write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    g.tmp_files.retain(|t| t != &tmp);
    drop(g);
    done.map_err(|e| {
        // The temporary file does not outlive a failure.
        let _ = std::fs::remove_file(&tmp);
        format!("{}: {e}", path.display())
    })
}

/// A sibling of `path` for atomic writes.
pub fn tmp_path(path: &Path) -> std::path::PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}
