//! Texture memory shared by every pipeline: one data bus of `bytes_per_cycle`, a fixed
//! access latency, at most `max_in_flight` requests accepted and not yet returned. Requests
//! are taken round robin over the pipelines, one per pipeline in turn; each line's bytes
//! take the next free bus slots (slot time = cycle · bytes_per_cycle + byte), and its fill
//! is ready `latency` cycles after the cycle of its last byte. Fills return in order per
//! pipeline; a full response link holds that pipeline's fills back (and, through
//! `max_in_flight`, the whole memory).

use super::{outcome, serve, stat, Bound, HwUnit, Ports};
use crate::msg::Msg;
use std::collections::VecDeque;
use vv_pipeline::timing::MemoryParams;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

pub struct Memory {
    requests: Vec<FifoId>,
    responses: Vec<FifoId>,
    p: MemoryParams,
    line_bytes: u64,
    /// Per pipeline: fills in flight or waiting for the link (ready cycle, line).
    returning: Vec<VecDeque<(u64, u64)>>,
    in_flight: u32,
    bus_free: u64,
    next: usize,
    /// Lines served.
    pub served: u64,
    bytes: u64,
}

impl Memory {
    pub fn new(
        requests: Vec<FifoId>,
        responses: Vec<FifoId>,
        p: MemoryParams,
        line_bytes: u32,
    ) -> Memory {
        let n = requests.len();
        Memory {
            requests,
            responses,
            p,
            line_bytes: u64::from(line_bytes),
            returning: (0..n).map(|_| VecDeque::new()).collect(),
            in_flight: 0,
            bus_free: 0,
            next: 0,
            served: 0,
            bytes: 0,
        }
    }

    /// Returns ready fills. Returns (sent, refused).
    fn respond(&mut self, ctx: &mut Ctx<'_, Msg>) -> (bool, bool) {
        let now = ctx.now();
        let (mut sent, mut refused) = (false, false);
        for (p, q) in self.returning.iter_mut().enumerate() {
            while let Some(&(ready, line)) = q.front() {
                if ready > now {
                    break;
                }
                if ctx
                    .push(self.responses[p], Msg::LineResponse { line })
                    .is_err()
                {
                    refused = true;
                    break;
                }
                q.pop_front();
                self.in_flight -= 1;
                sent = true;
            }
        }
        (sent, refused)
    }

    /// Accepts requests round robin while the bus has slots this cycle.
    fn accept(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        let rate = u64::from(self.p.bytes_per_cycle);
        let n = self.requests.len();
        let mut took = false;
        let mut idle_rounds = 0;
        while self.in_flight < self.p.max_in_flight
            && self.bus_free < now.saturating_add(1).saturating_mul(rate)
            && idle_rounds < n
        {
            let p = self.next;
            self.next = (self.next + 1) % n;
            let Some(Msg::LineRequest { line }) = ctx.pop(self.requests[p]) else {
                idle_rounds += 1;
                continue;
            };
            idle_rounds = 0;
            let (free, last) = serve(self.bus_free, now, rate, self.line_bytes);
            self.bus_free = free;
            self.returning[p].push_back((last + u64::from(self.p.latency), line));
            self.in_flight += 1;
            self.served += 1;
            self.bytes += self.line_bytes;
            took = true;
        }
        took
    }
}

impl Unit<Msg> for Memory {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let (_, refused) = self.respond(ctx);
        let took = self.accept(ctx);
        let now = ctx.now();
        let next = self
            .returning
            .iter()
            .filter_map(|q| q.front().map(|f| f.0))
            .filter(|&r| r > now)
            .min();
        if let Some(r) = next {
            ctx.wake_at(r);
        }
        let rate = u64::from(self.p.bytes_per_cycle);
        if self.bus_free >= now.saturating_add(1).saturating_mul(rate) {
            ctx.wake_at(self.bus_free / rate);
        }
        let computing = self
            .returning
            .iter()
            .any(|q| q.iter().any(|&(r, _)| r > now));
        outcome(took, computing, refused, false)
    }

    fn has_work(&self) -> bool {
        self.in_flight > 0
    }

    fn describe(&self) -> String {
        format!(
            "{} of {} request(s) in flight",
            self.in_flight, self.p.max_in_flight
        )
    }
}

impl HwUnit for Memory {
    const STATS: &'static [StatDesc] = &[
        stat("lines", "lines", "line requests served"),
        stat("bytes", "bytes", "bytes moved on the data bus"),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![self.served, self.bytes]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: self.requests.clone(),
            outputs: self.responses.clone(),
        }
    }

    /// ⌈bytes / bytes_per_cycle⌉.
    fn bound(&self) -> Bound {
        Bound {
            work: self.bytes,
            unit: "bytes",
            bound_cycles: self.bytes.div_ceil(self.p.bytes_per_cycle.into()),
        }
    }
}
