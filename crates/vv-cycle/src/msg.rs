//! What travels on the links, and how many words each item takes (links and the node stack
//! are sized in words: `docs/ARCHITECTURES.md`, "Words"). One enum for the whole model so
//! that one engine hosts every unit; big payloads are boxed so a link slot stays small.

use vv_pipeline::functional::{Leaf, Medium, Node};

/// A leaf item on its way to the accumulator: the leaf, then what the texture unit and the
/// shader added to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Work {
    pub leaf: Leaf,
    /// The segment's medium (texture unit); None for hits and for empty media.
    pub medium: Option<Medium>,
    /// The hit's colour words (shader).
    pub colour: [i128; 3],
    /// Whether the shader has added `colour`.
    pub shaded: bool,
}

impl Work {
    pub fn new(leaf: Leaf) -> Box<Work> {
        Box::new(Work {
            leaf,
            medium: None,
            colour: [0; 3],
            shaded: false,
        })
    }
}

/// Words of a leaf item: pixel, depth pair and object mask (4) for a segment, pixel, depth
/// and object (3) for a hit, plus the medium (length, σ, colour: 5) or the shaded colour (3)
/// once the texture unit or shader has added it.
pub fn work_words(w: &Work) -> u32 {
    let base = match w.leaf {
        Leaf::Segment { .. } => 4,
        Leaf::Hit { .. } => 3,
    };
    base + if w.medium.is_some() { 5 } else { 0 } + if w.shaded { 3 } else { 0 }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Msg {
    /// Setup → subdivision: the root node (objects culled at setup left out) and, under the
    /// dynamic mapping, the tile to walk it for.
    Root { node: Box<Node>, tile: Option<u32> },
    /// Subdivision → setup: the next tile, please (dynamic mapping).
    TileRequest,
    /// Setup → subdivision: every tile has been handed out.
    NoMoreTiles,
    /// Subdivision → texture → shader → accumulator: the leaves that follow are tile `tile`'s
    /// (dynamic mapping: the accumulator learns which tiles it resolves).
    TileStart { tile: u32 },
    /// Subdivision → evaluator: a node to test, tagged with its stack slot.
    Test { slot: u64, node: Box<Node> },
    /// Evaluator → subdivision: the tested node and its classes.
    Tested {
        slot: u64,
        node: Box<Node>,
        result: vv_pipeline::functional::Tested,
    },
    /// Subdivision → texture → shader → accumulator.
    Work(Box<Work>),
    /// The end of a pipeline's frame, behind its last leaf.
    EndOfFrame,
    /// Accumulator → subdivision: pixel (x, y) is done.
    Done { x: u32, y: u32 },
    /// Texture unit → memory: fetch `line`.
    LineRequest { line: u64 },
    /// Memory → texture unit: `line` is filled.
    LineResponse { line: u64 },
    /// Accumulator → memory: read or write `bytes` of frame-buffer tile `tile`.
    FbRequest { tile: u32, bytes: u32, write: bool },
    /// Memory → accumulator: the read data, or the write's acknowledgement.
    FbResponse { tile: u32, write: bool },
}

impl Msg {
    /// Words this item takes on a link.
    pub fn words(&self) -> u32 {
        match self {
            // The tile of a root travels in the header's tag word.
            Msg::Root { node: n, .. } | Msg::Test { node: n, .. } | Msg::Tested { node: n, .. } => {
                n.words()
            }
            Msg::Work(w) => work_words(w),
            Msg::EndOfFrame
            | Msg::Done { .. }
            | Msg::LineRequest { .. }
            | Msg::TileRequest
            | Msg::NoMoreTiles
            | Msg::TileStart { .. } => 1,
            // Data moves on the memory's bus (its bytes per cycle); the links carry tags.
            Msg::LineResponse { .. } | Msg::FbRequest { .. } | Msg::FbResponse { .. } => 1,
        }
    }
}
