//! Operations prepared once, at setup, for one operation site: its operand and result
//! formats are fixed, so everything that depends only on the formats — whether the result
//! fits the 64-bit path at all, the alignment and rounding shifts, the result range and the
//! wrap mask — is decided when the datapath is built, not on every operation.
//!
//! [`Requant`] (requantise / shift into a format), [`Mul`] and [`Add`] (also subtract)
//! return exactly what the free functions of [`crate::arith`] return (raw word and
//! [`Status`]), which is exactly what [`crate::arith::exact`] returns:
//! `tests/fast_path.rs` checks all three against the exact path on random formats and
//! operands, every rounding and overflow mode, at the edges. Per operation only the
//! operand values are checked — that they fit an `i64`, that the product or the aligned sum
//! does not overflow it, that a left shift stays inside it — a few predicted branches that
//! fail only for operands beyond their declared formats, which then take the exact path.
//! A site whose formats cannot use the 64-bit path (a 64-bit unsigned result, a shift of 63
//! bits or more) is prepared as exact and never tries it.
//!
//! The rounding of a right shift (or none) is resolved at setup too: the mode becomes a
//! bias and an odd-bit mask, so one add decides the round-up and one unsigned compare the
//! range, with no branch on the mode (`tests/fast_path.rs` checks it against the general
//! form, `Requant::apply64_general`, as well as against the exact path).

use crate::arith::{self, Status};
use crate::format::{Overflow, QFormat, Rounding};

/// What the rounding step of a prepared requantisation is, from the formats alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Shift {
    /// Same binary point: the range check only.
    Same,
    /// Drop `n` bits (1 ≤ n ≤ 62), rounded per the result's mode.
    Right(u32),
    /// Append `n` zero bits (1 ≤ n ≤ 62) when the value leaves room for them.
    Left(u32),
    /// Never on the 64-bit path (the result format or the shift does not allow it).
    Exact,
}

/// The requantisation of an exact value `v · 2^(−frac)` into `out`, prepared: what every
/// prepared operation ends in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Requant {
    out: QFormat,
    frac: i32,
    shift: Shift,
    min: i64,
    max: i64,
    /// `max − min`: a word q is in range when `q − min` (wrapping, unsigned) is at most this.
    span: u64,
    /// The rounding of a right shift by `rs` bits (0 for [`Shift::Same`]), resolved from the
    /// mode once: `q = (v >> rs) + ((rem + bias + ((v >> rs) & odd)) >> rs)` with
    /// `rem = v & low`, `low = 2^rs − 1`, and `bias`, `odd` = 0, 0 (truncate),
    /// 2^(rs−1), 0 (half up), 2^(rs−1) − 1, 1 (half even): one add decides the round-up
    /// (rem + bias + odd < 2^(rs+1), so it never overflows), no branch on the mode.
    rs: u32,
    low: u64,
    bias: u64,
    odd: u64,
    /// 64 − total bits: the sign-extension shift of a signed wrap.
    wrap: u32,
    rounding: Rounding,
    overflow: Overflow,
}

/// The rounding mode of a right shift by `rs` resolved into the `bias` and odd-bit mask of
/// `q = (v >> rs) + ((rem + bias + ((v >> rs) & odd)) >> rs)` (module comment): shared by
/// [`Requant`] and [`crate::kern::Round`], so both round alike by construction.
pub(crate) fn rounding_bias(rs: u32, rounding: Rounding) -> (u64, u64) {
    let half = if rs > 0 { 1u64 << (rs - 1) } else { 0 };
    match rounding {
        _ if rs == 0 => (0, 0),
        Rounding::Truncate => (0, 0),
        Rounding::HalfUp => (half, 0),
        Rounding::HalfEven => (half - 1, 1),
    }
}

impl Requant {
    /// Prepares `v · 2^(−frac)` into `out` (`frac` as the arithmetic computes it: a
    /// format's clamped fraction, plus or minus a clamped shift).
    pub fn new(frac: i32, out: &QFormat) -> Requant {
        let t = out.bits();
        let (min, max) = if out.signed {
            let min = i64::MIN >> (64 - t);
            (min, !min)
        } else if t < 64 {
            (0, (u64::MAX >> (64 - t)) as i64)
        } else {
            (0, i64::MAX)
        };
        let d = out.frac() as i64 - frac as i64;
        let shift = if !out.fits_i64() || d.abs() >= 63 {
            Shift::Exact
        } else if d == 0 {
            Shift::Same
        } else if d > 0 {
            Shift::Left(d as u32)
        } else {
            Shift::Right((-d) as u32)
        };
        let rs = match shift {
            Shift::Right(n) => n,
            _ => 0,
        };
        let (bias, odd) = crate::prep::rounding_bias(rs, out.rounding);
        Requant {
            out: *out,
            frac,
            shift,
            min,
            max,
            span: max.wrapping_sub(min) as u64,
            rs,
            low: (1u64 << rs) - 1,
            bias,
            odd,
            wrap: 64 - t,
            rounding: out.rounding,
            overflow: out.overflow,
        }
    }

    /// [`arith::requantise`] from format `fa` into `out`, prepared.
    pub fn requantise(fa: &QFormat, out: &QFormat) -> Requant {
        Requant::new(fa.frac(), out)
    }

    /// [`arith::shr`] by a fixed `n` from `fa` into `out`, prepared.
    pub fn shr(fa: &QFormat, n: u32, out: &QFormat) -> Requant {
        Requant::new(fa.frac() + n.min(arith::SHIFT_CLAMP) as i32, out)
    }

    /// [`arith::shl`] by a fixed `n` from `fa` into `out`, prepared.
    pub fn shl(fa: &QFormat, n: u32, out: &QFormat) -> Requant {
        Requant::new(fa.frac() - n.min(arith::SHIFT_CLAMP) as i32, out)
    }

    /// The result format.
    pub fn out(&self) -> &QFormat {
        &self.out
    }

    /// Whether this site runs on the 64-bit path (for operands that fit it).
    pub fn is_fast(&self) -> bool {
        self.shift != Shift::Exact
    }

    /// The range check and overflow mode on a rounded 64-bit value.
    #[inline(always)]
    fn finish(&self, q: i64, inexact: bool) -> (i128, Status) {
        if q.wrapping_sub(self.min) as u64 <= self.span {
            return (
                q as i128,
                Status {
                    overflow: false,
                    inexact,
                },
            );
        }
        (
            self.overflowed(q) as i128,
            Status {
                overflow: true,
                inexact,
            },
        )
    }

    /// A rounded value outside the result's range, saturated or wrapped per its mode.
    #[inline(always)]
    fn overflowed(&self, q: i64) -> i64 {
        match self.overflow {
            Overflow::Saturate => {
                if q < 0 {
                    self.min
                } else {
                    self.max
                }
            }
            Overflow::Wrap => {
                if self.out.signed {
                    (q << self.wrap) >> self.wrap
                } else {
                    q & self.max
                }
            }
        }
    }

    /// The 64-bit path on a value that fits an i64, or None when the exact path must do it.
    #[inline(always)]
    pub(crate) fn apply64(&self, v: i64) -> Option<(i128, Status)> {
        match self.shift {
            Shift::Same | Shift::Right(_) => {
                let (q, rem) = self.round_right(v);
                Some(self.finish(q, rem != 0))
            }
            Shift::Left(n) => {
                if v.unsigned_abs().leading_zeros() <= n {
                    None
                } else {
                    Some(self.finish(v << n, false))
                }
            }
            Shift::Exact => None,
        }
    }

    /// The right shift by `rs` (0 on the same binary point) rounded per the result's mode,
    /// with the bits it dropped: the mode resolved at setup (`bias`, `odd`), no branch.
    #[inline(always)]
    fn round_right(&self, v: i64) -> (i64, u64) {
        let n = self.rs;
        let q = v >> n;
        let rem = (v as u64) & self.low;
        let up = (rem + self.bias + (q as u64 & self.odd)) >> n;
        (q + up as i64, rem)
    }

    /// The general form of the 64-bit rounding (the mode chosen per call, the range by two
    /// compares): what [`Requant::apply64`] computed before its rounding was resolved at
    /// setup, kept as the reference its proptest compares against.
    #[doc(hidden)]
    pub fn apply64_general(&self, v: i64) -> Option<(i128, Status)> {
        let fin = |q: i64, inexact: bool| {
            if q >= self.min && q <= self.max {
                return (
                    q as i128,
                    Status {
                        overflow: false,
                        inexact,
                    },
                );
            }
            (
                self.overflowed(q) as i128,
                Status {
                    overflow: true,
                    inexact,
                },
            )
        };
        match self.shift {
            Shift::Same => Some(fin(v, false)),
            Shift::Right(n) => {
                let q = v >> n;
                let rem = (v as u64) & ((1u64 << n) - 1);
                let half = 1u64 << (n - 1);
                let up = rem != 0
                    && match self.rounding {
                        Rounding::Truncate => false,
                        Rounding::HalfUp => rem >= half,
                        Rounding::HalfEven => rem > half || (rem == half && q & 1 == 1),
                    };
                Some(fin(q + up as i64, rem != 0))
            }
            Shift::Left(n) => {
                if v.unsigned_abs().leading_zeros() <= n {
                    None
                } else {
                    Some(fin(v << n, false))
                }
            }
            Shift::Exact => None,
        }
    }

    /// Rounds several values at once (up to 32), for a site whose results are then counted
    /// together (`EventSink::record_words`): `out[i]` is the word [`Requant::apply_i64`] gives
    /// for `v[i]`, and the result is the mask of the inexact ones (bit i for word i) — when
    /// every value takes the 64-bit path and none overflows. Otherwise `None` (`out` then
    /// holds nothing useful), and the caller takes the per-word path, which also counts the
    /// overflow. The rounding mode is chosen once for all the words.
    #[inline(always)]
    pub fn apply_words<const N: usize>(&self, v: &[i64; N], out: &mut [i64; N]) -> Option<u32> {
        const { assert!(N <= 32) };
        match self.shift {
            // The child update's shift (three extra fraction bits), with the shift constant.
            Shift::Right(3) => self.right_rounding(v, out, 3),
            Shift::Right(n) => self.right_rounding(v, out, n),
            _ => {
                let mut mask = 0;
                for i in 0..N {
                    let (r, st) = self.apply64(v[i])?;
                    if st.overflow {
                        return None;
                    }
                    out[i] = r as i64;
                    mask |= (st.inexact as u32) << i;
                }
                Some(mask)
            }
        }
    }

    /// [`Requant::apply_words`] for a right shift by `n` (the mode resolved at setup).
    #[inline(always)]
    fn right_rounding<const N: usize>(
        &self,
        v: &[i64; N],
        out: &mut [i64; N],
        n: u32,
    ) -> Option<u32> {
        let mut mask = 0;
        let mut outside = false;
        for i in 0..N {
            let q = v[i] >> n;
            let rem = (v[i] as u64) & self.low;
            let r = q + ((rem + self.bias + (q as u64 & self.odd)) >> n) as i64;
            outside |= r.wrapping_sub(self.min) as u64 > self.span;
            mask |= ((rem != 0) as u32) << i;
            out[i] = r;
        }
        (!outside).then_some(mask)
    }

    /// The exact path (out of line: the hot code stays small).
    #[cold]
    #[inline(never)]
    fn slow(&self, v: i128) -> (i128, Status) {
        arith::requant_i128(v, self.frac, &self.out)
    }

    /// [`Requant::apply`] on a value already held as an `i64`.
    #[inline(always)]
    pub fn apply_i64(&self, v: i64) -> (i128, Status) {
        match self.apply64(v) {
            Some(r) => r,
            None => self.slow(v as i128),
        }
    }

    /// Requantises `v · 2^(−frac)` into the result format.
    #[inline(always)]
    pub fn apply(&self, v: i128) -> (i128, Status) {
        if let Ok(x) = i64::try_from(v) {
            if let Some(r) = self.apply64(x) {
                return r;
            }
        }
        self.slow(v)
    }
}

/// `a · b` from formats `fa`, `fb` into `out`, prepared ([`arith::mul`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mul {
    fa: QFormat,
    fb: QFormat,
    r: Requant,
}

impl Mul {
    pub fn new(fa: &QFormat, fb: &QFormat, out: &QFormat) -> Mul {
        Mul {
            fa: *fa,
            fb: *fb,
            r: Requant::new(fa.frac() + fb.frac(), out),
        }
    }

    pub fn is_fast(&self) -> bool {
        self.r.is_fast()
    }

    #[cold]
    #[inline(never)]
    fn slow(&self, a: i128, b: i128) -> (i128, Status) {
        arith::exact::mul(a, &self.fa, b, &self.fb, self.r.out())
    }

    #[inline(always)]
    pub fn apply(&self, a: i128, b: i128) -> (i128, Status) {
        if let (Ok(x), Ok(y)) = (i64::try_from(a), i64::try_from(b)) {
            if let Some(p) = x.checked_mul(y) {
                if let Some(r) = self.r.apply64(p) {
                    return r;
                }
            }
        }
        self.slow(a, b)
    }
}

/// `a + b` (and `a − b`) from formats `fa`, `fb` into `out`, prepared ([`arith::add`],
/// [`arith::sub`]): the alignment to the finer binary point is fixed at setup.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Add {
    fa: i32,
    fb: i32,
    da: u32,
    db: u32,
    r: Requant,
}

impl Add {
    pub fn new(fa: &QFormat, fb: &QFormat, out: &QFormat) -> Add {
        let (fa, fb) = (fa.frac(), fb.frac());
        let g = fa.max(fb);
        let (da, db) = ((g - fa) as u32, (g - fb) as u32);
        let mut r = Requant::new(g, out);
        if da.max(db) >= 63 {
            r.shift = Shift::Exact;
        }
        Add { fa, fb, da, db, r }
    }

    pub fn is_fast(&self) -> bool {
        self.r.is_fast()
    }

    #[cold]
    #[inline(never)]
    fn slow(&self, a: i128, b: i128) -> (i128, Status) {
        arith::exact::add_exact(a, self.fa, b, self.fb, self.r.out())
    }

    #[inline(always)]
    fn aligned(x: i64, s: u32) -> Option<i64> {
        if s == 0 {
            Some(x)
        } else {
            (x.unsigned_abs().leading_zeros() > s).then(|| x << s)
        }
    }

    /// `a + b`.
    #[inline(always)]
    pub fn apply(&self, a: i128, b: i128) -> (i128, Status) {
        if let (Ok(x), Ok(y)) = (i64::try_from(a), i64::try_from(b)) {
            if let (Some(x), Some(y)) = (Self::aligned(x, self.da), Self::aligned(y, self.db)) {
                if let Some(v) = x.checked_add(y) {
                    if let Some(r) = self.r.apply64(v) {
                        return r;
                    }
                }
            }
        }
        self.slow(a, b)
    }

    /// `a − b`.
    #[inline(always)]
    pub fn sub(&self, a: i128, b: i128) -> (i128, Status) {
        self.apply(a, b.wrapping_neg())
    }
}
