//! The captured-trace file format (`.vvt`, `docs/TRACES.md`, "Captured traces"): a header
//! naming what was captured, then every item that crossed one link, with its cycle.
//!
//! This module is the only place that knows how an item is written: one `encode`/`decode`
//! pair per message type ([`put_msg`]/[`get_msg`], [`put_leaf`]/[`get_leaf`],
//! [`put_medium`]/[`get_medium`], [`put_colour`]/[`get_colour`]). When a message changes
//! (say `Medium` becomes raw integer words), change its pair here, bump [`VERSION`] and
//! regenerate the shipped traces (`traces/README.md`).
//!
//! Layout, little-endian:
//!
//! | bytes | field |
//! |---|---|
//! | 8 | magic `VVTRACE` + 0x1A |
//! | 2 | format version ([`VERSION`]) |
//! | 2 | flags (0) |
//! | 4 | header length H (bytes of the header fields below) |
//! | H | header fields ([`Header`]): strings are u32 length + UTF-8 |
//! | 8 | checksum: FNV-1a 64 of every byte before it and of the body |
//! | … | body: `items` items ([`put_item`]) |

use crate::msg::{Msg, Work};
use glam::DVec3;
use vv_pipeline::functional::{Leaf, Medium};

/// The first eight bytes of every trace.
pub const MAGIC: [u8; 8] = *b"VVTRACE\x1a";
/// The format version this build writes and reads.
pub const VERSION: u16 = 1;
/// Bytes before the header fields (magic, version, flags, header length).
const PREFIX: usize = 16;

/// What a trace says about itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The scene's name as the capturing run reported it (a path, or `<built-in …>`).
    pub scene_name: String,
    /// The folder the scene's texture layer files are read from (as given at capture).
    pub scene_base: String,
    /// The scene file's text (RON), as read.
    pub scene_src: String,
    /// Image size of the capture (overrides the scene file's camera).
    pub width: u32,
    pub height: u32,
    /// The architecture's name as the capturing run reported it.
    pub arch_name: String,
    /// The capturing run's resolved architecture (every override applied), RON.
    pub arch_ron: String,
    /// The `--set` options of the capturing run, as given.
    pub overrides: Vec<String>,
    /// The captured link, without the pipeline prefix (`subdivision->texture`).
    pub link: String,
    /// Captured links (one per pipeline), the range of an item's stream number.
    pub streams: u32,
    /// Cycles of the capturing run.
    pub captured_cycles: u64,
    /// Items in the body.
    pub items: u64,
    /// Bytes of the body.
    pub body_bytes: u64,
}

/// One recorded item: the cycle its link accepted it, which pipeline's link, the item.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    pub cycle: u64,
    pub stream: u32,
    pub msg: Msg,
}

/// What is wrong with a trace file (one line each).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TraceError {
    /// Not a trace at all.
    NotATrace(String),
    /// A version this build does not read.
    Version(u16),
    /// The file ends before what its header announces.
    Truncated(String),
    /// The contents do not match the checksum, or do not decode.
    Corrupted(String),
}

impl std::fmt::Display for TraceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TraceError::NotATrace(m) => write!(f, "not a vvsim trace: {m}"),
            TraceError::Version(v) => write!(
                f,
                "trace format version {v}, but this vvsim reads version {VERSION} only \
                 (capture it again with this vvsim)"
            ),
            TraceError::Truncated(m) => write!(f, "truncated trace: {m}"),
            TraceError::Corrupted(m) => write!(f, "corrupted trace: {m}"),
        }
    }
}

impl std::error::Error for TraceError {}

/// FNV-1a, 64 bits (a checksum against accidents, not an adversary).
#[derive(Debug, Clone, Copy)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    pub fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    pub fn value(self) -> u64 {
        self.0
    }
}

// ---- primitive encodings ----

/// Unsigned LEB128.
pub fn put_varint(out: &mut Vec<u8>, mut v: u128) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

/// Signed as zigzag LEB128.
pub fn put_signed(out: &mut Vec<u8>, v: i128) {
    put_varint(out, ((v << 1) ^ (v >> 127)) as u128);
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// A cursor over bytes that reports where it ran out or what it found.
pub struct Reader<'b> {
    buf: &'b [u8],
    pos: usize,
    /// What is being read (for messages).
    what: &'static str,
}

impl<'b> Reader<'b> {
    pub fn new(buf: &'b [u8], what: &'static str) -> Self {
        Reader { buf, pos: 0, what }
    }

    pub fn pos(&self) -> usize {
        self.pos
    }

    pub fn at_end(&self) -> bool {
        self.pos >= self.buf.len()
    }

    fn bad(&self, m: impl std::fmt::Display) -> TraceError {
        TraceError::Corrupted(format!("{} at byte {}: {m}", self.what, self.pos))
    }

    fn bytes(&mut self, n: usize) -> Result<&'b [u8], TraceError> {
        if self.buf.len() - self.pos < n {
            return Err(self.bad(format!(
                "needs {n} more byte(s), {} left",
                self.buf.len() - self.pos
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    pub fn u8(&mut self) -> Result<u8, TraceError> {
        Ok(self.bytes(1)?[0])
    }

    pub fn u32(&mut self) -> Result<u32, TraceError> {
        Ok(u32::from_le_bytes(self.bytes(4)?.try_into().expect("4")))
    }

    pub fn u64(&mut self) -> Result<u64, TraceError> {
        Ok(u64::from_le_bytes(self.bytes(8)?.try_into().expect("8")))
    }

    pub fn f64(&mut self) -> Result<f64, TraceError> {
        Ok(f64::from_bits(self.u64()?))
    }

    pub fn varint(&mut self) -> Result<u128, TraceError> {
        let mut v = 0u128;
        for shift in (0..128).step_by(7) {
            let b = self.u8()?;
            v |= u128::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(self.bad("a number longer than 128 bits"))
    }

    pub fn signed(&mut self) -> Result<i128, TraceError> {
        let z = self.varint()?;
        Ok(((z >> 1) as i128) ^ -((z & 1) as i128))
    }

    fn small<T: TryFrom<u128>>(&mut self, field: &str) -> Result<T, TraceError> {
        let v = self.varint()?;
        T::try_from(v).map_err(|_| self.bad(format!("{field} {v} is out of range")))
    }

    fn string(&mut self, field: &str) -> Result<String, TraceError> {
        let n = self.u32()? as usize;
        let b = self.bytes(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| self.bad(format!("{field} is not UTF-8")))
    }
}

// ---- one encode/decode pair per message type ----

/// A medium: its length word, then σ and colour as f64 bit patterns.
pub fn put_medium(out: &mut Vec<u8>, m: &Medium) {
    put_signed(out, m.len);
    out.extend_from_slice(&m.sigma.to_bits().to_le_bytes());
    for c in m.colour.to_array() {
        out.extend_from_slice(&c.to_bits().to_le_bytes());
    }
}

pub fn get_medium(r: &mut Reader<'_>) -> Result<Medium, TraceError> {
    let len = r.signed()?;
    let sigma = r.f64()?;
    let colour = DVec3::new(r.f64()?, r.f64()?, r.f64()?);
    Ok(Medium { len, sigma, colour })
}

/// A shaded colour: three signed words.
pub fn put_colour(out: &mut Vec<u8>, c: &[i128; 3]) {
    for &v in c {
        put_signed(out, v);
    }
}

pub fn get_colour(r: &mut Reader<'_>) -> Result<[i128; 3], TraceError> {
    Ok([r.signed()?, r.signed()?, r.signed()?])
}

/// A leaf, without its kind (that is in the work item's flags): a segment is x, y, z2a,
/// z2b − z2a (signed), the number of media and their object ids; a hit is x, y, object, z2.
pub fn put_leaf(out: &mut Vec<u8>, l: &Leaf) {
    match l {
        Leaf::Segment {
            x,
            y,
            z2a,
            z2b,
            media,
            ..
        } => {
            put_varint(out, u128::from(*x));
            put_varint(out, u128::from(*y));
            put_varint(out, u128::from(*z2a));
            put_signed(out, i128::from(*z2b) - i128::from(*z2a));
            put_varint(out, media.len() as u128);
            for &m in media {
                put_varint(out, m as u128);
            }
        }
        Leaf::Hit { x, y, id, z2, .. } => {
            put_varint(out, u128::from(*x));
            put_varint(out, u128::from(*y));
            put_varint(out, *id as u128);
            put_varint(out, u128::from(*z2));
        }
    }
}

/// Decodes a leaf of image width `width` (the pixel index is y·width + x).
pub fn get_leaf(r: &mut Reader<'_>, hit: bool, width: u32) -> Result<Leaf, TraceError> {
    let x: u32 = r.small("x")?;
    let y: u32 = r.small("y")?;
    let pixel = y as usize * width as usize + x as usize;
    if hit {
        let id = r.small("object")?;
        let z2 = r.small("z2")?;
        return Ok(Leaf::Hit {
            pixel,
            x,
            y,
            id,
            z2,
        });
    }
    let z2a: u64 = r.small("z2a")?;
    let d = r.signed()?;
    let z2b = u64::try_from(i128::from(z2a) + d).map_err(|_| r.bad("segment end below 0"))?;
    let n: usize = r.small("media count")?;
    if n > 1 << 16 {
        return Err(r.bad(format!("{n} media in one segment")));
    }
    let media = (0..n)
        .map(|_| r.small("medium"))
        .collect::<Result<Vec<usize>, _>>()?;
    Ok(Leaf::Segment {
        pixel,
        x,
        y,
        z2a,
        z2b,
        media,
    })
}

/// Message kinds on the leaf links.
const K_WORK: u8 = 0;
const K_TILE_START: u8 = 1;
const K_END_OF_FRAME: u8 = 2;
/// Work flags.
const F_HIT: u8 = 1;
const F_MEDIUM: u8 = 2;
const F_SHADED: u8 = 4;

/// Whether `put_msg` can write `m` (the items of the leaf links).
pub fn encodable(m: &Msg) -> bool {
    matches!(m, Msg::Work(_) | Msg::TileStart { .. } | Msg::EndOfFrame)
}

/// A message: its kind byte, then its fields. Only the leaf links' messages (see
/// [`encodable`]); returns false, writing nothing, for any other.
pub fn put_msg(out: &mut Vec<u8>, m: &Msg) -> bool {
    match m {
        Msg::Work(w) => {
            out.push(K_WORK);
            let flags = if matches!(w.leaf, Leaf::Hit { .. }) {
                F_HIT
            } else {
                0
            } | if w.medium.is_some() { F_MEDIUM } else { 0 }
                | if w.shaded { F_SHADED } else { 0 };
            out.push(flags);
            put_leaf(out, &w.leaf);
            if let Some(md) = &w.medium {
                put_medium(out, md);
            }
            if w.shaded {
                put_colour(out, &w.colour);
            }
        }
        Msg::TileStart { tile } => {
            out.push(K_TILE_START);
            put_varint(out, u128::from(*tile));
        }
        Msg::EndOfFrame => out.push(K_END_OF_FRAME),
        _ => return false,
    }
    true
}

pub fn get_msg(r: &mut Reader<'_>, width: u32) -> Result<Msg, TraceError> {
    match r.u8()? {
        K_WORK => {
            let flags = r.u8()?;
            if flags & !(F_HIT | F_MEDIUM | F_SHADED) != 0 {
                return Err(r.bad(format!("unknown work flags {flags:#x}")));
            }
            let leaf = get_leaf(r, flags & F_HIT != 0, width)?;
            let medium = if flags & F_MEDIUM != 0 {
                Some(get_medium(r)?)
            } else {
                None
            };
            let (colour, shaded) = if flags & F_SHADED != 0 {
                (get_colour(r)?, true)
            } else {
                ([0; 3], false)
            };
            Ok(Msg::Work(Box::new(Work {
                leaf,
                medium,
                colour,
                shaded,
            })))
        }
        K_TILE_START => Ok(Msg::TileStart {
            tile: r.small("tile")?,
        }),
        K_END_OF_FRAME => Ok(Msg::EndOfFrame),
        k => Err(r.bad(format!("unknown item kind {k}"))),
    }
}

/// An item: cycle − `prev` (the previous item's cycle; items are in cycle order), the
/// stream, the message. Returns false for a message [`put_msg`] cannot write.
pub fn put_item(out: &mut Vec<u8>, prev: u64, cycle: u64, stream: u32, m: &Msg) -> bool {
    if !encodable(m) {
        return false;
    }
    put_varint(out, u128::from(cycle - prev));
    put_varint(out, u128::from(stream));
    put_msg(out, m)
}

pub fn get_item(r: &mut Reader<'_>, prev: u64, width: u32) -> Result<Item, TraceError> {
    let d: u64 = r.small("cycle step")?;
    let cycle = prev
        .checked_add(d)
        .ok_or_else(|| r.bad("cycle beyond 2^64"))?;
    let stream = r.small("stream")?;
    let msg = get_msg(r, width)?;
    Ok(Item { cycle, stream, msg })
}

// ---- the file ----

fn header_fields(h: &Header) -> Vec<u8> {
    let mut v = Vec::new();
    put_str(&mut v, &h.scene_name);
    put_str(&mut v, &h.scene_base);
    put_str(&mut v, &h.scene_src);
    v.extend_from_slice(&h.width.to_le_bytes());
    v.extend_from_slice(&h.height.to_le_bytes());
    put_str(&mut v, &h.arch_name);
    put_str(&mut v, &h.arch_ron);
    v.extend_from_slice(&(h.overrides.len() as u32).to_le_bytes());
    for o in &h.overrides {
        put_str(&mut v, o);
    }
    put_str(&mut v, &h.link);
    v.extend_from_slice(&h.streams.to_le_bytes());
    v.extend_from_slice(&h.captured_cycles.to_le_bytes());
    v.extend_from_slice(&h.items.to_le_bytes());
    v.extend_from_slice(&h.body_bytes.to_le_bytes());
    v
}

/// The whole file: prefix, header (its `body_bytes` set from `body`), checksum, body.
pub fn write(header: &Header, body: &[u8]) -> Vec<u8> {
    let h = Header {
        body_bytes: body.len() as u64,
        ..header.clone()
    };
    let fields = header_fields(&h);
    let mut out = Vec::with_capacity(PREFIX + fields.len() + 8 + body.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&(fields.len() as u32).to_le_bytes());
    out.extend_from_slice(&fields);
    let mut sum = Fnv::default();
    sum.update(&out);
    sum.update(body);
    out.extend_from_slice(&sum.value().to_le_bytes());
    out.extend_from_slice(body);
    out
}

/// Checks magic, version, lengths and checksum, and returns the header and the body.
pub fn read_header(file: &[u8]) -> Result<(Header, &[u8]), TraceError> {
    if file.len() < 8 || file[..8] != MAGIC {
        let shown = file.len().min(8);
        if file.len() < 8 && MAGIC.starts_with(file) {
            return Err(TraceError::Truncated(format!(
                "{} byte(s), shorter than the 16-byte prefix",
                file.len()
            )));
        }
        return Err(TraceError::NotATrace(format!(
            "the file starts with {:?}, not {:?}",
            String::from_utf8_lossy(&file[..shown]),
            String::from_utf8_lossy(&MAGIC[..7])
        )));
    }
    if file.len() < PREFIX {
        return Err(TraceError::Truncated(format!(
            "{} bytes, shorter than the 16-byte prefix",
            file.len()
        )));
    }
    let version = u16::from_le_bytes([file[8], file[9]]);
    if version != VERSION {
        return Err(TraceError::Version(version));
    }
    let hlen = u32::from_le_bytes(file[12..16].try_into().expect("4")) as usize;
    let body_at = PREFIX + hlen + 8;
    if file.len() < body_at {
        return Err(TraceError::Truncated(format!(
            "the header announces {hlen} header bytes and a checksum, the file has {} bytes",
            file.len()
        )));
    }
    let mut r = Reader::new(&file[PREFIX..PREFIX + hlen], "header");
    let h = Header {
        scene_name: r.string("scene name")?,
        scene_base: r.string("scene folder")?,
        scene_src: r.string("scene text")?,
        width: r.u32()?,
        height: r.u32()?,
        arch_name: r.string("architecture name")?,
        arch_ron: r.string("architecture")?,
        overrides: {
            let n = r.u32()?;
            if n as usize > hlen {
                return Err(r.bad(format!("{n} overrides")));
            }
            (0..n)
                .map(|_| r.string("override"))
                .collect::<Result<_, _>>()?
        },
        link: r.string("link")?,
        streams: r.u32()?,
        captured_cycles: r.u64()?,
        items: r.u64()?,
        body_bytes: r.u64()?,
    };
    if !r.at_end() {
        return Err(r.bad("bytes after the last header field"));
    }
    let body = &file[body_at..];
    if (body.len() as u64) < h.body_bytes {
        return Err(TraceError::Truncated(format!(
            "the header announces {} items in {} bytes, the file holds {} of them",
            h.items,
            h.body_bytes,
            body.len()
        )));
    }
    if body.len() as u64 > h.body_bytes {
        return Err(TraceError::Corrupted(format!(
            "{} byte(s) after the last item",
            body.len() as u64 - h.body_bytes
        )));
    }
    let stored = u64::from_le_bytes(file[body_at - 8..body_at].try_into().expect("8"));
    let mut sum = Fnv::default();
    sum.update(&file[..body_at - 8]);
    sum.update(body);
    if sum.value() != stored {
        return Err(TraceError::Corrupted(format!(
            "checksum {:#018x} does not match the contents ({:#018x})",
            stored,
            sum.value()
        )));
    }
    Ok((h, body))
}

/// Decodes every item of a checked body: per stream, in cycle order.
pub fn read_items(h: &Header, body: &[u8]) -> Result<Vec<Vec<Item>>, TraceError> {
    let mut streams: Vec<Vec<Item>> = (0..h.streams).map(|_| Vec::new()).collect();
    let mut r = Reader::new(body, "item");
    let mut prev = 0;
    for k in 0..h.items {
        let it = get_item(&mut r, prev, h.width).map_err(|e| match e {
            TraceError::Corrupted(m) => TraceError::Corrupted(format!("item {k}: {m}")),
            e => e,
        })?;
        prev = it.cycle;
        let s = it.stream as usize;
        let Some(v) = streams.get_mut(s) else {
            return Err(TraceError::Corrupted(format!(
                "item {k}: stream {s}, but the trace has {} stream(s)",
                h.streams
            )));
        };
        v.push(it);
    }
    if !r.at_end() {
        return Err(TraceError::Corrupted(format!(
            "{} byte(s) after item {}",
            body.len() - r.pos(),
            h.items
        )));
    }
    Ok(streams)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            scene_name: "s".into(),
            scene_base: ".".into(),
            scene_src: "()".into(),
            width: 8,
            height: 4,
            arch_name: "a".into(),
            arch_ron: "()".into(),
            overrides: vec!["x=1".into()],
            link: "subdivision->texture".into(),
            streams: 2,
            captured_cycles: 99,
            items: 0,
            body_bytes: 0,
        }
    }

    fn items() -> Vec<Item> {
        let seg = Leaf::Segment {
            pixel: 8 + 3,
            x: 3,
            y: 1,
            z2a: 10,
            z2b: 4000,
            media: vec![0, 2],
        };
        let hit = Leaf::Hit {
            pixel: 5,
            x: 5,
            y: 0,
            id: 1,
            z2: 77,
        };
        let mut shaded = Work::new(hit.clone());
        shaded.colour = [1, -2, i128::MAX];
        shaded.shaded = true;
        let mut textured = Work::new(seg.clone());
        textured.medium = Some(Medium {
            len: -5,
            sigma: 0.25,
            colour: DVec3::new(1.0, f64::MIN_POSITIVE, -0.0),
        });
        vec![
            Item {
                cycle: 0,
                stream: 1,
                msg: Msg::TileStart { tile: 3 },
            },
            Item {
                cycle: 4,
                stream: 0,
                msg: Msg::Work(Work::new(seg)),
            },
            Item {
                cycle: 4,
                stream: 1,
                msg: Msg::Work(Work::new(hit)),
            },
            Item {
                cycle: 9,
                stream: 0,
                msg: Msg::Work(shaded),
            },
            Item {
                cycle: 1 << 40,
                stream: 0,
                msg: Msg::Work(textured),
            },
            Item {
                cycle: (1 << 40) + 1,
                stream: 1,
                msg: Msg::EndOfFrame,
            },
        ]
    }

    fn file() -> Vec<u8> {
        let mut body = Vec::new();
        let mut prev = 0;
        for it in items() {
            assert!(put_item(&mut body, prev, it.cycle, it.stream, &it.msg));
            prev = it.cycle;
        }
        let h = Header {
            items: items().len() as u64,
            ..header()
        };
        write(&h, &body)
    }

    #[test]
    fn every_message_round_trips() {
        let f = file();
        let (h, body) = read_header(&f).unwrap();
        assert_eq!(h.overrides, vec!["x=1".to_string()]);
        assert_eq!(h.body_bytes, body.len() as u64);
        let streams = read_items(&h, body).unwrap();
        let mut got: Vec<Item> = streams.into_iter().flatten().collect();
        got.sort_by_key(|i| (i.cycle, i.stream));
        let mut want = items();
        want.sort_by_key(|i| (i.cycle, i.stream));
        assert_eq!(got, want);
    }

    #[test]
    fn other_messages_are_not_written() {
        let mut v = Vec::new();
        assert!(!put_item(&mut v, 0, 1, 0, &Msg::Done { x: 0, y: 0 }));
        assert!(v.is_empty());
    }

    #[test]
    fn damage_is_named() {
        let f = file();
        let cut = &f[..f.len() - 3];
        assert!(matches!(read_header(cut), Err(TraceError::Truncated(_))));
        assert!(matches!(
            read_header(&f[..5]),
            Err(TraceError::Truncated(_))
        ));
        let mut bad = f.clone();
        let n = bad.len();
        bad[n - 2] ^= 0x40;
        assert!(matches!(read_header(&bad), Err(TraceError::Corrupted(_))));
        let mut v2 = f.clone();
        v2[8] = 2;
        assert_eq!(read_header(&v2).unwrap_err(), TraceError::Version(2));
        assert!(matches!(
            read_header(b"P6 hello world, not a trace"),
            Err(TraceError::NotATrace(_))
        ));
        let mut longer = f.clone();
        longer.push(0);
        assert!(matches!(
            read_header(&longer),
            Err(TraceError::Corrupted(_))
        ));
    }
}
