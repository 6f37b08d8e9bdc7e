//! The bit-true functional model end to end: fixed point against the float golden model on
//! the shipped scenes, word-length trends, and the CLI's handling of arch files.

mod support;
use support::*;

use vv_pipeline::ArchConfig;
use vv_scene::{Frame, Scene};

/// Mean squared error in linear units (finer than 8-bit PSNR, for trends).
fn mse(a: &Frame, b: &Frame) -> f64 {
    let n = a.rgb.len() as f64 * 3.0;
    a.rgb
        .iter()
        .zip(&b.rgb)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).powi(2)))
        .sum::<f64>()
        / n
}

fn fixed(s: &Scene, arch: &ArchConfig) -> vv_pipeline::Render {
    vv_pipeline::render(s, arch).unwrap()
}

/// Fixed (baseline) vs float at 40×40 on every shipped scene: the floor on PSNR and the
/// ceiling on the largest channel difference, set just below / at today's measured values
/// (measured in the comment) so that a datapath change that costs accuracy fails here, not
/// only a change that costs 25 dB. Raise a floor when the datapath improves; lower one only
/// with the reason in the commit message.
const BASELINE_40: [(&str, f64, u8); 8] = [
    // (scene, min PSNR dB, max level difference)   measured after issue 9 (nominal final
    // decision, depth window, fixed-point texture/medium/shader, colour 20/18): PSNR, max
    ("sphere", 84.5, 1),             // 84.94 dB, 1
    ("quadrics", 80.0, 1),           // identical to the float image at 40×40 (max 0)
    ("freeform", 49.3, 1),           // 49.76 dB, 1
    ("cloud", 53.8, 1),              // 54.28 dB, 1
    ("figure4", 69.7, 1),            // 70.17 dB, 1
    ("figure4-untextured", 72.4, 1), // 72.90 dB, 1
    ("fog", 71.7, 1),                // 72.16 dB, 1
    ("offscreen", 53.6, 1),          // 54.10 dB, 1
];

#[test]
fn baseline_is_visually_lossless_and_narrow_is_not() {
    let (base, narrow) = (ArchConfig::baseline(), ArchConfig::narrow());
    let mut worse = 0;
    assert_eq!(
        BASELINE_40.map(|t| t.0),
        SCENES,
        "one floor per shipped scene"
    );
    for (name, min_psnr, max_levels) in BASELINE_40 {
        let s = scene(name, 40);
        let g = vv_ref::render(&s, &base.algorithm);
        let b = fixed(&s, &base);
        let n = fixed(&s, &narrow);
        let (pb, pn) = (psnr(&g.image, &b.image), psnr(&g.image, &n.image));
        let mb = max_level_diff(&g.image, &b.image);
        eprintln!("{name}: baseline {pb:.2} dB max {mb}, narrow {pn:.2} dB");
        assert!(pb >= 40.0, "{name}: baseline PSNR {pb:.2} dB < 40 dB");
        assert!(
            pb >= min_psnr,
            "{name}: baseline PSNR {pb:.2} dB < {min_psnr} dB (today's floor)"
        );
        assert!(
            mb <= max_levels,
            "{name}: baseline max difference {mb} > {max_levels} levels (today's ceiling)"
        );
        let (eb, en) = (mse(&g.image, &b.image), mse(&g.image, &n.image));
        assert!(en > eb, "{name}: narrow MSE {en:e} <= baseline {eb:e}");
        if pn < pb - 6.0 {
            worse += 1;
        }
        // Same traversal: the baseline does the golden model's work within a few percent
        // (the golden model has no setup unit, so compare without its view-volume culling).
        let mut unculled = base.clone();
        unculled.cycle.skips.setup_culling = false;
        let bu = fixed(&s, &unculled);
        assert!(
            bu.image == b.image,
            "{name}: setup culling changed the baseline image"
        );
        let (tg, tb) = (g.counters.tests as f64, bu.counters.tests as f64);
        assert!(
            (tb - tg).abs() <= 0.05 * tg + 50.0,
            "{name}: tests {tb} vs {tg}"
        );
    }
    assert!(worse >= 5, "narrow must be clearly worse on most scenes");
}

#[test]
fn wider_opacity_datapath_lowers_the_error() {
    let s = scene("figure4", 32);
    let mut arch = ArchConfig::baseline();
    let g = vv_ref::render(&s, &arch.algorithm);
    let mut errs = Vec::new();
    for frac in [8i8, 10, 12, 16] {
        for f in [&mut arch.datapath.transparency, &mut arch.datapath.opacity] {
            f.frac_bits = frac;
            f.total_bits = frac as u8 + 1;
        }
        arch.validate().unwrap();
        errs.push(mse(&g.image, &fixed(&s, &arch).image));
    }
    eprintln!("opacity widths 8/10/12/16: {errs:?}");
    for w in errs.windows(2) {
        assert!(w[1] < w[0], "{errs:?}");
    }
}

#[test]
fn wider_coefficient_datapath_lowers_the_error() {
    let s = scene("figure4", 32);
    let mut arch = ArchConfig::baseline();
    let g = vv_ref::render(&s, &arch.algorithm);
    let mut errs = Vec::new();
    for bits in [14u8, 16, 18, 20, 24, 28] {
        arch.datapath.coeff.total_bits = bits;
        arch.datapath.coeff.frac_bits = (bits / 2) as i8;
        arch.validate().unwrap();
        let r = fixed(&s, &arch);
        errs.push(mse(&g.image, &r.image));
    }
    eprintln!("coefficient widths 14/16/18/20/24/28: {errs:?}");
    for w in errs.windows(2) {
        assert!(w[1] < w[0], "{errs:?}");
    }
}

#[test]
fn fixed_model_is_deterministic_and_counts_datapaths() {
    let s = scene("figure4", 24);
    let a = fixed(&s, &ArchConfig::baseline());
    let b = fixed(&s, &ArchConfig::baseline());
    assert_eq!(a.image, b.image);
    assert_eq!(a.counters, b.counters);
    for dp in [
        "coeff",
        "bounds",
        "depth",
        "transparency",
        "colour",
        "texel",
    ] {
        assert!(a.fixed_point[dp].counters.ops > 0, "{dp} unused");
    }
    // Only the alignment of loose perturbation bounds near the root may saturate (upwards,
    // which keeps the test conservative); every other datapath holds its values.
    for (name, r) in &a.fixed_point {
        if name != "pert_align" {
            assert_eq!(r.counters.overflows, 0, "{name}: {r:?}");
        }
    }
}

/// Writes a variant of baseline.ron with one edit and checks `vvsim check` locates it.
/// `at` is text of the line the error must point at (the edit itself when empty).
fn assert_bad_arch(tag: &str, from: &str, to: &str, field: &str, at: &str) {
    let src = std::fs::read_to_string(root().join("configs/arch/baseline.ron")).unwrap();
    assert!(src.contains(from), "{from}");
    let bad = src.replacen(from, to, 1);
    let line = bad
        .lines()
        .position(|l| l.contains(if at.is_empty() { to.trim() } else { at }))
        .unwrap()
        + 1;
    let d = tmpdir(tag);
    let p = d.join("arch.ron");
    std::fs::write(&p, &bad).unwrap();
    let ps = p.display().to_string();
    for args in [
        vec!["check", "--arch", ps.as_str()],
        vec!["check", ps.as_str()],
    ] {
        let o = vvsim(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{tag}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        assert!(
            err.contains(&format!("{ps}:{line}:")),
            "{tag}: wants line {line}: {err}"
        );
        assert!(err.contains(field), "{tag}: wants {field}: {err}");
    }
    // render with the bad arch fails the same way, writing nothing.
    let out = d.join("x.png");
    let o = vvsim(&[
        "render",
        "--model",
        "fixed",
        "--arch",
        &ps,
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(field));
    assert!(!out.exists());
}

#[test]
fn bad_arch_files_are_located() {
    assert_bad_arch(
        "unknown",
        "        renormalise: true,",
        "        renormalize: true,",
        "renormalize",
        "",
    );
    assert_bad_arch(
        "zero",
        "coeff: (total_bits: 32,",
        "coeff: (total_bits: 0,",
        "datapath.coeff.total_bits",
        "",
    );
    assert_bad_arch(
        "noint",
        "coeff: (total_bits: 32, frac_bits: 16,",
        "coeff: (total_bits: 32, frac_bits: 31,",
        "datapath.coeff.frac_bits",
        "",
    );
    assert_bad_arch(
        "eps",
        "transparency: (total_bits: 15, frac_bits: 14,",
        "transparency: (total_bits: 7, frac_bits: 6,",
        "algorithm.epsilon",
        "epsilon:",
    );
    assert_bad_arch(
        "one",
        "opacity: (total_bits: 15, frac_bits: 14,",
        "opacity: (total_bits: 14, frac_bits: 14,",
        "datapath.opacity",
        "",
    );
}

#[test]
fn command_line_overrides_are_validated_against_the_arch() {
    let d = tmpdir("override");
    let out = d.join("x.png");
    let o = vvsim(&[
        "render",
        "--model",
        "fixed",
        "--epsilon",
        "1e-9",
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("algorithm.epsilon"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn shipped_arch_files_validate() {
    for a in ["baseline.ron", "narrow.ron"] {
        let p = root().join("configs/arch").join(a);
        let o = vvsim(&["check", p.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "{a}: {}", stderr(&o));
    }
}

#[test]
fn render_fixed_and_run_write_reports() {
    let d = tmpdir("run");
    let out = d.join("fixed.png");
    let sphere = root().join("configs/scenes/sphere.ron");
    let o = vvsim(&[
        "render",
        "--scene",
        sphere.to_str().unwrap(),
        "--model",
        "fixed",
        "--width",
        "24",
        "--height",
        "16",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (24, 16));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(json["model"], "fixed");
    assert!(json["counters"]["hits"].as_u64().unwrap() > 0);
    assert!(
        json["fixed_point"]["datapaths"]["coeff"]["counters"]["ops"]
            .as_u64()
            .unwrap()
            > 0
    );

    let narrow = root().join("configs/arch/narrow.ron");
    let rd = d.join("run");
    let args = [
        "run",
        "--no-truth",
        "--arch",
        narrow.to_str().unwrap(),
        "--out",
        rd.to_str().unwrap(),
        "--width",
        "24",
        "--height",
        "24",
    ];
    // The narrow word overflows on Figure 4: refused up front, naming the datapath and the
    // bits it lacks, and nothing is written ...
    let o = vvsim(&args);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("refused: datapath `bounds` overflows") && e.contains("--allow-overflow"),
        "{e}"
    );
    assert!(!rd.join("report.json").exists());
    // ... unless the user asks to see the overflowed image.
    let o = vvsim(&[&args[..], &["--allow-overflow"]].concat());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in [
        "float.png",
        "fixed.png",
        "error.png",
        "config.ron",
        "report.json",
    ] {
        assert!(rd.join(f).exists(), "{f} missing");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("report.json")).unwrap()).unwrap();
    let p = r["error"]["fixed_vs_float"]["psnr_db"].as_f64().unwrap();
    assert!(p < 40.0, "narrow must be lossy: {p}");
    assert!(r["fixed_point"]["datapaths"]["transparency"].is_object());
    assert!(r["arch"].as_str().unwrap().contains("narrow.ron"));

    // compare --heatmap: identical images give an all-black map, different ones do not.
    let f = rd.join("float.png");
    let x = rd.join("fixed.png");
    let hm = d.join("hm.png");
    let o = vvsim(&[
        "compare",
        f.to_str().unwrap(),
        f.to_str().unwrap(),
        "--heatmap",
        hm.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let black = image::open(&hm).unwrap().to_rgb8();
    assert!(black.pixels().all(|p| p.0 == [0, 0, 0]));
    let o = vvsim(&[
        "compare",
        f.to_str().unwrap(),
        x.to_str().unwrap(),
        "--heatmap",
        hm.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let map = image::open(&hm).unwrap().to_rgb8();
    assert!(map.pixels().any(|p| p.0 != [0, 0, 0]));
    assert_eq!(map.dimensions(), (24, 24));
}

/// A spherically-parameterised texture (tests/data/spherical.ron, 32×32; no shipped scene
/// uses one): the polar converter's coordinates render fixed vs float above a floor just
/// under the measured value, the converter's words are exercised without overflow, and fewer
/// CORDIC iterations cost accuracy.
#[test]
fn spherical_texture_fixed_vs_float() {
    let path = root().join("tests/data/spherical.ron");
    let s = Scene::load(&path).unwrap();
    let base = ArchConfig::baseline();
    let g = vv_ref::render(&s, &base.algorithm);
    let b = fixed(&s, &base);
    let (p, m) = (psnr(&g.image, &b.image), max_level_diff(&g.image, &b.image));
    eprintln!("spherical: baseline {p:.2} dB max {m}");
    assert!(
        p >= SPHERICAL_FLOOR.0,
        "spherical: {p:.2} dB < {}",
        SPHERICAL_FLOOR.0
    );
    assert!(
        m <= SPHERICAL_FLOOR.1,
        "spherical: max {m} > {}",
        SPHERICAL_FLOOR.1
    );
    for name in ["sph_vec", "sph_angle"] {
        let r = &b.fixed_point[name];
        assert!(r.max_abs.unwrap() > 0.0, "{name} unused: {r:?}");
        assert_eq!(r.counters.overflows, 0, "{name}: {r:?}");
    }
    let mut few = base.clone();
    few.datapath.sph_cordic.iterations = 6;
    let f = fixed(&s, &few);
    assert!(
        mse(&g.image, &f.image) > mse(&g.image, &b.image),
        "6 CORDIC iterations are not worse than {}",
        base.datapath.sph_cordic.iterations
    );
}

/// (min PSNR dB, max level difference) of `spherical_texture_fixed_vs_float`; measured: see
/// docs/FIXED_POINT.md, "Spherical parameterisation".
const SPHERICAL_FLOOR: (f64, u8) = (54.2, 1);
