//! `rrr-bench-pingpong`: the raw iceoryx2 round trip the trio is built on,
//! without the robot. The ping side is the plant's tick stripped of the
//! simulation (absolute-deadline 1 kHz sleep, publish an `EncoderMsg`,
//! notify, ppoll for the `TorqueMsg` until the command deadline); the pong
//! side is the controller's wait stripped of the control law (WaitSet,
//! ppoll or busy-poll, then answer at once). Same services, sizes, helpers
//! and scheduling as the trio, so trio / baseline is the cost of the robot.

#![forbid(unsafe_code)]

use std::path::PathBuf;

use clap::Parser;
use iceoryx2::prelude::Node;
use iceoryx2::service::port_factory::PortFactory as _;
use rrr_bench::cli::{int_in, number_in, prefix_of};
use rrr_bench::latency::Wake;
use rrr_bench::results::{PingBaseline, PingResult, PongResult};
use rrr_bench::{check_writable, histogram, record, write_hgrm};
use rrr_common::alloc;
use rrr_common::cli::Exit;
use rrr_common::config::{RtConfig, WakeMode};
use rrr_common::msg::{EncoderMsg, TorqueMsg, FLAG_END_OF_RUN};
use rrr_common::rt::{self, now_ns, sleep_until_ns, terminated, wait_readable_until};
use rrr_common::run_report::Percentiles;
use rrr_common::transport::{self, Names, Served, Services, Svc, Waker, WATCHDOG};
use rrr_common::watch::PeerWatch;
use rrr_plant_sim::gate::{arrived_late, command_deadline_ns};

#[global_allocator]
static ALLOC: rrr_common::alloc::CountingAllocator = rrr_common::alloc::CountingAllocator;

const PROGRAM: &str = "rrr-bench-pingpong";

/// Raw iceoryx2 ping-pong at 1 kHz between two processes, with the trio's
/// payloads (EncoderMsg ping, TorqueMsg pong), services and wake
/// mechanisms. Start both roles with the same flags, in any order. The
/// ping side prints a JSON summary (ns) and writes the round-trip
/// distribution to --out (.hgrm, values in us).
#[derive(Parser)]
#[command(name = PROGRAM, allow_negative_numbers = true)]
struct Cli {
    #[arg(long, value_enum)]
    role: Role,
    /// iceoryx2 service prefix (both roles the same).
    #[arg(long, value_parser = prefix_of(64))]
    prefix: String,
    /// Run length [s].
    #[arg(long, default_value = "10", value_parser = number_in(0.001, 86_400.0))]
    seconds: f64,
    /// How pong waits for a ping, as timing.controller_wake.
    #[arg(long, value_enum, default_value_t = Wake::Waitset)]
    wake: Wake,
    /// Core of the ping process, -1 unpinned.
    #[arg(long, default_value = "-1", value_parser = int_in::<i32>(-1, 1023))]
    ping_core: i32,
    /// Core of the pong process, -1 unpinned.
    #[arg(long, default_value = "-1", value_parser = int_in::<i32>(-1, 1023))]
    pong_core: i32,
    /// SCHED_FIFO priority of ping; pong runs at N+1 like the controller
    /// above the plant (98 at most); 0 = normal scheduling.
    #[arg(long, default_value = "0", value_parser = int_in::<i32>(0, 98))]
    fifo_priority: i32,
    /// The round-trip distribution (.hgrm, values in us; ping only).
    #[arg(long)]
    out: Option<PathBuf>,
    /// A pong later than D us after the ping is a miss (timing.command_deadline).
    #[arg(long, default_value = "500", value_parser = number_in(1.0, 999.0))]
    deadline_us: f64,
    /// Pong busy-waits S us before each reply, as the controller's faults.stall.
    #[arg(long, default_value = "0", value_parser = number_in(0.0, 100_000.0))]
    pong_stall_us: f64,
    /// Start-up wait for the other role [s].
    #[arg(long, default_value = "10", value_parser = number_in(0.1, 3600.0))]
    peer_timeout: f64,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Role {
    Ping,
    Pong,
}

/// The trio's Ts.
const TS_NS: u64 = 1_000_000;
/// Lead time before tick 0: the pong finishes its real-time set-up
/// (mlockall prefaults the process) before the first ping.
const LEAD_NS: u64 = 100_000_000;

struct Opts {
    prefix: String,
    seconds: f64,
    wake: WakeMode,
    wake_name: String,
    ping_core: i32,
    pong_core: i32,
    fifo: i32,
    out: Option<PathBuf>,
    deadline_ns: u64,
    pong_stall_ns: u64,
    peer_timeout_ns: u64,
}

fn main() {
    let cli: Cli = rrr_bench::cli::parse(PROGRAM);
    let o = Opts {
        prefix: cli.prefix,
        seconds: cli.seconds,
        wake: cli.wake.mode(),
        wake_name: cli.wake.name().into(),
        ping_core: cli.ping_core,
        pong_core: cli.pong_core,
        fifo: cli.fifo_priority,
        out: cli.out,
        deadline_ns: (cli.deadline_us * 1000.0) as u64,
        pong_stall_ns: (cli.pong_stall_us * 1000.0) as u64,
        peer_timeout_ns: (cli.peer_timeout * 1e9) as u64,
    };
    if let Some(p) = &o.out {
        check_writable(PROGRAM, "--out", p);
    }
    rt::install_termination_handler();
    let r = match cli.role {
        Role::Ping => ping(&o),
        Role::Pong => pong(&o),
    };
    if let Err(e) = r {
        Exit::Runtime.exit(PROGRAM, e);
    }
}

fn rt_config(core: i32, fifo: i32) -> RtConfig {
    RtConfig {
        core,
        fifo_priority: fifo,
        mlockall: true,
    }
}

/// This role's node and the trio's services under `--prefix`, opened as the
/// trio's processes open them.
fn open(o: &Opts, role: &str) -> Result<(Node<Svc>, Services), String> {
    let names = Names::new(&o.prefix);
    let node = transport::node(&names, role)?;
    let telemetry_buffer = rrr_common::Config::paper().services.telemetry_buffer;
    let services = Services::open(&node, &names, telemetry_buffer)?;
    Ok((node, services))
}

fn ping(o: &Opts) -> Result<(), String> {
    let (_node, sv) = open(o, "ping")?;
    let names = &sv.names;
    let ports = sv.plant_ports()?;
    let fd = transport::listener_fd(&ports.torque_event);
    rt::wait_for(
        &format!("pong connected to {}", names.torque()),
        o.peer_timeout_ns as f64 / 1e9,
        "--peer-timeout",
        || {
            sv.encoder.dynamic_config().number_of_subscribers() > 0
                && sv.torque.dynamic_config().number_of_publishers() > 0
        },
    )?;

    let (mut rtt, mut lateness, mut there, mut back) =
        (histogram(), histogram(), histogram(), histogram());
    let st = rt::setup(PROGRAM, &rt_config(o.ping_core, o.fifo));
    let samples = (o.seconds * 1e9 / TS_NS as f64).round().max(1.0) as u64;
    let (mut misses, mut late, mut answered) = (0u64, 0u64, 0u64);
    let mut alloc_base = alloc::count();
    let t0 = (now_ns() + LEAD_NS) / TS_NS * TS_NS;
    let mut ran = 0u64;
    for k in 0..samples {
        let ideal = t0 + k * TS_NS;
        if !sleep_until_ns(ideal) {
            break;
        }
        let woke = now_ns();
        record(&mut lateness, woke as i64 - ideal as i64);
        let publish_ns = now_ns();
        transport::send(
            &ports.encoder,
            EncoderMsg {
                k,
                tick_ns: ideal,
                publish_ns,
                ..Default::default()
            },
        );
        let _ = ports.encoder_event.notify();

        // The plant's await_command: drain, else ppoll until the deadline
        // (the plant's rule), with one last look when it passes.
        let deadline = command_deadline_ns(ideal, publish_ns, o.deadline_ns);
        let reply = loop {
            let _ = ports.torque_event.try_wait(|_| {});
            if let Some(m) = take_reply(&ports.torque, k, &mut late) {
                break Some(m);
            }
            if !wait_readable_until(fd, deadline) {
                let _ = ports.torque_event.try_wait(|_| {});
                break take_reply(&ports.torque, k, &mut late);
            }
        };
        // Judged as the plant's gate judges τ(k), by when it was taken. A
        // late reply is a miss, counted late and left out of the RTT, as
        // the trio reports a late command as none.
        match reply.map(|m| (m, now_ns())) {
            Some((_, recv_ns)) if arrived_late(recv_ns, deadline) => {
                misses += 1;
                late += 1;
            }
            Some((m, recv_ns)) => {
                answered += 1;
                record(&mut rtt, recv_ns as i64 - publish_ns as i64);
                record(&mut there, m.recv_ns as i64 - publish_ns as i64);
                record(&mut back, recv_ns as i64 - m.send_ns as i64);
            }
            None => misses += 1,
        }
        ran = k + 1;
        if k == 0 {
            // As the plant: after the warm-up tick, count the loop's heap use.
            alloc::arm();
            alloc_base = alloc::count();
        }
        if terminated() {
            break;
        }
    }
    let loop_allocations = alloc::count() - alloc_base;
    alloc::disarm();
    transport::send(
        &ports.encoder,
        EncoderMsg {
            k: ran,
            publish_ns: now_ns(),
            flags: FLAG_END_OF_RUN,
            ..Default::default()
        },
    );
    let _ = ports.encoder_event.notify();

    if let Some(p) = &o.out {
        write_hgrm(p, &rtt)?;
    }
    let out = PingResult {
        tool: PROGRAM.into(),
        role: "ping".into(),
        wake: o.wake_name.clone(),
        prefix: o.prefix.clone(),
        planned_samples: samples,
        deadline_ns: o.deadline_ns,
        measured: PingBaseline {
            rtt_ns: Percentiles::of(&rtt),
            tick_lateness_ns: Percentiles::of(&lateness),
            ping_to_pong_ns: Percentiles::of(&there),
            pong_to_ping_ns: Percentiles::of(&back),
            samples: ran,
            answered,
            deadline_misses: misses,
            late_replies: late,
            loop_allocations,
            rt: st,
        },
        pong_core: o.pong_core,
        pong_fifo_priority: if o.fifo > 0 { o.fifo + 1 } else { 0 },
    };
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
    if ran < samples {
        return Err(format!(
            "stopped by {} after {ran} of {samples} pings",
            rt::termination_signal().unwrap_or("signal")
        ));
    }
    Ok(())
}

/// Drain the replies: Some(the answer to ping k); answers to earlier pings
/// are late and counted (the plant's take_command).
#[inline]
fn take_reply(sub: &transport::Sub<TorqueMsg>, k: u64, late: &mut u64) -> Option<TorqueMsg> {
    let mut found = None;
    while let Some(m) = transport::take(sub) {
        if m.k == k {
            found = Some(m);
        } else if m.k < k {
            *late += 1;
        }
    }
    found
}

fn pong(o: &Opts) -> Result<(), String> {
    let (_node, sv) = open(o, "pong")?;
    let names = &sv.names;
    let ports = sv.controller_ports()?;
    rt::wait_for(
        &format!("ping publishing on {}", names.encoder()),
        o.peer_timeout_ns as f64 / 1e9,
        "--peer-timeout",
        || sv.encoder.dynamic_config().number_of_publishers() > 0,
    )?;
    let waitset = transport::waitset()?;
    let waker = Waker::new(&waitset, &ports.encoder_event, o.wake, WATCHDOG)?;
    let pong_rt = rt_config(o.pong_core, if o.fifo > 0 { o.fifo + 1 } else { 0 });
    let ping_watch = PeerWatch::start(names, "ping", &pong_rt)?;
    let st = rt::setup(PROGRAM, &pong_rt);

    let (mut answered, mut stale) = (0u64, 0u64);
    let mut expected = 0u64;
    let mut armed = false;
    let mut alloc_base = alloc::count();
    // The controller's loop, minus the control law and the telemetry.
    let served = transport::serve(
        &waker,
        &ports.encoder,
        &ping_watch,
        0,
        &mut 0,
        |m, recv_ns| {
            if m.k < expected {
                stale += 1;
                return;
            }
            // On a shared core it keeps the ping off the CPU, as a stalled
            // controller keeps the plant.
            rt::spin_until(recv_ns + o.pong_stall_ns);
            let send_ns = now_ns();
            transport::send(
                &ports.torque,
                TorqueMsg {
                    k: m.k,
                    recv_ns,
                    send_ns,
                    sample_publish_ns: m.publish_ns,
                    ..Default::default()
                },
            );
            let _ = ports.torque_event.notify();
            expected = m.k + 1;
            answered += 1;
            if !armed {
                armed = true;
                alloc::arm();
                alloc_base = alloc::count();
            }
        },
    );
    if served == Served::PeerLost {
        alloc::disarm();
        return Err(format!("the ping process is gone after {answered} answers"));
    }
    let ended = served != Served::Terminated;
    let loop_allocations = alloc::count() - alloc_base;
    alloc::disarm();
    let out = PongResult {
        tool: PROGRAM.into(),
        role: "pong".into(),
        wake: o.wake_name.clone(),
        answered,
        stale,
        finished: ended,
        loop_allocations,
        rt: st,
    };
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
    Ok(())
}
