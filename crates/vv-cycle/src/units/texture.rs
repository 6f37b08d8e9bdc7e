//! The texture/MIP unit: segment length and texture coordinates, LOD, the texel cache, line
//! requests to the shared texture memory, and the filter, in order.
//!
//! The values come from the texture datapath (`Setup::sample_media`, the same step the
//! functional model runs); the cache and memory only decide *when* an item may leave. Which
//! texels a read touches is worked out from the f64 coordinates: a timing estimate that
//! cannot change a pixel. Hits and untextured segments bypass address generation, cache and
//! filter (one cycle) unless the bypass is switched off.

use crate::cache::{CacheConfig, TexelCache};
use crate::msg::{Msg, Work};
use std::collections::VecDeque;
use vv_fixed::NoCount;
use vv_pipeline::functional::{Leaf, Setup};
use vv_scene::Filter;
use vv_sim::{Ctx, FifoId, Tick, Unit};

/// Texture-unit event counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TextureStats {
    /// Texels read by filters (1 nearest, 4 bilinear, 8 trilinear per textured medium).
    pub texels_fetched: u64,
    /// Cache line look-ups that hit.
    pub cache_hits: u64,
    /// Cache line look-ups that missed (each one a memory request).
    pub cache_misses: u64,
    /// Items that went around address generation, cache and filter (hits, untextured).
    pub bypassed: u64,
    /// Items that went through the texture pipeline.
    pub textured: u64,
}

struct Slot {
    seq: u64,
    work: Option<Box<Work>>,
    eof: bool,
    pending_lines: u32,
    ready_at: u64,
}

pub struct TextureUnit<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    output: FifoId,
    mem_req: FifoId,
    mem_resp: FifoId,
    latency: u64,
    max_misses: usize,
    bypass: bool,
    cache: TexelCache,
    /// Texel address of each texture's level 0 and each level's offset from it.
    bases: Vec<Vec<u64>>,
    queue: VecDeque<Slot>,
    backlog: VecDeque<(u64, u64)>,
    outstanding: usize,
    next_seq: u64,
    lines: Vec<u64>,
    pub stats: TextureStats,
}

impl<'s, 'a> TextureUnit<'s, 'a> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        setup: &'s Setup<'a>,
        input: FifoId,
        output: FifoId,
        mem_req: FifoId,
        mem_resp: FifoId,
        latency: u32,
        max_misses: u32,
        cache: &CacheConfig,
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
        TextureUnit {
            setup,
            input,
            output,
            mem_req,
            mem_resp,
            latency: latency as u64,
            max_misses: max_misses as usize,
            bypass,
            cache: TexelCache::new(cache),
            bases,
            queue: VecDeque::new(),
            backlog: VecDeque::new(),
            outstanding: 0,
            next_seq: 0,
            lines: Vec::new(),
            stats: TextureStats::default(),
        }
    }

    /// The cache lines (deduplicated, in `self.lines`) and texel count of a segment's reads.
    fn footprint(&mut self, leaf: &Leaf) -> u64 {
        self.lines.clear();
        let Leaf::Segment {
            x,
            y,
            z2a,
            z2b,
            media,
            ..
        } = leaf
        else {
            return 0;
        };
        let (mid, len) = self.setup.segment_geometry(*x, *y, *z2a, *z2b);
        let bias = self.setup.arch.algorithm.lod_bias;
        let mut texels = 0;
        for t in self.setup.textures_of(media) {
            let tex = &self.setup.scene.textures[t];
            let lod = tex.lod(len, bias);
            let uvw = tex.coords(mid);
            let levels: &[usize] = &match tex.filter {
                Filter::Nearest | Filter::Bilinear => [lod.round() as usize; 2],
                Filter::Trilinear => [
                    lod.floor() as usize,
                    (lod.floor() as usize + 1).min(tex.max_level()),
                ],
            };
            let levels = if levels[0] == levels[1] {
                &levels[..1]
            } else {
                levels
            };
            for &lv in levels {
                let l = &tex.levels[lv];
                let [nx, ny, nz] = l.dims;
                let z = ((uvw[2] * nz as f64) as usize).min(nz - 1);
                let mut touch = |xi: usize, yi: usize| {
                    let addr = self.bases[t][lv] + ((z * ny + yi) * nx + xi) as u64;
                    let line = self.cache.line_of(addr);
                    if !self.lines.contains(&line) {
                        self.lines.push(line);
                    }
                };
                if tex.filter == Filter::Nearest {
                    touch(
                        ((uvw[0] * nx as f64) as usize).min(nx - 1),
                        ((uvw[1] * ny as f64) as usize).min(ny - 1),
                    );
                    texels += 1;
                } else {
                    let fx = (uvw[0] * nx as f64 - 0.5).floor() as i64;
                    let fy = (uvw[1] * ny as f64 - 0.5).floor() as i64;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        touch(
                            (fx + dx).rem_euclid(nx as i64) as usize,
                            (fy + dy).rem_euclid(ny as i64) as usize,
                        );
                    }
                    texels += 4;
                }
            }
        }
        texels
    }
}

impl Unit<Msg> for TextureUnit<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        let mut progress = false;
        let mut stalled = false;
        let mut wait = false;
        while let Some(m) = ctx.pop(self.mem_resp) {
            progress = true;
            if let Msg::LineResponse { seq } = m {
                self.outstanding -= 1;
                if let Some(s) = self.queue.iter_mut().find(|s| s.seq == seq) {
                    s.pending_lines -= 1;
                }
            }
        }
        while let Some(&(seq, line)) = self.backlog.front() {
            if ctx
                .push(self.mem_req, Msg::LineRequest { seq, line })
                .is_err()
            {
                stalled = true;
                break;
            }
            self.backlog.pop_front();
            self.outstanding += 1;
            progress = true;
        }
        // In order: the head leaves when its lines are back and its pipeline time is over.
        while let Some(head) = self.queue.front() {
            if head.pending_lines > 0 {
                break;
            }
            if head.ready_at > now {
                ctx.wake_at(head.ready_at);
                wait = true;
                break;
            }
            let mut slot = self.queue.pop_front().expect("head exists");
            let msg = if slot.eof {
                Msg::EndOfFrame
            } else {
                Msg::Work(slot.work.take().expect("work present"))
            };
            match ctx.push(self.output, msg) {
                Ok(()) => progress = true,
                Err(r) => {
                    match r.item {
                        Msg::Work(w) => slot.work = Some(w),
                        _ => slot.eof = true,
                    }
                    self.queue.push_front(slot);
                    stalled = true;
                    break;
                }
            }
        }
        let room = self.queue.len() < self.latency as usize + self.max_misses;
        if room && self.outstanding + self.backlog.len() < self.max_misses {
            if let Some(m) = ctx.pop(self.input) {
                progress = true;
                let seq = self.next_seq;
                self.next_seq += 1;
                let mut slot = Slot {
                    seq,
                    work: None,
                    eof: false,
                    pending_lines: 0,
                    ready_at: now + 1,
                };
                match m {
                    Msg::Work(mut w) => {
                        if matches!(w.leaf, Leaf::Segment { .. }) {
                            w.medium = self.setup.sample_media(&w.leaf, &mut NoCount);
                        }
                        let texels = self.footprint(&w.leaf);
                        if texels > 0 {
                            self.stats.textured += 1;
                            self.stats.texels_fetched += texels;
                            for i in 0..self.lines.len() {
                                let line = self.lines[i];
                                if self.cache.access(line) {
                                    self.stats.cache_hits += 1;
                                } else {
                                    self.stats.cache_misses += 1;
                                    self.backlog.push_back((seq, line));
                                    slot.pending_lines += 1;
                                }
                            }
                            slot.ready_at = now + self.latency;
                        } else if self.bypass {
                            self.stats.bypassed += 1;
                        } else {
                            slot.ready_at = now + self.latency;
                        }
                        slot.work = Some(w);
                    }
                    _ => slot.eof = true,
                }
                self.queue.push_back(slot);
            }
        }
        super::outcome(progress, stalled, wait)
    }

    fn has_work(&self) -> bool {
        !self.queue.is_empty() || !self.backlog.is_empty() || self.outstanding > 0
    }

    fn describe(&self) -> String {
        format!(
            "{} item(s) queued, {} line(s) at memory, {} to request",
            self.queue.len(),
            self.outstanding,
            self.backlog.len()
        )
    }
}
