//! The texture / MIP unit: address generation (texture-space position, coordinates and
//! level of detail), texel fetch from the MIP pyramid with texels quantised to the texel
//! format, the bilinear / trilinear filter with quantised weights, and the medium's
//! composition (σ = density·opac(texel), colour∘texel, the density-weighted mix of
//! overlapping media and σ₂ = σ/ln 2), all in the arch file's words.
//!
//! Address generation is fixed point: the texture-space position of a segment's midpoint is
//! t = e + d·(r₀ + sx·r_x + sy·r_y) (texpos words; e, r₀, r_x, r_y are per-texture constants
//! the host computes once per frame, d the midpoint's eye depth word), the layered
//! coordinates are (t + 1)/2 requantised into the texcoord word (whose overflow mode is the
//! addressing mode: `Wrap` repeats the texture like the float model, `Saturate` clamps to the
//! edge), and the LOD is log2(ΔZ) through the log2 unit plus the per-texture constant
//! bias − log2(texel size), clamped to the pyramid and requantised into the lod word. The
//! spherical parameterisation's longitude, polar angle and radius come from the polar
//! converter, a vectoring CORDIC run twice ([`spherical`]).
//!
//! The texel cache of the cycle model is fed by [`sample_taps`]: the filter hands over every
//! texel it reads as it reads it, so the lines the cache fetches are the texels the filter
//! reads, and the cycle model computes no tap a second time.

use super::{counted, quant, Batch, Units};
use glam::DVec3;
use vv_fixed::cordic::Register;
use vv_fixed::lut::FunctionUnit;
use vv_fixed::prep::Requant;
use vv_fixed::{arith, EventSink, QFormat, Status, Tally};
use vv_scene::def::{Filter, Parameterization};
use vv_scene::{Camera, Material, OpacityFrom, Texture};

/// Per-texture constants of address generation (host setup, once per frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TexSetup {
    /// The eye in texture space (texpos words).
    pub eye: [i128; 3],
    /// Texture-space ray direction per unit eye depth: r₀ + sx·r_x + sy·r_y (texpos words).
    pub r0: [i128; 3],
    pub rx: [i128; 3],
    pub ry: [i128; 3],
    /// bias − log2(texel size in world units) (log2 word).
    pub lod_offset: i128,
}

/// The world-space direction of the ray through screen point (sx, sy), scaled so that one
/// unit of it is one unit of eye depth: affine in (sx, sy) for the pinhole camera, returned
/// as (r₀, r_x, r_y).
pub fn ray_terms(cam: &Camera) -> (DVec3, DVec3, DVec3) {
    let at = |sx: f64, sy: f64| {
        let sz = 0.5;
        let p = cam.screen_to_world(DVec3::new(sx, sy, sz));
        (p - cam.eye) / cam.depth_of_sz(sz)
    };
    let r0 = at(0.0, 0.0);
    (r0, at(1.0, 0.0) - r0, at(0.0, 1.0) - r0)
}

/// Setup (host, f64): a texture's address constants, quantised into their words.
pub fn setup<S: EventSink>(
    tex: &Texture,
    cam: &Camera,
    bias: f64,
    u: &Units,
    sink: &mut S,
) -> TexSetup {
    let (r0, rx, ry) = ray_terms(cam);
    let m = &tex.world_to_tex;
    let q = |v: DVec3, sink: &mut S| v.to_array().map(|c| quant(&u.texpos, c, sink));
    TexSetup {
        eye: q(m.transform_point3(cam.eye), sink),
        r0: q(m.transform_vector3(r0), sink),
        rx: q(m.transform_vector3(rx), sink),
        ry: q(m.transform_vector3(ry), sink),
        lod_offset: quant(&u.log2, bias - tex.texel_world.log2(), sink),
    }
}

/// The texture-space position at eye depth `d` (depth word) on the ray through pixel (x, y).
pub fn position<S: EventSink>(
    ts: &TexSetup,
    x: u32,
    y: u32,
    d: i128,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    let o = &u.ops;
    // Pixel centres x + ½ are exact with one fraction bit (`Ops::pos_half`).
    let (sx, sy) = (2 * x as i128 + 1, 2 * y as i128 + 1);
    // Eighteen texpos words, counted together (`super::Batch`).
    let mut n = Batch::new(&u.texpos);
    let mut t = [0; 3];
    for k in 0..3 {
        let a = n.count(o.pos_half.apply(sx, ts.rx[k]), sink);
        let b = n.count(o.pos_half.apply(sy, ts.ry[k]), sink);
        let r = n.count(o.pos_add.apply(ts.r0[k], a), sink);
        let r = n.count(o.pos_add.apply(r, b), sink);
        let dr = n.count(o.pos_depth.apply(d, r), sink);
        t[k] = n.count(o.pos_add.apply(ts.eye[k], dr), sink);
    }
    n.done(sink);
    t
}

/// Texture coordinates (u, v, w) ∈ [0, 1) of texture-space position `t` (texpos words), in
/// the texcoord format.
pub fn coords<S: EventSink>(tex: &Texture, t: [i128; 3], u: &Units, sink: &mut S) -> [i128; 3] {
    let f = u.texpos.fmt;
    match tex.parameterization {
        Parameterization::Layered => {
            let one = 1i128 << f.frac_bits.max(0);
            // (t + 1)/2: an add and a shift, one rounding into the texcoord word.
            t.map(|c| counted(&u.texcoord, u.ops.coord.apply(c + one), sink))
        }
        Parameterization::Spherical => spherical(t, u, sink),
    }
}

/// Spherical coordinates of texture-space position `t` (texpos words) through the polar
/// converter, in the texcoord format: u = θ/2π + ½ (longitude θ = atan2(z, x)), v = φ/π
/// (polar angle φ = acos(y/r) = atan2(ρ, y), ρ = |(x, z)|), w = r, as
/// `vv_scene::Texture::coords` in f64.
///
/// The converter is one vectoring CORDIC ([`vv_fixed::cordic`], sph_vec and sph_angle words,
/// `sph_cordic` iterations) used twice: on (x, z), giving θ and ρ·K; ρ·K times the constant
/// 1/K (a sph_vec word) is ρ; then on (y, ρ), giving φ and r·K, and r·K·(1/K) rounds into
/// texcoord. θ and φ are binary angles (turns): u is θ with its sign bit flipped (+½ turn
/// modulo one); φ lies in [0, ½] turn because ρ ≥ 0, so a residual below 0 (at the pole y > 0)
/// is clamped to 0 and one past ½ (wrapped near −½) to ½; v = 2φ is the same word read with one
/// fraction bit fewer. u, v and w round into texcoord in its rounding and overflow modes (the
/// overflow mode is the addressing mode, as for layered coordinates: `Wrap` wraps v = 1 and
/// w ≥ 1 like the float model). The origin gives (0, 0, 0), as the float model does.
pub fn spherical<S: EventSink>(t: [i128; 3], u: &Units, sink: &mut S) -> [i128; 3] {
    let (f, vf, tc) = (u.texpos.fmt, u.sph_vec.fmt, u.texcoord.fmt);
    let [x, y, z] = t.map(|c| counted(&u.sph_vec, arith::requantise(c, &f, &vf), sink));
    if x == 0 && y == 0 && z == 0 {
        return [0; 3];
    }
    let cordic = &u.sph_cordic_unit;
    let mut obs = |r: Register, raw: i128, st| match r {
        Register::Vector => u.sph_vec.count(raw, st, sink),
        Register::Angle => u.sph_angle.count(raw, st, sink),
    };
    let p1 = cordic.vector(x, z, &mut obs);
    let (rho, st) = arith::mul(p1.magnitude, &vf, u.sph_inv_gain, &vf, &vf);
    obs(Register::Vector, rho, st);
    let p2 = cordic.vector(y, rho, &mut obs);
    let fa = u.sph_angle.fmt.frac_bits as u32;
    let (one, half) = (1i128 << fa, 1i128 << (fa - 1));
    let theta = (p1.angle + half).rem_euclid(one);
    let phi = if p2.angle < -(half / 2) {
        half
    } else {
        p2.angle.max(0)
    };
    let uf = QFormat::unsigned(fa as u8, fa as i8);
    let vf2 = QFormat::unsigned(fa as u8, fa as i8 - 1);
    [
        counted(&u.texcoord, arith::requantise(theta, &uf, &tc), sink),
        counted(&u.texcoord, arith::requantise(phi, &vf2, &tc), sink),
        counted(
            &u.texcoord,
            arith::mul(p2.magnitude, &vf, u.sph_inv_gain, &vf, &tc),
            sink,
        ),
    ]
}

/// Level of detail for a segment of length `len` (depth word): log2(len) through the log2
/// unit, plus the texture's bias − log2(texel), clamped to the pyramid, in the lod format.
pub fn lod<S: EventSink>(tex: &Texture, ts: &TexSetup, len: i128, u: &Units, sink: &mut S) -> i128 {
    if len <= 0 {
        return 0;
    }
    let (lg, st) = u.log2_unit.eval_raw(len);
    u.log2.count(lg, st, sink);
    sink.lut(u.log2.id, len, lg);
    let f = u.log2.fmt;
    let s = counted(&u.log2, u.ops.lod_add.apply(lg, ts.lod_offset), sink);
    let max = (tex.max_level() as i128) << f.frac_bits.max(0);
    counted(&u.lod, u.ops.lod_req.apply(s.clamp(0, max)), sink)
}

/// Coordinates and LOD of one texture read of a segment through pixel (x, y) with midpoint
/// eye depth `dmid` and length `len` (depth words): the address the filter and the texel
/// cache both use.
#[allow(clippy::too_many_arguments)]
pub fn address<S: EventSink>(
    tex: &Texture,
    ts: &TexSetup,
    x: u32,
    y: u32,
    dmid: i128,
    len: i128,
    u: &Units,
    sink: &mut S,
) -> ([i128; 3], i128) {
    let t = position(ts, x, y, dmid, u, sink);
    (coords(tex, t, u, sink), lod(tex, ts, len, u, sink))
}

/// A texture's MIP pyramid as texel words: every texel quantised once into the texel
/// format at setup (the texture memory holds texel words), with the status of each
/// quantisation, which every read of the texel counts on the `texel` datapath as a
/// quantisation at the read would. No float conversion per tap.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TexelWords {
    levels: Vec<LevelWords>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct LevelWords {
    dims: [usize; 3],
    texels: Vec<TexelWord>,
}

/// One texel: its three words (the raw word's low 64 bits: a format has at most 64) and,
/// per channel c, the overflow (bit 2c) and inexact (bit 2c + 1) flags of their
/// quantisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct TexelWord {
    w: [i64; 3],
    st: u8,
}

/// Bytes of one texel of [`TexelWords`] (for the memory estimate).
pub const TEXEL_WORD_BYTES: usize = std::mem::size_of::<TexelWord>();

/// Setup (host, f64): the texel words of `tex`, quantised as [`super::quant`] does (a NaN
/// texel becomes 0 with an overflow).
pub fn texel_words(tex: &Texture, u: &Units) -> TexelWords {
    let f = u.texel.fmt;
    let word = |v: f32| match f.from_f64(v as f64) {
        Ok((r, st)) => (r as i64, st.overflow as u8 | (st.inexact as u8) << 1),
        Err(_) => (0, 1),
    };
    TexelWords {
        levels: tex
            .levels
            .iter()
            .map(|l| LevelWords {
                dims: l.dims,
                texels: l
                    .texels
                    .iter()
                    .map(|t| {
                        let c = t.map(word);
                        TexelWord {
                            w: c.map(|(r, _)| r),
                            st: c[0].1 | c[1].1 << 2 | c[2].1 << 4,
                        }
                    })
                    .collect(),
            })
            .collect(),
    }
}

#[inline]
fn texel<S: EventSink>(
    words: &TexelWords,
    level: usize,
    x: usize,
    y: usize,
    z: usize,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    let l = &words.levels[level];
    let t = l.texels[(z * l.dims[1] + y) * l.dims[0] + x];
    let mut out = [0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let st = t.st >> (2 * c);
        let status = Status {
            overflow: st & 1 != 0,
            inexact: st & 2 != 0,
        };
        *o = if u.texel.fmt.signed {
            t.w[c] as i128
        } else {
            t.w[c] as u64 as i128
        };
        u.texel.count(*o, status, sink);
    }
    out
}

/// a·(1 − t) + b·t in the texel format, t a weight word.
#[inline]
fn lerp<S: EventSink>(a: [i128; 3], b: [i128; 3], t: i128, u: &Units, sink: &mut S) -> [i128; 3] {
    let o = &u.ops;
    let one = 1i128 << u.weight.fmt.frac_bits.max(0);
    let s = counted(&u.weight, o.weight_sub.sub(one, t), sink);
    let mut out = [0; 3];
    for k in 0..3 {
        let pa = counted(&u.texel, o.lerp_mul.apply(a[k], s), sink);
        let pb = counted(&u.texel, o.lerp_mul.apply(b[k], t), sink);
        out[k] = counted(&u.texel, o.lerp_add.apply(pa, pb), sink);
    }
    out
}

/// The filter's operations on `i64` words, prepared once from the texel and weight formats:
/// `Ops::weight_sub`, `Ops::lerp_mul` and `Ops::lerp_add` for formats where every operand is a
/// word of its format (texel words from the texture memory or a lerp, weights requantised into
/// the weight word) and the texel and weight words together have at most 62 bits, so that no
/// product or sum can leave an `i64` and the operations' own 64-bit paths always apply. Each
/// result and status is what the prepared operation returns on the same operands (the same
/// `vv_fixed::prep::Requant` of the exact product or sum); the filter counts the same events
/// in the same order (a test runs both filters on every tap position and compares).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lerp64 {
    one: i64,
    sub: Requant,
    mul: Requant,
    add: Requant,
}

impl Lerp64 {
    /// None when the formats are too wide (or their operations never take the 64-bit path).
    pub fn new(texel: &QFormat, weight: &QFormat) -> Option<Lerp64> {
        let (tf, wf) = (texel.frac_bits as i32, weight.frac_bits as i32);
        // As `prep::Add::new` (one binary point, no alignment) and `prep::Mul::new` prepare them.
        let sub = Requant::new(wf, weight);
        let mul = Requant::new(tf + wf, texel);
        let add = Requant::new(tf, texel);
        let narrow = texel.total_bits as u32 + weight.total_bits as u32 <= 62 && wf <= 60;
        (narrow && sub.is_fast() && mul.is_fast() && add.is_fast()).then(|| Lerp64 {
            one: 1i64 << wf.max(0),
            sub,
            mul,
            add,
        })
    }
}

/// Where the `i64` filter counts its results: straight into the sink ([`Direct`]), or summed
/// in registers and handed to the sink once per read ([`Tallies`], for sinks that only keep
/// counts and ranges: `EventSink::TALLIES`).
trait FilterCount {
    fn texel(&mut self, r: (i128, Status)) -> i64;
    fn weight(&mut self, r: (i128, Status)) -> i64;

    /// The three words of a texel read from the texture memory, with their stored status.
    #[inline(always)]
    fn texel_word(&mut self, t: &TexelWord) {
        for (k, &w) in t.w.iter().enumerate() {
            let st = t.st >> (2 * k);
            let status = Status {
                overflow: st & 1 != 0,
                inexact: st & 2 != 0,
            };
            self.texel((w as i128, status));
        }
    }
}

struct Direct<'a, S> {
    u: &'a Units,
    sink: &'a mut S,
}

impl<S: EventSink> FilterCount for Direct<'_, S> {
    #[inline(always)]
    fn texel(&mut self, r: (i128, Status)) -> i64 {
        counted(&self.u.texel, r, self.sink) as i64
    }

    #[inline(always)]
    fn weight(&mut self, r: (i128, Status)) -> i64 {
        counted(&self.u.weight, r, self.sink) as i64
    }
}

#[derive(Default)]
struct Tallies {
    texel: Tally,
    weight: Tally,
}

impl FilterCount for Tallies {
    #[inline(always)]
    fn texel(&mut self, r: (i128, Status)) -> i64 {
        self.texel.add(r.0 as i64, r.1);
        r.0 as i64
    }

    #[inline(always)]
    fn weight(&mut self, r: (i128, Status)) -> i64 {
        self.weight.add(r.0 as i64, r.1);
        r.0 as i64
    }

    /// The three words at once: their overflow flags are the even status bits, the inexact
    /// ones the odd bits.
    #[inline(always)]
    fn texel_word(&mut self, t: &TexelWord) {
        let st = t.st as u32;
        self.texel.add_words(&t.w, st & 0b01_0101, st & 0b10_1010);
    }
}

/// [`lerp`] on `i64` words.
#[inline(always)]
fn lerp64<C: FilterCount>(l: &Lerp64, a: [i64; 3], b: [i64; 3], t: i64, c: &mut C) -> [i64; 3] {
    let s = c.weight(l.sub.apply_i64(l.one - t));
    let mut out = [0; 3];
    for k in 0..3 {
        let pa = c.texel(l.mul.apply_i64(a[k] * s));
        let pb = c.texel(l.mul.apply_i64(b[k] * t));
        out[k] = c.texel(l.add.apply_i64(pa + pb));
    }
    out
}

/// [`texel`] as `i64` words (the formats of [`Lerp64`] hold every texel word).
#[inline(always)]
fn texel64<C: FilterCount>(l: &LevelWords, x: usize, y: usize, z: usize, c: &mut C) -> [i64; 3] {
    let t = l.texels[(z * l.dims[1] + y) * l.dims[0] + x];
    c.texel_word(&t);
    t.w
}

/// [`bilinear`] on `i64` words.
#[inline(always)]
fn bilinear64<C: FilterCount>(
    l: &Lerp64,
    words: &TexelWords,
    level: usize,
    uvw: [i128; 3],
    u: &Units,
    c: &mut C,
    tap: &mut impl FnMut(usize, usize, usize, usize),
) -> [i64; 3] {
    let fb = u.texcoord.fmt.frac_bits.max(0) as u32;
    let lw = &words.levels[level];
    let (taps, z, fr) = bilinear_taps(lw.dims, uvw, fb);
    for (x, y) in taps {
        tap(level, x, y, z);
    }
    let tx = c.weight(u.ops.split_weight.apply(fr[0]));
    let ty = c.weight(u.ops.split_weight.apply(fr[1]));
    let t0 = texel64(lw, taps[0].0, taps[0].1, z, c);
    let t1 = texel64(lw, taps[1].0, taps[1].1, z, c);
    let t2 = texel64(lw, taps[2].0, taps[2].1, z, c);
    let t3 = texel64(lw, taps[3].0, taps[3].1, z, c);
    let top = lerp64(l, t0, t1, tx, c);
    let bot = lerp64(l, t2, t3, tx, c);
    lerp64(l, top, bot, ty, c)
}

/// [`sample`]'s bilinear and trilinear filters on `i64` words.
#[inline(always)]
fn filter64<C: FilterCount>(
    l: &Lerp64,
    words: &TexelWords,
    uvw: [i128; 3],
    (l0, l1, frac): (usize, Option<usize>, i128),
    u: &Units,
    c: &mut C,
    tap: &mut impl FnMut(usize, usize, usize, usize),
) -> [i128; 3] {
    let a = bilinear64(l, words, l0, uvw, u, c, tap);
    let r = match l1 {
        None => a,
        Some(l1) => {
            let b = bilinear64(l, words, l1, uvw, u, c, tap);
            let t = c.weight(u.ops.lod_weight.apply(frac));
            lerp64(l, a, b, t, c)
        }
    };
    [r[0] as i128, r[1] as i128, r[2] as i128]
}

/// Texel index of coordinate word `c` (fb fraction bits) on an axis of `n` texels (nearest).
fn index(c: i128, n: usize, fb: u32) -> usize {
    (((c * n as i128) >> fb) as usize).min(n - 1)
}

/// The bilinear split of coordinate word `c` on an axis of `n` texels: c·n − ½ is exact in
/// fb fraction bits (an integer multiply and a constant subtract); its integer part is the
/// cell, its fraction the weight before requantisation.
fn split(c: i128, n: usize, fb: u32) -> (i128, i128) {
    let v = c * n as i128 - (1i128 << fb) / 2;
    let cell = v >> fb;
    (cell, v - (cell << fb))
}

/// Cell `v` on an axis of `n` texels, repeated (v mod n): without a division for the cells a
/// coordinate in [0, 1) gives (−1 ..= n), through the remainder otherwise.
#[inline(always)]
fn wrap_cell(v: i128, n: usize) -> usize {
    let n = n as i128;
    if (0..n).contains(&v) {
        v as usize
    } else if v == -1 {
        (n - 1) as usize
    } else if v == n {
        0
    } else {
        v.rem_euclid(n) as usize
    }
}

/// The four (x, y) texels and the layer z of a bilinear read, and the two fractions.
fn bilinear_taps(
    dims: [usize; 3],
    uvw: [i128; 3],
    fb: u32,
) -> ([(usize, usize); 4], usize, [i128; 2]) {
    let [nx, ny, nz] = dims;
    let (x0, fx) = split(uvw[0], nx, fb);
    let (y0, fy) = split(uvw[1], ny, fb);
    let wrap = |v: i128, n: usize| wrap_cell(v, n);
    let (xa, xb) = (wrap(x0, nx), wrap(x0 + 1, nx));
    let (ya, yb) = (wrap(y0, ny), wrap(y0 + 1, ny));
    (
        [(xa, ya), (xb, ya), (xa, yb), (xb, yb)],
        index(uvw[2], nz, fb),
        [fx, fy],
    )
}

fn bilinear<S: EventSink>(
    tex: &Texture,
    words: &TexelWords,
    level: usize,
    uvw: [i128; 3],
    u: &Units,
    sink: &mut S,
    tap: &mut impl FnMut(usize, usize, usize, usize),
) -> [i128; 3] {
    let fb = u.texcoord.fmt.frac_bits.max(0) as u32;
    let (taps, z, fr) = bilinear_taps(tex.levels[level].dims, uvw, fb);
    for (x, y) in taps {
        tap(level, x, y, z);
    }
    let w = |f: i128, sink: &mut S| counted(&u.weight, u.ops.split_weight.apply(f), sink);
    let (tx, ty) = (w(fr[0], sink), w(fr[1], sink));
    let t = taps.map(|(x, y)| texel(words, level, x, y, z, u, sink));
    let top = lerp(t[0], t[1], tx, u, sink);
    let bot = lerp(t[2], t[3], tx, u, sink);
    lerp(top, bot, ty, u, sink)
}

/// The levels a read at `lod_raw` touches: one (nearest, bilinear, or trilinear on an
/// integer LOD) or two with the blend fraction (lod word).
fn levels(tex: &Texture, lod_raw: i128, u: &Units) -> (usize, Option<usize>, i128) {
    let fb = u.lod.fmt.frac_bits.max(0) as u32;
    let max = tex.max_level();
    let int = ((lod_raw >> fb) as usize).min(max);
    let frac = lod_raw & ((1i128 << fb) - 1);
    match tex.filter {
        Filter::Nearest | Filter::Bilinear => {
            // Round to the nearest level.
            let lvl = if fb > 0 && frac >= 1i128 << (fb - 1) {
                (int + 1).min(max)
            } else {
                int
            };
            (lvl, None, 0)
        }
        Filter::Trilinear => {
            let l1 = (int + 1).min(max);
            if frac == 0 || l1 == int {
                (int, None, 0)
            } else {
                (int, Some(l1), frac)
            }
        }
    }
}

/// Filtered texel (texel format) at coordinates `uvw` (texcoord words) and level of detail
/// `lod_raw` (lod word), with the texture's filter; `words` are `tex`'s texel words
/// ([`texel_words`]).
pub fn sample<S: EventSink>(
    tex: &Texture,
    words: &TexelWords,
    uvw: [i128; 3],
    lod_raw: i128,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    sample_taps(tex, words, uvw, lod_raw, u, sink, |_, _, _, _| {})
}

/// [`sample`], also handing every texel it reads to `tap` as (level, x, y, z), in the order
/// the filter reads them (1 nearest, 4 bilinear, 8 trilinear): what the texel cache of the
/// cycle model is asked for, so the lines it fetches are the texels the filter reads and no
/// address is computed twice.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn sample_taps<S: EventSink>(
    tex: &Texture,
    words: &TexelWords,
    uvw: [i128; 3],
    lod_raw: i128,
    u: &Units,
    sink: &mut S,
    mut tap: impl FnMut(usize, usize, usize, usize),
) -> [i128; 3] {
    let fb = u.texcoord.fmt.frac_bits.max(0) as u32;
    let (l0, l1, frac) = levels(tex, lod_raw, u);
    if tex.filter == Filter::Nearest {
        let [nx, ny, nz] = tex.levels[l0].dims;
        let (x, y, z) = (
            index(uvw[0], nx, fb),
            index(uvw[1], ny, fb),
            index(uvw[2], nz, fb),
        );
        tap(l0, x, y, z);
        return texel(words, l0, x, y, z, u, sink);
    }
    if let Some(lp) = &u.ops.lerp64 {
        let lv = (l0, l1, frac);
        if !S::TALLIES {
            return filter64(lp, words, uvw, lv, u, &mut Direct { u, sink }, &mut tap);
        }
        let mut c = Tallies::default();
        let r = filter64(lp, words, uvw, lv, u, &mut c, &mut tap);
        // Copies handed over: the tallies themselves never leave this function, so they
        // stay in registers while the filter runs.
        let (weight, texel) = (c.weight, c.texel);
        sink.record_tally(u.weight.id, &weight, u.weight.fmt.overflow);
        sink.record_tally(u.texel.id, &texel, u.texel.fmt.overflow);
        return r;
    }
    sample_wide(tex, words, uvw, (l0, l1, frac), u, sink, &mut tap)
}

/// [`sample`]'s bilinear and trilinear filters on the prepared operations (any formats).
fn sample_wide<S: EventSink>(
    tex: &Texture,
    words: &TexelWords,
    uvw: [i128; 3],
    (l0, l1, frac): (usize, Option<usize>, i128),
    u: &Units,
    sink: &mut S,
    tap: &mut impl FnMut(usize, usize, usize, usize),
) -> [i128; 3] {
    let a = bilinear(tex, words, l0, uvw, u, sink, tap);
    let Some(l1) = l1 else {
        return a;
    };
    let b = bilinear(tex, words, l1, uvw, u, sink, tap);
    let t = counted(&u.weight, u.ops.lod_weight.apply(frac), sink);
    lerp(a, b, t, u, sink)
}

/// A translucent material's constants as words (host setup): density (extinction word),
/// colour (colour words), where the opacity comes from, and its texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MediumConst {
    pub density: i128,
    pub colour: [i128; 3],
    pub inverse: bool,
    pub texture: Option<usize>,
}

/// Setup (host): a material's medium constants (None for opaque materials).
pub fn medium_const<S: EventSink>(m: &Material, u: &Units, sink: &mut S) -> Option<MediumConst> {
    let Material::Translucent {
        color,
        density,
        texture,
        opacity,
    } = *m
    else {
        return None;
    };
    Some(MediumConst {
        density: quant(&u.extinction, density.max(0.0), sink),
        colour: color.to_array().map(|c| quant(&u.colour, c.max(0.0), sink)),
        inverse: opacity == OpacityFrom::Inverse,
        texture,
    })
}

/// One medium at a point: σ = density·opac (extinction word) and colour (colour words), from
/// the filtered texel (texel words) when textured: opac = (R+G+B)/3 or 1 − that (paper §4).
/// The sum R+G+B is exact (two more integer bits than the texel word); the mean is its
/// product with the constant ⅓ (an opac word).
pub fn medium<S: EventSink>(
    mc: &MediumConst,
    texel: Option<[i128; 3]>,
    u: &Units,
    sink: &mut S,
) -> (i128, [i128; 3]) {
    let Some(t) = texel else {
        return (mc.density, mc.colour);
    };
    let o = &u.ops;
    // The sum has two more integer bits than the texel word (`Ops::opac_mean`).
    let sum = t[0] + t[1] + t[2];
    let mean = counted(&u.opac, o.opac_mean.apply(sum, u.third), sink);
    let opac = if mc.inverse {
        let one = 1i128 << u.opac.fmt.frac_bits.max(0);
        counted(&u.opac, o.opac_sub.sub(one, mean), sink)
    } else {
        mean
    };
    let sigma = counted(&u.extinction, o.medium_sigma.apply(mc.density, opac), sink);
    let mut c = [0; 3];
    for k in 0..3 {
        c[k] = counted(&u.colour, o.medium_colour.apply(mc.colour[k], t[k]), sink);
    }
    (sigma, c)
}

/// The running mix of a segment's media: Σσᵢ (extinction word) and Σσᵢ·colourᵢ (wcolour
/// words).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Mix {
    pub sigma: i128,
    pub wc: [i128; 3],
}

/// Adds one medium to the mix.
pub fn mix_add<S: EventSink>(mix: &mut Mix, sigma: i128, c: [i128; 3], u: &Units, sink: &mut S) {
    let o = &u.ops;
    mix.sigma = counted(&u.extinction, o.mix_sigma.apply(mix.sigma, sigma), sink);
    for k in 0..3 {
        let p = counted(&u.wcolour, o.mix_mul.apply(sigma, c[k]), sink);
        mix.wc[k] = counted(&u.wcolour, o.mix_add.apply(mix.wc[k], p), sink);
    }
}

/// The mix's σ₂ = Σσ/ln 2 (sigma word: a multiply by the constant 1/ln 2) and its
/// density-weighted colour Σσᵢcᵢ·(1/Σσ) (colour words, through the reciprocal unit); None
/// when the media have no density.
pub fn mix_resolve<S: EventSink>(mix: &Mix, u: &Units, sink: &mut S) -> Option<(i128, [i128; 3])> {
    if mix.sigma <= 0 {
        return None;
    }
    let s2 = super::accumulator::sigma2(mix.sigma, u, sink);
    let (r, st) = u.sigma_recip_unit.eval_raw(mix.sigma);
    u.sigma_recip.count(r, st, sink);
    sink.lut(u.sigma_recip.id, mix.sigma, r);
    let mut c = [0; 3];
    for (c, &w) in c.iter_mut().zip(&mix.wc) {
        *c = counted(&u.colour, u.ops.mix_colour.apply(w, r), sink);
    }
    Some((s2, c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::ArchConfig;
    use vv_fixed::DatapathRegistry;
    use vv_scene::Scene;

    fn scene() -> Scene {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/scenes/figure4.ron"
        );
        let src = std::fs::read_to_string(path).unwrap();
        Scene::parse(&src, "figure4", std::path::Path::new(""), Some((16, 16))).unwrap()
    }

    /// The fixed-point address generation and filter agree with the scene's f64 sampler to
    /// within the quantisation of positions, coordinates, LOD, texels and weights, and a
    /// narrower arch is further off.
    #[test]
    fn fixed_sampler_matches_float_sampler() {
        let s = scene();
        let cam = &s.camera;
        let tex = &s.textures[0];
        let mut worst = [0.0f64; 2];
        for (k, arch) in [ArchConfig::baseline(), ArchConfig::narrow()]
            .iter()
            .enumerate()
        {
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            let ts = setup(tex, cam, 0.0, &u, &mut reg);
            let words = texel_words(tex, &u);
            for i in 0..200u32 {
                let (x, y) = ((i * 7) % 16, (i * 3) % 16);
                let depth = 2.0 + 6.0 * (i as f64 / 200.0);
                let d = quant(&u.depth, depth, &mut reg);
                let (r0, rx, ry) = ray_terms(cam);
                let p = cam.eye + (r0 + rx * (x as f64 + 0.5) + ry * (y as f64 + 0.5)) * depth;
                for extent in [0.01, 0.1, 0.5] {
                    let want = tex.sample(p, tex.lod(extent, 0.0));
                    let len = quant(&u.depth, extent, &mut reg);
                    let (uvw, l) = address(tex, &ts, x, y, d, len, &u, &mut reg);
                    // The cache sees the texels the filter reads: as many as its taps.
                    let mut n = 0;
                    let got = sample_taps(tex, &words, uvw, l, &u, &mut reg, |_, _, _, _| n += 1);
                    assert_eq!(got, sample(tex, &words, uvw, l, &u, &mut reg));
                    assert!(n == 4 || n == 8, "{n} taps");
                    for c in 0..3 {
                        worst[k] = worst[k].max((u.texel.fmt.to_f64(got[c]) - want[c]).abs());
                    }
                }
            }
        }
        assert!(worst[0] < 0.02, "baseline texture error {}", worst[0]);
        assert!(
            worst[1] > worst[0],
            "narrow {} vs baseline {}",
            worst[1],
            worst[0]
        );
    }

    /// Every texel (level, x, y, z) the filter reads at coordinates `uvw` and level of detail
    /// `lod_raw`, in the order the filter reads them, computed apart from the filter: what
    /// [`sample_taps`] must report.
    fn for_each_tap(
        tex: &Texture,
        uvw: [i128; 3],
        lod_raw: i128,
        u: &Units,
        mut f: impl FnMut(usize, usize, usize, usize),
    ) {
        let fb = u.texcoord.fmt.frac_bits.max(0) as u32;
        let (l0, l1, _) = levels(tex, lod_raw, u);
        for lv in std::iter::once(l0).chain(l1) {
            let dims = tex.levels[lv].dims;
            if tex.filter == Filter::Nearest {
                let [nx, ny, nz] = dims;
                f(
                    lv,
                    index(uvw[0], nx, fb),
                    index(uvw[1], ny, fb),
                    index(uvw[2], nz, fb),
                );
            } else {
                let (taps, z, _) = bilinear_taps(dims, uvw, fb);
                for (x, y) in taps {
                    f(lv, x, y, z);
                }
            }
        }
    }

    /// The repeated cell without a division is the remainder, on and around every axis.
    #[test]
    fn wrapped_cells_are_the_remainder() {
        for n in [1usize, 2, 3, 7, 64] {
            for v in -3 * n as i128 - 2..=3 * n as i128 + 2 {
                assert_eq!(wrap_cell(v, n), v.rem_euclid(n as i128) as usize, "{v} {n}");
            }
            for v in [i128::MIN, i128::MAX, -(1 << 70), 1 << 70] {
                assert_eq!(wrap_cell(v, n), v.rem_euclid(n as i128) as usize, "{v} {n}");
            }
        }
    }

    /// Every event of a run, in order.
    #[derive(Default)]
    struct Events(Vec<(u32, i128, bool, bool)>);

    impl EventSink for Events {
        fn record(&mut self, dp: vv_fixed::DpId, raw: i128, st: Status, _: vv_fixed::Overflow) {
            self.0.push((dp.0, raw, st.overflow, st.inexact));
        }
    }

    /// The `i64` filter ([`Lerp64`]) gives the prepared operations' texels and the same events
    /// in the same order, at every architecture, for every filter, on coordinates and LODs
    /// over the whole range (the wrap at the edges and the blend between two levels included),
    /// and with texel and weight formats that saturate and round every way; both report the
    /// taps an address computation apart from the filter finds, in the same order.
    #[test]
    fn i64_filter_is_the_prepared_filter() {
        let s = scene();
        let mut archs: Vec<_> = ["baseline", "narrow", "wide", "lean", "minimal"]
            .iter()
            .map(|n| {
                let p = format!("{}/../../configs/arch/{n}.ron", env!("CARGO_MANIFEST_DIR"));
                ArchConfig::load(std::path::Path::new(&p)).unwrap()
            })
            .collect();
        let mut odd = ArchConfig::narrow();
        odd.datapath.texel = QFormat::signed(6, 5).with_rounding(vv_fixed::Rounding::HalfUp);
        odd.datapath.weight = QFormat::unsigned(3, 3).with_overflow(vv_fixed::Overflow::Wrap);
        archs.push(odd);
        let mut cases = 0;
        for arch in &archs {
            let (mut ra, mut rb) = (DatapathRegistry::new(), DatapathRegistry::new());
            let fast = Units::new(&arch.datapath, &mut ra).unwrap();
            assert!(fast.ops.lerp64.is_some());
            let mut slow = Units::new(&arch.datapath, &mut rb).unwrap();
            slow.ops.lerp64 = None;
            for filter in [Filter::Nearest, Filter::Bilinear, Filter::Trilinear] {
                let mut tex = s.textures[0].clone();
                tex.filter = filter;
                let words = texel_words(&tex, &fast);
                let (cf, lf) = (fast.texcoord.fmt, fast.lod.fmt);
                let max_lod = (tex.max_level() as i128) << lf.frac_bits.max(0);
                for i in 0..3000u64 {
                    let h = |k: u64| {
                        let mut z = (i * 7 + k).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                        z ^ (z >> 31)
                    };
                    let c = |k| (h(k) as i128).rem_euclid(cf.max_raw() + 1);
                    let uvw = [c(1), c(2), c(3)];
                    let lod = (h(4) as i128).rem_euclid(max_lod + 1);
                    let (mut a, mut b) = (Events::default(), Events::default());
                    let (mut ta, mut tb, mut tr) = (Vec::new(), Vec::new(), Vec::new());
                    let got = sample_taps(&tex, &words, uvw, lod, &fast, &mut a, |l, x, y, z| {
                        ta.push((l, x, y, z))
                    });
                    let want = sample_taps(&tex, &words, uvw, lod, &slow, &mut b, |l, x, y, z| {
                        tb.push((l, x, y, z))
                    });
                    assert_eq!(got, want, "{uvw:?} {lod}");
                    assert_eq!(a.0, b.0, "{uvw:?} {lod}");
                    // Both filters report the texels they read, in their order.
                    for_each_tap(&tex, uvw, lod, &fast, |l, x, y, z| tr.push((l, x, y, z)));
                    assert_eq!(ta, tr, "{uvw:?} {lod}");
                    assert_eq!(tb, tr, "{uvw:?} {lod}");
                    // A registry takes the tallies of the 64-bit filter.
                    assert_eq!(sample(&tex, &words, uvw, lod, &fast, &mut ra), want);
                    sample(&tex, &words, uvw, lod, &slow, &mut rb);
                    cases += 1;
                }
            }
            assert_eq!(ra, rb);
            assert!(ra.counters(fast.texel.id).unwrap().ops > 0);
        }
        assert_eq!(cases, 6 * 3 * 3000);
    }

    /// Largest rounding error of a rounding into `f`, in value units.
    fn rounding_err(f: &QFormat) -> f64 {
        match f.rounding {
            vv_fixed::Rounding::Truncate => f.resolution(),
            _ => f.resolution() / 2.0,
        }
    }

    /// Circular distance of two coordinates in [0, 1).
    fn circ(a: f64, b: f64) -> f64 {
        ((a - b + 0.5).rem_euclid(1.0) - 0.5).abs()
    }

    /// The spherical coordinates' error bound at texture-space point `p` (docs/FIXED_POINT.md,
    /// "Spherical parameterisation"): the CORDIC's bounds of both vectorings, the input's
    /// requantisation into sph_vec, the 1/K constant and the roundings into sph_vec and
    /// texcoord.
    fn spherical_bound(p: DVec3, u: &Units) -> [f64; 3] {
        let c = &u.sph_cordic_unit;
        let vf = u.sph_vec.fmt;
        let q = if vf.frac_bits >= u.texpos.fmt.frac_bits {
            0.0
        } else {
            rounding_err(&vf)
        };
        let k = c.gain();
        let inv = vf.to_f64(u.sph_inv_gain);
        let dinv = (inv - 1.0 / k).abs();
        let tc = rounding_err(&u.texcoord.fmt);
        let asin = |e: f64, len: f64| (e / len).min(1.0).asin() / std::f64::consts::TAU;
        let rho = p.x.hypot(p.z);
        let r = p.length();
        let bu = c.angle_bound(rho) + asin(std::f64::consts::SQRT_2 * q, rho) + tc;
        let mb1 = c.magnitude_bound(rho) + k * std::f64::consts::SQRT_2 * q;
        let drho = mb1 * inv + k * rho * dinv + rounding_err(&vf) + q;
        let bv = 2.0 * (c.angle_bound((r - drho).max(0.0)) + asin(drho, r)) + tc;
        let mb2 = c.magnitude_bound(r + drho);
        let bw = mb2 * inv + k * drho * inv + k * r * dinv + tc;
        [bu, bv, bw]
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(400))]

        /// The polar converter's (u, v, w) against the scene's f64 spherical parameterisation
        /// of the same fixed-point texture-space position, within the composed bound, at the
        /// baseline and the narrow architecture.
        #[test]
        fn spherical_coords_within_bound(
            xs in -1.0f64..1.0, ys in -1.0f64..1.0, zs in -1.0f64..1.0,
            scale in -6i32..2, narrow in proptest::bool::ANY,
        ) {
            let arch = if narrow { ArchConfig::narrow() } else { ArchConfig::baseline() };
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            let s = 2f64.powi(scale);
            let t = [xs * s, ys * s, zs * s].map(|c| quant(&u.texpos, c, &mut reg));
            let p = DVec3::from(t.map(|c| u.texpos.fmt.to_f64(c)));
            let tex = Texture::new(
                "t".into(),
                glam::DMat4::IDENTITY,
                Parameterization::Spherical,
                Filter::Nearest,
                vv_scene::texture::Level { dims: [1, 1, 1], texels: vec![[0.0; 3]] },
            );
            let want = tex.coords(p);
            let got = spherical(t, &u, &mut reg);
            let b = spherical_bound(p, &u);
            let sat = reg.get("sph_vec").and_then(|d| reg.counters(d.id)).unwrap().overflows;
            proptest::prop_assume!(sat == 0);
            for k in 0..3 {
                let g = u.texcoord.fmt.to_f64(got[k]);
                let e = circ(g, want[k]);
                proptest::prop_assert!(e <= b[k], "{k}: {g} vs {} (err {e:e} > {:e}) at {p}", want[k], b[k]);
            }
        }
    }

    /// The pole, the origin and the seams: exact where the float model is.
    #[test]
    fn spherical_coords_at_the_poles_and_seams() {
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&ArchConfig::baseline().datapath, &mut reg).unwrap();
        let tc = u.texcoord.fmt;
        let at = |p: [f64; 3], reg: &mut DatapathRegistry| {
            let t = p.map(|c| quant(&u.texpos, c, reg));
            spherical(t, &u, reg).map(|c| tc.to_f64(c))
        };
        assert_eq!(at([0.0; 3], &mut reg), [0.0; 3]);
        // North pole: u = ½ (atan2(0, 0) = 0), v = 0, w = r.
        let n = at([0.0, 0.5, 0.0], &mut reg);
        assert_eq!(n[0], 0.5);
        assert!(n[1] < 1e-4 && (n[2] - 0.5).abs() < 1e-4, "{n:?}");
        // South pole: v = 1 wraps to 0, as in the float model.
        let s = at([0.0, -0.5, 0.0], &mut reg);
        assert!(circ(s[1], 0.0) < 1e-4, "{s:?}");
        // On the equator along +x: u = ½, v = ½; along −x: u = 0 (1 wrapped).
        let e = at([0.75, 0.0, 0.0], &mut reg);
        assert!(
            (e[0] - 0.5).abs() < 1e-4 && (e[1] - 0.5).abs() < 1e-4,
            "{e:?}"
        );
        let w = at([-0.75, 0.0, 0.0], &mut reg);
        assert!(circ(w[0], 0.0) < 1e-4, "{w:?}");
        // Every register write was counted on the converter's words.
        for name in ["sph_vec", "sph_angle"] {
            let d = reg.get(name).unwrap();
            assert!(reg.range(d.id).unwrap().magnitude_bits() > 0, "{name}");
            assert_eq!(reg.counters(d.id).unwrap().overflows, 0, "{name}");
        }
    }

    /// The ray terms reproduce the camera: eye + d·r(sx, sy) is the point at eye depth d.
    #[test]
    fn ray_terms_match_the_camera() {
        let s = scene();
        let cam = &s.camera;
        let (r0, rx, ry) = ray_terms(cam);
        for (sx, sy, sz) in [(0.5, 0.5, 0.1), (15.5, 3.5, 0.7), (8.0, 8.0, 0.99)] {
            let want = cam.screen_to_world(DVec3::new(sx, sy, sz));
            let got = cam.eye + (r0 + rx * sx + ry * sy) * cam.depth_of_sz(sz);
            assert!(
                (want - got).length() < 1e-9 * want.length().max(1.0),
                "{want} {got}"
            );
        }
    }

    /// The medium's words: σ = density·mean, the colour product, and the density-weighted
    /// mix of two media within a few ulps of the f64 composition.
    #[test]
    fn medium_composition_matches_f64() {
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&ArchConfig::baseline().datapath, &mut reg).unwrap();
        let m1 = Material::Translucent {
            color: DVec3::new(1.0, 0.5, 0.25),
            density: 1.6,
            texture: Some(0),
            opacity: OpacityFrom::Proportional,
        };
        let m2 = Material::Translucent {
            color: DVec3::new(0.2, 0.9, 0.4),
            density: 0.7,
            texture: None,
            opacity: OpacityFrom::Proportional,
        };
        let t = [0.8, 0.3, 0.55];
        let (s1, c1) = m1.medium_of_texel(Some(t));
        let (s2, c2) = m2.medium_of_texel(None);
        let want_s = (s1 + s2) / std::f64::consts::LN_2;
        let want_c = (c1 * s1 + c2 * s2) / (s1 + s2);
        let k1 = medium_const(&m1, &u, &mut reg).unwrap();
        let k2 = medium_const(&m2, &u, &mut reg).unwrap();
        let tw = t.map(|v| quant(&u.texel, v, &mut reg));
        let mut mix = Mix::default();
        let (a, ca) = medium(&k1, Some(tw), &u, &mut reg);
        mix_add(&mut mix, a, ca, &u, &mut reg);
        let (b, cb) = medium(&k2, None, &u, &mut reg);
        mix_add(&mut mix, b, cb, &u, &mut reg);
        let (sw, cw) = mix_resolve(&mix, &u, &mut reg).unwrap();
        let gs = u.sigma.fmt.to_f64(sw);
        assert!((gs - want_s).abs() < 2e-3 * want_s, "{gs} vs {want_s}");
        for k in 0..3 {
            let g = u.colour.fmt.to_f64(cw[k]);
            assert!((g - want_c[k]).abs() < 2e-3, "{k}: {g} vs {}", want_c[k]);
        }
        assert_eq!(mix_resolve(&Mix::default(), &u, &mut reg), None);
        assert_eq!(reg.iter().map(|(_, _, c)| c.overflows).sum::<u64>(), 0);
    }
}
