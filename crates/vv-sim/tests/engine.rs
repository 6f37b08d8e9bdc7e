mod common;

use common::{check_invariants, outcome};
use vv_sim::basic::{models, BasicUnit, Bouncer, Memory, Netlist, Requester, Sink, Source, Stage};
use vv_sim::{
    ConfigError, Ctx, Engine, EngineConfig, FifoSpec, RefuseReason, RunStatus, SimError, Tick,
    TickMode, Unit,
};

const MODES: [TickMode; 2] = [TickMode::Naive, TickMode::Smart];

#[test]
fn invalid_link_parameters_are_errors() {
    let mut e: Engine<u64, BasicUnit> = Engine::new(EngineConfig::default());
    for (spec, what) in [
        (FifoSpec::new("c0", 0, 1, 1), "capacity"),
        (FifoSpec::new("l0", 1, 0, 1), "latency"),
        (FifoSpec::new("w0", 1, 1, 0), "width"),
    ] {
        match e.add_fifo(spec) {
            Err(ConfigError::InvalidFifo { what: w, .. }) => assert_eq!(w, what),
            other => panic!("expected InvalidFifo({what}), got {other:?}"),
        }
    }
    let f = e.add_fifo(FifoSpec::new("ok", 1, 1, 1)).unwrap();
    e.add_unit("a", BasicUnit::Source(Source::new(f, 1, 0)), &[], &[f])
        .unwrap();
    let second = e.add_unit("b", BasicUnit::Source(Source::new(f, 1, 0)), &[], &[f]);
    assert!(
        matches!(second, Err(ConfigError::PortTaken { role: "writer", .. })),
        "{second:?}"
    );
    let unknown = e.add_unit(
        "c",
        BasicUnit::Sink(Sink::new(vv_sim::FifoId(9))),
        &[vv_sim::FifoId(9)],
        &[],
    );
    assert!(matches!(
        unknown,
        Err(ConfigError::UnknownFifo { fifo: 9, .. })
    ));
    // "ok" has no reader.
    match e.run() {
        Err(SimError::Config(ConfigError::Unconnected { fifo, role })) => {
            assert_eq!((fifo.as_str(), role), ("ok", "reader"));
        }
        other => panic!("expected Unconnected, got {other:?}"),
    }
    let mut e: Engine<u64, BasicUnit> = Engine::new(EngineConfig {
        sample_every: Some(0),
        ..EngineConfig::default()
    });
    assert!(matches!(
        e.run(),
        Err(SimError::Config(ConfigError::InvalidConfig(_)))
    ));
}

/// Exact cycle count of source → sink under the documented semantics: an
/// item pushed at `t` occupies capacity during cycles `t..=t+latency` (it is
/// popped at `t+latency`, and the room is seen by the writer at
/// `t+latency+1`), at most `width` pushes per cycle, the sink pops all it
/// sees, and the run ends after the cycle of the last pop.
fn expected_cycles(n: u64, w: u64, l: u64, c: u64) -> u64 {
    let mut pushed: Vec<u64> = Vec::new();
    let mut left = n;
    let mut t = 0u64;
    loop {
        let lo = t.saturating_sub(l) as usize;
        let occupied: u64 = pushed[lo.min(pushed.len())..].iter().sum();
        let p = w.min(c - occupied).min(left);
        pushed.push(p);
        left -= p;
        if left == 0 {
            return t + l + 1;
        }
        t += 1;
    }
}

#[test]
fn producer_consumer_reaches_width_and_latency_bound() {
    for w in 1..=3u32 {
        for l in 1..=5u32 {
            for c in 1..=8u32 {
                let n = 50u64;
                let mut net = Netlist::default();
                let f = net.fifo("link", c, l, w);
                net.unit("src", BasicUnit::Source(Source::new(f, n, 0)));
                net.unit("dst", BasicUnit::Sink(Sink::new(f)));
                let expect = expected_cycles(n, w.into(), l.into(), c.into());
                for mode in MODES {
                    let o = outcome(&net, mode, &[], &[], None);
                    assert_eq!(o.cycles, expect, "w={w} l={l} c={c} {mode:?}");
                    check_invariants(&o);
                    // Items arrive in order, exactly latency after... at least latency.
                    let got: Vec<u64> = o.outputs[0].1.iter().map(|x| x.1).collect();
                    assert_eq!(got, (0..n).collect::<Vec<_>>());
                }
                // Closed form when capacity does not bind: width-limited rate.
                if c >= w * (l + 1) {
                    assert_eq!(expect, n.div_ceil(u64::from(w)) + u64::from(l));
                }
                // Steady-state rate is min(w, c / (l + 1)) items per cycle.
                let rate = f64::from(w).min(f64::from(c) / f64::from(l + 1));
                let measured = n as f64 / (expect - u64::from(l) - 1) as f64;
                assert!(
                    (measured - rate).abs() / rate < 0.15,
                    "w={w} l={l} c={c}: measured {measured} vs bound {rate}"
                );
            }
        }
    }
    // Hand-checked case: width 1, latency 1, capacity 1 → one item every 2 cycles.
    assert_eq!(expected_cycles(10, 1, 1, 1), 20);
    // width 2, latency 3, capacity 100: 5 push cycles (0..=4), last pop at 7.
    assert_eq!(expected_cycles(10, 2, 3, 100), 8);
}

fn loop_net(capacity: u32, batch: usize) -> Netlist {
    let mut net = Netlist::default();
    let ab = net.fifo("a->b", capacity, 2, 1);
    let ba = net.fifo("b->a", capacity, 3, 1);
    net.unit("a", BasicUnit::Bouncer(Bouncer::new(ba, ab, 0, batch, 3)));
    net.unit("b", BasicUnit::Bouncer(Bouncer::new(ab, ba, 100, batch, 3)));
    net
}

#[test]
fn loop_with_too_small_fifos_deadlocks_and_names_culprits() {
    let mut cycles = Vec::new();
    for mode in MODES {
        let cfg = EngineConfig {
            mode,
            watchdog_cycles: 50,
            sample_every: Some(7),
        };
        let mut e = loop_net(1, 2).build(cfg, &[], &[]).unwrap();
        let err = e.run().expect_err("must deadlock");
        let SimError::Deadlock(r) = &err else {
            panic!("expected deadlock, got {err:?}")
        };
        let full: Vec<&str> = r.full_fifos.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(full, ["a->b", "b->a"]);
        assert!(r.empty_fifos.is_empty());
        for u in &r.units {
            assert_eq!(u.state, Tick::StalledOutput, "{}", u.name);
            assert!(u.has_work);
        }
        // Both push one item in cycle 0 and stall from cycle 1 on.
        assert_eq!(r.stalled_since, 1);
        assert_eq!(r.cycle, 50);
        let text = err.to_string();
        for needle in [
            "deadlock",
            "a: stalled on output",
            "b: stalled on output",
            "full fifos",
            "a->b (1/1)",
            "b->a (1/1)",
        ] {
            assert!(text.contains(needle), "missing {needle:?} in:\n{text}");
        }
        // Running again reports the same error; statistics cover the run.
        assert!(matches!(e.run(), Err(SimError::Deadlock(_))));
        let s = e.stats();
        assert_eq!(s.cycles, 51);
        for u in &s.units {
            assert_eq!(u.cycles.total(), 51);
            assert_eq!(u.cycles.busy, 1);
            assert_eq!(u.cycles.stalled_output, 50);
        }
        for f in &s.fifos {
            // Cycle 0: second push refused (width 1); then the stalled sender
            // retries every cycle from 1 to 50, in both modes.
            assert_eq!(f.refused_pushes, 51, "{}", f.name);
        }
        assert_eq!(e.samples().last().unwrap().cycle, 49);
        cycles.push((r.cycle, s.fifos.clone(), e.samples().to_vec()));
    }
    assert_eq!(
        cycles[0], cycles[1],
        "naive and smart agree on the deadlock"
    );
}

#[test]
fn loop_with_enough_capacity_completes() {
    for mode in MODES {
        let o = outcome(&loop_net(2, 2), mode, &[], &[], None);
        check_invariants(&o);
        assert!(o.cycles > 10);
    }
    let naive = outcome(&loop_net(2, 2), TickMode::Naive, &[], &[], None);
    let smart = outcome(&loop_net(2, 2), TickMode::Smart, &[], &[], None);
    assert_eq!(naive.cycles, smart.cycles);
    assert_eq!(naive.fifos, smart.fifos);
    assert_eq!(naive.units, smart.units);
}

#[test]
fn smart_ticking_executes_at_least_5x_fewer_ticks_when_latency_bound() {
    let g = models::smart_gain(20).unwrap();
    assert_eq!(g.naive_cycles, g.smart_cycles);
    // ~20 requests × (200 memory + 10 forwarding) cycles.
    assert!(g.naive_cycles > 20 * 200, "{g:?}");
    assert_eq!(g.naive_ticks, g.naive_cycles * 10, "10 units, every cycle");
    assert!(g.ratio() >= 5.0, "gain {} ({g:?})", g.ratio());
}

#[test]
fn statistics_sum_to_cycle_count_and_are_described() {
    let net = models::latency_bound(5);
    for mode in MODES {
        let o = outcome(&net, mode, &[], &[], None);
        check_invariants(&o);
        let mem = o.stats.unit("memory").unwrap();
        assert!(
            mem.cycles.busy >= 5 * 199,
            "memory is occupied while requests are in flight: {mem:?}"
        );
        assert_eq!(mem.items_in, 5, "{mem:?}");
        assert_eq!(mem.items_out, 5, "{mem:?}");
        let req = o.stats.unit("requester").unwrap();
        assert!(
            req.cycles.starved_input > 5 * 200,
            "requester waits for responses: {req:?}"
        );
        let flat = o.stats.flatten();
        let expected_len = 2 + o.stats.units.len() * 8 + o.stats.fifos.len() * 11;
        assert_eq!(flat.len(), expected_len);
        assert!(flat
            .iter()
            .all(|s| !s.unit.is_empty() && !s.description.is_empty()));
        assert!(flat.iter().any(|s| s.name == "unit.memory.items_in"));
        assert!(flat.iter().any(|s| s.name == "fifo.req0.mean_occupancy"));
        // Serialisable.
        let json = serde_json::to_string(&o.stats).unwrap();
        let back: vv_sim::EngineStats = serde_json::from_str(&json).unwrap();
        assert_eq!(back, o.stats);
        serde_json::to_string(&flat).unwrap();
    }
}

#[test]
fn fifo_occupancy_statistics_are_exact() {
    // Width 1, latency 3, capacity 8, 4 items: pushes at 0..=3, pops at 3..=6.
    // End-of-cycle occupancy: c0:1 c1:2 c2:3 c3:3 c4:2 c5:1 c6:0 (7 cycles).
    let mut net = Netlist::default();
    let f = net.fifo("f", 8, 3, 1);
    net.unit("src", BasicUnit::Source(Source::new(f, 4, 0)));
    net.unit("dst", BasicUnit::Sink(Sink::new(f)));
    for mode in MODES {
        let o = outcome(&net, mode, &[], &[], Some(2));
        assert_eq!(o.cycles, 7);
        let fs = o.stats.fifo("f").unwrap();
        assert_eq!(fs.histogram, vec![1, 2, 2, 2, 0, 0, 0, 0, 0]);
        assert_eq!(fs.max_occupancy, 3);
        assert!((fs.mean_occupancy - 12.0 / 7.0).abs() < 1e-12);
        assert_eq!(fs.pushes, 4);
        // The greedy source tries a second push in cycles 0..=2 (width 1).
        assert_eq!(fs.refused_pushes, 3);
        // Sampling: state after 2, 4, 6 cycles.
        let occ: Vec<(u64, u32)> = o
            .samples
            .iter()
            .map(|s| (s.cycle, s.fifo_occupancy[0]))
            .collect();
        assert_eq!(occ, [(2, 2), (4, 3), (6, 1)]);
        for s in &o.samples {
            for u in &s.units {
                assert_eq!(u.total(), s.cycle);
            }
        }
        // Sink: starved in cycles 0..=2, busy 3..=6.
        let dst = o.stats.unit("dst").unwrap();
        assert_eq!((dst.cycles.starved_input, dst.cycles.busy), (3, 4));
        // Source: busy 0..=3, idle (finished) afterwards.
        let src = o.stats.unit("src").unwrap();
        assert_eq!((src.cycles.busy, src.cycles.idle), (4, 3));
    }
}

#[test]
fn width_limits_pushes_per_cycle_and_refusals_are_counted() {
    // A source that tries to push everything each cycle into width 2: every
    // cycle one refusal (width) until the last cycle.
    let mut net = Netlist::default();
    let f = net.fifo("f", 100, 1, 2);
    net.unit("src", BasicUnit::Source(Source::new(f, 7, 0)));
    net.unit("dst", BasicUnit::Sink(Sink::new(f)));
    for mode in MODES {
        let o = outcome(&net, mode, &[], &[], None);
        // Pushes in cycles 0..=3 (2,2,2,1), last pop at 4.
        assert_eq!(o.cycles, 5);
        let fs = o.stats.fifo("f").unwrap();
        assert_eq!(fs.refused_pushes, 3);
        let arrivals: Vec<u64> = o.outputs[0].1.iter().map(|x| x.0).collect();
        assert_eq!(arrivals, [1, 1, 2, 2, 3, 3, 4]);
    }
}

#[test]
fn room_freed_by_a_pop_is_visible_next_cycle_only() {
    // Capacity 1, latency 1: item 0 pushed at 0, popped at 1, room seen at 2.
    let mut e: Engine<u64, BasicUnit> = Engine::new(EngineConfig::with_mode(TickMode::Naive));
    let f = e.add_fifo(FifoSpec::new("f", 1, 1, 1)).unwrap();
    // Register the sink first so it pops before the source pushes in a cycle.
    let dst = e
        .add_unit("dst", BasicUnit::Sink(Sink::new(f)), &[f], &[])
        .unwrap();
    e.add_unit("src", BasicUnit::Source(Source::new(f, 3, 0)), &[], &[f])
        .unwrap();
    e.run().unwrap();
    let got = e.unit(dst).unwrap().received().unwrap().to_vec();
    assert_eq!(got, [(1, 0), (3, 1), (5, 2)]);
}

#[test]
fn checkpoint_round_trip_resumes_identically() {
    let net = models::latency_bound(3);
    for mode in MODES {
        let full = outcome(&net, mode, &[], &[], Some(50));
        let mut e = net
            .build(
                EngineConfig {
                    mode,
                    sample_every: Some(50),
                    ..EngineConfig::default()
                },
                &[],
                &[],
            )
            .unwrap();
        assert_eq!(e.run_until(333).unwrap(), RunStatus::Paused { cycle: 333 });
        let json = serde_json::to_string(&e).unwrap();
        let mut back: Engine<u64, BasicUnit> = serde_json::from_str(&json).unwrap();
        let cycles = back.run().unwrap();
        assert_eq!(cycles, full.cycles);
        assert_eq!(back.stats(), full.stats);
        assert_eq!(back.samples(), &full.samples[..]);
        assert_eq!(
            back.run_until(u64::MAX).unwrap(),
            RunStatus::Finished { cycles }
        );
    }
}

/// A unit written as a trait object that pushes to a FIFO it does not own.
struct Rogue(vv_sim::FifoId);

impl Unit<u64> for Rogue {
    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        match ctx.push(self.0, 1) {
            Err(r) => assert_eq!(r.reason, RefuseReason::NotWriter),
            Ok(()) => panic!("push to a foreign fifo accepted"),
        }
        Tick::Idle
    }
    fn has_work(&self) -> bool {
        true
    }
}

struct Wrap(BasicUnit);

impl Unit<u64> for Wrap {
    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        self.0.tick(ctx)
    }
    fn has_work(&self) -> bool {
        self.0.has_work()
    }
}

#[test]
fn trait_objects_work_and_port_misuse_is_an_error() {
    let mut e: Engine<u64, Box<dyn Unit<u64>>> = Engine::new(EngineConfig::default());
    let f = e.add_fifo(FifoSpec::new("f", 2, 1, 1)).unwrap();
    e.add_unit(
        "src",
        Box::new(Wrap(BasicUnit::Source(Source::new(f, 3, 0)))),
        &[],
        &[f],
    )
    .unwrap();
    e.add_unit(
        "dst",
        Box::new(Wrap(BasicUnit::Sink(Sink::new(f)))),
        &[f],
        &[],
    )
    .unwrap();
    e.add_unit("rogue", Box::new(Rogue(f)), &[], &[]).unwrap();
    for _ in 0..2 {
        // The error sticks: the engine does not resume a broken cycle.
        match e.run() {
            Err(SimError::PortMisuse {
                unit, fifo, cycle, ..
            }) => {
                assert_eq!((unit.as_str(), fifo.as_str(), cycle), ("rogue", "f", 0));
            }
            other => panic!("expected PortMisuse, got {other:?}"),
        }
    }
}

#[test]
fn watchdog_must_exceed_legitimate_waits() {
    let mut net = Netlist::default();
    let rq = net.fifo("rq", 1, 1, 1);
    let rs = net.fifo("rs", 1, 1, 1);
    net.unit("cpu", BasicUnit::Requester(Requester::new(rq, rs, 2, 1)));
    net.unit("mem", BasicUnit::Memory(Memory::new(rq, rs, 200, 1)));
    for mode in MODES {
        let short = EngineConfig {
            mode,
            watchdog_cycles: 150,
            sample_every: None,
        };
        let err = net.build(short, &[], &[]).unwrap().run().unwrap_err();
        let SimError::Deadlock(r) = err else { panic!() };
        // Request popped at 1, progress stops after cycle 1; fires 150 cycles later.
        assert_eq!((r.stalled_since, r.cycle), (2, 151));
        assert_eq!(r.units[1].state, Tick::Occupied);
        let long = EngineConfig {
            mode,
            watchdog_cycles: 250,
            sample_every: None,
        };
        // Per request: push 0, pop 1, respond 201, pop 202; second pushed 202.
        assert_eq!(net.build(long, &[], &[]).unwrap().run().unwrap(), 405);
    }
}

#[test]
fn watchdog_can_be_disabled() {
    // u64::MAX never fires; a finite workload still finishes.
    let cfg = EngineConfig {
        watchdog_cycles: u64::MAX,
        ..EngineConfig::default()
    };
    let mut e = models::latency_bound(2).build(cfg, &[], &[]).unwrap();
    assert!(e.run().unwrap() > 400);
}

#[test]
fn stage_sleeping_while_serving_matches_busy_waiting() {
    let make = |sleep: bool| {
        let mut net = Netlist::default();
        let a = net.fifo("a", 2, 1, 1);
        let b = net.fifo("b", 2, 2, 1);
        net.unit("src", BasicUnit::Source(Source::new(a, 20, 0)));
        let mut st = Stage::new(a, b, 7, 5);
        st.sleep_while_serving = sleep;
        net.unit("stage", BasicUnit::Stage(st));
        net.unit("dst", BasicUnit::Sink(Sink::new(b)));
        net
    };
    let busy = outcome(&make(false), TickMode::Smart, &[], &[], None);
    let sleepy = outcome(&make(true), TickMode::Smart, &[], &[], None);
    assert_eq!(busy.cycles, sleepy.cycles);
    assert_eq!(busy.outputs, sleepy.outputs);
    assert!(sleepy.stats.unit_ticks < busy.stats.unit_ticks);
    let naive = outcome(&make(true), TickMode::Naive, &[], &[], None);
    assert_eq!(naive.units, sleepy.units);
    assert_eq!(naive.outputs[0].1[0], (1 + 7 + 2, 5));
}

/// Sends `todo`, trying two one-word pushes a cycle on a link of width 1 (so the second is
/// refused); with `with` by `Ctx::push_words_with` (the item taken only once accepted),
/// otherwise by `Ctx::push_words` (a refused item handed back and put back).
struct Pusher {
    out: vv_sim::FifoId,
    todo: std::collections::VecDeque<u64>,
    with: bool,
}

impl Unit<u64> for Pusher {
    fn tick(&mut self, ctx: &mut Ctx<'_, u64>) -> Tick {
        let mut busy = false;
        for _ in 0..2 {
            if self.todo.is_empty() {
                break;
            }
            let ok = if self.with {
                let todo = &mut self.todo;
                let take = || todo.pop_front().expect("front exists");
                ctx.push_words_with(self.out, 1, take).is_ok()
            } else {
                let x = self.todo.pop_front().expect("front exists");
                match ctx.push_words(self.out, x, 1) {
                    Ok(()) => true,
                    Err(r) => {
                        self.todo.push_front(r.item);
                        false
                    }
                }
            };
            if !ok {
                break;
            }
            busy = true;
        }
        if busy {
            Tick::Busy
        } else if self.todo.is_empty() {
            Tick::Idle
        } else {
            Tick::StalledOutput
        }
    }
    fn has_work(&self) -> bool {
        !self.todo.is_empty()
    }
}

#[test]
fn push_words_with_counts_refusals_like_push_words_and_takes_only_accepted_items() {
    for mode in MODES {
        let run = |with: bool| {
            let mut e: Engine<u64, Box<dyn Unit<u64>>> = Engine::new(EngineConfig::with_mode(mode));
            let f = e.add_fifo(FifoSpec::new("f", 3, 2, 1)).unwrap();
            let p = Pusher {
                out: f,
                todo: (0..20).collect(),
                with,
            };
            e.add_unit("pusher", Box::new(p), &[], &[f]).unwrap();
            e.add_unit(
                "dst",
                Box::new(Wrap(BasicUnit::Sink(Sink::new(f)))),
                &[f],
                &[],
            )
            .unwrap();
            e.run().unwrap();
            e.stats()
        };
        let (with, plain) = (run(true), run(false));
        assert_eq!(with, plain, "{mode:?}");
        // Every item went over once, in order of acceptance; the second try of each cycle
        // was refused (and left the item with the sender).
        let f = &with.fifos[0];
        assert_eq!((f.pushes, f.pops), (20, 20));
        assert!(f.refused_pushes >= 19, "{mode:?}: {}", f.refused_pushes);
    }
}
