//! The report of `vvsim run`: `report.json` (fields defined in docs/REPORTS.md) and its
//! markdown rendering, `report.md`.

use serde::Serialize;
use vv_scene::Frame;

/// The error of `b` against `a`, on their 8-bit quantisations.
pub(crate) fn error_between(a: &Frame, b: &Frame) -> vv_report::ImageError {
    vv_report::compare(
        &a.to_rgb8(),
        &b.to_rgb8(),
        a.width as usize,
        a.height as usize,
    )
}

/// `report.json` of `vvsim run` (docs/REPORTS.md).
#[derive(Serialize)]
pub(crate) struct RunReport {
    pub(crate) scene: String,
    pub(crate) arch: String,
    /// The `--set` options applied to the architecture, as given.
    pub(crate) overrides: Vec<String>,
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) pixels: u64,
    #[serde(flatten)]
    /// Includes `fixed_point`: the events the cycle model's own units counted.
    pub(crate) cycle: vv_cycle::report::CycleReport,
    /// The architecture's estimated silicon area, kGE (`vv_pipeline::area`).
    pub(crate) area: f64,
    /// Per unit, kGE.
    pub(crate) area_breakdown: std::collections::BTreeMap<&'static str, f64>,
    /// Per datapath of the arch file's `datapath` section (formats and function units), kGE.
    pub(crate) area_datapaths: std::collections::BTreeMap<&'static str, f64>,
    pub(crate) error: ErrorReport,
    /// The cycle model's image equals the bit-true functional model's, bit for bit.
    pub(crate) bit_exact_vs_functional: bool,
    /// Work of the untimed models.
    pub(crate) models: Models,
    /// The frame's cycles estimated from the bit-true model's work and the peak rates alone
    /// (`estimate.rs`), with its error against the cycle model.
    pub(crate) estimate: crate::estimate::BoundEstimate,
    pub(crate) host: Host,
}

#[derive(Serialize)]
pub(crate) struct Models {
    pub(crate) float: vv_ref::Counters,
    pub(crate) fixed: vv_ref::Counters,
    /// The bit-true functional model's own fixed-point events.
    pub(crate) fixed_point: vv_pipeline::functional::FixedPointSummary,
    pub(crate) truth: Option<vv_truth::Counters>,
}

#[derive(Serialize)]
pub(crate) struct ErrorReport {
    pub(crate) fixed_vs_float: vv_report::ImageError,
    pub(crate) float_vs_truth: Option<vv_report::ImageError>,
    /// The cycle model against the float golden model (equals fixed_vs_float when bit exact).
    pub(crate) cycle_vs_float: vv_report::ImageError,
}

#[derive(Serialize)]
pub(crate) struct Host {
    /// Wall-clock seconds of the whole run.
    pub(crate) wall_s: f64,
    /// CPU seconds of the thread that ran the cycle model (its setup included).
    pub(crate) cycle_s: f64,
    /// CPU seconds of the thread that ran the bit-true functional model.
    pub(crate) fixed_s: f64,
    /// CPU seconds of the thread that ran the float golden model.
    pub(crate) float_s: f64,
    /// Wall-clock seconds of the ground truth (it runs on every core).
    pub(crate) truth_s: Option<f64>,
    /// The models ran at the same time, each on its own thread (false: one after another).
    pub(crate) concurrent: bool,
    /// Simulated cycles per host second (cycle model).
    pub(crate) cycles_per_s: f64,
    /// Host time over simulated time at clock_mhz.
    pub(crate) slowdown: f64,
}

/// `report.md`: the report as tables for people.
pub(crate) fn markdown(r: &RunReport) -> String {
    use std::fmt::Write;
    let mut m = String::new();
    let c = &r.cycle;
    let _ = writeln!(m, "# vvsim run report\n");
    let _ = writeln!(
        m,
        "Scene `{}`, architecture `{}`, {}×{} pixels.\n",
        r.scene, r.arch, r.width, r.height
    );
    if !r.overrides.is_empty() {
        let sets: Vec<String> = r.overrides.iter().map(|o| format!("`--set {o}`")).collect();
        let _ = writeln!(m, "Architecture overrides: {}.\n", sets.join(", "));
    }
    let _ = writeln!(m, "| metric | value |\n|---|---|");
    let _ = writeln!(m, "| cycles | {} |", c.cycles);
    let _ = writeln!(m, "| clock | {} MHz |", c.clock_mhz);
    let _ = writeln!(m, "| frames per second | {:.1} |", c.fps);
    let _ = writeln!(m, "| pipelines | {} |", c.pipelines);
    if let (Some(lo), Some(hi)) = (
        c.pipeline_finish.iter().min(),
        c.pipeline_finish.iter().max(),
    ) {
        let _ = writeln!(
            m,
            "| pipelines finish between | cycle {lo} and cycle {hi} |"
        );
    }
    let _ = writeln!(
        m,
        "| bottleneck (highest work bound) | {}: {} cycles of {}, {:.1}% occupied |",
        c.bound.unit,
        c.bound.bound_cycles,
        c.bound.work_unit,
        c.bound.utilization * 100.0
    );
    let _ = writeln!(m, "| cycles ÷ bound | {:.2} |", c.cycles_over_bound);
    let parts: Vec<String> = r
        .area_breakdown
        .iter()
        .map(|(k, v)| format!("{k} {v:.1}"))
        .collect();
    let _ = writeln!(
        m,
        "| area (estimate) | {:.1} kGE ({}) |",
        r.area,
        parts.join(", ")
    );
    let _ = writeln!(
        m,
        "| bit exact vs functional | {} |",
        r.bit_exact_vs_functional
    );
    let e = &r.error.fixed_vs_float;
    let _ = writeln!(
        m,
        "| fixed vs float | PSNR {:.2} dB, max {}, SSIM {:.4} |",
        e.psnr_db, e.max_abs, e.ssim
    );
    if let Some(e) = &r.error.float_vs_truth {
        let _ = writeln!(
            m,
            "| float vs truth | PSNR {:.2} dB, max {}, SSIM {:.4} |",
            e.psnr_db, e.max_abs, e.ssim
        );
    }
    let _ = writeln!(
        m,
        "| fixed-point overflows | {} ({} saturations, {} wraps) |",
        c.fixed_point.overflows, c.fixed_point.saturations, c.fixed_point.wraps
    );
    let _ = writeln!(
        m,
        "| host | {:.2} s, {:.0} cycles/s, slowdown {:.0}× |\n",
        r.host.wall_s, r.host.cycles_per_s, r.host.slowdown
    );
    let _ = writeln!(m, "## Units (cycles)\n\n{}", c.markdown_units());
    let _ = writeln!(m, "\n## Links (sizes in words)\n\n| link | capacity | width | pushes | words | refused | max occupancy | mean occupancy |\n|---|---|---|---|---|---|---|---|");
    for (n, f) in &c.fifos {
        let _ = writeln!(
            m,
            "| {n} | {} | {} | {} | {} | {} | {} | {:.2} |",
            f.capacity, f.width, f.pushes, f.words, f.refused, f.max_occupancy, f.mean_occupancy
        );
    }
    let _ = writeln!(m, "\n## Skips\n\n| skip | on | saved |\n|---|---|---|");
    for (n, s) in &c.skips {
        let saved: Vec<String> = s.saved.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(m, "| {n} | {} | {} |", s.enabled, saved.join(", "));
    }
    let _ = writeln!(
        m,
        "\n## Range analysis (fixed point, the cycle model's words)\n\n{}",
        range_table(&c.fixed_point.datapaths)
    );
    let w = &c.work;
    let _ = writeln!(m, "\n## Work\n\n| counter | value |\n|---|---|");
    for (k, v) in [
        ("nodes visited", w.nodes.nodes_visited),
        ("node×object tests", w.nodes.tests),
        ("culled by test", w.nodes.culled_by_test),
        ("culled by done-mask", w.nodes.culled_by_done),
        ("uniform segments", w.nodes.uniform_segments),
        ("leaf segments", w.nodes.leaf_segments),
        ("hits", w.nodes.hits),
        ("early-terminated pixels", w.nodes.early_terminated_pixels),
        ("dropped in flight", w.dropped_in_flight),
        ("texels fetched", w.texture.texels_fetched),
        ("cache hits", w.texture.cache_hits),
        ("cache misses", w.texture.cache_misses),
    ] {
        let _ = writeln!(m, "| {k} | {v} |");
    }
    m
}

/// A format as `S32 f16` (signed, 32 bits, 16 fraction bits) or `U15 f14`.
fn format_name(f: &vv_fixed::QFormat) -> String {
    let s = if f.signed { 'S' } else { 'U' };
    format!("{s}{} f{}", f.total_bits, f.frac_bits)
}

/// The range analysis of every datapath as a markdown table (report.md, `vvsim check
/// --scene`): the format, the largest and smallest non-zero magnitudes seen, the integer bits
/// they need against the configured ones, the headroom, the fraction bits that changed a
/// result, and a flag on every datapath that saturated or wrapped.
pub(crate) fn range_table(
    dps: &std::collections::BTreeMap<String, vv_fixed::DatapathReport>,
) -> String {
    use std::fmt::Write;
    let mut m = String::from(
        "| datapath | format | ops | max_abs | min_abs | int bits needed / configured | headroom (bits) | frac bits used / configured | overflows |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let opt = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.4e}"));
    let int = |v: Option<i32>| v.map_or("—".to_string(), |x| x.to_string());
    for (name, r) in dps {
        let lower = if r.overflowed() { "≥ " } else { "" };
        let flag = if r.counters.saturations > 0 || r.counters.wraps > 0 {
            format!(
                "**{} saturated, {} wrapped**",
                r.counters.saturations, r.counters.wraps
            )
        } else {
            "0".to_string()
        };
        let head = match r.headroom_bits {
            Some(h) if r.overflowed() => format!("≤ {h}"),
            h => int(h),
        };
        let _ = writeln!(
            m,
            "| {name} | {} | {} | {} | {} | {lower}{} / {} | {head} | {} / {} | {flag} |",
            format_name(&r.fmt),
            r.counters.ops,
            opt(r.max_abs),
            opt(r.min_abs),
            int(r.int_bits_needed),
            r.int_bits,
            int(r.frac_bits_used),
            r.fmt.frac_bits,
        );
    }
    m
}
