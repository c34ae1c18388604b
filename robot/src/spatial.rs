//! Spatial (6D) algebra in Featherstone's convention, on 3-vector pairs.
//!
//! A motion vector is (ω, v): angular velocity and the linear velocity of the point at the
//! frame's origin. A force vector is (n, f): moment about the origin and force. A rigid-body
//! inertia is (m, h = m·c, Ī = rotational inertia about the origin). A joint's placement is
//! (E, r): E rotates parent coordinates into child coordinates and r is the child origin in
//! parent coordinates, so a motion maps parent → child as (Eω, E(v − r×ω)).
//!
//! Everything here is a fixed-size nalgebra value on the stack: nothing allocates.

use nalgebra::{Matrix3, Vector3};
#[cfg(test)]
use nalgebra::{Matrix6, Vector6};

pub type V3 = Vector3<f64>;
pub type M3 = Matrix3<f64>;

#[inline]
pub fn skew(a: &V3) -> M3 {
    M3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation matrix from URDF roll-pitch-yaw (fixed axes x, then y, then z: R = Rz·Ry·Rx).
pub fn rpy(r: f64, p: f64, y: f64) -> M3 {
    let (sr, cr) = r.sin_cos();
    let (sp, cp) = p.sin_cos();
    let (sy, cy) = y.sin_cos();
    M3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// Rotation by angle `q` about the unit axis `k` (Rodrigues), mapping child to parent.
#[inline]
pub fn axis_angle(k: &V3, q: f64) -> M3 {
    let (s, c) = q.sin_cos();
    let t = 1.0 - c;
    let (x, y, z) = (k.x, k.y, k.z);
    M3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}

/// A rigid transform: `rot` maps this frame's coordinates into the reference frame's, `pos` is
/// this frame's origin in the reference frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iso {
    pub rot: M3,
    pub pos: V3,
}

impl Iso {
    pub fn identity() -> Self {
        Self {
            rot: M3::identity(),
            pos: V3::zeros(),
        }
    }

    /// `self ∘ other`: `other` is given relative to `self`.
    pub fn then(&self, other: &Iso) -> Iso {
        Iso {
            rot: self.rot * other.rot,
            pos: self.pos + self.rot * other.pos,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub w: V3,
    pub v: V3,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Force {
    pub n: V3,
    pub f: V3,
}

impl Motion {
    pub const ZERO: Motion = Motion {
        w: V3::new(0.0, 0.0, 0.0),
        v: V3::new(0.0, 0.0, 0.0),
    };

    /// Motion cross product `self ×ₘ m`.
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            w: self.w.cross(&m.w),
            v: self.w.cross(&m.v) + self.v.cross(&m.w),
        }
    }

    /// Force cross product `self ×* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            n: self.w.cross(&f.n) + self.v.cross(&f.f),
            f: self.w.cross(&f.f),
        }
    }

    #[cfg(test)]
    pub fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion {
            w: self.w + o.w,
            v: self.v + o.v,
        }
    }
}

impl Force {
    pub const ZERO: Force = Force {
        n: V3::new(0.0, 0.0, 0.0),
        f: V3::new(0.0, 0.0, 0.0),
    };

    #[cfg(test)]
    pub fn to_vec6(self) -> Vector6<f64> {
        Vector6::new(self.n.x, self.n.y, self.n.z, self.f.x, self.f.y, self.f.z)
    }
}

impl std::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.n += o.n;
        self.f += o.f;
    }
}

/// A joint's placement at its current q, parent → child (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Xform {
    pub e: M3,
    pub r: V3,
}

impl Xform {
    pub const IDENTITY: Xform = Xform {
        e: M3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        r: V3::new(0.0, 0.0, 0.0),
    };

    /// Parent motion → child motion.
    #[inline]
    pub fn apply_motion(&self, m: &Motion) -> Motion {
        Motion {
            w: self.e * m.w,
            v: self.e * (m.v - self.r.cross(&m.w)),
        }
    }

    /// Child force → parent force (Xᵀ applied to a force).
    #[inline]
    pub fn apply_force_transpose(&self, f: &Force) -> Force {
        let ff = self.e.tr_mul(&f.f);
        Force {
            n: self.e.tr_mul(&f.n) + self.r.cross(&ff),
            f: ff,
        }
    }

    /// The 6×6 motion transform [E 0; −E[r]ₓ E] (the tests' reference for the block forms).
    #[cfg(test)]
    pub fn to_mat6(self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        let erx = -self.e * skew(&self.r);
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.e);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.e);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&erx);
        x
    }
}

/// A rigid-body (or composite) inertia about a frame's origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    pub m: f64,
    pub h: V3,
    pub i: M3,
}

impl Inertia {
    pub const ZERO: Inertia = Inertia {
        m: 0.0,
        h: V3::new(0.0, 0.0, 0.0),
        i: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A body of mass `m`, centre of mass `c` and inertia `ic` about the centre, all in the
    /// frame this inertia is expressed in.
    pub fn from_com(m: f64, c: &V3, ic: &M3) -> Self {
        let cx = skew(c);
        Inertia {
            m,
            h: c * m,
            i: ic - cx * cx * m,
        }
    }

    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force {
            n: self.i * v.w + self.h.cross(&v.v),
            f: v.v * self.m - self.h.cross(&v.w),
        }
    }

    /// This inertia, given in child coordinates, expressed in the parent's: Xᵀ I X.
    pub fn in_parent(&self, x: &Xform) -> Inertia {
        let hh = x.e.tr_mul(&self.h);
        let ii = x.e.tr_mul(&(self.i * x.e));
        let rx = skew(&x.r);
        let hx = skew(&hh);
        Inertia {
            m: self.m,
            h: hh + x.r * self.m,
            i: ii - rx * hx - hx * rx - rx * rx * self.m,
        }
    }

    pub fn add(&self, o: &Inertia) -> Inertia {
        Inertia {
            m: self.m + o.m,
            h: self.h + o.h,
            i: self.i + o.i,
        }
    }

    /// The 6×6 matrix [Ī [h]ₓ; [h]ₓᵀ m·1] acting on (ω, v) (the tests' reference).
    #[cfg(test)]
    pub fn to_mat6(self) -> Matrix6<f64> {
        let mut a = Matrix6::zeros();
        let hx = skew(&self.h);
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.i);
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        a.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        a.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(M3::identity() * self.m));
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inertia_transform_agrees_with_the_6x6_product() {
        let ic = M3::new(0.3, 0.01, -0.02, 0.01, 0.2, 0.03, -0.02, 0.03, 0.25);
        let body = Inertia::from_com(2.5, &V3::new(0.1, -0.2, 0.3), &ic);
        let x = Xform {
            e: rpy(0.3, -0.5, 1.1).transpose(),
            r: V3::new(0.4, 0.1, -0.7),
        };
        let want = x.to_mat6().transpose() * body.to_mat6() * x.to_mat6();
        let got = body.in_parent(&x).to_mat6();
        assert!((want - got).abs().max() < 1e-14, "{want} vs {got}");
    }

    #[test]
    fn force_transpose_is_the_dual_of_motion() {
        let x = Xform {
            e: rpy(-0.2, 0.7, 0.4).transpose(),
            r: V3::new(-0.3, 0.5, 0.2),
        };
        let m = Motion {
            w: V3::new(0.1, 0.2, -0.3),
            v: V3::new(1.0, -2.0, 0.5),
        };
        let f = Force {
            n: V3::new(0.7, -0.1, 0.2),
            f: V3::new(-1.5, 0.3, 0.9),
        };
        let lhs = x.apply_motion(&m).dot(&f);
        let rhs = m.dot(&x.apply_force_transpose(&f));
        assert!((lhs - rhs).abs() < 1e-14);
    }

    #[test]
    fn axis_angle_about_z_is_the_planar_rotation() {
        let r = axis_angle(&V3::z(), 0.3);
        let want = rpy(0.0, 0.0, 0.3);
        assert!((r - want).abs().max() < 1e-15);
    }
}

/// An articulated-body inertia [A B; Bᵀ C] (A, C symmetric) acting on (ω, v): unlike a rigid
/// inertia it is not determined by (m, h, Ī), so it is kept as three 3×3 blocks, which is
/// cheaper to move to the parent than the 6×6 product Xᵀ I X.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArtInertia {
    pub a: M3,
    pub b: M3,
    pub c: M3,
}

impl ArtInertia {
    pub const ZERO: ArtInertia = ArtInertia {
        a: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        b: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        c: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    pub fn from_rigid(i: &Inertia) -> Self {
        ArtInertia {
            a: i.i,
            b: skew(&i.h),
            c: M3::identity() * i.m,
        }
    }

    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force {
            n: self.a * v.w + self.b * v.v,
            f: self.b.tr_mul(&v.w) + self.c * v.v,
        }
    }

    /// `self − u·uᵀ/d` for a force-like u = (n, f).
    #[inline]
    pub fn minus_outer(&self, u: &Force, d: f64) -> ArtInertia {
        let (n, f) = (u.n / d, u.f / d);
        ArtInertia {
            a: self.a - n * u.n.transpose(),
            b: self.b - n * u.f.transpose(),
            c: self.c - f * u.f.transpose(),
        }
    }

    /// Xᵀ I X: rotate the blocks into the parent's axes, then shift them by r.
    pub fn in_parent(&self, x: &Xform) -> ArtInertia {
        let e = &x.e;
        let a = e.tr_mul(&(self.a * e));
        let b = e.tr_mul(&(self.b * e));
        let c = e.tr_mul(&(self.c * e));
        let rx = skew(&x.r);
        let p = b * rx;
        let q = c * rx;
        ArtInertia {
            a: a - p - p.transpose() - rx * q,
            b: b - q.transpose(),
            c,
        }
    }

    pub fn add_assign(&mut self, o: &ArtInertia) {
        self.a += o.a;
        self.b += o.b;
        self.c += o.c;
    }
}

#[cfg(test)]
mod art_tests {
    use super::*;

    #[test]
    fn articulated_transform_agrees_with_the_6x6_product() {
        let ic = M3::new(0.3, 0.01, -0.02, 0.01, 0.2, 0.03, -0.02, 0.03, 0.25);
        let body = Inertia::from_com(2.5, &V3::new(0.1, -0.2, 0.3), &ic);
        let u = Force {
            n: V3::new(0.2, -0.1, 0.05),
            f: V3::new(0.3, 0.1, -0.2),
        };
        let art = ArtInertia::from_rigid(&body).minus_outer(&u, 0.7);
        let x = Xform {
            e: rpy(0.3, -0.5, 1.1).transpose(),
            r: V3::new(0.4, 0.1, -0.7),
        };
        let mut m6 = body.to_mat6();
        let u6 = u.to_vec6();
        m6 -= u6 * u6.transpose() / 0.7;
        let want = x.to_mat6().transpose() * m6 * x.to_mat6();
        let got = art.in_parent(&x);
        let mut g6 = Matrix6::zeros();
        g6.fixed_view_mut::<3, 3>(0, 0).copy_from(&got.a);
        g6.fixed_view_mut::<3, 3>(0, 3).copy_from(&got.b);
        g6.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&got.b.transpose());
        g6.fixed_view_mut::<3, 3>(3, 3).copy_from(&got.c);
        assert!((want - g6).abs().max() < 1e-13, "{want} vs {g6}");
    }
}
