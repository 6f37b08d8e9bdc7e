//! Which pipeline works on which part of the screen: the tile-to-pipeline mapping
//! (`cycle.mapping`). Static mappings give each tile (tx, ty) to one pipeline for the whole
//! frame; the dynamic one hands tiles out at run time (the setup unit keeps the queue), and a
//! pipeline then owns exactly the tile it is working on. Every pixel is produced by exactly
//! one pipeline whatever the mapping, which keeps the image bit exact.

pub use vv_pipeline::timing::Mapping;

/// One pipeline's share of the screen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Share<'m> {
    pub index: u32,
    pub count: u32,
    pub tile: u32,
    pub mapping: Mapping,
    /// Dynamic mapping: the tile being worked on (None before the first, after the last).
    pub current: Option<u32>,
    /// A sampled run ([`crate::run_tiles`]): per tile in raster order, whether it is
    /// simulated; squares above tile size are owned as without a sample (the top of the
    /// tree is walked as in the full frame), the nodes of the other tiles are never made and
    /// those tiles are not resolved (background). None: every tile.
    pub sample: Option<&'m [bool]>,
}

/// Spreads the bits of a 16-bit value over the even bit positions.
fn spread(v: u32) -> u32 {
    let mut x = v & 0xffff;
    x = (x | (x << 8)) & 0x00ff_00ff;
    x = (x | (x << 4)) & 0x0f0f_0f0f;
    x = (x | (x << 2)) & 0x3333_3333;
    (x | (x << 1)) & 0x5555_5555
}

/// The pipeline of tile (tx, ty) under a static mapping.
pub fn pipeline_of(mapping: Mapping, tx: u32, ty: u32, count: u32) -> u32 {
    match mapping {
        Mapping::Diagonal | Mapping::Dynamic => (tx + ty) % count,
        Mapping::Morton => (spread(tx) | (spread(ty) << 1)) % count,
        // A fixed integer hash (no state, the same everywhere).
        Mapping::Hashed => {
            let h = tx.wrapping_mul(0x9e37_79b1) ^ ty.wrapping_mul(0x85eb_ca77);
            let h = (h ^ (h >> 15)).wrapping_mul(0x2c1b_3c6d);
            (h ^ (h >> 12)) % count
        }
    }
}

/// Index of tile (tx, ty) in raster order.
pub fn tile_index(tx: u32, ty: u32, w: u32, tile: u32) -> u32 {
    ty * w.div_ceil(tile) + tx
}

/// Whether square (x0, y0, size), clipped to the image, holds a tile of this share.
pub fn owns(share: Share<'_>, x0: u32, y0: u32, size: u32, w: u32, h: u32) -> bool {
    let Share {
        index,
        count,
        tile,
        mapping,
        current,
        sample,
    } = share;
    // One pipeline, every tile: it owns everything (tested first: this runs per child made).
    if count == 1 && sample.is_none() && mapping != Mapping::Dynamic {
        return true;
    }
    let tiles_x = w.div_ceil(tile);
    // A sampled run walks the nodes above tile size as the full frame does (their cost is
    // then in the run with no tile, not extrapolated); below, only the sampled tiles.
    let sampled =
        |tx: u32, ty: u32| size > tile || sample.is_none_or(|m| m[(ty * tiles_x + tx) as usize]);
    let t0x = x0 / tile;
    let t0y = y0 / tile;
    let t1x = (x0 + size).min(w).div_ceil(tile).max(t0x + 1);
    let t1y = (y0 + size).min(h).div_ceil(tile).max(t0y + 1);
    if mapping == Mapping::Dynamic {
        let Some(t) = current else {
            return false;
        };
        let (tx, ty) = (t % tiles_x, t / tiles_x);
        return (t0x..t1x).contains(&tx) && (t0y..t1y).contains(&ty) && sampled(tx, ty);
    }
    if count == 1 && sample.is_none() {
        return true;
    }
    for ty in t0y..t1y {
        for tx in t0x..t1x {
            if pipeline_of(mapping, tx, ty, count) == index && sampled(tx, ty) {
                return true;
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn static_mappings_give_every_tile_to_one_pipeline_and_spread_them() {
        for mapping in [Mapping::Diagonal, Mapping::Morton, Mapping::Hashed] {
            for count in [1, 2, 3, 4, 8, 16] {
                let mut per = vec![0u32; count as usize];
                for ty in 0..16 {
                    for tx in 0..16 {
                        let p = pipeline_of(mapping, tx, ty, count);
                        assert!(p < count);
                        per[p as usize] += 1;
                        let share = |index| Share {
                            index,
                            count,
                            tile: 16,
                            mapping,
                            current: None,
                            sample: None,
                        };
                        let owners = (0..count)
                            .filter(|&i| owns(share(i), tx * 16, ty * 16, 16, 256, 256))
                            .count();
                        assert_eq!(owners, 1, "{mapping:?} {count}: tile ({tx}, {ty})");
                    }
                }
                // No pipeline gets more than twice its fair share of the 256 tiles.
                let fair = 256 / count;
                assert!(
                    per.iter().all(|&n| n <= 2 * fair + 1),
                    "{mapping:?} {count}: {per:?}"
                );
            }
        }
        assert_eq!(pipeline_of(Mapping::Morton, 1, 0, 4), 1);
        assert_eq!(pipeline_of(Mapping::Morton, 0, 1, 4), 2);
        assert_eq!(pipeline_of(Mapping::Morton, 1, 1, 4), 3);
    }

    #[test]
    fn a_dynamic_share_owns_exactly_its_current_tile() {
        let s = Share {
            index: 0,
            count: 4,
            tile: 16,
            mapping: Mapping::Dynamic,
            current: Some(tile_index(2, 1, 256, 16)),
            sample: None,
        };
        assert!(owns(s, 0, 0, 256, 256, 256));
        assert!(owns(s, 32, 16, 16, 256, 256));
        assert!(owns(s, 40, 20, 1, 256, 256));
        assert!(!owns(s, 48, 16, 16, 256, 256));
        assert!(!owns(Share { current: None, ..s }, 0, 0, 256, 256, 256));
    }

    #[test]
    fn a_sampled_share_owns_only_its_sampled_tiles() {
        // 4×4 tiles of 16 pixels; tiles 1 and 6 sampled.
        let mut mask = [false; 16];
        mask[1] = true;
        mask[6] = true;
        let s = Share {
            index: 0,
            count: 1,
            tile: 16,
            mapping: Mapping::Diagonal,
            current: None,
            sample: Some(&mask),
        };
        assert!(owns(s, 0, 0, 64, 64, 64));
        assert!(owns(s, 16, 0, 16, 64, 64));
        assert!(owns(s, 40, 20, 1, 64, 64), "a pixel of tile 6");
        assert!(!owns(s, 0, 0, 16, 64, 64), "tile 0 is not sampled");
        assert!(!owns(s, 33, 33, 1, 64, 64));
        assert!(
            owns(s, 32, 32, 32, 64, 64),
            "above tile size the tree is walked as without a sample"
        );
        let two = |index| Share {
            count: 2,
            index,
            ..s
        };
        // Tile 1 is (1, 0): pipeline 1 of 2 under the diagonal mapping, tile 0 pipeline 0.
        assert!(!owns(two(0), 16, 0, 16, 64, 64));
        assert!(owns(two(1), 16, 0, 16, 64, 64));
        assert!(!owns(two(1), 0, 0, 16, 64, 64));
    }
}
