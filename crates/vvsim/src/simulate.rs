//! One design point: every model on one resolved scene and architecture, and its report,
//! without writing or printing anything. `vvsim run` writes and prints what this returns;
//! `vvsim sweep` calls it once per point.

use crate::failure::sim_failure;
use crate::report::{error_between, ErrorReport, Host, Models, RunReport};
use crate::Fail;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use vv_pipeline::ArchConfig;
use vv_scene::{Frame, Scene};
use vv_truth::TruthConfig;

/// How `vvsim run` schedules its models (`docs/REPORTS.md`, "host").
#[derive(clap::Args, Clone, Debug, Default)]
pub(crate) struct SpeedArgs {
    /// Run the models one after another on one thread. By default, on a machine with more
    /// than one core, the golden, bit-true and cycle models and the ground truth run at the
    /// same time, each on its own thread; the results are identical either way.
    #[arg(long)]
    pub(crate) sequential: bool,
}

static SEQUENTIAL: AtomicBool = AtomicBool::new(false);

/// Applies `vvsim run`'s scheduling flags to the points this process simulates.
pub(crate) fn install(a: SpeedArgs) {
    SEQUENTIAL.store(a.sequential, Ordering::Relaxed);
}

/// Whether the models of a point run concurrently: not asked to run sequentially, and more
/// than one core.
fn concurrent() -> bool {
    !SEQUENTIAL.load(Ordering::Relaxed)
        && std::thread::available_parallelism().is_ok_and(|n| n.get() > 1)
}

/// CPU seconds the calling thread has used (`CLOCK_THREAD_CPUTIME_ID`): a model's own time,
/// whatever else shares its core.
#[cfg(unix)]
pub(crate) fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec we own and pass by pointer.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if r == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        wall_s()
    }
}

/// Without a thread clock: seconds since the first call (wall clock).
#[cfg(not(unix))]
pub(crate) fn thread_cpu_s() -> f64 {
    wall_s()
}

#[cfg_attr(unix, allow(dead_code))]
fn wall_s() -> f64 {
    static T0: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    T0.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// A model thread's result; its panic goes on in the caller.
fn join<T>(h: std::thread::ScopedJoinHandle<'_, T>) -> T {
    h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))
}

/// The ground truth of a point: not run, run here, or given (a sweep's cache: the truth does
/// not depend on the architecture).
#[allow(dead_code)] // Given: the sweep's truth cache (vvsim sweep)
pub(crate) enum Truth<'a> {
    None,
    Compute,
    /// An already computed truth and the seconds it took.
    Given(&'a vv_truth::Render, f64),
}

/// What one point's inputs are, resolved.
pub(crate) struct PointInputs<'a> {
    pub(crate) scene: &'a Scene,
    /// The scene's name in the report.
    pub(crate) scene_name: String,
    /// The architecture with every override applied and validated.
    pub(crate) arch: &'a ArchConfig,
    /// The architecture's name in the report.
    pub(crate) arch_name: String,
    /// The `--set` options as given (already applied to `arch`).
    pub(crate) overrides: &'a [String],
    pub(crate) truth: Truth<'a>,
}

/// Everything one point computed.
pub(crate) struct Simulated {
    pub(crate) report: RunReport,
    /// The cycle model's image and per-pixel cost.
    pub(crate) image: Frame,
    pub(crate) cost: Vec<u32>,
    pub(crate) fixed: Frame,
    pub(crate) float: Frame,
    /// The truth computed here (a given truth is not repeated).
    pub(crate) truth: Option<Frame>,
    /// `config.ron`: the resolved configuration.
    pub(crate) config_ron: String,
}

/// `config.ron`: the resolved configuration of a point.
pub(crate) fn config_ron(
    scene: &Scene,
    arch: &ArchConfig,
    overrides: &[String],
) -> Result<String, Fail> {
    #[derive(Serialize)]
    struct Resolved<'a> {
        scene: &'a vv_scene::SceneDef,
        /// The architecture with every override (`--set` and the algorithm flags) applied.
        arch: &'a ArchConfig,
        /// The `--set` options, as given (already applied to `arch`).
        overrides: &'a [String],
        truth: TruthConfig,
    }
    Ok(ron::ser::to_string_pretty(
        &Resolved {
            scene: &scene.def,
            arch,
            overrides,
            truth: TruthConfig::default(),
        },
        ron::ser::PrettyConfig::default(),
    )?)
}

/// Runs the cycle, bit-true, float golden and (per `truth`) ground-truth models. A deadlock is
/// exit code 3 and an engine error exit code 4 (`failure::sim_failure`); a cycle image that is
/// not bit exact is returned (`report.bit_exact_vs_functional`), for the caller to write and
/// then refuse (`failure::check_bit_exact`).
pub(crate) fn simulate(p: PointInputs<'_>) -> Result<Simulated, Fail> {
    let (scene, arch) = (p.scene, p.arch);
    let cfg = arch.algorithm;
    let (w, h) = (scene.camera.width, scene.camera.height);
    let start = Instant::now();
    let truth_here = matches!(p.truth, Truth::Compute);
    // Each model's time is its own thread's CPU time, so the ratios between models stay
    // meaningful when they share cores; the ground truth (rayon, every core) is timed by the
    // wall clock.
    let cycle_model = || {
        let t0 = thread_cpu_s();
        let mut reg = vv_fixed::DatapathRegistry::new();
        let r = vv_pipeline::functional::Setup::new(scene, arch, &mut reg)
            .map_err(Fail::from)
            .and_then(|setup| match vv_cycle::stack_shortfall(&setup) {
                Some(why) => Err(crate::failure::fail(why)),
                None => crate::trace_args::run_cycle(&setup, sim_failure),
            });
        (r, thread_cpu_s() - t0)
    };
    let fixed_model = || {
        let t0 = thread_cpu_s();
        let r = vv_pipeline::render(scene, arch);
        (r, thread_cpu_s() - t0)
    };
    let float_model = || {
        let t0 = thread_cpu_s();
        let r = vv_ref::render(scene, &cfg);
        (r, thread_cpu_s() - t0)
    };
    let truth_model = || {
        let t0 = Instant::now();
        let r = truth_here.then(|| vv_truth::render(scene, &TruthConfig::default()));
        (r, t0.elapsed().as_secs_f64())
    };
    let concurrent = concurrent();
    let ((cycle, cycle_s), (fixed, fixed_s), (float, float_s), (computed, computed_s)) =
        if concurrent {
            std::thread::scope(|s| {
                let fx = s.spawn(fixed_model);
                let fl = s.spawn(float_model);
                let tr = s.spawn(truth_model);
                // The cycle model stays on this thread (its trace writers and progress bar).
                let cy = cycle_model();
                (cy, join(fx), join(fl), join(tr))
            })
        } else {
            (cycle_model(), fixed_model(), float_model(), truth_model())
        };
    let cycle = cycle?;
    let fixed = fixed?;
    let (truth, truth_s): (Option<&vv_truth::Render>, Option<f64>) = match p.truth {
        Truth::None => (None, None),
        Truth::Compute => (computed.as_ref(), Some(computed_s)),
        Truth::Given(t, s) => (Some(t), Some(s)),
    };
    let config_ron = config_ron(scene, arch, p.overrides)?;
    let creport = vv_cycle::report::CycleReport::new(
        &cycle,
        &arch.cycle,
        cfg.early_termination,
        cfg.uniform_segments,
    );
    let simulated_s = cycle.cycles as f64 / (arch.cycle.clock_mhz * 1e6);
    let area = vv_pipeline::area::estimate(arch);
    let report = RunReport {
        scene: p.scene_name,
        arch: p.arch_name,
        overrides: p.overrides.to_vec(),
        width: w,
        height: h,
        pixels: w as u64 * h as u64,
        cycle: creport,
        area: area.total_kge,
        area_breakdown: area.breakdown,
        area_datapaths: area.datapaths,
        error: ErrorReport {
            fixed_vs_float: error_between(&float.image, &fixed.image),
            float_vs_truth: truth.map(|t| error_between(&t.image, &float.image)),
            cycle_vs_float: error_between(&float.image, &cycle.image),
        },
        bit_exact_vs_functional: cycle.image == fixed.image,
        estimate: crate::estimate::bound(
            &fixed.counters,
            arch,
            w as u64 * h as u64,
            scene.objects.len() as u64,
        )
        .against(cycle.cycles),
        models: Models {
            float: float.counters.clone(),
            fixed: fixed.counters.clone(),
            fixed_point: fixed.summary(),
            truth: truth.map(|t| t.counters.clone()),
        },
        host: Host {
            wall_s: start.elapsed().as_secs_f64(),
            cycle_s,
            fixed_s,
            float_s,
            truth_s,
            concurrent,
            cycles_per_s: cycle.cycles as f64 / cycle_s.max(1e-9),
            slowdown: cycle_s / simulated_s.max(1e-12),
        },
    };
    let truth = computed.map(|t| t.image);
    Ok(Simulated {
        report,
        image: cycle.image,
        cost: cycle.cost,
        fixed: fixed.image,
        float: float.image,
        truth,
        config_ron,
    })
}
