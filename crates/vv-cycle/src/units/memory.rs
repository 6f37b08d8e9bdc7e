//! The memory shared by every pipeline's texture unit (line fills) and accumulator (frame-
//! buffer tiles): one data bus of `bytes_per_cycle`, a fixed access latency, at most
//! `max_in_flight` requests accepted and not yet answered. Requests are taken round robin over
//! the requesters, one per requester in turn; each request's bytes take the next free bus
//! slots (slot time = cycle · bytes_per_cycle + byte), and its answer (a fill, read data, a
//! write's acknowledgement) is ready `latency` cycles after the cycle of its last byte.
//! Answers return in order per requester; a full response link holds that requester's back
//! (and, through `max_in_flight`, the whole memory).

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
    /// Per requester: answers in flight or waiting for the link (ready cycle, answer).
    returning: Vec<VecDeque<(u64, Msg)>>,
    in_flight: u32,
    bus_free: u64,
    next: usize,
    /// Line requests served.
    pub served: u64,
    bytes: u64,
    fb_reads: u64,
    fb_writes: u64,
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
            // At most `max_in_flight` answers are in flight in all: no growth while running.
            returning: (0..n)
                .map(|_| VecDeque::with_capacity(p.max_in_flight as usize))
                .collect(),
            in_flight: 0,
            bus_free: 0,
            next: 0,
            served: 0,
            bytes: 0,
            fb_reads: 0,
            fb_writes: 0,
        }
    }

    /// Returns ready answers. Returns (sent, refused).
    fn respond(&mut self, ctx: &mut Ctx<'_, Msg>) -> (bool, bool) {
        let now = ctx.now();
        let (mut sent, mut refused) = (false, false);
        for (p, q) in self.returning.iter_mut().enumerate() {
            while let Some((ready, _)) = q.front() {
                if *ready > now {
                    break;
                }
                let (r, m) = q.pop_front().expect("front exists");
                if let Err(back) = ctx.push(self.responses[p], m) {
                    q.push_front((r, back.item));
                    refused = true;
                    break;
                }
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
            let (bytes, answer) = match ctx.pop(self.requests[p]) {
                Some(Msg::LineRequest { line }) => {
                    self.served += 1;
                    (self.line_bytes, Msg::LineResponse { line })
                }
                Some(Msg::FbRequest { tile, bytes, write }) => {
                    if write {
                        self.fb_writes += u64::from(bytes);
                    } else {
                        self.fb_reads += u64::from(bytes);
                    }
                    (u64::from(bytes), Msg::FbResponse { tile, write })
                }
                _ => {
                    idle_rounds += 1;
                    continue;
                }
            };
            idle_rounds = 0;
            let (free, last) = serve(self.bus_free, now, rate, bytes);
            self.bus_free = free;
            self.returning[p].push_back((last + u64::from(self.p.latency), answer));
            self.in_flight += 1;
            self.bytes += bytes;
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
        // Busy while any answer is still in its latency, including answers queued behind
        // a refused one: the cycle the last of them becomes ready the outcome turns to
        // stalled (or starved) though no front changes, so ask to be ticked then too.
        let last = self
            .returning
            .iter()
            .flat_map(|q| q.iter().map(|f| f.0))
            .filter(|&r| r > now)
            .max();
        if let Some(r) = last {
            ctx.wake_at(r);
        }
        outcome(took, last.is_some(), refused, false)
    }

    #[inline]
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
        stat("lines", "lines", "texture line requests served"),
        stat(
            "fb_read_bytes",
            "bytes",
            "frame-buffer bytes read (tiles brought back on chip)",
        ),
        stat(
            "fb_write_bytes",
            "bytes",
            "frame-buffer bytes written (tiles evicted, resolved pixels)",
        ),
        stat("bytes", "bytes", "bytes moved on the data bus"),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![self.served, self.fb_reads, self.fb_writes, self.bytes]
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
