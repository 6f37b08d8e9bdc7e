//! Conservative culling, proven by test (issue 9, item 8).
//!
//! Random (quadric or free form, node) cases, each tested by the float golden model's interval
//! test (`vv_ref::LocalQuadric::bounds`, `vv_ref::golden::free_form_range`) and by the
//! fixed-point evaluator's (`vv_pipeline::datapath::evaluator`) at the baseline and narrow
//! formats. A case is a random root quadric (half of them free forms with 1–3 perturbations
//! and a random range of w⁴) whose surface is planted through the root box, followed down a
//! random path of child boxes (octree, z-only and xy-only halvings; a quarter of the paths
//! become the pixel-centre ray part way down, as the pipeline does at pixel level), half of
//! the paths steering towards the planted surface point as a subdivision does: every node on
//! the path is a case. The node is sampled densely (a 5×5×5 grid with its corners, faces and
//! centre, plus 16 random points; 33 points along the ray), with F evaluated in f64 on the
//! node's exact local form.
//!
//! Asserted: no model ever culls (classifies outside) a node with a sample F ≥ tol, nor
//! classifies inside a node with a sample F < −tol (tol = 10⁻⁹ of the terms' magnitudes at
//! the point, rounding of the f64 reference). Reported: the inefficiency, the share of
//! "crossing" verdicts among nodes whose samples all have one sign (no surface found in them).
//!
//! `cargo test -p vv-pipeline --test conservative -- --nocapture` runs 10⁶ cases and prints
//! the counts; `-- --ignored` (best with `--release`) runs 10⁷ more (results in
//! docs/FIXED_POINT.md, "Conservative culling"). A deliberately broken test (the float range
//! shrunk by 5 % at each end) is run beside the real ones and must be caught.

use glam::DVec3;
use vv_fixed::DatapathRegistry;
use vv_pipeline::datapath::evaluator::{self as ev, Class, FxQuadric, Half};
use vv_pipeline::datapath::w4::{factors_of_f64, Factor};
use vv_pipeline::{ArchConfig, Units};
use vv_ref::golden::free_form_range;
use vv_ref::LocalQuadric;
use vv_scene::quadric::r_cubed;

/// splitmix64.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    /// ± 2^[lo, hi)
    fn magnitude(&mut self, lo: f64, hi: f64) -> f64 {
        let s = if self.next() & 1 == 0 { 1.0 } else { -1.0 };
        s * self.range(lo, hi).exp2()
    }
}

fn random_quadric(rng: &mut Rng) -> LocalQuadric {
    // Coefficient magnitudes spread over 2^±6 with a random overall scale: the mix of sizes
    // a screen-space quadric has at the root.
    let scale = rng.range(-8.0, 8.0);
    let mut m = || rng.magnitude(scale - 6.0, scale + 6.0);
    LocalQuadric {
        a: [m(), m(), m(), m(), m(), m()],
        b: [m(), m(), m()],
        c: m(),
    }
}

/// A bump's quadric: a random ellipsoid-like quadric (negative definite part) centred in the
/// box, positive around its centre.
fn random_bump(rng: &mut Rng) -> LocalQuadric {
    let r = rng.range(0.2, 1.0);
    let centre = [
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
    ];
    let k = [
        rng.range(0.5, 2.0),
        rng.range(0.5, 2.0),
        rng.range(0.5, 2.0),
    ];
    // q = r² − Σ kᵢ (uᵢ − cᵢ)² (+ a small cross term)
    let xy = rng.range(-0.2, 0.2);
    LocalQuadric {
        a: [-k[0], -k[1], -k[2], xy, 0.0, 0.0],
        b: [
            2.0 * k[0] * centre[0],
            2.0 * k[1] * centre[1],
            2.0 * k[2] * centre[2],
        ],
        c: r * r - (0..3).map(|i| k[i] * centre[i] * centre[i]).sum::<f64>(),
    }
}

struct Object {
    q: Vec<LocalQuadric>,
    amps: Vec<f64>,
    w4: (f64, f64),
}

impl Object {
    /// F at a local point, with w⁴ taken inside its range (varying with depth), and the
    /// magnitude of its terms (for the rounding tolerance).
    fn eval(&self, u: DVec3) -> (f64, f64) {
        let w4 = self.w4.0 + (self.w4.1 - self.w4.0) * (1.0 + u.z) / 2.0;
        let q0 = self.q[0].eval(u);
        let mut f = q0;
        let mut mag = terms(&self.q[0], u);
        for (i, a) in self.amps.iter().enumerate() {
            let t = a * w4 * r_cubed(self.q[i + 1].eval(u));
            f += t;
            mag += t.abs() + (a * w4).abs() * r_cubed(terms(&self.q[i + 1], u)) * 1e-3;
        }
        (f, mag)
    }
}

/// Σ |terms| of q at u.
fn terms(q: &LocalQuadric, u: DVec3) -> f64 {
    let a = &q.a;
    (a[0] * u.x * u.x).abs()
        + (a[1] * u.y * u.y).abs()
        + (a[2] * u.z * u.z).abs()
        + 2.0 * ((a[3] * u.x * u.y).abs() + (a[4] * u.x * u.z).abs() + (a[5] * u.y * u.z).abs())
        + (q.b[0] * u.x).abs()
        + (q.b[1] * u.y).abs()
        + (q.b[2] * u.z).abs()
        + q.c.abs()
}

fn random_object(rng: &mut Rng) -> (Object, DVec3) {
    let mut q = vec![random_quadric(rng)];
    let mut amps = vec![];
    if rng.next() & 1 == 0 {
        for _ in 0..1 + rng.below(3) {
            q.push(random_bump(rng));
            amps.push(rng.magnitude(-3.0, 7.0));
        }
    }
    let w4lo = rng.range(0.05, 2.0);
    let w4 = if rng.below(4) == 0 {
        (1.0, 1.0)
    } else {
        (w4lo, w4lo * rng.range(1.0, 3.0))
    };
    let mut o = Object { q, amps, w4 };
    // Plant the surface through a random point of the root box (most of the time).
    let p = DVec3::new(
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
    );
    if rng.below(8) != 0 {
        let (f, _) = o.eval(p);
        o.q[0].c -= f;
    }
    (o, p)
}

#[derive(Default, Debug, Clone, Copy)]
struct Tally {
    cases: u64,
    false_culls: u64,
    false_inside: u64,
    /// Nodes whose samples all had one sign.
    no_surface: u64,
    /// … of which the test said "crossing".
    crossing_without_surface: u64,
    outside: u64,
    inside: u64,
    crossing: u64,
    /// Cases tested after a coefficient or bounds overflow in this path.
    after_overflow: u64,
    /// False culls of a deliberately broken test (the float range shrunk by 5 % of its
    /// width at each end): the sampling must catch it.
    mutant_false_culls: u64,
}

impl Tally {
    fn record(&mut self, class: Class, any_in: bool, any_out: bool, overflowed: bool) {
        self.cases += 1;
        self.after_overflow += overflowed as u64;
        match class {
            Class::Outside => {
                self.outside += 1;
                self.false_culls += any_in as u64;
            }
            Class::Inside => {
                self.inside += 1;
                self.false_inside += any_out as u64;
            }
            Class::Crossing => self.crossing += 1,
        }
    }

    fn inefficiency(&self) -> f64 {
        self.crossing_without_surface as f64 / self.no_surface.max(1) as f64
    }
}

fn class_of(lo: f64, hi: f64) -> Class {
    if lo.is_nan() || hi.is_nan() {
        Class::Crossing
    } else if hi < 0.0 {
        Class::Outside
    } else if lo >= 0.0 {
        Class::Inside
    } else {
        Class::Crossing
    }
}

struct Fixed {
    u: Units,
    reg: DatapathRegistry,
    tally: Tally,
}

impl Fixed {
    fn new(arch: &ArchConfig) -> Fixed {
        let mut reg = DatapathRegistry::new();
        let u = Units::new(&arch.datapath, &mut reg).unwrap();
        Fixed {
            u,
            reg,
            tally: Tally::default(),
        }
    }

    fn overflows(&self) -> u64 {
        [self.u.coeff.id, self.u.bounds.id]
            .iter()
            .map(|&id| self.reg.counters(id).map_or(0, |c| c.overflows))
            .sum()
    }

    /// The factor ranges fᵢ·w⁴ over the node, rounded outward into `pert_factor` words (the
    /// w unit itself is tested in `datapath::w4`).
    fn factors(&self, o: &Object) -> Vec<(Factor, Factor)> {
        o.amps
            .iter()
            .map(|&a| {
                let (lo, hi) = if a >= 0.0 {
                    (a * o.w4.0, a * o.w4.1)
                } else {
                    (a * o.w4.1, a * o.w4.0)
                };
                factors_of_f64(lo, hi, &self.u)
            })
            .collect()
    }
}

fn halves(rng: &mut Rng, ray: bool, towards: Option<DVec3>) -> [Half; 3] {
    let pick = |rng: &mut Rng, axis: usize| {
        let up = match towards {
            Some(p) => p[axis] >= 0.0,
            None => rng.next() & 1 == 0,
        };
        if up {
            Half::Upper
        } else {
            Half::Lower
        }
    };
    if ray {
        return [Half::Keep, Half::Keep, pick(rng, 2)];
    }
    match rng.below(4) {
        0 => [Half::Keep, Half::Keep, pick(rng, 2)],
        1 => [pick(rng, 0), pick(rng, 1), Half::Keep],
        _ => [pick(rng, 0), pick(rng, 1), pick(rng, 2)],
    }
}

fn golden_child(q: &LocalQuadric, h: [Half; 3]) -> LocalQuadric {
    let s = h.map(|x| if x == Half::Keep { 1.0 } else { 0.5 });
    let sg = h.map(|x| match x {
        Half::Keep => 0.0,
        Half::Lower => -0.5,
        Half::Upper => 0.5,
    });
    q.child(s, sg)
}

/// Sample points of a node (the whole box, or the ray u = (0, 0, z)).
fn samples(rng: &mut Rng, ray: bool, out: &mut Vec<DVec3>) {
    out.clear();
    if ray {
        for k in 0..=32 {
            out.push(DVec3::new(0.0, 0.0, -1.0 + k as f64 / 16.0));
        }
        return;
    }
    let g = [-1.0, -0.5, 0.0, 0.5, 1.0];
    for &x in &g {
        for &y in &g {
            for &z in &g {
                out.push(DVec3::new(x, y, z));
            }
        }
    }
    for _ in 0..16 {
        out.push(DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ));
    }
}

struct Report {
    float: Tally,
    baseline: Tally,
    narrow: Tally,
}

/// Runs paths until at least `cases` cases (nodes) have been tested.
fn run(cases: u64, seed: u64) -> Report {
    let mut rng = Rng(seed);
    let mut float = Tally::default();
    let mut fx = [
        Fixed::new(&ArchConfig::baseline()),
        Fixed::new(&ArchConfig::narrow()),
    ];
    let mut pts = Vec::new();
    while float.cases < cases {
        let (mut o, mut p) = random_object(&mut rng);
        let mut fq: Vec<Vec<FxQuadric>> = fx
            .iter_mut()
            .map(|f| {
                o.q.iter()
                    .map(|l| ev::quantise(l, &f.u, &mut f.reg))
                    .collect()
            })
            .collect();
        let before: Vec<u64> = fx.iter().map(|f| f.overflows()).collect();
        let depth = rng.below(17);
        let to_ray = (rng.below(4) == 0).then(|| rng.below(depth + 1));
        let steer = rng.next() & 1 == 0;
        let mut ray = false;
        for level in 0..=depth {
            if level > 0 {
                let h = halves(&mut rng, ray, steer.then_some(p));
                for q in o.q.iter_mut() {
                    *q = golden_child(q, h);
                }
                // The planted point in the child's coordinates.
                for k in 0..3 {
                    p[k] = match h[k] {
                        Half::Keep => p[k],
                        Half::Lower => 2.0 * p[k] + 1.0,
                        Half::Upper => 2.0 * p[k] - 1.0,
                    };
                }
                for (f, qs) in fx.iter_mut().zip(fq.iter_mut()) {
                    for q in qs.iter_mut() {
                        *q = ev::child(q, h, &f.u, &mut f.reg);
                    }
                }
            }
            if to_ray == Some(level) {
                ray = true;
                for q in o.q.iter_mut() {
                    *q = q.centre_ray();
                }
                for qs in fq.iter_mut() {
                    for q in qs.iter_mut() {
                        *q = ev::centre_ray(q);
                    }
                }
            }
            // Dense sampling of the node.
            samples(&mut rng, ray, &mut pts);
            let (mut any_in, mut any_out, mut pos, mut neg) = (false, false, false, false);
            for &u in &pts {
                let (f, mag) = o.eval(u);
                let tol = 1e-9 * mag;
                any_in |= f >= tol;
                any_out |= f < -tol;
                pos |= f >= 0.0;
                neg |= f < 0.0;
            }
            let no_surface = !(pos && neg);
            // Float.
            let (lo, hi) = free_form_range(&o.q, &o.amps, |_| o.w4);
            let c = class_of(lo, hi);
            float.record(c, any_in, any_out, false);
            let w = 0.05 * (hi - lo);
            float.mutant_false_culls +=
                (class_of(lo + w, hi - w) == Class::Outside && any_in) as u64;
            if no_surface {
                float.no_surface += 1;
                float.crossing_without_surface += (c == Class::Crossing) as u64;
            }
            // Fixed point.
            for (k, (f, qs)) in fx.iter_mut().zip(&fq).enumerate() {
                let factors = f.factors(&o);
                let (lo, hi) = ev::free_form_range(qs, &factors, &f.u, &mut f.reg);
                let c = ev::classify(lo, hi);
                let overflowed = f.overflows() > before[k];
                f.tally.record(c, any_in, any_out, overflowed);
                if no_surface {
                    f.tally.no_surface += 1;
                    f.tally.crossing_without_surface += (c == Class::Crossing) as u64;
                }
            }
        }
    }
    let [b, n] = fx;
    Report {
        float,
        baseline: b.tally,
        narrow: n.tally,
    }
}

fn check(r: &Report) {
    for (name, t) in [
        ("float", &r.float),
        ("baseline", &r.baseline),
        ("narrow", &r.narrow),
    ] {
        eprintln!(
            "{name:>8}: {} cases, outside {} inside {} crossing {}; false culls {}, false inside {}; \
             {} nodes without surface, {} of them crossing: inefficiency {:.2} %; {} cases after an overflow",
            t.cases,
            t.outside,
            t.inside,
            t.crossing,
            t.false_culls,
            t.false_inside,
            t.no_surface,
            t.crossing_without_surface,
            100.0 * t.inefficiency(),
            t.after_overflow
        );
    }
    for (name, t) in [
        ("float", &r.float),
        ("baseline", &r.baseline),
        ("narrow", &r.narrow),
    ] {
        assert_eq!(t.false_culls, 0, "{name}: a node with F ≥ 0 was culled");
        assert_eq!(
            t.false_inside, 0,
            "{name}: a node with F < 0 was called inside"
        );
        // The cases must exercise every verdict.
        assert!(
            t.outside > t.cases / 20 && t.inside > t.cases / 50 && t.crossing > t.cases / 20,
            "{name}: {t:?}"
        );
    }
    assert!(
        r.float.mutant_false_culls > 0,
        "the sampling does not catch a non-conservative test"
    );
    eprintln!(
        "a test shrunk by 5 % at each end culls {} nodes holding surface",
        r.float.mutant_false_culls
    );
    // Narrow coefficients cost work, never correctness.
    assert!(r.narrow.inefficiency() >= r.baseline.inefficiency());
}

/// 10⁶ cases (≈ 12 s in the debug profile on the 2-core machine; recorded in
/// docs/FIXED_POINT.md, "Conservative culling").
#[test]
fn interval_test_never_culls_a_node_holding_surface() {
    check(&run(1_000_000, 9));
}

/// 10⁷ more cases with another seed, for a release build:
/// `cargo test --release -p vv-pipeline --test conservative -- --ignored --nocapture`.
#[test]
#[ignore]
fn interval_test_never_culls_a_node_holding_surface_1e7() {
    check(&run(10_000_000, 9_000_000));
}
