//! Kinematics (Table I) and rigid-body dynamics (eq. 1) of the RRR robot.
//!
//! Dynamics come from the recursive Newton–Euler algorithm over fixed-size
//! nalgebra types: no allocation, so it may run on the hot path.

use nalgebra::{Matrix3, Matrix4, Vector3};

use crate::config::{FrictionConfig, RobotConfig};

/// A per-joint vector: q, q̇, q̈ or τ.
type V3 = Vector3<f64>;

/// Inertial parameters of one link, in the DH frame at its distal end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    pub mass: f64,
    /// Centre of mass in the link's own DH frame \[m\].
    pub com: V3,
    /// Inertia tensor about the COM, in the link frame's axes \[kg·m²\].
    pub inertia: Matrix3<f64>,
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
            let level = self.coulomb[i] + (self.static_[i] - self.coulomb[i]) * (-r * r).exp();
            tau[i] = level * sgn + self.viscous[i] * v;
        }
        tau
    }

    /// Largest slope dτf/dq̇ of any joint: at rest, fs/sgn_eps (+ fv).
    pub fn max_slope(&self) -> f64 {
        let mut m: f64 = 0.0;
        for i in 0..3 {
            let coulomb_slope = if self.sgn_eps > 0.0 {
                self.static_[i].abs() / self.sgn_eps
            } else {
                f64::INFINITY
            };
            m = m.max(coulomb_slope + self.viscous[i].abs());
        }
        m
    }
}

/// Joint frames of one configuration, shared by the RNEA passes of M and h.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frames {
    pub rot: [Matrix3<f64>; 3],
    pub offset: [V3; 3],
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
        Self {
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

    /// Rotation R_i from frame i to frame i−1, and the origin offset
    /// O_{i−1}→O_i expressed in frame i.
    #[inline]
    fn joint_frame(&self, i: usize, qi: f64) -> (Matrix3<f64>, V3) {
        let (s, c) = qi.sin_cos();
        let (sa, ca) = (self.sin_alpha[i], self.cos_alpha[i]);
        let r = Matrix3::new(c, -s * ca, s * sa, s, c * ca, -c * sa, 0.0, sa, ca);
        let offset = Vector3::new(self.a[i], self.d[i] * sa, self.d[i] * ca);
        (r, offset)
    }

    /// Homogeneous transform A_i of frame i in frame i−1 (standard DH).
    pub fn dh_transform(&self, i: usize, qi: f64) -> Matrix4<f64> {
        let (r, _) = self.joint_frame(i, qi);
        let (s, c) = qi.sin_cos();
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

    /// The three joint frames at q: rotation R_i and offset O_{i−1}→O_i.
    #[inline]
    pub fn frames(&self, q: &V3) -> Frames {
        let f0 = self.joint_frame(0, q[0]);
        let f1 = self.joint_frame(1, q[1]);
        let f2 = self.joint_frame(2, q[2]);
        Frames {
            rot: [f0.0, f1.0, f2.0],
            offset: [f0.1, f1.1, f2.1],
        }
    }

    /// Recursive Newton–Euler: the joint torques that produce `qdd` at
    /// (`q`, `qd`) under gravity `g` along −z0, without friction and without
    /// rotor inertia. Link quantities are expressed in their own frames.
    #[inline]
    pub fn rnea(&self, q: &V3, qd: &V3, qdd: &V3, g: f64) -> V3 {
        self.rnea_in(&self.frames(q), qd, qdd, g)
    }

    /// [`Robot::rnea`] on frames computed once (M(q) and h share them).
    #[inline]
    pub fn rnea_in(&self, frames: &Frames, qd: &V3, qdd: &V3, g: f64) -> V3 {
        let z = Vector3::z();
        let rot = &frames.rot;
        let offset = &frames.offset;
        let mut force = [Vector3::zeros(); 3];
        let mut moment = [Vector3::zeros(); 3];

        // Forward pass: velocities and accelerations. Gravity enters as an
        // upward acceleration of the base.
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut a = Vector3::new(0.0, 0.0, g);
        for i in 0..3 {
            let (r, p) = (rot[i], offset[i]);
            let rt = r.transpose();
            let w_prev = w;
            w = rt * (w_prev + z * qd[i]);
            wd = rt * (wd + z * qdd[i] + w_prev.cross(&z) * qd[i]);
            a = rt * a + wd.cross(&p) + w.cross(&w.cross(&p));
            let link = &self.links[i];
            let a_com = a + wd.cross(&link.com) + w.cross(&w.cross(&link.com));
            force[i] = a_com * link.mass;
            moment[i] = link.inertia * wd + w.cross(&(link.inertia * w));
        }
        // Backward pass: force f_i and moment n_i (about O_{i−1}) that link
        // i−1 exerts on link i, expressed in frame i.
        let mut tau = Vector3::zeros();
        let mut f_next = Vector3::zeros();
        let mut n_next = Vector3::zeros();
        for i in (0..3).rev() {
            let (f_child, n_child) = if i < 2 {
                (rot[i + 1] * f_next, rot[i + 1] * n_next)
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            let p = offset[i];
            let p_com = p + self.links[i].com;
            let f = f_child + force[i];
            let n = n_child + moment[i] + p_com.cross(&force[i]) + p.cross(&f_child);
            // Joint i turns about z_{i−1}, which is R_iᵀ z in frame i.
            let axis = rot[i].transpose() * z;
            tau[i] = n.dot(&axis);
            f_next = f;
            n_next = n;
        }
        tau
    }

    /// Inertia matrix M(q) of eq. (1), rotor inertias included: column j is
    /// the RNEA torque of a unit acceleration of joint j at rest without gravity.
    #[inline]
    pub fn mass_matrix(&self, q: &V3) -> Matrix3<f64> {
        self.mass_matrix_in(&self.frames(q))
    }

    /// [`Robot::mass_matrix`] on precomputed frames.
    #[inline]
    pub fn mass_matrix_in(&self, frames: &Frames) -> Matrix3<f64> {
        let zero = Vector3::zeros();
        let mut m = Matrix3::zeros();
        for j in 0..3 {
            let mut e = Vector3::zeros();
            e[j] = 1.0;
            m.set_column(j, &self.rnea_in(frames, &zero, &e, 0.0));
        }
        // The three columns come from separate passes: symmetrise round-off.
        m = (m + m.transpose()) * 0.5;
        for j in 0..3 {
            m[(j, j)] += self.rotor_inertia[j];
        }
        m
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
