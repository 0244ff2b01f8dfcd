//! End-to-end telemetry latency (goal < 20 us) and publish cost (goal < 1 us): a paced
//! publisher stamps each sample just before `publish`, a subscriber in another thread
//! busy-polls and subtracts the stamp on receipt. Prints min / median / p99 / p99.9 / max.
//!
//! `cargo run --release -p kraken-telemetry --example ipc_latency -- [SAMPLES] [RATE_HZ]
//! [sleep|spin] [direct|relay]` (defaults 20 000 samples at 2 000 Hz, sleep, relay).
//! `relay` is what kraken-ctl does: the loop hands the sample to the relay thread
//! (`LoopLink::publish`, the cost shown) which publishes it; `direct` publishes from the
//! loop thread itself. `sleep` waits for each period like the control loop (the CPU may
//! idle, and a cold cache and wake-up show in the figures);
//! `spin` busy-waits, as a loop on an isolated core that never idles.

use kraken_telemetry::TelemetrySample;
use kraken_telemetry::ipc::{LoopLink, Relay, TelemetryPublisher, TelemetrySubscriber};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

const WARM_UP: u64 = 1_000;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let samples: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(20_000);
    let rate_hz: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(2_000.0);
    let spin = match args.next().as_deref() {
        None | Some("sleep") => false,
        Some("spin") => true,
        Some(other) => return Err(format!("wait mode {other:?}: sleep or spin").into()),
    };
    let relay = match args.next().as_deref() {
        None | Some("relay") => true,
        Some("direct") => false,
        Some(other) => return Err(format!("publish path {other:?}: direct or relay").into()),
    };
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let name = format!("latency-{}", std::process::id());
    let epoch = Instant::now();
    let stamp = move || epoch.elapsed().as_nanos() as u64;

    let done = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready) = mpsc::channel();
    let subscriber = {
        let (name, done) = (name.clone(), done.clone());
        std::thread::spawn(move || -> Result<(Vec<u64>, u64), String> {
            let mut sub = TelemetrySubscriber::create(&name).map_err(|e| e.to_string())?;
            let mut latency = Vec::with_capacity(samples as usize);
            ready_tx.send(()).map_err(|e| e.to_string())?;
            while !done.load(Ordering::Acquire) {
                sub.receive_all(|s| {
                    let now = stamp();
                    if s.cycle >= WARM_UP {
                        latency.push(now.saturating_sub(s.time_ns));
                    }
                })
                .map_err(|e| e.to_string())?;
            }
            sub.receive_all(|s| {
                let now = stamp();
                if s.cycle >= WARM_UP {
                    latency.push(now.saturating_sub(s.time_ns));
                }
            })
            .map_err(|e| e.to_string())?;
            Ok((latency, sub.lost()))
        })
    };
    ready.recv()?;

    enum Path {
        Direct(TelemetryPublisher),
        Relay(Relay, LoopLink),
    }
    let mut path = if relay {
        let (relay, link) = Relay::spawn(&name, |_, _| {})?;
        Path::Relay(relay, link)
    } else {
        Path::Direct(TelemetryPublisher::create(&name)?)
    };
    let mut sample = TelemetrySample { dof: 7, phase: 3, mode: 2, ..Default::default() };
    let mut cost = Vec::with_capacity(samples as usize);
    let mut next = Instant::now();
    for cycle in 0..WARM_UP + samples {
        next += period;
        // Sleep most of the period, spin the rest: the stamp is taken on time.
        if !spin
            && let Some(left) = next.checked_duration_since(Instant::now())
            && left > Duration::from_micros(200)
        {
            std::thread::sleep(left - Duration::from_micros(150));
        }
        while Instant::now() < next {
            std::hint::spin_loop();
        }
        sample.cycle = cycle;
        sample.time_ns = stamp();
        match &mut path {
            Path::Direct(p) => p.publish(&sample)?,
            Path::Relay(_, link) => {
                if !link.publish(&sample) {
                    return Err("the relay ring is full".into());
                }
            }
        }
        let spent = stamp() - sample.time_ns;
        if cycle >= WARM_UP {
            cost.push(spent);
        }
    }
    std::thread::sleep(Duration::from_millis(20));
    done.store(true, Ordering::Release);
    let (latency, lost) = subscriber.join().map_err(|_| "subscriber panicked")??;

    let publisher_lost = match path {
        Path::Direct(p) => p.lost(),
        Path::Relay(relay, link) => {
            let stats = relay.finish();
            stats.lost + link.dropped()
        }
    };
    let wait = if spin { "spinning" } else { "sleeping" };
    let via = if relay { "through the relay thread" } else { "from the loop thread" };
    println!(
        "{samples} samples at {rate_hz} Hz {via}, {wait} between them, {WARM_UP} warm-up samples not counted"
    );
    report("publish cost", cost);
    println!(
        "received {} of {samples}, subscriber lost {lost}, publisher lost {publisher_lost}",
        latency.len()
    );
    report("end-to-end latency", latency);
    Ok(())
}

fn report(what: &str, mut ns: Vec<u64>) {
    if ns.is_empty() {
        println!("{what}: no data");
        return;
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 * 1e-3;
    println!(
        "{what} [us]: min {:.2}  median {:.2}  p99 {:.2}  p99.9 {:.2}  max {:.2}",
        q(0.0),
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    );
}
