//! The loop's side of telemetry and commands (`LoopLink`) allocates nothing while
//! samples flow to a subscriber and commands are answered, every sample arrives, and a
//! loop that does not answer gets its commands refused with a reason.

use kraken_telemetry::TelemetrySample;
use kraken_telemetry::ipc::{CommandClient, CommandReply, OperatorCommand, Relay, TelemetrySubscriber};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

#[global_allocator]
static GLOBAL: kraken_testkit::CountingAllocator = kraken_testkit::CountingAllocator;

use kraken_testkit::allocations;

fn instance(test: &str) -> String {
    format!("test-{}-{test}", std::process::id())
}

fn sample(cycle: u64) -> TelemetrySample {
    TelemetrySample { cycle, time_ns: cycle * 2_000_000, dof: 2, ..TelemetrySample::default() }
}

#[test]
fn the_loop_side_allocates_nothing_and_every_sample_arrives() {
    let name = instance("relay-alloc");
    let mut sub = TelemetrySubscriber::create(&name).unwrap();
    let (relay, mut link) = Relay::spawn(&name).unwrap();

    // An operator sending commands all along, from another thread.
    let stop = Arc::new(AtomicBool::new(false));
    let (replies_tx, replies) = mpsc::channel();
    let client = {
        let (name, stop) = (name.clone(), Arc::clone(&stop));
        std::thread::spawn(move || {
            let mut client = CommandClient::create(&name).unwrap();
            while !stop.load(Ordering::Relaxed) {
                replies_tx.send(()).unwrap();
                let reply =
                    client.send(&OperatorCommand::set_stiffness(1.0), Duration::from_secs(2)).unwrap();
                assert!(reply.is_accepted(), "{reply}");
                std::thread::sleep(Duration::from_millis(5));
            }
        })
    };

    // The counter is live in this thread.
    let before = allocations();
    drop(std::hint::black_box(vec![0u8; 16]));
    assert!(allocations() > before);

    let (n, mut allocs, mut answered, mut received) = (3_000u64, 0, 0, 0u64);
    let t0 = Instant::now();
    for cycle in 0..n {
        let s = sample(cycle);
        let before = allocations();
        assert!(link.publish(&s));
        answered += link.poll_commands(|c| {
            assert_eq!(c.values().len(), 1);
            CommandReply::accepted()
        });
        allocs += allocations() - before;
        received += sub.receive_all(|got| assert_eq!(got.time_ns, got.cycle * 2_000_000)).unwrap() as u64;
        std::thread::sleep(Duration::from_micros(500));
    }
    stop.store(true, Ordering::Relaxed);
    // Keep answering until the client's last command is in.
    while !client.is_finished() {
        answered += link.poll_commands(|_| CommandReply::accepted());
        std::thread::sleep(Duration::from_millis(1));
    }
    client.join().unwrap();
    answered += link.poll_commands(|_| CommandReply::accepted());
    let stats = relay.finish();
    received += sub.receive_all(|_| {}).unwrap() as u64;
    let sent = replies.try_iter().count();
    assert_eq!(answered, sent, "every command sent was answered by the loop");
    println!("{n} cycles in {:?}: {answered} commands answered, {sent} sent", t0.elapsed());
    assert_eq!(allocs, 0, "the loop's side allocated {allocs} times in {n} cycles");
    assert!(answered > 10, "only {answered} commands answered");
    assert_eq!(stats.published, n);
    assert_eq!(received, n, "the subscriber got every sample");
    assert_eq!(link.dropped(), 0);
    assert_eq!(stats.timed_out, 0);
}

#[test]
fn a_loop_that_does_not_answer_gets_the_command_refused() {
    let name = instance("relay-timeout");
    let (relay, mut link) = Relay::spawn(&name).unwrap();
    let mut client = CommandClient::create(&name).unwrap();
    let reply = client.send(&OperatorCommand::tare(), Duration::from_secs(3)).unwrap();
    assert!(!reply.is_accepted());
    assert!(reply.reason().contains("did not answer"), "{reply}");
    // The stale request reaches the loop later; its verdict is discarded, and the next
    // command gets its own answer.
    let answer = std::thread::spawn(move || {
        for _ in 0..2_000 {
            link.poll_commands(|c| {
                if c.values().is_empty() { CommandReply::refused("second") } else { CommandReply::accepted() }
            });
            std::thread::sleep(Duration::from_millis(1));
        }
        link
    });
    let reply = client.send(&OperatorCommand::set_stiffness(2.0), Duration::from_secs(3)).unwrap();
    assert!(reply.is_accepted(), "{reply}");
    let _link = answer.join().unwrap();
    let stats = relay.finish();
    assert_eq!((stats.timed_out, stats.answered), (1, 1));
}
