//! The texel cache of a texture unit: set-associative, LRU, line-granular.
//!
//! It models timing only: which reads miss and must wait for texture memory. The texel values
//! always come from the MIP pyramid through the texture datapath, so the cache can never
//! change a pixel.

use serde::{Deserialize, Serialize};
pub use vv_pipeline::timing::CacheConfig;

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TexelCache {
    sets: u64,
    ways: usize,
    line_shift: u32,
    /// Tag per way (`u64::MAX` = empty), set-major.
    tags: Vec<u64>,
    /// Last-use stamp per way, for LRU.
    stamps: Vec<u64>,
    clock: u64,
}

impl TexelCache {
    pub fn new(cfg: &CacheConfig) -> TexelCache {
        let n = cfg.lines as usize;
        TexelCache {
            sets: (cfg.lines / cfg.ways) as u64,
            ways: cfg.ways as usize,
            line_shift: cfg.line_texels.trailing_zeros(),
            tags: vec![u64::MAX; n],
            stamps: vec![0; n],
            clock: 0,
        }
    }

    /// The line holding texel address `addr`.
    pub fn line_of(&self, addr: u64) -> u64 {
        addr >> self.line_shift
    }

    /// Looks a line up; on a miss the LRU way of its set is given to it (allocate on miss).
    /// Returns whether it hit.
    pub fn access(&mut self, line: u64) -> bool {
        self.clock += 1;
        let set = (line % self.sets) as usize;
        let ways = &mut self.tags[set * self.ways..(set + 1) * self.ways];
        let stamps = &mut self.stamps[set * self.ways..(set + 1) * self.ways];
        if let Some(w) = ways.iter().position(|&t| t == line) {
            stamps[w] = self.clock;
            return true;
        }
        let victim = (0..self.ways).min_by_key(|&w| stamps[w]).unwrap_or(0);
        ways[victim] = line;
        stamps[victim] = self.clock;
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lru_evicts_least_recently_used() {
        // One set of two ways.
        let mut c = TexelCache::new(&CacheConfig {
            lines: 2,
            line_texels: 4,
            ways: 2,
        });
        assert!(!c.access(1));
        assert!(!c.access(2));
        assert!(c.access(1)); // 1 is now most recent
        assert!(!c.access(3)); // evicts 2
        assert!(c.access(1));
        assert!(!c.access(2));
        assert_eq!(c.line_of(13), 3);
    }

    #[test]
    fn direct_mapped_conflicts() {
        let mut c = TexelCache::new(&CacheConfig {
            lines: 4,
            line_texels: 1,
            ways: 1,
        });
        assert!(!c.access(0));
        assert!(!c.access(4)); // same set as 0
        assert!(!c.access(0));
        assert!(!c.access(1));
        assert!(c.access(1));
    }
}
