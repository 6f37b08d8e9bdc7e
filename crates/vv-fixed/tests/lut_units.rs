//! Function-unit stress tests: measured errors within the theoretical bounds
//! (exhaustively for ≤ 20-bit inputs, densely otherwise), monotonicity,
//! documented edge results, config validation, and no panics.

use proptest::prelude::*;
use vv_fixed::lut::{Exp2, FunctionUnit, Log2, LutConfig, Reciprocal, Rsqrt};
use vv_fixed::{Fx, Overflow, QFormat, Rounding};

const NEAR: Rounding = Rounding::HalfEven;

fn configs() -> Vec<LutConfig> {
    vec![
        LutConfig::new(0, 8, false),
        LutConfig::new(4, 10, false),
        LutConfig::new(6, 12, true),
        LutConfig::new(8, 16, false),
        LutConfig::new(8, 18, true),
        LutConfig::new(10, 24, true),
    ]
}

fn assert_within_bound(name: &str, u: &dyn FunctionUnit) {
    let s = u.error_stats();
    assert!(s.points > 0, "{name}: no points");
    assert!(
        s.max_bound_ratio <= 1.0,
        "{name}: error {:e} at {} exceeds theory (ratio {})",
        s.max_abs_error,
        s.worst_input,
        s.max_bound_ratio
    );
    assert!(s.monotone, "{name}: not monotone");
}

#[test]
fn reciprocal_within_bounds_and_monotone() {
    let inp = QFormat::unsigned(14, 7);
    for out in [
        QFormat::unsigned(24, 12).with_rounding(NEAR),
        QFormat::unsigned(24, 12),
    ] {
        for cfg in configs() {
            let u = Reciprocal::new(cfg, inp, out).unwrap();
            assert_within_bound(&format!("recip {cfg:?}"), &u);
        }
    }
    // signed input: -1/|x| on the negative side
    let u = Reciprocal::new(
        LutConfig::new(8, 18, true),
        QFormat::signed(16, 8),
        QFormat::signed(24, 12).with_rounding(NEAR),
    )
    .unwrap();
    assert_within_bound("recip signed", &u);
}

#[test]
fn reciprocal_newton_within_bounds() {
    let inp = QFormat::unsigned(16, 8);
    let out = QFormat::unsigned(32, 16).with_rounding(NEAR);
    for cfg in [
        LutConfig::new(4, 8, false).with_newton(1, 30),
        LutConfig::new(4, 8, false).with_newton(2, 30),
        LutConfig::new(4, 8, true).with_newton(1, 30),
        LutConfig::new(6, 10, false).with_newton(1, 0),
        LutConfig::new(2, 6, false).with_newton(3, 40),
    ] {
        let u = Reciprocal::new(cfg, inp, out).unwrap();
        let s = u.error_stats();
        assert!(
            s.max_bound_ratio <= 1.0,
            "recip NR {cfg:?}: ratio {}",
            s.max_bound_ratio
        );
    }
    // Documented: Newton after a piecewise-constant seed is not monotone.
    // Within a segment y' = y(2 - m y) falls with m, but at a segment edge the
    // seed jumps and the refined value can step back up.
    let u = Reciprocal::new(LutConfig::new(4, 8, false).with_newton(1, 30), inp, out).unwrap();
    assert!(!u.error_stats().monotone);
    // Newton squares the error: 1 step on a 2^4 table beats the table alone
    let plain = Reciprocal::new(LutConfig::new(4, 8, false), inp, out).unwrap();
    let nr = Reciprocal::new(LutConfig::new(4, 8, false).with_newton(1, 30), inp, out).unwrap();
    assert!(nr.worst_case_error() < plain.worst_case_error() / 8.0);
}

/// The acceptance example: a 2^8 table with interpolation, log2 error below
/// h²/8·max|f''| + entry quantisation + output rounding.
#[test]
fn log2_256_interp_bound() {
    let cfg = LutConfig::new(8, 20, true);
    let out = QFormat::signed(32, 24).with_rounding(NEAR);
    let u = Log2::new(cfg, QFormat::unsigned(20, 10), out).unwrap();
    let h = 1.0f64 / 256.0;
    let bound = h * h / 8.0 / std::f64::consts::LN_2 + 2f64.powi(-20) + 0.5 * 2f64.powi(-24);
    let s = u.error_stats();
    assert!(s.max_abs_error <= bound, "{} > {}", s.max_abs_error, bound);
    // h²/8/ln2 = 2.75e-6 dominates; entry quantisation adds up to 9.5e-7
    assert!(
        s.max_abs_error > 1e-6,
        "suspiciously exact: {}",
        s.max_abs_error
    );
    assert_eq!(s.points, (1 << 20) - 1); // exhaustive: every positive input
    assert!(s.monotone);
}

#[test]
fn log2_within_bounds_and_monotone() {
    for (inp, out) in [
        (
            QFormat::unsigned(16, 8),
            QFormat::signed(24, 16).with_rounding(NEAR),
        ),
        (QFormat::unsigned(12, 12), QFormat::signed(16, 10)),
        (
            QFormat::signed(18, 4),
            QFormat::signed(20, 14).with_rounding(Rounding::HalfUp),
        ),
    ] {
        for cfg in configs() {
            let u = Log2::new(cfg, inp, out).unwrap();
            assert_within_bound(&format!("log2 {cfg:?} {inp:?}"), &u);
        }
    }
}

#[test]
fn exp2_within_bounds_and_monotone() {
    for (inp, out) in [
        (
            QFormat::signed(16, 10),
            QFormat::unsigned(24, 16).with_rounding(NEAR),
        ),
        (QFormat::signed(20, 16), QFormat::unsigned(16, 16)),
        (
            QFormat::unsigned(8, 8),
            QFormat::unsigned(20, 18).with_rounding(Rounding::HalfUp),
        ),
    ] {
        for cfg in configs() {
            let u = Exp2::new(cfg, inp, out).unwrap();
            assert_within_bound(&format!("exp2 {cfg:?} {inp:?}"), &u);
        }
    }
}

/// Wide (32-bit) inputs use dense sampling; the bound still holds.
#[test]
fn wide_inputs_dense() {
    let cfg = LutConfig::new(8, 24, true);
    let r = Reciprocal::new(
        cfg,
        QFormat::unsigned(32, 16),
        QFormat::unsigned(32, 16).with_rounding(NEAR),
    )
    .unwrap();
    assert_within_bound("recip 32", &r);
    let l = Log2::new(
        cfg,
        QFormat::unsigned(32, 16),
        QFormat::signed(32, 24).with_rounding(NEAR),
    )
    .unwrap();
    assert_within_bound("log2 32", &l);
    let e = Exp2::new(
        cfg,
        QFormat::signed(32, 24),
        QFormat::unsigned(32, 28).with_rounding(NEAR),
    )
    .unwrap();
    assert_within_bound("exp2 32", &e);
}

/// The transmittance chain P = 1 − 2^(−ΔZ·σ), σ = −log2(1 − Ω), end to end.
#[test]
fn opacity_chain() {
    let cfg = LutConfig::new(8, 20, true);
    let q16 = QFormat::unsigned(16, 16).with_rounding(NEAR);
    let log = Log2::new(cfg, q16, QFormat::signed(24, 16).with_rounding(NEAR)).unwrap();
    let exp = Exp2::new(cfg, QFormat::signed(24, 16), q16).unwrap();
    let sig_fmt = QFormat::signed(24, 16).with_rounding(NEAR);
    for (omega, dz) in [(0.5, 1.0), (0.1, 2.5), (0.9, 0.25), (0.01, 4.0)] {
        let one_minus = Fx::from_f64(1.0 - omega, q16).unwrap().0;
        let (l, _) = log.eval(one_minus); // log2(1-Ω) = -σ
        let dz = Fx::from_f64(dz, QFormat::unsigned(16, 8)).unwrap().0;
        let (arg, _) = l.mul(dz, sig_fmt); // -ΔZ·σ
        let (t, _) = exp.eval(arg);
        let p = 1.0 - t.to_f64();
        let exact = 1.0 - (1.0f64 - omega).powf(dz.to_f64());
        assert!((p - exact).abs() < 2e-4, "Ω={omega}: {p} vs {exact}");
    }
}

#[test]
fn edge_inputs() {
    let cfg = LutConfig::new(8, 18, true);
    let inp = QFormat::unsigned(16, 8);
    let out = QFormat::unsigned(24, 12).with_rounding(NEAR);
    let one = 1i128 << 8;
    let r = Reciprocal::new(cfg, inp, out).unwrap();
    let (v, s) = r.eval_raw(0);
    assert_eq!(
        (v, s.overflow),
        (out.max_raw(), true),
        "1/0 saturates to max"
    );
    assert_eq!(
        r.eval_raw(one).0,
        1 << 12,
        "1/1 = 1 exactly with interpolation"
    );
    assert_eq!(r.eval_raw(1).0, 256 << 12, "1/min positive");
    let (v, _) = r.eval_raw(inp.max_raw());
    assert!((out.to_f64(v) - 1.0 / inp.max_value()).abs() <= out.resolution());

    let lout = QFormat::signed(24, 12).with_rounding(NEAR);
    let l = Log2::new(cfg, inp, lout).unwrap();
    let (v, s) = l.eval_raw(0);
    assert_eq!(
        (v, s.overflow),
        (lout.min_raw(), true),
        "log2 0 saturates to min"
    );
    assert_eq!(l.eval_raw(one).0, 0, "log2 1 = 0 exactly");
    assert_eq!(l.eval_raw(1).0, -8 << 12, "log2 2^-8 = -8 exactly");
    let (v, _) = l.eval_raw(inp.max_raw());
    assert!((lout.to_f64(v) - inp.max_value().log2()).abs() <= 2.0 * lout.resolution());

    let einp = QFormat::signed(16, 8);
    let e = Exp2::new(cfg, einp, out).unwrap();
    assert_eq!(e.eval_raw(0).0, 1 << 12, "2^0 = 1 exactly");
    assert_eq!(e.eval_raw(-(3 << 8)).0, 1 << 9, "2^-3 exactly");
    assert_eq!(e.eval_raw(einp.min_raw()).0, 0, "2^-128 underflows to 0");
    let (v, s) = e.eval_raw(einp.max_raw());
    assert_eq!((v, s.overflow), (out.max_raw(), true), "2^128 saturates");
    let wrap = Exp2::new(cfg, einp, out.with_overflow(Overflow::Wrap)).unwrap();
    assert!(wrap.eval_raw(einp.max_raw()).1.overflow);
}

#[test]
fn config_validation_and_serde() {
    let f = QFormat::unsigned(16, 8);
    assert!(Reciprocal::new(LutConfig::new(17, 16, true), f, f).is_err());
    assert!(Reciprocal::new(LutConfig::new(8, 1, true), f, f).is_err());
    assert!(Reciprocal::new(LutConfig::new(8, 53, true), f, f).is_err());
    assert!(Reciprocal::new(LutConfig::new(8, 16, true).with_newton(5, 0), f, f).is_err());
    assert!(Reciprocal::new(LutConfig::new(8, 16, true).with_newton(1, 61), f, f).is_err());
    assert!(Log2::new(LutConfig::new(8, 16, true).with_newton(1, 0), f, f).is_err());
    assert!(Exp2::new(LutConfig::new(8, 16, true), QFormat::unsigned(0, 0), f).is_err());

    let c: LutConfig = ron::from_str("(index_bits: 8, entry_bits: 18, interpolate: true)").unwrap();
    assert_eq!(c, LutConfig::new(8, 18, true));
    let c: LutConfig = ron::from_str(
        "(index_bits: 4, entry_bits: 8, interpolate: false, newton_steps: 2, work_bits: 30)",
    )
    .unwrap();
    assert_eq!(c, LutConfig::new(4, 8, false).with_newton(2, 30));
    assert!(ron::from_str::<LutConfig>(
        "(index_bits: 8, entry_bits: 18, interpolate: true, typo: 1)"
    )
    .is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Arbitrary valid configurations and formats, arbitrary raw words.
    #[test]
    fn units_never_panic(k in 0u8..=10, eb in 2u8..=52, interp in any::<bool>(), nr in 0u8..=4,
                         wb in prop_oneof![Just(0u8), 4u8..=60],
                         ti in 1u8..=64, fi in -64i8..=120, si in any::<bool>(),
                         to in 1u8..=64, fo in -64i8..=120, so in any::<bool>(),
                         raws in proptest::collection::vec(any::<i128>(), 32)) {
        let cfg = LutConfig::new(k, eb, interp).with_newton(nr, wb);
        let fi = QFormat::new(ti, fi, si, Rounding::HalfUp, Overflow::Wrap).unwrap();
        let fo = QFormat::new(to, fo, so, Rounding::Truncate, Overflow::Saturate).unwrap();
        let r = Reciprocal::new(cfg, fi, fo).unwrap();
        let l = Log2::new(LutConfig { newton_steps: 0, ..cfg }, fi, fo).unwrap();
        let e = Exp2::new(LutConfig { newton_steps: 0, ..cfg }, fi, fo).unwrap();
        let edges = [0, 1, -1, fi.min_raw(), fi.max_raw(), 1i128 << fi.frac_bits.clamp(0, 63)];
        for raw in raws.iter().copied().chain(edges) {
            for (y, _) in [r.eval_raw(raw), l.eval_raw(raw), e.eval_raw(raw)] {
                prop_assert!(fo.contains_raw(y));
            }
        }
    }
}

/// The "whole range" rows of docs/FIXED_POINT.md whose error reaches the
/// bound most closely (ratio printed as 1.0000) stay within it.
#[test]
fn documented_tight_rows_within_bound() {
    let ein = QFormat::signed(20, 14);
    let eout = QFormat::unsigned(24, 20).with_rounding(NEAR);
    for cfg in [
        LutConfig::new(6, 16, true),
        LutConfig::new(8, 18, true),
        LutConfig::new(10, 24, true),
    ] {
        assert_within_bound("exp2 doc row", &Exp2::new(cfg, ein, eout).unwrap());
    }
    let r = Reciprocal::new(
        LutConfig::new(10, 24, true),
        QFormat::unsigned(16, 8),
        QFormat::unsigned(32, 16).with_rounding(NEAR),
    )
    .unwrap();
    assert_within_bound("recip doc row", &r);
}

#[test]
fn rsqrt_within_bounds_and_monotone() {
    for (inp, out) in [
        (
            QFormat::unsigned(16, 14),
            QFormat::unsigned(20, 16).with_rounding(NEAR),
        ),
        (QFormat::unsigned(12, 4), QFormat::unsigned(16, 15)),
        (
            QFormat::signed(24, 20),
            QFormat::unsigned(24, 12).with_rounding(Rounding::HalfUp),
        ),
    ] {
        for cfg in configs() {
            let u = Rsqrt::new(cfg, inp, out).unwrap();
            assert_within_bound(&format!("rsqrt {cfg:?} {inp:?}"), &u);
        }
    }
    // Exact on powers of four, both parities of the exponent, and x <= 0 flagged.
    let inp = QFormat::unsigned(16, 8);
    let out = QFormat::unsigned(24, 16).with_rounding(NEAR);
    let u = Rsqrt::new(LutConfig::new(8, 18, true), inp, out).unwrap();
    for (x, want) in [(4.0, 0.5), (0.25, 2.0), (1.0, 1.0), (16.0, 0.25)] {
        let (r, _) = u.eval(Fx::from_f64(x, inp).unwrap().0);
        assert_eq!(r.to_f64(), want, "rsqrt({x})");
    }
    let (r, _) = u.eval(Fx::from_f64(2.0, inp).unwrap().0);
    assert!((r.to_f64() - 0.5f64.sqrt()).abs() < 2e-5);
    assert!(u.eval_raw(0).1.overflow);
}
