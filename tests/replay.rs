//! Captured traces and `vvsim replay`, as a user runs them: the shipped traces under
//! `traces/` match a live capture (regenerate them with
//! `VVSIM_BLESS=1 cargo test -p vvsim --test replay`), capturing changes no cycle and no
//! pixel, replaying a trace with the capturing architecture gives the run's image bit for bit
//! and its downstream statistics, another downstream architecture its own cycles, and a
//! damaged trace is exit 2 with one line saying what is wrong.

mod support;
use support::*;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shipped traces: scene, file.
const SHIPPED: [(&str, &str); 2] = [
    ("figure4", "traces/figure4-64.vvt"),
    ("fog", "traces/fog-64.vvt"),
];
const REGENERATE: &str = "VVSIM_BLESS=1 cargo test -p vvsim --test replay";

/// Runs vvsim from the repository root (the shipped traces name their scene relative to it).
fn vvsim_at_root(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vvsim"))
        .current_dir(root())
        .args(args)
        .output()
        .expect("vvsim runs")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: exit {:?}: {}",
        o.status.code(),
        stderr(o)
    );
}

/// `vvsim run` of a shipped scene at 64x64 into `dir`, capturing `subdivision->texture`
/// into `dir/trace.vvt` when `capture`.
fn run(scene: &str, dir: &Path, capture: bool) -> Output {
    let out = dir.display().to_string();
    let trace = dir.join("trace.vvt").display().to_string();
    let scene = format!("configs/scenes/{scene}.ron");
    let mut args = vec![
        "run",
        "--scene",
        &scene,
        "--width",
        "64",
        "--height",
        "64",
        "--no-truth",
        "--out",
        &out,
    ];
    if capture {
        args.extend(["--capture", "subdivision->texture", "--trace-out", &trace]);
    }
    let o = vvsim_at_root(&args);
    ok(&o, "vvsim run");
    o
}

fn replay(trace: &Path, out: &Path, extra: &[&str]) -> Output {
    let (t, o) = (trace.display().to_string(), out.display().to_string());
    let mut args = vec!["replay", t.as_str(), "--out", o.as_str()];
    args.extend(extra);
    vvsim_at_root(&args)
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// What differs first between two traces, in words.
fn first_difference(a: &[u8], b: &[u8]) -> String {
    use vv_cycle::vvt;
    let (Ok((ha, ba)), Ok((hb, bb))) = (vvt::read_header(a), vvt::read_header(b)) else {
        return "the shipped file is not a readable trace of this format version".into();
    };
    for (name, x, y) in [
        ("scene", &ha.scene_src, &hb.scene_src),
        ("architecture", &ha.arch_ron, &hb.arch_ron),
        ("link", &ha.link, &hb.link),
    ] {
        if x != y {
            return format!("its {name} differs");
        }
    }
    if ha.captured_cycles != hb.captured_cycles {
        return format!(
            "the capture took {} cycles, the shipped one {}",
            ha.captured_cycles, hb.captured_cycles
        );
    }
    match (vvt::read_items(&ha, ba), vvt::read_items(&hb, bb)) {
        (Ok(x), Ok(y)) => {
            let (x, y): (Vec<_>, Vec<_>) = (x.concat(), y.concat());
            match x.iter().zip(&y).position(|(p, q)| p != q) {
                Some(k) => format!("item {k} differs: {:?} vs {:?}", x[k], y[k]),
                None => format!("{} items vs {}", x.len(), y.len()),
            }
        }
        _ => "the items do not decode".into(),
    }
}

#[test]
fn shipped_traces_match_a_live_capture_and_replay_to_the_run() {
    let bless = std::env::var_os("VVSIM_BLESS").is_some_and(|v| v == "1");
    for (scene, shipped) in SHIPPED {
        let dir = tmpdir(&format!("replay-shipped-{scene}"));
        run(scene, &dir, true);
        let live = std::fs::read(dir.join("trace.vvt")).unwrap();
        let path = root().join(shipped);
        if bless {
            std::fs::write(&path, &live).unwrap();
            eprintln!("regenerated {shipped} ({} bytes)", live.len());
        }
        let want = std::fs::read(&path).unwrap_or_default();
        assert!(
            want == live,
            "{shipped} no longer matches a live capture ({}); regenerate with `{REGENERATE}` \
             (traces/README.md)",
            first_difference(&live, &want)
        );
        assert!(live.len() < 1_000_000, "{shipped}: {} bytes", live.len());
        // Replaying the shipped trace gives the run's image and downstream statistics.
        let out = dir.join("replay");
        let o = replay(&path, &out, &[]);
        ok(&o, "vvsim replay");
        assert_eq!(
            std::fs::read(out.join("image.png")).unwrap(),
            std::fs::read(dir.join("image.png")).unwrap(),
            "{scene}: the replayed image is not the run's"
        );
        let (r, c) = (
            json(&out.join("report.json")),
            json(&dir.join("report.json")),
        );
        assert_eq!(r["cycles"], c["cycles"], "{scene}");
        assert_eq!(r["cycles_vs_captured"], 0, "{scene}");
        for unit in ["p0.texture", "p0.shader", "p0.accumulator", "memory"] {
            let (a, b) = (&r["units"][unit], &c["units"][unit]);
            for f in [
                "busy",
                "stalled",
                "starved",
                "idle",
                "items_in",
                "items_out",
                "work",
                "stats",
            ] {
                assert_eq!(a[f], b[f], "{scene}: {unit}.{f}");
            }
            assert!(
                a["items_in"].as_u64().unwrap() > 0,
                "{scene}: {unit} saw nothing"
            );
        }
        assert_eq!(
            r["fifos"]["p0.texture->shader"],
            c["fifos"]["p0.texture->shader"]
        );
        assert_eq!(r["work"]["texels_fetched"], c["work"]["texels_fetched"]);
        assert_eq!(
            r["trace"]["items"],
            r["units"]["p0.replay"]["stats"]["injected"]
        );
    }
}

#[test]
fn capturing_changes_no_cycle_and_no_pixel() {
    let a = tmpdir("replay-capture-on");
    let b = tmpdir("replay-capture-off");
    let o = run("fog", &a, true);
    assert!(String::from_utf8_lossy(&o.stdout).contains("capture "));
    run("fog", &b, false);
    assert_eq!(
        std::fs::read(a.join("image.png")).unwrap(),
        std::fs::read(b.join("image.png")).unwrap()
    );
    let mut ra = json(&a.join("report.json"));
    let mut rb = json(&b.join("report.json"));
    for r in [&mut ra, &mut rb] {
        r["host"] = Value::Null;
    }
    assert_eq!(ra, rb, "capture changed the report");
}

/// A fresh trace of figure4 at 64x64 in a temporary folder.
fn fresh_trace(tag: &str) -> (PathBuf, PathBuf) {
    let dir = tmpdir(tag);
    run("figure4", &dir, true);
    (dir.join("trace.vvt"), dir)
}

#[test]
fn another_downstream_architecture_gives_its_own_cycles() {
    let (trace, dir) = fresh_trace("replay-arch");
    let captured = json(&dir.join("report.json"));
    let base_cycles = captured["cycles"].as_u64().unwrap();
    // A slower memory and texture stage: more cycles, the same image.
    let slow = dir.join("slow");
    let o = replay(
        &trace,
        &slow,
        &[
            "--set",
            "cycle.units.memory.latency=800",
            "--set",
            "cycle.units.texture.taps_per_cycle=1",
        ],
    );
    ok(&o, "replay --set");
    let r = json(&slow.join("report.json"));
    assert!(r["cycles"].as_u64().unwrap() > base_cycles);
    assert!(r["units"]["p0.replay"]["stats"]["delay"].as_u64().unwrap() > 0);
    assert_eq!(
        r["units"]["p0.texture"]["stats"]["taps"],
        captured["units"]["p0.texture"]["stats"]["taps"]
    );
    assert_eq!(
        std::fs::read(slow.join("image.png")).unwrap(),
        std::fs::read(dir.join("image.png")).unwrap()
    );
    // Eager injection: no later than the recorded pace.
    let eager = dir.join("eager");
    ok(&replay(&trace, &eager, &["--inject", "eager"]), "eager");
    let e = json(&eager.join("report.json"));
    assert!(e["cycles"].as_u64().unwrap() <= base_cycles);
    assert_eq!(e["inject"], "eager");
    // --arch: the downstream part is taken, the rest reported as ignored.
    let wide = dir.join("wide");
    ok(
        &replay(&trace, &wide, &["--arch", "configs/arch/wide.ron"]),
        "replay --arch wide",
    );
    let w = json(&wide.join("report.json"));
    let ignored: Vec<&str> = w["ignored"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(ignored.contains(&"cycle.pipelines"), "{ignored:?}");
    assert_eq!(w["pipelines"], 1, "the trace fixes the pipelines");
    assert!(
        !ignored.iter().any(|p| p.starts_with("cycle.units.memory")),
        "wide's memory (128 bytes per cycle) is downstream: taken, not ignored: {ignored:?}"
    );
    // An upstream --set is refused.
    let o = replay(&trace, &dir.join("bad"), &["--set", "cycle.pipelines=2"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("fixed by the trace"), "{}", stderr(&o));
}

#[test]
fn a_damaged_trace_is_exit_2_with_what_is_wrong() {
    let (trace, dir) = fresh_trace("replay-damaged");
    let good = std::fs::read(&trace).unwrap();
    let case = |name: &str, bytes: &[u8], want: &str| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        let o = replay(&p, &dir.join(format!("out-{name}")), &[]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{name}: {e}");
        assert!(
            e.contains(want) && e.contains(name),
            "{name}: `{want}` not in {e}"
        );
        assert!(!e.contains("panicked"), "{name}: {e}");
        assert!(
            !dir.join(format!("out-{name}/image.png")).exists(),
            "{name}"
        );
    };
    case("cut.vvt", &good[..good.len() * 2 / 3], "truncated trace");
    case("short.vvt", &good[..12], "truncated trace");
    let mut flipped = good.clone();
    let n = flipped.len();
    flipped[n - 10] ^= 0x55;
    case("flipped.vvt", &flipped, "corrupted trace: checksum");
    let mut version = good.clone();
    version[8] = 7;
    case("v7.vvt", &version, "trace format version 7");
    let mut longer = good.clone();
    longer.extend_from_slice(b"junk");
    case("longer.vvt", &longer, "after the last item");
    case(
        "image.vvt",
        &std::fs::read(dir.join("image.png")).unwrap(),
        "not a vvsim trace",
    );
    let o = replay(&dir.join("missing.vvt"), &dir.join("out-missing"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn capture_flags_are_checked() {
    let dir = tmpdir("replay-flags");
    let t = dir.join("t.vvt").display().to_string();
    let o = vvsim(&[
        "run",
        "--no-truth",
        "--width",
        "8",
        "--height",
        "8",
        "--capture",
        "subdivision->evaluator",
        "--trace-out",
        &t,
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("texture->shader"), "{}", stderr(&o));
    let o = vvsim(&[
        "run",
        "--no-truth",
        "--width",
        "8",
        "--height",
        "8",
        "--capture",
        "subdivision->texture",
    ]);
    assert_eq!(o.status.code(), Some(2), "--capture needs --trace-out");
    assert!(!Path::new(&t).exists());
}
