//! Robustness of scene loading: `Scene::parse` never panics, whatever the text, and either
//! loads or returns one located line (`x.ron:LINE:COL: ...`). A scene that loads renders with
//! the golden model and the ground truth without panics and with finite pixels.

use proptest::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use vv_ref::GoldenConfig;
use vv_scene::{Scene, SceneError};
use vv_truth::TruthConfig;

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenes")
}

fn shipped() -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = std::fs::read_dir(scenes_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    assert!(v.len() >= 7, "shipped scenes not found");
    v
}

/// Cheap ground truth: coarse free-form leaves, few bisections, and at most 48·256 integration
/// steps per ray so that a tiny texel or a huge density cannot make the march long.
fn cheap_truth() -> TruthConfig {
    TruthConfig {
        leaf_fraction: 1.0 / 4096.0,
        leaf_samples: 2,
        bisection_steps: 16,
        max_steps: 48 * 256,
        ..TruthConfig::default()
    }
}

/// The error is one line naming `x.ron:` and a line number.
fn check_error(e: &SceneError, src: &str) -> Result<(), String> {
    let s = e.to_string();
    if s.lines().count() != 1 || s.contains('\n') || s.contains('\r') {
        return Err(format!(
            "error is not one line: {s:?}\n--- input ---\n{src}"
        ));
    }
    let Some(rest) = s.strip_prefix("x.ron:") else {
        return Err(format!(
            "error does not start with `x.ron:`: {s}\n--- input ---\n{src}"
        ));
    };
    let line: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    match line.parse::<usize>() {
        Ok(n) if n >= 1 && n <= src.lines().count().max(1) + 1 => Ok(()),
        _ => Err(format!(
            "error names no valid line number: {s}\n--- input ---\n{src}"
        )),
    }
}

fn all_finite(rgb: &[[f64; 3]]) -> bool {
    rgb.iter().flatten().all(|v| v.is_finite() && *v >= 0.0)
}

/// Set ROBUST_TRACE=1 to see which inputs load and why the others are rejected.
fn trace() -> bool {
    std::env::var_os("ROBUST_TRACE").is_some()
}

/// Parses `src`; on success renders it at 8×8 with both renderers. Ok(loaded) or a
/// description of the failure.
fn exercise(src: &str, render: bool) -> Result<bool, String> {
    let base = scenes_dir();
    let parsed = catch_unwind(AssertUnwindSafe(|| Scene::parse(src, "x.ron", &base, None)))
        .map_err(|_| format!("Scene::parse panicked on\n{src}"))?;
    if let Err(e) = parsed {
        if trace() {
            eprintln!("REJECT {e}");
        }
        return check_error(&e, src).map(|_| false);
    }
    if trace() {
        eprintln!("LOADED {src}");
    }
    if !render {
        return Ok(true);
    }
    let scene = match Scene::parse(src, "x.ron", &base, Some((8, 8))) {
        Ok(s) => s,
        // Overriding the size may only fail for reasons located like any other.
        Err(e) => return check_error(&e, src).map(|_| true),
    };
    let g = catch_unwind(AssertUnwindSafe(|| {
        vv_ref::render(&scene, &GoldenConfig::default())
    }))
    .map_err(|_| format!("golden render panicked on\n{src}"))?;
    if !all_finite(&g.image.rgb) {
        return Err(format!(
            "golden image not finite: {:?}\n--- input ---\n{src}",
            g.image.rgb
        ));
    }
    let t = catch_unwind(AssertUnwindSafe(|| {
        vv_truth::render(&scene, &cheap_truth())
    }))
    .map_err(|_| format!("truth render panicked on\n{src}"))?;
    if !all_finite(&t.image.rgb) {
        return Err(format!(
            "truth image not finite: {:?}\n--- input ---\n{src}",
            t.image.rgb
        ));
    }
    Ok(true)
}

const TOKENS: &[&str] = &[
    "NaN",
    "inf",
    "-inf",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999999999",
    "-1",
    "0",
    "[]",
    "[0.0]",
    "[1e300, 1e300, 1e300]",
    "()",
    "bogus_key: 1.0, ",
    "radius: 1.0, ",
    "\"",
    "\"a\nb\"",
    "/*",
    "//",
    ",",
    ":",
    "(",
    ")",
    "[",
    "]",
    "Some(\"puffs\")",
    "None",
    "r#name",
    "é",
    "\u{0}",
];

#[derive(Debug, Clone)]
enum Mutation {
    Delete(f64, usize),
    Duplicate(f64, usize),
    Replace(f64, usize, usize),
    Insert(f64, usize),
    /// Replaces the number at the k-th numeric literal with a token.
    Number(usize, usize),
}

fn arb_mutation() -> impl Strategy<Value = Mutation> {
    let tok = 0..TOKENS.len();
    prop_oneof![
        (0.0f64..1.0, 1usize..40).prop_map(|(p, n)| Mutation::Delete(p, n)),
        (0.0f64..1.0, 1usize..60).prop_map(|(p, n)| Mutation::Duplicate(p, n)),
        (0.0f64..1.0, 0usize..12, tok.clone()).prop_map(|(p, n, t)| Mutation::Replace(p, n, t)),
        (0.0f64..1.0, tok.clone()).prop_map(|(p, t)| Mutation::Insert(p, t)),
        (0usize..200, tok).prop_map(|(k, t)| Mutation::Number(k, t)),
    ]
}

fn apply(src: &str, m: &Mutation) -> String {
    let b = src.as_bytes();
    let at = |p: f64| ((p * b.len() as f64) as usize).min(b.len());
    let out: Vec<u8> = match *m {
        Mutation::Delete(p, n) => {
            let i = at(p);
            let j = (i + n).min(b.len());
            [&b[..i], &b[j..]].concat()
        }
        Mutation::Duplicate(p, n) => {
            let i = at(p);
            let j = (i + n).min(b.len());
            [&b[..j], &b[i..j], &b[j..]].concat()
        }
        Mutation::Replace(p, n, t) => {
            let i = at(p);
            let j = (i + n).min(b.len());
            [&b[..i], TOKENS[t].as_bytes(), &b[j..]].concat()
        }
        Mutation::Insert(p, t) => {
            let i = at(p);
            [&b[..i], TOKENS[t].as_bytes(), &b[i..]].concat()
        }
        Mutation::Number(k, t) => {
            // Spans of numeric literals (digits, '.', 'e', '-').
            let mut spans = Vec::new();
            let mut i = 0;
            while i < b.len() {
                let starts = b[i].is_ascii_digit()
                    && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'));
                if starts {
                    let mut j = i;
                    while j < b.len()
                        && (b[j].is_ascii_digit() || matches!(b[j], b'.' | b'e' | b'-'))
                    {
                        j += 1;
                    }
                    spans.push((i, j));
                    i = j;
                } else {
                    i += 1;
                }
            }
            if spans.is_empty() {
                b.to_vec()
            } else {
                let (i, j) = spans[k % spans.len()];
                [&b[..i], TOKENS[t].as_bytes(), &b[j..]].concat()
            }
        }
    };
    String::from_utf8_lossy(&out).into_owned()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random mutations of the shipped scenes: parse never panics; an error is one located
    /// line; a scene that still loads renders with finite pixels.
    #[test]
    fn mutated_shipped_scenes_never_panic(which in 0usize..64,
                                          muts in prop::collection::vec(arb_mutation(), 1..4)) {
        let scenes = shipped();
        let (_, src) = &scenes[which % scenes.len()];
        let mut s = src.clone();
        for m in &muts {
            s = apply(&s, m);
        }
        if let Err(e) = exercise(&s, true) {
            return Err(TestCaseError::fail(e));
        }
    }
}

/// Numbers from all over the f64 range, with the ordinary ones well represented.
fn extreme() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![
        40 => -5.0f64..5.0,
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(1e-300),
        1 => Just(5e-324),
        1 => Just(1e-9),
        1 => Just(1e-6),
        1 => Just(1e6),
        1 => Just(1e12),
        1 => Just(1e150),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(f64::MAX),
        1 => (-300i32..300).prop_map(|e| 10f64.powi(e)),
        1 => (-300i32..300).prop_map(|e| -(10f64.powi(e))),
    ]
}

fn positive_extreme() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![
        30 => 0.01f64..5.0,
        1 => Just(1e-300),
        1 => Just(5e-324),
        1 => Just(1e-9),
        1 => Just(1e-6),
        1 => Just(1e6),
        1 => Just(1e12),
        1 => Just(1e150),
        1 => Just(1e300),
        1 => Just(f64::MAX),
        1 => (-300i32..300).prop_map(|e| 10f64.powi(e)),
    ]
}

fn v3(s: impl Strategy<Value = f64> + Clone) -> impl Strategy<Value = String> + Clone {
    (s.clone(), s.clone(), s).prop_map(|(a, b, c)| format!("[{a:?}, {b:?}, {c:?}]"))
}

fn arb_shape() -> impl Strategy<Value = String> + Clone {
    prop_oneof![
        positive_extreme().prop_map(|r| format!("Sphere(radius: {r:?})")),
        v3(positive_extreme()).prop_map(|r| format!("Ellipsoid(radii: {r})")),
        positive_extreme().prop_map(|r| format!("Cylinder(radius: {r:?})")),
        prop_oneof![Just(1e-300), Just(1e-9), 0.1f64..89.9, Just(89.999_999)]
            .prop_map(|a| format!("Cone(half_angle_deg: {a:?})")),
        positive_extreme().prop_map(|f| format!("Paraboloid(focal_length: {f:?})")),
        (v3(extreme()), extreme()).prop_map(|(n, d)| format!("Plane(normal: {n}, offset: {d:?})")),
        // Coefficients spanning many orders of magnitude.
        (
            prop::array::uniform10(-1.0f64..1.0),
            prop::array::uniform10(-150i32..150)
        )
            .prop_map(|(m, e)| {
                let k: Vec<String> = (0..10)
                    .map(|i| format!("{:?}", m[i] * 10f64.powi(e[i])))
                    .collect();
                format!("Raw(coefficients: [{}])", k.join(", "))
            }),
        // A sphere's coefficients scaled by one factor.
        extreme().prop_map(|s| format!(
            "Raw(coefficients: [{:?}, {:?}, {:?}, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, {:?}])",
            -s, -s, -s, s
        )),
    ]
}

fn arb_transform() -> impl Strategy<Value = String> + Clone {
    (v3(extreme()), v3(extreme()), v3(positive_extreme()))
        .prop_map(|(t, r, s)| format!("(translate: {t}, rotate_deg: {r}, scale: {s})"))
}

fn arb_material() -> impl Strategy<Value = String> + Clone {
    let col =
        v3(prop_oneof![30 => 0.0f64..1.0, 1 => Just(1e6), 1 => Just(1e300), 1 => Just(f64::MAX)]);
    let k = prop_oneof![20 => 0.0f64..2.0, 1 => Just(1e300), 1 => Just(f64::MAX), 1 => Just(1e6), 1 => Just(1e30)];
    prop_oneof![
        (col.clone(), k.clone(), k.clone(), k.clone(), k).prop_map(|(c, a, d, s, sh)| format!(
            "Opaque(color: {c}, ambient: {a:?}, diffuse: {d:?}, specular: {s:?}, shininess: {sh:?})"
        )),
        (
            col,
            prop_oneof![
                Just(0.0),
                Just(1e-6),
                0.0f64..3.0,
                Just(1e6),
                Just(1e300),
                Just(f64::MAX)
            ],
            any::<bool>(),
            any::<bool>()
        )
            .prop_map(|(c, d, tex, inv)| format!(
                "Translucent(color: {c}, density: {d:?}{}{})",
                if tex { ", texture: Some(\"t\")" } else { "" },
                if inv { ", opacity: Inverse" } else { "" }
            )),
    ]
}

fn arb_object() -> impl Strategy<Value = String> + Clone {
    (
        arb_shape(),
        arb_transform(),
        prop::collection::vec((arb_shape(), arb_transform(), extreme()), 0..3),
        arb_material(),
    )
        .prop_map(|(shape, tr, perts, mat)| {
            let p: Vec<String> = perts
                .iter()
                .map(|(s, t, a)| format!("(shape: {s}, transform: {t}, amplitude: {a:?})"))
                .collect();
            format!(
                "(name: \"o\", shape: {shape}, transform: {tr}, perturbations: [{}], material: {mat})",
                p.join(", ")
            )
        })
}

fn arb_camera() -> impl Strategy<Value = String> + Clone {
    let pos = prop_oneof![
        16 => v3(-5.0f64..5.0),
        1 => v3(extreme()),
        1 => Just("[0.0, 0.0, 0.0]".to_string()),
        1 => Just("[0.0, 1.0, 0.0]".to_string()),
    ];
    let fov =
        prop_oneof![12 => 1.0f64..170.0, 1 => Just(179.999), 1 => Just(1e-9), 1 => Just(1e-300)];
    let nf = prop_oneof![
        12 => (0.01f64..2.0, 2.0f64..50.0),
        1 => Just((1e-9, 1e12)),
        1 => Just((1e-3, 1e6)),
        1 => Just((1e-300, 1e300)),
        1 => Just((1.0, 1.0 + 1e-12)),
        1 => (positive_extreme(), positive_extreme()),
    ];
    (pos.clone(), pos.clone(), prop_oneof![12 => Just("[0.0, 1.0, 0.0]".to_string()), 1 => v3(extreme())],
     fov, nf)
        .prop_map(|(e, t, u, f, (n, fa))| format!(
            "(eye: {e}, target: {t}, up: {u}, fov_deg: {f:?}, near: {n:?}, far: {fa:?}, width: 8, height: 8)"
        ))
}

fn arb_scene() -> impl Strategy<Value = String> + Clone {
    (
        arb_camera(),
        v3(prop_oneof![40 => 0.0f64..1.0, 1 => Just(1e300)]),
        prop::collection::vec(
            prop_oneof![
                (v3(extreme()), v3(0.0f64..2.0))
                    .prop_map(|(d, c)| format!("Directional(direction: {d}, color: {c})")),
                (v3(extreme()), v3(0.0f64..2.0))
                    .prop_map(|(p, c)| format!("Point(position: {p}, color: {c})")),
            ],
            0..3,
        ),
        arb_transform(),
        prop_oneof![Just("Layered"), Just("Spherical")],
        prop::collection::vec(arb_object(), 0..3),
    )
        .prop_map(|(cam, bg, lights, ttr, param, objs)| {
            format!(
                "(\n camera: {cam},\n background: {bg},\n lights: [{}],\n textures: [(name: \"t\", transform: {ttr}, parameterization: {param}, source: Noise(seed: 1, size: [8, 8, 4], octaves: 2, cells: 2))],\n objects: [\n  {}\n ],\n)",
                lights.join(", "),
                objs.join(",\n  ")
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, failure_persistence: None, ..ProptestConfig::default() })]

    /// Structurally valid scenes with extreme numbers: load or a located error; a loaded scene
    /// renders with finite pixels.
    #[test]
    fn extreme_numbers_never_panic(src in arb_scene()) {
        if let Err(e) = exercise(&src, true) {
            return Err(TestCaseError::fail(e));
        }
    }
}

fn scene_with(camera: &str, objects: &str) -> String {
    format!("(\n camera: {camera},\n lights: [Directional(direction: [-0.5, -0.7, -1.0], color: [1.0, 1.0, 1.0])],\n objects: [\n  {objects}\n ],\n)")
}

const CAM: &str =
    "(eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 40.0, near: 1.0, far: 10.0, width: 8, height: 8)";

/// The cases the brief names, one by one, so a regression names its case.
#[test]
fn named_extreme_cases() {
    let ball =
        "(name: \"b\", shape: Sphere(radius: 1.0), material: Opaque(color: [1.0, 0.5, 0.2]))";
    let cases = [
        scene_with(CAM, "(name: \"b\", shape: Sphere(radius: 1e-300), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with(CAM, "(name: \"b\", shape: Sphere(radius: 1.0), transform: (scale: [1e300, 1e300, 1e300]), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with(CAM, "(name: \"b\", shape: Sphere(radius: 1.0), transform: (scale: [1e-300, 1e-300, 1e-300]), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with(CAM, "(name: \"b\", shape: Sphere(radius: 1e200), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with(CAM, "(name: \"b\", shape: Ellipsoid(radii: [1e-200, 1.0, 1.0]), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with(CAM, "(name: \"b\", shape: Raw(coefficients: [-1e-6, -1.0, -1e6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with(CAM, "(name: \"b\", shape: Raw(coefficients: [-1e300, -1e300, -1e300, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e300]), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with(CAM, "(name: \"b\", shape: Sphere(radius: 1.0), material: Opaque(color: [1e300, 1e300, 1e300], diffuse: 1e300))"),
        scene_with(CAM, "(name: \"b\", shape: Sphere(radius: 1.0), material: Opaque(color: [1.0, 1.0, 1.0], shininess: 1e300))"),
        scene_with(CAM, "(name: \"b\", shape: Sphere(radius: 1.0), material: Translucent(color: [1e300, 1.0, 1.0], density: 1e300)),\n (name: \"c\", shape: Sphere(radius: 0.8), material: Translucent(color: [1.0, 1.0, 1.0], density: f64::MAX))".replace("f64::MAX", &format!("{:?}", f64::MAX)).as_str()),
        scene_with(CAM, "(name: \"p\", shape: Plane(normal: [1e200, 1e200, 0.0], offset: 0.0), material: Opaque(color: [1.0, 0.5, 0.2]))"),
        scene_with("(eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 179.999, near: 1.0, far: 10.0, width: 8, height: 8)", ball),
        scene_with("(eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 40.0, near: 1e-9, far: 1e12, width: 8, height: 8)", ball),
        scene_with("(eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 4.0], fov_deg: 40.0, near: 1.0, far: 10.0, width: 8, height: 8)", ball),
        scene_with("(eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], up: [0.0, 0.0, 1.0], fov_deg: 40.0, near: 1.0, far: 10.0, width: 8, height: 8)", ball),
        scene_with("(eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], up: [0.0, 1e-300, 1.0], fov_deg: 40.0, near: 1.0, far: 10.0, width: 8, height: 8)", ball),
        scene_with("(eye: [1e300, 0.0, 4.0], target: [-1e300, 0.0, 0.0], fov_deg: 40.0, near: 1.0, far: 10.0, width: 8, height: 8)", ball),
        scene_with("(eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 40.0, near: 1.0, far: 10.0, width: 1, height: 8192)", ball),
        // Found by extreme_numbers_never_panic: near 1e-9 makes eq. (4) so ill-conditioned that
        // a tiny segment's length rounded below zero and a pixel went negative.
        r#"(
 camera: (eye: [0.0, 0.0, -0.36781794603117085], target: [0.0, 0.0, 0.0], up: [0.0, 1.0, 0.0], fov_deg: 1.0, near: 1e-9, far: 1.1261804191222404, width: 8, height: 8),
 background: [0.0, 0.0, 0.0],
 lights: [],
 textures: [(name: "t", transform: (translate: [1.0, 0.0, 0.0], rotate_deg: [0.0, 0.0, 0.0], scale: [0.01, 0.01, 0.01]), parameterization: Layered, source: Noise(seed: 1, size: [8, 8, 4], octaves: 2, cells: 2))],
 objects: [
  (name: "o", shape: Cone(half_angle_deg: 77.86836085282634), transform: (translate: [0.0, -2.9626742339906618, 0.0], rotate_deg: [0.0, 0.0, 0.0], scale: [0.01, 0.01, 0.01]), perturbations: [], material: Translucent(color: [0.0, 0.0, 0.34771720852298105], density: 1e-6))
 ],
)"#.to_string(),
    ];
    let mut failures = Vec::new();
    for (i, src) in cases.iter().enumerate() {
        match exercise(src, true) {
            Ok(true) => eprintln!("case {i}: loads"),
            Ok(false) => eprintln!(
                "case {i}: {}",
                Scene::parse(src, "x.ron", Path::new("."), None).unwrap_err()
            ),
            Err(e) => failures.push(format!("case {i}: {e}")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// A texture name with a newline must not break the one-line error.
#[test]
fn error_with_newline_in_a_name_is_one_line() {
    let src = "(camera: (eye: [0.0, 0.0, 4.0], target: [0.0, 0.0, 0.0], fov_deg: 40.0, near: 1.0, far: 10.0, width: 8, height: 8),\n objects: [(name: \"c\", shape: Sphere(radius: 1.0), material: Translucent(color: [1.0, 1.0, 1.0], density: 1.0, texture: Some(\"a\\nb\")))])";
    let e = Scene::parse(src, "x.ron", Path::new("."), None).unwrap_err();
    check_error(&e, src).unwrap();
}
