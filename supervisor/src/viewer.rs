//! `rrr-supervisor --foxglove [ADDR]`: the run live in Foxglove, over its
//! WebSocket protocol (`foxglove.websocket.v1`), with the official SDK's
//! protocol messages (`foxglove::websocket::ws_protocol`) on tungstenite.
//!
//! It serves the topics of `run.mcap` ([`crate::topics`], the same bytes
//! from the same encoder), so `foxglove/rrr-layout.json` fits both; the
//! run's config as read-only parameters; and the URDF three ways the 3D
//! panel loads it: the `/robot_description` topic (latched), the
//! `/robot_description` parameter, and the asset [`URDF_URI`].
//!
//! Not the SDK's own server: its per-client queue drops the oldest
//! messages and discards the count (`send_lossy`'s `SentLossy(n)` is
//! ignored), and a viewer's drops must be counted. Here each viewer has
//! its own thread and a bounded queue; the recorder's thread only
//! `try_send`s into it, so a slow or absent viewer never holds back
//! ingest or recording: what does not fit is dropped and counted.

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use foxglove::websocket::ws_protocol::client::ClientMessage;
use foxglove::websocket::ws_protocol::parameter::Parameter;
use foxglove::websocket::ws_protocol::schema::Schema;
use foxglove::websocket::ws_protocol::server::server_info::Capability;
use foxglove::websocket::ws_protocol::server::{
    Advertise, Channel, FetchAssetResponse, MessageData, ParameterValues, ServerInfo,
};
use foxglove::websocket::ws_protocol::{BinaryMessage as _, JsonMessage as _};
use rrr_common::run_report::{ViewerReport, ViewerStats};
use rrr_common::Config;
use tungstenite::handshake::server::{Request, Response};
use tungstenite::{Message, WebSocket};

use crate::topics::{self, Encoder, Topic, TOPICS};
use crate::Record;

/// The WebSocket subprotocol Foxglove speaks.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Where the URDF is as an asset (`fetchAsset`), for a URDF layer by URL.
pub const URDF_URI: &str = "package://rrr/robot.urdf";
/// The `/robot_description` parameter holds the URDF too, as ROS has it.
pub const URDF_PARAMETER: &str = "/robot_description";
/// Messages a viewer may have waiting: 2 s of the default stream (100 Hz
/// of each telemetry topic, 50 Hz of `/tf`) at 1 kHz.
pub const QUEUE: usize = 512;
/// The kernel's send buffer for a viewer: a viewer that stops reading
/// backs up into its queue, where what is dropped is counted, instead of
/// into seconds of stale data in the kernel.
const SEND_BUFFER: usize = 64 * 1024;
/// A viewer's thread looks for work this often when it has none: at 1 ms
/// its wake-ups cost the supervisor about 30 µs of CPU a sample; the
/// stream is 100 Hz, and 5 ms is within a frame of the viewer's.
const IDLE: Duration = Duration::from_millis(5);
/// At the end of the run a viewer gets this long to take what waits for it.
const DRAIN: Duration = Duration::from_secs(2);

/// One encoded message for the viewers subscribed to its topic.
struct Frame {
    topic: Topic,
    log_time: u64,
    data: Arc<[u8]>,
}

/// One connected viewer, shared by its thread and the publisher.
struct Viewer {
    peer: SocketAddr,
    /// Per topic: 0, or its subscription id + 1.
    subs: [AtomicU32; TOPICS.len()],
    tx: SyncSender<Frame>,
    /// Messages meant for it; what was not `sent` was dropped: a full
    /// queue, or what still waited when it left or the run's drain ended.
    offered: AtomicU64,
    sent: AtomicU64,
    gone: AtomicBool,
}

impl Viewer {
    fn subscription(&self, t: Topic) -> Option<u32> {
        self.subs[t as usize].load(Ordering::Relaxed).checked_sub(1)
    }

    fn stats(&self) -> ViewerStats {
        ViewerStats {
            peer: self.peer.to_string(),
            subscribed: TOPICS
                .into_iter()
                .filter(|t| self.subscription(*t).is_some())
                .map(|t| t.name().to_string())
                .collect(),
            sent: self.sent.load(Ordering::Relaxed),
            dropped: self
                .offered
                .load(Ordering::Relaxed)
                .saturating_sub(self.sent.load(Ordering::Relaxed)),
        }
    }
}

/// What every viewer thread reads.
struct Shared {
    viewers: Mutex<Vec<Arc<Viewer>>>,
    threads: Mutex<Vec<JoinHandle<()>>>,
    stop: AtomicBool,
    server_info: String,
    advertise: String,
    params: Vec<Parameter>,
    urdf: String,
    description: Vec<u8>,
}

/// The server: its listener's thread, one thread per viewer, and the
/// publishing side the recorder's thread calls.
pub struct LiveServer {
    shared: Arc<Shared>,
    address: SocketAddr,
    every: u64,
    enc: Encoder,
    accept: Option<JoinHandle<()>>,
}

impl LiveServer {
    /// Listen on `addr`; a failure to bind is the run's failure.
    pub fn start(addr: SocketAddr, cfg: &Config, urdf: &str) -> Result<Self, String> {
        let listener = TcpListener::bind(addr)
            .map_err(|e| format!("--foxglove {addr}: cannot listen: {e}"))?;
        let address = listener.local_addr().map_err(|e| e.to_string())?;
        listener.set_nonblocking(true).map_err(|e| e.to_string())?;
        let shared = Arc::new(Shared {
            viewers: Mutex::new(Vec::new()),
            threads: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
            server_info: ServerInfo::new(crate::process::PROGRAM)
                .with_capabilities([Capability::Parameters, Capability::Assets])
                .to_string(),
            advertise: advertise()?,
            params: parameters(cfg, urdf),
            urdf: urdf.to_string(),
            description: topics::robot_description(urdf),
        });
        let s = shared.clone();
        let accept = std::thread::Builder::new()
            .name("foxglove".into())
            .spawn(move || accept_until_stopped(&listener, &s))
            .map_err(|e| format!("cannot start the viewer server: {e}"))?;
        let ts = cfg.timing.ts;
        let every = cfg.recording.foxglove_every;
        eprintln!(
            "{}: Foxglove live view on ws://{address} (every {every}-th sample; /tf at 50 Hz)",
            crate::process::PROGRAM
        );
        Ok(Self {
            shared,
            address,
            every,
            enc: Encoder::new(&cfg.robot, ts, crate::foxglove::tf_every(ts, every)),
            accept: Some(accept),
        })
    }

    /// Telemetry goes out at k a multiple of this; logs always.
    pub fn every(&self) -> u64 {
        self.every
    }

    /// Queue `r`'s messages for each viewer subscribed to their topics;
    /// never waits: a full queue drops the message, and counts it.
    pub fn offer(&mut self, r: &Record) {
        let viewers = self
            .shared
            .viewers
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let live = |t: Topic| {
            viewers
                .iter()
                .any(|v| !v.gone.load(Ordering::Relaxed) && v.subscription(t).is_some())
        };
        self.enc.encode(r, live, |topic, log_time, _, data| {
            let data: Arc<[u8]> = Arc::from(data);
            for v in viewers.iter() {
                if v.gone.load(Ordering::Relaxed) || v.subscription(topic).is_none() {
                    continue;
                }
                let frame = Frame {
                    topic,
                    log_time,
                    data: data.clone(),
                };
                v.offered.fetch_add(1, Ordering::Relaxed);
                let _ = v.tx.try_send(frame);
            }
        });
    }

    /// Let each viewer take what waits (up to [`DRAIN`]), close, report.
    pub fn finish(mut self) -> ViewerReport {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
        let threads = std::mem::take(
            &mut *self
                .shared
                .threads
                .lock()
                .unwrap_or_else(PoisonError::into_inner),
        );
        for t in threads {
            let _ = t.join();
        }
        let viewers = self
            .shared
            .viewers
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        ViewerReport {
            address: self.address.to_string(),
            every: self.every,
            viewers: viewers.iter().map(|v| v.stats()).collect(),
        }
    }
}

/// Channel ids are the topics' indexes + 1.
fn channel_id(t: Topic) -> u64 {
    t as u64 + 1
}

fn advertise() -> Result<String, String> {
    let channels = TOPICS
        .into_iter()
        .map(|t| {
            let c = t.spec();
            Channel::builder(channel_id(t), c.topic, c.message_encoding)
                .with_schema(Schema::new(c.schema_name, c.schema_encoding, c.schema))
                .build()
                .map_err(|e| format!("{}: cannot advertise: {e}", c.topic))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Advertise::new(channels).to_string())
}

/// The run's config as parameters, one per value, named by its TOML path
/// (`controller.dsmc.lambda_p`; an array's items by index,
/// `robot.link.0.mass`), and the URDF as [`URDF_PARAMETER`].
pub fn parameters(cfg: &Config, urdf: &str) -> Vec<Parameter> {
    fn walk(name: &str, v: &serde_json::Value, out: &mut Vec<Parameter>) {
        use serde_json::Value as V;
        match v {
            V::Object(m) => {
                for (k, v) in m {
                    let n = if name.is_empty() {
                        k.clone()
                    } else {
                        format!("{name}.{k}")
                    };
                    walk(&n, v, out);
                }
            }
            V::Array(a) if a.iter().all(V::is_number) => out.push(Parameter::float64_array(
                name,
                a.iter().filter_map(V::as_f64),
            )),
            V::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    walk(&format!("{name}.{i}"), v, out);
                }
            }
            V::Number(n) => out.push(match n.as_i64() {
                Some(i) if !n.is_f64() => Parameter::integer(name, i),
                _ => Parameter::float64(name, n.as_f64().unwrap_or(f64::NAN)),
            }),
            V::Bool(b) => out.push(Parameter::bool(name, *b)),
            V::String(s) => out.push(Parameter::string(name, s.clone())),
            V::Null => out.push(Parameter::empty(name)),
        }
    }
    let mut out = Vec::new();
    if let Ok(v) = serde_json::to_value(cfg) {
        walk("", &v, &mut out);
    }
    out.push(Parameter::string(URDF_PARAMETER, urdf));
    out
}

fn accept_until_stopped(listener: &TcpListener, shared: &Arc<Shared>) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let (tx, rx) = sync_channel(QUEUE);
                let v = Arc::new(Viewer {
                    peer,
                    subs: Default::default(),
                    tx,
                    offered: AtomicU64::new(0),
                    sent: AtomicU64::new(0),
                    gone: AtomicBool::new(false),
                });
                let (s, me) = (shared.clone(), v.clone());
                let t = std::thread::Builder::new()
                    .name("foxglove-viewer".into())
                    .spawn(move || {
                        if let Err(e) = serve(stream, &s, &me, &rx) {
                            eprintln!("{}: viewer {peer}: {e}", crate::process::PROGRAM);
                        }
                        me.gone.store(true, Ordering::Relaxed);
                    });
                match t {
                    Ok(t) => {
                        lock(&shared.viewers).push(v);
                        lock(&shared.threads).push(t);
                    }
                    Err(e) => eprintln!("{}: viewer {peer}: {e}", crate::process::PROGRAM),
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => {
                eprintln!("{}: Foxglove server: accept: {e}", crate::process::PROGRAM);
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn would_block(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(e) if e.kind() == std::io::ErrorKind::WouldBlock)
}

/// One viewer, until it leaves or the run ends and its queue is drained.
fn serve(
    stream: TcpStream,
    shared: &Shared,
    me: &Viewer,
    rx: &Receiver<Frame>,
) -> Result<(), String> {
    stream.set_nodelay(true).map_err(|e| e.to_string())?;
    socket2::SockRef::from(&stream)
        .set_send_buffer_size(SEND_BUFFER)
        .map_err(|e| e.to_string())?;
    // A stranger that connects and says nothing cannot hold this thread.
    stream
        .set_read_timeout(Some(Duration::from_secs(2)))
        .map_err(|e| e.to_string())?;
    let mut ws = tungstenite::accept_hdr(stream, |req: &Request, mut resp: Response| {
        let offers = req
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        if offers.split(',').any(|p| p.trim() == SUBPROTOCOL) {
            if let Ok(v) = SUBPROTOCOL.parse() {
                resp.headers_mut().insert("Sec-WebSocket-Protocol", v);
            }
        }
        Ok(resp)
    })
    .map_err(|e| format!("handshake: {e}"))?;
    ws.get_mut()
        .set_nonblocking(true)
        .map_err(|e| e.to_string())?;
    for hello in [&shared.server_info, &shared.advertise] {
        write(&mut ws, Message::Text(hello.as_str().into()))?;
    }
    let mut drain_until: Option<Instant> = None;
    loop {
        let mut busy = false;
        match ws.read() {
            Ok(msg) => {
                busy = true;
                answer(&mut ws, shared, me, &msg)?;
            }
            Err(e) if would_block(&e) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                return Ok(())
            }
            Err(e) => return Err(e.to_string()),
        }
        let writable = match ws.flush() {
            Ok(()) => true,
            Err(e) if would_block(&e) => false,
            Err(e) => return Err(e.to_string()),
        };
        let mut empty = false;
        if writable {
            for _ in 0..64 {
                match rx.try_recv() {
                    Ok(f) => {
                        busy = true;
                        if let Some(id) = me.subscription(f.topic) {
                            let m = MessageData::new(id, f.log_time, &f.data[..]).to_bytes();
                            write(&mut ws, Message::Binary(m.into()))?;
                            me.sent.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Err(TryRecvError::Empty | TryRecvError::Disconnected) => {
                        empty = true;
                        break;
                    }
                }
            }
        }
        if shared.stop.load(Ordering::Relaxed) {
            let until = *drain_until.get_or_insert_with(|| Instant::now() + DRAIN);
            if (empty && writable) || Instant::now() >= until {
                let _ = ws.close(None);
                let _ = ws.flush();
                return Ok(());
            }
        }
        if !busy {
            std::thread::sleep(IDLE);
        }
    }
}

/// Queue `m` on the socket; a full socket keeps it buffered (tungstenite
/// reports WouldBlock after taking it) and the next flush sends it.
fn write(ws: &mut WebSocket<TcpStream>, m: Message) -> Result<(), String> {
    match ws.write(m) {
        Ok(()) => Ok(()),
        Err(e) if would_block(&e) => Ok(()),
        Err(e) => Err(e.to_string()),
    }
}

/// A client's request: subscriptions, parameters (read-only), the URDF.
fn answer(
    ws: &mut WebSocket<TcpStream>,
    shared: &Shared,
    me: &Viewer,
    msg: &Message,
) -> Result<(), String> {
    let Ok(req) = ClientMessage::try_from(msg) else {
        return Ok(());
    };
    match req {
        ClientMessage::Subscribe(s) => {
            for sub in s.subscriptions {
                let Some(t) = TOPICS
                    .into_iter()
                    .find(|t| channel_id(*t) == sub.channel_id)
                else {
                    continue;
                };
                me.subs[t as usize].store(sub.id + 1, Ordering::Relaxed);
                if t == Topic::RobotDescription {
                    let m = MessageData::new(sub.id, 0, &shared.description[..]).to_bytes();
                    me.offered.fetch_add(1, Ordering::Relaxed);
                    write(ws, Message::Binary(m.into()))?;
                    me.sent.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        ClientMessage::Unsubscribe(u) => {
            for id in u.subscription_ids {
                for s in &me.subs {
                    let _ = s.compare_exchange(id + 1, 0, Ordering::Relaxed, Ordering::Relaxed);
                }
            }
        }
        ClientMessage::GetParameters(g) => {
            reply_parameters(ws, shared, &g.parameter_names, g.id)?;
        }
        // Read-only: the reply holds the values in effect.
        ClientMessage::SetParameters(s) => {
            let names: Vec<String> = s.parameters.into_iter().map(|p| p.name).collect();
            reply_parameters(ws, shared, &names, s.id)?;
        }
        ClientMessage::FetchAsset(f) => {
            let resp = if f.uri == URDF_URI {
                FetchAssetResponse::asset_data(f.request_id, shared.urdf.as_bytes())
            } else {
                FetchAssetResponse::error_message(
                    f.request_id,
                    format!("no asset {}: rrr serves {URDF_URI}", f.uri),
                )
            };
            write(ws, Message::Binary(resp.to_bytes().into()))?;
        }
        _ => {}
    }
    Ok(())
}

fn reply_parameters(
    ws: &mut WebSocket<TcpStream>,
    shared: &Shared,
    names: &[String],
    id: Option<String>,
) -> Result<(), String> {
    let values = shared
        .params
        .iter()
        .filter(|p| names.is_empty() || names.contains(&p.name))
        .cloned();
    let mut reply = ParameterValues::new(values);
    if let Some(id) = id {
        reply = reply.with_id(id);
    }
    write(ws, Message::Text(reply.to_string().into()))
}
