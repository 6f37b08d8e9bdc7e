//! Stability over cameras (issue 9, item 4): over random cameras (eye, near from 0.03 to 2,
//! far up to 1000) and random objects (an opaque ellipsoid, sometimes with a bump, and a
//! translucent one), the baseline either renders within 40 dB of the float golden model or
//! is refused up front by the overflow check (`vv_pipeline::stability`). 64×64 images (one
//! pixel 200 levels off is 38 dB there, so the rule leaves no room for a wrong silhouette
//! pixel in three); few cases, since each renders twice.
use proptest::prelude::*;
use std::path::Path;
use vv_pipeline::{stability, ArchConfig};
use vv_scene::Scene;

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let se: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum();
    if se == 0.0 {
        return f64::INFINITY;
    }
    10.0 * (255.0f64.powi(2) * a.len() as f64 / se).log10()
}

#[allow(clippy::too_many_arguments)]
fn scene(
    dist: f64,
    az: f64,
    el: f64,
    near: f64,
    far: f64,
    radii: [f64; 3],
    bump: f64,
    fit: bool,
) -> Option<Scene> {
    let eye = [
        dist * el.cos() * az.sin(),
        dist * el.sin(),
        dist * el.cos() * az.cos(),
    ];
    let src = format!(
        "(camera: (eye: {eye:?}, target: [0.0, 0.0, 0.0], fov_deg: 45.0, near: {near}, far: {far}, width: 64, height: 64, fit_depth: {fit}),
          background: [0.2, 0.3, 0.5], lights: [Directional(direction: [-0.5, -1.0, -0.7], color: [1.0, 1.0, 1.0])],
          objects: [
            (name: \"a\", shape: Ellipsoid(radii: {radii:?}),
             perturbations: [(shape: Sphere(radius: 0.5), transform: (translate: [0.5, 0.4, 0.3]), amplitude: {bump})],
             material: Opaque(color: [0.8, 0.6, 0.4])),
            (name: \"b\", shape: Sphere(radius: 0.6), transform: (translate: [0.9, 0.8, -0.6]),
             material: Translucent(color: [1.0, 1.0, 1.0], density: 1.5)),
          ])"
    );
    Scene::parse(&src, "cam.ron", Path::new("."), None).ok()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    #[test]
    fn renders_within_40_db_or_is_refused_up_front(
        dist in 3.0f64..12.0, az in -3.1f64..3.1, el in -1.2f64..1.2,
        lnear in (0.03f64).ln()..(2.0f64).ln(), ratio in (5.0f64).ln()..(1.0e4f64).ln(),
        r0 in 0.3f64..1.5, r1 in 0.05f64..1.5, r2 in 0.3f64..1.5, bump in -20.0f64..20.0,
    ) {
        let near = lnear.exp();
        let far = (near * ratio.exp()).min(1000.0).max(near * 2.0);
        let Some(s) = scene(dist, az, el, near, far, [r0, r1, r2], bump, true) else {
            return Ok(());
        };
        let arch = ArchConfig::baseline();
        let fixed = vv_pipeline::render(&s, &arch).unwrap();
        let refused = !stability::findings(&fixed.fixed_point, &arch).is_empty();
        let float = vv_ref::render(&s, &arch.algorithm);
        let p = psnr(&float.image.to_rgb8(), &fixed.image.to_rgb8());
        prop_assert!(refused || p >= 40.0, "near {near} far {far} dist {dist}: {p:.2} dB and not refused");
    }
}

/// The rule is not vacuous: without the depth window a small near plane costs the fixed
/// model most of its coefficient bits (the window's reason), and a too-narrow word is
/// refused up front.
#[test]
fn the_window_is_what_keeps_small_near_planes_accurate() {
    let arch = ArchConfig::baseline();
    let run = |fit: bool| {
        let s = scene(7.0, 0.4, 0.3, 0.03, 1000.0, [1.2, 0.3, 0.9], 0.0, fit).unwrap();
        let fixed = vv_pipeline::render(&s, &arch).unwrap();
        let float = vv_ref::render(&s, &arch.algorithm);
        psnr(&float.image.to_rgb8(), &fixed.image.to_rgb8())
    };
    let (with, without) = (run(true), run(false));
    assert!(with >= 40.0 && without < with, "{with} {without}");
    let mut narrow = arch.clone();
    narrow.datapath.depth.total_bits = 22; // 2 integer bits: the far plane does not fit
    let s = scene(7.0, 0.4, 0.3, 1.0, 1000.0, [1.2, 0.3, 0.9], 0.0, true).unwrap();
    let f = stability::findings(
        &vv_pipeline::render(&s, &narrow).unwrap().fixed_point,
        &narrow,
    );
    assert!(f.iter().any(|f| f.datapath == "depth"), "{f:?}");
}
