//! Function units built the way hardware builds them: range reduction by
//! leading-zero count (or by splitting integer and fraction), a lookup table
//! of `2^index_bits` segments over the reduced argument, optional linear
//! interpolation inside a segment, and for the reciprocal optional
//! Newton–Raphson refinement. The table entries are quantised words, so the
//! error a design gets from a configuration is the error this code measures;
//! each unit also states the theoretical bound it is tested against.
//!
//! Tables are built once (allocation only in `new`); evaluation is integer
//! arithmetic with no allocation.

use crate::arith::{requant, Status};
use crate::format::{pow2, QFormat, Rounding};
use crate::fx::Fx;
use crate::FxError;
use serde::{Deserialize, Serialize};
use std::f64::consts::LN_2;

/// Largest accepted `index_bits` (a 65 537-entry table).
pub const MAX_INDEX_BITS: u8 = 16;
/// Largest accepted `entry_bits` (entries are computed in f64).
pub const MAX_ENTRY_BITS: u8 = 52;
/// Largest accepted Newton working fraction.
pub const MAX_WORK_BITS: u8 = 60;

/// Table geometry of a function unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LutConfig {
    /// The reduced argument's top `index_bits` fraction bits address the
    /// table: `2^index_bits` segments (`+1` entries when interpolating).
    pub index_bits: u8,
    /// Word length of one entry: unsigned, one integer bit, so
    /// `entry_bits - 1` fraction bits (entries hold values in `[0, 1]`).
    pub entry_bits: u8,
    /// Linear interpolation between the two entries bounding the segment,
    /// using all remaining argument bits; otherwise one entry per segment
    /// holding the mid-range value of the function on that segment.
    pub interpolate: bool,
    /// Newton–Raphson steps after the table (reciprocal only).
    #[serde(default)]
    pub newton_steps: u8,
    /// Fraction bits of the Newton working format; each product is truncated
    /// to it. 0 selects `min(2 * entry_bits, 60)`.
    #[serde(default)]
    pub work_bits: u8,
}

impl LutConfig {
    pub const fn new(index_bits: u8, entry_bits: u8, interpolate: bool) -> Self {
        LutConfig {
            index_bits,
            entry_bits,
            interpolate,
            newton_steps: 0,
            work_bits: 0,
        }
    }

    pub const fn with_newton(mut self, steps: u8, work_bits: u8) -> Self {
        self.newton_steps = steps;
        self.work_bits = work_bits;
        self
    }

    pub fn validate(&self, newton_allowed: bool) -> Result<(), FxError> {
        let e = |s: String| Err(FxError::LutConfig(s));
        if self.index_bits > MAX_INDEX_BITS {
            return e(format!(
                "index_bits = {} exceeds {MAX_INDEX_BITS}",
                self.index_bits
            ));
        }
        if !(2..=MAX_ENTRY_BITS).contains(&self.entry_bits) {
            return e(format!(
                "entry_bits = {} is outside 2..={MAX_ENTRY_BITS}",
                self.entry_bits
            ));
        }
        if !newton_allowed && self.newton_steps != 0 {
            return e("newton_steps is only meaningful for the reciprocal".into());
        }
        if self.newton_steps > 4 {
            return e(format!("newton_steps = {} exceeds 4", self.newton_steps));
        }
        if self.work_bits != 0 && !(4..=MAX_WORK_BITS).contains(&self.work_bits) {
            return e(format!(
                "work_bits = {} must be 0 (auto) or 4..={MAX_WORK_BITS}",
                self.work_bits
            ));
        }
        Ok(())
    }

    fn work(&self) -> u32 {
        if self.work_bits == 0 {
            (2 * self.entry_bits as u32).min(MAX_WORK_BITS as u32)
        } else {
            self.work_bits as u32
        }
    }
}

/// A table over `t in [0, 1)` of `g(t)`, entries in U1.(entry_bits-1).
#[derive(Clone, Debug, PartialEq)]
struct Table {
    cfg: LutConfig,
    fe: u32,
    e: Vec<i64>,
}

impl Table {
    fn build(cfg: LutConfig, g: impl Fn(f64) -> f64) -> Table {
        let fe = cfg.entry_bits as u32 - 1;
        let n = 1usize << cfg.index_bits;
        let h = 1.0 / n as f64;
        let scale = pow2(fe as i32);
        let maxe = (1i64 << cfg.entry_bits) - 1;
        let q = |v: f64| ((v * scale).round() as i64).clamp(0, maxe);
        let e = if cfg.interpolate {
            (0..=n).map(|i| q(g(i as f64 * h))).collect()
        } else {
            (0..n)
                .map(|i| q(0.5 * (g(i as f64 * h) + g((i + 1) as f64 * h))))
                .collect()
        };
        Table { cfg, fe, e }
    }

    /// `g(t)` for `t = frac / 2^width`, returned as `(y, s)` meaning
    /// `y * 2^-(fe + s)`. Exact given the entries (no intermediate rounding).
    #[inline]
    fn approx(&self, frac: u128, width: u32) -> (i128, u32) {
        let k = self.cfg.index_bits as u32;
        let (idx, rem, s) = if width >= k {
            let s = width - k;
            ((frac >> s) as usize, frac & ((1u128 << s) - 1), s)
        } else {
            ((frac << (k - width)) as usize, 0, 0)
        };
        let idx = idx.min(self.e.len() - 1);
        if self.cfg.interpolate {
            let e0 = self.e[idx] as i128;
            let e1 = self.e[(idx + 1).min(self.e.len() - 1)] as i128;
            ((e0 << s) + (e1 - e0) * rem as i128, s)
        } else {
            (self.e[idx] as i128, 0)
        }
    }
}

impl Table {
    /// [`Table::approx`] on 64-bit words, for `width` ≤ 63 and `entry_bits + width −
    /// index_bits ≤ 61` (so that the interpolation stays below 2^62): the same `(y, s)`.
    #[inline(always)]
    fn approx64(&self, frac: u64, width: u32) -> (i64, u32) {
        let k = self.cfg.index_bits as u32;
        let (idx, rem, s) = if width >= k {
            let s = width - k;
            ((frac >> s) as usize, frac & ((1u64 << s) - 1), s)
        } else {
            ((frac << (k - width)) as usize, 0, 0)
        };
        let idx = idx.min(self.e.len() - 1);
        if self.cfg.interpolate {
            let e0 = self.e[idx];
            let e1 = self.e[(idx + 1).min(self.e.len() - 1)];
            ((e0 << s) + (e1 - e0) * rem as i64, s)
        } else {
            (self.e[idx], 0)
        }
    }

    /// The largest `width` [`Table::approx64`] takes (None: none).
    fn width64(&self) -> Option<u32> {
        let smax = 61i32 - self.cfg.entry_bits as i32;
        (smax > 0).then(|| (self.cfg.index_bits as u32 + smax as u32).min(62))
    }
}

/// Maximum rounding error of a result format's rounding mode, in ulps.
fn round_ulps(r: Rounding) -> f64 {
    match r {
        Rounding::Truncate => 1.0,
        Rounding::HalfUp | Rounding::HalfEven => 0.5,
    }
}

/// Result of measuring a unit against the f64 reference function.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Inputs evaluated (excluding those skipped).
    pub points: u64,
    /// Inputs skipped because the result overflowed the output format
    /// (saturation there is intended) or the input is outside the domain.
    pub skipped: u64,
    /// Largest |unit(x) − f(x)|, in output value units.
    pub max_abs_error: f64,
    /// The same in output ulps.
    pub max_ulps: f64,
    /// Largest |unit(x) − f(x)| / |f(x)| (over f(x) ≠ 0).
    pub max_rel_error: f64,
    /// Input at which `max_abs_error` occurred.
    pub worst_input: f64,
    /// Largest ratio of the error to the unit's theoretical bound at that
    /// input ([`FunctionUnit::error_bound`]); at most 1 if the theory holds.
    pub max_bound_ratio: f64,
    /// Whether outputs were monotone in the function's direction over the
    /// (sorted) evaluated inputs.
    pub monotone: bool,
}

/// Common interface of the function units.
pub trait FunctionUnit {
    fn input(&self) -> QFormat;
    fn output(&self) -> QFormat;
    /// Evaluates on a raw word of the input format.
    fn eval_raw(&self, raw: i128) -> (i128, Status);
    /// The exact function, for measurement.
    fn reference(&self, x: f64) -> f64;
    /// Whether `x` is in the function's domain.
    fn in_domain(&self, x: f64) -> bool;
    /// +1 if increasing, −1 if decreasing (on each sign's half for 1/x).
    fn direction(&self) -> i32;
    /// Theoretical bound on |unit(x) − f(x)| at raw input `raw`.
    fn error_bound(&self, raw: i128) -> f64;

    /// Evaluates an [`Fx`], first requantising it into the input format if
    /// it has another one (the statuses are merged).
    fn eval(&self, x: Fx) -> (Fx, Status) {
        let (xi, s0) = if x.fmt() == self.input() {
            (x, Status::default())
        } else {
            x.requantise(self.input())
        };
        let (r, s1) = self.eval_raw(xi.raw());
        let out = Fx::from_raw(r, self.output()).unwrap_or(xi);
        (out, s0.merge(s1))
    }

    /// Exhaustive over the input format if it has at most 2^20 words,
    /// otherwise dense: every binade of the input (each power-of-two range
    /// of raw words) gets 4096 evenly spaced words plus 1024 pseudo-random
    /// ones, so every table segment of every binade is visited.
    fn error_stats(&self) -> ErrorStats {
        self.error_stats_in(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// [`error_stats`] restricted to inputs `x` with `lo <= x < hi` (e.g. the
    /// reduced range `[1, 2)`, to see the table's own accuracy).
    ///
    /// [`error_stats`]: FunctionUnit::error_stats
    fn error_stats_in(&self, lo: f64, hi: f64) -> ErrorStats {
        let inp = self.input();
        let out = self.output();
        let mut raws: Vec<i128> = Vec::new();
        if inp.bits() <= 20 {
            raws.extend(inp.min_raw()..=inp.max_raw());
        } else {
            let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
            let mut rnd = move || {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                seed
            };
            let top = inp.bits() - inp.signed as u32;
            for p in 0..top {
                let lo = 1i128 << p;
                let span = lo; // words lo..2*lo
                let n = span.min(4096);
                for j in 0..n {
                    raws.push(lo + span * j / n);
                }
                for _ in 0..1024.min(span) {
                    raws.push(lo + (rnd() as i128).rem_euclid(span));
                }
            }
            raws.push(inp.max_raw());
            raws.push(0);
            if inp.signed {
                let pos: Vec<i128> = raws.clone();
                raws.extend(pos.iter().map(|r| -r));
                raws.push(inp.min_raw());
            }
            raws.sort_unstable();
            raws.dedup();
        }
        let mut st = ErrorStats {
            monotone: true,
            ..ErrorStats::default()
        };
        let ulp = out.resolution();
        let dir = self.direction();
        let mut prev: Option<(i128, i128)> = None;
        for &r in &raws {
            let x = inp.to_f64(r);
            if !(lo..hi).contains(&x) {
                continue;
            }
            if !self.in_domain(x) {
                st.skipped += 1;
                continue;
            }
            let (y, s) = self.eval_raw(r);
            if let Some((pr, py)) = prev {
                // 1/x is decreasing on each side of 0 only.
                let same_side = (pr < 0) == (r < 0);
                if same_side && ((dir > 0 && y < py) || (dir < 0 && y > py)) {
                    st.monotone = false;
                }
            }
            prev = Some((r, y));
            if s.overflow {
                st.skipped += 1;
                continue;
            }
            let exact = self.reference(x);
            let err = (out.to_f64(y) - exact).abs();
            st.points += 1;
            if exact != 0.0 {
                st.max_rel_error = st.max_rel_error.max(err / exact.abs());
            }
            if err > st.max_abs_error {
                st.max_abs_error = err;
                st.worst_input = x;
            }
            let b = self.error_bound(r);
            if b > 0.0 {
                st.max_bound_ratio = st.max_bound_ratio.max(err / b);
            }
        }
        st.max_ulps = st.max_abs_error / ulp;
        st
    }

    /// Largest absolute error over the input domain (see [`error_stats`]).
    ///
    /// [`error_stats`]: FunctionUnit::error_stats
    fn worst_case_error(&self) -> f64 {
        self.error_stats().max_abs_error
    }
}

fn check_formats(input: &QFormat, output: &QFormat) -> Result<(), FxError> {
    input.validate()?;
    output.validate()?;
    Ok(())
}

/// Position of the most significant set bit of a positive raw word.
#[inline]
fn msb(r: u128) -> u32 {
    127 - r.leading_zeros()
}

/// Error of the table part, in units of the reduced function's value, from
/// the classic bounds: constant per segment `h/2 * max|g'|`, linear
/// interpolation `h^2/8 * max|g''|`, plus half an entry ulp of quantisation
/// and a 2^-60 allowance for computing the entries in f64.
fn table_bound(cfg: &LutConfig, d1: f64, d2: f64) -> f64 {
    let h = pow2(-(cfg.index_bits as i32));
    let approx = if cfg.interpolate {
        h * h / 8.0 * d2
    } else {
        h / 2.0 * d1
    };
    approx + pow2(-(cfg.entry_bits as i32)) + pow2(-60)
}

// ---------------------------------------------------------------------------

/// `1/x`, as used for a division `a / x = a * (1/x)`.
///
/// Range reduction: `|x| = m * 2^e` with `m in [1, 2)` from the leading-zero
/// count; the table approximates `1/m in (1/2, 1]`; the result is scaled by
/// `2^-e` (a shift) and rounded once into the output format. Negative inputs
/// give `-(1/|x|)`. `1/0` returns the output's maximum, flagged overflow.
#[derive(Clone, Debug, PartialEq)]
pub struct Reciprocal {
    input: QFormat,
    output: QFormat,
    t: Table,
    /// The largest leading-one position `p` of an input magnitude for which the table step
    /// runs on `u64` / `i64` words ([`Reciprocal::eval64`]): the interpolation
    /// `(e0 << s) + (e1 − e0)·rem` with `s = p − index_bits` stays below 2^62. None: every
    /// input takes the `u128` path (Newton steps, or entries too wide).
    p64: Option<u32>,
}

impl Reciprocal {
    pub fn new(cfg: LutConfig, input: QFormat, output: QFormat) -> Result<Self, FxError> {
        cfg.validate(true)?;
        check_formats(&input, &output)?;
        let t = Table::build(cfg, |t| 1.0 / (1.0 + t));
        let p64 = t.width64().filter(|_| cfg.newton_steps == 0);
        Ok(Reciprocal {
            input,
            output,
            t,
            p64,
        })
    }

    /// [`FunctionUnit::eval_raw`] on `u128` / `i128` words (any input).
    fn eval_wide(&self, raw: i128) -> (i128, Status) {
        if raw == 0 {
            return (
                self.output.max_raw(),
                Status {
                    overflow: true,
                    inexact: false,
                },
            );
        }
        // Clamp garbage raws into 64-bit magnitude so shifts stay in range.
        let r = raw.unsigned_abs().min(1u128 << 64);
        let p = msb(r);
        let (y, fy) = self.mantissa(r, p);
        let y = if raw < 0 { -y } else { y };
        // 1/x = y * 2^-fy * 2^(f - p)
        requant(y, fy + p as i32 - self.input.frac(), &self.output)
    }

    /// [`FunctionUnit::eval_raw`] on a non-zero input below 2^63 in magnitude whose leading
    /// one is at most `p64`: the same table step and rounding on 64-bit words.
    #[inline(always)]
    fn eval64(&self, raw: i64, pmax: u32) -> Option<(i128, Status)> {
        if raw == 0 {
            return None;
        }
        let r = raw.unsigned_abs();
        let p = 63 - r.leading_zeros();
        if p > pmax {
            return None;
        }
        let (y, s) = self.t.approx64(r - (1u64 << p), p);
        let fy = (self.t.fe + s) as i32;
        let y = if raw < 0 { -y } else { y };
        Some(requant(
            y as i128,
            fy + p as i32 - self.input.frac(),
            &self.output,
        ))
    }

    pub fn config(&self) -> LutConfig {
        self.t.cfg
    }

    /// `1/m` for `m = r / 2^p`, as `(y, frac)`.
    #[inline]
    fn mantissa(&self, r: u128, p: u32) -> (i128, i32) {
        let (y, s) = self.t.approx(r - (1u128 << p), p);
        let fy = (self.t.fe + s) as i32;
        let steps = self.t.cfg.newton_steps;
        if steps == 0 {
            return (y, fy);
        }
        let w = self.t.cfg.work() as i32;
        let to_w = |v: i128, f: i32| -> i128 {
            if f >= w {
                v >> (f - w)
            } else {
                v << (w - f)
            }
        };
        let mut yw = to_w(y, fy);
        // m truncated to the working precision, in [1, 2)
        let mw = to_w(r as i128, p as i32);
        let two = 2i128 << w;
        for _ in 0..steps {
            let t = (mw * yw) >> w;
            yw = (yw * (two - t)) >> w;
        }
        (yw, w)
    }
}

impl FunctionUnit for Reciprocal {
    fn input(&self) -> QFormat {
        self.input
    }
    fn output(&self) -> QFormat {
        self.output
    }

    #[inline]
    fn eval_raw(&self, raw: i128) -> (i128, Status) {
        if let (Some(pmax), Ok(v)) = (self.p64, i64::try_from(raw)) {
            if let Some(r) = self.eval64(v, pmax) {
                return r;
            }
        }
        self.eval_wide(raw)
    }

    fn reference(&self, x: f64) -> f64 {
        1.0 / x
    }
    fn in_domain(&self, x: f64) -> bool {
        x != 0.0
    }
    fn direction(&self) -> i32 {
        -1
    }

    fn error_bound(&self, raw: i128) -> f64 {
        let cfg = &self.t.cfg;
        let mut e = table_bound(cfg, 1.0, 2.0);
        if cfg.newton_steps > 0 {
            let w = pow2(-(cfg.work() as i32));
            // relative error of the seed; each step squares it and adds the
            // truncations of m, of m*y and of y*(2 - m*y)
            let mut d = 2.0 * e + w;
            for _ in 0..cfg.newton_steps {
                d = d * d + 4.0 * w;
            }
            e = d;
        }
        let r = raw.unsigned_abs().max(1);
        let p = msb(r) as i32;
        let scale = pow2(self.input.frac() - p);
        scale * e + round_ulps(self.output.rounding) * self.output.resolution()
    }
}

// ---------------------------------------------------------------------------

/// `log2(x)` for `x > 0`: `x = m * 2^e`, result `e + log2(m)`, the integer
/// part exact and `log2(m) in [0, 1)` from the table. `x <= 0` returns the
/// output's minimum, flagged overflow.
#[derive(Clone, Debug, PartialEq)]
pub struct Log2 {
    input: QFormat,
    output: QFormat,
    t: Table,
    /// As [`Reciprocal`]'s: the largest leading-one position of the 64-bit step.
    p64: Option<u32>,
}

impl Log2 {
    pub fn new(cfg: LutConfig, input: QFormat, output: QFormat) -> Result<Self, FxError> {
        cfg.validate(false)?;
        check_formats(&input, &output)?;
        let t = Table::build(cfg, |t| (1.0 + t).log2());
        // (e << fy) + y with |e| < 2^8 (the leading one's position minus the input's
        // fraction bits) below 2^62: widths 8 bits short of the table's.
        let p64 = t.width64().and_then(|w| w.checked_sub(8));
        Ok(Log2 {
            input,
            output,
            t,
            p64,
        })
    }

    /// [`FunctionUnit::eval_raw`] on a positive input below 2^63 whose leading one is at
    /// most `pmax`: the same table step and rounding on 64-bit words.
    #[inline(always)]
    fn eval64(&self, raw: i64, pmax: u32) -> Option<(i128, Status)> {
        if raw <= 0 {
            return None;
        }
        let p = 63 - raw.leading_zeros();
        if p > pmax {
            return None;
        }
        let (y, s) = self.t.approx64(raw as u64 - (1u64 << p), p);
        let fy = (self.t.fe + s) as i32;
        let e = p as i64 - self.input.frac() as i64;
        Some(requant(((e << fy) + y) as i128, fy, &self.output))
    }

    /// [`FunctionUnit::eval_raw`] on `u128` / `i128` words (any input).
    fn eval_wide(&self, raw: i128) -> (i128, Status) {
        if raw <= 0 {
            return (
                self.output.min_raw(),
                Status {
                    overflow: true,
                    inexact: false,
                },
            );
        }
        let r = (raw as u128).min(1u128 << 64);
        let p = msb(r);
        let (y, s) = self.t.approx(r - (1u128 << p), p);
        let fy = (self.t.fe + s) as i32;
        let e = p as i128 - self.input.frac() as i128;
        requant((e << fy) + y, fy, &self.output)
    }

    pub fn config(&self) -> LutConfig {
        self.t.cfg
    }
}

impl FunctionUnit for Log2 {
    fn input(&self) -> QFormat {
        self.input
    }
    fn output(&self) -> QFormat {
        self.output
    }

    #[inline]
    fn eval_raw(&self, raw: i128) -> (i128, Status) {
        if let (Some(pmax), Ok(v)) = (self.p64, i64::try_from(raw)) {
            if let Some(r) = self.eval64(v, pmax) {
                return r;
            }
        }
        self.eval_wide(raw)
    }

    fn reference(&self, x: f64) -> f64 {
        x.log2()
    }
    fn in_domain(&self, x: f64) -> bool {
        x > 0.0
    }
    fn direction(&self) -> i32 {
        1
    }

    fn error_bound(&self, _raw: i128) -> f64 {
        let d = 1.0 / LN_2; // max |g'| and |g''| of log2(1+t) on [0,1], at t=0
        table_bound(&self.t.cfg, d, d) + round_ulps(self.output.rounding) * self.output.resolution()
    }
}

// ---------------------------------------------------------------------------

/// `2^x`: `x = n + t` with `n = floor(x)` (the integer bits, a shift) and
/// `t in [0, 1)` (the fraction bits, the table holds `2^t - 1` so that the
/// leading one is implicit). Very negative `x` underflows to 0 (or the
/// rounding mode's nearest word); large `x` overflows per the output mode.
#[derive(Clone, Debug, PartialEq)]
pub struct Exp2 {
    input: QFormat,
    output: QFormat,
    t: Table,
    /// Whether inputs that fit an `i64` take the table step on 64-bit words
    /// ([`Exp2::eval64`]): the input has 1..=62 fraction bits and the interpolation
    /// `(e0 << s) + (e1 − e0)·rem`, `s = frac − index_bits`, and 1 + g stay below 2^62.
    fast: bool,
}

impl Exp2 {
    pub fn new(cfg: LutConfig, input: QFormat, output: QFormat) -> Result<Self, FxError> {
        cfg.validate(false)?;
        check_formats(&input, &output)?;
        let f = input.frac();
        let t = Table::build(cfg, |t| t.exp2() - 1.0);
        // 1 + g below 2^62 too: (1 << fy) ≤ 2^(entry_bits − 1 + s).
        let fast = f >= 1 && t.width64().is_some_and(|w| f as u32 <= w);
        Ok(Exp2 {
            input,
            output,
            t,
            fast,
        })
    }

    /// [`FunctionUnit::eval_raw`] on an input that fits an `i64` (the input format has
    /// 1..=62 fraction bits): the same split, table step and rounding on 64-bit words.
    #[inline(always)]
    fn eval64(&self, raw: i64) -> (i128, Status) {
        let f = self.input.frac() as u32;
        let n = (raw >> f).clamp(-EXP2_N_CLAMP as i64, EXP2_N_CLAMP as i64) as i32;
        let t = (raw as u64) & ((1u64 << f) - 1);
        let (g, s) = self.t.approx64(t, f);
        let fy = (self.t.fe + s) as i32;
        let y = (1i64 << fy) + g;
        requant(y as i128, fy - n, &self.output)
    }

    /// [`FunctionUnit::eval_raw`] on `u128` / `i128` words (any input).
    fn eval_wide(&self, raw: i128) -> (i128, Status) {
        let raw = raw.clamp(-(1i128 << 64), 1i128 << 64);
        let (n, t, width) = self.split(raw);
        let n = n.clamp(-EXP2_N_CLAMP, EXP2_N_CLAMP) as i32;
        // table index bits beyond 64 carry nothing: inputs are <= 64 bits
        let (t, width) = if width > 64 {
            (t >> (width - 64), 64)
        } else {
            (t, width)
        };
        let (g, s) = self.t.approx(t, width);
        let fy = (self.t.fe + s) as i32;
        let y = (1i128 << fy) + g;
        requant(y, fy - n, &self.output)
    }

    pub fn config(&self) -> LutConfig {
        self.t.cfg
    }

    /// Splits into `(n, t, width)` with `x = n + t / 2^width`.
    #[inline]
    fn split(&self, raw: i128) -> (i128, u128, u32) {
        let f = self.input.frac();
        if f <= 0 {
            let n = if raw == 0 {
                0
            } else if (-f) >= 40 {
                // |x| >= 2^40: far beyond EXP2_N_CLAMP either way
                raw.signum() << 100
            } else {
                raw << (-f)
            };
            (n, 0, 0)
        } else {
            let f = f as u32;
            let n = if f >= 127 { raw >> 127 } else { raw >> f };
            let t = if f >= 127 {
                raw as u128
            } else {
                (raw as u128) & ((1u128 << f) - 1)
            };
            (n, t, f.min(127))
        }
    }
}

/// Beyond |n| = 300 every output format (|value| < 2^128, ulp >= 2^-120)
/// sees either overflow or a value below half its ulp.
const EXP2_N_CLAMP: i128 = 300;

impl FunctionUnit for Exp2 {
    fn input(&self) -> QFormat {
        self.input
    }
    fn output(&self) -> QFormat {
        self.output
    }

    #[inline]
    fn eval_raw(&self, raw: i128) -> (i128, Status) {
        if self.fast {
            if let Ok(v) = i64::try_from(raw) {
                return self.eval64(v);
            }
        }
        self.eval_wide(raw)
    }

    fn reference(&self, x: f64) -> f64 {
        x.exp2()
    }
    fn in_domain(&self, _x: f64) -> bool {
        true
    }
    fn direction(&self) -> i32 {
        1
    }

    fn error_bound(&self, raw: i128) -> f64 {
        let (n, _, _) = self.split(raw.clamp(-(1i128 << 64), 1i128 << 64));
        let n = n.clamp(-EXP2_N_CLAMP, EXP2_N_CLAMP) as i32;
        // g(t) = 2^t - 1: max |g'| = 2 ln2, max |g''| = 2 ln2^2 (at t = 1)
        let e = table_bound(&self.t.cfg, 2.0 * LN_2, 2.0 * LN_2 * LN_2);
        pow2(n) * e + round_ulps(self.output.rounding) * self.output.resolution()
    }
}

// ---------------------------------------------------------------------------

/// `1/√x` for `x > 0`, for normalising vectors (`v·(1/√(v·v))`).
///
/// Range reduction: `x = m · 2^e` with `m in [1, 2)` from the leading-zero count; with
/// `e = 2h + o` (`o` the exponent's parity bit) the result is `g_o(m) · 2^(−h)`, where
/// `g_0(m) = 1/√m` and `g_1(m) = 1/√(2m)`, both in `(½, 1]`: two tables of `2^index_bits`
/// segments (the parity bit is one more address bit), the scaling a shift. `x <= 0` returns
/// the output's maximum, flagged overflow.
#[derive(Clone, Debug, PartialEq)]
pub struct Rsqrt {
    input: QFormat,
    output: QFormat,
    even: Table,
    odd: Table,
}

impl Rsqrt {
    pub fn new(cfg: LutConfig, input: QFormat, output: QFormat) -> Result<Self, FxError> {
        cfg.validate(false)?;
        check_formats(&input, &output)?;
        Ok(Rsqrt {
            input,
            output,
            even: Table::build(cfg, |t| 1.0 / (1.0 + t).sqrt()),
            odd: Table::build(cfg, |t| 1.0 / (2.0 * (1.0 + t)).sqrt()),
        })
    }

    pub fn config(&self) -> LutConfig {
        self.even.cfg
    }

    /// `(p, h)` of a positive raw word: its leading bit and the halved exponent `h`.
    #[inline]
    fn reduce(&self, r: u128) -> (u32, i32, bool) {
        let p = msb(r);
        let e = p as i32 - self.input.frac();
        (p, e.div_euclid(2), e.rem_euclid(2) == 1)
    }
}

impl FunctionUnit for Rsqrt {
    fn input(&self) -> QFormat {
        self.input
    }
    fn output(&self) -> QFormat {
        self.output
    }

    #[inline]
    fn eval_raw(&self, raw: i128) -> (i128, Status) {
        if raw <= 0 {
            return (
                self.output.max_raw(),
                Status {
                    overflow: true,
                    inexact: false,
                },
            );
        }
        let r = (raw as u128).min(1u128 << 64);
        let (p, h, odd) = self.reduce(r);
        let t = if odd { &self.odd } else { &self.even };
        let (y, s) = t.approx(r - (1u128 << p), p);
        let fy = (t.fe + s) as i32;
        // 1/√x = y · 2^(−fy) · 2^(−h)
        requant(y, fy + h, &self.output)
    }

    fn reference(&self, x: f64) -> f64 {
        1.0 / x.sqrt()
    }
    fn in_domain(&self, x: f64) -> bool {
        x > 0.0
    }
    fn direction(&self) -> i32 {
        -1
    }

    fn error_bound(&self, raw: i128) -> f64 {
        // g(t) = (1 + t)^(−½): max |g'| = ½, max |g''| = ¾ (at t = 0); g_1 = g/√2 is smaller.
        let e = table_bound(&self.even.cfg, 0.5, 0.75);
        let r = raw.unsigned_abs().clamp(1, 1u128 << 64);
        let (_, h, _) = self.reduce(r);
        pow2(-h) * e + round_ulps(self.output.rounding) * self.output.resolution()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::Overflow;
    use proptest::prelude::*;

    /// The shipped units (the baseline's depth reciprocal and transparency exp2) take the
    /// 64-bit step, the proptests below compare it with the wide one.
    #[test]
    fn shipped_units_take_the_64_bit_step() {
        let cfg = LutConfig::new(8, 18, true);
        let depth = QFormat::signed(32, 20);
        let u = Reciprocal::new(cfg, depth, QFormat::unsigned(32, 20)).unwrap();
        let pmax = u.p64.unwrap();
        assert!(pmax >= 31);
        assert!(u.eval64(depth.max_raw() as i64, pmax).is_some());
        let e = Exp2::new(cfg, QFormat::signed(24, 16), QFormat::unsigned(15, 14)).unwrap();
        assert!(e.fast);
        let l = Log2::new(LutConfig::new(10, 24, true), depth, QFormat::signed(18, 12)).unwrap();
        assert!(l.p64.is_some_and(|p| p >= 31));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2048))]

        /// The reciprocal's 64-bit table step is its `u128` step on every input: any
        /// configuration (with and without interpolation or Newton steps), input and output
        /// format, rounding and overflow mode, inputs at 0, ±1, powers of two, the extremes
        /// and anything.
        #[test]
        fn reciprocal_64_bit_step_is_the_wide_step(
            k in 2u8..=12, e in 4u8..=30, interp in any::<bool>(), newton in 0u8..=2,
            it in 8u8..=64, ifr in 0i8..=40, ot in 8u8..=64, ofr in 0i8..=40,
            signed in any::<bool>(), round in 0u8..3, wrap in any::<bool>(),
            sel in any::<u8>(), x in any::<i128>(),
        ) {
            let mut cfg = LutConfig::new(k, e, interp);
            if newton > 0 {
                cfg = cfg.with_newton(newton, 0);
            }
            let r = [Rounding::Truncate, Rounding::HalfUp, Rounding::HalfEven][round as usize];
            let o = if wrap { Overflow::Wrap } else { Overflow::Saturate };
            let inp = QFormat::new(it, ifr, true, Rounding::HalfEven, Overflow::Saturate).unwrap();
            let out = QFormat::new(ot, ofr, signed, r, o).unwrap();
            let Ok(u) = Reciprocal::new(cfg, inp, out) else { return Ok(()); };
            let raw = match sel % 8 {
                0 => 0,
                1 => 1,
                2 => -1,
                3 => 1i128 << (x as u32 % 64),
                4 => -(1i128 << (x as u32 % 64)),
                5 => i64::MAX as i128,
                6 => x % (1i128 << it.min(63)),
                _ => x,
            };
            prop_assert_eq!(u.eval_raw(raw), u.eval_wide(raw), "{:?} {:?} {:?} {}", cfg, inp, out, raw);
        }

        /// The same for log2's 64-bit table step.
        #[test]
        fn log2_64_bit_step_is_the_wide_step(
            k in 2u8..=12, e in 4u8..=30, interp in any::<bool>(),
            it in 8u8..=64, ifr in -20i8..=64, ot in 8u8..=64, ofr in 0i8..=40,
            signed in any::<bool>(), round in 0u8..3, wrap in any::<bool>(),
            sel in any::<u8>(), x in any::<i128>(),
        ) {
            let cfg = LutConfig::new(k, e, interp);
            let r = [Rounding::Truncate, Rounding::HalfUp, Rounding::HalfEven][round as usize];
            let o = if wrap { Overflow::Wrap } else { Overflow::Saturate };
            let inp = QFormat::new(it, ifr, true, Rounding::HalfEven, Overflow::Saturate).unwrap();
            let out = QFormat::new(ot, ofr, signed, r, o).unwrap();
            let Ok(u) = Log2::new(cfg, inp, out) else { return Ok(()); };
            let raw = match sel % 8 {
                0 => 0,
                1 => 1,
                2 => -1,
                3 => 1i128 << (x as u32 % 64),
                4 => (1i128 << (x as u32 % 64)) - 1,
                5 => i64::MAX as i128,
                6 => x % (1i128 << it.min(63)),
                _ => x,
            };
            prop_assert_eq!(u.eval_raw(raw), u.eval_wide(raw), "{:?} {:?} {:?} {}", cfg, inp, out, raw);
        }

        /// The same for exp2's 64-bit split and table step.
        #[test]
        fn exp2_64_bit_step_is_the_wide_step(
            k in 2u8..=12, e in 4u8..=30, interp in any::<bool>(),
            it in 8u8..=64, ifr in -4i8..=64, ot in 8u8..=64, ofr in 0i8..=40,
            signed in any::<bool>(), round in 0u8..3, wrap in any::<bool>(),
            sel in any::<u8>(), x in any::<i128>(),
        ) {
            let cfg = LutConfig::new(k, e, interp);
            let r = [Rounding::Truncate, Rounding::HalfUp, Rounding::HalfEven][round as usize];
            let o = if wrap { Overflow::Wrap } else { Overflow::Saturate };
            let inp = QFormat::new(it, ifr, true, Rounding::HalfEven, Overflow::Saturate).unwrap();
            let out = QFormat::new(ot, ofr, signed, r, o).unwrap();
            let Ok(u) = Exp2::new(cfg, inp, out) else { return Ok(()); };
            let raw = match sel % 8 {
                0 => 0,
                1 => 1,
                2 => -1,
                3 => 1i128 << (x as u32 % 64),
                4 => -(1i128 << (x as u32 % 64)),
                5 => i64::MIN as i128,
                6 => x % (1i128 << it.min(63)),
                _ => x,
            };
            prop_assert_eq!(u.eval_raw(raw), u.eval_wide(raw), "{:?} {:?} {:?} {}", cfg, inp, out, raw);
        }
    }
}
