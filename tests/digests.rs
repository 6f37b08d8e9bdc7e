//! Regressions in the bit-true image are caught: for every shipped scene (configs/scenes/*.ron)
//! × every shipped architecture (configs/arch/*.ron), the bit-true functional model
//! (`vv_pipeline::render`) at 24×24 gives an image digest and its key counters, which must
//! equal the checked-in `tests/golden/fixed_digests.txt`.
//!
//! The functional and cycle models share every datapath step, so their equality cannot see a
//! datapath change; this file can. When a change of the image is intended, re-bless with
//!
//! ```sh
//! VVSIM_BLESS=1 cargo test -p vvsim --test digests
//! ```
//!
//! and give the reason in the commit message (docs/FIXED_POINT.md, "Regression digests").
//! The image does not depend on the `cycle` section except `cycle.skips.setup_culling` and
//! `cycle.skips.bound_test_culling`, which the functional model follows.

mod support;
use support::*;

use std::fmt::Write;
use vv_pipeline::ArchConfig;
use vv_scene::{Frame, Scene};

/// Image side of the digests: small enough for a debug test, large enough that every scene
/// shows every object.
const SIZE: u32 = 24;
const GOLDEN: &str = "tests/golden/fixed_digests.txt";

/// 64-bit FNV-1a.
fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Digest of a bit-true image: every channel's f64 bits (the resolved colour words, exact), so
/// a change of one colour ulp anywhere changes it.
fn image_digest(f: &Frame) -> u64 {
    let mut bytes = Vec::with_capacity(f.rgb.len() * 24 + 8);
    bytes.extend_from_slice(&f.width.to_le_bytes());
    bytes.extend_from_slice(&f.height.to_le_bytes());
    for p in &f.rgb {
        for c in p {
            bytes.extend_from_slice(&c.to_bits().to_le_bytes());
        }
    }
    fnv1a(bytes)
}

/// Every `*.ron` of a shipped config folder, by file stem, sorted.
fn shipped(dir: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension().is_some_and(|x| x == "ron"))
                .then(|| p.file_stem().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    v.sort();
    v
}

/// One line per scene × architecture.
fn digest_line(name: &str, s: &Scene, arch_name: &str, a: &ArchConfig) -> String {
    let r = vv_pipeline::render(s, a).unwrap();
    let n = &r.counters;
    let sum = r.summary();
    format!(
        "{name} {arch_name} {SIZE}x{SIZE} image={:016x} nodes={} tests={} segments={} hits={} terminated={} overflows={}",
        image_digest(&r.image),
        n.nodes_visited,
        n.tests,
        n.uniform_segments + n.leaf_segments,
        n.hits,
        n.early_terminated_pixels,
        sum.overflows,
    )
}

fn current() -> String {
    let mut out = String::from(
        "# Bit-true image digests (FNV-1a of the f64 bits of every channel) and key counters of\n\
         # vv_pipeline::render per shipped scene x architecture at 24x24. Checked by tests/digests.rs.\n\
         # Update only with `VVSIM_BLESS=1 cargo test -p vvsim --test digests`, and give the reason in\n\
         # the commit message (docs/FIXED_POINT.md, \"Regression digests\").\n",
    );
    let archs: Vec<(String, ArchConfig)> = shipped("configs/arch")
        .into_iter()
        .map(|a| {
            let c = ArchConfig::load(&root().join(format!("configs/arch/{a}.ron"))).unwrap();
            (a, c)
        })
        .collect();
    for name in shipped("configs/scenes") {
        let s = scene(&name, SIZE);
        for (an, a) in &archs {
            let _ = writeln!(out, "{}", digest_line(&name, &s, an, a));
        }
    }
    out
}

#[test]
fn fixed_image_digests_match_the_golden_file() {
    let path = root().join(GOLDEN);
    let now = current();
    if std::env::var_os("VVSIM_BLESS").is_some_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &now).unwrap();
        eprintln!(
            "blessed {}: give the reason in the commit message",
            path.display()
        );
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_default();
    let key = |l: &str| l.split(" image=").next().unwrap_or("").to_string();
    let lines = |t: &str| -> Vec<String> {
        t.lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(str::to_string)
            .collect()
    };
    let (w, n) = (lines(&want), lines(&now));
    let mut diff = String::new();
    for l in &n {
        match w.iter().find(|x| key(x) == key(l)) {
            Some(x) if x == l => {}
            Some(x) => {
                let _ = writeln!(diff, "  was: {x}\n  now: {l}");
            }
            None => {
                let _ = writeln!(diff, "  new: {l}");
            }
        }
    }
    for x in &w {
        if !n.iter().any(|l| key(l) == key(x)) {
            let _ = writeln!(diff, "  gone: {x}");
        }
    }
    assert!(
        diff.is_empty(),
        "the bit-true image or its counters changed ({GOLDEN}):\n{diff}\
         If the change is intended, run `VVSIM_BLESS=1 cargo test -p vvsim --test digests` and \
         give the reason in the commit message."
    );
}

#[test]
fn digest_sees_one_ulp() {
    let mut f = Frame::new(2, 2);
    let a = image_digest(&f);
    f.rgb[3][1] = f64::from_bits(1);
    assert_ne!(a, image_digest(&f));
    assert_eq!(fnv1a(*b"a"), 0xaf63_dc4c_8601_ec8c);
}
