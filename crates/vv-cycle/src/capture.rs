//! `--capture LINK`: an engine observer that records every item pushed on one link of every
//! pipeline, with the cycle the link accepted it, into a `.vvt` body ([`crate::vvt`]). It
//! only reads what the engine shows it, so a captured run has the cycles, statistics and
//! image of an uncaptured one (`tests/replay.rs`).

use crate::msg::Msg;
use crate::vvt;
use vv_sim::{FifoId, Interest, Observer, Topology};

/// The links a trace can be captured on and replayed from: the leaf path, whose items are
/// self-contained (a leaf, and what the units before the link added to it).
pub const LINKS: [&str; 3] = [
    "subdivision->texture",
    "texture->shader",
    "shader->accumulator",
];

/// Records the items of one link per pipeline.
pub struct Capture {
    /// The link's name without the pipeline prefix.
    link: String,
    /// Per engine link: its stream number if it is captured.
    stream_of: Vec<Option<u32>>,
    streams: u32,
    enc: vvt::Encoder,
    pixels: usize,
    /// The first item that could not be encoded (a bug: the leaf links carry only
    /// encodable messages).
    pub unencodable: Option<String>,
    /// Cycles of the run, once it ended.
    pub cycles: Option<u64>,
}

impl Capture {
    /// A capture of `link` (`subdivision->texture`, without the `pN.` prefix); an error names
    /// the links that can be captured.
    /// A capture of `link` for a frame of `pixels` pixels.
    pub fn new(link: &str, pixels: usize) -> Result<Capture, String> {
        if !LINKS.contains(&link) {
            return Err(format!(
                "--capture `{link}`: traces can be captured on {} (the leaf links, named by \
                 their two units without the pipeline prefix)",
                LINKS.map(|l| format!("`{l}`")).join(", ")
            ));
        }
        Ok(Capture {
            link: link.to_string(),
            stream_of: Vec::new(),
            streams: 0,
            enc: vvt::Encoder::new(1, pixels),
            pixels,
            unencodable: None,
            cycles: None,
        })
    }

    /// Items recorded so far.
    pub fn items(&self) -> u64 {
        self.enc.items
    }

    /// Links captured (one per pipeline).
    pub fn streams(&self) -> u32 {
        self.streams
    }

    /// The finished file, with `header`'s link, stream and item counts set from the capture.
    pub fn file(&self, header: vvt::Header) -> Vec<u8> {
        let h = vvt::Header {
            link: self.link.clone(),
            streams: self.streams,
            items: self.enc.items,
            captured_cycles: self.cycles.unwrap_or(0),
            ..header
        };
        vvt::write(&h, &self.enc.body)
    }
}

/// `pN.NAME` without its pipeline prefix.
pub fn unprefixed(name: &str) -> &str {
    match name.split_once('.') {
        Some((p, rest))
            if p.len() > 1 && p.starts_with('p') && p[1..].bytes().all(|b| b.is_ascii_digit()) =>
        {
            rest
        }
        _ => name,
    }
}

impl Observer<Msg> for Capture {
    fn interest(&self) -> Interest {
        Interest {
            links: true,
            ..Interest::NONE
        }
    }

    fn start(&mut self, t: &Topology) {
        // Streams in link order: p0's link first (links are created pipeline by pipeline).
        self.streams = 0;
        self.stream_of = t
            .links
            .iter()
            .map(|l| {
                (unprefixed(&l.name) == self.link).then(|| {
                    self.streams += 1;
                    self.streams - 1
                })
            })
            .collect();
        self.enc = vvt::Encoder::new(self.streams, self.pixels);
    }

    #[inline]
    fn push(&mut self, now: u64, link: FifoId, item: &Msg, _words: u32) {
        let Some(&Some(stream)) = self.stream_of.get(link.index()) else {
            return;
        };
        if !self.enc.item(now, stream, item) && self.unencodable.is_none() {
            self.unencodable = Some(format!("{item:?}"));
        }
    }

    fn end(&mut self, cycles: u64) {
        self.cycles = Some(cycles);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_come_off_pipeline_names_only() {
        assert_eq!(
            unprefixed("p0.subdivision->texture"),
            "subdivision->texture"
        );
        assert_eq!(unprefixed("p12.texture->shader"), "texture->shader");
        assert_eq!(unprefixed("memory"), "memory");
        assert_eq!(unprefixed("px.a"), "px.a");
    }

    #[test]
    fn only_leaf_links_can_be_captured() {
        assert!(Capture::new("subdivision->texture", 4).is_ok());
        let e = Capture::new("subdivision->evaluator", 4).err().unwrap();
        assert!(e.contains("`texture->shader`"), "{e}");
    }
}
