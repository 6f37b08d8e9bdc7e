//! The free-form evaluator: interval tests of a node against every object in its mask, on
//! `lanes` quadric-bound lanes shared by every node in flight.
//!
//! Cost model: a test of an object with k perturbations is k + 1 quadric bounds; a node's
//! bounds take the next free lane slots (slot time = cycle · lanes + lane), so several small
//! nodes start in one cycle and a big one spans several. Its classes leave `latency` cycles
//! after the cycle of its last bound, in acceptance order (in-order lanes), which keeps the
//! subdivision stage's bookkeeping simple. At most `result_buffer` nodes are inside.

use super::{outcome, serve, stat, Bound, HwUnit, Ports};
use crate::msg::Msg;
use std::collections::VecDeque;
use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::{Node, Setup, Tested};
use vv_pipeline::timing::EvaluatorParams;
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

pub struct Evaluator<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    output: FifoId,
    p: EvaluatorParams,
    /// Results in flight or finished: (ready cycle, slot, node, result).
    queue: VecDeque<(u64, u64, Node, Tested)>,
    /// First free lane slot.
    lane_free: u64,
    pub counters: Counters,
    reg: DatapathRegistry,
    nodes: u64,
    bounds: u64,
}

impl<'s, 'a> Evaluator<'s, 'a> {
    pub fn new(setup: &'s Setup<'a>, input: FifoId, output: FifoId, p: EvaluatorParams) -> Self {
        let mut reg = setup.registry.clone();
        reg.reset();
        Evaluator {
            setup,
            input,
            output,
            p,
            queue: VecDeque::with_capacity(p.result_buffer as usize),
            lane_free: 0,
            counters: Counters::default(),
            reg,
            nodes: 0,
            bounds: 0,
        }
    }

    /// Sends finished results, in order. Returns (sent, refused).
    fn send(&mut self, ctx: &mut Ctx<'_, Msg>) -> (bool, bool) {
        let now = ctx.now();
        let mut sent = false;
        while let Some(&(ready, ..)) = self.queue.front() {
            if ready > now {
                break;
            }
            let (r, slot, node, result) = self.queue.pop_front().expect("front exists");
            let words = node.words();
            match ctx.push_words(self.output, Msg::Tested { slot, node, result }, words) {
                Ok(()) => sent = true,
                Err(refused) => {
                    if let Msg::Tested { slot, node, result } = refused.item {
                        self.queue.push_front((r, slot, node, result));
                    }
                    return (sent, true);
                }
            }
        }
        (sent, false)
    }

    /// Starts the tests of every node that arrives while lane slots of this cycle remain.
    fn accept(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        let lanes = u64::from(self.p.lanes);
        let mut started = false;
        // (A pop that finds nothing visible is the test for an arriving node.)
        while self.queue.len() < self.p.result_buffer as usize
            && self.lane_free < now.saturating_add(1).saturating_mul(lanes)
        {
            let Some(Msg::Test { slot, mut node }) = ctx.pop(self.input) else {
                break;
            };
            let bounds = node.test_cost().max(1);
            let result = self
                .setup
                .test(&mut node, &mut self.reg, &mut self.counters);
            let (free, last) = serve(self.lane_free, now, lanes, bounds);
            self.lane_free = free;
            self.nodes += 1;
            self.bounds += bounds;
            self.queue
                .push_back((last + u64::from(self.p.latency), slot, node, result));
            started = true;
        }
        started
    }
}

impl Unit<Msg> for Evaluator<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let (_, stalled) = self.send(ctx);
        let started = self.accept(ctx);
        let now = ctx.now();
        // The next result to finish, or the lanes still computing.
        // The first result still in the pipeline: the front one, unless the front is ready
        // (then the front was refused downstream and the queue is looked through).
        let next = match self.queue.front() {
            Some(&(r, ..)) if r > now => Some(r),
            Some(_) => self.queue.iter().map(|q| q.0).find(|&r| r > now),
            None => None,
        };
        if let Some(r) = next {
            ctx.wake_at(r);
        }
        // No lane slot left this cycle: a waiting node starts when they free up.
        let lanes_busy =
            self.lane_free >= now.saturating_add(1).saturating_mul(self.p.lanes.into());
        if lanes_busy {
            ctx.wake_at(self.lane_free / u64::from(self.p.lanes));
        }
        outcome(started, next.is_some() || lanes_busy, stalled, false)
    }

    #[inline]
    fn has_work(&self) -> bool {
        !self.queue.is_empty()
    }

    fn describe(&self) -> String {
        format!(
            "{} of {} result(s) inside, lanes free from slot {}",
            self.queue.len(),
            self.p.result_buffer,
            self.lane_free
        )
    }
}

impl HwUnit for Evaluator<'_, '_> {
    const STATS: &'static [StatDesc] = &[
        stat("nodes", "nodes", "nodes tested"),
        stat(
            "quadric_bounds",
            "bounds",
            "quadric interval bounds computed (k + 1 per object with k perturbations)",
        ),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![self.nodes, self.bounds]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: vec![self.input],
            outputs: vec![self.output],
        }
    }

    /// ⌈bounds / lanes⌉.
    fn bound(&self) -> Bound {
        Bound {
            work: self.bounds,
            unit: "quadric bounds",
            bound_cycles: self.bounds.div_ceil(self.p.lanes.into()),
        }
    }

    fn counters(&self) -> Option<&Counters> {
        Some(&self.counters)
    }

    fn registry(&self) -> Option<&DatapathRegistry> {
        Some(&self.reg)
    }
}
