//! False hits on a thin object at 12 depth bits: a bound, tested (issue 9, item 8).
//!
//! At pixel level a node is a piece of the pixel-centre ray one depth cell long, and its
//! quadric is q(u) = A u² + b u + c over u ∈ [−1, 1]. The interval test's upper end is
//! hi = c + |b| + max(0, A), while the largest value on the cell is at least c + |b| + A:
//! the test overestimates the maximum by at most |A| when A < 0 and is exact when A ≥ 0.
//! A finest-level node that crosses is a hit, so a ray gets a false hit only where Q's
//! maximum on some depth cell is within |A| of zero. In world units (over one cell the
//! projective map is affine to first order and w is constant) |A| = (L/2)²·|α|, with L the
//! world length of the finest depth cell along the ray and α = dᵀA₃d the second coefficient
//! of Q along the unit ray direction d. So:
//!
//! **a ray can show a false hit only if max_t Q(x(t)) ≥ −(L/2)²·|α|**, and no clear hit is
//! ever lost. Near the maximum Q falls off as |α|·(t − t*)², so the bound says a false hit
//! lies within half a depth cell (along the ray) of where the ray comes closest to the
//! surface. At 12 depth bits, near 1, far 10, at eye depth 4 (L ≈ 0.0035) that is max Q down
//! to ≈ −0.1 for this 0.01-thick disc; 20 depth bits (L/256) shrink it 65 536-fold.
//!
//! Measured at 40×40 (the camera's depth window off, `fit_depth: false`, so that the depth
//! cells are those of near 1, far 10): the golden model has 42 false hits, the worst at 0.95
//! of the bound. The fixed-point model at the baseline (32-bit coefficients) had 346, the
//! worst at 5.75 of the bound, while its error register (a worst-case bound set by the root's
//! coefficient ulp, ~5·10⁻³ in q where the true rounding error is ~5·10⁻⁵) widened the finest
//! cells' ranges; since the final decision takes the nominal range (`nominal_final`,
//! docs/FIXED_POINT.md) it has 53, the worst at 1.06 of the bound, within the derived bound
//! (+10 %) like the golden model and the 40-bit word (42, 0.95). With the depth window on, the
//! finest cells of this scene are ~80× shorter and no ray has a false hit.
//!
//! The test renders the 0.01-thick disc of `tests/stress.rs` with the golden model and the
//! fixed-point model (baseline), and checks every false-hit pixel against the bound (with
//! 10 % for the cell-to-cell variation of L and the fixed model's error register).

use glam::DVec3;
use std::path::Path;
use vv_pipeline::ArchConfig;
use vv_ref::GoldenConfig;
use vv_scene::Scene;

const BG: [f64; 3] = [0.0, 0.0, 1.0];

fn disc(size: u32) -> Scene {
    let src = format!(
        "(camera: (eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 45.0, near: 1.0, far: 10.0, width: {size}, height: {size}, fit_depth: false),\
         background: {BG:?}, lights: [Directional(direction: [-0.5, -0.7, -1.0], color: [1.0, 1.0, 1.0])],\
         objects: [(name: \"disc\", shape: Ellipsoid(radii: [1.3, 0.005, 1.3]), transform: (rotate_deg: [60.0, 0.0, 15.0]),\
         material: Opaque(color: [0.9, 0.8, 0.2]))])"
    );
    Scene::parse(&src, "disc.ron", Path::new("."), None).unwrap()
}

/// The pixel-centre ray: eye, unit direction, 1/cos.
fn ray(s: &Scene, i: u32, j: u32) -> (DVec3, DVec3, f64) {
    let c = &s.camera;
    let ex = (2.0 * (i as f64 + 0.5) / c.width as f64 - 1.0) * c.tan_half_fov_x;
    let ey = (1.0 - 2.0 * (j as f64 + 0.5) / c.height as f64) * c.tan_half_fov_y;
    let v = c.right * ex + c.up * ey + c.forward;
    (c.eye, v.normalize(), v.length())
}

#[test]
fn thin_disc_false_hits_stay_within_half_a_depth_cell() {
    let n = 40u32;
    let s = disc(n);
    let q = s.objects[0].form.base;
    let golden = vv_ref::render(&s, &GoldenConfig::default());
    let fixed = vv_pipeline::render(&s, &ArchConfig::baseline()).unwrap();
    let mut wide = ArchConfig::baseline();
    wide.datapath.coeff.total_bits = 40;
    wide.datapath.coeff.frac_bits = 20;
    let fixed40 = vv_pipeline::render(&s, &wide).unwrap();
    let zstep = 1.0 / 4096.0;
    let mut report = [(0u32, 0u32, 0.0f64); 3];
    let mut band = 0;
    for j in 0..n {
        for i in 0..n {
            let (e, d, k) = ray(&s, i, j);
            let (t0, t1) = (k * s.camera.near, k * s.camera.far);
            // Q(t) = α t² + β t + γ along the ray, and its largest value on [t0, t1].
            let g = q.eval(e);
            let (p, m) = (q.eval(e + d), q.eval(e - d));
            let (alpha, beta) = ((p + m) / 2.0 - g, (p - m) / 2.0);
            let f = |t: f64| (alpha * t + beta) * t + g;
            let mut tmax = if f(t0) > f(t1) { t0 } else { t1 };
            if alpha < 0.0 {
                let tv = -beta / (2.0 * alpha);
                if tv > t0 && tv < t1 {
                    tmax = tv;
                }
            }
            let qmax = f(tmax);
            // The finest depth cell's world length along the ray at the maximum.
            let sz = s.camera.world_to_screen(e + d * tmax).0.z;
            let cell = (s.camera.depth_of_sz(sz + zstep) - s.camera.depth_of_sz(sz)).abs() * k;
            let bound = (cell / 2.0).powi(2) * alpha.abs();
            band += (qmax < 0.0 && qmax >= -bound) as u32;
            let px = (j * n + i) as usize;
            for (r, img) in report
                .iter_mut()
                .zip([&golden.image, &fixed.image, &fixed40.image])
            {
                let hit = img.rgb[px] != BG;
                if hit && qmax < 0.0 {
                    r.0 += 1;
                    r.2 = r.2.max(-qmax / bound);
                }
                if !hit && qmax > 1e-9 {
                    r.1 += 1;
                }
            }
        }
    }
    // Allowed depth of a false hit, in units of the bound: the derived bound (+10 %) for
    // every model (the baseline measured 5.75 before its final decision took the nominal
    // range, see the module comment).
    let allowed = [1.1, 1.1, 1.1];
    let names = [
        "golden",
        "fixed baseline (coeff 32 bits)",
        "fixed, coeff 40 bits",
    ];
    for ((who, (false_hits, missed, ratio)), allowed) in names.iter().zip(report).zip(allowed) {
        eprintln!(
            "thin disc, 12 depth bits, {who}: {false_hits} false hits (band of {band} rays within the bound), \
             {missed} missed; worst false hit at {ratio:.3} of the bound"
        );
        assert_eq!(missed, 0, "{who} lost a hit");
        assert!(
            false_hits > 0,
            "{who}: the case no longer exercises the rim"
        );
        assert!(ratio <= allowed, "{who}: a false hit {ratio:.3}× the bound");
    }
}
