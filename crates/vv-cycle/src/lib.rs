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

pub mod cache;
pub mod msg;
pub mod report;
pub mod units;

use msg::Msg;
use serde::Serialize;
use units::accumulator::Accumulator;
use units::evaluator::Evaluator;
use units::memory::Memory;
use units::setup::SetupUnit;
use units::shader::Shader;
use units::subdivision::{self, Subdivision};
use units::texture::{TextureStats, TextureUnit};
use vv_fixed::NoCount;
use vv_pipeline::functional::Setup;
use vv_pipeline::timing::LinkConfig;
use vv_ref::Counters;
use vv_scene::Frame;
use vv_sim::{
    Engine, EngineConfig, EngineStats, FifoId, FifoSpec, SimError, TickMode, Unit, UnitId,
};

/// Work counted by the cycle model, summed over pipelines.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Work {
    /// Node visits, tests and segment counts with the functional model's meanings, counted
    /// where the hardware does the work (setup, evaluators, subdivision stages,
    /// accumulators). They exceed the functional model's where the hardware does more: nodes
    /// tested ahead and then culled, nodes above tile size walked by several pipelines.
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
    /// Objects dropped by the setup unit's root test.
    pub setup_culled_objects: u64,
    #[serde(flatten)]
    pub texture: TextureStats,
    /// Line requests served by texture memory.
    pub memory_lines: u64,
    /// Hits shaded by the shaders.
    pub shaded_hits: u64,
}

/// What a cycle-model run produced.
pub struct CycleRun {
    pub image: Frame,
    pub cycles: u64,
    pub stats: EngineStats,
    pub work: Work,
    /// Node visits at pixel level per pixel (row-major), the cost map.
    pub cost: Vec<u32>,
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
}

impl Unit<Msg> for Hw<'_, '_> {
    fn tick(&mut self, ctx: &mut vv_sim::Ctx<'_, Msg>) -> vv_sim::Tick {
        match self {
            Hw::Setup(u) => u.tick(ctx),
            Hw::Subdivision(u) => u.tick(ctx),
            Hw::Evaluator(u) => u.tick(ctx),
            Hw::Texture(u) => u.tick(ctx),
            Hw::Shader(u) => u.tick(ctx),
            Hw::Accumulator(u) => u.tick(ctx),
            Hw::Memory(u) => u.tick(ctx),
        }
    }

    fn has_work(&self) -> bool {
        match self {
            Hw::Setup(u) => u.has_work(),
            Hw::Subdivision(u) => u.has_work(),
            Hw::Evaluator(u) => u.has_work(),
            Hw::Texture(u) => u.has_work(),
            Hw::Shader(u) => u.has_work(),
            Hw::Accumulator(u) => u.has_work(),
            Hw::Memory(u) => u.has_work(),
        }
    }

    fn describe(&self) -> String {
        match self {
            Hw::Setup(u) => u.describe(),
            Hw::Subdivision(u) => u.describe(),
            Hw::Evaluator(u) => u.describe(),
            Hw::Texture(u) => u.describe(),
            Hw::Shader(u) => u.describe(),
            Hw::Accumulator(u) => u.describe(),
            Hw::Memory(u) => u.describe(),
        }
    }
}

fn link(e: &mut Engine<Msg, Hw<'_, '_>>, name: String, l: LinkConfig) -> Result<FifoId, SimError> {
    e.add_fifo(FifoSpec::new(name, l.capacity, l.latency, l.width))
        .map_err(SimError::from)
}

struct Ids {
    setup: UnitId,
    subdivision: Vec<UnitId>,
    evaluator: Vec<UnitId>,
    texture: Vec<UnitId>,
    shader: Vec<UnitId>,
    accumulator: Vec<UnitId>,
    memory: UnitId,
}

/// Runs the cycle model for the frame prepared in `setup` (its arch's `cycle` section).
pub fn run(setup: &Setup<'_>) -> Result<CycleRun, SimError> {
    let cfg = setup.arch.cycle;
    let u = cfg.units;
    let l = cfg.links;
    let p = cfg.pipelines;
    let mut e: Engine<Msg, Hw<'_, '_>> = Engine::new(EngineConfig {
        mode: if cfg.skips.smart_ticking {
            TickMode::Smart
        } else {
            TickMode::Naive
        },
        watchdog_cycles: cfg.watchdog_cycles,
        sample_every: None,
    });
    let mut to_sub = Vec::new();
    let mut mem_req = Vec::new();
    let mut mem_resp = Vec::new();
    let mut per_pipe = Vec::new();
    for i in 0..p {
        let f = |n: &str| format!("p{i}.{n}");
        let s_in = link(&mut e, f("setup->subdivision"), l.setup_to_subdivision)?;
        let to_eval = link(
            &mut e,
            f("subdivision->evaluator"),
            l.subdivision_to_evaluator,
        )?;
        let from_eval = link(
            &mut e,
            f("evaluator->subdivision"),
            l.evaluator_to_subdivision,
        )?;
        let to_tex = link(&mut e, f("subdivision->texture"), l.subdivision_to_texture)?;
        let to_shader = link(&mut e, f("texture->shader"), l.texture_to_shader)?;
        let to_acc = link(&mut e, f("shader->accumulator"), l.shader_to_accumulator)?;
        let done = link(&mut e, f("accumulator->subdivision(done)"), l.done_feedback)?;
        let req = link(&mut e, f("texture->memory"), l.memory_request)?;
        // The response link carries the memory latency; it holds every line in flight.
        let resp_cap = cfg
            .memory
            .latency
            .saturating_mul(cfg.memory.lines_per_cycle)
            .saturating_add(u.texture_outstanding_misses)
            .min(1 << 20);
        let resp = link(
            &mut e,
            f("memory->texture"),
            LinkConfig {
                capacity: resp_cap,
                latency: cfg.memory.latency,
                width: cfg.memory.lines_per_cycle,
            },
        )?;
        to_sub.push(s_in);
        mem_req.push(req);
        mem_resp.push(resp);
        per_pipe.push((
            s_in, to_eval, from_eval, to_tex, to_shader, to_acc, done, req, resp,
        ));
    }
    let mut ids = Ids {
        setup: e.add_unit(
            "setup",
            Hw::Setup(SetupUnit::new(
                setup,
                to_sub.clone(),
                cfg.skips.setup_culling,
                u.setup_cycles_per_object,
            )),
            &[],
            &to_sub,
        )?,
        subdivision: Vec::new(),
        evaluator: Vec::new(),
        texture: Vec::new(),
        shader: Vec::new(),
        accumulator: Vec::new(),
        memory: UnitId(0),
    };
    for (i, &(s_in, to_eval, from_eval, to_tex, to_shader, to_acc, done, req, resp)) in
        per_pipe.iter().enumerate()
    {
        let i32 = i as u32;
        let name = |n: &str| format!("p{i}.{n}");
        let own = (0..setup.height)
            .flat_map(|y| (0..setup.width).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                subdivision::owns(i32, p, cfg.tile_size, x, y, 1, setup.width, setup.height)
            })
            .count() as u64;
        ids.subdivision.push(e.add_unit(
            name("subdivision"),
            Hw::Subdivision(Box::new(Subdivision::new(
                setup,
                subdivision::Links {
                    from_setup: s_in,
                    to_evaluator: to_eval,
                    from_evaluator: from_eval,
                    to_texture: to_tex,
                    done,
                },
                subdivision::Params {
                    index: i32,
                    count: p,
                    tile: cfg.tile_size,
                    stack_capacity: u.subdivision_stack,
                    max_outstanding: u.subdivision_outstanding,
                    issue_width: u.subdivision_issue_width,
                    nodes_per_cycle: u.subdivision_nodes_per_cycle,
                    bound_test_culling: cfg.skips.bound_test_culling,
                },
            ))),
            &[s_in, from_eval, done],
            &[to_eval, to_tex],
        )?);
        ids.evaluator.push(e.add_unit(
            name("evaluator"),
            Hw::Evaluator(Evaluator::new(
                setup,
                to_eval,
                from_eval,
                u.evaluator_lanes,
                u.evaluator_latency,
            )),
            &[to_eval],
            &[from_eval],
        )?);
        ids.texture.push(e.add_unit(
            name("texture"),
            Hw::Texture(Box::new(TextureUnit::new(
                setup,
                to_tex,
                to_shader,
                req,
                resp,
                u.texture_latency,
                u.texture_outstanding_misses,
                &u.texel_cache,
                cfg.skips.texture_bypass,
            ))),
            &[to_tex, resp],
            &[to_shader, req],
        )?);
        ids.shader.push(e.add_unit(
            name("shader"),
            Hw::Shader(Shader::new(setup, to_shader, to_acc, u.shader_latency)),
            &[to_shader],
            &[to_acc],
        )?);
        ids.accumulator.push(e.add_unit(
            name("accumulator"),
            Hw::Accumulator(Box::new(Accumulator::new(
                setup,
                to_acc,
                done,
                u.resolve_pixels_per_cycle,
                own,
            ))),
            &[to_acc],
            &[done],
        )?);
    }
    ids.memory = e.add_unit(
        "memory",
        Hw::Memory(Memory::new(
            mem_req.clone(),
            mem_resp.clone(),
            cfg.memory.lines_per_cycle,
        )),
        &mem_req,
        &mem_resp,
    )?;
    let cycles = e.run()?;
    collect(setup, e, &ids, cycles)
}

/// Reads results out of the finished engine: counters summed over pipelines, each
/// pipeline's own pixels resolved into the frame.
fn collect(
    setup: &Setup<'_>,
    e: Engine<Msg, Hw<'_, '_>>,
    ids: &Ids,
    cycles: u64,
) -> Result<CycleRun, SimError> {
    let stats = e.stats();
    let p = setup.arch.cycle.pipelines;
    let tile = setup.arch.cycle.tile_size;
    let mut work = Work::default();
    let mut image = Frame::new(setup.width, setup.height);
    let mut cost = vec![0u32; setup.pixels()];
    for id in std::iter::once(ids.setup)
        .chain(ids.subdivision.iter().copied())
        .chain(ids.evaluator.iter().copied())
        .chain(ids.texture.iter().copied())
        .chain(ids.shader.iter().copied())
        .chain(std::iter::once(ids.memory))
    {
        match e.unit(id) {
            Some(Hw::Setup(u)) => {
                work.nodes += &u.counters;
                work.setup_culled_objects += u.culled_objects;
            }
            Some(Hw::Subdivision(u)) => {
                work.nodes += &u.counters;
                work.tested_then_culled += u.tested_then_culled;
                work.culled_empty += u.culled_empty;
                for (c, v) in cost.iter_mut().zip(&u.cost) {
                    *c += v;
                }
            }
            Some(Hw::Evaluator(u)) => work.nodes += &u.counters,
            Some(Hw::Texture(u)) => {
                let t = &u.stats;
                work.texture.texels_fetched += t.texels_fetched;
                work.texture.cache_hits += t.cache_hits;
                work.texture.cache_misses += t.cache_misses;
                work.texture.bypassed += t.bypassed;
                work.texture.textured += t.textured;
            }
            Some(Hw::Shader(u)) => work.shaded_hits += u.shaded,
            Some(Hw::Memory(u)) => work.memory_lines += u.served,
            _ => {}
        }
    }
    for (i, &id) in ids.accumulator.iter().enumerate() {
        if let Some(Hw::Accumulator(a)) = e.unit(id) {
            work.nodes += &a.counters;
            work.dropped_in_flight += a.dropped_in_flight;
            work.order_violations += a.order_violations;
            for y in 0..setup.height {
                for x in 0..setup.width {
                    if subdivision::owns(i as u32, p, tile, x, y, 1, setup.width, setup.height) {
                        let k = (y * setup.width + x) as usize;
                        image.rgb[k] = setup.resolve(&a.pixels[k], &mut NoCount);
                    }
                }
            }
        }
    }
    Ok(CycleRun {
        image,
        cycles,
        stats,
        work,
        cost,
    })
}
