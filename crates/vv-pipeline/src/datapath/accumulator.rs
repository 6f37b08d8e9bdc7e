//! The opacity accumulator: segment length from screen depths (eq. 4) through the reciprocal
//! unit, segment transparency 2^(−ΔZ·σ₂) through the exp2 unit (σ₂ = σ/ln 2, so no ln
//! anywhere), front-to-back blending C += colour·P·T, T *= 1 − P, and the ε test.
//!
//! Why the segment's own transparency is kept instead of P: T·(1 − P) with P rounded in the
//! opacity word and T in the transparency word would let T creep up by an ulp; multiplying
//! T by the exp2 output (clamped to ≤ 1) can only keep or lower it, so T is monotone by
//! construction, which the early termination relies on.
//!
//! Why the depth map is normalised at setup: the homogeneous eye → screen matrix is defined
//! up to scale (the five-point solver picks one); dividing numerator and denominator of
//! d(sz) = (M_tt·sz − M_zt)/(M_zz − M_tz·sz) by the denominator's largest magnitude changes
//! no depth and puts the reciprocal's input in (0, 1].

use super::{counted, quant, Batch, Units};
use vv_fixed::kern::{Round, Words};
use vv_fixed::lut::FunctionUnit;
use vv_fixed::prep::Mul;
use vv_fixed::{arith, EventSink, QFormat, Status};
use vv_scene::Camera;

/// The linear-fractional depth map of eq. (4) as raw depth words:
/// d(sz) = (tt·sz − zt) / (zz − tz·sz).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DepthMap {
    pub tt: i128,
    pub zt: i128,
    pub zz: i128,
    pub tz: i128,
}

/// Setup (host, f64): the depth map of the camera, normalised and quantised.
pub fn depth_map<S: EventSink>(cam: &Camera, u: &Units, sink: &mut S) -> DepthMap {
    let m = &cam.m;
    let (mzz, mzt, mtz, mtt) = (m.z_axis.z, m.w_axis.z, m.z_axis.w, m.w_axis.w);
    let s = mzz.abs().max((mzz - mtz).abs());
    let s = if s > 0.0 && s.is_finite() { s } else { 1.0 };
    let q = |v: f64, sink: &mut S| quant(&u.depth, v / s, sink);
    DepthMap {
        tt: q(mtt, sink),
        zt: q(mzt, sink),
        zz: q(mzz, sink),
        tz: q(mtz, sink),
    }
}

/// Setup (host, f64): 1 / cos of the pixel ray's angle to the view axis, in the depth format.
pub fn inv_cos<S: EventSink>(cam: &Camera, sx: f64, sy: f64, u: &Units, sink: &mut S) -> i128 {
    quant(&u.depth, 1.0 / cam.ray_cos(sx, sy), sink)
}

/// Eye depth at screen depth sz = z2 / 2^(depth_bits + 1) (z2 counts half grid steps, so the
/// node centre is exact): numerator and denominator by multiply-add, the reciprocal unit,
/// one multiply.
pub fn eye_depth<S: EventSink>(
    map: &DepthMap,
    z2: u64,
    depth_bits: u32,
    u: &Units,
    sink: &mut S,
) -> i128 {
    let mut n = Batch::new(&u.depth);
    let d = eye_depth_in(map, z2, depth_bits, u, &mut n, sink);
    n.done(sink);
    d
}

/// [`eye_depth`], its depth words counted in the batch `n` (of the depth datapath), so that
/// a segment's depth words are counted together (`super::Batch`; inlined, so that the
/// batch stays in registers).
#[inline(always)]
pub(crate) fn eye_depth_in<S: EventSink>(
    map: &DepthMap,
    z2: u64,
    depth_bits: u32,
    u: &Units,
    n: &mut Batch,
    sink: &mut S,
) -> i128 {
    let f = u.depth.fmt;
    let sz = z2 as i128;
    let o = &u.ops;
    // The multiplier prepared for this depth resolution (chosen once, inlined); any other
    // takes the general path.
    let p = o.depth_sz.get(depth_bits as usize);
    #[inline(always)]
    fn mul_sz(p: Option<&Mul>, m: i128, sz: i128, f: &QFormat, bits: u32) -> (i128, Status) {
        match p {
            Some(p) => p.apply(m, sz),
            None => arith::mul(m, f, sz, &super::depth_sz_format(bits), f),
        }
    }
    let a = n.count(mul_sz(p, map.tt, sz, &f, depth_bits), sink);
    let num = n.count(o.depth_sub.sub(a, map.zt), sink);
    let b = n.count(mul_sz(p, map.tz, sz, &f, depth_bits), sink);
    let den = n.count(o.depth_sub.sub(map.zz, b), sink);
    let (r, st) = u.recip_unit.eval_raw(den);
    u.recip.count(r, st, sink);
    sink.lut(u.recip.id, den, r);
    n.count(o.depth_recip.apply(num, r), sink)
}

/// World length of a segment between eye depths `d0` and `d1` along a ray with 1/cos `ic`.
pub fn segment_length<S: EventSink>(d0: i128, d1: i128, ic: i128, u: &Units, sink: &mut S) -> i128 {
    let mut n = Batch::new(&u.depth);
    let l = segment_length_in(d0, d1, ic, u, &mut n, sink);
    n.done(sink);
    l
}

/// [`segment_length`], its depth words counted in the batch `n` (of the depth datapath).
#[inline(always)]
pub(crate) fn segment_length_in<S: EventSink>(
    d0: i128,
    d1: i128,
    ic: i128,
    u: &Units,
    n: &mut Batch,
    sink: &mut S,
) -> i128 {
    let dd = n.count(u.ops.depth_sub.sub(d1, d0), sink);
    let dd = dd.max(0);
    n.count(u.ops.depth_mul.apply(dd, ic), sink)
}

/// σ₂ = σ / ln 2 (sigma word) of an extinction σ per world unit (extinction word): a
/// multiply by the constant 1/ln 2 (a sigma word), no divider.
pub fn sigma2<S: EventSink>(sigma: i128, u: &Units, sink: &mut S) -> i128 {
    counted(&u.sigma, u.ops.sigma2.apply(sigma, u.inv_ln2), sink)
}

/// A segment's transparency 2^(−ΔZ·σ₂) in the transparency format, clamped to ≤ 1.
pub fn segment_transparency<S: EventSink>(
    len: i128,
    sigma2: i128,
    u: &Units,
    sink: &mut S,
) -> i128 {
    let x = counted(&u.exp_arg, u.ops.exp_x.apply(len, sigma2), sink);
    let nx = counted(&u.exp_arg, u.ops.exp_neg.apply(-x.max(0)), sink);
    let (t, st) = u.exp2_unit.eval_raw(nx);
    u.transparency.count(t, st, sink);
    sink.lut(u.transparency.id, nx, t);
    t.min(one(&u.transparency.fmt))
}

fn one(f: &QFormat) -> i128 {
    1i128 << f.frac_bits.max(0)
}

/// One pixel's accumulator state: transparency T and colour C, raw words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pixel {
    pub t: i128,
    pub c: [i128; 3],
}

impl Pixel {
    /// T = 1, C = 0.
    pub fn new(u: &Units) -> Pixel {
        Pixel {
            t: one(&u.transparency.fmt),
            c: [0; 3],
        }
    }
}

/// The word `v` of an unsigned format whose largest word is `max`, as an `i64` (None when `v`
/// is not one: the caller then takes its prepared operations).
#[inline(always)]
pub(crate) fn word64(v: i128, max: i64) -> Option<i64> {
    (v as u128 <= max as u128).then_some(v as i64)
}

/// The largest word of an unsigned format of at most 62 bits (None otherwise).
pub(crate) fn unsigned_max(f: &QFormat) -> Option<i64> {
    (!f.signed && f.total_bits <= 62).then(|| f.max_raw() as i64)
}

/// Front-to-back blending on `i64` words, prepared from the transparency, opacity and colour
/// formats (`Ops::opacity_p`, `opacity_w`, `colour_w`, `colour_add`, `t_mul`) when they are
/// unsigned, round by a right shift and every product of two words fits an `i64`: what those
/// operations return on words of their formats. The six colour words are tallied in
/// registers (for a sink that keeps only tallies).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Blend64 {
    p: Round,
    w: Round,
    cw: Round,
    cadd: Round,
    tm: Round,
    one: i64,
    tmax: i64,
    cmax: i64,
}

impl Blend64 {
    pub fn new(t: &QFormat, op: &QFormat, c: &QFormat) -> Option<Blend64> {
        let (tmax, omax, cmax) = (unsigned_max(t)?, unsigned_max(op)?, unsigned_max(c)?);
        let bits = |m: i64| 64 - m.leading_zeros();
        let narrow = bits(cmax) + bits(omax) <= 62
            && bits(omax) + bits(tmax) <= 62
            && 2 * bits(tmax) <= 62
            && t.frac_bits >= 0
            && t.frac_bits < 62;
        narrow.then_some(())?;
        Some(Blend64 {
            p: Round::add(t, t, op)?,
            w: Round::mul(op, t, op)?,
            cw: Round::mul(c, op, c)?,
            cadd: Round::add(c, c, c)?,
            tm: Round::mul(t, t, t)?,
            one: 1i64 << t.frac_bits,
            tmax,
            cmax,
        })
    }

    /// [`accumulate`] on words of the formats; false (nothing counted) when an input is not.
    #[inline(always)]
    fn run<S: EventSink>(
        &self,
        px: &mut Pixel,
        colour: [i128; 3],
        tseg: i128,
        u: &Units,
        sink: &mut S,
    ) -> bool {
        let (Some(ts), Some(pt)) = (word64(tseg, self.tmax), word64(px.t, self.tmax)) else {
            return false;
        };
        let mut cw = [0; 3];
        let mut pc = [0; 3];
        for k in 0..3 {
            let (Some(a), Some(b)) = (word64(colour[k], self.cmax), word64(px.c[k], self.cmax))
            else {
                return false;
            };
            (cw[k], pc[k]) = (a, b);
        }
        let (p, st) = self.p.apply(self.one - ts);
        u.opacity.count(p as i128, st, sink);
        let (w, st) = self.w.apply(p * pt);
        u.opacity.count(w as i128, st, sink);
        let mut n = Words::default();
        for k in 0..3 {
            let (add, st) = self.cw.apply(cw[k] * w);
            n.add(add, st);
            let (c, st) = self.cadd.apply(pc[k] + add);
            n.add(c, st);
            px.c[k] = c as i128;
        }
        sink.record_tally(u.colour.id, &n.tally(), u.colour.fmt.overflow);
        let (t, st) = self.tm.apply(pt * ts);
        u.transparency.count(t as i128, st, sink);
        px.t = t.min(pt) as i128;
        true
    }
}

/// Front-to-back blending of a segment with transparency `tseg` and colour `colour` (raw
/// colour words): P = 1 − tseg, C += colour·(P·T), T *= tseg.
pub fn accumulate<S: EventSink>(
    px: &mut Pixel,
    colour: [i128; 3],
    tseg: i128,
    u: &Units,
    sink: &mut S,
) {
    if S::TALLIES {
        if let Some(b) = &u.ops.blend64 {
            if b.run(px, colour, tseg, u, sink) {
                return;
            }
        }
    }
    let o = &u.ops;
    let p = counted(
        &u.opacity,
        o.opacity_p.sub(one(&u.transparency.fmt), tseg),
        sink,
    );
    let w = counted(&u.opacity, o.opacity_w.apply(p, px.t), sink);
    for k in 0..3 {
        let add = counted(&u.colour, o.colour_w.apply(colour[k], w), sink);
        px.c[k] = counted(&u.colour, o.colour_add.apply(px.c[k], add), sink);
    }
    let t = counted(&u.transparency, o.t_mul.apply(px.t, tseg), sink);
    px.t = t.min(px.t);
}

/// An opaque hit: C += colour·T, T = 0.
pub fn hit<S: EventSink>(px: &mut Pixel, colour: [i128; 3], u: &Units, sink: &mut S) {
    let o = &u.ops;
    for k in 0..3 {
        let add = counted(&u.colour, o.colour_t.apply(colour[k], px.t), sink);
        px.c[k] = counted(&u.colour, o.colour_add.apply(px.c[k], add), sink);
    }
    px.t = 0;
}

/// ε quantised into the transparency format (validated non-zero by the arch loader).
pub fn epsilon_raw(epsilon: f64, u: &Units) -> i128 {
    u.transparency
        .fmt
        .from_f64(epsilon)
        .map(|(r, _)| r)
        .unwrap_or(1)
}

/// The ε test: is the pixel done?
pub fn below_epsilon(px: &Pixel, eps_raw: i128) -> bool {
    px.t < eps_raw
}

/// The end of a pixel: C + background·T, as linear RGB.
pub fn resolve<S: EventSink>(
    px: &Pixel,
    background: [i128; 3],
    u: &Units,
    sink: &mut S,
) -> [f64; 3] {
    let cf = u.colour.fmt;
    let tf = u.transparency.fmt;
    let mut out = [0.0; 3];
    for k in 0..3 {
        let add = counted(
            &u.colour,
            arith::mul(background[k], &cf, px.t, &tf, &cf),
            sink,
        );
        let c = counted(&u.colour, arith::add(px.c[k], &cf, add, &cf, &cf), sink);
        out[k] = cf.to_f64(c);
    }
    out
}

/// A colour (linear RGB) into the colour format.
pub fn colour<S: EventSink>(c: [f64; 3], u: &Units, sink: &mut S) -> [i128; 3] {
    c.map(|v| quant(&u.colour, v.max(0.0), sink))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::arch::ArchConfig;
    use proptest::prelude::*;
    use vv_fixed::DatapathRegistry;

    /// The architectures the `i64` kernels are checked on: the shipped ones and narrow words
    /// that round every way and saturate or wrap, so that the blend and the mix overflow.
    pub(crate) fn kernel_archs() -> Vec<ArchConfig> {
        use vv_fixed::{Overflow, Rounding};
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
            (Rounding::Truncate, Overflow::Wrap),
        ] {
            let mut a = ArchConfig::narrow();
            let d = &mut a.datapath;
            let f = |t, fr| QFormat::unsigned(t, fr).with_rounding(r).with_overflow(o);
            (d.transparency, d.opacity, d.colour) = (f(6, 5), f(5, 5), f(6, 4));
            (d.extinction, d.wcolour, d.sigma_recip) = (f(7, 3), f(7, 3), f(8, 4));
            archs.push(a);
        }
        archs
    }

    /// A word of `f` most of the time; 0, the largest word, or a value outside it otherwise.
    pub(crate) fn pick(f: &QFormat, h: u64) -> i128 {
        let max = f.max_raw();
        match h % 16 {
            0 => 0,
            1 => max,
            2 => max + 1 + (h >> 8) as i128 % 1000,
            3 => -1 - (h >> 8) as i128 % 1000,
            _ => (h >> 4) as i128 % (max + 1),
        }
    }

    /// Blending on `i64` words ([`Blend64`]) leaves a registry as the prepared operations do
    /// and gives their pixel, on words of the formats, at the edges, past them (the prepared
    /// operations then run) and on narrow words that overflow every way.
    #[test]
    fn i64_blend_is_the_prepared_blend() {
        let mut overflows = 0;
        for arch in kernel_archs() {
            let (mut ra, mut rb) = (DatapathRegistry::new(), DatapathRegistry::new());
            let fast = Units::new(&arch.datapath, &mut ra).unwrap();
            assert!(fast.ops.blend64.is_some());
            let mut slow = Units::new(&arch.datapath, &mut rb).unwrap();
            slow.ops.blend64 = None;
            let (tf, cf) = (fast.transparency.fmt, fast.colour.fmt);
            for i in 0..4000u64 {
                let h = |k: u64| {
                    let mut z = (i * 7 + k).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                    z ^ (z >> 31)
                };
                let px = Pixel {
                    t: pick(&tf, h(1)),
                    c: [pick(&cf, h(2)), pick(&cf, h(3)), pick(&cf, h(4))],
                };
                let colour = [pick(&cf, h(5)), pick(&cf, h(6)), pick(&cf, h(7))];
                let tseg = pick(&tf, h(8));
                let (mut a, mut b) = (px, px);
                accumulate(&mut a, colour, tseg, &fast, &mut ra);
                accumulate(&mut b, colour, tseg, &slow, &mut rb);
                assert_eq!(a, b, "{px:?} {colour:?} {tseg}");
            }
            assert_eq!(ra, rb);
            overflows += ra.iter().map(|(_, _, c)| c.overflows).sum::<u64>();
        }
        assert!(overflows > 0);
    }

    proptest! {
        /// T never increases and stays in [0, 1]; C stays within [0, (1 − T)·max colour]
        /// up to a few ulps per segment, for any segment sequence, at both shipped archs.
        #[test]
        fn accumulation_invariants(segs in prop::collection::vec((0.0f64..20.0, 0.0f64..3.0, 0.0f64..1.0), 1..60),
                                   narrow in any::<bool>()) {
            let arch = if narrow { ArchConfig::narrow() } else { ArchConfig::baseline() };
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            let mut px = Pixel::new(&u);
            let one_t = px.t;
            let cres = u.colour.fmt.resolution();
            for (n, &(sigma, len, g)) in segs.iter().enumerate() {
                let before = px.t;
                let s2 = sigma2(quant(&u.extinction, sigma, &mut reg), &u, &mut reg);
                let l = quant(&u.depth, len, &mut reg);
                let ts = segment_transparency(l, s2, &u, &mut reg);
                prop_assert!((0..=one_t).contains(&ts));
                accumulate(&mut px, colour([g; 3], &u, &mut reg), ts, &u, &mut reg);
                prop_assert!(px.t <= before && px.t >= 0 && px.t <= one_t);
                let t = u.transparency.fmt.to_f64(px.t);
                for k in 0..3 {
                    let c = u.colour.fmt.to_f64(px.c[k]);
                    prop_assert!(c >= 0.0);
                    prop_assert!(c <= (1.0 - t) + 4.0 * (n + 1) as f64 * cres, "C {c} vs 1 − T {}", 1.0 - t);
                }
            }
            let counts = reg.counters(u.colour.id).unwrap();
            prop_assert_eq!(counts.overflows, 0);
        }
    }

    proptest! {
        /// The eye depth's prepared multipliers (one per depth resolution) return what the
        /// general `arith::mul` returns, word and status, on any depth word and screen depth,
        /// at both built-in architectures' depth formats and every depth resolution.
        #[test]
        fn prepared_eye_depth_multiplier_is_arith_mul(m in any::<i64>(), z2 in any::<u32>(),
                                                      shift in 0u32..64, bits in 1u32..=24,
                                                      narrow in any::<bool>()) {
            let arch = if narrow { ArchConfig::narrow() } else { ArchConfig::baseline() };
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            let f = u.depth.fmt;
            let m = i128::from(m >> shift);
            let sz = i128::from(z2 >> (31 - bits.min(31)));
            let want = arith::mul(m, &f, sz, &super::super::depth_sz_format(bits), &f);
            prop_assert_eq!(u.ops.depth_sz[bits as usize].apply(m, sz), want);
        }
    }

    #[test]
    fn depth_and_length_match_the_camera() {
        let src = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/scenes/sphere.ron"
        ))
        .unwrap();
        let scene = vv_scene::Scene::parse(&src, "s", std::path::Path::new(""), None).unwrap();
        let cam = &scene.camera;
        let arch = ArchConfig::baseline();
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&arch.datapath, &mut reg).unwrap();
        let map = depth_map(cam, &u, &mut reg);
        let bits = 12;
        for z2 in [0u64, 1000, 4096, 8191] {
            let sz = z2 as f64 / 8192.0;
            let d = u.depth.fmt.to_f64(eye_depth(&map, z2, bits, &u, &mut reg));
            let want = cam.depth_of_sz(sz);
            assert!((d - want).abs() < 1e-3 * want, "sz {sz}: {d} vs {want}");
        }
        let ic = inv_cos(cam, 10.5, 20.5, &u, &mut reg);
        let d0 = eye_depth(&map, 2000, bits, &u, &mut reg);
        let d1 = eye_depth(&map, 3000, bits, &u, &mut reg);
        let len = u.depth.fmt.to_f64(segment_length(d0, d1, ic, &u, &mut reg));
        let want = cam.segment_length(10.5, 20.5, 2000.0 / 8192.0, 3000.0 / 8192.0);
        assert!((len - want).abs() < 1e-3 * want.max(1.0), "{len} vs {want}");
        assert_eq!(reg.iter().map(|(_, _, c)| c.overflows).sum::<u64>(), 0);
    }
}
