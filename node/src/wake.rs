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
