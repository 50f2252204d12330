//! Kinematics (Table I) and rigid-body dynamics (eq. 1) of the RRR robot.
//!
//! Dynamics come from the recursive Newton–Euler algorithm over fixed-size
//! nalgebra types: no allocation, so it may run on the hot path.

use nalgebra::{Matrix3, Matrix4, Vector3};

pub use crate::chain::Link;
use crate::chain::{Chain, DofVec, Joint};
use crate::config::{FrictionConfig, RobotConfig};

/// A per-joint vector: q, q̇, q̈ or τ.
type V3 = Vector3<f64>;

/// q padded to the chain's length.
#[inline]
fn pad(v: &V3) -> DofVec {
    let mut p = DofVec::zeros();
    p.fixed_rows_mut::<3>(0).copy_from(v);
    p
}

/// Joint friction τf = [fc + (fs − fc)·exp(−(q̇/vs)²)]·sgn(q̇) + fv·q̇.
///
/// `sgn_eps > 0` replaces sgn(q̇) by tanh(q̇/sgn_eps): a continuous
/// approximation whose slope fs/sgn_eps at rest bounds the RK4 step the
/// plant may take. `sgn_eps = 0` is the exact (discontinuous) sign.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Friction {
    pub coulomb: V3,
    pub static_: V3,
    pub stribeck_velocity: f64,
    pub viscous: V3,
    pub sgn_eps: f64,
}

impl Friction {
    pub fn from_config(c: &FrictionConfig) -> Self {
        Self {
            coulomb: Vector3::from(c.coulomb),
            static_: Vector3::from(c.static_),
            stribeck_velocity: c.stribeck_velocity,
            viscous: Vector3::from(c.viscous),
            sgn_eps: c.sgn_eps,
        }
    }

    /// The same friction law, with every coefficient multiplied by `scale`.
    pub fn scaled(&self, scale: f64) -> Self {
        Self {
            coulomb: self.coulomb * scale,
            static_: self.static_ * scale,
            viscous: self.viscous * scale,
            ..*self
        }
    }

    /// Friction torque per joint at joint speeds `qd` \[Nm\] (part of h in eq. 1).
    #[inline]
    pub fn torque(&self, qd: &V3) -> V3 {
        let mut tau = Vector3::zeros();
        for i in 0..3 {
            let v = qd[i];
            let sgn = if self.sgn_eps > 0.0 {
                (v / self.sgn_eps).tanh()
            } else if v > 0.0 {
                1.0
            } else if v < 0.0 {
                -1.0
            } else {
                0.0
            };
            let r = v / self.stribeck_velocity;
            // exp(−r²) is exactly 0 beyond r² ≈ 745.13; libm's underflow path is slow.
            let stribeck = if r * r < 746.0 { (-r * r).exp() } else { 0.0 };
            let level = self.coulomb[i] + (self.static_[i] - self.coulomb[i]) * stribeck;
            tau[i] = level * sgn + self.viscous[i] * v;
        }
        tau
    }

    /// Bound of joint i's slope |dτf/dq̇| at every speed |q̇| ≥ `speed`: the
    /// smoothed Coulomb term's, max(fs, fc)·sech²(q̇/sgn_eps)/sgn_eps, falls with the
    /// speed; the Stribeck term's is at most (fs − fc)·√(2/e)/vs; plus fv.
    pub fn slope_bound(&self, i: usize, speed: f64) -> f64 {
        let coulomb = if self.sgn_eps > 0.0 {
            // cosh overflows to ∞ at high speed: a slope of exactly 0.
            let c = (speed / self.sgn_eps).cosh();
            self.static_[i].abs().max(self.coulomb[i].abs()) / (self.sgn_eps * c * c)
        } else {
            f64::INFINITY
        };
        let stribeck = if self.stribeck_velocity > 0.0 {
            (self.static_[i] - self.coulomb[i]).abs() * (2.0 / std::f64::consts::E).sqrt()
                / self.stribeck_velocity
        } else {
            0.0
        };
        coulomb + stribeck + self.viscous[i].abs()
    }

    /// Largest slope dτf/dq̇ of any joint: at rest.
    pub fn max_slope(&self) -> f64 {
        (0..3).map(|i| self.slope_bound(i, 0.0)).fold(0.0, f64::max)
    }
}

/// The RRR robot: standard Denavit–Hartenberg kinematics (Table I) and
/// rigid-body dynamics M(q)q̈ + h(q, q̇) = τ (eq. 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    pub alpha: [f64; 3],
    pub a: [f64; 3],
    pub d: [f64; 3],
    sin_alpha: [f64; 3],
    cos_alpha: [f64; 3],
    pub links: [Link; 3],
    /// Motor rotor inertias Jm, added to the diagonal of M \[kg·m²\].
    pub rotor_inertia: V3,
    /// Gravity acts along −z0 \[m/s²\].
    pub gravity: f64,
    pub friction: Friction,
    pub torque_limit: V3,
    /// The three DH joints as a chain: M and h come from its passes.
    chain: Chain,
}

impl Robot {
    pub fn from_config(c: &RobotConfig) -> Self {
        let links = core::array::from_fn(|i| {
            let l = &c.link[i];
            let [ixx, iyy, izz, ixy, ixz, iyz] = l.inertia;
            Link {
                mass: l.mass,
                com: Vector3::from(l.com),
                inertia: Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz),
            }
        });
        let joints: [Joint; 3] = core::array::from_fn(|i| {
            Joint::dh(
                c.dh_alpha[i],
                c.dh_a[i],
                c.dh_d[i],
                links[i],
                c.rotor_inertia[i],
            )
        });
        Self {
            chain: Chain::new(&joints),
            alpha: c.dh_alpha,
            a: c.dh_a,
            d: c.dh_d,
            sin_alpha: c.dh_alpha.map(f64::sin),
            cos_alpha: c.dh_alpha.map(f64::cos),
            links,
            rotor_inertia: Vector3::from(c.rotor_inertia),
            gravity: c.gravity,
            friction: Friction::from_config(&c.friction),
            torque_limit: Vector3::from(c.torque_limit),
        }
    }

    /// Homogeneous transform A_i of frame i in frame i−1 (standard DH).
    pub fn dh_transform(&self, i: usize, qi: f64) -> Matrix4<f64> {
        let (s, c) = qi.sin_cos();
        let (sa, ca) = (self.sin_alpha[i], self.cos_alpha[i]);
        let r = Matrix3::new(c, -s * ca, s * sa, s, c * ca, -c * sa, 0.0, sa, ca);
        let mut t = Matrix4::identity();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        t[(0, 3)] = self.a[i] * c;
        t[(1, 3)] = self.a[i] * s;
        t[(2, 3)] = self.d[i];
        t
    }

    /// Forward kinematics: the pose of frames 1, 2 and 3 in the base frame 0.
    pub fn forward_kinematics(&self, q: &V3) -> [Matrix4<f64>; 3] {
        let t1 = self.dh_transform(0, q[0]);
        let t2 = t1 * self.dh_transform(1, q[1]);
        let t3 = t2 * self.dh_transform(2, q[2]);
        [t1, t2, t3]
    }

    /// Tool point: the origin of frame 3 in the base frame \[m\].
    pub fn tool_point(&self, q: &V3) -> V3 {
        let t = self.forward_kinematics(q)[2];
        Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)])
    }

    /// The robot as a serial chain (the plant inserts passive joints into it).
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Recursive Newton–Euler: the joint torques that produce `qdd` at
    /// (`q`, `qd`) under gravity `g` along −z0, without friction and without
    /// rotor inertia.
    #[inline]
    pub fn rnea(&self, q: &V3, qd: &V3, qdd: &V3, g: f64) -> V3 {
        let t = self
            .chain
            .rnea_in(&self.chain.frames(&pad(q)), &pad(qd), &pad(qdd), g);
        Vector3::new(t[0], t[1], t[2])
    }

    /// Inertia matrix M(q) of eq. (1), rotor inertias included.
    #[inline]
    pub fn mass_matrix(&self, q: &V3) -> Matrix3<f64> {
        self.chain
            .mass_matrix_in(&self.chain.frames(&pad(q)))
            .fixed_view::<3, 3>(0, 0)
            .into()
    }

    /// Coriolis/centripetal plus gravity torque of eq. (1), without friction.
    #[inline]
    pub fn bias(&self, q: &V3, qd: &V3) -> V3 {
        self.rnea(q, qd, &Vector3::zeros(), self.gravity)
    }

    /// Gravity torque alone: bias at q̇ = 0.
    pub fn gravity_torque(&self, q: &V3) -> V3 {
        self.rnea(q, &Vector3::zeros(), &Vector3::zeros(), self.gravity)
    }

    /// h(q, q̇) of eq. (1): bias plus the friction at speeds `qd_friction`.
    #[inline]
    pub fn h(&self, q: &V3, qd: &V3, qd_friction: &V3) -> V3 {
        self.bias(q, qd) + self.friction.torque(qd_friction)
    }

    /// Inverse dynamics τ = M(q)q̈ + h(q, q̇) with the nominal friction.
    pub fn inverse_dynamics(&self, q: &V3, qd: &V3, qdd: &V3) -> V3 {
        self.mass_matrix(q) * qdd + self.h(q, qd, qd)
    }

    /// Potential energy Σ m_i g z_Ci \[J\].
    pub fn potential_energy(&self, q: &V3) -> f64 {
        let frames = self.forward_kinematics(q);
        let mut v = 0.0;
        for (t, link) in frames.iter().zip(&self.links) {
            let com = t * link.com.push(1.0);
            v += link.mass * self.gravity * com[2];
        }
        v
    }

    /// Kinetic energy ½ q̇ᵀ M(q) q̇, rotors included \[J\].
    pub fn kinetic_energy(&self, q: &V3, qd: &V3) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lcg::Lcg;
    use nalgebra::Vector3;

    /// `n` joint positions in [−a, a)³ from the seeded generator.
    fn random_q(seed: u64, n: usize, a: f64) -> impl Iterator<Item = Vector3<f64>> {
        let mut rng = Lcg(seed);
        (0..n).map(move |_| Vector3::from(rng.symmetric3(a)))
    }

    fn robot() -> Robot {
        Robot::from_config(&crate::Config::paper().robot)
    }

    #[test]
    fn forward_kinematics_follows_table_i() {
        let r = robot();
        let f = r.forward_kinematics(&Vector3::zeros());
        // Frame 1 sits d1 above the base; α1 = π/2 turns its y axis onto z0.
        assert!((f[0][(2, 3)] - 0.560).abs() < 1e-12);
        assert!((f[0][(2, 1)] - 1.0).abs() < 1e-12);
        // At q = 0 the arm stretches along x0: a2 + a3 out, d2 + d3 sideways.
        let p = r.tool_point(&Vector3::zeros());
        assert!(
            (p - Vector3::new(0.615, -0.259, 0.560)).norm() < 1e-12,
            "{p}"
        );
        // q2 = π/2 points link 2 straight up.
        let p = r.tool_point(&Vector3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0));
        assert!(
            (p - Vector3::new(0.0, -0.259, 0.560 + 0.615)).norm() < 1e-12,
            "{p}"
        );
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        let r = robot();
        for q in random_q(7, 1000, 7.0) {
            let m = r.mass_matrix(&q);
            assert!((m - m.transpose()).norm() < 1e-12);
            let eig = m.symmetric_eigenvalues();
            assert!(eig.min() > 0.0, "M({q}) has eigenvalues {eig}");
            // Rotor inertias sit on the diagonal: M_ii ≥ Jm_i.
            for i in 0..3 {
                assert!(m[(i, i)] >= r.rotor_inertia[i]);
            }
        }
    }

    #[test]
    fn inverse_dynamics_equals_m_qdd_plus_h() {
        let r = robot();
        let mut rng = Lcg(11);
        for _ in 0..100 {
            let v = |rng: &mut Lcg, a: f64| Vector3::from(rng.symmetric3(a));
            let (q, qd, qdd) = (v(&mut rng, 4.0), v(&mut rng, 3.0), v(&mut rng, 10.0));
            let direct = r.rnea(&q, &qd, &qdd, r.gravity) + r.rotor_inertia.component_mul(&qdd);
            let split = r.mass_matrix(&q) * qdd + r.bias(&q, &qd);
            assert!((direct - split).norm() < 1e-10, "{direct} vs {split}");
        }
    }

    #[test]
    fn gravity_bias_is_the_gradient_of_potential_energy() {
        let r = robot();
        for q in random_q(3, 50, 3.0) {
            let g = r.bias(&q, &Vector3::zeros());
            let h = 1e-6;
            for i in 0..3 {
                let mut qp = q;
                let mut qm = q;
                qp[i] += h;
                qm[i] -= h;
                let fd = (r.potential_energy(&qp) - r.potential_energy(&qm)) / (2.0 * h);
                assert!(
                    (g[i] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "joint {i}: bias {} vs dV/dq {fd}",
                    g[i]
                );
            }
        }
    }

    #[test]
    fn friction_follows_the_stribeck_law() {
        let r = robot();
        let f = &r.friction;
        // Far from rest: Coulomb + viscous.
        let t = f.torque(&Vector3::new(2.0, -2.0, 1.0));
        assert!((t[0] - (2.5 + 1.2 * 2.0)).abs() < 1e-9);
        assert!((t[1] + (1.8 + 0.5 * 2.0)).abs() < 1e-9);
        // Just above rest: close to the static level fs.
        let t = f.torque(&Vector3::new(0.05 * 0.2, 0.0, 0.0));
        assert!(t[0] > 0.95 * 3.25 * (0.01f64 / 0.005).tanh() && t[1] == 0.0);
    }
}
