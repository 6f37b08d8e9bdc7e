//! The simulator's speed tools: `vvsim run` gives the same results with its models run
//! concurrently as one after another, and `vvsim bench` writes its figures as JSON and
//! flags an injected regression with `--compare` (docs/PERFORMANCE.md).

mod support;
use support::*;

fn scene_path(name: &str) -> String {
    root()
        .join("configs/scenes")
        .join(name)
        .display()
        .to_string()
}

fn report(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

/// Every model's figures and every image are identical whether the models run at the same
/// time or one after another; only `host` differs, and it says which way it ran.
#[test]
fn concurrent_run_equals_sequential() {
    let d = tmpdir("speed-run");
    for scene in ["figure4.ron", "freeform.ron"] {
        let (seq, con) = (d.join("seq"), d.join("con"));
        let common = [
            "run",
            "--scene",
            &scene_path(scene),
            "--width",
            "40",
            "--height",
            "32",
        ];
        let run = |out: &std::path::Path, extra: &[&str]| {
            let mut a: Vec<&str> = common.to_vec();
            let o = out.display().to_string();
            a.extend(["--out", &o]);
            a.extend(extra);
            let r = vvsim(&a);
            assert!(r.status.success(), "{scene}: {}", stderr(&r));
        };
        run(&seq, &["--sequential"]);
        run(&con, &[]);
        let (mut a, mut b) = (report(&seq), report(&con));
        assert_eq!(a["host"]["concurrent"], false);
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert_eq!(b["host"]["concurrent"], cores > 1);
        for h in ["cycle_s", "fixed_s", "float_s"] {
            assert!(a["host"][h].as_f64().unwrap() > 0.0, "{h}");
        }
        a.as_object_mut().unwrap().remove("host");
        b.as_object_mut().unwrap().remove("host");
        assert_eq!(a, b, "{scene}: report.json differs beyond host");
        assert!(a["models"]["truth"].is_object(), "the truth ran");
        for f in [
            "image.png",
            "fixed.png",
            "float.png",
            "truth.png",
            "error.png",
            "cost.png",
            "config.ron",
        ] {
            assert_eq!(
                std::fs::read(seq.join(f)).unwrap(),
                std::fs::read(con.join(f)).unwrap(),
                "{scene}: {f}"
            );
        }
    }
}

/// `vvsim bench` on one tiny scene: the JSON has every figure per model, its deterministic
/// counts, and `--compare` against a file whose bit-true time was 10× smaller flags that
/// figure as a regression (and not a time that got better).
#[test]
fn bench_writes_json_and_flags_an_injected_regression() {
    let d = tmpdir("speed-bench");
    let json = d.join("bench.json");
    let j = json.display().to_string();
    let sphere = scene_path("sphere.ron");
    let args = [
        "bench",
        "--scene",
        &sphere,
        "--size",
        "16",
        "--repeats",
        "3",
    ];
    let mut a = args.to_vec();
    a.extend(["--json", &j]);
    let o = vvsim(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["size"], 16);
    assert_eq!(v["repeats"], 3);
    assert!(v["machine"].as_str().unwrap().contains("CPU"));
    let s = &v["scenes"][0];
    assert_eq!(
        (s["width"].clone(), s["height"].clone()),
        (16.into(), 16.into())
    );
    assert!(s["cycles"].as_u64().unwrap() > 0);
    assert!(s["unit_ticks"].as_u64().unwrap() >= s["cycles"].as_u64().unwrap());
    let fig = |k: &str| s["figures"][k]["median"].as_f64().unwrap();
    for k in [
        "float_s",
        "fixed_s",
        "cycle_s",
        "cycles_per_s",
        "unit_ticks_per_s",
        "fixed_over_float",
        "cycle_over_fixed",
    ] {
        assert!(fig(k) > 0.0, "{k}");
        assert!(s["figures"][k]["spread"].as_f64().unwrap() >= 0.0, "{k}");
    }
    // Allocations are counted, setup included: some, but far below one per node or per
    // cycle (the hot loops allocate nothing: tests/alloc.rs).
    for k in ["fixed_allocs_per_node", "cycle_allocs_per_cycle"] {
        assert!(fig(k) > 0.0 && fig(k) < 0.5, "{k}: {}", fig(k));
        assert_eq!(s["figures"][k]["spread"], 0.0, "{k}");
    }
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(
        rel(
            fig("cycles_per_s"),
            s["cycles"].as_f64().unwrap() / fig("cycle_s")
        ) < 0.5
    );
    // Inject: the old bit-true time 10× smaller (now looks 10× slower), the old cycle time
    // 10× larger (now looks faster), both with no spread.
    let mut old = v.clone();
    let f = &mut old["scenes"][0]["figures"];
    f["fixed_s"] = serde_json::json!({"median": fig("fixed_s") / 10.0, "spread": 0.0});
    f["cycle_s"] = serde_json::json!({"median": fig("cycle_s") * 10.0, "spread": 0.0});
    let oldp = d.join("old.json");
    std::fs::write(&oldp, serde_json::to_string(&old).unwrap()).unwrap();
    let op = oldp.display().to_string();
    let mut a = args.to_vec();
    a.extend(["--compare", &op]);
    let o = vvsim(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let line = |k: &str| {
        out.lines()
            .find(|l| l.split_whitespace().nth(1) == Some(k))
            .unwrap_or_else(|| panic!("no {k} line in {out}"))
            .to_string()
    };
    assert!(line("fixed_s").contains("REGRESSION"), "{out}");
    assert!(!line("cycle_s").contains("REGRESSION"), "{out}");
    // A broken old file is bad input, located, before anything runs.
    std::fs::write(&oldp, "{\"version\": 1,\n \"size\": }").unwrap();
    let o = vvsim(&a);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("old.json:2:"), "{}", stderr(&o));
}
