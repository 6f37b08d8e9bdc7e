//! Runs the 64-stage reference chain (for profiling the engine).
//!
//! `cargo run --release -p vv-sim --example chain -- [naive|smart] [repeats]`

use vv_sim::basic::models;
use vv_sim::{EngineConfig, TickMode};

fn main() {
    let mut args = std::env::args().skip(1);
    let mode = match args.next().as_deref() {
        Some("naive") => TickMode::Naive,
        _ => TickMode::Smart,
    };
    let repeats: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(20);
    let net = models::chain(64, 4000);
    let start = std::time::Instant::now();
    let mut ticks = 0;
    for _ in 0..repeats {
        let mut e = net.build(EngineConfig::with_mode(mode), &[], &[]).unwrap();
        e.run().unwrap();
        ticks += e.stats().unit_ticks;
    }
    let s = start.elapsed().as_secs_f64();
    println!(
        "{mode:?}: {ticks} unit-ticks in {s:.3} s = {:.1} M unit-ticks/s",
        ticks as f64 / s / 1e6
    );
}
