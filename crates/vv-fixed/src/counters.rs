//! Per-datapath event counting. The bit-true model performs each datapath's
//! operation millions of times, so counting must be a few integer increments:
//! a datapath handle is a `Copy` (index, format) pair and the counters live
//! in a `Vec` addressed by that index. Names are only touched when a report
//! is built (through a `BTreeMap`, so report order is deterministic).

use crate::arith::Status;
use crate::format::{FormatError, Overflow, QFormat};
use crate::fx::Fx;
use crate::FxError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Event counts of one datapath.
///
/// Invariant: `overflows == saturations + wraps`; each overflow is resolved
/// by exactly one of the two, according to the result format's mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DpCounters {
    /// Results produced.
    pub ops: u64,
    /// Results whose rounded exact value was out of the result format's range.
    pub overflows: u64,
    /// Overflows clamped to min/max.
    pub saturations: u64,
    /// Overflows reduced modulo 2^total_bits.
    pub wraps: u64,
    /// Results that lost non-zero bits to rounding.
    pub inexact: u64,
}

impl DpCounters {
    #[inline]
    pub fn record(&mut self, st: Status, mode: Overflow) {
        self.ops += 1;
        self.inexact += st.inexact as u64;
        if st.overflow {
            self.overflows += 1;
            match mode {
                Overflow::Saturate => self.saturations += 1,
                Overflow::Wrap => self.wraps += 1,
            }
        }
    }

    /// Adds another set of counts (e.g. from a worker thread).
    pub fn merge(&mut self, o: &DpCounters) {
        self.ops += o.ops;
        self.overflows += o.overflows;
        self.saturations += o.saturations;
        self.wraps += o.wraps;
        self.inexact += o.inexact;
    }
}

/// Index of a datapath in its [`DatapathRegistry`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct DpId(pub u32);

/// Where operations report their [`Status`]. Generic (monomorphised) rather
/// than `dyn`, so the no-op sink compiles away.
pub trait EventSink {
    fn record(&mut self, dp: DpId, st: Status, mode: Overflow);
}

/// Counts everything into one counter set, whatever the datapath.
impl EventSink for DpCounters {
    #[inline]
    fn record(&mut self, _dp: DpId, st: Status, mode: Overflow) {
        DpCounters::record(self, st, mode);
    }
}

/// Discards events.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoCount;

impl EventSink for NoCount {
    #[inline]
    fn record(&mut self, _: DpId, _: Status, _: Overflow) {}
}

/// A named hardware datapath: the result format of one operation site.
/// Cheap to copy; its name lives in the registry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Datapath {
    pub id: DpId,
    pub fmt: QFormat,
}

macro_rules! binop {
    ($(#[$m:meta])* $name:ident) => {
        $(#[$m])*
        #[inline]
        pub fn $name<S: EventSink>(&self, a: Fx, b: Fx, sink: &mut S) -> Fx {
            let (r, st) = a.$name(b, self.fmt);
            sink.record(self.id, st, self.fmt.overflow);
            r
        }
    };
}

macro_rules! unop {
    ($(#[$m:meta])* $name:ident) => {
        $(#[$m])*
        #[inline]
        pub fn $name<S: EventSink>(&self, a: Fx, sink: &mut S) -> Fx {
            let (r, st) = a.$name(self.fmt);
            sink.record(self.id, st, self.fmt.overflow);
            r
        }
    };
}

impl Datapath {
    binop!(
        /// `a + b` in this datapath's format, counted.
        add
    );
    binop!(
        /// `a - b` in this datapath's format, counted.
        sub
    );
    binop!(
        /// `a * b` in this datapath's format, counted.
        mul
    );
    unop!(
        /// `-a`, counted.
        neg
    );
    unop!(
        /// `|a|`, counted.
        abs
    );
    unop!(
        /// Conversion of `a` into this datapath's format, counted.
        requantise
    );

    /// `a * 2^n`, counted.
    #[inline]
    pub fn shl<S: EventSink>(&self, a: Fx, n: u32, sink: &mut S) -> Fx {
        let (r, st) = a.shl(n, self.fmt);
        sink.record(self.id, st, self.fmt.overflow);
        r
    }

    /// `a * 2^(-n)`, counted.
    #[inline]
    pub fn shr<S: EventSink>(&self, a: Fx, n: u32, sink: &mut S) -> Fx {
        let (r, st) = a.shr(n, self.fmt);
        sink.record(self.id, st, self.fmt.overflow);
        r
    }

    /// Records the status of a result computed elsewhere (e.g. a function
    /// unit whose output format is this datapath's).
    #[inline]
    pub fn count<S: EventSink>(&self, st: Status, sink: &mut S) {
        sink.record(self.id, st, self.fmt.overflow);
    }

    /// Quantises an f64 into this datapath, counted.
    pub fn quantise<S: EventSink>(&self, x: f64, sink: &mut S) -> Result<Fx, FxError> {
        let (r, st) = Fx::from_f64(x, self.fmt)?;
        sink.record(self.id, st, self.fmt.overflow);
        Ok(r)
    }
}

/// One line of a report.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatapathReport {
    pub fmt: QFormat,
    pub counters: DpCounters,
}

/// All datapaths of a model and their counters, in registration order.
///
/// Serialisable for run records; deliberately not deserialisable, because
/// the three parallel vectors must only be grown together by `register`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DatapathRegistry {
    names: Vec<String>,
    fmts: Vec<QFormat>,
    counters: Vec<DpCounters>,
}

impl DatapathRegistry {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a datapath. Names must be unique; the format is validated.
    pub fn register(&mut self, name: impl Into<String>, fmt: QFormat) -> Result<Datapath, FxError> {
        let name = name.into();
        fmt.validate().map_err(|e: FormatError| FxError::Datapath {
            name: name.clone(),
            source: e,
        })?;
        if self.names.contains(&name) {
            return Err(FxError::DuplicateDatapath(name));
        }
        let id = DpId(self.names.len() as u32);
        self.names.push(name);
        self.fmts.push(fmt);
        self.counters.push(DpCounters::default());
        Ok(Datapath { id, fmt })
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Looks a datapath up by name (linear; for setup, not hot loops).
    pub fn get(&self, name: &str) -> Option<Datapath> {
        let i = self.names.iter().position(|n| n == name)?;
        Some(Datapath {
            id: DpId(i as u32),
            fmt: self.fmts[i],
        })
    }

    pub fn name(&self, dp: DpId) -> Option<&str> {
        self.names.get(dp.0 as usize).map(String::as_str)
    }

    pub fn counters(&self, dp: DpId) -> Option<&DpCounters> {
        self.counters.get(dp.0 as usize)
    }

    pub fn counters_mut(&mut self, dp: DpId) -> Option<&mut DpCounters> {
        self.counters.get_mut(dp.0 as usize)
    }

    /// Zeroes all counters, keeping the datapaths.
    pub fn reset(&mut self) {
        self.counters
            .iter_mut()
            .for_each(|c| *c = DpCounters::default());
    }

    /// Adds the counters of a registry with the same datapaths (e.g. one
    /// clone per worker thread). Datapaths are matched by name; names that
    /// `other` has and `self` lacks are returned as an error.
    pub fn merge(&mut self, other: &DatapathRegistry) -> Result<(), FxError> {
        for (i, n) in other.names.iter().enumerate() {
            let j = match self.names.get(i) {
                Some(m) if m == n => i,
                _ => self
                    .names
                    .iter()
                    .position(|m| m == n)
                    .ok_or_else(|| FxError::UnknownDatapath(n.clone()))?,
            };
            let o = other.counters[i];
            self.counters[j].merge(&o);
        }
        Ok(())
    }

    /// Iterates `(name, format, counters)` in registration order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, QFormat, DpCounters)> + '_ {
        self.names
            .iter()
            .zip(&self.fmts)
            .zip(&self.counters)
            .map(|((n, f), c)| (n.as_str(), *f, *c))
    }

    /// Name-ordered report.
    pub fn report(&self) -> BTreeMap<String, DatapathReport> {
        self.iter()
            .map(|(n, f, c)| {
                (
                    n.to_string(),
                    DatapathReport {
                        fmt: f,
                        counters: c,
                    },
                )
            })
            .collect()
    }
}

impl EventSink for DatapathRegistry {
    #[inline]
    fn record(&mut self, dp: DpId, st: Status, mode: Overflow) {
        // A handle from another registry is ignored rather than panicking.
        if let Some(c) = self.counters.get_mut(dp.0 as usize) {
            c.record(st, mode);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::Rounding;

    #[test]
    fn counting_through_a_registry() {
        let mut reg = DatapathRegistry::new();
        let acc = reg
            .register("acc", QFormat::signed(8, 4).with_overflow(Overflow::Wrap))
            .unwrap();
        let prod = reg
            .register(
                "prod",
                QFormat::signed(8, 2).with_rounding(Rounding::HalfEven),
            )
            .unwrap();
        assert!(reg.register("acc", QFormat::signed(8, 4)).is_err());
        assert!(reg.register("bad", QFormat::signed(0, 4)).is_err());
        let x = Fx::from_f64(7.5, QFormat::signed(8, 4)).unwrap().0;
        let s = acc.add(x, x, &mut reg); // 15 wraps in S3.4
        assert_eq!(s.to_f64(), -1.0);
        let p = prod.mul(x, x, &mut reg); // 56.25 saturates to 31.75
        assert_eq!(p.to_f64(), 31.75);
        let q = prod.mul(
            x,
            Fx::from_f64(0.0625, QFormat::signed(8, 4)).unwrap().0,
            &mut reg,
        );
        assert_eq!(q.to_f64(), 0.5); // 0.46875 -> nearest quarter
        let a = *reg.counters(acc.id).unwrap();
        assert_eq!(
            (a.ops, a.overflows, a.wraps, a.saturations, a.inexact),
            (1, 1, 1, 0, 0)
        );
        let b = *reg.counters(prod.id).unwrap();
        assert_eq!(
            (b.ops, b.overflows, b.wraps, b.saturations, b.inexact),
            (2, 1, 0, 1, 1)
        );

        let mut other = reg.clone();
        reg.merge(&other).unwrap();
        assert_eq!(reg.counters(prod.id).unwrap().ops, 4);
        other.reset();
        assert_eq!(other.counters(prod.id).unwrap().ops, 0);
        let rep = reg.report();
        assert_eq!(rep.keys().collect::<Vec<_>>(), ["acc", "prod"]);
        let json = ron::to_string(&rep).unwrap();
        assert!(json.contains("saturations:2"));
        assert_eq!(reg.get("prod"), Some(prod));
        assert_eq!(reg.name(acc.id), Some("acc"));

        let mut one = DpCounters::default();
        acc.add(x, x, &mut one);
        acc.add(x, x, &mut NoCount);
        assert_eq!(one.ops, 1);
        let mut unknown = DatapathRegistry::new();
        unknown.register("zzz", QFormat::signed(8, 4)).unwrap();
        assert!(reg.merge(&unknown).is_err());
    }
}
