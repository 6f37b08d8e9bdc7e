//! The up-front overflow check of `vvsim check --scene` and `vvsim run`: does this scene, seen
//! by this camera, overflow a datapath of this architecture?
//!
//! The bit-true model renders the scene at [`PROBE_SIZE`] pixels on the longer side (the
//! range analysis of `vv_fixed::DpRange`); every datapath that overflowed there, except those
//! whose saturation the design makes harmless ([`BENIGN`]), is a [`Finding`]: it names the
//! datapath, the integer bits it needed (a lower bound: a saturated word hides how far it
//! went) against those it has, and what to change. `vvsim run` refuses such a run with exit
//! code 2 unless `--allow-overflow` is given. With the depth window (`camera.fit_depth`,
//! `vv_scene::window`) and the final decision on the nominal range, the baseline renders the
//! whole stability grid of docs/FIXED_POINT.md without a finding.
use crate::arch::ArchConfig;
use std::collections::BTreeMap;
use vv_fixed::{DatapathReport, FxError};
use vv_scene::Scene;

/// Longer image side of the probe render.
pub const PROBE_SIZE: u32 = 64;

/// Datapaths whose overflows are saturations the evaluator's test is built to survive: a
/// perturbation term's loose bound near the root cubes to more than any word holds, and its
/// outward saturation keeps the sign test conservative (docs/FIXED_POINT.md).
pub const BENIGN: &[&str] = &["pert_align"];

/// Whether an overflow of datapath `name` is by design on `arch`: the [`BENIGN`] saturations;
/// `texcoord` in `Wrap` mode, whose overflow mode is the texture addressing mode (a wrapped
/// coordinate repeats the texture, as the float model does); and `log2`, the LOD's log2 plus
/// its bias, which must saturate (validated) and is then clamped to [0, max level], so a
/// saturated word selects the same level as the exact value.
pub fn by_design(name: &str, arch: &ArchConfig) -> bool {
    BENIGN.contains(&name)
        || name == "log2"
        || (name == "texcoord" && arch.datapath.texcoord.overflow == vv_fixed::Overflow::Wrap)
}

/// A datapath that overflowed in the probe.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Finding {
    pub datapath: String,
    /// Integer bits the largest value needed (at least), and those configured.
    pub needed: i32,
    pub have: i32,
    pub overflows: u64,
}

impl Finding {
    /// Bits to add to the datapath's `total_bits` (at least 1).
    pub fn short_by(&self) -> i32 {
        (self.needed - self.have).max(1)
    }
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "datapath `{}` overflows {} time(s) on this scene and camera: it needs at least {} integer bits and has {} ({} short); widen datapath.{}.total_bits by {} (e.g. --set datapath.{}.total_bits=…), move the camera's near plane out or keep camera.fit_depth on; --allow-overflow renders anyway",
            self.datapath,
            self.overflows,
            self.needed,
            self.have,
            self.short_by(),
            self.datapath,
            self.short_by(),
            self.datapath,
        )
    }
}

/// The findings of a finished render's range analysis.
pub fn findings(report: &BTreeMap<String, DatapathReport>, arch: &ArchConfig) -> Vec<Finding> {
    report
        .iter()
        .filter(|(name, r)| r.counters.overflows > 0 && !by_design(name, arch))
        .map(|(name, r)| Finding {
            datapath: name.clone(),
            needed: r
                .int_bits_needed
                .unwrap_or(r.int_bits + 1)
                .max(r.int_bits + 1),
            have: r.int_bits,
            overflows: r.counters.overflows,
        })
        .collect()
}

/// The image size of the probe for a W×H scene: the longer side [`PROBE_SIZE`], the aspect
/// kept, never enlarged.
pub fn probe_size(w: u32, h: u32) -> (u32, u32) {
    let side = w.max(h).max(1);
    if side <= PROBE_SIZE {
        return (w, h);
    }
    let f = |v: u32| ((v as u64 * PROBE_SIZE as u64).div_ceil(side as u64) as u32).max(1);
    (f(w), f(h))
}

/// Renders `small` (the scene at [`probe_size`]) with the bit-true model and returns its
/// findings.
pub fn probe(small: &Scene, arch: &ArchConfig) -> Result<Vec<Finding>, FxError> {
    Ok(findings(&crate::render(small, arch)?.fixed_point, arch))
}
