//! Ground truth: an independent renderer that shares no rendering code with the golden model.
//!
//! Per pixel a world-space ray through the pixel centre, built straight from the camera's
//! eye, target, up and field of view (not from the projective transform). Opaque surfaces: F
//! sampled densely along the ray, the first sign change refined by bisection. Translucent
//! media: eq. (2) integrated numerically with a fine fixed step, the texture read at its finest
//! MIP level at every step. Slow and obviously right; it is the top of the error ladder.
//!
//! It uses from `vv-scene` only the scene's definitions: F and ∇F, the Phong colour of a
//! surface point and the density and colour of a medium at a point.

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vv_scene::{Frame, Material, Scene};

/// The texel cap makes a ray's integration step at most this many times finer than the
/// `min_steps` step.
pub const MAX_STEP_REFINEMENT: f64 = 256.0;

/// Sampling density of the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TruthConfig {
    /// Samples of each opaque F along a ray between the near and far planes.
    pub opaque_samples: u32,
    /// Bisection steps refining a root.
    pub bisection_steps: u32,
    /// Integration steps along a ray between the near and far planes, at least.
    pub min_steps: u32,
    /// The integration step is at most this fraction of the finest texel.
    pub texel_fraction: f64,
}

impl Default for TruthConfig {
    fn default() -> Self {
        TruthConfig {
            opaque_samples: 2048,
            bisection_steps: 40,
            min_steps: 2048,
            texel_fraction: 0.25,
        }
    }
}

/// Work the ground truth did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Rays cast (one per pixel).
    pub rays: u64,
    /// Evaluations of an object's F (dense samples, bisection steps and integration samples).
    pub f_evaluations: u64,
    /// Integration steps taken through translucent media (all rays).
    pub integration_steps: u64,
    /// Rays that hit an opaque surface.
    pub hits: u64,
}

pub struct Render {
    pub image: Frame,
    pub counters: Counters,
}

/// Renders `scene` by ray marching.
pub fn render(scene: &Scene, cfg: &TruthConfig) -> Render {
    let cam = &scene.camera.clone();
    let (w, h) = (cam.width, cam.height);
    // Camera basis from the definition, independent of the projective transform.
    let d = &scene.def.camera;
    let eye = DVec3::from(d.eye);
    let fwd = (DVec3::from(d.target) - eye).normalize();
    let right = fwd.cross(DVec3::from(d.up)).normalize();
    let up = right.cross(fwd);
    let ty = (d.fov_deg.to_radians() / 2.0).tan();
    let tx = ty * w as f64 / h as f64;
    let ray_len = d.far - d.near;
    let step_cap = scene
        .finest_texel()
        .map_or(f64::INFINITY, |t| t * cfg.texel_fraction);
    let rows: Vec<(Vec<[f64; 3]>, Counters)> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut n = Counters::default();
            let row = (0..w)
                .map(|i| {
                    let ex = (2.0 * (i as f64 + 0.5) / w as f64 - 1.0) * tx;
                    let ey = (1.0 - 2.0 * (j as f64 + 0.5) / h as f64) * ty;
                    let dir_unnorm = right * ex + up * ey + fwd;
                    // Distance along the unit ray per unit of eye depth.
                    let k = dir_unnorm.length();
                    let dir = dir_unnorm / k;
                    let (t0, t1) = (d.near * k, d.far * k);
                    let base = ray_len * k / cfg.min_steps.max(1) as f64;
                    // The texel cap refines the step, but never past MAX_STEP_REFINEMENT times
                    // the base step: a degenerate texture (scale 1e-300) would otherwise make
                    // the march effectively endless.
                    let step = base.min(step_cap).max(base / MAX_STEP_REFINEMENT);
                    trace(scene, cfg, eye, dir, t0, t1, step, &mut n).to_array()
                })
                .collect();
            (row, n)
        })
        .collect();
    let mut image = Frame::new(w, h);
    let mut counters = Counters::default();
    for (j, (row, n)) in rows.into_iter().enumerate() {
        image.rgb[j * w as usize..(j + 1) * w as usize].copy_from_slice(&row);
        counters.rays += n.rays;
        counters.f_evaluations += n.f_evaluations;
        counters.integration_steps += n.integration_steps;
        counters.hits += n.hits;
    }
    Render { image, counters }
}

/// The first root of the opaque objects along the ray, as (t, object).
fn first_hit(
    scene: &Scene,
    cfg: &TruthConfig,
    eye: DVec3,
    dir: DVec3,
    t0: f64,
    t1: f64,
    n: &mut Counters,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    let m = cfg.opaque_samples.max(2);
    for (id, o) in scene.objects.iter().enumerate() {
        if !o.material.is_opaque() {
            continue;
        }
        let f = |t: f64| o.form.eval(eye + dir * t);
        let limit = best.map_or(t1, |b| b.0);
        let mut prev_t = t0;
        n.f_evaluations += 1;
        if f(t0) >= 0.0 {
            best = Some((t0, id));
            continue;
        }
        for s in 1..m {
            let t = t0 + (t1 - t0) * s as f64 / (m - 1) as f64;
            if t > limit {
                break;
            }
            n.f_evaluations += 1;
            if f(t) >= 0.0 {
                let (mut a, mut b) = (prev_t, t);
                for _ in 0..cfg.bisection_steps {
                    let mid = 0.5 * (a + b);
                    n.f_evaluations += 1;
                    if f(mid) >= 0.0 {
                        b = mid;
                    } else {
                        a = mid;
                    }
                }
                let root = 0.5 * (a + b);
                if best.is_none_or(|bb| root < bb.0) {
                    best = Some((root, id));
                }
                break;
            }
            prev_t = t;
        }
    }
    best
}

#[allow(clippy::too_many_arguments)]
fn trace(
    scene: &Scene,
    cfg: &TruthConfig,
    eye: DVec3,
    dir: DVec3,
    t0: f64,
    t1: f64,
    step: f64,
    n: &mut Counters,
) -> DVec3 {
    n.rays += 1;
    let hit = first_hit(scene, cfg, eye, dir, t0, t1, n);
    let t_end = hit.map_or(t1, |h| h.0);
    let mut trans = 1.0;
    let mut colour = DVec3::ZERO;
    let media: Vec<&Material> = scene
        .objects
        .iter()
        .filter(|o| !o.material.is_opaque())
        .map(|o| &o.material)
        .collect();
    if !media.is_empty() {
        let steps = ((t_end - t0) / step).ceil().max(0.0) as u64;
        for s in 0..steps {
            let a = t0 + s as f64 * step;
            let b = (a + step).min(t_end);
            let x = eye + dir * (0.5 * (a + b));
            let (mut sigma, mut col) = (0.0, DVec3::ZERO);
            for o in scene.objects.iter().filter(|o| !o.material.is_opaque()) {
                n.f_evaluations += 1;
                if o.form.eval(x) >= 0.0 {
                    let (si, ci) = scene.medium(&o.material, x, 0.0);
                    sigma += si;
                    col += ci * si;
                }
            }
            n.integration_steps += 1;
            if sigma > 0.0 {
                let p = 1.0 - (-sigma * (b - a)).exp();
                colour += col / sigma * (p * trans);
                trans *= 1.0 - p;
            }
        }
    }
    if let Some((t, id)) = hit {
        n.hits += 1;
        let x = eye + dir * t;
        let o = &scene.objects[id];
        let normal = o.form.normal(x).unwrap_or(-dir);
        colour += scene.shade(&o.material, x, normal) * trans;
        trans = 0.0;
    }
    colour + scene.background * trans
}
