//! Trace-driven replay: the units downstream of a captured link, driven by the recorded
//! items alone (no setup unit, subdivision stage or evaluator). Per pipeline a
//! [`TraceSource`] stands where the link's writer stood: it pushes the recorded items and
//! drains the ε done messages that come back, which no longer reach anything.
//!
//! Injection ([`Inject`]): `Recorded` pushes each item at its recorded cycle plus the delay
//! back-pressure has built up so far on its pipeline (the gaps between items are kept: a
//! downstream that is slower than the captured one pushes the rest of the stream back, as a
//! stalled subdivision stage would); with the capturing architecture that delay stays 0 and
//! replay reproduces the captured run's downstream cycle for cycle. `Eager` pushes every item
//! as soon as the link accepts it: the downstream's own throughput, with no upstream limit.
//!
//! What replay cannot model: the feedback. The recorded stream is what subdivision produced
//! under the capturing run's done messages; a faster or slower downstream would have culled
//! more or less upstream work. The accumulator still applies ε termination to what it
//! receives (later items of a done pixel are dropped and counted, `dropped_in_flight`), so
//! the image is the captured run's whatever the downstream timing.

use crate::capture::LINKS;
use crate::msg::Msg;
use crate::units::accumulator::{self, Accumulator};
use crate::units::memory::Memory;
use crate::units::shader::Shader;
use crate::units::texture::TextureUnit;
use crate::units::{outcome, stat, Bound, HwUnit, Ports};
use crate::vvt::Item;
use crate::{add, collect, link, watchdog_cycles, CycleRun, Hw};
use std::collections::VecDeque;
use vv_pipeline::functional::{Leaf, Setup};
use vv_pipeline::ArchConfig;
use vv_sim::{Ctx, Engine, EngineConfig, FifoId, SimError, StatDesc, Tick, TickMode, Unit};

/// When a recorded item is pushed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Inject {
    /// At its recorded cycle, pushed back by the back-pressure met so far (gaps kept).
    #[default]
    Recorded,
    /// As soon as the link accepts it.
    Eager,
}

/// The first unit downstream of a replayable link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    Texture,
    Shader,
    Accumulator,
}

impl Stage {
    /// The stage that reads `link` (a name of [`LINKS`]).
    pub fn of(link: &str) -> Option<Stage> {
        match LINKS.iter().position(|&l| l == link)? {
            0 => Some(Stage::Texture),
            1 => Some(Stage::Shader),
            _ => Some(Stage::Accumulator),
        }
    }

    /// Architecture fields replay takes from the replaying architecture (everything else is
    /// the trace's): the units from this stage on, the memory, their links, the clock.
    pub fn downstream_paths(self) -> Vec<&'static str> {
        let mut v = vec![
            "cycle.clock_mhz",
            "cycle.watchdog_cycles",
            "cycle.skips.smart_ticking",
        ];
        if self <= Stage::Texture {
            v.extend([
                "cycle.units.texture",
                "cycle.links.subdivision_to_texture",
                "cycle.links.memory_request",
                "cycle.links.memory_response",
                "cycle.skips.texture_bypass",
            ]);
        }
        if self <= Stage::Shader {
            v.extend(["cycle.units.shader", "cycle.links.texture_to_shader"]);
        }
        v.extend([
            "cycle.units.accumulator",
            "cycle.units.memory",
            "cycle.links.shader_to_accumulator",
            "cycle.links.done_feedback",
            "cycle.links.accumulator_to_memory",
            "cycle.links.memory_to_accumulator",
            "area",
        ]);
        v
    }

    /// The trace's architecture with the downstream fields (`downstream_paths`) of `chosen`.
    pub fn merge(self, trace: &ArchConfig, chosen: &ArchConfig) -> ArchConfig {
        let mut m = trace.clone();
        let (c, u, l) = (&chosen.cycle, &chosen.cycle.units, &chosen.cycle.links);
        m.cycle.clock_mhz = c.clock_mhz;
        m.cycle.watchdog_cycles = c.watchdog_cycles;
        m.cycle.skips.smart_ticking = c.skips.smart_ticking;
        if self <= Stage::Texture {
            m.cycle.units.texture = u.texture;
            m.cycle.links.subdivision_to_texture = l.subdivision_to_texture;
            m.cycle.links.memory_request = l.memory_request;
            m.cycle.links.memory_response = l.memory_response;
            m.cycle.skips.texture_bypass = c.skips.texture_bypass;
        }
        if self <= Stage::Shader {
            m.cycle.units.shader = u.shader;
            m.cycle.links.texture_to_shader = l.texture_to_shader;
        }
        m.cycle.units.accumulator = u.accumulator;
        m.cycle.units.memory = u.memory;
        m.cycle.links.shader_to_accumulator = l.shader_to_accumulator;
        m.cycle.links.done_feedback = l.done_feedback;
        m.cycle.links.accumulator_to_memory = l.accumulator_to_memory;
        m.cycle.links.memory_to_accumulator = l.memory_to_accumulator;
        m.area = chosen.area;
        m
    }
}

/// Stands where the captured link's writer stood: pushes the recorded items, drains the
/// done messages.
pub struct TraceSource {
    out: FifoId,
    done: FifoId,
    items: VecDeque<(u64, Msg)>,
    inject: Inject,
    /// Cycles the injection runs behind the recorded cycles.
    delay: u64,
    injected: u64,
    done_drained: u64,
    finished_at: u64,
}

impl TraceSource {
    pub fn new(out: FifoId, done: FifoId, items: Vec<Item>, inject: Inject) -> Self {
        TraceSource {
            out,
            done,
            items: items.into_iter().map(|i| (i.cycle, i.msg)).collect(),
            inject,
            delay: 0,
            injected: 0,
            done_drained: 0,
            finished_at: 0,
        }
    }
}

impl Unit<Msg> for TraceSource {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        let mut moved = false;
        while ctx.pop(self.done).is_some() {
            self.done_drained += 1;
            moved = true;
        }
        let mut refused = false;
        while let Some(&(rec, _)) = self.items.front() {
            let due = match self.inject {
                Inject::Recorded => rec + self.delay,
                Inject::Eager => 0,
            };
            if due > now {
                ctx.wake_at(due);
                break;
            }
            let (rec, m) = self.items.pop_front().expect("front exists");
            let words = m.words();
            match ctx.push_words(self.out, m, words) {
                Ok(()) => {
                    moved = true;
                    self.injected += 1;
                    if self.inject == Inject::Recorded {
                        self.delay = now - rec;
                    }
                    if self.items.is_empty() {
                        self.finished_at = now;
                    }
                }
                Err(r) => {
                    self.items.push_front((rec, r.item));
                    refused = true;
                    break;
                }
            }
        }
        outcome(moved, false, refused, true)
    }

    fn has_work(&self) -> bool {
        !self.items.is_empty()
    }

    fn describe(&self) -> String {
        format!(
            "{} recorded item(s) left, {} cycle(s) behind the recording",
            self.items.len(),
            self.delay
        )
    }
}

impl HwUnit for TraceSource {
    const STATS: &'static [StatDesc] = &[
        stat("injected", "items", "recorded items pushed on the replayed link"),
        stat(
            "delay",
            "cycles",
            "how far behind its recorded cycle the last item was pushed (back-pressure of the replaying downstream; 0 with the capturing architecture)",
        ),
        stat(
            "done_drained",
            "messages",
            "done messages of the ε feedback taken off their link and dropped (no subdivision stage to cull)",
        ),
        stat("finished_at", "cycle", "the cycle the last recorded item was pushed"),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![
            self.injected,
            self.delay,
            self.done_drained,
            self.finished_at,
        ]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: vec![self.done],
            outputs: vec![self.out],
        }
    }

    /// The source stands for upstream work that is not modelled: no bound.
    fn bound(&self) -> Bound {
        Bound {
            work: self.injected,
            unit: "items",
            bound_cycles: 0,
        }
    }
}

/// Checks that every recorded item fits the frame `setup` prepares (pixels inside the image,
/// object ids of the scene and of the right kind, depths on the depth grid, tiles of the
/// screen), so that a damaged trace is an error and never a panic. `Err` names the first
/// item that does not fit.
pub fn check_items(setup: &Setup<'_>, streams: &[Vec<Item>]) -> Result<(), String> {
    let objs = &setup.scene.objects;
    let zmax = 2u64 << setup.arch.algorithm.depth_bits;
    let tile = setup.arch.cycle.tile_size.max(1);
    let tiles = u64::from(setup.width.div_ceil(tile)) * u64::from(setup.height.div_ceil(tile));
    if streams.len() != setup.arch.cycle.pipelines as usize {
        return Err(format!(
            "{} stream(s) for {} pipeline(s)",
            streams.len(),
            setup.arch.cycle.pipelines
        ));
    }
    for (s, items) in streams.iter().enumerate() {
        for (k, it) in items.iter().enumerate() {
            let bad = |m: String| Err(format!("stream {s}, item {k} (cycle {}): {m}", it.cycle));
            match &it.msg {
                Msg::Work(w) => {
                    let (x, y) = w.leaf.xy();
                    if x >= setup.width || y >= setup.height {
                        return bad(format!(
                            "pixel ({x}, {y}) outside the {}x{} image",
                            setup.width, setup.height
                        ));
                    }
                    match &w.leaf {
                        Leaf::Segment {
                            z2a, z2b, media, ..
                        } => {
                            if z2a >= z2b || *z2b > zmax {
                                return bad(format!("segment depths {z2a}..{z2b} off the grid"));
                            }
                            if let Some(m) = media
                                .iter()
                                .find(|&m| m >= objs.len() || objs[m].material.is_opaque())
                            {
                                return bad(format!("object {m} is not a medium of the scene"));
                            }
                        }
                        Leaf::Hit { id, z2, .. } => {
                            if *id >= objs.len() || !objs[*id].material.is_opaque() {
                                return bad(format!("object {id} is not an opaque object"));
                            }
                            if *z2 > zmax {
                                return bad(format!("hit depth {z2} off the grid"));
                            }
                        }
                    }
                }
                Msg::TileStart { tile: t } if u64::from(*t) >= tiles => {
                    return bad(format!("tile {t} of {tiles}"));
                }
                _ => {}
            }
        }
    }
    Ok(())
}

/// Replays `streams` (one per pipeline, from [`crate::vvt::read_items`], checked with
/// [`check_items`]) into the units downstream of `link` for the frame prepared in `setup`.
/// The result has the shape of [`crate::run`]'s; the per-pixel cost map is empty (no
/// subdivision stage), and each pipeline's source is the unit `pN.replay`.
pub fn replay(
    setup: &Setup<'_>,
    link_name: &str,
    streams: Vec<Vec<Item>>,
    inject: Inject,
) -> Result<CycleRun, SimError> {
    replay_with(setup, link_name, streams, inject, &mut [])
}

/// [`replay`] with observers attached to the engine (read-only, as in [`crate::run_with`]:
/// the progress bar of `vvsim replay`).
pub fn replay_with(
    setup: &Setup<'_>,
    link_name: &str,
    streams: Vec<Vec<Item>>,
    inject: Inject,
    observers: &mut [&mut dyn vv_sim::Observer<Msg>],
) -> Result<CycleRun, SimError> {
    let stage = Stage::of(link_name).unwrap_or(Stage::Texture);
    let cfg = setup.arch.cycle;
    let (u, l) = (cfg.units, cfg.links);
    // The longest wait between two recorded items is legitimate here (the upstream that
    // filled it is not simulated): the watchdog allows it on top of the model's own.
    let gap = streams
        .iter()
        .flat_map(|s| s.windows(2).map(|w| w[1].cycle - w[0].cycle))
        .chain(streams.iter().filter_map(|s| s.first().map(|i| i.cycle)))
        .max()
        .unwrap_or(0);
    let mut e: Engine<Msg, Hw<'_, '_>> = Engine::new(EngineConfig {
        mode: if cfg.skips.smart_ticking {
            TickMode::Smart
        } else {
            TickMode::Naive
        },
        watchdog_cycles: watchdog_cycles(setup).saturating_add(gap),
        sample_every: None,
    });
    let mut mem_pairs = Vec::new();
    let mut fb_pairs = Vec::new();
    for (i, items) in streams.into_iter().enumerate() {
        let f = |n: &str| format!("p{i}.{n}");
        let share = crate::share::Share {
            index: i as u32,
            count: cfg.pipelines,
            tile: cfg.tile_size,
            mapping: cfg.mapping,
            current: None,
            sample: None,
        };
        let to_tex = (stage <= Stage::Texture)
            .then(|| link(&mut e, f("subdivision->texture"), l.subdivision_to_texture))
            .transpose()?;
        let to_shader = (stage <= Stage::Shader)
            .then(|| link(&mut e, f("texture->shader"), l.texture_to_shader))
            .transpose()?;
        let to_acc = link(&mut e, f("shader->accumulator"), l.shader_to_accumulator)?;
        let done = link(&mut e, f("accumulator->subdivision(done)"), l.done_feedback)?;
        let mem = (stage <= Stage::Texture)
            .then(|| -> Result<_, SimError> {
                Ok((
                    link(&mut e, f("texture->memory"), l.memory_request)?,
                    link(&mut e, f("memory->texture"), l.memory_response)?,
                ))
            })
            .transpose()?;
        let fb = (
            link(&mut e, f("accumulator->memory"), l.accumulator_to_memory)?,
            link(&mut e, f("memory->accumulator"), l.memory_to_accumulator)?,
        );
        let first = to_tex.or(to_shader).unwrap_or(to_acc);
        let src = TraceSource::new(first, done, items, inject);
        add(&mut e, f("replay"), Hw::Replay(Box::new(src)))?;
        if let (Some(input), Some(output), Some(m)) = (to_tex, to_shader, mem) {
            let bypass = cfg.skips.texture_bypass;
            let tex = TextureUnit::new(setup, input, output, m, u.texture, bypass);
            add(&mut e, f("texture"), Hw::Texture(Box::new(tex)))?;
            mem_pairs.push(m);
        }
        if let Some(input) = to_shader {
            let sh = Shader::new(setup, input, to_acc, u.shader);
            add(&mut e, f("shader"), Hw::Shader(sh))?;
        }
        let links = accumulator::Links {
            input: to_acc,
            done,
            mem_req: fb.0,
            mem_resp: fb.1,
        };
        let acc = Accumulator::new(setup, links, u.accumulator, share);
        add(&mut e, f("accumulator"), Hw::Accumulator(Box::new(acc)))?;
        fb_pairs.push(fb);
    }
    // The shared memory: every texture unit, then every accumulator (as in `run`).
    let line_bytes = u.texture.cache_line_texels * u.texture.texel_bytes;
    let pairs: Vec<(FifoId, FifoId)> = mem_pairs.into_iter().chain(fb_pairs).collect();
    let mem = Memory::new(
        pairs.iter().map(|p| p.0).collect(),
        pairs.iter().map(|p| p.1).collect(),
        u.memory,
        line_bytes,
    );
    add(&mut e, "memory", Hw::Memory(mem))?;
    let cycles = crate::run_engine(&mut e, observers)?;
    Ok(collect(setup, e, cycles))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_and_their_fields() {
        assert_eq!(Stage::of("subdivision->texture"), Some(Stage::Texture));
        assert_eq!(Stage::of("shader->accumulator"), Some(Stage::Accumulator));
        assert_eq!(Stage::of("setup->subdivision"), None);
        let t = Stage::Texture.downstream_paths();
        assert!(t.contains(&"cycle.units.texture") && t.contains(&"cycle.units.memory"));
        assert!(!Stage::Shader
            .downstream_paths()
            .contains(&"cycle.units.texture"));
        // merge takes exactly the downstream fields.
        let base = ArchConfig::baseline();
        let mut other = ArchConfig::narrow();
        other.cycle.units.texture.latency += 3;
        other.cycle.units.subdivision.issue_width += 1;
        let m = Stage::Texture.merge(&base, &other);
        assert_eq!(m.cycle.units.texture, other.cycle.units.texture);
        assert_eq!(m.cycle.units.subdivision, base.cycle.units.subdivision);
        assert_eq!(m.datapath, base.datapath);
        let m = Stage::Shader.merge(&base, &other);
        assert_eq!(m.cycle.units.texture, base.cycle.units.texture);
    }
}
