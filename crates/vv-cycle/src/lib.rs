//! The cycle model of the Voxel-Volumes pipeline: one module per hardware unit (`units/`),
//! wired on the `vv-sim` engine, each unit calling the same step functions as the bit-true
//! functional model (`vv_pipeline::functional::Setup`). Timing decides when a value is
//! computed, never what it is: the image must equal the functional model's bit for bit.
//!
//! Per pipeline: setup → subdivision ⇄ evaluator; subdivision → texture → shader →
//! accumulator → (done feedback) → subdivision; every texture unit ⇄ one shared memory.
//! Pipelines own interleaved screen tiles and each walks the node tree from the root,
//! skipping subtrees without a tile of its own, so each pixel is produced by exactly one
//! pipeline, in the functional model's order.
//!
//! Wiring has three phases: the links of each pipeline ([`PipeLinks`]), the units of each
//! pipeline, the shared memory. Every unit declares its own ports, statistics and bound
//! ([`units::HwUnit`]); `add_unit` takes the ports from the unit and `collect` folds over
//! every unit the same way.

pub mod cache;
pub mod capture;
pub mod msg;
pub mod replay;
pub mod report;
pub mod share;
pub mod units;
pub mod vvt;

use msg::Msg;
use serde::Serialize;
use share::Share;
use std::collections::BTreeMap;
use units::accumulator::Accumulator;
use units::evaluator::Evaluator;
use units::memory::Memory;
use units::setup::SetupUnit;
use units::shader::Shader;
use units::subdivision::{self, Subdivision};
use units::texture::{TextureStats, TextureUnit};
use units::{Bound, HwUnit, Ports};
use vv_fixed::{DatapathRegistry, DatapathReport};
use vv_pipeline::functional::Setup;
use vv_pipeline::timing::LinkConfig;
use vv_ref::Counters;
use vv_scene::Frame;
use vv_sim::{
    Engine, EngineConfig, EngineStats, FifoId, FifoSpec, SimError, StatDesc, TickMode, Unit,
};

/// Work counted by the cycle model, summed over pipelines.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Work {
    /// Node visits, tests and segment counts with the functional model's meanings, counted
    /// where the hardware does the work (evaluators, subdivision stages, accumulators). They
    /// exceed the functional model's where the hardware does more: nodes tested ahead and
    /// then culled, nodes above tile size walked by several pipelines.
    #[serde(flatten)]
    pub nodes: Counters,
    /// Nodes the subdivision stages culled because their test left no object.
    pub culled_empty: u64,
    /// Segments and hits that reached the accumulator for a pixel already done.
    pub dropped_in_flight: u64,
    /// Leaves that reached the accumulator in front of one already there for their pixel
    /// (per-pixel depth order broken; 0 in every correct configuration).
    pub order_violations: u64,
    /// Nodes the evaluator tested ahead that the done-mask then culled.
    pub tested_then_culled: u64,
    /// Objects dropped by the setup unit's view-volume test.
    pub setup_culled_objects: u64,
    #[serde(flatten)]
    pub texture: TextureStats,
    /// Line requests served by texture memory.
    pub memory_lines: u64,
    /// Hits shaded by the shaders.
    pub shaded_hits: u64,
}

/// One unit's declared statistics, work and bound, read after the run.
#[derive(Debug, Clone, Serialize)]
pub struct UnitResult {
    pub bound: Bound,
    /// Its declared statistics by name.
    pub stats: BTreeMap<&'static str, u64>,
}

/// What a cycle-model run produced.
pub struct CycleRun {
    pub image: Frame,
    pub cycles: u64,
    pub stats: EngineStats,
    pub work: Work,
    /// Per unit (by engine name): its work, bound and statistics.
    pub units: BTreeMap<String, UnitResult>,
    /// The fixed-point events of this run, counted by the cycle model's own units (plus
    /// the host setup's).
    pub fixed_point: BTreeMap<String, DatapathReport>,
    /// Node visits at pixel level per pixel (row-major), the cost map.
    pub cost: Vec<u32>,
    /// Per pixel (row-major), the cycle its final value was written by the accumulator of
    /// its pipeline: the last segment or hit that changed it left the accumulator's
    /// pipeline (0: no item reached it; it holds the background). The completion map.
    pub completion: Vec<u64>,
    /// The engine's samples, every `sample_every` cycles ([`run_sampled`]; empty otherwise).
    pub samples: Vec<vv_sim::Sample>,
}

/// Every unit of the model (one engine hosts one unit type; an enum keeps them concrete so
/// their counters can be read after the run).
pub enum Hw<'s, 'a> {
    Setup(SetupUnit<'s, 'a>),
    Subdivision(Box<Subdivision<'s, 'a>>),
    Evaluator(Evaluator<'s, 'a>),
    Texture(Box<TextureUnit<'s, 'a>>),
    Shader(Shader<'s, 'a>),
    Accumulator(Box<Accumulator<'s, 'a>>),
    Memory(Memory),
    /// Trace-driven replay's stand-in for the captured link's writer (`replay.rs`).
    Replay(Box<replay::TraceSource>),
}

/// Calls `$f` on the unit inside whatever variant `$hw` is.
macro_rules! each {
    ($hw:expr, $u:ident => $f:expr) => {
        match $hw {
            Hw::Setup($u) => $f,
            Hw::Subdivision($u) => $f,
            Hw::Evaluator($u) => $f,
            Hw::Texture($u) => $f,
            Hw::Shader($u) => $f,
            Hw::Accumulator($u) => $f,
            Hw::Memory($u) => $f,
            Hw::Replay($u) => $f,
        }
    };
}

impl Unit<Msg> for Hw<'_, '_> {
    #[inline]
    fn tick(&mut self, ctx: &mut vv_sim::Ctx<'_, Msg>) -> vv_sim::Tick {
        each!(self, u => u.tick(ctx))
    }

    #[inline]
    fn has_work(&self) -> bool {
        each!(self, u => u.has_work())
    }

    fn describe(&self) -> String {
        each!(self, u => u.describe())
    }
}

/// The declared parts of whichever unit this is.
fn declared<U: HwUnit>(u: &U) -> (&'static [StatDesc], Vec<u64>, Bound) {
    (U::STATS, u.stat_values(), u.bound())
}

impl Hw<'_, '_> {
    fn ports(&self) -> Ports {
        each!(self, u => u.ports())
    }

    fn declared(&self) -> (&'static [StatDesc], Vec<u64>, Bound) {
        each!(self, u => declared(u))
    }

    fn counters(&self) -> Option<&Counters> {
        each!(self, u => u.counters())
    }

    fn registry(&self) -> Option<&DatapathRegistry> {
        each!(self, u => u.registry())
    }
}

/// Every unit type's declared statistics, by unit kind (for docs/REPORTS.md).
pub const DECLARED_STATS: [(&str, &[StatDesc]); 8] = [
    ("setup", SetupUnit::STATS),
    ("subdivision", Subdivision::STATS),
    ("evaluator", Evaluator::STATS),
    ("texture", TextureUnit::STATS),
    ("shader", Shader::STATS),
    ("accumulator", Accumulator::STATS),
    ("memory", Memory::STATS),
    ("replay", replay::TraceSource::STATS),
];

fn link(e: &mut Engine<Msg, Hw<'_, '_>>, name: String, l: LinkConfig) -> Result<FifoId, SimError> {
    e.add_fifo(FifoSpec::new(name, l.capacity, l.latency, l.width))
        .map_err(SimError::from)
}

fn add<'s, 'a>(
    e: &mut Engine<Msg, Hw<'s, 'a>>,
    name: impl Into<String>,
    hw: Hw<'s, 'a>,
) -> Result<vv_sim::UnitId, SimError> {
    let p = hw.ports();
    e.add_unit(name, hw, &p.inputs, &p.outputs)
        .map_err(SimError::from)
}

/// The links of one pipeline.
struct PipeLinks {
    from_setup: FifoId,
    to_eval: FifoId,
    from_eval: FifoId,
    to_tex: FifoId,
    to_shader: FifoId,
    to_acc: FifoId,
    done: FifoId,
    mem_req: FifoId,
    mem_resp: FifoId,
    fb_req: FifoId,
    fb_resp: FifoId,
    tile_req: FifoId,
}

impl PipeLinks {
    fn new(e: &mut Engine<Msg, Hw<'_, '_>>, i: u32, setup: &Setup<'_>) -> Result<Self, SimError> {
        let l = setup.arch.cycle.links;
        let f = |n: &str| format!("p{i}.{n}");
        Ok(PipeLinks {
            from_setup: link(e, f("setup->subdivision"), l.setup_to_subdivision)?,
            to_eval: link(e, f("subdivision->evaluator"), l.subdivision_to_evaluator)?,
            from_eval: link(e, f("evaluator->subdivision"), l.evaluator_to_subdivision)?,
            to_tex: link(e, f("subdivision->texture"), l.subdivision_to_texture)?,
            to_shader: link(e, f("texture->shader"), l.texture_to_shader)?,
            to_acc: link(e, f("shader->accumulator"), l.shader_to_accumulator)?,
            done: link(e, f("accumulator->subdivision(done)"), l.done_feedback)?,
            mem_req: link(e, f("texture->memory"), l.memory_request)?,
            mem_resp: link(e, f("memory->texture"), l.memory_response)?,
            tile_req: link(e, f("subdivision->setup(tile)"), l.tile_request)?,
            fb_req: link(e, f("accumulator->memory"), l.accumulator_to_memory)?,
            fb_resp: link(e, f("memory->accumulator"), l.memory_to_accumulator)?,
        })
    }
}

/// The longest legitimate wait without progress anywhere in the model, in cycles: one item's
/// trip over the slowest link (latency plus serialisation of the largest node, the root),
/// one memory request behind a full queue, one expansion of the root, one node's bounds, a
/// texture read, a hit's shading, the accumulator's pipeline, a tile dispatch.
pub fn longest_wait(setup: &Setup<'_>) -> u64 {
    let c = &setup.arch.cycle;
    let u = &c.units;
    let root = setup.root(&mut vv_fixed::NoCount);
    let words = u64::from(root.words());
    let link = c
        .links
        .all()
        .iter()
        .map(|(_, l)| u64::from(l.latency) + words.div_ceil(u64::from(l.width)))
        .max()
        .unwrap_or(0);
    let tile_bytes = u64::from(c.tile_size).pow(2)
        * u64::from(
            u.accumulator
                .pixel_state_bytes
                .max(u.accumulator.pixel_out_bytes),
        );
    let line_bytes = u64::from(u.texture.cache_line_texels * u.texture.texel_bytes);
    let memory = u64::from(u.memory.latency)
        + u64::from(u.memory.max_in_flight)
            * line_bytes
                .max(tile_bytes)
                .div_ceil(u64::from(u.memory.bytes_per_cycle));
    let quadrics: u64 = root.objs.iter().map(|e| e.quadric_count() as u64).sum();
    let expand = (8 * 10 * quadrics).div_ceil(u64::from(u.subdivision.coeff_updates_per_cycle))
        + (root.objs.len() as u64).div_ceil(u64::from(u.subdivision.centre_evals_per_cycle));
    let bounds =
        u64::from(u.evaluator.latency) + root.test_cost().div_ceil(u64::from(u.evaluator.lanes));
    let textures = setup.scene.textures.len().max(1) as u64;
    let texture =
        u64::from(u.texture.latency) + (8 * textures).div_ceil(u64::from(u.texture.taps_per_cycle));
    [
        link,
        memory,
        expand,
        bounds,
        texture,
        u64::from(u.shader.latency),
        u64::from(u.accumulator.latency),
        u64::from(u.setup.dispatch_cycles_per_tile),
    ]
    .into_iter()
    .max()
    .unwrap_or(1)
}

/// The watchdog the model runs with: the architecture's `watchdog_cycles`, raised to cover
/// twice the longest legitimate wait (so no legal configuration is called a deadlock).
pub fn watchdog_cycles(setup: &Setup<'_>) -> u64 {
    setup
        .arch
        .cycle
        .watchdog_cycles
        .max(2 * longest_wait(setup) + 64)
}

/// Runs the cycle model for the frame prepared in `setup` (its arch's `cycle` section).
pub fn run(setup: &Setup<'_>) -> Result<CycleRun, SimError> {
    run_with(setup, &mut [])
}

/// The node stack's certain deadlock: every pipeline starts from the whole-frame root, and the
/// subdivision stage expands a node only when the stack has room for all its children (8, or 2
/// for a one-pixel node) at the node's size. A root with objects whose children cannot fit
/// `stack_words` can never be expanded, so the frame would only end at the watchdog. Returns
/// the one-line reason (with the size that fits) when that is so; `vvsim run` refuses such a
/// run up front (exit 2). Deeper stack deadlocks are still the watchdog's (exit 3).
pub fn stack_shortfall(setup: &Setup<'_>) -> Option<String> {
    let root = setup.root(&mut vv_fixed::NoCount);
    if root.objs.is_empty() {
        return None;
    }
    let words = u64::from(root.words());
    let children = if root.size == 1 { 2 } else { 8 };
    let need = children * words;
    let have = u64::from(setup.arch.cycle.units.subdivision.stack_words);
    (need > have).then(|| {
        format!(
            "cycle.units.subdivision.stack_words = {have} cannot hold the {children} children of the root node ({words} words each: 4 + {} objects + 10 × {} quadrics), so the frame would deadlock; set it to at least {need} (--set cycle.units.subdivision.stack_words={need})",
            root.objs.len(),
            (words - 4 - root.objs.len() as u64) / 10,
        )
    })
}

/// Runs the wired engine to the frame's end, through the observers when there are any (the
/// unobserved loop otherwise: no cost without an observer). Shared by [`run_sampled`] and
/// [`replay::replay_with`].
pub(crate) fn run_engine(
    e: &mut Engine<Msg, Hw<'_, '_>>,
    observers: &mut [&mut dyn vv_sim::Observer<Msg>],
) -> Result<u64, SimError> {
    if observers.is_empty() {
        e.run()
    } else {
        e.run_observed(&mut vv_sim::Fanout::new(
            observers
                .iter_mut()
                .map(|o| &mut **o as &mut dyn vv_sim::Observer<Msg>),
        ))
    }
}

/// [`run`] with observers attached to the engine (read-only: the same cycles, statistics
/// and image as without them); each gets the events it asks for, in the order given.
pub fn run_with(
    setup: &Setup<'_>,
    observers: &mut [&mut dyn vv_sim::Observer<Msg>],
) -> Result<CycleRun, SimError> {
    run_sampled(setup, observers, None)
}

/// [`run_with`], the engine also sampling link occupancies and unit counters every
/// `sample_every` cycles (`CycleRun::samples`; read-only like an observer).
pub fn run_sampled(
    setup: &Setup<'_>,
    observers: &mut [&mut dyn vv_sim::Observer<Msg>],
    sample_every: Option<u64>,
) -> Result<CycleRun, SimError> {
    run_wired(setup, observers, sample_every, None)
}

/// The cycle model on some tiles of the frame alone: `tiles[t]` (raster order, tiles of
/// `cycle.tile_size`) says whether tile t is simulated. The nodes above tile size are walked
/// as in the full frame; below it only the simulated tiles' nodes are made, and their
/// pipeline resolves only them (the others stay background). The estimate of `vvsim run
/// --sample` is built on such runs (`docs/PERFORMANCE.md`, "Fast modes"). With every tile set it is [`run`]. The
/// dynamic mapping hands out every tile and is not supported (`vvsim run` refuses it).
pub fn run_tiles<'s>(setup: &'s Setup<'_>, tiles: &'s [bool]) -> Result<CycleRun, SimError> {
    run_wired(setup, &mut [], None, Some(tiles))
}

fn run_wired<'s>(
    setup: &'s Setup<'_>,
    observers: &mut [&mut dyn vv_sim::Observer<Msg>],
    sample_every: Option<u64>,
    sample: Option<&'s [bool]>,
) -> Result<CycleRun, SimError> {
    let cfg = setup.arch.cycle;
    let u = cfg.units;
    let mut e: Engine<Msg, Hw<'_, '_>> = Engine::new(EngineConfig {
        mode: if cfg.skips.smart_ticking {
            TickMode::Smart
        } else {
            TickMode::Naive
        },
        watchdog_cycles: watchdog_cycles(setup),
        sample_every,
    });
    // Phase 1: links.
    let pipes = (0..cfg.pipelines)
        .map(|i| PipeLinks::new(&mut e, i, setup))
        .collect::<Result<Vec<_>, _>>()?;
    // Phase 2: units.
    let roots = pipes.iter().map(|p| p.from_setup).collect();
    let requests = pipes.iter().map(|p| p.tile_req).collect();
    let su = SetupUnit::new(setup, roots, requests, u.setup);
    add(&mut e, "setup", Hw::Setup(su))?;
    for (i, l) in pipes.iter().enumerate() {
        let name = |n: &str| format!("p{i}.{n}");
        let share = Share {
            index: i as u32,
            count: cfg.pipelines,
            tile: cfg.tile_size,
            mapping: cfg.mapping,
            current: None,
            sample,
        };
        let links = subdivision::Links {
            from_setup: l.from_setup,
            to_evaluator: l.to_eval,
            from_evaluator: l.from_eval,
            to_texture: l.to_tex,
            done: l.done,
            tile_request: l.tile_req,
        };
        let sub = Subdivision::new(
            setup,
            links,
            share,
            u.subdivision,
            cfg.skips.bound_test_culling,
        );
        add(&mut e, name("subdivision"), Hw::Subdivision(Box::new(sub)))?;
        let ev = Evaluator::new(setup, l.to_eval, l.from_eval, u.evaluator);
        add(&mut e, name("evaluator"), Hw::Evaluator(ev))?;
        let tex = TextureUnit::new(
            setup,
            l.to_tex,
            l.to_shader,
            (l.mem_req, l.mem_resp),
            u.texture,
            cfg.skips.texture_bypass,
        );
        add(&mut e, name("texture"), Hw::Texture(Box::new(tex)))?;
        let sh = Shader::new(setup, l.to_shader, l.to_acc, u.shader);
        add(&mut e, name("shader"), Hw::Shader(sh))?;
        let acc_links = units::accumulator::Links {
            input: l.to_acc,
            done: l.done,
            mem_req: l.fb_req,
            mem_resp: l.fb_resp,
        };
        let acc = Accumulator::new(setup, acc_links, u.accumulator, share);
        add(&mut e, name("accumulator"), Hw::Accumulator(Box::new(acc)))?;
    }
    // Phase 3: the shared memory.
    let line_bytes = u.texture.cache_line_texels * u.texture.texel_bytes;
    // Requesters: every texture unit, then every accumulator.
    let mem = Memory::new(
        pipes
            .iter()
            .map(|p| p.mem_req)
            .chain(pipes.iter().map(|p| p.fb_req))
            .collect(),
        pipes
            .iter()
            .map(|p| p.mem_resp)
            .chain(pipes.iter().map(|p| p.fb_resp))
            .collect(),
        u.memory,
        line_bytes,
    );
    add(&mut e, "memory", Hw::Memory(mem))?;
    let cycles = run_engine(&mut e, observers)?;
    Ok(collect(setup, e, cycles))
}

/// Reads results out of the finished engine: one fold over every unit (counters, declared
/// statistics, bounds, fixed-point events), each pipeline's own pixels resolved into the
/// frame.
fn collect(setup: &Setup<'_>, e: Engine<Msg, Hw<'_, '_>>, cycles: u64) -> CycleRun {
    let stats = e.stats();
    let mut work = Work::default();
    let mut image = Frame::new(setup.width, setup.height);
    let mut cost = vec![0u32; setup.pixels()];
    let mut completion = vec![0u64; setup.pixels()];
    let mut reg = setup.registry.clone();
    let mut units = BTreeMap::new();
    for (hw, st) in e.units().iter().zip(&stats.units) {
        if let Some(c) = hw.counters() {
            work.nodes += c;
        }
        if let Some(r) = hw.registry() {
            reg.merge(r)
                .expect("every unit's registry is a clone of the setup's");
        }
        let (descs, values, bound) = hw.declared();
        units.insert(
            st.name.clone(),
            UnitResult {
                bound,
                stats: descs.iter().map(|d| d.name).zip(values).collect(),
            },
        );
        match hw {
            Hw::Setup(u) => work.setup_culled_objects += u.culled_objects,
            Hw::Subdivision(u) => {
                work.tested_then_culled += u.tested_then_culled;
                work.culled_empty += u.culled_empty;
                for (c, v) in cost.iter_mut().zip(&u.cost) {
                    *c += v;
                }
            }
            Hw::Texture(u) => work.texture += u.stats,
            Hw::Shader(u) => work.shaded_hits += u.shaded,
            Hw::Memory(u) => work.memory_lines += u.served,
            Hw::Accumulator(a) => {
                work.dropped_in_flight += a.dropped_in_flight;
                work.order_violations += a.order_violations;
            }
            Hw::Evaluator(_) | Hw::Replay(_) => {}
        }
    }
    // Each pipeline's accumulator resolves its own pixels.
    let accs: Vec<&Accumulator> = e
        .units()
        .iter()
        .filter_map(|h| match h {
            Hw::Accumulator(a) => Some(&**a),
            _ => None,
        })
        .collect();
    for y in 0..setup.height {
        for x in 0..setup.width {
            let k = (y * setup.width + x) as usize;
            let i = accs.iter().position(|a| a.owns_pixel(k)).unwrap_or(0);
            // The accumulators' resolve, counted with the run's events.
            image.rgb[k] = setup.resolve(&accs[i].pixels[k], &mut reg);
            completion[k] = accs[i].written[k];
        }
    }
    CycleRun {
        image,
        cycles,
        stats,
        work,
        units,
        fixed_point: reg.report(),
        cost,
        completion,
        samples: e.samples().to_vec(),
    }
}
