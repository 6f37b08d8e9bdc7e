//! The cycle-model section of an architecture file (`cycle: (...)`): clock, pipelines and
//! tiles, one section per unit (`units: (evaluator: (lanes: 4, ...), ...)`), every link's
//! capacity, latency and width in words, the skips, the watchdog. The datapath sections say
//! what the hardware computes; this one says how fast. Nothing here can change a pixel.
//!
//! Each unit's parameters are declared once, with default, bound and meaning, by
//! [`params!`]: the struct a unit is built from is its section of the file, a missing field
//! takes its default, an unknown one is an error, and `FIELDS` lists them for the docs
//! (a test checks `docs/ARCHITECTURES.md` names every one).

use serde::{Deserialize, Serialize};
use vv_scene::{Invalid, Seg};

/// One declared parameter: name, bounds, default and meaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamDesc {
    pub name: &'static str,
    pub min: u64,
    pub max: u64,
    pub default: u64,
    pub doc: &'static str,
}

fn field_path(path: &[&str], field: &str) -> Vec<Seg> {
    path.iter()
        .chain(std::iter::once(&field))
        .map(|s| Seg::Field(s.to_string()))
        .collect()
}

fn check(path: &[&str], d: &ParamDesc, v: u64) -> Result<(), Invalid> {
    if v < d.min || v > d.max {
        return Err(Invalid {
            path: field_path(path, d.name),
            msg: format!("must be in {}..={}, got {v}", d.min, d.max),
        });
    }
    Ok(())
}

/// Declares a unit's parameter section: each field with its default, its bounds and its
/// one-line meaning (the doc comment), once.
macro_rules! params {
    ($(#[doc = $sdoc:literal])* pub struct $name:ident {
        $( $(#[doc = $doc:literal])+ $field:ident : $ty:ty = $default:expr, $lo:literal ..= $hi:expr ; )*
    }) => {
        $(#[doc = $sdoc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            $( $(#[doc = $doc])+ pub $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                $name { $( $field: $default, )* }
            }
        }

        impl $name {
            /// Every parameter of the section, in file order.
            pub const FIELDS: &'static [ParamDesc] = &[
                $( ParamDesc {
                    name: stringify!($field),
                    min: $lo as u64,
                    max: $hi as u64,
                    default: $default as u64,
                    doc: concat!($($doc),+),
                }, )*
            ];

            /// Checks every field against its bounds; errors carry `path.field`.
            pub fn validate(&self, path: &[&str]) -> Result<(), Invalid> {
                let mut i = 0;
                $(
                    check(path, &Self::FIELDS[i], self.$field as u64)?;
                    i += 1;
                )*
                let _ = i;
                Ok(())
            }
        }
    };
}

const M: u64 = 1 << 20;

params! {
    /// The setup unit: transforms each object to screen space and, with setup culling,
    /// tests it against the view volume; objects it culls never reach a pipeline.
    pub struct SetupParams {
        /// Cycles to transform one object's quadrics to screen space.
        transform_cycles_per_object: u32 = 16, 1..=M;
        /// Cycles of the view-volume test of one object (setup culling on only).
        cull_cycles_per_object: u32 = 2, 1..=M;
        /// Cycles to hand out one tile under the dynamic mapping (the shared tile queue).
        dispatch_cycles_per_tile: u32 = 4, 1..=M;
    }
}

params! {
    /// The subdivision stage: node stack, child coefficients by shifts and adds, leaf work,
    /// issue of nodes to the evaluator.
    pub struct SubdivisionParams {
        /// Node stack storage, words (a node takes its payload: header, one word per
        /// object, ten per quadric).
        stack_words: u32 = 4096, 16..=(1u64 << 26);
        /// Coefficient updates per cycle (the shift-and-add adders; a child of a node costs
        /// ten per quadric it carries).
        coeff_updates_per_cycle: u32 = 160, 1..=M;
        /// Free-form evaluations at a leaf's centre per cycle (hit choice, medium weighting).
        centre_evals_per_cycle: u32 = 1, 1..=M;
        /// Nodes sent to the evaluator per cycle.
        issue_width: u32 = 2, 1..=M;
        /// Nodes at the evaluator at once (the look-ahead).
        outstanding: u32 = 8, 1..=M;
        /// Stack entries, from the top, the issue logic looks at for untested nodes.
        issue_window: u32 = 48, 1..=M;
        /// Leaves held waiting for the texture link before expansion pauses.
        leaf_buffer: u32 = 16, 1..=M;
    }
}

params! {
    /// The free-form evaluator: interval bounds of node × object tests on shared lanes.
    pub struct EvaluatorParams {
        /// Quadric bounds per cycle, shared by the nodes in flight (a test of an object with
        /// k perturbations costs k + 1).
        lanes: u32 = 4, 1..=M;
        /// Cycles from a node's last bound to its classes.
        latency: u32 = 4, 1..=M;
        /// Nodes held in the evaluator, computing or finished and waiting for the link.
        result_buffer: u32 = 8, 1..=M;
    }
}

params! {
    /// The texture/MIP unit: address generation, texel cache, filter.
    pub struct TextureParams {
        /// Cycles from address to filtered value when every line hits.
        latency: u32 = 4, 1..=M;
        /// Filter taps per cycle (a read costs 1 nearest, 4 bilinear, 8 trilinear).
        taps_per_cycle: u32 = 4, 1..=M;
        /// Cache banks: one line look-up per bank per cycle; lines of one item in the same
        /// bank take a cycle each (bank conflicts).
        cache_banks: u32 = 4, 1..=4096;
        /// Line misses outstanding at once (strict: an item waits for a free slot).
        outstanding_misses: u32 = 8, 1..=M;
        /// Items inside the unit at once (in the pipeline, waiting on memory or the link).
        queue: u32 = 16, 1..=M;
        /// Bytes per texel in texture memory (a line is line_texels × texel_bytes bytes).
        texel_bytes: u32 = 4, 1..=64;
        /// Texel cache lines (a multiple of cache_ways).
        cache_lines: u32 = 256, 1..=M;
        /// Texels per cache line (a power of two).
        cache_line_texels: u32 = 16, 1..=4096;
        /// Cache associativity (1 = direct mapped).
        cache_ways: u32 = 4, 1..=M;
    }
}

params! {
    /// The shader: Phong for opaque hits; everything else passes in one cycle.
    pub struct ShaderParams {
        /// Cycles of the Phong datapath for one hit.
        latency: u32 = 6, 1..=M;
        /// Cycles between two hits entering the Phong datapath (1 = fully pipelined).
        cycles_per_hit: u32 = 1, 1..=M;
        /// Items inside the shader at once.
        queue: u32 = 8, 1..=M;
    }
}

params! {
    /// The opacity accumulator: eqs. (3.1) and (4) on a pipeline, ε, the frame-buffer resolve.
    pub struct AccumulatorParams {
        /// Pipeline stages from a segment's entry to its T written back.
        latency: u32 = 4, 1..=M;
        /// 1: T is forwarded to the next segment of the same pixel one cycle later; 0: that
        /// segment waits until T is written (the read-after-write hazard).
        forwarding: bool = false, 0..=1;
        /// Done messages held for the feedback link before the accumulator stops accepting.
        done_buffer: u32 = 64, 1..=M;
        /// Pixels resolved (C + background·T) and written out per cycle at frame end.
        resolve_pixels_per_cycle: u32 = 4, 1..=M;
        /// Frame-buffer tiles (tile_size² pixels each) held on chip; touching another evicts
        /// the least recently used one to memory, and a tile evicted before is read back.
        tile_buffer_tiles: u32 = 16, 1..=M;
        /// Bytes of one pixel's accumulator state (C and T) in memory.
        pixel_state_bytes: u32 = 8, 1..=64;
        /// Bytes of one resolved pixel written to the frame buffer.
        pixel_out_bytes: u32 = 4, 1..=64;
    }
}

params! {
    /// The memory shared by every pipeline: texture lines and frame-buffer tiles.
    pub struct MemoryParams {
        /// Cycles from a request's acceptance to its data.
        latency: u32 = 100, 1..=65536;
        /// Data bus, bytes per cycle (a line takes line bytes / this many cycles).
        bytes_per_cycle: u32 = 64, 1..=M;
        /// Requests in flight at once (accepted, not yet returned).
        max_in_flight: u32 = 64, 1..=M;
    }
}

/// One section per unit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UnitsConfig {
    pub setup: SetupParams,
    pub subdivision: SubdivisionParams,
    pub evaluator: EvaluatorParams,
    pub texture: TextureParams,
    pub shader: ShaderParams,
    pub accumulator: AccumulatorParams,
    pub memory: MemoryParams,
}

impl UnitsConfig {
    /// Every section with its name and declared fields (for validation and the docs).
    pub const SECTIONS: [(&'static str, &'static [ParamDesc]); 7] = [
        ("setup", SetupParams::FIELDS),
        ("subdivision", SubdivisionParams::FIELDS),
        ("evaluator", EvaluatorParams::FIELDS),
        ("texture", TextureParams::FIELDS),
        ("shader", ShaderParams::FIELDS),
        ("accumulator", AccumulatorParams::FIELDS),
        ("memory", MemoryParams::FIELDS),
    ];

    fn validate(&self) -> Result<(), Invalid> {
        let p = |u: &'static str| ["cycle", "units", u];
        self.setup.validate(&p("setup"))?;
        self.subdivision.validate(&p("subdivision"))?;
        self.evaluator.validate(&p("evaluator"))?;
        self.texture.validate(&p("texture"))?;
        self.shader.validate(&p("shader"))?;
        self.accumulator.validate(&p("accumulator"))?;
        self.memory.validate(&p("memory"))?;
        let t = &self.texture;
        let tp = p("texture");
        if !t.cache_lines.is_multiple_of(t.cache_ways) || t.cache_ways > t.cache_lines {
            return Err(Invalid {
                path: field_path(&tp, "cache_ways"),
                msg: format!(
                    "must divide cache_lines ({}), got {}",
                    t.cache_lines, t.cache_ways
                ),
            });
        }
        if !t.cache_line_texels.is_power_of_two() {
            return Err(Invalid {
                path: field_path(&tp, "cache_line_texels"),
                msg: format!("must be a power of two, got {}", t.cache_line_texels),
            });
        }
        Ok(())
    }

    /// The texel cache's geometry.
    pub fn cache(&self) -> CacheConfig {
        CacheConfig {
            lines: self.texture.cache_lines,
            line_texels: self.texture.cache_line_texels,
            ways: self.texture.cache_ways,
        }
    }
}

/// Geometry of a texel cache.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CacheConfig {
    /// Number of lines (a multiple of `ways`).
    pub lines: u32,
    /// Texels per line (a power of two).
    pub line_texels: u32,
    /// Associativity (1 = direct mapped; `lines` = fully associative).
    pub ways: u32,
}

/// One link (FIFO), sized in words.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Words the link holds, in flight or waiting (≥ 1).
    pub capacity: u32,
    /// Cycles from an item's last word to its earliest pop (≥ 1).
    pub latency: u32,
    /// Words transferred per cycle at each end (≥ 1).
    pub width: u32,
}

const fn link(capacity: u32, latency: u32, width: u32) -> LinkConfig {
    LinkConfig {
        capacity,
        latency,
        width,
    }
}

/// Every link of one pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinksConfig {
    /// Setup → subdivision (the root node).
    pub setup_to_subdivision: LinkConfig,
    /// Subdivision → evaluator (nodes to test, with their coefficients).
    pub subdivision_to_evaluator: LinkConfig,
    /// Evaluator → subdivision (tested nodes: classes and surviving coefficients).
    pub evaluator_to_subdivision: LinkConfig,
    /// Subdivision → texture unit (leaf segments and hits).
    pub subdivision_to_texture: LinkConfig,
    /// Texture unit → shader.
    pub texture_to_shader: LinkConfig,
    /// Shader → accumulator.
    pub shader_to_accumulator: LinkConfig,
    /// Accumulator → subdivision: the done-mask feedback of ε termination.
    pub done_feedback: LinkConfig,
    /// Texture unit → texture memory (line requests).
    pub memory_request: LinkConfig,
    /// Texture memory → texture unit (line fills).
    pub memory_response: LinkConfig,
    /// Subdivision → setup: the request for the next tile (dynamic mapping).
    pub tile_request: LinkConfig,
    /// Accumulator → memory (frame-buffer tile reads and writes).
    pub accumulator_to_memory: LinkConfig,
    /// Memory → accumulator (tile data, write acknowledgements).
    pub memory_to_accumulator: LinkConfig,
}

impl Default for LinksConfig {
    fn default() -> Self {
        LinksConfig {
            setup_to_subdivision: link(1024, 1, 64),
            subdivision_to_evaluator: link(1024, 1, 64),
            evaluator_to_subdivision: link(1024, 1, 64),
            subdivision_to_texture: link(64, 1, 8),
            texture_to_shader: link(128, 1, 16),
            shader_to_accumulator: link(128, 1, 16),
            done_feedback: link(32, 2, 1),
            memory_request: link(16, 1, 1),
            memory_response: link(16, 1, 1),
            tile_request: link(4, 1, 1),
            accumulator_to_memory: link(16, 1, 1),
            memory_to_accumulator: link(16, 1, 1),
        }
    }
}

impl LinksConfig {
    /// Every link with its field name.
    pub fn all(&self) -> [(&'static str, LinkConfig); 12] {
        [
            ("setup_to_subdivision", self.setup_to_subdivision),
            ("subdivision_to_evaluator", self.subdivision_to_evaluator),
            ("evaluator_to_subdivision", self.evaluator_to_subdivision),
            ("subdivision_to_texture", self.subdivision_to_texture),
            ("texture_to_shader", self.texture_to_shader),
            ("shader_to_accumulator", self.shader_to_accumulator),
            ("done_feedback", self.done_feedback),
            ("memory_request", self.memory_request),
            ("memory_response", self.memory_response),
            ("tile_request", self.tile_request),
            ("accumulator_to_memory", self.accumulator_to_memory),
            ("memory_to_accumulator", self.memory_to_accumulator),
        ]
    }
}

/// How tiles are given to pipelines.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mapping {
    /// Tile (tx, ty) to pipeline (tx + ty) mod P.
    #[default]
    Diagonal,
    /// The Morton (Z-order) index of the tile mod P.
    Morton,
    /// A fixed integer hash of (tx, ty) mod P.
    Hashed,
    /// A pipeline that finishes a tile asks the setup unit for the next one, in raster
    /// order (`units.setup.dispatch_cycles_per_tile` each, plus the links' latency).
    Dynamic,
}

/// Each skip can be switched off to measure what it saves. (ε termination and uniform
/// segments are algorithm switches: `algorithm.early_termination`, `algorithm.uniform_segments`.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkipsConfig {
    /// The setup unit tests every object against the view volume and drops the ones
    /// outside (off: every object goes to every pipeline).
    pub setup_culling: bool,
    /// An object a node's test finds outside leaves the node's mask (off: it stays, its
    /// coefficients are carried and updated, and it is tested again at every level).
    pub bound_test_culling: bool,
    /// Untextured segments and hits go around the texture pipeline (off: they take its
    /// slots and latency like a textured read).
    pub texture_bypass: bool,
    /// Units that made no progress sleep until a link or a timer wakes them.
    pub smart_ticking: bool,
}

impl Default for SkipsConfig {
    fn default() -> Self {
        SkipsConfig {
            setup_culling: true,
            bound_test_culling: true,
            texture_bypass: true,
            smart_ticking: true,
        }
    }
}

/// The `cycle` section of an architecture file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleConfig {
    /// Clock frequency, MHz (for fps).
    pub clock_mhz: f64,
    /// Pipelines sharing the screen (tiles interleaved among them) and the texture memory.
    pub pipelines: u32,
    /// Tile side in pixels (a power of two).
    pub tile_size: u32,
    /// Which pipeline works on which tile.
    #[serde(default)]
    pub mapping: Mapping,
    #[serde(default)]
    pub units: UnitsConfig,
    #[serde(default)]
    pub links: LinksConfig,
    #[serde(default)]
    pub skips: SkipsConfig,
    /// Cycles without progress, while work remains, after which the run stops as deadlocked.
    pub watchdog_cycles: u64,
}

impl Default for CycleConfig {
    /// The baseline's timing (what `configs/arch/baseline.ron` says).
    fn default() -> Self {
        CycleConfig {
            clock_mhz: 500.0,
            pipelines: 1,
            tile_size: 16,
            mapping: Mapping::Diagonal,
            units: UnitsConfig::default(),
            links: LinksConfig::default(),
            skips: SkipsConfig::default(),
            watchdog_cycles: 100_000,
        }
    }
}

impl CycleConfig {
    /// Checks every field; the error carries the field path under `cycle`.
    pub fn validate(&self) -> Result<(), Invalid> {
        let fail = |path: &[&str], msg: String| {
            let mut p = vec![Seg::Field("cycle".into())];
            p.extend(path.iter().map(|s| Seg::Field(s.to_string())));
            Err(Invalid { path: p, msg })
        };
        if !(self.clock_mhz.is_finite() && self.clock_mhz > 0.0) {
            return fail(
                &["clock_mhz"],
                format!("must be > 0, got {}", self.clock_mhz),
            );
        }
        if self.pipelines == 0 || self.pipelines > 64 {
            return fail(
                &["pipelines"],
                format!("must be in 1..=64, got {}", self.pipelines),
            );
        }
        if self.tile_size == 0 || !self.tile_size.is_power_of_two() || self.tile_size > 4096 {
            return fail(
                &["tile_size"],
                format!("must be a power of two in 1..=4096, got {}", self.tile_size),
            );
        }
        self.units.validate()?;
        for (name, k) in self.links.all() {
            for (f, v) in [
                ("capacity", k.capacity),
                ("latency", k.latency),
                ("width", k.width),
            ] {
                if v == 0 {
                    return fail(&["links", name, f], "must be ≥ 1, got 0".into());
                }
                if v > 1 << 20 {
                    return fail(&["links", name, f], format!("must be ≤ 2^20, got {v}"));
                }
            }
        }
        if self.watchdog_cycles == 0 || self.watchdog_cycles > 1 << 40 {
            return fail(
                &["watchdog_cycles"],
                format!("must be in 1..=2^40, got {}", self.watchdog_cycles),
            );
        }
        Ok(())
    }
}
