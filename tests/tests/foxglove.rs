//! The robot in 3D: `rrr-lab urdf` read back by independent parsers
//! (`urdf-rs`, and the `k` crate's kinematics), and a trio run's
//! `robot.urdf` and `run.mcap` (URDF attachment and `/robot_description`,
//! `foxglove.FrameTransforms` on `/tf`, `foxglove.Log` on `/log`) against
//! its own `trajectory.csv`; the Foxglove layout names only what the MCAP has.

use std::collections::HashMap;
use std::path::Path;

use foxglove::Decode as _;
use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3};
use rrr_common::lcg::Lcg;
use rrr_common::robot::Robot;
use rrr_common::urdf::{BASE, LINKS};
use rrr_supervisor::foxglove::{FrameTransforms, Log, LOG_TOPIC, TF_TOPIC};
use rrr_tests::{bin, run_cli, serial, Trio};
use rrr_tests::{default_config, repo_root};

fn urdf_text() -> String {
    let out = run_cli(
        bin("rrr-lab"),
        &[
            "urdf",
            "--config",
            repo_root().join("config/default.toml").to_str().unwrap(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn to_na(m: &k::nalgebra::Isometry3<f64>) -> Matrix4<f64> {
    let h = m.to_homogeneous();
    Matrix4::from_fn(|r, c| h[(r, c)])
}

#[test]
fn the_urdf_is_the_dh_robot_with_the_configs_inertias() {
    let text = urdf_text();
    let parsed = urdf_rs::read_from_string(&text).expect("urdf-rs parses it");
    let cfg = default_config();
    let robot = Robot::from_config(&cfg.robot);
    let chain: k::Chain<f64> = (&parsed).into();
    let mut rng = Lcg(20261214);
    let mut worst: f64 = 0.0;
    for _ in 0..20 {
        let pi = std::f64::consts::PI;
        let q: [f64; 3] = core::array::from_fn(|_| rng.uniform(-pi, pi));
        chain.set_joint_positions(&q).expect("three movable joints");
        chain.update_transforms();
        let fk = robot.forward_kinematics(&Vector3::from(q));
        for (i, dh) in ["dh1", "dh2", "dh3"].iter().enumerate() {
            let node = chain.find(dh).unwrap_or_else(|| panic!("no joint {dh}"));
            let t = to_na(&node.world_transform().expect("updated"));
            let err = (t - fk[i]).abs().max();
            worst = worst.max(err);
            assert!(err < 1e-9, "frame {} at q = {q:?}: {err}", i + 1);
        }
    }
    eprintln!("URDF against DH forward kinematics, 20 random q: max error {worst:.3e}");
    for (i, name) in LINKS.iter().enumerate() {
        let link = parsed.links.iter().find(|l| l.name == *name).unwrap();
        let (c, u) = (&cfg.robot.link[i], &link.inertial);
        assert_eq!(u.mass.value, c.mass, "{name} mass");
        assert_eq!(*u.origin.xyz, c.com, "{name} COM");
        assert_eq!(*u.origin.rpy, [0.0; 3], "{name} inertia axes");
        let [ixx, iyy, izz, ixy, ixz, iyz] = c.inertia;
        let j = &u.inertia;
        assert_eq!(
            [j.ixx, j.iyy, j.izz, j.ixy, j.ixz, j.iyz],
            [ixx, iyy, izz, ixy, ixz, iyz],
            "{name} inertia"
        );
    }
    assert!(parsed.links.iter().any(|l| l.name == BASE));
}

/// Bad input to `rrr-lab urdf`: one line, exit 2.
#[test]
fn urdf_rejects_a_bad_config_with_exit_2() {
    let out = run_cli(bin("rrr-lab"), &["urdf", "--set", "robot.dh_a=[1.0]"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&out.stderr).lines().count(), 1);
}

fn pose(t: &rrr_supervisor::foxglove::FrameTransform) -> Matrix4<f64> {
    let r = t.rotation.unwrap();
    let tr = t.translation.unwrap();
    let mut m =
        UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)).to_homogeneous();
    m[(0, 3)] = tr.x;
    m[(1, 3)] = tr.y;
    m[(2, 3)] = tr.z;
    m
}

/// Each frame's pose in the base, chained through the transforms.
fn in_base(tf: &FrameTransforms) -> HashMap<String, Matrix4<f64>> {
    let mut world = HashMap::from([(BASE.to_string(), Matrix4::identity())]);
    // Parents come first in each message.
    for t in &tf.transforms {
        let parent = world[&t.parent_frame_id];
        world.insert(t.child_frame_id.clone(), parent * pose(t));
    }
    world
}

struct Mcap {
    topics: HashMap<String, Vec<(u64, Vec<u8>)>>,
    attachments: Vec<(String, Vec<u8>)>,
}

fn read_mcap(path: &Path) -> Mcap {
    let bytes = std::fs::read(path).unwrap();
    let mut topics: HashMap<String, Vec<(u64, Vec<u8>)>> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.into_owned()));
    }
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let attachments = summary
        .attachment_indexes
        .iter()
        .map(|i| {
            let a = mcap::read::attachment(&bytes, i).unwrap();
            (a.name, a.data.into_owned())
        })
        .collect();
    Mcap {
        topics,
        attachments,
    }
}

/// A lockstep run whose tiny error limit forces a safe stop: robot.urdf
/// beside it, the URDF in its MCAP, the transforms (50 Hz) equal to
/// FK(q(k)) of trajectory.csv, and the stop in the log.
#[test]
fn a_runs_mcap_draws_the_robot_where_trajectory_csv_has_it_and_logs_the_stop() {
    let _g = serial();
    let t = Trio::new("foxglove", &[("max_error = 0.05", "max_error = 0.0002")]);
    let dir = t.run_ok("lockstep", "run");
    let urdf = std::fs::read_to_string(dir.join("robot.urdf")).unwrap();
    assert_eq!(urdf, urdf_text(), "robot.urdf is not rrr-lab urdf's");

    let m = read_mcap(&dir.join("run.mcap"));
    assert_eq!(
        m.attachments,
        vec![("robot.urdf".to_string(), urdf.clone().into_bytes())]
    );
    let desc = &m.topics["/robot_description"];
    assert_eq!(desc.len(), 1);
    // CDR std_msgs/String: header, length with the NUL, bytes, NUL.
    let d = &desc[0].1;
    let n = u32::from_le_bytes(d[4..8].try_into().unwrap()) as usize;
    assert_eq!(&d[8..8 + n - 1], urdf.as_bytes());

    let cfg = default_config();
    let robot = Robot::from_config(&cfg.robot);
    let ts_ns = (cfg.timing.ts * 1e9).round() as u64;
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let q_cols = [col("q_1"), col("q_2"), col("q_3")];
    let mut q_of_k = HashMap::new();
    for line in csv.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        let k: u64 = v[0].parse().unwrap();
        q_of_k.insert(k, q_cols.map(|c| v[c].parse::<f64>().unwrap()));
    }
    // 50 Hz at Ts = 1 ms: k = 0, 20, 40, … of the recorded samples.
    let tf = &m.topics[TF_TOPIC];
    let at_50_hz = q_of_k.keys().filter(|k| *k % 20 == 0).count();
    assert_eq!(tf.len(), at_50_hz, "one transform message every 20 ms");
    let mut worst: f64 = 0.0;
    for (log_time, data) in tf {
        let msg = FrameTransforms::decode(&data[..]).unwrap();
        let k = log_time / ts_ns;
        assert_eq!(k % 20, 0, "/tf at k = {k}");
        let q = q_of_k[&k];
        let fk = robot.forward_kinematics(&Vector3::from(q));
        let world = in_base(&msg);
        for (i, link) in LINKS.iter().enumerate() {
            let err = (world[*link] - fk[i]).abs().max();
            worst = worst.max(err);
            assert!(err < 1e-9, "k = {k}, {link}: {err}");
        }
        let stamp = msg.transforms[0].timestamp.unwrap();
        assert_eq!(stamp.total_nanos(), *log_time);
    }
    eprintln!(
        "/tf against FK(q(k)) of trajectory.csv, {} samples: max error {worst:.3e}",
        tf.len()
    );

    let logs: Vec<Log> = m.topics[LOG_TOPIC]
        .iter()
        .map(|(_, d)| Log::decode(&d[..]).unwrap())
        .collect();
    let r = rrr_tests::report(&dir);
    let stop = r.faults.safe_stop.expect("the error limit stops the run");
    assert!(
        logs.iter()
            .any(|l| l.level == 4 && l.message.contains(&stop.reason)),
        "{logs:?}"
    );
    assert!(
        logs.iter().any(|l| l.message.contains("controlled stop")),
        "{logs:?}"
    );

    // The layout's panels read only topics and fields this MCAP has.
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo_root().join("foxglove/rrr-layout.json")).unwrap(),
    )
    .unwrap();
    let configs = layout["configById"].as_object().unwrap();
    let mut paths = 0;
    for (id, c) in configs {
        for p in c["paths"].as_array().into_iter().flatten() {
            let value = p["value"].as_str().unwrap();
            let (topic, field) = value.split_once('.').unwrap();
            let field = field.split('[').next().unwrap();
            let (_, data) = &m.topics[topic][0];
            let msg = rrr_supervisor::outputs::decode_message(topic, data).unwrap();
            assert!(msg.get(field).is_some(), "{id}: {value}: no field {field}");
            paths += 1;
        }
        if let Some(topic) = c["topicToRender"].as_str() {
            assert!(m.topics.contains_key(topic), "{id}: {topic}");
        }
        for l in c["layers"].as_object().into_iter().flat_map(|l| l.values()) {
            if let Some(topic) = l["topic"].as_str() {
                assert!(m.topics.contains_key(topic), "{id}: {topic}");
            }
        }
    }
    assert!(paths >= 7, "{paths} plot paths");
    let mut panels = Vec::new();
    fn leaves<'a>(v: &'a serde_json::Value, out: &mut Vec<&'a str>) {
        match v {
            serde_json::Value::String(s) => out.push(s),
            serde_json::Value::Object(o) => ["first", "second"]
                .iter()
                .filter_map(|k| o.get(*k))
                .for_each(|c| leaves(c, out)),
            _ => {}
        }
    }
    leaves(&layout["layout"], &mut panels);
    for p in &panels {
        assert!(
            configs.contains_key(*p),
            "layout names {p}, configById lacks it"
        );
    }
    assert_eq!(panels.len(), configs.len());
}
