//! An estimate of an architecture's silicon cost, so that "narrower" and "more lanes" have a
//! price next to their cycles and error. It is an estimate in gate equivalents (GE, the area
//! of a two-input NAND), built from the datapath word lengths and the cycle section's unit
//! counts: adders ∝ bits, multipliers ∝ the product of their operand bits, LUTs (ROM) ∝
//! entries × entry bits, SRAM ∝ bits (links, the node stack, the texel cache and tags, the
//! frame-buffer tile buffer), replicated per lane and per pipeline. Every item of the
//! inventory belongs to a unit and, where it produces or holds one word, to that datapath of
//! the arch file's `datapath` section, so the estimate is given per unit and per datapath,
//! and a test fails when a datapath of the file has no area. The coefficients are data
//! (`area:` in the architecture file); the operator counts per unit and datapath and the
//! anchors are in docs/ARCHITECTURES.md, "Area". Off-chip memory is not counted.

use crate::arch::ArchConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use vv_fixed::lut::LutConfig;

/// Gate equivalents per bit of each kind of hardware.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AreaCoefficients {
    /// A ripple-carry adder bit (one full adder).
    pub adder_ge_per_bit: f64,
    /// An array multiplier, per product of operand bits (one full adder and an AND gate).
    pub multiplier_ge_per_bit2: f64,
    /// A register bit (a flip-flop).
    pub register_ge_per_bit: f64,
    /// An SRAM bit, periphery included.
    pub sram_ge_per_bit: f64,
    /// A ROM (LUT) bit.
    pub rom_ge_per_bit: f64,
}

impl Default for AreaCoefficients {
    fn default() -> Self {
        AreaCoefficients {
            adder_ge_per_bit: 7.0,
            multiplier_ge_per_bit2: 8.0,
            register_ge_per_bit: 5.0,
            sram_ge_per_bit: 1.5,
            rom_ge_per_bit: 0.5,
        }
    }
}

impl AreaCoefficients {
    /// Every coefficient must be finite and ≥ 0; the error names the field.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (name, v) in [
            ("adder_ge_per_bit", self.adder_ge_per_bit),
            ("multiplier_ge_per_bit2", self.multiplier_ge_per_bit2),
            ("register_ge_per_bit", self.register_ge_per_bit),
            ("sram_ge_per_bit", self.sram_ge_per_bit),
            ("rom_ge_per_bit", self.rom_ge_per_bit),
        ] {
            if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                return Err((name, format!("must be in 0..=1e6, got {v}")));
            }
        }
        Ok(())
    }
}

/// The estimate: total, per unit and per datapath, in kGE (thousands of gate equivalents).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Area {
    /// Everything on chip, kGE.
    pub total_kge: f64,
    /// Per unit (summed over lanes and pipelines), kGE.
    pub breakdown: BTreeMap<&'static str, f64>,
    /// Per entry of the arch file's `datapath` section that is a format or a function unit
    /// (summed over the units, lanes and pipelines that hold it), kGE: the operators whose
    /// result is that word, the ROM of that table. Storage that holds no one word (the texel
    /// cache, the tile buffer, the links) is in `breakdown` only.
    pub datapaths: BTreeMap<&'static str, f64>,
}

fn lut_bits(l: &LutConfig) -> f64 {
    let entries = (1u64 << l.index_bits) + u64::from(l.interpolate);
    entries as f64 * f64::from(l.entry_bits)
}

/// Width of a pixel coordinate operand (x + ½ for images up to 4096 pixels a side).
const PIXEL_BITS: f64 = 13.0;

/// The inventory being built: (unit, datapath, GE) per item.
struct Inventory<'a> {
    k: &'a AreaCoefficients,
    items: Vec<(&'static str, Option<&'static str>, f64)>,
    /// Replication of the unit being counted (pipelines, lanes, ÷ cycles per item).
    rep: f64,
    unit: &'static str,
}

impl Inventory<'_> {
    fn put(&mut self, dp: Option<&'static str>, ge: f64) {
        self.items.push((self.unit, dp, self.rep * ge));
    }
    /// `n` adders of `w` bits producing datapath `dp`.
    fn add(&mut self, dp: &'static str, n: f64, w: f64) {
        self.put(Some(dp), n * w * self.k.adder_ge_per_bit);
    }
    /// `n` multipliers of `a` × `b` bits producing datapath `dp`.
    fn mul(&mut self, dp: &'static str, n: f64, a: f64, b: f64) {
        self.put(Some(dp), n * a * b * self.k.multiplier_ge_per_bit2);
    }
    fn rom(&mut self, dp: &'static str, bits: f64) {
        self.put(Some(dp), bits * self.k.rom_ge_per_bit);
    }
    fn reg(&mut self, dp: &'static str, bits: f64) {
        self.put(Some(dp), bits * self.k.register_ge_per_bit);
    }
    fn sram(&mut self, dp: Option<&'static str>, bits: f64) {
        self.put(dp, bits * self.k.sram_ge_per_bit);
    }
    /// A LUT function unit: its table (ROM, datapath `lut`) and its interpolation (one
    /// multiplier entry_bits × w and one adder of the output `out`, of width w).
    fn lut_unit(&mut self, lut_name: &'static str, l: &LutConfig, out: &'static str, w: f64) {
        self.rom(lut_name, lut_bits(l));
        if l.interpolate {
            self.mul(out, 1.0, f64::from(l.entry_bits), w);
        }
        self.add(out, 1.0, w);
    }
}

/// The area of `arch`.
pub fn estimate(arch: &ArchConfig) -> Area {
    let d = &arch.datapath;
    let c = &arch.cycle;
    let u = &c.units;
    let bits = |f: &vv_fixed::QFormat| f64::from(f.total_bits);
    let (cw, pw) = (bits(&d.coeff), bits(&d.pert));
    let p = f64::from(c.pipelines);
    let mut inv = Inventory {
        k: &arch.area,
        items: Vec::new(),
        rep: 1.0,
        unit: "setup",
    };
    // Setup: one 4×4 transform engine (16 multipliers, 12 adders of the coefficient width).
    inv.mul("coeff", 16.0, cw, cw);
    inv.add("coeff", 12.0, cw);
    // Subdivision: one adder per coefficient update per cycle (shifts are wires); centre
    // evaluators: c₀ + Σ f·w⁴·max(cᵢ, 0)³, three mantissa multipliers and a freeform adder
    // each; the node stack (coefficient words).
    let s = &u.subdivision;
    (inv.unit, inv.rep) = ("subdivision", p);
    inv.add("coeff", f64::from(s.coeff_updates_per_cycle), cw);
    let ce = f64::from(s.centre_evals_per_cycle);
    inv.mul("pert", 3.0 * ce, pw, pw);
    inv.add("freeform", ce, bits(&d.freeform));
    inv.sram(Some("coeff"), f64::from(s.stack_words) * cw);
    // Evaluator, per lane: the interval bound (lo and hi: 12 adders of the bounds word), the
    // perturbation unit (max(q, 0)³ and f·w⁴: three multipliers of the mantissa) and the
    // alignment of its term into q₀'s range (2 adders of pert_align).
    (inv.unit, inv.rep) = ("evaluator", p * f64::from(u.evaluator.lanes));
    inv.add("bounds", 12.0, bits(&d.bounds));
    inv.mul("pert", 3.0, pw, pw);
    inv.add("pert_align", 2.0, bits(&d.pert_align));
    // Its w unit, one per pipeline (it runs once per node, not per lane): the w row held in
    // 4 registers; g over the node (3 multipliers of the w row
    // by the node's box coordinates, priced at w_row × w_row, and 4 adders); w⁴ at both
    // ends (a divider priced as one multiplier and two squarings each: 6 multipliers of
    // w4); fᵢ·w⁴ at both ends (2 multipliers pert_factor × w4).
    let (wr, w4w, pf) = (bits(&d.w_row), bits(&d.w4), bits(&d.pert_factor));
    inv.rep = p;
    inv.reg("w_row", 4.0 * wr);
    inv.mul("w_row", 3.0, wr, wr);
    inv.add("w_row", 4.0, wr);
    inv.mul("w4", 6.0, w4w, w4w);
    inv.mul("pert_factor", 2.0, pf, w4w);
    // Texture unit.
    let t = &u.texture;
    (inv.unit, inv.rep) = ("texture", p);
    let (tc, tx, tw, tp) = (
        bits(&d.texcoord),
        bits(&d.texel),
        bits(&d.weight),
        bits(&d.texpos),
    );
    let dw = bits(&d.depth);
    // Address: t = e + d·(r₀ + sx·r_x + sy·r_y) per axis: 2 pixel × texpos and 1 depth ×
    // texpos multipliers, 3 adders; layered coordinates (t + 1)/2 and the bilinear split
    // c·n − ½: 5 texcoord adders.
    inv.mul("texpos", 6.0, PIXEL_BITS, tp);
    inv.mul("texpos", 3.0, dw, tp);
    inv.add("texpos", 9.0, tp);
    inv.add("texcoord", 5.0, tc);
    // The polar converter (spherical parameterisation): a vectoring CORDIC unrolled twice
    // (2 × iterations stages of two sph_vec adders and one sph_angle adder, the angle table
    // in ROM), the constant multiplies by 1/K (sph_vec × sph_vec).
    let (sv, sa) = (bits(&d.sph_vec), bits(&d.sph_angle));
    let n = f64::from(d.sph_cordic.iterations);
    inv.add("sph_vec", 2.0 * 2.0 * n, sv);
    inv.add("sph_angle", 2.0 * n, sa);
    inv.rom("sph_cordic", n * sa);
    inv.mul("sph_vec", 2.0, sv, sv);
    // LOD: the log2 unit (log2_lut), its sum with the texture's constant, the clamp into lod.
    let l2 = bits(&d.log2);
    inv.lut_unit("log2_lut", &d.log2_lut, "log2", l2);
    inv.add("log2", 1.0, l2);
    inv.add("lod", 1.0, bits(&d.lod));
    // Filter, per tap: a weight × texel multiplier per channel and an adder, 1 − t.
    let taps = f64::from(t.taps_per_cycle);
    inv.mul("texel", 3.0 * taps, tw, tx);
    inv.add("texel", 3.0 * taps, tx);
    inv.add("weight", taps, tw);
    // Medium: mean = (R+G+B)·⅓ and 1 − mean (opac), σ = density·opac and Σσ (extinction),
    // colour∘texel (colour), Σσ·colour (wcolour), 1/Σσ (reciprocal unit on recip_lut into
    // sigma_recip), the weighted colour (colour), σ₂ = Σσ·(1/ln 2) (sigma).
    let (op, ex, wc, sr, col) = (
        bits(&d.opac),
        bits(&d.extinction),
        bits(&d.wcolour),
        bits(&d.sigma_recip),
        bits(&d.colour),
    );
    inv.mul("opac", 1.0, tx + 2.0, op);
    inv.add("opac", 3.0, op);
    inv.mul("extinction", 1.0, ex, op);
    inv.add("extinction", 1.0, ex);
    inv.mul("colour", 3.0, col, tx);
    inv.mul("wcolour", 3.0, ex, col);
    inv.add("wcolour", 3.0, wc);
    inv.lut_unit("recip_lut", &d.recip_lut, "sigma_recip", sr);
    inv.mul("colour", 3.0, wc, sr);
    inv.mul("sigma", 1.0, ex, bits(&d.sigma));
    // The texel cache's data and tags (32 bits a line).
    let cache_bits = f64::from(t.cache_lines)
        * (f64::from(t.cache_line_texels) * f64::from(t.texel_bytes) * 8.0 + 32.0);
    inv.sram(None, cache_bits);
    // Shader, one per cycles_per_hit: the gradient at the hit (A·u + b/2: 9 coefficient ×
    // depth multipliers; the w⁻⁴ / 3fᵢqᵢ² weights: 4 grad × shade_pert; Kᵀ·G: 12 grad ×
    // normal; 16 grad adders), the mantissa unit (4 shade_pert squarers/multipliers, 2
    // adders), three normalisations and the dot products (18 normal multipliers, 15 adders),
    // the 1/√x unit, the pixel ray and point-light vector (shade_pos), the specular power
    // (log2 and exp2 units, shininess × log2: spec_log), the Phong sums (12 colour × normal
    // multipliers, 15 colour adders).
    (inv.unit, inv.rep) = ("shader", p / f64::from(u.shader.cycles_per_hit));
    let (gr, sp, nw, sl, spos) = (
        bits(&d.grad),
        bits(&d.shade_pert),
        bits(&d.normal),
        bits(&d.spec_log),
        bits(&d.shade_pos),
    );
    inv.mul("grad", 9.0, cw, dw);
    inv.mul("grad", 4.0, gr, sp);
    inv.mul("grad", 12.0, gr, nw);
    inv.add("grad", 16.0, gr);
    inv.mul("shade_pert", 4.0, sp, sp);
    inv.add("shade_pert", 2.0, sp);
    inv.mul("normal", 18.0, nw, nw);
    inv.add("normal", 15.0, nw);
    inv.mul("normal", 9.0, nw, bits(&d.rsqrt));
    inv.lut_unit("rsqrt_lut", &d.rsqrt_lut, "rsqrt", bits(&d.rsqrt));
    inv.mul("shade_pos", 6.0, PIXEL_BITS, spos);
    inv.mul("shade_pos", 3.0, dw, spos);
    inv.add("shade_pos", 9.0, spos);
    inv.lut_unit("log2_lut", &d.log2_lut, "spec_log", sl);
    inv.mul("spec_log", 1.0, sl, sl);
    inv.lut_unit("exp2_lut", &d.exp2_lut, "normal", nw);
    inv.mul("colour", 12.0, col, nw);
    inv.add("colour", 15.0, col);
    // Accumulator: eq. (4) (the reciprocal unit into recip, 2 depth multipliers and 2
    // adders), eq. (3.1) (ΔZ·σ₂ into exp_arg and its negation, the exp2 unit into transparency, T·2^(−x),
    // P = 1 − 2^(−x) and P·T into opacity, colour·P·T: 6 colour × transparency multipliers,
    // 4 adders), its pipeline registers, the tile buffer.
    let a = &u.accumulator;
    (inv.unit, inv.rep) = ("accumulator", p);
    let (tr, opw) = (bits(&d.transparency), bits(&d.opacity));
    inv.lut_unit("recip_lut", &d.recip_lut, "recip", bits(&d.recip));
    inv.mul("depth", 2.0, dw, dw);
    inv.add("depth", 2.0, dw);
    inv.mul("exp_arg", 1.0, dw, bits(&d.sigma));
    inv.add("exp_arg", 1.0, bits(&d.exp_arg));
    inv.lut_unit("exp2_lut", &d.exp2_lut, "transparency", tr);
    inv.mul("transparency", 1.0, tr, tr);
    inv.add("opacity", 1.0, opw);
    inv.mul("opacity", 1.0, opw, tr);
    inv.mul("colour", 6.0, col, tr);
    inv.add("colour", 4.0, col);
    inv.reg("colour", f64::from(a.latency) * 4.0 * col);
    inv.reg("transparency", f64::from(a.latency) * tr);
    let tile_px = f64::from(c.tile_size) * f64::from(c.tile_size);
    inv.sram(
        None,
        f64::from(a.tile_buffer_tiles) * tile_px * f64::from(a.pixel_state_bytes) * 8.0,
    );
    // Links: their capacity in words of the coefficient width.
    let words: f64 = c
        .links
        .all()
        .iter()
        .map(|(_, l)| f64::from(l.capacity))
        .sum();
    (inv.unit, inv.rep) = ("links", p);
    inv.sram(None, words * cw);
    let mut breakdown: BTreeMap<&'static str, f64> = BTreeMap::new();
    let mut datapaths: BTreeMap<&'static str, f64> = BTreeMap::new();
    for (unit, dp, ge) in inv.items {
        *breakdown.entry(unit).or_default() += ge / 1000.0;
        if let Some(dp) = dp {
            *datapaths.entry(dp).or_default() += ge / 1000.0;
        }
    }
    Area {
        total_kge: breakdown.values().sum(),
        breakdown,
        datapaths,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_computed_architecture() {
        let mut a = ArchConfig::baseline();
        // Unit coefficients make the estimate a count of bits and bit products.
        a.area = AreaCoefficients {
            adder_ge_per_bit: 1.0,
            multiplier_ge_per_bit2: 1.0,
            register_ge_per_bit: 1.0,
            sram_ge_per_bit: 1.0,
            rom_ge_per_bit: 1.0,
        };
        let e = estimate(&a);
        // Evaluator: 4 lanes × (12 × 38 bounds adder bits + 3 × 16 × 16 multiplier bit
        // products + 2 × 38 pert_align adder bits) + one w unit: 4 × 32 w_row register bits,
        // 3 × 32 × 32 + 4 × 32 w_row, 6 × 24 × 24 w4, 2 × 16 × 24 pert_factor.
        let w_unit = 4.0 * 32.0 + 3.0 * 1024.0 + 4.0 * 32.0 + 6.0 * 576.0 + 2.0 * 384.0;
        assert_eq!(
            e.breakdown["evaluator"],
            (4.0 * (12.0 * 38.0 + 3.0 * 256.0 + 2.0 * 38.0) + w_unit) / 1000.0
        );
        assert_eq!(e.datapaths["w4"], 6.0 * 576.0 / 1000.0);
        // The polar converter: 18 iterations × (4 × 40 sph_vec + 2 × 25 sph_angle adder bits)
        // and 2 multipliers 40 × 40; the table 18 × 25 ROM bits.
        assert_eq!(
            e.datapaths["sph_vec"],
            (18.0 * 4.0 * 40.0 + 2.0 * 1600.0) / 1000.0
        );
        assert_eq!(e.datapaths["sph_angle"], 18.0 * 2.0 * 25.0 / 1000.0);
        assert_eq!(e.datapaths["sph_cordic"], 18.0 * 25.0 / 1000.0);
        // The log2 table twice (LOD and specular power): 2 × 1025 × 24 ROM bits.
        assert_eq!(e.datapaths["log2_lut"], 2.0 * 1025.0 * 24.0 / 1000.0);
        // Setup: 16 × 32 × 32 + 12 × 32.
        assert_eq!(e.breakdown["setup"], (16.0 * 1024.0 + 12.0 * 32.0) / 1000.0);
        // Links: 4 links of 1024 words, 32 + 2·128 + 5·16 + 4 (tile request) words, × 32 bits.
        let words = 3.0 * 1024.0 + 64.0 + 2.0 * 128.0 + 32.0 + 16.0 * 4.0 + 4.0;
        assert_eq!(e.breakdown["links"], words * 32.0 / 1000.0);
        let sum: f64 = e.breakdown.values().sum();
        assert!((e.total_kge - sum).abs() < 1e-9);
        // The datapaths hold everything but the storage of no one word.
        let dps: f64 = e.datapaths.values().sum();
        assert!(dps < e.total_kge && dps > 0.0, "{dps} of {}", e.total_kge);
    }

    /// The entries of the arch file's `datapath` section that are datapaths: formats and
    /// function units (RON maps), not the scalar switches.
    fn arch_datapaths(a: &ArchConfig) -> Vec<String> {
        let v = serde_json::to_value(a.datapath).unwrap();
        v.as_object()
            .unwrap()
            .iter()
            .filter(|(_, x)| x.is_object())
            .map(|(k, _)| k.clone())
            .collect()
    }

    /// Every datapath of the architecture file is in the area model: walking the section,
    /// each format and function unit has an area.
    #[test]
    fn every_arch_datapath_has_an_area() {
        let a = ArchConfig::baseline();
        let e = estimate(&a);
        let names = arch_datapaths(&a);
        assert!(names.len() >= 35, "{names:?}");
        let missing: Vec<&String> = names
            .iter()
            .filter(|n| !e.datapaths.get(n.as_str()).is_some_and(|&v| v > 0.0))
            .collect();
        assert!(missing.is_empty(), "datapaths without area: {missing:?}");
        // And nothing else: every entry of the model is a datapath of the file.
        for k in e.datapaths.keys() {
            assert!(names.iter().any(|n| n == k), "{k} is not in the arch file");
        }
    }

    /// Widening any word (one more integer bit), a table (one more entry bit) or the polar
    /// converter (one more iteration) costs area, in its own entry and in the total.
    #[test]
    fn widening_any_datapath_costs_area() {
        let a = ArchConfig::baseline();
        let base = estimate(&a);
        for name in arch_datapaths(&a) {
            let mut v = serde_json::to_value(a.datapath).unwrap();
            let f = v.get_mut(&name).unwrap();
            for key in ["total_bits", "entry_bits", "iterations"] {
                if let Some(x) = f.get_mut(key) {
                    *x = (x.as_u64().unwrap() + 1).into();
                }
            }
            let mut w = a.clone();
            w.datapath = serde_json::from_value(v).unwrap();
            assert_ne!(w.datapath, a.datapath, "{name}");
            let e = estimate(&w);
            assert!(
                e.datapaths[name.as_str()] > base.datapaths[name.as_str()],
                "{name}: {} vs {}",
                e.datapaths[name.as_str()],
                base.datapaths[name.as_str()]
            );
            assert!(e.total_kge > base.total_kge, "{name}");
        }
    }

    #[test]
    fn more_hardware_costs_more_and_narrower_words_cost_less() {
        let base = estimate(&ArchConfig::baseline());
        let mut a = ArchConfig::baseline();
        a.cycle.units.evaluator.lanes *= 2;
        assert!(estimate(&a).breakdown["evaluator"] > base.breakdown["evaluator"]);
        let mut a = ArchConfig::baseline();
        a.cycle.pipelines = 2;
        let two = estimate(&a);
        assert!(two.total_kge > 1.9 * base.total_kge - base.breakdown["setup"]);
        let narrow = estimate(&ArchConfig::narrow());
        assert!(narrow.breakdown["evaluator"] < base.breakdown["evaluator"]);
        assert!(narrow.total_kge < base.total_kge);
    }
}
