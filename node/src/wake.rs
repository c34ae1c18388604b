//! How the round trip's processes wake each other: iceoryx2's default socket or a futex.
//!
//! The plant's and the controller's inboxes carry the two wake-ups inside state→torque. With
//! [`WakeBackend::Futex`] (the default) they are event services of [`FutexIpc`], a service
//! variant that is `ipc::Service` in every respect but its event trigger
//! ([`crate::futex_event`]); with [`WakeBackend::Socket`] they stay on `ipc::Service` and its Unix
//! datagram sockets, for comparison. Every other service (all samples, the fdi's and the
//! supervisor's inboxes) is `ipc::Service` either way, so a Python subscriber, the `iox2` tool and
//! a third-party fdi see the stack as before.
//!
//! The futex variant's files carry their own prefix ([`FUTEX_PREFIX`]) instead of iceoryx2's
//! `iox2_`: a service name then means one variant only, so a socket-variant peer can never open a
//! futex listener's storage as if it were its own (their management blocks differ), and each
//! variant lists and cleans up its own nodes.

use clap::ValueEnum;
use iceoryx2::config::Config;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// The wake-up mechanism of the plant's and the controller's inboxes: `--wake` on every
/// process's command line and `run.wake` in the supervisor's config, under the same names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WakeBackend {
    /// A futex in the listener's shared memory (`FUTEX_WAKE` / `FUTEX_WAIT_BITSET`).
    #[default]
    Futex,
    /// iceoryx2's `ipc::Service` default: a Unix datagram socket per listener.
    Socket,
}

impl WakeBackend {
    pub fn as_str(self) -> &'static str {
        match self {
            WakeBackend::Futex => "futex",
            WakeBackend::Socket => "socket",
        }
    }

    pub fn other(self) -> Self {
        match self {
            WakeBackend::Futex => WakeBackend::Socket,
            WakeBackend::Socket => WakeBackend::Futex,
        }
    }
}

/// File prefix of [`FutexIpc`]'s resources (iceoryx2's own is `iox2_`).
pub const FUTEX_PREFIX: &str = "iox2fx_";

/// iceoryx2's configuration for [`FutexIpc`] nodes: the global one with [`FUTEX_PREFIX`].
pub fn futex_config() -> Config {
    let mut c = Config::global_config().clone();
    // SAFETY: a short literal of the file-name alphabet, well under the length limit.
    c.global.prefix = unsafe {
        iceoryx2_bb_system_types::file_name::FileName::new_unchecked_const(FUTEX_PREFIX.as_bytes())
    };
    c
}

/// `ipc::Service` with the futex event trigger.
#[derive(Debug, Clone)]
pub struct FutexIpc {}

impl iceoryx2::service::Service for FutexIpc {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = crate::futex_event::FutexEvent;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<FutexIpc> for FutexIpc {}

#[cfg(test)]
mod tests {
    use super::WakeBackend;
    use crate::bus::{self, Bus, Woke};
    use ipc_types::services::Inbox;
    use std::time::{Duration, Instant};

    fn bus(tag: &str, wake: WakeBackend) -> Bus {
        let ns = format!("wake-test-{tag}-{}", std::process::id());
        Bus::with_wake(&ns, tag, wake).expect("bus")
    }

    #[test]
    fn the_round_trip_inboxes_follow_the_backend_and_the_others_stay_sockets() {
        let b = bus("routes", WakeBackend::Futex);
        assert!(matches!(
            b.listener(Inbox::Plant).unwrap(),
            bus::Inboxes::Futex(_)
        ));
        assert!(matches!(
            b.listener(Inbox::Controller).unwrap(),
            bus::Inboxes::Futex(_)
        ));
        assert!(matches!(
            b.listener(Inbox::Fdi).unwrap(),
            bus::Inboxes::Socket(_)
        ));
        let s = bus("routes-s", WakeBackend::Socket);
        assert!(matches!(
            s.listener(Inbox::Plant).unwrap(),
            bus::Inboxes::Socket(_)
        ));
    }

    #[test]
    fn a_futex_notification_is_kept_until_taken_and_taken_once() {
        let b = bus("kept", WakeBackend::Futex);
        let inbox = b.listener(Inbox::Plant).unwrap();
        let waker = b.waker(&[Inbox::Plant]).unwrap();
        waker.wake();
        assert!(bus::wait(&inbox, Duration::from_secs(5)).unwrap() >= 1);
        // Taken: a second wait has nothing and runs to its timeout.
        let t0 = Instant::now();
        assert_eq!(bus::wait(&inbox, Duration::from_millis(30)).unwrap(), 0);
        assert!(t0.elapsed() >= Duration::from_millis(30));
    }

    #[test]
    fn a_futex_wait_ends_at_the_notification_not_at_its_timeout() {
        let b = bus("wakes", WakeBackend::Futex);
        let inbox = b.listener(Inbox::Controller).unwrap();
        let ns = b.namespace.clone();
        let t = std::thread::spawn(move || {
            let other = Bus::with_wake(&ns, "wakes-peer", WakeBackend::Futex).unwrap();
            let w = other.waker(&[Inbox::Controller]).unwrap();
            std::thread::sleep(Duration::from_millis(50));
            w.wake();
            std::thread::sleep(Duration::from_millis(100));
        });
        let t0 = Instant::now();
        let n = bus::wait(&inbox, Duration::from_secs(10)).unwrap();
        let took = t0.elapsed();
        t.join().unwrap();
        assert!(n >= 1, "woken without a notification");
        assert!(
            took >= Duration::from_millis(50) && took < Duration::from_secs(5),
            "the wait took {took:?}: it must end with the notification sent after 50 ms"
        );
    }

    #[test]
    fn a_deadline_wait_on_a_futex_inbox_sleeps_to_its_deadline_or_ends_at_an_event() {
        let b = bus("deadline", WakeBackend::Futex);
        let inbox = b.listener(Inbox::Plant).unwrap();
        let slack = bus::DeadlineWait::new().unwrap();
        let d = crate::time::monotonic_ns() + 20_000_000;
        assert_eq!(slack.until(d, &inbox), Woke::Deadline);
        assert!(crate::time::monotonic_ns() >= d);
        b.waker(&[Inbox::Plant]).unwrap().wake();
        let d = crate::time::monotonic_ns() + 5_000_000_000;
        assert_eq!(slack.until(d, &inbox), Woke::Event);
        assert!(crate::time::monotonic_ns() < d);
    }
}
