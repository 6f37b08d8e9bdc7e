//! The architecture config: what a hardware architect edits to explore word lengths.
//!
//! A file is `ArchConfig { datapath, algorithm }`; later work adds cycle-model sections
//! (lanes, FIFOs, caches) beside them, so every section is its own struct and unknown keys
//! are rejected everywhere (a misspelt key must never silently keep a default).
//!
//! Formats are read *unvalidated* (through a serde mirror of `QFormat`) and checked here,
//! so that a bad width is reported with its field path and line, exactly like a bad scene
//! field, through `vv_scene::locate_error`. A format that cannot hold what its datapath must
//! hold (1.0 in the transparency word, ε above zero, an integer bit in the coefficients) is
//! an error at load time rather than a picture that is silently wrong.

use crate::timing::CycleConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;
use vv_fixed::cordic::CordicConfig;
use vv_fixed::lut::LutConfig;
use vv_fixed::{Overflow, QFormat, Rounding};
use vv_ref::GoldenConfig;
use vv_scene::{Invalid, SceneError, Seg};

/// The shipped baseline (visually lossless) architecture, the default of the CLI.
pub const BASELINE_RON: &str = include_str!("../../../configs/arch/baseline.ron");
/// The shipped narrow (visibly lossy) architecture.
pub const NARROW_RON: &str = include_str!("../../../configs/arch/narrow.ron");

/// Serde mirror of `QFormat` that skips its validating `TryFrom`, so that validation can
/// name the field.
#[derive(Serialize, Deserialize)]
#[serde(remote = "QFormat", deny_unknown_fields)]
struct QFormatUnchecked {
    total_bits: u8,
    frac_bits: i8,
    signed: bool,
    rounding: Rounding,
    overflow: Overflow,
}

/// A whole arch file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArchConfig {
    pub datapath: DatapathConfig,
    /// Algorithm parameters shared with the float golden model.
    #[serde(default)]
    pub algorithm: GoldenConfig,
    /// Timing of the cycle model (never changes a pixel).
    #[serde(default)]
    pub cycle: CycleConfig,
    /// Coefficients of the area estimate (`crate::area`).
    #[serde(default)]
    pub area: crate::area::AreaCoefficients,
}

/// Word lengths and function units of the pipeline's datapaths (docs/FIXED_POINT.md,
/// "Datapaths of the pipeline", says what each holds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatapathConfig {
    /// Local quadric coefficients A, b, c (block floating point: the raw word is what counts).
    #[serde(with = "QFormatUnchecked")]
    pub coeff: QFormat,
    /// Headroom kept above the largest coefficient by renormalisation (bits).
    pub coeff_guard_bits: u8,
    /// Per-node renormalisation (block floating point) of the coefficients.
    pub renormalise: bool,
    /// Mantissas of the perturbation unit: max(q,0)³ and its product with fᵢ·w⁴, as m·2^e,
    /// m ∈ [½, 1).
    #[serde(with = "QFormatUnchecked")]
    pub pert: QFormat,
    /// The w unit: the camera's w row in root-local coordinates, entries in (−1, 1) at a
    /// block exponent (host setup; its rounding mode is the quantisation's).
    #[serde(with = "QFormatUnchecked")]
    pub w_row: QFormat,
    /// The w unit: mantissas m ∈ [½, 1) of g over a node, of w = 1/g (a divider), w² and w⁴,
    /// rounded outward.
    #[serde(with = "QFormatUnchecked")]
    pub w4: QFormat,
    /// The perturbation factor unit: mantissas m ∈ [½, 1) of |fᵢ| (host setup, rounded down
    /// and up) and of fᵢ·w⁴, rounded outward.
    #[serde(with = "QFormatUnchecked")]
    pub pert_factor: QFormat,
    /// The final decision of a pixel ray (its finest depth cell) takes the nominal range of
    /// the coefficient words instead of the range widened by the error register.
    pub nominal_final: bool,
    /// The interval adders lo/hi of each quadric (rounded outward into this word).
    #[serde(with = "QFormatUnchecked")]
    pub bounds: QFormat,
    /// Perturbation terms aligned into the base quadric's scale and their sums with its
    /// range (rounded outward).
    #[serde(with = "QFormatUnchecked")]
    pub pert_align: QFormat,
    /// F at a node centre (the leaf's inside weighting; rounded in the word's mode).
    #[serde(with = "QFormatUnchecked")]
    pub freeform: QFormat,
    /// Eye depth d (eq. 4), its numerator and denominator, and the segment length ΔZ.
    #[serde(with = "QFormatUnchecked")]
    pub depth: QFormat,
    /// Output of the reciprocal unit (1 / denominator of eq. 4).
    #[serde(with = "QFormatUnchecked")]
    pub recip: QFormat,
    pub recip_lut: LutConfig,
    /// Extinction σ₂ = σ / ln 2 per world unit.
    #[serde(with = "QFormatUnchecked")]
    pub sigma: QFormat,
    /// Exponent ΔZ·σ₂ fed (negated) to the exp2 unit.
    #[serde(with = "QFormatUnchecked")]
    pub exp_arg: QFormat,
    pub exp2_lut: LutConfig,
    /// Transparency T and a segment's 2^(−ΔZ·σ₂).
    #[serde(with = "QFormatUnchecked")]
    pub transparency: QFormat,
    /// Segment opacity P = 1 − 2^(−ΔZ·σ₂).
    #[serde(with = "QFormatUnchecked")]
    pub opacity: QFormat,
    /// Colours: medium and shaded colours, the products colour·P·T and the accumulator C.
    #[serde(with = "QFormatUnchecked")]
    pub colour: QFormat,
    /// Texture coordinates (u, v, w) ∈ [0, 1).
    #[serde(with = "QFormatUnchecked")]
    pub texcoord: QFormat,
    /// Level of detail (its fraction is the trilinear blend weight).
    #[serde(with = "QFormatUnchecked")]
    pub lod: QFormat,
    /// Texels of the MIP pyramid and the filtered texture value.
    #[serde(with = "QFormatUnchecked")]
    pub texel: QFormat,
    /// Bilinear / trilinear filter weights.
    #[serde(with = "QFormatUnchecked")]
    pub weight: QFormat,
    // Texture, medium and shader words (docs/FIXED_POINT.md, "Texture, medium and shader").
    /// Texture-space position of a segment's midpoint and the texture-space ray direction per
    /// unit eye depth.
    #[serde(with = "QFormatUnchecked")]
    pub texpos: QFormat,
    /// Output of the log2 unit: log2 of the segment length and the LOD sum before clamping.
    #[serde(with = "QFormatUnchecked")]
    pub log2: QFormat,
    /// Table of the log2 units (LOD, specular power).
    pub log2_lut: LutConfig,
    /// Extinction σ per world unit: a material's density, σᵢ = density·opac and Σσᵢ.
    #[serde(with = "QFormatUnchecked")]
    pub extinction: QFormat,
    /// Texel mean (R+G+B)/3 and the opacity taken from it.
    #[serde(with = "QFormatUnchecked")]
    pub opac: QFormat,
    /// Density-weighted colour sum Σσᵢ·colourᵢ of overlapping media.
    #[serde(with = "QFormatUnchecked")]
    pub wcolour: QFormat,
    /// 1/Σσ (reciprocal unit with the recip_lut table), for the density-weighted colour.
    #[serde(with = "QFormatUnchecked")]
    pub sigma_recip: QFormat,
    /// Shader: gradient of the root-local quadrics at the hit, the perturbation-weighted
    /// sum and its transform to world space.
    #[serde(with = "QFormatUnchecked")]
    pub grad: QFormat,
    /// Shader: mantissas m ∈ [½, 1) of the block-floating scale factors (w⁻⁴ and 3fᵢqᵢ²).
    #[serde(with = "QFormatUnchecked")]
    pub shade_pert: QFormat,
    /// Shader: vectors before and after normalisation (n, v, l, r) and their dot products.
    #[serde(with = "QFormatUnchecked")]
    pub normal: QFormat,
    /// Output of the 1/√x unit.
    #[serde(with = "QFormatUnchecked")]
    pub rsqrt: QFormat,
    pub rsqrt_lut: LutConfig,
    /// Shader: log2(r·v) and shininess·log2(r·v), fed to the shader's exp2 unit.
    #[serde(with = "QFormatUnchecked")]
    pub spec_log: QFormat,
    /// Shader: the pixel ray direction, the hit relative to the eye and the vector to a point
    /// light, in world units.
    #[serde(with = "QFormatUnchecked")]
    pub shade_pos: QFormat,
    /// Spherical texture parameterisation (the texture unit's polar converter: a vectoring
    /// CORDIC, run on (x, z) and then on (y, ρ)): its vector registers, the texture-space
    /// position requantised into them, ρ·K and ρ = ρ·K·(1/K) (docs/FIXED_POINT.md).
    #[serde(with = "QFormatUnchecked")]
    pub sph_vec: QFormat,
    /// The polar converter's angle register: a binary angle in turns (signed, no integer
    /// bit, wrapping), the longitude θ and the polar angle φ, and its table atan(2^−i)/2π.
    #[serde(with = "QFormatUnchecked")]
    pub sph_angle: QFormat,
    /// The polar converter's micro-rotations per vectoring.
    pub sph_cordic: CordicConfig,
}

impl ArchConfig {
    /// The built-in baseline.
    pub fn baseline() -> ArchConfig {
        ArchConfig::parse(BASELINE_RON, "<built-in baseline.ron>")
            .expect("the shipped baseline.ron is valid (tested)")
    }

    /// The shipped narrow architecture.
    pub fn narrow() -> ArchConfig {
        ArchConfig::parse(NARROW_RON, "<built-in narrow.ron>")
            .expect("the shipped narrow.ron is valid (tested)")
    }

    /// Reads, parses and validates an arch file.
    pub fn load(path: &Path) -> Result<ArchConfig, SceneError> {
        let src = vv_scene::input::read_text(path)?;
        ArchConfig::parse(&src, &path.display().to_string())
    }

    /// Parses and validates arch text; `file` names it in errors.
    pub fn parse(src: &str, file: &str) -> Result<ArchConfig, SceneError> {
        let cfg: ArchConfig = vv_scene::parse_ron(src, file)?;
        cfg.validate()
            .map_err(|e| vv_scene::locate_error(src, file, e))?;
        Ok(cfg)
    }

    /// This architecture with `PATH=VALUE` overrides applied in order (`--set`), validated
    /// (see [`crate::overrides`]).
    pub fn with_overrides<S: AsRef<str>>(
        &self,
        sets: &[S],
    ) -> Result<ArchConfig, crate::overrides::OverrideError> {
        crate::overrides::apply(self, sets)
    }

    /// Checks every field; the error carries the field path.
    pub fn validate(&self) -> Result<(), Invalid> {
        let d = &self.datapath;
        let fail = |path: &[&str], msg: String| {
            Err(Invalid {
                path: path.iter().map(|s| Seg::Field(s.to_string())).collect(),
                msg,
            })
        };
        let formats: [(&str, &QFormat); 33] = [
            ("coeff", &d.coeff),
            ("pert", &d.pert),
            ("w_row", &d.w_row),
            ("w4", &d.w4),
            ("pert_factor", &d.pert_factor),
            ("bounds", &d.bounds),
            ("pert_align", &d.pert_align),
            ("freeform", &d.freeform),
            ("depth", &d.depth),
            ("recip", &d.recip),
            ("sigma", &d.sigma),
            ("exp_arg", &d.exp_arg),
            ("transparency", &d.transparency),
            ("opacity", &d.opacity),
            ("colour", &d.colour),
            ("texcoord", &d.texcoord),
            ("lod", &d.lod),
            ("texel", &d.texel),
            ("weight", &d.weight),
            ("texpos", &d.texpos),
            ("log2", &d.log2),
            ("extinction", &d.extinction),
            ("opac", &d.opac),
            ("wcolour", &d.wcolour),
            ("sigma_recip", &d.sigma_recip),
            ("grad", &d.grad),
            ("shade_pert", &d.shade_pert),
            ("normal", &d.normal),
            ("rsqrt", &d.rsqrt),
            ("spec_log", &d.spec_log),
            ("shade_pos", &d.shade_pos),
            ("sph_vec", &d.sph_vec),
            ("sph_angle", &d.sph_angle),
        ];
        for (name, f) in formats {
            if let Err(e) = f.validate() {
                let field = if matches!(e, vv_fixed::FormatError::TotalBits(_)) {
                    "total_bits"
                } else {
                    "frac_bits"
                };
                return fail(&["datapath", name, field], e.to_string());
            }
        }
        let c = &d.coeff;
        if !c.signed {
            return fail(
                &["datapath", "coeff", "signed"],
                "quadric coefficients are signed".into(),
            );
        }
        if c.total_bits > 48 {
            return fail(
                &["datapath", "coeff", "total_bits"],
                format!("{} exceeds 48 (the evaluator model's limit)", c.total_bits),
            );
        }
        if c.int_bits() < 1 {
            return fail(
                &["datapath", "coeff", "frac_bits"],
                format!(
                    "the coefficient format has {} integer bits; at least 1 is needed",
                    c.int_bits()
                ),
            );
        }
        if d.coeff_guard_bits < 2 || d.coeff_guard_bits as i32 + 6 > c.total_bits as i32 {
            return fail(
                &["datapath", "coeff_guard_bits"],
                format!(
                    "{} must be in 2..={} (the coefficient word needs 6 bits besides the guard)",
                    d.coeff_guard_bits,
                    c.total_bits.saturating_sub(6).max(2)
                ),
            );
        }
        // Mantissas in [1/2, 1): the perturbation unit's, the w unit's, the factors'.
        for (name, p) in [
            ("pert", &d.pert),
            ("w4", &d.w4),
            ("pert_factor", &d.pert_factor),
        ] {
            if !(4..=30).contains(&p.frac_bits) {
                return fail(
                    &["datapath", name, "frac_bits"],
                    format!(
                        "mantissas in [1/2, 1) need 4..=30 fraction bits (got {})",
                        p.frac_bits
                    ),
                );
            }
            if p.int_bits() != 0 {
                return fail(
                    &["datapath", name, "total_bits"],
                    format!(
                        "a mantissa in [1/2, 1) has no integer bit: total_bits must equal frac_bits ({})",
                        p.frac_bits
                    ),
                );
            }
            if p.signed {
                return fail(
                    &["datapath", name, "signed"],
                    "mantissas are magnitudes (the sign of fᵢ is handled apart): signed must be false"
                        .into(),
                );
            }
            if p.rounding != Rounding::Truncate {
                return fail(
                    &["datapath", name, "rounding"],
                    "the mantissa unit rounds outward for the bound it computes (down for the centre value), whatever the mode: rounding must be Truncate".into(),
                );
            }
            if p.overflow != Overflow::Saturate {
                return fail(
                    &["datapath", name, "overflow"],
                    "a mantissa is renormalised into [1/2, 1) and cannot overflow: overflow must be Saturate".into(),
                );
            }
        }
        let w = &d.w_row;
        if !w.signed {
            return fail(
                &["datapath", "w_row", "signed"],
                "the w row's entries can be negative: signed must be true".into(),
            );
        }
        if !(4..=60).contains(&w.frac_bits) {
            return fail(
                &["datapath", "w_row", "frac_bits"],
                format!("the w row needs 4..=60 fraction bits (got {})", w.frac_bits),
            );
        }
        if w.int_bits() != 0 {
            return fail(
                &["datapath", "w_row", "total_bits"],
                format!(
                    "the w row's entries are in (-1, 1) at a block exponent: total_bits must be frac_bits + 1 ({})",
                    w.frac_bits as i32 + 1
                ),
            );
        }
        if w.overflow != Overflow::Saturate {
            return fail(
                &["datapath", "w_row", "overflow"],
                "the block exponent is chosen so that every entry fits: the word cannot overflow, overflow must be Saturate".into(),
            );
        }
        for (name, f) in [
            ("bounds", &d.bounds),
            ("pert_align", &d.pert_align),
            ("freeform", &d.freeform),
        ] {
            if !f.signed {
                return fail(&["datapath", name, "signed"], format!("{name} is signed"));
            }
            if f.int_bits() < 1 {
                return fail(
                    &["datapath", name, "frac_bits"],
                    format!("{name} needs at least 1 integer bit (has {})", f.int_bits()),
                );
            }
        }
        for (name, f) in [("bounds", &d.bounds), ("pert_align", &d.pert_align)] {
            if f.rounding != Rounding::Truncate {
                return fail(
                    &["datapath", name, "rounding"],
                    format!("{name} rounds outward (lo down, hi up) to keep the test conservative, whatever the mode: rounding must be Truncate"),
                );
            }
        }
        for (name, f) in [("depth", &d.depth), ("exp_arg", &d.exp_arg)] {
            if !f.signed {
                return fail(&["datapath", name, "signed"], format!("{name} is signed"));
            }
        }
        for (name, f) in [
            ("depth", &d.depth),
            ("recip", &d.recip),
            ("sigma", &d.sigma),
            ("exp_arg", &d.exp_arg),
        ] {
            if f.int_bits() < 1 {
                return fail(
                    &["datapath", name, "frac_bits"],
                    format!("{name} needs at least 1 integer bit (has {})", f.int_bits()),
                );
            }
        }
        for (name, f) in [
            ("transparency", &d.transparency),
            ("opacity", &d.opacity),
            ("colour", &d.colour),
            ("texel", &d.texel),
            ("weight", &d.weight),
        ] {
            if f.max_value() < 1.0 {
                return fail(
                    &["datapath", name, "frac_bits"],
                    format!(
                        "{name} must hold 1.0 (its largest value is {})",
                        f.max_value()
                    ),
                );
            }
            if f.frac_bits < 1 {
                return fail(
                    &["datapath", name, "frac_bits"],
                    format!("{name} needs fraction bits (has {})", f.frac_bits),
                );
            }
        }
        if d.texcoord.frac_bits < 1 || d.texcoord.int_bits() < 0 {
            return fail(
                &["datapath", "texcoord", "frac_bits"],
                "texture coordinates in [0, 1) need fraction bits and no negative integer bits"
                    .into(),
            );
        }
        if d.lod.max_value() < 16.0 || d.lod.frac_bits < 0 {
            return fail(
                &["datapath", "lod", "frac_bits"],
                format!(
                    "the level of detail must reach 16 (largest value {}) with frac_bits >= 0",
                    d.lod.max_value()
                ),
            );
        }
        if let Err(e) = d.recip_lut.validate(true) {
            return fail(&["datapath", "recip_lut"], e.to_string());
        }
        if let Err(e) = d.exp2_lut.validate(false) {
            return fail(&["datapath", "exp2_lut"], e.to_string());
        }
        for (name, lut) in [("log2_lut", &d.log2_lut), ("rsqrt_lut", &d.rsqrt_lut)] {
            if let Err(e) = lut.validate(false) {
                return fail(&["datapath", name], e.to_string());
            }
        }
        // The sign of a word is the algorithm's, not a choice: a word that can go negative is
        // signed, one that cannot is unsigned (a sign bit it never uses would be ignored).
        for (name, f, signed) in [
            ("recip", &d.recip, false),
            ("sigma", &d.sigma, false),
            ("transparency", &d.transparency, false),
            ("opacity", &d.opacity, false),
            ("colour", &d.colour, false),
            ("texcoord", &d.texcoord, false),
            ("lod", &d.lod, false),
            ("texel", &d.texel, false),
            ("weight", &d.weight, false),
            ("texpos", &d.texpos, true),
            ("log2", &d.log2, true),
            ("extinction", &d.extinction, false),
            ("opac", &d.opac, false),
            ("wcolour", &d.wcolour, false),
            ("sigma_recip", &d.sigma_recip, false),
            ("grad", &d.grad, true),
            ("shade_pert", &d.shade_pert, false),
            ("normal", &d.normal, true),
            ("rsqrt", &d.rsqrt, false),
            ("spec_log", &d.spec_log, true),
            ("shade_pos", &d.shade_pos, true),
            ("sph_vec", &d.sph_vec, true),
            ("sph_angle", &d.sph_angle, true),
        ] {
            if f.signed != signed {
                let what = if signed {
                    "is signed (its values can be negative)"
                } else {
                    "is unsigned (its values are never negative)"
                };
                return fail(&["datapath", name, "signed"], format!("{name} {what}"));
            }
        }
        // Words bounded by construction (values in [0, 1] or clamped before the word, unit
        // vectors, mantissas) and the LOD sum, which must saturate before its clamp: an
        // overflow mode other than Saturate would never act, or alias levels.
        for (name, f) in [
            ("transparency", &d.transparency),
            ("opacity", &d.opacity),
            ("texel", &d.texel),
            ("weight", &d.weight),
            ("lod", &d.lod),
            ("log2", &d.log2),
            ("opac", &d.opac),
            ("normal", &d.normal),
            ("rsqrt", &d.rsqrt),
            ("shade_pert", &d.shade_pert),
        ] {
            if f.overflow != Overflow::Saturate {
                return fail(
                    &["datapath", name, "overflow"],
                    format!("{name} is bounded by construction or must saturate: only Saturate is accepted"),
                );
            }
        }
        if d.texcoord.int_bits() != 0 {
            return fail(
                &["datapath", "texcoord", "total_bits"],
                format!(
                    "texture coordinates are a fraction in [0, 1): total_bits must equal frac_bits ({})",
                    d.texcoord.frac_bits
                ),
            );
        }
        for (name, f, int) in [
            ("texpos", &d.texpos, 1),
            ("log2", &d.log2, 5),
            ("extinction", &d.extinction, 1),
            ("opac", &d.opac, 1),
            ("wcolour", &d.wcolour, 1),
            ("sigma_recip", &d.sigma_recip, 1),
            ("grad", &d.grad, 1),
            ("normal", &d.normal, 2),
            ("rsqrt", &d.rsqrt, 2),
            ("spec_log", &d.spec_log, 1),
            ("shade_pos", &d.shade_pos, 1),
            ("sph_vec", &d.sph_vec, 1),
        ] {
            if f.int_bits() < int || f.frac_bits < 1 {
                return fail(
                    &["datapath", name, "frac_bits"],
                    format!(
                        "{name} needs at least {int} integer bit(s) and 1 fraction bit (has {} and {})",
                        f.int_bits(),
                        f.frac_bits
                    ),
                );
            }
        }
        if d.sph_vec.total_bits > 96 {
            return fail(
                &["datapath", "sph_vec", "total_bits"],
                format!(
                    "{} exceeds 96 (the polar converter model's limit)",
                    d.sph_vec.total_bits
                ),
            );
        }
        let sa = &d.sph_angle;
        if sa.int_bits() != 0 {
            return fail(
                &["datapath", "sph_angle", "total_bits"],
                format!(
                    "a binary angle has no integer bit (one turn is the word's range): total_bits must be frac_bits + 1 ({})",
                    i32::from(sa.frac_bits) + 1
                ),
            );
        }
        if !(2..=62).contains(&sa.frac_bits) {
            return fail(
                &["datapath", "sph_angle", "frac_bits"],
                format!(
                    "a binary angle needs 2..=62 fraction bits (got {})",
                    sa.frac_bits
                ),
            );
        }
        if sa.overflow != Overflow::Wrap {
            return fail(
                &["datapath", "sph_angle", "overflow"],
                "binary angles add modulo one turn: only Wrap is accepted".into(),
            );
        }
        if let Err(e) = d.sph_cordic.validate() {
            return fail(&["datapath", "sph_cordic", "iterations"], e.to_string());
        }
        let sp = &d.shade_pert;
        if !(4..=30).contains(&sp.frac_bits) || sp.int_bits() < 0 {
            return fail(
                &["datapath", "shade_pert", "frac_bits"],
                format!(
                    "mantissas in [1/2, 1) need 4..=30 fraction bits and no negative integer bits (got frac_bits {}, {} integer bits)",
                    sp.frac_bits,
                    sp.int_bits()
                ),
            );
        }
        let a = &self.algorithm;
        if a.depth_bits == 0 || a.depth_bits > 24 {
            return fail(
                &["algorithm", "depth_bits"],
                format!("{} must be in 1..=24", a.depth_bits),
            );
        }
        if !a.epsilon.is_finite() || a.epsilon <= 0.0 || a.epsilon >= 1.0 {
            return fail(
                &["algorithm", "epsilon"],
                format!("{} must be in (0, 1)", a.epsilon),
            );
        }
        let res = d.transparency.resolution();
        if a.epsilon < res {
            return fail(
                &["algorithm", "epsilon"],
                format!(
                    "ε = {} is not representable in the transparency format (resolution {res}); widen datapath.transparency.frac_bits or raise ε",
                    a.epsilon
                ),
            );
        }
        if !a.lod_bias.is_finite() {
            return fail(&["algorithm", "lod_bias"], "must be finite".into());
        }
        if let Err((field, msg)) = self.area.validate() {
            return fail(&["area", field], msg);
        }
        self.cycle.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_archs_are_valid_and_ordered() {
        let b = ArchConfig::baseline();
        let n = ArchConfig::narrow();
        assert!(b.datapath.coeff.total_bits > n.datapath.coeff.total_bits);
        assert!(b.datapath.transparency.frac_bits > n.datapath.transparency.frac_bits);
        assert_eq!(b.algorithm.depth_bits, GoldenConfig::default().depth_bits);
    }

    fn with(edit: &str, by: &str) -> Result<ArchConfig, SceneError> {
        assert!(BASELINE_RON.contains(edit), "{edit}");
        ArchConfig::parse(&BASELINE_RON.replacen(edit, by, 1), "t.ron")
    }

    #[test]
    fn errors_name_line_and_field() {
        let e = with("renormalise: true", "renormalise: true, colour_bits: 3")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.ron:") && e.contains("colour_bits"), "{e}");
        let e = with("epsilon: 0.00390625", "epsilon: 1e-9")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("algorithm.epsilon") && e.contains("not representable"),
            "{e}"
        );
        let line = BASELINE_RON
            .lines()
            .position(|l| l.contains("epsilon:"))
            .unwrap()
            + 1;
        assert!(e.starts_with(&format!("t.ron:{line}:")), "{e}");
        let e = with(
            "coeff: (total_bits: 32, frac_bits: 16",
            "coeff: (total_bits: 0, frac_bits: 16",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("datapath.coeff.total_bits"), "{e}");
        let e = with(
            "coeff: (total_bits: 32, frac_bits: 16",
            "coeff: (total_bits: 32, frac_bits: 31",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("datapath.coeff.frac_bits") && e.contains("integer bit"),
            "{e}"
        );
        // The polar converter: a binary angle wraps and has no integer bit; 1..=40 iterations.
        let angle = "sph_angle: (total_bits: 25, frac_bits: 24, signed: true, rounding: HalfEven, overflow: Wrap)";
        for (by, field) in [
            (
                angle.replace("Wrap", "Saturate"),
                "datapath.sph_angle.overflow",
            ),
            (angle.replace("25", "26"), "datapath.sph_angle.total_bits"),
            (
                angle.replace("signed: true", "signed: false"),
                "datapath.sph_angle.signed",
            ),
        ] {
            let e = with(angle, &by).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        let e = with(
            "sph_cordic: (iterations: 18)",
            "sph_cordic: (iterations: 0)",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("datapath.sph_cordic.iterations"), "{e}");
        let e = with(
            "sph_vec: (total_bits: 40, frac_bits: 30, signed: true",
            "sph_vec: (total_bits: 31, frac_bits: 30, signed: true",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("datapath.sph_vec.frac_bits"), "{e}");
    }
}
