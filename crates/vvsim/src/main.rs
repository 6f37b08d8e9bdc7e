//! The `vvsim` command line: argument parsing and wiring only. Every user error ends the
//! process with exit code 2 and one line saying what and where.

use clap::{Parser, Subcommand, ValueEnum};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use vv_pipeline::ArchConfig;
use vv_ref::GoldenConfig;
use vv_scene::{Frame, Scene};
use vv_truth::TruthConfig;

/// The built-in default scene (the paper's Figure 4), so `vvsim run` needs no file.
const DEFAULT_SCENE: &str = include_str!("../../../configs/scenes/figure4.ron");
const DEFAULT_SCENE_NAME: &str = "<built-in figure4.ron>";
/// The built-in default architecture.
const DEFAULT_ARCH_NAME: &str = "<built-in baseline.ron>";

#[derive(Parser)]
#[command(
    name = "vvsim",
    version,
    about = "Cycle-level simulator of the Voxel-Volumes image generator"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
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
    /// A file is taken as an arch file with --arch, or when it has a `datapath:` key.
    Check {
        file: PathBuf,
        /// Validate FILE as an architecture file.
        #[arg(long)]
        arch: bool,
        /// Override one field of the architecture file by its dotted path before validating
        /// it, e.g. `cycle.pipelines=2` (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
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
        #[command(flatten)]
        arch: ArchArgs,
        #[command(flatten)]
        golden: GoldenArgs,
    },
}

/// A user-facing failure: one line and an exit code (2: bad input; 3: the simulated
/// hardware deadlocked).
struct Fail {
    msg: String,
    code: u8,
}

/// A bad-input failure (exit code 2).
fn fail(msg: String) -> Fail {
    Fail { msg, code: 2 }
}

impl<E: std::fmt::Display> From<E> for Fail {
    fn from(e: E) -> Self {
        Fail {
            msg: e.to_string(),
            code: 2,
        }
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match dispatch(cli.cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Fail { msg, code }) => {
            eprintln!("error: {}", msg.lines().collect::<Vec<_>>().join(" "));
            ExitCode::from(code)
        }
    }
}

fn dispatch(cmd: Cmd) -> Result<(), Fail> {
    match cmd {
        Cmd::Render {
            scene,
            model,
            out,
            arch,
            golden,
        } => render(&scene, model, &out, &arch, &golden),
        Cmd::Check { file, arch, set } => {
            let is_arch = arch
                || std::fs::read_to_string(&file)
                    .map(|s| looks_like_arch(&s))
                    .unwrap_or(false);
            if is_arch {
                ArchConfig::load(&file)?.with_overrides(&set)?;
            } else {
                if let Some(s) = set.first() {
                    return Err(fail(format!(
                        "--set {s}: {} is a scene; --set overrides fields of an architecture file (check --arch FILE)",
                        file.display()
                    )));
                }
                Scene::load(&file)?;
            }
            if set.is_empty() {
                println!("{}: ok", file.display());
            } else {
                println!("{} with --set {}: ok", file.display(), set.join(" --set "));
            }
            Ok(())
        }
        Cmd::Compare {
            a,
            b,
            json,
            heatmap,
        } => compare(&a, &b, json, heatmap.as_deref()),
        Cmd::Run {
            scene,
            out,
            no_truth,
            arch,
            golden,
        } => run(&scene, &out, no_truth, &arch, &golden),
    }
}

fn load_scene(args: &SceneArgs) -> Result<Scene, Fail> {
    let size = match (args.width, args.height) {
        (None, None) => None,
        (w, h) => {
            for (name, v) in [("--width", w), ("--height", h)] {
                if let Some(v) = v {
                    if v == 0 || v > vv_scene::MAX_RESOLUTION {
                        return Err(fail(format!(
                            "{name} {v}: must be in 1..={}",
                            vv_scene::MAX_RESOLUTION
                        )));
                    }
                }
            }
            Some((w, h))
        }
    };
    let (src, name, base) = match &args.scene {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| fail(format!("{}: {e}", p.display())))?,
            p.display().to_string(),
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (
            DEFAULT_SCENE.to_string(),
            DEFAULT_SCENE_NAME.to_string(),
            PathBuf::new(),
        ),
    };
    // Resolve a one-sided override against the file's own size.
    let size = match size {
        None => None,
        Some((w, h)) => {
            let def = vv_scene::parse_def(&src, &name)?;
            Some((
                w.unwrap_or(def.camera.width),
                h.unwrap_or(def.camera.height),
            ))
        }
    };
    Ok(Scene::parse(&src, &name, &base, size)?)
}

/// Whether a config text is an arch file (it has a `datapath:` key outside comments).
fn looks_like_arch(src: &str) -> bool {
    src.lines().any(|l| {
        let code = l.split("//").next().unwrap_or("");
        code.trim_start().starts_with("datapath:") || code.contains("(datapath:")
    })
}

/// The architecture: the file given, or the built-in baseline, with the `--set` overrides
/// applied and validated.
fn load_arch(args: &ArchArgs) -> Result<(ArchConfig, String), Fail> {
    let (arch, name) = match &args.arch {
        Some(p) => (ArchConfig::load(p)?, p.display().to_string()),
        None => (ArchConfig::baseline(), DEFAULT_ARCH_NAME.to_string()),
    };
    Ok((arch.with_overrides(&args.set)?, name))
}

/// The algorithm parameters: `base` (an arch file's) overridden by the flags given.
fn golden_config(base: GoldenConfig, a: &GoldenArgs) -> Result<GoldenConfig, Fail> {
    let depth_bits = a.depth_bits.unwrap_or(base.depth_bits);
    let epsilon = a.epsilon.unwrap_or(base.epsilon);
    let lod_bias = a.lod_bias.unwrap_or(base.lod_bias);
    if depth_bits == 0 || depth_bits > 24 {
        return Err(fail(format!(
            "--depth-bits {depth_bits}: must be in 1..=24"
        )));
    }
    if !(epsilon.is_finite() && (0.0..1.0).contains(&epsilon)) {
        return Err(fail(format!("--epsilon {epsilon}: must be in [0, 1)")));
    }
    if !lod_bias.is_finite() {
        return Err(fail("--lod-bias must be finite".into()));
    }
    Ok(GoldenConfig {
        depth_bits,
        epsilon,
        early_termination: base.early_termination && !a.no_early_termination,
        uniform_segments: base.uniform_segments && !a.no_uniform_segments,
        lod_bias,
        w_mode: if a.w_centre {
            vv_ref::WMode::Centre
        } else {
            base.w_mode
        },
    })
}

/// The arch with its algorithm section replaced by the resolved one, re-validated (a flag can
/// make ε unrepresentable in the arch's transparency format).
fn fixed_arch(arch: &ArchConfig, cfg: GoldenConfig) -> Result<ArchConfig, Fail> {
    let a = ArchConfig {
        algorithm: cfg,
        ..arch.clone()
    };
    a.validate().map_err(|e| {
        fail(format!(
            "{}: {} (after command-line overrides)",
            vv_scene::locate::path_string(&e.path),
            e.msg
        ))
    })?;
    Ok(a)
}

/// Refuses to write an output over the scene it was made from.
fn guard_output(out: &Path, inputs: &[&Path]) -> Result<(), Fail> {
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    if let Some(o) = canon(out) {
        if inputs.iter().any(|i| canon(i).as_ref() == Some(&o)) {
            return Err(fail(format!(
                "{}: refusing to overwrite an input file",
                out.display()
            )));
        }
    }
    Ok(())
}

/// Writes text atomically: a temporary sibling, then a rename.
fn write_atomic(path: &Path, text: &str) -> Result<(), Fail> {
    let tmp = vv_scene::frame::tmp_path(path);
    std::fs::write(&tmp, text).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    Ok(())
}

#[derive(Serialize)]
struct RenderReport<'a, C: Serialize> {
    model: &'static str,
    scene: String,
    /// The `--set` options applied to the architecture, as given.
    overrides: &'a [String],
    width: u32,
    height: u32,
    wall_s: f64,
    counters: C,
}

fn render(
    args: &SceneArgs,
    model: Model,
    out: &Path,
    arch_args: &ArchArgs,
    g: &GoldenArgs,
) -> Result<(), Fail> {
    if out.extension().and_then(|e| e.to_str()) != Some("png") {
        return Err(fail(format!("--out {}: must end in .png", out.display())));
    }
    let inputs: Vec<&Path> = args.scene.iter().map(PathBuf::as_path).collect();
    guard_output(out, &inputs)?;
    let json_path = out.with_extension("json");
    guard_output(&json_path, &inputs)?;
    let (arch, arch_name) = load_arch(arch_args)?;
    let overrides = arch_args.set.as_slice();
    let scene = load_scene(args)?;
    let cfg = golden_config(arch.algorithm, g)?;
    let name = args
        .scene
        .as_ref()
        .map_or(DEFAULT_SCENE_NAME.to_string(), |p| p.display().to_string());
    let start = Instant::now();
    let (w, h) = (scene.camera.width, scene.camera.height);
    let json = match model {
        Model::Float => {
            let r = vv_ref::render(&scene, &cfg);
            r.image.write_png(out)?;
            serde_json::to_string_pretty(&RenderReport {
                model: "float",
                scene: name,
                overrides,
                width: w,
                height: h,
                wall_s: start.elapsed().as_secs_f64(),
                counters: r.counters,
            })?
        }
        Model::Truth => {
            let r = vv_truth::render(&scene, &TruthConfig::default());
            r.image.write_png(out)?;
            serde_json::to_string_pretty(&RenderReport {
                model: "truth",
                scene: name,
                overrides,
                width: w,
                height: h,
                wall_s: start.elapsed().as_secs_f64(),
                counters: r.counters,
            })?
        }
        Model::Fixed => {
            let arch = fixed_arch(&arch, cfg)?;
            let r = vv_pipeline::render(&scene, &arch)?;
            r.image.write_png(out)?;
            #[derive(Serialize)]
            struct FixedReport<'a> {
                model: &'static str,
                scene: String,
                arch: String,
                overrides: &'a [String],
                width: u32,
                height: u32,
                wall_s: f64,
                counters: &'a vv_ref::Counters,
                fixed_point: vv_pipeline::functional::FixedPointSummary,
            }
            serde_json::to_string_pretty(&FixedReport {
                model: "fixed",
                scene: name,
                arch: arch_name,
                overrides,
                width: w,
                height: h,
                wall_s: start.elapsed().as_secs_f64(),
                counters: &r.counters,
                fixed_point: r.summary(),
            })?
        }
    };
    write_atomic(&json_path, &json)?;
    println!("wrote {} and {}", out.display(), json_path.display());
    Ok(())
}

fn read_png(p: &Path) -> Result<image::RgbImage, Fail> {
    Ok(image::open(p)
        .map_err(|e| fail(format!("{}: {e}", p.display())))?
        .to_rgb8())
}

/// Per pixel, the largest channel difference of two 8-bit RGB images, colour-mapped:
/// black (0) → red → yellow → white (16 levels or more).
fn heatmap_rgb(a: &[u8], b: &[u8]) -> Vec<u8> {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .flat_map(|(p, q)| {
            let d = (0..3).map(|k| p[k].abs_diff(q[k])).max().unwrap_or(0);
            ramp(d as f64 / 16.0)
        })
        .collect()
}

fn write_heatmap(path: &Path, a: &[u8], b: &[u8], w: u32, h: u32) -> Result<(), Fail> {
    let img = image::RgbImage::from_raw(w, h, heatmap_rgb(a, b))
        .ok_or_else(|| fail("heatmap size mismatch".into()))?;
    let tmp = vv_scene::frame::tmp_path(path);
    img.save_with_format(&tmp, image::ImageFormat::Png)
        .map_err(|e| fail(format!("{}: {e}", path.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    Ok(())
}

fn compare(a: &Path, b: &Path, json: bool, heatmap: Option<&Path>) -> Result<(), Fail> {
    let (ia, ib) = (read_png(a)?, read_png(b)?);
    if ia.dimensions() != ib.dimensions() {
        return Err(fail(format!(
            "{} is {}×{} but {} is {}×{}",
            a.display(),
            ia.width(),
            ia.height(),
            b.display(),
            ib.width(),
            ib.height()
        )));
    }
    let e = vv_report::compare(
        ia.as_raw(),
        ib.as_raw(),
        ia.width() as usize,
        ia.height() as usize,
    );
    if let Some(hm) = heatmap {
        if hm.extension().and_then(|e| e.to_str()) != Some("png") {
            return Err(fail(format!(
                "--heatmap {}: must end in .png",
                hm.display()
            )));
        }
        guard_output(hm, &[a, b])?;
        write_heatmap(hm, ia.as_raw(), ib.as_raw(), ia.width(), ia.height())?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        println!(
            "psnr {:.2} dB  max {}  mean {:.3}  ssim {:.4}  >1: {:.2}%  >4: {:.2}%",
            e.psnr_db,
            e.max_abs,
            e.mean_abs,
            e.ssim,
            e.frac_over_1 * 100.0,
            e.frac_over_4 * 100.0
        );
    }
    Ok(())
}

fn error_between(a: &Frame, b: &Frame) -> vv_report::ImageError {
    vv_report::compare(
        &a.to_rgb8(),
        &b.to_rgb8(),
        a.width as usize,
        a.height as usize,
    )
}

#[derive(Serialize)]
struct RunReport {
    scene: String,
    arch: String,
    /// The `--set` options applied to the architecture, as given.
    overrides: Vec<String>,
    width: u32,
    height: u32,
    pixels: u64,
    #[serde(flatten)]
    cycle: vv_cycle::report::CycleReport,
    fixed_point: vv_pipeline::functional::FixedPointSummary,
    error: ErrorReport,
    /// The cycle model's image equals the bit-true functional model's, bit for bit.
    bit_exact_vs_functional: bool,
    /// Work of the untimed models.
    models: Models,
    host: Host,
}

#[derive(Serialize)]
struct Models {
    float: vv_ref::Counters,
    fixed: vv_ref::Counters,
    truth: Option<vv_truth::Counters>,
}

#[derive(Serialize)]
struct ErrorReport {
    fixed_vs_float: vv_report::ImageError,
    float_vs_truth: Option<vv_report::ImageError>,
    /// The cycle model against the float golden model (equals fixed_vs_float when bit exact).
    cycle_vs_float: vv_report::ImageError,
}

#[derive(Serialize)]
struct Host {
    /// Wall-clock seconds of the whole run.
    wall_s: f64,
    cycle_s: f64,
    fixed_s: f64,
    float_s: f64,
    truth_s: Option<f64>,
    /// Simulated cycles per host second (cycle model).
    cycles_per_s: f64,
    /// Host time over simulated time at clock_mhz.
    slowdown: f64,
}

/// Runs the cycle model; a deadlock is exit code 3 with the watchdog's diagnosis.
fn cycle_model(setup: &vv_pipeline::functional::Setup<'_>) -> Result<vv_cycle::CycleRun, Fail> {
    vv_cycle::run(setup).map_err(|e| match e {
        vv_sim::SimError::Deadlock(_) => Fail {
            msg: format!("the simulated hardware deadlocked: {e}"),
            code: 3,
        },
        other => fail(other.to_string()),
    })
}

/// Per-pixel cost (node visits at pixel level) as a heatmap, black → red → yellow → white at
/// the frame's maximum.
fn write_cost_map(path: &Path, cost: &[u32], w: u32, h: u32) -> Result<(), Fail> {
    let max = cost.iter().copied().max().unwrap_or(0).max(1) as f64;
    let rgb: Vec<u8> = cost.iter().flat_map(|&c| ramp(c as f64 / max)).collect();
    let img = image::RgbImage::from_raw(w, h, rgb)
        .ok_or_else(|| fail("cost map size mismatch".into()))?;
    let tmp = vv_scene::frame::tmp_path(path);
    img.save_with_format(&tmp, image::ImageFormat::Png)
        .map_err(|e| fail(format!("{}: {e}", path.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    Ok(())
}

/// The colour ramp of heatmaps: t ∈ [0, 1] from black through red and yellow to white.
fn ramp(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = |lo: f64| (((t - lo) * 3.0).clamp(0.0, 1.0) * 255.0).round() as u8;
    [r(0.0), r(1.0 / 3.0), r(2.0 / 3.0)]
}

fn markdown(r: &RunReport) -> String {
    use std::fmt::Write;
    let mut m = String::new();
    let c = &r.cycle;
    let _ = writeln!(m, "# vvsim run report\n");
    let _ = writeln!(
        m,
        "Scene `{}`, architecture `{}`, {}×{} pixels.\n",
        r.scene, r.arch, r.width, r.height
    );
    if !r.overrides.is_empty() {
        let sets: Vec<String> = r.overrides.iter().map(|o| format!("`--set {o}`")).collect();
        let _ = writeln!(m, "Architecture overrides: {}.\n", sets.join(", "));
    }
    let _ = writeln!(m, "| metric | value |\n|---|---|");
    let _ = writeln!(m, "| cycles | {} |", c.cycles);
    let _ = writeln!(m, "| clock | {} MHz |", c.clock_mhz);
    let _ = writeln!(m, "| frames per second | {:.1} |", c.fps);
    let _ = writeln!(m, "| pipelines | {} |", c.pipelines);
    let _ = writeln!(
        m,
        "| bottleneck | {} ({:.1}% busy) |",
        c.bottleneck.unit,
        c.bottleneck.utilization * 100.0
    );
    let _ = writeln!(
        m,
        "| bit exact vs functional | {} |",
        r.bit_exact_vs_functional
    );
    let e = &r.error.fixed_vs_float;
    let _ = writeln!(
        m,
        "| fixed vs float | PSNR {:.2} dB, max {}, SSIM {:.4} |",
        e.psnr_db, e.max_abs, e.ssim
    );
    if let Some(e) = &r.error.float_vs_truth {
        let _ = writeln!(
            m,
            "| float vs truth | PSNR {:.2} dB, max {}, SSIM {:.4} |",
            e.psnr_db, e.max_abs, e.ssim
        );
    }
    let _ = writeln!(
        m,
        "| fixed-point overflows | {} ({} saturations, {} wraps) |",
        r.fixed_point.overflows, r.fixed_point.saturations, r.fixed_point.wraps
    );
    let _ = writeln!(
        m,
        "| host | {:.2} s, {:.0} cycles/s, slowdown {:.0}× |\n",
        r.host.wall_s, r.host.cycles_per_s, r.host.slowdown
    );
    let _ = writeln!(m, "## Units (cycles)\n\n| unit | busy | stalled | starved | idle | utilisation |\n|---|---|---|---|---|---|");
    for (n, u) in &c.units {
        let _ = writeln!(
            m,
            "| {n} | {} | {} | {} | {} | {:.1}% |",
            u.busy,
            u.stalled,
            u.starved,
            u.idle,
            u.utilization * 100.0
        );
    }
    let _ = writeln!(m, "\n## Links\n\n| link | capacity | pushes | refused | max occupancy | mean occupancy |\n|---|---|---|---|---|---|");
    for (n, f) in &c.fifos {
        let _ = writeln!(
            m,
            "| {n} | {} | {} | {} | {} | {:.2} |",
            f.capacity, f.pushes, f.refused, f.max_occupancy, f.mean_occupancy
        );
    }
    let _ = writeln!(m, "\n## Skips\n\n| skip | on | saved |\n|---|---|---|");
    for (n, s) in &c.skips {
        let saved: Vec<String> = s.saved.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(m, "| {n} | {} | {} |", s.enabled, saved.join(", "));
    }
    let w = &c.work;
    let _ = writeln!(m, "\n## Work\n\n| counter | value |\n|---|---|");
    for (k, v) in [
        ("nodes visited", w.nodes.nodes_visited),
        ("node×object tests", w.nodes.tests),
        ("culled by test", w.nodes.culled_by_test),
        ("culled by done-mask", w.nodes.culled_by_done),
        ("uniform segments", w.nodes.uniform_segments),
        ("leaf segments", w.nodes.leaf_segments),
        ("hits", w.nodes.hits),
        ("early-terminated pixels", w.nodes.early_terminated_pixels),
        ("dropped in flight", w.dropped_in_flight),
        ("texels fetched", w.texture.texels_fetched),
        ("cache hits", w.texture.cache_hits),
        ("cache misses", w.texture.cache_misses),
    ] {
        let _ = writeln!(m, "| {k} | {v} |");
    }
    m
}

fn run(
    args: &SceneArgs,
    out: &Path,
    no_truth: bool,
    arch_args: &ArchArgs,
    g: &GoldenArgs,
) -> Result<(), Fail> {
    let (arch, arch_name) = load_arch(arch_args)?;
    let scene = load_scene(args)?;
    let cfg = golden_config(arch.algorithm, g)?;
    let arch = fixed_arch(&arch, cfg)?;
    let mut inputs: Vec<&Path> = args.scene.iter().map(PathBuf::as_path).collect();
    inputs.extend(arch_args.arch.as_deref());
    let outputs = [
        "image.png",
        "float.png",
        "fixed.png",
        "truth.png",
        "error.png",
        "cost.png",
        "config.ron",
        "report.json",
        "report.md",
    ];
    std::fs::create_dir_all(out).map_err(|e| fail(format!("{}: {e}", out.display())))?;
    for f in outputs {
        guard_output(&out.join(f), &inputs)?;
    }
    let (w, h) = (scene.camera.width, scene.camera.height);
    let start = Instant::now();
    let t0 = Instant::now();
    let mut reg = vv_fixed::DatapathRegistry::new();
    let setup = vv_pipeline::functional::Setup::new(&scene, &arch, &mut reg)?;
    let cycle = cycle_model(&setup)?;
    let cycle_s = t0.elapsed().as_secs_f64();
    cycle.image.write_png(&out.join("image.png"))?;
    write_cost_map(&out.join("cost.png"), &cycle.cost, w, h)?;
    let t0 = Instant::now();
    let fixed = vv_pipeline::render(&scene, &arch)?;
    let fixed_s = t0.elapsed().as_secs_f64();
    fixed.image.write_png(&out.join("fixed.png"))?;
    let t0 = Instant::now();
    let float = vv_ref::render(&scene, &cfg);
    let float_s = t0.elapsed().as_secs_f64();
    float.image.write_png(&out.join("float.png"))?;
    let (fa, fb) = (float.image.to_rgb8(), fixed.image.to_rgb8());
    write_heatmap(&out.join("error.png"), &fa, &fb, w, h)?;
    let (truth, truth_s) = if no_truth {
        (None, None)
    } else {
        let t0 = Instant::now();
        let t = vv_truth::render(&scene, &TruthConfig::default());
        let s = t0.elapsed().as_secs_f64();
        t.image.write_png(&out.join("truth.png"))?;
        (Some(t), Some(s))
    };
    #[derive(Serialize)]
    struct Resolved<'a> {
        scene: &'a vv_scene::SceneDef,
        /// The architecture with every override (`--set` and the algorithm flags) applied.
        arch: &'a ArchConfig,
        /// The `--set` options, as given (already applied to `arch`).
        overrides: &'a [String],
        truth: TruthConfig,
    }
    let resolved = ron::ser::to_string_pretty(
        &Resolved {
            scene: &scene.def,
            arch: &arch,
            overrides: &arch_args.set,
            truth: TruthConfig::default(),
        },
        ron::ser::PrettyConfig::default(),
    )?;
    write_atomic(&out.join("config.ron"), &resolved)?;
    let name = args
        .scene
        .as_ref()
        .map_or(DEFAULT_SCENE_NAME.to_string(), |p| p.display().to_string());
    let creport = vv_cycle::report::CycleReport::new(
        &cycle,
        &arch.cycle,
        cfg.early_termination,
        cfg.uniform_segments,
    );
    let simulated_s = cycle.cycles as f64 / (arch.cycle.clock_mhz * 1e6);
    let report = RunReport {
        scene: name,
        arch: arch_name,
        overrides: arch_args.set.clone(),
        width: w,
        height: h,
        pixels: w as u64 * h as u64,
        cycle: creport,
        fixed_point: fixed.summary(),
        error: ErrorReport {
            fixed_vs_float: error_between(&float.image, &fixed.image),
            float_vs_truth: truth
                .as_ref()
                .map(|t| error_between(&t.image, &float.image)),
            cycle_vs_float: error_between(&float.image, &cycle.image),
        },
        bit_exact_vs_functional: cycle.image == fixed.image,
        models: Models {
            float: float.counters.clone(),
            fixed: fixed.counters.clone(),
            truth: truth.as_ref().map(|t| t.counters.clone()),
        },
        host: Host {
            wall_s: start.elapsed().as_secs_f64(),
            cycle_s,
            fixed_s,
            float_s,
            truth_s,
            cycles_per_s: cycle.cycles as f64 / cycle_s.max(1e-9),
            slowdown: cycle_s / simulated_s.max(1e-12),
        },
    };
    write_atomic(
        &out.join("report.json"),
        &serde_json::to_string_pretty(&report)?,
    )?;
    write_atomic(&out.join("report.md"), &markdown(&report))?;
    let c = &report.cycle;
    println!(
        "scene        {} ({}×{}), arch {}",
        report.scene, w, h, report.arch
    );
    if !report.overrides.is_empty() {
        println!("overrides    --set {}", report.overrides.join(" --set "));
    }
    println!(
        "cycles       {} ({:.1} fps at {} MHz, {} pipeline(s))",
        c.cycles, c.fps, c.clock_mhz, c.pipelines
    );
    println!(
        "bottleneck   {} ({:.1}% busy)",
        c.bottleneck.unit,
        c.bottleneck.utilization * 100.0
    );
    println!(
        "bit exact    {} (cycle model vs bit-true functional model)",
        report.bit_exact_vs_functional
    );
    let e = report.error.fixed_vs_float;
    println!(
        "fixed↔float  PSNR {:.2} dB, max {}, SSIM {:.4}; {} overflows",
        e.psnr_db, e.max_abs, e.ssim, report.fixed_point.overflows
    );
    if let Some(e) = report.error.float_vs_truth {
        println!(
            "float↔truth  PSNR {:.2} dB, max {}, SSIM {:.4}",
            e.psnr_db, e.max_abs, e.ssim
        );
    }
    println!(
        "host         {:.2} s (cycle model {:.2} s, {:.2} Mcycles/s, slowdown {:.0}×)",
        report.host.wall_s,
        cycle_s,
        report.host.cycles_per_s / 1e6,
        report.host.slowdown
    );
    println!("wrote        {}", out.display());
    Ok(())
}
