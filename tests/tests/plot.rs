//! `rrr-lab plot --run DIR` through the real binary, on a run
//! directory synthesised here in the recorded formats.

use std::path::{Path, PathBuf};
use std::process::Command;

use rrr_common::trajectory_csv::{self, TrajectoryRow};
use rrr_common::{Config, Reference};

const FIGURES: [(&str, (u32, u32)); 5] = [
    ("reference", (1200, 900)),
    ("errors", (1500, 1050)),
    ("torques", (1200, 900)),
    ("sliding", (1200, 900)),
    ("latency", (1400, 900)),
];

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rrr-plot-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// 2.5 s of a run at Ts = 1 ms: e = q − q_r with a 20 Hz ripple (Fig. 5),
/// a few samples the controller never answered, deadline misses and one
/// missed command.
fn synthesize_run(dir: &Path) {
    let toml = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/default.toml"
    ))
    .unwrap();
    let cfg = Config::from_toml_str(&toml).unwrap();
    std::fs::write(dir.join("config.toml"), &toml).unwrap();
    let r = Reference::from_config(&cfg.reference);
    let ts = cfg.timing.ts;
    let n = 2500u64;
    let mut traj = trajectory_csv::header();
    let mut timing =
        String::from("k,tick_ns,tick_lateness_ns,publish_ns,ctrl_recv_ns,ctrl_send_ns,cmd_recv_ns,rtt_ns,ctrl_compute_ns,wake_latency_ns,deadline_miss\n");
    for k in 0..n {
        let t = k as f64 * ts;
        let p = r.at(t);
        let mut row = TrajectoryRow {
            k,
            t,
            measured: true,
            ..Default::default()
        };
        for i in 0..3 {
            let e = 3e-4 * (1.3 * t + i as f64).sin()
                + 2e-5 * (2.0 * std::f64::consts::PI * 20.0 * t).sin();
            row.q_r[i] = p.q[i];
            row.q[i] = p.q[i] + e;
            row.y[i] = row.q[i];
            row.qd[i] = p.qd[i];
            row.ctrl.e_bar[i] = e * 1.01;
            row.ctrl.s[i] = 5.0 * e;
            row.ctrl.s_bound[i] = cfg.controller.dsmc.sigma[i] * 1e-3;
            row.tau_cmd[i] = 0.5 * cfg.robot.torque_limit[i] * (2.0 * t).sin();
            row.tau_applied[i] = row.tau_cmd[i];
        }
        let unanswered = (1200..1210).contains(&k);
        if unanswered {
            row.ctrl.e_bar = [f64::NAN; 3];
            row.ctrl.s = [f64::NAN; 3];
            row.measured = false;
        }
        let miss = k % 700 == 350;
        row.deadline_miss = miss;
        row.write_csv(&mut traj);
        let tick = 1_000_000_000 + k * 1_000_000;
        let late = 20_000 + (k * 7919) % 30_000 + if miss { 600_000 } else { 0 };
        let rtt: i64 = if k == 1400 {
            -1
        } else {
            30_000 + ((k * 104_729) % 50_000) as i64
        };
        timing.push_str(&format!(
            "{k},{tick},{late},{},{},{},{},{rtt},900,5000,{}\n",
            tick + late,
            tick + late + 5000,
            tick + late + 6000,
            tick + late + 12_000,
            miss as u8
        ));
    }
    std::fs::write(dir.join("trajectory.csv"), traj).unwrap();
    std::fs::write(dir.join("timing.csv"), timing).unwrap();
    std::fs::write(
        dir.join("report.json"),
        r#"{"run": {"mode": "realtime", "controller": "dsmc", "Ts": 0.001}}"#,
    )
    .unwrap();
}

fn lab() -> Command {
    Command::new(rrr_tests::bin("rrr-lab"))
}

/// Width and height from the PNG's IHDR chunk (bytes 16..24).
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(
        bytes.len() > 24 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") && &bytes[12..16] == b"IHDR",
        "not a PNG"
    );
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

/// Dark pixels in rows y0..y1 of a PNG (text or lines drawn there).
fn dark_pixels(path: &Path, y0: usize, y1: usize) -> usize {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let row = info.line_size;
    (y0..y1.min(info.height as usize))
        .flat_map(|y| buf[y * row..(y + 1) * row].chunks(channels))
        .filter(|p| p[..3].iter().all(|&c| c < 100))
        .count()
}

#[test]
fn plot_writes_every_figure_without_system_fonts() {
    let dir = temp_dir("run");
    synthesize_run(&dir);
    // An empty fontconfig: text must come from the font built into the binary.
    let out = lab()
        .args(["plot", "--run"])
        .arg(&dir)
        .env("FONTCONFIG_FILE", "/dev/null")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "plot failed: {}{}",
        stdout,
        String::from_utf8_lossy(&out.stderr)
    );
    for (stem, (w, h)) in FIGURES {
        let png = dir.join(format!("{stem}.png"));
        let svg = dir.join(format!("{stem}.svg"));
        assert!(
            stdout.contains(&png.display().to_string())
                && stdout.contains(&svg.display().to_string()),
            "{stem} not listed:\n{stdout}"
        );
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(png_size(&bytes), (w, h), "{stem}.png");
        // The title (top 30 rows) holds text, drawn with the built-in font.
        let title = dark_pixels(&png, 0, 30);
        assert!(
            title > 300,
            "{stem}.png: {title} dark pixels in the title band: no text"
        );
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("realtime, dsmc"),
            "{stem}.svg lacks the run in its title"
        );
        assert!(
            text.contains("[s]") || text.contains("[Hz]") || text.contains("percentile"),
            "{stem}.svg: no axis units"
        );
    }
    let svg = |stem: &str| std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
    assert!(svg("errors").contains("CPS [rad²]") && svg("errors").contains("f [Hz]"));
    assert!(svg("torques").contains("±τ_max = 60 Nm") && svg("torques").contains("τ [Nm]"));
    assert!(svg("sliding").contains("s [rad/s]"));
    let lat = svg("latency");
    assert!(
        lat.contains("deadline miss (4 of 2500)"),
        "misses not marked"
    );
    assert!(lat.contains("1 missed") && lat.contains("latency [µs]") && lat.contains("1 in 100"));
    // The built-in font is the only one: the binary links no font library.
    let bin = std::fs::read(rrr_tests::bin("rrr-lab")).unwrap();
    for lib in [&b"libfontconfig"[..], b"libfreetype"] {
        assert!(
            !bin.windows(lib.len()).any(|w| w == lib),
            "the binary links {}",
            String::from_utf8_lossy(lib)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_dir_without_a_run_fails_with_exit_2() {
    let dir = temp_dir("empty");
    let out = lab().args(["plot", "--run"]).arg(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.starts_with("rrr-lab: error: "), "{err}");
    assert!(
        err.contains(&dir.display().to_string())
            && err.contains("holds no run (no trajectory.csv)"),
        "{err}"
    );
    assert!(
        std::fs::read_dir(&dir).unwrap().next().is_none(),
        "nothing may be written into a dir without a run"
    );

    // A broken recording is bad input too, named by file and line.
    std::fs::write(dir.join("trajectory.csv"), "k,t\n0,0.0\n1,zz\n").unwrap();
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../config/default.toml"),
        dir.join("config.toml"),
    )
    .unwrap();
    let out = lab().args(["plot", "--run"]).arg(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("trajectory.csv:3") && err.contains("'zz'"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
