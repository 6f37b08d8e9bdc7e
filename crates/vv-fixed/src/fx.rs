//! A value that carries its format. Formats are 5-byte `Copy` structs, so
//! carrying one beside the raw word costs nothing on the heap and lets every
//! operation check nothing at run time beyond what the arithmetic needs.

use crate::arith::{self, Status};
use crate::format::QFormat;
use crate::FxError;
use core::cmp::Ordering;

/// A fixed-point value: `raw * 2^(-fmt.frac_bits)`, with `raw` always in
/// range of `fmt` (the constructors check it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Fx {
    raw: i128,
    fmt: QFormat,
}

impl Fx {
    /// Checked constructor.
    pub fn from_raw(raw: i128, fmt: QFormat) -> Result<Fx, FxError> {
        fmt.validate()?;
        if !fmt.contains_raw(raw) {
            return Err(FxError::RawOutOfRange { raw, fmt });
        }
        Ok(Fx { raw, fmt })
    }

    /// Builds a value from any integer by applying `fmt`'s overflow mode
    /// (useful for feeding raw words that come from elsewhere).
    pub fn from_raw_overflowing(raw: i128, fmt: QFormat) -> Result<(Fx, Status), FxError> {
        fmt.validate()?;
        let (r, st) = arith::requant(raw, fmt.frac(), &fmt);
        Ok((Fx { raw: r, fmt }, st))
    }

    /// Zero in `fmt`.
    pub fn zero(fmt: QFormat) -> Result<Fx, FxError> {
        Fx::from_raw(0, fmt)
    }

    /// Quantises an f64 (see [`QFormat::from_f64`]).
    pub fn from_f64(x: f64, fmt: QFormat) -> Result<(Fx, Status), FxError> {
        fmt.validate()?;
        let (raw, st) = fmt.from_f64(x)?;
        Ok((Fx { raw, fmt }, st))
    }

    #[inline]
    pub fn raw(self) -> i128 {
        self.raw
    }

    #[inline]
    pub fn fmt(self) -> QFormat {
        self.fmt
    }

    #[inline]
    pub fn to_f64(self) -> f64 {
        self.fmt.to_f64(self.raw)
    }

    /// Results are built in an output format the caller supplied; an invalid
    /// one is clamped into range by the arithmetic helpers and stored as given.
    #[inline]
    fn mk(r: (i128, Status), out: QFormat) -> (Fx, Status) {
        (Fx { raw: r.0, fmt: out }, r.1)
    }

    #[inline]
    pub fn requantise(self, out: QFormat) -> (Fx, Status) {
        Fx::mk(arith::requantise(self.raw, &self.fmt, &out), out)
    }

    #[inline]
    pub fn add(self, rhs: Fx, out: QFormat) -> (Fx, Status) {
        Fx::mk(
            arith::add(self.raw, &self.fmt, rhs.raw, &rhs.fmt, &out),
            out,
        )
    }

    #[inline]
    pub fn sub(self, rhs: Fx, out: QFormat) -> (Fx, Status) {
        Fx::mk(
            arith::sub(self.raw, &self.fmt, rhs.raw, &rhs.fmt, &out),
            out,
        )
    }

    #[inline]
    pub fn mul(self, rhs: Fx, out: QFormat) -> (Fx, Status) {
        Fx::mk(
            arith::mul(self.raw, &self.fmt, rhs.raw, &rhs.fmt, &out),
            out,
        )
    }

    #[inline]
    pub fn neg(self, out: QFormat) -> (Fx, Status) {
        Fx::mk(arith::neg(self.raw, &self.fmt, &out), out)
    }

    #[inline]
    pub fn abs(self, out: QFormat) -> (Fx, Status) {
        Fx::mk(arith::abs(self.raw, &self.fmt, &out), out)
    }

    #[inline]
    pub fn shl(self, n: u32, out: QFormat) -> (Fx, Status) {
        Fx::mk(arith::shl(self.raw, &self.fmt, n, &out), out)
    }

    #[inline]
    pub fn shr(self, n: u32, out: QFormat) -> (Fx, Status) {
        Fx::mk(arith::shr(self.raw, &self.fmt, n, &out), out)
    }

    /// Exact comparison of the represented values (formats may differ).
    #[inline]
    pub fn cmp_value(self, rhs: Fx) -> Ordering {
        arith::cmp(self.raw, &self.fmt, rhs.raw, &rhs.fmt)
    }

    #[inline]
    pub fn is_zero(self) -> bool {
        self.raw == 0
    }

    #[inline]
    pub fn is_negative(self) -> bool {
        self.raw < 0
    }
}
