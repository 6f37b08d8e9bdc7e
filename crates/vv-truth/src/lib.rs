//! Ground truth: an independent renderer that shares no rendering code with the golden model.
//!
//! Per pixel a world-space ray x(t) = eye + t·dir through the pixel centre, built straight
//! from the camera's eye, target, up and field of view (not from the projective transform),
//! over t ∈ [t₀, t₁] (the near and far planes). The sampling follows the scene, not the
//! camera range: along a ray every quadric is exactly a quadratic in t,
//! Q(t) = α t² + β t + γ, so
//!
//! * **plain quadrics** (no perturbations) have their entry and exit points solved
//!   analytically (the numerically stable quadratic formula); the pieces between the roots
//!   are inside or outside as a whole;
//! * **free forms** F = Q₀ + Σ fᵢ·max(Qᵢ, 0)³ are cut at the roots of Q₀ and of every Qᵢ.
//!   A piece where no perturbation is active is Q₀'s (inside or outside as a whole). On a
//!   piece where some are active, F can only be ≥ 0 if Q₀ ≥ 0 there or an active bump has
//!   fᵢ > 0; if it can, the piece is searched front to back: each Qᵢ's exact range over a
//!   sub-interval (a quadratic's range: its ends and its vertex) bounds F there (R is
//!   monotone); a sub-interval whose bound excludes 0 is decided whole, the others are halved
//!   until they are shorter than `leaf_fraction` of the ray, and there F (the scene's own
//!   definition) is sampled at `leaf_samples` + 1 points, each sign change refined by
//!   `bisection_steps` bisections. The bound's excess over F's true range is O(length), so
//!   the halving only goes deep near roots and tangencies, and F is sampled densely only
//!   where it can change sign;
//! * **media** are integrated between the entry and exit points found that way (the media
//!   present are constant between consecutive points). Untextured media have constant σ and
//!   colour there, so a segment is integrated exactly: T·e^(−σ·len). Textured media are
//!   stepped with h = min(`texel_fraction` × the finest level-0 texel of the textured media
//!   present, `optical_step` / Σ density), never finer than the ray length / `max_steps`;
//!   each step reads the texture at level 0 at its midpoint and composites exactly
//!   (P = 1 − e^(−σh)). The step is the only approximation: the midpoint rule's error in
//!   optical depth is O(h²) where σ is smooth and O(h·jump) at a texel-layer discontinuity,
//!   so halving h at least halves it; `tests/truth.rs` checks that halving every step
//!   ([`TruthConfig::refined`]) moves no pixel of a shipped scene by more than one level.
//!   A ray stops integrating once T < [`T_FLOOR`] (it changes the pixel by less than that).
//!
//! It uses from `vv-scene` only the scene's definitions: each quadric's matrix, F and ∇F, the
//! Phong colour of a surface point and the density and colour of a medium at a point.

use glam::{DVec3, DVec4};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vv_scene::{Frame, FreeForm, Material, Object, Quadric, Scene};

/// A ray stops integrating media once its transmittance is below this (the rest of the ray
/// can change the pixel by at most T_FLOOR in linear units).
pub const T_FLOOR: f64 = 1e-9;

/// Bound evaluations allowed per free-form piece before the remaining undecided
/// sub-intervals are sampled as leaves (a guard against pathological inputs; counted in
/// [`Counters::budget_exhausted`]).
const BOUND_BUDGET: u32 = 1 << 14;

/// Sampling density of the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TruthConfig {
    /// Free forms: an undecided sub-interval is halved until it is shorter than this fraction
    /// of the ray's length (near to far), then sampled.
    pub leaf_fraction: f64,
    /// Samples of F in one leaf (plus its start).
    pub leaf_samples: u32,
    /// Bisection steps refining a sign change of F.
    pub bisection_steps: u32,
    /// Textured media: the integration step is at most this fraction of the finest level-0
    /// texel of the textured media present.
    pub texel_fraction: f64,
    /// Textured media: the integration step is at most this optical depth at the media's
    /// summed density (σ·h ≤ optical_step).
    pub optical_step: f64,
    /// The integration step is never finer than the ray's length / max_steps (a degenerate
    /// texture, e.g. scale 1e-300, would otherwise make the march endless).
    pub max_steps: u32,
}

impl Default for TruthConfig {
    fn default() -> Self {
        TruthConfig {
            leaf_fraction: 1.0 / 1048576.0,
            leaf_samples: 8,
            bisection_steps: 48,
            texel_fraction: 0.125,
            optical_step: 1.0 / 32.0,
            max_steps: 1 << 19,
        }
    }
}

impl TruthConfig {
    /// Every step (free-form leaves, integration steps, their floor) `factor` times finer.
    pub fn refined(&self, factor: f64) -> TruthConfig {
        TruthConfig {
            leaf_fraction: self.leaf_fraction / factor,
            texel_fraction: self.texel_fraction / factor,
            optical_step: self.optical_step / factor,
            max_steps: (self.max_steps as f64 * factor).min(u32::MAX as f64) as u32,
            ..*self
        }
    }
}

/// Work the ground truth did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Rays cast (one per pixel).
    pub rays: u64,
    /// Evaluations of an object's F by its definition (leaf samples and bisection steps).
    pub f_evaluations: u64,
    /// Quadrics put along a ray and solved for their roots (one per ray × quadric).
    pub quadratic_solves: u64,
    /// Bounds of a free form over a sub-interval of a ray.
    pub interval_bounds: u64,
    /// Integration steps taken through media (an untextured segment is one step).
    pub integration_steps: u64,
    /// Rays that hit an opaque surface.
    pub hits: u64,
    /// Free-form pieces whose bound budget ran out (then sampled coarsely); 0 on sane scenes.
    pub budget_exhausted: u64,
}

impl Counters {
    fn add(&mut self, o: &Counters) {
        self.rays += o.rays;
        self.f_evaluations += o.f_evaluations;
        self.quadratic_solves += o.quadratic_solves;
        self.interval_bounds += o.interval_bounds;
        self.integration_steps += o.integration_steps;
        self.hits += o.hits;
        self.budget_exhausted += o.budget_exhausted;
    }
}

pub struct Render {
    pub image: Frame,
    pub counters: Counters,
}

/// A world-space ray and its parameter range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub eye: DVec3,
    /// Unit direction.
    pub dir: DVec3,
    /// Near and far planes as distances along the ray.
    pub t0: f64,
    pub t1: f64,
}

/// The ray through the centre of pixel (i, j) (row 0 at the top), from the camera definition.
pub fn pixel_ray(scene: &Scene, i: u32, j: u32) -> Ray {
    let d = &scene.def.camera;
    let (w, h) = (scene.camera.width, scene.camera.height);
    let eye = DVec3::from(d.eye);
    let fwd = (DVec3::from(d.target) - eye).normalize();
    let right = fwd.cross(DVec3::from(d.up)).normalize();
    let up = right.cross(fwd);
    let ty = (d.fov_deg.to_radians() / 2.0).tan();
    let tx = ty * w as f64 / h as f64;
    let ex = (2.0 * (i as f64 + 0.5) / w as f64 - 1.0) * tx;
    let ey = (1.0 - 2.0 * (j as f64 + 0.5) / h as f64) * ty;
    let v = right * ex + up * ey + fwd;
    // Distance along the unit ray per unit of eye depth.
    let k = v.length();
    Ray {
        eye,
        dir: v / k,
        t0: d.near * k,
        t1: d.far * k,
    }
}

/// Renders `scene`.
pub fn render(scene: &Scene, cfg: &TruthConfig) -> Render {
    let (w, h) = (scene.camera.width, scene.camera.height);
    let rows: Vec<(Vec<[f64; 3]>, Counters)> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut n = Counters::default();
            let row = (0..w)
                .map(|i| trace(scene, cfg, &pixel_ray(scene, i, j), &mut n).to_array())
                .collect();
            (row, n)
        })
        .collect();
    let mut image = Frame::new(w, h);
    let mut counters = Counters::default();
    for (j, (row, n)) in rows.into_iter().enumerate() {
        image.rgb[j * w as usize..(j + 1) * w as usize].copy_from_slice(&row);
        counters.add(&n);
    }
    Render { image, counters }
}

/// A quadric along a ray: Q(t) = α t² + β t + γ.
#[derive(Debug, Clone, Copy)]
struct Along {
    a: f64,
    b: f64,
    c: f64,
}

impl Along {
    fn new(q: &Quadric, ray: &Ray) -> Along {
        Along {
            a: q.eval_h(DVec4::new(ray.dir.x, ray.dir.y, ray.dir.z, 0.0)),
            b: q.gradient(ray.eye).dot(ray.dir),
            c: q.eval(ray.eye),
        }
    }

    fn at(&self, t: f64) -> f64 {
        (self.a * t + self.b) * t + self.c
    }

    /// The real roots (NaN-free, unordered), by the stable formula.
    fn roots(&self) -> [f64; 2] {
        let (a, b, c) = (self.a, self.b, self.c);
        let none = [f64::NAN; 2];
        if a == 0.0 {
            return if b == 0.0 { none } else { [-c / b, f64::NAN] };
        }
        let disc = b * b - 4.0 * a * c;
        if disc.is_nan() || disc < 0.0 {
            return none;
        }
        let q = -0.5 * (b + b.signum() * disc.sqrt());
        if q == 0.0 {
            // b = 0 and a·c = 0: the double root at 0.
            return [0.0, f64::NAN];
        }
        [q / a, c / q]
    }

    /// Exact range over [u, v] (ends and vertex), padded by a few roundings.
    fn range(&self, u: f64, v: f64) -> (f64, f64) {
        let (fu, fv) = (self.at(u), self.at(v));
        let (mut lo, mut hi) = (fu.min(fv), fu.max(fv));
        if self.a != 0.0 {
            let tv = -self.b / (2.0 * self.a);
            if tv > u && tv < v {
                let f = self.at(tv);
                lo = lo.min(f);
                hi = hi.max(f);
            }
        }
        let m = u.abs().max(v.abs());
        let pad = 8.0 * f64::EPSILON * ((self.a.abs() * m + self.b.abs()) * m + self.c.abs());
        (lo - pad, hi + pad)
    }
}

/// The intervals of [t0, t1] where the object is inside (F ≥ 0), sorted and disjoint; with
/// `first_only` only the first one (its end is then not meaningful).
fn inside_intervals(
    form: &FreeForm,
    cfg: &TruthConfig,
    ray: &Ray,
    t0: f64,
    t1: f64,
    first_only: bool,
    n: &mut Counters,
) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    if t1.is_nan() || t0.is_nan() || t1 <= t0 {
        return out;
    }
    let base = Along::new(&form.base, ray);
    let perts: Vec<(Along, f64)> = form
        .perturbations
        .iter()
        .map(|p| (Along::new(&p.q, ray), p.amplitude))
        .collect();
    n.quadratic_solves += 1 + perts.len() as u64;
    let mut cuts = vec![t0, t1];
    for q in std::iter::once(&base).chain(perts.iter().map(|p| &p.0)) {
        cuts.extend(q.roots().into_iter().filter(|r| *r > t0 && *r < t1));
    }
    cuts.sort_by(f64::total_cmp);
    cuts.dedup();
    let leaf = cfg.leaf_fraction * (ray.t1 - ray.t0).abs().max(f64::MIN_POSITIVE);
    let push = |out: &mut Vec<(f64, f64)>, a: f64, b: f64| match out.last_mut() {
        Some(last) if a <= last.1 => last.1 = last.1.max(b),
        _ => out.push((a, b)),
    };
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let mid = 0.5 * (a + b);
        let inside0 = base.at(mid) >= 0.0;
        let active: Vec<(Along, f64)> = perts
            .iter()
            .filter(|(q, amp)| *amp != 0.0 && q.at(mid) > 0.0)
            .copied()
            .collect();
        if active.is_empty() || (inside0 && active.iter().all(|p| p.1 > 0.0)) {
            // F = Q₀ here, or F ≥ Q₀ ≥ 0: decided by Q₀'s sign.
            if inside0 {
                push(&mut out, a, b);
            }
        } else if inside0 || active.iter().any(|p| p.1 > 0.0) {
            let mut search = Search {
                form,
                ray,
                base: &base,
                active: &active,
                leaf,
                cfg,
                budget: BOUND_BUDGET,
                n: &mut *n,
                found: Vec::new(),
                first_only,
            };
            search.interval(a, b, 0);
            if search.budget == 0 {
                search.n.budget_exhausted += 1;
            }
            for (x, y) in std::mem::take(&mut search.found) {
                push(&mut out, x, y);
            }
        }
        if first_only && !out.is_empty() {
            break;
        }
    }
    out
}

/// Front-to-back search of one free-form piece (fixed active perturbations).
struct Search<'a> {
    form: &'a FreeForm,
    ray: &'a Ray,
    base: &'a Along,
    active: &'a [(Along, f64)],
    leaf: f64,
    cfg: &'a TruthConfig,
    budget: u32,
    n: &'a mut Counters,
    found: Vec<(f64, f64)>,
    first_only: bool,
}

impl Search<'_> {
    fn done(&self) -> bool {
        self.first_only && !self.found.is_empty()
    }

    fn emit(&mut self, a: f64, b: f64) {
        match self.found.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(b),
            _ => self.found.push((a, b)),
        }
    }

    fn f(&mut self, t: f64) -> f64 {
        self.n.f_evaluations += 1;
        self.form.eval(self.ray.eye + self.ray.dir * t)
    }

    /// Bound of F over [u, v] from each quadric's exact range.
    fn bound(&mut self, u: f64, v: f64) -> (f64, f64) {
        self.n.interval_bounds += 1;
        let (mut lo, mut hi) = self.base.range(u, v);
        for (q, amp) in self.active {
            let (l, h) = q.range(u, v);
            let (rl, rh) = (l.max(0.0).powi(3), h.max(0.0).powi(3));
            if *amp > 0.0 {
                lo += amp * rl;
                hi += amp * rh;
            } else {
                lo += amp * rh;
                hi += amp * rl;
            }
        }
        (lo, hi)
    }

    fn interval(&mut self, u: f64, v: f64, depth: u32) {
        if self.done() {
            return;
        }
        let (lo, hi) = if self.budget > 0 {
            self.budget -= 1;
            self.bound(u, v)
        } else {
            (f64::NAN, f64::NAN)
        };
        if hi < 0.0 {
            return;
        }
        if lo >= 0.0 {
            self.emit(u, v);
            return;
        }
        if v - u <= self.leaf || depth >= 64 || self.budget == 0 {
            self.leaf(u, v);
            return;
        }
        let m = 0.5 * (u + v);
        self.interval(u, m, depth + 1);
        self.interval(m, v, depth + 1);
    }

    /// Samples F over a leaf; each sign change between samples is refined by bisection.
    fn leaf(&mut self, u: f64, v: f64) {
        let k = self.cfg.leaf_samples.max(1);
        let mut prev_t = u;
        let mut prev_in = self.f(u) >= 0.0;
        let mut start = prev_in.then_some(u);
        for s in 1..=k {
            let t = if s == k {
                v
            } else {
                u + (v - u) * s as f64 / k as f64
            };
            let now_in = self.f(t) >= 0.0;
            if now_in != prev_in {
                let x = self.bisect(prev_t, t, prev_in);
                if now_in {
                    start = Some(x);
                } else if let Some(a) = start.take() {
                    self.emit(a, x);
                    if self.done() {
                        return;
                    }
                }
            }
            prev_t = t;
            prev_in = now_in;
        }
        if let Some(a) = start {
            self.emit(a, v);
        }
    }

    /// The sign change of F in [a, b], where F(a) ≥ 0 iff `a_in`.
    fn bisect(&mut self, mut a: f64, mut b: f64, a_in: bool) -> f64 {
        for _ in 0..self.cfg.bisection_steps {
            let m = 0.5 * (a + b);
            if (self.f(m) >= 0.0) == a_in {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    }
}

/// The first opaque surface along the ray, as (t, object index).
pub fn first_hit(scene: &Scene, cfg: &TruthConfig, ray: &Ray) -> Option<(f64, usize)> {
    first_hit_counted(scene, cfg, ray, &mut Counters::default())
}

fn first_hit_counted(
    scene: &Scene,
    cfg: &TruthConfig,
    ray: &Ray,
    n: &mut Counters,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (id, o) in scene.objects.iter().enumerate() {
        if !o.material.is_opaque() {
            continue;
        }
        let limit = best.map_or(ray.t1, |b| b.0);
        let iv = inside_intervals(&o.form, cfg, ray, ray.t0, limit, true, n);
        if let Some(&(t, _)) = iv.first() {
            if best.is_none_or(|b| t < b.0) {
                best = Some((t, id));
            }
        }
    }
    best
}

/// The finest level-0 texel of a textured medium.
fn texel_of(scene: &Scene, o: &Object) -> Option<f64> {
    match o.material {
        Material::Translucent {
            texture: Some(t), ..
        } => Some(scene.textures[t].texel_world),
        _ => None,
    }
}

fn density_of(o: &Object) -> f64 {
    match o.material {
        Material::Translucent { density, .. } => density.abs(),
        _ => 0.0,
    }
}

fn trace(scene: &Scene, cfg: &TruthConfig, ray: &Ray, n: &mut Counters) -> DVec3 {
    n.rays += 1;
    let hit = first_hit_counted(scene, cfg, ray, n);
    let t_end = hit.map_or(ray.t1, |h| h.0);
    let mut trans = 1.0;
    let mut colour = DVec3::ZERO;
    // Each medium's inside intervals in front of the hit.
    let media: Vec<(&Object, Vec<(f64, f64)>)> = scene
        .objects
        .iter()
        .filter(|o| !o.material.is_opaque())
        .map(|o| {
            let iv = inside_intervals(&o.form, cfg, ray, ray.t0, t_end, false, n);
            (o, iv)
        })
        .filter(|(_, iv)| !iv.is_empty())
        .collect();
    if !media.is_empty() {
        let mut cuts: Vec<f64> = media
            .iter()
            .flat_map(|(_, iv)| iv.iter().flat_map(|&(a, b)| [a, b]))
            .collect();
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        let floor = (ray.t1 - ray.t0) / cfg.max_steps.max(1) as f64;
        for w in cuts.windows(2) {
            if trans < T_FLOOR {
                break;
            }
            let (a, b) = (w[0], w[1]);
            let mid = 0.5 * (a + b);
            let present: Vec<&Object> = media
                .iter()
                .filter(|(_, iv)| iv.iter().any(|&(x, y)| x <= mid && mid <= y))
                .map(|(o, _)| *o)
                .collect();
            if present.is_empty() {
                continue;
            }
            let texel = present
                .iter()
                .filter_map(|o| texel_of(scene, o))
                .min_by(f64::total_cmp);
            let step = match texel {
                None => b - a,
                Some(tx) => {
                    let dens: f64 = present.iter().map(|o| density_of(o)).sum();
                    let h = (cfg.texel_fraction * tx).min(cfg.optical_step / dens);
                    h.max(floor)
                }
            };
            let steps = ((b - a) / step)
                .ceil()
                .clamp(1.0, cfg.max_steps.max(1) as f64) as u64;
            let h = (b - a) / steps as f64;
            for s in 0..steps {
                if trans < T_FLOOR {
                    break;
                }
                let x = ray.eye + ray.dir * (a + (s as f64 + 0.5) * h);
                let (mut sigma, mut col) = (0.0, DVec3::ZERO);
                for o in &present {
                    let (si, ci) = scene.medium(&o.material, x, 0.0);
                    sigma += si;
                    col += ci * si;
                }
                n.integration_steps += 1;
                if sigma > 0.0 {
                    let p = 1.0 - (-sigma * h).exp();
                    colour += col / sigma * (p * trans);
                    trans *= 1.0 - p;
                }
            }
        }
    }
    if let Some((t, id)) = hit {
        n.hits += 1;
        let x = ray.eye + ray.dir * t;
        let o = &scene.objects[id];
        let normal = o.form.normal(x).unwrap_or(-ray.dir);
        colour += scene.shade(&o.material, x, normal) * trans;
        trans = 0.0;
    }
    colour + scene.background * trans
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stable_roots_of_a_sphere_along_an_axis() {
        // Sphere r = 1 at the origin, ray from z = 4 towards −z: roots at t = 3 and 5.
        let q = Quadric::from_coefficients([-1., -1., -1., 0., 0., 0., 0., 0., 0., 1.]);
        let ray = Ray {
            eye: DVec3::new(0.0, 0.0, 4.0),
            dir: DVec3::NEG_Z,
            t0: 1.0,
            t1: 10.0,
        };
        let al = Along::new(&q, &ray);
        let mut r = al.roots();
        r.sort_by(f64::total_cmp);
        assert!(
            (r[0] - 3.0).abs() < 1e-12 && (r[1] - 5.0).abs() < 1e-12,
            "{r:?}"
        );
        let (lo, hi) = al.range(2.0, 6.0);
        // Q = 1 − (t − 4)²: −3 at both ends, 1 at the vertex t = 4.
        assert!(
            (lo + 3.0).abs() < 1e-9 && (hi - 1.0).abs() < 1e-9,
            "{lo} {hi}"
        );
    }
}
