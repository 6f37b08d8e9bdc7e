//! The depth window: the screen cube's depth axis spans the eye depths where objects can be,
//! not the whole [near, far] of the camera.
//!
//! Why: the projective map sends eye depth d to sz = f/(f−n)·(1 − n/d), so with a small near
//! plane every object is squeezed into a thin shell just below sz = 1. A quadric squeezed by
//! a factor k in z has screen-space z coefficients k² (A) and k (b) times larger than its
//! shape needs, and the fixed-point evaluator's block-floating-point word, which scales to the
//! largest coefficient of the root node, spends 2·log₂k bits on nothing: at near 0.05 and an
//! object at depth 7 that is ~14 bits of a 32-bit word (docs/FIXED_POINT.md, "Stability over
//! cameras"). The depth grid (2^depth_bits levels of sz) is wasted the same way.
//!
//! How: the region an object can fill, {F ≥ 0}, lies in {Q₀ ≥ 0} ∪ ⋃_{fᵢ>0} {Qᵢ ≥ 0}. The
//! screen cube is cut into `TILES`² × `SLABS` boxes and each of those quadrics is bounded over
//! each box by the same interval test as the subdivision (its local form's range, with a
//! relative margin): the first and last depth slab where some quadric may be ≥ 0 give the
//! window, mapped back to eye depth and clipped to [near, far]. The camera is then rebuilt with
//! the window as its near and far planes (the five-point solver again), and the scan repeated
//! on the new cube (`ROUNDS` times), each round tightening it. The test is conservative: no
//! point with F ≥ 0 inside the view volume leaves the window, so no model's picture loses
//! anything; only the depth axis of the screen cube changes. Off with `fit_depth: false` in
//! the scene's camera.
use crate::camera::Camera;
use crate::def::CameraDef;
use crate::{Object, Quadric};
use glam::{DMat4, DVec3};

/// Tiles per image side of the scan.
const TILES: u32 = 16;
/// Depth slabs of the scan.
const SLABS: u32 = 64;
/// Scans (each on the camera the previous one fitted).
const ROUNDS: u32 = 3;
/// A quadric counts as possibly ≥ 0 on a box when its upper bound is above −MARGIN·scale.
const MARGIN: f64 = 1e-9;

/// The camera of `def` with its depth axis fitted to `objects` (or `cam` unchanged when the
/// objects fill the whole range, nothing is in view, or the fitted camera cannot be built).
pub fn fit(def: &CameraDef, cam: Camera, objects: &[Object]) -> Camera {
    let mut quadrics: Vec<&Quadric> = Vec::new();
    for o in objects {
        quadrics.push(&o.form.base);
        for p in &o.form.perturbations {
            if p.amplitude > 0.0 {
                quadrics.push(&p.q);
            }
        }
    }
    let mut cam = cam;
    for _ in 0..ROUNDS {
        let Some((n, f)) = window(&cam, &quadrics) else {
            return cam;
        };
        let (n, f) = (n.max(def.near), f.min(def.far));
        if n.partial_cmp(&f) != Some(std::cmp::Ordering::Less)
            || (n <= cam.near * (1.0 + 1e-6) && f >= cam.far * (1.0 - 1e-6))
        {
            return cam;
        }
        let mut d = def.clone();
        d.near = n;
        d.far = f;
        match Camera::new(&d) {
            Ok(c) => cam = c,
            Err(_) => return cam,
        }
    }
    cam
}

/// Eye depths [first, last] of the occupied slabs of `cam`'s screen cube; None when empty.
fn window(cam: &Camera, quadrics: &[&Quadric]) -> Option<(f64, f64)> {
    let screen: Vec<DMat4> = quadrics
        .iter()
        .map(|q| q.transformed_by_inverse(&cam.c_inv).m)
        .collect();
    let (w, h) = (cam.width as f64, cam.height as f64);
    let (tx, ty) = (w / TILES as f64, h / TILES as f64);
    let hz = 0.5 / SLABS as f64;
    let occupied = |s: u32| {
        let cz = (s as f64 + 0.5) / SLABS as f64;
        (0..TILES * TILES).any(|t| {
            let c = DVec3::new(
                ((t % TILES) as f64 + 0.5) * tx,
                ((t / TILES) as f64 + 0.5) * ty,
                cz,
            );
            let half = DVec3::new(tx / 2.0, ty / 2.0, hz);
            screen.iter().any(|m| upper_bound(m, c, half) >= 0.0)
        })
    };
    let first = (0..SLABS).find(|&s| occupied(s))?;
    let last = (first..SLABS).rev().find(|&s| occupied(s))?;
    let sz0 = first as f64 / SLABS as f64;
    let sz1 = (last + 1) as f64 / SLABS as f64;
    let (n, f) = (cam.depth_of_sz(sz0), cam.depth_of_sz(sz1));
    // Slab edges map back through eq. (4) with a rounding or two: step outward a little.
    Some((
        if first == 0 {
            cam.near
        } else {
            n * (1.0 - 1e-9)
        },
        if last == SLABS - 1 {
            cam.far
        } else {
            f * (1.0 + 1e-9)
        },
    ))
}

/// Upper end of the interval bound of the screen quadric `m` over the box (centre c,
/// half-extents h), lowered by nothing and raised by a relative margin: the subdivision's test
/// (local form q(u) = uᵀAu + b·u + c₀ on u ∈ [−1, 1]³, hi = c₀ + Σ max(0, Aₖₖ) + Σ|bₖ| +
/// 2Σ|Aⱼₖ|).
fn upper_bound(m: &DMat4, c: DVec3, h: DVec3) -> f64 {
    let e = |r: usize, k: usize| m.col(k)[r];
    let hc = [h.x, h.y, h.z];
    let cc = [c.x, c.y, c.z];
    let mut hi = {
        let p = c.extend(1.0);
        p.dot(*m * p)
    };
    let mut scale = hi.abs();
    for j in 0..3 {
        let mut s = e(j, 3);
        for k in 0..3 {
            s += e(j, k) * cc[k];
        }
        let b = (2.0 * hc[j] * s).abs();
        hi += b;
        scale += b;
        let a = e(j, j) * hc[j] * hc[j];
        hi += a.max(0.0);
        scale += a.abs();
        for k in j + 1..3 {
            let x = 2.0 * (e(j, k) * hc[j] * hc[k]).abs();
            hi += x;
            scale += x;
        }
    }
    hi + MARGIN * scale
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    fn sphere(near: f64, far: f64, fit: bool) -> crate::Scene {
        let src = format!(
            "(camera: (eye: [0.0, 0.0, 5.0], target: [0.0, 0.0, 0.0], fov_deg: 45.0, near: {near}, far: {far}, width: 32, height: 32, fit_depth: {fit}),
              background: [0.0, 0.0, 0.0], lights: [],
              objects: [(name: \"s\", shape: Sphere(radius: 1.0), material: Opaque(color: [1.0, 1.0, 1.0]))])"
        );
        crate::Scene::parse(&src, "s.ron", Path::new("."), None).unwrap()
    }

    #[test]
    fn the_window_holds_the_object_and_little_else() {
        let s = sphere(0.05, 1000.0, true);
        let (n, f) = (s.camera.near, s.camera.far);
        // The sphere spans eye depths [4, 6].
        assert!(n <= 4.0 && n > 2.0, "{n}");
        assert!((6.0..12.0).contains(&f), "{f}");
        let off = sphere(0.05, 1000.0, false);
        assert_eq!((off.camera.near, off.camera.far), (0.05, 1000.0));
        // Clipping planes inside the object are kept.
        let s = sphere(4.5, 5.5, true);
        assert_eq!((s.camera.near, s.camera.far), (4.5, 5.5));
    }
}
