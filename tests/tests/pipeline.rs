//! The pipelined lockstep (issue 31): the plant publishes y(k+1) as soon as
//! τ(k) is taken when p ≥ 1, and keeps today's order at p = 0. The
//! trajectory must not move by a bit: lockstep = in process = realtime (up
//! to the first deadline miss) for `dsmc` and `pd` at p = 2, 1 and 0.

use rrr_lab::{run, to_csv};
use rrr_tests::{
    assert_no_safe_stop_unless_braked, compare_until_first_miss, default_config, report, serial,
    trajectory, Trio,
};

const OBSERVER_P: &str = "p = 2                             # delay the observer assumes";

#[test]
fn lockstep_gives_the_in_process_bits_at_every_delay_for_dsmc_and_pd() {
    let _g = serial();
    for law in ["dsmc", "pd"] {
        for p in [2usize, 1, 0] {
            let mut cfg = default_config();
            cfg.controller.law = law.into();
            cfg.plant.delay_samples = p;
            cfg.observer.p = p;
            let in_process = to_csv(&run(&cfg).unwrap());
            let law_line = format!("law = \"{law}\"");
            let plant_p = format!("delay_samples = {p}");
            let observer_p = OBSERVER_P.replace("p = 2", &format!("p = {p}"));
            let t = Trio::new(
                &format!("pipe-{law}-p{p}"),
                &[
                    ("law = \"dsmc\"", &law_line),
                    ("delay_samples = 2", &plant_p),
                    (OBSERVER_P, &observer_p),
                ],
            );
            let lockstep = t.run_ok("lockstep", "lockstep");
            assert!(
                trajectory(&lockstep) == in_process,
                "{law}, p = {p}: the lockstep trio and the in-process loop differ"
            );
            let realtime = t.run_ok("realtime", "realtime");
            let (compared, miss) = compare_until_first_miss(&trajectory(&realtime), &in_process);
            // A loaded CI machine may miss k = 0 itself: nothing to compare then.
            assert!(
                compared > 1 || miss == Some(0),
                "{law}, p = {p}: {compared} rows, first miss {miss:?}"
            );
            for dir in [&lockstep, &realtime] {
                let r = report(dir);
                let what = format!("{law}, p = {p}, {}", r.run.mode.name());
                assert!(r.run.complete(), "{what}: {:?}", r.run);
                assert_no_safe_stop_unless_braked(&r, &what);
                assert_eq!(r.faults.lost_telemetry, 0, "{what}");
            }
        }
    }
}
