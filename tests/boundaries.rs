//! Boundary tests of the bit-true datapath: the ε test exactly at ε in raw words, and each
//! function unit (LUT) within its stated error bound on the very words the pipeline feeds it
//! while it renders a frame (not only over the unit's input range in isolation).

mod support;
use support::*;

use std::collections::BTreeSet;
use vv_fixed::lut::FunctionUnit;
use vv_fixed::{DatapathRegistry, DpId, EventSink, Overflow, Status};
use vv_pipeline::datapath::accumulator::{self as acc, Pixel};
use vv_pipeline::functional::{Medium, Setup};
use vv_pipeline::{ArchConfig, Units};

fn archs() -> [(&'static str, ArchConfig); 2] {
    [
        ("baseline", ArchConfig::baseline()),
        ("narrow", ArchConfig::narrow()),
    ]
}

/// `below_epsilon` is `T < ε` on raw transparency words: T exactly ε is not done, one ulp
/// below is. Checked on the accumulator's own step (`Setup::accumulate_segment`, the one both
/// models call) with a segment that keeps T exactly (σ = 0: 2^0 = 1, T·1 = T).
#[test]
fn transparency_exactly_at_epsilon_is_not_terminated() {
    let s = scene("fog", 8);
    for (name, arch) in archs() {
        let mut reg = DatapathRegistry::new();
        let setup = Setup::new(&s, &arch, &mut reg).unwrap();
        let eps = acc::epsilon_raw(arch.algorithm.epsilon, &setup.u);
        // ε = 2^-8 is exact in both transparency words.
        let want = arch.algorithm.epsilon * 2f64.powi(arch.datapath.transparency.frac_bits as i32);
        assert_eq!(eps as f64, want, "{name}: ε in raw words");
        assert!(eps >= 1);
        let clear = Medium {
            len: 1 << arch.datapath.depth.frac_bits,
            sigma2: 0,
            colour: acc::colour([0.5; 3], &setup.u, &mut reg),
        };
        for (t, done) in [(eps + 1, false), (eps, false), (eps - 1, true)] {
            let px = Pixel { t, c: [0; 3] };
            assert_eq!(
                acc::below_epsilon(&px, eps),
                done,
                "{name}: below_epsilon(T = {t}, ε = {eps})"
            );
            let mut p = px;
            let r = setup.accumulate_segment(&mut p, &clear, &mut reg);
            assert_eq!(p.t, t, "{name}: σ = 0 must keep T exactly");
            assert_eq!(
                r, done,
                "{name}: accumulate_segment at T = {t} raw, ε = {eps} raw"
            );
        }
        // ε off: never done.
        let mut off = arch.clone();
        off.algorithm.early_termination = false;
        let mut reg = DatapathRegistry::new();
        let setup = Setup::new(&s, &off, &mut reg).unwrap();
        let mut p = Pixel {
            t: eps - 1,
            c: [0; 3],
        };
        assert!(!setup.accumulate_segment(&mut p, &clear, &mut reg));
    }
}

/// Every (input, output) pair a function unit produced during a frame, per datapath.
#[derive(Default)]
struct LutLog {
    pairs: std::collections::BTreeMap<u32, BTreeSet<(i128, i128)>>,
}

impl EventSink for LutLog {
    fn record(&mut self, _: DpId, _: i128, _: Status, _: Overflow) {}
    fn lut(&mut self, dp: DpId, input: i128, output: i128) {
        self.pairs.entry(dp.0).or_default().insert((input, output));
    }
}

/// Checks each pair against the unit: it is the unit's own output, and (unless it overflowed
/// the output format, where saturation is intended) within `error_bound` of the exact function.
/// Returns the pairs checked and the largest error / bound.
fn check_unit(what: &str, unit: &dyn FunctionUnit, pairs: &BTreeSet<(i128, i128)>) -> (usize, f64) {
    let (inp, out) = (unit.input(), unit.output());
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for &(x, y) in pairs {
        let (y2, st) = unit.eval_raw(x);
        assert_eq!(
            y, y2,
            "{what}: the pipeline's output for input {x} is not the unit's"
        );
        if st.overflow {
            continue;
        }
        let exact = unit.reference(inp.to_f64(x));
        let err = (out.to_f64(y) - exact).abs();
        let bound = unit.error_bound(x);
        assert!(
            err <= bound,
            "{what}: input {x} raw ({}): output {} vs exact {exact}: error {err:e} > bound {bound:e}",
            inp.to_f64(x),
            out.to_f64(y)
        );
        worst = worst.max(err / bound);
        n += 1;
    }
    (n, worst)
}

#[test]
fn each_lut_is_within_its_bound_inside_the_pipeline() {
    for (name, arch) in archs() {
        let u = Units::new(&arch.datapath, &mut DatapathRegistry::new()).unwrap();
        let mut seen = [0usize; 2];
        for sc in ["fog", "figure4", "cloud"] {
            let s = scene(sc, 32);
            let mut log = LutLog::default();
            vv_pipeline::render_observed(&s, &arch, &mut log).unwrap();
            let empty = BTreeSet::new();
            let recip = log.pairs.get(&u.recip.id.0).unwrap_or(&empty);
            let exp2 = log.pairs.get(&u.transparency.id.0).unwrap_or(&empty);
            let (nr, wr) = check_unit(&format!("{name}/{sc}: recip"), &u.recip_unit, recip);
            let (ne, we) = check_unit(&format!("{name}/{sc}: exp2"), &u.exp2_unit, exp2);
            eprintln!(
                "{name}/{sc}: recip {nr} words, worst error/bound {wr:.3}; exp2 {ne} words, worst {we:.3}"
            );
            seen[0] += nr;
            seen[1] += ne;
        }
        // Both units saw a frame's worth of distinct words.
        assert!(seen[0] > 100 && seen[1] > 100, "{name}: {seen:?}");
    }
}
