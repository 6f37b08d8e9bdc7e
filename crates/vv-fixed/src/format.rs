//! The format of a fixed-point word is a runtime value so that a design sweep
//! can change word lengths from a config file without recompiling. Formats come
//! from user-written RON files, so validation returns errors instead of
//! panicking, and every helper stays panic-free even on an unvalidated format.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Smallest accepted `frac_bits`.
pub const MIN_FRAC_BITS: i8 = -64;
/// Largest accepted `frac_bits`.
pub const MAX_FRAC_BITS: i8 = 120;
/// Largest accepted `total_bits`.
pub const MAX_TOTAL_BITS: u8 = 64;

/// How bits below the result's least significant bit are disposed of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Rounding {
    /// Floor: round toward −∞, exactly what hardware does when it drops the
    /// low bits of a two's-complement word.
    Truncate,
    /// Round to nearest; a tie (exactly half an ulp) goes toward +∞
    /// (add half an ulp, then drop bits).
    HalfUp,
    /// Round to nearest; a tie goes to the neighbour whose last bit is 0.
    HalfEven,
}

/// What happens when the rounded result is outside the representable range.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Overflow {
    /// Clamp to the minimum or maximum representable value.
    Saturate,
    /// Keep the low `total_bits` bits (modular arithmetic, two's complement).
    Wrap,
}

/// Why a format is not acceptable.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum FormatError {
    #[error("total_bits = {0} is outside 1..=64")]
    TotalBits(u8),
    #[error("frac_bits = {0} is outside {MIN_FRAC_BITS}..={MAX_FRAC_BITS}")]
    FracBits(i8),
}

/// A fixed-point format: a value is `raw * 2^(-frac_bits)` where `raw` is an
/// integer of `total_bits` bits, two's complement if `signed`.
///
/// `frac_bits` may be negative (coarse words whose lsb weighs more than one)
/// or larger than `total_bits` (words holding only small magnitudes); it must
/// lie in `-64..=120`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields, try_from = "QFormatDe")]
pub struct QFormat {
    pub total_bits: u8,
    pub frac_bits: i8,
    pub signed: bool,
    pub rounding: Rounding,
    pub overflow: Overflow,
}

/// Deserialisation shadow so that an invalid format is rejected while the
/// config file is parsed, with the file position in the error.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct QFormatDe {
    total_bits: u8,
    frac_bits: i8,
    signed: bool,
    rounding: Rounding,
    overflow: Overflow,
}

impl TryFrom<QFormatDe> for QFormat {
    type Error = FormatError;
    fn try_from(d: QFormatDe) -> Result<Self, FormatError> {
        QFormat::new(d.total_bits, d.frac_bits, d.signed, d.rounding, d.overflow)
    }
}

impl QFormat {
    /// Validated constructor.
    pub fn new(
        total_bits: u8,
        frac_bits: i8,
        signed: bool,
        rounding: Rounding,
        overflow: Overflow,
    ) -> Result<Self, FormatError> {
        let f = QFormat {
            total_bits,
            frac_bits,
            signed,
            rounding,
            overflow,
        };
        f.validate()?;
        Ok(f)
    }

    /// Signed format with `Truncate` and `Saturate`; unvalidated (for
    /// constants in code; call [`QFormat::validate`] on anything computed).
    pub const fn signed(total_bits: u8, frac_bits: i8) -> Self {
        QFormat {
            total_bits,
            frac_bits,
            signed: true,
            rounding: Rounding::Truncate,
            overflow: Overflow::Saturate,
        }
    }

    /// Unsigned format with `Truncate` and `Saturate`; unvalidated.
    pub const fn unsigned(total_bits: u8, frac_bits: i8) -> Self {
        QFormat {
            signed: false,
            ..QFormat::signed(total_bits, frac_bits)
        }
    }

    pub const fn with_rounding(mut self, rounding: Rounding) -> Self {
        self.rounding = rounding;
        self
    }

    pub const fn with_overflow(mut self, overflow: Overflow) -> Self {
        self.overflow = overflow;
        self
    }

    pub fn validate(&self) -> Result<(), FormatError> {
        if self.total_bits == 0 || self.total_bits > MAX_TOTAL_BITS {
            return Err(FormatError::TotalBits(self.total_bits));
        }
        if !(MIN_FRAC_BITS..=MAX_FRAC_BITS).contains(&self.frac_bits) {
            return Err(FormatError::FracBits(self.frac_bits));
        }
        Ok(())
    }

    /// `total_bits` forced into range so helpers never panic on a bad format.
    #[inline]
    pub(crate) fn bits(&self) -> u32 {
        self.total_bits.clamp(1, MAX_TOTAL_BITS) as u32
    }

    /// `frac_bits` forced into range, as used by the arithmetic.
    #[inline]
    pub(crate) fn frac(&self) -> i32 {
        self.frac_bits.clamp(MIN_FRAC_BITS, MAX_FRAC_BITS) as i32
    }

    /// Whether every raw word of this format fits an `i64` (every signed
    /// format, unsigned ones below 64 bits): the condition of the arithmetic's
    /// fast path on its result format (`arith`, module comment).
    #[inline(always)]
    pub fn fits_i64(&self) -> bool {
        self.signed || self.bits() < 64
    }

    /// Smallest raw integer.
    #[inline]
    pub fn min_raw(&self) -> i128 {
        if self.signed {
            -(1i128 << (self.bits() - 1))
        } else {
            0
        }
    }

    /// Largest raw integer.
    #[inline]
    pub fn max_raw(&self) -> i128 {
        if self.signed {
            (1i128 << (self.bits() - 1)) - 1
        } else {
            (1i128 << self.bits()) - 1
        }
    }

    #[inline]
    pub fn contains_raw(&self, raw: i128) -> bool {
        raw >= self.min_raw() && raw <= self.max_raw()
    }

    /// Number of integer bits (excluding the sign bit); may be negative.
    pub fn int_bits(&self) -> i32 {
        self.bits() as i32 - self.frac() - self.signed as i32
    }

    /// Weight of the least significant bit (one ulp).
    pub fn resolution(&self) -> f64 {
        pow2(-self.frac())
    }

    pub fn min_value(&self) -> f64 {
        self.to_f64(self.min_raw())
    }

    pub fn max_value(&self) -> f64 {
        self.to_f64(self.max_raw())
    }

    /// Value of a raw word. Exact whenever `|raw| < 2^53`; otherwise `raw` is
    /// rounded to nearest f64 once (the power-of-two scaling is exact).
    #[inline]
    pub fn to_f64(&self, raw: i128) -> f64 {
        raw as f64 * pow2(-self.frac())
    }

    /// Quantises `x` exactly (the f64 is decomposed into its integer
    /// significand and exponent, so there is a single rounding, in this
    /// format's rounding mode) and applies the overflow mode.
    ///
    /// NaN is an error. ±∞ saturates under `Saturate` (flagged as overflow)
    /// and is an error under `Wrap`, where it has no modular value.
    #[inline]
    pub fn from_f64(&self, x: f64) -> Result<(i128, crate::Status), crate::FxError> {
        if x.is_nan() {
            return Err(crate::FxError::NaN);
        }
        if x.is_infinite() {
            return match self.overflow {
                Overflow::Saturate => Ok((
                    if x > 0.0 {
                        self.max_raw()
                    } else {
                        self.min_raw()
                    },
                    crate::Status {
                        overflow: true,
                        inexact: false,
                    },
                )),
                Overflow::Wrap => Err(crate::FxError::InfiniteWrap),
            };
        }
        let (mant, exp) = decompose(x);
        Ok(crate::arith::requant(mant, -exp, self))
    }
}

/// `x == mant * 2^exp` exactly, for finite x.
pub(crate) fn decompose(x: f64) -> (i128, i32) {
    let bits = x.to_bits();
    let neg = bits >> 63 != 0;
    let e = ((bits >> 52) & 0x7ff) as i32;
    let f = (bits & ((1u64 << 52) - 1)) as i128;
    let (m, ex) = if e == 0 {
        (f, -1074)
    } else {
        (f | (1i128 << 52), e - 1075)
    };
    (if neg { -m } else { m }, ex)
}

/// Exact 2^e for the exponents the formats can produce (|e| < 1000);
/// clamps to 0 / ∞ outside the f64 normal range.
#[inline]
pub(crate) fn pow2(e: i32) -> f64 {
    if e < -1022 {
        0.0
    } else if e > 1023 {
        f64::INFINITY
    } else {
        f64::from_bits(((e + 1023) as u64) << 52)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        let s = QFormat::signed(16, 8);
        assert_eq!((s.min_raw(), s.max_raw()), (-32768, 32767));
        assert_eq!((s.min_value(), s.max_value()), (-128.0, 32767.0 / 256.0));
        assert_eq!(s.resolution(), 1.0 / 256.0);
        assert_eq!(s.int_bits(), 7);
        let u = QFormat::unsigned(64, 0);
        assert_eq!(u.max_raw(), u64::MAX as i128);
        let one = QFormat::signed(1, 0);
        assert_eq!((one.min_raw(), one.max_raw()), (-1, 0));
        assert_eq!(QFormat::signed(8, -4).resolution(), 16.0);
        assert_eq!(QFormat::unsigned(8, 12).max_value(), 255.0 / 4096.0);
    }

    #[test]
    fn validation() {
        assert_eq!(
            QFormat::signed(0, 0).validate(),
            Err(FormatError::TotalBits(0))
        );
        assert_eq!(
            QFormat::signed(65, 0).validate(),
            Err(FormatError::TotalBits(65))
        );
        assert_eq!(
            QFormat::signed(8, -65).validate(),
            Err(FormatError::FracBits(-65))
        );
        assert_eq!(
            QFormat::signed(8, 121).validate(),
            Err(FormatError::FracBits(121))
        );
        assert!(QFormat::signed(8, 120).validate().is_ok());
        assert!(QFormat::unsigned(64, -64).validate().is_ok());
        // helpers on invalid formats clamp instead of panicking
        let bad = QFormat::signed(0, 127);
        let _ = (
            bad.min_raw(),
            bad.max_raw(),
            bad.resolution(),
            bad.to_f64(5),
        );
    }

    #[test]
    fn f64_conversion() {
        let f = QFormat::signed(16, 8).with_rounding(Rounding::HalfEven);
        assert_eq!(f.from_f64(1.5).unwrap().0, 384);
        assert_eq!(f.from_f64(-0.5 / 256.0).unwrap().0, 0); // tie to even
        assert_eq!(f.from_f64(1.5 / 256.0).unwrap().0, 2);
        assert_eq!(
            f.from_f64(1e9).unwrap(),
            (
                32767,
                crate::Status {
                    overflow: true,
                    inexact: false
                }
            )
        );
        assert_eq!(f.from_f64(f64::NEG_INFINITY).unwrap().0, -32768);
        assert_eq!(f.from_f64(f64::NAN), Err(crate::FxError::NaN));
        let w = f.with_overflow(Overflow::Wrap);
        assert_eq!(w.from_f64(f64::INFINITY), Err(crate::FxError::InfiniteWrap));
        assert_eq!(w.from_f64(128.0).unwrap().0, -32768);
        assert_eq!(f.from_f64(5e-324).unwrap().0, 0);
        assert_eq!(f.to_f64(384), 1.5);
        for x in [0.0, -0.0, 1.0, -3.25, 5e-324, f64::MAX, 1e-300] {
            let (m, e) = decompose(x);
            assert_eq!(m as f64 * 2f64.powi(e / 2) * 2f64.powi(e - e / 2), x);
        }
    }

    #[test]
    fn ron_config() {
        let f: QFormat = ron::from_str(
            "(total_bits: 16, frac_bits: 8, signed: true, rounding: HalfEven, overflow: Saturate)",
        )
        .unwrap();
        assert_eq!(f, QFormat::signed(16, 8).with_rounding(Rounding::HalfEven));
        let bad = ron::from_str::<QFormat>(
            "(total_bits: 0, frac_bits: 8, signed: true, rounding: HalfEven, overflow: Saturate)",
        );
        assert!(bad.unwrap_err().to_string().contains("total_bits = 0"));
        let unknown = ron::from_str::<QFormat>(
            "(total_bits: 8, frac_bits: 8, signed: true, rounding: HalfEven, overflow: Wrap, x: 1)",
        );
        assert!(unknown.is_err());
        let missing = ron::from_str::<QFormat>("(total_bits: 8, frac_bits: 8, signed: true)");
        assert!(missing.is_err());
        let back: QFormat = ron::from_str(&ron::to_string(&f).unwrap()).unwrap();
        assert_eq!(back, f);
    }
}
