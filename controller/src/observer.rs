//! The per-joint Kalman observer of eq. (12)–(13): it reconstructs
//! [e(k−p) … e(k), ė(k), v(k)] from positions that arrive p samples late.

use nalgebra::DMatrix;
use rrr_common::config::MAX_DELAY;

/// Largest state dimension p + 3.
pub const MAX_STATES: usize = MAX_DELAY + 3;

/// The observer's constant design: gain k of eq. (13) from the steady-state
/// discrete algebraic Riccati equation.
#[derive(Clone, Debug, PartialEq)]
pub struct ObserverDesign {
    pub p: usize,
    pub ts: f64,
    pub zeta_var: f64,
    pub eta_var: f64,
    /// k of eq. (13), ordered like the state; only the first p + 3 are used.
    pub gain: [f64; MAX_STATES],
    /// ‖P − Ric(P)‖ / ‖P‖ at the solution.
    pub dare_residual: f64,
    /// max |eig((I − k cᵀ)E)|: < 1 for a stable observer.
    pub spectral_radius: f64,
    pub iterations: usize,
}

/// E, f, γ and c of eq. (12b) for delay p and sampling period ts.
pub fn model_matrices(p: usize, ts: f64) -> (DMatrix<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = p + 3;
    let mut e = DMatrix::zeros(n, n);
    for j in 0..p {
        e[(j, j + 1)] = 1.0;
    }
    e[(p, p)] = 1.0;
    e[(p, p + 1)] = ts;
    e[(p, p + 2)] = 0.5 * ts * ts;
    e[(p + 1, p + 1)] = 1.0;
    e[(p + 1, p + 2)] = ts;
    e[(p + 2, p + 2)] = 1.0;
    let mut f = vec![0.0; n];
    f[p] = 0.5 * ts * ts;
    f[p + 1] = ts;
    let mut gamma = vec![0.0; n];
    gamma[p] = ts * ts * ts / 6.0;
    gamma[p + 1] = 0.5 * ts * ts;
    gamma[p + 2] = ts;
    let mut c = vec![0.0; n];
    c[0] = 1.0;
    (e, f, gamma, c)
}

impl ObserverDesign {
    /// Solve P = E(P − Pc(cᵀPc + η)⁻¹cᵀP)Eᵀ + ζ·γγᵀ by fixed-point iteration
    /// to convergence, then k = Pc/(cᵀPc + η).
    ///
    /// Runs once at start-up; it allocates.
    pub fn new(p: usize, ts: f64, zeta_var: f64, eta_var: f64) -> Result<Self, String> {
        if p > MAX_DELAY {
            return Err(format!("observer.p must be <= {MAX_DELAY}"));
        }
        let n = p + 3;
        let (e, _f, gamma, _c) = model_matrices(p, ts);
        let g = DMatrix::from_column_slice(n, 1, &gamma);
        let q = &g * g.transpose() * zeta_var;
        let ric = |pm: &DMatrix<f64>| -> DMatrix<f64> {
            let pc = pm.column(0).into_owned();
            let denom = pm[(0, 0)] + eta_var;
            let upd = pm - &pc * pc.transpose() / denom;
            let mut next = &e * upd * e.transpose() + &q;
            next = (&next + next.transpose()) * 0.5;
            next
        };
        let mut pm = q.clone();
        let mut iterations = 0;
        let max_iter = 2_000_000;
        loop {
            let next = ric(&pm);
            let change = (&next - &pm).norm() / next.norm().max(f64::MIN_POSITIVE);
            pm = next;
            iterations += 1;
            // A NaN change never shrinks: the iteration overflowed.
            if change < 1e-15 || change.is_nan() || iterations >= max_iter {
                break;
            }
        }
        let dare_residual = (ric(&pm) - &pm).norm() / pm.norm();
        let denom = pm[(0, 0)] + eta_var;
        let mut gain = [0.0; MAX_STATES];
        for j in 0..n {
            gain[j] = pm[(j, 0)] / denom;
        }
        // Error dynamics of the a-priori estimate: E(I − k cᵀ); same spectrum as (I − k cᵀ)E.
        let mut ikc = DMatrix::identity(n, n);
        for j in 0..n {
            ikc[(j, 0)] -= gain[j];
        }
        if !dare_residual.is_finite() || dare_residual > 1e-9 {
            return Err(format!(
                "observer DARE did not converge (relative residual {dare_residual:.3e} after {iterations} iterations)"
            ));
        }
        // Bounded: nalgebra's `complex_eigenvalues` iterates without limit,
        // and never returns on a matrix it cannot reduce.
        let closed = &ikc * &e;
        let spectral_radius = nalgebra::linalg::Schur::try_new(closed, f64::EPSILON, 10_000)
            .ok_or("observer error dynamics: the eigenvalues did not converge")?
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        Ok(Self {
            p,
            ts,
            zeta_var,
            eta_var,
            gain,
            dare_residual,
            spectral_radius,
            iterations,
        })
    }

    pub fn states(&self) -> usize {
        self.p + 3
    }
}

/// Observer state of one joint. `x_hat` is x̂(k) (a priori), `x_bar` is
/// x̄(k) (updated), eq. (13).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointObserver {
    p: usize,
    ts: f64,
    gain: [f64; MAX_STATES],
    x_hat: [f64; MAX_STATES],
    x_bar: [f64; MAX_STATES],
}

impl JointObserver {
    pub fn new(design: &ObserverDesign) -> Self {
        Self {
            p: design.p,
            ts: design.ts,
            gain: design.gain,
            x_hat: [0.0; MAX_STATES],
            x_bar: [0.0; MAX_STATES],
        }
    }

    /// Measurement update of eq. (13): x̄ = x̂ + k(z − cᵀx̂), with
    /// z = y(k) − q_r(k−p) the measured delayed error.
    #[inline]
    pub fn update(&mut self, z: f64) {
        let innovation = z - self.x_hat[0];
        for j in 0..self.p + 3 {
            self.x_bar[j] = self.x_hat[j] + self.gain[j] * innovation;
        }
    }

    /// No sample this step: x̄ = x̂ (prediction only).
    #[inline]
    pub fn skip_update(&mut self) {
        self.x_bar = self.x_hat;
    }

    /// Time update of eq. (13): x̂(k+1) = E x̄(k) + f u*(k).
    #[inline]
    pub fn predict(&mut self, u_star: f64) {
        let (p, ts) = (self.p, self.ts);
        for j in 0..p {
            self.x_hat[j] = self.x_bar[j + 1];
        }
        let (e, ed, v) = (self.x_bar[p], self.x_bar[p + 1], self.x_bar[p + 2]);
        let h2 = 0.5 * ts * ts;
        self.x_hat[p] = e + ts * ed + h2 * v + h2 * u_star;
        self.x_hat[p + 1] = ed + ts * v + ts * u_star;
        self.x_hat[p + 2] = v;
    }

    /// ē(k)
    #[inline]
    pub fn e_bar(&self) -> f64 {
        self.x_bar[self.p]
    }

    /// ē̇(k)
    #[inline]
    pub fn ed_bar(&self) -> f64 {
        self.x_bar[self.p + 1]
    }

    /// v̄(k): the reconstructed disturbance of eq. (3).
    #[inline]
    pub fn v_bar(&self) -> f64 {
        self.x_bar[self.p + 2]
    }

    /// ē(k−p): the updated estimate of the error the sample measured.
    #[inline]
    pub fn e_bar_delayed(&self) -> f64 {
        self.x_bar[0]
    }
}

#[cfg(test)]
mod tests {

    use super::*;

    const TS: f64 = 1e-3;
    const DELTA: f64 = 2.0 * std::f64::consts::PI / 524288.0;

    #[test]
    fn dare_converges_with_small_residual_and_stable_error_dynamics() {
        for p in 0..=6 {
            for zeta_var in [1e2, 3e3, 1e4, 1e6] {
                let d = ObserverDesign::new(p, TS, zeta_var, DELTA * DELTA / 12.0).unwrap();
                assert!(
                    d.dare_residual < 1e-9,
                    "p {p} zeta {zeta_var}: residual {:e}",
                    d.dare_residual
                );
                assert!(
                    d.spectral_radius < 1.0,
                    "p {p} zeta {zeta_var}: rho {}",
                    d.spectral_radius
                );
                assert!(d.gain[..d.states()].iter().all(|g| g.is_finite()));
                assert!(d.gain[d.states()..].iter().all(|g| *g == 0.0));
            }
        }
    }

    #[test]
    fn model_matrices_follow_eq_12b() {
        let (e, f, gamma, c) = model_matrices(2, TS);
        assert_eq!(e.nrows(), 5);
        assert_eq!((e[(0, 1)], e[(1, 2)], e[(0, 0)]), (1.0, 1.0, 0.0));
        assert_eq!((e[(2, 3)], e[(2, 4)], e[(3, 4)]), (TS, 0.5 * TS * TS, TS));
        assert_eq!(f, vec![0.0, 0.0, 0.5 * TS * TS, TS, 0.0]);
        assert_eq!(gamma, vec![0.0, 0.0, TS * TS * TS / 6.0, 0.5 * TS * TS, TS]);
        assert_eq!(c, vec![1.0, 0.0, 0.0, 0.0, 0.0]);
    }

    /// A double integrator with a slowly varying disturbance v, measured p
    /// samples late and quantized: the observer finds e(k), ė(k) and v(k).
    #[test]
    fn reconstructs_error_speed_and_disturbance_through_the_delay() {
        let p = 2;
        let d = ObserverDesign::new(p, TS, 3e3, DELTA * DELTA / 12.0).unwrap();
        let mut obs = JointObserver::new(&d);
        let (mut e, mut ed) = (1e-3, 0.0);
        let mut history = vec![e; p + 1];
        let mut worst = [0.0f64; 3];
        for k in 0..3000 {
            let v = 2.0 * (k as f64 * TS * 3.0).sin();
            let y = (history[0] / DELTA).round() * DELTA;
            obs.update(y);
            let u = -400.0 * obs.e_bar() - 40.0 * obs.ed_bar();
            obs.predict(u);
            if k > 1000 {
                // Compare x̄(k) with the truth at k, before stepping.
                worst[0] = worst[0].max((obs.e_bar() - e).abs());
                worst[1] = worst[1].max((obs.ed_bar() - ed).abs());
                worst[2] = worst[2].max((obs.v_bar() - v).abs());
            }
            let acc = u + v;
            e += TS * ed + 0.5 * TS * TS * acc;
            ed += TS * acc;
            history.remove(0);
            history.push(e);
        }
        assert!(worst[0] < 2e-5, "e error {:e}", worst[0]);
        assert!(worst[1] < 5e-3, "ė error {:e}", worst[1]);
        assert!(worst[2] < 0.5, "v error {:e}", worst[2]);
    }

    #[test]
    fn prediction_only_steps_follow_the_model() {
        let d = ObserverDesign::new(2, TS, 3e3, DELTA * DELTA / 12.0).unwrap();
        let mut obs = JointObserver::new(&d);
        obs.update(1e-4);
        let (e0, ed0, v0) = (obs.e_bar(), obs.ed_bar(), obs.v_bar());
        obs.predict(3.0);
        obs.skip_update();
        let expect_e = e0 + TS * ed0 + 0.5 * TS * TS * (v0 + 3.0);
        assert!((obs.e_bar() - expect_e).abs() < 1e-15);
        assert!((obs.ed_bar() - (ed0 + TS * (v0 + 3.0))).abs() < 1e-15);
        assert_eq!(obs.v_bar(), v0);
    }
}
