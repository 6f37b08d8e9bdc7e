//! Regression tests of issue 12's classes that the campaign (tests/campaign.rs) does not
//! cover by a single command: Ctrl-C, the documented bounds of every architecture field, the
//! speed of refusing endless inputs and of checking unused textures.

mod support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use support::{root, tmpdir, vvsim};

/// A run that takes minutes (64 pipelines, a one-line cache, 5 000-cycle memory, naive
/// ticking) is interrupted by SIGINT after a second: exit 130 at once, no temporary file left
/// (not even the trace file's, which is being written), no half-written output.
#[cfg(unix)]
#[test]
fn ctrl_c_exits_130_and_leaves_no_partial_output() {
    support::arm_deadline();
    let d = tmpdir("ctrlc");
    let out = d.join("out");
    let trace = d.join("t.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_vvsim"))
        .args([
            "run",
            "--width",
            "24",
            "--height",
            "24",
            "--no-truth",
            "--out",
            out.to_str().unwrap(),
            "--perfetto",
            trace.to_str().unwrap(),
            "--window",
            "0..1000",
            "--set",
            "cycle.pipelines=64",
            "--set",
            "cycle.units.texture.cache_lines=1",
            "--set",
            "cycle.units.texture.cache_ways=1",
            "--set",
            "cycle.units.memory.latency=5000",
            "--set",
            "cycle.skips.smart_ticking=false",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the signal: make it longer"
    );
    let t0 = Instant::now();
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("still running 20 s after SIGINT");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "took {:?}",
        t0.elapsed()
    );
    // Nothing half-written: no temporary file anywhere, no trace, and the folder the run
    // created (still empty) is gone.
    let mut left = Vec::new();
    for e in walk(&d) {
        left.push(e.display().to_string());
    }
    assert!(left.is_empty(), "left behind: {left:?}");
    assert!(!out.exists() && !trace.exists());
}

fn walk(d: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(walk(&p));
        }
        v.push(p);
    }
    v
}

/// How docs/ARCHITECTURES.md writes a bound: powers of two above 65 536 as 2^k.
fn bound_text(v: u64) -> String {
    if v > 65536 && v.is_power_of_two() {
        format!("2^{}", v.trailing_zeros())
    } else {
        v.to_string()
    }
}

/// Every unit parameter's documented range is exactly the one the `params!` table enforces,
/// and the section-level bounds the docs state are the ones validation applies.
#[test]
fn documented_architecture_bounds_are_the_enforced_ones() {
    let doc = std::fs::read_to_string(root().join("docs/ARCHITECTURES.md")).unwrap();
    for (unit, fields) in vv_pipeline::timing::UnitsConfig::SECTIONS {
        for f in fields {
            // A flag (0..=1) is documented with its default as `false` / `true`.
            let defaults = if (f.min, f.max) == (0, 1) {
                vec![f.default.to_string(), (f.default == 1).to_string()]
            } else {
                vec![f.default.to_string()]
            };
            let rows: Vec<String> = defaults
                .iter()
                .map(|d| {
                    format!(
                        "| `units.{unit}.{}` | {d} | {}..={} |",
                        f.name,
                        f.min,
                        bound_text(f.max)
                    )
                })
                .collect();
            assert!(
                rows.iter().any(|r| doc.contains(r)),
                "docs/ARCHITECTURES.md lacks the row `{}`",
                rows[0]
            );
        }
    }
    // The section fields validated by hand in CycleConfig::validate, each checked at its
    // bound and one past it.
    let base = vv_pipeline::ArchConfig::baseline();
    let ok = |s: &str| base.with_overrides(&[s]).is_ok();
    for (text, at, past) in [
        (
            "1..=64 pipelines",
            "cycle.pipelines=64",
            "cycle.pipelines=65",
        ),
        (
            "power of two in 1..=4096",
            "cycle.tile_size=4096",
            "cycle.tile_size=8192",
        ),
        (
            "in 1..=2^20",
            "cycle.links.done_feedback.latency=1048576",
            "cycle.links.done_feedback.latency=1048577",
        ),
        (
            "1..=2^40",
            "cycle.watchdog_cycles=1099511627776",
            "cycle.watchdog_cycles=1099511627777",
        ),
    ] {
        assert!(doc.contains(text), "docs/ARCHITECTURES.md lacks `{text}`");
        assert!(ok(at), "{at} must be accepted");
        assert!(!ok(past), "{past} must be refused");
    }
}

/// /dev/zero and /dev/urandom as a scene or an architecture: exit 2 in well under a second.
#[cfg(unix)]
#[test]
fn endless_inputs_are_refused_at_once() {
    for args in [
        ["check", "/dev/zero", ""],
        ["check", "--arch", "/dev/urandom"],
        ["render", "--scene", "/dev/urandom"],
    ] {
        let args: Vec<&str> = args.into_iter().filter(|a| !a.is_empty()).collect();
        let mut a = args.clone();
        a.extend(["--out", "/tmp/never-written.png"]);
        let a = if args[0] == "check" { args } else { a };
        let t = Instant::now();
        let o = vvsim(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}");
        assert!(
            support::stderr(&o).contains("input limit"),
            "{}",
            support::stderr(&o)
        );
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "{a:?}: {:?}",
            t.elapsed()
        );
    }
}

/// `check` on a scene with 40 unused 256³ noise textures builds none of them (each would be
/// 225 MB and seconds), and a run does not build the unused ones either.
#[test]
fn unused_textures_are_not_built() {
    let base = std::fs::read_to_string(root().join("tests/campaign/base.ron")).unwrap();
    let t: String = (0..40)
        .map(|i| format!("(name: \"u{i}\", source: Noise(seed: {i}, size: [256, 256, 256])),\n"))
        .collect();
    let src = base.replacen("textures: [", &format!("textures: [\n{t}"), 1);
    let d = tmpdir("unused-tex");
    let p = d.join("s.ron");
    std::fs::write(&p, &src).unwrap();
    let t0 = Instant::now();
    let o = vvsim(&["check", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    assert!(t0.elapsed() < Duration::from_secs(10), "{:?}", t0.elapsed());
    let s = vv_scene::Scene::parse(&src, "s.ron", &d, None).unwrap();
    assert_eq!(s.textures.len(), 41);
    assert!(s.textures[..40].iter().all(|t| !t.is_built()));
    assert!(s.textures[40].is_built(), "the used texture is built");
    assert_eq!(
        s.textures[0].levels.len(),
        9,
        "an unbuilt pyramid keeps its sizes"
    );
}
