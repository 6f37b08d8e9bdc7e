//! Views of a run (docs/TRACES.md): observers change nothing on any shipped scene; the VCD of
//! a smart run is the naive run's; the Perfetto busy slices sum to the busy statistics; the
//! CLI writes both, honours --window and refuses a trace over the cap (exit 2).

mod support;
use support::*;

use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::Setup;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;
use vv_trace::perfetto::PerfettoWriter;
use vv_trace::vcd::VcdWriter;
use vv_trace::Window;

fn baseline() -> ArchConfig {
    ArchConfig::load(&root().join("configs/arch/baseline.ron")).unwrap()
}

/// Counts every event, to attach an observer that wants everything.
#[derive(Default)]
struct Count(u64);

impl vv_sim::Observer<vv_cycle::msg::Msg> for Count {
    fn cycle(&mut self, _: u64) {
        self.0 += 1;
    }
    fn tick(&mut self, _: u64, _: vv_sim::UnitId, _: vv_sim::Tick) {
        self.0 += 1;
    }
}

struct Traced {
    run: vv_cycle::CycleRun,
    vcd: String,
    json: serde_json::Value,
}

fn traced(s: &Scene, a: &ArchConfig, window: Window) -> Traced {
    let mut reg = DatapathRegistry::new();
    let setup = Setup::new(s, a, &mut reg).unwrap();
    let mut vcd = VcdWriter::new(Vec::new(), window, u64::MAX, 500.0, "t");
    let mut perf = PerfettoWriter::new(Vec::new(), window, u64::MAX, 500.0, "t");
    let mut count = Count::default();
    let run = vv_cycle::run_with(&setup, &mut [&mut vcd, &mut perf, &mut count]).unwrap();
    assert!(count.0 > 0);
    let v = vcd.finish().unwrap().0.unwrap();
    let p = perf.finish().unwrap().0.unwrap();
    Traced {
        run,
        vcd: String::from_utf8(v).unwrap(),
        json: serde_json::from_slice(&p).unwrap(),
    }
}

#[test]
fn observers_change_no_cycle_statistic_or_pixel_on_any_scene() {
    let a = baseline();
    for name in SCENES {
        let s = scene(name, 32);
        let mut reg = DatapathRegistry::new();
        let plain = vv_cycle::run(&Setup::new(&s, &a, &mut reg).unwrap()).unwrap();
        let t = traced(&s, &a, Window::ALL);
        assert_eq!(plain.cycles, t.run.cycles, "{name}");
        assert_eq!(plain.stats, t.run.stats, "{name}");
        assert_eq!(plain.image, t.run.image, "{name}");
        assert_eq!(plain.work, t.run.work, "{name}");
        // Busy and stalled slices sum to the statistics, per unit.
        let events = t.json["traceEvents"].as_array().unwrap();
        for (i, u) in t.run.stats.units.iter().enumerate() {
            let sum = |n: &str| -> u64 {
                events
                    .iter()
                    .filter(|e| e["ph"] == "X" && e["tid"] == i as u64 + 1 && e["name"] == n)
                    .map(|e| e["dur"].as_u64().unwrap())
                    .sum()
            };
            assert_eq!(sum("busy"), u.cycles.busy, "{name} {}", u.name);
            assert_eq!(sum("stalled"), u.cycles.stalled_output, "{name} {}", u.name);
        }
    }
}

#[test]
fn the_vcd_of_a_smart_run_is_that_of_a_naive_run() {
    let smart = baseline();
    let mut naive = baseline();
    naive.cycle.skips.smart_ticking = false;
    for name in ["figure4", "fog"] {
        let s = scene(name, 32);
        let a = traced(&s, &smart, Window::ALL);
        let b = traced(&s, &naive, Window::ALL);
        assert!(a.run.stats.unit_ticks < b.run.stats.unit_ticks, "{name}");
        assert_eq!(a.vcd, b.vcd, "{name}");
        let w = Window {
            start: a.run.cycles / 3,
            end: a.run.cycles / 2,
        };
        let (aw, bw) = (traced(&s, &smart, w), traced(&s, &naive, w));
        assert_eq!(aw.vcd, bw.vcd, "{name} windowed");
        assert!(aw.vcd.len() < a.vcd.len());
    }
}

#[test]
fn run_writes_traces_honours_the_window_and_refuses_over_the_cap() {
    let d = tmpdir("traces");
    let out = d.join("out");
    let (vcd, json) = (d.join("run.vcd"), d.join("run.json"));
    let args = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = [
            "run",
            "--no-truth",
            "--width",
            "32",
            "--height",
            "32",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.push(out.display().to_string());
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let run = |extra: &[&str]| {
        let a = args(extra);
        vvsim(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (vs, js) = (vcd.display().to_string(), json.display().to_string());
    let o = run(&["--vcd", &vs, "--perfetto", &js]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).is_empty(),
        "no progress bar when stderr is not a terminal"
    );
    let full = std::fs::metadata(&vcd).unwrap().len();
    let text = std::fs::read_to_string(&vcd).unwrap();
    assert!(text.contains("$scope module p0 $end") && text.contains("$var string 1"));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["otherData"]["clock_mhz"].as_f64(), Some(500.0));
    let o = run(&["--vcd", &vs, "--window", "100..200", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::metadata(&vcd).unwrap().len() < full);
    std::fs::remove_file(&vcd).unwrap();
    let o = run(&["--vcd", &vs, "--trace-cap-mb", "0"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("would be") && err.contains("--window"),
        "{err}"
    );
    assert!(!vcd.exists(), "nothing written over the cap");
    assert!(!vv_scene::frame::tmp_path(&vcd).exists());
    let o = run(&["--vcd", &vs, "--window", "9..3"]);
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&d);
}
