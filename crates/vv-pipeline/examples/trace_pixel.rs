//! Debug: follows the bit-true model's nodes through one pixel and prints, for every tested
//! node, the fixed and float ranges of each object (`trace_pixel SCENE X Y [SIZE]`).
use glam::DVec3;
use std::path::Path;
use vv_pipeline::arch::ArchConfig;
use vv_pipeline::functional::{Leaf, Node, Setup, Tested};
use vv_ref::screen::{node_box, screen_objects};
use vv_ref::{Counters, LocalQuadric};
use vv_scene::{parse_def, Scene};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let path = Path::new(&a[1]);
    let (px, py): (u32, u32) = (a[2].parse().unwrap(), a[3].parse().unwrap());
    let src = std::fs::read_to_string(path).unwrap();
    let mut def = parse_def(&src, &a[1]).unwrap();
    if let Some(n) = a.get(4) {
        def.camera.near = n.parse().unwrap();
    }
    let scene = Scene::from_def(def, path.parent().unwrap()).unwrap();
    let arch = ArchConfig::baseline();
    let mut reg = vv_fixed::DatapathRegistry::new();
    let setup = Setup::new(&scene, &arch, &mut reg).unwrap();
    let objs = screen_objects(&scene);
    let zscale = 1.0 / (1u64 << arch.algorithm.depth_bits) as f64;
    let mut stack = vec![setup.root(&mut reg)];
    let mut n = Counters::default();
    let cf = setup.u.coeff.fmt;
    while let Some(mut node) = stack.pop() {
        let before: Node = node.clone();
        let t = setup.test(&mut node, &mut reg, &mut n);
        let (c, h) = node_box(node.x0, node.y0, node.size, node.z0, node.z1, zscale);
        for e in &before.objs {
            if e.inside {
                continue;
            }
            let fq: Vec<LocalQuadric> = objs[e.id]
                .quadrics
                .iter()
                .map(|m| {
                    let l = LocalQuadric::from_screen(m, c, h);
                    if node.size == 1 {
                        l.centre_ray()
                    } else {
                        l
                    }
                })
                .collect();
            let (flo, fhi) = fq[0].bounds();
            let q = &before.quadrics(e)[0];
            let s = cf.resolution() * 2f64.powi(-q.exp);
            let (lo, hi) =
                vv_pipeline::datapath::evaluator::bounds(q, &setup.u, &mut vv_fixed::NoCount);
            println!(
                "size {:3} z [{:5},{:5}) obj {} fixed [{:+.6e}, {:+.6e}] err {:.3e} ({} ulps, exp {}) float [{:+.6e}, {:+.6e}]",
                node.size, node.z0, node.z1, e.id, lo as f64 * s, hi as f64 * s, q.err as f64 * s, q.err, q.exp, flo, fhi
            );
        }
        let crossing = match t {
            Tested::Empty => continue,
            Tested::Kept { crossing } => crossing,
        };
        let mut kids = Vec::new();
        let mut leaves = Vec::new();
        setup.expand(
            node,
            crossing,
            |x0, y0, s| px >= x0 && px < x0 + s && py >= y0 && py < y0 + s,
            &mut reg,
            &mut n,
            &mut kids,
            &mut leaves,
        );
        let mut stop = false;
        for l in &leaves {
            println!("LEAF {l:?}");
            if matches!(l, Leaf::Hit { .. }) {
                stop = true;
            }
        }
        if stop {
            break;
        }
        for k in kids.into_iter().rev() {
            stack.push(k);
        }
    }
    let _ = DVec3::ZERO;
}
