//! The writers on the engine's toy models: a smart run's VCD is the naive run's byte for byte,
//! the VCD parses and its states sum to the statistics, the Perfetto JSON parses and its busy
//! slices sum to each unit's busy statistic, windows and caps.

use std::collections::BTreeMap;

use vv_sim::basic::{models, BasicUnit, Netlist, Sink, Source, Stage};
use vv_sim::{EngineConfig, EngineStats, TickMode};
use vv_trace::perfetto::PerfettoWriter;
use vv_trace::vcd::VcdWriter;
use vv_trace::Window;

fn stalling() -> Netlist {
    let mut n = Netlist::default();
    let a = n.fifo("p0.src->s0", 2, 1, 1);
    let b = n.fifo("p0.s0->s1", 3, 3, 2);
    let c = n.fifo("s1->sink", 2, 2, 1);
    n.unit("source", BasicUnit::Source(Source::new(a, 60, 3)));
    n.unit("p0.s0", BasicUnit::Stage(Stage::new(a, b, 1, 1)));
    n.unit("p0.s1", BasicUnit::Stage(Stage::new(b, c, 5, 1)));
    n.unit("sink", BasicUnit::Sink(Sink::new(c)));
    n
}

fn nets() -> Vec<Netlist> {
    vec![stalling(), models::latency_bound(6), models::chain(3, 40)]
}

fn vcd(net: &Netlist, mode: TickMode, window: Window, cap: u64) -> (String, EngineStats, bool) {
    let mut e = net.build(EngineConfig::with_mode(mode), &[], &[]).unwrap();
    let mut w = VcdWriter::new(Vec::new(), window, cap, 500.0, "test");
    e.run_observed(&mut w).unwrap();
    let stats = e.stats();
    match w.finish() {
        Ok((Some(bytes), written)) => {
            assert!(!written.over_cap);
            assert_eq!(written.bytes as usize, bytes.len());
            assert_eq!(written.cycles, stats.cycles);
            (String::from_utf8(bytes).unwrap(), stats, false)
        }
        Ok((None, written)) => {
            assert!(written.over_cap);
            (String::new(), stats, true)
        }
        Err(e) => panic!("{e}"),
    }
}

/// Per signal reference, the value at every cycle < cycles (from a parsed VCD).
fn per_cycle(text: &str, cycles: u64) -> BTreeMap<String, Vec<String>> {
    let mut p = ::vcd::Parser::new(text.as_bytes());
    let h = p.parse_header().unwrap();
    let mut names = BTreeMap::new();
    fn walk(items: &[::vcd::ScopeItem], path: &str, names: &mut BTreeMap<::vcd::IdCode, String>) {
        for it in items {
            match it {
                ::vcd::ScopeItem::Scope(s) => {
                    walk(&s.items, &format!("{path}{}.", s.identifier), names)
                }
                ::vcd::ScopeItem::Var(v) => {
                    names.insert(v.code, format!("{path}{}", v.reference));
                }
                _ => {}
            }
        }
    }
    walk(&h.items, "", &mut names);
    let mut cur: BTreeMap<::vcd::IdCode, String> = BTreeMap::new();
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut t = 0u64;
    let mut flush = |upto: u64, cur: &BTreeMap<::vcd::IdCode, String>, t: u64| {
        for (id, name) in &names {
            let v = cur.get(id).cloned().unwrap_or_default();
            let col = out.entry(name.clone()).or_default();
            for _ in t..upto.min(cycles) {
                col.push(v.clone());
            }
        }
    };
    for cmd in p {
        match cmd.unwrap() {
            ::vcd::Command::Timestamp(ts) => {
                flush(ts, &cur, t);
                t = ts;
            }
            ::vcd::Command::ChangeString(id, s) => {
                cur.insert(id, s);
            }
            ::vcd::Command::ChangeVector(id, v) => {
                let n = v
                    .iter()
                    .fold(0u64, |a, b| a * 2 + u64::from(b == ::vcd::Value::V1));
                cur.insert(id, n.to_string());
            }
            _ => {}
        }
    }
    flush(cycles, &cur, t);
    out
}

#[test]
fn smart_vcd_equals_naive_vcd_and_matches_the_statistics() {
    for net in nets() {
        let (smart, ss, _) = vcd(&net, TickMode::Smart, Window::ALL, u64::MAX);
        let (naive, _, _) = vcd(&net, TickMode::Naive, Window::ALL, u64::MAX);
        assert_eq!(smart, naive);
        let values = per_cycle(&smart, ss.cycles);
        for u in &ss.units {
            let (scope, leaf) = vv_trace::split_scope(&u.name);
            let key = match scope {
                Some(s) => format!("vvsim.{s}.{leaf}"),
                None => format!("vvsim.{leaf}"),
            };
            let col = &values[&key];
            assert_eq!(col.len() as u64, ss.cycles);
            let count = |s: &str| col.iter().filter(|v| *v == s).count() as u64;
            let c = u.cycles;
            assert_eq!(
                [
                    count("busy"),
                    count("stalled"),
                    count("starved"),
                    count("idle")
                ],
                [c.busy, c.stalled_output, c.starved_input, c.idle],
                "{}",
                u.name
            );
        }
        for f in &ss.fifos {
            let (scope, leaf) = vv_trace::split_scope(&f.name);
            let leaf = vv_trace::vcd::reference(leaf);
            let key = match scope {
                Some(s) => format!("vvsim.{s}.{leaf}"),
                None => format!("vvsim.{leaf}"),
            };
            let num = |sig: &str| -> Vec<u64> {
                values[&format!("{key}.{sig}")]
                    .iter()
                    .map(|v| v.parse().unwrap())
                    .collect()
            };
            assert_eq!(num("pushes").iter().sum::<u64>(), f.pushes, "{}", f.name);
            assert_eq!(num("pops").iter().sum::<u64>(), f.pops, "{}", f.name);
            // The occupancy histogram of the statistics, rebuilt from the waveform.
            let mut hist = vec![0u64; f.histogram.len()];
            for o in num("occupancy") {
                hist[o as usize] += 1;
            }
            assert_eq!(hist, f.histogram, "{}", f.name);
        }
    }
}

#[test]
fn a_window_keeps_only_its_cycles_and_the_cap_refuses() {
    let net = stalling();
    let (all, stats, _) = vcd(&net, TickMode::Smart, Window::ALL, u64::MAX);
    let w = Window { start: 50, end: 90 };
    let (part, _, _) = vcd(&net, TickMode::Smart, w, u64::MAX);
    let (part_naive, _, _) = vcd(&net, TickMode::Naive, w, u64::MAX);
    assert_eq!(part, part_naive);
    assert!(part.len() < all.len());
    let full = per_cycle(&all, stats.cycles);
    let windowed = per_cycle(&part, 90);
    for (k, col) in &windowed {
        assert_eq!(&col[50..90], &full[k][50..90], "{k}");
    }
    let ts: Vec<u64> = part
        .lines()
        .filter_map(|l| l.strip_prefix('#'))
        .map(|t| t.parse().unwrap())
        .collect();
    assert_eq!((ts[0], *ts.last().unwrap()), (50, 90));
    let (_, _, refused) = vcd(&net, TickMode::Smart, Window::ALL, 500);
    assert!(refused);
}

fn perfetto(net: &Netlist, mode: TickMode) -> (serde_json::Value, EngineStats, String) {
    let mut e = net.build(EngineConfig::with_mode(mode), &[], &[]).unwrap();
    let mut w = PerfettoWriter::new(Vec::new(), Window::ALL, u64::MAX, 500.0, "test");
    e.run_observed(&mut w).unwrap();
    let bytes = w.finish().unwrap().0.unwrap();
    let text = String::from_utf8(bytes).unwrap();
    (serde_json::from_str(&text).unwrap(), e.stats(), text)
}

#[test]
fn perfetto_busy_slices_sum_to_the_busy_statistic() {
    for net in nets() {
        let (v, stats, text) = perfetto(&net, TickMode::Smart);
        let (_, _, naive) = perfetto(&net, TickMode::Naive);
        // The same events (slices are written as runs close, in tick order within a cycle).
        let sorted = |t: &str| {
            let mut l: Vec<String> = t
                .lines()
                .map(|l| l.trim_end_matches(',').to_string())
                .collect();
            l.sort();
            l
        };
        assert_eq!(sorted(&text), sorted(&naive));
        assert_eq!(v["otherData"]["clock_mhz"], 500.0);
        let events = v["traceEvents"].as_array().unwrap();
        let mut names = BTreeMap::new();
        for e in events {
            if e["ph"] == "M" && e["name"] == "thread_name" {
                names.insert(
                    (e["pid"].as_u64().unwrap(), e["tid"].as_u64().unwrap()),
                    e["args"]["name"].as_str().unwrap().to_string(),
                );
            }
        }
        assert_eq!(names.len(), stats.units.len());
        for (i, u) in stats.units.iter().enumerate() {
            let tid = i as u64 + 1;
            let sum = |name: &str| -> u64 {
                events
                    .iter()
                    .filter(|e| e["ph"] == "X" && e["tid"] == tid && e["name"] == name)
                    .map(|e| e["dur"].as_u64().unwrap())
                    .sum()
            };
            assert_eq!(sum("busy"), u.cycles.busy, "{}", u.name);
            assert_eq!(sum("stalled"), u.cycles.stalled_output, "{}", u.name);
        }
        let counters = events.iter().filter(|e| e["ph"] == "C").count();
        assert!(counters >= stats.fifos.len());
    }
}
