//! The design of `dsmc-flex` (the paper's future work, its conclusions): a
//! joint model with the dominant flexible mode, its Kalman observer with the
//! delay line and a disturbance state (the analogue of eq. 12–13), and a
//! sliding surface whose sliding dynamics have placed poles. Runs once at
//! start-up; it allocates.
//!
//! Model, per joint (the two-mass model `rrr-lab loop` fits to the
//! identified FRF): x = [q, q̇, θb, θ̇b], with the motor's acceleration
//! command acting between the link and the compliant base,
//! q̈ = g(1 + r)(u + v) + ω²θb + 2ζωθ̇b, θ̈b = −ω²θb − 2ζωθ̇b − g r (u + v),
//! so u → q = g((1 + r)s² + 2ζωs + ω²)/(s²(s² + 2ζωs + ω²)); v is the
//! matched disturbance of eq. (3), a random walk driven by ζ (eq. 11).

use nalgebra::{DMatrix, DVector};
use rrr_common::config::MAX_DELAY;
use serde::{Deserialize, Serialize};

/// States of the joint model [q, q̇, θb, θ̇b].
pub const MODEL: usize = 4;
/// Largest observer state: the delay line, the model and v.
pub const MAX_STATES: usize = MAX_DELAY + MODEL + 1;

/// The flexible mode of one joint as fitted to its identified FRF.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    /// g: the rigid-body gain of u* → q (1 when computed torque is exact).
    pub gain: f64,
    /// r = M/J_b: the zero (anti-resonance) sits at ω/√(1 + r).
    pub ratio: f64,
    /// ω/2π: the resonance of u* → q \[Hz\].
    pub pole_hz: f64,
    /// ζ of the mode.
    pub zeta: f64,
}

impl Mode {
    pub fn omega(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.pole_hz
    }

    /// The continuous model ẋ = A x + B(u + v).
    pub fn continuous(&self) -> (DMatrix<f64>, DVector<f64>) {
        let w = self.omega();
        let mut a = DMatrix::zeros(MODEL, MODEL);
        a[(0, 1)] = 1.0;
        a[(1, 2)] = w * w;
        a[(1, 3)] = 2.0 * self.zeta * w;
        a[(2, 3)] = 1.0;
        a[(3, 2)] = -w * w;
        a[(3, 3)] = -2.0 * self.zeta * w;
        let b = DVector::from_column_slice(&[
            0.0,
            self.gain * (1.0 + self.ratio),
            0.0,
            -self.gain * self.ratio,
        ]);
        (a, b)
    }

    /// Zero-order-hold sampling: x(k+1) = Φx(k) + Γ(u + v), and γ, the
    /// response of [x; v] over Ts to a unit jerk of v (ζ of eq. 11), like
    /// γ of eq. (12b).
    pub fn sampled(&self, ts: f64) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
        let (a, b) = self.continuous();
        // [x; v; w]' = [[A, B, 0]; [0, 0, 1]; [0, 0, 0]] [x; v; w].
        let mut big = DMatrix::zeros(MODEL + 2, MODEL + 2);
        big.view_mut((0, 0), (MODEL, MODEL)).copy_from(&a);
        big.view_mut((0, MODEL), (MODEL, 1)).copy_from(&b);
        big[(MODEL, MODEL + 1)] = 1.0;
        let ex = (big * ts).exp();
        let phi = ex.view((0, 0), (MODEL, MODEL)).into_owned();
        let gamma = ex.view((0, MODEL), (MODEL, 1)).column(0).into_owned();
        let jerk = ex
            .view((0, MODEL + 1), (MODEL + 1, 1))
            .column(0)
            .into_owned();
        (phi, gamma, jerk)
    }
}

/// The observer's model for delay p: the state [e(k−p) … e(k−1), x(k), v(k)]
/// (n = p + 5), its transition F, input f, noise input γ and c = e₀ (the
/// structure of eq. 12b with the two-mass x in place of [e, ė]).
pub fn observer_model(
    mode: &Mode,
    p: usize,
    ts: f64,
) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let n = p + MODEL + 1;
    let (phi, gamma, jerk) = mode.sampled(ts);
    let mut f = DMatrix::zeros(n, n);
    for j in 0..p {
        f[(j, j + 1)] = 1.0;
    }
    f.view_mut((p, p), (MODEL, MODEL)).copy_from(&phi);
    f.view_mut((p, p + MODEL), (MODEL, 1)).copy_from(&gamma);
    f[(p + MODEL, p + MODEL)] = 1.0;
    let mut b = DVector::zeros(n);
    b.rows_mut(p, MODEL).copy_from(&gamma);
    let mut g = DVector::zeros(n);
    g.rows_mut(p, MODEL + 1).copy_from(&jerk);
    (f, b, g)
}

/// The filter DARE P = F(P − Pcᵀ(cPcᵀ + η)⁻¹cP)Fᵀ + Q with c = e₀, solved
/// by the structure-preserving doubling algorithm (Chu, Fan & Lin, 2005),
/// which converges quadratically where the fixed-point iteration of the
/// rigid observer would crawl. Returns P and ‖P − Ric(P)‖/‖P‖.
pub fn filter_dare(
    f: &DMatrix<f64>,
    q: &DMatrix<f64>,
    eta: f64,
) -> Result<(DMatrix<f64>, f64), String> {
    let n = f.nrows();
    let ric = |pm: &DMatrix<f64>| -> DMatrix<f64> {
        let pc = pm.column(0).into_owned();
        let upd = pm - &pc * pc.transpose() / (pm[(0, 0)] + eta);
        let next = f * upd * f.transpose() + q;
        (&next + next.transpose()) * 0.5
    };
    // The control DARE of (Fᵀ, cᵀ): A₀ = Fᵀ, G₀ = cᵀη⁻¹c, H₀ = Q.
    let mut a = f.transpose();
    let mut g = DMatrix::zeros(n, n);
    g[(0, 0)] = 1.0 / eta;
    let mut h = q.clone();
    let id = DMatrix::<f64>::identity(n, n);
    for _ in 0..200 {
        let w = (&id + &g * &h)
            .try_inverse()
            .ok_or("the doubling iteration met a singular I + GH")?;
        let a_next = &a * &w * &a;
        let g_next = &g + &a * &w * &g * a.transpose();
        let h_next = &h + a.transpose() * &h * &w * &a;
        let change = (&h_next - &h).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        a = a_next;
        g = (&g_next + g_next.transpose()) * 0.5;
        h = (&h_next + h_next.transpose()) * 0.5;
        if change < 1e-14 || !change.is_finite() {
            break;
        }
    }
    // A few fixed-point steps polish the doubling's rounding.
    for _ in 0..50 {
        h = ric(&h);
    }
    let residual = (ric(&h) - &h).norm() / h.norm();
    if !residual.is_finite() || residual > 1e-9 {
        return Err(format!(
            "the observer's DARE did not converge (relative residual {residual:.3e})"
        ));
    }
    Ok((h, residual))
}

/// Eigenvalues of a real square matrix, bounded (nalgebra's unbounded
/// iteration may not return, see observer.rs).
pub fn eigenvalues(m: &DMatrix<f64>) -> Result<Vec<nalgebra::Complex<f64>>, String> {
    Ok(
        nalgebra::linalg::Schur::try_new(m.clone(), f64::EPSILON, 10_000)
            .ok_or("the eigenvalues did not converge")?
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect(),
    )
}

/// The sliding poles (z-plane) for the rigid pole β \[rad/s\] and the mode
/// ω damped to `mode_zeta`: z = e^{sTs} of s = −β and
/// s = ω(−ζ_d ± j√(1 − ζ_d²)).
pub fn sliding_poles(
    beta: f64,
    mode: &Mode,
    mode_zeta: f64,
    ts: f64,
) -> [nalgebra::Complex<f64>; 3] {
    let w = mode.omega();
    let s = nalgebra::Complex::new(-mode_zeta * w, w * (1.0 - mode_zeta * mode_zeta).sqrt());
    let z = (s * ts).exp();
    [nalgebra::Complex::new((-beta * ts).exp(), 0.0), z, z.conj()]
}

/// The sliding surface s = λᵀx of the sampled model whose sliding dynamics
/// (s ≡ 0) have the three `poles`: Ackermann's formula for the sliding
/// surface (Ackermann & Utkin, IEEE TAC 43(2), 1998),
/// λᵀ = e₄ᵀ 𝒞⁻¹ α(Φ), α the sliding polynomial, 𝒞 = [Γ ΦΓ Φ²Γ Φ³Γ], so that
/// λᵀΓ = 1 and the equivalent control u = −λᵀΦx/λᵀΓ (s(k+1) = 0) places
/// the closed loop's poles at `poles` ∪ {0} (Edwards & Spurgeon, Sliding
/// Mode Control, 1998, ch. 3's pole placement for the discrete surface).
pub fn sliding_surface(
    phi: &DMatrix<f64>,
    gamma: &DVector<f64>,
    poles: &[nalgebra::Complex<f64>; 3],
) -> Result<[f64; MODEL], String> {
    let n = MODEL;
    let mut ctrb = DMatrix::zeros(n, n);
    let mut col = gamma.clone();
    for j in 0..n {
        ctrb.set_column(j, &col);
        col = phi * col;
    }
    // Column scaling keeps 𝒞 well conditioned at Ts ≪ 1/ω.
    let scale: Vec<f64> = (0..n).map(|j| ctrb.column(j).norm()).collect();
    let id = DMatrix::<f64>::identity(n, n);
    let mut alpha = id.clone();
    for p in poles {
        // Real factors: the complex pair multiplies to a real quadratic.
        if p.im.abs() < 1e-15 {
            alpha *= phi - &id * p.re;
        } else if p.im > 0.0 {
            alpha *= phi * phi - phi * (2.0 * p.re) + &id * p.norm_sqr();
        }
    }
    let mut scaled = ctrb.clone();
    for j in 0..n {
        scaled.column_mut(j).scale_mut(1.0 / scale[j]);
    }
    let inv = scaled
        .try_inverse()
        .ok_or("the mode is not controllable (controllability matrix singular)")?;
    // 𝒞⁻¹ = diag(1/scale)·scaled⁻¹: its last row is scaled⁻¹'s over scale₄.
    let row = inv.row(n - 1) / scale[n - 1];
    let lambda = row * alpha;
    let out: [f64; MODEL] = core::array::from_fn(|j| lambda[j]);
    if out.iter().all(|x| x.is_finite()) {
        Ok(out)
    } else {
        Err("the sliding surface is not finite".into())
    }
}

/// One joint's constant design.
#[derive(Clone, Debug, PartialEq)]
pub struct JointDesign {
    pub p: usize,
    pub ts: f64,
    /// Φ and Γ of the sampled model.
    pub phi: [[f64; MODEL]; MODEL],
    pub gamma: [f64; MODEL],
    /// The Kalman gain (eq. 13's k for this model), ordered like the state.
    pub gain: [f64; MAX_STATES],
    /// λ of s = λᵀx, scaled so that λᵀΓ/Ts = 1 + βTs/2, the DSMC's λᵀb^δ
    /// at λd = 1: s and S^rs then mean what they mean for `dsmc`.
    pub lambda: [f64; MODEL],
    /// The placed sliding poles (z-plane).
    pub poles: [nalgebra::Complex<f64>; 3],
    /// max |eig(F(I − k c))| and the DARE's relative residual.
    pub spectral_radius: f64,
    pub dare_residual: f64,
}

impl JointDesign {
    pub fn new(
        mode: &Mode,
        beta: f64,
        mode_zeta: f64,
        p: usize,
        ts: f64,
        zeta_var: f64,
        eta_var: f64,
    ) -> Result<Self, String> {
        if p > MAX_DELAY {
            return Err(format!("observer.p must be <= {MAX_DELAY}"));
        }
        let (f, _b, g) = observer_model(mode, p, ts);
        let n = f.nrows();
        let q = &g * g.transpose() * zeta_var;
        let (pm, dare_residual) = filter_dare(&f, &q, eta_var)?;
        let denom = pm[(0, 0)] + eta_var;
        let mut gain = [0.0; MAX_STATES];
        let mut ikc = DMatrix::identity(n, n);
        for j in 0..n {
            gain[j] = pm[(j, 0)] / denom;
            ikc[(j, 0)] -= gain[j];
        }
        let spectral_radius = eigenvalues(&(&f * ikc))?
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        let (phi, gamma, _) = mode.sampled(ts);
        let poles = sliding_poles(beta, mode, mode_zeta, ts);
        let unit = sliding_surface(&phi, &gamma, &poles)?;
        let lb = unit
            .iter()
            .zip(gamma.iter())
            .map(|(l, g)| l * g)
            .sum::<f64>()
            / ts;
        let k = (1.0 + 0.5 * ts * beta) / lb;
        Ok(Self {
            p,
            ts,
            phi: core::array::from_fn(|i| core::array::from_fn(|j| phi[(i, j)])),
            gamma: core::array::from_fn(|i| gamma[i]),
            gain,
            lambda: unit.map(|l| l * k),
            poles,
            spectral_radius,
            dare_residual,
        })
    }

    pub fn states(&self) -> usize {
        self.p + MODEL + 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TS: f64 = 1e-3;

    pub fn mode() -> Mode {
        Mode {
            gain: 1.0,
            ratio: 0.6,
            pole_hz: 25.0,
            zeta: 0.03,
        }
    }

    #[test]
    fn the_sampled_model_matches_the_transfer_function_at_low_frequency() {
        // Below the mode, u → q is the rigid g/s²: one step from rest with
        // u = 1 moves q by about g Ts²/2.
        let (phi, gamma, _) = mode().sampled(TS);
        assert!(
            (gamma[0] - 0.5 * TS * TS * (1.0 + 0.6)).abs() < 1e-8,
            "{}",
            gamma[0]
        );
        assert!((phi[(0, 0)] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_dare_converges_and_the_observer_is_stable() {
        let d = JointDesign::new(&mode(), 5.0, 0.4, 2, TS, 1e4, 1.2e-11).unwrap();
        assert!(d.dare_residual < 1e-9, "{}", d.dare_residual);
        assert!(d.spectral_radius < 1.0, "{}", d.spectral_radius);
    }

    #[test]
    fn the_surface_places_the_sliding_poles() {
        let m = mode();
        let (phi, gamma, _) = m.sampled(TS);
        let poles = sliding_poles(5.0, &m, 0.4, TS);
        let l = sliding_surface(&phi, &gamma, &poles).unwrap();
        let l = DVector::from_column_slice(&l);
        let lg = l.dot(&gamma);
        assert!((lg - 1.0).abs() < 1e-6, "{lg}");
        let k = (l.transpose() * &phi) / lg;
        let closed = &phi - &gamma * k;
        let eig = eigenvalues(&closed).unwrap();
        let mut want = poles.to_vec();
        want.push(nalgebra::Complex::new(0.0, 0.0));
        for w in want {
            let d = eig
                .iter()
                .map(|z| (z - w).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d < 1e-6, "{w} not in {eig:?}");
        }
    }
}
