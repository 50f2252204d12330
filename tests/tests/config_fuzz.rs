//! No input crashes anything: `config/default.toml` mutated at random
//! (types, ranges, missing and extra fields, huge arrays). Loading never
//! panics and gives one line naming the field; a config that loads builds
//! the plant and the controller and steps them; the binaries exit 0 or 2
//! with one clear line, never a panic.

use proptest::prelude::*;
use rrr_tests::default_config_path;
use rrr_tests::{bin, run_cli};
use toml::Value;

/// Every leaf of the config: its path of table keys and array indices.
fn leaves(v: &Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                path.push(k.clone());
                leaves(x, path, out);
                path.pop();
            }
        }
        Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                leaves(x, path, out);
                path.pop();
            }
        }
        _ => out.push(path.clone()),
    }
}

fn at<'a>(v: &'a mut Value, path: &[String]) -> &'a mut Value {
    path.iter().fold(v, |v, key| match v {
        Value::Table(t) => t.get_mut(key).unwrap(),
        Value::Array(a) => &mut a[key.parse::<usize>().unwrap()],
        _ => unreachable!(),
    })
}

#[derive(Clone, Debug)]
enum Mutation {
    Replace(usize, Value),
    Remove(usize),
    Extra(usize, Value),
}

fn weird_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Float(f64::NAN)),
        Just(Value::Float(f64::INFINITY)),
        Just(Value::Float(-1e300)),
        Just(Value::Float(1e300)),
        Just(Value::Float(0.0)),
        Just(Value::Float(-1.0)),
        Just(Value::Integer(0)),
        Just(Value::Integer(-1)),
        Just(Value::Integer(i64::MAX)),
        Just(Value::Boolean(true)),
        Just(Value::String("fast".into())),
        Just(Value::Array(vec![])),
        Just(Value::Array(vec![Value::Float(1.0); 100_000])),
        Just(Value::Table(Default::default())),
        (-1e6f64..1e6).prop_map(Value::Float),
        (-1000i64..100_000).prop_map(Value::Integer),
        prop::collection::vec((-10.0f64..10.0).prop_map(Value::Float), 0..6).prop_map(Value::Array),
    ]
}

fn mutation() -> impl Strategy<Value = Vec<Mutation>> {
    let one = prop_oneof![
        4 => (any::<usize>(), weird_value()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        1 => any::<usize>().prop_map(Mutation::Remove),
        1 => (any::<usize>(), weird_value()).prop_map(|(i, v)| Mutation::Extra(i, v)),
    ];
    prop::collection::vec(one, 1..4)
}

fn mutate(base: &Value, muts: &[Mutation]) -> String {
    let mut v = base.clone();
    for m in muts {
        let mut paths = Vec::new();
        leaves(&v, &mut Vec::new(), &mut paths);
        if paths.is_empty() {
            break;
        }
        match m {
            Mutation::Replace(i, x) => *at(&mut v, &paths[i % paths.len()]) = x.clone(),
            Mutation::Remove(i) => {
                let p = &paths[i % paths.len()];
                if let Value::Table(t) = at(&mut v, &p[..p.len() - 1]) {
                    t.remove(&p[p.len() - 1]);
                }
            }
            Mutation::Extra(i, x) => {
                let p = &paths[i % paths.len()];
                if let Value::Table(t) = at(&mut v, &p[..p.len() - 1]) {
                    t.insert("surprise".into(), x.clone());
                }
            }
        }
    }
    toml::to_string(&v).unwrap()
}

fn base() -> Value {
    std::fs::read_to_string(default_config_path())
        .unwrap()
        .parse::<Value>()
        .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn loading_a_mutated_config_never_panics_and_errors_name_a_field(muts in mutation()) {
        let text = mutate(&base(), &muts);
        match rrr_common::Config::from_toml_str(&text) {
            Err(e) => {
                let line = e.to_string();
                prop_assert!(!line.is_empty() && !line.contains('\n'), "{line:?}");
                prop_assert!(!e.field.is_empty(), "no field named: {line:?}");
            }
            // The laws' sections are the law registry's to check.
            Ok(cfg) if rrr_controller::laws::check(&cfg).is_err() => {
                let e = rrr_controller::laws::check(&cfg).unwrap_err();
                let line = e.to_string();
                prop_assert!(!line.is_empty() && !line.contains('\n'), "{line:?}");
                prop_assert!(!e.field.is_empty(), "no field named: {line:?}");
            }
            Ok(cfg) => {
                // A config that loads runs: plant and controller build and step.
                let mut plant = rrr_plant_sim::Plant::new(&cfg);
                let mut ctrl = rrr_controller::Controller::new(&cfg).unwrap();
                for k in 0..20 {
                    let y = plant.output().y;
                    let tau = ctrl.step(k, &y).signals.tau;
                    plant.step(&tau);
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn the_binaries_exit_0_or_2_with_one_line_on_a_mutated_config(muts in mutation()) {
        let text = mutate(&base(), &muts);
        let dir = std::env::temp_dir().join(format!("rrr-t{}-fuzz", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("config.toml");
        std::fs::write(&path, &text).unwrap();
        let p = path.to_str().unwrap();
        for (exe, args) in [
            ("rrr-lab", vec!["config", "--config", p, "--get", "timing.ts"]),
            ("rrr-plant-sim", vec!["model", "--config", p, "--q", "0.1,0.2,0.3"]),
            ("rrr-controller", vec!["gains", "--config", p]),
        ] {
            let out = run_cli(bin(exe), &args);
            let err = String::from_utf8_lossy(&out.stderr);
            let code = out.status.code();
            prop_assert!(!err.contains("panicked"), "{exe}: {err}");
            prop_assert!(code == Some(0) || code == Some(2), "{exe} exited {code:?}: {err}");
            if code == Some(2) {
                prop_assert_eq!(err.trim_end().lines().count(), 1, "{}: {}", exe, err);
            }
        }
    }
}
