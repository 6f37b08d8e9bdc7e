//! Scene setup: each object's quadrics to screen space (the host computes the values in
//! `Setup::new`; this unit spends the cycles), the per-object view-volume test of setup
//! culling (`vv_pipeline::cull`, its result in `Setup::setup_culled`), and the root node,
//! without the culled objects, handed to every pipeline. The pipelines test the root.
//! Under the dynamic mapping it also keeps the tile queue: a pipeline that finished a tile
//! asks for the next one, and gets the root again with that tile, in raster order.
//!
//! Cost: Σ over objects of transform_cycles_per_object, plus cull_cycles_per_object each
//! with setup culling on; then one root per pipeline over the setup links (static
//! mappings), or one tile handed out every dispatch_cycles_per_tile cycles, requests taken
//! round robin (dynamic).

use super::{outcome, stat, Bound, HwUnit, Ports};
use crate::msg::Msg;
use crate::share::Mapping;
use vv_pipeline::functional::{Node, Setup};
use vv_pipeline::timing::SetupParams;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

pub struct SetupUnit<'s, 'a> {
    _setup: std::marker::PhantomData<&'s Setup<'a>>,
    outputs: Vec<FifoId>,
    /// Tile requests, one link per pipeline (read under the dynamic mapping only).
    requests: Vec<FifoId>,
    dynamic: bool,
    p: SetupParams,
    /// Setup cycles still to spend, counted down as busy cycles.
    left: u64,
    cycles: u64,
    root: std::sync::Arc<Node>,
    /// Per pipeline, the message still to send it.
    pending: Vec<Option<Msg>>,
    /// Dynamic mapping: the next tile, the tile count, the first cycle the queue can hand
    /// out another, pipelines told there are no more, the next request to look at.
    next_tile: u32,
    tiles: u32,
    dispatch_free: u64,
    finished: u32,
    rr: usize,
    dispatched: u64,
    objects: u64,
    tested: u64,
    /// Objects dropped at setup (outside the view volume).
    pub culled_objects: u64,
    reg: vv_fixed::DatapathRegistry,
}

impl<'s, 'a> SetupUnit<'s, 'a> {
    pub fn new(
        setup: &'s Setup<'a>,
        outputs: Vec<FifoId>,
        requests: Vec<FifoId>,
        p: SetupParams,
    ) -> Self {
        let cfg = &setup.arch.cycle;
        let culling = cfg.skips.setup_culling;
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
        let root = std::sync::Arc::new(setup.root(&mut reg));
        let dynamic = cfg.mapping == Mapping::Dynamic;
        let t = cfg.tile_size;
        SetupUnit {
            reg,
            left: cycles,
            cycles,
            pending: outputs
                .iter()
                .map(|_| {
                    (!dynamic).then(|| Msg::Root {
                        node: root.clone(),
                        tile: None,
                    })
                })
                .collect(),
            root,
            _setup: std::marker::PhantomData,
            outputs,
            requests,
            dynamic,
            p,
            next_tile: 0,
            tiles: setup.width.div_ceil(t) * setup.height.div_ceil(t),
            dispatch_free: 0,
            finished: 0,
            rr: 0,
            dispatched: 0,
            objects,
            tested: if culling { objects } else { 0 },
            culled_objects: setup.setup_culled().iter().filter(|&&c| c).count() as u64,
        }
    }

    /// Dynamic mapping: answers one tile request if the queue is free. Returns whether it did.
    fn dispatch(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let now = ctx.now();
        let n = self.requests.len();
        if !self.dynamic || now < self.dispatch_free {
            return false;
        }
        for k in 0..n {
            let i = (self.rr + k) % n;
            if self.pending[i].is_some() || ctx.pop(self.requests[i]).is_none() {
                continue;
            }
            self.rr = (i + 1) % n;
            self.pending[i] = Some(if self.next_tile < self.tiles {
                self.next_tile += 1;
                self.dispatched += 1;
                self.dispatch_free = now + u64::from(self.p.dispatch_cycles_per_tile);
                Msg::Root {
                    node: self.root.clone(),
                    tile: Some(self.next_tile - 1),
                }
            } else {
                self.finished += 1;
                Msg::NoMoreTiles
            });
            return true;
        }
        false
    }

    /// Sends what is pending. Returns whether a push was refused.
    fn send(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let mut refused = false;
        for (i, slot) in self.pending.iter_mut().enumerate() {
            if let Some(m) = slot.take() {
                let words = m.words();
                if let Err(r) = ctx.push_words(self.outputs[i], m, words) {
                    *slot = Some(r.item);
                    refused = true;
                }
            }
        }
        refused
    }

    fn done(&self) -> bool {
        self.left == 0
            && self.pending.iter().all(Option::is_none)
            && (!self.dynamic || self.finished as usize == self.requests.len())
    }
}

impl Unit<Msg> for SetupUnit<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        if self.left > 0 {
            self.left -= 1;
            return Tick::Busy;
        }
        let dispatched = self.dispatch(ctx);
        let refused = self.send(ctx);
        let now = ctx.now();
        if self.dispatch_free > now {
            ctx.wake_at(self.dispatch_free);
        }
        outcome(dispatched, self.dispatch_free > now, refused, self.done())
    }

    #[inline]
    fn has_work(&self) -> bool {
        !self.done()
    }

    fn describe(&self) -> String {
        format!(
            "{} setup cycle(s) left, {} message(s) to send, tile {} of {} next",
            self.left,
            self.pending.iter().filter(|p| p.is_some()).count(),
            self.next_tile,
            self.tiles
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
        stat(
            "tiles_dispatched",
            "tiles",
            "tiles handed out from the shared queue (dynamic mapping)",
        ),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![
            self.objects,
            self.tested,
            self.culled_objects,
            self.dispatched,
        ]
    }

    fn ports(&self) -> Ports {
        Ports {
            inputs: self.requests.clone(),
            outputs: self.outputs.clone(),
        }
    }

    /// objects × (transform + cull) + tiles dispatched × dispatch_cycles_per_tile.
    fn bound(&self) -> Bound {
        Bound {
            work: self.objects,
            unit: "objects",
            bound_cycles: self.cycles
                + self.dispatched * u64::from(self.p.dispatch_cycles_per_tile),
        }
    }

    fn registry(&self) -> Option<&vv_fixed::DatapathRegistry> {
        Some(&self.reg)
    }
}
