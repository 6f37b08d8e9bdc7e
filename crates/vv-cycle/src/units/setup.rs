//! Scene setup: quadrics to screen space (done by the host in `Setup::new`), the root test
//! that drops objects outside the view volume (setup culling), and the root node handed to
//! every pipeline.

use crate::msg::Msg;
use vv_fixed::NoCount;
use vv_pipeline::functional::{Node, Setup, Tested};
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, Tick, Unit};

pub struct SetupUnit<'s, 'a> {
    setup: &'s Setup<'a>,
    outputs: Vec<FifoId>,
    culling: bool,
    /// Setup cycles still to spend (transform and root test), counted down as busy cycles.
    left: u64,
    started: bool,
    /// The root per pipeline still to send.
    pending: Vec<Option<(Box<Node>, Option<Tested>)>>,
    pub counters: Counters,
    /// Objects dropped at setup (outside the view volume).
    pub culled_objects: u64,
}

impl<'s, 'a> SetupUnit<'s, 'a> {
    pub fn new(
        setup: &'s Setup<'a>,
        outputs: Vec<FifoId>,
        culling: bool,
        cycles_per_object: u32,
    ) -> Self {
        let n = outputs.len();
        SetupUnit {
            left: (setup.scene.objects.len() as u64 * cycles_per_object as u64).max(1),
            started: false,
            setup,
            outputs,
            culling,
            pending: (0..n).map(|_| None).collect(),
            counters: Counters::default(),
            culled_objects: 0,
        }
    }
}

impl Unit<Msg> for SetupUnit<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        if !self.started {
            // Screen-space transform and (with culling) one root test for the whole frame.
            let mut root = self.setup.root(&mut NoCount);
            let tested = if self.culling {
                let before = root.objs.len() as u64;
                let t = self.setup.test(&mut root, &mut NoCount, &mut self.counters);
                self.culled_objects = before - root.objs.len() as u64;
                Some(t)
            } else {
                None
            };
            for p in self.pending.iter_mut() {
                *p = Some((Box::new(root.clone()), tested));
            }
            self.started = true;
        }
        if self.left > 0 {
            self.left -= 1;
            return Tick::Busy;
        }
        let mut progress = false;
        let mut stalled = false;
        for (i, slot) in self.pending.iter_mut().enumerate() {
            if let Some((node, t)) = slot.take() {
                match ctx.push(self.outputs[i], Msg::Root(node, t)) {
                    Ok(()) => progress = true,
                    Err(r) => {
                        if let Msg::Root(node, t) = r.item {
                            *slot = Some((node, t));
                        }
                        stalled = true;
                    }
                }
            }
        }
        super::outcome(progress, stalled, false)
    }

    fn has_work(&self) -> bool {
        !self.started || self.left > 0 || self.pending.iter().any(Option::is_some)
    }

    fn describe(&self) -> String {
        let left = self.pending.iter().filter(|p| p.is_some()).count();
        format!("{left} root node(s) to send")
    }
}
