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

#[cfg(test)]
mod tests {

    use super::*;
    use crate::gains::beta_sweep;
    use rrr_common::lcg::Lcg;

    const TS: f64 = 1e-3;

    fn paper_dsmc() -> Dsmc {
        Dsmc {
            lambda_p: 5.0,
            lambda_d: 1.0,
            sigma: 10.0,
            rho: 0.0,
            ts: TS,
        }
    }

    /// The discrete double integrator of eq. (9): x(k+1) = E x(k) + f (u + v).
    fn plant_step(e: f64, ed: f64, u: f64, v: f64) -> (f64, f64) {
        (e + TS * ed + 0.5 * TS * TS * (u + v), ed + TS * (u + v))
    }

    #[test]
    fn fig1_gains_at_beta_5() {
        let (kp, kd) = equivalent_pd(5.0, TS);
        assert!((kp - 4987.531172069825).abs() < 1e-9, "{kp}");
        assert!((kd - 1002.4937655860349).abs() < 1e-9, "{kd}");
        assert_eq!(format!("{kp:.2}"), "4987.53");
        assert_eq!(format!("{kd:.2}"), "1002.49");
    }

    #[test]
    fn critical_damping_crossing_is_at_beta_414() {
        let b = critical_damping_beta(TS);
        assert!((b - 414.21356).abs() < 1e-4, "{b}");
        let (kp, kd) = equivalent_pd(b, TS);
        assert!((kd - 2.0 * kp.sqrt()).abs() < 1e-9);
        // Below the crossing damping is above one, above it below one.
        let (kp, kd) = equivalent_pd(400.0, TS);
        assert!(kd > 2.0 * kp.sqrt());
        let (kp, kd) = equivalent_pd(430.0, TS);
        assert!(kd < 2.0 * kp.sqrt());
        // κp < κd for β < 1 (the middle panel of Fig. 1).
        let (kp, kd) = equivalent_pd(0.9, TS);
        assert!(kp < kd);
        let (rows, crossing) = beta_sweep(TS);
        assert!((crossing - b).abs() < 1e-12);
        assert!(rows.iter().any(|r| (r.beta - b).abs() < 1e-9));
        assert!(rows.first().unwrap().beta <= 0.1 && rows.last().unwrap().beta >= 1e4 * 0.999);
    }

    #[test]
    fn inside_srs_eq17_equals_the_pd_law_21() {
        let d = paper_dsmc();
        let (kp, kd) = equivalent_pd(d.beta(), TS);
        let mut rng = Lcg(5);
        let mut checked = 0;
        while checked < 1000 {
            let e = rng.uniform(-1e-3, 1e-3);
            let ed = rng.uniform(-1e-2, 1e-2);
            let out = d.step(e, ed);
            if !out.inside {
                continue;
            }
            let pd = -kp * e - kd * ed;
            assert!(
                (out.u_star - pd).abs() < 1e-9 * (1.0 + pd.abs()),
                "{} vs {pd}",
                out.u_star
            );
            checked += 1;
        }
    }

    #[test]
    fn dead_beat_s_is_zero_one_step_after_entering_srs() {
        let d = paper_dsmc();
        let mut rng = Lcg(9);
        for _ in 0..200 {
            // Exact states, v ≡ 0, starting inside S^rs.
            let e = rng.uniform(-1e-3, 1e-3);
            let ed = rng.uniform(-1.0, 1.0) * d.s_bound() * 0.99 - d.lambda_p * e;
            let out = d.step(e, ed);
            assert!(out.inside);
            let (e1, ed1) = plant_step(e, ed, out.u_star, 0.0);
            let s1 = d.s(e1, ed1);
            assert!(s1.abs() < 1e-12, "s(k+1) = {s1:e}");
            // And it stays on the manifold.
            let out1 = d.step(e1, ed1);
            let (e2, ed2) = plant_step(e1, ed1, out1.u_star, 0.0);
            assert!(d.s(e2, ed2).abs() < 1e-12);
        }
    }

    #[test]
    fn reaching_s_decreases_every_step_and_enters_srs_in_finite_time() {
        for rho in [0.0, 50.0, 500.0] {
            let d = Dsmc {
                rho,
                ..paper_dsmc()
            };
            let mut rng = Lcg(13);
            for _ in 0..100 {
                let mut e = rng.uniform(-0.05, 0.05);
                let mut ed = rng.uniform(-2.0, 2.0);
                let mut s = d.s(e, ed);
                if s.abs() < d.s_bound() {
                    continue;
                }
                let mut steps = 0;
                // With a disturbance |v| ≤ μ < σ/(λᵀb) (condition vi).
                let mu = 0.9 * d.sigma / d.lambda_b();
                while s.abs() >= d.s_bound() {
                    let out = d.step(e, ed);
                    let v = mu * (steps as f64 * 0.37).sin();
                    (e, ed) = plant_step(e, ed, out.u_star, v);
                    let s_next = d.s(e, ed);
                    assert!(
                        s_next.abs() < s.abs(),
                        "rho {rho}: |s| grew from {s} to {s_next}"
                    );
                    s = s_next;
                    steps += 1;
                    assert!(steps < 1_000_000, "did not reach S^rs");
                }
                // Theorem 1: once inside it stays inside.
                for k in 0..100 {
                    let out = d.step(e, ed);
                    let v = mu * ((steps + k) as f64 * 0.37).sin();
                    (e, ed) = plant_step(e, ed, out.u_star, v);
                    assert!(d.s(e, ed).abs() < d.s_bound());
                }
            }
        }
    }

    #[test]
    fn s_bound_follows_eq_19a() {
        let d = Dsmc {
            rho: 200.0,
            ..paper_dsmc()
        };
        assert!((d.s_bound() - 10.0 * TS / (1.0 - 0.2)).abs() < 1e-15);
        assert!((d.lambda_b() - (0.5 * TS * 5.0 + 1.0)).abs() < 1e-15);
    }
}
