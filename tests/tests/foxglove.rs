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

// ---- Live: `rrr-supervisor --foxglove`, through a protocol client ----

use foxglove::websocket::ws_protocol::client::{
    FetchAsset, GetParameters, Subscribe, Subscription,
};
use foxglove::websocket::ws_protocol::server::{fetch_asset_response, ServerMessage};
use foxglove::websocket::ws_protocol::JsonMessage as _;
use rrr_supervisor::viewer::{SUBPROTOCOL, URDF_PARAMETER, URDF_URI};
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest as _;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

pub(crate) type Ws = WebSocket<MaybeTlsStream<TcpStream>>;

/// A port nobody listens on now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `t`'s supervisor in lockstep into `out`, serving Foxglove on a free
/// port: it, and that address.
pub(crate) fn watched_supervisor(t: &Trio, out: &Path) -> (rrr_tests::Proc, String) {
    let addr = format!("127.0.0.1:{}", free_port());
    let out = out.to_str().unwrap();
    let args = ["--mode", "lockstep", "--out", out, "--foxglove", &addr];
    (t.spawn("supervisor", &args), addr)
}

/// The lockstep loop under `watched_supervisor`, once its viewers are
/// ready: all three exit cleanly.
pub(crate) fn run_watched(t: &Trio, sup: &mut rrr_tests::Proc, what: &str) {
    let mut controller = t.spawn("controller", &["--mode", "lockstep"]);
    let mut plant = t.spawn("plant", &["--mode", "lockstep"]);
    let res = [
        plant.finish(rrr_tests::LIMIT),
        controller.finish(rrr_tests::LIMIT),
        sup.finish(rrr_tests::LIMIT),
    ];
    rrr_tests::assert_all_ok(&res, what);
}

/// A Foxglove client: it connects (the supervisor may still be starting,
/// so for up to 10 s), checks the subprotocol, and reads the server's
/// hello. The advertised channels, by topic.
pub(crate) fn connect(addr: &str) -> (Ws, HashMap<String, u64>) {
    let deadline = Instant::now() + Duration::from_secs(10);
    let (mut ws, resp) = loop {
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
        match tungstenite::connect(req) {
            Ok(c) => break c,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => panic!("no Foxglove server on {addr}: {e}"),
        }
    };
    assert_eq!(
        resp.headers()["Sec-WebSocket-Protocol"].to_str().unwrap(),
        SUBPROTOCOL
    );
    if let MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    }
    let mut channels = HashMap::new();
    while channels.is_empty() {
        let msg = ws.read().unwrap();
        match ServerMessage::try_from(&msg).unwrap() {
            ServerMessage::ServerInfo(info) => {
                let caps = serde_json::to_string(&info.capabilities).unwrap();
                assert!(
                    caps.contains("parameters") && caps.contains("assets"),
                    "{caps}"
                );
            }
            ServerMessage::Advertise(a) => {
                for c in a.channels {
                    channels.insert(c.topic.to_string(), c.id);
                }
            }
            other => panic!("before advertise: {other:?}"),
        }
    }
    (ws, channels)
}

fn subscribe_all(ws: &mut Ws, channels: &HashMap<String, u64>) -> HashMap<u32, String> {
    let subs: Vec<(u32, &String, u64)> = channels
        .iter()
        .enumerate()
        .map(|(i, (t, id))| (i as u32 + 7, t, *id))
        .collect();
    let msg = Subscribe::new(subs.iter().map(|(s, _, c)| Subscription::new(*s, *c)));
    ws.send(Message::Text(msg.to_string().into())).unwrap();
    subs.into_iter().map(|(s, t, _)| (s, t.clone())).collect()
}

/// Every parameter the server gave, against the value at its path in the
/// run's own config (read back from its directory): the same values, and
/// one parameter per value.
fn assert_parameters_are_the_config(
    params: &[foxglove::websocket::ws_protocol::parameter::Parameter],
    dir: &Path,
    urdf: &str,
) {
    let cfg = rrr_common::Config::load(&dir.join("config.toml")).unwrap();
    let tree = serde_json::to_value(&cfg).unwrap();
    let mut leaves = 0;
    fn count(v: &serde_json::Value, n: &mut usize) {
        match v {
            serde_json::Value::Object(m) => m.values().for_each(|v| count(v, n)),
            serde_json::Value::Array(a) if a.iter().all(|v| v.is_number()) => *n += 1,
            serde_json::Value::Array(a) => a.iter().for_each(|v| count(v, n)),
            _ => *n += 1,
        }
    }
    count(&tree, &mut leaves);
    assert_eq!(
        params.len(),
        leaves + 1,
        "one parameter per config value, and the URDF"
    );
    for p in params {
        let got = serde_json::to_value(p).unwrap();
        if p.name == URDF_PARAMETER {
            assert_eq!(got["value"], serde_json::json!(urdf));
            continue;
        }
        let mut at = &tree;
        for part in p.name.split('.') {
            at = match part.parse::<usize>() {
                Ok(i) if at.is_array() => &at[i],
                _ => &at[part],
            };
        }
        let want = at.clone();
        let same = match (&got["value"], &want) {
            (serde_json::Value::Number(a), serde_json::Value::Number(b)) => {
                a.as_f64() == b.as_f64()
            }
            (a, b) => a == b,
        };
        assert!(
            same,
            "parameter {}: {} against the config's {want}",
            p.name, got["value"]
        );
    }
    for name in [
        "controller.dsmc.lambda_p",
        "controller.dsmc.mu",
        "plant.flex.joint.0.stiffness",
    ] {
        assert!(
            params.iter().any(|p| p.name.starts_with(name)),
            "no parameter {name}"
        );
    }
}

/// A lockstep run watched live by a protocol client that subscribed to
/// every topic before the run began: it gets the plant telemetry of every
/// 10th sample, equal (at float32) to `trajectory.csv`, the transforms at
/// 50 Hz where FK(q(k)) has the links, the URDF as topic, parameter and
/// asset, and the config as parameters; nothing was dropped.
#[test]
fn a_live_viewer_sees_every_10th_sample_the_robot_and_the_config() {
    let t = Trio::new("fox-live", &[]);
    let out = t.out("run");
    let (mut sup, addr) = watched_supervisor(&t, &out);
    let (mut ws, channels) = connect(&addr);
    for topic in [
        "/rrr/plant",
        "/rrr/controller",
        TF_TOPIC,
        LOG_TOPIC,
        "/robot_description",
    ] {
        assert!(
            channels.contains_key(topic),
            "{topic} not advertised: {channels:?}"
        );
    }
    let subs = subscribe_all(&mut ws, &channels);
    let get = GetParameters::new(Vec::<String>::new()).with_id("all");
    ws.send(Message::Text(get.to_string().into())).unwrap();
    let fetch = FetchAsset::new(3, URDF_URI);
    ws.send(Message::Text(fetch.to_string().into())).unwrap();
    let (mut params, mut asset, mut desc) = (None, None, None);
    while params.is_none() || asset.is_none() || desc.is_none() {
        let msg = ws.read().unwrap();
        match ServerMessage::try_from(&msg).unwrap() {
            ServerMessage::ParameterValues(p) => params = Some(p.parameters),
            ServerMessage::FetchAssetResponse(a) => asset = Some(a.into_owned()),
            ServerMessage::MessageData(d) => {
                assert_eq!(subs[&d.subscription_id], "/robot_description");
                desc = Some(d.data.into_owned());
            }
            other => panic!("before the run: {other:?}"),
        }
    }
    let mut controller = t.spawn("controller", &["--mode", "lockstep"]);
    let mut plant = t.spawn("plant", &["--mode", "lockstep"]);

    let mut got: HashMap<String, Vec<(u64, Vec<u8>)>> = HashMap::new();
    loop {
        match ws.read() {
            Ok(msg) => {
                if let Ok(ServerMessage::MessageData(d)) = ServerMessage::try_from(&msg) {
                    got.entry(subs[&d.subscription_id].clone())
                        .or_default()
                        .push((d.log_time, d.data.into_owned()));
                }
            }
            Err(tungstenite::Error::ConnectionClosed) => break,
            Err(e) => panic!("reading the live stream: {e}"),
        }
    }
    let res = [
        plant.finish(rrr_tests::LIMIT),
        controller.finish(rrr_tests::LIMIT),
        sup.finish(rrr_tests::LIMIT),
    ];
    rrr_tests::assert_all_ok(&res, "live run");

    let urdf = std::fs::read_to_string(out.join("robot.urdf")).unwrap();
    let asset = asset.unwrap();
    assert_eq!(asset.request_id, 3);
    assert_eq!(
        asset.payload,
        fetch_asset_response::Payload::AssetData(urdf.as_bytes().into()),
        "{URDF_URI}"
    );
    let d = desc.unwrap();
    let n = u32::from_le_bytes(d[4..8].try_into().unwrap()) as usize;
    assert_eq!(&d[8..8 + n - 1], urdf.as_bytes(), "/robot_description");
    assert_parameters_are_the_config(&params.unwrap(), &out, &urdf);

    // Plant telemetry: every 10th sample, each equal to its csv row at f32.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: HashMap<u64, Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect();
            (v[0] as u64, v)
        })
        .collect();
    let plant_msgs = &got["/rrr/plant"];
    let tenth = rows.keys().filter(|k| *k % 10 == 0).count();
    assert_eq!(
        plant_msgs.len(),
        tenth,
        "every 10th sample of {}",
        rows.len()
    );
    let f32s = |row: &Vec<f64>, name: &str| -> Vec<f64> {
        (1..=3)
            .map(|i| row[col(&format!("{name}_{i}"))] as f32 as f64)
            .collect()
    };
    for (log_time, data) in plant_msgs {
        let v = rrr_supervisor::outputs::decode_message("/rrr/plant", data).unwrap();
        let k = v["k"].as_u64().unwrap();
        assert_eq!((k % 10, *log_time), (0, k * 1_000_000));
        let row = &rows[&k];
        for name in ["y", "q", "tau_cmd", "tau_applied"] {
            assert_eq!(
                v[name],
                serde_json::json!(f32s(row, name)),
                "k = {k}: {name}"
            );
        }
        let e: Vec<f64> = (1..=3)
            .map(|i| (row[col(&format!("q_{i}"))] - row[col(&format!("q_r_{i}"))]) as f32 as f64)
            .collect();
        assert_eq!(v["e"], serde_json::json!(e), "k = {k}: e");
    }
    assert_eq!(got["/rrr/controller"].len(), tenth, "controller telemetry");

    // The robot: /tf at 50 Hz, where FK(q(k)) of trajectory.csv has the links.
    let cfg = default_config();
    let robot = Robot::from_config(&cfg.robot);
    let tf = &got[TF_TOPIC];
    assert_eq!(
        tf.len(),
        rows.keys().filter(|k| *k % 20 == 0).count(),
        "/tf at 50 Hz"
    );
    for (log_time, data) in tf {
        let k = log_time / 1_000_000;
        let q: [f64; 3] = core::array::from_fn(|i| rows[&k][col(&format!("q_{}", i + 1))]);
        let fk = robot.forward_kinematics(&Vector3::from(q));
        let world = in_base(&FrameTransforms::decode(&data[..]).unwrap());
        for (i, link) in LINKS.iter().enumerate() {
            let err = (world[*link] - fk[i]).abs().max();
            assert!(err < 1e-9, "live /tf at k = {k}, {link}: {err}");
        }
    }

    let r = rrr_tests::report(&out);
    let v = r.viewer.expect("the report's viewer");
    assert_eq!(v.every, 10);
    assert_eq!(v.viewers.len(), 1, "{v:?}");
    let me = &v.viewers[0];
    assert_eq!(me.dropped, 0, "{me:?}");
    let received: usize = got.values().map(Vec::len).sum();
    assert_eq!(
        me.sent as usize,
        received + 1,
        "sent: the data and the URDF"
    );
    assert_eq!(me.subscribed.len(), channels.len(), "{me:?}");
}

/// A viewer that subscribes to everything at every sample
/// (`foxglove_every = 1`) and then never reads, its receive buffer at the
/// kernel's minimum: the run's trajectory and tracking figures equal
/// those of the same run without the server, and what could not reach
/// the viewer is counted as dropped for it.
#[test]
fn a_viewer_that_never_reads_loses_its_own_messages_not_the_run() {
    let t = Trio::new(
        "fox-stall",
        &[("foxglove_every = 10", "foxglove_every = 1")],
    );
    let plain = {
        let _g = serial();
        t.run_ok("lockstep", "plain")
    };
    let out = t.out("watched");
    let _g = serial();
    let (mut sup, addr) = watched_supervisor(&t, &out);
    let (mut ws, channels) = connect(&addr);
    if let MaybeTlsStream::Plain(s) = ws.get_mut() {
        use std::os::fd::AsRawFd as _;
        let small: libc::c_int = 1;
        // SAFETY: a valid socket and an int option of its size.
        let rc = unsafe {
            libc::setsockopt(
                s.as_raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_RCVBUF,
                (&small as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        assert_eq!(rc, 0);
    }
    subscribe_all(&mut ws, &channels);
    // The server takes the subscription before the loop starts.
    std::thread::sleep(Duration::from_millis(300));
    run_watched(&t, &mut sup, "watched run");
    drop(ws);

    assert_eq!(
        rrr_tests::trajectory(&out),
        rrr_tests::trajectory(&plain),
        "trajectory.csv with a stalled viewer"
    );
    let (a, b) = (rrr_tests::report(&plain), rrr_tests::report(&out));
    assert_eq!(a.run.samples, b.run.samples);
    assert_eq!(a.tracking, b.tracking);
    assert_eq!(a.sliding, b.sliding);
    assert_eq!(a.observer, b.observer);
    assert_eq!(b.timing.deadline_misses, 0);
    assert!(a.viewer.is_none());
    let v = b.viewer.expect("the report's viewer");
    assert_eq!(v.viewers.len(), 1, "{v:?}");
    let me = &v.viewers[0];
    assert!(me.dropped > 0, "a viewer that never reads: {me:?}");
    // Every message of the run (run.mcap keeps every sample too) was
    // either written to its socket or counted as dropped.
    let m = read_mcap(&out.join("run.mcap"));
    let all: usize = m.topics.values().map(Vec::len).sum();
    assert_eq!((me.sent + me.dropped) as usize, all, "{me:?}");
    eprintln!(
        "stalled viewer: {} messages sent, {} dropped, run of {} samples",
        me.sent, me.dropped, b.run.samples
    );
}

/// `--foxglove` takes HOST:PORT: anything else is one line, exit 2.
#[test]
fn a_bad_foxglove_address_is_one_line_and_exit_2() {
    let t = Trio::new("fox-bad", &[]);
    for bad in ["localhost", "127.0.0.1", "127.0.0.1:99999"] {
        let out = t
            .spawn("supervisor", &["--foxglove", bad])
            .finish(rrr_tests::LIMIT);
        assert_eq!(out.1.code(), Some(2), "--foxglove {bad}: {}", out.2);
        assert_eq!(out.2.trim().lines().count(), 1, "{}", out.2);
        assert!(out.2.contains("--foxglove"), "{}", out.2);
    }
}
