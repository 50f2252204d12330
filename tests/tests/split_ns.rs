//! The two emulated hosts of `rrr-lab split` (scripts/split-ns.sh, root):
//! the link carries TCP and can be cut, shared memory is per side, and the
//! teardown leaves nothing, even beside a second run.

use std::fs::File;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use rrr_lab::launch::{run_bounded, Proc};
use rrr_lab::split::{split_ns, Hosts, Side};
use rrr_tests::{repo_root, serial};

const PORT: u16 = 7447;
const LIMIT: Duration = Duration::from_secs(30);

/// `f` on a thread inside netns `ns`: the sockets it makes are that namespace's.
fn in_netns<T: Send + 'static>(
    ns: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> std::thread::JoinHandle<T> {
    let file = File::open(format!("/run/netns/{ns}")).unwrap();
    std::thread::spawn(move || {
        // SAFETY: setns(2) on a descriptor we own; a network namespace
        // moves only the calling thread.
        let rc = unsafe { libc::setns(file.as_raw_fd(), libc::CLONE_NEWNET) };
        assert_eq!(rc, 0, "setns: {}", std::io::Error::last_os_error());
        f()
    })
}

/// A TCP server on the robot's side answering "ok" to every connection, until dropped.
struct Server(Arc<AtomicBool>);

impl Server {
    fn start(h: &Hosts) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (addr, s) = (addr(&h.robot_ip), stop.clone());
        let bound = in_netns(&h.robot_ns, move || {
            let l = TcpListener::bind(addr).unwrap();
            l.set_nonblocking(true).unwrap();
            l
        })
        .join()
        .unwrap();
        std::thread::spawn(move || {
            while !s.load(Ordering::Relaxed) {
                match bound.accept() {
                    Ok((mut c, _)) => drop(c.write_all(b"ok\n")),
                    Err(_) => std::thread::sleep(Duration::from_millis(10)),
                }
            }
        });
        Server(stop)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

fn addr(ip: &str) -> SocketAddr {
    format!("{ip}:{PORT}").parse().unwrap()
}

/// One connect to the robot's server within `timeout`: did it answer "ok"?
fn answers(ip: &str, timeout: Duration) -> bool {
    TcpStream::connect_timeout(&addr(ip), timeout).is_ok_and(|mut c| {
        let mut b = [0u8; 3];
        c.set_read_timeout(Some(timeout)).is_ok() && c.read_exact(&mut b).is_ok() && &b == b"ok\n"
    })
}

/// The operator reaches the robot's server (a few tries while the link comes up).
fn tcp_ok(h: &Hosts) -> bool {
    let ip = h.robot_ip.clone();
    in_netns(&h.operator_ns, move || {
        (0..30).any(|_| answers(&ip, Duration::from_secs(1)) || sleep_false())
    })
    .join()
    .unwrap()
}

fn sleep_false() -> bool {
    std::thread::sleep(Duration::from_millis(100));
    false
}

/// The shell `script` on `side` succeeds.
fn sh(h: &Hosts, side: Side, script: &str) -> bool {
    let mut cmd = h.enter(side, Command::new("sh").args(["-c", script]));
    run_bounded(&mut cmd, script, LIMIT).is_ok_and(|o| o.status.success())
}

/// Nothing of run `name` is left: netns, veth, run directory, mounts.
fn gone(name: &str) -> bool {
    let links = run_bounded(Command::new("ip").args(["-o", "link", "show"]), "ip", LIMIT).unwrap();
    let mounts = std::fs::read_to_string("/proc/self/mountinfo").unwrap();
    ["robot", "operator"]
        .iter()
        .all(|s| !std::path::Path::new(&format!("/run/netns/rrr-{name}-{s}")).exists())
        && !String::from_utf8_lossy(&links.stdout).contains(&format!("rs-{name}-"))
        && !std::path::Path::new(&format!("/run/rrr-split/{name}")).exists()
        && !mounts.contains(&format!("/run/rrr-split/{name}"))
        && !mounts.contains(&format!("/run/netns/rrr-{name}-"))
}

fn run_name(tag: &str) -> String {
    format!("{tag}{}", std::process::id())
        .chars()
        .take(10)
        .collect()
}

/// A long sleep on `side`, killed when dropped.
fn sleeper(h: &Hosts, side: Side) -> Proc {
    let child = h
        .enter(side, Command::new("sleep").arg("600"))
        .spawn()
        .unwrap();
    Proc::new("sleep", child)
}

/// No process is left in netns `ns`.
fn netns_empty(ns: &str) -> bool {
    let o = run_bounded(Command::new("ip").args(["netns", "pids", ns]), "ip", LIMIT).unwrap();
    o.status.success() && o.stdout.is_empty()
}

#[test]
fn one_run_carries_tcp_keeps_shm_per_side_cuts_its_link_and_leaves_nothing() {
    let _g = serial();
    let name = run_name("na");
    let mut h = Hosts::up(&name).unwrap();
    let server = Server::start(&h);
    assert!(tcp_ok(&h), "TCP operator -> robot {}", h.robot_ip);
    assert!(
        !answers(&h.robot_ip, Duration::from_secs(1)),
        "the host reached the robot"
    );
    assert!(sh(
        &h,
        Side::Robot,
        &format!("test -e /sys/class/net/rs-{name}-r")
    ));

    // Shared memory: per side, shared by every command on a side.
    let shm = format!("rrr-split-ns-{}", std::process::id());
    let host_file = format!("/dev/shm/{shm}.host");
    std::fs::write(&host_file, "host").unwrap();
    let (r, o) = (Side::Robot, Side::Operator);
    let tmpfs = |d: &str| format!("findmnt -n -o FSTYPE {d} | grep -qx tmpfs");
    // (side, a script that must succeed, what it shows), in order.
    let checks = [
        (
            r,
            format!("echo robot > /dev/shm/{shm} && echo robot > /tmp/iceoryx2/{shm}"),
            "the robot writes",
        ),
        (
            r,
            format!("grep -qx robot /dev/shm/{shm} && grep -qx robot /tmp/iceoryx2/{shm}"),
            "a second robot command sees it",
        ),
        (
            o,
            format!("! test -e /dev/shm/{shm} && ! test -e /tmp/iceoryx2/{shm}"),
            "the operator does not",
        ),
        (
            r,
            format!("! test -e {host_file}"),
            "the robot does not see the host's /dev/shm",
        ),
        (
            r,
            format!("{} && {}", tmpfs("/dev/shm"), tmpfs("/tmp/iceoryx2")),
            "both are tmpfs",
        ),
        (
            o,
            format!("echo operator > /dev/shm/{shm}"),
            "the operator writes its own",
        ),
        (
            r,
            format!("grep -qx robot /dev/shm/{shm}"),
            "which stays on its side",
        ),
    ];
    for (side, script, what) in &checks {
        assert!(sh(&h, *side, script), "{what}: {script}");
    }
    for f in [format!("/dev/shm/{shm}"), format!("/tmp/iceoryx2/{shm}")] {
        assert!(!std::path::Path::new(&f).exists(), "the host sees {f}");
    }
    std::fs::remove_file(&host_file).unwrap();

    // The link cut and restored.
    h.link(false).unwrap();
    let ip = h.robot_ip.clone();
    let cut = in_netns(&h.operator_ns, move || answers(&ip, Duration::from_secs(2)));
    assert!(!cut.join().unwrap(), "a connect over the cut link");
    h.link(true).unwrap();
    assert!(tcp_ok(&h), "TCP after the link came up again");

    // netem is optional: it applies where the kernel has it, else it is refused.
    let netem = split_ns(&["netem", &name, "20ms", "0ms", "0%"]);
    match split_ns(&["netem-available"]) {
        Ok(_) => assert!(netem.is_ok() && tcp_ok(&h), "{netem:?}"),
        Err(_) => assert!(netem.is_err()),
    }
    let probes = run_bounded(Command::new("ip").args(["netns", "list"]), "ip", LIMIT).unwrap();
    assert!(!String::from_utf8_lossy(&probes.stdout).contains("rrr-probe-"));

    // A command on a side is the process itself: killing it empties the side.
    drop(server);
    let mut p = sleeper(&h, Side::Robot);
    p.signal(libc::SIGTERM);
    p.wait(LIMIT);
    assert!(netns_empty(&h.robot_ns), "a process left in {}", h.robot_ns);

    // Teardown, with processes running on both sides.
    let _running = [sleeper(&h, Side::Robot), sleeper(&h, Side::Operator)];
    h.down().unwrap();
    assert!(gone(&name), "something of {name} is left");
    split_ns(&["down", &name]).expect("a second down is a no-op");
}

#[test]
fn two_runs_side_by_side_stay_apart_and_one_goes_without_the_other() {
    let _g = serial();
    let (na, nb) = (run_name("sa"), run_name("sb"));
    let a = Hosts::up(&na).unwrap();
    let _server_a = Server::start(&a);
    let shm = format!("rrr-split-ns-{}", std::process::id());
    assert!(sh(&a, Side::Robot, &format!("echo robot > /dev/shm/{shm}")));
    let mut b = Hosts::up(&nb).unwrap();
    for n in [&a.robot_ns, &a.operator_ns, &b.robot_ns, &b.operator_ns] {
        assert!(
            std::path::Path::new(&format!("/run/netns/{n}")).exists(),
            "{n}"
        );
    }
    let server_b = Server::start(&b);
    assert!(tcp_ok(&b), "TCP in run {nb}");
    assert!(sh(&b, Side::Robot, &format!("! test -e /dev/shm/{shm}")));
    drop(server_b);
    b.down().unwrap();
    assert!(gone(&nb), "something of {nb} is left");
    assert!(tcp_ok(&a), "run {na} after {nb} went");
    assert!(sh(
        &a,
        Side::Robot,
        &format!("grep -qx robot /dev/shm/{shm}")
    ));
}

#[test]
fn a_setup_that_fails_midway_undoes_what_it_made() {
    let name = run_name("f");
    let mut up = Command::new(repo_root().join("scripts/split-ns.sh"));
    up.args(["up", &name]).env("RRR_SPLIT_FAIL_MOUNT", "1");
    let o = run_bounded(&mut up, "split-ns.sh up", LIMIT).unwrap();
    assert!(!o.status.success());
    assert!(gone(&name), "a failed up left something of {name}");
}
