//! The camera and the projective transform from the view pyramid to the screen cube
//! sx ∈ [0, W), sy ∈ [0, H), sz ∈ [0, 1] (near → far), row 0 at the top.
//!
//! The matrix is built the paper's way (§3.2): five pairs of corresponding points, no four of
//! them coplanar, give 20 linear equations in the 16 entries of C and the scale factors
//! ρ¹..ρ⁴ (ρ⁵ = 1). The closed-form perspective matrix is kept for tests and for the depth
//! mapping of eq. (4).

use crate::def::CameraDef;
use glam::{DMat4, DVec3, DVec4};

#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    /// Unit view axis.
    pub forward: DVec3,
    pub right: DVec3,
    pub up: DVec3,
    pub tan_half_fov_y: f64,
    pub tan_half_fov_x: f64,
    pub near: f64,
    pub far: f64,
    pub width: u32,
    pub height: u32,
    /// World → screen (homogeneous), from the five-point solver, scaled so that w > 0 in front.
    pub c: DMat4,
    /// Its inverse: screen → world.
    pub c_inv: DMat4,
    /// World → eye coordinates (right, up, depth along the view axis, 1).
    pub view: DMat4,
    /// Eye → screen part of `c` (`c · view⁻¹`): the M of eq. (4).
    pub m: DMat4,
}

/// Why a camera cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraError {
    Degenerate(&'static str),
}

impl Camera {
    pub fn new(def: &CameraDef) -> Result<Camera, CameraError> {
        let eye = DVec3::from(def.eye);
        let forward = (DVec3::from(def.target) - eye).normalize_or_zero();
        if forward == DVec3::ZERO {
            return Err(CameraError::Degenerate("eye and target coincide"));
        }
        let right = forward.cross(DVec3::from(def.up)).normalize_or_zero();
        if right == DVec3::ZERO {
            return Err(CameraError::Degenerate(
                "up is parallel to the view direction",
            ));
        }
        let up = right.cross(forward);
        let tan_half_fov_y = (def.fov_deg.to_radians() / 2.0).tan();
        let tan_half_fov_x = tan_half_fov_y * def.width as f64 / def.height as f64;
        let view = DMat4::from_cols(
            DVec4::new(right.x, up.x, forward.x, 0.0),
            DVec4::new(right.y, up.y, forward.y, 0.0),
            DVec4::new(right.z, up.z, forward.z, 0.0),
            DVec4::new(-right.dot(eye), -up.dot(eye), -forward.dot(eye), 1.0),
        );
        let mut cam = Camera {
            eye,
            forward,
            right,
            up,
            tan_half_fov_y,
            tan_half_fov_x,
            near: def.near,
            far: def.far,
            width: def.width,
            height: def.height,
            c: DMat4::IDENTITY,
            c_inv: DMat4::IDENTITY,
            view,
            m: DMat4::IDENTITY,
        };
        let (world, screen) = cam.reference_points();
        let mut c = solve_five_point(&world, &screen).ok_or(CameraError::Degenerate(
            "five-point system is singular (field of view, near/far ratio or eye position \
                 too extreme for f64)",
        ))?;
        // Homogeneous matrices are defined up to scale; pick the sign with w > 0 in front.
        let mid = eye + forward * (def.near + def.far) / 2.0;
        if (c * mid.extend(1.0)).w < 0.0 {
            c = -c;
        }
        cam.c = c;
        cam.c_inv = c.inverse();
        cam.m = c * view.inverse();
        if !(cam.c_inv.is_finite() && cam.m.is_finite()) {
            return Err(CameraError::Degenerate(
                "the projective transform is not invertible in f64 (camera too extreme)",
            ));
        }
        Ok(cam)
    }

    /// The world point at eye coordinates (x, y, depth).
    pub fn eye_to_world(&self, e: DVec3) -> DVec3 {
        self.eye + self.right * e.x + self.up * e.y + self.forward * e.z
    }

    /// Five reference pairs: near top-left, near top-right, near bottom-left (screen z = 0),
    /// far bottom-right and far centre (z = 1). No four are coplanar.
    pub fn reference_points(&self) -> ([DVec3; 5], [DVec3; 5]) {
        let (w, h) = (self.width as f64, self.height as f64);
        let screen = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(w, 0.0, 0.0),
            DVec3::new(0.0, h, 0.0),
            DVec3::new(w, h, 1.0),
            DVec3::new(w / 2.0, h / 2.0, 1.0),
        ];
        let world = screen.map(|s| self.eye_to_world(self.screen_to_eye_closed_form(s)));
        (world, screen)
    }

    /// Closed-form inverse of the perspective map, used to place the reference points.
    fn screen_to_eye_closed_form(&self, s: DVec3) -> DVec3 {
        let (n, f) = (self.near, self.far);
        let d = f * n / (f - s.z * (f - n));
        let x = (2.0 * s.x / self.width as f64 - 1.0) * self.tan_half_fov_x * d;
        let y = (1.0 - 2.0 * s.y / self.height as f64) * self.tan_half_fov_y * d;
        DVec3::new(x, y, d)
    }

    /// The standard perspective matrix (world → screen) written down directly; equal to `c`
    /// up to a scale factor.
    pub fn closed_form(&self) -> DMat4 {
        let (w, h, n, f) = (self.width as f64, self.height as f64, self.near, self.far);
        // Rows of the eye → screen matrix, stored as columns of the transpose.
        let p = DMat4::from_cols(
            DVec4::new(w / (2.0 * self.tan_half_fov_x), 0.0, 0.0, 0.0),
            DVec4::new(0.0, -h / (2.0 * self.tan_half_fov_y), 0.0, 0.0),
            DVec4::new(w / 2.0, h / 2.0, f / (f - n), 1.0),
            DVec4::new(0.0, 0.0, -f * n / (f - n), 0.0),
        );
        p * self.view
    }

    /// World → screen point and its w (the homogeneous factor, > 0 in front of the eye).
    pub fn world_to_screen(&self, x: DVec3) -> (DVec3, f64) {
        let p = self.c * x.extend(1.0);
        (p.truncate() / p.w, p.w)
    }

    /// Screen → world point.
    pub fn screen_to_world(&self, s: DVec3) -> DVec3 {
        let p = self.c_inv * s.extend(1.0);
        p.truncate() / p.w
    }

    /// The affine function g with w(p) = 1 / g(p) for a screen point p: the last row of C⁻¹.
    /// Returned as (gx, gy, gz, g0).
    pub fn w_row(&self) -> DVec4 {
        self.c_inv.row(3)
    }

    /// Eye depth of screen depth sz (eq. 4 inverted): d = (M_tt·sz − M_zt) / (M_zz − M_tz·sz).
    pub fn depth_of_sz(&self, sz: f64) -> f64 {
        let m = &self.m;
        let (mzz, mzt, mtz, mtt) = (m.z_axis.z, m.w_axis.z, m.z_axis.w, m.w_axis.w);
        (mtt * sz - mzt) / (mzz - mtz * sz)
    }

    /// Cosine between the ray through screen point (sx, sy) and the view axis.
    pub fn ray_cos(&self, sx: f64, sy: f64) -> f64 {
        let a = self.screen_to_world(DVec3::new(sx, sy, 0.0));
        let b = self.screen_to_world(DVec3::new(sx, sy, 1.0));
        (b - a).normalize().dot(self.forward)
    }

    /// World length of the part of the ray through (sx, sy) between screen depths z0 and z1
    /// (z0 ≤ z1). Never negative: with an extreme near/far ratio eq. (4) is ill-conditioned and
    /// a tiny segment's rounded length could come out below zero, which would make its opacity
    /// negative.
    pub fn segment_length(&self, sx: f64, sy: f64, z0: f64, z1: f64) -> f64 {
        ((self.depth_of_sz(z1) - self.depth_of_sz(z0)) / self.ray_cos(sx, sy)).max(0.0)
    }
}

/// Solves C·Mⁱ = ρⁱ·Pⁱ (i = 1..5, ρ⁵ = 1) for the 4×4 matrix C. None if singular.
pub fn solve_five_point(world: &[DVec3; 5], screen: &[DVec3; 5]) -> Option<DMat4> {
    // Unknowns: C row-major (16), then ρ¹..ρ⁴.
    let mut a = [[0.0f64; 21]; 20];
    for i in 0..5 {
        let m = world[i].extend(1.0).to_array();
        let p = screen[i].extend(1.0).to_array();
        for r in 0..4 {
            let row = &mut a[i * 4 + r];
            for (c, mc) in m.iter().enumerate() {
                row[r * 4 + c] = *mc;
            }
            if i < 4 {
                row[16 + i] = -p[r];
            } else {
                row[20] = p[r];
            }
        }
    }
    let x = gauss_solve(&mut a)?;
    let mut cols = [[0.0; 4]; 4];
    for r in 0..4 {
        for c in 0..4 {
            cols[c][r] = x[r * 4 + c];
        }
    }
    Some(DMat4::from_cols_array_2d(&cols))
}

/// Gaussian elimination with partial pivoting on an augmented 20×21 system.
fn gauss_solve(a: &mut [[f64; 21]; 20]) -> Option<[f64; 20]> {
    const N: usize = 20;
    let scale = a
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return None;
    }
    for col in 0..N {
        let piv = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() <= 1e-12 * scale {
            return None;
        }
        a.swap(col, piv);
        for r in col + 1..N {
            let f = a[r][col] / a[col][col];
            if f != 0.0 {
                for k in col..=N {
                    a[r][k] -= f * a[col][k];
                }
            }
        }
    }
    let mut x = [0.0; N];
    for r in (0..N).rev() {
        let mut s = a[r][N];
        for k in r + 1..N {
            s -= a[r][k] * x[k];
        }
        x[r] = s / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cam() -> Camera {
        Camera::new(&CameraDef {
            eye: [1.0, 2.0, 8.0],
            target: [0.0, 0.5, 0.0],
            up: [0.0, 1.0, 0.0],
            fov_deg: 50.0,
            near: 0.5,
            far: 40.0,
            width: 320,
            height: 200,
            fit_depth: false,
        })
        .unwrap()
    }

    fn normalised(m: DMat4) -> DMat4 {
        let a = m.to_cols_array();
        let big = a
            .iter()
            .fold(0.0f64, |x, &y| if y.abs() > x.abs() { y } else { x });
        m * (1.0 / big)
    }

    #[test]
    fn five_point_matches_closed_form() {
        let c = cam();
        let a = normalised(c.c).to_cols_array();
        let b = normalised(c.closed_form()).to_cols_array();
        for k in 0..16 {
            assert!(
                (a[k] - b[k]).abs() < 1e-9,
                "entry {k}: {} vs {}",
                a[k],
                b[k]
            );
        }
    }

    #[test]
    fn maps_frustum_to_screen_cube() {
        let c = cam();
        // The eye-space point at the top-left of the near plane is screen (0, 0, 0).
        let tl = c.eye_to_world(DVec3::new(
            -c.tan_half_fov_x * c.near,
            c.tan_half_fov_y * c.near,
            c.near,
        ));
        let (s, w) = c.world_to_screen(tl);
        assert!(s.length() < 1e-9 && w > 0.0, "{s:?}");
        let centre_far = c.eye + c.forward * c.far;
        let (s, _) = c.world_to_screen(centre_far);
        assert!((s - DVec3::new(160.0, 100.0, 1.0)).length() < 1e-9);
        // Round trip.
        let p = DVec3::new(37.5, 121.25, 0.37);
        assert!((c.world_to_screen(c.screen_to_world(p)).0 - p).length() < 1e-9);
    }

    #[test]
    fn depth_mapping_inverts_screen_depth() {
        let c = cam();
        for &d in &[0.5, 1.0, 3.3, 17.0, 40.0] {
            let x = c.eye + c.forward * d;
            let (s, _) = c.world_to_screen(x);
            assert!((c.depth_of_sz(s.z) - d).abs() < 1e-9 * d, "{d}");
        }
        // Segment length along an off-axis ray equals the world distance.
        let (sx, sy) = (10.5, 190.5);
        let a = c.screen_to_world(DVec3::new(sx, sy, 0.2));
        let b = c.screen_to_world(DVec3::new(sx, sy, 0.7));
        assert!((c.segment_length(sx, sy, 0.2, 0.7) - (b - a).length()).abs() < 1e-9);
    }

    proptest! {
        /// On random non-degenerate point sets the solver's C maps each Mⁱ to Pⁱ.
        #[test]
        fn five_point_random(pts in prop::array::uniform5(prop::array::uniform3(-10.0f64..10.0)),
                             q in prop::array::uniform16(-1.0f64..1.0)) {
            let world = pts.map(DVec3::from);
            // Skip sets with four (nearly) coplanar points.
            for skip in 0..5 {
                let p: Vec<DVec3> = (0..5).filter(|&i| i != skip).map(|i| world[i]).collect();
                let vol = (p[1] - p[0]).dot((p[2] - p[0]).cross(p[3] - p[0]));
                prop_assume!(vol.abs() > 1.0);
            }
            let t = DMat4::from_cols_array(&q) + DMat4::IDENTITY * 2.0;
            prop_assume!(t.determinant().abs() > 0.1);
            let screen = world.map(|x| { let p = t * x.extend(1.0); p.truncate() / p.w });
            prop_assume!(world.iter().all(|x| (t * x.extend(1.0)).w.abs() > 0.1));
            let c = solve_five_point(&world, &screen).expect("solvable");
            for i in 0..5 {
                let p = c * world[i].extend(1.0);
                let s = p.truncate() / p.w;
                prop_assert!((s - screen[i]).length() < 1e-6 * (1.0 + screen[i].length()),
                    "{i}: {s:?} vs {:?}", screen[i]);
            }
        }
    }
}
