//! Observers see a run without changing it, and what they reconstruct per cycle is the same
//! under smart and naive ticking (the state over a sleeping unit's gap is the outcome of
//! the tick that put it to sleep).

use std::collections::BTreeMap;

use vv_sim::basic::{models, BasicUnit, Bouncer, Netlist, Sink, Source, Stage};
use vv_sim::observe::Run;
use vv_sim::{
    EngineConfig, FifoId, Interest, Observer, SimError, State, StateTracker, Tick, TickMode,
    Topology, UnitId,
};

/// Records everything in a mode-independent form.
#[derive(Default)]
struct Recorder {
    tracker: StateTracker,
    runs: Vec<Run>,
    /// (cycle, link) -> (pushes, pops, words pushed)
    per_cycle: BTreeMap<(u64, u32), (u32, u32, u64)>,
    occupancy: Vec<u64>,
    /// (cycle, link) -> end-of-cycle occupancy, written at every event (the last wins).
    end_of_cycle: BTreeMap<(u64, u32), u64>,
    started: u32,
    ended: Option<u64>,
    last_cycle: u64,
    ordered: bool,
}

impl Observer<u64> for Recorder {
    fn start(&mut self, t: &Topology) {
        self.started += 1;
        self.tracker = StateTracker::new(t.units.len());
        self.occupancy = t.links.iter().map(|l| l.words).collect();
        self.ordered = true;
    }
    fn cycle(&mut self, now: u64) {
        self.ordered &= now >= self.last_cycle;
        self.last_cycle = now;
    }
    fn tick(&mut self, now: u64, unit: UnitId, outcome: Tick) {
        self.ordered &= now >= self.last_cycle;
        self.runs.extend(self.tracker.tick(now, unit, outcome));
    }
    fn push(&mut self, now: u64, link: FifoId, _item: &u64, words: u32) {
        let e = self.per_cycle.entry((now, link.0)).or_default();
        e.0 += 1;
        e.2 += u64::from(words);
        self.occupancy[link.index()] += u64::from(words);
        self.end_of_cycle
            .insert((now, link.0), self.occupancy[link.index()]);
    }
    fn pop(&mut self, now: u64, link: FifoId, _item: &u64, words: u32) {
        self.per_cycle.entry((now, link.0)).or_default().1 += 1;
        self.occupancy[link.index()] -= u64::from(words);
        self.end_of_cycle
            .insert((now, link.0), self.occupancy[link.index()]);
    }
    fn end(&mut self, cycles: u64) {
        self.ended = Some(cycles);
        let rest = self.tracker.finish(cycles);
        self.runs.extend(rest);
        self.runs.sort_by_key(|r| (r.unit, r.start));
    }
}

fn stalling_chain() -> Netlist {
    // A slow sink behind fast stages: stalls, starvation and sleeping units.
    let mut n = Netlist::default();
    let a = n.fifo("src->s0", 2, 1, 1);
    let b = n.fifo("s0->s1", 1, 3, 1);
    let c = n.fifo("s1->sink", 2, 2, 2);
    n.unit("source", BasicUnit::Source(Source::new(a, 40, 5)));
    n.unit("s0", BasicUnit::Stage(Stage::new(a, b, 1, 1)));
    n.unit("s1", BasicUnit::Stage(Stage::new(b, c, 7, 1)));
    n.unit("sink", BasicUnit::Sink(Sink::new(c)));
    n
}

fn deadlocking_loop() -> Netlist {
    let mut net = Netlist::default();
    let ab = net.fifo("a->b", 1, 2, 1);
    let ba = net.fifo("b->a", 1, 3, 1);
    net.unit("a", BasicUnit::Bouncer(Bouncer::new(ba, ab, 0, 2, 3)));
    net.unit("b", BasicUnit::Bouncer(Bouncer::new(ab, ba, 100, 2, 3)));
    net
}

fn models() -> Vec<(&'static str, Netlist)> {
    vec![
        ("chain", models::chain(6, 300)),
        ("latency_bound", models::latency_bound(15)),
        ("stalling", stalling_chain()),
        ("deadlock", deadlocking_loop()),
    ]
}

fn observed(net: &Netlist, mode: TickMode) -> (Recorder, vv_sim::EngineStats, bool) {
    let cfg = EngineConfig {
        mode,
        watchdog_cycles: 300,
        sample_every: Some(7),
    };
    let mut e = net.build(cfg, &[], &[]).unwrap();
    let mut r = Recorder::default();
    let res = e.run_observed(&mut r);
    let deadlocked = matches!(res, Err(SimError::Deadlock(_)));
    assert!(res.is_ok() || deadlocked, "{res:?}");
    (r, e.stats(), deadlocked)
}

#[test]
fn observers_change_nothing() {
    for (name, net) in models() {
        for mode in [TickMode::Smart, TickMode::Naive] {
            let cfg = EngineConfig {
                mode,
                watchdog_cycles: 300,
                sample_every: Some(7),
            };
            let mut plain = net.build(cfg, &[], &[]).unwrap();
            let plain_res = plain.run().map_err(|e| e.to_string());
            let mut seen = net.build(plain.config().clone(), &[], &[]).unwrap();
            let mut r = Recorder::default();
            let seen_res = seen.run_observed(&mut r).map_err(|e| e.to_string());
            assert_eq!(plain_res, seen_res, "{name} {mode:?}");
            assert_eq!(plain.stats(), seen.stats(), "{name} {mode:?}");
            assert_eq!(plain.samples(), seen.samples(), "{name} {mode:?}");
            assert_eq!(r.started, 1);
            assert!(r.ordered, "{name}: events in cycle order");
        }
    }
}

#[test]
fn reconstructed_states_are_mode_independent_and_sum_to_the_statistics() {
    for (name, net) in models() {
        let (smart, ss, sd) = observed(&net, TickMode::Smart);
        let (naive, ns, nd) = observed(&net, TickMode::Naive);
        assert_eq!(sd, nd);
        assert_eq!(sd, name == "deadlock");
        assert_eq!(
            smart.ended,
            Some(ss.cycles),
            "{name}: end() gets the cycle count"
        );
        assert_eq!(smart.runs, naive.runs, "{name}: per-cycle states");
        assert_eq!(
            smart.per_cycle, naive.per_cycle,
            "{name}: pushes/pops per cycle"
        );
        assert_eq!(smart.end_of_cycle, naive.end_of_cycle, "{name}: occupancy");
        assert!(ss.unit_ticks <= ns.unit_ticks);
        for (i, u) in ss.units.iter().enumerate() {
            let sum = |s: State| -> u64 {
                smart
                    .runs
                    .iter()
                    .filter(|r| r.unit.index() == i && r.state == s)
                    .map(|r| r.end - r.start)
                    .sum()
            };
            let c = u.cycles;
            assert_eq!(
                [
                    sum(State::Busy),
                    sum(State::Stalled),
                    sum(State::Starved),
                    sum(State::Idle)
                ],
                [c.busy, c.stalled_output, c.starved_input, c.idle],
                "{name} {}",
                u.name
            );
        }
        for (k, f) in ss.fifos.iter().enumerate() {
            let k = k as u32;
            let (pushes, pops, words) = smart
                .per_cycle
                .iter()
                .filter(|((_, l), _)| *l == k)
                .fold((0u64, 0u64, 0u64), |a, (_, v)| {
                    (a.0 + u64::from(v.0), a.1 + u64::from(v.1), a.2 + v.2)
                });
            assert_eq!((pushes, pops, words), (f.pushes, f.pops, f.words), "{name}");
            let max = smart
                .end_of_cycle
                .iter()
                .filter(|((_, l), _)| *l == k)
                .map(|(_, &v)| v)
                .max()
                .unwrap_or(0);
            assert_eq!(max, u64::from(f.max_occupancy), "{name} {}", f.name);
        }
    }
}

/// Wants only the start of cycles: never told about ticks or links.
#[derive(Default)]
struct Heartbeat {
    cycles: u64,
    other: u64,
}

impl Observer<u64> for Heartbeat {
    fn interest(&self) -> Interest {
        Interest {
            cycles: true,
            ..Interest::NONE
        }
    }
    fn cycle(&mut self, _now: u64) {
        self.cycles += 1;
    }
    fn tick(&mut self, _: u64, _: UnitId, _: Tick) {
        self.other += 1;
    }
    fn push(&mut self, _: u64, _: FifoId, _: &u64, _: u32) {
        self.other += 1;
    }
}

#[test]
fn interest_filters_events_and_fanout_serves_each_member() {
    let net = models::chain(4, 50);
    let mut e = net
        .build(EngineConfig::with_mode(TickMode::Naive), &[], &[])
        .unwrap();
    let (mut h, mut r) = (Heartbeat::default(), Recorder::default());
    let mut all = vv_sim::Fanout::new([
        &mut h as &mut dyn Observer<u64>,
        &mut r as &mut dyn Observer<u64>,
    ]);
    let cycles = e.run_observed(&mut all).unwrap();
    drop(all);
    assert_eq!(h.cycles, cycles, "naive ticking visits every cycle");
    assert_eq!(h.other, 0);
    assert_eq!(r.ended, Some(cycles));
    assert!(!r.runs.is_empty());
}

#[test]
fn a_pause_does_not_end_the_observation() {
    let net = stalling_chain();
    let mut e = net
        .build(EngineConfig::with_mode(TickMode::Smart), &[], &[])
        .unwrap();
    let mut r = Recorder::default();
    let st = e.run_until_observed(40, &mut r).unwrap();
    assert_eq!(st, vv_sim::RunStatus::Paused { cycle: 40 });
    assert_eq!((r.started, r.ended), (1, None));
    let cycles = e.run_observed(&mut r).unwrap();
    assert_eq!((r.started, r.ended), (2, Some(cycles)));
    // Once finished, further calls neither start nor end again.
    e.run_observed(&mut r).unwrap();
    assert_eq!((r.started, r.ended), (2, Some(cycles)));
}
