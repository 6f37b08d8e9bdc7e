//! Fixed vs float on a scene, with the camera's near/far optionally replaced: PSNR of the
//! 8-bit images, max channel error, pixels off by more than 8 levels, overflow counts.
//!
//! `cargo run --release -p vv-pipeline --example fixed_vs_float -- [--size N] [--grid]
//!  [--arch FILE] [--rim] SCENE...` ; `--grid` runs near ∈ {0.05, 0.1, 0.3, 1} ×
//! far ∈ {10, 100, 1000} (docs/FIXED_POINT.md, "Stability over cameras").
use std::path::Path;
use vv_pipeline::arch::ArchConfig;
use vv_scene::{parse_def, Scene};

fn psnr(a: &[u8], b: &[u8]) -> (f64, u8, usize) {
    let mut se = 0.0;
    let mut max = 0u8;
    let mut px8 = 0usize;
    for (pa, pb) in a.chunks(3).zip(b.chunks(3)) {
        let mut m = 0u8;
        for k in 0..3 {
            let d = pa[k].abs_diff(pb[k]);
            se += (d as f64).powi(2);
            m = m.max(d);
        }
        max = max.max(m);
        if m > 8 {
            px8 += 1;
        }
    }
    let mse = se / a.len() as f64;
    let p = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    (p, max, px8)
}

fn main() {
    let mut size = 256u32;
    let mut grid = false;
    let mut rim = false;
    let mut arch = ArchConfig::baseline();
    let mut scenes = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--size" => size = args.next().unwrap().parse().unwrap(),
            "--grid" => grid = true,
            "--rim" => rim = true,
            "--arch" => arch = ArchConfig::load(Path::new(&args.next().unwrap())).unwrap(),
            _ => scenes.push(a),
        }
    }
    let cams: Vec<Option<(f64, f64)>> = if grid {
        let mut v = Vec::new();
        for n in [0.05, 0.1, 0.3, 1.0] {
            for f in [10.0, 100.0, 1000.0] {
                v.push(Some((n, f)));
            }
        }
        v
    } else {
        vec![None]
    };
    for s in &scenes {
        let path = Path::new(s);
        let src = std::fs::read_to_string(path).unwrap();
        let base = path.parent().unwrap();
        for cam in &cams {
            let mut def = parse_def(&src, s).unwrap();
            let aspect = def.camera.height as f64 / def.camera.width as f64;
            def.camera.width = size;
            def.camera.height = ((size as f64 * aspect).round() as u32).max(1);
            if let Some((n, f)) = cam {
                def.camera.near = *n;
                def.camera.far = *f;
            }
            let (n, f) = (def.camera.near, def.camera.far);
            let scene = match Scene::from_def(def, base) {
                Ok(s) => s,
                Err(e) => {
                    println!("{s} near {n} far {f}: invalid {e:?}");
                    continue;
                }
            };
            let t = std::time::Instant::now();
            let g = vv_ref::render(&scene, &arch.algorithm);
            let fx = vv_pipeline::render(&scene, &arch).unwrap();
            let (a, b) = (g.image.to_rgb8(), fx.image.to_rgb8());
            let (p, max, px8) = psnr(&a, &b);
            let ovf: Vec<String> = fx
                .fixed_point
                .iter()
                .filter(|(_, r)| r.counters.overflows > 0)
                .map(|(k, r)| format!("{k} {}", r.counters.overflows))
                .collect();
            println!(
                "{s} near {n} far {f}: {p:.2} dB max {max} >8: {px8} tests {}/{} hits {}/{} ovf [{}] {:.1}s",
                fx.counters.tests,
                g.counters.tests,
                fx.counters.hits,
                g.counters.hits,
                ovf.join(", "),
                t.elapsed().as_secs_f64()
            );
            if rim {
                let w = scene.camera.width as usize;
                for (i, (pa, pb)) in a.chunks(3).zip(b.chunks(3)).enumerate() {
                    let m = (0..3).map(|k| pa[k].abs_diff(pb[k])).max().unwrap();
                    if m > 8 {
                        println!("  px ({}, {}) float {:?} fixed {:?}", i % w, i / w, pa, pb);
                    }
                }
            }
        }
    }
}
