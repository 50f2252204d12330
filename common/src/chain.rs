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

    /// The plane (P, Q) this axis turns, with P × Q = the axis.
    fn plane(self) -> (usize, usize) {
        match self {
            Axis::X => (1, 2),
            Axis::Y => (2, 0),
            Axis::Z => (0, 1),
        }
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
    /// Joints whose `offset` is not zero.
    shifted: [bool; MAX_DOF],
    /// Joints whose body has no mass (a passive joint's lumped inertia).
    massless: [bool; MAX_DOF],
    /// The axis of a joint whose R_i is Rot(axis, θ) alone (`fixed` = I):
    /// its products skip the structural zeros. None: R_i is dense.
    plain: [Option<Axis>; MAX_DOF],
    /// R_iᵀ·u_i, the joint's axis in its child frame: row `axis` of
    /// `fixed`, whatever θ (Rot(axis, θ) leaves that row as it is).
    axis_in_child: [V3; MAX_DOF],
    /// Body i about its own origin: J_C + m(c·c I − c cᵀ), and m·c (the
    /// composite algorithm's terms that do not depend on θ).
    about_origin: [Matrix3<f64>; MAX_DOF],
    first_moment: [V3; MAX_DOF],
}

/// R·v for a rotation R about one axis, whose plane is (P, Q): the dense
/// product's nonzero terms only. At most two per entry, so the sum is the
/// dense one's to the bit (the zero terms add nothing).
#[inline(always)]
fn plane_mul<const P: usize, const Q: usize>(r: &Matrix3<f64>, v: &V3) -> V3 {
    let mut y = *v;
    y[P] = r[(P, P)] * v[P] + r[(P, Q)] * v[Q];
    y[Q] = r[(Q, P)] * v[P] + r[(Q, Q)] * v[Q];
    y
}

/// Rᵀ·v for the R of [`plane_mul`].
#[inline(always)]
fn plane_mul_t<const P: usize, const Q: usize>(r: &Matrix3<f64>, v: &V3) -> V3 {
    let mut y = *v;
    y[P] = r[(P, P)] * v[P] + r[(Q, P)] * v[Q];
    y[Q] = r[(P, Q)] * v[P] + r[(Q, Q)] * v[Q];
    y
}

/// R·J·Rᵀ for the R of [`plane_mul`]: R·J by columns, then (R·J)·Rᵀ by
/// rows, rounded as the dense product is.
#[inline(always)]
fn plane_similar<const P: usize, const Q: usize>(
    r: &Matrix3<f64>,
    j: &Matrix3<f64>,
) -> Matrix3<f64> {
    let rj = plane_mul_columns::<P, Q>(r, j);
    let row = |w: usize| plane_mul::<P, Q>(r, &rj.row(w).transpose()).transpose();
    Matrix3::from_rows(&[row(0), row(1), row(2)])
}

/// R·J for the R of [`plane_mul`].
#[inline(always)]
fn plane_mul_columns<const P: usize, const Q: usize>(
    r: &Matrix3<f64>,
    j: &Matrix3<f64>,
) -> Matrix3<f64> {
    let column = |c: usize| plane_mul::<P, Q>(r, &j.column(c).into());
    Matrix3::from_columns(&[column(0), column(1), column(2)])
}

/// The products of R = Rot(axis, θ), with the planes of [`plane_mul`]:
/// R·v, Rᵀ·v, R·J·Rᵀ and R·J.
macro_rules! by_axis {
    ($axis:expr, $f:ident, $($arg:expr),*) => {
        match $axis {
            Axis::X => $f::<1, 2>($($arg),*),
            Axis::Y => $f::<2, 0>($($arg),*),
            Axis::Z => $f::<0, 1>($($arg),*),
        }
    };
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
            shifted: all.map(|j| j.offset != Vector3::zeros()),
            massless: all.map(|j| j.body.mass == 0.0 && j.body.com == Vector3::zeros()),
            plain: all.map(|j| (j.fixed == Matrix3::identity()).then_some(j.axis)),
            axis_in_child: all.map(|j| j.fixed.row(j.axis.index()).transpose()),
            about_origin: all.map(|j| {
                let (b, c) = (&j.body, j.body.com);
                b.inertia + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * b.mass
            }),
            first_moment: all.map(|j| j.body.com * j.body.mass),
            joints: all,
        }
    }

    pub fn dof(&self) -> usize {
        self.n
    }

    /// R_i·v. A joint without a constant turn rotates about its axis only,
    /// and its product skips the structural zeros (the same bits).
    #[inline(always)]
    fn turn(&self, frames: &Frames, i: usize, v: &V3) -> V3 {
        let r = &frames.rot[i];
        match self.plain[i] {
            None => r * v,
            Some(axis) => by_axis!(axis, plane_mul, r, v),
        }
    }

    /// R_iᵀ·v, as [`Chain::turn`].
    #[inline(always)]
    fn turn_back(&self, frames: &Frames, i: usize, v: &V3) -> V3 {
        let r = &frames.rot[i];
        match self.plain[i] {
            None => r.transpose() * v,
            Some(axis) => by_axis!(axis, plane_mul_t, r, v),
        }
    }

    /// R_i·J·R_iᵀ, as [`Chain::turn`].
    #[inline(always)]
    fn similar(&self, frames: &Frames, i: usize, j: &Matrix3<f64>) -> Matrix3<f64> {
        let r = &frames.rot[i];
        match self.plain[i] {
            None => r * j * r.transpose(),
            Some(axis) => by_axis!(axis, plane_similar, r, j),
        }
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
            if self.plain[i].is_none() {
                *r = by_axis!(j.axis, plane_mul_columns, r, &j.fixed);
            }
        }
        Frames { rot }
    }

    /// Recursive Newton–Euler: the joint torques that produce `qdd` at
    /// (θ, `qd`) under gravity `g` along −z0, without rotor inertia.
    #[inline]
    pub fn rnea_in(&self, frames: &Frames, qd: &DofVec, qdd: &DofVec, g: f64) -> DofVec {
        let n = self.n.min(MAX_DOF);
        let mut force = [Vector3::zeros(); MAX_DOF];
        let mut moment = [Vector3::zeros(); MAX_DOF];
        // Forward pass, each body in its own frame. Gravity enters as an
        // upward acceleration of the base.
        let mut w = V3::zeros();
        let mut wd = V3::zeros();
        let mut a = Vector3::new(0.0, 0.0, g);
        for i in 0..n {
            let (p, axis) = (self.joints[i].offset, self.joints[i].axis);
            let w_prev = w;
            // ω + u·q̇ and ω̇ + u·q̈ + (ω × u)·q̇, u a unit axis: only its
            // nonzero terms (the zero ones add nothing to the bits).
            let mut wu = w_prev;
            wu[axis.index()] += qd[i];
            let mut wdu = wd;
            wdu[axis.index()] += qdd[i];
            let (pl, ql) = axis.plane();
            wdu[pl] += w_prev[ql] * qd[i];
            wdu[ql] += -w_prev[pl] * qd[i];
            w = self.turn_back(frames, i, &wu);
            wd = self.turn_back(frames, i, &wdu);
            a = self.turn_back(frames, i, &a);
            if self.shifted[i] {
                a = a + wd.cross(&p) + w.cross(&w.cross(&p));
            }
            let b = &self.joints[i].body;
            if !self.massless[i] {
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
                (
                    self.turn(frames, i + 1, &f_next),
                    self.turn(frames, i + 1, &n_next),
                )
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            let p = self.joints[i].offset;
            let f = f_child + force[i];
            let mut m = n_child + moment[i];
            if !self.massless[i] {
                m += (p + self.joints[i].body.com).cross(&force[i]);
            }
            if self.shifted[i] {
                m += p.cross(&f_child);
            }
            tau[i] = m.dot(&self.axis_in_child[i]);
            f_next = f;
            n_next = m;
        }
        tau
    }

    /// Inertia matrix M(θ), rotors included, by the composite rigid-body
    /// algorithm. Entries beyond `n` are zero.
    #[inline]
    pub fn mass_matrix_in(&self, frames: &Frames) -> DofMat {
        let n = self.n.min(MAX_DOF);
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
            if self.massless[i] {
                inertia += b.inertia;
            } else {
                m += b.mass;
                h += self.first_moment[i];
                inertia += self.about_origin[i];
            }
            // Into the parent frame, about the joint's origin.
            inertia = self.similar(frames, i, &inertia);
            h = self.turn(frames, i, &h);
            if self.shifted[i] {
                let p = self.turn(frames, i, &self.joints[i].offset);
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
            // u × h and J·u for the unit axis u: a column and two entries.
            let axis = self.joints[j].axis.index();
            let (p, q) = self.joints[j].axis.plane();
            let mut f = V3::zeros();
            f[p] = -ch[j][q];
            f[q] = ch[j][p];
            let mut mo: V3 = ci[j].column(axis).into();
            out[(j, j)] = mo[axis] + self.joints[j].rotor;
            for i in (0..j).rev() {
                // From joint i+1's parent frame (body i's frame) into joint i's.
                f = self.turn(frames, i, &f);
                mo = self.turn(frames, i, &mo);
                if self.shifted[i] {
                    mo += pp[i].cross(&f);
                }
                out[(i, j)] = mo[self.joints[i].axis.index()];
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

/// Cholesky factor L (M = L Lᵀ) of the leading n×n block of a symmetric
/// positive-definite `m`, in place and allocation-free: L in the lower
/// triangle of `m`, its upper one left as it was. False if M is not
/// positive definite.
#[inline]
pub fn cholesky(m: &mut DofMat, n: usize) -> bool {
    let n = n.min(MAX_DOF);
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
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
    true
}

/// x = M⁻¹ b from the factor L of [`cholesky`].
#[inline]
pub fn cholesky_solve(l: &DofMat, b: &DofVec, n: usize) -> DofVec {
    let n = n.min(MAX_DOF);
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
    let n = n.min(MAX_DOF);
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
        let mut l = m;
        assert!(cholesky(&mut l, n));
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
        assert!(!cholesky(&mut m, n));
    }

    /// The sparse products of an axis rotation give the dense products'
    /// bits: the plant's trajectories do not depend on the short cut.
    #[test]
    fn axis_rotation_products_are_the_dense_ones_to_the_bit() {
        let mut x = 0.37_f64;
        let mut next = || {
            x = (x * 3.7 + 0.113).fract();
            4.0 * x - 2.0
        };
        let bits = |v: &[f64]| v.iter().map(|e| (e + 0.0).to_bits()).collect::<Vec<_>>();
        for _ in 0..200 {
            let (theta, v) = (next(), V3::new(next(), next(), next()));
            let j = Matrix3::from_fn(|_, _| next());
            let j = j + j.transpose();
            for axis in [Axis::X, Axis::Y, Axis::Z] {
                let r = axis.rot(theta);
                let same = |a: Matrix3<f64>, b: Matrix3<f64>| {
                    assert_eq!(bits(a.as_slice()), bits(b.as_slice()))
                };
                assert_eq!(
                    bits(by_axis!(axis, plane_mul, &r, &v).as_slice()),
                    bits((r * v).as_slice())
                );
                assert_eq!(
                    bits(by_axis!(axis, plane_mul_t, &r, &v).as_slice()),
                    bits((r.transpose() * v).as_slice())
                );
                same(by_axis!(axis, plane_similar, &r, &j), r * j * r.transpose());
                same(by_axis!(axis, plane_mul_columns, &r, &j), r * j);
            }
            // A DH joint's Rot(z, θ)·Rx(α), as frames() forms it.
            let dh = Joint::dh(next(), next(), next(), Link::NONE, 0.0);
            let chain = Chain::new(&[dh]);
            let mut theta_v = DofVec::zeros();
            theta_v[0] = theta;
            assert_eq!(
                bits(chain.frames(&theta_v).rot[0].as_slice()),
                bits((Axis::Z.rot(theta) * dh.fixed).as_slice())
            );
        }
    }
}
