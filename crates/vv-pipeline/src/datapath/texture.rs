//! The texture / MIP unit: texture coordinates and level of detail in their formats, texel
//! fetch from the MIP pyramid with texels quantised to the texel format, and the bilinear /
//! trilinear filter with quantised weights.
//!
//! Address generation (world → texture space, the spherical parameterisation's atan2/acos
//! and the log2 of the LOD) is computed in f64 and quantised at the unit's output: those are
//! per-segment set-up computations whose precision shows up only through the coordinate and
//! LOD words, which is what this models. The filter itself runs in fixed point.

use super::{counted, quant, Units};
use glam::DVec3;
use vv_fixed::{arith, EventSink};
use vv_scene::def::Filter;
use vv_scene::{Material, Scene, Texture};

/// Texture coordinates (u, v, w) ∈ [0, 1) of a world point, in the texcoord format (wrapped).
pub fn coords<S: EventSink>(tex: &Texture, x: DVec3, u: &Units, sink: &mut S) -> [i128; 3] {
    let f = u.texcoord.fmt;
    let modulo = 1i128 << f.frac_bits.max(0);
    tex.coords(x)
        .map(|c| quant(&u.texcoord, c, sink).rem_euclid(modulo))
}

/// Level of detail for a footprint of `extent` world units (plus bias), in the lod format.
pub fn lod<S: EventSink>(tex: &Texture, extent: f64, bias: f64, u: &Units, sink: &mut S) -> i128 {
    quant(&u.lod, tex.lod(extent, bias), sink)
}

fn texel<S: EventSink>(
    tex: &Texture,
    level: usize,
    x: usize,
    y: usize,
    z: usize,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    tex.levels[level]
        .texel(x, y, z)
        .map(|v| quant(&u.texel, v as f64, sink))
}

/// a·(1 − t) + b·t in the texel format, t a weight word.
fn lerp<S: EventSink>(a: [i128; 3], b: [i128; 3], t: i128, u: &Units, sink: &mut S) -> [i128; 3] {
    let tf = u.texel.fmt;
    let wf = u.weight.fmt;
    let one = 1i128 << wf.frac_bits.max(0);
    let s = counted(&u.weight, arith::sub(one, &wf, t, &wf, &wf), sink);
    let mut out = [0; 3];
    for k in 0..3 {
        let pa = counted(&u.texel, arith::mul(a[k], &tf, s, &wf, &tf), sink);
        let pb = counted(&u.texel, arith::mul(b[k], &tf, t, &wf, &tf), sink);
        out[k] = counted(&u.texel, arith::add(pa, &tf, pb, &tf, &tf), sink);
    }
    out
}

fn nearest<S: EventSink>(
    tex: &Texture,
    level: usize,
    uvw: [i128; 3],
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    let l = &tex.levels[level];
    let fb = u.texcoord.fmt.frac_bits.max(0) as u32;
    let i = |c: i128, n: usize| (((c * n as i128) >> fb) as usize).min(n - 1);
    texel(
        tex,
        level,
        i(uvw[0], l.dims[0]),
        i(uvw[1], l.dims[1]),
        i(uvw[2], l.dims[2]),
        u,
        sink,
    )
}

fn bilinear<S: EventSink>(
    tex: &Texture,
    level: usize,
    uvw: [i128; 3],
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    let l = &tex.levels[level];
    let [nx, ny, nz] = l.dims;
    let fb = u.texcoord.fmt.frac_bits.max(0) as u32;
    // c·n − ½ in texcoord fraction bits, split into integer cell and fraction.
    let split = |c: i128, n: usize, sink: &mut S| {
        let v = c * n as i128 - (1i128 << fb) / 2;
        let cell = v >> fb;
        let frac = v - (cell << fb);
        let w = counted(
            &u.weight,
            arith::requantise(
                frac,
                &vv_fixed::QFormat::signed(64, fb as i8),
                &u.weight.fmt,
            ),
            sink,
        );
        (cell, w)
    };
    let (x0, tx) = split(uvw[0], nx, sink);
    let (y0, ty) = split(uvw[1], ny, sink);
    let wrap = |v: i128, n: usize| v.rem_euclid(n as i128) as usize;
    let (xa, xb) = (wrap(x0, nx), wrap(x0 + 1, nx));
    let (ya, yb) = (wrap(y0, ny), wrap(y0 + 1, ny));
    let z = (((uvw[2] * nz as i128) >> fb) as usize).min(nz - 1);
    let a = texel(tex, level, xa, ya, z, u, sink);
    let b = texel(tex, level, xb, ya, z, u, sink);
    let c = texel(tex, level, xa, yb, z, u, sink);
    let d = texel(tex, level, xb, yb, z, u, sink);
    let top = lerp(a, b, tx, u, sink);
    let bot = lerp(c, d, tx, u, sink);
    lerp(top, bot, ty, u, sink)
}

/// Filtered texel (texel format) at coordinates `uvw` (texcoord words) and level of detail
/// `lod_raw` (lod word), with the texture's filter.
pub fn sample<S: EventSink>(
    tex: &Texture,
    uvw: [i128; 3],
    lod_raw: i128,
    u: &Units,
    sink: &mut S,
) -> [i128; 3] {
    let lf = u.lod.fmt;
    let fb = lf.frac_bits.max(0) as u32;
    let max = tex.max_level();
    let int = ((lod_raw >> fb) as usize).min(max);
    let frac = lod_raw & ((1i128 << fb) - 1);
    match tex.filter {
        Filter::Nearest | Filter::Bilinear => {
            // Round to the nearest level.
            let lvl = if fb > 0 && frac >= 1i128 << (fb - 1) {
                (int + 1).min(max)
            } else {
                int
            };
            if tex.filter == Filter::Nearest {
                nearest(tex, lvl, uvw, u, sink)
            } else {
                bilinear(tex, lvl, uvw, u, sink)
            }
        }
        Filter::Trilinear => {
            let l1 = (int + 1).min(max);
            let a = bilinear(tex, int, uvw, u, sink);
            if frac == 0 || l1 == int {
                return a;
            }
            let b = bilinear(tex, l1, uvw, u, sink);
            let t = counted(&u.weight, arith::requantise(frac, &lf, &u.weight.fmt), sink);
            lerp(a, b, t, u, sink)
        }
    }
}

/// Extinction σ per world unit and colour of a translucent material's medium at `x` for a
/// footprint of `extent` world units: density·opac(texel) and colour∘texel, from the filtered
/// texel word (σ and colour leave this unit as f64 of quantised inputs; the accumulator
/// quantises them into its formats).
pub fn medium<S: EventSink>(
    scene: &Scene,
    material: &Material,
    x: DVec3,
    extent: f64,
    bias: f64,
    u: &Units,
    sink: &mut S,
) -> (f64, DVec3) {
    let texel = match *material {
        Material::Translucent {
            texture: Some(t), ..
        } => {
            let tex = &scene.textures[t];
            let uvw = coords(tex, x, u, sink);
            let l = lod(tex, extent, bias, u, sink);
            Some(sample(tex, uvw, l, u, sink).map(|r| u.texel.fmt.to_f64(r)))
        }
        _ => None,
    };
    material.medium_of_texel(texel)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::ArchConfig;
    use vv_fixed::DatapathRegistry;

    fn scene() -> Scene {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/scenes/figure4.ron"
        );
        let src = std::fs::read_to_string(path).unwrap();
        Scene::parse(&src, "figure4", std::path::Path::new(""), Some((16, 16))).unwrap()
    }

    /// The fixed-point filter agrees with the scene's f64 sampler to within the quantisation
    /// of texels, coordinates and weights, and a narrower arch is further off.
    #[test]
    fn fixed_sampler_matches_float_sampler() {
        let s = scene();
        let tex = &s.textures[0];
        let mut worst = [0.0f64; 2];
        for (k, arch) in [ArchConfig::baseline(), ArchConfig::narrow()]
            .iter()
            .enumerate()
        {
            let mut reg = DatapathRegistry::new();
            let u = Units::new(&arch.datapath, &mut reg).unwrap();
            for i in 0..200 {
                let t = i as f64 / 200.0;
                let x = DVec3::new(
                    -2.0 + 4.0 * t,
                    -1.0 + 2.0 * (t * 7.3).fract(),
                    -1.0 + 2.0 * (t * 3.1).fract(),
                );
                for extent in [0.01, 0.1, 0.5] {
                    let want = tex.sample(x, tex.lod(extent, 0.0));
                    let got = sample(
                        tex,
                        coords(tex, x, &u, &mut reg),
                        lod(tex, extent, 0.0, &u, &mut reg),
                        &u,
                        &mut reg,
                    );
                    for c in 0..3 {
                        worst[k] = worst[k].max((u.texel.fmt.to_f64(got[c]) - want[c]).abs());
                    }
                }
            }
            let ov: u64 = reg.iter().map(|(_, _, c)| c.overflows).sum();
            assert_eq!(ov, 0);
        }
        assert!(worst[0] < 0.02, "baseline texture error {}", worst[0]);
        assert!(
            worst[1] > worst[0],
            "narrow {} vs baseline {}",
            worst[1],
            worst[0]
        );
    }
}
