//! The `vvsim` command line: argument parsing and dispatch. Each command lives in its own
//! module (`cmd_*.rs`); `load.rs` reads the inputs, `io.rs` writes the outputs, `report.rs`
//! is the run report. Every failure ends the process with one line on stderr and an exit code
//! (`failure.rs`): 2 bad input, 3 the simulated hardware deadlocked, 4 a model bug.

mod alloc_count;
mod cmd_accuracy;
mod cmd_bench;
mod cmd_check;
mod cmd_compare;
mod cmd_merge;
mod cmd_render;
mod cmd_replay;
mod cmd_run;
mod cmd_sweep;
mod estimate;
mod failure;
mod fast;
mod html;
mod io;
mod load;
mod plots;
mod report;
mod simulate;
mod trace_args;

use clap::{Parser, Subcommand, ValueEnum};

/// The system allocator, counting each thread's allocations for `vvsim bench`.
#[global_allocator]
static ALLOCATOR: alloc_count::Counting = alloc_count::Counting;
use std::path::PathBuf;
use std::process::ExitCode;

use failure::{fail, Fail};

#[derive(Parser)]
#[command(
    name = "vvsim",
    version,
    about = "Cycle-level simulator of the Voxel-Volumes image generator"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
    /// Largest input file read (scene, architecture, sweep file, texture layer), MiB.
    #[arg(long, global = true, value_name = "MIB", default_value_t = 16)]
    max_input_mb: u64,
    /// Memory budget of a run: a size such as 512M, 4G or 1.5G, or `off`. A run whose
    /// estimated memory exceeds it is refused (exit 2) before anything is allocated. Default:
    /// half the machine's memory, at most 3/4 of `ulimit -v` (docs/RELIABILITY.md).
    #[arg(long, global = true, value_name = "SIZE")]
    memory_limit: Option<String>,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum Model {
    /// The float golden model (subdivision in f64).
    Float,
    /// The ground truth (world-space ray marching).
    Truth,
    /// The bit-true functional model (fixed point, per the arch file).
    Fixed,
}

/// The architecture of the fixed and cycle models: a file and field overrides.
#[derive(clap::Args, Clone)]
struct ArchArgs {
    /// Architecture file (RON) of the fixed model; the built-in baseline when absent.
    #[arg(long)]
    arch: Option<PathBuf>,
    /// Override one field of the architecture by its dotted path, e.g.
    /// `cycle.skips.texture_bypass=false`; VALUE is RON as in the file. Repeatable, applied in
    /// order, then the architecture is validated (docs/ARCHITECTURES.md).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<String>,
}

#[derive(clap::Args, Clone)]
struct SceneArgs {
    /// Scene file (RON); the built-in Figure 4 scene when absent.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Override the camera's image width.
    #[arg(long)]
    width: Option<u32>,
    /// Override the camera's image height.
    #[arg(long)]
    height: Option<u32>,
}

/// Algorithm parameters. Each flag overrides the arch file's `algorithm` section (the
/// built-in baseline's, equal to the golden model's defaults, when no --arch is given).
#[derive(clap::Args, Clone)]
struct GoldenArgs {
    /// Depth resolution: 2^BITS levels of screen depth [default: 12].
    #[arg(long)]
    depth_bits: Option<u32>,
    /// Transparency below which a pixel is done [default: 0.00390625].
    #[arg(long)]
    epsilon: Option<f64>,
    /// Turn ε early termination off.
    #[arg(long)]
    no_early_termination: bool,
    /// Turn uniform segments off (subdivide translucent interiors to the finest level).
    #[arg(long)]
    no_uniform_segments: bool,
    /// Level-of-detail bias of texture reads [default: 0].
    #[arg(long)]
    lod_bias: Option<f64>,
    /// Use one w per perturbation (at its centre) instead of bounding w over each node.
    #[arg(long)]
    w_centre: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Render a scene with one model; writes the PNG and, beside it, a .json of work counters.
    Render {
        #[command(flatten)]
        scene: SceneArgs,
        #[arg(long, value_enum, default_value_t = Model::Float)]
        model: Model,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        arch: ArchArgs,
        #[command(flatten)]
        golden: GoldenArgs,
    },
    /// Validate a scene or arch file: exit 0 when usable, 2 with a located message when not.
    /// A file is taken as an arch file with --arch, as a scene with --scene-file; else it is
    /// parsed as both and judged by the one that parses (or, when neither does, gets
    /// further). Builds no texture.
    Check {
        file: PathBuf,
        /// Validate FILE as an architecture file.
        #[arg(long, conflicts_with = "scene_file")]
        arch: bool,
        /// Validate FILE as a scene.
        #[arg(long)]
        scene_file: bool,
        /// Override one field of the architecture file by its dotted path before validating
        /// it, e.g. `cycle.pipelines=2` (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// With an architecture file: run the range analysis of every datapath on this scene
        /// with the bit-true model at a small size (the longer side 64 pixels) and print it;
        /// no image is written.
        #[arg(long)]
        scene: Option<PathBuf>,
    },
    /// Compare two PNG images of the same size: PSNR, max/mean error, SSIM.
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Write an error heatmap PNG: per pixel the largest channel difference, black (0)
        /// through red and yellow to white (16 or more 8-bit levels).
        #[arg(long)]
        heatmap: Option<PathBuf>,
    },
    /// The main job: render the scene with the float golden model and the ground truth into
    /// OUT, with the images, the resolved configuration and a report.
    Run {
        #[command(flatten)]
        scene: SceneArgs,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Skip the (slow) ground truth.
        #[arg(long)]
        no_truth: bool,
        /// Render even when a datapath overflows on this scene and camera (the up-front
        /// check, docs/FIXED_POINT.md "Stability over cameras"); without it such a run is
        /// refused with exit code 2.
        #[arg(long)]
        allow_overflow: bool,
        #[command(flatten)]
        arch: ArchArgs,
        #[command(flatten)]
        golden: GoldenArgs,
        #[command(flatten)]
        trace: trace_args::TraceArgs,
        #[command(flatten)]
        speed: simulate::SpeedArgs,
        #[command(flatten)]
        fast: fast::FastArgs,
    },
    /// Replay a captured trace (`vvsim run --capture LINK --trace-out FILE`): the units
    /// downstream of its link, driven by the recorded items alone, into OUT/image.png and
    /// OUT/report.json. --arch and --set change only those units, their links and the clock;
    /// the rest is the trace's (docs/TRACES.md).
    Replay {
        /// The trace file (`.vvt`).
        trace: PathBuf,
        #[command(flatten)]
        arch: ArchArgs,
        /// Output folder.
        #[arg(long, default_value = "out/replay")]
        out: PathBuf,
        /// When recorded items are pushed: at their recorded cycle, pushed back by
        /// back-pressure (gaps kept), or as fast as the link accepts them.
        #[arg(long, value_enum, default_value_t = cmd_replay::InjectArg::Recorded)]
        inject: cmd_replay::InjectArg,
        /// No progress bar (it is only shown when stderr is a terminal anyway).
        #[arg(long)]
        quiet: bool,
    },
    /// The simulator's own speed per shipped scene and model (docs/PERFORMANCE.md).
    Bench(cmd_bench::BenchArgs),
    /// The simulator's run time against its cycle error: per shipped scene × architecture,
    /// the full cycle model, `run --estimate bound` and `run --sample F --seed S` at several
    /// fractions and seeds; writes OUT/accuracy.md, .json and a plot (docs/PERFORMANCE.md,
    /// "Fast modes").
    Accuracy(cmd_accuracy::AccuracyArgs),
    /// Run every point of a sweep file (configs/sweeps/*.ron) into DIR/points/ID/, then
    /// write results.csv, results.json, pareto.csv, plots and report.md (docs/EXPLORATION.md).
    /// Resumes a folder made by the same sweep file; exit code 5 when some points failed.
    Sweep {
        /// The sweep file (RON).
        file: PathBuf,
        /// Output folder [default: out/sweeps/STEM].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Points run in parallel (results are identical for every value).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Print the point ids (of the shard, with --shard), one per line, and run nothing.
        #[arg(long)]
        list: bool,
        /// Run exactly this point (repeatable).
        #[arg(long = "point", value_name = "ID")]
        point: Vec<String>,
        /// Run the points whose index ≡ I−1 mod N; default: from SLURM_ARRAY_TASK_ID,
        /// SLURM_ARRAY_TASK_COUNT and SLURM_ARRAY_TASK_MIN when they are set.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
    },
    /// Gather the points of several folders of one sweep (shards, a crashed run and its
    /// resume) into one folder and table; refuses disagreeing duplicates, lists missing points.
    Merge {
        /// Sweep folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// The merged folder (may be one of DIRS).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Longest error line printed, characters (a message quoting a huge input is cut).
const MAX_ERROR_LINE: usize = 2000;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            if !e.use_stderr() {
                let _ = e.print(); // --help, --version
                return ExitCode::SUCCESS;
            }
            eprintln!("{}", usage_error(&e.render().to_string()));
            return ExitCode::from(failure::EXIT_BAD_INPUT);
        }
    };
    failure::install_interrupt_handler();
    vv_scene::input::set_input_limit(cli.max_input_mb.saturating_mul(1 << 20));
    let result =
        load::set_memory_limit(cli.memory_limit.as_deref()).and_then(|()| dispatch(cli.cmd));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Fail { msg, code }) => {
            let line = msg.lines().collect::<Vec<_>>().join(" ");
            let line = match line.char_indices().nth(MAX_ERROR_LINE) {
                Some((i, _)) => format!("{}… (cut)", &line[..i]),
                None => line,
            };
            eprintln!("error: {line}");
            ExitCode::from(code)
        }
    }
}

/// A command-line error as clap renders it (error, tip, usage, hint), cut to two lines: the
/// error and where to read more.
fn usage_error(rendered: &str) -> String {
    // The error line, with the indented lines that complete it (clap lists missing
    // arguments below "...were not provided:").
    let mut lines = rendered.lines().skip_while(|l| l.trim().is_empty());
    let mut first = lines
        .next()
        .unwrap_or("error: bad command line")
        .to_string();
    for l in lines {
        if !l.starts_with(' ') || l.trim().is_empty() || l.trim_start().starts_with("tip:") {
            break;
        }
        first.push(' ');
        first.push_str(l.trim());
    }
    let cmd = rendered
        .lines()
        .find_map(|l| l.strip_prefix("Usage: "))
        .map(|u| {
            u.split_whitespace()
                .take_while(|w| !w.starts_with('[') && !w.starts_with('<') && !w.starts_with('-'))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .filter(|c| !c.is_empty())
        .unwrap_or_else(|| "vvsim".into());
    format!("{first}\nFor more information, try '{cmd} --help'.")
}

fn dispatch(cmd: Cmd) -> Result<(), Fail> {
    match cmd {
        Cmd::Render {
            scene,
            model,
            out,
            arch,
            golden,
        } => cmd_render::render(&scene, model, &out, &arch, &golden),
        Cmd::Check {
            file,
            arch,
            scene_file,
            set,
            scene,
        } => {
            let kind = match (arch, scene_file) {
                (true, _) => Some(cmd_check::Kind::Arch),
                (_, true) => Some(cmd_check::Kind::Scene),
                _ => None,
            };
            cmd_check::check(&file, kind, &set, scene.as_deref())
        }
        Cmd::Compare {
            a,
            b,
            json,
            heatmap,
        } => cmd_compare::compare(&a, &b, json, heatmap.as_deref()),
        Cmd::Run {
            scene,
            out,
            no_truth,
            allow_overflow,
            arch,
            golden,
            mut trace,
            speed,
            fast,
        } => {
            fast::check_exclusive(&fast, &trace)?;
            trace.inputs = Box::new(trace_args::RunInputs {
                scene: scene.scene.clone(),
                arch: arch.arch.clone(),
                overrides: arch.set.clone(),
            });
            trace_args::install(trace);
            simulate::install(speed);
            cmd_run::run(
                &scene,
                &out,
                no_truth,
                allow_overflow,
                &arch,
                &golden,
                &fast,
            )
        }
        Cmd::Replay {
            trace,
            arch,
            out,
            inject,
            quiet,
        } => cmd_replay::replay(&trace, &arch, &out, inject, quiet),
        Cmd::Sweep {
            file,
            out,
            jobs,
            list,
            point,
            shard,
        } => cmd_sweep::sweep(&cmd_sweep::SweepArgs {
            file,
            out,
            jobs,
            list,
            points: point,
            shard,
        }),
        Cmd::Merge { dirs, out } => cmd_merge::merge(&dirs, &out),
        Cmd::Bench(a) => cmd_bench::bench(&a),
        Cmd::Accuracy(a) => cmd_accuracy::accuracy(&a),
    }
}
