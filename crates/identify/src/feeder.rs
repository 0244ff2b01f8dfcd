//! A thread fed through a bounded queue, the plumbing the rows stage and the QR accumulator
//! share: messages in order, the thread's result when the queue closes, and a panic on the
//! thread passed on to the caller instead of lost.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// The caller's end of a worker thread.
pub(crate) struct Feeder<M, R> {
    to_worker: Option<SyncSender<M>>,
    worker: Option<JoinHandle<R>>,
}

impl<M, R> std::fmt::Debug for Feeder<M, R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Feeder").field("running", &self.worker.is_some()).finish()
    }
}

impl<M: Send + 'static, R: Send + 'static> Feeder<M, R> {
    /// Start `run` on a thread called `name`, reading a queue of `depth` messages.
    ///
    /// # Panics
    /// If the operating system cannot start a thread.
    pub(crate) fn spawn(
        name: &str,
        depth: usize,
        run: impl FnOnce(Receiver<M>) -> R + Send + 'static,
    ) -> Self {
        let (to_worker, messages) = sync_channel::<M>(depth);
        let worker = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || run(messages))
            .unwrap_or_else(|e| panic!("a thread for {name}: {e}"));
        Self { to_worker: Some(to_worker), worker: Some(worker) }
    }

    /// Queue a message (waits while the queue is full).
    pub(crate) fn send(&mut self, message: M) {
        let sent = self.to_worker.as_ref().map(|tx| tx.send(message));
        if !matches!(sent, Some(Ok(()))) {
            self.failed();
        }
    }

    /// Close the queue and wait for the thread's result.
    pub(crate) fn finish(&mut self) -> R {
        self.to_worker = None;
        match self.worker.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(panic)) => std::panic::resume_unwind(panic),
            None => unreachable!("finish runs once"),
        }
    }

    /// The thread ended early (its queue or a channel back from it is closed): it can only
    /// have panicked; pass its panic on.
    pub(crate) fn failed(&mut self) -> ! {
        self.to_worker = None;
        match self.worker.take().map(JoinHandle::join) {
            Some(Err(panic)) => std::panic::resume_unwind(panic),
            _ => unreachable!("a worker thread stopped without panicking"),
        }
    }

    /// Close the queue and hand the thread over (a test waits for it to end by itself).
    #[cfg(test)]
    pub(crate) fn detach(mut self) -> JoinHandle<R> {
        self.to_worker = None;
        self.worker.take().expect("running")
    }
}
