//! The shader: Phong for opaque hits (`shader_latency` cycles), one cycle for everything else;
//! in order, one item accepted per cycle.

use crate::msg::Msg;
use std::collections::VecDeque;
use vv_fixed::NoCount;
use vv_pipeline::functional::{Leaf, Setup};
use vv_sim::{Ctx, FifoId, Tick, Unit};

pub struct Shader<'s, 'a> {
    setup: &'s Setup<'a>,
    input: FifoId,
    output: FifoId,
    latency: u64,
    queue: VecDeque<(u64, Msg)>,
    /// Hits shaded.
    pub shaded: u64,
}

impl<'s, 'a> Shader<'s, 'a> {
    pub fn new(setup: &'s Setup<'a>, input: FifoId, output: FifoId, latency: u32) -> Self {
        Shader {
            setup,
            input,
            output,
            latency: latency as u64,
            queue: VecDeque::new(),
            shaded: 0,
        }
    }
}

impl Unit<Msg> for Shader<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        let mut progress = false;
        let mut stalled = false;
        let mut wait = false;
        if let Some(&(ready, _)) = self.queue.front() {
            if ready > now {
                ctx.wake_at(ready);
                wait = true;
            } else {
                let (r, m) = self.queue.pop_front().expect("front exists");
                match ctx.push(self.output, m) {
                    Ok(()) => progress = true,
                    Err(refused) => {
                        self.queue.push_front((r, refused.item));
                        stalled = true;
                    }
                }
            }
        }
        if self.queue.len() < self.latency as usize + 1 {
            if let Some(m) = ctx.pop(self.input) {
                progress = true;
                let m = match m {
                    Msg::Work(mut w) if matches!(w.leaf, Leaf::Hit { .. }) => {
                        w.colour = self.setup.shade_hit(&w.leaf, &mut NoCount);
                        self.shaded += 1;
                        self.queue.push_back((now + self.latency, Msg::Work(w)));
                        None
                    }
                    other => Some(other),
                };
                if let Some(m) = m {
                    self.queue.push_back((now + 1, m));
                }
            }
        }
        super::outcome(progress, stalled, wait)
    }

    fn has_work(&self) -> bool {
        !self.queue.is_empty()
    }

    fn describe(&self) -> String {
        format!("{} item(s) in the Phong pipeline", self.queue.len())
    }
}
