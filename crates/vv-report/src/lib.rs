//! Image metrics for the error ladder (ground truth ↔ float ↔ fixed point), on 8-bit RGB.

use serde::{Deserialize, Serialize};

/// How far image B is from image A, both 8-bit RGB of the same size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImageError {
    /// Peak signal-to-noise ratio in dB over all channels (peak 255); infinite when equal.
    pub psnr_db: f64,
    /// Largest absolute difference of one channel, 8-bit levels.
    pub max_abs: u8,
    /// Mean absolute difference per channel, 8-bit levels.
    pub mean_abs: f64,
    /// Mean structural similarity of the luma, 8×8 windows (1 = identical).
    pub ssim: f64,
    /// Share of pixels with some channel off by more than 1 level.
    pub frac_over_1: f64,
    /// Share of pixels with some channel off by more than 4 levels.
    pub frac_over_4: f64,
}

/// Compares two images given as row-major RGB bytes of `width`×`height`.
pub fn compare(a: &[u8], b: &[u8], width: usize, height: usize) -> ImageError {
    assert_eq!(a.len(), width * height * 3);
    assert_eq!(b.len(), a.len());
    let mut se = 0.0f64;
    let mut sa = 0.0f64;
    let mut max_abs = 0u8;
    let (mut over1, mut over4) = (0usize, 0usize);
    for (pa, pb) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
        let mut worst = 0u8;
        for k in 0..3 {
            let d = pa[k].abs_diff(pb[k]);
            worst = worst.max(d);
            se += (d as f64) * (d as f64);
            sa += d as f64;
        }
        max_abs = max_abs.max(worst);
        over1 += (worst > 1) as usize;
        over4 += (worst > 4) as usize;
    }
    let n = a.len().max(1) as f64;
    let mse = se / n;
    let pixels = (width * height).max(1) as f64;
    ImageError {
        psnr_db: if mse == 0.0 {
            f64::INFINITY
        } else {
            10.0 * (255.0f64 * 255.0 / mse).log10()
        },
        max_abs,
        mean_abs: sa / n,
        ssim: ssim(a, b, width, height),
        frac_over_1: over1 as f64 / pixels,
        frac_over_4: over4 as f64 / pixels,
    }
}

fn luma(p: &[u8]) -> Vec<f64> {
    p.chunks_exact(3)
        .map(|c| 0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64)
        .collect()
}

/// Mean SSIM over non-overlapping 8×8 windows of luma (Wang et al. 2004 constants).
pub fn ssim(a: &[u8], b: &[u8], width: usize, height: usize) -> f64 {
    let (la, lb) = (luma(a), luma(b));
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let win = 8usize;
    let mut total = 0.0;
    let mut count = 0usize;
    let mut y = 0;
    while y < height {
        let mut x = 0;
        while x < width {
            let (x1, y1) = ((x + win).min(width), (y + win).min(height));
            let m = ((x1 - x) * (y1 - y)) as f64;
            let (mut ma, mut mb) = (0.0, 0.0);
            for yy in y..y1 {
                for xx in x..x1 {
                    ma += la[yy * width + xx];
                    mb += lb[yy * width + xx];
                }
            }
            ma /= m;
            mb /= m;
            let (mut va, mut vb, mut cov) = (0.0, 0.0, 0.0);
            for yy in y..y1 {
                for xx in x..x1 {
                    let (da, db) = (la[yy * width + xx] - ma, lb[yy * width + xx] - mb);
                    va += da * da;
                    vb += db * db;
                    cov += da * db;
                }
            }
            va /= m;
            vb /= m;
            cov /= m;
            total += ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            count += 1;
            x += win;
        }
        y += win;
    }
    if count == 0 {
        1.0
    } else {
        total / count as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn identical_images() {
        let a = vec![10u8, 200, 30, 40, 50, 60];
        let e = compare(&a, &a, 2, 1);
        assert!(e.psnr_db.is_infinite());
        assert_eq!(e.max_abs, 0);
        assert_eq!(e.ssim, 1.0);
    }

    #[test]
    fn known_psnr() {
        // Every channel off by 1: MSE 1, PSNR = 20 log10 255 = 48.13 dB.
        let a = vec![100u8; 12];
        let b = vec![101u8; 12];
        let e = compare(&a, &b, 2, 2);
        assert!((e.psnr_db - 48.1308).abs() < 1e-3, "{}", e.psnr_db);
        assert_eq!(e.max_abs, 1);
        assert_eq!(e.mean_abs, 1.0);
        assert_eq!(e.frac_over_1, 0.0);
        let mut c = b.clone();
        c[0] = 110;
        let e = compare(&a, &c, 2, 2);
        assert_eq!(e.frac_over_4, 0.25);
        assert_eq!(e.max_abs, 10);
    }

    proptest! {
        #[test]
        fn metrics_are_symmetric_and_bounded(a in prop::collection::vec(any::<u8>(), 48),
                                             b in prop::collection::vec(any::<u8>(), 48)) {
            let e1 = compare(&a, &b, 4, 4);
            let e2 = compare(&b, &a, 4, 4);
            prop_assert_eq!(e1.psnr_db, e2.psnr_db);
            prop_assert!(e1.ssim <= 1.0 + 1e-12 && e1.ssim >= -1.0 - 1e-12);
            prop_assert!(e1.mean_abs <= e1.max_abs as f64);
        }
    }
}
