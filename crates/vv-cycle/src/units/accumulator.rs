//! The opacity accumulator: eqs. (3.1) and (4) through the accumulator datapath, ε
//! termination, the done messages back to the subdivision stage, and the frame-buffer resolve
//! at frame end. Work for a pixel that is already done is dropped and counted: the feedback
//! path has latency, so some always arrives.

use crate::msg::Msg;
use std::collections::VecDeque;
use vv_fixed::NoCount;
use vv_pipeline::datapath::accumulator::Pixel;
use vv_pipeline::functional::{Leaf, Setup};
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, Tick, Unit};

pub struct Accumulator<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    done_out: FifoId,
    /// Every pixel of the frame (a pipeline only ever touches its own tiles' pixels).
    pub pixels: Vec<Pixel>,
    pub done: Vec<bool>,
    outgoing: VecDeque<(u32, u32)>,
    resolve_per_cycle: u64,
    own_pixels: u64,
    /// Pixels left to resolve once the frame's last leaf is in (None before that).
    resolve_left: Option<u64>,
    pub counters: Counters,
    /// Segments and hits that arrived for pixels already done.
    pub dropped_in_flight: u64,
    /// Per pixel, the depth (half steps) where its last accepted leaf ended.
    depth_reached: Vec<u64>,
    /// Leaves that arrived in front of a leaf already accumulated for their pixel: per-pixel
    /// depth order broken (must stay 0).
    pub order_violations: u64,
}

impl<'s, 'a> Accumulator<'s, 'a> {
    pub fn new(
        setup: &'s Setup<'a>,
        input: FifoId,
        done_out: FifoId,
        resolve_per_cycle: u32,
        own_pixels: u64,
    ) -> Self {
        Accumulator {
            setup,
            input,
            done_out,
            pixels: vec![setup.pixel_state(); setup.pixels()],
            done: vec![false; setup.pixels()],
            outgoing: VecDeque::new(),
            resolve_per_cycle: resolve_per_cycle as u64,
            own_pixels,
            resolve_left: None,
            counters: Counters::default(),
            dropped_in_flight: 0,
            depth_reached: vec![0; setup.pixels()],
            order_violations: 0,
        }
    }

    /// Marks a pixel done; only ε termination is news to the subdivision stage (it marks a
    /// pixel itself when it sends a hit).
    fn finish(&mut self, leaf: &Leaf, tell: bool) {
        self.done[leaf.pixel()] = true;
        if tell {
            self.outgoing.push_back(leaf.xy());
        }
    }
}

impl Unit<Msg> for Accumulator<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let mut progress = false;
        let mut stalled = false;
        while let Some(&(x, y)) = self.outgoing.front() {
            if ctx.push(self.done_out, Msg::Done { x, y }).is_err() {
                stalled = true;
                break;
            }
            self.outgoing.pop_front();
            progress = true;
        }
        if let Some(left) = self.resolve_left {
            // Frame-buffer resolve: C + background·T written out, so many pixels a cycle.
            if left > 0 {
                self.resolve_left = Some(left.saturating_sub(self.resolve_per_cycle));
                progress = true;
            }
            return super::outcome(progress, stalled, false);
        }
        // Done messages that cannot leave hold the accumulator up (bounded buffer).
        if self.outgoing.len() < 64 {
            if let Some(m) = ctx.pop(self.input) {
                progress = true;
                match m {
                    Msg::Work(w) => {
                        let i = w.leaf.pixel();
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
                        } else {
                            match w.leaf {
                                Leaf::Segment { .. } => {
                                    if let Some(med) = &w.medium {
                                        if self.setup.accumulate_segment(
                                            &mut self.pixels[i],
                                            med,
                                            &mut NoCount,
                                        ) {
                                            self.counters.early_terminated_pixels += 1;
                                            self.finish(&w.leaf, true);
                                        }
                                    }
                                }
                                Leaf::Hit { .. } => {
                                    self.counters.hits += 1;
                                    self.setup.accumulate_hit(
                                        &mut self.pixels[i],
                                        w.colour,
                                        &mut NoCount,
                                    );
                                    self.finish(&w.leaf, false);
                                }
                            }
                        }
                    }
                    Msg::EndOfFrame => self.resolve_left = Some(self.own_pixels),
                    _ => {}
                }
            }
        }
        super::outcome(progress, stalled, false)
    }

    fn has_work(&self) -> bool {
        !self.outgoing.is_empty() || self.resolve_left != Some(0)
    }

    fn describe(&self) -> String {
        format!(
            "{} done message(s) waiting{}",
            self.outgoing.len(),
            match self.resolve_left {
                Some(n) => format!(", {n} pixel(s) left to resolve"),
                None => String::new(),
            }
        )
    }
}
