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
//! | … | body: `items` items ([`Encoder::item`]) |

use crate::msg::{Msg, Work};
use vv_pipeline::functional::{Leaf, Media, Medium};

/// The first eight bytes of every trace.
pub const MAGIC: [u8; 8] = *b"VVTRACE\x1a";
/// The format version this build writes and reads.
pub const VERSION: u16 = 2;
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

/// A medium: its length word, σ₂ and the three colour words, all signed raw words.
pub fn put_medium(out: &mut Vec<u8>, m: &Medium) {
    put_signed(out, m.len);
    put_signed(out, m.sigma2);
    for &c in &m.colour {
        put_signed(out, c);
    }
}

pub fn get_medium(r: &mut Reader<'_>) -> Result<Medium, TraceError> {
    let len = r.signed()?;
    let sigma2 = r.signed()?;
    let colour = [r.signed()?, r.signed()?, r.signed()?];
    Ok(Medium {
        len,
        sigma2,
        colour,
    })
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

/// What earlier leaves of a stream left behind: the previous leaf's pixel and media, and
/// per pixel where its last leaf ended. Leaves of one pixel arrive front to back, each
/// usually starting where the pixel's previous one ended, the next pixel is usually a
/// neighbour, and the media rarely change: the encoding leaves out what it can predict.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Prev {
    xy: (u32, u32),
    media: Media,
    /// Per pixel (row-major), the depth (half steps) its last leaf ended at.
    end: Vec<u64>,
}

impl Prev {
    /// The context of a stream of an image of `pixels` pixels.
    pub fn new(pixels: usize) -> Self {
        Prev {
            xy: (0, 0),
            media: Media::default(),
            end: vec![0; pixels],
        }
    }

    fn end_of(&mut self, pixel: usize) -> &mut u64 {
        if pixel >= self.end.len() {
            self.end.resize(pixel + 1, 0);
        }
        &mut self.end[pixel]
    }
}

/// Work flags (in the item's tag byte, above the kind).
const F_MEDIUM: u8 = 1 << 2;
const F_SHADED: u8 = 1 << 3;
/// Same pixel as the previous leaf of the stream (no x, y).
const F_SAME_PIXEL: u8 = 1 << 4;
/// Starts where the pixel's previous leaf ended (no z2a, or no z2 for a hit).
const F_CONTINUES: u8 = 1 << 5;
/// A segment with the previous segment's media (no list).
const F_SAME_MEDIA: u8 = 1 << 6;
const F_ALL: u8 = 0b0111_1100;

/// A leaf: its flags (returned, for the tag byte) and its fields after `prev`: x − x' and
/// y − y' (signed, from the previous leaf) unless the pixel repeats; a segment's z2a unless
/// it continues its pixel, z2b − z2a (signed), its media (count and object ids) unless they
/// repeat; a hit's object and its z2 unless it continues its pixel.
pub fn put_leaf(out: &mut Vec<u8>, prev: &mut Prev, l: &Leaf) -> u8 {
    let (x, y) = l.xy();
    let pixel = l.pixel();
    let mut flags = 0;
    if prev.xy == (x, y) {
        flags |= F_SAME_PIXEL;
    } else {
        put_signed(out, i128::from(x) - i128::from(prev.xy.0));
        put_signed(out, i128::from(y) - i128::from(prev.xy.1));
        prev.xy = (x, y);
    }
    let (start, end) = match l {
        Leaf::Segment { z2a, z2b, .. } => (*z2a, *z2b),
        Leaf::Hit { z2, .. } => (*z2, *z2),
    };
    if let Leaf::Hit { id, .. } = l {
        put_varint(out, *id as u128);
    }
    let e = prev.end_of(pixel);
    if start == *e {
        flags |= F_CONTINUES;
    } else {
        put_varint(out, u128::from(start));
    }
    *e = end;
    if let Leaf::Segment { media, .. } = l {
        put_signed(out, i128::from(end) - i128::from(start));
        if *media == prev.media {
            flags |= F_SAME_MEDIA;
        } else {
            put_varint(out, media.len() as u128);
            for m in media.iter() {
                put_varint(out, m as u128);
            }
            prev.media = *media;
        }
    }
    flags
}

/// Decodes a leaf with tag `flags` after `prev`, for an image `width` pixels wide (the
/// pixel index is y·width + x).
pub fn get_leaf(
    r: &mut Reader<'_>,
    prev: &mut Prev,
    flags: u8,
    hit: bool,
    width: u32,
) -> Result<Leaf, TraceError> {
    if flags & F_SAME_PIXEL == 0 {
        let (dx, dy) = (r.signed()?, r.signed()?);
        let x = u32::try_from(i128::from(prev.xy.0) + dx).map_err(|_| r.bad("x off the image"))?;
        let y = u32::try_from(i128::from(prev.xy.1) + dy).map_err(|_| r.bad("y off the image"))?;
        prev.xy = (x, y);
    }
    let (x, y) = prev.xy;
    let pixel = y as usize * width as usize + x as usize;
    if x >= width || pixel >= prev.end.len() {
        return Err(r.bad(format!("pixel ({x}, {y}) off the image")));
    }
    let id = if hit { r.small("object")? } else { 0 };
    let start: u64 = if flags & F_CONTINUES != 0 {
        *prev.end_of(pixel)
    } else {
        r.small("depth")?
    };
    if hit {
        *prev.end_of(pixel) = start;
        return Ok(Leaf::Hit {
            pixel,
            x,
            y,
            id,
            z2: start,
        });
    }
    let d = r.signed()?;
    let z2b = u64::try_from(i128::from(start) + d).map_err(|_| r.bad("segment end below 0"))?;
    *prev.end_of(pixel) = z2b;
    if flags & F_SAME_MEDIA == 0 {
        let n: usize = r.small("media count")?;
        if n > 1 << 16 {
            return Err(r.bad(format!("{n} media in one segment")));
        }
        // Written in ascending order, each at most once (a node's object mask).
        let mut media = Media::default();
        let mut last = None;
        for _ in 0..n {
            let m: usize = r.small("medium")?;
            if m >= 64 {
                return Err(r.bad(format!("medium {m} beyond the 64 objects of a scene")));
            }
            if last.is_some_and(|l| m <= l) {
                return Err(r.bad(format!(
                    "media not in ascending order ({m} after {})",
                    last.unwrap_or(0)
                )));
            }
            last = Some(m);
            media.insert(m);
        }
        prev.media = media;
    }
    Ok(Leaf::Segment {
        pixel,
        x,
        y,
        z2a: start,
        z2b,
        media: prev.media,
    })
}

/// Message kinds on the leaf links (the low two bits of the tag byte).
const K_SEGMENT: u8 = 0;
const K_HIT: u8 = 1;
const K_TILE_START: u8 = 2;
const K_END_OF_FRAME: u8 = 3;

/// Whether `put_msg` can write `m` (the items of the leaf links).
pub fn encodable(m: &Msg) -> bool {
    matches!(m, Msg::Work(_) | Msg::TileStart { .. } | Msg::EndOfFrame)
}

/// A message: its tag byte (kind and flags), then its fields. Only the leaf links' messages
/// (see [`encodable`]); returns false, writing nothing, for any other.
pub fn put_msg(out: &mut Vec<u8>, prev: &mut Prev, m: &Msg) -> bool {
    match m {
        Msg::Work(w) => {
            let at = out.len();
            out.push(0);
            let kind = match w.leaf {
                Leaf::Segment { .. } => K_SEGMENT,
                Leaf::Hit { .. } => K_HIT,
            };
            let mut tag = kind | put_leaf(out, prev, &w.leaf);
            if let Some(md) = &w.medium() {
                tag |= F_MEDIUM;
                put_medium(out, md);
            }
            if w.shaded() {
                tag |= F_SHADED;
                put_colour(out, &w.colour());
            }
            out[at] = tag;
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

pub fn get_msg(r: &mut Reader<'_>, prev: &mut Prev, width: u32) -> Result<Msg, TraceError> {
    let tag = r.u8()?;
    match tag & 3 {
        K_SEGMENT | K_HIT => {
            let leaf = get_leaf(r, prev, tag, tag & 3 == K_HIT, width)?;
            let medium = if tag & F_MEDIUM != 0 {
                Some(get_medium(r)?)
            } else {
                None
            };
            let colour = if tag & F_SHADED != 0 {
                Some(get_colour(r)?)
            } else {
                None
            };
            if tag & !(F_ALL | 3) != 0 {
                return Err(r.bad(format!("unknown item flags {tag:#x}")));
            }
            Work::from_parts(leaf, medium, colour)
                .map(Msg::Work)
                .ok_or_else(|| r.bad("an item word has more than 64 bits"))
        }
        K_TILE_START if tag == K_TILE_START => Ok(Msg::TileStart {
            tile: r.small("tile")?,
        }),
        K_END_OF_FRAME if tag == K_END_OF_FRAME => Ok(Msg::EndOfFrame),
        _ => Err(r.bad(format!("unknown item tag {tag:#x}"))),
    }
}

/// Writes items in cycle order, each after the previous one of its stream.
#[derive(Debug, Clone)]
pub struct Encoder {
    streams: u32,
    last: u64,
    prev: Vec<Prev>,
    pub body: Vec<u8>,
    pub items: u64,
}

impl Encoder {
    /// An encoder of `streams` streams of an image of `pixels` pixels.
    pub fn new(streams: u32, pixels: usize) -> Self {
        Encoder {
            streams: streams.max(1),
            last: 0,
            prev: vec![Prev::new(pixels); streams.max(1) as usize],
            body: Vec::new(),
            items: 0,
        }
    }

    /// An item: one number (cycle − the previous item's cycle) × streams + stream, then the
    /// message. Returns false, writing nothing, for a message [`put_msg`] cannot write.
    pub fn item(&mut self, cycle: u64, stream: u32, m: &Msg) -> bool {
        if !encodable(m) || stream >= self.streams || cycle < self.last {
            return false;
        }
        let head = u128::from(cycle - self.last) * u128::from(self.streams) + u128::from(stream);
        put_varint(&mut self.body, head);
        put_msg(&mut self.body, &mut self.prev[stream as usize], m);
        self.last = cycle;
        self.items += 1;
        true
    }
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
    if h.streams == 0 || h.streams > 1 << 16 {
        return Err(TraceError::Corrupted(format!("{} streams", h.streams)));
    }
    let n = u128::from(h.streams);
    let mut streams: Vec<Vec<Item>> = (0..h.streams).map(|_| Vec::new()).collect();
    let pixels = h.width as usize * h.height as usize;
    if pixels > 1 << 28 {
        return Err(TraceError::Corrupted(format!(
            "a {}x{} image",
            h.width, h.height
        )));
    }
    let mut prev = vec![Prev::new(pixels); h.streams as usize];
    let mut r = Reader::new(body, "item");
    let mut last = 0u64;
    for k in 0..h.items {
        let named = |e: TraceError| match e {
            TraceError::Corrupted(m) => TraceError::Corrupted(format!("item {k}: {m}")),
            e => e,
        };
        let head = r.varint().map_err(named)?;
        let stream = (head % n) as usize;
        let cycle = u64::try_from(head / n)
            .ok()
            .and_then(|d| last.checked_add(d))
            .ok_or_else(|| named(r.bad("cycle beyond 2^64")))?;
        let msg = get_msg(&mut r, &mut prev[stream], h.width).map_err(named)?;
        last = cycle;
        streams[stream].push(Item {
            cycle,
            stream: stream as u32,
            msg,
        });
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
            media: Media::of(&[0, 2]),
        };
        let hit = Leaf::Hit {
            pixel: 5,
            x: 5,
            y: 0,
            id: 1,
            z2: 77,
        };
        let mut shaded = Work::new(hit.clone());
        shaded.set_colour([1, -2, i64::MAX.into()]);
        let mut textured = Work::new(seg.clone());
        textured.set_medium(Some(Medium {
            len: -5,
            sigma2: 1 << 40,
            colour: [1, i64::MIN.into(), -7],
        }));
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
                cycle: 5,
                stream: 0,
                msg: Msg::Work(Work::new(Leaf::Segment {
                    pixel: 11,
                    x: 3,
                    y: 1,
                    z2a: 4000,
                    z2b: 4100,
                    media: Media::of(&[0, 2]),
                })),
            },
            Item {
                cycle: 6,
                stream: 0,
                msg: Msg::Work(Work::new(Leaf::Hit {
                    pixel: 11,
                    x: 3,
                    y: 1,
                    id: 1,
                    z2: 4100,
                })),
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
        let mut e = Encoder::new(2, 32);
        for it in items() {
            assert!(e.item(it.cycle, it.stream, &it.msg));
        }
        let h = Header {
            items: e.items,
            ..header()
        };
        write(&h, &e.body)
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
        let mut e = Encoder::new(1, 1);
        assert!(!e.item(1, 0, &Msg::Done { x: 0, y: 0 }));
        assert!(e.body.is_empty());
    }

    #[test]
    fn a_run_of_one_pixel_costs_a_few_bytes_per_leaf() {
        let mut e = Encoder::new(1, 80);
        for k in 0..100u64 {
            let leaf = Leaf::Segment {
                pixel: 70,
                x: 6,
                y: 1,
                z2a: 1000 + 2 * k,
                z2b: 1002 + 2 * k,
                media: Media::of(&[3]),
            };
            assert!(e.item(50 + 3 * k, 0, &Msg::Work(Work::new(leaf))));
        }
        assert!(e.body.len() < 3 * 100 + 10, "{} bytes", e.body.len());
    }

    /// A segment's media are an object mask: listed ascending, below 64; a trace listing
    /// them otherwise is refused, naming why.
    #[test]
    fn media_out_of_order_or_beyond_the_mask_are_refused() {
        let seg = |ids: &[u128]| {
            let mut b = vec![K_SEGMENT];
            put_signed(&mut b, 1); // x
            put_signed(&mut b, 0); // y
            put_varint(&mut b, 4); // z2a
            put_signed(&mut b, 2); // z2b − z2a
            put_varint(&mut b, ids.len() as u128);
            for &m in ids {
                put_varint(&mut b, m);
            }
            b
        };
        let get = |b: &[u8]| get_msg(&mut Reader::new(b, "t"), &mut Prev::new(32), 8);
        let Ok(Msg::Work(w)) = get(&seg(&[0, 2, 63])) else {
            panic!("an ascending list decodes");
        };
        let Leaf::Segment { media, .. } = w.leaf else {
            panic!("a segment");
        };
        assert_eq!(media.iter().collect::<Vec<_>>(), [0, 2, 63]);
        for (ids, why) in [
            (&[2, 0][..], "ascending"),
            (&[1, 1][..], "ascending"),
            (&[64][..], "beyond the 64 objects"),
        ] {
            match get(&seg(ids)) {
                Err(TraceError::Corrupted(m)) => assert!(m.contains(why), "{ids:?}: {m}"),
                other => panic!("{ids:?}: {other:?}"),
            }
        }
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
        v2[8] = 3;
        assert_eq!(read_header(&v2).unwrap_err(), TraceError::Version(3));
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
