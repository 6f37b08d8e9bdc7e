//! The vectoring CORDIC against f64 atan2 and hypot, within its stated bounds
//! (`Cordic::angle_bound`, `Cordic::magnitude_bound`), on random formats, iteration counts and
//! vectors; and the bound is not vacuous (the measured error reaches a fair share of it).

use proptest::prelude::*;
use std::f64::consts::TAU;
use vv_fixed::cordic::{Cordic, CordicConfig};
use vv_fixed::{Overflow, QFormat, Rounding};

/// Error of a turn value against a reference, modulo one turn.
fn turn_err(got: f64, want: f64) -> f64 {
    ((got - want + 0.5).rem_euclid(1.0) - 0.5).abs()
}

/// (angle error, its bound, magnitude error, its bound) of one vector, or None if a vector
/// register overflowed.
fn measure(c: &Cordic, x: i128, y: i128) -> Option<(f64, f64, f64, f64)> {
    let (vf, af) = (c.vector_format(), c.angle_format());
    let mut overflow = false;
    let v = c.vector(x, y, |_, _, s| overflow |= s.overflow);
    if overflow {
        return None;
    }
    let (xf, yf) = (vf.to_f64(x), vf.to_f64(y));
    let len = xf.hypot(yf);
    let want = yf.atan2(xf) / TAU;
    let ea = turn_err(af.to_f64(v.angle), want);
    let em = (vf.to_f64(v.magnitude) - c.gain() * len).abs();
    Some((ea, c.angle_bound(len), em, c.magnitude_bound(len)))
}

fn rounding() -> impl Strategy<Value = Rounding> {
    prop_oneof![Just(Rounding::Truncate), Just(Rounding::HalfEven)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn vectoring_is_within_its_bound(
        iterations in 1u8..=32,
        vfrac in 4i8..=40,
        vint in 2u8..=12,
        vround in rounding(),
        afrac in 2i8..=40,
        around in rounding(),
        xs in -1.0f64..1.0,
        ys in -1.0f64..1.0,
        scale in 0u32..20,
    ) {
        let vf = QFormat::signed(vfrac as u8 + vint + 1, vfrac).with_rounding(vround);
        let af = QFormat::signed(afrac as u8 + 1, afrac)
            .with_rounding(around)
            .with_overflow(Overflow::Wrap);
        let c = Cordic::new(CordicConfig { iterations }, vf, af).unwrap();
        // Inputs up to a quarter of the range (the gain and the pre-rotation need two bits),
        // at every scale down to a few ulps.
        let m = (vf.max_raw() / 4) >> scale.min(vf.total_bits as u32 - 3);
        let (x, y) = ((xs * m as f64) as i128, (ys * m as f64) as i128);
        prop_assume!(x != 0 || y != 0);
        let (ea, ba, em, bm) = measure(&c, x, y).expect("no overflow below a quarter of the range");
        prop_assert!(ea <= ba, "angle error {ea:e} > bound {ba:e} at ({x}, {y})");
        prop_assert!(em <= bm, "magnitude error {em:e} > bound {bm:e} at ({x}, {y})");
    }
}

/// At the baseline's formats (S40 f30 vectors, S25 f24 angles, 18 iterations) over vectors of
/// length 2^−8 … 4: the bound holds, and the worst error is a fair share of it.
#[test]
fn baseline_unit_error_and_bound() {
    let vf = QFormat::signed(40, 30).with_rounding(Rounding::HalfEven);
    let af = QFormat::signed(25, 24)
        .with_rounding(Rounding::HalfEven)
        .with_overflow(Overflow::Wrap);
    let c = Cordic::new(CordicConfig { iterations: 18 }, vf, af).unwrap();
    let (mut worst, mut ratio, mut mratio) = (0.0f64, 0.0f64, 0.0f64);
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    for k in 0..20_000 {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let a = (seed >> 11) as f64 / (1u64 << 53) as f64 * TAU;
        let len = 2f64.powf(-8.0 + 10.0 * (k as f64 / 20_000.0));
        let x = vf.from_f64(len * a.cos()).unwrap().0;
        let y = vf.from_f64(len * a.sin()).unwrap().0;
        let (ea, ba, em, bm) = measure(&c, x, y).unwrap();
        assert!(
            ea <= ba && em <= bm,
            "({x}, {y}): {ea:e}/{ba:e} {em:e}/{bm:e}"
        );
        worst = worst.max(ea);
        ratio = ratio.max(ea / ba);
        mratio = mratio.max(em / bm);
    }
    eprintln!("baseline CORDIC: worst angle error {worst:e} turns, error/bound {ratio:.3} (angle) {mratio:.3} (magnitude)");
    // 18 iterations: atan(2^-17)/2π ≈ 1.2e-6 turns, below a 16-bit texture coordinate's ulp.
    assert!(worst < 1.5e-6, "{worst:e}");
    assert!(ratio > 0.2, "the angle bound is loose: {ratio}");
}

/// More iterations, smaller error (until the word's rounding dominates).
#[test]
fn iterations_buy_accuracy() {
    let vf = QFormat::signed(40, 30).with_rounding(Rounding::HalfEven);
    let af = QFormat::signed(33, 32)
        .with_rounding(Rounding::HalfEven)
        .with_overflow(Overflow::Wrap);
    let worst = |n: u8| {
        let c = Cordic::new(CordicConfig { iterations: n }, vf, af).unwrap();
        (0..2000)
            .map(|k| {
                let a = k as f64 * 0.003_141;
                let x = vf.from_f64(a.cos()).unwrap().0;
                let y = vf.from_f64(a.sin()).unwrap().0;
                measure(&c, x, y).unwrap().0
            })
            .fold(0.0, f64::max)
    };
    let (w8, w16, w24) = (worst(8), worst(16), worst(24));
    assert!(
        w8 > 50.0 * w16 && w16 > 50.0 * w24,
        "{w8:e} {w16:e} {w24:e}"
    );
}
