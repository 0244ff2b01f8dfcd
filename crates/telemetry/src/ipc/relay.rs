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
//!           verdict ---------ring-----> (request answered, on_verdict)
//!    (stops first) <---------ring------ CommandServer::poll (stop) <--- CommandClient (stop)
//! ```
//!
//! A full sample ring drops the sample and counts it ([`LoopLink::dropped`]). A command
//! the loop has not taken by its client's deadline or within [`REPLY_TIMEOUT`] is refused
//! with that reason and never executed: the loop claims a request (an atomic
//! compare-and-swap on its lane's claim) before it executes it, the relay before it gives
//! up on it, and only one of them can win. Stops come on a lane of their own, which the
//! loop answers first and the relay serves even while it waits on another command.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

use super::{
    CommandReply, CommandRequest, CommandServer, IpcError, OperatorCommand, TelemetryPublisher, monotonic_ns,
};
use crate::TelemetrySample;

/// Samples the loop may be ahead of the relay thread (about 2 s at 500 Hz).
pub const SAMPLE_RING: usize = 1024;

/// Commands queued for the loop at once, per path.
const COMMAND_RING: usize = 16;

/// How long the relay waits for the loop's verdict on a command.
pub const REPLY_TIMEOUT: Duration = Duration::from_millis(500);

/// How often the relay thread looks for commands when no sample wakes it.
const IDLE_POLL: Duration = Duration::from_millis(1);

/// How often the relay thread removes the nodes of dead processes (a monitor or recorder
/// killed with SIGKILL), freeing their subscriber slots.
pub const DEAD_NODE_SWEEP: Duration = Duration::from_secs(1);

/// Set in a lane's claim when the loop has taken the request of that id.
const TAKEN: u64 = 1 << 63;

/// A lane's claim when no request may be taken (the relay gave up on the last one).
const NONE: u64 = 0;

/// What the relay thread does with each verdict of the loop (kraken-ctl prints who sent
/// each accepted command); it runs on the relay thread, never in the loop.
pub type OnVerdict = Box<dyn FnMut(&CommandRequest, &CommandReply) + Send>;

#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    published: AtomicU64,
    lost: AtomicU64,
    answered: AtomicU64,
    timed_out: AtomicU64,
    dead_nodes_cleaned: AtomicU64,
    dead_nodes_failed: AtomicU64,
}

/// A request handed to the loop: its id in the lane, the command, and the time
/// ([`monotonic_ns`]) after which it must not be executed.
type Pending = (u64, OperatorCommand, u64);

/// The loop's end of one path (commands, or stop).
#[derive(Debug)]
struct LoopLane {
    requests: rtrb::Consumer<Pending>,
    replies: rtrb::Producer<(u64, CommandReply)>,
    /// The id of the request the relay waits for; the loop sets [`TAKEN`] in it before
    /// executing, the relay clears it when it gives up: exactly one of them wins.
    claim: Arc<AtomicU64>,
}

impl LoopLane {
    fn poll(&mut self, handle: &mut impl FnMut(&OperatorCommand) -> CommandReply) -> usize {
        let mut n = 0;
        while let Ok((id, command, deadline_ns)) = self.requests.pop() {
            let now = monotonic_ns();
            let reply = if now >= deadline_ns {
                CommandReply::expired(now - deadline_ns)
            } else if self.claim.compare_exchange(id, id | TAKEN, Ordering::AcqRel, Ordering::Acquire).is_ok()
            {
                n += 1;
                handle(&command)
            } else {
                // The relay gave up on it and has answered it already.
                continue;
            };
            // The reply ring is as large as the request ring and the relay waits for each
            // verdict before queueing the next command, so this push has room.
            let _ = self.replies.push((id, reply));
        }
        n
    }
}

/// The relay's end of one path.
#[derive(Debug)]
struct RelayLane {
    requests: rtrb::Producer<Pending>,
    replies: rtrb::Consumer<(u64, CommandReply)>,
    claim: Arc<AtomicU64>,
    next_id: u64,
}

fn lanes() -> (RelayLane, LoopLane) {
    let (request_tx, requests) = rtrb::RingBuffer::new(COMMAND_RING);
    let (replies, reply_rx) = rtrb::RingBuffer::new(COMMAND_RING);
    let claim = Arc::new(AtomicU64::new(NONE));
    (
        RelayLane { requests: request_tx, replies: reply_rx, claim: Arc::clone(&claim), next_id: 0 },
        LoopLane { requests, replies, claim },
    )
}

impl RelayLane {
    /// Queue `req` for the loop and wait for its verdict, until the request's deadline or
    /// [`REPLY_TIMEOUT`], whichever is first; `meanwhile` runs between looks.
    fn ask(&mut self, req: &CommandRequest, shared: &Shared, mut meanwhile: impl FnMut()) -> CommandReply {
        self.next_id = (self.next_id + 1) % TAKEN;
        let id = self.next_id.max(1);
        self.next_id = id;
        let timeout_ns = u64::try_from(REPLY_TIMEOUT.as_nanos()).unwrap_or(u64::MAX);
        let own = monotonic_ns().saturating_add(timeout_ns);
        let client = if req.deadline_ns == 0 { u64::MAX } else { req.deadline_ns };
        let deadline = own.min(client);
        self.claim.store(id, Ordering::Release);
        if self.requests.push((id, req.command, deadline)).is_err() {
            self.claim.store(NONE, Ordering::Release);
            return CommandReply::refused("the controller's command queue is full");
        }
        loop {
            while let Ok((got, reply)) = self.replies.pop() {
                if got == id {
                    shared.answered.fetch_add(1, Ordering::Relaxed);
                    return reply;
                }
                // A verdict that came after its request timed out: dropped.
            }
            let now = monotonic_ns();
            if now >= deadline || shared.stop.load(Ordering::Acquire) {
                // Give up unless the loop has taken it: then its verdict is on its way.
                let taken =
                    self.claim.compare_exchange(id, NONE, Ordering::AcqRel, Ordering::Acquire).is_err();
                if !taken || shared.stop.load(Ordering::Acquire) {
                    shared.timed_out.fetch_add(1, Ordering::Relaxed);
                    return match req.late_ns(now) {
                        Some(late) => CommandReply::expired(late),
                        None => CommandReply::refused("the controller did not answer within 0.5 s"),
                    };
                }
            }
            meanwhile();
            // Past the deadline the verdict of a taken request is microseconds away.
            let left = Duration::from_nanos(deadline.saturating_sub(now)).max(Duration::from_micros(50));
            thread::park_timeout(left.min(IDLE_POLL));
        }
    }
}

/// The loop's end: push samples, answer commands. Allocation-free and non-blocking.
#[derive(Debug)]
pub struct LoopLink {
    samples: rtrb::Producer<TelemetrySample>,
    commands: LoopLane,
    stops: LoopLane,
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

    /// Answer every command the relay thread has queued with `handle`'s verdict, stops
    /// first; returns how many `handle` saw. A command past its deadline (its client has
    /// given up, or the relay has) is answered "expired" without `handle` seeing it.
    pub fn poll_commands(&mut self, mut handle: impl FnMut(&OperatorCommand) -> CommandReply) -> usize {
        self.stops.poll(&mut handle) + self.commands.poll(&mut handle)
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
    /// Nodes of dead processes the relay's sweeps removed (see [`DEAD_NODE_SWEEP`]).
    pub dead_nodes_cleaned: u64,
    /// Dead nodes a sweep could not remove.
    pub dead_nodes_failed: u64,
}

/// The relay thread's owner.
#[derive(Debug)]
pub struct Relay {
    thread: Option<JoinHandle<()>>,
    shared: Arc<Shared>,
}

impl Relay {
    /// Create `instance`'s telemetry publisher, command server and stop server (errors
    /// surface here, before the loop starts) and start the relay thread, which hands each
    /// verdict of the loop to `on_verdict`.
    ///
    /// # Errors
    /// As [`TelemetryPublisher::create`] and [`CommandServer::create`]; [`IpcError::Node`]
    /// if the thread cannot be spawned.
    pub fn spawn(
        instance: &str,
        on_verdict: impl FnMut(&CommandRequest, &CommandReply) + Send + 'static,
    ) -> Result<(Relay, LoopLink), IpcError> {
        let publisher = TelemetryPublisher::create(instance)?;
        let server = CommandServer::create(instance)?;
        let stop_server = CommandServer::create_stop(instance)?;
        let (samples, sample_rx) = rtrb::RingBuffer::new(SAMPLE_RING);
        let (commands, loop_commands) = lanes();
        let (stops, loop_stops) = lanes();
        let shared = Arc::new(Shared::default());
        let worker = Worker {
            publisher,
            server,
            stop_server,
            samples: sample_rx,
            commands,
            stops,
            on_verdict: Box::new(on_verdict),
        };
        let thread_shared = Arc::clone(&shared);
        let thread = thread::Builder::new()
            .name("kraken-telemetry".into())
            .spawn(move || worker.run(&thread_shared))
            .map_err(|e| IpcError::Node(format!("cannot start the telemetry relay thread: {e}")))?;
        let link = LoopLink {
            samples,
            commands: loop_commands,
            stops: loop_stops,
            relay: thread.thread().clone(),
            dropped: 0,
        };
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
            dead_nodes_cleaned: load(&self.shared.dead_nodes_cleaned),
            dead_nodes_failed: load(&self.shared.dead_nodes_failed),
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
    stop_server: CommandServer,
    samples: rtrb::Consumer<TelemetrySample>,
    commands: RelayLane,
    stops: RelayLane,
    on_verdict: OnVerdict,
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

    /// Hand every stop waiting on the stop path to the loop, each with its verdict.
    fn serve_stops(
        server: &mut CommandServer,
        lane: &mut RelayLane,
        on_verdict: &mut OnVerdict,
        shared: &Shared,
        mut meanwhile: impl FnMut(),
    ) {
        // A receive or reply error leaves the request queued for the next round.
        let _ = server.poll(|req| {
            let reply = lane.ask(req, shared, &mut meanwhile);
            on_verdict(req, &reply);
            reply
        });
    }

    /// Remove dead processes' nodes (their subscriber slots) and count them.
    fn sweep(publisher: &TelemetryPublisher, shared: &Shared) {
        let done = publisher.cleanup_dead_nodes();
        shared.dead_nodes_cleaned.fetch_add(done.cleaned, Ordering::Relaxed);
        shared.dead_nodes_failed.fetch_add(done.failed, Ordering::Relaxed);
    }

    fn run(mut self, shared: &Shared) {
        let mut next_sweep = Instant::now() + DEAD_NODE_SWEEP;
        loop {
            let stopping = shared.stop.load(Ordering::Acquire);
            Self::drain(&mut self.samples, &mut self.publisher, shared);
            if stopping {
                break;
            }
            let Self { publisher, server, stop_server, samples, commands, stops, on_verdict } = &mut self;
            Self::serve_stops(stop_server, stops, on_verdict, shared, || {
                Self::drain(samples, publisher, shared)
            });
            let _ = server.poll(|req| {
                // While the loop decides: keep the telemetry flowing, and let a stop
                // overtake the command.
                let reply = commands.ask(req, shared, || {
                    Self::drain(samples, publisher, shared);
                    Self::serve_stops(stop_server, stops, on_verdict, shared, || {});
                });
                on_verdict(req, &reply);
                reply
            });
            if Instant::now() >= next_sweep {
                Self::sweep(publisher, shared);
                next_sweep = Instant::now() + DEAD_NODE_SWEEP;
            }
            thread::park_timeout(IDLE_POLL);
        }
    }
}
