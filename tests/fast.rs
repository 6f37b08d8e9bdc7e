//! The fast modes of `vvsim run` (`--estimate bound`, `--sample FRACTION [--seed N]`) end to
//! end: what they write, that they say they are estimates, that they refuse what they cannot
//! do (exit 2), and the validation of `docs/PERFORMANCE.md`, "Fast modes": over every shipped
//! scene × architecture and several seeds the sampled interval holds the true cycles in at
//! least 95 % of the cases, and the bound is a lower bound.

mod support;
use serde_json::Value;
use std::path::Path;
use support::*;

fn shipped(dir: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .map(|p| p.display().to_string())
        .collect();
    v.sort();
    v
}

fn figure4() -> String {
    root()
        .join("configs/scenes/figure4.ron")
        .display()
        .to_string()
}

fn run(out: &Path, extra: &[&str]) -> std::process::Output {
    run_sized(out, "64", extra)
}

fn run_sized(out: &Path, size: &str, extra: &[&str]) -> std::process::Output {
    let scene = figure4();
    let out = out.display().to_string();
    let mut args = vec![
        "run",
        "--scene",
        &scene,
        "--width",
        size,
        "--height",
        size,
        "--no-truth",
        "--quiet",
        "--out",
        &out,
    ];
    args.extend_from_slice(extra);
    vvsim(&args)
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn bound_and_sample_say_they_are_estimates_and_bracket_the_truth() {
    let d = tmpdir("fast-modes");
    let o = run(&d.join("full"), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let full = json(&d.join("full/report.json"));
    let truth = f(&full["cycles"]);

    let o = run(&d.join("bound"), &["--estimate", "bound"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let b = json(&d.join("bound/report.json"));
    assert_eq!(b["mode"], "estimate-bound");
    assert_eq!(b["estimated"], true);
    let est = f(&b["cycles"]["estimate"]);
    assert_eq!(
        f(&b["cycles"]["low"]),
        est,
        "the bound is its own lower end"
    );
    assert!(b["cycles"]["high"].is_null());
    assert!(est > 0.0 && est <= truth, "a lower bound: {est} vs {truth}");
    assert!(b["units"]["p0.evaluator"]["busy"]["estimate"]
        .as_f64()
        .is_some());
    let md = std::fs::read_to_string(d.join("bound/report.md")).unwrap();
    assert!(
        md.contains("estimate: estimate-bound") && md.contains("estimates, not a cycle-model run")
    );
    assert!(d.join("bound/fixed.png").exists());
    assert!(
        !d.join("bound/image.png").exists(),
        "no cycle image in a fast mode"
    );

    let o = run(&d.join("s1"), &["--sample", "0.5", "--seed", "7"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = json(&d.join("s1/report.json"));
    assert_eq!(s["mode"], "sample");
    assert_eq!(s["estimated"], true);
    let c = &s["cycles"];
    let (e, lo, hi) = (f(&c["estimate"]), f(&c["low"]), f(&c["high"]));
    assert!(lo <= e && e <= hi && lo < hi, "{c}");
    assert_eq!(s["sample"]["tiles"], 16);
    assert_eq!(s["sample"]["tiles_sampled"], 8);
    assert_eq!(s["sample"]["census"], false);
    assert_eq!(s["sample"]["strata"], 4, "8 tiles: 4 strata of two");
    assert_eq!(
        s["sample"]["runs"], 10,
        "the empty run, 8 tiles alone and the 8 together"
    );
    assert_eq!(s["sample"]["tile_cycles"].as_array().unwrap().len(), 8);
    assert!(f(&s["sample"]["degrees_of_freedom"]) >= 1.0);
    for (name, u) in s["units"].as_object().unwrap() {
        let b = &u["busy"];
        if name == "memory" {
            // Texel fills and frame-buffer tiles depend on state the tiles share: no interval.
            assert!(b["low"].is_null() && b["high"].is_null(), "{name}: {u}");
            assert!(u["no_interval"].as_str().unwrap().contains("tile"), "{u}");
            continue;
        }
        assert!(u.get("no_interval").is_none(), "{name}: {u}");
        assert!(
            f(&b["low"]) <= f(&b["estimate"]) && f(&b["estimate"]) <= f(&b["high"]),
            "{name}: {b}"
        );
    }
    let md = std::fs::read_to_string(d.join("s1/report.md")).unwrap();
    assert!(md.contains("memory: no interval: "), "{md}");
    assert!(
        md.contains("low (95 %)") && md.contains("estimate: sample"),
        "{md}"
    );

    // The seed picks the tiles, deterministically.
    let o = run(&d.join("s2"), &["--sample", "0.5", "--seed", "7"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s2 = json(&d.join("s2/report.json"));
    assert_eq!(s2["cycles"], s["cycles"]);
    assert_eq!(s2["sample"]["sampled_tiles"], s["sample"]["sampled_tiles"]);
    let o = run(&d.join("s3"), &["--sample", "0.5", "--seed", "8"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s3 = json(&d.join("s3/report.json"));
    assert_ne!(s3["sample"]["sampled_tiles"], s["sample"]["sampled_tiles"]);

    // A fraction that takes every tile is a census: the cycle model's own figure.
    let o = run(&d.join("all"), &["--sample", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let a = json(&d.join("all/report.json"));
    assert_eq!(a["sample"]["census"], true);
    assert_eq!(f(&a["cycles"]["estimate"]), truth);
    assert_eq!(f(&a["cycles"]["low"]), truth);
    assert_eq!(
        f(&a["units"]["p0.evaluator"]["busy"]["estimate"]),
        f(&full["units"]["p0.evaluator"]["busy"])
    );
}

/// A pipeline that owns more tiles than its accumulator's tile buffer holds evicts and reads
/// tiles back in the frame, never in a tile's own run: its accumulator gets no interval; with
/// a buffer that holds every tile it does.
#[test]
fn an_accumulator_that_evicts_tiles_gets_no_interval() {
    let d = tmpdir("fast-evicts");
    let accumulator = |out: &str, extra: &[&str]| {
        let mut a = vec!["--sample", "0.3", "--seed", "1"];
        a.extend_from_slice(extra);
        let o = run_sized(&d.join(out), "80", &a);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        json(&d.join(out).join("report.json"))["units"]["p0.accumulator"].clone()
    };
    // 80² in 16-pixel tiles: 25 tiles, a 16-tile buffer.
    let u = accumulator("small", &[]);
    assert!(
        u["busy"]["low"].is_null() && u["busy"]["high"].is_null(),
        "{u}"
    );
    assert!(
        u["no_interval"].as_str().unwrap().contains("tile buffer"),
        "{u}"
    );
    let u = accumulator(
        "big",
        &["--set", "cycle.units.accumulator.tile_buffer_tiles=25"],
    );
    assert!(u.get("no_interval").is_none(), "{u}");
    assert!(f(&u["busy"]["low"]) <= f(&u["busy"]["high"]), "{u}");
}

#[test]
fn bad_fast_mode_flags_exit_2_with_one_line() {
    let d = tmpdir("fast-flags");
    let vcd = d.join("x.vcd").display().to_string();
    let trace = d.join("x.json").display().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--sample", "0"], "(0, 1]"),
        (vec!["--sample", "1.5"], "(0, 1]"),
        (vec!["--sample", "-0.1"], "(0, 1]"),
        (vec!["--sample", "NaN"], "(0, 1]"),
        (vec!["--sample", "half"], "not a number"),
        (vec!["--sample", "0.5", "--estimate", "bound"], "--estimate"),
        (vec!["--estimate", "exact"], "exact"),
        (vec!["--seed", "3"], "--sample"),
        (
            vec!["--sample", "0.5", "--vcd", &vcd],
            "--vcd needs the full cycle model",
        ),
        (
            vec!["--estimate", "bound", "--perfetto", &trace],
            "--perfetto needs the full cycle model",
        ),
        (
            vec!["--sample", "0.5", "--sample-every", "10"],
            "--sample-every",
        ),
        (
            vec!["--sample", "0.5", "--set", "cycle.mapping=Dynamic"],
            "static tile mapping",
        ),
    ];
    for (i, (extra, want)) in cases.iter().enumerate() {
        let out = d.join(format!("o{i}"));
        let o = run(&out, extra);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        // One line (clap's own errors add its "For more information" hint).
        let lines: Vec<&str> = err
            .trim_end()
            .lines()
            .filter(|l| !l.starts_with("For more information"))
            .collect();
        assert_eq!(lines.len(), 1, "{extra:?}: one line: {err}");
        assert!(lines[0].contains(want), "{extra:?}: wants `{want}`: {err}");
        assert!(
            !out.join("report.json").exists(),
            "{extra:?}: nothing written"
        );
    }
}

/// The validation of docs/PERFORMANCE.md, "Fast modes": every shipped scene × architecture
/// at 64² (16 tiles), fractions 0.05 (six tiles, the fewest) and 0.5 (eight), seed 1 (one
/// `vvsim accuracy` per scene × architecture, each well under the run time limit). The
/// measured share of frame intervals holding the true cycles is 98.8 % on this seed (98.75 %
/// over seeds 1..=5), the units' busy intervals 99.1 %: both held to the 95 % they claim.
#[test]
fn sampled_intervals_hold_the_true_cycles_on_every_shipped_point() {
    let d = tmpdir("fast-accuracy");
    let scenes = shipped("configs/scenes");
    let archs = shipped("configs/arch");
    let mut trials: Vec<Value> = Vec::new();
    let mut resampled: Vec<Value> = Vec::new();
    for (i, arch) in archs.iter().enumerate() {
        for (j, scene) in scenes.iter().enumerate() {
            let out = d.join(format!("acc{i}-{j}")).display().to_string();
            let o = vvsim(&[
                "accuracy",
                "--arch",
                arch,
                "--scene",
                scene,
                "--size",
                "64",
                "--seeds",
                "1",
                "--fractions",
                "0.05,0.5",
                "--resample",
                "40",
                "--out",
                &out,
            ]);
            assert_eq!(o.status.code(), Some(0), "{arch} {scene}: {}", stderr(&o));
            let r = json(&Path::new(&out).join("accuracy.json"));
            trials.extend(r["trials"].as_array().unwrap().iter().cloned());
            resampled.extend(r["resampled"].as_array().unwrap().iter().cloned());
            assert!(Path::new(&out).join("accuracy.md").exists());
            let svg = std::fs::read_to_string(Path::new(&out).join("accuracy.svg")).unwrap();
            assert!(
                svg.contains("sample 0.5") && svg.contains("bound"),
                "labelled points"
            );
        }
    }
    assert_eq!(trials.len(), scenes.len() * archs.len() * (2 + 2));
    let sampled: Vec<&Value> = trials.iter().filter(|t| t["mode"] == "sample").collect();
    let held = sampled.iter().filter(|t| t["covered"] == true).count();
    let share = held as f64 / sampled.len() as f64;
    assert!(
        share >= 0.95,
        "the 95 % interval held the true cycles in {held} of {} trials",
        sampled.len()
    );
    let (uc, ut) = sampled
        .iter()
        .filter_map(|t| t["units_covered"].as_array())
        .fold((0, 0), |a, v| {
            (a.0 + v[0].as_u64().unwrap(), a.1 + v[1].as_u64().unwrap())
        });
    assert!(
        ut > 0 && uc as f64 >= 0.95 * ut as f64,
        "units' intervals held {uc} of {ut}"
    );
    // The same estimator on 40 draws per fraction of every one-pipeline point, from every
    // tile's own run (wide, four pipelines, is not resampled): 98.1 % and 98.4 % at 300
    // draws (docs/PERFORMANCE.md, "Fast modes").
    let one_pipe = scenes.len() * archs.iter().filter(|a| !a.ends_with("wide.ron")).count();
    assert_eq!(
        resampled.len(),
        one_pipe * 2,
        "every one-pipeline point, both fractions"
    );
    let sum = |k: &str| -> u64 { resampled.iter().map(|r| r[k].as_u64().unwrap()).sum() };
    let (covered, draws) = (sum("covered"), sum("designs"));
    assert_eq!(draws, one_pipe as u64 * 2 * 40, "no census among them");
    assert!(
        covered as f64 >= 0.95 * draws as f64,
        "resampled: the interval held the true cycles in {covered} of {draws} draws"
    );
    let (uc, ut) = resampled
        .iter()
        .map(|r| &r["units_covered"])
        .fold((0, 0), |a, v| {
            (a.0 + v[0].as_u64().unwrap(), a.1 + v[1].as_u64().unwrap())
        });
    assert!(
        ut > 0 && uc as f64 >= 0.95 * ut as f64,
        "resampled: units' intervals held {uc} of {ut}"
    );
    for t in trials.iter().filter(|t| t["mode"] == "bound") {
        assert!(
            f(&t["cycles"]["estimate"]) <= f(&t["true_cycles"]),
            "the bound is a lower bound: {t}"
        );
    }
    for t in trials.iter().filter(|t| t["mode"] == "full") {
        assert_eq!(f(&t["error"]), 0.0);
    }
}

/// The per-tile split of the bit-true model (the sample's strata and auxiliary work) is the
/// same traversal: the same image and totals, and the tiles hold all but the top of the tree.
#[test]
fn the_per_tile_split_is_the_same_traversal() {
    for name in ["figure4", "cloud", "quadrics"] {
        let s = scene(name, 48);
        let arch = vv_pipeline::ArchConfig::baseline();
        let r = vv_pipeline::render(&s, &arch).unwrap();
        let (t, per) = vv_pipeline::render_per_tile(&s, &arch).unwrap();
        assert!(t.image == r.image, "{name}: the same image");
        assert_eq!(t.counters, r.counters, "{name}: the same totals");
        assert_eq!(per.len(), 9, "48² in tiles of 16");
        let (tiles, all) = (
            per.iter().map(|c| c.nodes_visited).sum::<u64>(),
            r.counters.nodes_visited,
        );
        assert!(
            tiles < all && tiles > all * 9 / 10,
            "{name}: {tiles} of {all}"
        );
        assert!(per.iter().filter(|c| c.nodes_visited > 0).count() > 1);
    }
}
