//! A quadric in a node's local coordinates u ∈ [−1, 1]³: q(u) = uᵀAu + b·u + c.
//!
//! This is the form the hardware carries down the subdivision tree: the interval bound is a
//! handful of adds, and a child's coefficients follow from the parent's by shifts and adds
//! (σ = ±½), with no multiplier.

use glam::{DMat4, DVec3};

/// Coefficients of q(u) = uᵀAu + b·u + c; `a` holds xx, yy, zz, xy, xz, yz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalQuadric {
    pub a: [f64; 6],
    pub b: [f64; 3],
    pub c: f64,
}

const XX: usize = 0;
const YY: usize = 1;
const ZZ: usize = 2;
const XY: usize = 3;
const XZ: usize = 4;
const YZ: usize = 5;

impl LocalQuadric {
    /// The screen-space quadric `m` over the box with centre `c` and half-extents `h`:
    /// substitute p = c + h∘u.
    pub fn from_screen(m: &DMat4, c: DVec3, h: DVec3) -> LocalQuadric {
        let e = |r: usize, k: usize| m.col(k)[r];
        let hc = [h.x, h.y, h.z];
        let cc = [c.x, c.y, c.z];
        let a33 = |j: usize, k: usize| e(j, k) * hc[j] * hc[k];
        // b = 2 D (A₃ₓ₃ c + a)
        let mut b = [0.0; 3];
        for j in 0..3 {
            let mut s = e(j, 3);
            for k in 0..3 {
                s += e(j, k) * cc[k];
            }
            b[j] = 2.0 * hc[j] * s;
        }
        let p = c.extend(1.0);
        LocalQuadric {
            a: [
                a33(0, 0),
                a33(1, 1),
                a33(2, 2),
                a33(0, 1),
                a33(0, 2),
                a33(1, 2),
            ],
            b,
            c: p.dot(*m * p),
        }
    }

    /// q at a local point.
    pub fn eval(&self, u: DVec3) -> f64 {
        let a = &self.a;
        a[XX] * u.x * u.x
            + a[YY] * u.y * u.y
            + a[ZZ] * u.z * u.z
            + 2.0 * (a[XY] * u.x * u.y + a[XZ] * u.x * u.z + a[YZ] * u.y * u.z)
            + self.b[0] * u.x
            + self.b[1] * u.y
            + self.b[2] * u.z
            + self.c
    }

    /// Conservative range of q over the box: u² ∈ [0, 1], uⱼuₖ ∈ [−1, 1], uₖ ∈ [−1, 1].
    pub fn bounds(&self) -> (f64, f64) {
        let a = &self.a;
        let spread = self.b[0].abs()
            + self.b[1].abs()
            + self.b[2].abs()
            + 2.0 * (a[XY].abs() + a[XZ].abs() + a[YZ].abs());
        let lo = self.c + a[XX].min(0.0) + a[YY].min(0.0) + a[ZZ].min(0.0) - spread;
        let hi = self.c + a[XX].max(0.0) + a[YY].max(0.0) + a[ZZ].max(0.0) + spread;
        (lo, hi)
    }

    /// The child box u = s∘u' + σ, where each axis is either halved (sₖ = ½, σₖ = ±½) or kept
    /// (sₖ = 1, σₖ = 0): A' = SAS, b' = S(2Aσ + b), c' = σᵀAσ + b·σ + c.
    /// With sₖ, σₖ ∈ {½, ±½, 0, 1} every product is a shift.
    pub fn child(&self, s: [f64; 3], sigma: [f64; 3]) -> LocalQuadric {
        let a = &self.a;
        let full = [
            [a[XX], a[XY], a[XZ]],
            [a[XY], a[YY], a[YZ]],
            [a[XZ], a[YZ], a[ZZ]],
        ];
        let mut a_sigma = [0.0; 3];
        for j in 0..3 {
            for k in 0..3 {
                a_sigma[j] += full[j][k] * sigma[k];
            }
        }
        let mut b = [0.0; 3];
        let mut c = self.c;
        for j in 0..3 {
            b[j] = s[j] * (2.0 * a_sigma[j] + self.b[j]);
            c += sigma[j] * (a_sigma[j] + self.b[j]);
        }
        LocalQuadric {
            a: [
                a[XX] * s[0] * s[0],
                a[YY] * s[1] * s[1],
                a[ZZ] * s[2] * s[2],
                a[XY] * s[0] * s[1],
                a[XZ] * s[0] * s[2],
                a[YZ] * s[1] * s[2],
            ],
            b,
            c,
        }
    }

    /// Restricts the box to its centre line along z (the pixel-centre ray): drops every term in
    /// x and y.
    pub fn centre_ray(&self) -> LocalQuadric {
        LocalQuadric {
            a: [0.0, 0.0, self.a[ZZ], 0.0, 0.0, 0.0],
            b: [0.0, 0.0, self.b[2]],
            c: self.c,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use vv_scene::Quadric;

    fn arb_quadric() -> impl Strategy<Value = Quadric> {
        prop::array::uniform10(-3.0f64..3.0).prop_map(Quadric::from_coefficients)
    }

    fn arb_box() -> impl Strategy<Value = (DVec3, DVec3)> {
        (
            prop::array::uniform3(-2.0f64..2.0),
            prop::array::uniform3(0.01f64..2.0),
        )
            .prop_map(|(c, h)| (DVec3::from(c), DVec3::from(h)))
    }

    proptest! {
        /// Local evaluation equals the screen quadric at the mapped point.
        #[test]
        fn local_form_matches_direct(q in arb_quadric(), (c, h) in arb_box(),
                                     u in prop::array::uniform3(-1.0f64..1.0)) {
            let l = LocalQuadric::from_screen(&q.m, c, h);
            let u = DVec3::from(u);
            let direct = q.eval(c + h * u);
            prop_assert!((l.eval(u) - direct).abs() < 1e-9 * (1.0 + direct.abs()));
        }

        /// The shift-and-add child update equals re-evaluating the quadric on the child box,
        /// for full octree children, z-only halving and xy-only halving.
        #[test]
        fn child_update_equals_direct(q in arb_quadric(), (c, h) in arb_box(),
                                      oct in 0usize..8, kind in 0usize..3) {
            let l = LocalQuadric::from_screen(&q.m, c, h);
            let sgn = |bit: usize| if oct >> bit & 1 == 1 { 0.5 } else { -0.5 };
            let (s, sigma) = match kind {
                0 => ([0.5; 3], [sgn(0), sgn(1), sgn(2)]),
                1 => ([1.0, 1.0, 0.5], [0.0, 0.0, sgn(2)]),
                _ => ([0.5, 0.5, 1.0], [sgn(0), sgn(1), 0.0]),
            };
            let child = l.child(s, sigma);
            // The child's centre is the parent-local point σ; its half-extents are h∘s.
            let cc = c + h * DVec3::from(sigma);
            let direct = LocalQuadric::from_screen(&q.m, cc, h * DVec3::from(s));
            for k in 0..6 { prop_assert!((child.a[k] - direct.a[k]).abs() < 1e-9 * (1.0 + direct.a[k].abs())); }
            for k in 0..3 { prop_assert!((child.b[k] - direct.b[k]).abs() < 1e-9 * (1.0 + direct.b[k].abs())); }
            prop_assert!((child.c - direct.c).abs() < 1e-9 * (1.0 + direct.c.abs()));
        }

        /// The interval test never excludes a value the quadric takes in the box.
        #[test]
        fn bounds_contain_every_value(q in arb_quadric(), (c, h) in arb_box(),
                                      u in prop::array::uniform3(-1.0f64..1.0)) {
            let l = LocalQuadric::from_screen(&q.m, c, h);
            let (lo, hi) = l.bounds();
            let v = l.eval(DVec3::from(u));
            let tol = 1e-9 * (1.0 + v.abs());
            prop_assert!(lo <= v + tol && v <= hi + tol, "{lo} <= {v} <= {hi}");
        }
    }
}
