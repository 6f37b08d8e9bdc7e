//! Raw-level arithmetic: every operation forms the exact mathematical result
//! first and then rounds and overflows once, into an explicitly given result
//! format. A single rounding is what a hardware datapath with a wide enough
//! internal adder/multiplier does, and it makes results independent of how
//! the simulator happens to associate intermediate steps.
//!
//! Raw inputs must be in range of their formats (as [`crate::Fx`]
//! guarantees); for out-of-range raws the result is unspecified but the code
//! still never panics (all intermediate arithmetic wraps).
//!
//! Two paths, one semantics. Every public operation first tries the *fast
//! path*: when the result format's words fit an `i64` (every signed format,
//! unsigned ones below 64 bits: [`QFormat::fits_i64`]) and the operands and
//! the exact intermediate value fit an `i64` too, the whole operation runs in
//! 64-bit integers (the common hardware case: no i128 shifts or compares).
//! Anything else — a wide product, an alignment or rounding shift of 64 bits
//! or more, a left shift that overflows — falls through to the *exact path*
//! (`i128`, then 256 bits), which is the reference: the module [`exact`]
//! exposes it, and the proptest `fast_path_equals_exact_path` in
//! `tests/arith_props.rs` checks the two agree bit for bit (raw word and
//! [`Status`]) on random formats and operands, every rounding and overflow
//! mode, at the edges of the ranges.

use crate::format::{Overflow, QFormat, Rounding};
use crate::wide::I256;
use core::cmp::Ordering;

/// What happened while producing one result.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Status {
    /// The rounded exact result was outside the result format's range (and
    /// was therefore saturated or wrapped, per the format's overflow mode).
    pub overflow: bool,
    /// Non-zero bits were dropped by rounding.
    pub inexact: bool,
}

impl Status {
    #[inline]
    pub fn merge(self, o: Status) -> Status {
        Status {
            overflow: self.overflow | o.overflow,
            inexact: self.inexact | o.inexact,
        }
    }
}

/// Shift amounts beyond this behave identically (all bits in or out), so
/// clamping keeps frac arithmetic in i32 without changing any result.
pub(crate) const SHIFT_CLAMP: u32 = 1024;

#[inline]
fn wrap_bits(low: u128, out: &QFormat) -> i128 {
    let t = out.bits();
    let m = low & ((1u128 << t) - 1);
    if out.signed && (m >> (t - 1)) & 1 == 1 {
        m as i128 - (1i128 << t)
    } else {
        m as i128
    }
}

/// Applies the overflow mode. `exact` is the rounded result if it fits i128;
/// `neg` its sign; `low` the low 128 bits of its two's-complement form.
#[inline(always)]
fn finish(
    out: &QFormat,
    exact: Option<i128>,
    neg: bool,
    low: u128,
    inexact: bool,
) -> (i128, Status) {
    if let Some(q) = exact {
        if q >= out.min_raw() && q <= out.max_raw() {
            return (
                q,
                Status {
                    overflow: false,
                    inexact,
                },
            );
        }
    }
    let r = match out.overflow {
        Overflow::Saturate => {
            if neg {
                out.min_raw()
            } else {
                out.max_raw()
            }
        }
        Overflow::Wrap => wrap_bits(low, out),
    };
    (
        r,
        Status {
            overflow: true,
            inexact,
        },
    )
}

#[inline]
fn round_up(mode: Rounding, rem_vs_half: Ordering, q_odd: bool, rem_zero: bool) -> bool {
    if rem_zero {
        return false;
    }
    match mode {
        Rounding::Truncate => false,
        Rounding::HalfUp => rem_vs_half != Ordering::Less,
        Rounding::HalfEven => {
            rem_vs_half == Ordering::Greater || (rem_vs_half == Ordering::Equal && q_odd)
        }
    }
}

/// Requantises the exact value `v * 2^(-frac)` into `out`.
#[inline]
pub(crate) fn requant_i128(v: i128, frac: i32, out: &QFormat) -> (i128, Status) {
    let d = out.frac() as i64 - frac as i64;
    if d == 0 {
        // same binary point: only the range check (the common hardware case)
        return finish(out, Some(v), v < 0, v as u128, false);
    }
    if v == 0 {
        // zero is representable in every format
        return (0, Status::default());
    }
    if d >= 0 {
        let d = d.min(SHIFT_CLAMP as i64) as u32;
        let lz = v.unsigned_abs().leading_zeros();
        if lz >= d + 2 {
            let q = v << d;
            finish(out, Some(q), q < 0, q as u128, false)
        } else {
            let low = if d < 128 { (v << d) as u128 } else { 0 };
            finish(out, None, v < 0, low, false)
        }
    } else {
        let n = (-d).min(SHIFT_CLAMP as i64) as u32;
        if n >= 128 {
            // |v| <= 2^127 <= 2^(n-1): the quotient is in [-1/2, 1/2), and
            // only -1/2 itself (v = i128::MIN, n = 128) is a tie, which both
            // nearest modes send to 0.
            let q = if v < 0 && out.rounding == Rounding::Truncate {
                -1
            } else {
                0
            };
            return finish(out, Some(q), q < 0, q as u128, true);
        }
        let q = v >> n;
        let rem = (v as u128) & ((1u128 << n) - 1);
        let half = 1u128 << (n - 1);
        let q = if round_up(out.rounding, rem.cmp(&half), q & 1 == 1, rem == 0) {
            q + 1
        } else {
            q
        };
        finish(out, Some(q), q < 0, q as u128, rem != 0)
    }
}

/// Requantises the exact 256-bit value `v * 2^(-frac)` into `out`.
pub(crate) fn requant_wide(v: I256, frac: i32, out: &QFormat) -> (i128, Status) {
    if let Some(x) = v.to_i128() {
        return requant_i128(x, frac, out);
    }
    // |v| >= 2^127 from here on.
    let d = out.frac() as i64 - frac as i64;
    let neg = v.is_neg();
    if d >= 0 {
        let d = d.min(SHIFT_CLAMP as i64) as u32;
        return finish(out, None, neg, v.shl(d).lo, false);
    }
    let n = (-d).min(SHIFT_CLAMP as i64) as u32;
    if n >= 256 {
        // Our wide values stay below 2^250 in magnitude: |quotient| < 1/2.
        let q = if neg && out.rounding == Rounding::Truncate {
            -1
        } else {
            0
        };
        return finish(out, Some(q), q < 0, q as u128, true);
    }
    let q = v.sar(n);
    let rem = v.low_bits(n);
    let half = I256::from_i128(1).shl(n - 1);
    let rem_zero = rem.is_zero();
    let q = if round_up(out.rounding, rem.cmp_nonneg(half), q.lo & 1 == 1, rem_zero) {
        q.add(I256::from_i128(1))
    } else {
        q
    };
    finish(out, q.to_i128(), q.is_neg(), q.lo, !rem_zero)
}

/// The exact path alone (i128, then 256 bits): the reference the fast path
/// is checked against. Same signatures and results as the functions of
/// [`crate::arith`].
pub mod exact {
    use super::*;

    /// Requantises the raw word `a` of format `fa` into `out`.
    #[inline]
    pub fn requantise(a: i128, fa: &QFormat, out: &QFormat) -> (i128, Status) {
        requant_i128(a, fa.frac(), out)
    }

    /// Aligns two raws to their common (finer) fraction; the i128 path covers
    /// alignment shifts up to 62, which is every pair of formats whose
    /// `frac_bits` differ by less than 63.
    #[inline]
    pub(crate) fn add_exact(a: i128, fa: i32, b: i128, fb: i32, out: &QFormat) -> (i128, Status) {
        if fa == fb && fb == out.frac() {
            // one binary point throughout: the plain adder plus a range check
            let v = a.wrapping_add(b);
            return finish(out, Some(v), v < 0, v as u128, false);
        }
        let g = fa.max(fb);
        let da = (g - fa) as u32;
        let db = (g - fb) as u32;
        if da.max(db) <= 62 {
            requant_i128((a << da).wrapping_add(b << db), g, out)
        } else {
            let s = I256::from_i128(a).shl(da).add(I256::from_i128(b).shl(db));
            requant_wide(s, g, out)
        }
    }

    /// `a + b` into `out`.
    #[inline]
    pub fn add(a: i128, fa: &QFormat, b: i128, fb: &QFormat, out: &QFormat) -> (i128, Status) {
        add_exact(a, fa.frac(), b, fb.frac(), out)
    }

    /// `a - b` into `out`.
    #[inline]
    pub fn sub(a: i128, fa: &QFormat, b: i128, fb: &QFormat, out: &QFormat) -> (i128, Status) {
        add_exact(a, fa.frac(), b.wrapping_neg(), fb.frac(), out)
    }

    /// `a * b` into `out`; the full double-width product is kept.
    #[inline]
    pub fn mul(a: i128, fa: &QFormat, b: i128, fb: &QFormat, out: &QFormat) -> (i128, Status) {
        let f = fa.frac() + fb.frac();
        const LIM: i128 = 1 << 63;
        if (-LIM..LIM).contains(&a) && (-LIM..LIM).contains(&b) {
            requant_i128(a * b, f, out)
        } else {
            let mag = a.unsigned_abs().wrapping_mul(b.unsigned_abs());
            let neg = (a < 0) != (b < 0);
            requant_wide(I256::from_sign_mag(neg, mag), f, out)
        }
    }

    /// `-a` into `out`.
    #[inline]
    pub fn neg(a: i128, fa: &QFormat, out: &QFormat) -> (i128, Status) {
        requant_i128(a.wrapping_neg(), fa.frac(), out)
    }

    /// `|a|` into `out`.
    #[inline]
    pub fn abs(a: i128, fa: &QFormat, out: &QFormat) -> (i128, Status) {
        requant_i128(a.wrapping_abs(), fa.frac(), out)
    }

    /// `a * 2^n` into `out` (a left shift when `out` has `fa`'s fraction).
    #[inline]
    pub fn shl(a: i128, fa: &QFormat, n: u32, out: &QFormat) -> (i128, Status) {
        requant_i128(a, fa.frac() - n.min(SHIFT_CLAMP) as i32, out)
    }

    /// `a * 2^(-n)` into `out` (an arithmetic right shift when `out` has `fa`'s
    /// fraction; the dropped bits are rounded per `out.rounding`).
    #[inline]
    pub fn shr(a: i128, fa: &QFormat, n: u32, out: &QFormat) -> (i128, Status) {
        requant_i128(a, fa.frac() + n.min(SHIFT_CLAMP) as i32, out)
    }

    /// Exact comparison of values in possibly different formats.
    #[inline]
    pub fn cmp(a: i128, fa: &QFormat, b: i128, fb: &QFormat) -> Ordering {
        let (fa, fb) = (fa.frac(), fb.frac());
        let g = fa.max(fb);
        let da = (g - fa) as u32;
        let db = (g - fb) as u32;
        if da.max(db) <= 62 {
            (a << da).cmp(&(b << db))
        } else {
            I256::from_i128(a).shl(da).cmp(I256::from_i128(b).shl(db))
        }
    }
}

/// Whether the exact rounded value `v · 2^(−frac)` can be requantised into
/// `out` on the fast path: the result's words fit an i64 and the value does.
#[inline(always)]
fn fast_ok(out: &QFormat) -> bool {
    out.fits_i64()
}

/// The fast path's range of `out` (which [`fast_ok`]): (min, max) raw words.
#[inline(always)]
fn range64(out: &QFormat) -> (i64, i64) {
    let t = out.bits();
    if out.signed {
        let min = i64::MIN >> (64 - t);
        (min, !min)
    } else {
        // t < 64 (fits_i64)
        (0, (u64::MAX >> (64 - t)) as i64)
    }
}

/// Overflow handling on the fast path (same as [`finish`] for values that
/// fit an i64).
#[inline(always)]
fn finish64(out: &QFormat, q: i64, inexact: bool) -> (i128, Status) {
    let (min, max) = range64(out);
    if q >= min && q <= max {
        return (
            q as i128,
            Status {
                overflow: false,
                inexact,
            },
        );
    }
    let r = match out.overflow {
        Overflow::Saturate => {
            if q < 0 {
                min
            } else {
                max
            }
        }
        Overflow::Wrap => {
            let t = out.bits();
            if out.signed {
                (q << (64 - t)) >> (64 - t)
            } else {
                q & max
            }
        }
    };
    (
        r as i128,
        Status {
            overflow: true,
            inexact,
        },
    )
}

/// The fast requantisation of `v · 2^(−frac)` into `out`, or None when the
/// exact path must do it (a shift of 63 bits or more, a left shift that
/// leaves the i64). Only called when [`fast_ok`]`(out)`.
#[inline(always)]
fn requant64(v: i64, frac: i32, out: &QFormat) -> Option<(i128, Status)> {
    let d = out.frac() as i64 - frac as i64;
    if d == 0 {
        return Some(finish64(out, v, false));
    }
    if v == 0 {
        return Some((0, Status::default()));
    }
    if d > 0 {
        if d >= 63 || (v.unsigned_abs().leading_zeros() as i64) <= d {
            return None;
        }
        return Some(finish64(out, v << d, false));
    }
    let n = -d;
    if n >= 63 {
        return None;
    }
    let n = n as u32;
    let q = v >> n;
    let rem = (v as u64) & ((1u64 << n) - 1);
    let half = 1u64 << (n - 1);
    let q = if round_up(out.rounding, rem.cmp(&half), q & 1 == 1, rem == 0) {
        q + 1
    } else {
        q
    };
    Some(finish64(out, q, rem != 0))
}

/// Requantisation with the fast path first (what every public operation
/// ends in).
#[inline(always)]
pub(crate) fn requant(v: i128, frac: i32, out: &QFormat) -> (i128, Status) {
    if fast_ok(out) {
        if let Ok(v) = i64::try_from(v) {
            if let Some(r) = requant64(v, frac, out) {
                return r;
            }
        }
    }
    requant_i128(v, frac, out)
}

/// `x · 2^s` when it stays inside an i64.
#[inline(always)]
fn shl64(x: i64, s: u32) -> Option<i64> {
    (s < 63 && x.unsigned_abs().leading_zeros() > s).then(|| x << s)
}

/// Requantises the raw word `a` of format `fa` into `out`.
#[inline]
pub fn requantise(a: i128, fa: &QFormat, out: &QFormat) -> (i128, Status) {
    requant(a, fa.frac(), out)
}

/// `a + b` (aligned to the finer fraction) on the fast path, or None.
#[inline(always)]
fn add64(a: i128, fa: i32, b: i128, fb: i32, out: &QFormat) -> Option<(i128, Status)> {
    if !fast_ok(out) {
        return None;
    }
    let (a, b) = (i64::try_from(a).ok()?, i64::try_from(b).ok()?);
    let g = fa.max(fb);
    let v = shl64(a, (g - fa) as u32)?.checked_add(shl64(b, (g - fb) as u32)?)?;
    requant64(v, g, out)
}

/// `a + b` into `out`.
#[inline]
pub fn add(a: i128, fa: &QFormat, b: i128, fb: &QFormat, out: &QFormat) -> (i128, Status) {
    let (fa, fb) = (fa.frac(), fb.frac());
    add64(a, fa, b, fb, out).unwrap_or_else(|| exact::add_exact(a, fa, b, fb, out))
}

/// `a - b` into `out`.
#[inline]
pub fn sub(a: i128, fa: &QFormat, b: i128, fb: &QFormat, out: &QFormat) -> (i128, Status) {
    let (fa, fb) = (fa.frac(), fb.frac());
    let nb = b.wrapping_neg();
    add64(a, fa, nb, fb, out).unwrap_or_else(|| exact::add_exact(a, fa, nb, fb, out))
}

/// `a * b` into `out`; the full double-width product is kept.
#[inline]
pub fn mul(a: i128, fa: &QFormat, b: i128, fb: &QFormat, out: &QFormat) -> (i128, Status) {
    if fast_ok(out) {
        if let (Ok(x), Ok(y)) = (i64::try_from(a), i64::try_from(b)) {
            if let Some(p) = x.checked_mul(y) {
                if let Some(r) = requant64(p, fa.frac() + fb.frac(), out) {
                    return r;
                }
            }
        }
    }
    exact::mul(a, fa, b, fb, out)
}

/// `-a` into `out`.
#[inline]
pub fn neg(a: i128, fa: &QFormat, out: &QFormat) -> (i128, Status) {
    requant(a.wrapping_neg(), fa.frac(), out)
}

/// `|a|` into `out`.
#[inline]
pub fn abs(a: i128, fa: &QFormat, out: &QFormat) -> (i128, Status) {
    requant(a.wrapping_abs(), fa.frac(), out)
}

/// `a * 2^n` into `out` (a left shift when `out` has `fa`'s fraction).
#[inline]
pub fn shl(a: i128, fa: &QFormat, n: u32, out: &QFormat) -> (i128, Status) {
    requant(a, fa.frac() - n.min(SHIFT_CLAMP) as i32, out)
}

/// `a * 2^(-n)` into `out` (an arithmetic right shift when `out` has `fa`'s
/// fraction; the dropped bits are rounded per `out.rounding`).
#[inline]
pub fn shr(a: i128, fa: &QFormat, n: u32, out: &QFormat) -> (i128, Status) {
    requant(a, fa.frac() + n.min(SHIFT_CLAMP) as i32, out)
}

/// Exact comparison of values in possibly different formats.
#[inline]
pub fn cmp(a: i128, fa: &QFormat, b: i128, fb: &QFormat) -> Ordering {
    exact::cmp(a, fa, b, fb)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 256-bit path must agree with the i128 path on the same value
    /// expressed with extra zero bits (v * 2^k at frac f + k).
    #[test]
    fn wide_path_agrees_with_narrow_path() {
        let outs = [
            QFormat::signed(16, 4),
            QFormat::unsigned(64, 0).with_rounding(Rounding::HalfUp),
            QFormat::signed(64, 30).with_overflow(Overflow::Wrap),
            QFormat::signed(8, -2).with_rounding(Rounding::HalfEven),
            QFormat::unsigned(3, 7)
                .with_rounding(Rounding::HalfEven)
                .with_overflow(Overflow::Wrap),
        ];
        let vals = [
            1i128,
            -1,
            3,
            -3,
            5,
            -7,
            12345,
            -99999,
            1 << 70,
            -(1 << 90),
            i64::MAX as i128,
        ];
        for out in &outs {
            for &v in &vals {
                for f in [-80, -3, 0, 1, 2, 9, 60, 130] {
                    let narrow = requant_i128(v, f, out);
                    for k in [0u32, 40, 100, 127, 150] {
                        let w = I256::from_i128(v).shl(k);
                        assert_eq!(
                            requant_wide(w, f + k as i32, out),
                            narrow,
                            "v={v} f={f} k={k} {out:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn hardware_shifts() {
        let f = QFormat::signed(8, 0).with_overflow(Overflow::Wrap);
        assert_eq!(shl(0x41, &f, 1, &f).0, -126); // 0x82
        assert_eq!(shr(-5, &f, 1, &f).0, -3); // arithmetic shift floors
        let s = f.with_overflow(Overflow::Saturate);
        assert_eq!(
            shl(0x41, &s, 1, &s),
            (
                127,
                Status {
                    overflow: true,
                    inexact: false
                }
            )
        );
        assert_eq!(
            shr(7, &s, 300, &s),
            (
                0,
                Status {
                    overflow: false,
                    inexact: true
                }
            )
        );
        assert_eq!(shl(0, &s, u32::MAX, &s).0, 0);
    }
}
