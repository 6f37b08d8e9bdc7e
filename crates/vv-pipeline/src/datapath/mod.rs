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

use crate::arch::DatapathConfig;
use vv_fixed::lut::{Exp2, Reciprocal};
use vv_fixed::{Datapath, DatapathRegistry, EventSink, FxError, Status};

/// The registered datapaths and function units of one pipeline, built from its config.
#[derive(Debug, Clone)]
pub struct Units {
    pub cfg: DatapathConfig,
    /// Child updates and setup quantisation of the local quadrics.
    pub coeff: Datapath,
    /// The interval adders lo/hi (rounded outward into `datapath.bounds`).
    pub bounds: Datapath,
    /// Mantissa roundings of the perturbation unit.
    pub pert: Datapath,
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
        })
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

/// Runs a raw-level vv-fixed operation and counts its status on `dp`.
#[inline]
pub(crate) fn counted<S: EventSink>(dp: &Datapath, r: (i128, Status), sink: &mut S) -> i128 {
    dp.count(r.0, r.1, sink);
    r.0
}
