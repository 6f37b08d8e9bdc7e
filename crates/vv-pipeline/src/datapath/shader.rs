//! The shader: Phong for opaque hits, in fixed point.
//!
//! The normal comes from the screen-space quadrics the evaluator starts from: the root-local
//! coefficients (coeff words, the same words setup sends the evaluator) give the gradient
//! G = (A·u + b/2, b·u/2 + c) at the hit's local position U = (u, 1), exact in a wide adder
//! and rounded once into the grad word. For a free form the terms are weighted as
//! w⁻⁴·G₀ + Σ 3fᵢ·max(qᵢ, 0)²·Gᵢ (the world gradient of F times w⁻⁴ > 0, which keeps its
//! direction, so no reciprocal of w is needed): each scale factor is a block-floating
//! mantissa (shade_pert word) with an exponent, the terms are aligned to the largest
//! exponent by shifts and summed in the grad word. The world normal is Kᵀ·G with K = H⁻¹·C
//! (H the root node's local-to-screen map, C the projective transform; a frame constant,
//! normalised by a power of two), because the tangent plane of a quadric at X is A·X and
//! A_w = Cᵀ·A_s·C. Vectors are normalised by a leading-zero shift into the normal word, the
//! 1/√x unit and one multiply. Phong follows `vv_scene::Scene::shade` (two-sided, no shadows)
//! with the specular power rv^shininess = 2^(shininess·log2 rv) through a log2 and an exp2
//! unit; the view vector is the pixel ray's, and the vector to a point light is
//! (light − eye) − d·ray with d the hit's eye depth word.
//!
//! Host setup (f64, once per frame, quantised into words): K, the ray terms, the lights, the
//! materials' colour products (colour·ambient, colour∘light·diffuse, light·specular) and the
//! perturbation amplitudes 3|fᵢ| as mantissa and exponent.

use super::evaluator::{self as ev, FxQuadric};
use super::{accumulator, counted, quant, scaled, Batch, Units};
use glam::{DMat4, DVec3, DVec4};
use vv_fixed::lut::FunctionUnit;
use vv_fixed::prep::{Add, Mul, Requant};
use vv_fixed::{arith, EventSink, NoCount, QFormat, Status};
use vv_ref::screen::ScreenObject;
use vv_ref::LocalQuadric;
use vv_scene::{Light, Material, Object, Scene};

/// The shader's operations at fixed formats, prepared once from the datapath formats
/// (`vv_fixed::prep`: the 64-bit path, the shifts and the result range decided at setup),
/// named by site; each returns what the `vv_fixed::arith` call with the same formats
/// returns. The sites whose binary points depend on the hit (the leading-zero shifts, the
/// gradient's and the perturbation terms' alignment) stay on `arith`.
#[derive(Debug, Clone, Copy)]
pub struct ShadeOps {
    /// Ray: (pixel centre, one fraction bit) × shade_pos, shade_pos + shade_pos.
    ray_mul: Mul,
    ray_add: Add,
    /// Normal·normal (2 × normal fraction bits) → normal; normal × rsqrt → normal.
    dot: Requant,
    rsqrt_mul: Mul,
    /// Kᵀ·G (normal + grad fraction bits) → grad; grad + grad (free-form terms).
    world: Requant,
    grad_add: Add,
    /// Point light: depth × shade_pos → shade_pos, shade_pos − shade_pos.
    light_mul: Mul,
    light_sub: Add,
    /// Phong: colour × normal → colour, colour + colour, the reflected vector's
    /// 2(n·l)n − l (2 × normal fraction bits) → normal, spec_log × spec_log.
    colour_mul: Mul,
    colour_add: Add,
    reflect: Requant,
    spec_mul: Mul,
}

impl ShadeOps {
    pub fn new(c: &crate::arch::DatapathConfig) -> ShadeOps {
        let nfb = c.normal.frac_bits as i32;
        let gfb = c.grad.frac_bits as i32;
        ShadeOps {
            ray_mul: Mul::new(&QFormat::signed(40, 1), &c.shade_pos, &c.shade_pos),
            ray_add: Add::new(&c.shade_pos, &c.shade_pos, &c.shade_pos),
            dot: super::scaled_op(2 * nfb, &c.normal),
            rsqrt_mul: Mul::new(&c.normal, &c.rsqrt, &c.normal),
            world: super::scaled_op(nfb + gfb, &c.grad),
            grad_add: Add::new(&c.grad, &c.grad, &c.grad),
            light_mul: Mul::new(&c.depth, &c.shade_pos, &c.shade_pos),
            light_sub: Add::new(&c.shade_pos, &c.shade_pos, &c.shade_pos),
            colour_mul: Mul::new(&c.colour, &c.normal, &c.colour),
            colour_add: Add::new(&c.colour, &c.colour, &c.colour),
            reflect: super::scaled_op(2 * nfb, &c.normal),
            spec_mul: Mul::new(&c.spec_log, &c.spec_log, &c.spec_log),
        }
    }
}

/// The shader's words of one hit, per datapath, counted together (`super::Batch`: summed
/// for a tallying sink and handed over once, each word as it comes for any other sink).
struct Counts {
    normal: Batch,
    shade_pos: Batch,
    grad: Batch,
    colour: Batch,
}

/// `arith::mul` at a site: prepared when `p` is given.
#[inline(always)]
fn mul_at(
    p: Option<&Mul>,
    a: i128,
    fa: &QFormat,
    b: i128,
    fb: &QFormat,
    out: &QFormat,
) -> (i128, Status) {
    match p {
        Some(m) => m.apply(a, b),
        None => arith::mul(a, fa, b, fb, out),
    }
}

/// `arith::add` (`sub`: `arith::sub`) at a site: prepared when `p` is given.
#[inline(always)]
fn add_at(p: Option<&Add>, a: i128, b: i128, f: &QFormat, sub: bool) -> (i128, Status) {
    match (p, sub) {
        (Some(o), false) => o.apply(a, b),
        (Some(o), true) => o.sub(a, b),
        (None, false) => arith::add(a, f, b, f, f),
        (None, true) => arith::sub(a, f, b, f, f),
    }
}

/// [`scaled`] at a site of fixed `frac`: prepared when `p` is given.
#[inline(always)]
fn scaled_at(p: Option<&Requant>, v: i128, frac: i32, out: &QFormat) -> (i128, Status) {
    match p {
        Some(r) => r.apply(v),
        None => scaled(v, frac, out),
    }
}

/// A positive scale factor m·2^(e − p) with m a shade_pert word in [½, 1) (p its fraction
/// bits), and a sign; m = 0 is zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mant {
    pub m: i128,
    pub e: i32,
    pub neg: bool,
}

/// A light as words: a unit vector towards it (normal words) or its position relative to
/// the eye (shade_pos words).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LightConst {
    Directional([i128; 3]),
    Point([i128; 3]),
}

/// The shader's frame constants.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShadeConst {
    /// World normal nⱼ = Σᵢ k[j][i]·Gᵢ (normal words; K scaled by a power of two).
    k: [[i128; 4]; 3],
    /// 1/w = 2^eg · Σᵢ g[i]·Uᵢ (normal words).
    g: [i128; 4],
    eg: i32,
    /// Pixel ray per unit eye depth: r₀ + sx·r_x + sy·r_y (shade_pos words).
    r0: [i128; 3],
    rx: [i128; 3],
    ry: [i128; 3],
    lights: Vec<LightConst>,
}

impl ShadeConst {
    /// Whether a hit's eye depth is needed (a point light).
    pub fn needs_depth(&self) -> bool {
        self.lights
            .iter()
            .any(|l| matches!(l, LightConst::Point(_)))
    }
}

/// An object's shading constants.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjShade {
    /// Root-local quadrics, base first (coeff words).
    q: Vec<FxQuadric>,
    /// 3fᵢ per perturbation.
    amp: Vec<Mant>,
    amb: [i128; 3],
    /// Per light: colour∘light·diffuse and light·specular (colour words).
    kd: Vec<[i128; 3]>,
    ks: Vec<[i128; 3]>,
    /// shininess (spec_log word).
    shininess: i128,
    specular: bool,
}

/// Where a hit is: pixel, half-step depth z2 on a grid of `depth_bits`, the root's
/// `levels`, and its eye depth (depth word; used only for point lights).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hit {
    pub x: u32,
    pub y: u32,
    pub z2: u64,
    pub depth_bits: u32,
    pub levels: u32,
    pub depth: i128,
}

fn bitlen(v: i128) -> i32 {
    (128 - v.unsigned_abs().leading_zeros()) as i32
}

/// The root node's local-to-screen map H (p = H·U).
fn root_map(levels: u32) -> (DMat4, DVec3) {
    let half = (1u64 << levels) as f64 / 2.0;
    let c = DVec3::new(half, half, 0.5);
    let h = DMat4::from_cols(
        DVec4::new(half, 0.0, 0.0, 0.0),
        DVec4::new(0.0, half, 0.0, 0.0),
        DVec4::new(0.0, 0.0, 0.5, 0.0),
        c.extend(1.0),
    );
    (h, c)
}

/// Scales `v` by a power of two 2^(−e) so its largest magnitude is in [½, 1), returns e.
fn block_exp(v: &[f64]) -> i32 {
    let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if max > 0.0 && max.is_finite() {
        max.log2().floor() as i32 + 1
    } else {
        0
    }
}

/// Setup (host): the frame constants.
pub fn frame_const<S: EventSink>(
    scene: &Scene,
    levels: u32,
    u: &Units,
    sink: &mut S,
) -> ShadeConst {
    let cam = &scene.camera;
    let (h, _) = root_map(levels);
    let km = h.inverse() * cam.c;
    let kf: Vec<f64> = (0..3).flat_map(|j| km.col(j).to_array()).collect();
    let ek = block_exp(&kf);
    let sk = 2f64.powi(-ek);
    let mut k = [[0; 4]; 3];
    for j in 0..3 {
        for i in 0..4 {
            k[j][i] = quant(&u.normal, kf[4 * j + i] * sk, sink);
        }
    }
    let g = cam.w_row();
    let gl: Vec<f64> = (0..4).map(|i| h.col(i).dot(g)).collect();
    let eg = block_exp(&gl);
    let sg = 2f64.powi(-eg);
    let gq = [0, 1, 2, 3].map(|i| quant(&u.normal, gl[i] * sg, sink));
    let (r0, rx, ry) = super::texture::ray_terms(cam);
    let qp = |v: DVec3, sink: &mut S| v.to_array().map(|c| quant(&u.shade_pos, c, sink));
    let lights = scene
        .lights
        .iter()
        .map(|l| match *l {
            Light::Directional { to_light, .. } => LightConst::Directional(
                to_light
                    .normalize_or_zero()
                    .to_array()
                    .map(|c| quant(&u.normal, c, sink)),
            ),
            Light::Point { position, .. } => LightConst::Point(qp(position - cam.eye, sink)),
        })
        .collect();
    ShadeConst {
        k,
        g: gq,
        eg,
        r0: qp(r0, sink),
        rx: qp(rx, sink),
        ry: qp(ry, sink),
        lights,
    }
}

/// A positive f64 as a mantissa word and exponent (host setup).
fn mant_of_f64<S: EventSink>(x: f64, u: &Units, sink: &mut S) -> Mant {
    let neg = x < 0.0;
    let a = x.abs();
    if a == 0.0 || !a.is_finite() {
        return Mant { m: 0, e: 0, neg };
    }
    let e = a.log2().floor() as i32 + 1;
    let m = quant(&u.shade_pert, a * 2f64.powi(-e), sink);
    normalised(m, e, neg, u)
}

/// Brings a mantissa that rounded up to 1.0 back into [½, 1).
fn normalised(m: i128, e: i32, neg: bool, u: &Units) -> Mant {
    let p = u.shade_pert.fmt.frac_bits as u32;
    if m >= 1i128 << p {
        Mant {
            m: m >> 1,
            e: e + 1,
            neg,
        }
    } else {
        Mant { m, e, neg }
    }
}

/// Setup (host): an object's shading constants.
pub fn object_const<S: EventSink>(
    scene: &Scene,
    o: &Object,
    so: &ScreenObject,
    levels: u32,
    u: &Units,
    sink: &mut S,
) -> ObjShade {
    let half = (1u64 << levels) as f64 / 2.0;
    let c = DVec3::new(half, half, 0.5);
    // The same words setup sends the evaluator: not counted twice.
    let q = so
        .quadrics
        .iter()
        .map(|m| ev::quantise(&LocalQuadric::from_screen(m, c, c), u, &mut NoCount))
        .collect();
    let amp = so
        .amplitudes
        .iter()
        .map(|&a| mant_of_f64(3.0 * a, u, sink))
        .collect();
    let col = |v: DVec3, sink: &mut S| accumulator::colour(v.to_array(), u, sink);
    let (mut kd, mut ks) = (Vec::new(), Vec::new());
    let (amb, shininess, specular) = match o.material {
        Material::Opaque {
            color,
            ambient,
            diffuse,
            specular,
            shininess,
        } => {
            for l in &scene.lights {
                let lc = match *l {
                    Light::Directional { color, .. } | Light::Point { color, .. } => color,
                };
                kd.push(col(color * lc * diffuse, sink));
                ks.push(col(lc * specular, sink));
            }
            (
                col(color * ambient, sink),
                quant(&u.spec_log, shininess, sink),
                specular > 0.0,
            )
        }
        Material::Translucent { .. } => ([0; 3], 0, false),
    };
    ObjShade {
        q,
        amp,
        amb,
        kd,
        ks,
        shininess,
        specular,
    }
}

/// A positive raw word of fraction `frac` as a mantissa and exponent.
fn mant_of_raw<S: EventSink>(raw: i128, frac: i32, u: &Units, sink: &mut S) -> Mant {
    if raw <= 0 {
        return Mant {
            m: 0,
            e: 0,
            neg: false,
        };
    }
    let b = bitlen(raw);
    let m = counted(&u.shade_pert, scaled(raw, b, &u.shade_pert.fmt), sink);
    normalised(m, b - frac, false, u)
}

/// The product of two mantissas, renormalised.
fn mant_mul<S: EventSink>(a: Mant, b: Mant, u: &Units, sink: &mut S) -> Mant {
    let p = u.shade_pert.fmt.frac_bits as i32;
    let neg = a.neg != b.neg;
    if a.m == 0 || b.m == 0 {
        return Mant { m: 0, e: 0, neg };
    }
    let prod = a.m * b.m;
    let shift = if prod < 1i128 << (2 * p - 1) { 1 } else { 0 };
    let m = counted(
        &u.shade_pert,
        scaled(prod, 2 * p - shift, &u.shade_pert.fmt),
        sink,
    );
    normalised(m, a.e + b.e - shift, neg, u)
}

/// The local gradient (A·u + b/2, b·u/2 + c) of `q` at U and q(U), rounded once each into
/// the grad word; `uu` are U's first three entries at `fu` fraction bits.
fn gradient<S: EventSink>(
    q: &FxQuadric,
    uu: [i128; 3],
    fu: i32,
    prep: bool,
    u: &Units,
    cn: &mut Counts,
    sink: &mut S,
) -> ([i128; 4], i128) {
    // The coefficient words widened: the products below are exact on i128.
    let a = q.a.map(i128::from);
    let (qb, qc) = (q.b.map(i128::from), q.c as i128);
    let rows = [[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]];
    let cf = u.coeff.fmt.frac_bits as i32;
    let gf = u.grad.fmt;
    // Exact: A·u at cf + fu fraction bits.
    let au = rows.map(|r| r[0] * uu[0] + r[1] * uu[1] + r[2] * uu[2]);
    let bu = qb[0] * uu[0] + qb[1] * uu[1] + qb[2] * uu[2];
    // The four gradient roundings share one binary point: prepared once (`prep`).
    let r = prep.then(|| super::scaled_op(cf + fu + 1, &gf));
    let mut g = [0; 4];
    for k in 0..3 {
        // A·u + b/2 at cf + fu + 1.
        let v = 2 * au[k] + (qb[k] << fu);
        g[k] = cn
            .grad
            .count(scaled_at(r.as_ref(), v, cf + fu + 1, &gf), sink);
    }
    // b·u/2 + c at cf + fu + 1.
    let v = bu + (qc << (fu + 1));
    g[3] = cn
        .grad
        .count(scaled_at(r.as_ref(), v, cf + fu + 1, &gf), sink);
    // uᵀAu + b·u + c at cf + 2fu.
    let uau = au[0] * uu[0] + au[1] * uu[1] + au[2] * uu[2];
    let val = uau + (bu << fu) + (qc << (2 * fu));
    let qv = cn.grad.count(scaled(val, cf + 2 * fu, &gf), sink);
    (g, qv)
}

/// v·w of two normal-word vectors, exact then rounded once into the normal word.
fn dot<S: EventSink>(
    a: [i128; 3],
    b: [i128; 3],
    o: Option<&ShadeOps>,
    u: &Units,
    cn: &mut Counts,
    sink: &mut S,
) -> i128 {
    let nf = u.normal.fmt;
    let s = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    cn.normal.count(
        scaled_at(o.map(|o| &o.dot), s, 2 * nf.frac_bits as i32, &nf),
        sink,
    )
}

/// A vector (any raw words of one format) normalised: a leading-zero shift puts its largest
/// entry in [½, 1) of the normal word, then v·(1/√(v·v)). None for the zero vector.
fn normalise<S: EventSink>(
    v: [i128; 3],
    o: Option<&ShadeOps>,
    u: &Units,
    cn: &mut Counts,
    sink: &mut S,
) -> Option<[i128; 3]> {
    let b = v.iter().map(|&c| bitlen(c)).max().unwrap_or(0);
    if b == 0 {
        return None;
    }
    let nf = u.normal.fmt;
    // The leading-zero shift, prepared once for the three entries.
    let w = match o {
        Some(_) => {
            let r = super::scaled_op(b, &nf);
            v.map(|c| cn.normal.count(r.apply(c), sink))
        }
        None => v.map(|c| cn.normal.count(scaled(c, b, &nf), sink)),
    };
    let nn = dot(w, w, o, u, cn, sink);
    let (r, st) = u.rsqrt_unit.eval_raw(nn);
    u.rsqrt.count(r, st, sink);
    sink.lut(u.rsqrt.id, nn, r);
    let rf = u.rsqrt.fmt;
    let m = o.map(|o| &o.rsqrt_mul);
    Some(w.map(|c| cn.normal.count(mul_at(m, c, &nf, r, &rf, &nf), sink)))
}

/// The pixel ray's direction per unit eye depth (shade_pos words).
fn ray<S: EventSink>(
    sc: &ShadeConst,
    x: u32,
    y: u32,
    o: Option<&ShadeOps>,
    u: &Units,
    cn: &mut Counts,
    sink: &mut S,
) -> [i128; 3] {
    let f = u.shade_pos.fmt;
    let half = QFormat::signed(40, 1);
    let (sx, sy) = (2 * x as i128 + 1, 2 * y as i128 + 1);
    let (pm, pa) = (o.map(|o| &o.ray_mul), o.map(|o| &o.ray_add));
    let mut r = [0; 3];
    for k in 0..3 {
        let a = cn
            .shade_pos
            .count(mul_at(pm, sx, &half, sc.rx[k], &f, &f), sink);
        let b = cn
            .shade_pos
            .count(mul_at(pm, sy, &half, sc.ry[k], &f, &f), sink);
        let s = cn.shade_pos.count(add_at(pa, sc.r0[k], a, &f, false), sink);
        r[k] = cn.shade_pos.count(add_at(pa, s, b, &f, false), sink);
    }
    r
}

/// The outward world normal at the hit, unnormalised (grad words), or None when the
/// gradient vanishes.
fn world_normal<S: EventSink>(
    sc: &ShadeConst,
    ob: &ObjShade,
    h: &Hit,
    o: Option<&ShadeOps>,
    u: &Units,
    cn: &mut Counts,
    sink: &mut S,
) -> [i128; 3] {
    // U at fu fraction bits: u_x = (2x + 1 − 2^L)/2^L, u_z = (z2 − 2^Z)/2^Z, both exact.
    let (l, zb) = (h.levels as i32, h.depth_bits as i32);
    let fu = l.max(zb);
    let side = 1i128 << l;
    let uu = [
        (2 * h.x as i128 + 1 - side) << (fu - l),
        (2 * h.y as i128 + 1 - side) << (fu - l),
        (h.z2 as i128 - (1i128 << zb)) << (fu - zb),
    ];
    let gfmt = u.grad.fmt;
    let gfr = gfmt.frac_bits as i32;
    let (g0, _) = gradient(&ob.q[0], uu, fu, o.is_some(), u, cn, sink);
    let mut gsum = g0;
    if !ob.amp.is_empty() {
        // Factors: w⁻⁴·2^(−e₀) for the base, 3fᵢ·qᵢ²·2^(−3eᵢ) per perturbation inside its
        // quadric; each term G·m·2^(e − E), E the largest exponent.
        let nf = u.normal.fmt.frac_bits as i32;
        let sraw = sc.g[0] * uu[0] + sc.g[1] * uu[1] + sc.g[2] * uu[2] + (sc.g[3] << fu);
        let s = cn.grad.count(scaled(sraw, nf + fu, &gfmt), sink);
        let ms = mant_of_raw(s.max(1), gfr, u, sink);
        let s2 = mant_mul(ms, ms, u, sink);
        let mut base = mant_mul(s2, s2, u, sink);
        base.e += 4 * sc.eg - ob.q[0].exp;
        let mut terms: [([i128; 4], Mant); vv_scene::MAX_PERTURBATIONS + 1] = [(
            [0; 4],
            Mant {
                m: 0,
                e: 0,
                neg: false,
            },
        );
            vv_scene::MAX_PERTURBATIONS + 1];
        terms[0] = (g0, base);
        let mut n = 1;
        for (i, &a) in ob.amp.iter().enumerate() {
            let qi = &ob.q[i + 1];
            let (gi, qv) = gradient(qi, uu, fu, o.is_some(), u, cn, sink);
            if qv <= 0 || a.m == 0 {
                continue;
            }
            let mq = mant_of_raw(qv, gfr, u, sink);
            let mut t = mant_mul(a, mant_mul(mq, mq, u, sink), u, sink);
            t.e -= 3 * qi.exp;
            terms[n] = (gi, t);
            n += 1;
        }
        let e_max = terms[..n]
            .iter()
            .filter(|t| t.1.m != 0)
            .map(|t| t.1.e)
            .max()
            .unwrap_or(0);
        let p = u.shade_pert.fmt.frac_bits as i32;
        gsum = [0; 4];
        for (g, f) in &terms[..n] {
            if f.m == 0 {
                continue;
            }
            for k in 0..4 {
                let v = cn
                    .grad
                    .count(scaled(g[k] * f.m, p + (e_max - f.e), &gfmt), sink);
                let v = if f.neg { -v } else { v };
                let pa = o.map(|o| &o.grad_add);
                gsum[k] = cn.grad.count(add_at(pa, gsum[k], v, &gfmt, false), sink);
            }
        }
    }
    // n = −Kᵀ·G (outward: F ≥ 0 inside).
    let nf = u.normal.fmt.frac_bits as i32;
    sc.k.map(|row| {
        let s: i128 = (0..4).map(|i| row[i] * gsum[i]).sum();
        cn.grad
            .count(scaled_at(o.map(|o| &o.world), -s, nf + gfr, &gfmt), sink)
    })
}

/// Shaded colour (colour words) of an opaque hit.
pub fn shade<S: EventSink>(
    sc: &ShadeConst,
    ob: &ObjShade,
    h: Hit,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    shade_with(sc, ob, h, u.ops.shade.as_ref(), u, sink)
}

/// [`shade`] on the prepared operations `o`, or on the `arith` calls when None.
fn shade_with<S: EventSink>(
    sc: &ShadeConst,
    ob: &ObjShade,
    h: Hit,
    o: Option<&ShadeOps>,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    let mut counts = Counts {
        normal: Batch::new(&u.normal),
        shade_pos: Batch::new(&u.shade_pos),
        grad: Batch::new(&u.grad),
        colour: Batch::new(&u.colour),
    };
    let c = shade_in(sc, ob, h, o, u, &mut counts, sink);
    counts.normal.done(sink);
    counts.shade_pos.done(sink);
    counts.grad.done(sink);
    counts.colour.done(sink);
    c
}

/// [`shade_with`], the shader's words counted in `cn`.
#[inline(always)]
fn shade_in<S: EventSink>(
    sc: &ShadeConst,
    ob: &ObjShade,
    h: Hit,
    o: Option<&ShadeOps>,
    u: &Units,
    cn: &mut Counts,
    sink: &mut S,
) -> [i128; 3] {
    let nf = u.normal.fmt;
    let cf = u.colour.fmt;
    let one = 1i128 << nf.frac_bits;
    let dir = ray(sc, h.x, h.y, o, u, cn, sink);
    let v = normalise(dir.map(|c| -c), o, u, cn, sink).unwrap_or([0, 0, one]);
    let wn = world_normal(sc, ob, &h, o, u, cn, sink);
    let n = normalise(wn, o, u, cn, sink).unwrap_or(v);
    let n = if dot(n, v, o, u, cn, sink) < 0 {
        n.map(|c| -c)
    } else {
        n
    };
    let mut c = ob.amb;
    let (cm, ca) = (o.map(|o| &o.colour_mul), o.map(|o| &o.colour_add));
    let add = |c: &mut [i128; 3], k: [i128; 3], t: i128, cn: &mut Counts, sink: &mut S| {
        for j in 0..3 {
            let p = cn.colour.count(mul_at(cm, k[j], &cf, t, &nf, &cf), sink);
            c[j] = cn.colour.count(add_at(ca, c[j], p, &cf, false), sink);
        }
    };
    let pf = u.shade_pos.fmt;
    for (li, light) in sc.lights.iter().enumerate() {
        let l = match *light {
            LightConst::Directional(l) => l,
            LightConst::Point(rel) => {
                let mut to = [0; 3];
                for k in 0..3 {
                    let dd = cn.shade_pos.count(
                        mul_at(
                            o.map(|o| &o.light_mul),
                            h.depth,
                            &u.depth.fmt,
                            dir[k],
                            &pf,
                            &pf,
                        ),
                        sink,
                    );
                    let ps = o.map(|o| &o.light_sub);
                    to[k] = cn.shade_pos.count(add_at(ps, rel[k], dd, &pf, true), sink);
                }
                match normalise(to, o, u, cn, sink) {
                    Some(l) => l,
                    None => continue,
                }
            }
        };
        let ndl = dot(n, l, o, u, cn, sink);
        if ndl <= 0 {
            continue;
        }
        add(&mut c, ob.kd[li], ndl, cn, sink);
        if !ob.specular {
            continue;
        }
        // r = 2(n·l)n − l, exact then rounded once per component.
        let fr = nf.frac_bits as i32;
        let r = [0, 1, 2].map(|k| {
            let v = 2 * ndl * n[k] - (l[k] << fr);
            cn.normal
                .count(scaled_at(o.map(|o| &o.reflect), v, 2 * fr, &nf), sink)
        });
        let rv = dot(r, v, o, u, cn, sink).clamp(0, one);
        if rv <= 0 {
            continue;
        }
        let sl = u.spec_log.fmt;
        let (lg, st) = u.spec_log2_unit.eval_raw(rv);
        u.spec_log.count(lg, st, sink);
        sink.lut(u.spec_log.id, rv, lg);
        let a = counted(
            &u.spec_log,
            mul_at(o.map(|o| &o.spec_mul), lg, &sl, ob.shininess, &sl, &sl),
            sink,
        );
        let (sp, st) = u.spec_exp2_unit.eval_raw(a);
        cn.normal.count((sp, st), sink);
        sink.lut(u.normal.id, a, sp);
        add(&mut c, ob.ks[li], sp.min(one), cn, sink);
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::ArchConfig;
    use vv_fixed::DatapathRegistry;

    fn scene(name: &str, size: u32) -> Scene {
        let path = format!(
            "{}/../../configs/scenes/{name}.ron",
            env!("CARGO_MANIFEST_DIR")
        );
        let src = std::fs::read_to_string(path).unwrap();
        Scene::parse(&src, name, std::path::Path::new(""), Some((size, size))).unwrap()
    }

    /// A registry that gets every word one by one (not a tallying sink).
    struct OneByOne<'a>(&'a mut DatapathRegistry);

    impl EventSink for OneByOne<'_> {
        fn record(&mut self, dp: vv_fixed::DpId, raw: i128, st: Status, mode: vv_fixed::Overflow) {
            self.0.record(dp, raw, st, mode);
        }
    }

    /// The prepared shader ([`ShadeOps`], its words batched per datapath) gives the `arith`
    /// shader's colour and leaves the same registry as that shader recording each word, on every shipped arch and on narrow shader words that round every way
    /// and saturate or wrap, for hits all over the screen and at any depth (quadrics with a
    /// point light and specular highlights, free forms with perturbation terms).
    #[test]
    fn prepared_shader_is_the_arith_shader() {
        use vv_fixed::{Overflow, Rounding};
        let mut archs = crate::datapath::accumulator::tests::kernel_archs();
        for (r, o) in [
            (Rounding::HalfUp, Overflow::Saturate),
            (Rounding::HalfEven, Overflow::Wrap),
            (Rounding::Truncate, Overflow::Wrap),
        ] {
            let mut a = ArchConfig::narrow();
            let d = &mut a.datapath;
            let f = |t, fr| QFormat::signed(t, fr).with_rounding(r).with_overflow(o);
            (d.normal, d.shade_pos, d.grad) = (f(12, 10), f(12, 6), f(20, 8));
            d.colour = QFormat::unsigned(8, 6).with_rounding(r).with_overflow(o);
            archs.push(a);
        }
        let scenes = [scene("quadrics", 32), scene("freeform", 32)];
        let (mut overflows, mut shaded) = (0, 0);
        for arch in &archs {
            let (mut ra, mut rb) = (DatapathRegistry::new(), DatapathRegistry::new());
            let fast = Units::new(&arch.datapath, &mut ra).unwrap();
            let mut slow = Units::new(&arch.datapath, &mut rb).unwrap();
            assert!(fast.ops.shade.is_some());
            slow.ops.shade = None;
            for s in &scenes {
                let objects = vv_ref::screen::screen_objects(s);
                let levels = vv_ref::screen::levels(32, 32);
                let sa = frame_const(s, levels, &fast, &mut ra);
                let sb = frame_const(s, levels, &slow, &mut rb);
                assert_eq!(sa, sb);
                for (id, o) in s.objects.iter().enumerate() {
                    let oa = object_const(s, o, &objects[id], levels, &fast, &mut ra);
                    let ob = object_const(s, o, &objects[id], levels, &slow, &mut rb);
                    for i in 0..300u64 {
                        let mut z = (i * 31 + id as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                        z = (z ^ (z >> 29)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                        let bits = 4 + (z % 13) as u32;
                        let dmax = fast.depth.fmt.max_raw();
                        let h = Hit {
                            x: (z >> 8) as u32 % 32,
                            y: (z >> 16) as u32 % 32,
                            z2: (z >> 24) % (2u64 << bits),
                            depth_bits: bits,
                            levels,
                            depth: ((z >> 40) as i128 * 977) % (dmax + 1),
                        };
                        let a = shade(&sa, &oa, h, &fast, &mut ra);
                        // The arith shader, each word recorded as it comes (not batched).
                        let b = shade(&sb, &ob, h, &slow, &mut OneByOne(&mut rb));
                        assert_eq!(a, b, "{h:?}");
                        shaded += 1;
                    }
                }
            }
            assert_eq!(ra, rb);
            overflows += ra
                .iter()
                .filter(|(n, _, _)| ["normal", "colour", "shade_pos", "grad"].contains(n))
                .map(|(_, _, c)| c.overflows)
                .sum::<u64>();
        }
        assert!(shaded > 0 && overflows > 0, "{shaded} {overflows}");
    }

    /// At points on the surfaces of quadrics and free forms, the fixed shader's normal and
    /// Phong colour agree with the scene's f64 ∇F and Phong to within a few colour ulps at
    /// baseline, and the narrow arch is further off.
    #[test]
    fn fixed_phong_matches_float_phong() {
        let mut worst = [0.0f64; 2];
        for name in ["sphere", "quadrics", "freeform"] {
            let s = scene(name, 64);
            let cam = &s.camera;
            let objects = vv_ref::screen::screen_objects(&s);
            let levels = vv_ref::screen::levels(cam.width, cam.height);
            let bits = 12u32;
            for (k, arch) in [ArchConfig::baseline(), ArchConfig::narrow()]
                .iter()
                .enumerate()
            {
                let mut reg = DatapathRegistry::new();
                let u = Units::new(&arch.datapath, &mut reg).unwrap();
                let sc = frame_const(&s, levels, &u, &mut reg);
                for (id, o) in s.objects.iter().enumerate() {
                    if !o.material.is_opaque() {
                        continue;
                    }
                    let ob = object_const(&s, o, &objects[id], levels, &u, &mut reg);
                    let mut hits = 0;
                    for y in (0..64).step_by(3) {
                        for x in (0..64).step_by(3) {
                            // The first depth step where F ≥ 0 along the pixel ray.
                            let (sx, sy) = (x as f64 + 0.5, y as f64 + 0.5);
                            let Some(z2) = (0..(2u64 << bits)).step_by(2).find(|&z2| {
                                let sz = z2 as f64 / (2u64 << bits) as f64;
                                let p = cam.screen_to_world(DVec3::new(sx, sy, sz));
                                o.form.eval(p) >= 0.0
                            }) else {
                                continue;
                            };
                            let sz = z2 as f64 / (2u64 << bits) as f64;
                            let p = cam.screen_to_world(DVec3::new(sx, sy, sz));
                            let Some(nw) = o.form.normal(p) else { continue };
                            let want = s.shade(&o.material, p, nw);
                            let d = quant(&u.depth, cam.depth_of_sz(sz), &mut reg);
                            let h = Hit {
                                x,
                                y,
                                z2,
                                depth_bits: bits,
                                levels,
                                depth: d,
                            };
                            let got = shade(&sc, &ob, h, &u, &mut reg);
                            for c in 0..3 {
                                let e = (u.colour.fmt.to_f64(got[c]) - want[c]).abs();
                                worst[k] = worst[k].max(e);
                            }
                            hits += 1;
                        }
                    }
                    assert!(hits > 0 || id > 0, "{name}: no hits on object {id}");
                }
            }
        }
        eprintln!(
            "shading error: baseline {:e}, narrow {:e}",
            worst[0], worst[1]
        );
        assert!(
            worst[0] < 2.0 / 255.0,
            "baseline shading error {}",
            worst[0]
        );
        assert!(
            worst[1] > worst[0],
            "narrow {} vs baseline {}",
            worst[1],
            worst[0]
        );
    }
}
