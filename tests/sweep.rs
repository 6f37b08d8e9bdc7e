//! `vvsim sweep` and `vvsim merge` as a user runs them (docs/EXPLORATION.md): determinism
//! across --jobs and shards, --list / --point / --shard / Slurm variables, resume after a
//! SIGKILL, failures recorded, located refusals, the word-length search and the truth cache.
//! Every sweep here is 32×32 or smaller.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use support::{root, stderr, tmpdir, vvsim, Limited};

/// Writes a sweep file `name` into `dir`; `SCENE` in `body` becomes the figure4 scene's path.
fn sweep_file(dir: &Path, name: &str, body: &str) -> PathBuf {
    let scene = root().join("configs/scenes/figure4.ron");
    let p = dir.join(name);
    std::fs::write(&p, body.replace("SCENE", &scene.display().to_string())).unwrap();
    p
}

const GRID: &str = r#"(
    base: (scene: "SCENE", width: 16, height: 16),
    axes: [
        (path: "cycle.pipelines", values: List([1, 2])),
        (path: "cycle.units.evaluator.lanes", values: Range(from: 2, to: 4, step: 2)),
    ],
    metrics: ["cycles", "bound.unit", "error.fixed_vs_float.mean_abs"],
    objectives: [Min("cycles"), Max("error.fixed_vs_float.psnr_db")],
)"#;

fn run_ok(args: &[&str]) -> String {
    let o = vvsim(args);
    assert!(o.status.success(), "vvsim {args:?}: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The cells of one CSV line (RFC 4180 quoting, no newlines inside cells).
fn cells(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    let mut it = line.chars().peekable();
    while let Some(c) = it.next() {
        match (c, quoted) {
            ('"', true) if it.peek() == Some(&'"') => {
                cur.push('"');
                it.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// A CSV file without its host-time column (`wall_s`).
fn csv_sans_host(dir: &Path, file: &str) -> String {
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let host = cells(text.lines().next().unwrap())
        .iter()
        .position(|h| h == "wall_s")
        .unwrap();
    text.lines()
        .map(|l| {
            let mut c = cells(l);
            c.remove(host);
            c.join("|")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn jobs_and_merged_shards_give_the_same_tables() {
    let d = tmpdir("sweep-det");
    let f = sweep_file(&d, "grid.ron", GRID);
    let f = f.to_str().unwrap();
    let out = |n: &str| d.join(n).display().to_string();
    run_ok(&["sweep", f, "--out", &out("j1"), "--jobs", "1"]);
    run_ok(&["sweep", f, "--out", &out("j2"), "--jobs", "2"]);
    run_ok(&["sweep", f, "--out", &out("s1"), "--shard", "1/2"]);
    let s2 = vvsim(&["sweep", f, "--out", &out("s2"), "--shard", "2/2"]);
    assert!(s2.status.success(), "{}", stderr(&s2));
    assert!(String::from_utf8_lossy(&s2.stdout).contains("missing      2 point(s)"));
    let m = run_ok(&["merge", &out("s1"), &out("s2"), "--out", &out("merged")]);
    assert!(m.contains("4 of 4 point(s) present"), "{m}");
    let j1 = csv_sans_host(&d.join("j1"), "results.csv");
    assert_eq!(j1.lines().count(), 5, "{j1}");
    assert!(j1.starts_with("index|id|pipelines|evaluator.lanes|cycles|bound.unit|error.fixed_vs_float.mean_abs|error.fixed_vs_float.psnr_db|exit_code|message"), "{j1}");
    for other in ["j2", "merged"] {
        assert_eq!(j1, csv_sans_host(&d.join(other), "results.csv"), "{other}");
        assert_eq!(
            csv_sans_host(&d.join("j1"), "pareto.csv"),
            csv_sans_host(&d.join(other), "pareto.csv")
        );
    }
    for f in [
        "results.json",
        "report.md",
        "plots/error_fixed_vs_float_psnr_db-vs-cycles.svg",
        "plots/error_fixed_vs_float_psnr_db-vs-cycles.png",
    ] {
        assert!(d.join("merged").join(f).is_file(), "{f}");
    }
    // The front: 4 lanes are faster than 2 at the same error; at 16×16 (one tile) a second
    // pipeline has nothing to do, so the two 4-lane points tie and both are on it.
    let pareto = std::fs::read_to_string(d.join("j1/pareto.csv")).unwrap();
    assert_eq!(pareto.lines().count(), 3, "{pareto}");
    assert!(
        pareto.contains("\"pipelines=1,evaluator.lanes=4\""),
        "{pareto}"
    );
    assert!(
        pareto.contains("\"pipelines=2,evaluator.lanes=4\""),
        "{pareto}"
    );
    // Merging into a folder that holds a different result for a point is refused.
    let r = d.join("j2/points/pipelines=1,evaluator.lanes=2/report.json");
    let text = std::fs::read_to_string(&r).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["cycles"] = serde_json::json!(1);
    std::fs::write(&r, v.to_string()).unwrap();
    let o = vvsim(&["merge", &out("j2"), "--out", &out("merged")]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("point pipelines=1,evaluator.lanes=2")
            && stderr(&o).contains("different results"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn list_point_shard_and_slurm_agree() {
    let d = tmpdir("sweep-list");
    let f = sweep_file(&d, "grid.ron", GRID);
    let f = f.to_str().unwrap();
    let ids: Vec<String> = run_ok(&["sweep", f, "--list"])
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(
        ids,
        [
            "pipelines=1,evaluator.lanes=2",
            "pipelines=1,evaluator.lanes=4",
            "pipelines=2,evaluator.lanes=2",
            "pipelines=2,evaluator.lanes=4"
        ]
    );
    let shard2 = run_ok(&["sweep", f, "--list", "--shard", "2/2"]);
    assert_eq!(shard2, format!("{}\n{}\n", ids[1], ids[3]));
    let slurm = Command::new(env!("CARGO_BIN_EXE_vvsim"))
        .args(["sweep", f, "--list"])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .output_limited();
    assert_eq!(String::from_utf8_lossy(&slurm.stdout), shard2);
    // Zero-based arrays (--array=0-1) select the same shards.
    let slurm0 = Command::new(env!("CARGO_BIN_EXE_vvsim"))
        .args(["sweep", f, "--list"])
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .env("SLURM_ARRAY_TASK_MIN", "0")
        .output_limited();
    assert_eq!(String::from_utf8_lossy(&slurm0.stdout), shard2);
    // --point runs exactly that point.
    let out = d.join("one");
    run_ok(&[
        "sweep",
        f,
        "--out",
        out.to_str().unwrap(),
        "--point",
        &ids[2],
    ]);
    let dirs: Vec<_> = std::fs::read_dir(out.join("points")).unwrap().collect();
    assert_eq!(dirs.len(), 1);
    let rep: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("points").join(&ids[2]).join("report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(rep["pipelines"], serde_json::json!(2));
    assert_eq!(
        rep["overrides"],
        serde_json::json!(["cycle.pipelines=2", "cycle.units.evaluator.lanes=2"])
    );
    let o = vvsim(&[
        "sweep",
        f,
        "--out",
        out.to_str().unwrap(),
        "--point",
        "nope",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--point nope: no such point"),
        "{}",
        stderr(&o)
    );
    let o = vvsim(&["sweep", f, "--list", "--shard", "3/2"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_sweep_killed_with_sigkill_resumes_to_the_same_table() {
    let d = tmpdir("sweep-kill");
    let f = sweep_file(
        &d,
        "kill.ron",
        r#"(
    base: (scene: "SCENE", width: 32, height: 32),
    axes: [(path: "cycle.units.evaluator.lanes", values: Range(from: 1, to: 8, step: 1))],
    metrics: ["cycles", "units.p0.evaluator.utilization"],
)"#,
    );
    let f = f.to_str().unwrap();
    let whole = d.join("whole");
    run_ok(&["sweep", f, "--out", whole.to_str().unwrap()]);
    let cut = d.join("cut");
    let mut child = Command::new(env!("CARGO_BIN_EXE_vvsim"))
        .args(["sweep", f, "--out", cut.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let complete = |dir: &Path| -> usize {
        std::fs::read_dir(dir.join("points"))
            .map(|r| {
                r.filter(|e| e.as_ref().unwrap().path().join("report.json").exists())
                    .count()
            })
            .unwrap_or(0)
    };
    let t0 = Instant::now();
    while complete(&cut) < 2 && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = complete(&cut);
    assert!((2..8).contains(&done), "killed after {done} of 8 points");
    assert!(
        !cut.join("results.csv").exists(),
        "the killed run never got to its tables"
    );
    let out = run_ok(&["sweep", f, "--out", cut.to_str().unwrap()]);
    assert!(out.contains(&format!("{} already complete", done)), "{out}");
    assert_eq!(
        csv_sans_host(&whole, "results.csv"),
        csv_sans_host(&cut, "results.csv")
    );
    // One axis: the metric against the axis is plotted.
    assert!(cut.join("plots/cycles-vs-evaluator_lanes.svg").is_file());
}

#[test]
fn failed_points_are_recorded_and_the_sweep_goes_on() {
    let d = tmpdir("sweep-fail");
    let f = sweep_file(
        &d,
        "fail.ron",
        r#"(
    base: (scene: "SCENE", width: 16, height: 16),
    axes: [(path: "cycle.units.evaluator.lanes", values: List([0, 4]))],
    metrics: ["cycles"],
    objectives: [Min("cycles")],
)"#,
    );
    let out = d.join("o");
    let o = vvsim(&["sweep", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("1 of 2 point(s) failed"),
        "{}",
        stderr(&o)
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert!(rows[1].starts_with("0,evaluator.lanes=0,0,,,2,"), "{csv}");
    assert!(rows[1].contains("must be in 1..="), "{csv}");
    assert!(
        rows[2].starts_with("1,evaluator.lanes=4,4,") && rows[2].contains(",0,"),
        "{csv}"
    );
    let fj = std::fs::read_to_string(out.join("points/evaluator.lanes=0/failure.json")).unwrap();
    assert!(fj.contains("\"exit_code\": 2"), "{fj}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Failed points"), "{md}");
    // Resuming does not run it again; it is still reported.
    let o = vvsim(&["sweep", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(5));
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 run now, 2 already complete"));
}

#[test]
fn bad_sweep_files_are_refused_with_located_messages() {
    let d = tmpdir("sweep-bad");
    let cases: [(&str, &str, &str); 6] = [
        (
            r#"(base: (scene: "SCENE", width: 16, height: 16),
    axes: [(path: "cycle.units.evaluator.lane", values: List([1]))])"#,
            ":2:13: field `axes[0].path`",
            "unknown field `lane` at `cycle.units.evaluator`",
        ),
        (
            r#"(base: (scene: "SCENE", width: 16, height: 16),
    axes: [(path: "datapath.coeff.rounding",
            values: List(["HalfEven", "Sideways"]))])"#,
            ":3:39: field `axes[0].values[1]`",
            "cannot read `Sideways`",
        ),
        (
            r#"(base: (scene: "SCENE", width: 16, height: 16, colour: 1))"#,
            ".ron:1:",
            "field `base.colour`: unknown field `colour`",
        ),
        (
            r#"(base: (scene: "SCENE", width: 0, height: 16))"#,
            "field `base.width`",
            "must be in 1..=",
        ),
        (
            r#"(base: (scene: "SCENE", width: 16, height: 16),
    axes: [(path: "cycle.pipelines", values: List([1, 2]), zip: "z"),
           (path: "cycle.units.evaluator.lanes", values: List([1]), zip: "z")])"#,
            ":3:50: field `axes[1].values`",
            "zipped with axes[0]",
        ),
        (
            r#"(base: (scene: "SCENE", width: 16, height: 16),
    search: Some((datapaths: ["cof"], constraints: [AtMost("cycles", 1.0)])))"#,
            "field `search.datapaths[0]`",
            "`cof` is not a datapath format",
        ),
    ];
    for (i, (body, at, msg)) in cases.iter().enumerate() {
        let f = sweep_file(&d, &format!("bad{i}.ron"), body);
        let o = vvsim(&["sweep", f.to_str().unwrap(), "--list"]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "case {i}: {e}");
        assert!(
            e.contains(&format!("bad{i}.ron")) && e.contains(at) && e.contains(msg),
            "case {i}: {e}"
        );
        assert_eq!(e.lines().count(), 1, "case {i}: {e}");
    }
    // A metric no report has (a typo, or a field not there yet) is located in the file.
    let f = sweep_file(
        &d,
        "metric.ron",
        r#"(base: (scene: "SCENE", width: 8, height: 8),
    metrics: ["cycles", "error.fixed_vs_float.psnr"])"#,
    );
    let out = d.join("m");
    let o = vvsim(&["sweep", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("metric.ron:2:25: field `metrics[1]`: `error.fixed_vs_float.psnr` is in no point's report.json"), "{}", stderr(&o));
    // A sweep file changed under its folder is refused, naming what changed; fixing the
    // metric alone is not a change of the points.
    let g =
        |w: u32| format!(r#"(base: (scene: "SCENE", width: {w}, height: 8), metrics: ["cycles"])"#);
    let f = sweep_file(&d, "metric.ron", &g(8));
    run_ok(&["sweep", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let f = sweep_file(&d, "metric.ron", &g(6));
    let o = vvsim(&["sweep", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("base.width: was 8, now 6"),
        "{}",
        stderr(&o)
    );
    // A folder that is not a sweep's is not written into.
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("mine.txt"), "x").unwrap();
    let o = vvsim(&[
        "sweep",
        f.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not a sweep folder"), "{}", stderr(&o));
}

#[test]
fn the_search_narrows_while_the_constraint_holds() {
    let d = tmpdir("sweep-search");
    // Any error is allowed down to min_bits: weight (9, 8) narrows to (6, 5).
    let f = sweep_file(
        &d,
        "s.ron",
        r#"(base: (scene: "SCENE", width: 8, height: 8),
    metrics: ["cycles"],
    search: Some((datapaths: ["weight", "lod"], constraints: [AtMost("error.fixed_vs_float.max_abs", 255)], min_bits: 6)))"#,
    );
    let out = d.join("o");
    let s = run_ok(&[
        "sweep",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    assert!(s.contains("narrowest    weight: 6.5 (from 9.8)"), "{s}");
    assert!(s.contains("narrowest    lod: 6.1 (from 9.4)"), "{s}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("| weight | 9.8 | 6.5 | 3 | min_bits (6) |"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["search"]["candidates"], serde_json::json!(7));
    assert_eq!(json["rows"].as_array().unwrap().len(), 7);
    // A constraint nothing meets stops at the start.
    let f = sweep_file(
        &d,
        "t.ron",
        r#"(base: (scene: "SCENE", width: 8, height: 8),
    search: Some((datapaths: ["weight"], constraints: [AtLeast("cycles", 1e12)])))"#,
    );
    let s = run_ok(&[
        "sweep",
        f.to_str().unwrap(),
        "--out",
        d.join("t").to_str().unwrap(),
    ]);
    assert!(s.contains("narrowest    weight: 9.8 (from 9.8)"), "{s}");
    let o = vvsim(&["sweep", f.to_str().unwrap(), "--list"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn the_truth_is_computed_once_per_scene_and_size() {
    let d = tmpdir("sweep-truth");
    let f = sweep_file(
        &d,
        "t.ron",
        r#"(base: (scene: "SCENE", width: 12, height: 12, truth: true),
    axes: [(path: "cycle.pipelines", values: List([1, 2]))],
    metrics: ["error.float_vs_truth.psnr_db", "models.truth.rays"])"#,
    );
    let out = d.join("o");
    run_ok(&[
        "sweep",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    let truths: Vec<_> = std::fs::read_dir(out.join("truth")).unwrap().collect();
    assert_eq!(truths.len(), 2, "one png and one json");
    let run = d.join("run");
    run_ok(&[
        "run",
        "--scene",
        root().join("configs/scenes/figure4.ron").to_str().unwrap(),
        "--width",
        "12",
        "--height",
        "12",
        "--out",
        run.to_str().unwrap(),
    ]);
    let get = |p: &Path| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(p).unwrap()).unwrap()
            ["error"]["float_vs_truth"]
            .clone()
    };
    let want = get(&run.join("report.json"));
    for id in ["pipelines=1", "pipelines=2"] {
        assert_eq!(
            get(&out.join("points").join(id).join("report.json")),
            want,
            "{id}"
        );
    }
}

#[test]
fn the_shipped_sweeps_are_valid_and_quick_runs() {
    let dir = root().join("configs/sweeps");
    let count = |f: &str| {
        run_ok(&["sweep", dir.join(f).to_str().unwrap(), "--list"])
            .lines()
            .count()
    };
    assert_eq!(count("quick.ron"), 8);
    assert_eq!(count("throughput.ron"), 96);
    assert_eq!(count("quality.ron"), 36);
    // A search cannot be listed, but its file is validated first.
    let o = vvsim(&[
        "sweep",
        dir.join("wordlength.ron").to_str().unwrap(),
        "--list",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("a search decides its next point"),
        "{}",
        stderr(&o)
    );
    let d = tmpdir("sweep-quick");
    let out = d.join("quick");
    run_ok(&[
        "sweep",
        dir.join("quick.ron").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9, "{csv}");
    assert!(csv.lines().next().unwrap().contains(",area,"), "{csv}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Pareto front (minimise `cycles`, minimise `area`, maximise `error.fixed_vs_float.psnr_db`)"), "{md}");
    assert!(md.contains("plots/area-vs-cycles.svg"), "{md}");
    assert!(out.join("sweep.ron").is_file() && out.join("points").is_dir());
}

/// `configs/sweeps/fastmodes.ron` (a `mode` axis: full, bound, sampled) is valid, and a small
/// copy of it (one scene, 64×64) runs: the full point is the cycle model's, the bound is below
/// it, the sampled points are estimates with an interval, and the table holds their numbers.
#[test]
fn the_fast_modes_sweep_runs_full_bound_and_sampled_points() {
    let dir = root().join("configs/sweeps");
    let shipped = dir.join("fastmodes.ron");
    let listed = run_ok(&["sweep", shipped.to_str().unwrap(), "--list"]);
    assert_eq!(listed.lines().count(), 18, "{listed}");
    let src = std::fs::read_to_string(&shipped).unwrap();
    let configs = root().join("configs").display().to_string();
    let small = src
        .replace("width: 128", "width: 64")
        .replace("height: 128", "height: 64")
        .replace(", \"../scenes/fog.ron\", \"../scenes/quadrics.ron\"", "")
        .replace("\"../", &format!("\"{configs}/"));
    assert_ne!(small, src);
    let d = tmpdir("sweep-fastmodes");
    let file = d.join("fast.ron");
    std::fs::write(&file, &small).unwrap();
    let out = d.join("out");
    run_ok(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 7, "{csv}");
    let head = cells(csv.lines().next().unwrap());
    let col = |n: &str| head.iter().position(|h| h == n).unwrap();
    let rows: Vec<Vec<String>> = csv.lines().skip(1).map(cells).collect();
    let row = |mode: &str| rows.iter().find(|r| r[col("mode")] == mode).unwrap();
    let num = |r: &Vec<String>, c: &str| -> f64 { r[col(c)].parse().unwrap() };
    let truth = num(row("full"), "cycles");
    assert!(truth > 0.0);
    assert!(
        row("full")[col("cycles.low")].is_empty(),
        "a full run has no interval"
    );
    let bound = num(row("bound"), "cycles");
    assert!(bound > 0.0 && bound <= truth, "{bound} {truth}");
    for m in [
        "sample 0.05",
        "sample 0.1",
        "sample 0.1 seed 2",
        "sample 0.25",
    ] {
        let r = row(m);
        let (lo, e, hi) = (
            num(r, "cycles.low"),
            num(r, "cycles"),
            num(r, "cycles.high"),
        );
        assert!(lo <= e && e <= hi && lo < hi, "{m}: {lo} {e} {hi}");
        assert!((e / truth - 1.0).abs() < 0.5, "{m}: {e} against {truth}");
    }
    // Each point's report is its mode's.
    let report = |id: &str| -> serde_json::Value {
        let p = out.join("points").join(id).join("report.json");
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let id_of = |mode: &str| row(mode)[col("id")].clone();
    assert_eq!(report(&id_of("bound"))["mode"], "estimate-bound");
    let s = report(&id_of("sample 0.1 seed 2"));
    assert_eq!(
        (s["mode"].as_str(), s["sample"]["seed"].as_u64()),
        (Some("sample"), Some(2))
    );
    assert_ne!(
        s["sample"]["sampled_tiles"],
        report(&id_of("sample 0.1"))["sample"]["sampled_tiles"],
        "another seed, other tiles"
    );
    // A mode that is not one is refused where it is written.
    let bad = small.replace("\"sample 0.25\"", "\"sample 2\"");
    std::fs::write(&file, bad).unwrap();
    let o = vvsim(&["sweep", file.to_str().unwrap(), "--list"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("axes[1].values[5]") && err.contains("(0, 1]") && !err.contains("panicked"),
        "{err}"
    );
}
