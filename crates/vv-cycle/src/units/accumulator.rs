//! The opacity accumulator: eqs. (3.1) and (4) through the accumulator datapath, ε
//! termination, the done messages back to the subdivision stage, the on-chip frame-buffer
//! tile buffer backed by memory, and the resolve through it at frame end. Work for a pixel
//! that is already done is dropped and counted: the feedback path has latency, so some
//! always arrives.
//!
//! Cost: one item enters the `latency`-stage pipeline per cycle, in order. An item reads its
//! pixel's T, which the previous item of the same pixel writes at the end of the pipeline:
//! without forwarding it enters `latency` cycles after that one (the read-after-write
//! hazard; the common case in depth-first order), with forwarding one cycle after. The done
//! message of an ε-terminated pixel leaves when its T is written.
//!
//! Frame buffer: pixel states live in tiles of `tile_size`² pixels, `tile_buffer_tiles` of
//! them on chip (LRU). An item whose tile is not on chip waits: the least recently used tile
//! is written back (tile pixels × `pixel_state_bytes`), and the tile is read back from memory
//! if it was written back before (a tile touched for the first time starts on chip, T = 1,
//! C = 0). At frame end, after the pipeline drains, every own tile is resolved at
//! `resolve_pixels_per_cycle` (on-chip tiles first, then the written-back ones read again)
//! and written out (tile pixels × `pixel_out_bytes`); the frame ends when memory has
//! acknowledged the last write. The done flags are on chip (a bit per pixel). The tile buffer
//! decides only when; the pixel values are the datapath's, kept for the whole frame.

use super::{outcome, stat, Bound, HwUnit, Ports};
use crate::msg::Msg;
use crate::share::{owns, tile_index, Mapping, Share};
use std::collections::VecDeque;
use vv_fixed::DatapathRegistry;
use vv_pipeline::datapath::accumulator::Pixel;
use vv_pipeline::functional::{Leaf, Setup};
use vv_pipeline::timing::AccumulatorParams;
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TileState {
    /// Never touched: its pixels are T = 1, C = 0.
    Untouched,
    /// On chip (and when, for LRU).
    Resident,
    /// Being read back from memory.
    Loading,
    /// Written back to memory.
    InMemory,
    /// Resolved and written out (frame end).
    Resolved,
}

/// The links of the accumulator.
pub struct Links {
    pub input: FifoId,
    pub done: FifoId,
    pub mem_req: FifoId,
    pub mem_resp: FifoId,
}

pub struct Accumulator<'s, 'a> {
    setup: &'s Setup<'a>,
    links: Links,
    p: AccumulatorParams,
    share: Share<'s>,
    /// Every pixel of the frame (a pipeline only ever touches its own tiles' pixels).
    pub pixels: Vec<Pixel>,
    pub done: Vec<bool>,
    /// Per pixel, the cycle its last item entered the pipeline (+1; 0 = never).
    last_entry: Vec<u64>,
    /// Per pixel, the cycle its value was last written by an item at the pipeline's end
    /// (0 = never): the completion map. Recorded only, read by nothing in the model.
    pub written: Vec<u64>,
    /// The cycle the last item entered (+1).
    entered: u64,
    /// Done messages: (ready cycle, x, y).
    outgoing: VecDeque<(u64, u32, u32)>,
    // The tile buffer.
    tiles_x: u32,
    state: Vec<TileState>,
    /// Per tile, its last use (LRU) while on chip or loading.
    stamp: Vec<u64>,
    on_chip: Vec<u32>,
    clock: u64,
    to_mem: VecDeque<Msg>,
    writes_pending: u64,
    /// Tiles being read back.
    loading: u32,
    /// Frame end: the own tiles in resolve order, the next one, pixels of it done.
    resolve: Option<(Vec<u32>, usize, u64)>,
    /// The resolve's tile order, allocated at setup (moved into `resolve` at the end of the
    /// frame).
    order: Vec<u32>,
    /// Resolve may start at this cycle (the pipeline has drained).
    resolve_from: u64,
    resolved: bool,
    /// Pixels this pipeline resolves: its tiles', counted when the frame ends.
    own_pixels: u64,
    /// Dynamic mapping: the tiles this pipeline was given (from the tile markers).
    assigned: Vec<u32>,
    pub counters: Counters,
    reg: DatapathRegistry,
    /// Segments and hits that arrived for pixels already done.
    pub dropped_in_flight: u64,
    /// Per pixel, the depth (half steps) where its last accepted leaf ended.
    depth_reached: Vec<u64>,
    /// Leaves that arrived in front of a leaf already accumulated for their pixel: per-pixel
    /// depth order broken (must stay 0).
    pub order_violations: u64,
    segments: u64,
    items: u64,
    tiles_allocated: u64,
    tile_loads: u64,
    tile_writebacks: u64,
}

impl<'s, 'a> Accumulator<'s, 'a> {
    pub fn new(setup: &'s Setup<'a>, links: Links, p: AccumulatorParams, share: Share<'s>) -> Self {
        let mut reg = setup.registry.clone();
        reg.reset();
        let (w, h) = (setup.width, setup.height);
        let tiles_x = w.div_ceil(share.tile);
        let tiles = (tiles_x * h.div_ceil(share.tile)) as usize;
        Accumulator {
            setup,
            links,
            p,
            share,
            pixels: vec![setup.pixel_state(); setup.pixels()],
            done: vec![false; setup.pixels()],
            last_entry: vec![0; setup.pixels()],
            written: vec![0; setup.pixels()],
            entered: 0,
            outgoing: VecDeque::with_capacity(p.done_buffer as usize),
            tiles_x,
            state: vec![TileState::Untouched; tiles],
            stamp: vec![0; tiles],
            on_chip: Vec::with_capacity(p.tile_buffer_tiles as usize),
            clock: 0,
            // Frame-buffer requests wait here for the memory link: at most a write-back
            // and a load per on-chip tile, or one write per tile at the resolve.
            to_mem: VecDeque::with_capacity(tiles + 2 * p.tile_buffer_tiles as usize),
            writes_pending: 0,
            loading: 0,
            resolve: None,
            order: Vec::with_capacity(tiles),
            resolve_from: 0,
            resolved: false,
            own_pixels: 0,
            assigned: Vec::with_capacity(tiles),
            counters: Counters::default(),
            reg,
            dropped_in_flight: 0,
            depth_reached: vec![0; setup.pixels()],
            order_violations: 0,
            segments: 0,
            items: 0,
            tiles_allocated: 0,
            tile_loads: 0,
            tile_writebacks: 0,
        }
    }

    /// Cycles between two items of one pixel.
    fn gap(&self) -> u64 {
        if self.p.forwarding {
            1
        } else {
            u64::from(self.p.latency)
        }
    }

    fn tile_of(&self, pixel: usize) -> u32 {
        let (w, t) = (self.setup.width, self.share.tile);
        let (x, y) = (pixel as u32 % w, pixel as u32 / w);
        tile_index(x / t, y / t, w, t)
    }

    /// Pixels of tile `t` inside the image.
    fn tile_pixels(&self, t: u32) -> u64 {
        let s = self.share.tile;
        let (x0, y0) = ((t % self.tiles_x) * s, (t / self.tiles_x) * s);
        let w = (x0 + s).min(self.setup.width) - x0;
        let h = (y0 + s).min(self.setup.height) - y0;
        u64::from(w * h)
    }

    fn request(&mut self, tile: u32, per_pixel: u32, write: bool) {
        let bytes = (self.tile_pixels(tile) * u64::from(per_pixel)).min(u32::MAX as u64) as u32;
        self.to_mem.push_back(Msg::FbRequest { tile, bytes, write });
        if write {
            self.writes_pending += 1;
        }
    }

    /// Makes room on chip for one more tile: the least recently used is written back.
    fn make_room(&mut self) {
        if self.on_chip.len() < self.p.tile_buffer_tiles as usize {
            return;
        }
        let (i, &victim) = self
            .on_chip
            .iter()
            .enumerate()
            .filter(|(_, &t)| self.state[t as usize] == TileState::Resident)
            .min_by_key(|(_, &t)| self.stamp[t as usize])
            .expect("a full buffer holds a resident tile (one miss at a time)");
        self.on_chip.swap_remove(i);
        self.state[victim as usize] = TileState::InMemory;
        self.tile_writebacks += 1;
        self.request(victim, self.p.pixel_state_bytes, true);
    }

    /// Whether tile `t` is on chip; if not, starts bringing it (returns false).
    fn bring(&mut self, t: u32) -> bool {
        if self.state[t as usize] == TileState::Loading {
            return false;
        }
        self.clock += 1;
        match self.state[t as usize] {
            TileState::Resident => {
                self.stamp[t as usize] = self.clock;
                true
            }
            TileState::Untouched => {
                self.make_room();
                self.on_chip.push(t);
                self.state[t as usize] = TileState::Resident;
                self.stamp[t as usize] = self.clock;
                self.tiles_allocated += 1;
                true
            }
            TileState::InMemory => {
                self.make_room();
                self.on_chip.push(t);
                self.state[t as usize] = TileState::Loading;
                self.loading += 1;
                self.stamp[t as usize] = self.clock;
                self.tile_loads += 1;
                self.request(t, self.p.pixel_state_bytes, false);
                false
            }
            // No item comes after the frame's end; a tile being loaded was handled above.
            TileState::Resolved | TileState::Loading => false,
        }
    }

    /// Memory answers: tiles read back, writes acknowledged.
    fn take_memory(&mut self, ctx: &mut Ctx<'_, Msg>) {
        while let Some(m) = ctx.pop(self.links.mem_resp) {
            if let Msg::FbResponse { tile, write } = m {
                if write {
                    self.writes_pending -= 1;
                } else {
                    self.state[tile as usize] = TileState::Resident;
                    self.loading -= 1;
                }
            }
        }
    }

    /// Sends done messages and memory requests. Returns whether one was refused.
    fn send(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        let mut refused = false;
        while let Some(&(ready, x, y)) = self.outgoing.front() {
            if ready > now {
                break;
            }
            if ctx.push(self.links.done, Msg::Done { x, y }).is_err() {
                refused = true;
                break;
            }
            self.outgoing.pop_front();
        }
        while let Some(m) = self.to_mem.pop_front() {
            if let Err(r) = ctx.push(self.links.mem_req, m) {
                self.to_mem.push_front(r.item);
                refused = true;
                break;
            }
        }
        refused
    }

    /// Takes one item into the pipeline. Returns (took or changed state, cycle to wait for).
    fn accept(&mut self, ctx: &mut Ctx<'_, Msg>) -> (bool, Option<u64>) {
        let now = ctx.now();
        if self.resolve.is_some() || self.outgoing.len() >= self.p.done_buffer as usize {
            return (false, None);
        }
        let pixel = match ctx.peek(self.links.input) {
            None => return (false, None),
            Some(Msg::Work(w)) => Some(w.leaf.pixel()),
            Some(_) => None,
        };
        let hazard = pixel.map_or(0, |i| match self.last_entry[i] {
            0 => 0,
            e => e - 1 + self.gap(),
        });
        let at = self.entered.max(hazard);
        if at > now {
            return (false, Some(at));
        }
        if let Some(i) = pixel.filter(|&i| !self.done[i]) {
            let t = self.tile_of(i);
            let before = self.state[t as usize];
            if !self.bring(t) {
                // Waiting for the tile (a state change only when the load started now).
                return (before == TileState::InMemory, None);
            }
        }
        let m = ctx.pop(self.links.input).expect("peeked");
        self.entered = now + 1;
        let lat = u64::from(self.p.latency);
        match m {
            Msg::Work(w) => {
                self.items += 1;
                let i = w.leaf.pixel();
                self.last_entry[i] = now + 1;
                let (start, end) = match w.leaf {
                    Leaf::Segment { z2a, z2b, .. } => (z2a, z2b),
                    Leaf::Hit { z2, .. } => (z2, z2),
                };
                if start < self.depth_reached[i] {
                    self.order_violations += 1;
                }
                self.depth_reached[i] = self.depth_reached[i].max(end);
                if self.done[i] {
                    self.dropped_in_flight += 1;
                    return (true, None);
                }
                // Its T and C are written when it leaves the `latency`-stage pipeline.
                self.written[i] = now + lat - 1;
                match w.leaf {
                    Leaf::Segment { .. } => {
                        self.segments += 1;
                        if let Some(med) = &w.medium() {
                            if self.setup.accumulate_segment(
                                &mut self.pixels[i],
                                med,
                                &mut self.reg,
                            ) {
                                self.counters.early_terminated_pixels += 1;
                                self.done[i] = true;
                                let (x, y) = w.leaf.xy();
                                self.outgoing.push_back((now + lat - 1, x, y));
                            }
                        }
                    }
                    Leaf::Hit { .. } => {
                        self.counters.hits += 1;
                        self.setup
                            .accumulate_hit(&mut self.pixels[i], w.colour(), &mut self.reg);
                        // The subdivision stage marked the pixel when it sent the hit.
                        self.done[i] = true;
                    }
                }
            }
            Msg::TileStart { tile } => self.assigned.push(tile),
            Msg::EndOfFrame => {
                // The resolve starts once the pipeline has drained: on-chip tiles first,
                // then untouched ones, then those written back.
                let rank = |s: TileState| match s {
                    TileState::Resident => 0,
                    TileState::Untouched => 1,
                    _ => 2,
                };
                // In the buffer allocated at setup; by rank, tile order within a rank.
                let mut order = std::mem::take(&mut self.order);
                order.clear();
                for r in 0..3 {
                    order.extend(
                        (0..self.state.len() as u32)
                            .filter(|&t| rank(self.state[t as usize]) == r && self.owns_tile(t)),
                    );
                }
                self.own_pixels = order.iter().map(|&t| self.tile_pixels(t)).sum();
                self.resolve = Some((order, 0, 0));
                self.resolve_from = now + lat;
            }
            _ => {}
        }
        (true, None)
    }

    fn owns_tile(&self, t: u32) -> bool {
        if self.share.mapping == Mapping::Dynamic {
            return self.assigned.contains(&t);
        }
        let s = self.share.tile;
        let (x0, y0) = ((t % self.tiles_x) * s, (t / self.tiles_x) * s);
        owns(self.share, x0, y0, 1, self.setup.width, self.setup.height)
    }

    /// One cycle of the resolve. Returns whether it did work.
    fn resolve_step(&mut self, now: u64) -> bool {
        if now < self.resolve_from || self.resolved {
            return false;
        }
        let Some((order, mut next, mut done_px)) = self.resolve.take() else {
            return false;
        };
        let mut work = false;
        // Read written-back tiles ahead, as room on chip allows (resolved tiles free it).
        for &t in &order[next..] {
            if self.on_chip.len() >= self.p.tile_buffer_tiles as usize {
                break;
            }
            if self.state[t as usize] == TileState::InMemory {
                self.on_chip.push(t);
                self.state[t as usize] = TileState::Loading;
                self.loading += 1;
                self.tile_loads += 1;
                self.request(t, self.p.pixel_state_bytes, false);
                work = true;
            }
        }
        if let Some(&t) = order.get(next) {
            if matches!(
                self.state[t as usize],
                TileState::Resident | TileState::Untouched
            ) {
                let px = self.tile_pixels(t);
                done_px = (done_px + u64::from(self.p.resolve_pixels_per_cycle)).min(px);
                work = true;
                if done_px == px {
                    if let Some(i) = self.on_chip.iter().position(|&c| c == t) {
                        self.on_chip.swap_remove(i);
                    }
                    self.state[t as usize] = TileState::Resolved;
                    self.request(t, self.p.pixel_out_bytes, true);
                    next += 1;
                    done_px = 0;
                }
            }
        } else if self.to_mem.is_empty() && self.writes_pending == 0 {
            self.resolved = true;
            work = true;
        }
        self.resolve = Some((order, next, done_px));
        work
    }
}

impl Accumulator<'_, '_> {
    /// Whether pixel `k`'s final value is this pipeline's.
    pub fn owns_pixel(&self, k: usize) -> bool {
        self.owns_tile(self.tile_of(k))
    }
}

impl Unit<Msg> for Accumulator<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        self.take_memory(ctx);
        let (took, wait) = self.accept(ctx);
        let resolving = self.resolve_step(now);
        let stalled = self.send(ctx);
        if let Some(at) = wait {
            ctx.wake_at(at);
        }
        // Items in the pipeline until `entered - 1 + latency`.
        let pipe_end = (self.entered + u64::from(self.p.latency)).saturating_sub(1);
        let mut in_flight = self.entered > 0 && pipe_end > now;
        if in_flight {
            ctx.wake_at(pipe_end);
        }
        if self.resolve.is_some() && !self.resolved && now < self.resolve_from {
            ctx.wake_at(self.resolve_from);
            in_flight = true;
        }
        if let Some(&(r, ..)) = self.outgoing.front() {
            if r > now {
                ctx.wake_at(r);
                in_flight = true;
            }
        }
        // Tiles on their way to or from memory are work in flight.
        in_flight |= self.writes_pending > 0 || self.loading > 0;
        let finished = self.resolved && self.outgoing.is_empty();
        outcome(took || resolving, in_flight, stalled, finished)
    }

    #[inline]
    fn has_work(&self) -> bool {
        !self.outgoing.is_empty() || !self.resolved
    }

    fn describe(&self) -> String {
        format!(
            "{} done message(s) waiting, {} tile(s) on chip, {} write(s) unacknowledged{}",
            self.outgoing.len(),
            self.on_chip.len(),
            self.writes_pending,
            match &self.resolve {
                Some((o, n, _)) => format!(", resolving tile {n} of {}", o.len()),
                None => String::new(),
            }
        )
    }
}

impl HwUnit for Accumulator<'_, '_> {
    const STATS: &'static [StatDesc] = &[
        stat("items", "items", "segments and hits that entered the pipeline"),
        stat("segments", "segments", "segments accumulated (eqs. 3.1 and 4)"),
        stat(
            "dropped_in_flight",
            "items",
            "items for pixels already done (the feedback's latency)",
        ),
        stat(
            "order_violations",
            "items",
            "items in front of one already accumulated for their pixel (must be 0)",
        ),
        stat("resolved_pixels", "pixels", "pixels resolved at frame end"),
        stat(
            "tiles_allocated",
            "tiles",
            "frame-buffer tiles started on chip at their first touch",
        ),
        stat(
            "tile_loads",
            "tiles",
            "frame-buffer tiles read back from memory (touched again, or resolved, after a write-back)",
        ),
        stat(
            "tile_writebacks",
            "tiles",
            "frame-buffer tiles evicted to memory to make room on chip",
        ),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![
            self.items,
            self.segments,
            self.dropped_in_flight,
            self.order_violations,
            self.own_pixels,
            self.tiles_allocated,
            self.tile_loads,
            self.tile_writebacks,
        ]
    }

    fn ports(&self) -> Ports {
        let l = &self.links;
        Ports {
            inputs: vec![l.input, l.mem_resp],
            outputs: vec![l.done, l.mem_req],
        }
    }

    /// items (one per cycle) + ⌈own pixels / resolve_pixels_per_cycle⌉.
    fn bound(&self) -> Bound {
        Bound {
            work: self.items,
            unit: "items",
            bound_cycles: self.items
                + self
                    .own_pixels
                    .div_ceil(self.p.resolve_pixels_per_cycle.into()),
        }
    }

    fn counters(&self) -> Option<&Counters> {
        Some(&self.counters)
    }

    fn registry(&self) -> Option<&DatapathRegistry> {
        Some(&self.reg)
    }
}
