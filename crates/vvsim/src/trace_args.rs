//! The views of a cycle-model run: `--vcd FILE` (waveforms), `--perfetto FILE` (timeline),
//! `--window START..END`, the size cap, the progress bar (`--quiet`) and the captured trace
//! (`--capture LINK --trace-out FILE`, replayed by `vvsim replay`). All of them are engine
//! observers (`vv_sim::observe`), attached by [`run_cycle`]; none changes a cycle or a pixel.
//! Formats: `docs/TRACES.md`.

use crate::{fail, Fail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;
use vv_cycle::msg::Msg;
use vv_cycle::CycleRun;
use vv_pipeline::functional::Setup;
use vv_sim::{Interest, Observer, SimError};
use vv_trace::perfetto::PerfettoWriter;
use vv_trace::vcd::{VcdWriter, Written};
use vv_trace::Window;

/// Default cap of a trace file written without `--window`, in MB (10^6 bytes).
pub(crate) const DEFAULT_CAP_MB: u64 = 256;

/// Cycles between two progress-bar updates.
const PROGRESS_EVERY: u64 = 16_384;

/// Default cycles between two samples of the links' occupancy (`occupancy.svg`).
pub(crate) const DEFAULT_SAMPLE_EVERY: u64 = 1_000;

/// One leaf in this many (by a hash of its pixel and depth) gets a Perfetto flow arrow.
pub(crate) const FLOW_EVERY: u64 = 512;

/// Views of the cycle model (`vvsim run`).
#[derive(clap::Args, Clone, Debug, Default)]
pub(crate) struct TraceArgs {
    /// Write a VCD waveform of the cycle model: per unit its state each cycle, per link its
    /// occupancy, pushes and pops (docs/TRACES.md). Opens in GTKWave and Surfer.
    #[arg(long, value_name = "FILE")]
    pub(crate) vcd: Option<PathBuf>,
    /// Write a Perfetto / Chrome trace-event JSON timeline of the cycle model: busy and
    /// stalled slices per unit, link occupancy counters (docs/TRACES.md).
    #[arg(long, value_name = "FILE")]
    pub(crate) perfetto: Option<PathBuf>,
    /// Only cycles START..END (END exclusive; either may be left out) go into --vcd and
    /// --perfetto. Without it a trace file larger than --trace-cap-mb is refused (exit 2).
    #[arg(long, value_name = "START..END", value_parser = parse_window)]
    pub(crate) window: Option<Window>,
    /// Largest trace file written without --window, in MB.
    #[arg(long, value_name = "MB", default_value_t = DEFAULT_CAP_MB)]
    pub(crate) trace_cap_mb: u64,
    /// Cycles between two samples of every link's occupancy, drawn in occupancy.svg.
    #[arg(long, value_name = "CYCLES", default_value_t = DEFAULT_SAMPLE_EVERY,
          value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) sample_every: u64,
    /// No progress bar (it is only shown when stderr is a terminal anyway).
    #[arg(long, short)]
    pub(crate) quiet: bool,
    /// Record every item that crosses LINK (named by its two units, without the pipeline
    /// prefix: `subdivision->texture`, `texture->shader` or `shader->accumulator`; every
    /// pipeline's) into --trace-out, for `vvsim replay` (docs/TRACES.md).
    #[arg(long, value_name = "LINK", requires = "trace_out", value_parser = parse_capture)]
    pub(crate) capture: Option<String>,
    /// The captured trace file (`.vvt`) of --capture.
    #[arg(long, value_name = "FILE", requires = "capture")]
    pub(crate) trace_out: Option<PathBuf>,
    /// What the run reads, for the trace's header (set by the command, not a flag).
    #[arg(skip)]
    pub(crate) inputs: Box<RunInputs>,
}

/// The files and overrides of the run being traced (the header of a captured trace).
#[derive(Clone, Debug, Default)]
pub(crate) struct RunInputs {
    /// The scene file (None: the built-in scene).
    pub(crate) scene: Option<PathBuf>,
    /// The architecture file (None: the built-in baseline).
    pub(crate) arch: Option<PathBuf>,
    /// The `--set` options, as given.
    pub(crate) overrides: Vec<String>,
}

fn parse_capture(s: &str) -> Result<String, String> {
    vv_cycle::capture::Capture::new(s, 0).map(|_| s.to_string())
}

fn parse_window(s: &str) -> Result<Window, String> {
    vv_sim::observe::parse_window(s).map(|(start, end)| Window { start, end })
}

/// The views asked for by the command being run; taken by the next [`run_cycle`].
static ACTIVE: Mutex<Option<TraceArgs>> = Mutex::new(None);

/// Sets the views of the next cycle-model run of this process.
pub(crate) fn install(args: TraceArgs) {
    *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = Some(args);
}

/// What the maps and plots of `vvsim run` need from the cycle model beyond its report
/// (`plots.rs`), kept by the last [`run_cycle`] that had views installed.
pub(crate) struct RunViews {
    /// Per pixel, the cycle its final value was written (0: never), `CycleRun::completion`.
    pub(crate) completion: Vec<u64>,
    /// The engine's samples (every `sample_every` cycles).
    pub(crate) samples: Vec<vv_sim::Sample>,
    pub(crate) sample_every: u64,
    /// Link names and capacities (words), in the samples' order.
    pub(crate) links: Vec<(String, u32)>,
    pub(crate) cycles: u64,
}

static VIEWS: Mutex<Option<RunViews>> = Mutex::new(None);

/// The views of the last cycle-model run with views installed (taken).
pub(crate) fn take_views() -> Option<RunViews> {
    VIEWS.lock().unwrap_or_else(|e| e.into_inner()).take()
}

/// The flow key of an item: leaves by pixel, depth and kind.
fn leaf_key(m: &Msg) -> Option<u64> {
    match m {
        Msg::Work(w) => Some(match w.leaf {
            vv_pipeline::functional::Leaf::Segment { pixel, z2a, .. } => {
                ((pixel as u64) << 33) | (z2a << 1)
            }
            vv_pipeline::functional::Leaf::Hit { pixel, z2, .. } => {
                ((pixel as u64) << 33) | (z2 << 1) | 1
            }
        }),
        _ => None,
    }
}

/// Runs the cycle model with the installed views (none when nothing was installed: then it
/// is `vv_cycle::run`), writes the trace files and maps engine errors with `sim_error`.
pub(crate) fn run_cycle(
    setup: &Setup<'_>,
    sim_error: fn(SimError) -> Fail,
) -> Result<CycleRun, Fail> {
    let args = ACTIVE.lock().unwrap_or_else(|e| e.into_inner()).take();
    let Some(args) = args else {
        return vv_cycle::run(setup).map_err(sim_error);
    };
    let clock = setup.arch.cycle.clock_mhz;
    let title = format!(
        "cycle model, {}x{}, {} pipeline(s)",
        setup.width, setup.height, setup.arch.cycle.pipelines
    );
    let (window, cap) = match args.window {
        Some(w) => (w, u64::MAX),
        None => (Window::ALL, args.trace_cap_mb.saturating_mul(1_000_000)),
    };
    let open = |p: &Path| -> Result<BufWriter<File>, Fail> {
        let tmp = vv_scene::frame::tmp_path(p);
        // Removed by the Ctrl-C handler if the run is interrupted.
        vv_scene::frame::pending().tmp_files.push(tmp.clone());
        File::create(&tmp)
            .map(|f| BufWriter::with_capacity(1 << 20, f))
            .map_err(|e| fail(format!("{}: {e}", p.display())))
    };
    let mut vcd = match &args.vcd {
        Some(p) => Some(VcdWriter::new(open(p)?, window, cap, clock, &title)),
        None => None,
    };
    let mut perfetto = match &args.perfetto {
        Some(p) => Some(
            PerfettoWriter::new(open(p)?, window, cap, clock, &title)
                .with_flows(leaf_key, FLOW_EVERY),
        ),
        None => None,
    };
    let mut capture = match (&args.capture, &args.trace_out) {
        (Some(link), Some(p)) => {
            let inputs: Vec<&Path> = args
                .inputs
                .scene
                .iter()
                .chain(&args.inputs.arch)
                .map(PathBuf::as_path)
                .collect();
            crate::io::guard_output(p, &inputs)?;
            crate::io::check_writable(p)?;
            Some(vv_cycle::capture::Capture::new(link, setup.pixels()).map_err(fail)?)
        }
        _ => None,
    };
    let mut progress = Progress::new(!args.quiet && std::io::stderr().is_terminal());
    let mut observers: Vec<&mut dyn Observer<Msg>> = Vec::new();
    if let Some(c) = capture.as_mut() {
        observers.push(c);
    }
    if let Some(v) = vcd.as_mut() {
        observers.push(v);
    }
    if let Some(p) = perfetto.as_mut() {
        observers.push(p);
    }
    if let Some(p) = progress.as_mut() {
        observers.push(p);
    }
    let run = vv_cycle::run_sampled(setup, &mut observers, Some(args.sample_every));
    drop(observers);
    if let Some(p) = progress {
        p.bar.finish_and_clear();
    }
    let mut run = match run {
        Ok(r) => r,
        Err(e) => {
            for p in args.vcd.iter().chain(&args.perfetto) {
                let _ = std::fs::remove_file(vv_scene::frame::tmp_path(p));
            }
            return Err(sim_error(e));
        }
    };
    *VIEWS.lock().unwrap_or_else(|e| e.into_inner()) = Some(RunViews {
        completion: std::mem::take(&mut run.completion),
        samples: std::mem::take(&mut run.samples),
        sample_every: args.sample_every,
        links: run
            .stats
            .fifos
            .iter()
            .map(|f| (f.name.clone(), f.capacity))
            .collect(),
        cycles: run.cycles,
    });
    let mut result = Ok(());
    if let (Some(w), Some(p)) = (vcd, &args.vcd) {
        result = result.and(settle(p, "--vcd", w.finish(), args.trace_cap_mb));
    }
    if let (Some(w), Some(p)) = (perfetto, &args.perfetto) {
        result = result.and(settle(p, "--perfetto", w.finish(), args.trace_cap_mb));
    }
    if let (Some(c), Some(p)) = (capture, &args.trace_out) {
        result = result.and(write_capture(setup, &args.inputs, &c, p));
    }
    result.map(|()| run)
}

/// Writes a finished capture with its header, atomically.
fn write_capture(
    setup: &Setup<'_>,
    inputs: &RunInputs,
    c: &vv_cycle::capture::Capture,
    path: &Path,
) -> Result<(), Fail> {
    if let Some(item) = &c.unencodable {
        return Err(crate::failure::Fail {
            msg: format!("model bug: --capture met an item the trace format cannot hold: {item}"),
            code: crate::failure::EXIT_MODEL_BUG,
        });
    }
    let (scene_name, scene_base, scene_src) = match &inputs.scene {
        Some(p) => (
            p.display().to_string(),
            p.parent()
                .map_or(String::new(), |b| b.display().to_string()),
            std::fs::read_to_string(p).map_err(|e| fail(format!("{}: {e}", p.display())))?,
        ),
        None => (
            crate::load::DEFAULT_SCENE_NAME.to_string(),
            String::new(),
            crate::load::DEFAULT_SCENE.to_string(),
        ),
    };
    let arch_ron = ron::ser::to_string_pretty(&setup.arch, ron::ser::PrettyConfig::default())?;
    // The trace must give replay exactly this architecture back.
    if vv_pipeline::ArchConfig::parse(&arch_ron, "<trace>")
        .ok()
        .as_ref()
        != Some(&setup.arch)
    {
        return Err(crate::failure::Fail {
            msg: "model bug: the architecture does not survive its RON round trip".into(),
            code: crate::failure::EXIT_MODEL_BUG,
        });
    }
    let header = vv_cycle::vvt::Header {
        scene_name,
        scene_base,
        scene_src,
        width: setup.width,
        height: setup.height,
        arch_name: inputs
            .arch
            .as_ref()
            .map_or(crate::load::DEFAULT_ARCH_NAME.to_string(), |p| {
                p.display().to_string()
            }),
        arch_ron,
        overrides: inputs.overrides.clone(),
        link: String::new(),
        streams: 0,
        captured_cycles: 0,
        items: 0,
        body_bytes: 0,
    };
    let bytes = c.file(header);
    let tmp = vv_scene::frame::tmp_path(path);
    std::fs::write(&tmp, &bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            fail(format!("--trace-out {}: {e}", path.display()))
        })?;
    println!(
        "capture      {} items on {} pipeline(s) into {} ({:.1} kB)",
        c.items(),
        c.streams(),
        path.display(),
        bytes.len() as f64 / 1e3
    );
    Ok(())
}

/// Renames a finished trace into place, or removes it and says why not.
fn settle(
    path: &Path,
    flag: &str,
    finished: std::io::Result<(Option<BufWriter<File>>, Written)>,
    cap_mb: u64,
) -> Result<(), Fail> {
    let tmp = vv_scene::frame::tmp_path(path);
    vv_scene::frame::pending().tmp_files.retain(|t| t != &tmp);
    let err = |msg: String| {
        let _ = std::fs::remove_file(&tmp);
        Err(fail(format!("{flag} {}: {msg}", path.display())))
    };
    match finished {
        Ok((w, written)) => {
            drop(w);
            if written.over_cap {
                return err(cap_message(written, cap_mb));
            }
            std::fs::rename(&tmp, path).map_err(|e| fail(format!("{}: {e}", path.display())))
        }
        Err(e) => err(e.to_string()),
    }
}

fn cap_message(w: Written, cap_mb: u64) -> String {
    let per_cycle = w.bytes as f64 / w.cycles.max(1) as f64;
    let fits = (cap_mb as f64 * 1e6 / per_cycle.max(1e-9)) as u64;
    format!(
        "the trace would be {:.1} MB for {} cycles, over the {cap_mb} MB cap; not written: pass \
         --window START..END (about {:.0} bytes per cycle, so e.g. --window 0..{fits} fits) or \
         a larger --trace-cap-mb",
        w.bytes as f64 / 1e6,
        w.cycles,
        per_cycle
    )
}

/// The cycle model's progress bar: cycles simulated and the rate, updated every
/// [`PROGRESS_EVERY`] cycles from the engine's cycle hook (nothing per tick or per item).
pub(crate) struct Progress {
    pub(crate) bar: ProgressBar,
    next: u64,
}

impl Progress {
    pub(crate) fn new(show: bool) -> Option<Progress> {
        if !show {
            return None;
        }
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} cycle model  {human_pos} cycles  {per_sec}  {elapsed}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.enable_steady_tick(Duration::from_millis(200));
        Some(Progress { bar, next: 0 })
    }
}

impl Observer<Msg> for Progress {
    fn interest(&self) -> Interest {
        Interest {
            cycles: true,
            ..Interest::NONE
        }
    }

    #[inline]
    fn cycle(&mut self, now: u64) {
        if now >= self.next {
            self.bar.set_position(now);
            self.next = now + PROGRESS_EVERY;
        }
    }

    fn end(&mut self, cycles: u64) {
        self.bar.set_position(cycles);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_parse() {
        assert_eq!(parse_window("1..5"), Ok(Window { start: 1, end: 5 }));
        assert!(parse_window("5..1").is_err());
    }

    #[test]
    fn the_cap_message_gives_the_estimate_and_a_window_that_fits() {
        let m = cap_message(
            Written {
                bytes: 600_000_000,
                over_cap: true,
                cycles: 1_000_000,
            },
            256,
        );
        assert!(m.contains("600.0 MB"), "{m}");
        assert!(m.contains("--window 0..426666"), "{m}");
    }
}
