//! Convergence of the ground truth: renders a scene with the default steps and with every
//! step halved (and quartered), and prints the largest change in 8-bit levels, the pixels
//! that moved and the host time of each.
//!
//! `cargo run --release -p vv-truth --example converge -- configs/scenes/figure4.ron [SIZE]`

use std::path::Path;
use std::time::Instant;
use vv_scene::Scene;
use vv_truth::TruthConfig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = Path::new(
        args.get(1)
            .map_or("configs/scenes/figure4.ron", |s| s.as_str()),
    );
    let size: Option<u32> = args.get(2).map(|s| s.parse().expect("SIZE is a number"));
    let src = std::fs::read_to_string(path).expect("scene file");
    let scene = Scene::parse(
        &src,
        &path.display().to_string(),
        path.parent().unwrap(),
        size.map(|s| (s, s)),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let cfg = TruthConfig::default();
    let t = Instant::now();
    let base = vv_truth::render(&scene, &cfg);
    println!(
        "default: {:.3} s, {:?}",
        t.elapsed().as_secs_f64(),
        base.counters
    );
    let a = base.image.to_rgb8();
    for f in [2.0, 4.0] {
        let t = Instant::now();
        let r = vv_truth::render(&scene, &cfg.refined(f));
        let s = t.elapsed().as_secs_f64();
        let b = r.image.to_rgb8();
        let max = a
            .iter()
            .zip(&b)
            .map(|(x, y)| x.abs_diff(*y))
            .max()
            .unwrap_or(0);
        let moved = a.chunks(3).zip(b.chunks(3)).filter(|(x, y)| x != y).count();
        println!("step / {f}: {s:.3} s, max {max} level(s), {moved} pixels moved");
    }
}
