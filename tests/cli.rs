//! End-to-end tests of the `vvsim` program: what a user types, what they get back.

mod support;
use support::*;

fn data(name: &str) -> String {
    root().join("tests/data").join(name).display().to_string()
}

fn scene(name: &str) -> String {
    root()
        .join("configs/scenes")
        .join(name)
        .display()
        .to_string()
}

/// A bad file: exit code 2, one line naming the file, line, column and field; no panic.
fn assert_located(file: &str, line: usize, field: &str) {
    let o = vvsim(&["check", &data(file)]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{file}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(&format!("{file}:{line}:")),
        "{file}: wants line {line}: {err}"
    );
    assert!(err.contains(field), "{file}: wants field {field}: {err}");
}

#[test]
fn shipped_scenes_validate() {
    for s in [
        "sphere.ron",
        "quadrics.ron",
        "freeform.ron",
        "cloud.ron",
        "figure4.ron",
        "figure4-untextured.ron",
        "fog.ron",
    ] {
        let o = vvsim(&["check", &scene(s)]);
        assert_eq!(o.status.code(), Some(0), "{s}: {}", stderr(&o));
    }
}

#[test]
fn bad_scenes_are_located() {
    assert_located("unknown-key.ron", 8, "colour");
    assert_located("near-far.ron", 7, "camera.far");
    assert_located("zero-radius.ron", 8, "objects[1].shape.radius");
    assert_located("nan-fov.ron", 3, "camera.fov_deg");
    assert_located("huge.ron", 3, "camera.width");
    assert_located("bad-texture.ron", 5, "textures[0].source.size");
    assert_located("short-vector.ron", 2, "expected 3 numbers");
}

#[test]
fn missing_file_and_bad_flags_exit_2() {
    let o = vvsim(&["check", "/no/such/scene.ron"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/no/such/scene.ron"));
    let d = tmpdir("flags");
    let out = d.join("x.png").display().to_string();
    let o = vvsim(&[
        "render",
        "--scene",
        &scene("sphere.ron"),
        "--out",
        &out,
        "--width",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--width"), "{}", stderr(&o));
    let o = vvsim(&[
        "render",
        "--scene",
        &scene("sphere.ron"),
        "--out",
        &out,
        "--epsilon",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = vvsim(&["render", "--model", "nope", "--out", &out]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn render_writes_image_and_counters() {
    let d = tmpdir("render");
    for model in ["float", "truth"] {
        let out = d.join(format!("{model}.png"));
        let o = vvsim(&[
            "render",
            "--scene",
            &scene("sphere.ron"),
            "--model",
            model,
            "--out",
            out.to_str().unwrap(),
            "--width",
            "32",
            "--height",
            "24",
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let img = image::open(&out).unwrap();
        assert_eq!((img.width(), img.height()), (32, 24));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
                .unwrap();
        assert_eq!(json["model"], model);
        let c = &json["counters"];
        // The truth solves a plain quadric along each ray (it evaluates F by its definition
        // only near free-form roots, so on the sphere `f_evaluations` is 0).
        let work = if model == "float" {
            &c["tests"]
        } else {
            &c["quadratic_solves"]
        };
        assert!(work.as_u64().unwrap() > 0, "{json}");
        assert!(c["hits"].as_u64().unwrap() > 0);
    }
    // Identical images compare as identical; float and truth are close but not equal.
    let f = d.join("float.png").display().to_string();
    let t = d.join("truth.png").display().to_string();
    let o = vvsim(&["compare", &f, &f, "--json"]);
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(e["max_abs"], 0);
    let o = vvsim(&["compare", &f, &t, "--json"]);
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(e["psnr_db"].as_f64().unwrap() > 35.0, "{e}");
}

#[test]
fn render_refuses_to_overwrite_its_scene() {
    let d = tmpdir("guard");
    let s = d.join("scene.png");
    std::fs::copy(root().join("configs/scenes/sphere.ron"), &s).unwrap();
    let before = std::fs::read(&s).unwrap();
    let o = vvsim(&[
        "render",
        "--scene",
        s.to_str().unwrap(),
        "--out",
        s.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        std::fs::read(&s).unwrap(),
        before,
        "the scene must be untouched"
    );
}

#[test]
fn run_writes_report_and_resolved_config() {
    let d = tmpdir("run");
    let o = vvsim(&[
        "run",
        "--out",
        d.to_str().unwrap(),
        "--width",
        "24",
        "--height",
        "24",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in ["float.png", "truth.png", "config.ron", "report.json"] {
        assert!(d.join(f).exists(), "{f} missing");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["pixels"], 576);
    assert!(r["error"]["float_vs_truth"]["psnr_db"].as_f64().unwrap() > 35.0);
    // The resolved configuration is a scene file again.
    let cfg = std::fs::read_to_string(d.join("config.ron")).unwrap();
    assert!(cfg.contains("cloud") && cfg.contains("depth_bits"));
}
