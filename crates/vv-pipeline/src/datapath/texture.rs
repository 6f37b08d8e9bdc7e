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
use vv_fixed::kern::{Round, Words};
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
    /// eye, r₀, r_x, r_y as `i64` words for [`Pos64`] (None when a word does not fit one).
    pub words64: Option<[[i64; 3]; 4]>,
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
    let mut ts = TexSetup {
        eye: q(m.transform_point3(cam.eye), sink),
        r0: q(m.transform_vector3(r0), sink),
        rx: q(m.transform_vector3(rx), sink),
        ry: q(m.transform_vector3(ry), sink),
        lod_offset: quant(&u.log2, bias - tex.texel_world.log2(), sink),
        words64: None,
    };
    ts.words64 = words64(&ts);
    ts
}

/// [`TexSetup::words64`] of `ts`.
pub fn words64(ts: &TexSetup) -> Option<[[i64; 3]; 4]> {
    let mut w = [[0; 3]; 4];
    for (o, v) in w.iter_mut().zip([ts.eye, ts.r0, ts.rx, ts.ry]) {
        for k in 0..3 {
            o[k] = i64::try_from(v[k]).ok()?;
        }
    }
    Some(w)
}

/// Address generation's operations on `i64` words, prepared from the texpos, depth and
/// texcoord formats (`Ops::pos_half`, `Ops::pos_add`, `Ops::pos_depth`, `Ops::coord`) when
/// each rounds by a right shift into a format whose words fit an `i64`: what those
/// operations return on the same operands (the products are checked; one that leaves an
/// `i64` makes the position run again on the prepared operations). The words are tallied in
/// registers and handed over once per address (for a sink that keeps only tallies).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pos64 {
    half: Round,
    add: Round,
    depth: Round,
    coord: Round,
    /// 1 in texpos words, for (t + 1)/2.
    one: i64,
}

impl Pos64 {
    pub fn new(texpos: &QFormat, depth: &QFormat, texcoord: &QFormat) -> Option<Pos64> {
        let f = texpos.frac_bits as i32;
        // Words of at most 62 bits: a sum of two, and t + 1, stay inside an `i64`.
        ((0..=60).contains(&f) && texpos.total_bits <= 62).then_some(())?;
        Some(Pos64 {
            half: Round::mul(&QFormat::signed(40, 1), texpos, texpos)?,
            add: Round::add(texpos, texpos, texpos)?,
            depth: Round::mul(depth, texpos, texpos)?,
            // As `Ops::coord` (`scaled_op` of texpos fraction bits + 1).
            coord: Round::new(f + 1, texcoord)?,
            one: 1i64 << f,
        })
    }

    /// [`position`]'s eighteen texpos words, tallied in `n`; None when a product leaves an
    /// `i64` (nothing is counted then).
    #[inline(always)]
    fn position(
        &self,
        w: &[[i64; 3]; 4],
        x: u32,
        y: u32,
        d: i64,
        n: &mut Words,
    ) -> Option<[i64; 3]> {
        let (sx, sy) = (2 * x as i64 + 1, 2 * y as i64 + 1);
        let [eye, r0, rx, ry] = w;
        let mut t = [0; 3];
        // A product that leaves an `i64` sets `over` (the sums of two words cannot).
        let mut over = false;
        let mut mul = |a: i64, b: i64| {
            let (p, o) = a.overflowing_mul(b);
            over |= o;
            p
        };
        for k in 0..3 {
            let a = word(&self.half, mul(sx, rx[k]), n);
            let b = word(&self.half, mul(sy, ry[k]), n);
            let r = word(&self.add, r0[k] + a, n);
            let r = word(&self.add, r + b, n);
            let dr = word(&self.depth, mul(d, r), n);
            t[k] = word(&self.add, eye[k] + dr, n);
        }
        (!over).then_some(t)
    }
}

/// One result of a [`Round`] into a tally.
#[inline(always)]
fn word(r: &Round, v: i64, n: &mut Words) -> i64 {
    let (q, st) = r.apply(v);
    n.add(q, st);
    q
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
    if S::TALLIES && tex.parameterization == Parameterization::Layered {
        if let (Some(p), Some(w), Ok(d)) = (&u.ops.pos64, &ts.words64, i64::try_from(dmid)) {
            {
                let mut n = Words::default();
                if let Some(t) = p.position(w, x, y, d, &mut n) {
                    sink.record_tally(u.texpos.id, &n.tally(), u.texpos.fmt.overflow);
                    let mut c = Words::default();
                    // (t + 1)/2: an add and a shift, one rounding into the texcoord word.
                    let uvw = t.map(|t| word(&p.coord, t + p.one, &mut c) as i128);
                    sink.record_tally(u.texcoord.id, &c.tally(), u.texcoord.fmt.overflow);
                    return (uvw, lod(tex, ts, len, u, sink));
                }
            }
        }
    }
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

/// The bilinear and trilinear filter on unsigned texel and weight words (every shipped
/// architecture), on top of [`Lerp64`]'s formats: with every word non-negative, a lerp's
/// sum pa + pb is at least each product, so one compare of the sum checks all three words,
/// the sum is the largest of the three and the smallest non-zero one is a product's; the
/// results are tallied in registers ([`vv_fixed::kern::Words`]) and handed over once per
/// read. Any overflow (rare: a rounding up past the largest texel or weight word) makes the
/// read run again on [`Lerp64`], which counts it, so the words and the counts are always
/// those of the prepared operations (a test compares both on every architecture, filter
/// and an architecture that overflows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FilterU {
    one: i64,
    /// A coordinate's fraction (texcoord fraction bits) → weight, texel × weight → texel.
    split: Round,
    mul: Round,
    tmax: i64,
    wmax: i64,
}

/// Texture coordinates of [`FilterU`]'s bilinear split: at most this many bits, texture
/// axes of fewer than 2^`AXIS_BITS` texels, so that c·n fits an `i64` with room.
const COORD_BITS: u32 = 40;
const AXIS_BITS: u32 = 20;

impl FilterU {
    /// None unless the texel and weight words are unsigned, [`Lerp64`] applies, the weight
    /// has no more fraction bits than the coordinate and the coordinate at most 40 bits.
    pub fn new(texcoord: &QFormat, texel: &QFormat, weight: &QFormat) -> Option<FilterU> {
        Lerp64::new(texel, weight)?;
        let ok = !texel.signed
            && !weight.signed
            && texcoord.total_bits as u32 <= COORD_BITS
            && texel.frac_bits >= 0
            && weight.frac_bits >= 0;
        if !ok {
            return None;
        }
        let tc_fb = texcoord.frac_bits.max(0);
        // As `Ops::split_weight` and `Ops::lerp_mul`; 1 − t and pa + pb keep their binary
        // point (no rounding, the range check only).
        let split = Round::requantise(&QFormat::signed(64, tc_fb), weight)?;
        let mul = Round::mul(texel, weight, texel)?;
        Round::add(weight, weight, weight).filter(|r| r.shift() == 0)?;
        Round::add(texel, texel, texel).filter(|r| r.shift() == 0)?;
        Some(FilterU {
            one: 1i64 << weight.frac_bits,
            split,
            mul,
            tmax: texel.max_raw() as i64,
            wmax: weight.max_raw() as i64,
        })
    }
}

/// Overflow and inexact counts of a stored texel status (bits 2c and 2c + 1 of channel c),
/// as `overflows | inexact << 8`.
const TEXEL_STATUS: [u16; 64] = {
    let mut t = [0u16; 64];
    let mut i = 0;
    while i < 64 {
        let ov = (i & 1) + (i >> 2 & 1) + (i >> 4 & 1);
        let ix = (i >> 1 & 1) + (i >> 3 & 1) + (i >> 5 & 1);
        t[i] = (ov | ix << 8) as u16;
        i += 1;
    }
    t
};

/// [`FilterU`]'s running tallies of one read.
struct AccU {
    weight: Words,
    texel: Words,
    /// Stored texel statuses, summed as `TEXEL_STATUS` gives them.
    status: u64,
    /// A word left its format: the read runs again on [`Lerp64`].
    bad: bool,
}

impl FilterU {
    /// A weight word counted (`ops` and the range; never inexact).
    #[inline(always)]
    fn weight_word(&self, w: i64, acc: &mut AccU) {
        acc.bad |= w as u64 > self.wmax as u64;
        acc.weight.range(w as u64);
    }

    /// A coordinate's fraction into a weight word.
    #[inline(always)]
    fn split_weight(&self, fr: i64, acc: &mut AccU) -> i64 {
        let (t, inexact) = self.split.round_nonneg(fr);
        acc.weight.inexact += inexact as u64;
        self.weight_word(t, acc);
        t
    }

    /// a·s + b·t, s = 1 − t (counted by the caller), as `lerp64` on unsigned words. Out of
    /// line: inlined seven times, the filter's words no longer fit the registers.
    #[inline(never)]
    fn lerp(&self, a: [i64; 3], b: [i64; 3], t: i64, s: i64, acc: &mut AccU) -> [i64; 3] {
        let mut out = [0; 3];
        for k in 0..3 {
            let (pa, ia) = self.mul.round_nonneg(a[k] * s);
            let (pb, ib) = self.mul.round_nonneg(b[k] * t);
            let sum = pa + pb;
            let w = &mut acc.texel;
            w.inexact += ia as u64 + ib as u64;
            acc.bad |= sum > self.tmax;
            w.max = w.max.max(sum as u64);
            w.min_m1 = w
                .min_m1
                .min((pa as u64).wrapping_sub(1))
                .min((pb as u64).wrapping_sub(1));
            w.or |= (pa | pb | sum) as u64;
            out[k] = sum;
        }
        out
    }

    /// A texel word read from the texture memory, with its stored status.
    #[inline(always)]
    fn texel(&self, l: &LevelWords, x: usize, y: usize, z: usize, acc: &mut AccU) -> [i64; 3] {
        let t = l.texels[(z * l.dims[1] + y) * l.dims[0] + x];
        acc.status += TEXEL_STATUS[(t.st & 63) as usize] as u64;
        for w in t.w {
            acc.texel.range(w as u64);
        }
        t.w
    }

    /// One bilinear read on level `lw` (its taps already handed over).
    #[inline(always)]
    fn bilinear(&self, lw: &LevelWords, (taps, z, fr): Taps64, acc: &mut AccU) -> [i64; 3] {
        let tx = self.split_weight(fr[0], acc);
        let ty = self.split_weight(fr[1], acc);
        // 1 − tx serves both lerps of the row: one word, counted twice.
        let (sx, sy) = (self.one - tx, self.one - ty);
        self.weight_word(sx, acc);
        self.weight_word(sy, acc);
        if acc.bad {
            // The weights are words of their format from here on (t, 1 − t ≥ 0, summing to
            // one), so a lerp adds at most an ulp and no product leaves an `i64`.
            return [0; 3];
        }
        let t0 = self.texel(lw, taps[0].0, taps[0].1, z, acc);
        let t1 = self.texel(lw, taps[1].0, taps[1].1, z, acc);
        let t2 = self.texel(lw, taps[2].0, taps[2].1, z, acc);
        let t3 = self.texel(lw, taps[3].0, taps[3].1, z, acc);
        let top = self.lerp(t0, t1, tx, sx, acc);
        let bot = self.lerp(t2, t3, tx, sx, acc);
        self.lerp(top, bot, ty, sy, acc)
    }
}

/// A bilinear read's four (x, y) texels, its layer z and its two fractions (`i64` words).
type Taps64 = ([(usize, usize); 4], usize, [i64; 2]);

/// [`bilinear_taps`] on `i64` words, for coordinates of at most [`COORD_BITS`] bits on axes
/// of fewer than 2^[`AXIS_BITS`] texels (None otherwise).
#[inline(always)]
fn bilinear_taps64(dims: [usize; 3], uvw: [i64; 3], fb: u32) -> Option<Taps64> {
    let [nx, ny, nz] = dims;
    if (nx | ny | nz) >> AXIS_BITS != 0 {
        return None;
    }
    let split = |c: i64, n: usize| {
        let v = c * n as i64 - (1i64 << fb) / 2;
        let cell = v >> fb;
        (cell, v - (cell << fb))
    };
    let wrap = |v: i64, n: usize| {
        let n = n as i64;
        if (0..n).contains(&v) {
            v as usize
        } else if v == -1 {
            (n - 1) as usize
        } else if v == n {
            0
        } else {
            v.rem_euclid(n) as usize
        }
    };
    let (x0, fx) = split(uvw[0], nx);
    let (y0, fy) = split(uvw[1], ny);
    let (xa, xb) = (wrap(x0, nx), wrap(x0 + 1, nx));
    let (ya, yb) = (wrap(y0, ny), wrap(y0 + 1, ny));
    let z = (((uvw[2] * nz as i64) >> fb) as usize).min(nz - 1);
    Some(([(xa, ya), (xb, ya), (xa, yb), (xb, yb)], z, [fx, fy]))
}

/// [`sample`]'s bilinear and trilinear filters on [`FilterU`], for a sink that keeps only
/// tallies. None (and no tap handed over) when the coordinates or the texture are outside
/// its domain; the caller then runs [`filter64`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn filter_u<S: EventSink>(
    f: &FilterU,
    lp: &Lerp64,
    words: &TexelWords,
    uvw: [i128; 3],
    (l0, l1, frac): (usize, Option<usize>, i128),
    u: &Units,
    sink: &mut S,
    tap: &mut impl FnMut(usize, usize, usize, usize),
) -> Option<[i128; 3]> {
    let fb = u.texcoord.fmt.frac_bits.max(0) as u32;
    if uvw.iter().any(|&c| c as u128 >> COORD_BITS != 0) {
        return None;
    }
    let c = uvw.map(|c| c as i64);
    let w0 = &words.levels[l0];
    let p0 = bilinear_taps64(w0.dims, c, fb)?;
    let second = match l1 {
        Some(l1) => {
            let w1 = &words.levels[l1];
            Some((l1, w1, bilinear_taps64(w1.dims, c, fb)?))
        }
        None => None,
    };
    let mut acc = AccU {
        weight: Words::default(),
        texel: Words::default(),
        status: 0,
        bad: false,
    };
    for (x, y) in p0.0 {
        tap(l0, x, y, p0.1);
    }
    let a = f.bilinear(w0, p0, &mut acc);
    // Per bilinear read: 5 weight words (1 − tx twice), 4 texels and 3 lerps of 3 words each.
    let (r, reads) = match second {
        None => (a, 1),
        Some((l1, w1, p1)) => {
            for (x, y) in p1.0 {
                tap(l1, x, y, p1.1);
            }
            let b = f.bilinear(w1, p1, &mut acc);
            let (t, st) = u.ops.lod_weight.apply(frac);
            acc.bad |= st.overflow;
            acc.weight.inexact += st.inexact as u64;
            let t = t as i64;
            f.weight_word(t, &mut acc);
            let s = f.one - t;
            f.weight_word(s, &mut acc);
            acc.weight.ops += 2;
            acc.texel.ops += 9;
            if acc.bad {
                return Some(filter_u_overflowed(
                    lp,
                    words,
                    uvw,
                    (l0, Some(l1), frac),
                    u,
                    sink,
                ));
            }
            (f.lerp(a, b, t, s, &mut acc), 2)
        }
    };
    if acc.bad {
        // Out of line: the prepared operations count the overflow; the taps are handed over.
        return Some(filter_u_overflowed(lp, words, uvw, (l0, l1, frac), u, sink));
    }
    acc.weight.ops += 5 * reads;
    acc.texel.ops += 39 * reads;
    acc.texel.overflows += acc.status & 0xff;
    acc.texel.inexact += acc.status >> 8;
    let (weight, texel) = (acc.weight.tally(), acc.texel.tally());
    sink.record_tally(u.weight.id, &weight, u.weight.fmt.overflow);
    sink.record_tally(u.texel.id, &texel, u.texel.fmt.overflow);
    Some([r[0] as i128, r[1] as i128, r[2] as i128])
}

/// A read on which [`FilterU`] saw a word leave its format, again on [`Lerp64`] (its taps
/// already handed over).
#[cold]
#[inline(never)]
fn filter_u_overflowed<S: EventSink>(
    lp: &Lerp64,
    words: &TexelWords,
    uvw: [i128; 3],
    lv: (usize, Option<usize>, i128),
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    let mut c = Tallies::default();
    let r = filter64(lp, words, uvw, lv, u, &mut c, &mut |_, _, _, _| {});
    sink.record_tally(u.weight.id, &c.weight, u.weight.fmt.overflow);
    sink.record_tally(u.texel.id, &c.texel, u.texel.fmt.overflow);
    r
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
        if let Some(f) = &u.ops.filter_u {
            if let Some(r) = filter_u(f, lp, words, uvw, lv, u, sink, &mut tap) {
                return r;
            }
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
    if S::TALLIES {
        if let Some(r) = u.ops.medium64.and_then(|m| m.run(mc, t, u, sink)) {
            return r;
        }
    }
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

/// The medium's operations on `i64` words, prepared from the texel, opac, extinction and
/// colour formats (`Ops::opac_mean`, `opac_sub`, `medium_sigma`, `medium_colour`) when they are
/// unsigned, round by a right shift and every product of two words fits an `i64`: what those
/// operations return on words of their formats (for a sink that keeps only tallies).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Medium64 {
    mean: Round,
    sub: Round,
    sigma: Round,
    colour: Round,
    one: i64,
    third: i64,
    tmax: i64,
    emax: i64,
    cmax: i64,
}

impl Medium64 {
    pub fn new(
        texel: &QFormat,
        opac: &QFormat,
        e: &QFormat,
        c: &QFormat,
        third: i128,
    ) -> Option<Medium64> {
        use super::accumulator::unsigned_max;
        let (tmax, omax) = (unsigned_max(texel)?, unsigned_max(opac)?);
        let (emax, cmax) = (unsigned_max(e)?, unsigned_max(c)?);
        let bits = |m: i64| 64 - m.leading_zeros();
        let narrow = bits(tmax) + 2 + bits(omax) <= 62
            && bits(emax) + bits(omax) <= 62
            && bits(cmax) + bits(tmax) <= 62
            && (0..=60).contains(&opac.frac_bits);
        narrow.then_some(())?;
        // As `Ops::opac_mean`: the sum of three texels has two more integer bits.
        let sum = QFormat::unsigned(texel.total_bits.saturating_add(2), texel.frac_bits);
        Some(Medium64 {
            mean: Round::mul(&sum, opac, opac)?,
            sub: Round::add(opac, opac, opac)?,
            sigma: Round::mul(e, opac, e)?,
            colour: Round::mul(c, texel, c)?,
            one: 1i64 << opac.frac_bits,
            third: super::accumulator::word64(third, omax)?,
            tmax,
            emax,
            cmax,
        })
    }

    /// [`medium`] of a textured medium on words of the formats; None (nothing counted) when
    /// an input is not.
    #[inline(always)]
    fn run<S: EventSink>(
        &self,
        mc: &MediumConst,
        t: [i128; 3],
        u: &Units,
        sink: &mut S,
    ) -> Option<(i128, [i128; 3])> {
        use super::accumulator::word64;
        let tw = [
            word64(t[0], self.tmax)?,
            word64(t[1], self.tmax)?,
            word64(t[2], self.tmax)?,
        ];
        let density = word64(mc.density, self.emax)?;
        let cw = [
            word64(mc.colour[0], self.cmax)?,
            word64(mc.colour[1], self.cmax)?,
            word64(mc.colour[2], self.cmax)?,
        ];
        let (mean, st) = self.mean.apply((tw[0] + tw[1] + tw[2]) * self.third);
        u.opac.count(mean as i128, st, sink);
        let opac = if mc.inverse {
            let (o, st) = self.sub.apply(self.one - mean);
            u.opac.count(o as i128, st, sink);
            o
        } else {
            mean
        };
        let (sigma, st) = self.sigma.apply(density * opac);
        u.extinction.count(sigma as i128, st, sink);
        // Three words: counted one by one (a tally's hand-over costs more).
        let mut c = [0; 3];
        for k in 0..3 {
            let (w, st) = self.colour.apply(cw[k] * tw[k]);
            u.colour.count(w as i128, st, sink);
            c[k] = w as i128;
        }
        Some((sigma as i128, c))
    }
}

/// The running mix of a segment's media: Σσᵢ (extinction word) and Σσᵢ·colourᵢ (wcolour
/// words).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Mix {
    pub sigma: i128,
    pub wc: [i128; 3],
}

/// The mix's operations on `i64` words, prepared from the extinction, colour, wcolour and
/// sigma_recip formats (`Ops::mix_sigma`, `mix_mul`, `mix_add`, `mix_colour`) when they are
/// unsigned, round by a right shift and every product of two words fits an `i64`: what those
/// operations return on words of their formats. A mix step's six wcolour words are tallied
/// in registers (for a sink that keeps only tallies).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mix64 {
    sig: Round,
    mul: Round,
    add: Round,
    colour: Round,
    emax: i64,
    cmax: i64,
    wmax: i64,
    rmax: i64,
}

impl Mix64 {
    pub fn new(e: &QFormat, c: &QFormat, w: &QFormat, r: &QFormat) -> Option<Mix64> {
        use super::accumulator::unsigned_max;
        let (emax, cmax, wmax) = (unsigned_max(e)?, unsigned_max(c)?, unsigned_max(w)?);
        let rmax = unsigned_max(r)?;
        let bits = |m: i64| 64 - m.leading_zeros();
        let narrow = bits(emax) + bits(cmax) <= 62 && bits(wmax) + bits(rmax) <= 62;
        narrow.then_some(())?;
        Some(Mix64 {
            sig: Round::add(e, e, e)?,
            mul: Round::mul(e, c, w)?,
            add: Round::add(w, w, w)?,
            colour: Round::mul(w, r, c)?,
            emax,
            cmax,
            wmax,
            rmax,
        })
    }

    /// [`mix_add`] on words of the formats; false (nothing counted) when an input is not.
    #[inline(always)]
    fn add_to<S: EventSink>(
        &self,
        mix: &mut Mix,
        sigma: i128,
        c: [i128; 3],
        u: &Units,
        sink: &mut S,
    ) -> bool {
        use super::accumulator::word64;
        let (Some(ms), Some(s)) = (word64(mix.sigma, self.emax), word64(sigma, self.emax)) else {
            return false;
        };
        let (mut cc, mut wc) = ([0; 3], [0; 3]);
        for k in 0..3 {
            let (Some(a), Some(b)) = (word64(c[k], self.cmax), word64(mix.wc[k], self.wmax)) else {
                return false;
            };
            (cc[k], wc[k]) = (a, b);
        }
        let (m, st) = self.sig.apply(ms + s);
        u.extinction.count(m as i128, st, sink);
        mix.sigma = m as i128;
        let mut n = Words::default();
        for k in 0..3 {
            let (p, st) = self.mul.apply(s * cc[k]);
            n.add(p, st);
            let (w, st) = self.add.apply(wc[k] + p);
            n.add(w, st);
            mix.wc[k] = w as i128;
        }
        sink.record_tally(u.wcolour.id, &n.tally(), u.wcolour.fmt.overflow);
        true
    }

    /// The colour words of [`mix_resolve`] (wcolour × 1/Σσ) on words of the formats, tallied;
    /// None (nothing counted) when an input is not.
    #[inline(always)]
    fn colour<S: EventSink>(
        &self,
        wc: &[i128; 3],
        r: i128,
        u: &Units,
        sink: &mut S,
    ) -> Option<[i128; 3]> {
        use super::accumulator::word64;
        let r = word64(r, self.rmax)?;
        let w = [
            word64(wc[0], self.wmax)?,
            word64(wc[1], self.wmax)?,
            word64(wc[2], self.wmax)?,
        ];
        // Three words: counted one by one (a tally's hand-over costs more).
        Some(w.map(|w| {
            let (c, st) = self.colour.apply(w * r);
            u.colour.count(c as i128, st, sink);
            c as i128
        }))
    }
}

/// Adds one medium to the mix.
pub fn mix_add<S: EventSink>(mix: &mut Mix, sigma: i128, c: [i128; 3], u: &Units, sink: &mut S) {
    if S::TALLIES {
        if let Some(m) = &u.ops.mix64 {
            if m.add_to(mix, sigma, c, u, sink) {
                return;
            }
        }
    }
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
    if S::TALLIES {
        if let Some(c) = u.ops.mix64.and_then(|m| m.colour(&mix.wc, r, u, sink)) {
            return Some((s2, c));
        }
    }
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

    /// The unsigned filter ([`FilterU`]) leaves a registry as the `i64` filter does and
    /// returns its texels and taps, at every architecture, for every filter, on coordinates
    /// and LODs over the whole range, and on formats that round every way and overflow (a
    /// rounding up past the largest texel, a weight that saturates or wraps).
    #[test]
    fn unsigned_filter_is_the_i64_filter() {
        use vv_fixed::{Overflow, Rounding};
        let s = scene();
        let mut archs: Vec<_> = ["baseline", "narrow", "wide", "lean", "minimal"]
            .iter()
            .map(|n| {
                let p = format!("{}/../../configs/arch/{n}.ron", env!("CARGO_MANIFEST_DIR"));
                ArchConfig::load(std::path::Path::new(&p)).unwrap()
            })
            .collect();
        for (r, o) in [
            (Rounding::HalfUp, Overflow::Saturate),
            (Rounding::HalfEven, Overflow::Wrap),
            (Rounding::Truncate, Overflow::Saturate),
        ] {
            let mut a = ArchConfig::narrow();
            a.datapath.texel = QFormat::unsigned(6, 6).with_rounding(r).with_overflow(o);
            a.datapath.weight = QFormat::unsigned(2, 1).with_rounding(r).with_overflow(o);
            archs.push(a);
        }
        let mut overflowed = 0;
        for arch in &archs {
            let (mut ra, mut rb) = (DatapathRegistry::new(), DatapathRegistry::new());
            let fast = Units::new(&arch.datapath, &mut ra).unwrap();
            assert!(fast.ops.filter_u.is_some());
            let mut slow = Units::new(&arch.datapath, &mut rb).unwrap();
            slow.ops.filter_u = None;
            for filter in [Filter::Bilinear, Filter::Trilinear] {
                let mut tex = s.textures[0].clone();
                tex.filter = filter;
                let words = texel_words(&tex, &fast);
                let (cf, lf) = (fast.texcoord.fmt, fast.lod.fmt);
                let max_lod = (tex.max_level() as i128) << lf.frac_bits.max(0);
                for i in 0..2000u64 {
                    let h = |k: u64| {
                        let mut z = (i * 5 + k).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                        z = (z ^ (z >> 29)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                        z ^ (z >> 32)
                    };
                    let c = |k| (h(k) as i128).rem_euclid(cf.max_raw() + 1);
                    let uvw = [c(1), c(2), c(3)];
                    let lod = (h(4) as i128).rem_euclid(max_lod + 1);
                    let (mut ta, mut tb) = (Vec::new(), Vec::new());
                    let got = sample_taps(&tex, &words, uvw, lod, &fast, &mut ra, |l, x, y, z| {
                        ta.push((l, x, y, z))
                    });
                    let want = sample_taps(&tex, &words, uvw, lod, &slow, &mut rb, |l, x, y, z| {
                        tb.push((l, x, y, z))
                    });
                    assert_eq!(got, want, "{uvw:?} {lod}");
                    assert_eq!(ta, tb, "{uvw:?} {lod}");
                }
            }
            // A texture at 63/64 everywhere, the largest word of the narrow U6.6 texels (exact
            // in every texel format here): a half-way lerp of two of them rounds up past it
            // (half up), so the read runs again on `Lerp64` and counts it.
            let flat = Texture::new(
                "flat".into(),
                glam::DMat4::IDENTITY,
                Parameterization::Layered,
                Filter::Bilinear,
                vv_scene::texture::Level {
                    dims: [4, 4, 1],
                    texels: vec![[0.984375; 3]; 16],
                },
            );
            let words = texel_words(&flat, &fast);
            let (before_a, before_b) = (ra.clone(), rb.clone());
            let fb = fast.texcoord.fmt.frac_bits as u32;
            // Both fractions ½: u·4 − ½ = 0.5, v·4 − ½ = 1.5.
            let half = [1i128 << (fb - 2), 2 << (fb - 2), 0];
            let got = sample(&flat, &words, half, 0, &fast, &mut ra);
            assert_eq!(got, sample(&flat, &words, half, 0, &slow, &mut rb));
            assert_eq!(ra, rb);
            let c =
                |r: &DatapathRegistry, n: &str| r.counters(r.get(n).unwrap().id).unwrap().overflows;
            overflowed += c(&ra, "texel") - c(&before_a, "texel");
            assert_eq!(
                c(&ra, "texel") - c(&before_a, "texel"),
                c(&rb, "texel") - c(&before_b, "texel")
            );
        }
        // The half-up narrow words overflowed in a lerp, so those reads ran again.
        assert!(overflowed > 0);
    }

    /// Address generation on `i64` words ([`Pos64`]) leaves a registry as the prepared
    /// operations do and returns their coordinates and LOD, at every architecture, for
    /// pixels and depths over their whole words (products that leave an `i64`, positions
    /// that saturate, coordinates that wrap), and with texpos words that round every way.
    #[test]
    fn i64_address_is_the_prepared_address() {
        use vv_fixed::Rounding;
        let s = scene();
        let cam = &s.camera;
        let mut archs: Vec<_> = ["baseline", "narrow", "wide", "lean", "minimal"]
            .iter()
            .map(|n| {
                let p = format!("{}/../../configs/arch/{n}.ron", env!("CARGO_MANIFEST_DIR"));
                ArchConfig::load(std::path::Path::new(&p)).unwrap()
            })
            .collect();
        for r in [Rounding::HalfUp, Rounding::Truncate] {
            let mut a = ArchConfig::baseline();
            a.datapath.texpos = QFormat::signed(30, 18).with_rounding(r);
            a.datapath.depth = QFormat::signed(40, 24).with_rounding(r);
            archs.push(a);
        }
        let mut fell_back = 0;
        for arch in &archs {
            let (mut ra, mut rb) = (DatapathRegistry::new(), DatapathRegistry::new());
            let fast = Units::new(&arch.datapath, &mut ra).unwrap();
            assert!(fast.ops.pos64.is_some());
            let mut slow = Units::new(&arch.datapath, &mut rb).unwrap();
            slow.ops.pos64 = None;
            let tex = &s.textures[0];
            let ts = setup(tex, cam, 0.0, &fast, &mut ra);
            assert_eq!(ts, setup(tex, cam, 0.0, &slow, &mut rb));
            let df = fast.depth.fmt;
            for i in 0..3000u64 {
                let h = |k: u64| {
                    let mut z = (i * 3 + k).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                    z = (z ^ (z >> 31)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                    z ^ (z >> 29)
                };
                let (x, y) = match i % 3 {
                    0 => ((h(1) % 256) as u32, (h(2) % 256) as u32),
                    1 => (h(1) as u32, h(2) as u32),
                    _ => ((h(1) % 70000) as u32, (h(2) % 70000) as u32),
                };
                let span = (df.max_raw() - df.min_raw() + 1) as u128;
                let word = |k| df.min_raw() + (h(k) as u128 % span) as i128;
                let d = match i % 4 {
                    0 => word(3),
                    1 => df.max_raw(),
                    _ => word(3) >> (h(5) % 24),
                };
                let len = word(4).abs() >> (h(6) % 20);
                let mut q = ts;
                if i % 5 == 0 {
                    // A hand-made setup whose words do not fit an `i64` takes the prepared path.
                    q.eye[0] = 1 << 70;
                    q.words64 = words64(&q);
                    assert!(q.words64.is_none());
                }
                let got = address(tex, &q, x, y, d, len, &fast, &mut ra);
                let want = address(tex, &q, x, y, d, len, &slow, &mut rb);
                assert_eq!(got, want, "{x} {y} {d} {len}");
                let pos = |x, y| {
                    let mut n = Words::default();
                    let w = ts.words64.unwrap();
                    fast.ops.pos64.unwrap().position(&w, x, y, d as i64, &mut n)
                };
                fell_back += pos(x, y).is_none() as u32;
            }
            assert_eq!(ra, rb);
        }
        // Some products left an `i64` and ran on the prepared operations.
        assert!(fell_back > 0);
    }

    /// The medium and the mix on `i64` words ([`Medium64`], [`Mix64`]) leave a registry as
    /// the prepared operations do and give their medium, mix and resolved colour, on words of the formats, at the edges, past
    /// them (the prepared operations then run) and on narrow words that overflow every way.
    #[test]
    fn i64_mix_is_the_prepared_mix() {
        use crate::datapath::accumulator::tests::{kernel_archs, pick};
        let mut overflows = 0;
        for arch in kernel_archs() {
            let (mut ra, mut rb) = (DatapathRegistry::new(), DatapathRegistry::new());
            let fast = Units::new(&arch.datapath, &mut ra).unwrap();
            assert!(fast.ops.mix64.is_some() && fast.ops.medium64.is_some());
            let mut slow = Units::new(&arch.datapath, &mut rb).unwrap();
            (slow.ops.mix64, slow.ops.medium64) = (None, None);
            let (ef, cf, wf) = (fast.extinction.fmt, fast.colour.fmt, fast.wcolour.fmt);
            for i in 0..4000u64 {
                let h = |k: u64| {
                    let mut z = (i * 11 + k).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                    z ^ (z >> 31)
                };
                let m = Mix {
                    sigma: pick(&ef, h(1)),
                    wc: [pick(&wf, h(2)), pick(&wf, h(3)), pick(&wf, h(4))],
                };
                let c = [pick(&cf, h(5)), pick(&cf, h(6)), pick(&cf, h(7))];
                let sigma = pick(&ef, h(8));
                let mc = MediumConst {
                    density: pick(&ef, h(9)),
                    colour: [pick(&cf, h(10)), pick(&cf, h(11)), pick(&cf, h(12))],
                    inverse: h(13) % 2 == 0,
                    texture: Some(0),
                };
                let tf = fast.texel.fmt;
                let t = Some([pick(&tf, h(14)), pick(&tf, h(15)), pick(&tf, h(16))]);
                assert_eq!(
                    medium(&mc, t, &fast, &mut ra),
                    medium(&mc, t, &slow, &mut rb)
                );
                let (mut a, mut b) = (m, m);
                mix_add(&mut a, sigma, c, &fast, &mut ra);
                mix_add(&mut b, sigma, c, &slow, &mut rb);
                assert_eq!(a, b, "{m:?} {sigma} {c:?}");
                let (ga, gb) = (
                    mix_resolve(&a, &fast, &mut ra),
                    mix_resolve(&b, &slow, &mut rb),
                );
                assert_eq!(ga, gb, "{a:?}");
            }
            assert_eq!(ra, rb);
            overflows += ra.iter().map(|(_, _, c)| c.overflows).sum::<u64>();
        }
        assert!(overflows > 0);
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
