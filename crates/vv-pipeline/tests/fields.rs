//! No field of an evaluator datapath is validated and then ignored (issue 9, item 1): changing
//! any one format field of `coeff`, `pert`, `w_row`, `w4`, `pert_factor`, `bounds`,
//! `pert_align` or `freeform` (and the `nominal_final` switch) either is rejected by the
//! architecture's validation or changes the bit-true render of a free form with perturbations
//! (its image, work counters or datapath report: counts and ranges). Fields whose effect needs a context get one (an overflow mode
//! matters only where the word overflows, a rounding mode only where it rounds): the base of
//! such a case is noted beside it.
use std::path::Path;
use vv_fixed::{Overflow, QFormat, Rounding};
use vv_pipeline::{ArchConfig, DatapathConfig};
use vv_scene::Scene;

fn scene() -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenes/freeform.ron");
    let src = std::fs::read_to_string(&p).unwrap();
    Scene::parse(&src, "freeform.ron", p.parent().unwrap(), Some((24, 24))).unwrap()
}

fn fingerprint(s: &Scene, a: &ArchConfig) -> String {
    let r = vv_pipeline::render(s, a).unwrap();
    format!("{:?} {:?} {:?}", r.image.rgb, r.counters, r.fixed_point)
}

type Pick = fn(&mut DatapathConfig) -> &mut QFormat;

fn flip_rounding(r: Rounding) -> Rounding {
    if r == Rounding::Truncate {
        Rounding::HalfEven
    } else {
        Rounding::Truncate
    }
}

fn flip_overflow(o: Overflow) -> Overflow {
    if o == Overflow::Saturate {
        Overflow::Wrap
    } else {
        Overflow::Saturate
    }
}

#[test]
fn every_evaluator_format_field_is_honoured_or_rejected() {
    let s = scene();
    let words: [(&str, Pick); 8] = [
        ("coeff", |d| &mut d.coeff),
        ("pert", |d| &mut d.pert),
        ("w_row", |d| &mut d.w_row),
        ("w4", |d| &mut d.w4),
        ("pert_factor", |d| &mut d.pert_factor),
        ("bounds", |d| &mut d.bounds),
        ("pert_align", |d| &mut d.pert_align),
        ("freeform", |d| &mut d.freeform),
    ];
    let mut log = Vec::new();
    for (name, pick) in words {
        for field in ["total_bits", "frac_bits", "signed", "rounding", "overflow"] {
            // The base: the baseline, given the context the field needs to matter.
            let mut base = ArchConfig::baseline();
            match (name, field) {
                // Under renormalisation coeff.frac_bits is a pure scale of the exponent.
                ("coeff", "frac_bits") => base.datapath.renormalise = false,
                // Overflow modes matter where the word overflows.
                ("coeff", "overflow") => {
                    base.datapath.renormalise = false;
                    base.datapath.coeff.total_bits = 20;
                    base.datapath.coeff.frac_bits = 12;
                }
                ("bounds" | "freeform", "overflow") => {
                    let f = pick(&mut base.datapath);
                    f.total_bits = f.frac_bits as u8 + 6;
                }
                // Rounding modes matter where the word rounds.
                ("freeform", "rounding") => pick(&mut base.datapath).frac_bits = 8,
                _ => {}
            }
            base.validate().unwrap();
            let mut changed = base.clone();
            let f = pick(&mut changed.datapath);
            match field {
                "total_bits" => f.total_bits -= 8,
                "frac_bits" => f.frac_bits -= 4,
                "signed" => f.signed = !f.signed,
                "rounding" => f.rounding = flip_rounding(f.rounding),
                _ => f.overflow = flip_overflow(f.overflow),
            }
            let verdict = match changed.validate() {
                Err(e) => format!("rejected ({})", e.msg),
                Ok(()) => {
                    let moved = fingerprint(&s, &base) != fingerprint(&s, &changed);
                    assert!(
                        moved,
                        "datapath.{name}.{field}: accepted but changed nothing"
                    );
                    "honoured".to_string()
                }
            };
            log.push(format!("datapath.{name}.{field}: {verdict}"));
        }
    }
    // nominal_final matters where the error register outgrows a finest cell's range: the
    // thin disc of thin_disc.rs with the depth window off.
    let disc = Scene::parse(
        "(camera: (eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 45.0, near: 1.0, far: 10.0, width: 24, height: 24, fit_depth: false),\
         background: [0.0, 0.0, 1.0], lights: [],\
         objects: [(name: \"disc\", shape: Ellipsoid(radii: [1.3, 0.005, 1.3]), transform: (rotate_deg: [60.0, 0.0, 15.0]),\
         material: Opaque(color: [0.9, 0.8, 0.2]))])",
        "disc.ron",
        Path::new("."),
        None,
    )
    .unwrap();
    let mut off = ArchConfig::baseline();
    off.datapath.nominal_final = false;
    let (a, b) = (
        vv_pipeline::render(&disc, &ArchConfig::baseline()).unwrap(),
        vv_pipeline::render(&disc, &off).unwrap(),
    );
    assert!(
        b.counters.hits > a.counters.hits,
        "nominal_final changed nothing"
    );
    for l in &log {
        eprintln!("{l}");
    }
    // What is honoured and what rejected is part of the contract (docs/FIXED_POINT.md).
    let rejected: Vec<&String> = log.iter().filter(|l| l.contains("rejected")).collect();
    assert_eq!(rejected.len(), 25, "{rejected:#?}");
}

/// What a render shows of everything but datapath `skip` itself: the image, the work
/// counters, and per other datapath its counts and the range of its results.
fn observed(s: &Scene, a: &ArchConfig, skip: &str) -> String {
    let r = vv_pipeline::render(s, a).unwrap();
    let dp: Vec<_> = r
        .fixed_point
        .iter()
        .filter(|(k, _)| k.as_str() != skip)
        .map(|(k, v)| (k, v.counters, v.max_abs, v.min_abs, v.frac_bits_used))
        .collect();
    format!("{:?} {:?} {:?}", r.image.rgb, r.counters, dp)
}

/// The precision of the words whose integer bits are fixed by what they hold (mantissas in
/// [½, 1): `pert`, `w4`, `pert_factor`; the w row's entries in (−1, 1): `w_row`), which the
/// test above can only see rejected (a change of `frac_bits` alone changes the integer bits),
/// and the w row's rounding: fewer fraction bits (total_bits with them) or the other rounding
/// moves the image, the work counters or *another* datapath's counts or range (so not just
/// the changed word's own report).
#[test]
fn mantissa_precision_and_w_row_rounding_are_honoured() {
    let s = scene();
    let base = ArchConfig::baseline();
    let words: [(&str, Pick); 4] = [
        ("pert", |d| &mut d.pert),
        ("w_row", |d| &mut d.w_row),
        ("w4", |d| &mut d.w4),
        ("pert_factor", |d| &mut d.pert_factor),
    ];
    for (name, pick) in words {
        let reference = observed(&s, &base, name);
        let f = *pick(&mut base.datapath.clone());
        // The first of a few narrower precisions that moves something.
        let moved = [f.frac_bits - 4, f.frac_bits / 2, 4]
            .into_iter()
            .filter(|&n| n >= 4 && n < f.frac_bits)
            .find(|&n| {
                let mut a = base.clone();
                let w = pick(&mut a.datapath);
                w.total_bits -= (f.frac_bits - n) as u8;
                w.frac_bits = n;
                a.validate().unwrap();
                observed(&s, &a, name) != reference
            });
        assert!(
            moved.is_some(),
            "datapath.{name}: no narrower precision moved anything"
        );
        eprintln!(
            "datapath.{name}: {} fraction bits move the render",
            moved.unwrap()
        );
    }
    // The rounding matters where the w row's quantisation error shows: at 8 fraction bits.
    let mut short = base.clone();
    (
        short.datapath.w_row.total_bits,
        short.datapath.w_row.frac_bits,
    ) = (9, 8);
    let mut a = short.clone();
    a.datapath.w_row.rounding = flip_rounding(a.datapath.w_row.rounding);
    a.validate().unwrap();
    assert_ne!(
        observed(&s, &a, "w_row"),
        observed(&s, &short, "w_row"),
        "datapath.w_row.rounding changed nothing"
    );
}
