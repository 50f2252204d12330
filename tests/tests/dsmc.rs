//! DSMC properties of section II.C–D and the gains of Fig. 1.

use rrr_controller::dsmc::{critical_damping_beta, equivalent_pd, Dsmc};
use rrr_controller::gains::beta_sweep;
use rrr_tests::fixtures::Lcg;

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
