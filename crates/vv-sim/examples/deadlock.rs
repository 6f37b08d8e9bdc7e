//! Prints the watchdog report of a loop whose FIFOs are too small, and the
//! smart-ticking gain on the latency-bound reference pipeline.
//!
//! `cargo run -p vv-sim --example deadlock`

use vv_sim::basic::{models, BasicUnit, Bouncer, Netlist};
use vv_sim::EngineConfig;

fn main() {
    let mut net = Netlist::default();
    let ab = net.fifo("a->b", 1, 2, 1);
    let ba = net.fifo("b->a", 1, 3, 1);
    net.unit("a", BasicUnit::Bouncer(Bouncer::new(ba, ab, 0, 2, 3)));
    net.unit("b", BasicUnit::Bouncer(Bouncer::new(ab, ba, 100, 2, 3)));
    let cfg = EngineConfig {
        watchdog_cycles: 50,
        ..EngineConfig::default()
    };
    match net.build(cfg, &[], &[]).map(|mut e| e.run()) {
        Ok(Err(err)) => println!("{err}"),
        Ok(Ok(cycles)) => println!("finished in {cycles} cycles"),
        Err(e) => println!("configuration error: {e}"),
    }
    match models::smart_gain(200) {
        Ok(g) => println!(
            "latency_bound(200): {} cycles, naive {} unit-ticks, smart {} unit-ticks, ratio {:.1}",
            g.naive_cycles,
            g.naive_ticks,
            g.smart_ticks,
            g.ratio()
        ),
        Err(e) => println!("{e}"),
    }
}
