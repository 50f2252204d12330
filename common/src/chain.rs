//! A serial chain of revolute joints: the rigid RRR robot of eq. (1) is one
//! (three DH joints), and the plant's elastic robot is a longer one, with
//! passive spring-damper joints inserted at the base and along the links.
//!
//! One recursive Newton–Euler pass gives the bias h(θ, θ̇) and the composite
//! rigid-body algorithm the inertia matrix M(θ), both over fixed-size arrays
//! of [`MAX_DOF`] entries of which the first `n` are used: no allocation, so
//! both may run on the hot path.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::config::Axis;

/// Most joints a chain may have: 3 actuated + 6 passive.
pub const MAX_DOF: usize = 9;

pub type DofVec = SVector<f64, MAX_DOF>;
pub type DofMat = SMatrix<f64, MAX_DOF, MAX_DOF>;
type V3 = Vector3<f64>;

/// Inertial parameters of one body, in its own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    pub mass: f64,
    /// Centre of mass in the body's frame \[m\].
    pub com: V3,
    /// Inertia tensor about the COM, in the body frame's axes \[kg·m²\].
    pub inertia: Matrix3<f64>,
}

impl Link {
    pub const NONE: Link = Link {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };
}

/// One revolute joint and the body it moves. The child frame is the parent
/// frame turned by θ about `axis` (through the parent's origin), then by
/// the constant `fixed`, and moved to `offset`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Joint {
    pub axis: Axis,
    /// Constant rotation after the joint's: R = Rot(axis, θ)·fixed.
    pub fixed: Matrix3<f64>,
    /// O_parent → O_child in the child frame (constant) \[m\].
    pub offset: V3,
    pub body: Link,
    /// Inertia on M's diagonal: a motor's rotor spinning at θ̇ \[kg·m²\].
    pub rotor: f64,
}

impl Joint {
    /// Standard Denavit–Hartenberg joint (Table I): Rz(θ)·Tz(d)·Tx(a)·Rx(α).
    pub fn dh(alpha: f64, a: f64, d: f64, body: Link, rotor: f64) -> Self {
        let (sa, ca) = alpha.sin_cos();
        Self {
            axis: Axis::Z,
            fixed: Matrix3::new(1.0, 0.0, 0.0, 0.0, ca, -sa, 0.0, sa, ca),
            offset: Vector3::new(a, d * sa, d * ca),
            body,
            rotor,
        }
    }

    /// A joint at the parent's origin, with no body of its own beyond an
    /// inertia `inertia` about its axis (a lumped passive compliance).
    pub fn passive(axis: Axis, inertia: f64) -> Self {
        let mut j = Matrix3::zeros();
        j[(axis.index(), axis.index())] = inertia;
        Self {
            axis,
            fixed: Matrix3::identity(),
            offset: Vector3::zeros(),
            body: Link {
                inertia: j,
                ..Link::NONE
            },
            rotor: 0.0,
        }
    }
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    fn unit(self) -> V3 {
        let mut u = Vector3::zeros();
        u[self.index()] = 1.0;
        u
    }

    /// Rotation by θ about this axis.
    #[inline]
    fn rot(self, theta: f64) -> Matrix3<f64> {
        let (s, c) = theta.sin_cos();
        match self {
            Axis::X => Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
            Axis::Y => Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
            Axis::Z => Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        }
    }
}

/// The joint rotations R_i (child → parent) of one configuration, shared
/// by the passes of M and h (the offsets are constant).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frames {
    pub rot: [Matrix3<f64>; MAX_DOF],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    n: usize,
    joints: [Joint; MAX_DOF],
    axes: [V3; MAX_DOF],
    /// Joints whose `fixed` is not the identity (the DH joints).
    turned: [bool; MAX_DOF],
    /// Joints whose `offset` is not zero.
    shifted: [bool; MAX_DOF],
}

impl Chain {
    /// The chain of `joints`, base first. Panics on more than [`MAX_DOF`]
    /// (a config error, caught by validation).
    pub fn new(joints: &[Joint]) -> Self {
        assert!(joints.len() <= MAX_DOF, "at most {MAX_DOF} joints");
        let mut all = [Joint::passive(Axis::Z, 0.0); MAX_DOF];
        all[..joints.len()].copy_from_slice(joints);
        Self {
            n: joints.len(),
            axes: all.map(|j| j.axis.unit()),
            turned: all.map(|j| j.fixed != Matrix3::identity()),
            shifted: all.map(|j| j.offset != Vector3::zeros()),
            joints: all,
        }
    }

    pub fn dof(&self) -> usize {
        self.n
    }

    pub fn joint(&self, i: usize) -> &Joint {
        &self.joints[i]
    }

    #[inline]
    pub fn frames(&self, theta: &DofVec) -> Frames {
        let mut rot = [Matrix3::identity(); MAX_DOF];
        for (i, r) in rot.iter_mut().enumerate().take(self.n) {
            let j = &self.joints[i];
            *r = j.axis.rot(theta[i]);
            if self.turned[i] {
                *r *= j.fixed;
            }
        }
        Frames { rot }
    }

    /// Recursive Newton–Euler: the joint torques that produce `qdd` at
    /// (θ, `qd`) under gravity `g` along −z0, without rotor inertia.
    #[inline]
    pub fn rnea_in(&self, frames: &Frames, qd: &DofVec, qdd: &DofVec, g: f64) -> DofVec {
        let n = self.n;
        let mut force = [Vector3::zeros(); MAX_DOF];
        let mut moment = [Vector3::zeros(); MAX_DOF];
        // Forward pass, each body in its own frame. Gravity enters as an
        // upward acceleration of the base.
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut a = Vector3::new(0.0, 0.0, g);
        for i in 0..n {
            let (rt, p, u) = (
                frames.rot[i].transpose(),
                self.joints[i].offset,
                self.axes[i],
            );
            let w_prev = w;
            w = rt * (w_prev + u * qd[i]);
            wd = rt * (wd + u * qdd[i] + w_prev.cross(&u) * qd[i]);
            a = rt * a + wd.cross(&p) + w.cross(&w.cross(&p));
            let b = &self.joints[i].body;
            if b.mass != 0.0 {
                let a_com = a + wd.cross(&b.com) + w.cross(&w.cross(&b.com));
                force[i] = a_com * b.mass;
            }
            moment[i] = b.inertia * wd + w.cross(&(b.inertia * w));
        }
        // Backward pass: force f_i and moment n_i (about the joint's origin)
        // that the parent exerts on body i, in body i's frame.
        let mut tau = DofVec::zeros();
        let mut f_next = Vector3::zeros();
        let mut n_next = Vector3::zeros();
        for i in (0..n).rev() {
            let (f_child, n_child) = if i + 1 < n {
                (frames.rot[i + 1] * f_next, frames.rot[i + 1] * n_next)
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            let p = self.joints[i].offset;
            let p_com = p + self.joints[i].body.com;
            let f = f_child + force[i];
            let m = n_child + moment[i] + p_com.cross(&force[i]) + p.cross(&f_child);
            tau[i] = m.dot(&(frames.rot[i].transpose() * self.axes[i]));
            f_next = f;
            n_next = m;
        }
        tau
    }

    /// Inertia matrix M(θ), rotors included, by the composite rigid-body
    /// algorithm. Entries beyond `n` are zero.
    #[inline]
    pub fn mass_matrix_in(&self, frames: &Frames) -> DofMat {
        let n = self.n;
        // Composite of bodies i.. in the parent frame of joint i, about its
        // origin: mass, first moment, rotational inertia.
        let mut ch = [Vector3::zeros(); MAX_DOF];
        let mut ci = [Matrix3::zeros(); MAX_DOF];
        // Offset of each joint in its parent's frame.
        let mut pp = [Vector3::zeros(); MAX_DOF];
        let (mut m, mut h, mut inertia) = (0.0, Vector3::zeros(), Matrix3::zeros());
        for i in (0..n).rev() {
            let b = &self.joints[i].body;
            // Body i, in its own frame about its origin, joins bodies i+1..
            let c = b.com;
            m += b.mass;
            h += c * b.mass;
            inertia += b.inertia + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * b.mass;
            // Into the parent frame, about the joint's origin.
            let r = frames.rot[i];
            inertia = r * inertia * r.transpose();
            h = r * h;
            if self.shifted[i] {
                let p = r * self.joints[i].offset;
                pp[i] = p;
                inertia += (Matrix3::identity() * p.dot(&p) - p * p.transpose()) * m
                    + Matrix3::identity() * (2.0 * p.dot(&h))
                    - p * h.transpose()
                    - h * p.transpose();
                h += p * m;
            }
            (ch[i], ci[i]) = (h, inertia);
        }
        let mut out = DofMat::zeros();
        for j in 0..n {
            // Unit acceleration of joint j at rest: the wrench it takes,
            // carried down the chain to every joint i ≤ j.
            let u = self.axes[j];
            let mut f = u.cross(&ch[j]);
            let mut mo = ci[j] * u;
            out[(j, j)] = mo.dot(&u) + self.joints[j].rotor;
            for i in (0..j).rev() {
                // From joint i+1's parent frame (body i's frame) into joint i's.
                let r = frames.rot[i];
                f = r * f;
                mo = r * mo;
                if self.shifted[i] {
                    mo += pp[i].cross(&f);
                }
                out[(i, j)] = mo.dot(&self.axes[i]);
                out[(j, i)] = out[(i, j)];
            }
        }
        out
    }

    /// World pose of every body frame: rotation and origin in frame 0.
    pub fn world(&self, theta: &DofVec) -> [(Matrix3<f64>, V3); MAX_DOF] {
        let frames = self.frames(theta);
        let mut out = [(Matrix3::identity(), Vector3::zeros()); MAX_DOF];
        let (mut r0, mut o) = (Matrix3::identity(), Vector3::zeros());
        for i in 0..self.n {
            r0 *= frames.rot[i];
            o += r0 * self.joints[i].offset;
            out[i] = (r0, o);
        }
        out
    }

    /// Potential energy Σ m_i g z_Ci \[J\].
    pub fn potential_energy(&self, theta: &DofVec, g: f64) -> f64 {
        let world = self.world(theta);
        (0..self.n)
            .map(|i| {
                let (r, o) = world[i];
                let b = &self.joints[i].body;
                b.mass * g * (o + r * b.com)[2]
            })
            .sum()
    }

    /// Kinetic energy ½ θ̇ᵀ M(θ) θ̇ \[J\].
    pub fn kinetic_energy(&self, theta: &DofVec, qd: &DofVec) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix_in(&self.frames(theta)) * qd))
    }
}

/// Cholesky factor L (M = L Lᵀ, in the lower triangle) of the leading n×n
/// block of a symmetric positive-definite `m`, allocation-free. None if M
/// is not positive definite.
#[inline]
pub fn cholesky(mut m: DofMat, n: usize) -> Option<DofMat> {
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        m[(j, j)] = d;
        for i in j + 1..n {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = s / d;
        }
    }
    Some(m)
}

/// x = M⁻¹ b from the factor L of [`cholesky`].
#[inline]
pub fn cholesky_solve(l: &DofMat, b: &DofVec, n: usize) -> DofVec {
    let mut x = DofVec::zeros();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * x[k];
        }
        x[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[(k, i)] * x[k];
        }
        x[i] = s / l[(i, i)];
    }
    x
}

/// (M⁻¹)_jj = |L⁻¹ e_j|² from the factor L of [`cholesky`].
#[inline]
pub fn cholesky_inverse_diagonal(l: &DofMat, j: usize, n: usize) -> f64 {
    let mut y = [0.0; MAX_DOF];
    y[j] = 1.0 / l[(j, j)];
    let mut sum = y[j] * y[j];
    for i in j + 1..n {
        let mut s = 0.0;
        for k in j..i {
            s -= l[(i, k)] * y[k];
        }
        y[i] = s / l[(i, i)];
        sum += y[i] * y[i];
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cholesky_factor_solves_and_gives_the_inverse_diagonal() {
        let n = 6;
        let mut a = DofMat::zeros();
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = ((i * 7 + j * 3) % 5) as f64 - 2.0 + 0.1 * i as f64;
            }
        }
        // SPD on the leading block, zero beyond it.
        let mut m = a * a.transpose();
        for i in 0..MAX_DOF {
            for j in 0..MAX_DOF {
                if i >= n || j >= n {
                    m[(i, j)] = 0.0;
                }
            }
            if i < n {
                m[(i, i)] += 1.0;
            }
        }
        let b = DofVec::from_fn(|i, _| if i < n { i as f64 - 2.5 } else { 0.0 });
        let l = cholesky(m, n).unwrap();
        let x = cholesky_solve(&l, &b, n);
        assert!((m * x - b).amax() < 1e-12);
        let inv = m
            .fixed_view::<6, 6>(0, 0)
            .into_owned()
            .try_inverse()
            .unwrap();
        for j in 0..n {
            let d = cholesky_inverse_diagonal(&l, j, n);
            assert!((d - inv[(j, j)]).abs() < 1e-12 * inv[(j, j)].abs(), "{j}");
        }
        m[(2, 2)] = -1.0;
        assert!(cholesky(m, n).is_none());
    }
}
