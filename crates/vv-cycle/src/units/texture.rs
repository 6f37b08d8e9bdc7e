//! The texture/MIP unit: segment length and texture coordinates, LOD, the texel cache, line
//! requests to the shared texture memory, and the filter, in order.
//!
//! The values come from the texture datapath (`Setup::sample_media`, the same step the
//! functional model runs); the cache and memory only decide *when* an item may leave. Which
//! texels a read touches comes from the filter itself (`Setup::sample_media_reads` hands
//! every tap over as the filter reads it, `datapath::texture::sample_taps`), so the lines
//! fetched are the lines the filter reads and no tap is computed twice.
//!
//! Cost model: a textured item occupies the address/filter stage for max(⌈taps /
//! taps_per_cycle⌉, bank cycles, 1) cycles, where taps are the texels its filters read (1
//! nearest, 4 bilinear, 8 trilinear per texture read) and bank cycles the most lines it looks
//! up in one of `cache_banks` banks (line mod banks); it is ready `latency − 1` cycles after
//! the stage, once every line it needs is filled. A miss waits for a free miss slot (at most
//! `outstanding_misses` in flight); a hit on a line still being filled waits for that fill.
//! Items leave in order. Hits and untextured segments go around the stage in one cycle when
//! `texture_bypass` is on; off, they take the stage for a cycle and the full latency.

use super::{outcome, stat, Bound, HwUnit, Ports};
use crate::cache::TexelCache;
use crate::msg::Msg;
use std::collections::VecDeque;
use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::{Leaf, Setup};
use vv_pipeline::timing::TextureParams;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

/// Texture-unit event counts (summed over pipelines in the report's `work`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TextureStats {
    /// Texels read by filters (the taps).
    pub texels_fetched: u64,
    /// Cache line look-ups that hit.
    pub cache_hits: u64,
    /// Cache line look-ups that missed (each one a memory request).
    pub cache_misses: u64,
    /// Hits on a line whose fill was still in flight (merged into that fill).
    pub merged_misses: u64,
    /// Items that went around the texture pipeline (hits, untextured segments).
    pub bypassed: u64,
    /// Items with texture reads.
    pub textured: u64,
}

impl std::ops::AddAssign for TextureStats {
    /// Sums pipelines (a new field must be added here, once).
    fn add_assign(&mut self, o: TextureStats) {
        self.texels_fetched += o.texels_fetched;
        self.cache_hits += o.cache_hits;
        self.cache_misses += o.cache_misses;
        self.merged_misses += o.merged_misses;
        self.bypassed += o.bypassed;
        self.textured += o.textured;
    }
}

struct Slot {
    msg: Option<Msg>,
    ready_at: u64,
    /// Lines this item still waits for.
    lines: Vec<u64>,
    /// Went through the address/filter stage (not bypassed).
    staged: bool,
}

pub struct TextureUnit<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    output: FifoId,
    mem_req: FifoId,
    mem_resp: FifoId,
    p: TextureParams,
    bypass: bool,
    cache: TexelCache,
    /// Texel address of each texture's level 0 and each level's offset from it.
    bases: Vec<Vec<u64>>,
    queue: VecDeque<Slot>,
    /// Lines missed, not yet requested.
    backlog: VecDeque<u64>,
    /// Lines requested and not yet filled.
    filling: Vec<u64>,
    /// First cycle the address/filter stage is free.
    stage_free: u64,
    lines: Vec<u64>,
    spare: Vec<Vec<u64>>,
    reg: DatapathRegistry,
    pub stats: TextureStats,
    stage_cycles: u64,
    taps: u64,
    lookups: u64,
}

impl<'s, 'a> TextureUnit<'s, 'a> {
    pub fn new(
        setup: &'s Setup<'a>,
        input: FifoId,
        output: FifoId,
        mem: (FifoId, FifoId),
        p: TextureParams,
        bypass: bool,
    ) -> Self {
        let mut next = 0u64;
        let bases = setup
            .scene
            .textures
            .iter()
            .map(|t| {
                t.levels
                    .iter()
                    .map(|l| {
                        let b = next;
                        next += (l.dims[0] * l.dims[1] * l.dims[2]) as u64;
                        b
                    })
                    .collect()
            })
            .collect();
        let mut reg = setup.registry.clone();
        reg.reset();
        // The most cache lines one item reads: 8 taps (trilinear) per textured medium it
        // may cross. Every line list is allocated here, one per queue slot and one in
        // flight, so none grows while the frame runs.
        let textured = setup
            .scene
            .objects
            .iter()
            .filter(|o| {
                matches!(
                    o.material,
                    vv_scene::Material::Translucent {
                        texture: Some(_),
                        ..
                    }
                )
            })
            .count();
        let max_lines = 8 * textured.max(1);
        let slots = p.queue as usize + 1;
        TextureUnit {
            setup,
            input,
            output,
            mem_req: mem.0,
            mem_resp: mem.1,
            p,
            bypass,
            cache: TexelCache::new(&setup.arch.cycle.units.cache()),
            bases,
            queue: VecDeque::with_capacity(p.queue as usize),
            backlog: VecDeque::with_capacity(slots * max_lines),
            filling: Vec::with_capacity(p.outstanding_misses as usize),
            stage_free: 0,
            lines: Vec::with_capacity(max_lines),
            spare: (0..slots).map(|_| Vec::with_capacity(max_lines)).collect(),
            reg,
            stats: TextureStats::default(),
            stage_cycles: 0,
            taps: 0,
            lookups: 0,
        }
    }

    /// Cycles the banked cache needs for `self.lines`: the most lines in one bank.
    fn bank_cycles(&self) -> u64 {
        let banks = u64::from(self.p.cache_banks);
        // Lines per bank, counted in one pass when the banks fit a small array.
        const SMALL: usize = 16;
        if banks as usize <= SMALL {
            let mut per = [0u64; SMALL];
            for &l in &self.lines {
                per[(l % banks) as usize] += 1;
            }
            return per[..banks as usize].iter().copied().max().unwrap_or(0);
        }
        self.lines
            .iter()
            .map(|&l| {
                self.lines
                    .iter()
                    .filter(|&&m| m % banks == l % banks)
                    .count()
            })
            .max()
            .unwrap_or(0) as u64
    }

    /// Fills from memory release the items waiting for them.
    fn take_fills(&mut self, ctx: &mut Ctx<'_, Msg>) {
        while let Some(m) = ctx.pop(self.mem_resp) {
            if let Msg::LineResponse { line } = m {
                if let Some(i) = self.filling.iter().position(|&l| l == line) {
                    self.filling.swap_remove(i);
                }
                for s in self.queue.iter_mut() {
                    s.lines.retain(|&l| l != line);
                }
            }
        }
    }

    /// Line requests, while miss slots are free. Returns whether one was refused.
    fn request(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        while let Some(&line) = self.backlog.front() {
            if self.filling.len() >= self.p.outstanding_misses as usize {
                return false;
            }
            if ctx.push(self.mem_req, Msg::LineRequest { line }).is_err() {
                return true;
            }
            self.backlog.pop_front();
            self.filling.push(line);
        }
        false
    }

    /// In order: the head leaves when its lines are filled and its pipeline time is over.
    fn send(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        while let Some(head) = self.queue.front_mut() {
            if !head.lines.is_empty() || head.ready_at > now {
                return false;
            }
            let msg = head.msg.take().expect("item present");
            let words = msg.words();
            if let Err(r) = ctx.push_words(self.output, msg, words) {
                head.msg = Some(r.item);
                return true;
            }
            let s = self.queue.pop_front().expect("head exists");
            self.spare.push(s.lines);
        }
        false
    }

    /// Takes the next item in: around the stage, or into it when it is free.
    fn accept(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        let mut started = false;
        while self.queue.len() < self.p.queue as usize {
            let Some(m) = ctx.peek(self.input) else {
                break;
            };
            let around = match m {
                Msg::Work(w) => self.bypass && !textured(self.setup, &w.leaf),
                _ => true,
            };
            if !around && self.stage_free > now {
                break;
            }
            let mut m = ctx.pop(self.input).expect("peeked");
            let mut lines = self.spare.pop().unwrap_or_default();
            lines.clear();
            let mut slot_ready = now + 1;
            let mut staged = false;
            if let Msg::Work(w) = &mut m {
                // The footprint: the cache lines the filters read (deduplicated, in
                // `self.lines`) and their texel count, as the datapath step reads them.
                self.lines.clear();
                let mut taps = 0;
                if matches!(w.leaf, Leaf::Segment { .. }) {
                    let (bases, cache, found) = (&self.bases, &self.cache, &mut self.lines);
                    let textures = &self.setup.scene.textures;
                    w.set_medium(self.setup.sample_media_reads(
                        &w.leaf,
                        &mut self.reg,
                        |t, lv, x, y, z| {
                            let [nx, ny, _] = textures[t].levels[lv].dims;
                            let addr = bases[t][lv] + ((z * ny + y) * nx + x) as u64;
                            let line = cache.line_of(addr);
                            if !found.contains(&line) {
                                found.push(line);
                            }
                            taps += 1;
                        },
                    ));
                }
                if !around {
                    let banks = self.bank_cycles();
                    if taps > 0 {
                        self.stats.textured += 1;
                        self.stats.texels_fetched += taps;
                    }
                    self.taps += taps;
                    self.lookups += self.lines.len() as u64;
                    for i in 0..self.lines.len() {
                        let line = self.lines[i];
                        let filling = self.filling.contains(&line) || self.backlog.contains(&line);
                        if self.cache.access(line) {
                            if filling {
                                self.stats.merged_misses += 1;
                                lines.push(line);
                            } else {
                                self.stats.cache_hits += 1;
                            }
                        } else if filling {
                            // Evicted while its fill is still in flight: wait for that fill.
                            self.stats.merged_misses += 1;
                            lines.push(line);
                        } else {
                            self.stats.cache_misses += 1;
                            self.backlog.push_back(line);
                            lines.push(line);
                        }
                    }
                    let occ = taps
                        .div_ceil(self.p.taps_per_cycle.into())
                        .max(banks)
                        .max(1);
                    self.stage_free = now + occ;
                    self.stage_cycles += occ;
                    slot_ready = now + occ - 1 + u64::from(self.p.latency);
                    staged = true;
                    started = true;
                } else {
                    self.stats.bypassed += 1;
                }
            }
            self.queue.push_back(Slot {
                msg: Some(m),
                ready_at: slot_ready,
                lines,
                staged,
            });
        }
        started
    }
}

/// Whether a leaf reads a texture (a segment with a textured medium).
fn textured(setup: &Setup<'_>, leaf: &Leaf) -> bool {
    match leaf {
        Leaf::Segment { media, .. } => setup.textures_of(*media).next().is_some(),
        Leaf::Hit { .. } => false,
    }
}

impl Unit<Msg> for TextureUnit<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        self.take_fills(ctx);
        let req_refused = self.request(ctx);
        let out_refused = self.send(ctx);
        let started = self.accept(ctx);
        let req_refused = req_refused || self.request(ctx);
        let now = ctx.now();
        // Busy while the stage, a miss or a staged item is in flight; bypassed items are
        // not the texture pipeline's work.
        let mut in_flight =
            self.stage_free > now || !self.filling.is_empty() || !self.backlog.is_empty();
        for s in &self.queue {
            if s.ready_at > now {
                ctx.wake_at(s.ready_at);
            }
            in_flight |= s.staged && (s.ready_at > now || !s.lines.is_empty());
        }
        if self.stage_free > now {
            ctx.wake_at(self.stage_free);
        }
        outcome(started, in_flight, out_refused || req_refused, false)
    }

    #[inline]
    fn has_work(&self) -> bool {
        !self.queue.is_empty() || !self.backlog.is_empty() || !self.filling.is_empty()
    }

    fn describe(&self) -> String {
        format!(
            "{} item(s) queued, {} line(s) at memory, {} to request",
            self.queue.len(),
            self.filling.len(),
            self.backlog.len()
        )
    }
}

impl HwUnit for TextureUnit<'_, '_> {
    const STATS: &'static [StatDesc] = &[
        stat("textured", "items", "items with texture reads"),
        stat(
            "bypassed",
            "items",
            "hits and untextured segments that went around the texture pipeline",
        ),
        stat(
            "taps",
            "texels",
            "texels read by the filters (1 nearest, 4 bilinear, 8 trilinear per read)",
        ),
        stat("lookups", "lines", "cache line look-ups"),
        stat("cache_hits", "lines", "look-ups that hit a filled line"),
        stat(
            "cache_misses",
            "lines",
            "look-ups that missed (each one a memory request)",
        ),
        stat(
            "merged_misses",
            "lines",
            "look-ups that hit a line whose fill was in flight (they wait for it)",
        ),
        stat(
            "stage_cycles",
            "cycles",
            "cycles of the address/filter stage (Σ per item of its cost formula)",
        ),
    ];

    fn stat_values(&self) -> Vec<u64> {
        let s = &self.stats;
        vec![
            s.textured,
            s.bypassed,
            self.taps,
            self.lookups,
            s.cache_hits,
            s.cache_misses,
            s.merged_misses,
            self.stage_cycles,
        ]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: vec![self.input, self.mem_resp],
            outputs: vec![self.output, self.mem_req],
        }
    }

    /// Σ per staged item max(⌈taps / taps_per_cycle⌉, bank cycles, 1): the stage is serial.
    fn bound(&self) -> Bound {
        Bound {
            work: self.taps,
            unit: "taps",
            bound_cycles: self.stage_cycles,
        }
    }

    fn registry(&self) -> Option<&DatapathRegistry> {
        Some(&self.reg)
    }
}
