//! Numerical stress tests, end to end on the libraries: hard scenes for the golden model and
//! the ground truth (grazing rays, extreme coefficient scales, very thin and very large
//! objects, the camera at a surface, the deepest depth level, extreme ε and densities, and
//! very long segments). Every test asserts a property that is false if the code is wrong.
//! Small images (≤ 48 px) so the whole file runs in seconds in the debug profile.

use glam::DVec3;
use std::path::Path;
use vv_ref::GoldenConfig;
use vv_scene::{Frame, Scene};
use vv_truth::TruthConfig;

fn parse(src: &str) -> Scene {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/stress");
    Scene::parse(src, "stress.ron", &base, None).unwrap_or_else(|e| panic!("{e}\n{src}"))
}

fn golden(s: &Scene) -> vv_ref::Render {
    vv_ref::render(s, &GoldenConfig::default())
}

fn truth(s: &Scene) -> vv_truth::Render {
    vv_truth::render(s, &TruthConfig::default())
}

fn psnr(a: &Frame, b: &Frame) -> f64 {
    compare(a, b).psnr_db
}

fn compare(a: &Frame, b: &Frame) -> vv_report::ImageError {
    vv_report::compare(
        &a.to_rgb8(),
        &b.to_rgb8(),
        a.width as usize,
        a.height as usize,
    )
}

fn max_linear_diff(a: &Frame, b: &Frame) -> f64 {
    a.rgb
        .iter()
        .zip(&b.rgb)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
        .fold(0.0, f64::max)
}

fn assert_finite(f: &Frame, what: &str) {
    assert!(
        f.rgb.iter().flatten().all(|v| v.is_finite()),
        "{what}: non-finite pixel"
    );
}

/// The world ray through pixel (i, j)'s centre, built from the camera definition.
fn pixel_ray(s: &Scene, i: u32, j: u32) -> (DVec3, DVec3, f64) {
    let d = &s.def.camera;
    let eye = DVec3::from(d.eye);
    let fwd = (DVec3::from(d.target) - eye).normalize();
    let right = fwd.cross(DVec3::from(d.up)).normalize();
    let up = right.cross(fwd);
    let ty = (d.fov_deg.to_radians() / 2.0).tan();
    let tx = ty * d.width as f64 / d.height as f64;
    let ex = (2.0 * (i as f64 + 0.5) / d.width as f64 - 1.0) * tx;
    let ey = (1.0 - 2.0 * (j as f64 + 0.5) / d.height as f64) * ty;
    let v = right * ex + up * ey + fwd;
    // k: distance along the unit ray per unit of eye depth (1 / cos).
    (eye, v.normalize(), v.length())
}

/// Chord length of the ray eye + t·dir, t ∈ [t0, t1], through the sphere (c, r).
fn chord(eye: DVec3, dir: DVec3, t0: f64, t1: f64, c: DVec3, r: f64) -> f64 {
    let oc = eye - c;
    let b = oc.dot(dir);
    let disc = b * b - (oc.length_squared() - r * r);
    if disc <= 0.0 {
        return 0.0;
    }
    let (a, z) = (-b - disc.sqrt(), -b + disc.sqrt());
    (z.min(t1) - a.max(t0)).max(0.0)
}

/// Largest value of the quadric q along eye + t·dir, t ∈ [t0, t1] (exact: Q is quadratic in t).
fn max_along(q: &vv_scene::Quadric, eye: DVec3, dir: DVec3, t0: f64, t1: f64) -> f64 {
    let c = q.eval(eye);
    let (p, m) = (q.eval(eye + dir), q.eval(eye - dir));
    let (a, b) = ((p + m) / 2.0 - c, (p - m) / 2.0);
    let f = |t: f64| (a * t + b) * t + c;
    let mut best = f(t0).max(f(t1));
    if a < 0.0 {
        let tv = -b / (2.0 * a);
        if tv > t0 && tv < t1 {
            best = best.max(f(tv));
        }
    }
    best
}

/// Distance from point c to the ray's line.
fn ray_distance(eye: DVec3, dir: DVec3, c: DVec3) -> f64 {
    (c - eye).cross(dir).length()
}

const BG: [f64; 3] = [0.0, 0.0, 1.0];
const RED: [f64; 3] = [0.8, 0.1, 0.1];

fn camera(eye: [f64; 3], target: [f64; 3], fov: f64, near: f64, far: f64, size: u32) -> String {
    format!(
        "(eye: {eye:?}, target: {target:?}, fov_deg: {fov:?}, near: {near:?}, far: {far:?}, width: {size}, height: {size})"
    )
}

fn scene(camera: &str, lights: &str, objects: &str) -> String {
    format!(
        "(\n camera: {camera},\n background: {BG:?},\n lights: [{lights}],\n objects: [\n  {objects}\n ],\n)"
    )
}

/// Flat colour: ambient 1, no lights, so every hit pixel is exactly RED.
fn flat(name: &str, shape: &str, transform: &str) -> String {
    format!(
        "(name: {name:?}, shape: {shape}, transform: {transform}, material: Opaque(color: {RED:?}, ambient: 1.0, diffuse: 0.0, specular: 0.0))"
    )
}

const LIGHT: &str = "Directional(direction: [-0.5, -0.7, -1.0], color: [1.0, 1.0, 1.0])";

/// Grazing rays: the sphere's radius is chosen so that the ray through one pixel centre is
/// exactly tangent. Every pixel whose ray clearly hits (distance < 0.99 r) must show the
/// sphere and every pixel whose ray clearly misses (> 1.01 r) the background, in both
/// renderers; the interval test must not drop a node holding the grazing surface.
#[test]
fn grazing_rays_on_a_sphere_silhouette() {
    let n = 48;
    let cam = camera([0.0, 0.0, 4.0], [0.0, 0.0, 0.0], 40.0, 1.0, 10.0, n);
    let probe = parse(&scene(&cam, "", &flat("b", "Sphere(radius: 1.0)", "()")));
    // Tangent at pixel (9, 24): a ray left of centre, near the middle row.
    let (e, d, _) = pixel_ray(&probe, 9, 24);
    let r = ray_distance(e, d, DVec3::ZERO);
    let s = parse(&scene(
        &cam,
        "",
        &flat("b", &format!("Sphere(radius: {r:?})"), "()"),
    ));
    let g = golden(&s);
    let t = truth(&s);
    let (mut band, mut checked) = (0, 0);
    for j in 0..n {
        for i in 0..n {
            let (e, d, _) = pixel_ray(&s, i, j);
            let q = ray_distance(e, d, DVec3::ZERO) / r;
            let k = (j * n + i) as usize;
            for (img, who) in [(&g.image, "golden"), (&t.image, "truth")] {
                let p = img.rgb[k];
                let is_bg = p == BG;
                let is_obj = p == RED;
                assert!(is_bg || is_obj, "{who} ({i},{j}): {p:?} is neither");
                if q < 0.99 {
                    assert!(is_obj, "{who} ({i},{j}) d/r = {q}: must hit");
                } else if q > 1.01 {
                    assert!(is_bg, "{who} ({i},{j}) d/r = {q}: must miss");
                }
            }
            if (0.99..=1.01).contains(&q) {
                band += 1;
            } else {
                checked += 1;
            }
        }
    }
    assert!(checked > 2000 && band > 0, "band {band}, checked {checked}");
    // Golden and truth disagree at most on the ±1 % band around the silhouette.
    let differ = g
        .image
        .rgb
        .iter()
        .zip(&t.image.rgb)
        .filter(|(a, b)| a != b)
        .count();
    eprintln!("grazing: r {r}, band {band}, checked {checked}, golden≠truth {differ}");
    assert!(differ <= band, "{differ} pixels differ, band {band}");
    // The exactly tangent pixel: whatever it shows, it is finite and one of the two colours.
    let k = (24 * n + 9) as usize;
    assert!(g.image.rgb[k] == BG || g.image.rgb[k] == RED);
}

/// A general quadric (cross and linear terms) and the same quadric scaled by 1e-6 and by 1e6:
/// scaling changes no test, so the images must be equal (up to one 8-bit level at pixels where
/// rounding of a non-power-of-two scale flips a tie, and then on a few pixels only).
#[test]
fn scaled_raw_quadrics_render_identically() {
    // A rotated, translated ellipsoid written as raw coefficients.
    let k = [-1.0, -0.6, -0.8, 0.3, -0.2, 0.25, 0.1, -0.15, 0.05, 1.2];
    let img = |scale: f64, g: bool| {
        let c: Vec<String> = k.iter().map(|v| format!("{:?}", v * scale)).collect();
        let src = scene(
            &camera([0.0, 0.5, 4.0], [0.0, 0.0, 0.0], 45.0, 1.0, 10.0, 32),
            LIGHT,
            &format!(
                "(name: \"e\", shape: Raw(coefficients: [{}]), material: Opaque(color: [0.9, 0.6, 0.3])),\n (name: \"m\", shape: Sphere(radius: 0.6), transform: (translate: [0.9, 0.0, 0.5]), material: Translucent(color: [0.2, 0.9, 0.4], density: 1.5))",
                c.join(", ")
            ),
        );
        let s = parse(&src);
        if g {
            golden(&s).image
        } else {
            truth(&s).image
        }
    };
    let g1 = img(1.0, true);
    for scale in [1e-6, 1e6, 1e-12 * 1.5, 2f64.powi(40)] {
        let gs = img(scale, true);
        let e = compare(&g1, &gs);
        assert!(
            e.max_abs <= 1 && e.frac_over_1 == 0.0,
            "golden, scale {scale:e}: {e:?}"
        );
        let differing = g1
            .rgb
            .iter()
            .zip(&gs.rgb)
            .filter(|(a, b)| (0..3).any(|c| (a[c] - b[c]).abs() > 1e-9))
            .count();
        assert!(
            differing <= 4,
            "golden, scale {scale:e}: {differing} pixels differ by > 1e-9"
        );
    }
    // A power-of-two scale is exact: bit-identical.
    assert_eq!(g1, img(2f64.powi(-30), true));
    let t1 = img(1.0, false);
    for scale in [1e-6, 1e6] {
        let e = compare(&t1, &img(scale, false));
        assert!(e.max_abs <= 1, "truth, scale {scale:e}: {e:?}");
    }
}

/// Coefficients spanning 12 orders of magnitude inside one quadric: an ellipsoid with x radius
/// 1e6 is, in view, the infinite cylinder along x.
#[test]
fn twelve_orders_of_magnitude_in_one_quadric() {
    let cam = camera([0.3, 0.8, 4.0], [0.0, 0.0, 0.0], 50.0, 1.0, 12.0, 32);
    let a = parse(&scene(
        &cam,
        LIGHT,
        "(name: \"c\", shape: Raw(coefficients: [-1e-12, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.49]), material: Opaque(color: [0.5, 0.7, 0.9]))",
    ));
    let b = parse(&scene(
        &cam,
        LIGHT,
        "(name: \"c\", shape: Cylinder(radius: 0.7), transform: (rotate_deg: [0.0, 0.0, 90.0]), material: Opaque(color: [0.5, 0.7, 0.9]))",
    ));
    let (ga, gb) = (golden(&a), golden(&b));
    assert!(ga.counters.hits > 200, "{:?}", ga.counters);
    let e = compare(&ga.image, &gb.image);
    assert!(e.max_abs <= 1, "golden: ellipsoid 1e6 vs cylinder: {e:?}");
    let p = psnr(&ga.image, &truth(&a).image);
    eprintln!(
        "12 orders: vs cylinder max {} levels, golden vs truth {p:.2} dB",
        e.max_abs
    );
    assert!(p >= 35.0, "golden vs truth {p:.2} dB");
}

/// A 0.01-thick ellipsoid seen at an angle, against the analytic answer (the largest Q along
/// each pixel ray; Q is quadratic in the ray parameter). Rays whose max Q is clearly positive
/// (> 0.02) must hit; clearly negative (< −0.02) must miss.
///
/// Measured: at 12 depth bits the finest depth cell (~0.0035 world units here) is coarser than
/// the disc, the interval test cannot resolve the rim, and the golden model reports a hit on
/// ~30 rays passing just outside the rim (max Q down to −0.12): conservative false positives,
/// never a missed hit (bounded in `crates/vv-pipeline/tests/thin_disc.rs`). At 20 depth bits
/// they vanish. The truth solves the quadric along each ray: no false and no missed hit (the
/// old fixed-step truth, 2048 samples, missed the rim where its chord was shorter than a step).
#[test]
fn very_thin_ellipsoid() {
    let s = parse(&scene(
        &camera([0.0, 0.0, 4.0], [0.0, 0.0, 0.0], 45.0, 1.0, 10.0, 40),
        LIGHT,
        "(name: \"disc\", shape: Ellipsoid(radii: [1.3, 0.005, 1.3]), transform: (rotate_deg: [60.0, 0.0, 15.0]), material: Opaque(color: [0.9, 0.8, 0.2]))",
    ));
    let g12 = golden(&s);
    let g20 = vv_ref::render(
        &s,
        &GoldenConfig {
            depth_bits: 20,
            ..Default::default()
        },
    );
    let t = truth(&s);
    let q = s.objects[0].form.base;
    // (false hits, missed hits) per renderer.
    let mut wrong = [(0, 0); 3];
    let mut clear = 0;
    for j in 0..40 {
        for i in 0..40 {
            let (e, d, k) = pixel_ray(&s, i, j);
            let m = max_along(&q, e, d, k, 10.0 * k);
            if m.abs() <= 0.02 {
                continue;
            }
            clear += 1;
            let px = (j * 40 + i) as usize;
            for (w, f) in wrong.iter_mut().zip([&g12.image, &g20.image, &t.image]) {
                let hit = f.rgb[px] != BG;
                if hit && m < 0.0 {
                    w.0 += 1;
                }
                if !hit && m > 0.0 {
                    w.1 += 1;
                }
            }
        }
    }
    eprintln!(
        "thin disc: {clear} clear rays; (false, missed) golden-12 {:?}, golden-20 {:?}, truth {:?}",
        wrong[0], wrong[1], wrong[2]
    );
    assert!(clear > 1400);
    assert!(g12.counters.hits > 600);
    assert_eq!(wrong[0].1, 0, "golden-12 missed a clear hit");
    assert!(wrong[0].0 <= 60, "golden-12 false hits {}", wrong[0].0);
    assert_eq!(wrong[1], (0, 0), "golden-20 must resolve the rim");
    assert_eq!(wrong[2], (0, 0), "truth: (false, missed) hits");
    // Where both golden-20 and the truth hit, the shading agrees (mean within one level).
    let both: Vec<f64> = g20
        .image
        .rgb
        .iter()
        .zip(&t.image.rgb)
        .filter(|(a, b)| **a != BG && **b != BG)
        .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs() * 255.0))
        .collect();
    let mean = both.iter().sum::<f64>() / both.len() as f64;
    eprintln!(
        "thin disc: jointly hit {} channels, mean |Δ| {mean:.3} levels",
        both.len()
    );
    assert!(both.len() > 1500 && mean <= 1.0, "mean {mean} levels");
}

/// A sphere of radius 1e4 of which the camera sees only a small cap: in view it is the ground
/// plane y = 0, except within the last few rows above its horizon. Coefficients span 8 orders
/// of magnitude (r² = 1e8 against the quadratic terms of 1).
#[test]
fn very_large_sphere_is_locally_a_plane() {
    let cam = camera([0.0, 1.0, 5.0], [0.0, 0.0, 0.0], 40.0, 0.5, 30.0, 32);
    let big = parse(&scene(
        &cam,
        LIGHT,
        "(name: \"earth\", shape: Sphere(radius: 1e4), transform: (translate: [0.0, -1e4, 0.0]), material: Opaque(color: [0.4, 0.7, 0.3], specular: 0.0))",
    ));
    let flat = parse(&scene(
        &cam,
        LIGHT,
        "(name: \"ground\", shape: Plane(normal: [0.0, 1.0, 0.0], offset: 0.0), material: Opaque(color: [0.4, 0.7, 0.3], specular: 0.0))",
    ));
    let (gb, gf) = (golden(&big), golden(&flat));
    let tb = truth(&big);
    assert!(gb.counters.hits > 500, "{:?}", gb.counters);
    // The lower two thirds of the image (ground within ~12 units): equal to the plane.
    let rows = |f: &Frame| f.rgb[(32 * 11) as usize..].to_vec();
    let lower = |f: &Frame| Frame {
        width: 32,
        height: 21,
        rgb: rows(f),
    };
    let e = compare(&lower(&gb.image), &lower(&gf.image));
    assert!(e.max_abs <= 1, "sphere 1e4 vs plane, lower rows: {e:?}");
    let p = psnr(&gb.image, &tb.image);
    eprintln!(
        "sphere 1e4: lower rows vs plane max {} levels, golden vs truth {p:.2} dB",
        e.max_abs
    );
    assert!(p >= 35.0, "sphere 1e4: golden vs truth {p:.2} dB");
}

/// The camera just outside an opaque sphere (surface 2e-3 beyond the eye, near 1e-3) and just
/// inside it (1e-3 from the surface): in both cases every pixel sees the object, in both
/// renderers, and they agree. Inside, the visible point is the near-plane point (the object
/// fills the view from the near plane on).
#[test]
fn camera_at_an_opaque_surface() {
    for (z, what) in [(1.002, "outside"), (0.999, "inside")] {
        let s = parse(&scene(
            &camera([0.0, 0.0, z], [0.0, 0.0, -5.0], 40.0, 1e-3, 10.0, 24),
            LIGHT,
            "(name: \"b\", shape: Sphere(radius: 1.0), material: Opaque(color: [0.9, 0.2, 0.15], ambient: 0.3))",
        ));
        let g = golden(&s);
        let t = truth(&s);
        assert_finite(&g.image, what);
        assert_eq!(g.counters.hits, 24 * 24, "{what}: golden {:?}", g.counters);
        assert_eq!(t.counters.hits, 24 * 24, "{what}: truth {:?}", t.counters);
        assert!(g.image.rgb.iter().all(|p| *p != BG), "{what}");
        let p = psnr(&g.image, &t.image);
        eprintln!("opaque camera {what}: golden vs truth {p:.2} dB");
        assert!(p >= 35.0, "camera {what}: golden vs truth {p:.2} dB");
    }
}

/// The camera inside a translucent sphere: the ray starts in the medium at the near plane and
/// leaves at the surface. Just outside: it crosses the full chord. Both renderers must match
/// the analytic C = colour·(1 − T) + background·T with T = e^(−σ·chord) within 2 levels.
#[test]
fn camera_at_a_translucent_surface() {
    let (sigma, r) = (0.8, 2.0);
    let col = [1.0, 0.9, 0.2];
    for (z, near, what) in [
        (0.0, 0.1, "centre"),
        (1.95, 0.1, "inside"),
        (2.05, 0.01, "outside"),
    ] {
        let s = parse(&scene(
            &camera([0.0, 0.0, z], [0.0, 0.0, z - 5.0], 50.0, near, 10.0, 24),
            "",
            &format!("(name: \"m\", shape: Sphere(radius: {r:?}), material: Translucent(color: {col:?}, density: {sigma:?}))"),
        ));
        let g = golden(&s);
        let t = truth(&s);
        let mut worst = (0.0f64, 0.0f64);
        for j in 0..24 {
            for i in 0..24 {
                let (e, d, k) = pixel_ray(&s, i, j);
                let len = chord(e, d, near * k, 10.0 * k, DVec3::ZERO, r);
                let tr = (-sigma * len).exp();
                let want: Vec<f64> = (0..3).map(|c| col[c] * (1.0 - tr) + BG[c] * tr).collect();
                let px = (j * 24 + i) as usize;
                for c in 0..3 {
                    worst.0 = worst.0.max((g.image.rgb[px][c] - want[c]).abs());
                    worst.1 = worst.1.max((t.image.rgb[px][c] - want[c]).abs());
                }
            }
        }
        eprintln!(
            "translucent camera {what}: |golden − analytic| {:.2e}, |truth − analytic| {:.2e}",
            worst.0, worst.1
        );
        // 2 levels of 255.
        assert!(
            worst.0 <= 2.0 / 255.0,
            "{what}: golden off analytic by {}",
            worst.0
        );
        assert!(
            worst.1 <= 2.0 / 255.0,
            "{what}: truth off analytic by {}",
            worst.1
        );
    }
}

/// At the deepest depth level: 20 depth bits put hits nearer the surface than 12, so the hit
/// image is nearer the truth (or equal), and the extra levels are really visited.
#[test]
fn depth_bits_20_is_nearer_truth_than_12() {
    let s = parse(&scene(
        &camera([0.0, 0.3, 4.0], [0.0, 0.0, 0.0], 40.0, 1.0, 10.0, 32),
        LIGHT,
        "(name: \"b\", shape: Sphere(radius: 1.0), perturbations: [(shape: Sphere(radius: 0.5), transform: (translate: [0.6, 0.4, 0.6]), amplitude: 30.0)], material: Opaque(color: [0.9, 0.2, 0.15], specular: 0.5, shininess: 40.0))",
    ));
    let t = truth(&s);
    let mean_err = |f: &Frame| {
        f.rgb
            .iter()
            .zip(&t.image.rgb)
            .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
            .sum::<f64>()
            / (f.rgb.len() * 3) as f64
    };
    let g12 = golden(&s);
    let g20 = vv_ref::render(
        &s,
        &GoldenConfig {
            depth_bits: 20,
            ..Default::default()
        },
    );
    assert_finite(&g20.image, "depth_bits 20");
    assert_eq!(g12.counters.hits, g20.counters.hits);
    assert!(g20.counters.tests > g12.counters.tests);
    let (e12, e20) = (mean_err(&g12.image), mean_err(&g20.image));
    eprintln!(
        "depth bits: mean |golden − truth| 12: {e12:.3e}, 20: {e20:.3e}; PSNR {:.2} / {:.2} dB",
        psnr(&g12.image, &t.image),
        psnr(&g20.image, &t.image)
    );
    assert!(
        e20 <= e12,
        "mean |golden − truth|: 12 bits {e12:e}, 20 bits {e20:e}"
    );
    assert!(psnr(&g20.image, &t.image) >= psnr(&g12.image, &t.image) - 1e-9);
}

/// A fog that fills the view from near to far: every pixel is one uniform segment however
/// long it is; the image equals the analytic one (golden to rounding, truth to its step).
/// With ε = 0.99 every pixel terminates at that first and only segment.
#[test]
fn very_long_uniform_segments() {
    let (sigma, near, far) = (0.05, 1.0, 50.0);
    let col = [0.9, 0.9, 0.95];
    let src = scene(
        &camera([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], 40.0, near, far, 24),
        "",
        &format!("(name: \"fog\", shape: Plane(normal: [0.0, 1.0, 0.0], offset: 100.0), material: Translucent(color: {col:?}, density: {sigma:?}))"),
    );
    let s = parse(&src);
    let g = golden(&s);
    let t = truth(&s);
    // No surface crosses the view: no leaf segments, and a few uniform segments per pixel
    // (the plane is a quadric in screen space, so the bound is loose at coarse nodes and the
    // depth splits a few times before a node is proven inside; measured 6 per pixel).
    eprintln!("long segments: {:?}", g.counters);
    assert_eq!(g.counters.leaf_segments, 0, "{:?}", g.counters);
    assert!(
        g.counters.uniform_segments <= 8 * 24 * 24,
        "{:?}",
        g.counters
    );
    let (mut eg, mut et) = (0.0f64, 0.0f64);
    for j in 0..24 {
        for i in 0..24 {
            let (_, _, k) = pixel_ray(&s, i, j);
            let tr = (-sigma * (far - near) * k).exp();
            let px = (j * 24 + i) as usize;
            for c in 0..3 {
                let want = col[c] * (1.0 - tr) + BG[c] * tr;
                eg = eg.max((g.image.rgb[px][c] - want).abs());
                et = et.max((t.image.rgb[px][c] - want).abs());
            }
        }
    }
    assert!(eg < 1e-9, "golden off analytic by {eg:e}");
    assert!(et < 1e-6, "truth off analytic by {et:e}");
    let big = vv_ref::render(
        &s,
        &GoldenConfig {
            epsilon: 0.99,
            ..Default::default()
        },
    );
    eprintln!("long segments, ε = 0.99: {:?}", big.counters);
    assert_eq!(big.counters.early_terminated_pixels, 24 * 24);
    assert_eq!(
        big.counters.uniform_segments,
        24 * 24,
        "every pixel ends at its first segment"
    );
}

fn fog_scene(size: u32) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenes/fog.ron");
    let src = std::fs::read_to_string(&path).unwrap();
    Scene::parse(&src, "fog.ron", path.parent().unwrap(), Some((size, size))).unwrap()
}

/// ε = 0: nothing but hits can end a pixel. ε = 0.99: a pixel ends at its first segment that
/// takes T below 0.99, so it has far fewer segments; either way the image differs from the
/// ε = 0 image by at most ε per pixel (colours and background are within [0, 1]).
#[test]
fn epsilon_zero_and_near_one() {
    let s = fog_scene(32);
    let zero = vv_ref::render(
        &s,
        &GoldenConfig {
            epsilon: 0.0,
            ..Default::default()
        },
    );
    assert_eq!(
        zero.counters.early_terminated_pixels, 0,
        "{:?}",
        zero.counters
    );
    let off = vv_ref::render(
        &s,
        &GoldenConfig {
            early_termination: false,
            ..Default::default()
        },
    );
    assert_eq!(zero.image, off.image, "ε = 0 is no termination");
    let big = vv_ref::render(
        &s,
        &GoldenConfig {
            epsilon: 0.99,
            ..Default::default()
        },
    );
    let segs = |c: &vv_ref::Counters| c.uniform_segments + c.leaf_segments;
    // The eye is inside the fog bank, so every pixel's first segment starts at the near plane
    // and is long enough to take T below 0.99: every pixel ends at that first segment
    // (measured: 1024 segments for 1024 pixels, against 10202 at ε = 0).
    let n = 32 * 32;
    assert_eq!(
        big.counters.early_terminated_pixels, n,
        "{:?}",
        big.counters
    );
    assert_eq!(segs(&big.counters), n, "{:?}", big.counters);
    assert!(segs(&zero.counters) > 5 * n, "{:?}", zero.counters);
    let d = max_linear_diff(&big.image, &zero.image);
    eprintln!(
        "ε: segments ε=0 {}, ε=0.99 {}, max |Δ| {d:.3}; ε=0.99 {:?}",
        segs(&zero.counters),
        segs(&big.counters),
        big.counters
    );
    assert!(d <= 0.99, "ε = 0.99: max difference {d}");
    // The per-pixel bound, computed: |Δ| ≤ T at termination ≤ ε.
    let small = vv_ref::render(
        &s,
        &GoldenConfig {
            epsilon: 0.02,
            ..Default::default()
        },
    );
    assert!(max_linear_diff(&small.image, &zero.image) <= 0.02);
}

/// Density 1e-6: the cloud is invisible (background within one level). Density 1e6: it looks
/// opaque; every pixel whose ray crosses it clearly shows the medium colour within 2 levels.
#[test]
fn opacity_near_zero_and_near_one() {
    let col = [1.0, 0.6, 0.2];
    let cam = camera([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], 40.0, 1.0, 10.0, 32);
    for density in [1e-6, 1e6] {
        let s = parse(&scene(
            &cam,
            "",
            &format!("(name: \"c\", shape: Sphere(radius: 1.2), material: Translucent(color: {col:?}, density: {density:?}))"),
        ));
        let g = golden(&s);
        let t = truth(&s);
        for (img, who) in [(&g.image, "golden"), (&t.image, "truth")] {
            assert_finite(img, who);
            for j in 0..32 {
                for i in 0..32 {
                    let (e, d, _) = pixel_ray(&s, i, j);
                    let p = img.rgb[(j * 32 + i) as usize];
                    let q = ray_distance(e, d, DVec3::ZERO) / 1.2;
                    let want = if density < 1.0 {
                        BG
                    } else if q < 0.99 {
                        col
                    } else {
                        continue;
                    };
                    let lv: Vec<i32> = (0..3)
                        .map(|c| Frame::quantise(p[c]) as i32 - Frame::quantise(want[c]) as i32)
                        .collect();
                    let tol = if density < 1.0 { 1 } else { 2 };
                    assert!(
                        lv.iter().all(|d| d.abs() <= tol),
                        "{who} density {density:e} ({i},{j}): {p:?} vs {want:?}"
                    );
                }
            }
        }
    }
}
