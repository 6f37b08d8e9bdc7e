//! Plots of a sweep, each as SVG and PNG: one objective against another with the Pareto front
//! drawn and every point labelled with its index, and (one-axis sweeps) a metric against the
//! axis. Text is drawn with DejaVu Sans embedded in the program (the `dejavu` crate), so no
//! system font is needed. Both files are written atomically.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

const SIZE: (u32, u32) = (720, 540);
/// The family name the embedded DejaVu Sans is registered under (no system font is used).
pub const FONT: &str = "sans-serif";

/// Registers the embedded font with plotters, once per process (the run's plots use it too).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            FONT,
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// A point to plot: x, y and its label.
#[derive(Debug, Clone)]
pub struct Pt {
    pub x: f64,
    pub y: f64,
    pub label: String,
}

/// What to draw.
pub struct Plot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub points: &'a [Pt],
    /// Indices into `points` of the Pareto front (drawn red and joined), or empty.
    pub front: &'a [usize],
    /// Join all points in x order (a metric against an axis).
    pub line: bool,
}

fn range(v: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = if hi > lo {
        (hi - lo) * 0.08
    } else {
        lo.abs().max(1.0) * 0.1
    };
    (lo - pad)..(hi + pad)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    p: &Plot<'_>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let pts: Vec<&Pt> = p
        .points
        .iter()
        .filter(|q| q.x.is_finite() && q.y.is_finite())
        .collect();
    let xr = range(pts.iter().map(|q| q.x));
    let yr = range(pts.iter().map(|q| q.y));
    let mut chart = ChartBuilder::on(&root)
        .caption(p.title, (FONT, 18))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d(xr, yr)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label)
        .y_desc(p.y_label)
        .label_style((FONT, 12))
        .draw()?;
    let by_x = |mut v: Vec<(f64, f64)>| {
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        v
    };
    if p.line {
        let v = by_x(pts.iter().map(|q| (q.x, q.y)).collect());
        chart.draw_series(LineSeries::new(v, BLUE.stroke_width(2)))?;
    }
    chart.draw_series(
        pts.iter()
            .map(|q| Circle::new((q.x, q.y), 3, BLUE.filled())),
    )?;
    let front: Vec<&Pt> = p
        .front
        .iter()
        .filter_map(|&i| p.points.get(i))
        .filter(|q| q.x.is_finite() && q.y.is_finite())
        .collect();
    if !front.is_empty() {
        let v = by_x(front.iter().map(|q| (q.x, q.y)).collect());
        chart
            .draw_series(LineSeries::new(v, RED.stroke_width(2)))?
            .label("Pareto front")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
        chart.draw_series(
            front
                .iter()
                .map(|q| Circle::new((q.x, q.y), 5, RED.filled())),
        )?;
        chart
            .configure_series_labels()
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    chart.draw_series(pts.iter().map(|q| {
        EmptyElement::at((q.x, q.y))
            + Text::new(
                q.label.clone(),
                (5, -14),
                (FONT, 11).into_font().color(&BLACK),
            )
    }))?;
    root.present()?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png`.
pub fn write(stem: &Path, p: &Plot<'_>) -> Result<(), String> {
    register_font();
    let err = |e: String| format!("{}: {e}", stem.display());
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(root, p).map_err(|e| err(e.to_string()))?;
    }
    let svg_path = stem.with_extension("svg");
    atomic(&svg_path, |t| {
        std::fs::write(t, &svg).map_err(|e| e.to_string())
    })?;
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        draw(root, p).map_err(|e| err(e.to_string()))?;
    }
    let img = image::RgbImage::from_raw(SIZE.0, SIZE.1, buf).ok_or("plot buffer size")?;
    let png_path = stem.with_extension("png");
    atomic(&png_path, |t| {
        img.save_with_format(t, image::ImageFormat::Png)
            .map_err(|e| e.to_string())
    })
}

fn atomic(path: &Path, w: impl FnOnce(&Path) -> Result<(), String>) -> Result<(), String> {
    let tmp = vv_scene::frame::tmp_path(path);
    w(&tmp).map_err(|e| format!("{}: {e}", path.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_are_written_with_text() {
        let d = std::env::temp_dir().join(format!("vv-sweep-plot-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let pts: Vec<Pt> = (0..5)
            .map(|i| Pt {
                x: i as f64,
                y: (i * i) as f64,
                label: i.to_string(),
            })
            .chain([Pt {
                x: 2.0,
                y: f64::INFINITY,
                label: "inf".into(),
            }])
            .collect();
        let plot = Plot {
            title: "cycles vs psnr",
            x_label: "cycles",
            y_label: "psnr_db",
            points: &pts,
            front: &[0, 2, 5],
            line: false,
        };
        write(&d.join("a"), &plot).unwrap();
        let svg = std::fs::read_to_string(d.join("a.svg")).unwrap();
        assert!(svg.contains("<svg") && svg.contains("Pareto front") && svg.contains("\n3\n"));
        let png = image::open(d.join("a.png")).unwrap().to_rgb8();
        assert_eq!(png.dimensions(), SIZE);
        // Some pixels are red (the front) and some dark (text and axes).
        assert!(png
            .pixels()
            .any(|p| p.0[0] > 200 && p.0[1] < 60 && p.0[2] < 60));
        assert!(png.pixels().any(|p| p.0.iter().all(|&c| c < 60)));
        let _ = std::fs::remove_dir_all(&d);
    }
}
