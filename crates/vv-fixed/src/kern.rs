//! Fixed-point kernels on `i64` words for the per-item datapath (texture filter, address
//! generation, medium, mix and accumulator), prepared once per operation site at setup.
//!
//! [`Round`] is a prepared requantisation whose binary points are decided at setup to need
//! no left shift (the same binary point, or a right shift of 1..=62 bits, as every product
//! and sum of the per-item datapath has): it has no shift variant to match per operation and
//! no `i128` interface, and it returns the rounded word, its dropped bits and its range check
//! separately, so that a datapath function can count many results in registers
//! ([`Words`]) and handle an overflow out of line. On every `i64` value it gives exactly
//! what [`crate::prep::Requant::apply_i64`] (and so [`crate::arith`]) gives (the tests below
//! check both on random formats and values, every rounding and overflow mode, at the edges).
//!
//! [`Words`] is the tally of several result words of one datapath summed in registers:
//! counts are sums, the range a max, a min and an OR, handed over as one
//! [`crate::Tally`] ([`Words::tally`]).

use crate::arith::Status;
use crate::counters::Tally;
use crate::format::{Overflow, QFormat};

/// `v · 2^(−frac)` rounded into `out` on `i64` values, for a shift of 0..=62 bits right
/// (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Round {
    rs: u32,
    low: u64,
    bias: u64,
    odd: u64,
    min: i64,
    max: i64,
    span: u64,
    wrap: u32,
    signed: bool,
    saturate: bool,
}

impl Round {
    /// Prepares `v · 2^(−frac)` into `out`; None when that needs a left shift, a shift of
    /// 63 bits or more, or when `out`'s words do not fit an `i64` (the callers keep their
    /// prepared operations then).
    pub fn new(frac: i32, out: &QFormat) -> Option<Round> {
        let d = frac as i64 - out.frac() as i64;
        if !out.fits_i64() || !(0..=62).contains(&d) {
            return None;
        }
        let t = out.bits();
        let (min, max) = if out.signed {
            let min = i64::MIN >> (64 - t);
            (min, !min)
        } else {
            (0, (u64::MAX >> (64 - t)) as i64)
        };
        let rs = d as u32;
        let (bias, odd) = crate::prep::rounding_bias(rs, out.rounding);
        Some(Round {
            rs,
            low: (1u64 << rs) - 1,
            bias,
            odd,
            min,
            max,
            span: max.wrapping_sub(min) as u64,
            wrap: 64 - t,
            signed: out.signed,
            saturate: out.overflow == Overflow::Saturate,
        })
    }

    /// [`crate::arith::requantise`] from `fa` into `out`.
    pub fn requantise(fa: &QFormat, out: &QFormat) -> Option<Round> {
        Round::new(fa.frac(), out)
    }

    /// [`crate::arith::mul`] of an `fa` and an `fb` word into `out`, after the product.
    pub fn mul(fa: &QFormat, fb: &QFormat, out: &QFormat) -> Option<Round> {
        Round::new(fa.frac() + fb.frac(), out)
    }

    /// [`crate::arith::add`] of an `fa` and an `fb` word into `out`, after the sum: only when
    /// both have the same binary point (no alignment shift).
    pub fn add(fa: &QFormat, fb: &QFormat, out: &QFormat) -> Option<Round> {
        (fa.frac() == fb.frac())
            .then(|| Round::new(fa.frac(), out))
            .flatten()
    }

    /// The largest and smallest word of the result format.
    #[inline(always)]
    pub fn max(&self) -> i64 {
        self.max
    }

    #[inline(always)]
    pub fn min(&self) -> i64 {
        self.min
    }

    /// The bits a right shift drops (0 on the same binary point).
    #[inline(always)]
    pub fn shift(&self) -> u32 {
        self.rs
    }

    /// The rounded value (before the range check) and whether bits were dropped (inexact):
    /// the mode resolved at setup, no branch.
    #[inline(always)]
    pub fn round(&self, v: i64) -> (i64, bool) {
        let n = self.rs;
        let q = v >> n;
        let rem = (v as u64) & self.low;
        let up = (rem + self.bias + (q as u64 & self.odd)) >> n;
        (q + up as i64, rem != 0)
    }

    /// [`Round::round`] of a non-negative value below 2^62 + 2^61 (a product of two unsigned
    /// words of at most 62 bits together, or a little more): the rounding folded into one
    /// add and one shift, q = (v + bias + ((v >> n) & odd)) >> n, which cannot overflow there.
    #[inline(always)]
    pub fn round_nonneg(&self, v: i64) -> (i64, bool) {
        debug_assert!((0..(1i64 << 62) + (1i64 << 61)).contains(&v));
        let n = self.rs;
        let q = (v + self.bias as i64 + ((v >> n) & self.odd as i64)) >> n;
        (q, (v as u64) & self.low != 0)
    }

    /// Whether a rounded value is a word of the result format.
    #[inline(always)]
    pub fn fits(&self, q: i64) -> bool {
        q.wrapping_sub(self.min) as u64 <= self.span
    }

    /// A rounded value outside the result's range, saturated or wrapped per its mode.
    #[cold]
    #[inline(never)]
    pub fn overflowed(&self, q: i64) -> i64 {
        if self.saturate {
            if q < 0 {
                self.min
            } else {
                self.max
            }
        } else if self.signed {
            (q << self.wrap) >> self.wrap
        } else {
            q & self.max
        }
    }

    /// The requantised word and its status, as `Requant::apply_i64` returns them.
    #[inline(always)]
    pub fn apply(&self, v: i64) -> (i64, Status) {
        let (q, inexact) = self.round(v);
        if self.fits(q) {
            (
                q,
                Status {
                    overflow: false,
                    inexact,
                },
            )
        } else {
            (
                self.overflowed(q),
                Status {
                    overflow: true,
                    inexact,
                },
            )
        }
    }
}

/// Several result words of one datapath tallied in registers (see the module
/// documentation); [`Words::tally`] hands them over as a [`Tally`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Words {
    pub ops: u64,
    pub overflows: u64,
    pub inexact: u64,
    /// Largest magnitude, smallest non-zero magnitude minus one (wrapping, so a zero word
    /// never wins), OR of the magnitudes: what `DpRange` keeps.
    pub max: u64,
    pub min_m1: u64,
    pub or: u64,
}

impl Default for Words {
    fn default() -> Self {
        Words {
            ops: 0,
            overflows: 0,
            inexact: 0,
            max: 0,
            min_m1: u64::MAX,
            or: 0,
        }
    }
}

impl Words {
    /// Adds a word's magnitude to the range only (its count goes to `ops` separately).
    #[inline(always)]
    pub fn range(&mut self, a: u64) {
        self.max = self.max.max(a);
        self.min_m1 = self.min_m1.min(a.wrapping_sub(1));
        self.or |= a;
    }

    /// Adds one word and its status.
    #[inline(always)]
    pub fn add(&mut self, w: i64, st: Status) {
        self.ops += 1;
        self.overflows += st.overflow as u64;
        self.inexact += st.inexact as u64;
        self.range(w.unsigned_abs());
    }

    /// The same counts and range as a [`Tally`] of every word added.
    #[inline(always)]
    pub fn tally(&self) -> Tally {
        let mut t = Tally::default();
        t.add_parts(
            self.ops,
            self.overflows,
            self.inexact,
            self.max,
            self.min_m1,
            self.or,
        );
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::Rounding;
    use crate::prep::Requant;
    use proptest::prelude::*;

    fn fmt() -> impl Strategy<Value = QFormat> {
        (
            prop_oneof![1u8..=64, Just(63u8), Just(64u8), Just(1u8)],
            any::<bool>(),
            -20i8..=70,
            prop_oneof![
                Just(Rounding::Truncate),
                Just(Rounding::HalfUp),
                Just(Rounding::HalfEven)
            ],
            prop_oneof![Just(Overflow::Saturate), Just(Overflow::Wrap)],
        )
            .prop_map(|(t, s, f, r, o)| QFormat::new(t, f, s, r, o).unwrap())
    }

    /// Values at the edges: the result's range shifted up, half-way cases, 0, ±1, the i64
    /// extremes, anything.
    fn value(r: &Round, sel: u8, x: i64) -> i64 {
        let n = r.shift();
        let sh = |w: i64| w.checked_shl(n).filter(|v| v >> n == w).unwrap_or(w);
        match sel % 10 {
            0 => sh(r.max()),
            1 => sh(r.min()),
            2 => sh(r.max()).wrapping_add(1),
            3 => sh(r.min()).wrapping_sub(1),
            4 if n > 0 => (x >> n << n) | (1 << (n - 1)),
            5 if n > 0 => -((x >> n << n) | (1 << (n - 1))),
            6 => [0, 1, -1, i64::MIN, i64::MAX][(x as u64 % 5) as usize],
            7 => x >> (x as u64 % 64),
            _ => x,
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]

        /// `Round` is the prepared requantisation (and so the exact path) on every `i64`,
        /// every rounding and overflow mode, shifts 0..=62, at the range's edges and the
        /// half-way cases.
        #[test]
        fn round_is_the_prepared_requantisation(
            out in fmt(), d in 0i32..=62, sel in any::<u8>(), x in any::<i64>(),
        ) {
            let frac = out.frac() + d;
            let Some(r) = Round::new(frac, &out) else {
                prop_assert!(!out.fits_i64());
                return Ok(());
            };
            let v = value(&r, sel, x);
            let (q, st) = r.apply(v);
            let want = Requant::new(frac, &out).apply_i64(v);
            prop_assert_eq!((q as i128, st), want, "{:?} {} {}", out, frac, v);
            prop_assert_eq!((q as i128, st), crate::arith::requant_i128(v as i128, frac, &out));
            if (0..(1 << 62) + (1 << 61)).contains(&v) {
                prop_assert_eq!(r.round_nonneg(v), r.round(v));
            }
            let w = (x as u64 >> 2) as i64;
            prop_assert_eq!(r.round_nonneg(w), r.round(w));
            prop_assert_eq!(r.max() as i128, out.max_raw());
            prop_assert_eq!(r.min() as i128, out.min_raw());
        }

        /// A `Words` tally is the `Tally` of its words added one by one.
        #[test]
        fn words_tally_is_the_tally(ws in proptest::collection::vec((any::<i64>(), any::<bool>(), any::<bool>()), 0..20)) {
            let (mut a, mut b) = (Words::default(), Tally::default());
            for &(w, overflow, inexact) in &ws {
                let st = Status { overflow, inexact };
                a.add(w, st);
                b.add(w, st);
            }
            prop_assert_eq!(a.tally(), b);
        }
    }

    /// Left shifts, shifts of 63 bits and unsigned 64-bit results are not prepared.
    #[test]
    fn only_right_shifts_into_i64_words() {
        let q = QFormat::signed(16, 8);
        assert!(Round::new(7, &q).is_none());
        assert!(Round::new(8 + 63, &q).is_none());
        assert!(Round::new(8 + 62, &q).is_some());
        assert!(Round::new(8, &QFormat::unsigned(64, 8)).is_none());
        assert!(Round::add(&QFormat::signed(16, 4), &q, &q).is_none());
    }
}
