//! `vvsim compare`: PSNR, max/mean error and SSIM of two PNG images, and an error heatmap.

use crate::io::{guard_output, read_png, write_heatmap};
use crate::{fail, Fail};
use std::path::Path;

/// `vvsim compare`: prints the error of `b` against `a` (text or JSON), optionally writes the
/// heatmap.
pub(crate) fn compare(a: &Path, b: &Path, json: bool, heatmap: Option<&Path>) -> Result<(), Fail> {
    let (ia, ib) = (read_png(a)?, read_png(b)?);
    if ia.dimensions() != ib.dimensions() {
        return Err(fail(format!(
            "{} is {}×{} but {} is {}×{}",
            a.display(),
            ia.width(),
            ia.height(),
            b.display(),
            ib.width(),
            ib.height()
        )));
    }
    let e = vv_report::compare(
        ia.as_raw(),
        ib.as_raw(),
        ia.width() as usize,
        ia.height() as usize,
    );
    if let Some(hm) = heatmap {
        if hm.extension().and_then(|e| e.to_str()) != Some("png") {
            return Err(fail(format!(
                "--heatmap {}: must end in .png",
                hm.display()
            )));
        }
        guard_output(hm, &[a, b])?;
        write_heatmap(hm, ia.as_raw(), ib.as_raw(), ia.width(), ia.height())?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        println!(
            "psnr {:.2} dB  max {}  mean {:.3}  ssim {:.4}  >1: {:.2}%  >4: {:.2}%",
            e.psnr_db,
            e.max_abs,
            e.mean_abs,
            e.ssim,
            e.frac_over_1 * 100.0,
            e.frac_over_4 * 100.0
        );
    }
    Ok(())
}
