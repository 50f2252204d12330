//! `clients/web/live.html` in headless Chromium (Debian's, installed by
//! `scripts/tools.sh`), driven over the DevTools protocol: it watches a
//! lockstep run through `rrr-supervisor --foxglove` and plots the live
//! joint-1 error, and its screenshot shows the plot.

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine as _;
use serde_json::{json, Value};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use crate::foxglove::{connect, run_watched, watched_supervisor};
use rrr_tests::{repo_root, serial, Trio};

/// How long the browser may take to start, load the page or reach a
/// state: generous, for a loaded host; an overrun fails the test.
const PATIENCE: Duration = Duration::from_secs(60);

/// A page's size in CSS pixels, one device pixel each: the live page's
/// status line and 800 × 300 plot.
const VIEWPORT: (u32, u32) = (820, 340);

/// A headless Chromium, its process group killed when dropped.
struct Browser {
    child: std::process::Child,
    log: PathBuf,
    cdp: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
}

impl Browser {
    /// Starts it with a throw-away profile in `dir` and connects to its
    /// DevTools endpoint, which it names on stderr (kept in `chromium.log`).
    fn launch(dir: &Path) -> Self {
        use std::os::unix::process::CommandExt as _;
        let log = dir.join("chromium.log");
        let child = Command::new("chromium")
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--remote-debugging-port=0",
            ])
            .arg(format!("--user-data-dir={}", dir.join("profile").display()))
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .process_group(0)
            .spawn()
            .expect("chromium (scripts/tools.sh installs it)");
        let deadline = Instant::now() + PATIENCE;
        let url = loop {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            if let Some(at) = text.find("DevTools listening on ") {
                let rest = &text[at + "DevTools listening on ".len()..];
                if let Some(line) = rest.split_once('\n') {
                    break line.0.trim().to_string();
                }
            }
            assert!(Instant::now() < deadline, "no DevTools endpoint: {text}");
            std::thread::sleep(Duration::from_millis(50));
        };
        let (mut cdp, _) = tungstenite::connect(url.as_str()).unwrap();
        if let MaybeTlsStream::Plain(s) = cdp.get_mut() {
            s.set_read_timeout(Some(PATIENCE)).unwrap();
        }
        Self {
            child,
            log,
            cdp,
            next_id: 0,
        }
    }

    /// One DevTools command (in a page's `session`, or to the browser):
    /// its result, skipping the events that come before it.
    fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = session {
            msg["sessionId"] = json!(s);
        }
        self.cdp
            .send(Message::Text(msg.to_string().into()))
            .unwrap();
        loop {
            let reply = match self.cdp.read() {
                Ok(Message::Text(t)) => serde_json::from_str::<Value>(&t).unwrap(),
                Ok(_) => continue,
                Err(e) => panic!("DevTools, {method}: {e}; {}", self.log_text()),
            };
            if reply["id"] == id {
                assert!(reply.get("error").is_none(), "{method}: {reply}");
                return reply["result"].clone();
            }
        }
    }

    /// A new page at `url`: its DevTools session.
    fn open(&mut self, url: &str) -> String {
        let target = self.call(None, "Target.createTarget", json!({"url": url}));
        let attach = json!({"targetId": target["targetId"], "flatten": true});
        let s = self.call(None, "Target.attachToTarget", attach);
        let page = s["sessionId"].as_str().unwrap().to_string();
        let (width, height) = VIEWPORT;
        let metrics =
            json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": false});
        self.call(Some(&page), "Emulation.setDeviceMetricsOverride", metrics);
        page
    }

    /// `expression`'s value in the page.
    fn eval(&mut self, page: &str, expression: &str) -> Value {
        let args = json!({"expression": expression, "returnByValue": true});
        let r = self.call(Some(page), "Runtime.evaluate", args);
        assert!(r.get("exceptionDetails").is_none(), "{expression}: {r}");
        r["result"]["value"].clone()
    }

    /// The page's title, once `done` holds for it.
    fn await_title(&mut self, page: &str, done: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + PATIENCE;
        loop {
            let title = self.eval(page, "document.title");
            let title = title.as_str().unwrap_or_default().to_string();
            if done(&title) {
                return title;
            }
            assert!(Instant::now() < deadline, "the page is at \"{title}\"");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// A PNG of the page's viewport.
    fn screenshot(&mut self, page: &str) -> Vec<u8> {
        let r = self.call(
            Some(page),
            "Page.captureScreenshot",
            json!({"format": "png"}),
        );
        base64::engine::general_purpose::STANDARD
            .decode(r["data"].as_str().unwrap())
            .unwrap()
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // The browser and its renderer and GPU children.
        rrr_common::rt::send_signal(-(self.child.id() as i32), libc::SIGKILL);
        let _ = self.child.wait();
    }
}

/// The pixels of a PNG as RGB(A) rows: (width, samples per pixel, bytes).
fn decode_png(bytes: &[u8]) -> (usize, usize, Vec<u8>) {
    let mut reader = png::Decoder::new(bytes).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width as usize, info.color_type.samples(), buf)
}

/// The page subscribes before a lockstep run starts (it says "ready" once
/// the server has taken its subscriptions), receives every 10th sample's
/// plant telemetry, and plots e_1: the values it decoded are
/// `trajectory.csv`'s at float32, and its screenshot has the red line
/// across the whole plot.
#[test]
fn headless_chromium_plots_the_live_joint_1_error() {
    let t = Trio::new("fox-page", &[]);
    let out = t.out("run");
    // Chromium is heavy: no realtime test beside it.
    let _g = serial();
    let (mut sup, addr) = watched_supervisor(&t, &out);
    // The server listens before the page opens.
    drop(connect(&addr));
    let own = t.out("chromium");
    std::fs::create_dir_all(&own).unwrap();
    let mut browser = Browser::launch(&own);
    let page = repo_root().join("clients/web/live.html");
    let page = browser.open(&format!("file://{}?ws=ws://{addr}", page.display()));
    browser.await_title(&page, |t| t == "ready");

    run_watched(&t, &mut sup, "the watched run");
    let title = browser.await_title(&page, |t| t.starts_with("closed"));

    // What the page decoded: (t, e_1) of every 10th sample.
    let csv = rrr_tests::trajectory(&out);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (k, q, q_r) = (col("k"), col("q_1"), col("q_r_1"));
    let want: Vec<(u64, f32)> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|v| v[k].parse::<u64>().unwrap() % 10 == 0)
        .map(|v| {
            let e = v[q].parse::<f64>().unwrap() - v[q_r].parse::<f64>().unwrap();
            (v[k].parse().unwrap(), e as f32)
        })
        .collect();
    let points = browser.eval(&page, "window.rrrPoints");
    let got: Vec<(u64, f32)> = points
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let (t, e) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            ((t / 1e-3).round() as u64, e as f32)
        })
        .collect();
    assert_eq!(title, format!("closed after {} samples", want.len()));
    assert_eq!(got, want, "the page's (k, e_1) against trajectory.csv");

    // The plot: a red line from the left of the plot to its right.
    let shot = browser.screenshot(&page);
    std::fs::write(own.join("live.png"), &shot).unwrap();
    let (width, px, buf) = decode_png(&shot);
    let red: Vec<usize> = buf
        .chunks(px)
        .enumerate()
        .filter(|(_, p)| p[0] > 180 && p[1] < 80 && p[2] < 80)
        .map(|(i, _)| i % width)
        .collect();
    let (left, right) = (red.iter().min(), red.iter().max());
    assert!(
        red.len() > 500 && left < Some(&60) && right > Some(&760),
        "{} red pixels from x = {left:?} to {right:?}: see {}",
        red.len(),
        own.join("live.png").display()
    );

    let v = rrr_tests::report(&out).viewer.expect("the report's viewer");
    let me = v
        .viewers
        .iter()
        .find(|w| w.subscribed.iter().any(|s| s == "/rrr/plant"))
        .unwrap_or_else(|| panic!("the page is no viewer: {v:?}"));
    assert_eq!(
        (me.sent, me.dropped),
        (want.len() as u64 + 1, 0),
        "the data and the URDF: {me:?}"
    );
}
