//! The cycle-model section of an architecture file (`cycle: (...)`): clock, pipelines and
//! tiles, each unit's lanes, latency and issue width, every link's capacity, latency and width,
//! the texel cache and texture memory, the skips, the watchdog. The datapath sections say what
//! the hardware computes; this one says how fast. Nothing here can change a pixel.

use serde::{Deserialize, Serialize};
use vv_scene::{Invalid, Seg};

/// One link (FIFO).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Items the link holds, in flight or waiting (≥ 1).
    pub capacity: u32,
    /// Cycles from push to earliest pop (≥ 1).
    pub latency: u32,
    /// Items accepted per cycle (≥ 1).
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
#[serde(deny_unknown_fields)]
pub struct LinksConfig {
    /// Setup → subdivision (the root node).
    pub setup_to_subdivision: LinkConfig,
    /// Subdivision → evaluator (nodes to test).
    pub subdivision_to_evaluator: LinkConfig,
    /// Evaluator → subdivision (tested nodes: the classes).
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
}

/// Lanes, latencies and widths of the units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitsConfig {
    /// Setup cycles per object (screen-space transform and the root test).
    pub setup_cycles_per_object: u32,
    /// Entries of the subdivision stage's node stack; a node whose children do not fit waits.
    pub subdivision_stack: u32,
    /// Tested nodes the subdivision stage expands per cycle.
    pub subdivision_nodes_per_cycle: u32,
    /// Nodes the subdivision stage sends to the evaluator per cycle.
    pub subdivision_issue_width: u32,
    /// Nodes the subdivision stage may have at the evaluator at once (its look-ahead).
    pub subdivision_outstanding: u32,
    /// Quadric bounds the evaluator computes per cycle; testing a free form with k
    /// perturbations costs k + 1 bounds.
    pub evaluator_lanes: u32,
    /// Cycles from a node's last bound to its classes.
    pub evaluator_latency: u32,
    /// Cycles from address to filtered texel when every line hits.
    pub texture_latency: u32,
    /// Line misses one texture unit may have outstanding.
    pub texture_outstanding_misses: u32,
    pub texel_cache: CacheConfig,
    /// Cycles of the Phong datapath for a hit (segments pass in one).
    pub shader_latency: u32,
    /// Pixels the accumulator resolves per cycle at frame end (C + background·T, write out).
    pub resolve_pixels_per_cycle: u32,
}

/// Geometry of a texel cache.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CacheConfig {
    /// Number of lines (a multiple of `ways`).
    pub lines: u32,
    /// Texels per line (a power of two).
    pub line_texels: u32,
    /// Associativity (1 = direct mapped; `lines` = fully associative).
    pub ways: u32,
}

/// Texture memory shared by all pipelines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryConfig {
    /// Cycles from request to line.
    pub latency: u32,
    /// Line requests served per cycle, all pipelines together.
    pub lines_per_cycle: u32,
}

/// Each skip can be switched off to measure what it saves. (ε termination and uniform
/// segments are algorithm switches: `algorithm.early_termination`, `algorithm.uniform_segments`.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkipsConfig {
    /// Objects outside the view volume are dropped once at setup instead of by every
    /// pipeline's root test.
    pub setup_culling: bool,
    /// Nodes whose object mask becomes empty are culled (off: they are split down to pixels).
    pub bound_test_culling: bool,
    /// Untextured segments and hits skip the texture unit's address, cache and filter stages.
    pub texture_bypass: bool,
    /// Units that made no progress sleep until a link or a timer wakes them.
    pub smart_ticking: bool,
}

/// The `cycle` section of an architecture file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleConfig {
    /// Clock frequency, MHz (for fps).
    pub clock_mhz: f64,
    /// Pipelines sharing the screen (tiles interleaved among them) and the texture memory.
    pub pipelines: u32,
    /// Tile side in pixels (a power of two); tile (tx, ty) belongs to pipeline (tx + ty) mod P.
    pub tile_size: u32,
    pub units: UnitsConfig,
    pub links: LinksConfig,
    pub memory: MemoryConfig,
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
            units: UnitsConfig {
                setup_cycles_per_object: 16,
                subdivision_stack: 512,
                subdivision_nodes_per_cycle: 1,
                subdivision_issue_width: 2,
                subdivision_outstanding: 8,
                evaluator_lanes: 4,
                evaluator_latency: 4,
                texture_latency: 4,
                texture_outstanding_misses: 8,
                texel_cache: CacheConfig {
                    lines: 256,
                    line_texels: 16,
                    ways: 4,
                },
                shader_latency: 6,
                resolve_pixels_per_cycle: 4,
            },
            links: LinksConfig {
                setup_to_subdivision: link(2, 1, 1),
                subdivision_to_evaluator: link(8, 1, 2),
                evaluator_to_subdivision: link(8, 1, 2),
                subdivision_to_texture: link(16, 1, 1),
                texture_to_shader: link(16, 1, 1),
                shader_to_accumulator: link(16, 1, 1),
                done_feedback: link(32, 2, 1),
                memory_request: link(16, 1, 1),
            },
            memory: MemoryConfig {
                latency: 100,
                lines_per_cycle: 1,
            },
            skips: SkipsConfig {
                setup_culling: true,
                bound_test_culling: true,
                texture_bypass: true,
                smart_ticking: true,
            },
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
        let u = &self.units;
        let positive = [
            ("setup_cycles_per_object", u.setup_cycles_per_object),
            ("subdivision_stack", u.subdivision_stack),
            ("subdivision_nodes_per_cycle", u.subdivision_nodes_per_cycle),
            ("subdivision_issue_width", u.subdivision_issue_width),
            ("subdivision_outstanding", u.subdivision_outstanding),
            ("evaluator_lanes", u.evaluator_lanes),
            ("evaluator_latency", u.evaluator_latency),
            ("texture_latency", u.texture_latency),
            ("texture_outstanding_misses", u.texture_outstanding_misses),
            ("shader_latency", u.shader_latency),
            ("resolve_pixels_per_cycle", u.resolve_pixels_per_cycle),
        ];
        for (name, v) in positive {
            if v == 0 {
                return fail(&["units", name], "must be ≥ 1, got 0".into());
            }
            if v > 1 << 20 {
                return fail(&["units", name], format!("must be ≤ 2^20, got {v}"));
            }
        }
        let c = &u.texel_cache;
        let cache_fail = |f: &str, m: String| fail(&["units", "texel_cache", f], m);
        if c.lines == 0 {
            return cache_fail("lines", "must be ≥ 1".into());
        }
        if c.ways == 0 || c.ways > c.lines || !c.lines.is_multiple_of(c.ways) {
            return cache_fail(
                "ways",
                format!("must be ≥ 1 and divide lines ({}), got {}", c.lines, c.ways),
            );
        }
        if c.line_texels == 0 || !c.line_texels.is_power_of_two() || c.line_texels > 4096 {
            return cache_fail(
                "line_texels",
                format!("must be a power of two in 1..=4096, got {}", c.line_texels),
            );
        }
        if c.lines > 1 << 20 {
            return cache_fail("lines", format!("must be ≤ 2^20, got {}", c.lines));
        }
        let l = &self.links;
        let links = [
            ("setup_to_subdivision", l.setup_to_subdivision),
            ("subdivision_to_evaluator", l.subdivision_to_evaluator),
            ("evaluator_to_subdivision", l.evaluator_to_subdivision),
            ("subdivision_to_texture", l.subdivision_to_texture),
            ("texture_to_shader", l.texture_to_shader),
            ("shader_to_accumulator", l.shader_to_accumulator),
            ("done_feedback", l.done_feedback),
            ("memory_request", l.memory_request),
        ];
        for (name, k) in links {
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
        let m = &self.memory;
        if m.latency == 0 || m.latency > 1 << 16 {
            return fail(
                &["memory", "latency"],
                format!("must be in 1..=65536, got {}", m.latency),
            );
        }
        if m.lines_per_cycle == 0 || m.lines_per_cycle > 1024 {
            return fail(
                &["memory", "lines_per_cycle"],
                format!("must be in 1..=1024, got {}", m.lines_per_cycle),
            );
        }
        if self.watchdog_cycles == 0 {
            return fail(&["watchdog_cycles"], "must be ≥ 1".into());
        }
        Ok(())
    }
}
