//! The subdivision stage: a node stack in depth-first, front-to-back order.
//!
//! Each cycle it takes the done messages of the ε feedback and the evaluator's results,
//! writes back a finished expansion (children onto the stack, the front one on top; leaves
//! towards the texture unit), starts the next expansion of the top of the stack, and issues
//! untested nodes from the top of the stack to the evaluator, up to its look-ahead.
//! Expansion happens strictly in stack order, so every pixel receives its leaves in exactly
//! the order the functional model produces them, however many nodes are at the evaluator.
//!
//! Cost model: expanding a node takes ⌈updates / coeff_updates_per_cycle⌉ +
//! ⌈evals / centre_evals_per_cycle⌉ cycles (at least one), where updates = 10 per quadric of
//! every child made and evals = the leaf's free-form centre evaluations; its results are
//! written back when it ends. Discarding a culled node takes one cycle of the stack. The
//! stack holds `stack_words` words; an expansion starts only when the most its children can
//! take (8 × the node's words; 2 × below pixel level) fits.

use super::{outcome, stat, Bound, HwUnit, Ports};
use crate::msg::{Msg, Work};
use crate::share::Mapping;
pub use crate::share::{owns, Share};
use std::collections::VecDeque;
use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::{DoneTree, Leaf, Node, NodePool, Setup, Tested};
use vv_pipeline::timing::SubdivisionParams;
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, StatDesc, Tick, Unit};

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Untested,
    /// At the evaluator under this slot number.
    InFlight(u64),
    Tested(Tested),
}

struct Slot {
    /// The node (None while it is at the evaluator).
    node: Option<Node>,
    /// Its square, for done tests while the node is away.
    x0: u32,
    y0: u32,
    size: u32,
    /// Words it takes in the stack (its size when it left, while at the evaluator).
    words: u32,
    /// Whether its node needs a test (`Node::needs_test` when pushed; an untested node
    /// does not change in the stack).
    needs_test: bool,
    state: State,
}

pub struct Links {
    pub from_setup: FifoId,
    pub to_evaluator: FifoId,
    pub from_evaluator: FifoId,
    pub to_texture: FifoId,
    pub done: FifoId,
    /// To the setup unit's tile queue (dynamic mapping).
    pub tile_request: FifoId,
}

pub struct Subdivision<'s, 'a> {
    setup: &'s Setup<'a>,
    links: Links,
    share: Share<'s>,
    p: SubdivisionParams,
    bound_test_culling: bool,
    stack: Vec<Slot>,
    /// Bit k set: stack entry k is untested, holds its node, that node needs a test and its
    /// pixels were not all done when last looked at (the entries the issue logic may send;
    /// it would skip the others, done being final), so issuing looks at those alone.
    issuable: Vec<u64>,
    stack_used: u64,
    next_slot: u64,
    outstanding: u32,
    tree: DoneTree,
    /// Pixels already marked in `tree` (a hit marks its pixel at once; the accumulator's done
    /// message for it then changes nothing).
    marked: Vec<bool>,
    /// Leaf work (and tile markers) waiting for room towards the texture unit.
    pending: VecDeque<Msg>,
    /// The expansion in flight ends (its results are written back) at this cycle; its
    /// children and leaves wait in the scratch buffers.
    expanding: Option<u64>,
    scratch_children: Vec<Node>,
    scratch_leaves: Vec<Leaf>,
    /// Spare nodes: children are made in them, expanded and discarded nodes go back (the
    /// stack's memory, sized at setup: no node allocates while the frame runs).
    pool: NodePool,
    got_root: bool,
    /// Dynamic mapping: a tile request is out / every tile has been handed out.
    requested: bool,
    no_more_tiles: bool,
    eof_sent: bool,
    tiles: u64,
    finished_at: u64,
    pub counters: Counters,
    reg: DatapathRegistry,
    /// Node visits at pixel level per pixel of the frame (the cost map).
    pub cost: Vec<u32>,
    /// Nodes tested ahead that the done-mask then culled (evaluator work wasted by the
    /// feedback delay).
    pub tested_then_culled: u64,
    /// Nodes culled because their test left no object (bound-test culling).
    pub culled_empty: u64,
    expansions: u64,
    discards: u64,
    expand_cycles: u64,
    max_stack_words: u64,
}

impl<'s, 'a> Subdivision<'s, 'a> {
    pub fn new(
        setup: &'s Setup<'a>,
        links: Links,
        share: Share<'s>,
        p: SubdivisionParams,
        bound_test_culling: bool,
    ) -> Self {
        let mut reg = setup.registry.clone();
        reg.reset();
        let mut sub = Subdivision {
            setup,
            links,
            share,
            p,
            bound_test_culling,
            stack: Vec::with_capacity(setup.max_pending_nodes()),
            issuable: vec![0; setup.max_pending_nodes().div_ceil(64) + 1],
            stack_used: 0,
            next_slot: 0,
            outstanding: 0,
            tree: DoneTree::new(setup.levels, setup.width, setup.height),
            marked: vec![false; setup.pixels()],
            pending: VecDeque::with_capacity(p.leaf_buffer as usize),
            expanding: None,
            scratch_children: Vec::with_capacity(8),
            scratch_leaves: Vec::with_capacity(2),
            // Stack entries, nodes at the evaluator and on its links, the root's copy.
            pool: setup.node_pool(setup.max_pending_nodes() + p.outstanding as usize + 1),
            got_root: false,
            requested: false,
            no_more_tiles: false,
            eof_sent: false,
            tiles: 0,
            finished_at: 0,
            counters: Counters::default(),
            reg,
            cost: vec![0; setup.pixels()],
            tested_then_culled: 0,
            culled_empty: 0,
            expansions: 0,
            discards: 0,
            expand_cycles: 0,
            max_stack_words: 0,
        };
        // Other pipelines' pixels count as done here, so a node whose own pixels are done is
        // culled even when it straddles tiles (static mappings: ownership is known now).
        if share.mapping == Mapping::Dynamic {
            return sub;
        }
        // (A sampled run's unsampled tiles stay open: the tree above tile size is walked as
        // in the full frame, `share::owns`.)
        let whole = Share {
            sample: None,
            ..share
        };
        for y in 0..setup.height {
            for x in 0..setup.width {
                if !owns(whole, x, y, 1, setup.width, setup.height) {
                    sub.mark(x, y);
                }
            }
        }
        sub
    }

    /// Whether the square (x0, y0, size) holds a tile of this pipeline.
    fn owns(&self, x0: u32, y0: u32, size: u32) -> bool {
        owns(
            self.share,
            x0,
            y0,
            size,
            self.setup.width,
            self.setup.height,
        )
    }

    fn push_slot(&mut self, node: Node, state: State) {
        let words = node.words();
        self.stack_used += u64::from(words);
        self.max_stack_words = self.max_stack_words.max(self.stack_used);
        let k = self.stack.len();
        let needs_test = node.needs_test();
        self.set_issuable(k, state == State::Untested && needs_test);
        self.stack.push(Slot {
            x0: node.x0,
            y0: node.y0,
            size: node.size,
            words,
            needs_test,
            node: Some(node),
            state,
        });
    }

    fn pop_slot(&mut self) -> Slot {
        let s = self.stack.pop().expect("top exists");
        self.set_issuable(self.stack.len(), false);
        self.stack_used -= u64::from(s.words);
        s
    }

    #[inline]
    fn set_issuable(&mut self, k: usize, on: bool) {
        let w = k / 64;
        if w >= self.issuable.len() {
            // Only if the stack outgrows its setup size (then it has grown too).
            self.issuable.resize(w + 1, 0);
        }
        let bit = 1u64 << (k % 64);
        if on {
            self.issuable[w] |= bit;
        } else {
            self.issuable[w] &= !bit;
        }
    }

    /// The highest issuable stack entry in `lo..hi`.
    #[inline]
    fn prev_issuable(&self, lo: usize, hi: usize) -> Option<usize> {
        if hi <= lo {
            return None;
        }
        let mut w = (hi - 1) / 64;
        // Bits below `hi` in its word.
        let mut bits = self.issuable[w] & (u64::MAX >> (63 - (hi - 1) % 64));
        loop {
            if bits != 0 {
                let k = w * 64 + 63 - bits.leading_zeros() as usize;
                return (k >= lo).then_some(k);
            }
            if w == 0 || w * 64 <= lo {
                return None;
            }
            w -= 1;
            bits = self.issuable[w];
        }
    }

    fn mark(&mut self, x: u32, y: u32) {
        let i = (y * self.setup.width + x) as usize;
        if !self.marked[i] {
            self.marked[i] = true;
            self.tree.mark(x, y);
        }
    }

    /// Done messages and the root (with its tile, under the dynamic mapping).
    fn take_inputs(&mut self, ctx: &mut Ctx<'_, Msg>) {
        while let Some(m) = ctx.pop(self.links.done) {
            if let Msg::Done { x, y } = m {
                self.mark(x, y);
            }
        }
        if !self.got_root {
            match ctx.pop(self.links.from_setup) {
                Some(Msg::Root { node, tile }) => {
                    self.got_root = true;
                    self.requested = false;
                    if let Some(t) = tile {
                        self.share.current = Some(t);
                        self.pending.push_back(Msg::TileStart { tile: t });
                    }
                    self.tiles += 1;
                    if self.owns(node.x0, node.y0, node.size) {
                        let mut own = self.pool.take();
                        own.copy_from(&node);
                        self.push_slot(own, State::Untested);
                    }
                }
                Some(Msg::NoMoreTiles) => {
                    self.requested = false;
                    self.no_more_tiles = true;
                    self.share.current = None;
                }
                _ => {}
            }
        }
    }

    /// The evaluator's results go back into their stack slots.
    fn take_results(&mut self, ctx: &mut Ctx<'_, Msg>) {
        while let Some(m) = ctx.pop(self.links.from_evaluator) {
            let Msg::Tested { slot, node, result } = m else {
                continue;
            };
            self.outstanding -= 1;
            if let Some(s) = self
                .stack
                .iter_mut()
                .rev()
                .find(|s| matches!(s.state, State::InFlight(n) if n == slot))
            {
                let words = node.words();
                self.stack_used -= u64::from(s.words - words.min(s.words));
                s.words = words.min(s.words);
                s.node = Some(node);
                s.state = State::Tested(result);
            }
        }
    }

    /// Writes a finished expansion back. Returns whether it did.
    fn write_back(&mut self, now: u64) -> bool {
        match self.expanding {
            Some(end) if end <= now => {}
            _ => return false,
        }
        self.expanding = None;
        let mut leaves = std::mem::take(&mut self.scratch_leaves);
        for leaf in leaves.drain(..) {
            // An opaque hit ends its pixel whatever the accumulator holds: no need to wait
            // for the feedback before culling the nodes behind it.
            if let Leaf::Hit { x, y, .. } = leaf {
                self.mark(x, y);
            }
            self.pending.push_back(Msg::Work(Work::new(leaf)));
        }
        self.scratch_leaves = leaves;
        let mut children = std::mem::take(&mut self.scratch_children);
        // Front child on top.
        while let Some(c) = children.pop() {
            self.push_slot(c, State::Untested);
        }
        self.scratch_children = children;
        true
    }

    /// Leaf work out, in order. Returns (sent, refused).
    fn send_leaves(&mut self, ctx: &mut Ctx<'_, Msg>) -> (bool, bool) {
        let mut sent = false;
        let out = self.links.to_texture;
        // A refused leaf stays at the front of the buffer (taken only once accepted).
        while let Some(m) = self.pending.front() {
            let words = m.words();
            let pending = &mut self.pending;
            let take = || pending.pop_front().expect("front exists");
            if ctx.push_words_with(out, words, take).is_err() {
                return (sent, true);
            }
            sent = true;
        }
        (sent, false)
    }

    /// One action on the top of the stack: discard it (culled), or start its expansion.
    fn top(&mut self, now: u64) -> Top {
        if self.expanding.is_some() {
            return Top::Busy;
        }
        let Some(top) = self.stack.last() else {
            return Top::Nothing;
        };
        // A node at the evaluator waits whatever the done tree says (asked only after).
        if matches!(top.state, State::InFlight(_)) {
            return Top::Nothing;
        }
        let culled = self.tree.all_done(top.x0, top.y0, top.size);
        let result = match top.state {
            State::InFlight(_) => return Top::Nothing,
            State::Untested if !culled && top.needs_test && top.node.is_some() => {
                return Top::Nothing
            }
            State::Untested => None,
            State::Tested(t) => Some(t),
        };
        if culled {
            let s = self.pop_slot();
            if let Some(n) = s.node {
                self.pool.give(n);
            }
            self.counters.nodes_visited += 1;
            self.counters.culled_by_done += 1;
            if matches!(s.state, State::Tested(_)) {
                self.tested_then_culled += 1;
            }
            self.discards += 1;
            return Top::Done;
        }
        // An empty node is culled by its test (counted by whoever tested it).
        if result == Some(Tested::Empty) && self.bound_test_culling {
            if let Some(n) = self.pop_slot().node {
                self.pool.give(n);
            }
            self.counters.nodes_visited += 1;
            self.culled_empty += 1;
            self.discards += 1;
            return Top::Done;
        }
        // Room for its results: leaves in the leaf buffer, children in the stack.
        if self.pending.len() + 2 > self.p.leaf_buffer as usize {
            return Top::Blocked;
        }
        let max_children = if top.size == 1 { 2 } else { 8 };
        let need = self.stack_used - u64::from(top.words) + max_children * u64::from(top.words);
        if need > u64::from(self.p.stack_words) {
            return Top::Blocked;
        }
        let slot = self.pop_slot();
        let mut node = slot.node.expect("node present");
        let before = (self.counters.coeff_updates, self.counters.centre_evals);
        // A node with nothing left to test needs no evaluator pass (as in the functional
        // model, where its test computes no bound).
        let tested = match result {
            Some(t) => t,
            None => self
                .setup
                .test(&mut node, &mut self.reg, &mut self.counters),
        };
        self.counters.nodes_visited += 1;
        let crossing = match tested {
            Tested::Empty if self.bound_test_culling || node.objs.is_empty() => {
                self.pool.give(node);
                self.culled_empty += 1;
                self.discards += 1;
                return Top::Done;
            }
            Tested::Empty => false,
            Tested::Kept { crossing } => crossing,
        };
        if node.size == 1 {
            let i = (node.y0 * self.setup.width + node.x0) as usize;
            self.cost[i] += 1;
        }
        let share = self.share;
        let (w, h) = (self.setup.width, self.setup.height);
        self.setup.expand_pooled(
            node,
            crossing,
            |x, y, s| owns(share, x, y, s, w, h),
            &mut self.reg,
            &mut self.counters,
            &mut self.pool,
            &mut self.scratch_children,
            &mut self.scratch_leaves,
        );
        let updates = self.counters.coeff_updates - before.0;
        let evals = self.counters.centre_evals - before.1;
        let cycles = (updates.div_ceil(self.p.coeff_updates_per_cycle.into())
            + evals.div_ceil(self.p.centre_evals_per_cycle.into()))
        .max(1);
        self.expansions += 1;
        self.expand_cycles += cycles;
        self.expanding = Some(now + cycles);
        Top::Done
    }

    /// Issues untested nodes from the top of the stack down. Returns (issued, refused).
    fn issue(&mut self, ctx: &mut Ctx<'_, Msg>) -> (bool, bool) {
        let mut issued = 0;
        let mut k = self.stack.len();
        // Look-ahead is bounded like a hardware issue window: only the top entries are seen.
        let window_end = k.saturating_sub(self.p.issue_window as usize);
        // Entries that are not untested, or whose node needs no test, are skipped without
        // a look (`issuable`); of the others, those whose pixels are all done.
        while issued < self.p.issue_width && self.outstanding < self.p.outstanding && k > window_end
        {
            let Some(j) = self.prev_issuable(window_end, k) else {
                break;
            };
            k = j;
            let s = &self.stack[k];
            debug_assert!(
                s.state == State::Untested && s.node.as_ref().is_some_and(|n| n.needs_test())
            );
            if self.tree.all_done(s.x0, s.y0, s.size) {
                // Done stays done: it would be skipped at every later look too.
                self.set_issuable(k, false);
                continue;
            }
            let slot = self.next_slot;
            // An untested node is as it was pushed: its words are the slot's.
            let words = self.stack[k].words;
            let node = self.stack[k].node.take().expect("untested node present");
            debug_assert_eq!(words, node.words());
            match ctx.push_words(self.links.to_evaluator, Msg::Test { slot, node }, words) {
                Ok(()) => {
                    self.stack[k].state = State::InFlight(slot);
                    self.set_issuable(k, false);
                    self.next_slot += 1;
                    self.outstanding += 1;
                    issued += 1;
                }
                Err(r) => {
                    if let Msg::Test { node, .. } = r.item {
                        self.stack[k].node = Some(node);
                    }
                    return (issued > 0, true);
                }
            }
        }
        (issued > 0, false)
    }

    /// At the end of a walk: the next tile (dynamic mapping) or the end of the frame.
    /// Returns whether a push was refused.
    fn end_of_walk(&mut self, ctx: &mut Ctx<'_, Msg>) -> bool {
        let idle = !self.eof_sent
            && self.stack.is_empty()
            && self.pending.is_empty()
            && self.expanding.is_none()
            && self.outstanding == 0;
        if !idle {
            return false;
        }
        let dynamic = self.share.mapping == Mapping::Dynamic;
        if dynamic && !self.no_more_tiles {
            if self.requested {
                return false;
            }
            if ctx.push(self.links.tile_request, Msg::TileRequest).is_err() {
                return true;
            }
            self.requested = true;
            self.got_root = false;
            return false;
        }
        if self.got_root || self.no_more_tiles {
            if ctx.push(self.links.to_texture, Msg::EndOfFrame).is_err() {
                return true;
            }
            self.eof_sent = true;
            self.finished_at = ctx.now();
        }
        false
    }
}

enum Top {
    /// Discarded a node or started an expansion.
    Done,
    /// An expansion is in flight.
    Busy,
    /// The top waits for the evaluator, or the stack is empty.
    Nothing,
    /// Its results would not fit (leaf buffer or stack).
    Blocked,
}

impl Unit<Msg> for Subdivision<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let now = ctx.now();
        self.take_inputs(ctx);
        self.take_results(ctx);
        let wrote = self.write_back(now);
        let (_, leaves_refused) = self.send_leaves(ctx);
        let top = self.top(now);
        let (_, issue_refused) = self.issue(ctx);
        let eof_refused = self.end_of_walk(ctx);
        if let Some(end) = self.expanding {
            ctx.wake_at(end);
        }
        outcome(
            wrote || matches!(top, Top::Done),
            self.expanding.is_some(),
            leaves_refused || issue_refused || eof_refused || matches!(top, Top::Blocked),
            self.eof_sent,
        )
    }

    #[inline]
    fn has_work(&self) -> bool {
        !self.eof_sent
    }

    fn describe(&self) -> String {
        let top = self.stack.last().map_or("empty".to_string(), |s| {
            format!("{:?}, {} words", s.state, s.words)
        });
        format!(
            "node stack {} entries, {}/{} words (top {top}; an expansion needs room for 8 children of the top's size), {} at the evaluator, {} leaves waiting",
            self.stack.len(),
            self.stack_used,
            self.p.stack_words,
            self.outstanding,
            self.pending.len()
        )
    }
}

impl HwUnit for Subdivision<'_, '_> {
    const STATS: &'static [StatDesc] = &[
        stat(
            "expansions",
            "nodes",
            "nodes expanded into children or leaves",
        ),
        stat(
            "coeff_updates",
            "updates",
            "child coefficient updates by shifts and adds (10 per quadric of every child)",
        ),
        stat(
            "centre_evals",
            "evaluations",
            "free-form evaluations at leaf centres",
        ),
        stat(
            "expand_cycles",
            "cycles",
            "cycles the expansion datapath spent (Σ per node of its cost formula)",
        ),
        stat(
            "discards",
            "nodes",
            "nodes taken off the stack without expansion (culled by the done-mask or empty)",
        ),
        stat("max_stack_words", "words", "largest node-stack occupancy"),
        stat(
            "tested_then_culled",
            "nodes",
            "nodes the evaluator tested ahead that the done-mask then culled",
        ),
        stat(
            "walks",
            "walks",
            "walks from the root: 1 with a static mapping, one per tile taken with the dynamic one",
        ),
        stat(
            "finished_at",
            "cycle",
            "the cycle this pipeline sent its end of frame (its share's finish: imbalance shows here)",
        ),
    ];

    fn stat_values(&self) -> Vec<u64> {
        vec![
            self.expansions,
            self.counters.coeff_updates,
            self.counters.centre_evals,
            self.expand_cycles,
            self.discards,
            self.max_stack_words,
            self.tested_then_culled,
            self.tiles,
            self.finished_at,
        ]
    }

    fn ports(&self) -> Ports {
        let l = &self.links;
        Ports {
            inputs: vec![l.from_setup, l.from_evaluator, l.done],
            outputs: vec![l.to_evaluator, l.to_texture, l.tile_request],
        }
    }

    /// Σ per expansion max(1, ⌈updates / coeff_updates_per_cycle⌉ + ⌈evals /
    /// centre_evals_per_cycle⌉) + one cycle per discard: the top of the stack is serial.
    fn bound(&self) -> Bound {
        Bound {
            work: self.counters.coeff_updates,
            unit: "coefficient updates",
            bound_cycles: self.expand_cycles + self.discards,
        }
    }

    fn counters(&self) -> Option<&Counters> {
        Some(&self.counters)
    }

    fn registry(&self) -> Option<&DatapathRegistry> {
        Some(&self.reg)
    }
}
