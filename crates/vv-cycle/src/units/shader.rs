//! The shader: Phong for opaque hits; everything else passes in one cycle. In order.
//!
//! Cost: a hit enters the Phong datapath when it is free (one every `cycles_per_hit`
//! cycles) and leaves `latency` cycles later; at most `queue` items are inside.

use super::{outcome, stat, Bound, HwUnit, Ports};
use crate::msg::Msg;
use std::collections::VecDeque;
use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::{Leaf, Setup};
use vv_pipeline::timing::ShaderParams;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

pub struct Shader<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    output: FifoId,
    p: ShaderParams,
    /// Items inside: (ready cycle, is a hit, item).
    queue: VecDeque<(u64, bool, Msg)>,
    /// First cycle the Phong datapath takes another hit.
    phong_free: u64,
    reg: DatapathRegistry,
    /// Hits shaded.
    pub shaded: u64,
    passed: u64,
}

impl<'s, 'a> Shader<'s, 'a> {
    pub fn new(setup: &'s Setup<'a>, input: FifoId, output: FifoId, p: ShaderParams) -> Self {
        let mut reg = setup.registry.clone();
        reg.reset();
        Shader {
            setup,
            input,
            output,
            p,
            queue: VecDeque::with_capacity(p.queue as usize),
            phong_free: 0,
            reg,
            shaded: 0,
            passed: 0,
        }
    }

    fn send(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        while let Some(&(ready, ..)) = self.queue.front() {
            if ready > now {
                return false;
            }
            let (r, hit, m) = self.queue.pop_front().expect("front exists");
            let words = m.words();
            if let Err(refused) = ctx.push_words(self.output, m, words) {
                self.queue.push_front((r, hit, refused.item));
                return true;
            }
        }
        false
    }

    fn accept(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        let mut started = false;
        while self.queue.len() < self.p.queue as usize {
            let hit = match ctx.peek(self.input) {
                Some(Msg::Work(w)) => matches!(w.leaf, Leaf::Hit { .. }),
                Some(_) => false,
                None => break,
            };
            if hit && self.phong_free > now {
                break;
            }
            let mut m = ctx.pop(self.input).expect("peeked");
            if let Msg::Work(w) = &mut m {
                if hit {
                    w.set_colour(self.setup.shade_hit(&w.leaf, &mut self.reg));
                    self.shaded += 1;
                    self.phong_free = now + u64::from(self.p.cycles_per_hit);
                    started = true;
                } else {
                    self.passed += 1;
                }
            }
            let ready = now + if hit { u64::from(self.p.latency) } else { 1 };
            self.queue.push_back((ready, hit, m));
        }
        started
    }
}

impl Unit<Msg> for Shader<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let stalled = self.send(ctx);
        let started = self.accept(ctx);
        let now = ctx.now();
        let mut in_flight = false;
        for &(r, hit, _) in &self.queue {
            if r > now {
                ctx.wake_at(r);
                in_flight |= hit;
            }
        }
        // Wake for the Phong datapath only when a hit waits for it (a wake with nothing
        // waiting would hold the frame's end).
        let hit_waits = matches!(ctx.peek(self.input), Some(Msg::Work(w)) if matches!(w.leaf, Leaf::Hit { .. }));
        if hit_waits && self.phong_free > now {
            ctx.wake_at(self.phong_free);
        }
        outcome(started, in_flight, stalled, false)
    }

    #[inline]
    fn has_work(&self) -> bool {
        !self.queue.is_empty()
    }

    fn describe(&self) -> String {
        format!("{} item(s) in the shader", self.queue.len())
    }
}

impl HwUnit for Shader<'_, '_> {
    const STATS: &'static [StatDesc] = &[
        stat(
            "hits_shaded",
            "hits",
            "opaque hits through the Phong datapath",
        ),
        stat("passed", "items", "segments passed through without shading"),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![self.shaded, self.passed]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: vec![self.input],
            outputs: vec![self.output],
        }
    }

    /// hits × cycles_per_hit.
    fn bound(&self) -> Bound {
        Bound {
            work: self.shaded,
            unit: "hits",
            bound_cycles: self.shaded * u64::from(self.p.cycles_per_hit),
        }
    }

    fn registry(&self) -> Option<&DatapathRegistry> {
        Some(&self.reg)
    }
}
