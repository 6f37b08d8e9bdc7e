//! The subdivision stage: a node stack in depth-first, front-to-back order.
//!
//! Each cycle it takes the done messages of the ε feedback and the evaluator's results,
//! expands the top of the stack when it is tested (children pushed so the front one is on
//! top; leaf work sent to the texture unit), and issues untested nodes from the top of the
//! stack to the evaluator, up to its look-ahead. Expansion happens strictly in stack order, so
//! every pixel receives its leaves in exactly the order the functional model produces them,
//! however many nodes are at the evaluator; testing ahead only hides the evaluator's latency.

use crate::msg::{Msg, Work};
use std::collections::VecDeque;
use vv_fixed::NoCount;
use vv_pipeline::functional::{DoneTree, Leaf, Node, Setup, Tested};
use vv_ref::Counters;
use vv_sim::{Ctx, FifoId, Tick, Unit};

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Untested,
    /// At the evaluator under this slot number.
    InFlight(u64),
    /// Tested; true when by the evaluator (false: by setup).
    Tested(Tested, bool),
}

struct Slot {
    /// The node (None while it is at the evaluator).
    node: Option<Box<Node>>,
    /// Its square, for done tests while the node is away.
    x0: u32,
    y0: u32,
    size: u32,
    state: State,
}

pub struct Links {
    pub from_setup: FifoId,
    pub to_evaluator: FifoId,
    pub from_evaluator: FifoId,
    pub to_texture: FifoId,
    pub done: FifoId,
}

pub struct Subdivision<'s, 'a> {
    setup: &'s Setup<'a>,
    links: Links,
    /// This pipeline's index and the pipeline count: tile (tx, ty) is ours when
    /// (tx + ty) mod count == index.
    index: u32,
    count: u32,
    tile: u32,
    stack: Vec<Slot>,
    stack_capacity: usize,
    next_slot: u64,
    outstanding: u32,
    max_outstanding: u32,
    issue_width: u32,
    nodes_per_cycle: u32,
    bound_test_culling: bool,
    tree: DoneTree,
    /// Pixels already marked in `tree` (a hit marks its pixel at once; the accumulator's done
    /// message for it then changes nothing).
    marked: Vec<bool>,
    /// Leaf work waiting for room towards the texture unit.
    pending: VecDeque<Box<Work>>,
    got_root: bool,
    eof_sent: bool,
    pub counters: Counters,
    /// Node visits at pixel level per pixel of the frame (the cost map).
    pub cost: Vec<u32>,
    /// Nodes tested ahead that the done-mask then culled (evaluator work wasted by the
    /// feedback delay).
    pub tested_then_culled: u64,
    /// Nodes culled because their test left no object (bound-test culling).
    pub culled_empty: u64,
    scratch_children: Vec<Node>,
    scratch_leaves: Vec<Leaf>,
}

pub struct Params {
    pub index: u32,
    pub count: u32,
    pub tile: u32,
    pub stack_capacity: u32,
    pub max_outstanding: u32,
    pub issue_width: u32,
    pub nodes_per_cycle: u32,
    pub bound_test_culling: bool,
}

impl<'s, 'a> Subdivision<'s, 'a> {
    pub fn new(setup: &'s Setup<'a>, links: Links, p: Params) -> Self {
        let mut sub = Subdivision {
            setup,
            links,
            index: p.index,
            count: p.count,
            tile: p.tile,
            stack: Vec::with_capacity(p.stack_capacity as usize),
            stack_capacity: p.stack_capacity as usize,
            next_slot: 0,
            outstanding: 0,
            max_outstanding: p.max_outstanding,
            issue_width: p.issue_width,
            nodes_per_cycle: p.nodes_per_cycle,
            bound_test_culling: p.bound_test_culling,
            tree: DoneTree::new(setup.levels, setup.width, setup.height),
            marked: vec![false; setup.pixels()],
            pending: VecDeque::new(),
            got_root: false,
            eof_sent: false,
            counters: Counters::default(),
            cost: vec![0; setup.pixels()],
            tested_then_culled: 0,
            culled_empty: 0,
            scratch_children: Vec::new(),
            scratch_leaves: Vec::new(),
        };
        // Other pipelines' pixels count as done here, so a node whose own pixels are done is
        // culled even when it straddles tiles.
        for y in 0..setup.height {
            for x in 0..setup.width {
                if !sub.owns(x, y, 1) {
                    sub.mark(x, y);
                }
            }
        }
        sub
    }

    /// Whether the square (x0, y0, size) holds a tile of this pipeline.
    fn owns(&self, x0: u32, y0: u32, size: u32) -> bool {
        owns(
            self.index,
            self.count,
            self.tile,
            x0,
            y0,
            size,
            self.setup.width,
            self.setup.height,
        )
    }

    fn push_slot(&mut self, node: Node, state: State) {
        self.stack.push(Slot {
            x0: node.x0,
            y0: node.y0,
            size: node.size,
            node: Some(Box::new(node)),
            state,
        });
    }

    fn mark(&mut self, x: u32, y: u32) {
        let i = (y * self.setup.width + x) as usize;
        if !self.marked[i] {
            self.marked[i] = true;
            self.tree.mark(x, y);
        }
    }

    /// One expansion of the top of the stack, if it is ready.
    fn expand_top(&mut self) -> Expand {
        let Some(top) = self.stack.last() else {
            return Expand::NotReady;
        };
        let culled = self.tree.all_done(top.x0, top.y0, top.size);
        let (result, from_evaluator) = match top.state {
            State::InFlight(_) => return Expand::NotReady,
            State::Untested if !culled && top.node.as_ref().is_some_and(|n| n.needs_test()) => {
                return Expand::NotReady
            }
            State::Untested => (None, false),
            State::Tested(t, e) => (Some(t), e),
        };
        // An empty node is culled by its test (counted by whoever tested it).
        if result == Some(Tested::Empty) && self.bound_test_culling {
            self.stack.pop();
            self.counters.nodes_visited += 1;
            self.culled_empty += 1;
            return Expand::Done;
        }
        if culled {
            self.stack.pop();
            self.counters.nodes_visited += 1;
            self.counters.culled_by_done += 1;
            if from_evaluator {
                self.tested_then_culled += 1;
            }
            return Expand::Done;
        }
        // Children must fit before the node leaves the stack. Only expansions free entries,
        // so a stack this full never drains: the watchdog reports it (see describe()).
        let max_children = if top.size == 1 { 2 } else { 8 };
        if self.stack.len() - 1 + max_children > self.stack_capacity {
            return Expand::StackFull;
        }
        let slot = self.stack.pop().expect("top exists");
        let mut node = *slot.node.expect("node present");
        // A node with nothing left to test needs no evaluator pass (as in the functional
        // model, where its test computes no bound).
        let tested = match result {
            Some(t) => t,
            None => self.setup.test(&mut node, &mut NoCount, &mut self.counters),
        };
        self.counters.nodes_visited += 1;
        let crossing = match tested {
            Tested::Empty if self.bound_test_culling => {
                self.culled_empty += 1;
                return Expand::Done;
            }
            // Without bound-test culling an empty node is split in x and y down to pixels,
            // where it produces nothing.
            Tested::Empty if node.size == 1 => return Expand::Done,
            Tested::Empty => false,
            Tested::Kept { crossing } => crossing,
        };
        if node.size == 1 {
            let i = (node.y0 * self.setup.width + node.x0) as usize;
            self.cost[i] += 1;
        }
        let mut children = std::mem::take(&mut self.scratch_children);
        let mut leaves = std::mem::take(&mut self.scratch_leaves);
        let (index, count, tile, w, h) = (
            self.index,
            self.count,
            self.tile,
            self.setup.width,
            self.setup.height,
        );
        let keep = |x, y, s| owns(index, count, tile, x, y, s, w, h);
        if matches!(tested, Tested::Empty) {
            split_empty(&node, self.setup, keep, &mut children);
        } else {
            self.setup.expand(
                node,
                crossing,
                keep,
                &mut NoCount,
                &mut self.counters,
                &mut children,
                &mut leaves,
            );
        }
        for leaf in leaves.drain(..) {
            // An opaque hit ends its pixel whatever the accumulator holds: no need to wait
            // for the feedback before culling the nodes behind it.
            if let Leaf::Hit { x, y, .. } = leaf {
                self.mark(x, y);
            }
            self.pending.push_back(Box::new(Work {
                leaf,
                medium: None,
                colour: [0; 3],
            }));
        }
        // Front child on top.
        while let Some(c) = children.pop() {
            self.push_slot(c, State::Untested);
        }
        self.scratch_children = children;
        self.scratch_leaves = leaves;
        Expand::Done
    }
}

enum Expand {
    Done,
    NotReady,
    /// The top's children do not fit in the stack.
    StackFull,
}

/// Children of an empty node when bound-test culling is off: four xy quarters inside the image.
fn split_empty(
    node: &Node,
    setup: &Setup,
    keep: impl Fn(u32, u32, u32) -> bool,
    out: &mut Vec<Node>,
) {
    let h = node.size / 2;
    for (dx, dy) in [(0, 0), (h, 0), (0, h), (h, h)] {
        let (x0, y0) = (node.x0 + dx, node.y0 + dy);
        if x0 < setup.width && y0 < setup.height && keep(x0, y0, h) {
            out.push(Node {
                x0,
                y0,
                size: h,
                z0: node.z0,
                z1: node.z1,
                objs: Vec::new(),
            });
        }
    }
}

/// Whether square (x0, y0, size), clipped to the image, holds a tile of pipeline `index`.
#[allow(clippy::too_many_arguments)]
pub fn owns(
    index: u32,
    count: u32,
    tile: u32,
    x0: u32,
    y0: u32,
    size: u32,
    w: u32,
    h: u32,
) -> bool {
    if count == 1 {
        return true;
    }
    let t0x = x0 / tile;
    let t0y = y0 / tile;
    let t1x = (x0 + size).min(w).div_ceil(tile);
    let t1y = (y0 + size).min(h).div_ceil(tile);
    for ty in t0y..t1y.max(t0y + 1) {
        for tx in t0x..t1x.max(t0x + 1) {
            if (tx + ty) % count == index {
                return true;
            }
        }
    }
    false
}

impl Unit<Msg> for Subdivision<'_, '_> {
    fn tick(&mut self, ctx: &mut Ctx<'_, Msg>) -> Tick {
        let mut progress = false;
        let mut stalled = false;
        while let Some(m) = ctx.pop(self.links.done) {
            if let Msg::Done { x, y } = m {
                self.mark(x, y);
            }
            progress = true;
        }
        if !self.got_root {
            if let Some(Msg::Root(node, tested)) = ctx.pop(self.links.from_setup) {
                self.got_root = true;
                progress = true;
                if self.owns(node.x0, node.y0, node.size) {
                    let state = match tested {
                        Some(t) => State::Tested(t, false),
                        None => State::Untested,
                    };
                    self.push_slot(*node, state);
                }
            }
        }
        while let Some(m) = ctx.pop(self.links.from_evaluator) {
            progress = true;
            if let Msg::Tested { slot, node, result } = m {
                self.outstanding -= 1;
                if let Some(s) = self
                    .stack
                    .iter_mut()
                    .rev()
                    .find(|s| s.state == State::InFlight(slot))
                {
                    s.node = Some(node);
                    s.state = State::Tested(result, true);
                }
            }
        }
        // Leaf work out first: expansion waits while any is pending (in order).
        while let Some(w) = self.pending.pop_front() {
            match ctx.push(self.links.to_texture, Msg::Work(w)) {
                Ok(()) => progress = true,
                Err(r) => {
                    if let Msg::Work(w) = r.item {
                        self.pending.push_front(w);
                    }
                    stalled = true;
                    break;
                }
            }
        }
        for _ in 0..self.nodes_per_cycle {
            if !self.pending.is_empty() {
                break;
            }
            match self.expand_top() {
                Expand::Done => progress = true,
                Expand::NotReady => break,
                Expand::StackFull => {
                    stalled = true;
                    break;
                }
            }
        }
        // Issue untested nodes from the top of the stack down.
        let mut issued = 0;
        let mut k = self.stack.len();
        // Look-ahead is bounded like a hardware issue window: only the top entries are seen.
        let window_end = k.saturating_sub(4 * self.max_outstanding as usize + 16);
        while issued < self.issue_width && self.outstanding < self.max_outstanding && k > window_end
        {
            k -= 1;
            let s = &self.stack[k];
            if s.state != State::Untested || self.tree.all_done(s.x0, s.y0, s.size) {
                continue;
            }
            if !s.node.as_ref().is_some_and(|n| n.needs_test()) {
                continue;
            }
            let slot = self.next_slot;
            let node = self.stack[k].node.take().expect("untested node present");
            match ctx.push(self.links.to_evaluator, Msg::Test { slot, node }) {
                Ok(()) => {
                    self.stack[k].state = State::InFlight(slot);
                    self.next_slot += 1;
                    self.outstanding += 1;
                    issued += 1;
                    progress = true;
                }
                Err(r) => {
                    if let Msg::Test { node, .. } = r.item {
                        self.stack[k].node = Some(node);
                    }
                    stalled = true;
                    break;
                }
            }
        }
        if self.got_root
            && !self.eof_sent
            && self.stack.is_empty()
            && self.pending.is_empty()
            && self.outstanding == 0
        {
            match ctx.push(self.links.to_texture, Msg::EndOfFrame) {
                Ok(()) => {
                    self.eof_sent = true;
                    progress = true;
                }
                Err(_) => stalled = true,
            }
        }
        super::outcome(progress, stalled, false)
    }

    fn has_work(&self) -> bool {
        !self.eof_sent
    }

    fn describe(&self) -> String {
        let top = self
            .stack
            .last()
            .map_or("empty".to_string(), |s| format!("{:?}", s.state));
        format!(
            "node stack {}/{} (top {top}; a node needs room for up to 8 children), {} at the evaluator, {} leaves waiting",
            self.stack.len(),
            self.stack_capacity,
            self.outstanding,
            self.pending.len()
        )
    }
}
