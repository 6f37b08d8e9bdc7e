//! Engine speed: unit-ticks per second on a long synthetic pipeline, and the
//! wall-clock gain of smart ticking on a latency-bound pipeline.

use std::time::Duration;

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use vv_sim::basic::models;
use vv_sim::{EngineConfig, TickMode};

fn run(net: &vv_sim::basic::Netlist, mode: TickMode) -> u64 {
    let mut e = net.build(EngineConfig::with_mode(mode), &[], &[]).unwrap();
    e.run().unwrap();
    e.stats().unit_ticks
}

fn pipeline(c: &mut Criterion) {
    // 64 stages, 4000 items: every unit busy almost every cycle, so this
    // measures the raw cost of a tick (the two modes do the same work).
    let net = models::chain(64, 4000);
    for mode in [TickMode::Naive, TickMode::Smart] {
        let ticks = run(&net, mode);
        eprintln!("chain64x4000 {mode:?}: {ticks} unit-ticks per run");
        let mut g = c.benchmark_group("chain64x4000");
        g.throughput(Throughput::Elements(ticks));
        g.bench_function(format!("{mode:?}"), |b| {
            b.iter(|| run(black_box(&net), mode))
        });
        g.finish();
    }
}

fn latency_bound(c: &mut Criterion) {
    // Requester waiting on a 200-cycle memory nearly all the time.
    let net = models::latency_bound(200);
    let gain = models::smart_gain(200).unwrap();
    eprintln!(
        "latency_bound(200): cycles {} naive ticks {} smart ticks {} tick ratio {:.1}",
        gain.naive_cycles,
        gain.naive_ticks,
        gain.smart_ticks,
        gain.ratio()
    );
    let mut g = c.benchmark_group("latency_bound200");
    for mode in [TickMode::Naive, TickMode::Smart] {
        g.bench_function(format!("{mode:?}"), |b| {
            b.iter(|| run(black_box(&net), mode))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    targets = pipeline, latency_bound
}
criterion_main!(benches);
