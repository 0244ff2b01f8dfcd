//! Telemetry and operator commands off the 500 Hz thread.
//!
//! iceoryx2 0.10 allocates inside every `publish` and every answered request (see
//! [`TelemetryPublisher::publish`]), and an allocation can take the allocator's lock. The
//! loop therefore never touches iceoryx2: it hands samples to a relay thread through a
//! lock-free ring and wakes it ([`LoopLink::publish`]), and answers the commands the relay
//! thread queues for it ([`LoopLink::poll_commands`]). Neither allocates nor waits.
//!
//! ```text
//!  500 Hz loop                          relay thread                    other processes
//!  LoopLink::publish --ring + unpark--> TelemetryPublisher::publish --> subscribers
//!  LoopLink::poll_commands <--ring----- CommandServer::poll <---------- CommandClient
//!           verdict ---------ring-----> (request answered)
//! ```
//!
//! A full sample ring drops the sample and counts it ([`LoopLink::dropped`]); a command the
//! loop has not answered within [`REPLY_TIMEOUT`] is refused with that reason, and its
//! late verdict is discarded.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

use super::{CommandReply, CommandServer, IpcError, OperatorCommand, TelemetryPublisher};
use crate::TelemetrySample;

/// Samples the loop may be ahead of the relay thread (about 2 s at 500 Hz).
pub const SAMPLE_RING: usize = 1024;

/// Commands queued for the loop at once.
const COMMAND_RING: usize = 16;

/// How long the relay waits for the loop's verdict on a command.
pub const REPLY_TIMEOUT: Duration = Duration::from_millis(500);

/// How often the relay thread looks for commands when no sample wakes it.
const IDLE_POLL: Duration = Duration::from_millis(1);

#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    published: AtomicU64,
    lost: AtomicU64,
    answered: AtomicU64,
    timed_out: AtomicU64,
}

/// The loop's end: push samples, answer commands. Allocation-free and non-blocking.
#[derive(Debug)]
pub struct LoopLink {
    samples: rtrb::Producer<TelemetrySample>,
    requests: rtrb::Consumer<(u64, OperatorCommand)>,
    replies: rtrb::Producer<(u64, CommandReply)>,
    relay: Thread,
    dropped: u64,
}

impl LoopLink {
    /// Hand `sample` to the relay thread and wake it; `false` (and counted) if the ring is
    /// full because the relay thread has fallen behind.
    pub fn publish(&mut self, sample: &TelemetrySample) -> bool {
        let ok = self.samples.push(*sample).is_ok();
        if !ok {
            self.dropped += 1;
        }
        self.relay.unpark();
        ok
    }

    /// Answer every command the relay thread has queued with `handle`'s verdict; returns
    /// how many.
    pub fn poll_commands(&mut self, mut handle: impl FnMut(&OperatorCommand) -> CommandReply) -> usize {
        let mut n = 0;
        while let Ok((id, command)) = self.requests.pop() {
            // The reply ring is as large as the request ring and the relay waits for each
            // verdict before queueing the next command, so this push has room.
            let _ = self.replies.push((id, handle(&command)));
            n += 1;
        }
        n
    }

    /// Samples dropped because the ring to the relay thread was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// What the relay thread did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RelayStats {
    /// Samples published.
    pub published: u64,
    /// Samples the publisher could not deliver ([`TelemetryPublisher::lost`]).
    pub lost: u64,
    /// Commands answered by the loop.
    pub answered: u64,
    /// Commands refused because the loop did not answer in time.
    pub timed_out: u64,
}

/// The relay thread's owner.
#[derive(Debug)]
pub struct Relay {
    thread: Option<JoinHandle<()>>,
    shared: Arc<Shared>,
}

impl Relay {
    /// Create `instance`'s telemetry publisher and command server (errors surface here,
    /// before the loop starts) and start the relay thread.
    ///
    /// # Errors
    /// As [`TelemetryPublisher::create`] and [`CommandServer::create`]; [`IpcError::Node`]
    /// if the thread cannot be spawned.
    pub fn spawn(instance: &str) -> Result<(Relay, LoopLink), IpcError> {
        let publisher = TelemetryPublisher::create(instance)?;
        let server = CommandServer::create(instance)?;
        let (samples, sample_rx) = rtrb::RingBuffer::new(SAMPLE_RING);
        let (request_tx, requests) = rtrb::RingBuffer::new(COMMAND_RING);
        let (replies, reply_rx) = rtrb::RingBuffer::new(COMMAND_RING);
        let shared = Arc::new(Shared::default());
        let worker = Worker {
            publisher,
            server,
            samples: sample_rx,
            requests: request_tx,
            replies: reply_rx,
            next_id: 0,
        };
        let thread_shared = Arc::clone(&shared);
        let thread = thread::Builder::new()
            .name("kraken-telemetry".into())
            .spawn(move || worker.run(&thread_shared))
            .map_err(|e| IpcError::Node(format!("cannot start the telemetry relay thread: {e}")))?;
        let link = LoopLink { samples, requests, replies, relay: thread.thread().clone(), dropped: 0 };
        Ok((Relay { thread: Some(thread), shared }, link))
    }

    /// The counts so far.
    pub fn stats(&self) -> RelayStats {
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        RelayStats {
            published: load(&self.shared.published),
            lost: load(&self.shared.lost),
            answered: load(&self.shared.answered),
            timed_out: load(&self.shared.timed_out),
        }
    }

    /// Publish what the loop handed over, stop the thread and return the counts.
    pub fn finish(mut self) -> RelayStats {
        self.stop();
        self.stats()
    }

    fn stop(&mut self) {
        if let Some(thread) = self.thread.take() {
            self.shared.stop.store(true, Ordering::Release);
            thread.thread().unpark();
            // NOTE: a panic in the relay thread only loses telemetry; the counts say so.
            let _ = thread.join();
        }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Worker {
    publisher: TelemetryPublisher,
    server: CommandServer,
    samples: rtrb::Consumer<TelemetrySample>,
    requests: rtrb::Producer<(u64, OperatorCommand)>,
    replies: rtrb::Consumer<(u64, CommandReply)>,
    next_id: u64,
}

impl Worker {
    fn drain(
        samples: &mut rtrb::Consumer<TelemetrySample>,
        publisher: &mut TelemetryPublisher,
        shared: &Shared,
    ) {
        while let Ok(s) = samples.pop() {
            if publisher.publish(&s).is_ok() {
                shared.published.fetch_add(1, Ordering::Relaxed);
            }
        }
        shared.lost.store(publisher.lost(), Ordering::Relaxed);
    }

    fn run(mut self, shared: &Shared) {
        loop {
            let stopping = shared.stop.load(Ordering::Acquire);
            Self::drain(&mut self.samples, &mut self.publisher, shared);
            if stopping {
                break;
            }
            let Self { publisher, server, samples, requests, replies, next_id } = &mut self;
            // A receive or reply error leaves the request queued for the next round.
            let _ = server.poll(|command| {
                *next_id += 1;
                let id = *next_id;
                if requests.push((id, *command)).is_err() {
                    return CommandReply::refused("the controller's command queue is full");
                }
                let deadline = Instant::now() + REPLY_TIMEOUT;
                loop {
                    while let Ok((got, reply)) = replies.pop() {
                        if got == id {
                            shared.answered.fetch_add(1, Ordering::Relaxed);
                            return reply;
                        }
                        // A verdict that came after its request timed out: dropped.
                    }
                    let now = Instant::now();
                    if now >= deadline || shared.stop.load(Ordering::Acquire) {
                        shared.timed_out.fetch_add(1, Ordering::Relaxed);
                        return CommandReply::refused("the controller did not answer within 0.5 s");
                    }
                    // Keep the telemetry flowing while the loop decides.
                    Self::drain(samples, publisher, shared);
                    thread::park_timeout((deadline - now).min(IDLE_POLL));
                }
            });
            thread::park_timeout(IDLE_POLL);
        }
    }
}
