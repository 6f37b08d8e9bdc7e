//! The ground truth against analytic answers, over camera ranges the shipped scenes do not
//! use (near/far ratios up to 10⁴), and its convergence: halving every step moves no pixel of
//! a shipped scene by more than one level. The analytic references here are written
//! independently of `vv-truth` (their own pixel rays, chords and quadratic entries).

mod support;
use support::*;

use glam::DVec3;
use std::path::Path;
use vv_scene::{Frame, Quadric, Scene};
use vv_truth::TruthConfig;

fn parse(src: &str) -> Scene {
    Scene::parse(src, "truth.ron", Path::new("."), None).unwrap_or_else(|e| panic!("{e}\n{src}"))
}

/// The world ray through pixel (i, j)'s centre: (eye, unit direction, 1/cos).
fn ray(s: &Scene, i: u32, j: u32) -> (DVec3, DVec3, f64) {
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
    (eye, v.normalize(), v.length())
}

/// Entry and exit of the ray through the sphere (c, r), if it meets it.
fn sphere_span(eye: DVec3, dir: DVec3, c: DVec3, r: f64) -> Option<(f64, f64)> {
    let oc = eye - c;
    let b = oc.dot(dir);
    let disc = b * b - (oc.length_squared() - r * r);
    (disc > 0.0).then(|| (-b - disc.sqrt(), -b + disc.sqrt()))
}

fn camera(eye: [f64; 3], target: [f64; 3], near: f64, far: f64, size: u32) -> String {
    format!(
        "(eye: {eye:?}, target: {target:?}, fov_deg: 40.0, near: {near:?}, far: {far:?}, width: {size}, height: {size})"
    )
}

/// (eye z, sphere radius, near, far): the sphere of radius r at the origin seen from (0, 0, z),
/// near/far ratios from 10 to 10⁴, spheres near the eye, far away, cut by the near plane
/// and cut by the far plane.
const CAMERAS: [(f64, f64, f64, f64); 8] = [
    (4.0, 1.0, 1.0, 10.0),
    (4.0, 1.0, 0.1, 1000.0),
    (4.0, 1.0, 1e-3, 10.0),
    (0.05, 1.0, 1e-4, 1.0),
    (700.0, 80.0, 0.1, 1000.0),
    (950.0, 80.0, 0.1, 1000.0),
    (3.5, 1.0, 3.0, 4.0),
    (40.0, 2.0, 0.01, 100.0),
];

/// A black medium over a white background: every pixel is the ray's transmittance, which
/// must be e^(−σ·chord) (chord clipped to [near, far]) within 1/512.
#[test]
fn translucent_sphere_transmittance_is_exp_minus_sigma_chord() {
    let n = 32;
    for (z, r, near, far) in CAMERAS {
        for sigma in [0.05 / r, 0.8 / r, 6.0 / r] {
            let s = parse(&format!(
                "(camera: {}, background: [1.0, 1.0, 1.0], objects: [(name: \"m\", shape: Sphere(radius: {r:?}), material: Translucent(color: [0.0, 0.0, 0.0], density: {sigma:?}))])",
                camera([0.0, 0.0, z], [0.0, 0.0, z - 1.0], near, far, n)
            ));
            let t = vv_truth::render(&s, &TruthConfig::default());
            let (mut worst, mut crossing) = (0.0f64, 0);
            for j in 0..n {
                for i in 0..n {
                    let (e, d, k) = ray(&s, i, j);
                    let chord = sphere_span(e, d, DVec3::ZERO, r)
                        .map_or(0.0, |(a, b)| (b.min(far * k) - a.max(near * k)).max(0.0));
                    crossing += (chord > 0.0) as u32;
                    let want = (-sigma * chord).exp();
                    let got = t.image.rgb[(j * n + i) as usize];
                    for c in got {
                        worst = worst.max((c - want).abs());
                    }
                }
            }
            eprintln!(
                "z {z}, r {r}, near {near}, far {far}, σ {sigma:.3}: {crossing} rays cross, max |T − e^(−σ·chord)| {worst:.2e}"
            );
            assert!(crossing > 0, "the sphere is not in view");
            assert!(
                worst <= 1.0 / 512.0,
                "z {z} near {near} far {far} σ {sigma}: off by {worst}"
            );
        }
    }
}

const BG: [f64; 3] = [0.0, 0.0, 1.0];
const RED: [f64; 3] = [0.8, 0.1, 0.1];

/// A flat opaque sphere: every pixel shows it exactly when the analytic ray meets it between
/// the near and far planes (the first point of the sphere in [near, far] exists), to the pixel;
/// only rays within 10⁻⁹ of tangent or of an end plane are not judged.
#[test]
fn opaque_sphere_coverage_is_the_analytic_mask() {
    let n = 48;
    for (z, r, near, far) in CAMERAS {
        let s = parse(&format!(
            "(camera: {}, background: {BG:?}, objects: [(name: \"b\", shape: Sphere(radius: {r:?}), material: Opaque(color: {RED:?}, ambient: 1.0, diffuse: 0.0, specular: 0.0))])",
            camera([0.0, 0.0, z], [0.0, 0.0, z - 1.0], near, far, n)
        ));
        let t = vv_truth::render(&s, &TruthConfig::default());
        let (mut covered, mut wrong, mut skipped) = (0, 0, 0);
        for j in 0..n {
            for i in 0..n {
                let (e, d, k) = ray(&s, i, j);
                let (t0, t1) = (near * k, far * k);
                let want = match sphere_span(e, d, DVec3::ZERO, r) {
                    None => Some(false),
                    Some((a, b)) => {
                        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * (1.0 + y.abs());
                        if close(a, b) || close(a, t1) || close(b, t0) {
                            None
                        } else {
                            Some(b >= t0 && a <= t1)
                        }
                    }
                };
                let p = t.image.rgb[(j * n + i) as usize];
                assert!(p == BG || p == RED, "({i},{j}): {p:?} is neither colour");
                match want {
                    None => skipped += 1,
                    Some(w) => {
                        covered += w as u32;
                        wrong += (w != (p == RED)) as u32;
                    }
                }
            }
        }
        eprintln!(
            "opaque z {z}, r {r}, near {near}, far {far}: {covered} covered, {wrong} wrong, {skipped} not judged"
        );
        assert!(covered > 0, "the sphere is not in view");
        assert_eq!(
            wrong, 0,
            "z {z} near {near} far {far}: {wrong} pixels off the mask"
        );
    }
}

/// The first t ≥ t0 (up to t1) at which Q ≥ 0, from three values of Q along the ray (Q is
/// quadratic in t); None if there is none.
fn first_entry(q: &Quadric, e: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<f64> {
    let f = |t: f64| q.eval(e + d * t);
    let (c, p, m) = (f(0.0), f(1.0), f(-1.0));
    let (a, b) = ((p + m) / 2.0 - c, (p - m) / 2.0);
    if f(t0) >= 0.0 {
        return Some(t0);
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let mut roots = if a == 0.0 {
        vec![-c / b]
    } else {
        vec![
            (-b - disc.sqrt()) / (2.0 * a),
            (-b + disc.sqrt()) / (2.0 * a),
        ]
    };
    roots.sort_by(f64::total_cmp);
    roots
        .into_iter()
        .find(|&r| r > t0 && r <= t1 && f(r + 1e-9 * r.abs().max(1.0)) >= 0.0)
}

/// `quadrics.ron` with the far plane at 1000: the pillar (a cylinder of radius 0.4, 1.2 units
/// thick on screen at a few pixels' width in the distance) is found on every pixel whose ray
/// meets it first (the old fixed 2 048-sample truth missed 154 of them at 256²).
#[test]
fn thin_cylinder_of_quadrics_is_found_at_near_1_far_1000() {
    let n = 256;
    let path = root().join("configs/scenes/quadrics.ron");
    let src = std::fs::read_to_string(&path).unwrap();
    let mut def = vv_scene::parse_def(&src, "quadrics.ron").unwrap();
    def.camera.far = 1000.0;
    def.camera.width = n;
    def.camera.height = n;
    let s = Scene::from_def(def, path.parent().unwrap()).unwrap();
    let pillar = s.objects.iter().position(|o| o.name == "pillar").unwrap();
    let cfg = TruthConfig::default();
    let (mut expected, mut missed, mut other) = (0, 0, 0);
    for j in 0..n {
        for i in 0..n {
            let (e, d, k) = ray(&s, i, j);
            let (t0, t1) = (k, 1000.0 * k);
            let entries: Vec<Option<f64>> = s
                .objects
                .iter()
                .map(|o| first_entry(&o.form.base, e, d, t0, t1))
                .collect();
            let best = entries
                .iter()
                .enumerate()
                .filter_map(|(id, t)| t.map(|t| (t, id)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            // Ties between two objects (within 1e-6) are not judged.
            let tie = entries
                .iter()
                .flatten()
                .filter(|t| best.is_some_and(|b| (*t - b.0).abs() < 1e-6 * b.0))
                .count()
                > 1;
            let got = vv_truth::first_hit(&s, &cfg, &vv_truth::pixel_ray(&s, i, j)).map(|h| h.1);
            if tie {
                continue;
            }
            match best {
                Some((_, id)) if id == pillar => {
                    expected += 1;
                    if got != Some(pillar) {
                        missed += 1;
                    }
                }
                b => other += (got != b.map(|b| b.1)) as u32,
            }
        }
    }
    eprintln!(
        "pillar at far 1000: {expected} pixels, missed {missed}, other objects wrong {other}"
    );
    assert!(expected > 2000, "{expected}");
    assert_eq!(missed, 0);
    assert_eq!(other, 0);
}

/// Every step of the truth halved (free-form leaves, integration steps): no pixel of any
/// shipped scene moves by more than one 8-bit level.
#[test]
fn halving_the_step_moves_no_pixel_by_more_than_one_level() {
    let cfg = TruthConfig::default();
    for name in SCENES {
        let s = scene(name, 48);
        let a = vv_truth::render(&s, &cfg);
        let b = vv_truth::render(&s, &cfg.refined(2.0));
        let d = max_level_diff(&a.image, &b.image);
        let moved = count_moved(&a.image, &b.image);
        eprintln!(
            "{name}: step halved, max {d} level(s), {moved} pixels moved; steps {} → {}",
            a.counters.integration_steps, b.counters.integration_steps
        );
        assert!(
            d <= 1,
            "{name}: halving the step moved a pixel by {d} levels"
        );
    }
}

fn count_moved(a: &Frame, b: &Frame) -> usize {
    a.to_rgb8()
        .chunks(3)
        .zip(b.to_rgb8().chunks(3))
        .filter(|(x, y)| x != y)
        .count()
}
