//! The 64-bit fast path of `vv_fixed::arith` against its exact (i128 / 256-bit) path:
//! every public operation must return the same raw word and the same `Status` as
//! `arith::exact`, on random formats and operands, in every rounding and overflow mode,
//! with the operands drawn at the edges (min and max words, 0, ±1, exact half-way cases of
//! the rounding shift, negative values) and beyond the formats' ranges (the datapaths hand
//! exact intermediate values of more bits than their nominal format to `requantise`).

use proptest::prelude::*;
use vv_fixed::{arith, prep, Overflow, QFormat, Rounding};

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

/// Valid formats; the fraction is near the word most of the time (where the fast path runs,
/// and where shifts between formats are short), anywhere in range otherwise.
fn fmt() -> impl Strategy<Value = QFormat> {
    (
        prop_oneof![1u8..=64, Just(63u8), Just(64u8), Just(1u8), Just(32u8)],
        any::<bool>(),
        any::<u8>(),
        -64i8..=120,
        rounding(),
        overflow(),
    )
        .prop_map(|(t, signed, sel, wide_frac, r, o)| {
            let frac = match sel % 4 {
                0 | 1 => (sel as i16 / 4 % (t as i16 + 1)) as i8,
                2 => (sel as i16 / 4 % 40 - 20) as i8,
                _ => wide_frac,
            };
            QFormat::new(t, frac, signed, r, o).unwrap()
        })
}

/// An operand for a format: its edges, small values, a half-way case of a shift by
/// `shift` bits (low bits exactly 1000…0, either sign), any word in range, or any i128.
fn pick(f: &QFormat, r: u128, sel: u8, shift: u32) -> i128 {
    let (min, max) = (f.min_raw(), f.max_raw());
    let any_in = min + (r % ((max - min) as u128 + 1)) as i128;
    match sel % 12 {
        0 => min,
        1 => max,
        2 => 0.clamp(min, max),
        3 => 1.clamp(min, max),
        4 => (-1).clamp(min, max),
        5 => max - 1,
        6 => min + 1,
        7 | 8 => {
            // half-way: k·2^n + 2^(n−1), with k of either sign, kept in range when possible
            let n = shift.clamp(1, 62);
            let k = (any_in >> n).clamp(-(1 << 60), 1 << 60);
            let v = (k << n) + (1i128 << (n - 1));
            if sel % 12 == 8 {
                -v
            } else {
                v
            }
        }
        9 => r as i128, // anything, mostly far outside the format
        10 => (r as i64) as i128,
        _ => any_in,
    }
}

fn operand() -> impl Strategy<Value = (QFormat, u128, u8)> {
    (fmt(), any::<u128>(), any::<u8>())
}

fn cfg() -> ProptestConfig {
    ProptestConfig {
        cases: 2048,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(cfg())]

    #[test]
    fn fast_path_equals_exact_path(
        (fa, ra, sa) in operand(),
        (fb, rb, sb) in operand(),
        out in fmt(),
        n in prop_oneof![0u32..70, any::<u32>()],
    ) {
        // half-way cases of the shift each operation rounds by
        let sh_a = (fa.frac_bits as i32 - out.frac_bits as i32).unsigned_abs();
        let sh_ab = (fa.frac_bits as i32 + fb.frac_bits as i32 - out.frac_bits as i32)
            .unsigned_abs();
        let a = pick(&fa, ra, sa, sh_a);
        let b = pick(&fb, rb, sb, if sb % 2 == 0 { sh_ab } else { sh_a });
        prop_assert_eq!(arith::requantise(a, &fa, &out), arith::exact::requantise(a, &fa, &out));
        prop_assert_eq!(arith::add(a, &fa, b, &fb, &out), arith::exact::add(a, &fa, b, &fb, &out));
        prop_assert_eq!(arith::sub(a, &fa, b, &fb, &out), arith::exact::sub(a, &fa, b, &fb, &out));
        prop_assert_eq!(arith::mul(a, &fa, b, &fb, &out), arith::exact::mul(a, &fa, b, &fb, &out));
        prop_assert_eq!(arith::neg(a, &fa, &out), arith::exact::neg(a, &fa, &out));
        prop_assert_eq!(arith::abs(a, &fa, &out), arith::exact::abs(a, &fa, &out));
        prop_assert_eq!(arith::shl(a, &fa, n, &out), arith::exact::shl(a, &fa, n, &out));
        prop_assert_eq!(arith::shr(a, &fa, n, &out), arith::exact::shr(a, &fa, n, &out));
        prop_assert_eq!(arith::cmp(a, &fa, b, &fb), arith::exact::cmp(a, &fa, b, &fb));
        // one binary point throughout (the plain adder), with the same operands
        prop_assert_eq!(arith::add(a, &out, b, &out, &out), arith::exact::add(a, &out, b, &out, &out));
        prop_assert_eq!(arith::sub(a, &out, b, &out, &out), arith::exact::sub(a, &out, b, &out, &out));
    }

    /// Requantisation by a short right shift (the child update's case), every mode, with the
    /// value exactly half-way, just below and just above, of both signs.
    #[test]
    fn rounding_edges_agree(k in any::<i64>(), n in 1u32..=62, t in 1u8..=64, signed in any::<bool>(),
                            r in rounding(), o in overflow(), frac in -20i8..=40) {
        let out = QFormat::new(t, frac, signed, r, o).unwrap();
        let fine = QFormat::signed(64, (frac as i32 + n as i32).min(120) as i8);
        let n = (fine.frac_bits as i32 - frac as i32) as u32;
        if n == 0 { return Ok(()); }
        let base = ((k >> n.min(63)) as i128) << n;
        for d in [-1i128, 0, 1] {
            for v in [base + (1i128 << (n - 1)) + d, -(base + (1i128 << (n - 1)) + d)] {
                prop_assert_eq!(arith::requantise(v, &fine, &out), arith::exact::requantise(v, &fine, &out));
            }
        }
    }
}

/// Directed edges: the largest and smallest words of 63- and 64-bit formats (where the
/// fast path's 64-bit range, shifts and saturation are tightest), every mode.
#[test]
fn extreme_words_agree() {
    let modes = [Rounding::Truncate, Rounding::HalfUp, Rounding::HalfEven];
    for t in [1u8, 2, 31, 32, 62, 63, 64] {
        for signed in [true, false] {
            for r in modes {
                for o in [Overflow::Saturate, Overflow::Wrap] {
                    for frac in [-3i8, 0, 1, 7, 62, 63, 64] {
                        let f = QFormat::new(t, frac, signed, r, o).unwrap();
                        let vals = [
                            f.min_raw(),
                            f.max_raw(),
                            f.max_raw() + 1,
                            f.min_raw() - 1,
                            i64::MAX as i128,
                            i64::MIN as i128,
                            i64::MIN as i128 + 1,
                            -(1i128 << 62),
                            1 << 62,
                            (1 << 62) + (1 << 61),
                            -3,
                            3,
                        ];
                        for &a in &vals {
                            for &b in &vals {
                                for g in [f, QFormat::signed(64, frac), QFormat::signed(16, 3)] {
                                    assert_eq!(
                                        arith::requantise(a, &g, &f),
                                        arith::exact::requantise(a, &g, &f),
                                        "{a} {g:?} {f:?}"
                                    );
                                    assert_eq!(
                                        arith::add(a, &g, b, &f, &f),
                                        arith::exact::add(a, &g, b, &f, &f)
                                    );
                                    assert_eq!(
                                        arith::sub(a, &f, b, &g, &f),
                                        arith::exact::sub(a, &f, b, &g, &f)
                                    );
                                    assert_eq!(
                                        arith::mul(a, &g, b, &f, &f),
                                        arith::exact::mul(a, &g, b, &f, &f)
                                    );
                                    for n in [0u32, 1, 2, 62, 63, 64, 200] {
                                        assert_eq!(
                                            arith::shr(a, &g, n, &f),
                                            arith::exact::shr(a, &g, n, &f)
                                        );
                                        assert_eq!(
                                            arith::shl(a, &g, n, &f),
                                            arith::exact::shl(a, &g, n, &f)
                                        );
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(cfg())]

    /// The operations prepared at setup (`vv_fixed::prep`) return what the exact path
    /// returns, on the same random formats and edge operands as above, every mode.
    #[test]
    fn prepared_ops_equal_exact_path(
        (fa, ra, sa) in operand(),
        (fb, rb, sb) in operand(),
        out in fmt(),
        n in prop_oneof![0u32..70, any::<u32>()],
    ) {
        let sh_a = (fa.frac_bits as i32 - out.frac_bits as i32).unsigned_abs();
        let sh_ab = (fa.frac_bits as i32 + fb.frac_bits as i32 - out.frac_bits as i32)
            .unsigned_abs();
        let a = pick(&fa, ra, sa, sh_a);
        let b = pick(&fb, rb, sb, if sb % 2 == 0 { sh_ab } else { sh_a });
        prop_assert_eq!(prep::Requant::requantise(&fa, &out).apply(a), arith::exact::requantise(a, &fa, &out));
        prop_assert_eq!(prep::Requant::shr(&fa, n, &out).apply(a), arith::exact::shr(a, &fa, n, &out));
        prop_assert_eq!(prep::Requant::shl(&fa, n, &out).apply(a), arith::exact::shl(a, &fa, n, &out));
        prop_assert_eq!(prep::Mul::new(&fa, &fb, &out).apply(a, b), arith::exact::mul(a, &fa, b, &fb, &out));
        let add = prep::Add::new(&fa, &fb, &out);
        prop_assert_eq!(add.apply(a, b), arith::exact::add(a, &fa, b, &fb, &out));
        prop_assert_eq!(add.sub(a, b), arith::exact::sub(a, &fa, b, &fb, &out));
        let same = prep::Add::new(&out, &out, &out);
        prop_assert_eq!(same.apply(a, b), arith::exact::add(a, &out, b, &out, &out));
        prop_assert_eq!(same.sub(a, b), arith::exact::sub(a, &out, b, &out, &out));
    }

    /// A prepared right shift at every short shift, every mode, on values exactly half-way,
    /// just below and just above, of both signs (the rounding step of every prepared op).
    #[test]
    fn prepared_rounding_edges_agree(k in any::<i64>(), n in 1u32..=62, t in 1u8..=64, signed in any::<bool>(),
                                     r in rounding(), o in overflow(), frac in -20i8..=40) {
        let out = QFormat::new(t, frac, signed, r, o).unwrap();
        let fine = QFormat::signed(64, (frac as i32 + n as i32).min(120) as i8);
        let n = (fine.frac_bits as i32 - frac as i32) as u32;
        if n == 0 { return Ok(()); }
        let op = prep::Requant::requantise(&fine, &out);
        prop_assert_eq!(op.is_fast(), out.signed || t < 64);
        let base = ((k >> n.min(63)) as i128) << n;
        for d in [-1i128, 0, 1] {
            for v in [base + (1i128 << (n - 1)) + d, -(base + (1i128 << (n - 1)) + d)] {
                prop_assert_eq!(op.apply(v), arith::exact::requantise(v, &fine, &out));
            }
        }
    }
}

/// The prepared ops at the extreme words of 1- to 64-bit formats, every mode, and the
/// choice of path made at setup: 64-bit unsigned results and shifts of 63 bits or more
/// are prepared as exact.
#[test]
fn prepared_extreme_words_agree() {
    let modes = [Rounding::Truncate, Rounding::HalfUp, Rounding::HalfEven];
    for t in [1u8, 2, 31, 32, 62, 63, 64] {
        for signed in [true, false] {
            for r in modes {
                for o in [Overflow::Saturate, Overflow::Wrap] {
                    for frac in [-3i8, 0, 1, 7, 62, 63, 64] {
                        let f = QFormat::new(t, frac, signed, r, o).unwrap();
                        let vals = [
                            f.min_raw(),
                            f.max_raw(),
                            f.max_raw() + 1,
                            f.min_raw() - 1,
                            i64::MAX as i128,
                            i64::MIN as i128,
                            i64::MIN as i128 + 1,
                            -(1i128 << 62),
                            1 << 62,
                            (1 << 62) + (1 << 61),
                            -3,
                            3,
                        ];
                        for g in [f, QFormat::signed(64, frac), QFormat::signed(16, 3)] {
                            let rq = prep::Requant::requantise(&g, &f);
                            let m = prep::Mul::new(&g, &f, &f);
                            let ad = prep::Add::new(&g, &f, &f);
                            let sb = prep::Add::new(&f, &g, &f);
                            assert_eq!(
                                rq.is_fast(),
                                f.fits_i64() && (g.frac_bits - f.frac_bits).abs() < 63
                            );
                            for &a in &vals {
                                assert_eq!(
                                    rq.apply(a),
                                    arith::exact::requantise(a, &g, &f),
                                    "{a} {g:?} {f:?}"
                                );
                                for &b in &vals {
                                    assert_eq!(m.apply(a, b), arith::exact::mul(a, &g, b, &f, &f));
                                    assert_eq!(ad.apply(a, b), arith::exact::add(a, &g, b, &f, &f));
                                    assert_eq!(sb.sub(a, b), arith::exact::sub(a, &f, b, &g, &f));
                                }
                                for n in [0u32, 1, 2, 62, 63, 64, 200] {
                                    assert_eq!(
                                        prep::Requant::shr(&g, n, &f).apply(a),
                                        arith::exact::shr(a, &g, n, &f)
                                    );
                                    assert_eq!(
                                        prep::Requant::shl(&g, n, &f).apply(a),
                                        arith::exact::shl(a, &g, n, &f)
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    let u64f = QFormat::unsigned(64, 0);
    assert!(!prep::Requant::requantise(&u64f, &u64f).is_fast());
    assert!(!prep::Requant::shr(&QFormat::signed(32, 0), 63, &QFormat::signed(32, 0)).is_fast());
    assert!(prep::Mul::new(
        &QFormat::signed(32, 16),
        &QFormat::signed(32, 16),
        &QFormat::signed(32, 16)
    )
    .is_fast());
    assert!(!prep::Add::new(
        &QFormat::signed(32, -64),
        &QFormat::signed(32, 60),
        &QFormat::signed(32, 0)
    )
    .is_fast());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1024, ..ProptestConfig::default() })]

    /// `Requant::apply_words` (ten words rounded at once, the child update's path) gives,
    /// when it answers, each word and inexact flag `apply_i64` gives, and answers exactly
    /// when every word takes the 64-bit path without overflow; and ten words recorded at
    /// once (`EventSink::record_words`) leave a registry's counters and range, and a plain
    /// counter set, as recording them one by one does.
    #[test]
    fn batched_words_equal_word_by_word(
        t in 1u8..=64, signed in any::<bool>(), r in rounding(), o in overflow(),
        frac in -20i8..=40, shift in prop_oneof![Just(3u32), 0u32..70], sel in any::<[u8; 10]>(),
        raw in any::<[i64; 10]>(),
    ) {
        let out = QFormat::new(t, frac, signed, r, o).unwrap();
        let fine = QFormat::signed(64, (frac as i32 + shift as i32).min(120) as i8);
        let op = prep::Requant::requantise(&fine, &out);
        // Values around the result range scaled back by the shift, half-way cases, edges.
        let n = shift.min(62);
        let mut v = [0i64; 10];
        for i in 0..10 {
            let edge = |x: i128| (x << n).clamp(i64::MIN as i128, i64::MAX as i128) as i64;
            v[i] = match sel[i] % 8 {
                0 => edge(out.max_raw()),
                1 => edge(out.min_raw()),
                2 => edge(out.max_raw() + 1),
                3 => edge(out.min_raw() - 1),
                4 if n > 0 => ((raw[i] >> n) << n) + (1i64 << (n - 1)),
                5 => raw[i] >> (sel[i] as u32 % 64),
                6 => 0,
                _ => raw[i],
            };
        }
        let want: Vec<(i128, vv_fixed::Status)> = v.iter().map(|&x| op.apply_i64(x)).collect();
        let mut got = [0i64; 10];
        match op.apply_words(&v, &mut got) {
            Some(mask) => {
                prop_assert!(op.is_fast());
                for i in 0..10 {
                    prop_assert!(!want[i].1.overflow);
                    prop_assert_eq!(got[i] as i128, want[i].0);
                    prop_assert_eq!(mask >> i & 1 == 1, want[i].1.inexact);
                }
                prop_assert_eq!(mask >> 10, 0);
                let mut one = vv_fixed::DatapathRegistry::new();
                let dp = one.register("x", out).unwrap();
                let mut all = one.clone();
                let (mut c1, mut c2) = (vv_fixed::DpCounters::default(), vv_fixed::DpCounters::default());
                use vv_fixed::EventSink;
                for w in &want {
                    dp.count(w.0, w.1, &mut one);
                    dp.count(w.0, w.1, &mut c1);
                }
                all.record_words(dp.id, &got, mask, out.overflow);
                c2.record_words(dp.id, &got, mask, out.overflow);
                prop_assert_eq!(one.counters(dp.id), all.counters(dp.id));
                prop_assert_eq!(one.range(dp.id), all.range(dp.id));
                prop_assert_eq!(c1, c2);
                // The default (per-word) forwarding of a pair of sinks agrees too.
                let (mut p1, mut p2) = ((one.clone(), vv_fixed::NoCount), (all.clone(), vv_fixed::NoCount));
                p1.record_words(dp.id, &got, mask, out.overflow);
                for w in &want {
                    dp.count(w.0, w.1, &mut p2);
                }
                prop_assert_eq!(p1.0.range(dp.id), p2.0.range(dp.id));
                prop_assert_eq!(p1.0.counters(dp.id), p2.0.counters(dp.id));
            }
            None => {
                // Only when a word overflowed or the site is not on the 64-bit path (the
                // shift here is always to the right, which the 64-bit path takes whole).
                prop_assert!(!op.is_fast() || want.iter().any(|w| w.1.overflow));
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4096, ..ProptestConfig::default() })]

    /// The prepared requantisation's 64-bit rounding, its mode and shift resolved at setup
    /// (one add decides the round-up, one compare the range), returns what the general form
    /// (the mode matched per call, two compares) returns, word and status, whenever that
    /// takes the 64-bit path: every rounding and overflow mode, shifts right, left and none,
    /// values half-way, just below and above, at and beyond the range's edges, both signs.
    #[test]
    fn resolved_rounding_is_the_general_rounding(
        t in 1u8..=64, signed in any::<bool>(), r in rounding(), o in overflow(),
        frac in -20i8..=40, shift in prop_oneof![0i32..=3, -3i32..=70, Just(62), Just(63)],
        sel in any::<u8>(), raw in any::<i64>(), d in -1i64..=1,
    ) {
        let out = QFormat::new(t, frac, signed, r, o).unwrap();
        let fine = QFormat::signed(64, (frac as i32 + shift) as i8);
        let op = prep::Requant::requantise(&fine, &out);
        let n = shift.clamp(0, 62) as u32;
        let edge = |x: i128| (x << n).clamp(i64::MIN as i128, i64::MAX as i128) as i64;
        let v = match sel % 8 {
            0 => edge(out.max_raw()),
            1 => edge(out.min_raw()),
            2 => edge(out.max_raw() + 1),
            3 => edge(out.min_raw() - 1),
            4 if n > 0 => ((raw >> n) << n) + (1i64 << (n - 1)),
            5 => raw >> (sel as u32 % 64),
            6 => [i64::MIN, i64::MAX, 0][sel as usize / 8 % 3],
            _ => raw,
        }
        .saturating_add(d);
        if let Some(want) = op.apply64_general(v) {
            prop_assert_eq!(op.apply_i64(v), want);
        }
        prop_assert_eq!(op.apply_i64(v), arith::exact::requantise(v as i128, &fine, &out));
    }
}
