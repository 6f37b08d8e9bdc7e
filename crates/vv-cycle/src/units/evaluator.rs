//! The free-form evaluator: interval tests of a node against every object in its mask.
//!
//! Cost model: `lanes` quadric bounds per cycle; testing an object with k perturbations takes
//! k + 1 bounds, so a node occupies the evaluator for ⌈Σ(kᵢ + 1) / lanes⌉ cycles (at least one)
//! and its classes leave `latency` cycles after its last bound. Nodes are accepted back to
//! back (pipelined) and leave in the order they came (in-order lanes), which keeps the
//! subdivision stage's bookkeeping simple.

use crate::msg::Msg;
use std::collections::VecDeque;
use vv_fixed::NoCount;
use vv_pipeline::functional::{Node, Setup, Tested};
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, Tick, Unit};

pub struct Evaluator<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    output: FifoId,
    lanes: u64,
    latency: u64,
    /// Results in flight: (ready cycle, slot, node, result).
    queue: VecDeque<(u64, u64, Box<Node>, Tested)>,
    /// Most results held before the evaluator stops accepting.
    depth: usize,
    /// First cycle the next node may start.
    next_free: u64,
    pub counters: Counters,
}

impl<'s, 'a> Evaluator<'s, 'a> {
    pub fn new(
        setup: &'s Setup<'a>,
        input: FifoId,
        output: FifoId,
        lanes: u32,
        latency: u32,
    ) -> Self {
        Evaluator {
            setup,
            input,
            output,
            lanes: lanes as u64,
            latency: latency as u64,
            queue: VecDeque::new(),
            depth: latency as usize + 2,
            next_free: 0,
            counters: Counters::default(),
        }
    }
}

impl Unit<Msg> for Evaluator<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        let mut progress = false;
        let mut stalled = false;
        let mut wait = false;
        while let Some(&(ready, ..)) = self.queue.front() {
            if ready > now {
                ctx.wake_at(ready);
                wait = true;
                break;
            }
            let (r, slot, node, result) = self.queue.pop_front().expect("front exists");
            match ctx.push(self.output, Msg::Tested { slot, node, result }) {
                Ok(()) => progress = true,
                Err(refused) => {
                    if let Msg::Tested { slot, node, result } = refused.item {
                        self.queue.push_front((r, slot, node, result));
                    }
                    stalled = true;
                    break;
                }
            }
        }
        if self.queue.len() < self.depth && ctx.available(self.input) > 0 {
            if now < self.next_free {
                ctx.wake_at(self.next_free);
                wait = true;
            } else if let Some(Msg::Test { slot, mut node }) = ctx.pop(self.input) {
                let bounds = node.test_cost().max(1);
                let occupancy = bounds.div_ceil(self.lanes);
                let result = self.setup.test(&mut node, &mut NoCount, &mut self.counters);
                self.next_free = now + occupancy;
                self.queue
                    .push_back((now + occupancy - 1 + self.latency, slot, node, result));
                progress = true;
            }
        }
        super::outcome(progress, stalled, wait)
    }

    fn has_work(&self) -> bool {
        !self.queue.is_empty()
    }

    fn describe(&self) -> String {
        format!(
            "{} result(s) in flight, free from cycle {}",
            self.queue.len(),
            self.next_free
        )
    }
}
