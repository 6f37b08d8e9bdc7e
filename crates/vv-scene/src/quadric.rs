//! Quadrics Q(x) = Xᵀ A X (X = (x, y, z, 1), A symmetric) and free forms
//! F = Q₀ + Σ fᵢ·max(Qᵢ, 0)³, in whatever space their matrix is expressed in.
//!
//! A quadric stays a quadric under any projective map x' = T x: A' = T⁻ᵀ A T⁻¹. That is what
//! lets the pipeline run on screen-space boxes: the same 10 coefficients, transformed once.

use crate::def::{ShapeDef, TransformDef};
use glam::{DMat3, DMat4, DVec3, DVec4};

/// A quadric as a symmetric 4×4 matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadric {
    pub m: DMat4,
}

impl Quadric {
    /// From the ten raw coefficients
    /// Q = a x² + b y² + c z² + d xy + e xz + f yz + g x + h y + i z + j.
    pub fn from_coefficients(k: [f64; 10]) -> Quadric {
        let [a, b, c, d, e, f, g, h, i, j] = k;
        // Columns (glam is column-major); the matrix is symmetric so rows read the same.
        Quadric {
            m: DMat4::from_cols(
                DVec4::new(a, d / 2.0, e / 2.0, g / 2.0),
                DVec4::new(d / 2.0, b, f / 2.0, h / 2.0),
                DVec4::new(e / 2.0, f / 2.0, c, i / 2.0),
                DVec4::new(g / 2.0, h / 2.0, i / 2.0, j),
            ),
        }
    }

    /// The ten coefficients in the order of [`Quadric::from_coefficients`].
    pub fn coefficients(&self) -> [f64; 10] {
        let m = &self.m;
        [
            m.x_axis.x,
            m.y_axis.y,
            m.z_axis.z,
            2.0 * m.y_axis.x,
            2.0 * m.z_axis.x,
            2.0 * m.z_axis.y,
            2.0 * m.w_axis.x,
            2.0 * m.w_axis.y,
            2.0 * m.w_axis.z,
            m.w_axis.w,
        ]
    }

    /// The shape's quadric in its local frame.
    pub fn from_shape(shape: &ShapeDef) -> Quadric {
        let k = match *shape {
            ShapeDef::Sphere { radius } => {
                [-1.0, -1.0, -1.0, 0., 0., 0., 0., 0., 0., radius * radius]
            }
            ShapeDef::Ellipsoid { radii: [a, b, c] } => [
                -1.0 / (a * a),
                -1.0 / (b * b),
                -1.0 / (c * c),
                0.,
                0.,
                0.,
                0.,
                0.,
                0.,
                1.0,
            ],
            ShapeDef::Cylinder { radius } => {
                [-1.0, 0.0, -1.0, 0., 0., 0., 0., 0., 0., radius * radius]
            }
            ShapeDef::Cone { half_angle_deg } => {
                let t = half_angle_deg.to_radians().tan();
                [-1.0, t * t, -1.0, 0., 0., 0., 0., 0., 0., 0.]
            }
            ShapeDef::Paraboloid { focal_length } => {
                [-1.0, 0.0, -1.0, 0., 0., 0., 0., 4.0 * focal_length, 0., 0.]
            }
            ShapeDef::Plane { normal, offset } => {
                let n = DVec3::from(normal).normalize();
                [0., 0., 0., 0., 0., 0., -n.x, -n.y, -n.z, offset]
            }
            ShapeDef::Raw { coefficients } => coefficients,
        };
        Quadric::from_coefficients(k)
    }

    /// The quadric of the point set {T x : Q(x) ≥ 0}: A' = T⁻ᵀ A T⁻¹. Returns None when T is
    /// singular.
    pub fn transformed(&self, t: &DMat4) -> Option<Quadric> {
        let det = t.determinant();
        if !det.is_finite() || det.abs() < 1e-300 {
            return None;
        }
        let inv = t.inverse();
        Some(self.transformed_by_inverse(&inv))
    }

    /// As [`Quadric::transformed`] with T⁻¹ given.
    pub fn transformed_by_inverse(&self, inv: &DMat4) -> Quadric {
        let m = inv.transpose() * self.m * *inv;
        Quadric { m: symmetrise(m) }
    }

    /// Q at a homogeneous point.
    pub fn eval_h(&self, p: DVec4) -> f64 {
        p.dot(self.m * p)
    }

    /// Q at a point.
    pub fn eval(&self, x: DVec3) -> f64 {
        self.eval_h(x.extend(1.0))
    }

    /// ∇Q at a point: 2 (A₃ₓ₃ x + a).
    pub fn gradient(&self, x: DVec3) -> DVec3 {
        2.0 * (self.m * x.extend(1.0)).truncate()
    }

    /// Largest absolute coefficient; used for scale-relative tolerances.
    pub fn magnitude(&self) -> f64 {
        self.coefficients()
            .iter()
            .fold(0.0f64, |a, &b| a.max(b.abs()))
    }
}

fn symmetrise(m: DMat4) -> DMat4 {
    (m + m.transpose()) * 0.5
}

/// The matrix of a [`TransformDef`]: `T · Rz · Ry · Rx · S`.
pub fn transform_matrix(t: &TransformDef) -> DMat4 {
    let [rx, ry, rz] = t.rotate_deg;
    let r = DMat3::from_rotation_z(rz.to_radians())
        * DMat3::from_rotation_y(ry.to_radians())
        * DMat3::from_rotation_x(rx.to_radians());
    DMat4::from_translation(DVec3::from(t.translate))
        * DMat4::from_mat3(r)
        * DMat4::from_scale(DVec3::from(t.scale))
}

/// R(t) = max(t, 0)³: smooth to second order where it switches on.
pub fn r_cubed(t: f64) -> f64 {
    if t > 0.0 {
        t * t * t
    } else {
        0.0
    }
}

/// One perturbation term fᵢ·R(Qᵢ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    pub q: Quadric,
    pub amplitude: f64,
    /// Where the term is centred (its frame's origin), for the one-w-per-perturbation
    /// approximation in screen space.
    pub centre: DVec3,
}

/// A free form F = Q₀ + Σ fᵢ R(Qᵢ); F ≥ 0 inside.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeForm {
    pub base: Quadric,
    pub perturbations: Vec<Perturbation>,
}

impl FreeForm {
    pub fn eval(&self, x: DVec3) -> f64 {
        let mut f = self.base.eval(x);
        for p in &self.perturbations {
            f += p.amplitude * r_cubed(p.q.eval(x));
        }
        f
    }

    /// ∇F = ∇Q₀ + Σ 3 fᵢ max(Qᵢ, 0)² ∇Qᵢ.
    pub fn gradient(&self, x: DVec3) -> DVec3 {
        let mut g = self.base.gradient(x);
        for p in &self.perturbations {
            let q = p.q.eval(x);
            if q > 0.0 {
                g += 3.0 * p.amplitude * q * q * p.q.gradient(x);
            }
        }
        g
    }

    /// Outward unit normal −∇F/|∇F|; None where the gradient vanishes.
    pub fn normal(&self, x: DVec3) -> Option<DVec3> {
        let g = self.gradient(x);
        let l = g.length();
        (l > 0.0 && l.is_finite()).then(|| -g / l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn coefficients_round_trip() {
        let k = [1., 2., 3., 4., 5., 6., 7., 8., 9., 10.];
        assert_eq!(Quadric::from_coefficients(k).coefficients(), k);
        let x = DVec3::new(0.5, -1.0, 2.0);
        let q = Quadric::from_coefficients(k);
        // a x² + b y² + c z² + d xy + e xz + f yz + g x + h y + i z + j at (0.5, −1, 2).
        let direct = 0.25 + 2.0 + 12.0 - 2.0 + 5.0 - 12.0 + 3.5 - 8.0 + 18.0 + 10.0;
        assert!((q.eval(x) - direct).abs() < 1e-12);
    }

    #[test]
    fn sphere_sign_convention() {
        let s = Quadric::from_shape(&ShapeDef::Sphere { radius: 2.0 });
        assert!(s.eval(DVec3::ZERO) > 0.0);
        assert!(s.eval(DVec3::new(3.0, 0.0, 0.0)) < 0.0);
        assert!(s.eval(DVec3::new(2.0, 0.0, 0.0)).abs() < 1e-12);
        // Outward normal at (2,0,0) is +x.
        let ff = FreeForm {
            base: s,
            perturbations: vec![],
        };
        let n = ff.normal(DVec3::new(2.0, 0.0, 0.0)).unwrap();
        assert!((n - DVec3::X).length() < 1e-12);
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let ff = FreeForm {
            base: Quadric::from_shape(&ShapeDef::Ellipsoid {
                radii: [2.0, 1.0, 1.5],
            }),
            perturbations: vec![Perturbation {
                q: Quadric::from_shape(&ShapeDef::Sphere { radius: 1.0 })
                    .transformed(&DMat4::from_translation(DVec3::new(1.5, 0.3, 0.0)))
                    .unwrap(),
                amplitude: 0.7,
                centre: DVec3::new(1.5, 0.3, 0.0),
            }],
        };
        let x = DVec3::new(1.2, 0.4, 0.2);
        let h = 1e-6;
        let g = ff.gradient(x);
        for (k, e) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().enumerate() {
            let fd = (ff.eval(x + h * e) - ff.eval(x - h * e)) / (2.0 * h);
            assert!((fd - g[k]).abs() < 1e-5, "axis {k}: {fd} vs {}", g[k]);
        }
    }

    fn arb_transform() -> impl Strategy<Value = TransformDef> {
        (
            prop::array::uniform3(-5.0f64..5.0),
            prop::array::uniform3(-180.0f64..180.0),
            prop::array::uniform3(0.2f64..4.0),
        )
            .prop_map(|(translate, rotate_deg, scale)| TransformDef {
                translate,
                rotate_deg,
                scale,
            })
    }

    proptest! {
        /// A point inside stays inside (and outside stays outside) under a transform:
        /// Q'(T x) = Q(x) exactly, up to rounding.
        #[test]
        fn transform_keeps_inside(t in arb_transform(), x in prop::array::uniform3(-3.0f64..3.0),
                                  k in prop::array::uniform10(-2.0f64..2.0)) {
            let q = Quadric::from_coefficients(k);
            let m = transform_matrix(&t);
            let qt = q.transformed(&m).unwrap();
            let x = DVec3::from(x);
            let y = m.transform_point3(x);
            let a = q.eval(x);
            let b = qt.eval(y);
            prop_assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }
}
