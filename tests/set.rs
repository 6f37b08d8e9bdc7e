//! End-to-end tests of `--set PATH=VALUE` on `vvsim run`, `render` and `check`: an override
//! reaches every model, shows in the resolved config and the report, and a bad one is exit
//! code 2 with one line naming the option and the path.

mod support;
use serde_json::Value;
use std::path::{Path, PathBuf};
use support::*;

/// `vvsim run --no-truth` on the built-in scene at 32×32 into `dir`, with extra arguments; the
/// report and the resolved config.
fn run(dir: &Path, extra: &[&str]) -> (Value, String) {
    let mut args = vec![
        "run",
        "--no-truth",
        "--width",
        "32",
        "--height",
        "32",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = vvsim(&args);
    assert_eq!(o.status.code(), Some(0), "{extra:?}: {}", stderr(&o));
    let report =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let config = std::fs::read_to_string(dir.join("config.ron")).unwrap();
    (report, config)
}

/// A bad invocation: exit code 2, one line on stderr containing every `wants`, no panic.
fn assert_bad(args: &[&str], wants: &[&str]) -> String {
    let o = vvsim(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    for w in wants {
        assert!(err.contains(w), "{args:?}: wants `{w}` in: {err}");
    }
    err
}

fn arch_file(name: &str) -> PathBuf {
    root().join("configs/arch").join(name)
}

#[test]
fn a_cycle_override_changes_the_cycles_and_shows_in_config_and_report() {
    let d = tmpdir("set-cycle");
    let (base, base_cfg) = run(&d.join("base"), &[]);
    let (two, two_cfg) = run(&d.join("two"), &["--set", "cycle.pipelines=2"]);
    assert_eq!(base["pipelines"], 1);
    assert_eq!(two["pipelines"], 2);
    let (c1, c2) = (
        base["cycles"].as_u64().unwrap(),
        two["cycles"].as_u64().unwrap(),
    );
    assert!(c2 < c1, "two pipelines over 4 tiles: {c2} vs {c1} cycles");
    assert_eq!(two["bit_exact_vs_functional"], true);
    // The resolved configuration shows the overridden value and the option.
    assert!(base_cfg.contains("pipelines: 1,") && !base_cfg.contains("pipelines: 2,"));
    assert!(two_cfg.contains("pipelines: 2,"), "{two_cfg}");
    assert!(two_cfg.contains("\"cycle.pipelines=2\""), "{two_cfg}");
    assert_eq!(base["overrides"], serde_json::json!([]));
    assert_eq!(two["overrides"], serde_json::json!(["cycle.pipelines=2"]));
    let md = std::fs::read_to_string(d.join("two/report.md")).unwrap();
    assert!(md.contains("`--set cycle.pipelines=2`"), "{md}");
    // The images do not move: timing never changes a pixel.
    assert_eq!(
        std::fs::read(d.join("base/image.png")).unwrap(),
        std::fs::read(d.join("two/image.png")).unwrap()
    );
}

#[test]
fn skip_and_algorithm_switches_reach_the_cycle_model() {
    let d = tmpdir("set-switch");
    let (base, _) = run(&d.join("base"), &[]);
    let (off, cfg) = run(
        &d.join("off"),
        &[
            "--set",
            "cycle.skips.texture_bypass=false",
            "--set",
            "cycle.skips.bound_test_culling=false",
            "--set",
            "cycle.skips.setup_culling=false",
        ],
    );
    for k in ["texture_bypass", "bound_test_culling", "setup_culling"] {
        assert_eq!(base["skips"][k]["enabled"], true, "{k}");
        assert_eq!(off["skips"][k]["enabled"], false, "{k}");
        assert!(cfg.contains(&format!("{k}: false")), "{k}: {cfg}");
    }
    assert!(off["cycles"].as_u64() > base["cycles"].as_u64());
    assert_eq!(off["overrides"].as_array().unwrap().len(), 3);
    // The algorithm section is shared by all four models: the golden model moves too.
    let (seg, cfg) = run(
        &d.join("seg"),
        &["--set", "algorithm.uniform_segments=false"],
    );
    assert_eq!(seg["skips"]["uniform_segments"]["enabled"], false);
    assert!(cfg.contains("uniform_segments: false"), "{cfg}");
    assert!(seg["cycles"].as_u64().unwrap() > 2 * base["cycles"].as_u64().unwrap());
    assert_eq!(seg["models"]["float"]["uniform_segments"], 0);
    assert!(
        base["models"]["float"]["uniform_segments"]
            .as_u64()
            .unwrap()
            > 0
    );
    let (et, _) = run(
        &d.join("et"),
        &["--set", "algorithm.early_termination=false"],
    );
    assert_eq!(et["skips"]["early_termination"]["enabled"], false);
    // ... exactly as the flag does.
    let (flag, _) = run(&d.join("flag"), &["--no-early-termination"]);
    assert_eq!(et["cycles"], flag["cycles"]);
    assert_eq!(et["error"], flag["error"]);
}

#[test]
fn a_datapath_override_changes_the_fixed_image() {
    let d = tmpdir("set-datapath");
    let render = |name: &str, extra: &[&str]| {
        let out = d.join(format!("{name}.png"));
        let mut args = vec![
            "render",
            "--model",
            "fixed",
            "--width",
            "16",
            "--height",
            "16",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = vvsim(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let json: Value =
            serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
                .unwrap();
        (std::fs::read(&out).unwrap(), json)
    };
    let (base, base_json) = render("base", &[]);
    let (narrow, json) = render("narrow", &["--set", "datapath.coeff.total_bits=24"]);
    assert_ne!(base, narrow, "24-bit coefficients change pixels");
    assert_eq!(base_json["overrides"], serde_json::json!([]));
    assert_eq!(
        json["overrides"],
        serde_json::json!(["datapath.coeff.total_bits=24"])
    );
    // A whole format as a RON struct, enum variants as bare identifiers.
    let (same, _) = render(
        "same",
        &[
            "--set",
            "datapath.coeff=(total_bits: 24, frac_bits: 16, signed: true, rounding: HalfEven, overflow: Saturate)",
        ],
    );
    assert_eq!(same, narrow);
    let (_, json) = render("trunc", &["--set", "datapath.coeff.rounding=Truncate"]);
    assert_eq!(json["model"], "fixed");
    // The float model takes the algorithm section too.
    let out = d.join("float.png");
    let o = vvsim(&[
        "render",
        "--width",
        "16",
        "--height",
        "16",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "algorithm.uniform_segments=false",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(json["counters"]["uniform_segments"], 0, "{json}");
}

#[test]
fn bad_overrides_exit_2_naming_option_and_path() {
    let d = tmpdir("set-bad");
    let out = d.join("out");
    let out = out.to_str().unwrap();
    let png = d.join("x.png");
    let png = png.to_str().unwrap();
    for (set, wants) in [
        (
            "cycle.foo=1",
            &[
                "--set cycle.foo=1: unknown field `foo` at `cycle` (expected one of: ",
                "pipelines",
                "skips",
            ][..],
        ),
        (
            "nope.x=1",
            &[
                "--set nope.x=1: unknown field `nope` at the top level",
                "datapath",
            ][..],
        ),
        (
            "cycle.pipelines=0",
            &["--set cycle.pipelines=0: field `cycle.pipelines`: must be in 1..=64, got 0"][..],
        ),
        (
            "cycle.pipelines=two",
            &["--set cycle.pipelines=two: field `cycle.pipelines`: "][..],
        ),
        (
            "datapath.coeff.rounding=Sideways",
            &[
                "--set datapath.coeff.rounding=Sideways: field `datapath.coeff.rounding`",
                "HalfEven",
            ][..],
        ),
        (
            "algorithm.epsilon=2",
            &["--set algorithm.epsilon=2: field `algorithm.epsilon`: "][..],
        ),
        (
            "datapath.coeff.total_bits=0",
            &["--set datapath.coeff.total_bits=0: field `datapath.coeff.total_bits`"][..],
        ),
        (
            "cycle.skips.texture_bypass",
            &["--set cycle.skips.texture_bypass: expected PATH=VALUE"][..],
        ),
    ] {
        assert_bad(
            &[
                "check",
                "--arch",
                arch_file("baseline.ron").to_str().unwrap(),
                "--set",
                set,
            ],
            wants,
        );
        assert_bad(
            &[
                "run",
                "--no-truth",
                "--width",
                "16",
                "--height",
                "16",
                "--out",
                out,
                "--set",
                set,
            ],
            wants,
        );
        assert_bad(
            &[
                "render", "--model", "fixed", "--width", "16", "--height", "16", "--out", png,
                "--set", set,
            ],
            wants,
        );
    }
    assert!(
        !Path::new(out).join("report.json").exists(),
        "nothing written"
    );
    assert!(!Path::new(png).exists(), "nothing written");
    // One bad option among good ones is named alone.
    assert_bad(
        &[
            "check",
            "--arch",
            arch_file("baseline.ron").to_str().unwrap(),
            "--set",
            "cycle.pipelines=2",
            "--set",
            "cycle.pipelines=99",
        ],
        &["error: --set cycle.pipelines=99: field `cycle.pipelines`"],
    );
    // --set is for architecture files.
    let sphere = root().join("configs/scenes/sphere.ron");
    assert_bad(
        &[
            "check",
            sphere.to_str().unwrap(),
            "--set",
            "cycle.pipelines=2",
        ],
        &["--set cycle.pipelines=2", "sphere.ron", "architecture"],
    );
}

#[test]
fn check_validates_the_overridden_arch_and_leaves_the_file_alone() {
    let d = tmpdir("set-check");
    let f = d.join("arch.ron");
    std::fs::copy(arch_file("baseline.ron"), &f).unwrap();
    let before = std::fs::read(&f).unwrap();
    let file = f.to_str().unwrap();
    let o = vvsim(&["check", "--arch", file, "--set", "cycle.pipelines=2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("ok"));
    // Detected as an arch file without --arch as well.
    let o = vvsim(&["check", file, "--set", "algorithm.early_termination=false"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // Only valid together: the validation sees the result of every option.
    let o = vvsim(&[
        "check",
        "--arch",
        file,
        "--set",
        "datapath.transparency.frac_bits=6",
        "--set",
        "algorithm.epsilon=0.02",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_bad(
        &[
            "check",
            "--arch",
            file,
            "--set",
            "datapath.transparency.frac_bits=6",
        ],
        &["field `algorithm.epsilon`", "not representable"],
    );
    let o = vvsim(&[
        "run",
        "--no-truth",
        "--width",
        "16",
        "--height",
        "16",
        "--arch",
        file,
        "--out",
        d.join("out").to_str().unwrap(),
        "--set",
        "cycle.pipelines=2",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/report.json")).unwrap()).unwrap();
    assert_eq!(r["pipelines"], 2);
    assert_eq!(
        std::fs::read(&f).unwrap(),
        before,
        "the arch file is untouched"
    );
}
