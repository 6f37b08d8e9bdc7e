mod common;

use common::{check_invariants, outcome};
use proptest::prelude::*;
use vv_sim::basic::{BasicUnit, Fork, Join, Memory, Netlist, Sink, Source, Stage};
use vv_sim::{FifoId, TickMode};

#[derive(Debug, Clone, Copy)]
struct L {
    cap: u32,
    lat: u32,
    width: u32,
}

#[derive(Debug, Clone)]
enum Seg {
    Stage {
        service: u64,
        sleep: bool,
        out: L,
    },
    Memory {
        latency: u64,
        inflight: usize,
        out: L,
    },
    ForkJoin {
        branches: Vec<(L, Vec<(u64, L)>)>,
        out: L,
    },
}

#[derive(Debug, Clone)]
struct Topo {
    items: u64,
    period: u64,
    first: L,
    segs: Vec<Seg>,
    sink_max: u32,
}

fn link() -> impl Strategy<Value = L> {
    (1..=8u32, 1..=10u32, 1..=3u32).prop_map(|(cap, lat, width)| L { cap, lat, width })
}

fn seg() -> impl Strategy<Value = Seg> {
    prop_oneof![
        3 => (1..=4u64, any::<bool>(), link()).prop_map(|(service, sleep, out)| Seg::Stage { service, sleep, out }),
        1 => (1..=30u64, 1..=4usize, link()).prop_map(|(latency, inflight, out)| Seg::Memory { latency, inflight, out }),
        1 => (
            prop::collection::vec((link(), prop::collection::vec((1..=4u64, link()), 0..=2)), 2..=3),
            link()
        )
            .prop_map(|(branches, out)| Seg::ForkJoin { branches, out }),
    ]
}

fn topo() -> impl Strategy<Value = Topo> {
    (
        0..=40u64,
        0..=3u64,
        link(),
        prop::collection::vec(seg(), 1..=5),
        0..=2u32,
    )
        .prop_map(|(items, period, first, segs, sink_max)| Topo {
            items,
            period,
            first,
            segs,
            sink_max,
        })
}

fn netlist(t: &Topo) -> Netlist {
    let mut n = Netlist::default();
    let mut k = 0;
    let mut fifo = |n: &mut Netlist, l: L| {
        k += 1;
        n.fifo(format!("f{k}"), l.cap, l.lat, l.width)
    };
    let mut prev = fifo(&mut n, t.first);
    let mut src = Source::new(prev, t.items, 1000);
    src.period = t.period;
    n.unit("source", BasicUnit::Source(src));
    for (i, s) in t.segs.iter().enumerate() {
        match s {
            Seg::Stage {
                service,
                sleep,
                out,
            } => {
                let o = fifo(&mut n, *out);
                let mut st = Stage::new(prev, o, *service, i as u64);
                st.sleep_while_serving = *sleep;
                n.unit(format!("stage{i}"), BasicUnit::Stage(st));
                prev = o;
            }
            Seg::Memory {
                latency,
                inflight,
                out,
            } => {
                let o = fifo(&mut n, *out);
                n.unit(
                    format!("mem{i}"),
                    BasicUnit::Memory(Memory::new(prev, o, *latency, *inflight)),
                );
                prev = o;
            }
            Seg::ForkJoin { branches, out } => {
                let mut fork_outs = Vec::new();
                let mut join_ins: Vec<FifoId> = Vec::new();
                for (b, (first, stages)) in branches.iter().enumerate() {
                    let mut p = fifo(&mut n, *first);
                    fork_outs.push(p);
                    for (j, (service, l)) in stages.iter().enumerate() {
                        let o = fifo(&mut n, *l);
                        n.unit(
                            format!("fj{i}.b{b}.s{j}"),
                            BasicUnit::Stage(Stage::new(p, o, *service, 0)),
                        );
                        p = o;
                    }
                    join_ins.push(p);
                }
                n.unit(
                    format!("fork{i}"),
                    BasicUnit::Fork(Fork {
                        input: prev,
                        outputs: fork_outs,
                        next: 0,
                    }),
                );
                let o = fifo(&mut n, *out);
                n.unit(
                    format!("join{i}"),
                    BasicUnit::Join(Join {
                        inputs: join_ins,
                        output: o,
                        next: 0,
                    }),
                );
                prev = o;
            }
        }
    }
    let mut sink = Sink::new(prev);
    sink.max_per_cycle = t.sink_max;
    n.unit("sink", BasicUnit::Sink(sink));
    n
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn smart_and_naive_agree(t in topo()) {
        let net = netlist(&t);
        let naive = outcome(&net, TickMode::Naive, &[], &[], Some(5));
        let smart = outcome(&net, TickMode::Smart, &[], &[], Some(5));
        check_invariants(&naive);
        check_invariants(&smart);
        prop_assert_eq!(naive.cycles, smart.cycles);
        prop_assert_eq!(&naive.outputs, &smart.outputs);
        prop_assert_eq!(&naive.fifos, &smart.fifos);
        prop_assert_eq!(&naive.units, &smart.units);
        prop_assert_eq!(&naive.samples, &smart.samples);
        prop_assert!(smart.stats.unit_ticks <= naive.stats.unit_ticks);
        // Every item reaches the sink, in order (fork/join is order preserving).
        let got = &smart.outputs.iter().find(|o| o.0 == "sink").unwrap().1;
        prop_assert_eq!(got.len() as u64, t.items);
        prop_assert!(got.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    #[test]
    fn registration_order_does_not_matter(
        (t, fo, uo) in topo().prop_flat_map(|t| {
            let net = netlist(&t);
            let fo: Vec<usize> = (0..net.fifos.len()).collect();
            let uo: Vec<usize> = (0..net.units.len()).collect();
            (Just(t), Just(fo).prop_shuffle(), Just(uo).prop_shuffle())
        })
    ) {
        let net = netlist(&t);
        for mode in [TickMode::Naive, TickMode::Smart] {
            let a = outcome(&net, mode, &[], &[], None);
            let b = outcome(&net, mode, &fo, &uo, None);
            prop_assert_eq!(a.cycles, b.cycles);
            prop_assert_eq!(&a.outputs, &b.outputs);
            prop_assert_eq!(&a.fifos, &b.fifos);
            prop_assert_eq!(&a.units, &b.units);
            if mode == TickMode::Smart {
                prop_assert_eq!(a.stats.unit_ticks, b.stats.unit_ticks);
            }
        }
    }
}

/// Result of a run that may deadlock: cycles or deadlock cycle, plus stats.
fn loop_run(
    net: &Netlist,
    mode: TickMode,
) -> (Result<u64, (u64, Vec<String>)>, vv_sim::EngineStats) {
    let cfg = vv_sim::EngineConfig {
        mode,
        watchdog_cycles: 40,
        sample_every: Some(3),
    };
    let mut e = net.build(cfg, &[], &[]).unwrap();
    let r = e.run().map_err(|err| match err {
        vv_sim::SimError::Deadlock(r) => (
            r.cycle,
            r.full_fifos.iter().map(|f| f.name.clone()).collect(),
        ),
        other => panic!("{other}"),
    });
    (r, e.stats())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Feedback loops (two bouncers through optional stages): both modes
    /// finish identically or deadlock at the same cycle naming the same FIFOs.
    #[test]
    fn loops_agree_including_deadlocks(
        ab in link(), ba in link(), mid in proptest::option::of((1..=3u64, link())),
        batch in 1..=5usize, rounds in 1..=4u32,
    ) {
        let mut n = Netlist::default();
        let f_ab = n.fifo("a->b", ab.cap, ab.lat, ab.width);
        let f_ba = n.fifo("b->a", ba.cap, ba.lat, ba.width);
        let b_in = match mid {
            Some((service, l)) => {
                let m = n.fifo("mid", l.cap, l.lat, l.width);
                n.unit("stage", BasicUnit::Stage(Stage::new(f_ab, m, service, 0)));
                m
            }
            None => f_ab,
        };
        n.unit("a", BasicUnit::Bouncer(vv_sim::basic::Bouncer::new(f_ba, f_ab, 0, batch, rounds)));
        n.unit("b", BasicUnit::Bouncer(vv_sim::basic::Bouncer::new(b_in, f_ba, 100, batch, rounds)));
        let (rn, sn) = loop_run(&n, TickMode::Naive);
        let (rs, ss) = loop_run(&n, TickMode::Smart);
        prop_assert_eq!(&rn, &rs);
        prop_assert_eq!(sn.cycles, ss.cycles);
        for (a, b) in sn.units.iter().zip(&ss.units) {
            prop_assert_eq!(a.cycles, b.cycles);
            prop_assert_eq!(a.cycles.total(), sn.cycles);
        }
        prop_assert_eq!(&sn.fifos, &ss.fifos);
        // Capacity for a whole batch in a->b and b->a never deadlocks here.
        let room = |c: u32| c as usize >= batch;
        if room(ab.cap) && room(ba.cap) {
            prop_assert!(rn.is_ok(), "{:?}", rn);
        }
    }
}
