//! The error ladder, end to end on the shipped scenes: the golden model against the ground
//! truth, and each skip of the golden model against the same model without it.

mod support;
use support::*;

use vv_ref::GoldenConfig;
use vv_scene::Frame;
use vv_truth::TruthConfig;

fn max_linear_diff(a: &Frame, b: &Frame) -> f64 {
    a.rgb
        .iter()
        .zip(&b.rgb)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn golden_matches_truth_on_every_scene() {
    for name in SCENES {
        let s = scene(name, 40);
        let g = vv_ref::render(&s, &GoldenConfig::default());
        let t = vv_truth::render(&s, &TruthConfig::default());
        let p = psnr(&g.image, &t.image);
        assert!(p >= 35.0, "{name}: golden vs truth PSNR {p:.2} dB < 35 dB");
    }
}

/// The golden model's reason to exist: far fewer evaluations of F than ray marching. This
/// test used to compare with the ground truth's own count, when the truth marched 2 048 dense
/// samples per ray; the truth now solves each quadric along the ray analytically (issue 9,
/// item 6) and evaluates F only near free-form roots, so its count no longer stands for ray
/// marching. The comparison is now with the dense marcher it replaced, stated explicitly:
/// `DENSE_SAMPLES` evaluations of F per ray and object.
#[test]
fn golden_evaluates_f_at_least_20x_less_than_dense_ray_marching_on_sphere() {
    const DENSE_SAMPLES: u64 = 2048;
    let s = scene("sphere", 64);
    let g = vv_ref::render(&s, &GoldenConfig::default());
    let t = vv_truth::render(&s, &TruthConfig::default());
    assert!(g.counters.hits > 0 && t.counters.hits > 0);
    let dense = t.counters.rays * DENSE_SAMPLES * s.objects.len() as u64;
    eprintln!(
        "sphere 64×64: golden {} tests, dense marcher {dense} F evaluations ({:.0}×)",
        g.counters.tests,
        dense as f64 / g.counters.tests as f64
    );
    assert!(
        g.counters.tests * 20 <= dense,
        "golden {} tests vs {dense} F evaluations of a dense marcher",
        g.counters.tests
    );
}

#[test]
fn early_termination_changes_no_pixel_by_more_than_epsilon() {
    let s = scene("fog", 40);
    let on = GoldenConfig::default();
    let off = GoldenConfig {
        early_termination: false,
        ..on
    };
    let a = vv_ref::render(&s, &on);
    let b = vv_ref::render(&s, &off);
    assert!(a.counters.early_terminated_pixels > 100, "{:?}", a.counters);
    assert_eq!(b.counters.early_terminated_pixels, 0);
    assert!(a.counters.tests < b.counters.tests, "ε must save work");
    let d = max_linear_diff(&a.image, &b.image);
    assert!(d <= on.epsilon, "max difference {d} > ε {}", on.epsilon);
    // A larger ε saves more and still stays within its bound.
    let big = GoldenConfig {
        epsilon: 0.05,
        ..on
    };
    let c = vv_ref::render(&s, &big);
    assert!(c.counters.tests < a.counters.tests);
    assert!(max_linear_diff(&c.image, &b.image) <= 0.05);
}

#[test]
fn uniform_segments_equal_fine_subdivision_for_uniform_media() {
    let s = scene("cloud", 32);
    let on = GoldenConfig::default();
    let off = GoldenConfig {
        uniform_segments: false,
        ..on
    };
    let a = vv_ref::render(&s, &on);
    let b = vv_ref::render(&s, &off);
    assert!(a.counters.uniform_segments > 0);
    assert_eq!(b.counters.uniform_segments, 0);
    assert!(b.counters.leaf_segments > 10 * a.counters.leaf_segments.max(1));
    let d = max_linear_diff(&a.image, &b.image);
    assert!(d < 1e-9, "uniform segments changed a pixel by {d}");
}

#[test]
fn finer_depth_resolution_does_not_hurt_accuracy() {
    let s = scene("sphere", 32);
    let t = vv_truth::render(&s, &TruthConfig::default());
    let coarse = vv_ref::render(
        &s,
        &GoldenConfig {
            depth_bits: 4,
            ..Default::default()
        },
    );
    let fine = vv_ref::render(&s, &GoldenConfig::default());
    let (pc, pf) = (psnr(&coarse.image, &t.image), psnr(&fine.image, &t.image));
    assert!(pf > pc + 3.0, "depth_bits 4: {pc:.2} dB, 12: {pf:.2} dB");
    assert!(coarse.counters.tests < fine.counters.tests);
}

#[test]
fn golden_model_is_deterministic() {
    let s = scene("figure4", 24);
    let a = vv_ref::render(&s, &GoldenConfig::default());
    let b = vv_ref::render(&s, &GoldenConfig::default());
    assert_eq!(a.image, b.image);
    assert_eq!(a.counters, b.counters);
}
