//! `vvsim replay TRACE`: drives the units downstream of a captured link from the trace alone
//! (`vv_cycle::replay`) and writes `image.png` and `report.json`. The trace fixes the scene,
//! the datapath, the algorithm and everything upstream of its link; `--arch` and `--set`
//! change only the downstream units, their links and the clock (docs/TRACES.md, "Replay").

use crate::failure::sim_failure;
use crate::io::{check_writable, guard_output, write_atomic};
use crate::load::load_arch;
use crate::{fail, ArchArgs, Fail};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vv_cycle::replay::{check_items, Inject, Stage};
use vv_cycle::vvt;
use vv_pipeline::ArchConfig;

/// How replay injects the recorded items (`--inject`).
#[derive(Clone, Copy, clap::ValueEnum, PartialEq, Eq, Debug, Serialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum InjectArg {
    /// At the recorded cycle, pushed back by back-pressure (gaps between items kept).
    Recorded,
    /// As fast as the link accepts (the downstream's own throughput).
    Eager,
}

/// The trace, as `report.json` describes it.
#[derive(Serialize)]
struct TraceInfo {
    file: String,
    format_version: u16,
    bytes: u64,
    scene: String,
    arch: String,
    overrides: Vec<String>,
    link: String,
    streams: u32,
    items: u64,
    captured_cycles: u64,
}

/// How long the replay took on the host (not deterministic).
#[derive(Serialize)]
struct ReplayHost {
    wall_s: f64,
    /// Reading, checking and decoding the trace.
    read_s: f64,
    /// The host setup of the frame (screen-space objects, depth map).
    setup_s: f64,
    /// The replayed cycle model.
    cycle_s: f64,
    cycles_per_s: f64,
}

#[derive(Serialize)]
struct ReplayReport {
    trace: TraceInfo,
    /// The architecture whose downstream part was replayed (`<trace>`: the capturing one).
    arch: String,
    overrides: Vec<String>,
    /// Fields of --arch that replay did not take (the trace fixes them).
    ignored: Vec<String>,
    inject: InjectArg,
    width: u32,
    height: u32,
    pixels: u64,
    /// The replayed frame: the same fields as `run`'s report (cycles, units, fifos, …).
    #[serde(flatten)]
    cycle: vv_cycle::report::CycleReport,
    /// cycle.cycles − trace.captured_cycles.
    cycles_vs_captured: i64,
    host: ReplayHost,
}

/// One-line trace errors: the file, then what is wrong.
fn bad(trace: &Path, e: impl std::fmt::Display) -> Fail {
    fail(format!("{}: {e}", trace.display()))
}

/// Leaf paths where two JSON values differ (`a.b.c`).
fn differing(a: &serde_json::Value, b: &serde_json::Value, at: &str, out: &mut Vec<String>) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                let p = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match y.get(k) {
                    Some(w) => differing(v, w, &p, out),
                    None => out.push(p),
                }
            }
        }
        _ if a != b => out.push(at.to_string()),
        _ => {}
    }
}

/// Whether `path` (dotted) is, or is inside, one of `allowed`.
fn under(path: &str, allowed: &[&str]) -> bool {
    allowed
        .iter()
        .any(|a| path == *a || path.starts_with(&format!("{a}.")))
}

pub(crate) fn replay(
    trace: &Path,
    arch_args: &ArchArgs,
    out: &Path,
    inject: InjectArg,
    quiet: bool,
) -> Result<(), Fail> {
    let start = Instant::now();
    let bytes = std::fs::read(trace).map_err(|e| bad(trace, e))?;
    let (h, body) = vvt::read_header(&bytes).map_err(|e| bad(trace, e))?;
    let stage = Stage::of(&h.link).ok_or_else(|| {
        bad(
            trace,
            format!("the trace's link `{}` cannot be replayed", h.link),
        )
    })?;
    let captured = ArchConfig::parse(&h.arch_ron, "<trace architecture>").map_err(|e| {
        bad(
            trace,
            format!("the trace's architecture does not load (capture it again): {e}"),
        )
    })?;
    let scene = vv_scene::Scene::parse(
        &h.scene_src,
        &h.scene_name,
        Path::new(&h.scene_base),
        Some((h.width, h.height)),
    )
    .map_err(|e| bad(trace, format!("the trace's scene: {e}")))?;
    let streams = vvt::read_items(&h, body).map_err(|e| bad(trace, e))?;
    let read_s = start.elapsed().as_secs_f64();
    // The architecture: the trace's, or --arch, with the --set overrides; only its
    // downstream part is taken.
    let allowed = stage.downstream_paths();
    for s in &arch_args.set {
        let path = s.split_once('=').map_or(s.as_str(), |(p, _)| p).trim();
        if !under(path, &allowed) {
            return Err(fail(format!(
                "--set {s}: a replay of `{}` can change only {} (the rest is fixed by the trace: \
                 capture again to change it)",
                h.link,
                allowed.join(", ")
            )));
        }
    }
    let (chosen, arch_name) = match &arch_args.arch {
        Some(_) => load_arch(arch_args)?,
        None => (
            captured.with_overrides(&arch_args.set)?,
            "<trace>".to_string(),
        ),
    };
    let arch = stage.merge(&captured, &chosen);
    arch.validate().map_err(|e| {
        fail(format!(
            "{}: {} (the trace's architecture with the downstream part of {arch_name})",
            vv_scene::locate::path_string(&e.path),
            e.msg
        ))
    })?;
    let mut ignored = Vec::new();
    if arch_args.arch.is_some() {
        differing(
            &serde_json::to_value(&chosen)?,
            &serde_json::to_value(&arch)?,
            "",
            &mut ignored,
        );
    }
    // Outputs: checked before anything runs; none may overwrite the trace, the arch file or a
    // texture layer.
    let layers = scene.layer_files(Path::new(&h.scene_base));
    let inputs: Vec<&Path> = std::iter::once(trace)
        .chain(arch_args.arch.as_deref())
        .chain(layers.iter().map(PathBuf::as_path))
        .collect();
    let created = !out.exists();
    std::fs::create_dir_all(out).map_err(|e| fail(format!("{}: {e}", out.display())))?;
    let files: Vec<PathBuf> = ["image.png", "report.json"]
        .iter()
        .map(|f| out.join(f))
        .collect();
    if let Err(e) = files.iter().try_for_each(|p| {
        guard_output(p, &inputs)?;
        check_writable(p)
    }) {
        if created {
            let _ = std::fs::remove_dir(out);
        }
        return Err(e);
    }
    let t0 = Instant::now();
    let mut reg = vv_fixed::DatapathRegistry::new();
    let setup = vv_pipeline::functional::Setup::new(&scene, &arch, &mut reg)?;
    check_items(&setup, &streams).map_err(|e| bad(trace, format!("corrupted trace: {e}")))?;
    let setup_s = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let mode = match inject {
        InjectArg::Recorded => Inject::Recorded,
        InjectArg::Eager => Inject::Eager,
    };
    // The progress bar (cycles and rate) on a terminal, as `run` shows it.
    let mut progress = crate::trace_args::Progress::new(
        !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
    );
    let mut observers: Vec<&mut dyn vv_sim::Observer<vv_cycle::msg::Msg>> = Vec::new();
    if let Some(p) = progress.as_mut() {
        observers.push(p);
    }
    let run = vv_cycle::replay::replay_with(&setup, &h.link, streams, mode, &mut observers);
    drop(observers);
    if let Some(p) = progress {
        p.bar.finish_and_clear();
    }
    let run = run.map_err(sim_failure)?;
    let cycle_s = t0.elapsed().as_secs_f64();
    let cfg = arch.algorithm;
    let creport = vv_cycle::report::CycleReport::new(
        &run,
        &arch.cycle,
        cfg.early_termination,
        cfg.uniform_segments,
    );
    run.image.write_png(&files[0])?;
    let report = ReplayReport {
        trace: TraceInfo {
            file: trace.display().to_string(),
            format_version: vvt::VERSION,
            bytes: bytes.len() as u64,
            scene: h.scene_name.clone(),
            arch: h.arch_name.clone(),
            overrides: h.overrides.clone(),
            link: h.link.clone(),
            streams: h.streams,
            items: h.items,
            captured_cycles: h.captured_cycles,
        },
        arch: arch_name,
        overrides: arch_args.set.clone(),
        ignored,
        inject,
        width: h.width,
        height: h.height,
        pixels: u64::from(h.width) * u64::from(h.height),
        cycles_vs_captured: run.cycles as i64 - h.captured_cycles as i64,
        cycle: creport,
        host: ReplayHost {
            wall_s: start.elapsed().as_secs_f64(),
            read_s,
            setup_s,
            cycle_s,
            cycles_per_s: run.cycles as f64 / cycle_s.max(1e-9),
        },
    };
    write_atomic(&files[1], &serde_json::to_string_pretty(&report)?)?;
    let c = &report.cycle;
    println!(
        "trace        {} ({} items on {} pipeline(s) of `{}`, {}x{}, captured {} cycles)",
        trace.display(),
        h.items,
        h.streams,
        h.link,
        h.width,
        h.height,
        h.captured_cycles
    );
    println!(
        "downstream   {} (inject {})",
        report.arch,
        match inject {
            InjectArg::Recorded => "recorded",
            InjectArg::Eager => "eager",
        }
    );
    if !report.ignored.is_empty() {
        println!(
            "ignored      {} field(s) of --arch fixed by the trace: {}",
            report.ignored.len(),
            report.ignored.join(", ")
        );
    }
    println!(
        "cycles       {} ({:+} vs captured; {:.1} fps at {} MHz)",
        c.cycles, report.cycles_vs_captured, c.fps, c.clock_mhz
    );
    println!(
        "host         {:.3} s (read {:.3} s, replay {:.3} s, {:.2} Mcycles/s)",
        report.host.wall_s,
        read_s,
        cycle_s,
        report.host.cycles_per_s / 1e6
    );
    println!("wrote        {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_are_leaf_paths() {
        let a = serde_json::json!({"cycle": {"a": 1, "b": {"c": 2}}, "d": 3});
        let b = serde_json::json!({"cycle": {"a": 1, "b": {"c": 5}}, "d": 4});
        let mut v = Vec::new();
        differing(&a, &b, "", &mut v);
        assert_eq!(v, vec!["cycle.b.c".to_string(), "d".to_string()]);
    }

    #[test]
    fn paths_under_allowed_prefixes() {
        let allowed = ["cycle.units.texture", "area"];
        assert!(under("cycle.units.texture.latency", &allowed));
        assert!(under("area", &allowed));
        assert!(!under("cycle.units.texture_x", &allowed));
        assert!(!under("cycle.pipelines", &allowed));
    }
}
