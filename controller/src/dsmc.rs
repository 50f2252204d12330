//! Discrete-time sliding mode control, eq. (15)–(19), and its equivalent
//! PD gains inside S^rs, eq. (21b).

/// DSMC of one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dsmc {
    pub lambda_p: f64,
    pub lambda_d: f64,
    pub sigma: f64,
    pub rho: f64,
    pub ts: f64,
}

/// Output of one DSMC evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DsmcOutput {
    pub u_star: f64,
    pub s: f64,
    pub inside: bool,
}

impl Dsmc {
    /// β = λp/λd, the slope of the switching line (eq. 21b).
    pub fn beta(&self) -> f64 {
        self.lambda_p / self.lambda_d
    }

    /// λᵀb^δ(Ts) = 0.5Ts·λp + λd (section II.D).
    #[inline]
    pub fn lambda_b(&self) -> f64 {
        0.5 * self.ts * self.lambda_p + self.lambda_d
    }

    /// Half-width of S^rs: σTs/(1 − ρTs), eq. (19a).
    #[inline]
    pub fn s_bound(&self) -> f64 {
        self.sigma * self.ts / (1.0 - self.rho * self.ts)
    }

    /// s = λp·ē + λd·ē̇, eq. (15).
    #[inline]
    pub fn s(&self, e: f64, ed: f64) -> f64 {
        self.lambda_p * e + self.lambda_d * ed
    }

    /// Reaching law φ(s), eq. (18).
    #[inline]
    pub fn phi(&self, s: f64) -> f64 {
        if s.abs() < self.s_bound() {
            s / self.ts
        } else {
            self.rho * s + self.sigma * s.signum()
        }
    }

    /// u* = −(λᵀA^δ x̄ + φ(s))/(λᵀb^δ) = −(λp·ē̇ + φ(s))/(0.5Ts·λp + λd),
    /// eq. (17). λᵀA^δ x̄ = λp·ē̇ by (14b); the printed second line of (17)
    /// reads λp·ē, a typo: only ē̇ reproduces the PD gains of (21b).
    #[inline]
    pub fn step(&self, e: f64, ed: f64) -> DsmcOutput {
        let s = self.s(e, ed);
        let inside = s.abs() < self.s_bound();
        let u_star = -(self.lambda_p * ed + self.phi(s)) / self.lambda_b();
        DsmcOutput { u_star, s, inside }
    }
}

/// Equivalent PD gains inside S^rs, eq. (21b): (κp, κd) from β and Ts.
pub fn equivalent_pd(beta: f64, ts: f64) -> (f64, f64) {
    let den = ts * (0.5 * ts * beta + 1.0);
    (beta / den, (ts * beta + 1.0) / den)
}

/// The β where κd = 2√κp (relative damping one): Ts²β² + 2Tsβ − 1 = 0,
/// so β = (√2 − 1)/Ts (≈ 414 at Ts = 1 ms, section II.D).
pub fn critical_damping_beta(ts: f64) -> f64 {
    (2f64.sqrt() - 1.0) / ts
}

/// PD baseline of eq. (24): u* = −κp·ē − κd·ē̇.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pd {
    pub kappa_p: f64,
    pub kappa_d: f64,
}

impl Pd {
    #[inline]
    pub fn step(&self, e: f64, ed: f64) -> f64 {
        -self.kappa_p * e - self.kappa_d * ed
    }
}
