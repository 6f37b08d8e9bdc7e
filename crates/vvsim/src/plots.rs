//! The maps and plots of `vvsim run` (docs/REPORTS.md): per-pixel maps with a colour bar
//! (`completion.png`, `cost.png`, `error.png`) and the run's plots (`utilization.svg`,
//! `occupancy.svg`, `throughput.svg`). Drawn with plotters; text uses DejaVu Sans embedded in
//! the program (registered by `vv_sweep::plot::register_font` from the `dejavu` crate, through plotters' `ab_glyph` feature), so no system font
//! or font library is needed. Every file is written atomically, once per run.

use crate::io::{ramp, save_png, write_atomic};
use crate::trace_args::RunViews;
use crate::{fail, Fail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

// The embedded font, shared with the sweep plots.
use vv_sweep::plot::{register_font, FONT};

/// A colour ramp: t ∈ [0, 1] to RGB.
pub(crate) type Ramp = fn(f64) -> [u8; 3];

/// Viridis (dark blue → green → yellow), interpolated between 9 of its colours: the ramp of
/// the completion map, where order matters more than magnitude.
pub(crate) fn viridis(t: f64) -> [u8; 3] {
    const C: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * 8.0;
    let i = (x.floor() as usize).min(7);
    let f = x - i as f64;
    let mut out = [0u8; 3];
    for k in 0..3 {
        out[k] = (C[i][k] + (C[i + 1][k] - C[i][k]) * f).round() as u8;
    }
    out
}

/// A per-pixel map with a colour bar.
pub(crate) struct Map<'a> {
    pub(crate) title: &'a str,
    /// What the colour means, with its unit (written above the bar).
    pub(crate) unit: &'a str,
    pub(crate) width: u32,
    pub(crate) height: u32,
    /// Per pixel, row-major; NaN: no value (drawn in `none`'s colour).
    pub(crate) values: &'a [f64],
    /// The values at the bottom and the top of the bar.
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) ramp: Ramp,
    /// Values at `hi` and above share the top colour (the label says `≥`).
    pub(crate) saturates: bool,
    /// The colour of pixels without a value, and what it means.
    pub(crate) none: Option<([u8; 3], &'a str)>,
}

/// The layout of a map image, in pixels.
struct Layout {
    scale: u32,
    map: (u32, u32),
    origin: (u32, u32),
    bar_x: u32,
    size: (u32, u32),
}

const BAR_W: u32 = 18;
const TOP: u32 = 52;

fn layout(w: u32, h: u32) -> Layout {
    // Small frames are enlarged (nearest neighbour) so the map is at least ~320 pixels.
    let scale = (320 / w.max(h).max(1)).clamp(1, 8);
    let map = (w * scale, h * scale);
    let bar_x = 12 + map.0 + 20;
    let width = (bar_x + BAR_W + 8 + 110).max(480);
    let height = TOP + map.1.max(180) + 34;
    Layout {
        scale,
        map,
        origin: (12, TOP),
        bar_x,
        size: (width, height),
    }
}

/// A number for a label: integers grouped by thousands with thin spaces, else 3 digits.
pub(crate) fn num(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        let s = format!("{}", v.abs() as u64);
        let mut g = String::new();
        for (i, c) in s.chars().enumerate() {
            if i > 0 && (s.len() - i) % 3 == 0 {
                g.push('\u{2009}');
            }
            g.push(c);
        }
        if v < 0.0 {
            g.insert(0, '-');
        }
        g
    } else {
        format!("{v:.3}")
    }
}

/// The RGB pixels of a map image (the map and the bar; text is drawn over it).
fn map_pixels(m: &Map<'_>, l: &Layout) -> Vec<u8> {
    let (cw, ch) = l.size;
    let mut buf = vec![255u8; (cw * ch * 3) as usize];
    let mut put = |x: u32, y: u32, c: [u8; 3]| {
        let i = ((y * cw + x) * 3) as usize;
        buf[i..i + 3].copy_from_slice(&c);
    };
    let span = (m.hi - m.lo).max(f64::MIN_POSITIVE);
    let none = m.none.map_or([128, 128, 128], |n| n.0);
    for y in 0..m.height {
        for x in 0..m.width {
            let v = m.values[(y * m.width + x) as usize];
            let c = if v.is_nan() {
                none
            } else {
                (m.ramp)((v - m.lo) / span)
            };
            for dy in 0..l.scale {
                for dx in 0..l.scale {
                    put(
                        l.origin.0 + x * l.scale + dx,
                        l.origin.1 + y * l.scale + dy,
                        c,
                    );
                }
            }
        }
    }
    let bar_h = l.map.1.max(180);
    for y in 0..bar_h {
        let t = 1.0 - y as f64 / (bar_h - 1).max(1) as f64;
        let c = (m.ramp)(t);
        for x in 0..BAR_W {
            put(l.bar_x + x, TOP + y, c);
        }
    }
    buf
}

fn map_text<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    m: &Map<'_>,
    l: &Layout,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let at = |x: u32, y: u32| (x as i32, y as i32);
    root.draw(&Text::new(m.title, at(12, 8), (FONT, 17).into_font()))?;
    root.draw(&Text::new(
        m.unit,
        at(12, 30),
        (FONT, 13).into_font().color(&RGBColor(60, 60, 60)),
    ))?;
    let bar_h = l.map.1.max(180);
    root.draw(&Rectangle::new(
        [at(l.bar_x - 1, TOP - 1), at(l.bar_x + BAR_W, TOP + bar_h)],
        BLACK.stroke_width(1),
    ))?;
    let ticks = 5;
    for i in 0..ticks {
        let f = i as f64 / (ticks - 1) as f64;
        let v = m.lo + (m.hi - m.lo) * f;
        let y = TOP + ((1.0 - f) * (bar_h - 1) as f64).round() as u32;
        root.draw(&PathElement::new(
            vec![at(l.bar_x + BAR_W, y), at(l.bar_x + BAR_W + 5, y)],
            BLACK,
        ))?;
        let v = if (m.hi - m.lo) >= 10.0 { v.round() } else { v };
        let mut s = num(v);
        if m.saturates && i == ticks - 1 {
            s = format!("≥ {s}");
        }
        root.draw(&Text::new(
            s,
            at(l.bar_x + BAR_W + 8, y.saturating_sub(6)),
            (FONT, 12).into_font(),
        ))?;
    }
    if let Some((c, what)) = m.none {
        let y = TOP + bar_h.max(l.map.1) + 10;
        root.draw(&Rectangle::new(
            [at(12, y), at(26, y + 14)],
            RGBColor(c[0], c[1], c[2]).filled(),
        ))?;
        root.draw(&Text::new(what, at(32, y), (FONT, 12).into_font()))?;
    }
    root.present()
}

/// Writes a map as a PNG: the map (enlarged for small frames), its colour bar with labels,
/// the title and the unit.
pub(crate) fn write_map(path: &Path, m: &Map<'_>) -> Result<(), Fail> {
    register_font();
    if m.values.len() != (m.width * m.height) as usize {
        return Err(fail(format!("{}: map size mismatch", path.display())));
    }
    let l = layout(m.width, m.height);
    let mut buf = map_pixels(m, &l);
    {
        let root = BitMapBackend::with_buffer(&mut buf, l.size).into_drawing_area();
        map_text(&root, m, &l).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    }
    let img = image::RgbImage::from_raw(l.size.0, l.size.1, buf)
        .ok_or_else(|| fail("map buffer size".into()))?;
    save_png(&img, path)
}

/// `cost.png`: node visits at pixel level per pixel, black → red → yellow → white at the
/// frame's maximum.
pub(crate) fn write_cost(path: &Path, cost: &[u32], w: u32, h: u32) -> Result<(), Fail> {
    let max = cost.iter().copied().max().unwrap_or(0).max(1) as f64;
    let values: Vec<f64> = cost.iter().map(|&c| c as f64).collect();
    write_map(
        path,
        &Map {
            title: "Cost per pixel (cycle model)",
            unit: "node visits at pixel level (visits per pixel)",
            width: w,
            height: h,
            values: &values,
            lo: 0.0,
            hi: max,
            ramp,
            saturates: false,
            none: None,
        },
    )
}

/// `error.png`: per pixel the largest channel difference of the fixed-point image against
/// the float golden model, in 8-bit levels, black (0) → red → yellow → white (16 or more).
pub(crate) fn write_error(path: &Path, a: &[u8], b: &[u8], w: u32, h: u32) -> Result<(), Fail> {
    let values: Vec<f64> = a
        .chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| (0..3).map(|k| p[k].abs_diff(q[k])).max().unwrap_or(0) as f64)
        .collect();
    write_map(
        path,
        &Map {
            title: "Error: fixed point vs float golden model",
            unit: "largest channel difference (8-bit levels)",
            width: w,
            height: h,
            values: &values,
            lo: 0.0,
            hi: 16.0,
            ramp,
            saturates: true,
            none: None,
        },
    )
}

/// `completion.png`: the cycle each pixel's final value was written (0 = never: grey).
pub(crate) fn write_completion(
    path: &Path,
    completion: &[u64],
    w: u32,
    h: u32,
) -> Result<(), Fail> {
    let values: Vec<f64> = completion
        .iter()
        .map(|&c| if c == 0 { f64::NAN } else { c as f64 })
        .collect();
    let lo = completion.iter().copied().filter(|&c| c > 0).min();
    let hi = completion.iter().copied().max().unwrap_or(0);
    let lo = lo.unwrap_or(0) as f64;
    write_map(
        path,
        &Map {
            title: "Completion: cycle of each pixel's last write (cycle model)",
            unit: "cycle its final value left the accumulator (cycles)",
            width: w,
            height: h,
            values: &values,
            lo,
            hi: (hi as f64).max(lo + 1.0),
            ramp: viridis,
            saturates: false,
            none: Some(([128, 128, 128], "no segment or hit reached the pixel")),
        },
    )
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Renders an SVG with `draw` and writes it atomically.
fn write_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(
        &DrawingArea<SVGBackend<'_>, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<std::io::Error>>,
) -> Result<(), Fail> {
    register_font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present())
            .map_err(|e| fail(format!("{}: {e}", path.display())))?;
    }
    write_atomic(path, &svg)
}

/// One unit's cycles by category (busy, stalled, starved, idle).
pub(crate) struct UnitCycles {
    pub(crate) name: String,
    pub(crate) cycles: [u64; 4],
}

/// The colours and names of the four occupancy categories.
const CATEGORIES: [(&str, [u8; 3]); 4] = [
    ("busy", [44, 160, 44]),
    ("stalled (output full)", [214, 39, 40]),
    ("starved (input empty)", [255, 160, 30]),
    ("idle", [190, 190, 190]),
];

/// `utilization.svg`: per unit a bar of 100 % of the cycles, split busy / stalled /
/// starved / idle.
pub(crate) fn write_utilization(path: &Path, units: &[UnitCycles]) -> Result<(), Fail> {
    let n = units.len().max(1) as u32;
    let size = (820, 110 + 24 * n);
    write_svg(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Unit occupancy: share of the frame's cycles", (FONT, 17))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(170)
            .build_cartesian_2d(0f64..100f64, (0u32..n).into_segmented())?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .x_desc("% of cycles")
            .y_labels(n as usize)
            .y_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => units
                    .get(*i as usize)
                    .map_or(String::new(), |u| u.name.clone()),
                SegmentValue::Last => String::new(),
            })
            .label_style((FONT, 12))
            .draw()?;
        for (k, (label, c)) in CATEGORIES.iter().enumerate() {
            let bars = units.iter().enumerate().filter_map(|(i, u)| {
                let total = u.cycles.iter().sum::<u64>().max(1) as f64;
                let x0: f64 = u.cycles[..k].iter().sum::<u64>() as f64 / total * 100.0;
                let x1 = x0 + u.cycles[k] as f64 / total * 100.0;
                (x1 > x0).then(|| {
                    let i = i as u32;
                    Rectangle::new(
                        [
                            (x0, SegmentValue::Exact(i)),
                            (x1, SegmentValue::Exact(i + 1)),
                        ],
                        rgb(*c).filled(),
                    )
                })
            });
            let color = rgb(*c);
            chart
                .draw_series(bars)?
                .label(*label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled())
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    })
}

/// One line of the occupancy plot: a name and its points (cycle, % of capacity).
pub(crate) struct Line {
    pub(crate) name: String,
    pub(crate) points: Vec<(f64, f64)>,
}

/// `occupancy.svg`: every link's occupancy over the frame, as % of its capacity, from the
/// engine's samples.
pub(crate) fn write_occupancy(
    path: &Path,
    lines: &[Line],
    cycles: u64,
    every: u64,
) -> Result<(), Fail> {
    let legend_rows = lines.len() as u32;
    let size = (900, 420 + 16 * legend_rows);
    write_svg(path, size, |root| {
        let (plot, legend) = root.split_vertically(420);
        let mut chart = ChartBuilder::on(&plot)
            .caption(
                format!(
                    "Link occupancy over the frame (sampled every {} cycles)",
                    num(every as f64)
                ),
                (FONT, 17),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..cycles.max(1) as f64, 0f64..100f64)?;
        chart
            .configure_mesh()
            .x_desc("cycle")
            .y_desc("% of capacity")
            .x_label_formatter(&|v| num(v.round()))
            .label_style((FONT, 12))
            .draw()?;
        for (i, l) in lines.iter().enumerate() {
            let c = Palette99::pick(i).to_rgba();
            chart.draw_series(LineSeries::new(l.points.iter().copied(), c.stroke_width(1)))?;
        }
        for (i, l) in lines.iter().enumerate() {
            let c = Palette99::pick(i).to_rgba();
            let y = 4 + 16 * i as i32;
            legend.draw(&Rectangle::new([(70, y + 3), (90, y + 6)], c.filled()))?;
            legend.draw(&Text::new(l.name.clone(), (96, y), (FONT, 12).into_font()))?;
        }
        Ok(())
    })
}

/// `throughput.svg`: pixels whose final value was written in each interval of `bin` cycles.
pub(crate) fn write_throughput(
    path: &Path,
    counts: &[u64],
    bin: u64,
    never: u64,
) -> Result<(), Fail> {
    let max = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let end = (counts.len() as u64 * bin).max(1) as f64;
    write_svg(path, (900, 440), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("Pixels finished per {} cycles", num(bin as f64)),
                (FONT, 17),
            )
            .margin(12)
            .x_label_area_size(52)
            .y_label_area_size(64)
            .build_cartesian_2d(0f64..end, 0f64..max * 1.05)?;
        let note = if never > 0 {
            format!(
                "cycle (final value written; {} pixel(s) no item reached are left out)",
                num(never as f64)
            )
        } else {
            "cycle (final value written)".to_string()
        };
        chart
            .configure_mesh()
            .x_desc(note)
            .y_desc("pixels per interval")
            .x_label_formatter(&|v| num(v.round()))
            .y_label_formatter(&|v| num(v.round()))
            .label_style((FONT, 12))
            .draw()?;
        chart.draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x0 = i as f64 * bin as f64;
            Rectangle::new(
                [(x0, 0.0), (x0 + bin as f64, c as f64)],
                RGBColor(31, 119, 180).filled(),
            )
        }))?;
        Ok(())
    })
}

/// Pixels finished per bin: about 100 bins over `cycles`; returns (counts, bin width,
/// pixels never written).
pub(crate) fn throughput_bins(completion: &[u64], cycles: u64) -> (Vec<u64>, u64, u64) {
    let bin = cycles.div_ceil(100).max(1);
    let n = cycles.div_ceil(bin).max(1) as usize;
    let mut counts = vec![0u64; n];
    let mut never = 0;
    for &c in completion {
        if c == 0 {
            never += 1;
        } else {
            counts[((c / bin) as usize).min(n - 1)] += 1;
        }
    }
    (counts, bin, never)
}

/// `p3.subdivision` → (Some(3), "subdivision"); names without a pipeline prefix → None.
fn split_pipeline(name: &str) -> (Option<u32>, &str) {
    match vv_trace::split_scope(name) {
        (Some(p), leaf) => match p.strip_prefix('p').and_then(|n| n.parse().ok()) {
            Some(i) => (Some(i), leaf),
            None => (None, name),
        },
        (None, leaf) => (None, leaf),
    }
}

/// Where a unit sits in the pipeline (the order of the utilization bars): setup, then each
/// pipeline's units in flow order, then memory.
fn unit_rank(name: &str) -> (u32, u32, String) {
    const ORDER: [&str; 5] = [
        "subdivision",
        "evaluator",
        "texture",
        "shader",
        "accumulator",
    ];
    match split_pipeline(name) {
        (Some(p), leaf) => (
            1 + p,
            ORDER.iter().position(|o| *o == leaf).unwrap_or(5) as u32,
            leaf.to_string(),
        ),
        (None, "setup") => (0, 0, String::new()),
        (None, leaf) => (u32::MAX, 0, leaf.to_string()),
    }
}

/// The occupancy lines of the samples: per link % of capacity; with more than 16 links,
/// per link kind summed over the pipelines. At most ~2000 points per line (the largest
/// occupancy of each group of samples, so no peak is lost).
fn occupancy_lines(v: &RunViews) -> Vec<Line> {
    let group = v.links.len() > 16;
    let mut names: Vec<String> = Vec::new();
    let mut of_link: Vec<usize> = Vec::new();
    let mut cap: Vec<u64> = Vec::new();
    for (n, c) in &v.links {
        let key = if group {
            format!("Σ pipelines: {}", split_pipeline(n).1)
        } else {
            n.clone()
        };
        let i = match names.iter().position(|x| *x == key) {
            Some(i) => i,
            None => {
                names.push(key);
                cap.push(0);
                names.len() - 1
            }
        };
        cap[i] += u64::from(*c);
        of_link.push(i);
    }
    let step = v.samples.len().div_ceil(2000).max(1);
    let mut lines: Vec<Line> = names
        .iter()
        .zip(&cap)
        .map(|(n, c)| Line {
            name: format!("{n} ({} words)", num(*c as f64)),
            points: Vec::new(),
        })
        .collect();
    for chunk in v.samples.chunks(step) {
        let mut peak = vec![0u64; names.len()];
        for s in chunk {
            let mut sum = vec![0u64; names.len()];
            for (l, &o) in s.fifo_occupancy.iter().enumerate() {
                if let Some(&i) = of_link.get(l) {
                    sum[i] += u64::from(o);
                }
            }
            for (p, s) in peak.iter_mut().zip(sum) {
                *p = (*p).max(s);
            }
        }
        let x = chunk[0].cycle as f64;
        for (i, l) in lines.iter_mut().enumerate() {
            l.points
                .push((x, peak[i] as f64 / cap[i].max(1) as f64 * 100.0));
        }
    }
    lines
}

/// Writes `completion.png`, `utilization.svg`, `occupancy.svg` and `throughput.svg` into
/// `out` (the first three need the cycle model's views; without them only the utilization).
pub(crate) fn write_run_plots(
    out: &Path,
    units: &std::collections::BTreeMap<String, vv_cycle::report::UnitReport>,
    views: Option<&RunViews>,
    w: u32,
    h: u32,
) -> Result<(), Fail> {
    let mut list: Vec<UnitCycles> = units
        .iter()
        .map(|(n, u)| UnitCycles {
            name: n.clone(),
            cycles: [u.busy, u.stalled, u.starved, u.idle],
        })
        .collect();
    list.sort_by_key(|u| unit_rank(&u.name));
    write_utilization(&out.join("utilization.svg"), &list)?;
    let Some(v) = views else {
        return Ok(());
    };
    write_completion(&out.join("completion.png"), &v.completion, w, h)?;
    write_occupancy(
        &out.join("occupancy.svg"),
        &occupancy_lines(v),
        v.cycles,
        v.sample_every,
    )?;
    let (counts, bin, never) = throughput_bins(&v.completion, v.cycles);
    write_throughput(&out.join("throughput.svg"), &counts, bin, never)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_count_every_written_pixel_once() {
        let c = [0, 1, 5, 99, 100, 250, 250];
        let (counts, bin, never) = throughput_bins(&c, 300);
        assert_eq!((bin, never, counts.len()), (3, 1, 100));
        assert_eq!(counts.iter().sum::<u64>(), 6);
        assert_eq!(counts[0], 1);
        assert_eq!(counts[83], 2);
    }

    #[test]
    fn numbers_are_grouped() {
        assert_eq!(num(1806264.0), "1\u{2009}806\u{2009}264");
        assert_eq!(num(999.0), "999");
        assert_eq!(num(0.5), "0.500");
    }

    #[test]
    fn viridis_runs_from_dark_to_bright() {
        let lum = |c: [u8; 3]| c.iter().map(|&v| v as u32).sum::<u32>();
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert!(lum(viridis(0.25)) < lum(viridis(0.75)));
    }

    #[test]
    fn a_map_has_its_bar_and_labels() {
        let d = std::env::temp_dir().join(format!("vvsim-plots-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("m.png");
        let mut c: Vec<u64> = (1..=64).collect();
        c[0] = 0;
        write_completion(&p, &c, 8, 8).unwrap();
        let img = image::open(&p).unwrap().to_rgb8();
        let l = layout(8, 8);
        assert_eq!(img.dimensions(), l.size);
        // The never-written pixel is grey, the last one the ramp's top colour.
        let px = |x: u32, y: u32| img.get_pixel(x, y).0;
        assert_eq!(px(l.origin.0, l.origin.1), [128, 128, 128]);
        let s = l.scale;
        assert_eq!(px(l.origin.0 + 7 * s, l.origin.1 + 7 * s), viridis(1.0));
        // The bar's top is the ramp's top, its bottom the ramp's bottom.
        assert_eq!(px(l.bar_x + 5, TOP), viridis(1.0));
        assert_eq!(px(l.bar_x + 5, TOP + l.map.1.max(180) - 1), viridis(0.0));
        // Text was drawn (dark pixels right of the bar, where the labels are).
        let dark = (l.bar_x + BAR_W + 8..l.size.0)
            .flat_map(|x| (TOP..TOP + 180).map(move |y| (x, y)))
            .filter(|&(x, y)| px(x, y).iter().all(|&v| v < 100))
            .count();
        assert!(dark > 20, "{dark}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
