//! The cycle's telemetry over an iceoryx2 publish-subscribe service.

use super::{
    Ipc, IpcError, MAX_SUBSCRIBERS, SUBSCRIBER_BUFFER, SharedNode, process_node, service_name,
    telemetry_service_name, validate_instance,
};
use crate::TelemetrySample;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{DegradationAction, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

type Factory = PubSubFactory<Ipc, TelemetrySample, ()>;

/// Open or create the telemetry service; every endpoint asks for the same QoS, so the
/// first one creates it and the others open it.
fn open_service(node: &SharedNode, name: &str) -> Result<Factory, IpcError> {
    let service = service_name(name)?;
    node.with(|node| {
        node.service_builder(&service)
            .publish_subscribe::<TelemetrySample>()
            // A full subscriber queue drops its oldest sample: the loop never waits.
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            // Samples are copied out and released at once.
            .subscriber_max_borrowed_samples(1)
            // Live data only: nothing is replayed to a late subscriber.
            .history_size(0)
            .max_subscribers(MAX_SUBSCRIBERS)
            // One controller per instance.
            .max_publishers(1)
            .open_or_create()
            .map_err(|e| IpcError::Service { service: name.to_owned(), detail: format!("{e:?}") })
    })
}

/// Publishes one [`TelemetrySample`] per cycle without blocking or allocating.
#[derive(Debug)]
pub struct TelemetryPublisher {
    publisher: Publisher<Ipc, TelemetrySample, ()>,
    service: Factory,
    published: u64,
    failed: u64,
    degraded: Arc<AtomicU64>,
    // Dropped last: the ports first.
    node: Arc<SharedNode>,
}

/// What one dead-node sweep did ([`TelemetryPublisher::cleanup_dead_nodes`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Cleanup {
    /// Nodes of dead processes whose ports and resources were removed.
    pub cleaned: u64,
    /// Dead nodes that could not be removed (another user's, or being removed elsewhere).
    pub failed: u64,
}

impl TelemetryPublisher {
    /// Create the publisher of `instance` (`"kraken/{instance}/telemetry"`); this is where
    /// memory is set up and allocated.
    ///
    /// # Errors
    /// [`IpcError::InvalidInstance`], [`IpcError::AlreadyOwned`] if the instance has a
    /// publisher, or the node, service or port could not be created.
    pub fn create(instance: &str) -> Result<Self, IpcError> {
        validate_instance(instance)?;
        let name = telemetry_service_name(instance);
        let node = process_node()?;
        let service = open_service(&node, &name)?;
        let degraded = Arc::new(AtomicU64::new(0));
        let counter = Arc::clone(&degraded);
        let publisher = service
            .publisher_builder()
            // With safe overflow this never waits; it also covers a service opened
            // from a config that has no safe overflow.
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(1)
            // Count a sample a corrupted or failed connection did not get; do not log
            // from the loop.
            .set_degradation_handler(move |_, _| {
                counter.fetch_add(1, Ordering::Relaxed);
                DegradationAction::Ignore
            })
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    IpcError::AlreadyOwned { service: name.clone(), port: "publisher" }
                }
                e => IpcError::Port { service: name.clone(), port: "publisher", detail: e.to_string() },
            })?;
        Ok(Self { publisher, service, published: 0, failed: 0, degraded, node })
    }

    /// Publish `sample` to every subscriber; never blocks (a full queue drops its oldest).
    ///
    /// NOTE: iceoryx2 0.10 allocates one 104-byte block per loaned sample (the sample's
    /// shared state, `MutexProtected::new` in `ChunkMutSharedState::new`) and frees it on
    /// send; there is no loan or send path without it, in any service type (the comment
    /// beside the ignored strict test in `tests/ipc.rs` has the details). Nothing else allocates while the set of
    /// subscribers stays the same; connecting a new subscriber maps its queue here.
    ///
    /// # Errors
    /// [`IpcError::Publish`] if no sample could be loaned or sent; the sample is counted
    /// as lost and the next call tries again.
    pub fn publish(&mut self, sample: &TelemetrySample) -> Result<(), IpcError> {
        let sent = self
            .publisher
            .loan_uninit()
            .map_err(SendError::from)
            .and_then(|s| s.write_payload(*sample).send());
        match sent {
            Ok(_) => {
                self.published += 1;
                Ok(())
            }
            Err(e) => {
                self.failed += 1;
                Err(IpcError::Publish(e))
            }
        }
    }

    /// Samples that could not be delivered, as far as the publisher can know: failed
    /// publishes and deliveries to broken connections. A slow subscriber's overwritten
    /// samples are invisible here (see [`TelemetrySubscriber::lost`]).
    pub fn lost(&self) -> u64 {
        self.failed + self.degraded.load(Ordering::Relaxed)
    }

    /// Samples published.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// Subscribers connected to the service now.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Remove what dead processes left registered (iceoryx2's dead-node cleanup, without
    /// waiting for a node another process is removing): a subscriber killed with SIGKILL
    /// keeps one of the [`super::MAX_SUBSCRIBERS`] slots and its queue until some process
    /// does this. Takes the node's lock and walks the node registry: not for the loop.
    pub fn cleanup_dead_nodes(&self) -> Cleanup {
        let state = self.node.with(|node| node.try_cleanup_dead_nodes());
        Cleanup { cleaned: state.cleanups, failed: state.failed_cleanups }
    }
}

/// Receives the telemetry of one instance.
#[derive(Debug)]
pub struct TelemetrySubscriber {
    subscriber: Subscriber<Ipc, TelemetrySample, ()>,
    service: Factory,
    received: u64,
    lost: u64,
    last_cycle: Option<u64>,
    _node: Arc<SharedNode>,
}

impl TelemetrySubscriber {
    /// Subscribe to the telemetry of `instance` with the largest queue
    /// ([`super::SUBSCRIBER_BUFFER`] samples); works before the publisher exists.
    ///
    /// # Errors
    /// [`IpcError::InvalidInstance`], or the node, service or port could not be created
    /// (e.g. [`super::MAX_SUBSCRIBERS`] already subscribe).
    pub fn create(instance: &str) -> Result<Self, IpcError> {
        Self::with_buffer(instance, SUBSCRIBER_BUFFER)
    }

    /// Subscribe with a queue of `buffer` samples (1 to [`super::SUBSCRIBER_BUFFER`]): a
    /// reader that falls further behind loses the oldest ones.
    ///
    /// # Errors
    /// As [`TelemetrySubscriber::create`].
    pub fn with_buffer(instance: &str, buffer: usize) -> Result<Self, IpcError> {
        validate_instance(instance)?;
        let name = telemetry_service_name(instance);
        let node = process_node()?;
        let service = open_service(&node, &name)?;
        let subscriber =
            service.subscriber_builder().buffer_size(buffer.clamp(1, SUBSCRIBER_BUFFER)).create().map_err(
                |e| IpcError::Port { service: name.clone(), port: "subscriber", detail: e.to_string() },
            )?;
        Ok(Self { subscriber, service, received: 0, lost: 0, last_cycle: None, _node: node })
    }

    /// Drain everything pending; return the newest sample, if any.
    ///
    /// # Errors
    /// [`IpcError::Receive`] if the connection to the publisher failed.
    pub fn latest(&mut self) -> Result<Option<TelemetrySample>, IpcError> {
        let mut newest = None;
        self.receive_all(|s| newest = Some(*s))?;
        Ok(newest)
    }

    /// Drain everything pending, calling `f` on each in order; returns how many.
    ///
    /// # Errors
    /// [`IpcError::Receive`] if the connection to the publisher failed; the samples
    /// before it were handed to `f`.
    pub fn receive_all(&mut self, mut f: impl FnMut(&TelemetrySample)) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(sample) = self.subscriber.receive().map_err(IpcError::Receive)? {
            let s = sample.payload();
            self.account(s.cycle);
            f(s);
            n += 1;
        }
        Ok(n)
    }

    fn account(&mut self, cycle: u64) {
        self.received += 1;
        if let Some(last) = self.last_cycle
            && cycle > last
        {
            self.lost += cycle - last - 1;
        }
        // A cycle number going back is a restarted controller: start counting anew.
        self.last_cycle = Some(cycle);
    }

    /// Samples received so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Samples this subscriber lost (gaps in the cycle numbers between received samples):
    /// the ones overwritten while it did not keep up.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Publishers connected to the service now (0: no kraken-ctl on this instance).
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// This subscriber's queue length.
    pub fn buffer_size(&self) -> usize {
        self.subscriber.buffer_size()
    }
}
