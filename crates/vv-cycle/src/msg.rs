//! What travels on the links. One enum for the whole model so that one engine hosts every
//! unit; big payloads are boxed so a link slot stays small.

use vv_pipeline::functional::{Leaf, Medium, Node, Tested};

/// A leaf item on its way to the accumulator: the leaf, then what the texture unit and the
/// shader added to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Work {
    pub leaf: Leaf,
    /// The segment's medium (texture unit); None for hits and for empty media.
    pub medium: Option<Medium>,
    /// The hit's colour words (shader).
    pub colour: [i128; 3],
}

#[derive(Debug, Clone, PartialEq)]
pub enum Msg {
    /// Setup → subdivision: the root node, already tested when setup culling is on.
    Root(Box<Node>, Option<Tested>),
    /// Subdivision → evaluator: a node to test, tagged with its stack slot.
    Test { slot: u64, node: Box<Node> },
    /// Evaluator → subdivision: the tested node and its classes.
    Tested {
        slot: u64,
        node: Box<Node>,
        result: Tested,
    },
    /// Subdivision → texture → shader → accumulator.
    Work(Box<Work>),
    /// The end of a pipeline's frame, behind its last leaf.
    EndOfFrame,
    /// Accumulator → subdivision: pixel (x, y) is done.
    Done { x: u32, y: u32 },
    /// Texture unit → memory: fetch `line` for the item with sequence number `seq`.
    LineRequest { seq: u64, line: u64 },
    /// Memory → texture unit.
    LineResponse { seq: u64 },
}
