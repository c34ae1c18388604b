//! Opening the stack's iceoryx2 endpoints with the agreed limits and clear errors.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::services::{event, Inbox, Topic, MAX_LISTENERS};
use std::fmt::Debug;
use std::time::Duration;

pub use crate::sample_ports::{PortCounts, Sample, Stamped};
pub use crate::wake::WakeBackend;
use crate::wake::{futex_config, FutexIpc};
use std::cell::{Cell, OnceCell};

pub type Pub<T> = Publisher<ipc::Service, T, ()>;
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// A notifier to one inbox, on the variant that inbox's listener runs on.
pub enum Wake {
    Socket(Notifier<ipc::Service>),
    Futex(Notifier<FutexIpc>),
}

impl Wake {
    #[inline]
    fn notify_with(&self, id: EventId) {
        // A receiver that has gone away is not an error of the sender.
        let _ = match self {
            Wake::Socket(n) => n.notify_with_custom_event_id(id),
            Wake::Futex(n) => n.notify_with_custom_event_id(id),
        };
    }

    fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = match self {
            Wake::Socket(n) => n.update_connections(),
            Wake::Futex(n) => n.update_connections(),
        };
    }
}

/// A process's own inbox: a listener on the socket or on the futex variant
/// ([`crate::wake`]). Waited on only through [`wait`], [`drain`] and [`DeadlineWait`].
pub enum Inboxes {
    Socket(Listener<ipc::Service>),
    Futex(Listener<FutexIpc>),
}

/// A failure to join the stack's shared memory, with what to do about it.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("cannot create the iceoryx2 node '{node}': {detail}")]
    Node { node: String, detail: String },
    #[error(
        "service '{service}' exists with another sample type or size: a peer speaks another \
         layout version (this process speaks v{version}); stop the other stack or use another \
         --namespace"
    )]
    LayoutMismatch { service: String, version: u32 },
    #[error(
        "service '{service}' exists with other limits ({detail}): a peer of another build of the \
         stack is running in this namespace"
    )]
    QosMismatch { service: String, detail: String },
    #[error(
        "'{service}' is listened on with --wake {theirs} and this process has --wake {ours}: \
         every process of one stack needs the same (run.wake in the supervisor's config)"
    )]
    WakeMismatch {
        service: String,
        ours: &'static str,
        theirs: &'static str,
    },
    #[error("cannot open service '{service}': {detail}")]
    Service { service: String, detail: String },
    #[error("cannot create a {port} port on '{service}': {detail}")]
    Port {
        service: String,
        port: &'static str,
        detail: String,
    },
}

/// One process's connection to the stack: an iceoryx2 node under a namespace, and, once the
/// process touches the plant's or the controller's inbox with [`WakeBackend::Futex`], a second
/// node of the futex variant for those two inboxes.
pub struct Bus {
    pub node: Node<ipc::Service>,
    pub namespace: String,
    pub wake: WakeBackend,
    node_name: String,
    futex_node: OnceCell<Node<FutexIpc>>,
}

impl Bus {
    /// Creates the node with the default [`WakeBackend`]. Signal handling is left to
    /// [`crate::signals`] (see there why).
    pub fn new(namespace: &str, node_name: &str) -> Result<Self, BusError> {
        Self::with_wake(namespace, node_name, WakeBackend::default())
    }

    /// Creates the node; the plant's and the controller's inboxes wake through `wake`.
    pub fn with_wake(
        namespace: &str,
        node_name: &str,
        wake: WakeBackend,
    ) -> Result<Self, BusError> {
        quiet_iceoryx2_logs();
        let full = format!("{namespace}.{node_name}");
        let node = node_named::<ipc::Service>(&full, Config::global_config())?;
        Ok(Self {
            node,
            namespace: namespace.to_string(),
            wake,
            node_name: full,
            futex_node: OnceCell::new(),
        })
    }

    /// The futex variant's node, created on first use.
    fn futex_node(&self) -> Result<&Node<FutexIpc>, BusError> {
        if let Some(n) = self.futex_node.get() {
            return Ok(n);
        }
        let n = node_named::<FutexIpc>(&self.node_name, &futex_config())?;
        Ok(self.futex_node.get_or_init(|| n))
    }

    /// The backend `inbox` runs on: the round trip's two inboxes on [`Bus::wake`], the rest on
    /// sockets (their wake-ups are outside state→torque, and external peers listen there).
    pub fn backend_of(&self, inbox: Inbox) -> WakeBackend {
        if on_round_trip(inbox) {
            self.wake
        } else {
            WakeBackend::Socket
        }
    }

    /// Removes the resources of dead nodes of this namespace's stack, on both variants.
    pub fn try_cleanup_dead_nodes(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
        if let Ok(n) = self.futex_node() {
            let _ = n.try_cleanup_dead_nodes();
        }
    }

    fn open_service<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<PortFactoryPubSub<T>, BusError> {
        let service = topic.service_name(&self.namespace);
        let name: ServiceName = service.as_str().try_into().map_err(|e| BusError::Service {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        let q = topic.qos();
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .subscriber_max_buffer_size(q.buffer)
            .history_size(q.history)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| {
                use iceoryx2::service::builder::publish_subscribe::{
                    PublishSubscribeOpenError as O, PublishSubscribeOpenOrCreateError as E,
                };
                match e {
                    E::PublishSubscribeOpenError(O::IncompatibleTypes) => {
                        BusError::LayoutMismatch {
                            service: service.clone(),
                            version: ipc_types::LAYOUT_VERSION,
                        }
                    }
                    E::PublishSubscribeOpenError(
                        o @ (O::DoesNotSupportRequestedMinBufferSize
                        | O::DoesNotSupportRequestedMinHistorySize
                        | O::DoesNotSupportRequestedAmountOfPublishers
                        | O::DoesNotSupportRequestedAmountOfSubscribers
                        | O::DoesNotSupportRequestedAmountOfNodes
                        | O::IncompatibleOverflowBehavior),
                    ) => BusError::QosMismatch {
                        service: service.clone(),
                        detail: format!("{o:?}"),
                    },
                    other => BusError::Service {
                        service: service.clone(),
                        detail: format!("{other:?}"),
                    },
                }
            })
    }

    pub fn publisher<T: Sample>(&self, topic: Topic) -> Result<Pub<T>, BusError> {
        T::open_publisher(self, topic)
    }

    pub fn subscriber<T: Sample>(&self, topic: Topic) -> Result<Sub<T>, BusError> {
        T::open_subscriber(self, topic)
    }

    pub(crate) fn open_publisher<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Pub<T>, BusError> {
        let f = self.open_service::<T>(topic)?;
        f.publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| BusError::Port {
                service: topic.service_name(&self.namespace),
                port: "publisher",
                detail: format!("{e:?}"),
            })
    }

    pub(crate) fn open_subscriber<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Sub<T>, BusError> {
        let f = self.open_service::<T>(topic)?;
        f.subscriber_builder()
            .buffer_size(topic.qos().buffer)
            .create()
            .map_err(|e| BusError::Port {
                service: topic.service_name(&self.namespace),
                port: "subscriber",
                detail: format!("{e:?}"),
            })
    }

    fn event<S: iceoryx2::service::Service>(
        node: &Node<S>,
        namespace: &str,
        inbox: Inbox,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, BusError> {
        let service = inbox.service_name(namespace);
        let name: ServiceName = service.as_str().try_into().map_err(|e| BusError::Service {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        node.service_builder(&name)
            .event()
            .max_notifiers(32)
            .max_listeners(MAX_LISTENERS)
            .max_nodes(32)
            .event_id_max_value(event::MAX)
            .open_or_create()
            .map_err(|e| BusError::Service {
                service,
                detail: format!("{e:?}"),
            })
    }

    /// Subscribers currently connected to a topic (start-up checks only).
    pub fn subscriber_count<T: Sample>(&self, topic: Topic) -> Result<usize, BusError> {
        Ok(T::open_counts(self, topic)?.subscribers)
    }

    /// Publishers currently connected to a topic.
    pub fn publisher_count<T: Sample>(&self, topic: Topic) -> Result<usize, BusError> {
        Ok(T::open_counts(self, topic)?.publishers)
    }

    pub(crate) fn open_counts<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<PortCounts, BusError> {
        let service = self.open_service::<T>(topic)?;
        let c = service.dynamic_config();
        Ok(PortCounts {
            publishers: c.number_of_publishers(),
            subscribers: c.number_of_subscribers(),
        })
    }

    /// This process's own inbox.
    pub fn listener(&self, inbox: Inbox) -> Result<Inboxes, BusError> {
        let err = |e: &dyn Debug| self.port_error(inbox, "listener", e);
        Ok(match self.backend_of(inbox) {
            WakeBackend::Socket => Inboxes::Socket(
                Self::event(&self.node, &self.namespace, inbox)?
                    .listener_builder()
                    .create()
                    .map_err(|e| err(&e))?,
            ),
            WakeBackend::Futex => Inboxes::Futex(
                Self::event(self.futex_node()?, &self.namespace, inbox)?
                    .listener_builder()
                    .create()
                    .map_err(|e| err(&e))?,
            ),
        })
    }

    fn port_error(&self, inbox: Inbox, port: &'static str, e: &dyn Debug) -> BusError {
        BusError::Port {
            service: inbox.service_name(&self.namespace),
            port,
            detail: format!("{e:?}"),
        }
    }

    /// A notifier to `inbox`.
    fn notifier(&self, inbox: Inbox) -> Result<Wake, BusError> {
        let err = |e: &dyn Debug| self.port_error(inbox, "notifier", e);
        Ok(match self.backend_of(inbox) {
            WakeBackend::Socket => Wake::Socket(
                Self::event(&self.node, &self.namespace, inbox)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| err(&e))?,
            ),
            WakeBackend::Futex => Wake::Futex(
                Self::event(self.futex_node()?, &self.namespace, inbox)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| err(&e))?,
            ),
        })
    }
}

impl Bus {
    /// Listeners on `inbox` through `backend` (start-up checks and tests).
    pub fn listeners(&self, inbox: Inbox, backend: WakeBackend) -> Result<usize, BusError> {
        Ok(match backend {
            WakeBackend::Socket => listeners_on(&self.node, &self.namespace, inbox),
            WakeBackend::Futex => listeners_on(self.futex_node()?, &self.namespace, inbox),
        })
    }

    fn check_same_wake(&self, inbox: Inbox) -> Result<(), BusError> {
        if !on_round_trip(inbox) {
            return Ok(());
        }
        let other = self.wake.other();
        if self.listeners(inbox, self.wake)? == 0 && self.listeners(inbox, other)? > 0 {
            return Err(BusError::WakeMismatch {
                service: inbox.service_name(&self.namespace),
                ours: self.wake.as_str(),
                theirs: other.as_str(),
            });
        }
        Ok(())
    }
}

/// The plant's and the controller's inboxes: the two wake-ups inside state→torque, the only
/// ones that follow [`Bus::wake`].
fn on_round_trip(inbox: Inbox) -> bool {
    matches!(inbox, Inbox::Plant | Inbox::Controller)
}

/// Listeners on `inbox` in variant `S` (0 where the service does not exist there).
fn listeners_on<S: iceoryx2::service::Service>(
    node: &Node<S>,
    namespace: &str,
    inbox: Inbox,
) -> usize {
    let Ok(name) = ServiceName::new(&inbox.service_name(namespace)) else {
        return 0;
    };
    node.service_builder(&name)
        .event()
        .open()
        .map(|f| f.dynamic_config().number_of_listeners())
        .unwrap_or(0)
}

/// An iceoryx2 node of variant `S` named `full`.
fn node_named<S: iceoryx2::service::Service>(
    full: &str,
    config: &Config,
) -> Result<Node<S>, BusError> {
    let name: NodeName = full.try_into().map_err(|e| BusError::Node {
        node: full.to_string(),
        detail: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| BusError::Node {
            node: full.to_string(),
            detail: format!("{e:?}"),
        })
}

/// The receivers one event wakes. Built at start-up (the `Vec` is never touched inside a tick).
///
/// An event carries no meaning beyond "look at your subscribers": every receiver drains all of
/// its subscribers after any wake-up, so the event id is left at its default.
pub struct Waker {
    notifiers: Vec<Wake>,
}

impl Waker {
    /// Wakes every receiver. A receiver that has gone away is not an error of the sender.
    #[inline]
    pub fn wake(&self) {
        for n in &self.notifiers {
            n.notify_with(EventId::default());
        }
    }

    /// Wakes every receiver with event id `id`.
    pub fn wake_with(&self, id: usize) {
        for n in &self.notifiers {
            n.notify_with(EventId::new(id));
        }
    }

    /// See [`Outlet::update_connections`].
    pub fn update_connections(&self) {
        for n in &self.notifiers {
            n.update_connections();
        }
    }
}

/// Tells the plant and the controller that this process's ports were created or dropped, so
/// that they connect (or release) in their slack rather than in the next round trip
/// ([`ipc_types::services::event::PORTS_CHANGED`]). A peer that never says it still works: its
/// connections are then built inside the tick that first sends to it.
pub struct PortsAnnouncer(Waker);

impl PortsAnnouncer {
    pub fn announce(&self) {
        self.0.wake_with(ipc_types::services::event::PORTS_CHANGED);
    }
}

/// A publisher together with the receivers it wakes: the one place that publishes and then
/// notifies, in that order (a receiver woken before the sample is there would find nothing).
pub struct Outlet<T: Debug + ZeroCopySend + Copy + Stamped + 'static> {
    publisher: Pub<T>,
    waker: Waker,
    /// A slot loaned in the sender's slack by [`Outlet::loan_ahead`], for the next send.
    ahead: Cell<Option<Loan<T>>>,
}

type Loan<T> =
    iceoryx2::sample_mut_uninit::SampleMutUninit<ipc::Service, std::mem::MaybeUninit<T>, ()>;

impl<T: Debug + ZeroCopySend + Copy + Stamped + 'static> Outlet<T> {
    /// Publishes `value` (stamped with the send time) and wakes the receivers; returns the stamp.
    #[inline]
    pub fn send(&self, value: T) -> Result<u64, String> {
        let stamp = self.publish(value)?;
        self.waker.wake();
        Ok(stamp)
    }

    /// Publishes without waking anyone, for a sender whose wake-ups must wait (the plant wakes
    /// the fdi and the supervisor only after the round trip; docs/ARCHITECTURE.md, rule 3).
    /// Writes into the slot [`Outlet::loan_ahead`] took, if there is one.
    #[inline]
    pub fn publish(&self, mut value: T) -> Result<u64, String> {
        let Some(sample) = self.ahead.take() else {
            return publish(&self.publisher, value);
        };
        let stamp = crate::time::monotonic_ns();
        value.header_mut().stamp_ns = stamp;
        write_and_send(sample, value)?;
        Ok(stamp)
    }

    /// Loans the next sample's shared-memory slot now, in the sender's slack, so that the next
    /// send only writes and delivers. The loan is iceoryx2's most expensive step on the send
    /// side (it reclaims the slots subscribers gave back and allocates one from the pool: 17.5 %
    /// of the bench pair's CPU in a perf profile, about 14 µs a loan at that tick's CPU time,
    /// docs/PERFORMANCE.md); taken here, it leaves the round
    /// trip. Holds one of the publisher's two loans. A failed loan is left to the next send,
    /// which loans (and reports the failure) itself.
    pub fn loan_ahead(&self) {
        let held = self.ahead.take();
        self.ahead
            .set(held.or_else(|| self.publisher.loan_uninit().ok()));
    }

    /// The publisher itself, for connection counts and start-up checks.
    pub fn publisher(&self) -> &Pub<T> {
        &self.publisher
    }

    /// Connects to subscribers and listeners that joined since the last send, and releases
    /// those that left, now rather than inside the next send. Not for the tick's path: a new
    /// connection maps shared memory (measured 0.2–0.4 ms here).
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
        self.waker.update_connections();
    }
}

impl Bus {
    /// A waker for `inboxes`.
    pub fn waker(&self, inboxes: &[Inbox]) -> Result<Waker, BusError> {
        let notifiers = inboxes
            .iter()
            .map(|&i| self.notifier(i))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Waker { notifiers })
    }

    /// A [`PortsAnnouncer`] to the inboxes of the processes on the tick's path.
    pub fn announcer(&self) -> Result<PortsAnnouncer, BusError> {
        Ok(PortsAnnouncer(
            self.waker(&[Inbox::Plant, Inbox::Controller])?,
        ))
    }

    /// A publisher on `topic` that wakes `inboxes` after each sample.
    ///
    /// Refuses to wake a round-trip inbox whose listener runs on the other wake-up backend: its
    /// notifications would reach nobody, and every tick would miss its torque.
    pub fn outlet<T: Sample + Stamped>(
        &self,
        topic: Topic,
        inboxes: &[Inbox],
    ) -> Result<Outlet<T>, BusError> {
        for &i in inboxes {
            self.check_same_wake(i)?;
        }
        Ok(Outlet {
            ahead: Cell::new(None),
            publisher: self.publisher::<T>(topic)?,
            waker: self.waker(inboxes)?,
        })
    }
}

type PortFactoryPubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

/// Publishes a sample, stamping its header with the send time. Copies 100–200 bytes into the
/// loaned shared-memory slot. No allocation of ours; iceoryx2 0.10 itself allocates one small
/// `Rc` per loan (the sample's shared state) and frees it in `send` (seen in a perf call graph
/// of the plant), which is one more reason for [`Outlet::loan_ahead`]: the allocation then
/// happens in the slack, only the free stays in the round trip.
#[inline]
pub fn publish<T: Debug + ZeroCopySend + Copy + Stamped>(
    publisher: &Pub<T>,
    mut value: T,
) -> Result<u64, String> {
    let stamp = crate::time::monotonic_ns();
    value.header_mut().stamp_ns = stamp;
    let sample = publisher
        .loan_uninit()
        .map_err(|e| format!("loan failed: {e:?}"))?;
    write_and_send(sample, value)?;
    Ok(stamp)
}

/// Writes a stamped `value` into a loaned slot and delivers it.
#[inline]
fn write_and_send<T: Debug + ZeroCopySend + Copy>(sample: Loan<T>, value: T) -> Result<(), String> {
    sample
        .write_payload(value)
        .send()
        .map(|_| ())
        .map_err(|e| format!("send failed: {e:?}"))
}

/// Waits on an inbox for at most `timeout`, returning how many notifications arrived. Only
/// reports readiness: the caller drains its subscribers after.
///
/// On the socket variant not `Listener::timed_wait`: that is a blocking `recvfrom` under
/// `SO_RCVTIMEO`, which the kernel rounds up to whole jiffies — a 1 ms wait measured 7.7–7.9 ms
/// here (strace of the plant with a stopped controller), so every torque budget overran the tick
/// and the plant fell 6 ms further behind with each tick of a controller outage. `ppoll` on the
/// listener's socket sleeps on a high-resolution timer; the notifications are then collected
/// without blocking. The futex variant's own timed wait already sleeps on a high-resolution
/// timer (an absolute CLOCK_MONOTONIC futex timeout).
#[inline]
pub fn wait(listener: &Inboxes, timeout: Duration) -> Result<u64, String> {
    match listener {
        Inboxes::Futex(l) => l
            .timed_wait(|_| {}, timeout)
            .map_err(|e| format!("wait failed: {e:?}")),
        Inboxes::Socket(l) => socket_wait(l, timeout),
    }
}

fn socket_wait(listener: &Listener<ipc::Service>, timeout: Duration) -> Result<u64, String> {
    // SAFETY: the descriptor belongs to `listener`, which outlives this call; ppoll only reads it.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if r < 0 {
        let e = std::io::Error::last_os_error();
        // A signal (SIGTERM, SIGCHLD) ends the wait early; the caller's loop looks at the clock
        // and at the termination flag again.
        if e.kind() == std::io::ErrorKind::Interrupted {
            return Ok(0);
        }
        return Err(format!("wait failed: ppoll on the inbox: {e}"));
    }
    if r == 0 {
        return Ok(0);
    }
    listener
        .try_wait(|_| {})
        .map_err(|e| format!("wait failed: {e:?}"))
}

/// Drains pending notifications without blocking.
#[inline]
pub fn drain(listener: &Inboxes) {
    let _ = match listener {
        Inboxes::Futex(l) => l.try_wait(|_| {}),
        Inboxes::Socket(l) => l.try_wait(|_| {}),
    };
}

/// iceoryx2 logs at Info by default, and warns about a missing config file on every start; keep
/// our processes' output to what concerns the user unless `IOX2_LOG_LEVEL` asks for more.
fn quiet_iceoryx2_logs() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// What ended a [`DeadlineWait::until`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woke {
    /// The deadline passed (or termination was asked for).
    Deadline,
    /// An event reached the inbox first; its notifications are drained.
    Event,
}

/// A sleep until an absolute CLOCK_MONOTONIC deadline that an inbox event can end early: the
/// plant's sleep between ticks, so that it can connect to a joining peer's ports in its slack
/// (see [`PortsAnnouncer`]).
///
/// A timerfd armed with the absolute deadline, polled beside the listener's socket: the timer
/// keeps `clock_nanosleep`'s absolute deadline and its precision (a `ppoll` timeout is
/// relative, and for a task under the default scheduler the kernel's poll rounds it up by 0.1 %,
/// ~10 µs of a 10 ms tick: the kernel's rule, not measured here).
pub struct DeadlineWait {
    timer: std::os::fd::OwnedFd,
}

impl DeadlineWait {
    pub fn new() -> Result<Self, String> {
        use std::os::fd::FromRawFd;
        // SAFETY: timerfd_create takes flags only; a non-negative result is a descriptor we own.
        let fd = unsafe { libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_CLOEXEC) };
        if fd < 0 {
            return Err(format!(
                "timerfd_create failed: {}",
                std::io::Error::last_os_error()
            ));
        }
        // SAFETY: fd is a fresh descriptor that nothing else owns.
        Ok(Self {
            timer: unsafe { std::os::fd::OwnedFd::from_raw_fd(fd) },
        })
    }

    /// Sleeps until `deadline_ns` or until `listener` gets an event, whichever comes first.
    pub fn until(&self, deadline_ns: u64, listener: &Inboxes) -> Woke {
        match listener {
            Inboxes::Socket(l) => self.socket_until(deadline_ns, l),
            Inboxes::Futex(l) => futex_until(deadline_ns, l),
        }
    }

    fn socket_until(&self, deadline_ns: u64, listener: &Listener<ipc::Service>) -> Woke {
        use std::os::fd::AsRawFd;
        let tfd = self.timer.as_raw_fd();
        let spec = libc::itimerspec {
            it_interval: libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            it_value: libc::timespec {
                tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
                tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
            },
        };
        // SAFETY: a valid descriptor and itimerspec; the old value is not asked for.
        if unsafe {
            libc::timerfd_settime(tfd, libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut())
        } != 0
        {
            crate::time::sleep_until_ns(deadline_ns);
            return Woke::Deadline;
        }
        // SAFETY: the descriptor belongs to `listener`, which outlives this call.
        let lfd = unsafe { listener.file_descriptor().native_handle() };
        loop {
            let mut fds = [
                libc::pollfd {
                    fd: tfd,
                    events: libc::POLLIN,
                    revents: 0,
                },
                libc::pollfd {
                    fd: lfd,
                    events: libc::POLLIN,
                    revents: 0,
                },
            ];
            // SAFETY: two valid pollfds, no timeout (the timer ends the wait), no mask change.
            let r = unsafe { libc::ppoll(fds.as_mut_ptr(), 2, std::ptr::null(), std::ptr::null()) };
            if r < 0 {
                // EINTR: a signal; stop for termination, else sleep on.
                if crate::signals::termination_requested()
                    || std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted
                {
                    return Woke::Deadline;
                }
                continue;
            }
            if fds[0].revents != 0 {
                let mut expirations = 0u64;
                // SAFETY: reads the 8-byte expiration count into a u64 we own.
                let _ = unsafe { libc::read(tfd, (&mut expirations as *mut u64).cast(), 8) };
                return Woke::Deadline;
            }
            let _ = listener.try_wait(|_| {});
            return Woke::Event;
        }
    }
}

/// [`DeadlineWait::until`] on a futex inbox: the futex's own timed wait, whose timeout is made
/// absolute on CLOCK_MONOTONIC as it is entered (so the deadline moves by the few hundred
/// nanoseconds between this clock read and that one, never by a rounding). No timerfd: a futex
/// is no descriptor to poll beside one, and needs none.
fn futex_until(deadline_ns: u64, listener: &Listener<FutexIpc>) -> Woke {
    loop {
        let now = crate::time::monotonic_ns();
        if now >= deadline_ns || crate::signals::termination_requested() {
            return Woke::Deadline;
        }
        match listener.timed_wait(|_| {}, Duration::from_nanos(deadline_ns - now)) {
            Ok(n) if n > 0 => return Woke::Event,
            // A wake-up without a notification (one already taken) or a signal: sleep on.
            Ok(_) => continue,
            Err(_) => {
                crate::time::sleep_until_ns(deadline_ns);
                return Woke::Deadline;
            }
        }
    }
}
