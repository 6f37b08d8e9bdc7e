//! The maths of each hardware unit, as plain functions of explicit inputs and a `&mut` event
//! sink. Nothing here holds traversal state: the bit-true functional model and the cycle
//! model's units call the same functions, so their pictures cannot drift apart.
//!
//! Values travel as raw words (`i128`) of the datapath formats named in [`Units`]; each
//! operation rounds once into its datapath's format and reports its status to the sink,
//! so a `vv_fixed::DatapathRegistry` counts overflows and saturations per datapath.

pub mod accumulator;
pub mod evaluator;
pub mod shader;
pub mod texture;
pub mod w4;

use crate::arch::DatapathConfig;
use vv_fixed::cordic::Cordic;
use vv_fixed::lut::{Exp2, Log2, Reciprocal, Rsqrt};
use vv_fixed::prep::{Add, Mul, Requant};
use vv_fixed::{
    arith, Datapath, DatapathRegistry, EventSink, FxError, Overflow, QFormat, Status, Tally,
};

/// The registered datapaths and function units of one pipeline, built from its config.
#[derive(Debug, Clone)]
pub struct Units {
    pub cfg: DatapathConfig,
    /// Child updates and setup quantisation of the local quadrics.
    pub coeff: Datapath,
    /// The interval adders lo/hi (rounded outward into `datapath.bounds`).
    pub bounds: Datapath,
    /// Mantissa roundings of the perturbation unit (max(q, 0)³ and its product with fᵢ·w⁴).
    pub pert: Datapath,
    /// The w unit (`w4`): the camera's w row in root-local coordinates (host setup).
    pub w_row: Datapath,
    /// The w unit: mantissas of g over a node, of w = 1/g and of w², w⁴ (rounded outward).
    pub w4: Datapath,
    /// The perturbation factor unit: mantissas of |fᵢ| (host setup) and of fᵢ·w⁴.
    pub pert_factor: Datapath,
    /// The free form's value at a node centre, F = q₀ + Σ fᵢ·w⁴·R(qᵢ) (`datapath.freeform`).
    pub freeform: Datapath,
    /// Alignment of the perturbation terms' bounds into q₀'s scale and their sum with q₀'s
    /// range (`datapath.pert_align`, rounded outward). It saturates where
    /// a loose bound near the root cubes to more than the word holds; saturation is outward
    /// there, so the test stays conservative, but it is counted like any other.
    pub pert_align: Datapath,
    pub depth: Datapath,
    pub recip: Datapath,
    pub sigma: Datapath,
    pub exp_arg: Datapath,
    pub transparency: Datapath,
    pub opacity: Datapath,
    pub colour: Datapath,
    pub texcoord: Datapath,
    pub lod: Datapath,
    pub texel: Datapath,
    pub weight: Datapath,
    pub recip_unit: Reciprocal,
    pub exp2_unit: Exp2,
    // Texture, medium and shader words (docs/FIXED_POINT.md, "Texture, medium and shader").
    pub texpos: Datapath,
    pub log2: Datapath,
    pub extinction: Datapath,
    pub opac: Datapath,
    pub wcolour: Datapath,
    pub sigma_recip: Datapath,
    pub grad: Datapath,
    pub shade_pert: Datapath,
    pub normal: Datapath,
    pub rsqrt: Datapath,
    pub spec_log: Datapath,
    pub shade_pos: Datapath,
    /// The polar converter of the spherical parameterisation: its vector registers and its
    /// binary-angle register (docs/FIXED_POINT.md, "Spherical parameterisation").
    pub sph_vec: Datapath,
    pub sph_angle: Datapath,
    /// The vectoring CORDIC (sph_vec, sph_angle words, `sph_cordic` iterations).
    pub sph_cordic_unit: Cordic,
    /// 1/K of the CORDIC's gain (a sph_vec word).
    pub sph_inv_gain: i128,
    /// log2 of a segment length (depth word → log2 word), for the LOD.
    pub log2_unit: Log2,
    /// 1/Σσ (extinction word → sigma_recip word), for the density-weighted colour.
    pub sigma_recip_unit: Reciprocal,
    /// 1/√(v·v) (normal word → rsqrt word).
    pub rsqrt_unit: Rsqrt,
    /// The shader's log2(r·v) (normal word → spec_log word) and 2^(s·log2(r·v)) (spec_log →
    /// normal word): the specular power.
    pub spec_log2_unit: Log2,
    pub spec_exp2_unit: Exp2,
    /// The constants ⅓ (opac word) and 1/ln 2 (sigma word), quantised once.
    pub third: i128,
    pub inv_ln2: i128,
    /// The per-node and per-item operations, prepared once from these formats.
    pub ops: Ops,
}

/// The operations of the per-node and per-item datapath code, each prepared once from its
/// operand and result formats when the datapaths are built (`vv_fixed::prep`: whether the
/// 64-bit path applies, the shifts, the result range), named by the site that uses them.
/// Each returns what the `vv_fixed::arith` function with the same formats returns.
#[derive(Debug, Clone, Copy)]
pub struct Ops {
    /// Child update: the exact coefficient at three extra fraction bits into `coeff`.
    pub child_round: Requant,
    /// Renormalisation after growth: the coefficient words shifted right by 1 to 4 bits
    /// (`arith::shr` within `coeff`), index n − 1 (`evaluator::renormalise`).
    pub renorm_shr: [Requant; 4],
    /// Child update on `i64` words: `coeff` has at most 57 bits beside the sign, so every
    /// exact intermediate of the update fits an `i64` (`evaluator::child`).
    pub child64: bool,
    /// The interval adders' lo/hi: coefficient words rounded outward into `bounds`.
    pub bounds_dir: evaluator::Directed,
    /// The free form's first perturbation adder: a `bounds` word plus a `pert_align` term,
    /// rounded outward into `pert_align` (the later ones add `pert_align` words).
    pub pert_add: evaluator::AddDirected,
    /// Address generation: (pixel centre, one fraction bit) × texpos, texpos + texpos,
    /// depth × texpos.
    pub pos_half: Mul,
    pub pos_add: Add,
    pub pos_depth: Mul,
    /// The same and the coordinate's (t + 1)/2 on `i64` words (`texture::Pos64`); None:
    /// address generation runs on the prepared operations.
    pub pos64: Option<texture::Pos64>,
    /// (t + 1)/2 into the texcoord word.
    pub coord: Requant,
    /// LOD: log2 + log2, log2 → lod.
    pub lod_add: Add,
    pub lod_req: Requant,
    /// Filter: a coordinate's fraction (texcoord fraction bits) → weight, the LOD
    /// fraction → weight, 1 − t (weight), texel × weight, texel + texel.
    pub split_weight: Requant,
    pub lod_weight: Requant,
    pub weight_sub: Add,
    pub lerp_mul: Mul,
    pub lerp_add: Add,
    /// The filter's 1 − t, texel × weight and texel + texel on `i64` words, when the texel and
    /// weight formats are narrow enough that no operand or product can leave an `i64`
    /// (`texture::Lerp64`); None: the filter runs on the three operations above.
    pub lerp64: Option<texture::Lerp64>,
    /// The same filter on unsigned texel and weight words, tallied in registers
    /// (`texture::FilterU`); None: [`Ops::lerp64`] (or the prepared operations) filter.
    pub filter_u: Option<texture::FilterU>,
    /// Medium: (R+G+B) × ⅓ → opac, 1 − opac, density × opac → extinction,
    /// colour × texel → colour.
    pub opac_mean: Mul,
    pub opac_sub: Add,
    pub medium_sigma: Mul,
    pub medium_colour: Mul,
    /// Mix: extinction sums, σ × colour → wcolour, wcolour sums, wcolour × 1/Σσ → colour.
    pub mix_sigma: Add,
    pub mix_mul: Mul,
    pub mix_add: Add,
    pub mix_colour: Mul,
    /// Accumulator: depth − depth, depth × recip, depth × depth (length), extinction ×
    /// 1/ln 2 → sigma, depth × sigma → exp_arg, −exp_arg, 1 − T → opacity, opacity × T,
    /// colour × opacity, colour + colour, T × T, colour × T.
    pub depth_sub: Add,
    /// Eye depth: depth × screen depth, the screen depth word being a signed 64-bit word
    /// with `depth_bits + 1` fraction bits; one per depth resolution (`depth_bits` is
    /// validated to 1..=24), indexed by `depth_bits`.
    pub depth_sz: [Mul; DEPTH_SZ_OPS],
    pub depth_recip: Mul,
    pub depth_mul: Mul,
    pub sigma2: Mul,
    pub exp_x: Mul,
    pub exp_neg: Requant,
    pub opacity_p: Add,
    pub opacity_w: Mul,
    pub colour_w: Mul,
    pub colour_add: Add,
    pub t_mul: Mul,
    pub colour_t: Mul,
    /// The accumulator's blending on `i64` words (`accumulator::Blend64`); None: on the
    /// operations above.
    pub blend64: Option<accumulator::Blend64>,
    /// The mix of media on `i64` words (`texture::Mix64`); None: on the operations above.
    pub mix64: Option<texture::Mix64>,
    /// A textured medium on `i64` words (`texture::Medium64`); None: on the operations above.
    pub medium64: Option<texture::Medium64>,
    /// The shader's fixed-format operations, prepared (`shader::ShadeOps`); None: the shader
    /// calls `vv_fixed::arith` at each site.
    pub shade: Option<shader::ShadeOps>,
}

impl Ops {
    fn new(cfg: &DatapathConfig) -> Ops {
        let c = cfg;
        let tc_fb = c.texcoord.frac_bits.max(0);
        let sum_fmt = QFormat::unsigned(c.texel.total_bits.saturating_add(2), c.texel.frac_bits);
        Ops {
            child_round: Requant::requantise(
                &QFormat::signed(64, c.coeff.frac_bits.saturating_add(3)),
                &c.coeff,
            ),
            renorm_shr: std::array::from_fn(|i| Requant::shr(&c.coeff, i as u32 + 1, &c.coeff)),
            child64: c.coeff.total_bits as u32 - c.coeff.signed as u32 <= 57,
            bounds_dir: evaluator::Directed::new(&c.coeff, &c.bounds),
            pert_add: evaluator::AddDirected::new(&c.bounds, &c.pert_align),
            pos_half: Mul::new(&QFormat::signed(40, 1), &c.texpos, &c.texpos),
            pos_add: Add::new(&c.texpos, &c.texpos, &c.texpos),
            pos_depth: Mul::new(&c.depth, &c.texpos, &c.texpos),
            pos64: texture::Pos64::new(&c.texpos, &c.depth, &c.texcoord),
            coord: scaled_op(c.texpos.frac_bits as i32 + 1, &c.texcoord),
            lod_add: Add::new(&c.log2, &c.log2, &c.log2),
            lod_req: Requant::requantise(&c.log2, &c.lod),
            split_weight: Requant::requantise(&QFormat::signed(64, tc_fb), &c.weight),
            lod_weight: Requant::requantise(&c.lod, &c.weight),
            weight_sub: Add::new(&c.weight, &c.weight, &c.weight),
            lerp_mul: Mul::new(&c.texel, &c.weight, &c.texel),
            lerp_add: Add::new(&c.texel, &c.texel, &c.texel),
            lerp64: texture::Lerp64::new(&c.texel, &c.weight),
            filter_u: texture::FilterU::new(&c.texcoord, &c.texel, &c.weight),
            opac_mean: Mul::new(&sum_fmt, &c.opac, &c.opac),
            opac_sub: Add::new(&c.opac, &c.opac, &c.opac),
            medium_sigma: Mul::new(&c.extinction, &c.opac, &c.extinction),
            medium_colour: Mul::new(&c.colour, &c.texel, &c.colour),
            mix_sigma: Add::new(&c.extinction, &c.extinction, &c.extinction),
            mix_mul: Mul::new(&c.extinction, &c.colour, &c.wcolour),
            mix_add: Add::new(&c.wcolour, &c.wcolour, &c.wcolour),
            mix_colour: Mul::new(&c.wcolour, &c.sigma_recip, &c.colour),
            depth_sub: Add::new(&c.depth, &c.depth, &c.depth),
            depth_sz: std::array::from_fn(|bits| {
                Mul::new(&c.depth, &depth_sz_format(bits as u32), &c.depth)
            }),
            depth_recip: Mul::new(&c.depth, &c.recip, &c.depth),
            depth_mul: Mul::new(&c.depth, &c.depth, &c.depth),
            sigma2: Mul::new(&c.extinction, &c.sigma, &c.sigma),
            exp_x: Mul::new(&c.depth, &c.sigma, &c.exp_arg),
            exp_neg: Requant::requantise(&c.exp_arg, &c.exp_arg),
            opacity_p: Add::new(&c.transparency, &c.transparency, &c.opacity),
            opacity_w: Mul::new(&c.opacity, &c.transparency, &c.opacity),
            colour_w: Mul::new(&c.colour, &c.opacity, &c.colour),
            colour_add: Add::new(&c.colour, &c.colour, &c.colour),
            t_mul: Mul::new(&c.transparency, &c.transparency, &c.transparency),
            colour_t: Mul::new(&c.colour, &c.transparency, &c.colour),
            blend64: accumulator::Blend64::new(&c.transparency, &c.opacity, &c.colour),
            mix64: texture::Mix64::new(&c.extinction, &c.colour, &c.wcolour, &c.sigma_recip),
            medium64: None,
            shade: Some(shader::ShadeOps::new(c)),
        }
    }
}

/// Number of prepared eye-depth multipliers ([`Ops::depth_sz`]): depth resolutions 0..=24.
pub const DEPTH_SZ_OPS: usize = 25;

/// The format of a screen depth word at `depth_bits` of depth resolution.
pub fn depth_sz_format(depth_bits: u32) -> QFormat {
    QFormat::signed(64, (depth_bits + 1) as i8)
}

/// [`scaled`] by a fixed `frac`, prepared.
fn scaled_op(frac: i32, out: &QFormat) -> Requant {
    const INT: QFormat = QFormat::signed(120, 0);
    if frac >= 0 {
        Requant::shr(&INT, frac as u32, out)
    } else {
        Requant::shl(&INT, frac.unsigned_abs(), out)
    }
}

impl Units {
    /// Registers every datapath in `reg` (names as in the arch file) and builds the LUT
    /// units.
    pub fn new(cfg: &DatapathConfig, reg: &mut DatapathRegistry) -> Result<Units, FxError> {
        Ok(Units {
            cfg: *cfg,
            coeff: reg.register("coeff", cfg.coeff)?,
            bounds: reg.register("bounds", cfg.bounds)?,
            pert: reg.register("pert", cfg.pert)?,
            w_row: reg.register("w_row", cfg.w_row)?,
            w4: reg.register("w4", cfg.w4)?,
            pert_factor: reg.register("pert_factor", cfg.pert_factor)?,
            freeform: reg.register("freeform", cfg.freeform)?,
            pert_align: reg.register("pert_align", cfg.pert_align)?,
            depth: reg.register("depth", cfg.depth)?,
            recip: reg.register("recip", cfg.recip)?,
            sigma: reg.register("sigma", cfg.sigma)?,
            exp_arg: reg.register("exp_arg", cfg.exp_arg)?,
            transparency: reg.register("transparency", cfg.transparency)?,
            opacity: reg.register("opacity", cfg.opacity)?,
            colour: reg.register("colour", cfg.colour)?,
            texcoord: reg.register("texcoord", cfg.texcoord)?,
            lod: reg.register("lod", cfg.lod)?,
            texel: reg.register("texel", cfg.texel)?,
            weight: reg.register("weight", cfg.weight)?,
            recip_unit: Reciprocal::new(cfg.recip_lut, cfg.depth, cfg.recip)?,
            exp2_unit: Exp2::new(cfg.exp2_lut, cfg.exp_arg, cfg.transparency)?,
            texpos: reg.register("texpos", cfg.texpos)?,
            log2: reg.register("log2", cfg.log2)?,
            extinction: reg.register("extinction", cfg.extinction)?,
            opac: reg.register("opac", cfg.opac)?,
            wcolour: reg.register("wcolour", cfg.wcolour)?,
            sigma_recip: reg.register("sigma_recip", cfg.sigma_recip)?,
            grad: reg.register("grad", cfg.grad)?,
            shade_pert: reg.register("shade_pert", cfg.shade_pert)?,
            normal: reg.register("normal", cfg.normal)?,
            rsqrt: reg.register("rsqrt", cfg.rsqrt)?,
            spec_log: reg.register("spec_log", cfg.spec_log)?,
            shade_pos: reg.register("shade_pos", cfg.shade_pos)?,
            sph_vec: reg.register("sph_vec", cfg.sph_vec)?,
            sph_angle: reg.register("sph_angle", cfg.sph_angle)?,
            sph_cordic_unit: Cordic::new(cfg.sph_cordic, cfg.sph_vec, cfg.sph_angle)?,
            sph_inv_gain: constant(1.0 / cfg.sph_cordic.gain(), &cfg.sph_vec),
            log2_unit: Log2::new(cfg.log2_lut, cfg.depth, cfg.log2)?,
            sigma_recip_unit: Reciprocal::new(cfg.recip_lut, cfg.extinction, cfg.sigma_recip)?,
            rsqrt_unit: Rsqrt::new(cfg.rsqrt_lut, cfg.normal, cfg.rsqrt)?,
            spec_log2_unit: Log2::new(cfg.log2_lut, cfg.normal, cfg.spec_log)?,
            spec_exp2_unit: Exp2::new(cfg.exp2_lut, cfg.spec_log, cfg.normal)?,
            third: constant(1.0 / 3.0, &cfg.opac),
            inv_ln2: constant(std::f64::consts::LOG2_E, &cfg.sigma),
            ops: Ops {
                medium64: texture::Medium64::new(
                    &cfg.texel,
                    &cfg.opac,
                    &cfg.extinction,
                    &cfg.colour,
                    constant(1.0 / 3.0, &cfg.opac),
                ),
                ..Ops::new(cfg)
            },
        })
    }
}

/// A constant of the datapath maths (a ROM word) in format `f`, nearest (saturated if `f`
/// cannot hold it; the arch loader checks the formats hold 1).
fn constant(x: f64, f: &QFormat) -> i128 {
    let nearest = f
        .with_rounding(vv_fixed::Rounding::HalfEven)
        .with_overflow(Overflow::Saturate);
    nearest.from_f64(x).map(|(r, _)| r).unwrap_or(0)
}

/// `raw · 2^(−frac)` rounded once into `out` (frac may be negative): a shift into a word.
#[inline]
pub(crate) fn scaled(raw: i128, frac: i32, out: &QFormat) -> (i128, Status) {
    const INT: QFormat = QFormat::signed(120, 0);
    if frac >= 0 {
        arith::shr(raw, &INT, frac as u32, out)
    } else {
        arith::shl(raw, &INT, frac.unsigned_abs(), out)
    }
}

/// Quantises an f64 into a datapath, counted. NaN (never produced by a valid scene) becomes 0,
/// flagged as an overflow so that it is visible in the report.
#[inline]
pub(crate) fn quant<S: EventSink>(dp: &Datapath, x: f64, sink: &mut S) -> i128 {
    match dp.fmt.from_f64(x) {
        Ok((r, st)) => {
            dp.count(r, st, sink);
            r
        }
        Err(_) => {
            dp.count(
                0,
                Status {
                    overflow: true,
                    inexact: false,
                },
                sink,
            );
            0
        }
    }
}

/// Several results of one datapath in one datapath function, counted together: for a sink
/// that keeps only counts and ranges (`EventSink::TALLIES`) they are summed in a
/// `vv_fixed::Tally` (in registers) and handed over once by [`Batch::done`]
/// (`EventSink::record_tally`: the same counts and range as recording each); any other sink
/// gets every result one by one, as it comes, in order. A batch must end in `done`.
#[derive(Clone, Copy)]
pub(crate) struct Batch {
    dp: Datapath,
    t: Tally,
}

impl Batch {
    #[inline(always)]
    pub(crate) fn new(dp: &Datapath) -> Batch {
        Batch {
            dp: *dp,
            t: Tally::default(),
        }
    }

    /// Counts one result (word and status) of this batch's datapath; returns the word.
    #[inline(always)]
    pub(crate) fn count<S: EventSink>(&mut self, r: (i128, Status), sink: &mut S) -> i128 {
        if S::TALLIES {
            self.t.add_word(r.0, r.1);
        } else {
            self.dp.count(r.0, r.1, sink);
        }
        r.0
    }

    /// Hands the summed results to the sink (nothing left to do for a sink that got each).
    #[inline(always)]
    pub(crate) fn done<S: EventSink>(self, sink: &mut S) {
        if S::TALLIES {
            let t = self.t;
            sink.record_tally(self.dp.id, &t, self.dp.fmt.overflow);
        }
    }
}

/// Runs a raw-level vv-fixed operation and counts its status on `dp`.
#[inline]
pub(crate) fn counted<S: EventSink>(dp: &Datapath, r: (i128, Status), sink: &mut S) -> i128 {
    dp.count(r.0, r.1, sink);
    r.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use vv_fixed::{DpId, Rounding};

    /// Every event, in order (a sink that wants each one: not `TALLIES`).
    #[derive(Default)]
    struct Events(Vec<(u32, i128, Status)>);

    impl EventSink for Events {
        fn record(&mut self, dp: DpId, raw: i128, st: Status, _: Overflow) {
            self.0.push((dp.0, raw, st));
        }
    }

    /// A batch leaves a registry (and a pair of counting sinks) as counting each result does,
    /// in both overflow modes, for signed words and unsigned 64-bit ones beyond `i64`; a sink
    /// that wants every event gets each result, in order, as it comes.
    #[test]
    fn a_batch_counts_as_its_results_one_by_one() {
        for f in [
            QFormat::signed(16, 8),
            QFormat::signed(16, 8).with_overflow(Overflow::Wrap),
            QFormat::unsigned(64, 10).with_rounding(Rounding::Truncate),
        ] {
            let mut reg = DatapathRegistry::new();
            reg.register("other", f).unwrap();
            let dp = reg.register("x", f).unwrap();
            let words: Vec<(i128, Status)> = [
                (300i128, false, true),
                (if f.signed { -7 } else { u64::MAX as i128 }, true, false),
                (0, false, false),
                (if f.signed { -1000 } else { 1 << 63 }, true, true),
                (2, false, true),
            ]
            .iter()
            .map(|&(r, overflow, inexact)| (r, Status { overflow, inexact }))
            .collect();
            let (mut one, mut all) = (reg.clone(), (reg.clone(), vv_fixed::DpCounters::default()));
            let mut events = Events::default();
            let (mut b, mut e) = (Batch::new(&dp), Batch::new(&dp));
            for &w in &words {
                dp.count(w.0, w.1, &mut one);
                assert_eq!(b.count(w, &mut all), w.0);
                e.count(w, &mut events);
                // Nothing reaches a counting sink before `done`; every event reaches the other.
                assert_eq!(all.0.counters(dp.id).unwrap().ops, 0);
            }
            b.done(&mut all);
            e.done(&mut events);
            assert_eq!(all.0, one);
            assert_eq!(&all.1, one.counters(dp.id).unwrap());
            let want: Vec<_> = words.iter().map(|&(r, st)| (dp.id.0, r, st)).collect();
            assert_eq!(events.0, want);
        }
    }
}
