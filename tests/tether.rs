//! The bridge over a tether-like link. kraken-ctl and `host-cli bridge` run in one network
//! namespace (the ROV's bottle), the topside `host-cli` in another, and the two are joined
//! by a point-to-point link that delays every packet 20 ms each way and loses 1 % of them
//! at random.
//!
//! The usual tool for such a link is a veth pair with netem; this test does not depend on
//! sch_netem (this project's CI machines' kernels have none): it makes the link itself, a
//! TUN device in each namespace and this process between them, reading every IP packet one
//! side sends and writing it to the other side 20 ms later, unless it drops it. The unit is
//! the packet, as with netem, so TCP sees real loss and retransmits.
//!
//! It needs root (namespaces, TUN devices), `ip` (iproute2) and /dev/net/tun, as this
//! project's CI machines have: without them it fails saying which is missing (it never
//! passes without running).

mod common;

use common::{host_cli, secret};
use std::collections::VecDeque;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// One-way delay of the emulated tether.
const DELAY: Duration = Duration::from_millis(20);
/// Packets lost, per million.
const LOSS_PPM: u64 = 10_000;
/// The ROV's and the topside's addresses on the tether.
const ROV: &str = "10.77.0.1";
const TOPSIDE: &str = "10.77.0.2";

/// `ip ...`, its success.
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("cannot run ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

/// A TUN device (IP packets, no packet information header), open.
#[allow(unsafe_code)] // open(2) and the TUNSETIFF ioctl
fn open_tun(name: &str) -> Result<OwnedFd, String> {
    const TUNSETIFF: libc::c_ulong = 0x4004_54ca;
    #[repr(C)]
    struct IfReq {
        name: [u8; libc::IFNAMSIZ],
        flags: libc::c_short,
        _pad: [u8; 22],
    }
    let path = c"/dev/net/tun";
    // SAFETY: a valid C string; the descriptor is owned below.
    let fd = unsafe { libc::open(path.as_ptr(), libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC) };
    if fd < 0 {
        return Err(format!("cannot open /dev/net/tun: {}", std::io::Error::last_os_error()));
    }
    // SAFETY: `fd` was just opened and is owned by nothing else.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    let mut req = IfReq {
        name: [0; libc::IFNAMSIZ],
        flags: (libc::IFF_TUN | libc::IFF_NO_PI) as libc::c_short,
        _pad: [0; 22],
    };
    req.name[..name.len()].copy_from_slice(name.as_bytes());
    // SAFETY: TUNSETIFF reads and writes a `struct ifreq`, which `IfReq` lays out.
    if unsafe { libc::ioctl(fd.as_raw_fd(), TUNSETIFF as _, &mut req) } < 0 {
        return Err(format!("TUNSETIFF {name}: {}", std::io::Error::last_os_error()));
    }
    Ok(fd)
}

/// What the link did to the packets of one direction.
#[derive(Default)]
struct Counts {
    forwarded: AtomicU64,
    dropped: AtomicU64,
}

/// One direction of the link: packets read from `from` are written to `to` after
/// [`DELAY`], but [`LOSS_PPM`] of them (and, after `outage_on` first appears in a packet,
/// every packet for `outage`), until `stop`.
struct Direction {
    from: OwnedFd,
    to: Arc<OwnedFd>,
    seed: u64,
    outage_on: Option<&'static [u8]>,
    outage: Duration,
    counts: Arc<Counts>,
    outages: Arc<AtomicU64>,
}

impl Direction {
    #[allow(unsafe_code)] // read(2), write(2) and poll(2) on the TUN devices
    fn run(self, stop: Arc<AtomicBool>) {
        let mut rng = self.seed;
        let mut queue: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
        let mut buf = vec![0u8; 65_536];
        let mut outage_until: Option<Instant> = None;
        let mut outage_done = false;
        while !stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            while queue.front().is_some_and(|(due, _)| *due <= now) {
                let (_, packet) = queue.pop_front().expect("just seen");
                // SAFETY: writes `packet.len()` bytes from a live buffer.
                unsafe { libc::write(self.to.as_raw_fd(), packet.as_ptr().cast(), packet.len()) };
                self.counts.forwarded.fetch_add(1, Ordering::Relaxed);
            }
            let wait =
                queue.front().map_or(Duration::from_millis(5), |(due, _)| due.saturating_duration_since(now));
            let mut pfd = libc::pollfd { fd: self.from.as_raw_fd(), events: libc::POLLIN, revents: 0 };
            let ms = wait.as_millis().clamp(0, 5) as libc::c_int;
            // SAFETY: one valid pollfd.
            if unsafe { libc::poll(&mut pfd, 1, ms) } <= 0 {
                continue;
            }
            loop {
                // SAFETY: reads into a live buffer of its length.
                let n = unsafe { libc::read(self.from.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
                if n <= 0 {
                    break;
                }
                let packet = &buf[..n as usize];
                let now = Instant::now();
                if let (Some(marker), false) = (self.outage_on, outage_done)
                    && outage_until.is_none()
                    && packet.windows(marker.len()).any(|w| w == marker)
                {
                    outage_until = Some(now + self.outage);
                    self.outages.fetch_add(1, Ordering::Relaxed);
                }
                if let Some(until) = outage_until {
                    if now < until {
                        self.counts.dropped.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    outage_until = None;
                    outage_done = true;
                }
                // xorshift64*: a fixed seed, the same drops in every run of the same traffic.
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                if rng % 1_000_000 < LOSS_PPM {
                    self.counts.dropped.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
                queue.push_back((now + DELAY, packet.to_vec()));
            }
        }
    }
}

/// Two namespaces joined by the emulated tether; removed when dropped.
struct Tether {
    rov: String,
    topside: String,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    /// Packets of the ROV to topside direction, and of topside to the ROV.
    down: Arc<Counts>,
    up: Arc<Counts>,
    /// How many outages the up direction's marker started.
    outages: Arc<AtomicU64>,
}

impl Tether {
    /// Make it; `Err` says why it cannot be made here. The up direction (topside to ROV)
    /// goes dark for `outage` the first time a packet carries `outage_on`.
    #[allow(unsafe_code)] // geteuid(2)
    fn new(outage_on: &'static [u8], outage: Duration) -> Result<Self, String> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err("not root (network namespaces and TUN devices need it)".into());
        }
        let id = std::process::id();
        let (rov, topside) = (format!("krk{id}r"), format!("krk{id}t"));
        let _ = ip(&["netns", "del", &rov]);
        let _ = ip(&["netns", "del", &topside]);
        ip(&["netns", "add", &rov])?;
        let mut t = Self {
            rov: rov.clone(),
            topside: topside.clone(),
            stop: Arc::new(AtomicBool::new(false)),
            threads: Vec::new(),
            down: Arc::default(),
            up: Arc::default(),
            outages: Arc::default(),
        };
        ip(&["netns", "add", &topside])?;
        let tun_rov = open_tun(&rov)?;
        let tun_top = open_tun(&topside)?;
        for (dev, ns, me, peer) in [(&rov, &rov, ROV, TOPSIDE), (&topside, &topside, TOPSIDE, ROV)] {
            ip(&["link", "set", dev, "netns", ns])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
            ip(&["-n", ns, "addr", "add", me, "peer", peer, "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
        }
        let dup = |fd: &OwnedFd| fd.try_clone().map_err(|e| format!("dup: {e}"));
        let directions = [
            Direction {
                from: dup(&tun_rov)?,
                to: Arc::new(dup(&tun_top)?),
                seed: 0x9e37_79b9_7f4a_7c15,
                outage_on: None,
                outage: Duration::ZERO,
                counts: Arc::clone(&t.down),
                outages: Arc::clone(&t.outages),
            },
            Direction {
                from: tun_top,
                to: Arc::new(tun_rov),
                seed: 0xd1b5_4a32_d192_ed03,
                outage_on: Some(outage_on),
                outage,
                counts: Arc::clone(&t.up),
                outages: Arc::clone(&t.outages),
            },
        ];
        for d in directions {
            let stop = Arc::clone(&t.stop);
            t.threads.push(std::thread::spawn(move || d.run(stop)));
        }
        Ok(t)
    }

    /// `program` in namespace `ns`.
    fn command(ns: &str, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(program);
        c
    }
}

impl Drop for Tether {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        let _ = ip(&["netns", "del", &self.rov]);
        let _ = ip(&["netns", "del", &self.topside]);
    }
}

/// The binary `host-cli` runs.
fn host_cli_path() -> std::path::PathBuf {
    std::path::PathBuf::from(host_cli().get_program())
}

/// Run `cmd` to its end: success, stdout, stderr.
fn run(mut cmd: Command) -> (bool, String, String) {
    common::run(&mut cmd)
}

/// A topic's line in record's link report: messages, lost, latency median and p99 (ms).
fn link_line(report: &str, topic: &str) -> (u64, u64, f64, f64) {
    let line = report
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{topic}:")))
        .unwrap_or_else(|| panic!("no {topic} in {report}"));
    let number = |after: &str| -> f64 {
        let rest = &line[line.find(after).unwrap_or_else(|| panic!("{line}")) + after.len()..];
        rest.split([' ', ',']).find(|w| !w.is_empty()).unwrap().parse().unwrap_or_else(|_| panic!("{line}"))
    };
    (number(": ") as u64, number("messages, ") as u64, number("median "), number("p99 "))
}

#[test]
fn over_a_lossy_delayed_tether_telemetry_arrives_and_each_command_runs_once() {
    // A command's request first seen on the link starts a 1.5 s outage: the client's
    // first attempt goes unanswered, it asks again under the same id, and the bridge must
    // answer the second from its memory instead of sending the command twice.
    let tether = Tether::new(b"\"timeout_ms\"", Duration::from_millis(1500)).unwrap_or_else(|why| {
        panic!(
            "the tether test cannot make its link here: {why} (it needs root, `ip` from iproute2 and \
             /dev/net/tun; it does not pass without running)"
        )
    });
    let dir = tempfile::tempdir().unwrap();
    let instance = format!("test-{}-tether", std::process::id());
    // The log in the test's directory, not the working directory's.
    let log = dir.path().join("run.mcap");
    let extra = format!("[log]\npath = \"{}\"\n[scenario]\nkind = \"hold\"\n", log.display());
    let cfg = common::live_config(dir.path(), &instance, &extra);
    let mut ctl = Tether::command(&tether.rov, &common::kraken_ctl());
    let ctl = ctl
        .arg("--config")
        .arg(&cfg)
        .args(["--duration", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let users = secret(dir.path(), "users", "pilot:deep-blue\n");
    let pilot = secret(dir.path(), "pilot", "pilot:deep-blue\n");
    let endpoint = format!("tcp/{ROV}:7447");
    let mut bridge = Tether::command(&tether.rov, &host_cli_path());
    let bridge: Child = bridge
        .args(["bridge", "--instance", &instance, "--timeout", "20", "--listen", &endpoint])
        .arg("--users")
        .arg(&users)
        .args(["--operator", "pilot", "--duration", "50"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let topside = |args: &[&str], timeout: &str| {
        let mut c = Tether::command(&tether.topside, &host_cli_path());
        c.args(args).args(["--instance", &instance, "--timeout", timeout, "--remote", &endpoint]);
        c.arg("--credentials").arg(&pilot);
        run(c)
    };

    // The hold scenario runs admittance once kraken-ctl has tared; until then a stiffness
    // is refused. The first request also meets the outage.
    let deadline = Instant::now() + Duration::from_secs(40);
    loop {
        let t0 = Instant::now();
        let (ok, stdout, stderr) = topside(&["set", "stiffness", "100"], "5");
        println!(
            "set stiffness 100 ({:.2} s): {}{}",
            t0.elapsed().as_secs_f64(),
            stdout.trim(),
            stderr.trim()
        );
        if ok {
            break;
        }
        assert!(Instant::now() < deadline, "never accepted: {stdout}{stderr}");
        std::thread::sleep(Duration::from_millis(300));
    }
    assert_eq!(tether.outages.load(Ordering::Relaxed), 1, "the first request started the outage");

    // Telemetry topside for 5 s: every message, its latency and loss per topic.
    let log = dir.path().join("topside.mcap");
    let mut rec = Tether::command(&tether.topside, &host_cli_path());
    rec.args(["record", "--duration", "5", "--timeout", "10", "--remote", &endpoint])
        .arg("--credentials")
        .arg(&pilot)
        .arg(&log);
    let (ok, report, stderr) = run(rec);
    assert!(ok, "{report}{stderr}");
    println!(
        "over the tether ({} ms each way, {} % loss):\n{report}",
        DELAY.as_millis(),
        LOSS_PPM as f64 / 1e4
    );
    for topic in ["/joint_states", "/joint_commands", "/base_wrench", "/external_wrench", "/kraken/cycle"] {
        let (received, lost, median, p99) = link_line(&report, topic);
        // TCP retransmits what the link drops: nothing is lost, the loss shows as latency.
        assert_eq!(lost, 0, "{topic}: {report}");
        assert!(received > 2000, "{topic}: {received} messages in 5 s");
        assert!((20.0..60.0).contains(&median), "{topic}: median {median} ms with a 20 ms link");
        assert!(p99 >= median, "{topic}");
    }
    let recorded = kraken_telemetry::log::read_log(&log).unwrap();
    let samples = recorded.samples();
    assert!(samples.windows(2).all(|w| w[1].cycle == w[0].cycle + 1), "a cycle missing topside");

    // Operator commands under the same loss: each applied exactly once.
    let values: Vec<u32> = (101..=130).collect();
    for v in &values {
        let (ok, stdout, stderr) = topside(&["set", "stiffness", &v.to_string()], "4");
        assert!(ok, "set stiffness {v}: {stdout}{stderr}");
    }

    let (up, down) = (&tether.up, &tether.down);
    println!(
        "the link: {} packets up ({} dropped), {} down ({} dropped)",
        up.forwarded.load(Ordering::Relaxed),
        up.dropped.load(Ordering::Relaxed),
        down.forwarded.load(Ordering::Relaxed),
        down.dropped.load(Ordering::Relaxed)
    );
    assert!(down.dropped.load(Ordering::Relaxed) > 0, "the link lost nothing");

    // kraken-ctl's account of what it was told: each stiffness once.
    let out = {
        let pid = nix::unistd::Pid::from_raw(bridge.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
        let b = bridge.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&b.stdout).into_owned();
        println!("{stdout}");
        assert!(b.status.success(), "{stdout}{}", String::from_utf8_lossy(&b.stderr));
        let pid = nix::unistd::Pid::from_raw(ctl.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
        (stdout, ctl.wait_with_output().unwrap())
    };
    let (bridge_out, ctl_out) = out;
    let ctl_err = String::from_utf8_lossy(&ctl_out.stderr);
    let accepted = |what: &str| {
        ctl_err
            .lines()
            .filter(|l| l.contains(&format!("{what} from ")) && l.ends_with("via zenoh: accepted"))
            .count()
    };
    assert_eq!(accepted("set stiffness 100"), 1, "{ctl_err}");
    for v in &values {
        assert_eq!(accepted(&format!("set stiffness {v}")), 1, "set stiffness {v}: {ctl_err}");
    }
    // The outage made the client ask again; the bridge answered the repeat without sending.
    let repeats: u64 = bridge_out
        .split(" repeats answered")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no count of repeats: {bridge_out}"));
    assert!(repeats >= 1, "{bridge_out}");
}
