//! An estimate of an architecture's silicon cost, so that "narrower" and "more lanes" have a
//! price next to their cycles and error. It is an estimate in gate equivalents (GE, the area
//! of a two-input NAND), built from the datapath word lengths and the cycle section's unit
//! counts: adders ∝ bits, multipliers ∝ the product of their operand bits, LUTs (ROM) ∝
//! entries × entry bits, SRAM ∝ bits (links, the node stack, the texel cache and tags, the
//! frame-buffer tile buffer), replicated per lane and per pipeline. The coefficients are data
//! (`area:` in the architecture file); the per-unit operator counts and the anchors are in
//! docs/ARCHITECTURES.md, "Area". Off-chip memory is not counted.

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

/// The estimate: total and per unit, in kGE (thousands of gate equivalents).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Area {
    /// Everything on chip, kGE.
    pub total_kge: f64,
    /// Per unit (summed over lanes and pipelines), kGE.
    pub breakdown: BTreeMap<&'static str, f64>,
}

fn lut_bits(l: &LutConfig) -> f64 {
    let entries = (1u64 << l.index_bits) + u64::from(l.interpolate);
    entries as f64 * f64::from(l.entry_bits)
}

/// The area of `arch`.
pub fn estimate(arch: &ArchConfig) -> Area {
    let k = &arch.area;
    let d = &arch.datapath;
    let c = &arch.cycle;
    let u = &c.units;
    let bits = |f: &vv_fixed::QFormat| f64::from(f.total_bits);
    let add = |n: f64, w: f64| n * w * k.adder_ge_per_bit;
    let mul = |n: f64, a: f64, b: f64| n * a * b * k.multiplier_ge_per_bit2;
    let sram = |b: f64| b * k.sram_ge_per_bit;
    let reg = |b: f64| b * k.register_ge_per_bit;
    let rom = |b: f64| b * k.rom_ge_per_bit;
    let (cw, pw) = (bits(&d.coeff), bits(&d.pert));
    let p = f64::from(c.pipelines);
    let mut b: BTreeMap<&'static str, f64> = BTreeMap::new();
    // Setup: one 4×4 transform engine (16 multipliers, 12 adders of the coefficient width).
    b.insert("setup", mul(16.0, cw, cw) + add(12.0, cw));
    // Subdivision: one adder per coefficient update per cycle (shifts are wires); centre
    // evaluators: c₀ + Σ f·w⁴·max(cᵢ, 0)³, three multipliers and an adder each; the stack.
    let s = &u.subdivision;
    b.insert(
        "subdivision",
        p * (add(f64::from(s.coeff_updates_per_cycle), cw)
            + f64::from(s.centre_evals_per_cycle) * (mul(3.0, pw, pw) + add(1.0, cw))
            + sram(f64::from(s.stack_words) * cw)),
    );
    // Evaluator, per lane: the interval bound (lo and hi: 12 adders of the coefficient width)
    // and the perturbation unit (max(q, 0)³ and f·w⁴: three multipliers of the mantissa).
    b.insert(
        "evaluator",
        p * f64::from(u.evaluator.lanes) * (add(12.0, cw) + mul(3.0, pw, pw)),
    );
    // Texture: address generation (3 multipliers and 3 adders of the coordinate width, LOD
    // from the log2 unit), per tap a weight × texel multiplier per channel and an adder, the
    // cache data and tags (32 bits a line).
    let t = &u.texture;
    let (tc, tx, tw) = (bits(&d.texcoord), bits(&d.texel), bits(&d.weight));
    let cache_bits = f64::from(t.cache_lines)
        * (f64::from(t.cache_line_texels) * f64::from(t.texel_bytes) * 8.0 + 32.0);
    b.insert(
        "texture",
        p * (mul(3.0, tc, tc)
            + add(3.0, tc)
            + f64::from(t.taps_per_cycle) * (mul(3.0, tw, tx) + add(3.0, tx))
            + sram(cache_bits)),
    );
    // Shader: a Phong datapath (N·L, R·V, the specular power and the colour sums: 15
    // multipliers and 12 adders of the colour width), one per cycles_per_hit.
    let cw_col = bits(&d.colour);
    b.insert(
        "shader",
        p * (mul(15.0, cw_col, cw_col) + add(12.0, cw_col)) / f64::from(u.shader.cycles_per_hit),
    );
    // Accumulator: eq. (4) (reciprocal LUT, 2 multipliers and 2 adders of the depth width),
    // eq. (3.1) (exp2 LUT, ΔZ·σ multiplier, colour·P·T: 6 multipliers of the colour width,
    // 4 adders), its pipeline registers, the tile buffer.
    let a = &u.accumulator;
    let dw = bits(&d.depth);
    let tile_px = f64::from(c.tile_size) * f64::from(c.tile_size);
    b.insert(
        "accumulator",
        p * (rom(lut_bits(&d.recip_lut) + lut_bits(&d.exp2_lut))
            + mul(2.0, dw, dw)
            + add(2.0, dw)
            + mul(1.0, dw, bits(&d.sigma))
            + mul(6.0, cw_col, bits(&d.transparency))
            + add(4.0, cw_col)
            + reg(f64::from(a.latency) * (4.0 * cw_col + bits(&d.transparency)))
            + sram(
                f64::from(a.tile_buffer_tiles) * tile_px * f64::from(a.pixel_state_bytes) * 8.0,
            )),
    );
    // Links: their capacity in words of the coefficient width.
    let words: f64 = c
        .links
        .all()
        .iter()
        .map(|(_, l)| f64::from(l.capacity))
        .sum();
    b.insert("links", p * sram(words * cw));
    for v in b.values_mut() {
        *v /= 1000.0;
    }
    Area {
        total_kge: b.values().sum(),
        breakdown: b,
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
        // Evaluator: 4 lanes × (12 × 32 adder bits + 3 × 16 × 16 multiplier bit products).
        assert_eq!(
            e.breakdown["evaluator"],
            4.0 * (12.0 * 32.0 + 3.0 * 256.0) / 1000.0
        );
        // Setup: 16 × 32 × 32 + 12 × 32.
        assert_eq!(e.breakdown["setup"], (16.0 * 1024.0 + 12.0 * 32.0) / 1000.0);
        // Links: 4 links of 1024 words, 32 + 2·128 + 5·16 + 4 (tile request) words, × 32 bits.
        let words = 3.0 * 1024.0 + 64.0 + 2.0 * 128.0 + 32.0 + 16.0 * 4.0 + 4.0;
        assert_eq!(e.breakdown["links"], words * 32.0 / 1000.0);
        let sum: f64 = e.breakdown.values().sum();
        assert!((e.total_kge - sum).abs() < 1e-9);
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
