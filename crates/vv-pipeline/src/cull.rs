//! Setup culling: which objects certainly have no inside point in the camera's view volume.
//!
//! The view volume is the frustum of the whole image between the near and far planes: in
//! homogeneous screen coordinates p = C·X it is 0 ≤ p.x ≤ W·p.w, 0 ≤ p.y ≤ H·p.w,
//! 0 ≤ p.z ≤ p.w, six half-spaces whose planes are combinations of the rows of the camera's
//! matrix C. An object's inside region {F ≥ 0}, F = Q₀ + Σ fᵢ·max(Qᵢ, 0)³, lies in
//! {Q₀ ≥ 0} ∪ ⋃_{fᵢ>0} {Qᵢ ≥ 0} (dents, fᵢ < 0, only lower F), so the object is culled when
//! each of those regions misses the volume. A bounded region (the 3×3 part of the quadric
//! negative definite: an ellipsoid or sphere) misses it when its support function puts it
//! wholly outside one of the six planes; a half-space (a quadric with no quadratic part) misses
//! it when all eight corners of the frustum are outside it; an empty region (an ellipsoid with
//! nothing inside) always misses it. Any other region (cylinder, cone, paraboloid, hyperboloid,
//! a degenerate ellipsoid, or one more elongated than about 1000:1) keeps the object.
//!
//! The test is conservative, because dropping an object at setup is only a skip: it must never
//! change the picture. In exact arithmetic it never culls an object that has a point with
//! F ≥ 0 in the view volume. In f64 every comparison keeps a relative margin (`MARGIN`, far
//! above the rounding of these few operations), and an ellipsoid must be positive definite with
//! margin and well conditioned, so rounding makes it keep more, not cull more (the proptests
//! below probe this with grazing spheres). It may keep invisible objects: an ellipsoid outside
//! the frustum near an edge but outside no single face plane, any unbounded region, and
//! perturbation regions that F never actually fills. The renderers point-sample pixel centres;
//! the test uses the whole image [0, W] × [0, H], a little more than they can see.
//!
//! [`tile_overlap`] runs the same test on the sub-frustum of every screen tile.

use glam::{DMat3, DVec3, DVec4};
use vv_scene::{Camera, Quadric, Scene};

/// Relative margin of every comparison: a region is outside only by more than this fraction of
/// the magnitudes involved.
const MARGIN: f64 = 1e-9;
/// A Cholesky pivot below this fraction of the largest diagonal entry counts as not positive.
const PIVOT: f64 = 1e-12;
/// Largest condition number ‖S‖∞·‖S⁻¹‖∞ of an ellipsoid's matrix (an axis ratio of about
/// 1000): beyond it the centre and reach lose digits that `MARGIN` would not cover, and the
/// ellipsoid is treated as unbounded.
const MAX_CONDITION: f64 = 1e6;

/// Per object of `scene.objects`: true when the object certainly has no inside point (F ≥ 0)
/// in the camera's view volume (the whole image, between the near and far planes).
pub fn view_culled(scene: &Scene) -> Vec<bool> {
    let cam = &scene.camera;
    let vol = Volume::new(cam, 0.0, 0.0, cam.width as f64, cam.height as f64);
    scene.objects.iter().map(|o| vol.misses(&o.form)).collect()
}

/// Which screen tiles each object may touch: `result[object][ty * tiles_x + tx]` is false when
/// the object certainly has no inside point in the view volume of tile (tx, ty), the square
/// [tx·tile, (tx+1)·tile) × [ty·tile, (ty+1)·tile) clipped to the image, all depths. Tiles are
/// counted row-major, `tiles_x = ceil(width / tile)`. Conservative like [`view_culled`]; a tile
/// side of 0 is taken as 1.
pub fn tile_overlap(scene: &Scene, tile: u32) -> Vec<Vec<bool>> {
    let cam = &scene.camera;
    let (w, h) = (cam.width, cam.height);
    let view = Volume::new(cam, 0.0, 0.0, w as f64, h as f64);
    let tile = tile.max(1);
    let (tx, ty) = (w.div_ceil(tile), h.div_ceil(tile));
    let mut vols = Vec::with_capacity((tx * ty) as usize);
    for j in 0..ty {
        for i in 0..tx {
            let x0 = (i * tile) as f64;
            let y0 = (j * tile) as f64;
            let x1 = ((i + 1) * tile).min(w) as f64;
            let y1 = ((j + 1) * tile).min(h) as f64;
            let mut v = Volume::new(cam, x0, y0, x1, y1);
            // The tile's volume is also inside the whole view's side planes, and those
            // separate what the tile's own planes may not: a tile's side half-space reaches
            // behind the eye, where the view's opposite side plane does not.
            v.planes.extend_from_slice(&view.planes[..4]);
            vols.push(v);
        }
    }
    scene
        .objects
        .iter()
        .map(|o| {
            let in_view = !view.misses(&o.form);
            vols.iter().map(|v| in_view && !v.misses(&o.form)).collect()
        })
        .collect()
}

/// The world-space view volume of the screen rectangle [x0, x1] × [y0, y1] × [0, 1].
struct Volume {
    /// Half-spaces that contain the volume, inside where n·x + d ≥ 0 (n a unit vector, stored
    /// as (n, d)): the six faces first (left, right, top, bottom, near, far).
    planes: Vec<DVec4>,
    corners: [DVec3; 8],
}

impl Volume {
    fn new(cam: &Camera, x0: f64, y0: f64, x1: f64, y1: f64) -> Volume {
        let c = &cam.c;
        let (rx, ry, rz, rw) = (c.row(0), c.row(1), c.row(2), c.row(3));
        let planes = [
            rx - x0 * rw,
            x1 * rw - rx,
            ry - y0 * rw,
            y1 * rw - ry,
            rz,
            rw - rz,
        ]
        .map(|p| p / p.truncate().length())
        .to_vec();
        let mut corners = [DVec3::ZERO; 8];
        for (k, corner) in corners.iter_mut().enumerate() {
            let s = DVec3::new(
                if k & 1 == 0 { x0 } else { x1 },
                if k & 2 == 0 { y0 } else { y1 },
                if k & 4 == 0 { 0.0 } else { 1.0 },
            );
            *corner = cam.screen_to_world(s);
        }
        Volume { planes, corners }
    }

    /// True when the free form certainly has no inside point in the volume.
    fn misses(&self, form: &vv_scene::FreeForm) -> bool {
        let mut needed = std::iter::once(&form.base).chain(
            form.perturbations
                .iter()
                .filter(|p| p.amplitude > 0.0)
                .map(|p| &p.q),
        );
        needed.all(|q| self.misses_region(&Region::of(q)))
    }

    fn misses_region(&self, r: &Region) -> bool {
        match *r {
            Region::Empty => true,
            Region::Unbounded => false,
            Region::Ellipsoid { centre, s_inv, k } => self.planes.iter().any(|p| {
                let n = p.truncate();
                let at_centre = n.dot(centre) + p.w;
                let reach = (k * n.dot(s_inv * n)).max(0.0).sqrt();
                let scale = centre.length() + p.w.abs() + reach;
                at_centre + reach < -MARGIN * scale
            }),
            Region::HalfSpace { g, c } => self.corners.iter().all(|&x| {
                let v = g.dot(x) + c;
                v < -MARGIN * (g.length() * x.length() + c.abs())
            }),
        }
    }
}

/// The point set {Q ≥ 0} of a quadric Q = xᵀA x + 2 b·x + c, as far as culling cares.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Region {
    /// No point at all.
    Empty,
    /// (x − centre)ᵀ S (x − centre) ≤ k with S = −A positive definite; `s_inv` = S⁻¹.
    Ellipsoid { centre: DVec3, s_inv: DMat3, k: f64 },
    /// g·x + c ≥ 0 (A = 0 exactly, g = 2b ≠ 0).
    HalfSpace { g: DVec3, c: f64 },
    /// Anything else: treated as reaching everywhere.
    Unbounded,
}

impl Region {
    fn of(q: &Quadric) -> Region {
        let m = &q.m;
        if !m.is_finite() {
            return Region::Unbounded;
        }
        let a = DMat3::from_cols(
            m.x_axis.truncate(),
            m.y_axis.truncate(),
            m.z_axis.truncate(),
        );
        let b = m.w_axis.truncate();
        let c = m.w_axis.w;
        if a.to_cols_array().iter().all(|&v| v == 0.0) {
            return if b == DVec3::ZERO {
                if c < 0.0 {
                    Region::Empty
                } else {
                    Region::Unbounded
                }
            } else {
                Region::HalfSpace { g: 2.0 * b, c }
            };
        }
        let s = -a;
        if !positive_definite(&s) {
            return Region::Unbounded;
        }
        let s_inv = s.inverse();
        if !s_inv.is_finite() || norm_inf(&s) * norm_inf(&s_inv) > MAX_CONDITION {
            return Region::Unbounded;
        }
        // Q = −(x − m)ᵀ S (x − m) + k with S m = b and k = c + b·m.
        let centre = s_inv * b;
        let bm = b.dot(centre);
        let k = c + bm;
        if !(centre.is_finite() && k.is_finite()) {
            return Region::Unbounded;
        }
        if k < -MARGIN * (c.abs() + b.length() * centre.length()) {
            return Region::Empty;
        }
        Region::Ellipsoid { centre, s_inv, k }
    }
}

/// The largest absolute row sum.
fn norm_inf(m: &DMat3) -> f64 {
    let t = m.transpose();
    [t.x_axis, t.y_axis, t.z_axis]
        .iter()
        .map(|r| r.abs().element_sum())
        .fold(0.0, f64::max)
}

/// Cholesky factorisation of a symmetric 3×3 matrix with every pivot above `PIVOT` times the
/// largest diagonal entry: positive definite with margin.
fn positive_definite(s: &DMat3) -> bool {
    let e = |r: usize, k: usize| s.col(k)[r];
    let big = e(0, 0).max(e(1, 1)).max(e(2, 2));
    if big.is_nan() || big <= 0.0 {
        return false;
    }
    let tol = PIVOT * big;
    let mut l = [[0.0f64; 3]; 3];
    for j in 0..3 {
        let mut d = e(j, j);
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || d <= tol {
            return false;
        }
        l[j][j] = d.sqrt();
        for i in j + 1..3 {
            let mut v = e(i, j);
            for k in 0..j {
                v -= l[i][k] * l[j][k];
            }
            l[i][j] = v / l[j][j];
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::path::{Path, PathBuf};
    use vv_ref::screen::{screen_objects, w4_range};
    use vv_ref::{GoldenConfig, LocalQuadric};

    fn scenes_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenes")
    }

    fn load(name: &str) -> Scene {
        Scene::load(&scenes_dir().join(name)).unwrap()
    }

    /// Every shipped scene, sorted by file name.
    fn shipped() -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(scenes_dir())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "ron"))
            .collect();
        v.sort();
        v
    }

    /// Objects the golden model's root test (the conservative interval bound over the whole
    /// screen cube) drops.
    fn root_drops(scene: &Scene) -> Vec<bool> {
        let cam = &scene.camera;
        let side = 1u32 << vv_ref::screen::levels(cam.width, cam.height);
        let half = side as f64 / 2.0;
        let (c, h) = (DVec3::new(half, half, 0.5), DVec3::new(half, half, 0.5));
        let w4 = w4_range(cam.w_row(), c, h);
        screen_objects(scene)
            .iter()
            .map(|o| {
                let q: Vec<LocalQuadric> = o
                    .quadrics
                    .iter()
                    .map(|m| LocalQuadric::from_screen(m, c, h))
                    .collect();
                vv_ref::golden::free_form_range(&q, &o.amplitudes, |_| w4).1 < 0.0
            })
            .collect()
    }

    #[test]
    fn offscreen_culls_exactly_the_outside_objects() {
        let scene = load("offscreen.ron");
        let culled = view_culled(&scene);
        let names: Vec<&str> = scene
            .objects
            .iter()
            .zip(&culled)
            .filter(|(_, &c)| c)
            .map(|(o, _)| o.name.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "left flank",
                "right flank",
                "overhead",
                "below",
                "near miss",
                "behind",
                "beyond far",
                "ceiling"
            ]
        );
        for (o, &c) in scene.objects.iter().zip(&culled) {
            if ["ball", "egg", "mist"].contains(&o.name.as_str()) {
                assert!(!c, "{} is visible", o.name);
            }
        }
        assert!(2 * names.len() >= scene.objects.len());
        // The point of a world-space test at setup: the root's interval bound keeps several
        // of them.
        let root = root_drops(&scene);
        let kept_by_root: Vec<&str> = scene
            .objects
            .iter()
            .enumerate()
            .filter(|&(i, _)| culled[i] && !root[i])
            .map(|(_, o)| o.name.as_str())
            .collect();
        eprintln!("culled but kept by the root test: {kept_by_root:?}");
        // ("overhead" was a third before the screen cube's depth axis was fitted to the
        // objects, vv_scene::window: the tighter root now drops it itself.)
        for n in ["left flank", "right flank"] {
            assert!(kept_by_root.contains(&n), "{n}: {kept_by_root:?}");
        }
    }

    /// Per tile of offscreen.ron: the culled objects touch no tile, and each visible object
    /// touches some tiles but not all of them.
    #[test]
    fn offscreen_tiles() {
        let scene = load("offscreen.ron");
        let culled = view_culled(&scene);
        let tiles = tile_overlap(&scene, 32);
        assert!(tiles.iter().all(|t| t.len() == 64));
        for (o, (t, &c)) in scene.objects.iter().zip(tiles.iter().zip(&culled)) {
            let n = t.iter().filter(|&&b| b).count();
            eprintln!("{:12} in {n:2} of 64 tiles", o.name);
            if c {
                assert_eq!(n, 0, "{}", o.name);
            } else {
                assert!(n > 0 && n < 64, "{}: {n}", o.name);
            }
        }
    }

    /// Every shipped scene renders the same in the golden model with the culled objects
    /// removed: setup culling never drops anything visible.
    #[test]
    fn shipped_scenes_lose_nothing_visible() {
        let scenes = shipped();
        assert!(scenes.len() >= 8, "{scenes:?}");
        for path in scenes {
            let scene = Scene::load(&path).unwrap();
            let culled = view_culled(&scene);
            let mut kept = scene.clone();
            kept.objects = scene
                .objects
                .iter()
                .zip(&culled)
                .filter(|(_, &c)| !c)
                .map(|(o, _)| o.clone())
                .collect();
            let n = culled.iter().filter(|&&c| c).count();
            eprintln!("{}: {n} of {} culled", path.display(), culled.len());
            if n == 0 {
                continue;
            }
            let cfg = GoldenConfig::default();
            let a = vv_ref::render(&scene, &cfg).image;
            let b = vv_ref::render(&kept, &cfg).image;
            assert!(a == b, "{}: culling changed the image", path.display());
        }
    }

    /// A random ellipsoid, sphere, free form or half-space as RON text.
    fn arb_object() -> impl Strategy<Value = String> {
        let v3 = |r: f64| prop::array::uniform3(-r..r);
        let transform = (v3(12.0), v3(180.0)).prop_map(|(t, r)| {
            format!(
                "(translate: [{}, {}, {}], rotate_deg: [{}, {}, {}])",
                t[0], t[1], t[2], r[0], r[1], r[2]
            )
        });
        let shape = prop_oneof![
            (0.05f64..4.0).prop_map(|r| format!("Sphere(radius: {r})")),
            prop::array::uniform3(0.05f64..5.0)
                .prop_map(|r| format!("Ellipsoid(radii: [{}, {}, {}])", r[0], r[1], r[2])),
        ];
        let pert = (
            shape.clone(),
            v3(3.0),
            prop_oneof![-50.0f64..-1.0, 1.0f64..50.0],
        )
            .prop_map(|(s, t, a)| {
                format!(
                    "(shape: {s}, transform: (translate: [{}, {}, {}]), amplitude: {a})",
                    t[0], t[1], t[2]
                )
            });
        let form = (shape, transform, prop::collection::vec(pert, 0..3)).prop_map(|(s, t, p)| {
            format!(
                "shape: {s}, transform: {t}, perturbations: [{}]",
                p.join(", ")
            )
        });
        let plane = (v3(1.0), -15.0f64..15.0).prop_map(|(n, d)| {
            format!(
                "shape: Plane(normal: [{}, {}, {}], offset: {d})",
                n[0] + 0.01,
                n[1],
                n[2]
            )
        });
        prop_oneof![4 => form, 1 => plane]
    }

    /// A random camera as RON text.
    fn arb_camera() -> impl Strategy<Value = String> {
        (
            prop::array::uniform3(-10.0f64..10.0),
            prop::array::uniform3(-10.0f64..10.0),
            prop::array::uniform3(-1.0f64..1.0),
            5.0f64..150.0,
            0.05f64..3.0,
            1.2f64..100.0,
            (8u32..600, 8u32..600),
        )
            .prop_map(|(e, t, u, fov, near, ratio, (w, h))| {
                format!(
                    "(eye: [{}, {}, {}], target: [{}, {}, {}], up: [{}, {}, {}], \
                     fov_deg: {fov}, near: {near}, far: {}, width: {w}, height: {h}, fit_depth: false)",
                    e[0],
                    e[1],
                    e[2],
                    t[0],
                    t[1],
                    t[2],
                    u[0],
                    u[1] + 0.01,
                    u[2],
                    near * ratio
                )
            })
    }

    fn parse(camera: &str, objects: &[String]) -> Option<Scene> {
        let objs: Vec<String> = objects
            .iter()
            .enumerate()
            .map(|(i, o)| format!("(name: \"o{i}\", {o}, material: Opaque(color: [1, 1, 1]))"))
            .collect();
        let src = format!("(camera: {camera}, objects: [{}])", objs.join(", "));
        Scene::parse(&src, "random", Path::new("."), None).ok()
    }

    /// The world point of screen point (sx, sy) at eye depth d.
    fn at_depth(cam: &Camera, sx: f64, sy: f64, d: f64) -> DVec3 {
        let sz = cam.world_to_screen(cam.eye + cam.forward * d).0.z;
        cam.screen_to_world(DVec3::new(sx, sy, sz))
    }

    /// Whether a world point is in the view volume (screen coordinates in the cube, in front).
    fn in_volume(cam: &Camera, x: DVec3) -> bool {
        let (s, w) = cam.world_to_screen(x);
        w > 0.0
            && (0.0..=cam.width as f64).contains(&s.x)
            && (0.0..=cam.height as f64).contains(&s.y)
            && (0.0..=1.0).contains(&s.z)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// A culled object has no inside point among many random points of the view volume
        /// (random pixel position, random eye depth between near and far), nor among random
        /// points of its own regions that fall in the view volume.
        #[test]
        fn culled_objects_have_no_point_in_view(
            camera in arb_camera(),
            objects in prop::collection::vec(arb_object(), 1..4),
            seed in any::<u64>(),
        ) {
            let scene = parse(&camera, &objects);
            prop_assume!(scene.is_some());
            let scene = scene.unwrap();
            let cam = &scene.camera;
            let culled = view_culled(&scene);
            let tiles = tile_overlap(&scene, 64);
            let mut rng = Lcg(seed);
            let (w, h) = (cam.width as f64, cam.height as f64);
            let tiles_x = cam.width.div_ceil(64);
            for (i, o) in scene.objects.iter().enumerate() {
                // Tiles the object is said to miss hold none of its inside points either.
                for (t, _) in tiles[i].iter().enumerate().filter(|(_, &t)| !t) {
                    let (x0, y0) = ((t as u32 % tiles_x) * 64, (t as u32 / tiles_x) * 64);
                    let x1 = (x0 + 64).min(cam.width) as f64;
                    let y1 = (y0 + 64).min(cam.height) as f64;
                    for _ in 0..200 {
                        let sx = x0 as f64 + rng.next() * (x1 - x0 as f64);
                        let sy = y0 as f64 + rng.next() * (y1 - y0 as f64);
                        let d = cam.near + rng.next() * (cam.far - cam.near);
                        let x = at_depth(cam, sx, sy, d);
                        prop_assert!(o.form.eval(x) < 0.0, "{} not in tile {t}, inside at {x:?}",
                            o.name);
                    }
                }
                if !culled[i] {
                    continue;
                }
                prop_assert!(tiles[i].iter().all(|&t| !t), "{} culled but in a tile", o.name);
                for _ in 0..4000 {
                    let (sx, sy) = (rng.next() * w, rng.next() * h);
                    let d = cam.near + rng.next() * (cam.far - cam.near);
                    let x = at_depth(cam, sx, sy, d);
                    prop_assert!(o.form.eval(x) < 0.0, "{} culled, inside at {x:?}", o.name);
                }
                // Points of the object's own bounded regions: a hit here is a much sharper
                // test than uniform samples of a large frustum.
                for q in std::iter::once(&o.form.base)
                    .chain(o.form.perturbations.iter().map(|p| &p.q))
                {
                    if let Region::Ellipsoid { centre, s_inv, k } = Region::of(q) {
                        let l = sqrt_factor(&s_inv);
                        for _ in 0..2000 {
                            let u = DVec3::new(rng.next(), rng.next(), rng.next()) * 2.0
                                - DVec3::ONE;
                            let x = centre + l * (u * k.max(0.0).sqrt());
                            if in_volume(cam, x) {
                                prop_assert!(o.form.eval(x) < 0.0,
                                    "{} culled, inside at {x:?} (in view)", o.name);
                            }
                        }
                    }
                }
            }
        }

        /// A sphere just beyond the right side plane, or behind the eye, is culled; one
        /// straddling the view axis is not.
        #[test]
        fn sphere_beside_or_behind_is_culled(
            camera in arb_camera(),
            r in 0.01f64..5.0,
            t in 0.0f64..1.0,
        ) {
            let Some(probe) = parse(&camera, &["shape: Sphere(radius: 1)".to_string()]) else {
                return Ok(());
            };
            let cam = &probe.camera;
            let d = cam.near + t * (cam.far - cam.near);
            let tx = cam.tan_half_fov_x;
            // Distance from the right plane x = tx·d (eye coordinates) is
            // (x − tx·d) / sqrt(1 + tx²); put the centre 1.01 r beyond it.
            let x = tx * d + 1.01 * r * (1.0 + tx * tx).sqrt() + 1e-6 * d;
            let beside = cam.eye_to_world(DVec3::new(x, 0.0, d));
            let behind = cam.eye_to_world(DVec3::new(0.0, 0.0, -1.01 * r));
            let on_axis = cam.eye_to_world(DVec3::new(0.0, 0.0, d));
            let sphere = |c: DVec3| format!(
                "shape: Sphere(radius: {r}), transform: (translate: [{}, {}, {}])", c.x, c.y, c.z);
            let scene = parse(&camera, &[sphere(beside), sphere(behind), sphere(on_axis)]);
            prop_assume!(scene.is_some());
            let culled = view_culled(&scene.unwrap());
            prop_assert_eq!(culled, vec![true, true, false]);
        }
    }

    proptest! {
        /// A sphere grazing a face of the view volume: its centre r·(1 + δ) out along the
        /// face's outward normal from a random point of the face. Just outside (δ > 0) it is
        /// culled; just inside (δ < 0) it holds that point of the volume and is kept.
        #[test]
        fn grazing_spheres_are_decided_sharply(
            camera in arb_camera(),
            face in 0usize..6,
            (u, v) in (0.0f64..1.0, 0.0f64..1.0),
            r in 0.01f64..5.0,
            delta in prop_oneof![-0.05f64..-0.001, 0.001f64..0.05],
        ) {
            let Some(probe) = parse(&camera, &["shape: Sphere(radius: 1)".to_string()]) else {
                return Ok(());
            };
            let cam = &probe.camera;
            let (w, h) = (cam.width as f64, cam.height as f64);
            // Three screen points spanning the face, and a point on it.
            let (a, b, c, p) = match face {
                0 => ([0., 0., 0.], [0., h, 0.], [0., 0., 1.], [0., u * h, v]),
                1 => ([w, 0., 0.], [w, h, 0.], [w, 0., 1.], [w, u * h, v]),
                2 => ([0., 0., 0.], [w, 0., 0.], [0., 0., 1.], [u * w, 0., v]),
                3 => ([0., h, 0.], [w, h, 0.], [0., h, 1.], [u * w, h, v]),
                4 => ([0., 0., 0.], [w, 0., 0.], [0., h, 0.], [u * w, v * h, 0.]),
                _ => ([0., 0., 1.], [w, 0., 1.], [0., h, 1.], [u * w, v * h, 1.]),
            };
            let world = |s: [f64; 3]| cam.screen_to_world(DVec3::from(s));
            let (a, b, c, p) = (world(a), world(b), world(c), world(p));
            let mut n = (b - a).cross(c - a).normalize();
            let inner = world([w / 2.0, h / 2.0, 0.5]);
            if n.dot(inner - a) > 0.0 {
                n = -n;
            }
            let centre = p + n * (r * (1.0 + delta));
            let sphere = format!("shape: Sphere(radius: {r}), transform: (translate: [{}, {}, {}])",
                centre.x, centre.y, centre.z);
            let scene = parse(&camera, &[sphere]);
            prop_assume!(scene.is_some());
            let scene = scene.unwrap();
            prop_assert_eq!(view_culled(&scene), vec![delta > 0.0]);
            if delta < 0.0 {
                prop_assert!(scene.objects[0].form.eval(p) >= 0.0);
            }
        }
    }

    /// A square root L of a symmetric positive (semi)definite M, L·Lᵀ = M L·Lᵀ = M (M symmetric positive definite), so
    /// centre + L·u·√k maps the unit ball onto the ellipsoid (x − m)ᵀ S (x − m) ≤ k, S = M⁻¹.
    fn sqrt_factor(m: &DMat3) -> DMat3 {
        let e = |r: usize, k: usize| m.col(k)[r];
        let mut l = [[0.0f64; 3]; 3];
        for j in 0..3 {
            let mut d = e(j, j);
            for k in 0..j {
                d -= l[j][k] * l[j][k];
            }
            l[j][j] = d.max(0.0).sqrt();
            for i in j + 1..3 {
                let mut v = e(i, j);
                for k in 0..j {
                    v -= l[i][k] * l[j][k];
                }
                l[i][j] = if l[j][j] > 0.0 { v / l[j][j] } else { 0.0 };
            }
        }
        DMat3::from_cols(
            DVec3::new(l[0][0], l[1][0], l[2][0]),
            DVec3::new(l[0][1], l[1][1], l[2][1]),
            DVec3::new(l[0][2], l[1][2], l[2][2]),
        )
    }

    /// A small deterministic generator of uniform numbers in [0, 1).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn regions_of_shapes() {
        use vv_scene::ShapeDef;
        let sphere = Quadric::from_shape(&ShapeDef::Sphere { radius: 2.0 });
        match Region::of(&sphere) {
            Region::Ellipsoid { centre, s_inv, k } => {
                assert!(centre.length() < 1e-12);
                // Reach along x: sqrt(k · S⁻¹ₓₓ) = 2.
                assert!(((k * s_inv.x_axis.x).sqrt() - 2.0).abs() < 1e-12);
            }
            r => panic!("{r:?}"),
        }
        let cyl = Quadric::from_shape(&ShapeDef::Cylinder { radius: 1.0 });
        assert_eq!(Region::of(&cyl), Region::Unbounded);
        let plane = Quadric::from_shape(&ShapeDef::Plane {
            normal: [0.0, 1.0, 0.0],
            offset: 1.0,
        });
        assert!(matches!(Region::of(&plane), Region::HalfSpace { .. }));
        let empty = Quadric::from_coefficients([-1., -1., -1., 0., 0., 0., 0., 0., 0., -1.]);
        assert_eq!(Region::of(&empty), Region::Empty);
        let hyperboloid = Quadric::from_coefficients([-1., 1., -1., 0., 0., 0., 0., 0., 0., 1.]);
        assert_eq!(Region::of(&hyperboloid), Region::Unbounded);
    }
}
