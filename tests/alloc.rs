//! Hot loops allocate nothing (issue 13, "no allocation per node, per item or per cycle in
//! the steady state"): a counting global allocator counts the heap allocations of whole
//! renders of the bit-true functional model and of the cycle model at two image sizes. The
//! larger image visits several times the nodes, leaves and cycles of the smaller one; the
//! allocation counts may differ only by a small constant (setup: one buffer per per-pixel
//! table, a level more of the done-tree, a deeper node pool), never by a per-node, per-item
//! or per-cycle amount.
//!
//! The cycle model is also counted from its engine's first cycle to the end of its run (an
//! observer that only marks those two points): every unit, link, node pool and queue is
//! allocated before, so that run allocates nothing at all.
//!
//! The counter is per thread (the test harness's other threads allocate too), and every
//! model here runs on the test's own thread.

mod support;
use support::*;

use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::Setup;
use vv_pipeline::ArchConfig;

// The program's own counting allocator (`vvsim bench` reports from it), compiled into this
// test too: the vvsim crate is a binary, so its module is included by path.
#[path = "../crates/vvsim/src/alloc_count.rs"]
mod alloc_count;

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

/// Allocations (alloc, alloc_zeroed and realloc calls) of this thread during `f`.
fn allocations<T>(f: impl FnOnce() -> T) -> (u64, T) {
    let before = alloc_count::thread_allocations();
    let r = f();
    (alloc_count::thread_allocations() - before, r)
}

fn arch(name: &str) -> ArchConfig {
    if name == "dynamic-naive" {
        // Tiles handed out at run time (a root per tile) to two pipelines, every unit
        // ticked every cycle.
        let mut a = arch("baseline");
        a.cycle.pipelines = 2;
        a.cycle.mapping = vv_pipeline::timing::Mapping::Dynamic;
        a.cycle.skips.smart_ticking = false;
        return a;
    }
    ArchConfig::load(&root().join(format!("configs/arch/{name}.ron"))).unwrap()
}

/// Marks the engine's run: the thread's allocation count when its first cycle starts and
/// when the run ends (every unit built, every buffer preallocated before; the results
/// collected after).
#[derive(Default)]
struct Steady {
    start: Option<u64>,
    end: u64,
}

impl<M> vv_sim::Observer<M> for Steady {
    fn interest(&self) -> vv_sim::Interest {
        // Cycle starts and the run's end; no per-push or per-tick event.
        vv_sim::Interest {
            cycles: true,
            ..vv_sim::Interest::NONE
        }
    }
    fn cycle(&mut self, _: u64) {
        if self.start.is_none() {
            self.start = Some(alloc_count::thread_allocations());
        }
    }
    fn end(&mut self, _: u64) {
        self.end = alloc_count::thread_allocations();
    }
}

/// What one scene costs at `size`².
struct Counts {
    /// The functional render's allocations (setup included) and its nodes visited.
    functional: u64,
    nodes: u64,
    /// The cycle model's allocations (host setup, wiring, run, results), those of its run
    /// alone (first cycle to last), and its cycles.
    cycle: u64,
    steady: u64,
    cycles: u64,
}

fn counts(name: &str, a: &ArchConfig, size: u32) -> Counts {
    let s = scene(name, size);
    let (functional, r) = allocations(|| vv_pipeline::render(&s, a).unwrap());
    let mut obs = Steady::default();
    let (cycle, cycles) = allocations(|| {
        let mut reg = DatapathRegistry::new();
        let setup = Setup::new(&s, a, &mut reg).unwrap();
        vv_cycle::run_with(&setup, &mut [&mut obs]).unwrap().cycles
    });
    Counts {
        functional,
        nodes: r.counters.nodes_visited,
        cycle,
        steady: obs.end - obs.start.expect("the run had cycles"),
        cycles,
    }
}

/// Allocations that may differ between the two sizes, per pipeline: setup work that grows
/// with the image only logarithmically (a level more of the done-tree, 7 more nodes in the
/// node pool per level), far below one per node (the smaller image alone visits thousands).
const SLACK: u64 = 40;

#[test]
fn renders_allocate_nothing_per_node_item_or_cycle() {
    // figure4: free forms (perturbation quadrics), an opaque object, a textured cloud (the
    // texture unit, its cache and memory); fog: long translucent segments, ε termination;
    // wide: four pipelines sharing the memory; dynamic-naive: the setup unit's tile queue.
    for (scene, arch_name) in [
        ("figure4", "baseline"),
        ("fog", "baseline"),
        ("figure4", "wide"),
        ("figure4", "dynamic-naive"),
    ] {
        let a = arch(arch_name);
        let p = u64::from(a.cycle.pipelines);
        let s = counts(scene, &a, 32);
        let l = counts(scene, &a, 64);
        eprintln!(
            "{scene} {arch_name}: functional {} allocations for {} nodes at 32², {} for {} at 64²; \
             cycle model {} ({} while running) for {} cycles at 32², {} ({}) for {} at 64²",
            s.functional, s.nodes, l.functional, l.nodes, s.cycle, s.steady, s.cycles, l.cycle,
            l.steady, l.cycles
        );
        // The test sees what it claims to: the larger image is several times the work.
        assert!(
            l.nodes > 3 * s.nodes,
            "{scene}: nodes {} → {}",
            s.nodes,
            l.nodes
        );
        assert!(
            l.cycles > 2 * s.cycles,
            "{scene}: cycles {} → {}",
            s.cycles,
            l.cycles
        );
        assert!(
            l.functional <= s.functional + SLACK,
            "{scene} {arch_name}: the functional model allocates per node: {} allocations for {} nodes, {} for {}",
            s.functional, s.nodes, l.functional, l.nodes
        );
        assert!(
            l.cycle <= s.cycle + SLACK * p,
            "{scene} {arch_name}: the cycle model allocates per node, item or cycle: {} allocations for {} cycles, {} for {}",
            s.cycle, s.cycles, l.cycle, l.cycles
        );
        // From the first cycle to the end of the frame the engine and its units allocate
        // nothing at all.
        for c in [&s, &l] {
            assert_eq!(
                c.steady, 0,
                "{scene} {arch_name}: {} allocations while the engine ran {} cycles",
                c.steady, c.cycles
            );
        }
    }
}

/// The counter counts: a render that does allocate per item is seen.
#[test]
fn the_counter_sees_allocations() {
    let (n, v) = allocations(|| {
        (0..100)
            .map(|i| std::hint::black_box(vec![i; 3]))
            .collect::<Vec<_>>()
    });
    assert_eq!(v.len(), 100);
    assert!(n >= 100, "{n} allocations counted for 101");
}
