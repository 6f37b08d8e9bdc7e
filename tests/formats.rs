//! No format field of the texture, medium, shader and accumulator datapaths is validated and
//! then ignored: changing each field (total_bits, frac_bits, rounding, overflow, signed) of
//! each of them either moves the bit-true image or a datapath counter / range on scenes that
//! exercise it, or is rejected by validation (exit code 2 at the CLI, checked once). The
//! polar converter's words (sph_vec, sph_angle) are exercised by tests/data/spherical.ron,
//! and its iteration count moves the image too.

mod support;
use support::*;

use std::collections::BTreeMap;
use vv_pipeline::ArchConfig;
use vv_scene::Frame;

/// The datapaths of the texture unit, the medium, the shader and the accumulator.
const OWNED: [&str; 25] = [
    "depth",
    "recip",
    "sigma",
    "exp_arg",
    "transparency",
    "opacity",
    "colour",
    "texcoord",
    "lod",
    "texel",
    "weight",
    "texpos",
    "log2",
    "extinction",
    "opac",
    "wcolour",
    "sigma_recip",
    "grad",
    "shade_pert",
    "normal",
    "rsqrt",
    "spec_log",
    "shade_pos",
    "sph_vec",
    "sph_angle",
];

/// What a render shows of its datapaths: the image, and per datapath its counters and the
/// real-valued range of its results (not the format-derived fields).
type Seen = Vec<(
    Frame,
    BTreeMap<String, (vv_fixed::DpCounters, Option<f64>, Option<f64>)>,
)>;

fn seen(arch: &ArchConfig, scenes: &[vv_scene::Scene]) -> Seen {
    scenes
        .iter()
        .map(|s| {
            let r = vv_pipeline::render(s, arch).unwrap();
            let dp = r
                .fixed_point
                .into_iter()
                .map(|(k, v)| (k, (v.counters, v.max_abs, v.min_abs)))
                .collect();
            (r.image, dp)
        })
        .collect()
}

/// The format of datapath `name` as (total, frac, signed, rounding, overflow) strings.
fn format_of(arch: &ArchConfig, name: &str) -> (i64, i64, bool, String, String) {
    let v = serde_json::to_value(arch.datapath).unwrap();
    let f = &v[name];
    (
        f["total_bits"].as_i64().unwrap(),
        f["frac_bits"].as_i64().unwrap(),
        f["signed"].as_bool().unwrap(),
        f["rounding"].as_str().unwrap().to_string(),
        f["overflow"].as_str().unwrap().to_string(),
    )
}

fn with(arch: &ArchConfig, sets: &[String]) -> Option<ArchConfig> {
    arch.with_overrides(sets).ok()
}

#[test]
fn every_format_field_is_honoured_or_rejected() {
    let base = ArchConfig::baseline();
    let path = root().join("tests/data/formats-scene.ron");
    let own = vv_scene::Scene::load(&path).unwrap();
    let sph = root().join("tests/data/spherical.ron");
    let src = std::fs::read_to_string(&sph).unwrap();
    let sph = vv_scene::Scene::parse(&src, "spherical", &root(), Some((20, 20))).unwrap();
    let scenes = vec![own, scene("figure4", 20), scene("quadrics", 20), sph];
    let reference = seen(&base, &scenes);
    let mut dead = Vec::new();
    let mut moved = 0;
    for name in OWNED {
        let (t, f, signed, rounding, overflow) = format_of(&base, name);
        let set = |field: &str, v: String| format!("datapath.{name}.{field}={v}");
        let mut check = |field: &str, cand: Option<ArchConfig>, against: &Seen| match cand {
            None => {}
            Some(a) => {
                if seen(&a, &scenes) != *against {
                    moved += 1;
                } else {
                    dead.push(format!("{name}.{field}"));
                }
            }
        };
        // frac_bits: fewer (one, then half, then 1), or one more, the integer bits kept;
        // the first legal one that moves anything.
        let frac = |n: i64| {
            with(
                &base,
                &[
                    set("total_bits", (t - f + n).to_string()),
                    set("frac_bits", n.to_string()),
                ],
            )
        };
        let cand = [f - 1, f / 2, 1, f + 1]
            .into_iter()
            .filter(|&n| n >= 1 && n != f)
            .filter_map(frac)
            .find(|a| seen(a, &scenes) != reference);
        check("frac_bits", cand.or_else(|| frac(f - 1)), &reference);
        // total_bits: the narrowest legal width below today's.
        let narrowest = (f + signed as i64..t)
            .find_map(|n| with(&base, &[set("total_bits", n.to_string())]).map(|a| (n, a)));
        let width = narrowest.as_ref().map_or(t, |(n, _)| *n);
        check("total_bits", narrowest.map(|(_, a)| a), &reference);
        // rounding.
        let other = if rounding == "Truncate" {
            "HalfEven"
        } else {
            "Truncate"
        };
        check(
            "rounding",
            with(&base, &[set("rounding", other.into())]),
            &reference,
        );
        // overflow: at the narrowest legal width, where a word can overflow.
        let flip = if overflow == "Saturate" {
            "Wrap"
        } else {
            "Saturate"
        };
        let at = |mode: &str| {
            with(
                &base,
                &[
                    set("total_bits", width.to_string()),
                    set("overflow", mode.into()),
                ],
            )
        };
        if let (Some(a), Some(b)) = (at(&overflow), at(flip)) {
            check("overflow", Some(b), &seen(&a, &scenes));
        } else {
            assert!(at(flip).is_none() || with(&base, &[set("overflow", flip.into())]).is_none());
        }
        // signed: the algorithm's, so the other is rejected.
        assert!(
            with(&base, &[set("signed", (!signed).to_string())]).is_none(),
            "{name}.signed = {} accepted",
            !signed
        );
    }
    // The polar converter's iteration count (not a format) moves the image as well, and
    // outside 1..=40 it is rejected.
    let fewer = with(&base, &["datapath.sph_cordic.iterations=8".to_string()]).unwrap();
    assert_ne!(
        seen(&fewer, &scenes),
        reference,
        "sph_cordic.iterations has no effect"
    );
    assert!(with(&base, &["datapath.sph_cordic.iterations=0".to_string()]).is_none());
    eprintln!("{moved} field changes moved the image or a counter");
    assert!(
        dead.is_empty(),
        "fields accepted but without effect: {dead:?}"
    );
}

/// A rejected field is exit code 2 with the field named, at the CLI.
#[test]
fn a_rejected_field_is_exit_2() {
    let o = vvsim(&[
        "check",
        "--arch",
        root().join("configs/arch/baseline.ron").to_str().unwrap(),
        "--set",
        "datapath.normal.signed=false",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("datapath.normal.signed"),
        "{}",
        stderr(&o)
    );
}
