//! The opacity accumulator: eqs. (3.1) and (4) through the accumulator datapath, ε
//! termination, the done messages back to the subdivision stage, and the frame-buffer resolve
//! at frame end. Work for a pixel that is already done is dropped and counted: the feedback
//! path has latency, so some always arrives.
//!
//! Cost: one item enters the `latency`-stage pipeline per cycle, in order. An item reads its
//! pixel's T, which the previous item of the same pixel writes at the end of the pipeline:
//! without forwarding it enters `latency` cycles after that one (the read-after-write
//! hazard; the common case in depth-first order), with forwarding one cycle after. The done
//! message of an ε-terminated pixel leaves when its T is written. At frame end, after the
//! pipeline drains, the resolve takes ⌈own pixels / resolve_pixels_per_cycle⌉ cycles.

use super::{outcome, stat, Bound, HwUnit, Ports};
use crate::msg::Msg;
use std::collections::VecDeque;
use vv_fixed::DatapathRegistry;
use vv_pipeline::datapath::accumulator::Pixel;
use vv_pipeline::functional::{Leaf, Setup};
use vv_pipeline::timing::AccumulatorParams;
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

pub struct Accumulator<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    done_out: FifoId,
    p: AccumulatorParams,
    /// Every pixel of the frame (a pipeline only ever touches its own tiles' pixels).
    pub pixels: Vec<Pixel>,
    pub done: Vec<bool>,
    /// Per pixel, the cycle its last item entered the pipeline (+1; 0 = never).
    last_entry: Vec<u64>,
    /// The cycle the last item entered (+1).
    entered: u64,
    /// Done messages: (ready cycle, x, y).
    outgoing: VecDeque<(u64, u32, u32)>,
    own_pixels: u64,
    /// The resolve's end cycle once the frame's last item is in.
    resolve_end: Option<u64>,
    /// The resolve has ended: done for the frame.
    resolved: bool,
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
}

impl<'s, 'a> Accumulator<'s, 'a> {
    pub fn new(
        setup: &'s Setup<'a>,
        input: FifoId,
        done_out: FifoId,
        p: AccumulatorParams,
        own_pixels: u64,
    ) -> Self {
        let mut reg = setup.registry.clone();
        reg.reset();
        Accumulator {
            setup,
            input,
            done_out,
            p,
            pixels: vec![setup.pixel_state(); setup.pixels()],
            done: vec![false; setup.pixels()],
            last_entry: vec![0; setup.pixels()],
            entered: 0,
            outgoing: VecDeque::with_capacity(p.done_buffer as usize),
            own_pixels,
            resolve_end: None,
            resolved: false,
            counters: Counters::default(),
            reg,
            dropped_in_flight: 0,
            depth_reached: vec![0; setup.pixels()],
            order_violations: 0,
            segments: 0,
            items: 0,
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

    fn send_done(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        while let Some(&(ready, x, y)) = self.outgoing.front() {
            if ready > now {
                return false;
            }
            if ctx.push(self.done_out, Msg::Done { x, y }).is_err() {
                return true;
            }
            self.outgoing.pop_front();
        }
        false
    }

    /// The first cycle the head item may enter (None: nothing to take).
    fn entry_cycle(&mut self, ctx: &mut Ctx<'_, Msg>) -> Option<u64> {
        let pixel = match ctx.peek(self.input)? {
            Msg::Work(w) => Some(w.leaf.pixel()),
            _ => None,
        };
        let after_last = self.entered;
        let hazard = pixel.map_or(0, |i| match self.last_entry[i] {
            0 => 0,
            e => e - 1 + self.gap(),
        });
        Some(after_last.max(hazard))
    }

    /// Takes one item into the pipeline. Returns whether it did.
    fn accept(&mut self, ctx: &mut Ctx<'_, Msg>) -> Option<u64> {
        let now = ctx.now();
        if self.resolve_end.is_some() || self.outgoing.len() >= self.p.done_buffer as usize {
            return None;
        }
        let at = self.entry_cycle(ctx)?;
        if at > now {
            return Some(at);
        }
        let m = ctx.pop(self.input).expect("peeked");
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
                    return None;
                }
                match w.leaf {
                    Leaf::Segment { .. } => {
                        self.segments += 1;
                        if let Some(med) = &w.medium {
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
                            .accumulate_hit(&mut self.pixels[i], w.colour, &mut self.reg);
                        // The subdivision stage marked the pixel when it sent the hit.
                        self.done[i] = true;
                    }
                }
            }
            Msg::EndOfFrame => {
                // The resolve starts once the pipeline has drained.
                let drained = now.max(self.entered - 1 + lat);
                let cycles = self
                    .own_pixels
                    .div_ceil(self.p.resolve_pixels_per_cycle.into());
                self.resolve_end = Some(drained + cycles);
            }
            _ => {}
        }
        None
    }
}

impl Unit<Msg> for Accumulator<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        let stalled = self.send_done(ctx);
        let before = self.entered;
        let wait = self.accept(ctx);
        let took = self.entered != before;
        if let Some(at) = wait {
            ctx.wake_at(at);
        }
        // Items in the pipeline until `entered - 1 + latency`.
        let pipe_end = (self.entered + u64::from(self.p.latency)).saturating_sub(1);
        let mut in_flight = self.entered > 0 && pipe_end > now;
        if in_flight {
            ctx.wake_at(pipe_end);
        }
        if let Some(&(r, ..)) = self.outgoing.front() {
            if r > now {
                ctx.wake_at(r);
                in_flight = true;
            }
        }
        let mut ended = false;
        if let Some(end) = self.resolve_end {
            if end > now {
                ctx.wake_at(end);
                in_flight = true;
            } else if !self.resolved {
                self.resolved = true;
                ended = true;
            }
        }
        let finished = self.resolved && self.outgoing.is_empty();
        outcome(took || ended, in_flight, stalled, finished)
    }

    fn has_work(&self) -> bool {
        !self.outgoing.is_empty() || !self.resolved
    }

    fn describe(&self) -> String {
        format!(
            "{} done message(s) waiting{}",
            self.outgoing.len(),
            match self.resolve_end {
                Some(n) => format!(", resolve ends at cycle {n}"),
                None => String::new(),
            }
        )
    }
}

impl HwUnit for Accumulator<'_, '_> {
    const STATS: &'static [StatDesc] = &[
        stat(
            "items",
            "items",
            "segments and hits that entered the pipeline",
        ),
        stat(
            "segments",
            "segments",
            "segments accumulated (eqs. 3.1 and 4)",
        ),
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
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![
            self.items,
            self.segments,
            self.dropped_in_flight,
            self.order_violations,
            self.own_pixels,
        ]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: vec![self.input],
            outputs: vec![self.done_out],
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
