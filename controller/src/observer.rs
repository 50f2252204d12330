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
            if change < 1e-15 || iterations >= max_iter {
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
        let closed = &ikc * &e;
        let spectral_radius = closed
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        if !dare_residual.is_finite() || dare_residual > 1e-9 {
            return Err(format!(
                "observer DARE did not converge (relative residual {dare_residual:.3e} after {iterations} iterations)"
            ));
        }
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
