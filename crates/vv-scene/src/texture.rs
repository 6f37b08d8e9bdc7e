//! 3D textures with their own transform, layered or spherical parameterisation, and a MIP
//! pyramid built at load (box filter over 2×2×2 texels; an axis of one texel stops halving).
//!
//! The pyramid is what makes a textured cloud cheap (paper §2, §4): a long uniform segment
//! samples once, at the level whose texel matches the segment's extent, and gets the
//! prefiltered average over that length.

use crate::def::{Filter, Parameterization};
use glam::{DMat4, DVec3};

/// One MIP level: `dims` texels, x fastest, linear RGB.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    pub dims: [usize; 3],
    pub texels: Vec<[f32; 3]>,
}

impl Level {
    #[inline]
    pub fn texel(&self, x: usize, y: usize, z: usize) -> [f32; 3] {
        self.texels[(z * self.dims[1] + y) * self.dims[0] + x]
    }

    fn halved(&self) -> Level {
        let nd = self.dims.map(|n| (n / 2).max(1));
        let mut texels = Vec::with_capacity(nd[0] * nd[1] * nd[2]);
        for z in 0..nd[2] {
            for y in 0..nd[1] {
                for x in 0..nd[0] {
                    let mut acc = [0.0f64; 3];
                    let mut n = 0.0;
                    for dz in 0..(if self.dims[2] > 1 { 2 } else { 1 }) {
                        for dy in 0..(if self.dims[1] > 1 { 2 } else { 1 }) {
                            for dx in 0..(if self.dims[0] > 1 { 2 } else { 1 }) {
                                let t = self.texel(
                                    (x * 2 + dx).min(self.dims[0] - 1),
                                    (y * 2 + dy).min(self.dims[1] - 1),
                                    (z * 2 + dz).min(self.dims[2] - 1),
                                );
                                for c in 0..3 {
                                    acc[c] += t[c] as f64;
                                }
                                n += 1.0;
                            }
                        }
                    }
                    texels.push(acc.map(|a| (a / n) as f32));
                }
            }
        }
        Level { dims: nd, texels }
    }
}

/// A texture ready for sampling.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    pub name: String,
    /// World → texture space.
    pub world_to_tex: DMat4,
    pub parameterization: Parameterization,
    pub filter: Filter,
    /// Level 0 first.
    pub levels: Vec<Level>,
    /// World size of one level-0 texel (geometric mean over the three axes).
    pub texel_world: f64,
}

impl Texture {
    /// Builds the MIP pyramid from level 0.
    pub fn new(
        name: String,
        tex_to_world: DMat4,
        parameterization: Parameterization,
        filter: Filter,
        base: Level,
    ) -> Texture {
        let mut levels = vec![base];
        while levels.last().unwrap().dims.iter().any(|&n| n > 1) {
            let next = levels.last().unwrap().halved();
            levels.push(next);
        }
        Texture::with_levels(name, tex_to_world, parameterization, filter, levels)
    }

    /// A texture that is never sampled (no object uses it, or the scene is only checked):
    /// its pyramid's sizes, so that texture memory is laid out as if it were built, and no
    /// texel (`levels[k].texels` is empty). Sampling it would panic; nothing does.
    pub fn unbuilt(
        name: String,
        tex_to_world: DMat4,
        parameterization: Parameterization,
        filter: Filter,
        dims: [usize; 3],
    ) -> Texture {
        let mut levels = vec![Level {
            dims,
            texels: Vec::new(),
        }];
        while levels.last().unwrap().dims.iter().any(|&n| n > 1) {
            let d = levels.last().unwrap().dims.map(|n| (n / 2).max(1));
            levels.push(Level {
                dims: d,
                texels: Vec::new(),
            });
        }
        Texture::with_levels(name, tex_to_world, parameterization, filter, levels)
    }

    /// Whether the texels are there (see [`Texture::unbuilt`]).
    pub fn is_built(&self) -> bool {
        !self.levels[0].texels.is_empty()
    }

    /// Bytes of a pyramid built from a level 0 of `dims` texels (12 bytes a texel).
    pub fn pyramid_bytes(dims: [usize; 3]) -> u64 {
        let mut d = dims;
        let mut n = 0u64;
        loop {
            n += (d[0] * d[1] * d[2]) as u64;
            if d.iter().all(|&k| k <= 1) {
                break;
            }
            d = d.map(|k| (k / 2).max(1));
        }
        n * std::mem::size_of::<[f32; 3]>() as u64
    }

    fn with_levels(
        name: String,
        tex_to_world: DMat4,
        parameterization: Parameterization,
        filter: Filter,
        levels: Vec<Level>,
    ) -> Texture {
        // The texture cube [−1, 1]³ spans 2·|column| world units along each axis.
        let d = levels[0].dims;
        let span = |axis: DVec3, n: usize| 2.0 * axis.length() / n as f64;
        let texel_world = (span(tex_to_world.x_axis.truncate(), d[0])
            * span(tex_to_world.y_axis.truncate(), d[1])
            * span(tex_to_world.z_axis.truncate(), d[2]))
        .cbrt();
        Texture {
            name,
            world_to_tex: tex_to_world.inverse(),
            parameterization,
            filter,
            levels,
            texel_world,
        }
    }

    pub fn max_level(&self) -> usize {
        self.levels.len() - 1
    }

    /// Texture coordinates (u, v, w), each wrapped into [0, 1), of a world point.
    pub fn coords(&self, x: DVec3) -> [f64; 3] {
        let t = self.world_to_tex.transform_point3(x);
        let raw = match self.parameterization {
            Parameterization::Layered => [(t.x + 1.0) / 2.0, (t.y + 1.0) / 2.0, (t.z + 1.0) / 2.0],
            Parameterization::Spherical => {
                let r = t.length();
                if r == 0.0 {
                    [0.0, 0.0, 0.0]
                } else {
                    let u = t.z.atan2(t.x) / std::f64::consts::TAU + 0.5;
                    let v = (t.y / r).clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
                    [u, v, r]
                }
            }
        };
        raw.map(|c| c - c.floor())
    }

    /// The level of detail for a footprint of `extent` world units: log2(extent / texel) + bias,
    /// clamped to the pyramid.
    pub fn lod(&self, extent: f64, bias: f64) -> f64 {
        let l = (extent / self.texel_world).max(1e-30).log2() + bias;
        l.clamp(0.0, self.max_level() as f64)
    }

    /// Filtered colour at a world point and level of detail.
    pub fn sample(&self, x: DVec3, lod: f64) -> [f64; 3] {
        let uvw = self.coords(x);
        // A NaN level (e.g. from a NaN LOD bias) would blend NaN into the colour: read level 0.
        let lod = if lod.is_nan() {
            0.0
        } else {
            lod.clamp(0.0, self.max_level() as f64)
        };
        match self.filter {
            Filter::Nearest => self.nearest(lod.round() as usize, uvw),
            Filter::Bilinear => self.bilinear(lod.round() as usize, uvw),
            Filter::Trilinear => {
                let l0 = lod.floor() as usize;
                let l1 = (l0 + 1).min(self.max_level());
                let t = lod - l0 as f64;
                let a = self.bilinear(l0, uvw);
                if t == 0.0 || l1 == l0 {
                    return a;
                }
                let b = self.bilinear(l1, uvw);
                [0, 1, 2].map(|c| a[c] + (b[c] - a[c]) * t)
            }
        }
    }

    fn nearest(&self, level: usize, uvw: [f64; 3]) -> [f64; 3] {
        let l = &self.levels[level];
        let i = |c: f64, n: usize| ((c * n as f64) as usize).min(n - 1);
        l.texel(
            i(uvw[0], l.dims[0]),
            i(uvw[1], l.dims[1]),
            i(uvw[2], l.dims[2]),
        )
        .map(|v| v as f64)
    }

    /// Four texels of the nearest layer of one level, wrapping at the edges.
    fn bilinear(&self, level: usize, uvw: [f64; 3]) -> [f64; 3] {
        let l = &self.levels[level];
        let [nx, ny, nz] = l.dims;
        let fx = uvw[0] * nx as f64 - 0.5;
        let fy = uvw[1] * ny as f64 - 0.5;
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let wrap = |v: f64, n: usize| (v as i64).rem_euclid(n as i64) as usize;
        let (xa, xb) = (wrap(x0, nx), wrap(x0 + 1.0, nx));
        let (ya, yb) = (wrap(y0, ny), wrap(y0 + 1.0, ny));
        let z = ((uvw[2] * nz as f64) as usize).min(nz - 1);
        let (a, b, c, d) = (
            l.texel(xa, ya, z),
            l.texel(xb, ya, z),
            l.texel(xa, yb, z),
            l.texel(xb, yb, z),
        );
        [0, 1, 2].map(|k| {
            let top = a[k] as f64 + (b[k] as f64 - a[k] as f64) * tx;
            let bot = c[k] as f64 + (d[k] as f64 - c[k] as f64) * tx;
            top + (bot - top) * ty
        })
    }
}

/// splitmix64: a small, well-mixed, portable hash for seeded noise.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn lattice(seed: u64, octave: u32, x: u64, y: u64, z: u64) -> f64 {
    let h = mix(seed ^ mix((octave as u64) << 48 ^ x << 32 ^ y << 16 ^ z));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Tileable fractal value noise in [0, 1]: `octaves` octaves starting at `cells` lattice cells
/// across each axis, each octave twice the cells and half the amplitude.
///
/// Everything that depends on one axis alone (an octave's lattice cell and smoothed fraction of
/// each texel coordinate) is computed once per axis, and an octave's lattice values once per
/// lattice point when the lattice has no more points than the level has texels; each texel's
/// arithmetic is the same expressions in the same order as [`noise_texel`], so the texels are
/// the same bits (a test compares them).
pub fn noise_level(seed: u64, size: [usize; 3], octaves: u32, cells: u32) -> Level {
    let n = size[0] * size[1] * size[2];
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    struct Octave {
        c: u64,
        /// Per axis, per coordinate: (lattice cell, smoothed fraction).
        axes: [Vec<(u64, f64)>; 3],
        /// Lattice values, x fastest (empty: computed per corner).
        table: Vec<f64>,
    }
    let oct: Vec<Octave> = (0..octaves)
        .map(|o| {
            let c = (cells as u64) << o;
            let axes: [Vec<(u64, f64)>; 3] = std::array::from_fn(|a| {
                (0..size[a])
                    .map(|i| {
                        let v = (i as f64 + 0.5) / size[a] as f64 * c as f64;
                        (v.floor() as u64, smooth(v - v.floor()))
                    })
                    .collect()
            });
            let small = c
                .checked_mul(c)
                .and_then(|c2| c2.checked_mul(c))
                .is_some_and(|c3| c3 <= n as u64);
            let table = if small {
                let mut t = Vec::with_capacity((c * c * c) as usize);
                for z in 0..c {
                    for y in 0..c {
                        for x in 0..c {
                            t.push(lattice(seed, o, x, y, z));
                        }
                    }
                }
                t
            } else {
                Vec::new()
            };
            Octave { c, axes, table }
        })
        .collect();
    let mut texels = Vec::with_capacity(n);
    for z in 0..size[2] {
        for y in 0..size[1] {
            for x in 0..size[0] {
                let mut v = 0.0;
                let mut amp = 1.0;
                let mut total = 0.0;
                for (o, oc) in oct.iter().enumerate() {
                    let c = oc.c;
                    let xyz = [x, y, z];
                    let i0: [u64; 3] = std::array::from_fn(|a| oc.axes[a][xyz[a]].0);
                    let t: [f64; 3] = std::array::from_fn(|a| oc.axes[a][xyz[a]].1);
                    let mut acc = 0.0;
                    for corner in 0..8u64 {
                        let mut w = 1.0;
                        let mut idx = [0u64; 3];
                        for a in 0..3 {
                            let bit = (corner >> a) & 1;
                            idx[a] = (i0[a] + bit) % c;
                            w *= if bit == 1 { t[a] } else { 1.0 - t[a] };
                        }
                        let l = if oc.table.is_empty() {
                            lattice(seed, o as u32, idx[0], idx[1], idx[2])
                        } else {
                            oc.table[((idx[2] * c + idx[1]) * c + idx[0]) as usize]
                        };
                        acc += w * l;
                    }
                    v += amp * acc;
                    total += amp;
                    amp *= 0.5;
                }
                let n = (v / total) as f32;
                texels.push([n, n, n]);
            }
        }
    }
    Level { dims: size, texels }
}

/// One texel of [`noise_level`], computed from scratch (the reference its tables must match).
#[cfg(test)]
fn noise_texel(seed: u64, size: [usize; 3], octaves: u32, cells: u32, xyz: [usize; 3]) -> f32 {
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let mut v = 0.0;
    let mut amp = 1.0;
    let mut total = 0.0;
    for o in 0..octaves {
        let c = (cells as u64) << o;
        let p: [f64; 3] =
            std::array::from_fn(|a| (xyz[a] as f64 + 0.5) / size[a] as f64 * c as f64);
        let i0 = p.map(|v| v.floor() as u64);
        let t = p.map(|v| smooth(v - v.floor()));
        let mut acc = 0.0;
        for corner in 0..8u64 {
            let mut w = 1.0;
            let mut idx = [0u64; 3];
            for a in 0..3 {
                let bit = (corner >> a) & 1;
                idx[a] = (i0[a] + bit) % c;
                w *= if bit == 1 { t[a] } else { 1.0 - t[a] };
            }
            acc += w * lattice(seed, o, idx[0], idx[1], idx[2]);
        }
        v += amp * acc;
        total += amp;
        amp *= 0.5;
    }
    (v / total) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tex(filter: Filter) -> Texture {
        let base = noise_level(7, [16, 16, 4], 2, 2);
        Texture::new(
            "t".into(),
            DMat4::from_scale(DVec3::splat(2.0)),
            Parameterization::Layered,
            filter,
            base,
        )
    }

    #[test]
    fn pyramid_averages_and_ends_at_one_texel() {
        let t = tex(Filter::Trilinear);
        assert_eq!(t.levels.len(), 5);
        assert_eq!(t.levels[4].dims, [1, 1, 1]);
        assert_eq!(t.levels[2].dims, [4, 4, 1]);
        let mean0: f64 = t.levels[0].texels.iter().map(|v| v[0] as f64).sum::<f64>() / 1024.0;
        let top = t.levels[4].texels[0][0] as f64;
        assert!((mean0 - top).abs() < 1e-5, "{mean0} vs {top}");
        // Texel size: cube of side 4 over 16, 16, 4 texels.
        assert!((t.texel_world - (0.25f64 * 0.25 * 1.0).cbrt()).abs() < 1e-12);
    }

    #[test]
    fn noise_is_deterministic_bounded_and_seeded() {
        let a = noise_level(1, [8, 8, 2], 3, 2);
        let b = noise_level(1, [8, 8, 2], 3, 2);
        let c = noise_level(2, [8, 8, 2], 3, 2);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.texels.iter().all(|t| (0.0..=1.0).contains(&t[0])));
    }

    /// The tabulated noise is bit for bit the per-texel computation, with the lattice tables
    /// (few cells) and without them (more lattice points than texels).
    #[test]
    fn tabulated_noise_matches_the_direct_computation() {
        for (size, octaves, cells) in [([64, 64, 16], 3, 4), ([8, 6, 2], 3, 8), ([5, 3, 1], 2, 1)] {
            let l = noise_level(4, size, octaves, cells);
            let mut k = 0;
            for z in 0..size[2] {
                for y in 0..size[1] {
                    for x in 0..size[0] {
                        let want = noise_texel(4, size, octaves, cells, [x, y, z]);
                        assert_eq!(
                            l.texels[k][0].to_bits(),
                            want.to_bits(),
                            "{size:?} {x} {y} {z}"
                        );
                        k += 1;
                    }
                }
            }
        }
    }

    #[test]
    fn filters_agree_at_texel_centres_and_wrap() {
        let n = tex(Filter::Nearest);
        let b = tex(Filter::Bilinear);
        // Texel (3, 5, 1) centre in texture space, then world (scale 2).
        let u = (3.5 / 16.0) * 2.0 - 1.0;
        let v = (5.5 / 16.0) * 2.0 - 1.0;
        let w = (1.5 / 4.0) * 2.0 - 1.0;
        let x = DVec3::new(u, v, w) * 2.0;
        let want = n.levels[0].texel(3, 5, 1)[0] as f64;
        assert!((n.sample(x, 0.0)[0] - want).abs() < 1e-6);
        assert!((b.sample(x, 0.0)[0] - want).abs() < 1e-6);
        // One full texture period away gives the same value.
        assert!((b.sample(x + DVec3::new(4.0, 0.0, 0.0), 0.0)[0] - want).abs() < 1e-6);
        // The coarsest level is constant.
        let top = n.levels.last().unwrap().texels[0][0] as f64;
        assert!((n.sample(x, 10.0)[0] - top).abs() < 1e-6);
    }

    #[test]
    fn lod_follows_extent() {
        let t = tex(Filter::Trilinear);
        let s = t.texel_world;
        assert!((t.lod(4.0 * s, 0.0) - 2.0).abs() < 1e-12);
        assert_eq!(t.lod(0.01 * s, 0.0), 0.0);
        assert_eq!(t.lod(1e9, 0.0), t.max_level() as f64);
        assert!((t.lod(2.0 * s, 0.5) - 1.5).abs() < 1e-12);
    }
}
