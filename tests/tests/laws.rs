//! Every registered control law through the same trio: the same bits in
//! process, in lockstep and in realtime (up to a deadline miss), no heap
//! allocation in either loop, and its selection by name with the rules of
//! its config section.

use rrr_common::Config;
use rrr_controller::laws::LAWS;
use rrr_lab::{run, to_csv};
use rrr_tests::{
    assert_bad_input, assert_no_safe_stop_unless_braked, bin, compare_until_first_miss,
    default_config, report, run_cli, serial, trajectory, Trio,
};

fn with_law(law: &str) -> Config {
    let mut cfg = default_config();
    cfg.controller.law = law.into();
    cfg
}

fn law_line(law: &str) -> (&'static str, String) {
    ("law = \"dsmc\"", format!("law = \"{law}\""))
}

#[test]
fn every_law_gives_the_same_bits_in_process_in_lockstep_and_in_realtime() {
    let _g = serial();
    for e in LAWS {
        let (old, new) = law_line(e.name);
        let t = Trio::new(&format!("law-{}", e.name.replace('-', "")), &[(old, &new)]);
        let in_process = to_csv(&run(&with_law(e.name)).unwrap());
        let lockstep = t.run_ok("lockstep", "lockstep");
        assert!(
            trajectory(&lockstep) == in_process,
            "{}: the lockstep trio and the in-process loop differ",
            e.name
        );
        let realtime = t.run_ok("realtime", "realtime");
        let (compared, miss) = compare_until_first_miss(&trajectory(&realtime), &in_process);
        assert!(
            compared > 1 || miss == Some(0),
            "{}: {compared} rows",
            e.name
        );
        for dir in [&lockstep, &realtime] {
            let r = report(dir);
            assert_eq!(r.run.controller, e.name);
            assert!(r.run.complete(), "{}: {:?}", e.name, r.run);
            assert_no_safe_stop_unless_braked(&r, e.name);
            for (role, p) in [
                ("plant", &r.processes.plant),
                ("controller", &r.processes.controller),
            ] {
                assert_eq!(p.loop_allocations, 0, "{}: the {role} allocated", e.name);
            }
        }
    }
}

#[test]
fn a_law_is_chosen_by_a_registered_name_and_its_section_by_a_registered_law() {
    let controller = bin("rrr-controller");
    let cfg = rrr_lab::launch::default_config_path();
    let cfg = cfg.to_str().unwrap();
    let prefix = format!("rrr-t{}-lawnames", std::process::id());
    let run_cli = |exe: &std::path::Path, args: &[&str]| {
        let mut all = vec!["run"];
        all.extend_from_slice(args);
        all.extend(["--prefix", prefix.as_str()]);
        run_cli(exe, &all)
    };
    let out = run_cli(&controller, &["--config", cfg, "--controller", "dsmcc"]);
    let line = assert_bad_input(&out, "an unknown law", "controller.law");
    for e in LAWS {
        assert!(line.contains(e.name), "{line}");
    }
    let out = run_cli(
        &controller,
        &["--config", cfg, "--set", "controller.nolaw.gain=[1,1,1]"],
    );
    assert_bad_input(&out, "a section no law has", "controller.nolaw");
    let out = run_cli(
        &controller,
        &["--config", cfg, "--set", "controller.lwa=\"pd\""],
    );
    assert_bad_input(&out, "a misspelt key", "controller.lwa");
    // Each law's own rules, one line naming the field, whichever law runs.
    for (set, field) in [
        (
            "controller.pid_notch.lead_ratio=[0.5, 1.0, 1.0]",
            "controller.pid_notch.lead_ratio[0]",
        ),
        (
            "controller.pid_notch.notch_hz=[28.0, 600.0, 70.0]",
            "controller.pid_notch.notch_hz[1]",
        ),
        (
            "controller.dsmc_flex.mode_zeta=[0.6, 0.95, 1.0]",
            "controller.dsmc_flex.mode_zeta[2]",
        ),
        (
            "controller.dsmc_flex.ratio=[0.49, -0.1, 0.37]",
            "controller.dsmc_flex.ratio[1]",
        ),
    ] {
        let out = run_cli(&controller, &["--config", cfg, "--set", set]);
        assert_bad_input(&out, set, field);
    }
    let supervisor = bin("rrr-supervisor");
    let out = run_cli(&supervisor, &["--config", cfg, "--controller", "nope"]);
    assert_bad_input(&out, "the supervisor, an unknown law", "controller.law");
}
