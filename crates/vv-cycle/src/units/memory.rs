//! Texture memory shared by every pipeline: serves `lines_per_cycle` line requests per
//! cycle, round robin over the pipelines; the response links carry the memory latency.

use crate::msg::Msg;
use vv_sim::{Ctx, FifoId, Tick, Unit};

pub struct Memory {
    requests: Vec<FifoId>,
    responses: Vec<FifoId>,
    per_cycle: u32,
    next: usize,
    /// Lines served.
    pub served: u64,
}

impl Memory {
    pub fn new(requests: Vec<FifoId>, responses: Vec<FifoId>, per_cycle: u32) -> Memory {
        Memory {
            requests,
            responses,
            per_cycle,
            next: 0,
            served: 0,
        }
    }
}

impl Unit<Msg> for Memory {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let n = self.requests.len();
        let mut served = 0;
        let mut stalled = false;
        let mut p = self.next;
        let mut looked = 0;
        while served < self.per_cycle && looked < n {
            let (req, resp) = (self.requests[p], self.responses[p]);
            if ctx.available(req) > 0 {
                if ctx.room(resp) == 0 {
                    stalled = true;
                } else if let Some(Msg::LineRequest { seq, .. }) = ctx.pop(req) {
                    let _ = ctx.push(resp, Msg::LineResponse { seq });
                    served += 1;
                    self.served += 1;
                    // Stay on this pipeline only if it has more and the budget allows.
                    if ctx.available(req) > 0 && served < self.per_cycle {
                        continue;
                    }
                }
            }
            p = (p + 1) % n;
            looked += 1;
        }
        if served > 0 {
            self.next = p;
            Tick::Busy
        } else if stalled {
            Tick::StalledOutput
        } else {
            Tick::StarvedInput
        }
    }

    fn has_work(&self) -> bool {
        false
    }
}
