//! Per-datapath event counting. The bit-true model performs each datapath's
//! operation millions of times, so counting must be a few integer increments:
//! a datapath handle is a `Copy` (index, format) pair and the counters live
//! in a `Vec` addressed by that index. Names are only touched when a report
//! is built (through a `BTreeMap`, so report order is deterministic).
//!
//! Range analysis rides on the same call: every recorded result also updates
//! a [`DpRange`] (max and min of the raw word, the smallest non-zero
//! magnitude, the OR of all words) — integer compares and an OR, no float
//! conversion; the real-unit figures of a [`DatapathReport`] are derived
//! from them once, when the report is built.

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

    /// Counts `n` results at once, none of them overflowed, `inexact` of
    /// them inexact: the same counts as recording each.
    #[inline(always)]
    pub fn record_exact(&mut self, n: u64, inexact: u64) {
        self.ops += n;
        self.inexact += inexact;
    }

    /// Adds another set of counts (e.g. from a worker thread).
    #[inline]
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

/// The range of the words one datapath produced: what an HLS tool's range
/// analysis records. Updated on every result, so it holds raw integers only,
/// as `u64` (every format is at most 64 bits wide, so a word's magnitude and
/// its ones' complement fit).
///
/// Merging two ranges (`merge`) gives the range of the union of their
/// results: max of maxima, min of minima, OR of the bit sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct DpRange {
    /// Largest |raw| seen (0 before the first result).
    pub max_abs_raw: u64,
    /// Smallest non-zero |raw| minus one; a zero word wraps to `u64::MAX`
    /// and so never wins the minimum (`u64::MAX`: no non-zero word yet).
    min_nonzero_m1: u64,
    /// OR of every |raw|: its lowest set bit is the lowest bit any result set
    /// (a word and its magnitude have the same trailing zeros).
    or_bits: u64,
}

impl Default for DpRange {
    fn default() -> Self {
        DpRange {
            max_abs_raw: 0,
            min_nonzero_m1: u64::MAX,
            or_bits: 0,
        }
    }
}

impl DpRange {
    /// Adds one result word (a raw word of a format of at most 64 bits).
    #[inline(always)]
    pub fn record(&mut self, raw: i128) {
        self.record_abs(raw.unsigned_abs() as u64);
    }

    /// Adds one result word by its magnitude.
    #[inline(always)]
    fn record_abs(&mut self, a: u64) {
        self.max_abs_raw = self.max_abs_raw.max(a);
        self.min_nonzero_m1 = self.min_nonzero_m1.min(a.wrapping_sub(1));
        self.or_bits |= a;
    }

    /// Adds several result words at once (raw words of a format of at most
    /// 64 bits): the same range as recording each of them.
    #[inline(always)]
    pub fn record_words(&mut self, raws: &[i64]) {
        for &r in raws {
            self.record_abs(r.unsigned_abs());
        }
    }

    /// The range of the union of both sets of results.
    #[inline]
    pub fn merge(&mut self, o: &DpRange) {
        self.max_abs_raw = self.max_abs_raw.max(o.max_abs_raw);
        self.min_nonzero_m1 = self.min_nonzero_m1.min(o.min_nonzero_m1);
        self.or_bits |= o.or_bits;
    }

    /// Smallest non-zero |raw| seen (None when every result was 0).
    pub fn min_nonzero_abs_raw(&self) -> Option<u64> {
        (self.min_nonzero_m1 != u64::MAX).then(|| self.min_nonzero_m1 + 1)
    }

    /// Bits beside the sign that the largest magnitude seen needs: its bit
    /// length (0 when every word was 0). One bit more than two's complement
    /// needs when that magnitude was a negative power of two (−2^k fits in k
    /// bits plus the sign): conservative, and the range is kept to one
    /// compare per result.
    pub fn magnitude_bits(&self) -> u32 {
        64 - self.max_abs_raw.leading_zeros()
    }

    /// Position of the lowest bit any result set (None when all were 0).
    pub fn lowest_set_bit(&self) -> Option<u32> {
        (self.or_bits != 0).then(|| self.or_bits.trailing_zeros())
    }
}

/// The counts and range of several results of one datapath, summed in registers by a
/// datapath function and handed to a sink at once ([`EventSink::record_tally`]): what the
/// same results recorded one by one do to a [`DatapathRegistry`] or a [`DpCounters`] (counts
/// are sums, the range max / min / OR, so the order does not matter).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tally {
    ops: u64,
    overflows: u64,
    inexact: u64,
    range: DpRange,
}

impl Tally {
    /// Adds one result word and its status: a raw word of a format whose words fit an `i64`
    /// ([`QFormat::fits_i64`]; every signed format, unsigned ones below 64 bits).
    #[inline(always)]
    pub fn add(&mut self, raw: i64, st: Status) {
        self.ops += 1;
        self.overflows += st.overflow as u64;
        self.inexact += st.inexact as u64;
        self.range.record_abs(raw.unsigned_abs());
    }

    /// Adds several result words (as [`Tally::add`] takes them) at once: word i overflowed
    /// when bit i of `overflow` is set, was inexact when bit i of `inexact` is.
    #[inline(always)]
    pub fn add_words(&mut self, raws: &[i64], overflow: u32, inexact: u32) {
        self.ops += raws.len() as u64;
        self.overflows += overflow.count_ones() as u64;
        self.inexact += inexact.count_ones() as u64;
        self.range.record_words(raws);
    }

    /// Adds one result word of any format (at most 64 bits, as [`DpRange::record`] takes it)
    /// and its status.
    #[inline(always)]
    pub fn add_word(&mut self, raw: i128, st: Status) {
        self.ops += 1;
        self.overflows += st.overflow as u64;
        self.inexact += st.inexact as u64;
        self.range.record(raw);
    }

    /// Adds the counts of `n` results, none of them overflowed, `inexact` of them inexact,
    /// without their words: those go into the range separately ([`Tally::record_range`]; a
    /// range is a max, a min and an OR, so a word seen again adds nothing).
    #[inline(always)]
    pub fn add_exact(&mut self, n: u64, inexact: u64) {
        self.ops += n;
        self.inexact += inexact;
    }

    /// Adds words (raw words of a format of at most 64 bits) to the range only, their counts
    /// being added by [`Tally::add_exact`].
    #[inline(always)]
    pub fn record_range(&mut self, raws: &[i64]) {
        self.range.record_words(raws);
    }

    /// Adds `n` results summed elsewhere (`kern::Words`): `overflows` and `inexact` of them
    /// overflowed and inexact, their words' largest magnitude, smallest non-zero magnitude
    /// minus one (wrapping: `u64::MAX` when none) and the OR of their magnitudes.
    #[inline(always)]
    pub fn add_parts(
        &mut self,
        n: u64,
        overflows: u64,
        inexact: u64,
        max_abs: u64,
        min_nonzero_m1: u64,
        or_bits: u64,
    ) {
        self.ops += n;
        self.overflows += overflows;
        self.inexact += inexact;
        self.range.merge(&DpRange {
            max_abs_raw: max_abs,
            min_nonzero_m1,
            or_bits,
        });
    }

    /// The counters these results add on a datapath whose overflow mode is `mode`.
    #[inline]
    pub fn counters(&self, mode: Overflow) -> DpCounters {
        let (saturations, wraps) = match mode {
            Overflow::Saturate => (self.overflows, 0),
            Overflow::Wrap => (0, self.overflows),
        };
        DpCounters {
            ops: self.ops,
            overflows: self.overflows,
            saturations,
            wraps,
            inexact: self.inexact,
        }
    }

    /// The range of these results.
    pub fn range(&self) -> &DpRange {
        &self.range
    }
}

/// Where operations report each result: its raw word (in the datapath's
/// format) and its [`Status`]. Generic (monomorphised) rather than `dyn`, so
/// the no-op sink compiles away.
pub trait EventSink {
    fn record(&mut self, dp: DpId, raw: i128, st: Status, mode: Overflow);

    /// Whether this sink only needs the counts and ranges of each datapath, so that a
    /// datapath function may sum several results into a [`Tally`] and hand it over with
    /// [`EventSink::record_tally`] instead of recording them one by one. False by default: a
    /// sink that sees every word (a test's observer) gets every word.
    const TALLIES: bool = false;

    /// Records the results summed in `t` on datapath `dp` (overflow mode `mode`): the same
    /// as recording each of them. Called only when [`EventSink::TALLIES`] is true.
    #[inline(always)]
    fn record_tally(&mut self, _dp: DpId, _t: &Tally, _mode: Overflow) {}

    /// Records `n` results of datapath `dp` that are exact, in range and already in its range
    /// (words recorded before: a range is a max, a min and an OR, so a word seen again adds
    /// nothing), by their count alone. Called only when [`EventSink::TALLIES`] is true; the
    /// default hands the sink a tally of `n` such results.
    #[inline(always)]
    fn record_exact_ops(&mut self, dp: DpId, n: u64, mode: Overflow) {
        let mut t = Tally::default();
        t.add_exact(n, 0);
        self.record_tally(dp, &t, mode);
    }

    /// A function unit (LUT) evaluated `input` (a raw word of its input
    /// format) to `output` (a raw word of datapath `dp`'s format, before any
    /// clamp the datapath applies). Ignored by default; an observer can
    /// check the unit's error inside the pipeline.
    #[inline(always)]
    fn lut(&mut self, _dp: DpId, _input: i128, _output: i128) {}

    /// Several results of datapath `dp` at once, none of them overflowed:
    /// `raws[i]` (a raw word of the datapath's format), inexact when bit i of
    /// `inexact` is set. The same as [`EventSink::record`] of each word in
    /// order, which is what the default does; a counting sink adds them in
    /// one step (counts are sums, the range a max, min and OR).
    #[inline(always)]
    fn record_words(&mut self, dp: DpId, raws: &[i64], inexact: u32, mode: Overflow) {
        for (i, &r) in raws.iter().enumerate() {
            let st = Status {
                overflow: false,
                inexact: inexact >> i & 1 == 1,
            };
            self.record(dp, r as i128, st, mode);
        }
    }
}

/// Counts everything into one counter set, whatever the datapath.
impl EventSink for DpCounters {
    #[inline]
    fn record(&mut self, _dp: DpId, _raw: i128, st: Status, mode: Overflow) {
        DpCounters::record(self, st, mode);
    }

    #[inline(always)]
    fn record_words(&mut self, _dp: DpId, raws: &[i64], inexact: u32, _mode: Overflow) {
        self.record_exact(raws.len() as u64, inexact.count_ones() as u64);
    }

    const TALLIES: bool = true;

    #[inline]
    fn record_tally(&mut self, _dp: DpId, t: &Tally, mode: Overflow) {
        self.merge(&t.counters(mode));
    }
}

/// Discards events.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoCount;

impl EventSink for NoCount {
    #[inline]
    fn record(&mut self, _: DpId, _: i128, _: Status, _: Overflow) {}

    #[inline(always)]
    fn record_words(&mut self, _: DpId, _: &[i64], _: u32, _: Overflow) {}

    const TALLIES: bool = true;
}

/// Both sinks see every event (e.g. a registry and a test's observer).
impl<A: EventSink, B: EventSink> EventSink for (A, B) {
    #[inline]
    fn record(&mut self, dp: DpId, raw: i128, st: Status, mode: Overflow) {
        self.0.record(dp, raw, st, mode);
        self.1.record(dp, raw, st, mode);
    }

    const TALLIES: bool = A::TALLIES && B::TALLIES;

    #[inline]
    fn record_tally(&mut self, dp: DpId, t: &Tally, mode: Overflow) {
        self.0.record_tally(dp, t, mode);
        self.1.record_tally(dp, t, mode);
    }

    #[inline]
    fn record_exact_ops(&mut self, dp: DpId, n: u64, mode: Overflow) {
        self.0.record_exact_ops(dp, n, mode);
        self.1.record_exact_ops(dp, n, mode);
    }

    #[inline]
    fn lut(&mut self, dp: DpId, input: i128, output: i128) {
        self.0.lut(dp, input, output);
        self.1.lut(dp, input, output);
    }

    #[inline]
    fn record_words(&mut self, dp: DpId, raws: &[i64], inexact: u32, mode: Overflow) {
        self.0.record_words(dp, raws, inexact, mode);
        self.1.record_words(dp, raws, inexact, mode);
    }
}

/// A sink borrowed mutably is a sink.
impl<T: EventSink + ?Sized> EventSink for &mut T {
    #[inline]
    fn record(&mut self, dp: DpId, raw: i128, st: Status, mode: Overflow) {
        (**self).record(dp, raw, st, mode);
    }

    const TALLIES: bool = T::TALLIES;

    #[inline]
    fn record_tally(&mut self, dp: DpId, t: &Tally, mode: Overflow) {
        (**self).record_tally(dp, t, mode);
    }

    #[inline(always)]
    fn record_exact_ops(&mut self, dp: DpId, n: u64, mode: Overflow) {
        (**self).record_exact_ops(dp, n, mode);
    }

    #[inline]
    fn lut(&mut self, dp: DpId, input: i128, output: i128) {
        (**self).lut(dp, input, output);
    }

    #[inline(always)]
    fn record_words(&mut self, dp: DpId, raws: &[i64], inexact: u32, mode: Overflow) {
        (**self).record_words(dp, raws, inexact, mode);
    }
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
            sink.record(self.id, r.raw(), st, self.fmt.overflow);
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
            sink.record(self.id, r.raw(), st, self.fmt.overflow);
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
        sink.record(self.id, r.raw(), st, self.fmt.overflow);
        r
    }

    /// `a * 2^(-n)`, counted.
    #[inline]
    pub fn shr<S: EventSink>(&self, a: Fx, n: u32, sink: &mut S) -> Fx {
        let (r, st) = a.shr(n, self.fmt);
        sink.record(self.id, r.raw(), st, self.fmt.overflow);
        r
    }

    /// Records a result computed elsewhere (e.g. by a function unit whose
    /// output format is this datapath's): its raw word and status.
    #[inline]
    pub fn count<S: EventSink>(&self, raw: i128, st: Status, sink: &mut S) {
        sink.record(self.id, raw, st, self.fmt.overflow);
    }

    /// Quantises an f64 into this datapath, counted.
    pub fn quantise<S: EventSink>(&self, x: f64, sink: &mut S) -> Result<Fx, FxError> {
        let (r, st) = Fx::from_f64(x, self.fmt)?;
        sink.record(self.id, r.raw(), st, self.fmt.overflow);
        Ok(r)
    }
}

/// One line of a report: the configured format, the event counts and the
/// range analysis of the words produced (fields defined in docs/REPORTS.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatapathReport {
    pub fmt: QFormat,
    pub counters: DpCounters,
    /// Integer bits of the format, sign included when signed:
    /// `total_bits − frac_bits`.
    pub int_bits: i32,
    /// Largest magnitude of a result, in real units (None: no result).
    pub max_abs: Option<f64>,
    /// Integer bits (sign included as the format does) that `max_abs`
    /// needs: the bit length of the largest word beyond the sign, minus
    /// `frac_bits`, plus the sign bit. When the datapath overflowed the
    /// words seen were clipped, so this is a lower bound, at least
    /// `int_bits + 1`. None when every result was 0.
    pub int_bits_needed: Option<i32>,
    /// `int_bits − int_bits_needed`: negative when the format is too narrow.
    pub headroom_bits: Option<i32>,
    /// Smallest non-zero magnitude of a result, in real units.
    pub min_abs: Option<f64>,
    /// Fraction bits that still changed a result: `frac_bits` minus the
    /// position of the lowest bit any result set (bits below it were zero in
    /// every word), so at most `frac_bits`; negative when even the lowest
    /// integer bits were always 0. None when every result was 0.
    pub frac_bits_used: Option<i32>,
}

impl DatapathReport {
    /// The report of a datapath of format `fmt` with these counts and range.
    pub fn new(fmt: QFormat, counters: DpCounters, range: &DpRange) -> DatapathReport {
        let frac = fmt.frac_bits as i32;
        let int_bits = fmt.total_bits as i32 - frac;
        let value = |raw: u64| raw as f64 * 2f64.powi(-frac);
        let any = counters.ops > 0;
        let needed = (range.max_abs_raw > 0).then(|| {
            let n = range.magnitude_bits() as i32 - frac + fmt.signed as i32;
            if counters.overflows > 0 {
                n.max(int_bits + 1)
            } else {
                n
            }
        });
        DatapathReport {
            fmt,
            counters,
            int_bits,
            max_abs: any.then(|| value(range.max_abs_raw)),
            int_bits_needed: needed,
            headroom_bits: needed.map(|n| int_bits - n),
            min_abs: range.min_nonzero_abs_raw().map(value),
            frac_bits_used: range.lowest_set_bit().map(|b| frac - b as i32),
        }
    }

    /// Whether any result saturated or wrapped.
    pub fn overflowed(&self) -> bool {
        self.counters.overflows > 0
    }
}

/// All datapaths of a model, their counters and ranges, in registration
/// order.
///
/// Serialisable for run records; deliberately not deserialisable, because
/// the parallel vectors must only be grown together by `register`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DatapathRegistry {
    names: Vec<String>,
    fmts: Vec<QFormat>,
    /// Counters and range of each datapath side by side: one bounds check and
    /// one cache line per recorded result.
    slots: Vec<Slot>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
struct Slot {
    counters: DpCounters,
    range: DpRange,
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
        self.slots.push(Slot::default());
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
        self.slots.get(dp.0 as usize).map(|s| &s.counters)
    }

    pub fn counters_mut(&mut self, dp: DpId) -> Option<&mut DpCounters> {
        self.slots.get_mut(dp.0 as usize).map(|s| &mut s.counters)
    }

    /// The range of the words datapath `dp` produced.
    pub fn range(&self, dp: DpId) -> Option<&DpRange> {
        self.slots.get(dp.0 as usize).map(|s| &s.range)
    }

    /// Zeroes all counters and ranges, keeping the datapaths.
    pub fn reset(&mut self) {
        self.slots.iter_mut().for_each(|s| *s = Slot::default());
    }

    /// Adds the counters of a registry with the same datapaths (e.g. one
    /// clone per worker thread) and widens the ranges to the union of both.
    /// Datapaths are matched by name; names that `other` has and `self`
    /// lacks are returned as an error.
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
            let o = other.slots[i];
            self.slots[j].counters.merge(&o.counters);
            self.slots[j].range.merge(&o.range);
        }
        Ok(())
    }

    /// Iterates `(name, format, counters)` in registration order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, QFormat, DpCounters)> + '_ {
        self.names
            .iter()
            .zip(&self.fmts)
            .zip(&self.slots)
            .map(|((n, f), s)| (n.as_str(), *f, s.counters))
    }

    /// Name-ordered report.
    pub fn report(&self) -> BTreeMap<String, DatapathReport> {
        self.iter()
            .zip(&self.slots)
            .map(|((n, f, c), s)| (n.to_string(), DatapathReport::new(f, c, &s.range)))
            .collect()
    }
}

impl EventSink for DatapathRegistry {
    #[inline]
    fn record(&mut self, dp: DpId, raw: i128, st: Status, mode: Overflow) {
        // A handle from another registry is ignored rather than panicking.
        if let Some(s) = self.slots.get_mut(dp.0 as usize) {
            s.counters.record(st, mode);
            s.range.record(raw);
        }
    }

    #[inline(always)]
    fn record_words(&mut self, dp: DpId, raws: &[i64], inexact: u32, _mode: Overflow) {
        if let Some(s) = self.slots.get_mut(dp.0 as usize) {
            s.counters
                .record_exact(raws.len() as u64, inexact.count_ones() as u64);
            s.range.record_words(raws);
        }
    }

    const TALLIES: bool = true;

    #[inline]
    fn record_tally(&mut self, dp: DpId, t: &Tally, mode: Overflow) {
        if let Some(s) = self.slots.get_mut(dp.0 as usize) {
            s.counters.merge(&t.counters(mode));
            s.range.merge(&t.range);
        }
    }

    #[inline(always)]
    fn record_exact_ops(&mut self, dp: DpId, n: u64, _mode: Overflow) {
        if let Some(s) = self.slots.get_mut(dp.0 as usize) {
            s.counters.record_exact(n, 0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::Rounding;

    /// Counting results that repeat recorded words by their number alone leaves a registry
    /// (and a counter set) as recording the words again does.
    #[test]
    fn exact_ops_count_like_repeated_words() {
        let mut reg = DatapathRegistry::new();
        let d = reg.register("d", QFormat::signed(16, 4)).unwrap();
        let st = Status::default();
        for w in [5i128, -300] {
            reg.record(d.id, w, st, Overflow::Saturate);
        }
        let (mut by_ops, mut by_words) = (reg.clone(), reg.clone());
        by_ops.record_exact_ops(d.id, 3, Overflow::Saturate);
        for w in [5i128, -300, 5] {
            by_words.record(d.id, w, st, Overflow::Saturate);
        }
        assert_eq!(by_ops, by_words);
        assert_eq!(by_ops.counters(d.id).unwrap().ops, 5);
        let mut c = DpCounters::default();
        c.record_exact_ops(d.id, 4, Overflow::Wrap);
        assert_eq!((c.ops, c.inexact, c.overflows), (4, 0, 0));
    }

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

    /// A tally of results recorded at once leaves a registry and a counter set as recording
    /// each result does, in both overflow modes, through a pair of sinks too.
    #[test]
    fn a_tally_is_its_results_recorded_one_by_one() {
        for mode in [Overflow::Saturate, Overflow::Wrap] {
            let mut one = DatapathRegistry::new();
            let f = QFormat::signed(16, 8).with_overflow(mode);
            let dp = one.register("x", f).unwrap();
            one.register("y", f).unwrap();
            let mut all = (one.clone(), DpCounters::default());
            let mut t = Tally::default();
            let words = [
                (300, false, true),
                (-7, true, false),
                (0, false, false),
                (-1000, true, true),
                (2, false, true),
            ];
            let mut w = Tally::default();
            let (mut ov, mut ix) = (0, 0);
            for (i, (raw, overflow, inexact)) in words.into_iter().enumerate() {
                let st = Status { overflow, inexact };
                one.record(dp.id, raw as i128, st, mode);
                t.add(raw, st);
                ov |= (overflow as u32) << i;
                ix |= (inexact as u32) << i;
            }
            // The same words at once.
            w.add_words(&words.map(|(r, _, _)| r), ov, ix);
            assert_eq!(w, t);
            const { assert!(<(DatapathRegistry, DpCounters) as EventSink>::TALLIES) };
            all.record_tally(dp.id, &t, mode);
            assert_eq!(all.0, one);
            assert_eq!(&all.1, one.counters(dp.id).unwrap());
            assert_eq!(one.counters(dp.id).unwrap().ops, 5);
        }
        const { assert!(!<(DatapathRegistry, Tracer) as EventSink>::TALLIES) };
    }

    /// A sink that wants every word (the default).
    struct Tracer;

    impl EventSink for Tracer {
        fn record(&mut self, _: DpId, _: i128, _: Status, _: Overflow) {}
    }

    #[test]
    fn range_analysis_of_the_words_seen() {
        let mut reg = DatapathRegistry::new();
        // S8.4: raw in [-128, 127], 3 integer bits + sign.
        let f = QFormat::signed(12, 4).with_rounding(Rounding::HalfEven);
        let dp = reg.register("x", f).unwrap();
        let v = |x: f64| Fx::from_f64(x, f).unwrap().0;
        let empty = reg.report()["x"].clone();
        assert_eq!(empty.max_abs, None);
        assert_eq!(empty.int_bits_needed, None);
        assert_eq!(empty.frac_bits_used, None);
        assert_eq!(empty.int_bits, 8);
        // 2.5 + 0.5 = 3.0, -1.5 - 0.5 = -2.0, 0.25 + 0 = 0.25, 0 + 0 = 0
        dp.add(v(2.5), v(0.5), &mut reg);
        dp.add(v(-1.5), v(-0.5), &mut reg);
        dp.add(v(0.25), v(0.0), &mut reg);
        dp.add(v(0.0), v(0.0), &mut reg);
        let r = reg.report()["x"].clone();
        assert_eq!(r.max_abs, Some(3.0));
        assert_eq!(r.min_abs, Some(0.25));
        // 3.0 needs 2 magnitude bits + sign.
        assert_eq!(r.int_bits_needed, Some(3));
        assert_eq!(r.headroom_bits, Some(5));
        // The lowest bit set is 2^-2: two of four fraction bits changed a result.
        assert_eq!(r.frac_bits_used, Some(2));
        let mut neg = DpRange::default();
        neg.record(-63);
        assert_eq!(neg.magnitude_bits(), 6);
        neg.record(64);
        assert_eq!(neg.magnitude_bits(), 7);
        // Saturation clips the words: the need is reported as at least one bit more.
        dp.mul(v(100.0), v(100.0), &mut reg);
        let s = reg.report()["x"].clone();
        assert_eq!(s.counters.saturations, 1);
        assert_eq!(s.int_bits_needed, Some(9));
        assert_eq!(s.headroom_bits, Some(-1));
        assert!(s.overflowed());
        // An unsigned format has no sign bit to count.
        let u = reg.register("u", QFormat::unsigned(8, 8)).unwrap();
        u.requantise(v(0.5), &mut reg);
        let ur = reg.report()["u"].clone();
        assert_eq!((ur.int_bits, ur.int_bits_needed), (0, Some(0)));
        assert_eq!(ur.frac_bits_used, Some(1));
    }

    #[test]
    fn merged_ranges_are_the_range_of_the_union() {
        let f = QFormat::signed(16, 8);
        let mut a = DatapathRegistry::new();
        let dp = a.register("x", f).unwrap();
        let mut b = a.clone();
        let mut c = a.clone();
        let w = |r: i128| Fx::from_raw(r, f).unwrap();
        let zero = w(0);
        dp.add(w(300), zero, &mut a); // 300 = 0b1_0010_1100
        dp.add(w(-7), zero, &mut a);
        dp.add(w(-1000), zero, &mut b);
        dp.add(w(2), zero, &mut b);
        dp.add(w(0), zero, &mut c);
        let mut all = DatapathRegistry::new();
        all.register("x", f).unwrap();
        for r in [300, -7, -1000, 2, 0] {
            dp.add(w(r), zero, &mut all);
        }
        let mut m = a.clone();
        m.merge(&b).unwrap();
        m.merge(&c).unwrap();
        assert_eq!(m.range(dp.id), all.range(dp.id));
        assert_eq!(m.report(), all.report());
        let r = &m.report()["x"];
        assert_eq!(r.max_abs, Some(1000.0 / 256.0));
        assert_eq!(r.min_abs, Some(2.0 / 256.0));
        assert_eq!(r.frac_bits_used, Some(8));
        // Merging an empty registry changes nothing; reset empties the range.
        let mut e = a.clone();
        e.reset();
        let before = a.report();
        a.merge(&e).unwrap();
        assert_eq!(a.range(dp.id).unwrap().max_abs_raw, 300);
        assert_eq!(a.report()["x"].max_abs, before["x"].max_abs);
        assert_eq!(e.range(dp.id), Some(&DpRange::default()));
        assert_eq!(e.report()["x"].min_abs, None);
    }
}
