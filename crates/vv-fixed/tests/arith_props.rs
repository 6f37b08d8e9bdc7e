//! Property tests of the core arithmetic: exact agreement with rational
//! arithmetic rounded per the definitions, bit-exact agreement with the
//! `fixed` crate where formats overlap, tie behaviour, saturation and wrap
//! semantics, and freedom from panics on arbitrary (even invalid) inputs.

use num_bigint::BigInt;
use num_integer::Integer;
use num_rational::BigRational;
use num_traits::{One, Signed, Zero};
use proptest::prelude::*;
use vv_fixed::{arith, Fx, Overflow, QFormat, Rounding, Status};

// ---- exact reference --------------------------------------------------------

fn pow2(e: i32) -> BigRational {
    let p = BigRational::from_integer(BigInt::one() << e.unsigned_abs());
    if e >= 0 {
        p
    } else {
        p.recip()
    }
}

fn value(raw: i128, f: &QFormat) -> BigRational {
    BigRational::from_integer(BigInt::from(raw)) * pow2(-(f.frac_bits as i32))
}

/// The exact value rounded per `out.rounding`, in ulps of `out`, unbounded.
fn rounded(v: &BigRational, out: &QFormat) -> BigInt {
    let s = v * pow2(out.frac_bits as i32);
    let (q, r) = s.numer().div_mod_floor(s.denom());
    let rem = BigRational::new(r, s.denom().clone());
    let half = BigRational::new(BigInt::one(), BigInt::from(2));
    let up = match out.rounding {
        Rounding::Truncate => false,
        Rounding::HalfUp => rem >= half,
        Rounding::HalfEven => rem > half || (rem == half && q.is_odd()),
    };
    if up {
        q + 1
    } else {
        q
    }
}

/// The definition: scale, round per mode, then overflow per mode.
fn reference(v: &BigRational, out: &QFormat) -> (i128, Status) {
    let q = rounded(v, out);
    let inexact = !(v * pow2(out.frac_bits as i32)).is_integer();
    let (min, max) = (BigInt::from(out.min_raw()), BigInt::from(out.max_raw()));
    if q >= min && q <= max {
        return (
            i128::try_from(&q).unwrap(),
            Status {
                overflow: false,
                inexact,
            },
        );
    }
    let r = match out.overflow {
        Overflow::Saturate => {
            if q < min {
                out.min_raw()
            } else {
                out.max_raw()
            }
        }
        Overflow::Wrap => {
            let m = BigInt::one() << out.total_bits as u32;
            let mut w = q.mod_floor(&m);
            if out.signed && w > BigInt::from(out.max_raw()) {
                w -= &m;
            }
            i128::try_from(&w).unwrap()
        }
    };
    (
        r,
        Status {
            overflow: true,
            inexact,
        },
    )
}

// ---- strategies ------------------------------------------------------------

fn rounding() -> impl Strategy<Value = Rounding> {
    prop_oneof![
        Just(Rounding::Truncate),
        Just(Rounding::HalfUp),
        Just(Rounding::HalfEven)
    ]
}

fn overflow() -> impl Strategy<Value = Overflow> {
    prop_oneof![Just(Overflow::Saturate), Just(Overflow::Wrap)]
}

/// Valid formats: half with the binary point inside the word, half anywhere.
fn fmt() -> impl Strategy<Value = QFormat> {
    (
        1u8..=64,
        any::<bool>(),
        any::<u8>(),
        -64i8..=120,
        rounding(),
        overflow(),
    )
        .prop_map(|(t, signed, sel, wide_frac, r, o)| {
            let frac = if sel % 2 == 0 {
                (sel as i16 / 2 % (t as i16 + 1)) as i8
            } else {
                wide_frac
            };
            QFormat::new(t, frac, signed, r, o).unwrap()
        })
}

fn pick_raw(f: &QFormat, r: u128, sel: u8) -> i128 {
    let (min, max) = (f.min_raw(), f.max_raw());
    match sel % 8 {
        0 => min,
        1 => max,
        2 => 0.clamp(min, max),
        3 => 1.clamp(min, max),
        4 => (-1).clamp(min, max),
        _ => min + (r % ((max - min) as u128 + 1)) as i128,
    }
}

fn val() -> impl Strategy<Value = (QFormat, i128)> {
    (fmt(), any::<u128>(), any::<u8>()).prop_map(|(f, r, s)| (f, pick_raw(&f, r, s)))
}

fn cfg() -> ProptestConfig {
    ProptestConfig {
        cases: 512,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(cfg())]

    #[test]
    fn binary_ops_match_rational((fa, a) in val(), (fb, b) in val(), out in fmt()) {
        let (va, vb) = (value(a, &fa), value(b, &fb));
        prop_assert_eq!(arith::add(a, &fa, b, &fb, &out), reference(&(&va + &vb), &out), "add");
        prop_assert_eq!(arith::sub(a, &fa, b, &fb, &out), reference(&(&va - &vb), &out), "sub");
        prop_assert_eq!(arith::mul(a, &fa, b, &fb, &out), reference(&(&va * &vb), &out), "mul");
        prop_assert_eq!(arith::cmp(a, &fa, b, &fb), va.cmp(&vb), "cmp");
    }

    #[test]
    fn unary_ops_match_rational((fa, a) in val(), out in fmt(), n in 0u32..200) {
        let va = value(a, &fa);
        prop_assert_eq!(arith::neg(a, &fa, &out), reference(&-&va, &out), "neg");
        prop_assert_eq!(arith::abs(a, &fa, &out), reference(&va.abs(), &out), "abs");
        prop_assert_eq!(arith::requantise(a, &fa, &out), reference(&va, &out), "requantise");
        prop_assert_eq!(arith::shl(a, &fa, n, &out), reference(&(&va * pow2(n as i32)), &out), "shl");
        prop_assert_eq!(arith::shr(a, &fa, n, &out), reference(&(&va * pow2(-(n as i32))), &out), "shr");
    }

    /// Same-format operations (the common hardware case) hit the fast paths.
    #[test]
    fn same_format_ops_match_rational((f, a) in val(), b in any::<u128>(), sel in any::<u8>()) {
        let b = pick_raw(&f, b, sel);
        let (va, vb) = (value(a, &f), value(b, &f));
        prop_assert_eq!(arith::add(a, &f, b, &f, &f), reference(&(&va + &vb), &f));
        prop_assert_eq!(arith::mul(a, &f, b, &f, &f), reference(&(&va * &vb), &f));
    }

    #[test]
    fn from_f64_matches_rational(x in any::<f64>(), out in fmt()) {
        let got = out.from_f64(x);
        if x.is_nan() {
            prop_assert!(got.is_err());
        } else if x.is_infinite() {
            prop_assert_eq!(got.is_err(), out.overflow == Overflow::Wrap);
        } else {
            let v = BigRational::from_float(x).unwrap();
            prop_assert_eq!(got.unwrap(), reference(&v, &out));
        }
    }

    /// Exact ties k + 1/2 ulp, built by taking an odd raw one fraction bit
    /// finer than the result.
    #[test]
    fn ties_follow_definitions(k in any::<i64>(), t in 2u8..=64, signed in any::<bool>()) {
        let frac = 4i8;
        let src = QFormat::new(t.max(3), frac + 1, true, Rounding::Truncate, Overflow::Wrap).unwrap();
        // raw = 2k + 1 at frac+1: the value (k + 1/2) ulp of the result
        let raw = ((k as i128) % (src.max_raw() / 2)) * 2 + 1;
        let kf = (raw - 1) / 2; // = floor((raw)/2) since raw - 1 is even
        let base = QFormat::new(64, frac, signed, Rounding::Truncate, Overflow::Saturate).unwrap();
        let at = |r: Rounding| arith::requantise(raw, &src, &base.with_rounding(r));
        let clamp = |q: i128| q.clamp(base.min_raw(), base.max_raw());
        prop_assert_eq!(at(Rounding::Truncate).0, clamp(kf));
        prop_assert_eq!(at(Rounding::HalfUp).0, clamp(kf + 1));
        let even = if kf % 2 == 0 { kf } else { kf + 1 };
        prop_assert_eq!(at(Rounding::HalfEven).0, clamp(even));
        prop_assert!(at(Rounding::HalfEven).1.inexact);
    }

    /// Saturation clamps toward the exact result's side and is monotone:
    /// ordering of exact results is preserved (weakly) by saturated results.
    #[test]
    fn saturation_never_wraps((fa, a) in val(), (fb, b) in val(), (fc, c) in val(), out in fmt()) {
        let out = out.with_overflow(Overflow::Saturate);
        let (r1, s1) = arith::add(a, &fa, c, &fc, &out);
        let (r2, _) = arith::add(b, &fb, c, &fc, &out);
        let exact1 = &value(a, &fa) + &value(c, &fc);
        if s1.overflow {
            let lo = value(out.min_raw(), &out);
            prop_assert!(r1 == out.min_raw() || r1 == out.max_raw());
            prop_assert_eq!(r1 == out.min_raw(), exact1 < lo);
        }
        match arith::cmp(a, &fa, b, &fb) {
            core::cmp::Ordering::Less => prop_assert!(r1 <= r2),
            core::cmp::Ordering::Greater => prop_assert!(r1 >= r2),
            core::cmp::Ordering::Equal => prop_assert_eq!(r1, r2),
        }
    }

    /// Wrap is modular: the result is congruent, modulo 2^total_bits, to the
    /// unbounded rounded exact result, in every rounding mode.
    #[test]
    fn wrap_is_modular((fa, a) in val(), (fb, b) in val(), out in fmt()) {
        let out = out.with_overflow(Overflow::Wrap);
        let (r, st) = arith::mul(a, &fa, b, &fb, &out);
        prop_assert!(out.contains_raw(r));
        let q = rounded(&(value(a, &fa) * value(b, &fb)), &out);
        let m = BigInt::one() << out.total_bits as u32;
        prop_assert_eq!((BigInt::from(r) - &q).mod_floor(&m), BigInt::zero());
        prop_assert_eq!(st.overflow, BigInt::from(r) != q);
    }

    /// Ties on the 256-bit path: operands 184 bits apart, and 128-bit
    /// products, rounded at a half ulp and observed through wrapping.
    #[test]
    fn wide_path_ties(a in any::<i64>(), b in any::<i64>(), c in any::<u64>(), d in any::<u64>(),
                      r in rounding()) {
        let fa = QFormat::signed(64, -64);
        let fb = QFormat::signed(64, 120);
        let out = QFormat::signed(64, 119).with_rounding(r).with_overflow(Overflow::Wrap);
        let (a, b) = (a as i128, (b | 1) as i128);
        let exact = &value(a, &fa) + &value(b, &fb);
        prop_assert_eq!(arith::add(a, &fa, b, &fb, &out), reference(&exact, &out));
        let u = QFormat::unsigned(64, 0);
        let o = QFormat::unsigned(64, -1).with_rounding(r).with_overflow(Overflow::Wrap);
        let (c, d) = ((c | 0xC000_0000_0000_0001) as i128, (d | 0xC000_0000_0000_0001) as i128);
        let exact = &value(c, &u) * &value(d, &u);
        prop_assert_eq!(arith::mul(c, &u, d, &u, &o), reference(&exact, &o));
    }

    /// Nothing panics, whatever the format fields and raw words.
    #[test]
    fn no_panics(t in any::<u8>(), f in any::<i8>(), s in any::<bool>(), a in any::<i128>(),
                 b in any::<i128>(), n in any::<u32>(), r in rounding(), o in overflow(),
                 x in any::<f64>()) {
        let fa = QFormat { total_bits: t, frac_bits: f, signed: s, rounding: r, overflow: o };
        let fb = QFormat { total_bits: t.wrapping_mul(3), frac_bits: f.wrapping_add(77), ..fa };
        let _ = arith::add(a, &fa, b, &fb, &fa);
        let _ = arith::sub(a, &fa, b, &fb, &fb);
        let _ = arith::mul(a, &fa, b, &fb, &fa);
        let _ = arith::neg(a, &fa, &fb);
        let _ = arith::abs(a, &fa, &fb);
        let _ = arith::shl(a, &fa, n, &fb);
        let _ = arith::shr(a, &fa, n, &fb);
        let _ = arith::cmp(a, &fa, b, &fb);
        let _ = fa.from_f64(x);
        let _ = fa.to_f64(a);
        let _ = (fa.min_value(), fa.max_value(), fa.resolution(), fa.validate());
        let _ = Fx::from_raw(a, fa);
        let _ = Fx::from_f64(x, fb);
    }
}

// ---- bit-exact agreement with the `fixed` crate ------------------------------

mod vs_fixed {
    use super::*;
    use fixed::types::{I16F16, I32F32, I8F24, U16F16, U32F32};

    macro_rules! agree {
        ($name:ident, $T:ty, $raw:ty, $total:expr, $frac:expr, $signed:expr) => {
            proptest! {
                #![proptest_config(cfg())]
                /// `fixed`'s wrapping and saturating add/sub/mul truncate
                /// toward −∞ (its mul shifts the double-width product right),
                /// which is our `Truncate`.
                #[test]
                fn $name(a in any::<$raw>(), b in any::<$raw>(), x in -1.0e12f64..1.0e12) {
                    let (fa, fb) = (<$T>::from_bits(a), <$T>::from_bits(b));
                    let w = QFormat::new($total, $frac, $signed, Rounding::Truncate, Overflow::Wrap).unwrap();
                    let s = w.with_overflow(Overflow::Saturate);
                    let (a, b) = (a as i128, b as i128);
                    let ours = |op: fn(i128, &QFormat, i128, &QFormat, &QFormat) -> (i128, Status), f: &QFormat| op(a, f, b, f, f).0;
                    prop_assert_eq!(ours(arith::add, &w), fa.wrapping_add(fb).to_bits() as i128);
                    prop_assert_eq!(ours(arith::sub, &w), fa.wrapping_sub(fb).to_bits() as i128);
                    prop_assert_eq!(ours(arith::mul, &w), fa.wrapping_mul(fb).to_bits() as i128);
                    prop_assert_eq!(ours(arith::add, &s), fa.saturating_add(fb).to_bits() as i128);
                    prop_assert_eq!(ours(arith::sub, &s), fa.saturating_sub(fb).to_bits() as i128);
                    prop_assert_eq!(ours(arith::mul, &s), fa.saturating_mul(fb).to_bits() as i128);
                    // `fixed` converts floats rounding to nearest, ties to even
                    let n = s.with_rounding(Rounding::HalfEven);
                    prop_assert_eq!(n.from_f64(x).unwrap().0, <$T>::saturating_from_num(x).to_bits() as i128);
                    // and its overflow flag is our overflow status
                    prop_assert_eq!(arith::mul(a, &w, b, &w, &w).1.overflow, fa.overflowing_mul(fb).1);
                }
            }
        };
    }

    agree!(i16f16, I16F16, i32, 32, 16, true);
    agree!(u16f16, U16F16, u32, 32, 16, false);
    agree!(i32f32, I32F32, i64, 64, 32, true);
    agree!(u32f32, U32F32, u64, 64, 32, false);
    agree!(i8f24, I8F24, i32, 32, 24, true);
}

#[test]
fn directed_ties_at_negative_values() {
    // -2.5 ulp and -1.5 ulp, result frac 0
    let src = QFormat::signed(8, 1);
    let out = QFormat::signed(8, 0);
    for (raw, trunc, up, even) in [
        (-5, -3, -2, -2),
        (-3, -2, -1, -2),
        (5, 2, 3, 2),
        (3, 1, 2, 2),
        (-1, -1, 0, 0),
        (1, 0, 1, 0),
    ] {
        assert_eq!(
            arith::requantise(raw, &src, &out.with_rounding(Rounding::Truncate)).0,
            trunc
        );
        assert_eq!(
            arith::requantise(raw, &src, &out.with_rounding(Rounding::HalfUp)).0,
            up
        );
        assert_eq!(
            arith::requantise(raw, &src, &out.with_rounding(Rounding::HalfEven)).0,
            even
        );
    }
}

#[test]
fn extreme_formats() {
    let u64f0 = QFormat::unsigned(64, 0);
    let max = u64f0.max_raw();
    // (2^64-1)^2 needs 128 bits: exact then saturated / wrapped
    let (r, st) = arith::mul(max, &u64f0, max, &u64f0, &u64f0);
    assert_eq!((r, st.overflow), (max, true));
    let (r, _) = arith::mul(
        max,
        &u64f0,
        max,
        &u64f0,
        &u64f0.with_overflow(Overflow::Wrap),
    );
    assert_eq!(r, 1); // (2^64-1)^2 = 1 mod 2^64
                      // and scaled back into range exactly: (2^64-1)^2 / 2^64 = 2^64 - 2 + 2^-64
    let hi = QFormat::unsigned(64, -64);
    let (r, st) = arith::mul(
        max,
        &u64f0,
        max,
        &u64f0,
        &QFormat::unsigned(64, -64).with_rounding(Rounding::HalfUp),
    );
    assert_eq!((r, st.inexact, st.overflow), (max - 1, true, false));
    let _ = hi;
    // adding Q0.120 to Q64.-64 aligns across 184 bits
    let tiny = QFormat::signed(64, 120);
    let huge = QFormat::signed(64, -64);
    let (r, st) = arith::add(1, &tiny, 1, &huge, &huge);
    assert_eq!((r, st.inexact), (1, true));
    let (r, _) = arith::add(-1, &tiny, 1, &huge, &huge);
    assert_eq!(r, 0); // 2^64 - 2^-120 floors to 0 * 2^64
}
