//! The free-form evaluator: local quadrics in fixed point, their child updates by shifts and
//! adds, the interval test and the free form's range with perturbations.
//!
//! Why block floating point: going down one level multiplies A by ¼ and b by ½ while c keeps
//! its size, so a plain fixed-point word loses A and b under c's lsb within a few levels.
//! Scaling a whole quadric by 2^k changes no sign test, so after each update the coefficients
//! are shifted until the largest one's leading bit sits `coeff_guard_bits` below the sign bit,
//! and the shift is tracked in `exp`. The guard bits are the headroom the next update needs:
//! |b'| ≤ 2·max, |c'| ≤ 13·max.
//!
//! Why an error register: the child update rounds (A/4 drops two bits), so the hardware's
//! quadric drifts from the true one. `err` bounds |q_fixed − q_true| over the node in ulps of
//! the current exponent (each rounded coefficient adds its weight in the bound: 1 for Aₖₖ, bₖ
//! and c, 2 for Aⱼₖ), and lo/hi are widened by it. That keeps the test conservative: a node
//! holding surface is never culled; imprecision only costs extra subdivision (and, at the
//! finest level, hits at the wrong depth — which is what a too-narrow format looks like in
//! the picture). Overflow breaks the guarantee, and is counted on the `coeff` datapath.
//!
//! Why a mantissa unit for perturbations: F = q₀ + Σ fᵢ·w⁴·max(qᵢ, 0)³ couples the scales:
//! with q₀ at exponent k₀ and qᵢ at kᵢ, the term enters q₀'s scale multiplied by 2^(k₀−3kᵢ).
//! Each term is formed as mantissa·2^exponent (mantissas of `pert.frac_bits` bits, rounded
//! outward for the bound being computed) and shifted into q₀'s scale in the bounds format.
//! The factor fᵢ·w⁴ comes from the w unit (`super::w4`) as a `pert_factor` mantissa with its
//! exponent: no f64 on the per-node path.

use super::w4::{mantissa, Factor, Mant};
use super::{counted, Units};
use vv_fixed::{arith, EventSink, QFormat, Status};
use vv_ref::LocalQuadric;

/// A local quadric q(u) = uᵀAu + b·u + c in the coefficient format, scaled by 2^exp.
/// `a` holds xx, yy, zz, xy, xz, yz as raw words.
///
/// The words are `i64`: a coefficient word has at most 64 bits (`vv_fixed` formats; the arch
/// validation allows at most 48), so every raw word fits. Whether the child update's exact
/// intermediates fit too is decided once at setup (`Ops::child64`, at most 57 bits beside the
/// sign); wider words take the update on i128 intermediates ([`child`]), with the same words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FxQuadric {
    pub a: [i64; 6],
    pub b: [i64; 3],
    pub c: i64,
    /// The true quadric is `value · 2^(−exp)`.
    pub exp: i32,
    /// Bound on |q_fixed − 2^exp·q_true| over the node, in coefficient ulps.
    pub err: u64,
}

/// Outcome of the interval test for one object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    Outside,
    Inside,
    Crossing,
}

/// How a child box relates to its parent on one axis: kept, or halved to the lower or upper
/// half (σ = ∓½).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Half {
    Keep,
    Lower,
    Upper,
}

/// Error bound weights of the coefficients (xx, yy, zz, xy, xz, yz, bx, by, bz, c).
const WEIGHT: [u64; 10] = [1, 1, 1, 2, 2, 2, 1, 1, 1, 1];
/// Clamp for the error register (it is a bound; clamping keeps it a saturating counter).
const ERR_MAX: u64 = 1 << 60;

fn bitlen(v: i128) -> u32 {
    128 - v.unsigned_abs().leading_zeros()
}

impl FxQuadric {
    fn coefs(&self) -> [i64; 10] {
        let a = &self.a;
        [
            a[0], a[1], a[2], a[3], a[4], a[5], self.b[0], self.b[1], self.b[2], self.c,
        ]
    }

    #[inline(always)]
    fn from_coefs(v: [i64; 10], exp: i32, err: u64) -> FxQuadric {
        FxQuadric {
            a: [v[0], v[1], v[2], v[3], v[4], v[5]],
            b: [v[6], v[7], v[8]],
            c: v[9],
            exp,
            err,
        }
    }

    /// The represented quadric in real units (for tests and diagnostics).
    pub fn to_f64(&self, coeff: &QFormat) -> LocalQuadric {
        let s = coeff.resolution() * 2f64.powi(-self.exp);
        LocalQuadric {
            a: self.a.map(|v| v as f64 * s),
            b: self.b.map(|v| v as f64 * s),
            c: self.c as f64 * s,
        }
    }
}

/// Setup: quantises a screen-space local quadric (computed by the host in f64) into the
/// coefficient format, choosing the exponent that puts the largest coefficient just under
/// the guard bits.
pub fn quantise<S: EventSink>(l: &LocalQuadric, u: &Units, sink: &mut S) -> FxQuadric {
    let v = [
        l.a[0], l.a[1], l.a[2], l.a[3], l.a[4], l.a[5], l.b[0], l.b[1], l.b[2], l.c,
    ];
    let fmt = u.coeff.fmt;
    let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let exp = if max > 0.0 && max.is_finite() {
        // max < 2^e; want max·2^(exp+frac) < 2^(B−1−G).
        let e = max.log2().floor() as i32 + 1;
        top_bit(u) as i32 - fmt.frac_bits as i32 - e
    } else {
        0
    };
    let scale = 2f64.powi(exp);
    let mut raw = [0i64; 10];
    let mut err = 0u64;
    for k in 0..10 {
        // A coefficient word (at most 64 bits) fits an i64.
        let r = super::quant(&u.coeff, v[k] * scale, sink);
        if (r as f64) * fmt.resolution() != v[k] * scale {
            err += WEIGHT[k];
        }
        raw[k] = r as i64;
    }
    FxQuadric::from_coefs(raw, exp, err)
}

/// Bit position the renormalised largest coefficient's length is brought to.
#[inline(always)]
fn top_bit(u: &Units) -> u32 {
    u.cfg.coeff.total_bits as u32 - 1 - u.cfg.coeff_guard_bits as u32
}

/// The child box on the given halves: A' = SAS, b' = S(2Aσ + b), c' = σᵀAσ + b·σ + c with
/// S = diag(½ or 1), σ ∈ {0, ±½}. Every product is a shift; the exact result is formed at
/// three extra fraction bits and rounded once per coefficient into the coefficient format
/// (the model of a wide-enough adder tree), then renormalised if configured.
#[inline]
pub fn child<S: EventSink>(q: &FxQuadric, halves: [Half; 3], u: &Units, sink: &mut S) -> FxQuadric {
    if u.ops.child64 {
        child_i64(q, halves, u, sink)
    } else {
        child_wide(q, halves, u, sink)
    }
}

/// [`child`] for coefficient words of more than 57 bits beside the sign (allowed by
/// `vv_fixed` formats, not by the arch validation): the exact intermediates on i128, the
/// results (coefficient words) back in i64.
#[cold]
#[inline(never)]
fn child_wide<S: EventSink>(
    q: &FxQuadric,
    halves: [Half; 3],
    u: &Units,
    sink: &mut S,
) -> FxQuadric {
    let a = q.a.map(i128::from);
    let qb = q.b.map(i128::from);
    let full = [[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]];
    // 2σ ∈ {0, ±1}; halved axes have s = ½.
    let two_sigma = halves.map(|h| match h {
        Half::Keep => 0i128,
        Half::Lower => -1,
        Half::Upper => 1,
    });
    let halved = halves.map(|h| h != Half::Keep);
    // t = 2Aσ (exact integer sums)
    let mut t = [0i128; 3];
    for j in 0..3 {
        for k in 0..3 {
            t[j] += full[j][k] * two_sigma[k];
        }
    }
    // Exact values at frac + 3 (×8).
    let sh = |j: usize| if halved[j] { 1u32 } else { 0 };
    let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    let mut exact = [0i128; 10];
    for (i, &(j, k)) in pairs.iter().enumerate() {
        exact[i] = (a[i] * 8) >> (sh(j) + sh(k));
    }
    for j in 0..3 {
        exact[6 + j] = ((t[j] + qb[j]) * 8) >> sh(j);
    }
    // c' = c + Σ σⱼ(tⱼ/2 + bⱼ) = c + Σ (2σⱼ)(tⱼ + 2bⱼ)/4
    let mut c8 = q.c as i128 * 8;
    for j in 0..3 {
        c8 += two_sigma[j] * 2 * (t[j] + 2 * qb[j]);
    }
    exact[9] = c8;
    let mut out = [0i64; 10];
    let mut err = q.err;
    for k in 0..10 {
        let (r, st) = u.ops.child_round.apply(exact[k]);
        u.coeff.count(r, st, sink);
        if st.inexact {
            err += WEIGHT[k];
        }
        out[k] = r as i64;
    }
    let c = FxQuadric::from_coefs(out, q.exp, err.min(ERR_MAX));
    if u.cfg.renormalise {
        renormalise(&c, u, sink)
    } else {
        c
    }
}

/// [`child`] on `i64` words, the path chosen at setup when the coefficient words have at
/// most 57 bits beside the sign (`Ops::child64`): coefficients are then at most 2^57 in
/// magnitude, so
/// t = 2Aσ < 3·2^57, (t + b)·8 ≤ 2^62 and c·8 + Σ 2·2σ(t + 2b) < 2^60 + 30·2^57 < 2^63 —
/// every exact value the i128 code forms, formed without overflow, hence the same words.
#[inline]
fn child_i64<S: EventSink>(q: &FxQuadric, halves: [Half; 3], u: &Units, sink: &mut S) -> FxQuadric {
    debug_assert!(q
        .coefs()
        .iter()
        .all(|&v| u.coeff.fmt.contains_raw(v as i128)));
    let a = q.a;
    let qb = q.b;
    let full = [[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]];
    let two_sigma = halves.map(|h| match h {
        Half::Keep => 0i64,
        Half::Lower => -1,
        Half::Upper => 1,
    });
    let sh = halves.map(|h| (h != Half::Keep) as u32);
    let mut t = [0i64; 3];
    for j in 0..3 {
        for k in 0..3 {
            t[j] += full[j][k] * two_sigma[k];
        }
    }
    let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    let mut exact = [0i64; 10];
    for (i, &(j, k)) in pairs.iter().enumerate() {
        exact[i] = (a[i] * 8) >> (sh[j] + sh[k]);
    }
    let mut c8 = q.c * 8;
    for j in 0..3 {
        exact[6 + j] = ((t[j] + qb[j]) * 8) >> sh[j];
        c8 += two_sigma[j] * 2 * (t[j] + 2 * qb[j]);
    }
    exact[9] = c8;
    let mut out = [0i64; 10];
    let mut err = q.err;
    if let Some(inexact) = u.ops.child_round.apply_words(&exact, &mut out) {
        // The usual case, no word overflowed: the ten results counted in one step (the same
        // counts and range as one by one), the error bound by the weights of the inexact
        // ones (1 each, 2 for the cross terms xy, xz, yz: bits 3 to 5).
        sink.record_words(u.coeff.id, &out, inexact, u.coeff.fmt.overflow);
        err += (inexact.count_ones() + (inexact & 0b11_1000).count_ones()) as u64;
    } else {
        for k in 0..10 {
            let (r, st) = u.ops.child_round.apply_i64(exact[k]);
            u.coeff.count(r, st, sink);
            err += WEIGHT[k] * st.inexact as u64;
            out[k] = r as i64;
        }
    }
    finish_i64(&out, q.exp, err, u, sink)
}

/// The end of the child update on i64 words: the error bound clamped and the words
/// renormalised — the usual case a left shift to the target bit (exact, and the words stay
/// below 2^target); a right shift after growth rounds and is counted in [`renormalise`].
#[inline(always)]
fn finish_i64<S: EventSink>(
    out: &[i64; 10],
    exp: i32,
    err: u64,
    u: &Units,
    sink: &mut S,
) -> FxQuadric {
    let or = out.iter().fold(0u64, |m, &x| m | x.unsigned_abs());
    finish_or(out, or, exp, err, u, sink)
}

/// [`finish_i64`] with `or` = the OR of the words' magnitudes (their largest length).
#[inline(always)]
fn finish_or<S: EventSink>(
    out: &[i64; 10],
    or: u64,
    exp: i32,
    err: u64,
    u: &Units,
    sink: &mut S,
) -> FxQuadric {
    let err = err.min(ERR_MAX);
    if u.cfg.renormalise {
        let len = 64 - or.leading_zeros();
        let target = top_bit(u);
        if len != 0 && len < target {
            let n = target - len;
            let err = if n >= 60 {
                ERR_MAX
            } else {
                (err << n).min(ERR_MAX)
            };
            return FxQuadric::from_coefs(out.map(|x| x << n), exp + n as i32, err);
        }
        let c = FxQuadric::from_coefs(*out, exp, err);
        if len > target {
            return renormalise(&c, u, sink);
        }
        return c;
    }
    FxQuadric::from_coefs(*out, exp, err)
}

/// The part of the child update every child of one expansion shares: A' = SAS depends only
/// on which axes are halved (the same for all children of an expansion), not on σ. Made once
/// per quadric and expansion by [`shared_a`], rounded but not counted: each child counts
/// its ten words when it is made ([`child_shared`]), so the events stay those of [`child`].
#[derive(Debug, Clone, Copy, Default)]
pub struct SharedA {
    /// A' rounded into the coefficient word (xx, yy, zz, xy, xz, yz).
    words: [i64; 6],
    /// Bit i set: word i inexact.
    inexact: u32,
    /// The halved axes it was made for.
    halved: [bool; 3],
    /// Made on the i64 path without overflow (otherwise every child takes [`child`]).
    ok: bool,
    /// OR of the words' magnitudes (their part of a child's renormalisation length).
    or: u64,
    /// Used by a [`child_tallied`]: its words are in that tally's counts, not yet in its
    /// range ([`record_shared_range`]).
    used: bool,
}

/// [`SharedA`] of quadric `q` for children halved on the axes `halved`.
#[inline]
pub fn shared_a(q: &FxQuadric, halved: [bool; 3], u: &Units) -> SharedA {
    let mut s = SharedA {
        halved,
        ..SharedA::default()
    };
    if !u.ops.child64 {
        return s;
    }
    let sh = halved.map(|h| h as u32);
    let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    let mut exact = [0i64; 6];
    for (i, &(j, k)) in pairs.iter().enumerate() {
        exact[i] = (q.a[i] * 8) >> (sh[j] + sh[k]);
    }
    if let Some(inexact) = u.ops.child_round.apply_words(&exact, &mut s.words) {
        s.inexact = inexact;
        s.ok = true;
        s.or = s.words.iter().fold(0u64, |m, &x| m | x.unsigned_abs());
    }
    s
}

/// The ten child words of `q` with `s` = [`shared_a`] of the same quadric: the shared A'
/// words and b', c' at three extra fraction bits (as `child_i64` forms them), rounded; with
/// their inexact bits (A' in bits 0..6, b' and c' above) and the child's error bound. None
/// where [`child`] must do the update word by word: `s` was made for other halved axes, or
/// a word of b' or c' overflows. Shared by [`child_shared`] and [`child_tallied`].
#[inline(always)]
fn shared_words(
    q: &FxQuadric,
    s: &SharedA,
    halves: [Half; 3],
    u: &Units,
) -> Option<([i64; 10], u32, u64)> {
    if !s.ok || s.halved != halves.map(|h| h != Half::Keep) {
        return None;
    }
    let a = q.a;
    let qb = q.b;
    let full = [[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]];
    let two_sigma = halves.map(|h| match h {
        Half::Keep => 0i64,
        Half::Lower => -1,
        Half::Upper => 1,
    });
    let sh = s.halved.map(|h| h as u32);
    let mut exact = [0i64; 4];
    let mut c8 = q.c * 8;
    for j in 0..3 {
        let t = full[j][0] * two_sigma[0] + full[j][1] * two_sigma[1] + full[j][2] * two_sigma[2];
        exact[j] = ((t + qb[j]) * 8) >> sh[j];
        c8 += two_sigma[j] * 2 * (t + 2 * qb[j]);
    }
    exact[3] = c8;
    let mut bc = [0i64; 4];
    let inexact_bc = u.ops.child_round.apply_words(&exact, &mut bc)?;
    let out = [
        s.words[0], s.words[1], s.words[2], s.words[3], s.words[4], s.words[5], bc[0], bc[1],
        bc[2], bc[3],
    ];
    let inexact = s.inexact | inexact_bc << 6;
    let err = q.err + (inexact.count_ones() + (inexact & 0b11_1000).count_ones()) as u64;
    Some((out, inexact, err))
}

/// [`child_shared`] for a sink that only counts (`EventSink::TALLIES`): the same quadric,
/// its ten words' counts added to `tally` instead of recorded one by one, and the range of
/// only the four words it makes (b', c'); the shared A' words, the same in every child, go
/// into the range once per expansion ([`record_shared_range`], for each `s` marked used).
/// The caller hands `tally` to the sink ([`EventSink::record_tally`]); the rare updates that
/// do not take the shared words (an overflow, other halved axes) record theirs directly.
#[inline]
pub fn child_tallied<S: EventSink>(
    q: &FxQuadric,
    s: &mut SharedA,
    halves: [Half; 3],
    u: &Units,
    sink: &mut S,
    tally: &mut vv_fixed::Tally,
) -> FxQuadric {
    debug_assert!(S::TALLIES);
    let Some((out, inexact, err)) = shared_words(q, s, halves, u) else {
        return child(q, halves, u, sink);
    };
    s.used = true;
    tally.add_exact(10, inexact.count_ones() as u64);
    tally.record_range(&out[6..]);
    let or = out[6..].iter().fold(s.or, |m, &x| m | x.unsigned_abs());
    finish_or(&out, or, q.exp, err, u, sink)
}

/// [`child_tallied`] of a pixel ray's quadric (`centre_ray`: only A_zz, b_z and c non-zero)
/// for a child that keeps x and y (`sz` the z half), as a counting sink's expansion of a pixel
/// node makes it: the other seven words are 0 before and after (exact products of 0, which
/// round to 0 and leave a range as it was), so only the three words are formed and rounded,
/// and the ten are counted. The same quadric and report as [`child`]; a quadric that is not a
/// ray, a word that overflows or an i128 datapath takes [`child`].
#[inline]
pub fn ray_child_tallied<S: EventSink>(
    q: &FxQuadric,
    sz: Half,
    u: &Units,
    sink: &mut S,
    tally: &mut vv_fixed::Tally,
) -> FxQuadric {
    debug_assert!(S::TALLIES);
    let halves = [Half::Keep, Half::Keep, sz];
    let (a, b) = (&q.a, &q.b);
    if !u.ops.child64 || (a[0] | a[1] | a[3] | a[4] | a[5] | b[0] | b[1]) != 0 {
        return child(q, halves, u, sink);
    }
    let s = match sz {
        Half::Keep => 0i64,
        Half::Lower => -1,
        Half::Upper => 1,
    };
    let sh = (sz != Half::Keep) as u32;
    // As `child_i64` forms them: A'_zz, b'_z (t_z = 2σ_z·A_zz) and c'.
    let t = a[2] * s;
    let exact = [
        (a[2] * 8) >> (2 * sh),
        ((t + b[2]) * 8) >> sh,
        q.c * 8 + s * 2 * (t + 2 * b[2]),
    ];
    let mut w = [0i64; 3];
    let Some(inexact) = u.ops.child_round.apply_words(&exact, &mut w) else {
        return child(q, halves, u, sink);
    };
    // The inexact words' count (each weighs 1 in the error bound): a 3-bit mask's ones.
    let n = (0xE994u32 >> (2 * inexact)) & 3;
    tally.add_exact(10, n as u64);
    tally.record_range(&w);
    let or = w.iter().fold(0u64, |m, &x| m | x.unsigned_abs());
    let out = [0, 0, w[0], 0, 0, 0, 0, 0, w[1], w[2]];
    finish_or(&out, or, q.exp, q.err + n as u64, u, sink)
}

/// Adds the shared A' words of `s` to `tally`'s range if a [`child_tallied`] used them.
#[inline]
pub fn record_shared_range(s: &SharedA, tally: &mut vv_fixed::Tally) {
    if s.used {
        tally.record_range(&s.words);
    }
}

/// [`child`] of `q` with `s` = [`shared_a`] of the same quadric (for the halved axes of
/// `halves`): the same quadric and the same events, in the same order, as [`child`].
#[inline]
pub fn child_shared<S: EventSink>(
    q: &FxQuadric,
    s: &SharedA,
    halves: [Half; 3],
    u: &Units,
    sink: &mut S,
) -> FxQuadric {
    let Some((out, inexact, err)) = shared_words(q, s, halves, u) else {
        return child(q, halves, u, sink);
    };
    sink.record_words(u.coeff.id, &out, inexact, u.coeff.fmt.overflow);
    finish_i64(&out, q.exp, err, u, sink)
}

/// Block floating point: shifts all coefficients so the largest one's length is the target
/// bit, and adjusts the exponent and the error bound. Left shifts are exact; a right shift
/// (after growth) rounds and is counted.
pub fn renormalise<S: EventSink>(q: &FxQuadric, u: &Units, sink: &mut S) -> FxQuadric {
    let v = q.coefs();
    // The largest length is the length of the OR of the magnitudes.
    let len = 64
        - v.iter()
            .fold(0u64, |m, &x| m | x.unsigned_abs())
            .leading_zeros();
    if len == 0 {
        return *q;
    }
    let target = top_bit(u);
    let fmt = u.coeff.fmt;
    if len < target {
        // target < 64: the shifted words stay below 2^target.
        let n = target - len;
        let out = v.map(|x| x << n);
        let err = if n >= 60 {
            ERR_MAX
        } else {
            (q.err << n).min(ERR_MAX)
        };
        FxQuadric::from_coefs(out, q.exp + n as i32, err)
    } else if len > target {
        let n = len - target;
        let mut err = q.err.div_ceil(1u64 << n.min(62));
        let mut out = [0i64; 10];
        // The usual growth (a few bits) on the prepared shift, the ten words counted in one
        // step; a word that would overflow (or a longer shift) word by word.
        let prepared = u.ops.renorm_shr.get(n as usize - 1);
        if let Some(inexact) = prepared.and_then(|op| op.apply_words(&v, &mut out)) {
            sink.record_words(u.coeff.id, &out, inexact, fmt.overflow);
            err += (inexact.count_ones() + (inexact & 0b11_1000).count_ones()) as u64;
        } else {
            for k in 0..10 {
                let (r, st) = arith::shr(v[k] as i128, &fmt, n, &fmt);
                u.coeff.count(r, st, sink);
                if st.inexact {
                    err += WEIGHT[k];
                }
                out[k] = r as i64;
            }
        }
        FxQuadric::from_coefs(out, q.exp - n as i32, err.min(ERR_MAX))
    } else {
        *q
    }
}

/// Restricts the box to its centre line along z (the pixel-centre ray): drops every term in
/// x and y. Exact; the error bound carries over (the ray is inside the box).
pub fn centre_ray(q: &FxQuadric) -> FxQuadric {
    FxQuadric {
        a: [0, 0, q.a[2], 0, 0, 0],
        b: [0, 0, q.b[2]],
        c: q.c,
        exp: q.exp,
        err: q.err,
    }
}

/// Conservative range of q over the node in the bounds format (at the quadric's exponent),
/// widened by the error bound:
/// lo = c + Σ min(0, Aₖₖ) − Σ|bₖ| − 2Σ|Aⱼₖ| − err, hi likewise.
pub fn bounds<S: EventSink>(q: &FxQuadric, u: &Units, sink: &mut S) -> (i128, i128) {
    bounds_widened(q, true, u, sink)
}

/// The range of q over the node from its coefficient words alone, *not* widened by the error
/// register: the best estimate of q's range, off from the true one by the real rounding error
/// (not by its worst-case bound). The subdivision's final decision at the finest depth cell
/// of a pixel ray uses it (`Setup::test`), see [`bounds_widened`].
pub fn nominal_bounds<S: EventSink>(q: &FxQuadric, u: &Units, sink: &mut S) -> (i128, i128) {
    bounds_widened(q, false, u, sink)
}

/// The exact adder tree of [`bounds_widened`] on i64 words (`Ops::child64`): coefficient
/// words of at most 57 bits beside the sign and err ≤ 2^60, so every sum is under 2^62 in
/// magnitude and the same sums as on i128 words.
#[inline(always)]
fn bounds_sums64(q: &FxQuadric, widen: bool) -> (i64, i64) {
    let a = &q.a;
    let mut spread = q.b[0].abs() + q.b[1].abs() + q.b[2].abs();
    spread += 2 * (a[3].abs() + a[4].abs() + a[5].abs());
    if widen {
        spread += q.err as i64;
    }
    let neg = a[0].min(0) + a[1].min(0) + a[2].min(0);
    let pos = a[0].max(0) + a[1].max(0) + a[2].max(0);
    (q.c + neg - spread, q.c + pos + spread)
}

/// [`bounds`] (`widen`) or [`nominal_bounds`] (not).
#[inline(always)]
pub fn bounds_widened<S: EventSink>(
    q: &FxQuadric,
    widen: bool,
    u: &Units,
    sink: &mut S,
) -> (i128, i128) {
    let (lo, hi) = if u.ops.child64 {
        let (lo, hi) = bounds_sums64(q, widen);
        let d = &u.ops.bounds_dir;
        if let (Some((l, il)), Some((h, ih))) = (d.apply64(lo, false), d.apply64(hi, true)) {
            // Neither end overflowed: both counted in one step.
            let inexact = il as u32 | (ih as u32) << 1;
            sink.record_words(u.bounds.id, &[l, h], inexact, u.bounds.fmt.overflow);
            return (l as i128, h as i128);
        }
        (lo as i128, hi as i128)
    } else {
        let a = q.a.map(i128::from);
        let mut spread = 0i128;
        for v in q.b {
            spread += (v as i128).abs();
        }
        for v in [a[3], a[4], a[5]] {
            spread += 2 * v.abs();
        }
        if widen {
            spread += q.err as i128;
        }
        let neg: i128 = a[..3].iter().map(|&v| v.min(0)).sum();
        let pos: i128 = a[..3].iter().map(|&v| v.max(0)).sum();
        let c = q.c as i128;
        (c + neg - spread, c + pos + spread)
    };
    // The adder tree is exact (docs/FIXED_POINT.md, "Widths that are exact"); the result is
    // rounded outward into the bounds word (lo down, hi up), with its overflow mode.
    let lo = counted(&u.bounds, u.ops.bounds_dir.apply(lo, false), sink);
    let hi = counted(&u.bounds, u.ops.bounds_dir.apply(hi, true), sink);
    (lo, hi)
}

/// `v` (a raw word of format `vf`) rounded into `out` toward −∞ (`up` false) or +∞, with
/// `out`'s overflow mode. Outward rounding keeps an interval conservative whatever the
/// formats; the format's `rounding` field is required to be `Truncate` (= toward −∞) for
/// the words that use this (`arch.rs`).
pub fn directed(v: i128, vf: &QFormat, out: &QFormat, up: bool) -> (i128, Status) {
    // The 64-bit path (formats of fewer than 64 bits, shifts inside an i64, no overflow),
    // without preparing the i128 range first; anything else as [`Directed`] does it.
    let d = vf.frac_bits as i32 - out.frac_bits as i32;
    let t = out.total_bits as u32;
    if let Ok(x) = i64::try_from(v) {
        if (1..64).contains(&t) && d.unsigned_abs() <= 62 {
            let r = if d <= 0 {
                let n = d.unsigned_abs();
                (x.unsigned_abs().leading_zeros() > n).then_some((x << n, false))
            } else {
                let m = (1i64 << d) - 1;
                let s = if up { x.checked_add(m) } else { Some(x) };
                s.map(|s| (s >> d, x & m != 0))
            };
            if let Some((w, inexact)) = r {
                let fits = if out.signed {
                    let top = w >> (t - 1);
                    top == 0 || top == -1
                } else {
                    w >> t == 0
                };
                if fits {
                    return (
                        w as i128,
                        Status {
                            overflow: false,
                            inexact,
                        },
                    );
                }
            }
        }
    }
    Directed::new(vf, out).apply_wide(v, up)
}

/// [`directed`] written out on i128 words, the reference the prepared [`Directed`] (and so
/// [`directed`]) is tested against.
#[cfg(test)]
fn directed_reference(v: i128, vf: &QFormat, out: &QFormat, up: bool) -> (i128, Status) {
    let d = vf.frac_bits as i32 - out.frac_bits as i32;
    if d <= 0 {
        // A finer output: an exact left shift (clamped far beyond any word, so it overflows).
        let n = (-d) as u32;
        let w = if v == 0 {
            0
        } else if bitlen(v) + n >= 126 {
            v.signum() << 125
        } else {
            v << n
        };
        return fit(w, out);
    }
    let d = d.min(120) as u32;
    let m = (1i128 << d) - 1;
    let inexact = v & m != 0;
    let w = if up { v + m } else { v } >> d;
    let (r, st) = fit(w, out);
    (
        r,
        Status {
            overflow: st.overflow,
            inexact: st.inexact || inexact,
        },
    )
}

/// [`directed`] from format `vf` into `out`, prepared once (the shift and the range of `out`
/// fixed at setup): the interval adders' rounding into the bounds word.
#[derive(Debug, Clone, Copy)]
pub struct Directed {
    d: i32,
    min: i128,
    max: i128,
    /// `out`'s range clamped to i64 (a 64-bit unsigned maximum becomes `i64::MAX`: every
    /// non-negative i64 is then in range), for the 64-bit path.
    min64: i64,
    max64: i64,
    out: QFormat,
}

impl Directed {
    pub fn new(vf: &QFormat, out: &QFormat) -> Directed {
        let (min, max) = (out.min_raw(), out.max_raw());
        Directed {
            d: vf.frac_bits as i32 - out.frac_bits as i32,
            min,
            max,
            min64: min.max(i64::MIN as i128) as i64,
            max64: max.min(i64::MAX as i128) as i64,
            out: *out,
        }
    }

    /// `directed(v, vf, out, up)`.
    #[inline]
    pub fn apply(&self, v: i128, up: bool) -> (i128, Status) {
        if let Ok(x) = i64::try_from(v) {
            if let Some((w, inexact)) = self.apply64(x, up) {
                return (
                    w as i128,
                    Status {
                        overflow: false,
                        inexact,
                    },
                );
            }
        }
        self.apply_wide(v, up)
    }

    /// The 64-bit path of [`Directed::apply`]: the word and whether it is inexact, when the
    /// shift of `v` stays inside an i64 and the result is in `out`'s range (no overflow);
    /// None otherwise ([`Directed::apply`] then takes the i128 path, which also resolves the
    /// overflow).
    #[inline(always)]
    pub fn apply64(&self, v: i64, up: bool) -> Option<(i64, bool)> {
        let (w, inexact) = if self.d <= 0 {
            // Exact left shift: |v| < 2^(63 − n) keeps it inside an i64 (and far from the
            // i128 path's clamp at 2^125).
            let n = self.d.unsigned_abs();
            if n >= 63 || v.unsigned_abs().leading_zeros() <= n {
                return None;
            }
            (v << n, false)
        } else {
            if self.d > 62 {
                return None;
            }
            let d = self.d as u32;
            let m = (1i64 << d) - 1;
            let t = if up { v.checked_add(m)? } else { v };
            (t >> d, v & m != 0)
        };
        (w >= self.min64 && w <= self.max64).then_some((w, inexact))
    }

    /// [`Directed::apply`] on i128 words (out of line).
    #[cold]
    #[inline(never)]
    fn apply_wide(&self, v: i128, up: bool) -> (i128, Status) {
        let (w, inexact) = if self.d <= 0 {
            let n = (-self.d) as u32;
            let w = if v == 0 {
                0
            } else if bitlen(v) + n >= 126 {
                v.signum() << 125
            } else {
                v << n
            };
            (w, false)
        } else {
            let d = self.d.min(120) as u32;
            let m = (1i128 << d) - 1;
            (if up { v + m } else { v } >> d, v & m != 0)
        };
        if w >= self.min && w <= self.max {
            return (
                w,
                Status {
                    overflow: false,
                    inexact,
                },
            );
        }
        let (r, st) = fit(w, &self.out);
        (
            r,
            Status {
                overflow: st.overflow,
                inexact,
            },
        )
    }
}

/// A raw value at `out`'s binary point, put into `out`'s range by its overflow mode.
fn fit(v: i128, out: &QFormat) -> (i128, Status) {
    if out.contains_raw(v) {
        return (v, Status::default());
    }
    let st = Status {
        overflow: true,
        inexact: false,
    };
    match out.overflow {
        vv_fixed::Overflow::Saturate => (if v < 0 { out.min_raw() } else { out.max_raw() }, st),
        vv_fixed::Overflow::Wrap => {
            let t = out.total_bits as u32;
            let m = v & ((1i128 << t) - 1);
            let r = if out.signed && m >= 1i128 << (t - 1) {
                m - (1i128 << t)
            } else {
                m
            };
            (r, st)
        }
    }
}

/// Sign test on a range.
pub fn classify(lo: i128, hi: i128) -> Class {
    if hi < 0 {
        Class::Outside
    } else if lo >= 0 {
        Class::Inside
    } else {
        Class::Crossing
    }
}

/// `v >> n` rounded up or down (v ≥ 0), on 64-bit words.
#[inline(always)]
fn shr_dir64(v: u64, n: u32, up: bool) -> (u64, bool) {
    if n >= 64 {
        return ((up && v > 0) as u64, v != 0);
    }
    let q = v >> n;
    let inexact = v & ((1u64 << n) - 1) != 0;
    (q + (up && inexact) as u64, inexact)
}

/// One perturbation term `factor · max(x, 0)³` bounded in direction `up` (upper bound if true),
/// where x is a raw word with `x_frac` fraction bits of the perturbation's quadric at exponent
/// `k`, returned as a raw `pert_align` word at the base quadric's exponent `k0`. `factor` =
/// fᵢ·w⁴ (one end of its range, a `pert_factor` mantissa from the w unit, `datapath::w4`).
/// x ≤ 0 (R = 0), a zero factor and an unbounded one make no product and count nothing.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn perturbation_term<S: EventSink>(
    x: i128,
    x_frac: i32,
    k: i32,
    factor: Factor,
    up: bool,
    k0: i32,
    u: &Units,
    sink: &mut S,
) -> i128 {
    if x <= 0 {
        return 0;
    }
    let (fac, neg) = match factor {
        Factor::Finite { mag, neg } => (mag, neg),
        // An unbounded w⁴ (node reaching the eye plane): the bound is the format's end.
        Factor::Unbounded { neg } => return unbounded_term(up, neg, u),
    };
    if fac.m == 0 {
        return 0;
    }
    term_product(x, x_frac, k, fac, neg, up, k0, u, sink)
}

/// [`perturbation_term`] of an unbounded factor: the end of the `pert_align` word (out of
/// line: rare, and its range is not worked out on the usual path).
#[inline(never)]
fn unbounded_term(up: bool, neg: bool, u: &Units) -> i128 {
    // Round the magnitude up when the signed result is to be rounded up and positive.
    let m = if up != neg {
        u.pert_align.fmt.max_raw()
    } else {
        0
    };
    if neg {
        -m
    } else {
        m
    }
}

/// The product of [`perturbation_term`] for x > 0 and a non-zero finite factor: mantissas of
/// at most 30 bits (`arch.rs`), so m³ is a 128-bit product of 64-bit words and the rest fits
/// 64 bits.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn term_product<S: EventSink>(
    x: i128,
    x_frac: i32,
    k: i32,
    fac: Mant,
    neg: bool,
    up: bool,
    k0: i32,
    u: &Units,
    sink: &mut S,
) -> i128 {
    // Round the magnitude up when the signed result is to be rounded up and positive, etc.
    let mag_up = up != neg;
    let out = u.pert_align.fmt;
    let fmax = out.max_raw();
    let finish = |m: i128| if neg { -m } else { m };
    let p = u.cfg.pert.frac_bits as u32;
    let pf = u.pert_factor.fmt.frac_bits as u32;
    let (m, sh, i1) = mantissa(x, p, mag_up);
    // m³ < 2^(3p) ≤ 2^90, rounded once to p bits (2p ≤ 60).
    let cube = (m * m) as u128 * m as u128;
    let m3 = (cube >> (2 * p)) as u64;
    let i2 = cube & ((1u128 << (2 * p)) - 1) != 0;
    let m3 = m3 + (mag_up && i2) as u64;
    // |factor| = fm·2^fe with fm of pf bits.
    let (fm, fe) = (fac.m as u64, fac.e - pf as i32);
    // fm·m3 ≤ 2^(pf + p) ≤ 2^60: exact, then rounded once to p bits.
    let (pm, i4) = shr_dir64(fm * m3, pf, mag_up);
    u.pert.count(
        pm as i128,
        Status {
            overflow: false,
            inexact: i1 | i2 | i4,
        },
        sink,
    );
    // term = pm·2^(2p + pf + fe + 3sh − 3·x_frac − 3k) in real units; as a raw word at the
    // output's binary point and q₀'s exponent k0 it is pm·2^e:
    let e = 2 * p as i32 + pf as i32 + fe + 3 * sh - 3 * x_frac + out.frac_bits as i32 - 3 * k + k0;
    let (mag, st) = if pm == 0 {
        (0, Status::default())
    } else if e >= 0 {
        let pm = pm as i128;
        if bitlen(pm) as i64 + e as i64 > out.total_bits as i64 - 1 {
            // Beyond the word: saturated (outward) or wrapped, per its mode.
            match out.overflow {
                vv_fixed::Overflow::Saturate => (
                    fmax,
                    Status {
                        overflow: true,
                        inexact: false,
                    },
                ),
                vv_fixed::Overflow::Wrap if e as u32 >= out.total_bits as u32 => (
                    0,
                    Status {
                        overflow: true,
                        inexact: false,
                    },
                ),
                vv_fixed::Overflow::Wrap => fit(pm << e, &out),
            }
        } else {
            (pm << e, Status::default())
        }
    } else {
        let (r, inexact) = shr_dir64(pm, (-e) as u32, mag_up);
        (
            r as i128,
            Status {
                overflow: false,
                inexact,
            },
        )
    };
    u.pert_align.count(finish(mag), st, sink);
    finish(mag)
}

/// Range of the free form F = q₀ + Σ fᵢ·w⁴·R(qᵢ) over the node, in the bounds format at q₀'s
/// exponent. `q[0]` is the base, `q[i+1]` perturbation i with `factors[i]` = the range of
/// fᵢ·w⁴ over the node (ordered lo ≤ hi, from `w4::factor_range`). R is monotone, so each term's ends follow from its
/// quadric's ends and the factor's sign; every rounding is outward.
pub fn free_form_range<S: EventSink>(
    q: &[FxQuadric],
    factors: &[(Factor, Factor)],
    u: &Units,
    sink: &mut S,
) -> (i128, i128) {
    free_form_range_widened(q, factors, true, u, sink)
}

/// [`free_form_range`] with every quadric's range widened by its error register (`widen`,
/// conservative) or not (the nominal range of the final decision, see [`nominal_bounds`]).
pub fn free_form_range_widened<S: EventSink>(
    q: &[FxQuadric],
    factors: &[(Factor, Factor)],
    widen: bool,
    u: &Units,
    sink: &mut S,
) -> (i128, i128) {
    if S::TALLIES {
        return free_form_range_tallied(q, factors, widen, u, sink);
    }
    let (mut lo, mut hi) = bounds_widened(&q[0], widen, u, sink);
    if factors.is_empty() {
        return (lo, hi);
    }
    let k0 = q[0].exp;
    let bf = u.bounds.fmt;
    let xf = bf.frac_bits as i32;
    // The running sums start in the bounds word and continue in pert_align's.
    let first = &u.ops.pert_add;
    let next = first.same_format();
    for (i, &(flo, fhi)) in factors.iter().enumerate() {
        let (l, h) = bounds_widened(&q[i + 1], widen, u, sink);
        let k = q[i + 1].exp;
        // amp ≥ 0: lo += flo·R(l), hi += fhi·R(h); amp < 0: lo += flo·R(h), hi += fhi·R(l).
        // Both ends ≤ 0: R = 0 at both, no term (and nothing counted, as perturbation_term).
        let (tl, th) = if l <= 0 && h <= 0 {
            (0, 0)
        } else if !flo.is_negative() {
            (
                perturbation_term(l, xf, k, flo, false, k0, u, sink),
                perturbation_term(h, xf, k, fhi, true, k0, u, sink),
            )
        } else {
            (
                perturbation_term(h, xf, k, flo, false, k0, u, sink),
                perturbation_term(l, xf, k, fhi, true, k0, u, sink),
            )
        };
        let add = if i == 0 { first } else { &next };
        lo = counted(&u.pert_align, add.apply(lo, tl, false), sink);
        hi = counted(&u.pert_align, add.apply(hi, th, true), sink);
    }
    (lo, hi)
}

/// [`free_form_range_widened`] for a sink that only counts (`EventSink::TALLIES`): the same
/// words and the same report. A perturbation whose quadric is ≤ 0 over the node (R = 0 at
/// both ends, the usual case: most perturbations are far from most nodes) adds zero to both
/// running sums; once the sums are `pert_align` words (after the first adder, or at once
/// when the first adder neither aligns nor rounds and the bounds word's range lies inside
/// `pert_align`'s), adding zero gives the same word back, exact and in range, whose range
/// is already recorded (a range is a max, a min and an OR). Such adds are only counted, all
/// at once at the end of the call.
#[inline(never)]
fn free_form_range_tallied<S: EventSink>(
    q: &[FxQuadric],
    factors: &[(Factor, Factor)],
    widen: bool,
    u: &Units,
    sink: &mut S,
) -> (i128, i128) {
    debug_assert!(S::TALLIES);
    let (mut lo, mut hi) = bounds_widened(&q[0], widen, u, sink);
    if factors.is_empty() {
        return (lo, hi);
    }
    let k0 = q[0].exp;
    let (bf, pf) = (u.bounds.fmt, u.pert_align.fmt);
    let xf = bf.frac_bits as i32;
    let first = &u.ops.pert_add;
    let next = first.same_format();
    // Whether the sums are pert_align words already recorded (so adding zero is a count).
    let mut aligned = false;
    let first_exact = first.is_plain()
        && bf.signed
        && bf.min_raw() >= pf.min_raw()
        && bf.max_raw() <= pf.max_raw();
    let mut zero_adds = 0u64;
    for (i, pq) in q[1..=factors.len()].iter().enumerate() {
        let (l, h) = bounds_widened(pq, widen, u, sink);
        if l <= 0 && h <= 0 {
            if aligned {
                zero_adds += 2;
                continue;
            }
            if first_exact {
                // lo + 0 = lo, in pert_align's range and exact: counted as the adder counts.
                sink.record_words(u.pert_align.id, &[lo as i64, hi as i64], 0, pf.overflow);
                aligned = true;
                continue;
            }
        }
        let (k, (flo, fhi)) = (pq.exp, factors[i]);
        let (tl, th) = if l <= 0 && h <= 0 {
            (0, 0)
        } else if !flo.is_negative() {
            (
                perturbation_term(l, xf, k, flo, false, k0, u, sink),
                perturbation_term(h, xf, k, fhi, true, k0, u, sink),
            )
        } else {
            (
                perturbation_term(h, xf, k, flo, false, k0, u, sink),
                perturbation_term(l, xf, k, fhi, true, k0, u, sink),
            )
        };
        let add = if aligned { &next } else { first };
        lo = counted(&u.pert_align, add.apply(lo, tl, false), sink);
        hi = counted(&u.pert_align, add.apply(hi, th, true), sink);
        aligned = true;
    }
    if zero_adds > 0 {
        sink.record_exact_ops(u.pert_align.id, zero_adds, pf.overflow);
    }
    (lo, hi)
}

/// a (format fa) + b (format `out`) rounded toward −∞ or +∞ into `out`:
/// `AddDirected::new(fa, out).apply(a, b, up)`.
#[cfg(test)]
fn add_directed(a: i128, fa: &QFormat, b: i128, out: &QFormat, up: bool) -> (i128, Status) {
    // Align both at the finer binary point (exact in i128 for these widths), then round once.
    let fine = fa.frac_bits.max(out.frac_bits);
    let sa = (fine - fa.frac_bits) as u32;
    let sb = (fine - out.frac_bits) as u32;
    let sum = (a << sa.min(60)) + (b << sb.min(60));
    directed(sum, &QFormat::signed(64, fine), out, up)
}

/// The adder of a perturbation term into the free form's running sum, a (format fa) + b
/// (format `out`) rounded toward −∞ or +∞ into `out`, prepared for its two formats: both
/// aligned at the finer binary point (shifts `sa`, `sb`), the sum rounded by `d` bits and put
/// into `out`'s range (`min`, `max`) by its overflow mode — what `directed` does with the sum
/// as a 64-bit word at that point. Prepared once per pipeline (`Ops::pert_add`).
#[derive(Debug, Clone, Copy)]
pub struct AddDirected {
    sa: u32,
    sb: u32,
    d: u32,
    /// No alignment and no rounding (sa = sb = d = 0): the sum as it is.
    plain: bool,
    min: i128,
    max: i128,
    out: QFormat,
}

impl AddDirected {
    pub fn new(fa: &QFormat, out: &QFormat) -> AddDirected {
        let fine = fa.frac_bits.max(out.frac_bits);
        let sa = (fine - fa.frac_bits) as u32;
        let sb = (fine - out.frac_bits) as u32;
        let d = (fine as i32 - out.frac_bits as i32).clamp(0, 120) as u32;
        AddDirected {
            sa: sa.min(60),
            sb: sb.min(60),
            d,
            plain: sa.min(60) == 0 && sb.min(60) == 0 && d == 0,
            min: out.min_raw(),
            max: out.max_raw(),
            out: *out,
        }
    }

    /// Whether it neither aligns nor rounds (the sum as it is when in range).
    #[inline]
    pub fn is_plain(&self) -> bool {
        self.plain
    }

    /// `AddDirected::new(out, out)`: no alignment, no rounding.
    #[inline]
    pub fn same_format(&self) -> AddDirected {
        AddDirected {
            sa: 0,
            sb: 0,
            d: 0,
            plain: true,
            ..*self
        }
    }

    /// `add_directed(a, fa, b, out, up)` for the formats it was prepared for.
    #[inline(always)]
    pub fn apply(&self, a: i128, b: i128, up: bool) -> (i128, Status) {
        if self.plain {
            // In range, the sum is below 2^64: no clamp applies, nothing rounds.
            let v = a + b;
            if v >= self.min && v <= self.max {
                return (v, Status::default());
            }
        }
        self.apply_general(a, b, up)
    }

    /// [`AddDirected::apply`] with alignment, rounding or overflow (out of line: its shift
    /// masks are not worked out on the usual path).
    #[inline(never)]
    fn apply_general(&self, a: i128, b: i128, up: bool) -> (i128, Status) {
        let v = (a << self.sa) + (b << self.sb);
        let (w, inexact) = if self.d == 0 {
            // An exact left shift by 0, clamped far beyond any word as `directed` does.
            let w = if v != 0 && bitlen(v) >= 126 {
                v.signum() << 125
            } else {
                v
            };
            (w, false)
        } else {
            let m = (1i128 << self.d) - 1;
            (if up { v + m } else { v } >> self.d, v & m != 0)
        };
        if w >= self.min && w <= self.max {
            return (
                w,
                Status {
                    overflow: false,
                    inexact,
                },
            );
        }
        let (r, st) = fit(w, &self.out);
        (
            r,
            Status {
                overflow: st.overflow,
                inexact: st.inexact || inexact,
            },
        )
    }
}

/// F at the node's centre (u = 0: every quadric's c), for the inside-weighting of leaf
/// segments and the choice among crossing opaque objects. `factors[i]` = fᵢ·w⁴ at the centre
/// (the lower end of its range at the centre point, from `w4::factor_range`).
pub fn free_form_centre<S: EventSink>(
    q: &[FxQuadric],
    factors: &[Factor],
    u: &Units,
    sink: &mut S,
) -> i128 {
    let f = u.freeform.fmt;
    let cf = u.coeff.fmt;
    let pf = u.pert_align.fmt;
    let mut v = counted(
        &u.freeform,
        arith::requantise(q[0].c as i128, &cf, &f),
        sink,
    );
    for (i, &a) in factors.iter().enumerate() {
        let c = counted(
            &u.freeform,
            arith::requantise(q[i + 1].c as i128, &cf, &f),
            sink,
        );
        let xf = f.frac_bits as i32;
        let t = perturbation_term(c, xf, q[i + 1].exp, a, false, q[0].exp, u, sink);
        v = counted(&u.freeform, arith::add(v, &f, t, &pf, &f), sink);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::ArchConfig;
    use glam::DVec3;
    use proptest::prelude::*;
    use vv_fixed::DatapathRegistry;
    use vv_scene::quadric::r_cubed;

    fn units(arch: &ArchConfig) -> (Units, DatapathRegistry) {
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&arch.datapath, &mut reg).unwrap();
        (u, reg)
    }

    fn arb_local() -> impl Strategy<Value = LocalQuadric> {
        (
            prop::array::uniform6(-100.0f64..100.0),
            prop::array::uniform3(-100.0f64..100.0),
            -100.0f64..100.0,
        )
            .prop_map(|(a, b, c)| LocalQuadric { a, b, c })
    }

    fn arb_half() -> impl Strategy<Value = [Half; 3]> {
        (0usize..3, 0usize..8).prop_map(|(kind, oct)| {
            let s = |bit: usize| {
                if oct >> bit & 1 == 1 {
                    Half::Upper
                } else {
                    Half::Lower
                }
            };
            match kind {
                0 => [s(0), s(1), s(2)],
                1 => [Half::Keep, Half::Keep, s(2)],
                _ => [s(0), s(1), Half::Keep],
            }
        })
    }

    fn to_golden(h: [Half; 3]) -> ([f64; 3], [f64; 3]) {
        let s = h.map(|x| if x == Half::Keep { 1.0 } else { 0.5 });
        let sg = h.map(|x| match x {
            Half::Keep => 0.0,
            Half::Lower => -0.5,
            Half::Upper => 0.5,
        });
        (s, sg)
    }

    #[test]
    fn exact_child_update_matches_golden() {
        let (u, mut reg) = units(&ArchConfig::baseline());
        let l = LocalQuadric {
            a: [4.0, -2.0, 1.0, 0.5, -0.25, 0.75],
            b: [1.0, -3.0, 2.0],
            c: -1.5,
        };
        let mut q = quantise(&l, &u, &mut reg);
        let mut g = l;
        assert_eq!(q.err, 0, "dyadic coefficients quantise exactly");
        for h in [
            [Half::Lower, Half::Upper, Half::Lower],
            [Half::Keep, Half::Keep, Half::Upper],
            [Half::Upper, Half::Upper, Half::Keep],
        ] {
            q = child(&q, h, &u, &mut reg);
            let (s, sg) = to_golden(h);
            g = g.child(s, sg);
        }
        let back = q.to_f64(&u.coeff.fmt);
        assert_eq!(back, g, "shifts and adds are exact on dyadic input");
        assert_eq!(q.err, 0);
        // The largest coefficient sits right under the guard bits.
        let len = q.coefs().iter().map(|&v| bitlen(v as i128)).max().unwrap();
        assert_eq!(len, top_bit(&u));
    }

    proptest! {
        /// Over a whole random descent, the fixed-point range of q (and of a free form) always
        /// contains the f64 value at a point of the node, unless an overflow was counted.
        #[test]
        fn interval_test_is_conservative(l in arb_local(), path in prop::collection::vec(arb_half(), 1..24),
                                         pick in prop::collection::vec(prop::array::uniform3(-1.0f64..1.0), 24),
                                         narrow in any::<bool>(), pert in arb_local(), amp in -50.0f64..50.0) {
            let arch = if narrow { ArchConfig::narrow() } else { ArchConfig::baseline() };
            let (u, mut reg) = units(&arch);
            let mut q = quantise(&l, &u, &mut reg);
            let mut p = quantise(&pert, &u, &mut reg);
            let (mut g, mut gp) = (l, pert);
            for (d, h) in path.iter().enumerate() {
                q = child(&q, *h, &u, &mut reg);
                p = child(&p, *h, &u, &mut reg);
                let (s, sg) = to_golden(*h);
                g = g.child(s, sg);
                gp = gp.child(s, sg);
                let x = DVec3::from(pick[d]);
                let v = g.eval(x);
                let (lo, hi) = bounds(&q, &u, &mut reg);
                let scale = u.coeff.fmt.resolution() * 2f64.powi(-q.exp);
                let overflowed = reg.iter().any(|(n, _, c)| c.overflows > 0 && n != "pert_align");
                let tol = 1e-9 * (1.0 + v.abs());
                prop_assert!(overflowed || (lo as f64 * scale <= v + tol && v - tol <= hi as f64 * scale),
                    "depth {d}: {} <= {v} <= {}", lo as f64 * scale, hi as f64 * scale);
                // The free form with one perturbation: the sign test must agree with every
                // point's sign (saturation of a loose term bound keeps the sign, so here only
                // coefficient overflows excuse a miss).
                let fv = v + amp * r_cubed(gp.eval(x));
                let f = super::super::w4::factors_of_f64(amp, amp, &u);
                let (flo, fhi) = free_form_range(&[q, p], &[f], &u, &mut reg);
                let overflowed = reg.iter().any(|(n, _, c)| c.overflows > 0 && n != "pert_align");
                let ftol = 1e-9 * (1.0 + fv.abs() + (amp * r_cubed(gp.eval(x))).abs());
                prop_assert!(overflowed || fv < ftol || fhi >= 0, "depth {d}: F = {fv} > 0 but hi < 0");
                prop_assert!(overflowed || fv > -ftol || flo < 0, "depth {d}: F = {fv} < 0 but lo >= 0");
                let clean = reg.iter().all(|(_, _, c)| c.overflows == 0);
                prop_assert!(!clean || (flo as f64 * scale <= fv + ftol && fv - ftol <= fhi as f64 * scale),
                    "depth {d}: F {} <= {fv} <= {}", flo as f64 * scale, fhi as f64 * scale);
            }
        }
    }

    proptest! {
        /// The prepared rounding of the interval adders is `directed`, both directions, any
        /// formats of the arch range, values at and beyond the formats' edges.
        #[test]
        fn prepared_directed_is_directed(t in 1u8..=64, signed in any::<bool>(), wrap in any::<bool>(),
                                         vfrac in -20i8..=60, ofrac in -20i8..=60, v in any::<i64>(),
                                         k in 0u32..70, up in any::<bool>()) {
            let o = if wrap { vv_fixed::Overflow::Wrap } else { vv_fixed::Overflow::Saturate };
            let out = QFormat::new(t, ofrac, signed, vv_fixed::Rounding::Truncate, o).unwrap();
            let vf = QFormat::signed(64, vfrac);
            let op = Directed::new(&vf, &out);
            for x in [v as i128, (v as i128) >> k.min(63), (v as i128) << k.min(60), out.min_raw(), out.max_raw(), 0,
                      out.min_raw() - 1, out.max_raw() + 1, i64::MAX as i128, i64::MIN as i128] {
                let want = directed_reference(x, &vf, &out, up);
                prop_assert_eq!(op.apply(x, up), want);
                prop_assert_eq!(directed(x, &vf, &out, up), want);
                // The 64-bit path, where it answers, answers the same (never an overflow).
                if let Some((w, inexact)) = i64::try_from(x).ok().and_then(|x| op.apply64(x, up)) {
                    prop_assert_eq!((w as i128, false, inexact), (want.0, want.1.overflow, want.1.inexact));
                }
            }
        }

        /// The child update and the interval sums on i64 words (chosen at setup for
        /// coefficient words of at most 57 bits beside the sign) give the i128 code's words,
        /// status counts, error bound and ranges.
        #[test]
        fn child_i64_equals_child_i128(l in arb_local(), path in prop::collection::vec(arb_half(), 1..24),
                                       narrow in any::<bool>(), renorm in any::<bool>(), bits in 16u8..=58,
                                       mode in 0u8..6) {
            let mut arch = if narrow { ArchConfig::narrow() } else { ArchConfig::baseline() };
            arch.datapath.renormalise = renorm;
            arch.datapath.coeff.total_bits = bits;
            // Every rounding and overflow mode of the coefficient word (each its own batched
            // rounding in `Requant::apply_words`).
            let c = &mut arch.datapath.coeff;
            c.rounding = [vv_fixed::Rounding::Truncate, vv_fixed::Rounding::HalfUp, vv_fixed::Rounding::HalfEven][mode as usize % 3];
            if mode >= 3 {
                c.overflow = vv_fixed::Overflow::Wrap;
            }
            let (u, mut reg) = units(&arch);
            prop_assert!(u.ops.child64);
            let mut wide = u.clone();
            wide.ops.child64 = false;
            let (mut r64, mut r128, mut rsh) = (reg.clone(), reg.clone(), reg.clone());
            let mut q = quantise(&l, &u, &mut reg);
            let mut p = q;
            let mut o = q;
            for (d, h) in path.iter().enumerate() {
                // The expansion's shared A' (for this child's halved axes, or now and then for
                // other ones, which `child_shared` must notice) gives the same child too.
                let halved = if d % 5 == 4 { [true, false, true] } else { h.map(|x| x != Half::Keep) };
                let sa = shared_a(&o, halved, &u);
                o = child_shared(&o, &sa, *h, &u, &mut rsh);
                q = child(&q, *h, &u, &mut r64);
                p = child(&p, *h, &wide, &mut r128);
                prop_assert_eq!(q, p);
                prop_assert_eq!(o, q);
                prop_assert_eq!(bounds(&q, &u, &mut r64), bounds(&p, &wide, &mut r128));
                prop_assert_eq!(nominal_bounds(&q, &u, &mut r64), nominal_bounds(&p, &wide, &mut r128));
            }
            let c64 = r64.counters(u.coeff.id).unwrap();
            let c128 = r128.counters(u.coeff.id).unwrap();
            prop_assert_eq!(c64, c128);
            // The words counted in one step (`record_words`) leave the same ranges, and the
            // interval adders the same counts, as counting each word.
            prop_assert_eq!(r64.range(u.coeff.id), r128.range(u.coeff.id));
            prop_assert_eq!(r64.counters(u.bounds.id), r128.counters(u.bounds.id));
            prop_assert_eq!(r64.range(u.bounds.id), r128.range(u.bounds.id));
            prop_assert_eq!(rsh.counters(u.coeff.id), r128.counters(u.coeff.id));
            prop_assert_eq!(rsh.range(u.coeff.id), r128.range(u.coeff.id));
        }
    }

    /// The tallied child update (a counting sink's path) leaves the registry and the
    /// quadric of `child`, also where words overflow (the fallback) and renormalise.
    #[test]
    fn tallied_child_equals_child() {
        for (renorm, wrap) in [(false, false), (false, true), (true, false)] {
            let mut arch = ArchConfig::narrow();
            arch.datapath.renormalise = renorm;
            if wrap {
                arch.datapath.coeff.overflow = vv_fixed::Overflow::Wrap;
            }
            let (u, mut reg) = units(&arch);
            let l = LocalQuadric {
                a: [90.0; 6],
                b: [90.0; 3],
                c: 90.0,
            };
            let mut q = quantise(&l, &u, &mut reg);
            let mut t = q;
            let mut treg = reg.clone();
            for d in 0..10 {
                let h = match d % 4 {
                    3 => [Half::Lower, Half::Upper, Half::Keep],
                    _ => [Half::Upper; 3],
                };
                let mut s = shared_a(&t, h.map(|x| x != Half::Keep), &u);
                let mut tally = vv_fixed::Tally::default();
                t = child_tallied(&t, &mut s, h, &u, &mut treg, &mut tally);
                record_shared_range(&s, &mut tally);
                treg.record_tally(u.coeff.id, &tally, u.coeff.fmt.overflow);
                q = child(&q, h, &u, &mut reg);
                assert_eq!(t, q, "depth {d}");
            }
            assert_eq!(treg.counters(u.coeff.id), reg.counters(u.coeff.id));
            assert_eq!(treg.range(u.coeff.id), reg.range(u.coeff.id));
            assert!(renorm || reg.counters(u.coeff.id).unwrap().overflows > 0);
        }
    }

    /// The pixel ray's child update of a counting expansion leaves the quadric and the
    /// registry of `child`, with and without renormalisation, where words overflow (the
    /// fallback) and for a quadric that is not a ray.
    #[test]
    fn ray_child_equals_child() {
        for (renorm, narrow) in [(true, false), (false, false), (true, true), (false, true)] {
            let mut arch = if narrow {
                ArchConfig::narrow()
            } else {
                ArchConfig::baseline()
            };
            arch.datapath.renormalise = renorm;
            let (u, reg) = units(&arch);
            for (i, l) in [
                LocalQuadric {
                    a: [1.0, 2.0, 3.5, 0.5, -0.25, 0.75],
                    b: [1.0, -3.0, 2.25],
                    c: -1.5,
                },
                LocalQuadric {
                    a: [0.0, 0.0, -90.0, 0.0, 0.0, 0.0],
                    b: [0.0, 0.0, 90.0],
                    c: 90.0,
                },
                LocalQuadric {
                    a: [0.0, 0.0, 1e-3, 0.0, 0.0, 0.0],
                    b: [0.0, 0.0, -7.0],
                    c: 0.3,
                },
            ]
            .iter()
            .enumerate()
            {
                let mut r1 = reg.clone();
                let q0 = quantise(l, &u, &mut r1);
                let q0 = if i == 0 && narrow {
                    q0
                } else {
                    centre_ray(&q0)
                };
                let mut r2 = r1.clone();
                let (mut p, mut q) = (q0, q0);
                for d in 0..14 {
                    let sz = [Half::Lower, Half::Upper, Half::Upper, Half::Keep][d % 4];
                    let mut tally = vv_fixed::Tally::default();
                    p = ray_child_tallied(&p, sz, &u, &mut r1, &mut tally);
                    r1.record_tally(u.coeff.id, &tally, u.coeff.fmt.overflow);
                    q = child(&q, [Half::Keep, Half::Keep, sz], &u, &mut r2);
                    assert_eq!(p, q, "{i} depth {d}");
                }
                assert_eq!(r1, r2, "{i}");
            }
        }
    }

    #[test]
    fn too_narrow_coefficients_overflow_loudly() {
        // No renormalisation and a tiny word: the quadric does not fit and it is counted.
        let mut arch = ArchConfig::narrow();
        arch.datapath.renormalise = false;
        let (u, mut reg) = units(&arch);
        let l = LocalQuadric {
            a: [90.0, 90.0, 90.0, 90.0, 90.0, 90.0],
            b: [90.0, 90.0, 90.0],
            c: 90.0,
        };
        let mut q = quantise(&l, &u, &mut reg);
        for _ in 0..8 {
            q = child(&q, [Half::Upper; 3], &u, &mut reg);
        }
        let c = reg.counters(u.coeff.id).unwrap();
        assert!(c.overflows > 0 && c.saturations == c.overflows, "{c:?}");
        // A wrapping format fails the same way, counted as wraps.
        arch.datapath.coeff.overflow = vv_fixed::Overflow::Wrap;
        let (u, mut reg) = units(&arch);
        let mut q = quantise(&l, &u, &mut reg);
        for _ in 0..8 {
            q = child(&q, [Half::Upper; 3], &u, &mut reg);
        }
        let c = reg.counters(u.coeff.id).unwrap();
        assert!(c.wraps > 0 && c.wraps == c.overflows, "{c:?}");
        // With renormalisation the same descent holds its values.
        arch.datapath.renormalise = true;
        let (u, mut reg) = units(&arch);
        let mut q = quantise(&l, &u, &mut reg);
        for _ in 0..8 {
            q = child(&q, [Half::Upper; 3], &u, &mut reg);
        }
        assert_eq!(reg.counters(u.coeff.id).unwrap().overflows, 0);
    }
}

/// The quadric and its child update, renormalisation and interval sums as they were written
/// on `i128` words (before the 64-bit words, the prepared roundings and the shared A'), with
/// every rounding done by `vv_fixed::arith::exact`: the reference the fast code is checked
/// against, word for word and event for event.
#[cfg(test)]
pub(crate) mod exact128 {
    use super::{directed_reference, FxQuadric, Half, Units, ERR_MAX, WEIGHT};
    use vv_fixed::arith::exact as ar;
    use vv_fixed::{EventSink, QFormat};

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct Q128 {
        pub a: [i128; 6],
        pub b: [i128; 3],
        pub c: i128,
        pub exp: i32,
        pub err: u64,
    }

    impl Q128 {
        pub fn of(q: &FxQuadric) -> Q128 {
            Q128 {
                a: q.a.map(i128::from),
                b: q.b.map(i128::from),
                c: q.c as i128,
                exp: q.exp,
                err: q.err,
            }
        }

        fn coefs(&self) -> [i128; 10] {
            let a = &self.a;
            [
                a[0], a[1], a[2], a[3], a[4], a[5], self.b[0], self.b[1], self.b[2], self.c,
            ]
        }

        fn from_coefs(v: [i128; 10], exp: i32, err: u64) -> Q128 {
            Q128 {
                a: [v[0], v[1], v[2], v[3], v[4], v[5]],
                b: [v[6], v[7], v[8]],
                c: v[9],
                exp,
                err,
            }
        }
    }

    fn top_bit(u: &Units) -> u32 {
        u.cfg.coeff.total_bits as u32 - 1 - u.cfg.coeff_guard_bits as u32
    }

    pub fn child<S: EventSink>(q: &Q128, halves: [Half; 3], u: &Units, sink: &mut S) -> Q128 {
        let a = &q.a;
        let full = [[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]];
        let two_sigma = halves.map(|h| match h {
            Half::Keep => 0i128,
            Half::Lower => -1,
            Half::Upper => 1,
        });
        let halved = halves.map(|h| h != Half::Keep);
        let mut t = [0i128; 3];
        for j in 0..3 {
            for k in 0..3 {
                t[j] += full[j][k] * two_sigma[k];
            }
        }
        let sh = |j: usize| if halved[j] { 1u32 } else { 0 };
        let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
        let mut exact = [0i128; 10];
        for (i, &(j, k)) in pairs.iter().enumerate() {
            exact[i] = (a[i] * 8) >> (sh(j) + sh(k));
        }
        for j in 0..3 {
            exact[6 + j] = ((t[j] + q.b[j]) * 8) >> sh(j);
        }
        let mut c8 = q.c * 8;
        for j in 0..3 {
            c8 += two_sigma[j] * 2 * (t[j] + 2 * q.b[j]);
        }
        exact[9] = c8;
        let fmt = u.coeff.fmt;
        let at3 = QFormat::signed(64, fmt.frac_bits.saturating_add(3));
        let mut out = [0i128; 10];
        let mut err = q.err;
        for k in 0..10 {
            let (r, st) = ar::requantise(exact[k], &at3, &fmt);
            u.coeff.count(r, st, sink);
            if st.inexact {
                err += WEIGHT[k];
            }
            out[k] = r;
        }
        let c = Q128::from_coefs(out, q.exp, err.min(ERR_MAX));
        if u.cfg.renormalise {
            renormalise(&c, u, sink)
        } else {
            c
        }
    }

    pub fn renormalise<S: EventSink>(q: &Q128, u: &Units, sink: &mut S) -> Q128 {
        let v = q.coefs();
        let len = 128
            - v.iter()
                .fold(0u128, |m, &x| m | x.unsigned_abs())
                .leading_zeros();
        if len == 0 {
            return *q;
        }
        let target = top_bit(u);
        let fmt = u.coeff.fmt;
        if len < target {
            let n = target - len;
            let err = if n >= 60 {
                ERR_MAX
            } else {
                (q.err << n).min(ERR_MAX)
            };
            Q128::from_coefs(v.map(|x| x << n), q.exp + n as i32, err)
        } else if len > target {
            let n = len - target;
            let mut err = q.err.div_ceil(1u64 << n.min(62));
            let mut out = [0i128; 10];
            for k in 0..10 {
                let (r, st) = ar::shr(v[k], &fmt, n, &fmt);
                u.coeff.count(r, st, sink);
                if st.inexact {
                    err += WEIGHT[k];
                }
                out[k] = r;
            }
            Q128::from_coefs(out, q.exp - n as i32, err.min(ERR_MAX))
        } else {
            *q
        }
    }

    pub fn bounds_widened<S: EventSink>(
        q: &Q128,
        widen: bool,
        u: &Units,
        sink: &mut S,
    ) -> (i128, i128) {
        let a = &q.a;
        let mut spread = 0i128;
        for v in q.b {
            spread += v.abs();
        }
        for v in [a[3], a[4], a[5]] {
            spread += 2 * v.abs();
        }
        if widen {
            spread += q.err as i128;
        }
        let neg: i128 = a[..3].iter().map(|&v| v.min(0)).sum();
        let pos: i128 = a[..3].iter().map(|&v| v.max(0)).sum();
        let (lo, hi) = (q.c + neg - spread, q.c + pos + spread);
        let (cf, bf) = (u.coeff.fmt, u.bounds.fmt);
        let (l, sl) = directed_reference(lo, &cf, &bf, false);
        u.bounds.count(l, sl, sink);
        let (h, sh) = directed_reference(hi, &cf, &bf, true);
        u.bounds.count(h, sh, sink);
        (l, h)
    }
}

#[cfg(test)]
mod words64_equal_exact128 {
    use super::exact128::{self, Q128};
    use super::*;
    use crate::arch::ArchConfig;
    use crate::datapath::w4::EventLog;
    use proptest::prelude::*;
    use vv_fixed::{DatapathRegistry, Overflow, Rounding};

    /// A coefficient word of any width `vv_fixed` allows (2..=64 bits: the arch allows at
    /// most 48, wider ones take the i128 intermediates), at least one integer bit, every
    /// rounding and overflow mode; a guard in its allowed range; renormalisation or not;
    /// a random signed bounds word.
    fn arb_arch() -> impl Strategy<Value = ArchConfig> {
        (
            8u8..=64,
            0u8..=60,
            0u8..3,
            any::<bool>(),
            2u8..=16,
            any::<bool>(),
            (8u8..=64, 0u8..=60, any::<bool>()),
        )
            .prop_map(|(t, f, r, wrap, g, renorm, (bt, bfr, bwrap))| {
                let mut arch = ArchConfig::baseline();
                let d = &mut arch.datapath;
                let rounding =
                    [Rounding::Truncate, Rounding::HalfUp, Rounding::HalfEven][r as usize];
                let ov = |w: bool| {
                    if w {
                        Overflow::Wrap
                    } else {
                        Overflow::Saturate
                    }
                };
                d.coeff = QFormat::new(t, (f % (t - 1)) as i8, true, rounding, ov(wrap)).unwrap();
                d.coeff_guard_bits = g.min(t - 6).max(2);
                d.renormalise = renorm;
                d.bounds = QFormat::new(bt, (bfr % bt) as i8, true, Rounding::Truncate, ov(bwrap))
                    .unwrap();
                arch
            })
    }

    fn arb_half() -> impl Strategy<Value = [Half; 3]> {
        (0usize..4, 0usize..8).prop_map(|(kind, oct)| {
            let s = |bit: usize| {
                if oct >> bit & 1 == 1 {
                    Half::Upper
                } else {
                    Half::Lower
                }
            };
            match kind {
                0 | 1 => [s(0), s(1), s(2)],
                2 => [Half::Keep, Half::Keep, s(2)],
                _ => [s(0), s(1), Half::Keep],
            }
        })
    }

    /// A raw word of format `f` of a random length (every shift occurs), or one of its ends.
    fn word(v: i64, len: u32, f: &QFormat) -> i64 {
        match len {
            0 => f.min_raw() as i64,
            1 => f.max_raw() as i64,
            _ => {
                let len = len.min(f.total_bits as u32);
                v >> (64 - len)
            }
        }
    }

    fn units(arch: &ArchConfig) -> Units {
        Units::new(&arch.datapath, &mut DatapathRegistry::new()).unwrap()
    }

    proptest! {
        /// A descent from random coefficient words: `child`, `child_shared` (with the
        /// expansion's shared A', sometimes made for other halved axes) and the interval
        /// sums give the i128 reference's words, error bound, exponent and ordered events.
        #[test]
        fn descent_equals_the_i128_reference(arch in arb_arch(), raw in prop::array::uniform10((any::<i64>(), 0u32..=64)),
                                             err in 0u64..64, path in prop::collection::vec(arb_half(), 1..16)) {
            let u = units(&arch);
            let f = u.coeff.fmt;
            let v = raw.map(|(x, l)| word(x, l, &f));
            let mut q = FxQuadric::from_coefs(v, 0, err);
            let mut o = q;
            let mut r = Q128::of(&q);
            for (d, h) in path.iter().enumerate() {
                let halved = if d % 5 == 4 { [true, false, true] } else { h.map(|x| x != Half::Keep) };
                let (mut fast, mut shared, mut slow) = (EventLog::default(), EventLog::default(), EventLog::default());
                let sa = shared_a(&o, halved, &u);
                o = child_shared(&o, &sa, *h, &u, &mut shared);
                q = child(&q, *h, &u, &mut fast);
                r = exact128::child(&r, *h, &u, &mut slow);
                prop_assert_eq!(Q128::of(&q), r);
                prop_assert_eq!(Q128::of(&o), r);
                prop_assert_eq!(&fast, &slow);
                prop_assert_eq!(&shared, &slow);
                for widen in [false, true] {
                    let (mut fast, mut slow) = (EventLog::default(), EventLog::default());
                    prop_assert_eq!(bounds_widened(&q, widen, &u, &mut fast),
                                    exact128::bounds_widened(&r, widen, &u, &mut slow));
                    prop_assert_eq!(&fast, &slow);
                }
            }
        }

        /// Renormalisation of random words (any growth, short and long right shifts, left
        /// shifts, words at the format's ends) equals the i128 reference.
        #[test]
        fn renormalise_equals_the_i128_reference(arch in arb_arch(), raw in prop::array::uniform10((any::<i64>(), 0u32..=64)),
                                                 err in 0u64..(1 << 61), exp in -80i32..80) {
            let mut arch = arch;
            arch.datapath.renormalise = true;
            let u = units(&arch);
            let v = raw.map(|(x, l)| word(x, l, &u.coeff.fmt));
            let q = FxQuadric::from_coefs(v, exp, err.min(ERR_MAX));
            let (mut fast, mut slow) = (EventLog::default(), EventLog::default());
            let a = renormalise(&q, &u, &mut fast);
            let b = exact128::renormalise(&Q128::of(&q), &u, &mut slow);
            prop_assert_eq!(Q128::of(&a), b);
            prop_assert_eq!(&fast, &slow);
        }
    }

    /// The setup decision: the validated widths take the i64 update, wider words the i128
    /// intermediates (and the test above covers both).
    #[test]
    fn the_i64_update_is_chosen_for_every_allowed_width() {
        for t in 8..=48u8 {
            let mut arch = ArchConfig::baseline();
            arch.datapath.coeff.total_bits = t;
            arch.datapath.coeff.frac_bits = (t / 2) as i8;
            arch.datapath.coeff_guard_bits = 2;
            assert!(arch.validate().is_ok(), "{t} bits");
            assert!(units(&arch).ops.child64);
        }
        let mut arch = ArchConfig::baseline();
        arch.datapath.coeff.total_bits = 59;
        assert!(!units(&arch).ops.child64);
    }
}

/// The perturbation term and the free form's range as they were written on `i128` words
/// (before the 64-bit words and the prepared adders): the reference the fast code is checked
/// against, bit for bit and event for event.
#[cfg(test)]
mod exact {
    use super::{add_directed, bitlen, bounds_widened, fit, FxQuadric, Units};
    use crate::datapath::counted;
    use crate::datapath::w4::exact::mantissa;
    use crate::datapath::w4::Factor;
    use vv_fixed::{EventSink, Status};

    fn shr_dir(v: i128, n: u32, up: bool) -> (i128, bool) {
        if n >= 127 {
            return (if up && v > 0 { 1 } else { 0 }, v != 0);
        }
        let q = v >> n;
        let inexact = v & ((1i128 << n) - 1) != 0;
        (if up && inexact { q + 1 } else { q }, inexact)
    }

    #[allow(clippy::too_many_arguments)]
    pub fn perturbation_term<S: EventSink>(
        x: i128,
        x_frac: i32,
        k: i32,
        factor: Factor,
        up: bool,
        k0: i32,
        u: &Units,
        sink: &mut S,
    ) -> i128 {
        let neg = factor.is_negative();
        let mag_up = up != neg;
        let out = u.pert_align.fmt;
        let fmax = out.max_raw();
        let finish = |m: i128| if neg { -m } else { m };
        let fac = match factor {
            Factor::Finite { mag, .. } => mag,
            Factor::Unbounded { .. } => {
                return if x <= 0 {
                    0
                } else {
                    finish(if mag_up { fmax } else { 0 })
                }
            }
        };
        if x <= 0 || fac.m == 0 {
            return 0;
        }
        let p = u.cfg.pert.frac_bits as u32;
        let pf = u.pert_factor.fmt.frac_bits as u32;
        let (m, sh, i1) = mantissa(x, p, mag_up);
        let (m3, i2) = shr_dir(m * m * m, 2 * p, mag_up);
        let (fm, fe) = (fac.m as i128, fac.e - pf as i32);
        let (pm, i4) = shr_dir(fm * m3, pf, mag_up);
        u.pert.count(
            pm,
            Status {
                overflow: false,
                inexact: i1 | i2 | i4,
            },
            sink,
        );
        let e =
            2 * p as i32 + pf as i32 + fe + 3 * sh - 3 * x_frac + out.frac_bits as i32 - 3 * k + k0;
        let (mag, st) = if pm == 0 {
            (0, Status::default())
        } else if e >= 0 {
            if bitlen(pm) as i64 + e as i64 > out.total_bits as i64 - 1 {
                match out.overflow {
                    vv_fixed::Overflow::Saturate => (
                        fmax,
                        Status {
                            overflow: true,
                            inexact: false,
                        },
                    ),
                    vv_fixed::Overflow::Wrap if e as u32 >= out.total_bits as u32 => (
                        0,
                        Status {
                            overflow: true,
                            inexact: false,
                        },
                    ),
                    vv_fixed::Overflow::Wrap => fit(pm << e, &out),
                }
            } else {
                (pm << e, Status::default())
            }
        } else {
            let (r, inexact) = shr_dir(pm, (-e) as u32, mag_up);
            (
                r,
                Status {
                    overflow: false,
                    inexact,
                },
            )
        };
        u.pert_align.count(finish(mag), st, sink);
        finish(mag)
    }

    pub fn free_form_range_widened<S: EventSink>(
        q: &[FxQuadric],
        factors: &[(Factor, Factor)],
        widen: bool,
        u: &Units,
        sink: &mut S,
    ) -> (i128, i128) {
        let (mut lo, mut hi) = bounds_widened(&q[0], widen, u, sink);
        let k0 = q[0].exp;
        let bf = u.bounds.fmt;
        let xf = bf.frac_bits as i32;
        let f = u.pert_align.fmt;
        let mut sf = bf;
        for (i, &(flo, fhi)) in factors.iter().enumerate() {
            let (l, h) = bounds_widened(&q[i + 1], widen, u, sink);
            let k = q[i + 1].exp;
            let (tl, th) = if !flo.is_negative() {
                (
                    perturbation_term(l, xf, k, flo, false, k0, u, sink),
                    perturbation_term(h, xf, k, fhi, true, k0, u, sink),
                )
            } else {
                (
                    perturbation_term(h, xf, k, flo, false, k0, u, sink),
                    perturbation_term(l, xf, k, fhi, true, k0, u, sink),
                )
            };
            lo = counted(&u.pert_align, add_directed(lo, &sf, tl, &f, false), sink);
            hi = counted(&u.pert_align, add_directed(hi, &sf, th, &f, true), sink);
            sf = f;
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod fast_equals_exact {
    use super::*;
    use crate::arch::ArchConfig;
    use crate::datapath::w4::{EventLog, Factor, Mant};
    use proptest::prelude::*;
    use vv_fixed::{DatapathRegistry, Overflow, Rounding};

    fn arb_word() -> impl Strategy<Value = QFormat> {
        (2u8..=64, -20i8..=40, any::<bool>()).prop_map(|(t, f, wrap)| {
            let o = if wrap {
                Overflow::Wrap
            } else {
                Overflow::Saturate
            };
            let f = f.min(t as i8 - 1);
            QFormat::new(t, f, true, Rounding::Truncate, o).unwrap()
        })
    }

    /// A factor end from raw draws: unbounded, zero or a mantissa of `pf` bits.
    fn factor_of(pf: u32, (m, kind, e, neg): (u64, u8, i32, bool)) -> Factor {
        let top = 1u64 << (pf - 1);
        match kind {
            0 => Factor::Unbounded { neg },
            1 => Factor::Finite {
                mag: Mant::ZERO,
                neg,
            },
            _ => Factor::Finite {
                mag: Mant {
                    m: (top | (m & (top - 1))) as i64,
                    e,
                },
                neg,
            },
        }
    }

    /// A raw value of a word of `t` bits, of a random length (so every mantissa shift occurs).
    fn raw_of(v: i64, len: u32, t: u8) -> i128 {
        let len = len.min(t as u32);
        if len == 0 {
            0
        } else {
            (v >> (64 - len)) as i128
        }
    }

    proptest! {
        /// The prepared adder equals `add_directed` (alignment, outward rounding, saturation
        /// and wrapping) on random formats and operands at and beyond their ends.
        #[test]
        fn prepared_adder_is_add_directed(fa in arb_word(), out in arb_word(), a in any::<i64>(), b in any::<i64>(),
                                          la in 0u32..=64, lb in 0u32..=64, up in any::<bool>()) {
            let op = AddDirected::new(&fa, &out);
            let a = raw_of(a, la, fa.total_bits);
            let b = raw_of(b, lb, out.total_bits);
            for (x, y) in [(a, b), (fa.min_raw(), out.min_raw()), (fa.max_raw(), out.max_raw()), (a, out.max_raw()), (fa.min_raw(), b)] {
                prop_assert_eq!(op.apply(x, y, up), add_directed(x, &fa, y, &out, up));
                prop_assert_eq!(op.same_format().apply(y, y, up), add_directed(y, &out, y, &out, up));
                prop_assert_eq!(AddDirected::new(&out, &out).apply(y, b, up), add_directed(y, &out, b, &out, up));
            }
        }

        /// The perturbation term on 64-bit words gives the i128 code's word and counts the
        /// same events, on every mantissa width, random pert_align words (saturating and
        /// wrapping), random operands and exponents.
        #[test]
        fn perturbation_term_equals_the_i128_code(p in 4u8..=30, pf in 4u8..=30, out in arb_word(),
                                                 x in any::<i64>(), len in 0u32..=64, x_frac in -20i32..40,
                                                 k in -40i32..40, k0 in -40i32..40, up in any::<bool>(),
                                                 draws in prop::collection::vec((any::<u64>(), 0u8..8, -30i32..30, any::<bool>()), 8)) {
            let mut arch = ArchConfig::baseline();
            arch.datapath.pert = QFormat::unsigned(p, p as i8);
            arch.datapath.pert_factor = QFormat::unsigned(pf, pf as i8);
            arch.datapath.pert_align = out;
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            let x = raw_of(x, len, 64);
            for &d in &draws {
                let f = factor_of(pf as u32, d);
                let (mut fast, mut slow) = (EventLog::default(), EventLog::default());
                let a = perturbation_term(x, x_frac, k, f, up, k0, &u, &mut fast);
                let b = exact::perturbation_term(x, x_frac, k, f, up, k0, &u, &mut slow);
                prop_assert_eq!(a, b, "{:?}", f);
                prop_assert_eq!(&fast, &slow);
            }
        }

        /// The free form's range equals the i128 code's (words and events) over random
        /// descents with up to three perturbations, baseline and narrow words, widened or not.
        #[test]
        fn free_form_range_equals_the_i128_code(l in arb_local(), perts in prop::collection::vec(arb_local(), 0..=3),
                                                path in prop::collection::vec(arb_half(), 0..12),
                                                narrow in any::<bool>(), widen in any::<bool>(),
                                                amps in prop::collection::vec((-50.0f64..50.0, 0.0f64..4.0, any::<bool>()), 3)) {
            let arch = if narrow { ArchConfig::narrow() } else { ArchConfig::baseline() };
            let (u, mut reg) = units(&arch);
            let mut q: Vec<FxQuadric> = std::iter::once(&l).chain(&perts).map(|x| quantise(x, &u, &mut reg)).collect();
            let factors: Vec<(Factor, Factor)> = amps[..perts.len()].iter().map(|&(a, w, inf)| {
                let hi = if inf { f64::INFINITY.copysign(a) } else { a * (1.0 + w) };
                let (lo, hi) = if a < 0.0 { (hi, a) } else { (a, hi) };
                crate::datapath::w4::factors_of_f64(lo, hi, &u)
            }).collect();
            for h in std::iter::once(None).chain(path.iter().map(Some)) {
                if let Some(h) = h {
                    for x in q.iter_mut() {
                        *x = child(x, *h, &u, &mut reg);
                    }
                }
                let (mut fast, mut slow) = (EventLog::default(), EventLog::default());
                let a = free_form_range_widened(&q, &factors, widen, &u, &mut fast);
                let b = exact::free_form_range_widened(&q, &factors, widen, &u, &mut slow);
                prop_assert_eq!(a, b);
                prop_assert_eq!(&fast, &slow);
                // A counting sink takes the tallied path: the same words and report.
                let (mut tallied, mut each) = (reg.clone(), reg.clone());
                prop_assert_eq!(free_form_range_widened(&q, &factors, widen, &u, &mut tallied), a);
                prop_assert_eq!(free_form_range_widened(&q, &factors, widen, &u, &mut EachWord(&mut each)), a);
                prop_assert_eq!(tallied, each);
            }
        }
    }

    fn units(arch: &ArchConfig) -> (Units, DatapathRegistry) {
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&arch.datapath, &mut reg).unwrap();
        (u, reg)
    }

    /// A registry fed one event at a time (not `TALLIES`): the word-by-word paths.
    struct EachWord<'a>(&'a mut DatapathRegistry);

    impl EventSink for EachWord<'_> {
        fn record(&mut self, dp: vv_fixed::DpId, raw: i128, st: Status, mode: Overflow) {
            self.0.record(dp, raw, st, mode);
        }
    }

    fn arb_local() -> impl Strategy<Value = vv_ref::LocalQuadric> {
        (
            prop::array::uniform6(-100.0f64..100.0),
            prop::array::uniform3(-100.0f64..100.0),
            -100.0f64..100.0,
        )
            .prop_map(|(a, b, c)| vv_ref::LocalQuadric { a, b, c })
    }

    fn arb_half() -> impl Strategy<Value = [Half; 3]> {
        (0usize..8).prop_map(|oct| {
            let s = |bit: usize| {
                if oct >> bit & 1 == 1 {
                    Half::Upper
                } else {
                    Half::Lower
                }
            };
            [s(0), s(1), s(2)]
        })
    }
}
