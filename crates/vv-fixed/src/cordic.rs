//! A CORDIC in vectoring mode: the angle atan2(y, x) and the scaled magnitude K·|(x, y)| of a
//! vector, with shifts and adds only, the way a hardware polar converter computes them.
//!
//! * **Pre-rotation.** A vector with x < 0 is turned by ∓90° (a swap and a negation) so that
//!   x ≥ 0, and the angle register starts at ±¼ turn.
//! * **Micro-rotations** i = 0 … n−1 (`iterations`): with d = sign(y) (y ≥ 0 counts as +),
//!   x ← x + d·(y ≫ i), y ← y − d·(x ≫ i), θ ← θ + d·atan(2^−i). Each shift rounds in the vector
//!   format's rounding mode (`Truncate`: an arithmetic shift; `HalfEven`: a rounding shifter);
//!   each add is exact unless it overflows, per the vector format's overflow mode.
//! * **The angle** is a *binary angle* in turns: the angle word is signed with no integer bit
//!   (total_bits = frac_bits + 1) and wraps, so its range is exactly one turn [−½, ½) and adding
//!   angles is modular, as a phase accumulator is. The table holds atan(2^−i)/2π rounded into
//!   the angle word in its rounding mode (a ROM of n words).
//! * **The magnitude** leaves the unit scaled by the gain K_n = Π √(1 + 2^−2i) (≈ 1.6468);
//!   the caller multiplies by the constant 1/K_n where it needs |v| ([`Cordic::inv_gain`]).
//! * A zero vector (a zero detect on both inputs) gives angle 0 and magnitude 0, as f64
//!   `atan2(0, 0)` does.
//!
//! Error bound ([`Cordic::angle_bound`], tested against f64 in `tests/cordic.rs`): with δ the
//! largest rounding error of one shift (one ulp of the vector format truncating, ½ ulp
//! rounding to nearest) and ρ that of one table entry,
//!
//! |θ − atan2(y, x)| ≤ (atan(2^−(n−1)) + 2n·asin(min(1, √2·δ/|v|)))/2π + n·ρ  turns.
//!
//! The first term is the convergence of exact CORDIC (the residual after the last
//! micro-rotation); the second the rounding of the vector registers (each step adds an error
//! vector of length ≤ √2·δ, which turns the computed vector by at most asin(√2·δ/|v|), once in
//! the decisions and once in the accumulated angle); the third the table's rounding. The
//! magnitude's error ([`Cordic::magnitude_bound`]) is K_n·|v|·(1 − cos θ_err) + √2·n·δ·K_n.

use crate::arith::{self, Status};
use crate::format::{pow2, Overflow, QFormat, Rounding};
use crate::FxError;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Largest accepted iteration count.
pub const MAX_ITERATIONS: u8 = 40;

/// The iteration count of a CORDIC unit (its number of micro-rotation stages).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CordicConfig {
    /// Micro-rotations after the quadrant pre-rotation: each halves the residual angle, so
    /// the angle is good to about 2^−(iterations−1) radians before rounding.
    pub iterations: u8,
}

impl CordicConfig {
    pub fn validate(&self) -> Result<(), FxError> {
        if !(1..=MAX_ITERATIONS).contains(&self.iterations) {
            return Err(FxError::LutConfig(format!(
                "iterations = {} is outside 1..={MAX_ITERATIONS}",
                self.iterations
            )));
        }
        Ok(())
    }

    /// The gain K_n = Π_{i<n} √(1 + 2^−2i) of `iterations` micro-rotations.
    pub fn gain(&self) -> f64 {
        (0..self.iterations as i32)
            .map(|i| (1.0 + pow2(-2 * i)).sqrt())
            .product()
    }
}

/// The result of one vectoring: the angle (raw word of the angle format, turns) and the
/// magnitude K_n·|v| (raw word of the vector format).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Vectored {
    pub angle: i128,
    pub magnitude: i128,
}

/// Which register of the unit a result was written to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Register {
    Vector,
    Angle,
}

/// A vectoring CORDIC over a vector format and a binary-angle format.
#[derive(Clone, Debug, PartialEq)]
pub struct Cordic {
    cfg: CordicConfig,
    vec: QFormat,
    angle: QFormat,
    /// atan(2^−i)/2π, raw words of the angle format.
    table: [i128; MAX_ITERATIONS as usize],
}

/// Checks that `angle` is a binary angle word: signed, no integer bit, wrapping, at least two
/// fraction bits (¼ turn must be a word).
pub fn check_angle_format(angle: &QFormat) -> Result<(), String> {
    if !angle.signed {
        return Err("a binary angle is signed".into());
    }
    if angle.int_bits() != 0 {
        return Err(format!(
            "a binary angle has no integer bit (one turn is the word's range): total_bits must be frac_bits + 1 (got {} and {})",
            angle.total_bits, angle.frac_bits
        ));
    }
    if angle.overflow != Overflow::Wrap {
        return Err("binary angles add modulo one turn: overflow must be Wrap".into());
    }
    if !(2..=62).contains(&angle.frac_bits) {
        return Err(format!(
            "a binary angle needs 2..=62 fraction bits (got {})",
            angle.frac_bits
        ));
    }
    Ok(())
}

impl Cordic {
    pub fn new(cfg: CordicConfig, vec: QFormat, angle: QFormat) -> Result<Self, FxError> {
        cfg.validate()?;
        vec.validate()?;
        angle.validate()?;
        if !vec.signed || vec.bits() > 120 {
            return Err(FxError::LutConfig(
                "the CORDIC's vector registers are signed and at most 120 bits".into(),
            ));
        }
        check_angle_format(&angle).map_err(FxError::LutConfig)?;
        let mut table = [0i128; MAX_ITERATIONS as usize];
        for (i, e) in table.iter_mut().enumerate().take(cfg.iterations as usize) {
            let a = pow2(-(i as i32)).atan() / TAU;
            *e = angle.from_f64(a).map(|(r, _)| r).unwrap_or(0);
        }
        Ok(Cordic {
            cfg,
            vec,
            angle,
            table,
        })
    }

    pub fn config(&self) -> CordicConfig {
        self.cfg
    }
    pub fn vector_format(&self) -> QFormat {
        self.vec
    }
    pub fn angle_format(&self) -> QFormat {
        self.angle
    }
    /// K_n, the magnitude's gain.
    pub fn gain(&self) -> f64 {
        self.cfg.gain()
    }
    /// 1/K_n rounded to nearest into `f` (a ROM constant).
    pub fn inv_gain(&self, f: &QFormat) -> i128 {
        f.with_rounding(Rounding::HalfEven)
            .with_overflow(Overflow::Saturate)
            .from_f64(1.0 / self.gain())
            .map(|(r, _)| r)
            .unwrap_or(0)
    }

    /// ¼ and ½ turn as raw angle words (½ turn is the word's minimum, −½, by wrapping).
    pub fn quarter(&self) -> i128 {
        1i128 << (self.angle.frac_bits - 2)
    }

    /// A raw angle reduced modulo one turn into the angle word.
    #[inline]
    pub fn wrap_angle(&self, a: i128) -> i128 {
        let t = self.angle.bits();
        let m = (a as u128) & ((1u128 << t) - 1);
        if (m >> (t - 1)) & 1 == 1 {
            m as i128 - (1i128 << t)
        } else {
            m as i128
        }
    }

    /// Vectors (x, y) (raw words of the vector format). `obs` sees every register result in
    /// the order the stages produce them: each vector-register word with its status
    /// (pre-rotation and each micro-rotation), each angle-register word (exact: binary angles
    /// wrap by design).
    #[inline]
    pub fn vector(
        &self,
        x: i128,
        y: i128,
        mut obs: impl FnMut(Register, i128, Status),
    ) -> Vectored {
        if x == 0 && y == 0 {
            return Vectored {
                angle: 0,
                magnitude: 0,
            };
        }
        let f = &self.vec;
        let exact = Status::default();
        let (mut x, mut y, mut th) = (x, y, 0i128);
        if x < 0 {
            // Turn by −90° ((x, y) → (y, −x), y ≥ 0) or +90° ((x, y) → (−y, x), y < 0): one
            // negation.
            if y >= 0 {
                let (nx, s) = arith::neg(x, f, f);
                (x, y, th) = (y, nx, self.quarter());
                obs(Register::Vector, y, s);
            } else {
                let (ny, s) = arith::neg(y, f, f);
                (x, y, th) = (ny, x, -self.quarter());
                obs(Register::Vector, x, s);
            }
            obs(Register::Angle, th, exact);
        }
        for i in 0..self.cfg.iterations as u32 {
            let (dx, sdx) = arith::shr(y, f, i, f);
            let (dy, sdy) = arith::shr(x, f, i, f);
            let ((nx, sx), (ny, sy)) = if y >= 0 {
                th = self.wrap_angle(th + self.table[i as usize]);
                (arith::add(x, f, dx, f, f), arith::sub(y, f, dy, f, f))
            } else {
                th = self.wrap_angle(th - self.table[i as usize]);
                (arith::sub(x, f, dx, f, f), arith::add(y, f, dy, f, f))
            };
            obs(Register::Vector, nx, sx.merge(sdx));
            obs(Register::Vector, ny, sy.merge(sdy));
            obs(Register::Angle, th, exact);
            (x, y) = (nx, ny);
        }
        Vectored {
            angle: th,
            magnitude: x,
        }
    }

    /// Largest rounding error of one shift, in value units.
    fn delta(&self) -> f64 {
        let ulps = match self.vec.rounding {
            Rounding::Truncate => 1.0,
            _ => 0.5,
        };
        ulps * self.vec.resolution()
    }

    /// Largest rounding error of one table entry, in turns.
    fn rho(&self) -> f64 {
        let ulps = match self.angle.rounding {
            Rounding::Truncate => 1.0,
            _ => 0.5,
        };
        ulps * self.angle.resolution()
    }

    /// The bound on the angle's error, in radians, before the table rounding (see the module
    /// comment), for a vector of length `len` (value units).
    fn angle_bound_rad(&self, len: f64) -> f64 {
        let n = self.cfg.iterations as f64;
        let conv = pow2(-(self.cfg.iterations as i32 - 1)).atan();
        let per = if len > 0.0 {
            (std::f64::consts::SQRT_2 * self.delta() / len)
                .min(1.0)
                .asin()
        } else {
            std::f64::consts::FRAC_PI_2
        };
        conv + 2.0 * n * per
    }

    /// Bound on |θ − atan2(y, x)/2π| (turns, taken modulo one turn) for a vector of length
    /// `len` (value units), when no vector register overflowed.
    pub fn angle_bound(&self, len: f64) -> f64 {
        self.angle_bound_rad(len) / TAU + self.cfg.iterations as f64 * self.rho()
    }

    /// Bound on |magnitude − K_n·len| (value units of the vector format) for a vector of length
    /// `len`, when no vector register overflowed.
    pub fn magnitude_bound(&self, len: f64) -> f64 {
        let k = self.gain();
        let e = self.angle_bound_rad(len).min(std::f64::consts::PI);
        k * len * (1.0 - e.cos())
            + std::f64::consts::SQRT_2 * self.cfg.iterations as f64 * self.delta() * k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_and_axes() {
        let c = Cordic::new(
            CordicConfig { iterations: 24 },
            QFormat::signed(40, 30).with_rounding(Rounding::HalfEven),
            QFormat::signed(25, 24).with_overflow(Overflow::Wrap),
        )
        .unwrap();
        assert!((c.gain() - 1.646_760_258).abs() < 1e-8, "{}", c.gain());
        let one = 1i128 << 30;
        let q = c.quarter();
        let turn = |r: i128| r as f64 / (1u64 << 24) as f64;
        for (x, y, want) in [
            (one, 0, 0.0),
            (0, one, 0.25),
            (-one, one, 0.375),
            (0, -one, -0.25),
            (-one, -1, -0.5),
        ] {
            let v = c.vector(x, y, |_, _, _| {});
            let d = (turn(v.angle) - want + 0.5).rem_euclid(1.0) - 0.5;
            assert!(d.abs() < 1e-6, "({x}, {y}): {} vs {want}", turn(v.angle));
            let m = v.magnitude as f64 / one as f64 / c.gain();
            let len = ((x as f64).hypot(y as f64)) / one as f64;
            assert!((m - len).abs() < 1e-6, "{m} vs {len}");
        }
        assert_eq!(q, 1 << 22);
        assert_eq!(c.vector(0, 0, |_, _, _| {}).angle, 0);
    }

    #[test]
    fn bad_configs_are_rejected() {
        let v = QFormat::signed(40, 30);
        let a = QFormat::signed(25, 24).with_overflow(Overflow::Wrap);
        assert!(Cordic::new(CordicConfig { iterations: 0 }, v, a).is_err());
        assert!(Cordic::new(CordicConfig { iterations: 41 }, v, a).is_err());
        assert!(Cordic::new(CordicConfig { iterations: 8 }, QFormat::unsigned(40, 30), a).is_err());
        assert!(Cordic::new(CordicConfig { iterations: 8 }, v, QFormat::signed(25, 24)).is_err());
        assert!(Cordic::new(
            CordicConfig { iterations: 8 },
            v,
            QFormat::signed(26, 24).with_overflow(Overflow::Wrap)
        )
        .is_err());
    }
}
