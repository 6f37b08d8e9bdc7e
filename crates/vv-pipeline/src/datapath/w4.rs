//! The evaluator's w unit: the range of w⁴ over a node and the perturbation factors fᵢ·w⁴,
//! in fixed point.
//!
//! In screen space a free form is q₀ + Σ fᵢ·w⁴·max(qᵢ, 0)³ with w = 1/g(p) and g, the last
//! row of C⁻¹, affine in the screen point p. Over a node g(p) ranges over [g_c − s, g_c + s]
//! (g_c at the box centre, s = Σ|gₖ|·hₖ), so w⁴ ranges over [1/g_max⁴, 1/g_min⁴].
//!
//! * **The w row** (`w_row` word, host setup once per frame): g in the root's local
//!   coordinates, G = (gₓ·2^(L−1), g_y·2^(L−1), g_z/2, g at the root centre), so that
//!   g = G₃ + Σ Gₖ·uₖ with u ∈ [−1, 1]³; quantised with one block exponent (the largest |Gₖ|
//!   just under 1) in the word's rounding mode. Each rounded entry is off by less than one
//!   ulp and |uₖ| ≤ 1, so the number of inexact entries bounds |g_fixed − g_true| in ulps
//!   anywhere in the root: the unit widens [g_min, g_max] by it (`WRow::err`).
//! * **g over the node** (no word: exact). The node's centre and half extents in root-local
//!   coordinates are exact integers at max(L, Z) fraction bits (`LocalBox`); G·u_c and
//!   Σ|Gₖ|·hₖ are integer products summed in an adder tree wide enough never to round
//!   (docs/FIXED_POINT.md, "Widths that are exact").
//! * **w⁴** (`w4` word): g_min's mantissa by a leading-zero count, rounded down (so that
//!   w = 1/g rounds up), a p-bit divider 2^(2p−1)/m rounded up, and two squarings rounded up;
//!   g_max the other way. Every rounding is outward, so [lo, hi] contains w⁴ over the node.
//!   g_min ≤ 0 (a node reaching the eye plane) leaves w⁴ unbounded above.
//! * **fᵢ·w⁴** (`pert_factor` word): |fᵢ| is a pair of mantissas rounded down and up (host
//!   setup), multiplied by the matching end of the w⁴ range and renormalised by a
//!   leading-zero count, rounded outward; the sign of fᵢ orders the ends.
//!
//! A mantissa m of a word with p fraction bits stands for (m/2^p)·2^e, 2^(p−1) ≤ m < 2^p.
//!
//! Host words: the mantissas have at most 30 bits (`arch.rs`) and their products at most 60,
//! so the unit's mantissa arithmetic runs on 64-bit words; the adder tree of g runs on `i64`
//! when the w row's entries and the box's integers leave it room (`w4_range`), on `i128`
//! otherwise. Both give the exact integers the hardware's wide-enough adders give.

use super::Units;
use glam::DVec4;
use vv_fixed::{EventSink, Status};

/// A positive magnitude in block floating point: (m/2^p)·2^e with 2^(p−1) ≤ m < 2^p, p the
/// fraction bits of its word (at most 30); m = 0 is zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mant {
    pub m: i64,
    pub e: i32,
}

impl Mant {
    pub const ZERO: Mant = Mant { m: 0, e: 0 };
}

/// One end of the range of a perturbation factor fᵢ·w⁴: a `pert_factor` mantissa and a sign,
/// or unbounded (w⁴ over a node that reaches the eye plane).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Factor {
    Finite { mag: Mant, neg: bool },
    Unbounded { neg: bool },
}

impl Factor {
    pub const ZERO: Factor = Factor::Finite {
        mag: Mant::ZERO,
        neg: false,
    };

    #[inline]
    pub fn is_negative(&self) -> bool {
        match *self {
            Factor::Finite { neg, .. } | Factor::Unbounded { neg } => neg,
        }
    }

    #[inline]
    fn negated(self) -> Factor {
        match self {
            Factor::Finite { mag, neg } => Factor::Finite { mag, neg: !neg },
            Factor::Unbounded { neg } => Factor::Unbounded { neg: !neg },
        }
    }
}

/// The range of w⁴ over a node: lo ≤ w⁴ ≤ hi (`hi` None: unbounded), `w4` mantissas.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct W4Range {
    pub lo: Mant,
    pub hi: Option<Mant>,
}

/// The camera's w row in the root's local coordinates: g(u) = (G₃ + Σ Gₖ·uₖ)·2^(exp − f),
/// f the `w_row` word's fraction bits (at most 60, so a raw entry fits an `i64`); `err`
/// bounds |g_fixed − g_true| over the root in ulps; `bits` is the largest bit length of an
/// |entry| (host setup: whether the adder tree fits 64 bits, `w4_range`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WRow {
    pub g: [i64; 4],
    pub exp: i32,
    pub err: i64,
    pub bits: u32,
}

/// Amplitude |fᵢ| rounded down and up (`pert_factor` mantissas) and its sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Amp {
    pub dn: Mant,
    pub up: Mant,
    pub neg: bool,
}

/// A node's box in root-local coordinates, exact: centre `c` and half extents `h` as
/// integers at `frac` fraction bits (frac = max(levels, depth_bits) ≤ 32, so
/// |c|, |h| ≤ 2^frac).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LocalBox {
    pub c: [i64; 3],
    pub h: [i64; 3],
    pub frac: u32,
}

/// The node (x0, y0, size) × [z0, z1) of a root of 2^levels pixels on a depth grid of
/// 2^depth_bits steps, in root-local coordinates: u = (2x − 2^L)/2^L, u_z = (2z − 2^Z)/2^Z.
/// At one pixel wide the node is its pixel-centre ray (no extent in x and y), as in
/// `vv_ref::screen::node_box`.
#[inline]
pub fn local_box(
    x0: u32,
    y0: u32,
    size: u32,
    z0: u64,
    z1: u64,
    levels: u32,
    depth_bits: u32,
) -> LocalBox {
    let frac = levels.max(depth_bits);
    let (sl, sz) = (frac - levels, frac - depth_bits);
    let side = 1i64 << levels;
    let s = size as i64;
    let hxy = if size == 1 { 0 } else { s << sl };
    LocalBox {
        c: [
            (2 * x0 as i64 + s - side) << sl,
            (2 * y0 as i64 + s - side) << sl,
            (z0 as i64 + z1 as i64 - (1i64 << depth_bits)) << sz,
        ],
        h: [hxy, hxy, (z1 as i64 - z0 as i64) << sz],
        frac,
    }
}

/// The box's centre alone (no extent).
pub fn centre_of(b: &LocalBox) -> LocalBox {
    LocalBox { h: [0; 3], ..*b }
}

/// x > 0 (x < 2^64) as m·2^sh with m of `p` bits (2^(p−1) ≤ m < 2^p, 1 ≤ p ≤ 63) by a
/// leading-zero count, rounded up or down; also whether it rounded.
#[inline(always)]
pub(crate) fn mantissa64(x: u64, p: u32, up: bool) -> (u64, i32, bool) {
    let bl = 64 - x.leading_zeros();
    if bl <= p {
        (x << (p - bl), bl as i32 - p as i32, false)
    } else {
        let s = bl - p;
        let mut m = x >> s;
        let inexact = x & ((1u64 << s) - 1) != 0;
        let mut sh = s as i32;
        if up && inexact {
            m += 1;
            if m == 1u64 << p {
                m >>= 1;
                sh += 1;
            }
        }
        (m, sh, inexact)
    }
}

/// [`mantissa64`] of any x > 0 (an adder-tree sum beyond 64 bits takes the i128 code).
#[inline]
pub(crate) fn mantissa(x: i128, p: u32, up: bool) -> (u64, i32, bool) {
    if (x as u128) >> 64 == 0 {
        return mantissa64(x as u64, p, up);
    }
    let bl = 128 - x.unsigned_abs().leading_zeros();
    // bl > 64 ≥ p: the mantissa is a right shift.
    let s = bl - p;
    let mut m = x >> s;
    let inexact = x & ((1i128 << s) - 1) != 0;
    let mut sh = s as i32;
    if up && inexact {
        m += 1;
        if m == 1i128 << p {
            m >>= 1;
            sh += 1;
        }
    }
    (m as u64, sh, inexact)
}

/// a·b (mantissas of pa and pb bits, at most 30 each) as a mantissa of p bits, rounded up
/// or down.
#[inline(always)]
fn mul_dir(a: Mant, pa: u32, b: Mant, pb: u32, p: u32, up: bool) -> (Mant, bool) {
    if a.m == 0 || b.m == 0 {
        return (Mant::ZERO, false);
    }
    // Exact: a.m·b.m < 2^(pa + pb) ≤ 2^60.
    let (m, sh, inexact) = mantissa64(a.m as u64 * b.m as u64, p, up);
    let e = sh + a.e + b.e - pa as i32 - pb as i32 + p as i32;
    (Mant { m: m as i64, e }, inexact)
}

/// A positive f64 as a mantissa of p bits, rounded up or down (host setup).
fn mant_of_f64(x: f64, p: u32, up: bool) -> Mant {
    if x <= 0.0 || x.is_nan() {
        return Mant::ZERO;
    }
    let e = x.log2().floor() as i32 + 1;
    let scaled = x * 2f64.powi(p as i32 - e);
    let mut m = if up { scaled.ceil() } else { scaled.floor() } as i128;
    let mut e = e;
    // log2's rounding may leave the mantissa one bit off its range.
    if m >= 1i128 << p {
        m = (m + i128::from(up)) >> 1;
        e += 1;
    }
    if m < 1i128 << (p - 1) {
        m <<= 1;
        e -= 1;
    }
    Mant { m: m as i64, e }
}

/// Host setup: the camera's w row `g` (`Camera::w_row`) in the local coordinates of a root of
/// 2^levels pixels, quantised into the `w_row` word at the block exponent that puts the
/// largest entry just under 1 (after rounding).
pub fn w_row<S: EventSink>(g: DVec4, levels: u32, u: &Units, sink: &mut S) -> WRow {
    let half = (1u64 << levels) as f64 / 2.0;
    let gl = [
        g.x * half,
        g.y * half,
        g.z * 0.5,
        g.x * half + g.y * half + g.z * 0.5 + g.w,
    ];
    let max = gl.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let fmt = u.w_row.fmt;
    let mut exp = if max > 0.0 && max.is_finite() {
        max.log2().floor() as i32 + 1
    } else {
        0
    };
    // A largest entry that rounds up to 1.0 does not fit: one exponent more.
    let fits = |e: i32| {
        gl.iter().all(|&x| {
            fmt.from_f64(x * 2f64.powi(-e))
                .is_ok_and(|(_, st)| !st.overflow)
        })
    };
    while !fits(exp) && exp < 1100 {
        exp += 1;
    }
    let mut raw = [0i64; 4];
    let mut err = 0;
    for k in 0..4 {
        let x = gl[k] * 2f64.powi(-exp);
        let r = super::quant(&u.w_row, x, sink);
        // A signed word of at most 61 bits (`arch.rs`: frac_bits ≤ 60, no integer bit).
        raw[k] = r as i64;
        if r as f64 * fmt.resolution() != x {
            err += 1;
        }
    }
    let bits = raw
        .iter()
        .map(|v| 64 - v.unsigned_abs().leading_zeros())
        .max()
        .unwrap_or(0);
    WRow {
        g: raw,
        exp,
        err,
        bits,
    }
}

/// Host setup: an amplitude fᵢ as `pert_factor` mantissas rounded down and up.
pub fn amplitude<S: EventSink>(a: f64, u: &Units, sink: &mut S) -> Amp {
    let p = u.pert_factor.fmt.frac_bits as u32;
    let (dn, up) = (
        mant_of_f64(a.abs(), p, false),
        mant_of_f64(a.abs(), p, true),
    );
    let inexact = dn != up;
    for m in [dn, up] {
        u.pert_factor.count(
            m.m as i128,
            Status {
                overflow: false,
                inexact,
            },
            sink,
        );
    }
    Amp {
        dn,
        up,
        neg: a < 0.0,
    }
}

/// Host setup (and tests): the factor range [lo, hi] of two f64 ends (lo ≤ hi, same sign or
/// zero), rounded outward into `pert_factor` mantissas; an infinite end is unbounded.
pub fn factors_of_f64(lo: f64, hi: f64, u: &Units) -> (Factor, Factor) {
    let p = u.pert_factor.fmt.frac_bits as u32;
    let end = |x: f64, up: bool| {
        if x.is_infinite() {
            Factor::Unbounded { neg: x < 0.0 }
        } else {
            // Signed rounding up is a smaller magnitude for a negative value.
            let neg = x < 0.0;
            Factor::Finite {
                mag: mant_of_f64(x.abs(), p, up != neg),
                neg,
            }
        }
    };
    (end(lo, false), end(hi, true))
}

/// The w unit: the range of w⁴ over the box `b` (`widen`: by the w row's rounding bound;
/// off for a value at a point that need not be conservative), `w4` mantissas rounded
/// outward. Counted on `w4`: g's mantissas, the reciprocals and the squares.
pub fn w4_range<S: EventSink>(
    row: &WRow,
    b: &LocalBox,
    widen: bool,
    u: &Units,
    sink: &mut S,
) -> W4Range {
    // The exact adder tree: raw words of G (|G| < 2^bits) times the box's integers
    // (|c|, |h| ≤ 2^frac), err ≤ 4: |s| ≤ 4·2^(bits + frac), spread ≤ 4·2^(bits + frac), so
    // gmin and gmax are below 2^(bits + frac + 4) — on i64 words when that is at most 2^63.
    let (gmin, gmax) = if row.bits + b.frac <= 59 {
        let mut s = row.g[3] << b.frac;
        let mut spread = 0i64;
        for k in 0..3 {
            s += row.g[k] * b.c[k];
            spread += row.g[k].abs() * b.h[k];
        }
        if widen {
            spread += row.err << b.frac;
        }
        ((s - spread) as i128, (s + spread) as i128)
    } else {
        let mut s = (row.g[3] as i128) << b.frac;
        let mut spread = 0i128;
        for k in 0..3 {
            s += row.g[k] as i128 * b.c[k] as i128;
            spread += (row.g[k] as i128).abs() * b.h[k] as i128;
        }
        if widen {
            spread += (row.err as i128) << b.frac;
        }
        (s - spread, s + spread)
    };
    // g = raw·2^(exp − f − frac).
    let scale = row.exp - u.w_row.fmt.frac_bits as i32 - b.frac as i32;
    // Behind the eye plane (g ≤ 0 somewhere in the box) w⁴ has no useful bound: [0, ∞), as
    // the float model's.
    if gmin <= 0 {
        return W4Range {
            lo: Mant::ZERO,
            hi: None,
        };
    }
    W4Range {
        lo: inv4(gmax, scale, false, u, sink),
        hi: Some(inv4(gmin, scale, true, u, sink)),
    }
}

/// 1/g⁴ for g = raw·2^scale > 0, as a `w4` mantissa rounded up or down.
#[inline(always)]
fn inv4<S: EventSink>(raw: i128, scale: i32, up: bool, u: &Units, sink: &mut S) -> Mant {
    let dp = &u.w4;
    let p = dp.fmt.frac_bits as u32;
    let count = |m: u64, inexact: bool, sink: &mut S| {
        dp.count(
            m as i128,
            Status {
                overflow: false,
                inexact,
            },
            sink,
        )
    };
    // g's mantissa, rounded the other way (a smaller g is a larger w).
    let (m, sh, i1) = mantissa(raw, p, !up);
    count(m, i1, sink);
    let e = sh + scale + p as i32;
    // w = 1/g: the divider 2^(2p−1)/m ∈ (2^(p−1), 2^p], rounded by the remainder
    // (2p − 1 ≤ 59: a 64-bit division).
    let num = 1u64 << (2 * p - 1);
    let (mut r, rem) = (num / m, num % m);
    if up && rem != 0 {
        r += 1;
    }
    let mut er = 1 - e;
    if r >= 1u64 << p {
        r >>= 1;
        er += 1;
    }
    count(r, rem != 0, sink);
    let w = Mant { m: r as i64, e: er };
    let (w2, i3) = mul_dir(w, p, w, p, p, up);
    count(w2.m as u64, i3, sink);
    let (w4, i4) = mul_dir(w2, p, w2, p, p, up);
    count(w4.m as u64, i4, sink);
    w4
}

/// The perturbation factor unit: [lo, hi] of fᵢ·w⁴ over the node, `pert_factor` mantissas
/// rounded outward (counted there).
#[inline]
pub fn factor_range<S: EventSink>(
    amp: &Amp,
    w: &W4Range,
    u: &Units,
    sink: &mut S,
) -> (Factor, Factor) {
    if amp.up.m == 0 {
        return (Factor::ZERO, Factor::ZERO);
    }
    let p = u.pert_factor.fmt.frac_bits as u32;
    let pw = u.w4.fmt.frac_bits as u32;
    let mut product = |a: Mant, w: Mant, up: bool| {
        let (mag, inexact) = mul_dir(a, p, w, pw, p, up);
        u.pert_factor.count(
            mag.m as i128,
            Status {
                overflow: false,
                inexact,
            },
            sink,
        );
        Factor::Finite { mag, neg: false }
    };
    let small = product(amp.dn, w.lo, false);
    let big = match w.hi {
        Some(h) => product(amp.up, h, true),
        None => Factor::Unbounded { neg: false },
    };
    if amp.neg {
        (big.negated(), small.negated())
    } else {
        (small, big)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::ArchConfig;
    use glam::DVec3;
    use proptest::prelude::*;
    use vv_fixed::DatapathRegistry;
    use vv_ref::screen::{node_box, w4_range as w4_f64};

    fn value(m: Mant, p: u32) -> f64 {
        m.m as f64 * 2f64.powi(m.e - p as i32)
    }

    proptest! {
        /// The fixed w⁴ range contains the float range of w⁴ over the node (baseline and
        /// narrow words), and so do the factor ranges of a positive and a negative amplitude.
        #[test]
        fn w4_range_contains_the_float_range(
            gx in -1e-3f64..1e-3, gy in -1e-3f64..1e-3, gz in -2.0f64..2.0, gw in 0.5f64..4.0,
            lv in 3u32..9, zb in 4u32..14, pick in prop::array::uniform4(0.0f64..1.0),
            narrow in any::<bool>(),
        ) {
            let arch = if narrow { ArchConfig::narrow() } else { ArchConfig::baseline() };
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            let g = DVec4::new(gx, gy, gz, gw);
            let row = w_row(g, lv, &u, &mut reg);
            let level = (pick[3] * lv as f64) as u32;
            let size = 1u32 << level;
            let cells = (1u32 << lv) / size;
            let x0 = (pick[0] * cells as f64) as u32 * size;
            let y0 = (pick[1] * cells as f64) as u32 * size;
            let len = 1u64 << (pick[3] * zb as f64) as u32;
            let z0 = ((pick[2] * ((1u64 << zb) / len) as f64) as u64) * len;
            let z1 = z0 + len;
            let (c, h) = node_box(x0, y0, size, z0, z1, 1.0 / (1u64 << zb) as f64);
            let (flo, fhi) = w4_f64(g, c, h);
            let b = local_box(x0, y0, size, z0, z1, lv, zb);
            let r = w4_range(&row, &b, true, &u, &mut reg);
            let p = u.w4.fmt.frac_bits as u32;
            let lo = value(r.lo, p);
            prop_assert!(lo <= flo * (1.0 + 1e-12), "lo {lo} > {flo}");
            match r.hi {
                None => prop_assert!(fhi.is_infinite() || fhi > 0.0),
                Some(hi) => {
                    let hi = value(hi, p);
                    prop_assert!(fhi.is_finite() && hi >= fhi * (1.0 - 1e-12), "hi {hi} < {fhi}");
                }
            }
            // The factor of an amplitude brackets a·w⁴ at the ends.
            for a in [0.7, -1.3] {
                let amp = amplitude(a, &u, &mut reg);
                let (l, h) = factor_range(&amp, &r, &u, &mut reg);
                let pf = u.pert_factor.fmt.frac_bits as u32;
                let val = |f: Factor| match f {
                    Factor::Finite { mag, neg } => if neg { -value(mag, pf) } else { value(mag, pf) },
                    Factor::Unbounded { neg } => if neg { f64::NEG_INFINITY } else { f64::INFINITY },
                };
                let (el, eh) = if a > 0.0 { (a * flo, a * fhi) } else { (a * fhi, a * flo) };
                let tol = |x: f64| if x.is_finite() { 1e-12 * x.abs() } else { 0.0 };
                prop_assert!(val(l) <= el + tol(el), "{a}: lo {} > {el}", val(l));
                prop_assert!(val(h) >= eh - tol(eh), "{a}: hi {} < {eh}", val(h));
            }
        }
    }

    #[test]
    fn a_dyadic_row_gives_the_exact_w4() {
        // g = 2 everywhere (gz = gx = gy = 0): w⁴ = 1/16 exactly, lo = hi, no rounding.
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&ArchConfig::baseline().datapath, &mut reg).unwrap();
        let row = w_row(DVec4::new(0.0, 0.0, 0.0, 2.0), 4, &u, &mut reg);
        assert_eq!(row.err, 0);
        let b = local_box(4, 8, 2, 16, 32, 4, 8);
        let r = w4_range(&row, &b, true, &u, &mut reg);
        let p = u.w4.fmt.frac_bits as u32;
        assert_eq!(r.hi, Some(r.lo));
        assert_eq!(value(r.lo, p), 1.0 / 16.0);
        let c = reg.counters(u.w4.id).unwrap();
        assert_eq!((c.ops, c.inexact), (8, 0));
        // The float reference agrees on the same node.
        let (c, h) = node_box(4, 8, 2, 16, 32, 1.0 / 256.0);
        assert_eq!(
            w4_f64(DVec4::new(0.0, 0.0, 0.0, 2.0), c, h),
            (1.0 / 16.0, 1.0 / 16.0)
        );
        let _ = DVec3::ZERO;
    }

    #[test]
    fn a_node_reaching_the_eye_plane_is_unbounded() {
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&ArchConfig::baseline().datapath, &mut reg).unwrap();
        // g = 1 − 2·sz·… reaches 0 inside the root.
        let row = w_row(DVec4::new(0.0, 0.0, -1.5, 1.0), 4, &u, &mut reg);
        let r = w4_range(&row, &local_box(0, 0, 16, 0, 256, 4, 8), true, &u, &mut reg);
        assert_eq!(r.hi, None);
        let amp = amplitude(-0.5, &u, &mut reg);
        let (lo, hi) = factor_range(&amp, &r, &u, &mut reg);
        assert_eq!(lo, Factor::Unbounded { neg: true });
        assert!(hi.is_negative());
    }
}

/// The w unit as it was written on `i128` words throughout (before the 64-bit words): the
/// reference the fast code is checked against, bit for bit and event for event.
#[cfg(test)]
pub(crate) mod exact {
    use super::{Units, WRow};
    use vv_fixed::{EventSink, Status};

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct M {
        pub m: i128,
        pub e: i32,
    }

    const ZERO: M = M { m: 0, e: 0 };

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum F {
        Finite { mag: M, neg: bool },
        Unbounded { neg: bool },
    }

    fn negated(f: F) -> F {
        match f {
            F::Finite { mag, neg } => F::Finite { mag, neg: !neg },
            F::Unbounded { neg } => F::Unbounded { neg: !neg },
        }
    }

    fn bitlen(v: i128) -> u32 {
        128 - v.unsigned_abs().leading_zeros()
    }

    pub fn mantissa(x: i128, p: u32, up: bool) -> (i128, i32, bool) {
        let bl = bitlen(x);
        if bl <= p {
            (x << (p - bl), bl as i32 - p as i32, false)
        } else {
            let s = bl - p;
            let mut m = x >> s;
            let inexact = x & ((1i128 << s) - 1) != 0;
            let mut sh = s as i32;
            if up && inexact {
                m += 1;
                if m == 1i128 << p {
                    m >>= 1;
                    sh += 1;
                }
            }
            (m, sh, inexact)
        }
    }

    fn mul_dir(a: M, pa: u32, b: M, pb: u32, p: u32, up: bool) -> (M, bool) {
        if a.m == 0 || b.m == 0 {
            return (ZERO, false);
        }
        let (m, sh, inexact) = mantissa(a.m * b.m, p, up);
        let e = sh + a.e + b.e - pa as i32 - pb as i32 + p as i32;
        (M { m, e }, inexact)
    }

    /// `w4_range` on a box given as i128 integers.
    pub fn w4_range<S: EventSink>(
        row: &WRow,
        c: [i128; 3],
        h: [i128; 3],
        frac: u32,
        widen: bool,
        u: &Units,
        sink: &mut S,
    ) -> (M, Option<M>) {
        let g = row.g.map(|v| v as i128);
        let mut s = g[3] << frac;
        let mut spread = 0i128;
        for k in 0..3 {
            s += g[k] * c[k];
            spread += g[k].abs() * h[k];
        }
        if widen {
            spread += (row.err as i128) << frac;
        }
        let (gmin, gmax) = (s - spread, s + spread);
        let scale = row.exp - u.w_row.fmt.frac_bits as i32 - frac as i32;
        if gmin <= 0 {
            return (ZERO, None);
        }
        (
            inv4(gmax, scale, false, u, sink),
            Some(inv4(gmin, scale, true, u, sink)),
        )
    }

    fn inv4<S: EventSink>(raw: i128, scale: i32, up: bool, u: &Units, sink: &mut S) -> M {
        let dp = &u.w4;
        let p = dp.fmt.frac_bits as u32;
        let count = |m: i128, inexact: bool, sink: &mut S| {
            dp.count(
                m,
                Status {
                    overflow: false,
                    inexact,
                },
                sink,
            )
        };
        let (m, sh, i1) = mantissa(raw, p, !up);
        count(m, i1, sink);
        let e = sh + scale + p as i32;
        let num = 1i128 << (2 * p - 1);
        let (mut r, rem) = (num / m, num % m);
        if up && rem != 0 {
            r += 1;
        }
        let mut er = 1 - e;
        if r >= 1i128 << p {
            r >>= 1;
            er += 1;
        }
        count(r, rem != 0, sink);
        let w = M { m: r, e: er };
        let (w2, i3) = mul_dir(w, p, w, p, p, up);
        count(w2.m, i3, sink);
        let (w4, i4) = mul_dir(w2, p, w2, p, p, up);
        count(w4.m, i4, sink);
        w4
    }

    /// `factor_range` of an amplitude (dn, up, neg) over (lo, hi).
    pub fn factor_range<S: EventSink>(
        amp: (M, M, bool),
        w: (M, Option<M>),
        u: &Units,
        sink: &mut S,
    ) -> (F, F) {
        let zero = F::Finite {
            mag: ZERO,
            neg: false,
        };
        if amp.1.m == 0 {
            return (zero, zero);
        }
        let p = u.pert_factor.fmt.frac_bits as u32;
        let pw = u.w4.fmt.frac_bits as u32;
        let mut product = |a: M, w: M, up: bool| {
            let (mag, inexact) = mul_dir(a, p, w, pw, p, up);
            u.pert_factor.count(
                mag.m,
                Status {
                    overflow: false,
                    inexact,
                },
                sink,
            );
            F::Finite { mag, neg: false }
        };
        let small = product(amp.0, w.0, false);
        let big = match w.1 {
            Some(h) => product(amp.1, h, true),
            None => F::Unbounded { neg: false },
        };
        if amp.2 {
            (negated(big), negated(small))
        } else {
            (small, big)
        }
    }
}

/// A sink that logs every event in order (tests: the fast code must count exactly what the
/// reference counts).
#[cfg(test)]
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub(crate) struct EventLog(pub Vec<(u32, i128, bool, bool)>);

#[cfg(test)]
impl EventSink for EventLog {
    fn record(&mut self, dp: vv_fixed::DpId, raw: i128, st: Status, _: vv_fixed::Overflow) {
        self.0.push((dp.0, raw, st.overflow, st.inexact));
    }
}

#[cfg(test)]
mod fast_equals_exact {
    use super::*;
    use crate::arch::ArchConfig;
    use proptest::prelude::*;
    use vv_fixed::{DatapathRegistry, QFormat};

    fn to_m(m: Mant) -> exact::M {
        exact::M {
            m: m.m as i128,
            e: m.e,
        }
    }

    fn to_f(f: Factor) -> exact::F {
        match f {
            Factor::Finite { mag, neg } => exact::F::Finite {
                mag: to_m(mag),
                neg,
            },
            Factor::Unbounded { neg } => exact::F::Unbounded { neg },
        }
    }

    fn mantissa_word(p: u8) -> QFormat {
        QFormat::unsigned(p, p as i8)
    }

    proptest! {
        /// The w unit on 64-bit words (and its i128 adder tree beyond them) gives the i128
        /// code's mantissas and exponents and counts the same events, on random word widths
        /// (every mantissa width the arch allows, w rows of 4..=60 fraction bits), random
        /// rows whose entries use their whole word or a few bits, and random nodes of roots
        /// up to 2^24 pixels and depth grids up to 2^24.
        #[test]
        fn w4_unit_equals_the_i128_code(
            pw in 4u8..=30, pf in 4u8..=30, fr in 4u8..=60,
            g in prop::array::uniform4(any::<i64>()), gbits in prop::array::uniform4(0u32..=61),
            exp in -40i32..40, err in 0i64..=4,
            lv in 1u32..=24, zb in 1u32..=24, pick in prop::array::uniform4(0.0f64..1.0),
            widen in any::<bool>(), centre in any::<bool>(),
            amps in prop::collection::vec((any::<u64>(), any::<u64>(), any::<bool>(), 0u8..4, -20i32..20), 1..4),
        ) {
            let mut arch = ArchConfig::baseline();
            arch.datapath.w4 = mantissa_word(pw);
            arch.datapath.pert_factor = mantissa_word(pf);
            arch.datapath.w_row = QFormat::signed(fr + 1, fr as i8);
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            // Entries of the w_row word (|raw| < 2^fr), of `gbits` bits at most.
            let gk: [i64; 4] = std::array::from_fn(|k| {
                let b = gbits[k].min(fr as u32);
                if b == 0 { 0 } else { g[k] >> (64 - b) }
            });
            let bits = gk.iter().map(|v| 64 - v.unsigned_abs().leading_zeros()).max().unwrap();
            let row = WRow { g: gk, exp, err, bits };
            let level = (pick[3] * lv as f64) as u32;
            let size = 1u32 << level;
            let cells = (1u32 << lv) / size;
            let x0 = (pick[0] * cells as f64) as u32 * size;
            let y0 = (pick[1] * cells as f64) as u32 * size;
            let len = 1u64 << (pick[3] * zb as f64) as u32;
            let z0 = ((pick[2] * ((1u64 << zb) / len) as f64) as u64) * len;
            let mut b = local_box(x0, y0, size, z0, z0 + len, lv, zb);
            if centre {
                b = centre_of(&b);
            }
            // The box's integers as the i128 code formed them.
            let (frac, sl, sz) = (lv.max(zb), lv.max(zb) - lv, lv.max(zb) - zb);
            let (s, side) = (size as i128, 1i128 << lv);
            let hxy = if size == 1 || centre { 0 } else { s << sl };
            let c = [
                (2 * x0 as i128 + s - side) << sl,
                (2 * y0 as i128 + s - side) << sl,
                (z0 as i128 + (z0 + len) as i128 - (1i128 << zb)) << sz,
            ];
            let h = [hxy, hxy, if centre { 0 } else { (len as i128) << sz }];
            prop_assert_eq!(b.c.map(|v| v as i128), c);
            prop_assert_eq!(b.h.map(|v| v as i128), h);
            prop_assert_eq!(b.frac, frac);
            let (mut fast, mut slow) = (EventLog::default(), EventLog::default());
            let r = w4_range(&row, &b, widen, &u, &mut fast);
            let e = exact::w4_range(&row, c, h, frac, widen, &u, &mut slow);
            prop_assert_eq!((to_m(r.lo), r.hi.map(to_m)), e);
            prop_assert_eq!(&fast, &slow);
            for &(dn, up, neg, zero, ae) in &amps {
                // Mantissas of pf bits (dn ≤ up), or zero.
                let top = 1u64 << (pf - 1);
                let dn_m = if zero == 0 { 0 } else { (top | (dn & (top - 1))) as i64 };
                let up_m = if zero == 0 { 0 } else { (top | (up & (top - 1))) as i64 };
                let (dn_m, up_m) = (dn_m.min(up_m), dn_m.max(up_m));
                let amp = Amp {
                    dn: Mant { m: dn_m, e: ae },
                    up: Mant { m: up_m, e: ae },
                    neg,
                };
                let f = factor_range(&amp, &r, &u, &mut fast);
                let g = exact::factor_range((to_m(amp.dn), to_m(amp.up), neg), e, &u, &mut slow);
                prop_assert_eq!((to_f(f.0), to_f(f.1)), g);
                prop_assert_eq!(&fast, &slow);
            }
        }

        /// The mantissa of any positive value (64-bit or wider) is the i128 code's.
        #[test]
        fn mantissa_equals_the_i128_code(x in 1i128..=i128::MAX, shift in 0u32..127, p in 1u32..=30, up in any::<bool>()) {
            let x = (x >> shift).max(1);
            let (m, sh, inexact) = mantissa(x, p, up);
            prop_assert_eq!((m as i128, sh, inexact), exact::mantissa(x, p, up));
        }
    }
}
