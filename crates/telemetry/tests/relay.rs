//! The loop's side of telemetry and commands (`LoopLink`) allocates nothing while
//! samples flow to a subscriber and commands are answered, every sample arrives, and a
//! loop that does not answer gets its commands refused with a reason (and never executes
//! them later), and a stop gets through a flood of other commands.

use kraken_telemetry::TelemetrySample;
use kraken_telemetry::ipc::{
    CommandClient, CommandKind, CommandReply, MAX_CLIENTS, OperatorCommand, Relay, TelemetrySubscriber,
};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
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
    let (relay, mut link) = Relay::spawn(&name, |_, _| {}).unwrap();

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
    let (relay, mut link) = Relay::spawn(&name, |_, _| {}).unwrap();
    let mut client = CommandClient::create(&name).unwrap();
    let reply = client.send(&OperatorCommand::tare(), Duration::from_secs(3)).unwrap();
    assert!(!reply.is_accepted());
    assert!(reply.reason().contains("did not answer"), "{reply}");
    // Regression: the stale request reached the loop later and was executed although its
    // client had been told it was refused. Now the loop never sees it; the next command
    // gets its own answer.
    let answer = std::thread::spawn(move || {
        let mut seen = Vec::new();
        for _ in 0..2_000 {
            link.poll_commands(|c| {
                seen.push(c.kind());
                CommandReply::accepted()
            });
            std::thread::sleep(Duration::from_millis(1));
        }
        seen
    });
    let reply = client.send(&OperatorCommand::set_stiffness(2.0), Duration::from_secs(3)).unwrap();
    assert!(reply.is_accepted(), "{reply}");
    let seen = answer.join().unwrap();
    assert_eq!(seen, [Some(CommandKind::SetStiffness)], "the refused tare was never executed");
    let stats = relay.finish();
    assert_eq!((stats.timed_out, stats.answered), (1, 1));
}

/// Clients filling the command service (every client slot taken, each sending as fast as
/// it can) do not keep a stop out: it has its own service, which the relay serves first,
/// and its own lane into the loop, answered first.
#[test]
fn a_flood_of_commands_does_not_keep_a_stop_out() {
    let name = instance("relay-flood");
    let verdicts = Arc::new(Mutex::new(Vec::new()));
    let (relay, mut link) = {
        let verdicts = Arc::clone(&verdicts);
        Relay::spawn(&name, move |req, reply| {
            verdicts.lock().unwrap().push((req.command.kind(), req.client().to_owned(), reply.is_accepted()));
        })
        .unwrap()
    };
    let done = Arc::new(AtomicBool::new(false));
    // The loop: one look a cycle at 500 Hz.
    let stops = Arc::new(AtomicU64::new(0));
    let looping = {
        let (done, stops) = (Arc::clone(&done), Arc::clone(&stops));
        std::thread::spawn(move || {
            let mut handled = 0;
            while !done.load(Ordering::Relaxed) {
                handled += link.poll_commands(|c| {
                    if c.kind() == Some(CommandKind::Stop) {
                        stops.fetch_add(1, Ordering::Relaxed);
                    }
                    CommandReply::accepted()
                });
                std::thread::sleep(Duration::from_millis(2));
            }
            handled
        })
    };
    let (ready_tx, ready) = mpsc::channel();
    let flooders: Vec<_> = (0..MAX_CLIENTS)
        .map(|i| {
            let (name, done, ready_tx) = (name.clone(), Arc::clone(&done), ready_tx.clone());
            std::thread::spawn(move || {
                let mut client = CommandClient::create(&name).unwrap().named(&format!("flood-{i}"));
                ready_tx.send(()).unwrap();
                let mut accepted = 0;
                while !done.load(Ordering::Relaxed) {
                    if client
                        .send(&OperatorCommand::set_stiffness(1.0), Duration::from_millis(50))
                        .is_ok_and(|r| r.is_accepted())
                    {
                        accepted += 1;
                    }
                }
                accepted
            })
        })
        .collect();
    for _ in 0..MAX_CLIENTS {
        ready.recv().unwrap();
    }
    // The command service is full: no other client gets in.
    let err = CommandClient::create(&name).unwrap_err();
    assert!(err.to_string().contains("client"), "{err}");
    std::thread::sleep(Duration::from_millis(200));

    let mut stopper = CommandClient::create_stop(&name).unwrap().named("operator");
    let reply = stopper.send(&OperatorCommand::stop(), Duration::from_secs(2)).unwrap();
    assert!(reply.is_accepted(), "{reply}");
    assert_eq!(stops.load(Ordering::Relaxed), 1, "the loop executed the stop");
    // The stop path takes nothing else.
    let reply = stopper.send(&OperatorCommand::tare(), Duration::from_secs(2)).unwrap();
    assert!(reply.reason().contains("stop only"), "{reply}");

    done.store(true, Ordering::Relaxed);
    let accepted: u32 = flooders.into_iter().map(|f| f.join().unwrap()).sum();
    let handled = looping.join().unwrap();
    relay.finish();
    assert!(accepted > 10, "the flood was real: {accepted} commands accepted");
    assert!(handled as u32 > accepted, "the loop saw the flood and the stop");
    let verdicts = verdicts.lock().unwrap();
    assert!(
        verdicts.contains(&(Some(CommandKind::Stop), "operator".to_owned(), true)),
        "the relay reports who sent the stop"
    );
}
