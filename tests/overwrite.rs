//! Nothing a user wrote is overwritten: every file an invocation reads (scene, architecture,
//! texture layers) is protected from every file it writes, by canonical path and by inode,
//! through symlinks and hard links (exit 2, the file untouched).

mod support;
use std::path::{Path, PathBuf};
use support::*;

/// A folder with a texture layer `layer.png` and a scene `s.ron` that reads it.
fn textured_scene(tag: &str) -> (PathBuf, PathBuf, PathBuf) {
    let d = tmpdir(tag);
    let layer = d.join("layer.png");
    let mut img = image::RgbImage::new(4, 4);
    for (x, y, p) in img.enumerate_pixels_mut() {
        *p = image::Rgb([(x * 60) as u8, (y * 60) as u8, 128]);
    }
    img.save(&layer).unwrap();
    let scene = d.join("s.ron");
    std::fs::write(
        &scene,
        r#"(
    camera: (eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 40.0, near: 1.0, far: 10.0,
             width: 8, height: 8),
    textures: [(name: "photo", source: Images(files: ["layer.png"]), filter: Nearest)],
    objects: [
        (name: "c", shape: Sphere(radius: 1.0),
         material: Translucent(color: [1.0, 1.0, 1.0], density: 1.0, texture: Some("photo"))),
    ],
)"#,
    )
    .unwrap();
    (d, scene, layer)
}

/// Runs vvsim, expects exit 2 with a message naming the refusal, and `kept` unchanged.
fn refused(args: &[&str], kept: &Path) {
    let before = std::fs::read(kept).unwrap();
    let o = vvsim(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains("refusing to overwrite an input file"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert_eq!(
        std::fs::read(kept).unwrap(),
        before,
        "{} was changed",
        kept.display()
    );
}

#[test]
fn a_texture_layer_is_never_an_output() {
    let (d, scene, layer) = textured_scene("ow-layer");
    let (s, l) = (scene.to_str().unwrap(), layer.to_str().unwrap());
    // render --out over the layer itself.
    refused(&["render", "--scene", s, "--out", l], &layer);
    // run --out DIR where DIR/image.png is the layer.
    let dir = d.to_str().unwrap();
    std::fs::copy(&layer, d.join("image.png")).unwrap();
    std::fs::write(
        &scene,
        std::fs::read_to_string(&scene)
            .unwrap()
            .replace("layer.png", "image.png"),
    )
    .unwrap();
    refused(
        &["run", "--scene", s, "--out", dir, "--no-truth"],
        &d.join("image.png"),
    );
    // A symlink and a hard link to the layer are the layer.
    let sym = d.join("sym.png");
    std::os::unix::fs::symlink(d.join("image.png"), &sym).unwrap();
    refused(
        &["render", "--scene", s, "--out", sym.to_str().unwrap()],
        &d.join("image.png"),
    );
    let hard = d.join("hard.png");
    std::fs::hard_link(d.join("image.png"), &hard).unwrap();
    refused(
        &["render", "--scene", s, "--out", hard.to_str().unwrap()],
        &d.join("image.png"),
    );
    // Elsewhere the same render works.
    let ok = d.join("ok.png");
    let o = vvsim(&["render", "--scene", s, "--out", ok.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn the_architecture_file_is_never_an_output() {
    let d = tmpdir("ow-arch");
    let base = root().join("configs/arch/baseline.ron");
    // render writes NAME.png and NAME.json: an arch named hw.json is hit by the report.
    let json = d.join("hw.json");
    std::fs::copy(&base, &json).unwrap();
    let png = d.join("hw.png");
    refused(
        &[
            "render",
            "--model",
            "fixed",
            "--width",
            "8",
            "--height",
            "8",
            "--arch",
            json.to_str().unwrap(),
            "--out",
            png.to_str().unwrap(),
        ],
        &json,
    );
    // An arch named hw.png is hit by the image.
    std::fs::remove_file(&json).unwrap();
    std::fs::copy(&base, &png).unwrap();
    refused(
        &[
            "render",
            "--model",
            "fixed",
            "--width",
            "8",
            "--height",
            "8",
            "--arch",
            png.to_str().unwrap(),
            "--out",
            png.to_str().unwrap(),
        ],
        &png,
    );
}

#[test]
fn outputs_are_checked_before_any_model_runs_and_leave_nothing_behind() {
    let d = tmpdir("ow-partial");
    // An output path that is a folder: refused up front (exit 2), nothing written.
    let out = d.join("out");
    std::fs::create_dir_all(out.join("report.json")).unwrap();
    let o = vvsim(&[
        "run",
        "--no-truth",
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("report.json") && err.contains("is a directory"),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("report.json")],
        "{left:?}"
    );
    // A folder the run would create under a file: refused, and no folder is left.
    let file = d.join("plain");
    std::fs::write(&file, b"x").unwrap();
    let o = vvsim(&[
        "run",
        "--no-truth",
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        file.join("sub").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}
