//! A small library of generic units on `u64` messages: sources, service
//! stages, sinks, fork/join, a pipelined fixed-latency memory, a requester
//! and a "send a batch, then receive one" bouncer. They exist so tests,
//! benchmarks and future models share well-understood building blocks whose
//! timing is easy to reason about, and they double as examples of units that
//! honour the [`Unit`] contract.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::{Ctx, FifoId, Tick, Unit};

/// Emits `total` items (values `first, first+1, ...`), as many per cycle as
/// the output accepts, but at most one every `period` cycles if `period > 1`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Source {
    /// Output.
    pub out: FifoId,
    /// Items still to emit.
    pub remaining: u64,
    /// Next value.
    pub next_value: u64,
    /// Minimum cycles between two items (0 or 1: no limit).
    pub period: u64,
    /// Earliest cycle of the next emission (period > 1).
    pub next_time: u64,
}

impl Source {
    /// `total` items on `out`, no rate limit.
    pub fn new(out: FifoId, total: u64, first: u64) -> Self {
        Source {
            out,
            remaining: total,
            next_value: first,
            period: 0,
            next_time: 0,
        }
    }

    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        if self.remaining == 0 {
            return Tick::Idle;
        }
        if self.period > 1 && ctx.now() < self.next_time {
            ctx.wake_at(self.next_time);
            return Tick::Idle;
        }
        let mut sent = 0;
        while self.remaining > 0 {
            if ctx.push(self.out, self.next_value).is_err() {
                break;
            }
            sent += 1;
            self.next_value += 1;
            self.remaining -= 1;
            if self.period > 1 {
                self.next_time = ctx.now() + self.period;
                break;
            }
        }
        if sent > 0 {
            Tick::Busy
        } else {
            Tick::StalledOutput
        }
    }
}

/// Takes one item at a time, holds it `service` cycles (at least 1), emits
/// `item + add`. With `sleep_while_serving` it sleeps until the item is ready
/// (Idle), otherwise it stays awake and counts as busy.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stage {
    /// Input.
    pub input: FifoId,
    /// Output.
    pub output: FifoId,
    /// Cycles from pop to earliest push (≥ 1).
    pub service: u64,
    /// Added to every item.
    pub add: u64,
    /// Whether serving time is spent asleep.
    pub sleep_while_serving: bool,
    /// Item being served and the cycle it is ready.
    pub held: Option<(u64, u64)>,
}

impl Stage {
    /// A stage with the given service time that adds `add`.
    pub fn new(input: FifoId, output: FifoId, service: u64, add: u64) -> Self {
        Stage {
            input,
            output,
            service: service.max(1),
            add,
            sleep_while_serving: false,
            held: None,
        }
    }

    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        let now = ctx.now();
        let mut pushed = false;
        if let Some((item, ready)) = self.held {
            if now < ready {
                if self.sleep_while_serving {
                    ctx.wake_at(ready);
                    return Tick::Occupied;
                }
                return Tick::Busy;
            }
            if ctx.push(self.output, item.wrapping_add(self.add)).is_err() {
                return Tick::StalledOutput;
            }
            self.held = None;
            pushed = true;
        }
        if let Some(item) = ctx.pop(self.input) {
            self.held = Some((item, now + self.service.max(1)));
            return Tick::Busy;
        }
        if pushed {
            Tick::Busy
        } else {
            Tick::StarvedInput
        }
    }
}

/// Pops everything visible (at most `max_per_cycle` if non-zero) and records
/// `(cycle, item)`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sink {
    /// Input.
    pub input: FifoId,
    /// Pop limit per cycle (0: none).
    pub max_per_cycle: u32,
    /// Received items with their arrival cycle.
    pub received: Vec<(u64, u64)>,
}

impl Sink {
    /// Unlimited sink.
    pub fn new(input: FifoId) -> Self {
        Sink {
            input,
            max_per_cycle: 0,
            received: Vec::new(),
        }
    }

    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        let mut n = 0;
        while self.max_per_cycle == 0 || n < self.max_per_cycle {
            match ctx.pop(self.input) {
                Some(item) => {
                    self.received.push((ctx.now(), item));
                    n += 1;
                }
                None => break,
            }
        }
        if n > 0 {
            Tick::Busy
        } else {
            Tick::StarvedInput
        }
    }
}

/// Round-robin distributor: item `k` goes to output `k mod n`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fork {
    /// Input.
    pub input: FifoId,
    /// Outputs.
    pub outputs: Vec<FifoId>,
    /// Next output.
    pub next: usize,
}

impl Fork {
    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        let mut moved = 0;
        loop {
            let out = self.outputs[self.next];
            if ctx.available(self.input) == 0 {
                break;
            }
            if ctx.room(out) == 0 {
                break;
            }
            let Some(item) = ctx.pop(self.input) else {
                break;
            };
            // Room was checked, the push cannot be refused.
            let _ = ctx.push(out, item);
            self.next = (self.next + 1) % self.outputs.len();
            moved += 1;
        }
        if moved > 0 {
            Tick::Busy
        } else if ctx.available(self.input) > 0 {
            Tick::StalledOutput
        } else {
            Tick::StarvedInput
        }
    }
}

/// Round-robin merger: takes from input `k mod n` for its `k`-th item, so a
/// [`Fork`]/[`Join`] pair preserves order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Join {
    /// Inputs.
    pub inputs: Vec<FifoId>,
    /// Output.
    pub output: FifoId,
    /// Next input.
    pub next: usize,
}

impl Join {
    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        let mut moved = 0;
        loop {
            let inp = self.inputs[self.next];
            if ctx.available(inp) == 0 || ctx.room(self.output) == 0 {
                break;
            }
            let Some(item) = ctx.pop(inp) else { break };
            let _ = ctx.push(self.output, item);
            self.next = (self.next + 1) % self.inputs.len();
            moved += 1;
        }
        if moved > 0 {
            Tick::Busy
        } else if ctx.available(self.inputs[self.next]) > 0 {
            Tick::StalledOutput
        } else {
            Tick::StarvedInput
        }
    }
}

/// Pipelined memory with a fixed latency: a request popped at cycle `t` is
/// answered (`request * 2 + 1`) at cycle `t + latency` at the earliest; at
/// most `max_inflight` requests outstanding. It sleeps while waiting.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Memory {
    /// Requests.
    pub requests: FifoId,
    /// Responses.
    pub responses: FifoId,
    /// Access latency in cycles (≥ 1).
    pub latency: u64,
    /// Outstanding request limit (≥ 1).
    pub max_inflight: usize,
    /// Outstanding requests: (due cycle, response).
    pub inflight: VecDeque<(u64, u64)>,
}

impl Memory {
    /// A memory with the given latency and outstanding limit.
    pub fn new(requests: FifoId, responses: FifoId, latency: u64, max_inflight: usize) -> Self {
        Memory {
            requests,
            responses,
            latency: latency.max(1),
            max_inflight: max_inflight.max(1),
            inflight: VecDeque::new(),
        }
    }

    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        let now = ctx.now();
        let mut progress = false;
        let mut blocked = false;
        while let Some(&(due, resp)) = self.inflight.front() {
            if due > now {
                break;
            }
            if ctx.push(self.responses, resp).is_err() {
                blocked = true;
                break;
            }
            self.inflight.pop_front();
            progress = true;
        }
        while self.inflight.len() < self.max_inflight {
            match ctx.pop(self.requests) {
                Some(req) => {
                    self.inflight
                        .push_back((now + self.latency, req.wrapping_mul(2).wrapping_add(1)));
                    progress = true;
                }
                None => break,
            }
        }
        if progress {
            Tick::Busy
        } else if blocked {
            Tick::StalledOutput
        } else if let Some(&(due, _)) = self.inflight.front() {
            // Requests in flight: the memory is occupied.
            ctx.wake_at(due);
            Tick::Occupied
        } else {
            Tick::StarvedInput
        }
    }
}

/// Sends `total` requests (values `0..total`) with at most `window`
/// outstanding and collects the responses.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Requester {
    /// Request output.
    pub requests: FifoId,
    /// Response input.
    pub responses: FifoId,
    /// Requests still to send.
    pub remaining: u64,
    /// Next request value.
    pub next_value: u64,
    /// Outstanding limit.
    pub window: u64,
    /// Requests sent but not answered.
    pub outstanding: u64,
    /// Responses with arrival cycle.
    pub received: Vec<(u64, u64)>,
}

impl Requester {
    /// `total` requests, `window` outstanding at most.
    pub fn new(requests: FifoId, responses: FifoId, total: u64, window: u64) -> Self {
        Requester {
            requests,
            responses,
            remaining: total,
            next_value: 0,
            window: window.max(1),
            outstanding: 0,
            received: Vec::new(),
        }
    }

    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        let mut progress = false;
        while let Some(r) = ctx.pop(self.responses) {
            self.received.push((ctx.now(), r));
            self.outstanding -= 1;
            progress = true;
        }
        let mut refused = false;
        while self.remaining > 0 && self.outstanding < self.window {
            if ctx.push(self.requests, self.next_value).is_err() {
                refused = true;
                break;
            }
            self.next_value += 1;
            self.remaining -= 1;
            self.outstanding += 1;
            progress = true;
        }
        if progress {
            Tick::Busy
        } else if refused {
            Tick::StalledOutput
        } else if self.outstanding > 0 {
            Tick::StarvedInput
        } else {
            Tick::Idle
        }
    }
}

/// Sends its whole batch, then must receive `batch` items before sending
/// them back, for `rounds` rounds. Two bouncers in a loop deadlock when the
/// FIFOs cannot hold a batch: each waits to finish sending before it pops.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Bouncer {
    /// Input.
    pub input: FifoId,
    /// Output.
    pub output: FifoId,
    /// Items still to send this round.
    pub to_send: VecDeque<u64>,
    /// Items received this round.
    pub got: Vec<u64>,
    /// Items per batch.
    pub batch: usize,
    /// Rounds still to receive.
    pub rounds: u32,
}

impl Bouncer {
    /// A bouncer starting with `batch` items `first..first+batch`.
    pub fn new(input: FifoId, output: FifoId, first: u64, batch: usize, rounds: u32) -> Self {
        Bouncer {
            input,
            output,
            to_send: (first..first + batch as u64).collect(),
            got: Vec::new(),
            batch,
            rounds,
        }
    }

    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        if !self.to_send.is_empty() {
            let mut sent = false;
            while let Some(&item) = self.to_send.front() {
                if ctx.push(self.output, item).is_err() {
                    break;
                }
                self.to_send.pop_front();
                sent = true;
            }
            return if sent {
                Tick::Busy
            } else {
                Tick::StalledOutput
            };
        }
        if self.rounds == 0 {
            return Tick::Idle;
        }
        let mut got = false;
        while self.got.len() < self.batch {
            match ctx.pop(self.input) {
                Some(x) => {
                    self.got.push(x);
                    got = true;
                }
                None => break,
            }
        }
        if self.got.len() == self.batch {
            self.rounds -= 1;
            if self.rounds > 0 {
                self.to_send.extend(self.got.drain(..));
            }
        }
        if got {
            Tick::Busy
        } else {
            Tick::StarvedInput
        }
    }
}

/// Any of the library units; serialisable, so an `Engine<u64, BasicUnit>`
/// is a complete checkpoint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum BasicUnit {
    /// See [`Source`].
    Source(Source),
    /// See [`Stage`].
    Stage(Stage),
    /// See [`Sink`].
    Sink(Sink),
    /// See [`Fork`].
    Fork(Fork),
    /// See [`Join`].
    Join(Join),
    /// See [`Memory`].
    Memory(Memory),
    /// See [`Requester`].
    Requester(Requester),
    /// See [`Bouncer`].
    Bouncer(Bouncer),
}

impl BasicUnit {
    /// Items received, for sinks and requesters.
    pub fn received(&self) -> Option<&[(u64, u64)]> {
        match self {
            BasicUnit::Sink(s) => Some(&s.received),
            BasicUnit::Requester(r) => Some(&r.received),
            _ => None,
        }
    }
}

impl Unit<u64> for BasicUnit {
    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        match self {
            BasicUnit::Source(u) => u.tick(ctx),
            BasicUnit::Stage(u) => u.tick(ctx),
            BasicUnit::Sink(u) => u.tick(ctx),
            BasicUnit::Fork(u) => u.tick(ctx),
            BasicUnit::Join(u) => u.tick(ctx),
            BasicUnit::Memory(u) => u.tick(ctx),
            BasicUnit::Requester(u) => u.tick(ctx),
            BasicUnit::Bouncer(u) => u.tick(ctx),
        }
    }

    fn has_work(&self) -> bool {
        match self {
            BasicUnit::Source(u) => u.remaining > 0,
            BasicUnit::Stage(u) => u.held.is_some(),
            BasicUnit::Sink(_) | BasicUnit::Fork(_) | BasicUnit::Join(_) => false,
            BasicUnit::Memory(u) => !u.inflight.is_empty(),
            BasicUnit::Requester(u) => u.remaining > 0 || u.outstanding > 0,
            BasicUnit::Bouncer(u) => !u.to_send.is_empty() || u.rounds > 0,
        }
    }

    fn describe(&self) -> String {
        match self {
            BasicUnit::Source(u) => format!("{} items left", u.remaining),
            BasicUnit::Stage(u) => match u.held {
                Some((item, ready)) => format!("holds item {item} ready at {ready}"),
                None => "empty".into(),
            },
            BasicUnit::Sink(u) => format!("{} received", u.received.len()),
            BasicUnit::Fork(_) | BasicUnit::Join(_) => String::new(),
            BasicUnit::Memory(u) => format!("{} in flight", u.inflight.len()),
            BasicUnit::Requester(u) => {
                format!("{} to send, {} outstanding", u.remaining, u.outstanding)
            }
            BasicUnit::Bouncer(u) => format!(
                "{} to send, {}/{} received, {} rounds left",
                u.to_send.len(),
                u.got.len(),
                u.batch,
                u.rounds
            ),
        }
    }
}

impl BasicUnit {
    /// FIFOs the unit reads and writes, for [`crate::Engine::add_unit`].
    pub fn ports(&self) -> (Vec<FifoId>, Vec<FifoId>) {
        match self {
            BasicUnit::Source(u) => (vec![], vec![u.out]),
            BasicUnit::Stage(u) => (vec![u.input], vec![u.output]),
            BasicUnit::Sink(u) => (vec![u.input], vec![]),
            BasicUnit::Fork(u) => (vec![u.input], u.outputs.clone()),
            BasicUnit::Join(u) => (u.inputs.clone(), vec![u.output]),
            BasicUnit::Memory(u) => (vec![u.requests], vec![u.responses]),
            BasicUnit::Requester(u) => (vec![u.responses], vec![u.requests]),
            BasicUnit::Bouncer(u) => (vec![u.input], vec![u.output]),
        }
    }

    /// Rewrites every FIFO id through `map` (to build the same netlist with
    /// a different registration order).
    pub fn remap(&mut self, map: impl Fn(FifoId) -> FifoId) {
        match self {
            BasicUnit::Source(u) => u.out = map(u.out),
            BasicUnit::Stage(u) => {
                u.input = map(u.input);
                u.output = map(u.output);
            }
            BasicUnit::Sink(u) => u.input = map(u.input),
            BasicUnit::Fork(u) => {
                u.input = map(u.input);
                u.outputs.iter_mut().for_each(|f| *f = map(*f));
            }
            BasicUnit::Join(u) => {
                u.inputs.iter_mut().for_each(|f| *f = map(*f));
                u.output = map(u.output);
            }
            BasicUnit::Memory(u) => {
                u.requests = map(u.requests);
                u.responses = map(u.responses);
            }
            BasicUnit::Requester(u) => {
                u.requests = map(u.requests);
                u.responses = map(u.responses);
            }
            BasicUnit::Bouncer(u) => {
                u.input = map(u.input);
                u.output = map(u.output);
            }
        }
    }
}

/// A model described independently of registration order: FIFO specs and
/// units whose [`FifoId`]s index `fifos`. [`Netlist::build`] registers them
/// in any order, which is how tests show that order does not matter.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Netlist {
    /// Links; a unit's `FifoId(k)` means `fifos[k]`.
    pub fifos: Vec<crate::FifoSpec>,
    /// Named units.
    pub units: Vec<(String, BasicUnit)>,
}

impl Netlist {
    /// Adds a link and returns its logical id.
    pub fn fifo(
        &mut self,
        name: impl Into<String>,
        capacity: u32,
        latency: u32,
        width: u32,
    ) -> FifoId {
        self.fifos
            .push(crate::FifoSpec::new(name, capacity, latency, width));
        FifoId(self.fifos.len() as u32 - 1)
    }

    /// Adds a unit.
    pub fn unit(&mut self, name: impl Into<String>, unit: BasicUnit) {
        self.units.push((name.into(), unit));
    }

    /// Registers FIFOs in `fifo_order` and units in `unit_order` (each a
    /// permutation of indices; empty means identity).
    pub fn build(
        &self,
        config: crate::EngineConfig,
        fifo_order: &[usize],
        unit_order: &[usize],
    ) -> Result<crate::Engine<u64, BasicUnit>, crate::ConfigError> {
        let ident = |n: usize, o: &[usize]| -> Vec<usize> {
            if o.is_empty() {
                (0..n).collect()
            } else {
                o.to_vec()
            }
        };
        let fo = ident(self.fifos.len(), fifo_order);
        let uo = ident(self.units.len(), unit_order);
        let mut e = crate::Engine::new(config);
        let mut map = vec![FifoId(u32::MAX); self.fifos.len()];
        for &k in &fo {
            map[k] = e.add_fifo(self.fifos[k].clone())?;
        }
        for &k in &uo {
            let (name, unit) = &self.units[k];
            let mut unit = unit.clone();
            unit.remap(|f| map.get(f.index()).copied().unwrap_or(f));
            let (i, o) = unit.ports();
            e.add_unit(name.clone(), unit, &i, &o)?;
        }
        Ok(e)
    }
}

/// Reference models used by the benchmark and the tests.
pub mod models {
    use super::*;
    use crate::{Engine, EngineConfig, TickMode};

    /// source → `stages` service-1 stages → sink, every link capacity 4,
    /// latency 1, width 1; `items` items.
    pub fn chain(stages: usize, items: u64) -> Netlist {
        let mut n = Netlist::default();
        let mut prev = n.fifo("src", 4, 1, 1);
        n.unit("source", BasicUnit::Source(Source::new(prev, items, 0)));
        for s in 0..stages {
            let next = n.fifo(format!("s{s}"), 4, 1, 1);
            n.unit(
                format!("stage{s}"),
                BasicUnit::Stage(Stage::new(prev, next, 1, 1)),
            );
            prev = next;
        }
        n.unit("sink", BasicUnit::Sink(Sink::new(prev)));
        n
    }

    /// A latency-bound pipeline: a requester with one outstanding request
    /// talks to a 200-cycle memory through 4 forwarding stages each way, so
    /// nearly every cycle is spent waiting for the memory.
    pub fn latency_bound(requests: u64) -> Netlist {
        let mut n = Netlist::default();
        let req = n.fifo("req0", 2, 1, 1);
        let resp_last = n.fifo("resp4", 2, 1, 1);
        n.unit(
            "requester",
            BasicUnit::Requester(Requester::new(req, resp_last, requests, 1)),
        );
        let mut prev = req;
        for s in 1..=4 {
            let next = n.fifo(format!("req{s}"), 2, 1, 1);
            n.unit(
                format!("req_stage{s}"),
                BasicUnit::Stage(Stage::new(prev, next, 1, 0)),
            );
            prev = next;
        }
        let mem_out = n.fifo("resp0", 2, 1, 1);
        n.unit(
            "memory",
            BasicUnit::Memory(Memory::new(prev, mem_out, 200, 4)),
        );
        prev = mem_out;
        for s in 1..=4 {
            let next = if s == 4 {
                resp_last
            } else {
                n.fifo(format!("resp{s}"), 2, 1, 1)
            };
            n.unit(
                format!("resp_stage{s}"),
                BasicUnit::Stage(Stage::new(prev, next, 1, 0)),
            );
            prev = next;
        }
        n
    }

    /// Runs `net` in `mode` and returns the finished engine.
    pub fn run(net: &Netlist, mode: TickMode) -> Result<Engine<u64, BasicUnit>, crate::SimError> {
        let mut e = net.build(EngineConfig::with_mode(mode), &[], &[])?;
        e.run()?;
        Ok(e)
    }

    /// Outcome of [`smart_gain`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    pub struct Gain {
        /// Unit-ticks executed by naive ticking.
        pub naive_ticks: u64,
        /// Unit-ticks executed by smart ticking.
        pub smart_ticks: u64,
        /// Cycle count under naive ticking.
        pub naive_cycles: u64,
        /// Cycle count under smart ticking (must equal `naive_cycles`).
        pub smart_cycles: u64,
    }

    impl Gain {
        /// naive ticks / smart ticks.
        pub fn ratio(&self) -> f64 {
            self.naive_ticks as f64 / self.smart_ticks.max(1) as f64
        }
    }

    /// Unit-ticks executed by naive and by smart ticking on
    /// [`latency_bound`]`(requests)`. Deterministic, unlike a timing.
    pub fn smart_gain(requests: u64) -> Result<Gain, crate::SimError> {
        let net = latency_bound(requests);
        let naive = run(&net, TickMode::Naive)?.stats();
        let smart = run(&net, TickMode::Smart)?.stats();
        Ok(Gain {
            naive_ticks: naive.unit_ticks,
            smart_ticks: smart.unit_ticks,
            naive_cycles: naive.cycles,
            smart_cycles: smart.cycles,
        })
    }
}
