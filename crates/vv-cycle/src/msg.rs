//! What travels on the links, and how many words each item takes (links and the node stack
//! are sized in words: `docs/ARCHITECTURES.md`, "Words"). One enum for the whole model so
//! that one engine hosts every unit. Nothing on a link is boxed: a message is moved into and
//! out of the link's preallocated slots, so sending one allocates nothing (a node's object
//! mask and quadrics are its two buffers, which travel with it and are reused by the
//! subdivision stage's node pool; the root, sent once per walk, is shared).

use std::sync::Arc;
use vv_pipeline::functional::{Leaf, Medium, Node};

/// A leaf item on its way to the accumulator: the leaf, then what the texture unit and the
/// shader added to it.
///
/// The added words are raw words of the architecture's formats, which hold at most 64 bits
/// (`vv_fixed::MAX_TOTAL_BITS`), so they are kept as `i64`: an item is 120 bytes instead of
/// 208, and a message is moved without a `memcpy` call (it is moved several times per leaf:
/// leaf buffer, links, unit queues).
#[derive(Debug, Clone, PartialEq)]
pub struct Work {
    pub leaf: Leaf,
    /// The segment's medium (texture unit): length, σ₂, colour; zero when absent.
    medium: [i64; 5],
    /// The hit's colour words (shader); zero until shaded.
    colour: [i64; 3],
    has_medium: bool,
    shaded: bool,
}

/// A raw word of at most 64 bits as stored in a [`Work`].
fn word(v: i128) -> Option<i64> {
    i64::try_from(v).ok()
}

impl Work {
    pub fn new(leaf: Leaf) -> Work {
        Work {
            leaf,
            medium: [0; 5],
            colour: [0; 3],
            has_medium: false,
            shaded: false,
        }
    }

    /// An item with these parts; None if a word does not fit 64 bits (no format's word is
    /// wider: only a foreign trace can hold one).
    pub fn from_parts(
        leaf: Leaf,
        medium: Option<Medium>,
        colour: Option<[i128; 3]>,
    ) -> Option<Work> {
        let mut w = Work::new(leaf);
        w.try_set_medium(medium)?;
        if let Some(c) = colour {
            w.try_set_colour(c)?;
        }
        Some(w)
    }

    /// The segment's medium (texture unit); None for hits and for empty media.
    #[inline]
    pub fn medium(&self) -> Option<Medium> {
        let [len, sigma2, r, g, b] = self.medium;
        self.has_medium.then_some(Medium {
            len: len.into(),
            sigma2: sigma2.into(),
            colour: [r.into(), g.into(), b.into()],
        })
    }

    /// Whether the texture unit added a medium.
    #[inline]
    pub fn has_medium(&self) -> bool {
        self.has_medium
    }

    /// Sets (or clears) the medium. Its words are the datapath's, of formats of at most 64
    /// bits.
    #[inline]
    pub fn set_medium(&mut self, m: Option<Medium>) {
        self.try_set_medium(m)
            .expect("medium words have at most 64 bits (vv_fixed::MAX_TOTAL_BITS)");
    }

    fn try_set_medium(&mut self, m: Option<Medium>) -> Option<()> {
        match m {
            None => {
                self.medium = [0; 5];
                self.has_medium = false;
            }
            Some(m) => {
                let [r, g, b] = m.colour;
                self.medium = [word(m.len)?, word(m.sigma2)?, word(r)?, word(g)?, word(b)?];
                self.has_medium = true;
            }
        }
        Some(())
    }

    /// The hit's colour words (zero until the shader added them).
    #[inline]
    pub fn colour(&self) -> [i128; 3] {
        self.colour.map(i128::from)
    }

    /// Whether the shader has added the colour.
    #[inline]
    pub fn shaded(&self) -> bool {
        self.shaded
    }

    /// The shader's colour words (of a format of at most 64 bits); marks the item shaded.
    #[inline]
    pub fn set_colour(&mut self, c: [i128; 3]) {
        self.try_set_colour(c)
            .expect("colour words have at most 64 bits (vv_fixed::MAX_TOTAL_BITS)");
    }

    fn try_set_colour(&mut self, c: [i128; 3]) -> Option<()> {
        self.colour = [word(c[0])?, word(c[1])?, word(c[2])?];
        self.shaded = true;
        Some(())
    }
}

/// Serialised as it was when the words were stored as they come (`i128`): the leaf, the
/// optional medium, the colour and the shaded flag.
impl serde::Serialize for Work {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("Work", 4)?;
        st.serialize_field("leaf", &self.leaf)?;
        st.serialize_field("medium", &self.medium())?;
        st.serialize_field("colour", &self.colour())?;
        st.serialize_field("shaded", &self.shaded)?;
        st.end()
    }
}

/// The root node as the setup unit sends it, shared by every walk (a pipeline copies it
/// into a node of its own pool).
fn shared_node<S: serde::Serializer>(n: &Arc<Node>, s: S) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&**n, s)
}

/// Words of a leaf item: pixel, depth pair and object mask (4) for a segment, pixel, depth
/// and object (3) for a hit, plus the medium (length, σ, colour: 5) or the shaded colour (3)
/// once the texture unit or shader has added it.
pub fn work_words(w: &Work) -> u32 {
    let base = match w.leaf {
        Leaf::Segment { .. } => 4,
        Leaf::Hit { .. } => 3,
    };
    base + if w.has_medium { 5 } else { 0 } + if w.shaded { 3 } else { 0 }
}

/// Everything on a link is raw words (integers of the arch file's formats, indices, flags):
/// the test below serialises one item of every variant and fails on any float.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum Msg {
    /// Setup → subdivision: the root node (objects culled at setup left out) and, under the
    /// dynamic mapping, the tile to walk it for.
    Root {
        #[serde(serialize_with = "shared_node")]
        node: Arc<Node>,
        tile: Option<u32>,
    },
    /// Subdivision → setup: the next tile, please (dynamic mapping).
    TileRequest,
    /// Setup → subdivision: every tile has been handed out.
    NoMoreTiles,
    /// Subdivision → texture → shader → accumulator: the leaves that follow are tile `tile`'s
    /// (dynamic mapping: the accumulator learns which tiles it resolves).
    TileStart { tile: u32 },
    /// Subdivision → evaluator: a node to test, tagged with its stack slot.
    Test { slot: u64, node: Node },
    /// Evaluator → subdivision: the tested node and its classes.
    Tested {
        slot: u64,
        node: Node,
        result: vv_pipeline::functional::Tested,
    },
    /// Subdivision → texture → shader → accumulator.
    Work(Work),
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

// A message is moved by value through links and unit queues: at most 128 bytes keeps every
// move a few register copies instead of a `memcpy` call.
const _: () = assert!(std::mem::size_of::<Msg>() <= 128, "Msg grew past 128 bytes");

impl Msg {
    /// Words this item takes on a link.
    pub fn words(&self) -> u32 {
        match self {
            // The tile of a root travels in the header's tag word.
            Msg::Root { node, .. } => node.words(),
            Msg::Test { node, .. } | Msg::Tested { node, .. } => node.words(),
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

#[cfg(test)]
mod tests {
    use super::*;
    use vv_pipeline::datapath::evaluator::FxQuadric;
    use vv_pipeline::functional::{Leaf, Media, Medium, Tested};

    /// One item of every message variant, with every optional part present. The match has
    /// no wildcard: a new variant does not compile until it is added here.
    fn every_variant() -> Vec<Msg> {
        let q = FxQuadric {
            a: [1, 2, 3, 4, 5, 6],
            b: [7, 8, 9],
            c: 10,
            exp: -3,
            err: 2,
        };
        let mut node = Node::new(1, 2, 4, 0, 16);
        node.push_object(0, false, false, &[q, q]);
        let seg = Leaf::Segment {
            pixel: 3,
            x: 1,
            y: 2,
            z2a: 4,
            z2b: 8,
            media: Media::of(&[0, 1]),
        };
        let hit = Leaf::Hit {
            pixel: 3,
            x: 1,
            y: 2,
            id: 0,
            z2: 9,
        };
        let mut work = Work::new(seg);
        work.set_medium(Some(Medium {
            len: 5,
            sigma2: 6,
            colour: [7, 8, 9],
        }));
        let mut shaded = Work::new(hit);
        shaded.set_colour([1, 2, 3]);
        let all = vec![
            Msg::Root {
                node: Arc::new(node.clone()),
                tile: Some(2),
            },
            Msg::TileRequest,
            Msg::NoMoreTiles,
            Msg::TileStart { tile: 1 },
            Msg::Test {
                slot: 1,
                node: node.clone(),
            },
            Msg::Tested {
                slot: 1,
                node: node.clone(),
                result: Tested::Kept { crossing: true },
            },
            Msg::Tested {
                slot: 2,
                node,
                result: Tested::Empty,
            },
            Msg::Work(work),
            Msg::Work(shaded),
            Msg::EndOfFrame,
            Msg::Done { x: 1, y: 2 },
            Msg::LineRequest { line: 3 },
            Msg::LineResponse { line: 3 },
            Msg::FbRequest {
                tile: 1,
                bytes: 64,
                write: true,
            },
            Msg::FbResponse {
                tile: 1,
                write: false,
            },
        ];
        for m in &all {
            match m {
                Msg::Root { .. }
                | Msg::TileRequest
                | Msg::NoMoreTiles
                | Msg::TileStart { .. }
                | Msg::Test { .. }
                | Msg::Tested { .. }
                | Msg::Work(_)
                | Msg::EndOfFrame
                | Msg::Done { .. }
                | Msg::LineRequest { .. }
                | Msg::LineResponse { .. }
                | Msg::FbRequest { .. }
                | Msg::FbResponse { .. } => {}
            }
        }
        all
    }

    /// Paths of every float in a serialised value.
    fn floats(v: &serde_json::Value, path: &str, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Number(n) if n.is_f64() => out.push(path.to_string()),
            serde_json::Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    floats(x, &format!("{path}[{i}]"), out);
                }
            }
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    floats(x, &format!("{path}.{k}"), out);
                }
            }
            _ => {}
        }
    }

    /// Links carry raw words, never floats: every field of every message type (walked by
    /// serialising one item of each variant) is an integer or a flag.
    #[test]
    fn no_message_carries_a_float() {
        let mut found = Vec::new();
        for m in every_variant() {
            let v = serde_json::to_value(&m).expect("serialisable");
            floats(&v, "msg", &mut found);
        }
        assert!(found.is_empty(), "float fields on links: {found:?}");
        // The walk sees floats where there are some.
        #[derive(serde::Serialize)]
        struct Bad {
            sigma: f64,
        }
        let mut bad = Vec::new();
        floats(
            &serde_json::to_value(Bad { sigma: 1.0 }).unwrap(),
            "bad",
            &mut bad,
        );
        assert_eq!(bad, ["bad.sigma"]);
    }
}
