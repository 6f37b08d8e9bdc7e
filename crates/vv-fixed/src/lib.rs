//! Bit-true fixed-point arithmetic for vvsim, with the word format as run-time
//! data so that design sweeps change word lengths without recompiling.
//!
//! * [`QFormat`] — word length, binary point, signedness, rounding and
//!   overflow mode; deserialisable from RON/JSON configs and validated there.
//! * [`arith`] — raw-integer operations with an explicit result format; each
//!   computes the exact result and rounds once.
//! * [`Fx`] — a raw word with its format, the ergonomic face of [`arith`].
//! * [`Datapath`], [`DatapathRegistry`], [`DpCounters`] — named result
//!   formats whose overflow / saturation / wrap / rounding events are counted
//!   cheaply, and whose result ranges are recorded ([`DpRange`]), so a report
//!   can say where precision ran out and how many bits each word needs.
//! * [`cordic`] — a vectoring CORDIC (atan2 and magnitude by shifts and adds, binary
//!   angles) with a configurable iteration count and a stated error bound.
//! * [`prep`] — the same operations prepared once per operation site at setup
//!   (formats fixed, the 64-bit path chosen then), for the datapaths' hot loops.
//! * [`kern`] — `i64` kernels of the per-item datapath (rounding without a shift variant,
//!   results tallied in registers), prepared once per site at setup.
//! * [`lut`] — reciprocal, 1/√x, log2 and exp2 function units built from lookup
//!   tables the way hardware builds them, with measured worst-case errors.
//!
//! See `docs/FIXED_POINT.md` for semantics and error tables.
//!
//! ```
//! use vv_fixed::lut::{Exp2, FunctionUnit, Log2, LutConfig, Reciprocal};
//! use vv_fixed::{DatapathRegistry, Fx, Overflow, QFormat, Rounding};
//!
//! let q = QFormat::signed(16, 8).with_rounding(Rounding::HalfEven);
//! let mut reg = DatapathRegistry::new();
//! let acc = reg.register("accumulator", q.with_overflow(Overflow::Wrap)).unwrap();
//! let (a, _) = Fx::from_f64(100.0, q).unwrap();
//! let s = acc.add(a, a, &mut reg); // 200 wraps in S7.8
//! assert_eq!(s.to_f64(), 200.0 - 256.0);
//! assert_eq!(reg.counters(acc.id).unwrap().wraps, 1);
//!
//! let cfg = LutConfig::new(8, 18, true);
//! let u = QFormat::unsigned(16, 8);
//! let out = QFormat::unsigned(24, 12).with_rounding(Rounding::HalfEven);
//! let recip = Reciprocal::new(cfg, u, out).unwrap();
//! let (r, _) = recip.eval(Fx::from_f64(4.0, u).unwrap().0);
//! assert_eq!(r.to_f64(), 0.25);
//! let log2 = Log2::new(cfg, u, QFormat::signed(24, 12)).unwrap();
//! assert_eq!(log2.eval(Fx::from_f64(8.0, u).unwrap().0).0.to_f64(), 3.0);
//! let exp2 = Exp2::new(cfg, QFormat::signed(16, 8), out).unwrap();
//! let (p, st) = exp2.eval(Fx::from_f64(-1.5, QFormat::signed(16, 8)).unwrap().0);
//! assert!((p.to_f64() - 2f64.powf(-1.5)).abs() < 1e-3 && !st.overflow);
//! assert!(recip.worst_case_error() < 0.01);
//! ```

pub mod arith;
pub mod cordic;
mod counters;
mod format;
mod fx;
pub mod kern;
pub mod lut;
pub mod prep;
mod wide;

pub use arith::Status;
pub use counters::{
    Datapath, DatapathRegistry, DatapathReport, DpCounters, DpId, DpRange, EventSink, NoCount,
    Tally,
};
pub use format::{
    FormatError, Overflow, QFormat, Rounding, MAX_FRAC_BITS, MAX_TOTAL_BITS, MIN_FRAC_BITS,
};
pub use fx::Fx;

use thiserror::Error;

/// Errors of value construction, conversion and configuration.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum FxError {
    #[error("invalid format: {0}")]
    Format(#[from] FormatError),
    #[error("datapath `{name}`: {source}")]
    Datapath { name: String, source: FormatError },
    #[error("cannot quantise NaN")]
    NaN,
    #[error("cannot quantise an infinity into a wrapping format")]
    InfiniteWrap,
    #[error("raw value {raw} is outside the range of {fmt:?}")]
    RawOutOfRange { raw: i128, fmt: QFormat },
    #[error("datapath `{0}` is registered twice")]
    DuplicateDatapath(String),
    #[error("datapath `{0}` is not in this registry")]
    UnknownDatapath(String),
    #[error("function unit configuration: {0}")]
    LutConfig(String),
}
