//! The port internals every endpoint and observer is made of:
//!
//! * [`Outbox`]: the publisher of one topic and the notifier of its wake-up
//!   event;
//! * [`Inbox`]: the subscriber of one topic and the listener ([`Wakeup`]) on
//!   its wake-up event, with the drain that refuses foreign layouts, the
//!   waits (a precise timed wait on the event, or a poll every
//!   [`POLL_INTERVAL`] for a topic without one) and the one-wait-per-mode
//!   [`Inbox::next`].
//!
//! The hot-path promises of [`endpoint`](super::endpoint) are kept here:
//! publish, receive and wait do not log and add no heap allocation of their
//! own; an error only clones an `Arc<str>`.

use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};

use super::setup::{open_event, open_pubsub};
use super::topics::{IpcNode, IpcService, ServiceNames, Topic, MAX_LOANS};
use crate::ipc::error::{CycleError, SetupError};
use crate::ipc::messages::Refusal;

/// Interval used by [`Observer::wait_drain`](super::Observer::wait_drain) on
/// services that have no wake-up event (telemetry): the subscriber is polled
/// this often.
pub const POLL_INTERVAL: Duration = Duration::from_millis(1);

/// Publisher (+ optional wake-up notifier) of one topic.
pub(super) struct Outbox<T: Topic> {
    publisher: Publisher<IpcService, T, ()>,
    notifier: Option<(Notifier<IpcService>, Arc<str>)>,
    service: Arc<str>,
}

impl<T: Topic> Outbox<T> {
    /// Creates the publisher of `T` and, when the topic has a wake-up event,
    /// its notifier. `owned` builds the error returned when the service
    /// already has its one publisher.
    pub(super) fn open(
        node: &IpcNode,
        names: &ServiceNames,
        owned: fn(Arc<str>) -> SetupError,
    ) -> Result<Self, SetupError> {
        let (factory, service) = open_pubsub::<T>(node, T::service_name(names))?;
        let publisher = factory
            .publisher_builder()
            .max_loaned_samples(MAX_LOANS)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|source| match source {
                PublisherCreateError::ExceedsMaxSupportedPublishers => owned(service.clone()),
                source => SetupError::CreatePublisher {
                    service: service.clone(),
                    source,
                },
            })?;
        let notifier = match T::event_name(names) {
            Some(event_name) => {
                let (event, event_service) = open_event(node, event_name)?;
                let notifier = event.notifier_builder().create().map_err(|source| {
                    SetupError::CreateNotifier {
                        service: event_service.clone(),
                        source,
                    }
                })?;
                Some((notifier, event_service))
            }
            None => None,
        };
        Ok(Self {
            publisher,
            notifier,
            service,
        })
    }

    /// Loans a sample, writes `msg` into shared memory in place, sends it and
    /// then signals the wake-up event. No logging; the only heap allocation is
    /// the one iceoryx2 0.10 makes inside `loan_uninit`.
    #[inline]
    pub(super) fn publish(&self, msg: &T) -> Result<(), CycleError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|source| CycleError::Loan {
                service: self.service.clone(),
                source,
            })?;
        sample
            .write_payload(*msg)
            .send()
            .map_err(|source| CycleError::Send {
                service: self.service.clone(),
                source,
            })?;
        if let Some((notifier, event_service)) = &self.notifier {
            notifier.notify().map_err(|source| CycleError::Notify {
                service: event_service.clone(),
                source,
            })?;
        }
        Ok(())
    }
}

/// Listener on a wake-up event service.
struct Wakeup {
    listener: Listener<IpcService>,
    /// The listener's socket, for waits with a precise timeout.
    fd: libc::c_int,
    service: Arc<str>,
}

impl Wakeup {
    /// Opens the event service `event_name` and creates its listener.
    fn open(node: &IpcNode, event_name: &str) -> Result<Self, SetupError> {
        let (event, service) = open_event(node, event_name)?;
        let listener =
            event
                .listener_builder()
                .create()
                .map_err(|source| SetupError::CreateListener {
                    service: service.clone(),
                    source,
                })?;
        // SAFETY: reading the descriptor's number; it stays valid as long as
        // the listener, which this struct owns.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(Self {
            listener,
            fd,
            service,
        })
    }

    /// The cycle error of a failed wait: a signal is [`CycleError::Interrupted`].
    #[inline]
    fn error(&self, source: ListenerWaitError) -> CycleError {
        match source {
            ListenerWaitError::InterruptSignal => CycleError::Interrupted {
                service: self.service.clone(),
            },
            source => CycleError::Wait {
                service: self.service.clone(),
                source,
            },
        }
    }

    /// Consumes pending notifications without blocking, so that a WaitSet
    /// attached to the listener does not fire again for drained messages.
    #[inline]
    fn consume(&self) -> Result<(), CycleError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(|e| self.error(e))
    }

    /// Blocks until notified or `timeout` passed (`Duration::MAX` = forever).
    ///
    /// A finite wait polls the listener's socket with `ppoll(2)`, whose
    /// timeout runs on a high-resolution timer, then consumes the events
    /// without blocking. iceoryx2 0.10's own `timed_wait` uses a socket
    /// receive timeout instead, which the kernel rounds up to whole scheduler
    /// ticks (a 0.9 ms wait lasts about 7.5 ms at HZ = 250) and which reads a
    /// timeout below 1 µs as "no timeout" (blocking until the next
    /// notification, forever if the peer died). No allocation, no logging.
    #[inline]
    fn wait(&self, timeout: Duration) -> Result<(), CycleError> {
        if timeout == Duration::MAX {
            return self
                .listener
                .blocking_wait(|_| {})
                .map(|_| ())
                .map_err(|e| self.error(e));
        }
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(libc::time_t::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if rc < 0 {
            if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                return Err(CycleError::Interrupted {
                    service: self.service.clone(),
                });
            }
            // Not expected; fall back to iceoryx2's own (coarser) wait.
            return self
                .listener
                .timed_wait(|_| {}, timeout)
                .map(|_| ())
                .map_err(|e| self.error(e));
        }
        self.consume()
    }
}

/// Subscriber of one topic, with the listener on its wake-up event when the
/// topic has one (joint states and torque commands; telemetry has none and
/// is polled).
pub(super) struct Inbox<T: Topic> {
    subscriber: Subscriber<IpcService, T, ()>,
    wakeup: Option<Wakeup>,
    service: Arc<str>,
    refused: u64,
    last_refused: Option<Refusal>,
    /// The receiver's arm (joint count); `None` takes any count up to `MAX_JOINTS`.
    joints: Option<u32>,
}

impl<T: Topic> Inbox<T> {
    /// Subscribes with a buffer of `buffer` messages
    /// (`1..=subscriber_max_buffer_size`) and a history request of up to the
    /// service's history, then listens on the topic's wake-up event.
    pub(super) fn open(
        node: &IpcNode,
        names: &ServiceNames,
        buffer: usize,
        joints: Option<u32>,
    ) -> Result<Self, SetupError> {
        let (factory, service) = open_pubsub::<T>(node, T::service_name(names))?;
        let max = T::settings().subscriber_max_buffer_size;
        if buffer == 0 || buffer > max {
            return Err(SetupError::InvalidBufferSize {
                service,
                requested: buffer,
                max,
            });
        }
        let history = T::settings().history_size.min(buffer);
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(buffer)
            .history_request(history)
            .create()
            .map_err(
                |source: SubscriberCreateError| SetupError::CreateSubscriber {
                    service: service.clone(),
                    source,
                },
            )?;
        let wakeup = T::event_name(names)
            .map(|event_name| Wakeup::open(node, event_name))
            .transpose()?;
        Ok(Self {
            subscriber,
            wakeup,
            service,
            refused: 0,
            last_refused: None,
            joints,
        })
    }

    /// Messages refused so far for a foreign layout version or another
    /// arm's shape.
    pub(super) fn refused(&self) -> u64 {
        self.refused
    }

    /// The most recent refusal (which message, why), if any.
    pub(super) fn last_refused(&self) -> Option<Refusal> {
        self.last_refused
    }

    /// The listener of the wake-up event (`None` for a topic without one).
    pub(super) fn listener(&self) -> Option<&Listener<IpcService>> {
        self.wakeup.as_ref().map(|w| &w.listener)
    }

    /// Receives everything queued; calls `f` for every message with the right
    /// layout and drops (and counts) every other. Returns the number of
    /// accepted messages. Leaves the wake-up event alone.
    #[inline]
    fn receive_all(&mut self, mut f: impl FnMut(&T)) -> Result<usize, CycleError> {
        let mut accepted = 0;
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|source| CycleError::Receive {
                    service: self.service.clone(),
                    source,
                })?;
            let Some(sample) = sample else { break };
            let msg: T = *sample.payload();
            drop(sample);
            match msg.check(self.joints) {
                Ok(()) => {
                    accepted += 1;
                    f(&msg);
                }
                Err(m) => {
                    self.refused += 1;
                    self.last_refused = Some(m);
                }
            }
        }
        Ok(accepted)
    }

    /// Consumes pending wake-ups, then drains through `f`, oldest first.
    #[inline]
    pub(super) fn drain(&mut self, f: impl FnMut(&T)) -> Result<usize, CycleError> {
        if let Some(w) = &self.wakeup {
            w.consume()?;
        }
        self.receive_all(f)
    }

    /// Consumes pending wake-ups, drains, returns the newest message.
    #[inline]
    pub(super) fn latest(&mut self) -> Result<Option<T>, CycleError> {
        let mut newest = None;
        self.drain(|m| newest = Some(*m))?;
        Ok(newest)
    }

    /// Blocks until at least one message is available or `timeout` passed,
    /// then drains everything through `f`. Returns the number drained
    /// (0 = timeout). Without a wake-up event the subscriber is polled every
    /// [`POLL_INTERVAL`].
    pub(super) fn wait_drain(
        &mut self,
        timeout: Duration,
        mut f: impl FnMut(&T),
    ) -> Result<usize, CycleError> {
        let n = self.drain(&mut f)?;
        if n > 0 {
            return Ok(n);
        }
        let deadline = Instant::now().checked_add(timeout);
        loop {
            let remaining = match deadline {
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        return Ok(0);
                    }
                    d - now
                }
                None => Duration::MAX,
            };
            match &self.wakeup {
                Some(w) => w.wait(remaining)?,
                None => std::thread::sleep(remaining.min(POLL_INTERVAL)),
            }
            let n = self.receive_all(&mut f)?;
            if n > 0 {
                return Ok(n);
            }
        }
    }

    /// Like [`Inbox::wait_drain`] but keeps only the newest message.
    #[inline]
    pub(super) fn wait_latest(&mut self, timeout: Duration) -> Result<Option<T>, CycleError> {
        let mut newest = None;
        self.wait_drain(timeout, |m| newest = Some(*m))?;
        Ok(newest)
    }

    /// One wait, as `mode` says: a single poll ([`WaitMode::BusyPoll`], with
    /// a spin hint when nothing came) or a wait of up to `max_wait`
    /// ([`WaitMode::Event`]; a signal ends it early with `None`).
    #[inline]
    pub(super) fn next(
        &mut self,
        mode: WaitMode,
        max_wait: Duration,
    ) -> Result<Option<T>, CycleError> {
        match mode {
            WaitMode::BusyPoll => spin_if_none(self.latest()),
            WaitMode::Event => none_if_interrupted(self.wait_latest(max_wait)),
        }
    }
}

/// How a process waits for new data on a port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Sleep on an iceoryx2 event until data arrives.
    #[default]
    Event,
    /// Spin on the subscriber: lowest latency, one core busy.
    BusyPoll,
}

/// A busy poll that found nothing tells the CPU it is spinning.
#[inline]
fn spin_if_none<T>(got: Result<Option<T>, CycleError>) -> Result<Option<T>, CycleError> {
    if matches!(got, Ok(None)) {
        std::hint::spin_loop();
    }
    got
}

/// A signal that ended an event wait is "nothing yet", not an error.
#[inline]
fn none_if_interrupted<T>(got: Result<Option<T>, CycleError>) -> Result<Option<T>, CycleError> {
    match got {
        Err(CycleError::Interrupted { .. }) => Ok(None),
        other => other,
    }
}
