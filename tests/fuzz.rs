//! Fuzzing on stable Rust, in `cargo test` (issue 12). Two parts:
//!
//! - `mutation_loop_*`: the same targets as `fuzz/fuzz_targets/{scene,arch}.rs` (the
//!   cargo-fuzz crate, nightly), driven by a seeded, time-bounded mutation loop over the
//!   seed corpus `fuzz/corpus/` (byte flips, RON tokens and extreme numbers inserted, spans
//!   deleted and duplicated, splices of two inputs). Every input goes through the parser and
//!   validation inside `catch_unwind`: a panic fails the test and prints the input. The time
//!   is `VVSIM_FUZZ_SECS` seconds per target (default 4: CI), the seed `VVSIM_FUZZ_SEED`.
//! - `random_valid_scenes_*`: a proptest that builds random *valid* scenes and architectures
//!   and runs them through all four models at tiny sizes: no panic, bounded time, the cycle
//!   model's image equal to the bit-true functional model's.

mod support;

use proptest::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};
use support::root;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

/// splitmix64, for a reproducible loop.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Tokens a mutation inserts: RON syntax, field and variant names, extreme numbers.
const TOKENS: &[&str] = &[
    "(",
    ")",
    "[",
    "]",
    ",",
    ":",
    "\"",
    "//",
    "/*",
    "*/",
    "Some(",
    "None",
    "true",
    "false",
    "0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "NaN",
    "inf",
    "-inf",
    "4294967296",
    "18446744073709551616",
    "8192",
    "8193",
    "0.5",
    "1_0",
    "0x",
    "radius",
    "width:",
    "height:",
    "size: [1024, 1024, 16],",
    "Sphere(radius: 1e300)",
    "Plane(normal: [0, 0, 0], offset: 1)",
    "Raw(coefficients: [0,0,0,0,0,0,0,0,0,0])",
    "scale: [1e-300, 1, 1]",
    "pipelines:",
    "tile_size:",
    "latency:",
    "watchdog_cycles:",
    "total_bits:",
    "frac_bits:",
    "\u{feff}",
    "é",
    "\n",
    "r#",
    "#![enable(implicit_some)]",
];

fn mutate(rng: &mut Rng, input: &[u8], other: &[u8]) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(v.len() + 1);
        match rng.below(6) {
            0 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
            1 | 2 => {
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                v.splice(at..at, t.iter().copied());
            }
            3 if !v.is_empty() => {
                let end = (at + rng.below(64)).min(v.len());
                v.drain(at.min(end)..end);
            }
            4 if !v.is_empty() => {
                let a = rng.below(v.len());
                let b = (a + rng.below(200)).min(v.len());
                let span = v[a..b].to_vec();
                v.splice(at..at, span);
            }
            _ if !other.is_empty() => {
                let a = rng.below(other.len());
                let cut = at.min(v.len());
                v.truncate(cut);
                v.extend_from_slice(&other[a..]);
            }
            _ => {}
        }
    }
    v
}

fn corpus(dir: &str) -> Vec<Vec<u8>> {
    let mut v: Vec<_> = std::fs::read_dir(root().join("fuzz/corpus").join(dir))
        .unwrap()
        .map(|e| std::fs::read(e.unwrap().path()).unwrap())
        .collect();
    v.sort();
    v
}

fn secs() -> u64 {
    std::env::var("VVSIM_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4)
}

/// Runs `target` on mutants of `seeds` for the time budget; returns (inputs, panics).
fn fuzz_loop(name: &str, seeds: Vec<Vec<u8>>, target: fn(&[u8])) -> (u64, Vec<Vec<u8>>) {
    let seed = std::env::var("VVSIM_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(12);
    let mut rng = Rng(seed);
    let mut pool = seeds;
    let t0 = Instant::now();
    let (mut n, mut crashes) = (0u64, Vec::new());
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    while t0.elapsed() < Duration::from_secs(secs()) {
        let a = rng.below(pool.len());
        let b = rng.below(pool.len());
        let m = mutate(&mut rng, &pool[a], &pool[b]);
        n += 1;
        if catch_unwind(AssertUnwindSafe(|| target(&m))).is_err() {
            crashes.push(m.clone());
        }
        // Keep a few mutants as further seeds (a crude corpus growth), bounded.
        if rng.below(16) == 0 && m.len() < 64 << 10 {
            if pool.len() < 512 {
                pool.push(m);
            } else {
                let i = rng.below(pool.len());
                pool[i] = m;
            }
        }
    }
    std::panic::set_hook(prev);
    eprintln!(
        "fuzz {name}: {n} inputs in {:.1} s, pool {}, {} panics",
        t0.elapsed().as_secs_f64(),
        pool.len(),
        crashes.len()
    );
    (n, crashes)
}

/// The scene target (the same as fuzz/fuzz_targets/scene.rs).
fn scene_target(data: &[u8]) {
    let Ok(src) = vv_scene::input::text_of(data.to_vec(), "fuzz.ron") else {
        return;
    };
    let base = std::path::Path::new("/nonexistent-fuzz-base");
    if Scene::check(&src, "fuzz.ron", base).is_ok() {
        let _ = Scene::parse(&src, "fuzz.ron", base, Some((4, 4)));
    }
}

/// The architecture target (the same as fuzz/fuzz_targets/arch.rs).
fn arch_target(data: &[u8]) {
    let Ok(src) = vv_scene::input::text_of(data.to_vec(), "fuzz.ron") else {
        return;
    };
    if let Ok(a) = ArchConfig::parse(&src, "fuzz.ron") {
        let _ = a.with_overrides(&["cycle.pipelines=2"]);
    }
}

#[test]
fn mutation_loop_scene_never_panics() {
    let (n, crashes) = fuzz_loop("scene", corpus("scene"), scene_target);
    assert!(n > 100, "only {n} inputs");
    assert!(
        crashes.is_empty(),
        "{} panics, first input: {:?}",
        crashes.len(),
        String::from_utf8_lossy(&crashes[0])
    );
}

#[test]
fn mutation_loop_arch_never_panics() {
    let (n, crashes) = fuzz_loop("arch", corpus("arch"), arch_target);
    assert!(n > 100, "only {n} inputs");
    assert!(
        crashes.is_empty(),
        "{} panics, first input: {:?}",
        crashes.len(),
        String::from_utf8_lossy(&crashes[0])
    );
}

/// A random valid object: one of the bounded shapes, placed in front of the camera.
fn object() -> impl Strategy<Value = String> {
    let shape = prop_oneof![
        (0.1f64..0.8).prop_map(|r| format!("Sphere(radius: {r})")),
        (0.1f64..0.8, 0.1f64..0.8, 0.1f64..0.8)
            .prop_map(|(a, b, c)| format!("Ellipsoid(radii: [{a}, {b}, {c}])")),
    ];
    let material = prop_oneof![
        (0.0f64..1.0, 0.0f64..60.0)
            .prop_map(|(c, s)| format!("Opaque(color: [{c}, 0.5, 0.2], shininess: {s})")),
        (0.0f64..1.0, 0.1f64..4.0, any::<bool>()).prop_map(|(c, d, t)| format!(
            "Translucent(color: [{c}, 0.8, 0.9], density: {d}{})",
            if t { ", texture: Some(\"n\")" } else { "" }
        )),
    ];
    let pert = (0.05f64..0.4, -0.5f64..0.5, -1.0f64..1.0).prop_map(|(r, x, a)| {
        format!(
            "(shape: Sphere(radius: {r}), transform: (translate: [{x}, 0.2, 0.0]), amplitude: {a})"
        )
    });
    (
        shape,
        (-0.8f64..0.8, -0.8f64..0.8, -1.0f64..1.0),
        (0.0f64..90.0),
        prop::collection::vec(pert, 0..3),
        material,
    )
        .prop_map(|(s, (x, y, z), rot, perts, m)| {
            format!(
                "(name: \"o\", shape: {s}, transform: (translate: [{x}, {y}, {z}], rotate_deg: [{rot}, 0, 0]), perturbations: [{}], material: {m}),",
                perts.join(",")
            )
        })
}

fn scene_text() -> impl Strategy<Value = (String, u32, u32)> {
    (
        prop::collection::vec(object(), 1..4),
        4u32..12,
        4u32..12,
        20.0f64..70.0,
        (0u64..1000, 1u32..4),
    )
        .prop_map(|(objs, w, h, fov, (seed, oct))| {
            (
                format!(
                    "(camera: (eye: [0, 0, 4], target: [0, 0, 0], fov_deg: {fov}, near: 1, far: 10, width: {w}, height: {h}),
                      lights: [Directional(direction: [-0.5, -0.7, -1.0], color: [1, 1, 1])],
                      textures: [(name: \"n\", source: Noise(seed: {seed}, size: [8, 8, 4], octaves: {oct}))],
                      objects: [{}])",
                    objs.join("\n")
                ),
                w,
                h,
            )
        })
}

fn arch_sets() -> impl Strategy<Value = Vec<String>> {
    (
        1u32..5,
        prop::sample::select(vec![1u32, 2, 4, 8, 16]),
        prop::sample::select(vec!["Diagonal", "Morton", "Hashed", "Dynamic"]),
        1u32..8,
        1u32..200,
        any::<bool>(),
        prop::sample::select(vec!["baseline", "narrow", "lean"]),
    )
        .prop_map(|(p, t, m, lanes, mem, fwd, base)| {
            vec![
                format!("@{base}"),
                format!("cycle.pipelines={p}"),
                format!("cycle.tile_size={t}"),
                format!("cycle.mapping={m}"),
                format!("cycle.units.evaluator.lanes={lanes}"),
                format!("cycle.units.memory.latency={mem}"),
                format!("cycle.units.accumulator.forwarding={fwd}"),
            ]
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random valid scenes and architectures through all four models: no panic, each run in
    /// bounded time, the cycle image equal to the bit-true image.
    #[test]
    fn random_valid_scenes_run_through_all_four_models((src, w, h) in scene_text(), sets in arch_sets()) {
        support::arm_deadline();
        let scene = Scene::parse(&src, "random.ron", std::path::Path::new("."), None)
            .map_err(|e| TestCaseError::fail(format!("not valid: {e}\n{src}")))?;
        prop_assert_eq!((scene.camera.width, scene.camera.height), (w, h));
        let base = std::fs::read_to_string(root().join(format!("configs/arch/{}.ron", &sets[0][1..]))).unwrap();
        let arch = ArchConfig::parse(&base, "a.ron").unwrap().with_overrides(&sets[1..]).unwrap();
        let t0 = Instant::now();
        let float = vv_ref::render(&scene, &arch.algorithm);
        let truth = vv_truth::render(&scene, &vv_truth::TruthConfig::default());
        let fixed = vv_pipeline::render(&scene, &arch).unwrap();
        let mut reg = vv_fixed::DatapathRegistry::new();
        let setup = vv_pipeline::functional::Setup::new(&scene, &arch, &mut reg).unwrap();
        let cycle = vv_cycle::run(&setup)
            .map_err(|e| TestCaseError::fail(format!("cycle model: {e}\n{src}\n{sets:?}")))?;
        prop_assert!(t0.elapsed() < Duration::from_secs(60), "took {:?}", t0.elapsed());
        prop_assert_eq!(float.image.rgb.len(), (w * h) as usize);
        prop_assert_eq!(truth.image.rgb.len(), (w * h) as usize);
        prop_assert!(cycle.image == fixed.image, "cycle image differs from the bit-true image\n{}\n{:?}", src, sets);
    }
}
