//! Scene setup: each object's quadrics to screen space (the host computes the values in
//! `Setup::new`; this unit spends the cycles), the per-object view-volume test of setup
//! culling (`vv_pipeline::cull`, its result in `Setup::setup_culled`), and the root node,
//! without the culled objects, handed to every pipeline. The pipelines test the root.
//!
//! Cost: Σ over objects of transform_cycles_per_object, plus cull_cycles_per_object each
//! with setup culling on; then one root per pipeline over the setup links.

use super::{outcome, stat, Bound, HwUnit, Ports};
use crate::msg::Msg;
use vv_pipeline::functional::{Node, Setup};
use vv_pipeline::timing::SetupParams;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

pub struct SetupUnit<'s, 'a> {
    _setup: std::marker::PhantomData<&'s Setup<'a>>,
    outputs: Vec<FifoId>,
    /// Setup cycles still to spend, counted down as busy cycles.
    left: u64,
    cycles: u64,
    /// The root per pipeline still to send.
    pending: Vec<Option<Box<Node>>>,
    objects: u64,
    tested: u64,
    /// Objects dropped at setup (outside the view volume).
    pub culled_objects: u64,
    reg: vv_fixed::DatapathRegistry,
}

impl<'s, 'a> SetupUnit<'s, 'a> {
    pub fn new(setup: &'s Setup<'a>, outputs: Vec<FifoId>, p: SetupParams) -> Self {
        let culling = setup.arch.cycle.skips.setup_culling;
        let objects = setup.scene.objects.len() as u64;
        let per = u64::from(p.transform_cycles_per_object)
            + if culling {
                u64::from(p.cull_cycles_per_object)
            } else {
                0
            };
        let cycles = (objects * per).max(1);
        let mut reg = setup.registry.clone();
        reg.reset();
        let root = setup.root(&mut reg);
        SetupUnit {
            reg,
            left: cycles,
            cycles,
            pending: outputs
                .iter()
                .map(|_| Some(Box::new(root.clone())))
                .collect(),
            _setup: std::marker::PhantomData,
            outputs,
            objects,
            tested: if culling { objects } else { 0 },
            culled_objects: setup.setup_culled().iter().filter(|&&c| c).count() as u64,
        }
    }
}

impl Unit<Msg> for SetupUnit<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        if self.left > 0 {
            self.left -= 1;
            return Tick::Busy;
        }
        let mut stalled = false;
        for (i, slot) in self.pending.iter_mut().enumerate() {
            if let Some(node) = slot.take() {
                let words = node.words();
                if let Err(r) = ctx.push_words(self.outputs[i], Msg::Root(node), words) {
                    if let Msg::Root(node) = r.item {
                        *slot = Some(node);
                    }
                    stalled = true;
                }
            }
        }
        outcome(false, false, stalled, !stalled)
    }

    fn has_work(&self) -> bool {
        self.left > 0 || self.pending.iter().any(Option::is_some)
    }

    fn describe(&self) -> String {
        format!(
            "{} setup cycle(s) left, {} root(s) to send",
            self.left,
            self.pending.iter().filter(|p| p.is_some()).count()
        )
    }
}

impl HwUnit for SetupUnit<'_, '_> {
    const STATS: &'static [StatDesc] = &[
        stat("objects", "objects", "objects transformed to screen space"),
        stat(
            "objects_tested",
            "objects",
            "objects tested against the view volume (setup culling on)",
        ),
        stat(
            "objects_culled",
            "objects",
            "objects the view-volume test dropped: they never reach a pipeline",
        ),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![self.objects, self.tested, self.culled_objects]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: vec![],
            outputs: self.outputs.clone(),
        }
    }

    /// objects × (transform + cull) cycles.
    fn bound(&self) -> Bound {
        Bound {
            work: self.objects,
            unit: "objects",
            bound_cycles: self.cycles,
        }
    }

    fn registry(&self) -> Option<&vv_fixed::DatapathRegistry> {
        Some(&self.reg)
    }
}
