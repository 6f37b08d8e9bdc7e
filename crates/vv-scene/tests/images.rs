//! Textures from image files: one PNG per layer, loaded, pyramided, and located errors.

use std::path::PathBuf;
use vv_scene::Scene;

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vv-scene-img-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scene_with(files: &str) -> String {
    format!(
        r#"(
    camera: (eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 40.0, near: 1.0, far: 10.0,
             width: 8, height: 8),
    textures: [
        (name: "photo", source: Images(files: [{files}]), filter: Nearest),
    ],
    objects: [
        (name: "c", shape: Sphere(radius: 1.0),
         material: Translucent(color: [1.0, 1.0, 1.0], density: 1.0, texture: Some("photo"))),
    ],
)"#
    )
}

#[test]
fn layers_load_bottom_up_with_a_pyramid() {
    let d = dir("ok");
    for (k, v) in [(0u8, 40u8), (1, 200)] {
        let mut img = image::RgbImage::new(4, 2);
        for (x, y, p) in img.enumerate_pixels_mut() {
            // Top row (image row 0) brighter than the bottom row.
            *p = image::Rgb([v, if y == 0 { 255 } else { 0 }, (x * 60) as u8]);
        }
        img.save(d.join(format!("l{k}.png"))).unwrap();
    }
    let src = scene_with(r#""l0.png", "l1.png""#);
    let s = Scene::parse(&src, "img.ron", &d, None).unwrap();
    let t = &s.textures[0];
    assert_eq!(t.levels[0].dims, [4, 2, 2]);
    assert_eq!(t.levels.last().unwrap().dims, [1, 1, 1]);
    // Layer z = 1 is the second file; texel y = 1 (top, +y) is image row 0.
    let top = t.levels[0].texel(2, 1, 1);
    assert!((top[0] - 200.0 / 255.0).abs() < 1e-6 && top[1] == 1.0);
    assert!((top[2] - 120.0 / 255.0).abs() < 1e-6);
    assert_eq!(t.levels[0].texel(0, 0, 0)[1], 0.0);
    // The top level is the mean of everything.
    let mean: f32 = t.levels[0].texels.iter().map(|p| p[0]).sum::<f32>() / 16.0;
    assert!((t.levels.last().unwrap().texels[0][0] - mean).abs() < 1e-6);
}

#[test]
fn bad_layers_are_located() {
    let d = dir("bad");
    image::RgbImage::new(3, 2).save(d.join("odd.png")).unwrap();
    image::RgbImage::new(4, 4).save(d.join("a.png")).unwrap();
    image::RgbImage::new(8, 8).save(d.join("b.png")).unwrap();
    for (files, want) in [
        (r#""odd.png""#, "powers of two"),
        (r#""a.png", "b.png""#, "first layer"),
        (r#""missing.png""#, "cannot read"),
    ] {
        let e = Scene::parse(&scene_with(files), "img.ron", &d, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("img.ron:5:") && e.contains("textures[0].source.files"),
            "{e}"
        );
        assert!(e.contains(want), "{want}: {e}");
    }
}
