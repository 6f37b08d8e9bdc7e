//! Helpers shared by the end-to-end tests (each test file includes this module; not every
//! file uses every helper).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use vv_scene::{Frame, Scene};

/// Every shipped scene.
pub const SCENES: [&str; 8] = [
    "sphere",
    "quadrics",
    "freeform",
    "cloud",
    "figure4",
    "figure4-untextured",
    "fog",
    "offscreen",
];

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A shipped scene at size×size pixels.
pub fn scene(name: &str, size: u32) -> Scene {
    let path = root().join(format!("configs/scenes/{name}.ron"));
    let src = std::fs::read_to_string(&path).unwrap();
    Scene::parse(&src, name, path.parent().unwrap(), Some((size, size))).unwrap()
}

/// Runs the `vvsim` binary.
pub fn vvsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vvsim"))
        .args(args)
        .output()
        .expect("vvsim runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh, empty temporary folder for this test process.
pub fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vvsim-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// PSNR of two frames' 8-bit quantisations.
pub fn psnr(a: &Frame, b: &Frame) -> f64 {
    vv_report::compare(
        &a.to_rgb8(),
        &b.to_rgb8(),
        a.width as usize,
        a.height as usize,
    )
    .psnr_db
}

/// Largest channel difference of two frames' 8-bit quantisations.
pub fn max_level_diff(a: &Frame, b: &Frame) -> u8 {
    a.to_rgb8()
        .iter()
        .zip(b.to_rgb8())
        .map(|(x, y)| x.abs_diff(y))
        .max()
        .unwrap_or(0)
}
