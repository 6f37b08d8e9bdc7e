//! Range analysis of the datapaths (docs/FIXED_POINT.md, "Range analysis"): the statistics
//! move when they should, merging the cycle model's per-unit registries keeps them right, and
//! the CLI reports them (`report.json`, `report.md`, `vvsim check --arch A --scene S`).

mod support;
use support::*;

use std::collections::BTreeMap;
use vv_fixed::{DatapathRegistry, DatapathReport, QFormat};
use vv_pipeline::functional::Setup;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

/// sphere.ron with another radius; `fit` keeps the camera's depth window
/// (`camera.fit_depth`), otherwise the screen cube spans the scene's near..far.
fn sphere_fit(radius: f64, size: u32, fit: bool) -> Scene {
    let path = root().join("configs/scenes/sphere.ron");
    let src = std::fs::read_to_string(&path).unwrap();
    assert!(src.contains("radius: 1.0"));
    let src = src.replace("radius: 1.0", &format!("radius: {radius:?}"));
    let mut def = vv_scene::parse_def(&src, "sphere").unwrap();
    def.camera.width = size;
    def.camera.height = size;
    def.camera.fit_depth = fit;
    Scene::from_def(def, path.parent().unwrap()).unwrap()
}

fn sphere(radius: f64, size: u32) -> Scene {
    sphere_fit(radius, size, false)
}

fn ranges(s: &Scene, a: &ArchConfig) -> BTreeMap<String, DatapathReport> {
    vv_pipeline::render(s, a).unwrap().fixed_point
}

#[test]
fn bigger_objects_need_more_coefficient_bits() {
    let a = ArchConfig::baseline();
    let small = ranges(&sphere(0.25, 64), &a);
    let big = ranges(&sphere(1.3, 64), &a);
    let (cs, cb) = (&small["coeff"], &big["coeff"]);
    eprintln!("coeff r=0.25: {cs:?}\ncoeff r=1.3: {cb:?}");
    assert!(cb.max_abs.unwrap() > cs.max_abs.unwrap());
    assert!(
        cb.int_bits_needed.unwrap() > cs.int_bits_needed.unwrap(),
        "{:?} vs {:?}",
        cb.int_bits_needed,
        cs.int_bits_needed
    );
    assert!(cb.headroom_bits.unwrap() < cs.headroom_bits.unwrap());
    // A bigger object also reaches finer coefficients.
    assert!(cb.min_abs.unwrap() < cs.min_abs.unwrap());
    // The interval adders grow with it.
    assert!(big["bounds"].max_abs.unwrap() > small["bounds"].max_abs.unwrap());
    // With the depth window (the default) the screen cube's depth is fitted to each sphere,
    // and the coefficient word's need no longer depends on its size.
    let (fs, fb) = (
        ranges(&sphere_fit(0.25, 64, true), &a),
        ranges(&sphere_fit(1.3, 64, true), &a),
    );
    let (ns, nb) = (
        fs["coeff"].int_bits_needed.unwrap(),
        fb["coeff"].int_bits_needed.unwrap(),
    );
    assert!((ns - nb).abs() <= 1, "{ns} vs {nb}");
    // Nothing overflowed, so every need is an exact figure within the format.
    for (n, r) in small.iter().chain(&big) {
        assert_eq!(r.counters.overflows, 0, "{n}");
        if let Some(h) = r.headroom_bits {
            assert!(h >= 0, "{n}: {r:?}");
        }
        if let Some(f) = r.frac_bits_used {
            assert!(f <= r.fmt.frac_bits as i32, "{n}: {r:?}");
        }
    }
}

#[test]
fn a_narrower_format_shows_negative_headroom_and_saturations() {
    let s = scene("figure4", 32);
    let base = ArchConfig::baseline();
    let b = ranges(&s, &base);
    let d = &b["depth"];
    // figure4's eye depths reach ~8.2: 4 magnitude bits and the sign.
    assert_eq!(d.int_bits_needed, Some(5), "{d:?}");
    assert_eq!(d.headroom_bits, Some(d.int_bits - 5));
    assert_eq!(d.frac_bits_used, Some(20));
    let mut narrow = base.clone();
    // 4 integer bits (sign included): too few for depths up to ~8.2.
    narrow.datapath.depth = QFormat {
        total_bits: 10,
        frac_bits: 6,
        ..base.datapath.depth
    };
    narrow.validate().unwrap();
    let n = ranges(&s, &narrow);
    let d = &n["depth"];
    eprintln!("depth S10 f6: {d:?}");
    assert!(d.counters.saturations > 0, "{d:?}");
    assert_eq!(d.int_bits, 4);
    assert!(d.int_bits_needed.unwrap() > 4);
    assert!(d.headroom_bits.unwrap() < 0, "{d:?}");
    // Saturated words are clipped to the format's end: the need is a lower bound, one more.
    assert_eq!(d.max_abs, Some(narrow.datapath.depth.max_value()));
    assert!(d.frac_bits_used.unwrap() <= 6);
    // The narrow architecture: its bounds and pert_align words saturate on figure4.
    let nn = ranges(&s, &ArchConfig::narrow());
    for dp in ["bounds", "pert_align"] {
        let r = &nn[dp];
        assert!(r.counters.saturations > 0, "{dp}: {r:?}");
        assert!(r.headroom_bits.unwrap() < 0, "{dp}: {r:?}");
    }
}

#[test]
fn fraction_bits_that_never_change_a_result_show_as_unused() {
    // With the reciprocal's plain 4-bit table and 8-bit entries, the narrow arch's recip
    // words (U16 f8) never set their lowest bits, which the analysis says.
    let s = scene("figure4", 32);
    let n = ranges(&s, &ArchConfig::narrow());
    let r = &n["recip"];
    assert!(r.frac_bits_used.unwrap() < r.fmt.frac_bits as i32, "{r:?}");
    let b = ranges(&s, &ArchConfig::baseline());
    assert_eq!(b["recip"].frac_bits_used, Some(20));
}

#[test]
fn the_cycle_models_merged_ranges_cover_the_functional_models() {
    let s = scene("figure4", 24);
    let mut a = ArchConfig::baseline();
    let f = ranges(&s, &a);
    for pipelines in [1, 4] {
        a.cycle.pipelines = pipelines;
        let mut reg = DatapathRegistry::new();
        let setup = Setup::new(&s, &a, &mut reg).unwrap();
        let c = vv_cycle::run(&setup).unwrap().fixed_point;
        assert_eq!(c.keys().collect::<Vec<_>>(), f.keys().collect::<Vec<_>>());
        for (n, fr) in &f {
            let cr = &c[n];
            let what = format!("{pipelines} pipelines, {n}: cycle {cr:?} vs functional {fr:?}");
            // Every word the functional model produced, some unit produced too (plus the
            // nodes tested ahead): the merged range contains the functional model's.
            assert!(cr.counters.ops >= fr.counters.ops, "{what}");
            assert!(cr.max_abs >= fr.max_abs, "{what}");
            if let (Some(x), Some(y)) = (cr.min_abs, fr.min_abs) {
                assert!(x <= y, "{what}");
            }
            assert!(cr.int_bits_needed >= fr.int_bits_needed, "{what}");
            assert!(cr.frac_bits_used >= fr.frac_bits_used, "{what}");
            // The accumulator's words are the same words in both (same segments, same hits).
            if ["transparency", "opacity", "sigma", "exp_arg"].contains(&n.as_str()) {
                assert_eq!(
                    (cr.max_abs, cr.min_abs, cr.frac_bits_used),
                    (fr.max_abs, fr.min_abs, fr.frac_bits_used),
                    "{what}"
                );
            }
        }
    }
}

#[test]
fn check_with_a_scene_prints_the_analysis_and_writes_nothing() {
    let d = tmpdir("range-check");
    let arch = root().join("configs/arch/baseline.ron");
    let sc = root().join("configs/scenes/figure4.ron");
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_vvsim"));
    c.args([
        "check",
        "--arch",
        arch.to_str().unwrap(),
        "--scene",
        sc.to_str().unwrap(),
    ])
    .current_dir(&d);
    let o = support::output_within(c, support::run_timeout());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("at 64×64 pixels"), "{out}");
    assert!(out.contains("| datapath | format |"), "{out}");
    for dp in ["coeff", "bounds", "depth", "recip", "transparency", "texel"] {
        assert!(out.contains(&format!("\n| {dp} | ")), "{dp}: {out}");
    }
    // pert_align saturates near the root on figure4: flagged.
    let line = out
        .lines()
        .find(|l| l.starts_with("| pert_align |"))
        .unwrap();
    assert!(line.contains("saturated"), "{line}");
    assert!(line.contains("≤ -"), "{line}");
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        0,
        "check wrote a file"
    );
    // A scene given as FILE with --scene is refused with exit 2.
    let o = vvsim(&[
        "check",
        sc.to_str().unwrap(),
        "--scene",
        sc.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn run_reports_the_range_analysis() {
    let d = tmpdir("range-run");
    let o = vvsim(&[
        "run",
        "--no-truth",
        "--out",
        d.to_str().unwrap(),
        "--width",
        "24",
        "--height",
        "24",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap();
    for fp in [&r["fixed_point"], &r["models"]["fixed_point"]] {
        let c = &fp["datapaths"]["coeff"];
        assert!(c["max_abs"].as_f64().unwrap() > 0.0, "{c}");
        assert!(c["min_abs"].as_f64().unwrap() > 0.0, "{c}");
        assert_eq!(c["int_bits"], 16);
        assert!(c["int_bits_needed"].as_i64().unwrap() <= 16, "{c}");
        assert!(c["headroom_bits"].as_i64().unwrap() >= 0, "{c}");
        assert!(c["frac_bits_used"].as_i64().unwrap() <= 16, "{c}");
        assert_eq!(c["fmt"]["total_bits"], 32);
        let p = &fp["datapaths"]["pert_align"];
        assert!(p["headroom_bits"].as_i64().unwrap() < 0, "{p}");
    }
    let md = std::fs::read_to_string(d.join("report.md")).unwrap();
    assert!(md.contains("## Range analysis"), "{md}");
    let line = md
        .lines()
        .find(|l| l.starts_with("| pert_align |"))
        .unwrap();
    assert!(line.contains("saturated"), "{line}");
    let line = md.lines().find(|l| l.starts_with("| coeff |")).unwrap();
    assert!(
        line.contains("S32 f16") && !line.contains("saturated"),
        "{line}"
    );
}
