//! The base-regressor rows on a thread of their own: the reading thread (MCAP, alignment,
//! filter) hands each filtered sample over in batches, this thread turns it into its base
//! rows (and, with joint torques, their second filter pass) and feeds them to the
//! accumulator, whose QR updates run on a third thread. Reading, rows and QR then overlap
//! on two cores instead of the first two taking turns.
//!
//! Messages keep the order of the stream: a segment's post filter, its samples, its end.
//! Batches go back to the reading thread once emptied, so nothing is allocated per batch.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::time::{Duration, Instant};

use crate::accumulate::{Accumulator, ChannelColumns};
use crate::feeder::Feeder;
use crate::layout::{Channels, Layout};
use crate::rows::{Picked, RowModel};
use crate::signal::{BlockFilter, Filtered};
use crate::structure::BaseStructure;

/// Samples per batch handed to the rows thread.
const BATCH: usize = 1024;
/// Batches in flight: the filter emits its samples in bursts of one block (4096 samples or
/// more), between which the reading thread reads; the queue holds more than a burst, so
/// the rows thread works through one while the next is read (with a short queue the two
/// take turns instead).
const IN_FLIGHT: usize = 12;

/// What the reading thread sends.
enum Message {
    /// `BATCH` (or, before a segment boundary, fewer) samples of [`RowStage::width`] values.
    Samples(Vec<f64>),
    /// A segment starts; with joint torques, the second pass's filter for it (boxed: once
    /// per segment, and the message stays small).
    Segment(Option<Box<BlockFilter>>),
    /// The segment ends: the second pass emits what it still holds.
    EndSegment,
}

/// What the rows thread gives back at the end.
pub(crate) struct RowsDone {
    /// The accumulated least squares.
    pub acc: Accumulator,
    /// Samples that reached the least squares.
    pub emitted: u64,
    /// Samples the second filter pass used as its margins.
    pub unused_edges: u64,
    /// Time computing rows (and the second pass).
    pub regress: Duration,
    /// Time pushing rows into the accumulator (copies, and waiting for its QR thread).
    pub hand_off: Duration,
}

/// What the rows thread counts while it runs.
#[derive(Default)]
struct Tally {
    emitted: u64,
    unused_edges: u64,
    regress: Duration,
    hand_off: Duration,
}

/// The reading thread's end of the rows thread.
pub(crate) struct RowStage {
    dof: usize,
    count: usize,
    batch: Vec<f64>,
    worker: Feeder<Message, RowsDone>,
    free: Receiver<Vec<f64>>,
}

/// The rows thread's state.
struct Worker {
    model: Box<dyn RowModel>,
    layout: Layout,
    channels: Channels,
    structure: BaseStructure,
    /// The structure's leading columns, prepared for [`RowModel::wrench_base_rows`].
    picked: Picked,
    acc: Accumulator,
    post: Option<Box<BlockFilter>>,
    full: Vec<f64>,
    base: Vec<f64>,
    pair: Vec<f64>,
    tally: Tally,
    timed: bool,
}

impl RowStage {
    /// Start the rows thread for `model`'s rows of `channels`, reduced to `structure`'s
    /// base parameters, each channel's QR on `columns`; `timed` times its stages.
    ///
    /// # Panics
    /// If the operating system cannot start a thread.
    pub(crate) fn start(
        model: Box<dyn RowModel>,
        layout: Layout,
        channels: Channels,
        structure: BaseStructure,
        columns: ChannelColumns,
        timed: bool,
    ) -> Self {
        let (dof, p) = (model.dof(), structure.rank());
        let count = channels.count(dof);
        let width = 1 + 3 * dof + count;
        let (give_back, free) = sync_channel::<Vec<f64>>(IN_FLIGHT + 2);
        for _ in 0..IN_FLIGHT + 1 {
            give_back.send(Vec::with_capacity(BATCH * width)).expect("the receiver is here");
        }
        let worker = Worker {
            full: vec![0.0; count * layout.len()],
            base: vec![0.0; count * p],
            pair: Vec::with_capacity(count * (p + 1)),
            picked: Picked::new(&structure.independent),
            model,
            layout,
            channels,
            structure,
            acc: Accumulator::with_columns(columns),
            post: None,
            tally: Tally::default(),
            timed,
        };
        let worker =
            Feeder::spawn("identify-rows", IN_FLIGHT, move |messages| worker.run(messages, give_back, width));
        Self { dof, count, batch: Vec::with_capacity(BATCH * width), worker, free }
    }

    /// One filtered sample.
    pub(crate) fn push(&mut self, s: &Filtered<'_>) {
        self.batch.push(s.t);
        self.batch.extend_from_slice(&s.q[..self.dof]);
        self.batch.extend_from_slice(&s.qd[..self.dof]);
        self.batch.extend_from_slice(&s.qdd[..self.dof]);
        self.batch.extend_from_slice(&s.other[..self.count]);
        if self.batch.len() >= BATCH * (1 + 3 * self.dof + self.count) {
            self.flush();
        }
    }

    /// A segment starts (`post`: its second-pass filter, with joint torques).
    pub(crate) fn start_segment(&mut self, post: Option<BlockFilter>) {
        self.flush();
        self.send(Message::Segment(post.map(Box::new)));
    }

    /// The segment ends.
    pub(crate) fn end_segment(&mut self) {
        self.flush();
        self.send(Message::EndSegment);
    }

    /// Wait for the rows thread to finish what it was given.
    pub(crate) fn finish(mut self) -> RowsDone {
        self.flush();
        self.worker.finish()
    }

    fn flush(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let next = match self.free.recv() {
            Ok(buffer) => buffer,
            Err(_) => self.worker.failed(),
        };
        let full = std::mem::replace(&mut self.batch, next);
        self.send(Message::Samples(full));
    }

    fn send(&mut self, message: Message) {
        self.worker.send(message);
    }
}

impl Worker {
    fn run(mut self, messages: Receiver<Message>, give_back: SyncSender<Vec<f64>>, width: usize) -> RowsDone {
        let n = self.model.dof();
        for message in messages {
            match message {
                Message::Samples(mut batch) => {
                    for s in batch.chunks_exact(width) {
                        let (q, rest) = s[1..].split_at(n);
                        let (qd, rest) = rest.split_at(n);
                        let (qdd, other) = rest.split_at(n);
                        self.consume(s[0], q, qd, qdd, other);
                    }
                    batch.clear();
                    // The reading thread has stopped (finished or dropped): nothing to give back to.
                    if give_back.send(batch).is_err() {
                        break;
                    }
                }
                Message::Segment(post) => self.post = post,
                Message::EndSegment => {
                    if let Some(mut post) = self.post.take() {
                        post.finish(&mut |f| {
                            accumulate_filtered(&mut self.acc, &mut self.tally, self.timed, f.other)
                        });
                        self.tally.unused_edges += 2 * post.margin() as u64;
                    }
                }
            }
        }
        let Worker { acc, tally: Tally { emitted, unused_edges, regress, hand_off }, .. } = self;
        RowsDone { acc, emitted, unused_edges, regress, hand_off }
    }

    /// One filtered sample's base rows into the least squares (through the second pass
    /// with joint torques).
    fn consume(&mut self, t: f64, q: &[f64], qd: &[f64], qdd: &[f64], other: &[f64]) {
        let started = self.timed.then(Instant::now);
        let (layout, channels) = (self.layout, self.channels);
        let (cols, p) = (layout.len(), self.structure.rank());
        let count = channels.count(self.model.dof());
        if channels.torques {
            self.model.rows(&layout, channels, q, qd, qdd, &mut self.full);
            for c in 0..count {
                self.structure
                    .select(&self.full[c * cols..(c + 1) * cols], &mut self.base[c * p..(c + 1) * p]);
            }
        } else {
            // The base wrench alone: its base columns straight from the regressor.
            self.model.wrench_base_rows(&layout, &self.picked, q, qd, qdd, &mut self.base);
        }
        let Some(post) = self.post.as_mut() else {
            if let Some(t0) = started {
                self.tally.regress += t0.elapsed();
            }
            push(&mut self.acc, &mut self.tally, self.timed, &self.base, &other[..count]);
            return;
        };
        self.pair.clear();
        self.pair.extend_from_slice(&self.base[..count * p]);
        self.pair.extend_from_slice(&other[..count]);
        let (acc, tally, timed) = (&mut self.acc, &mut self.tally, self.timed);
        // The second pass's time is part of the rows' (the pushes inside it are not).
        let before = tally.hand_off;
        post.push(t, &self.pair, &mut |f| accumulate_filtered(acc, tally, timed, f.other));
        if let Some(t0) = started {
            tally.regress += t0.elapsed().saturating_sub(tally.hand_off - before);
        }
    }
}

/// `both` from the second pass: one sample's base rows, then its measurements.
fn accumulate_filtered(acc: &mut Accumulator, tally: &mut Tally, timed: bool, both: &[f64]) {
    let (rows, measured) = both.split_at(both.len() - acc.channels());
    push(acc, tally, timed, rows, measured);
}

/// One sample's base rows and measurements into the least squares.
fn push(acc: &mut Accumulator, tally: &mut Tally, timed: bool, rows: &[f64], measured: &[f64]) {
    let started = timed.then(Instant::now);
    acc.push(rows, measured);
    if let Some(t0) = started {
        tally.hand_off += t0.elapsed();
    }
    tally.emitted += 1;
}
