//! A futex in the listener's shared memory as iceoryx2's event trigger: the round trip's wake-up
//! without a socket.
//!
//! `ipc::Service` wakes a listener through a Unix datagram socket: per hop a `sendto` (an skb
//! allocated, queued and freed), a `ppoll` return and two `recvfrom` (the datagram, then the
//! `EAGAIN` that says the buffer is empty). Here the listener's management block, which
//! iceoryx2 already keeps in shared memory beside the event bit set, holds one 32-bit counter:
//! a notifier increments it and calls `FUTEX_WAKE`; a listener that finds it unchanged since it
//! last looked sleeps in `FUTEX_WAIT_BITSET` on an absolute CLOCK_MONOTONIC deadline. Both are
//! real kernel blocks and wakes, no spinning. The counter (not a flag) makes a lost wake-up
//! impossible: a notify between the listener's look and its sleep changes the word, and the
//! kernel refuses to sleep on a word that no longer holds the value it was given.
//!
//! What it gives up: the listener has no file descriptor, so it cannot sit in a `poll` set or an
//! iceoryx2 WaitSet. The stack's waits on these inboxes are single-listener waits with a
//! deadline, which is exactly what a futex does (see [`crate::bus::DeadlineWait`]).
//!
//! The generic parts (the bit set of event ids, the notification state that skips a second
//! wake-up nobody has consumed yet, the shared-memory storage and its naming) are iceoryx2-cal's
//! own [`EventImpl`]; this module only supplies its `HandlerInterface` and `WaiterInterface`.

use core::fmt::Debug;
use core::marker::PhantomData;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::sync::atomic::{AtomicU32, Ordering};
use core::time::Duration;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::dynamic_storage::{posix_shared_memory, DynamicStorage};
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{
    FileName, ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError, Path,
};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};

/// The shared part: the wake-up counter, in the listener's management storage.
#[derive(Debug)]
#[repr(C)]
pub struct FutexMgmt {
    word: AtomicU32,
}

// SAFETY: one atomic u32 under repr(C), no pointer or handle: its bytes mean the same in every
// process that maps them.
unsafe impl ZeroCopySend for FutexMgmt {}

type Storage<E> = posix_shared_memory::Storage<State<E, FutexMgmt>>;

/// The event concept: iceoryx2-cal's event machinery over a futex trigger.
pub type FutexEvent = EventImpl<
    RelocatableCountingBitSet,
    FutexMgmt,
    Storage<RelocatableCountingBitSet>,
    FutexHandle<RelocatableCountingBitSet>,
    FutexWaiter<RelocatableCountingBitSet>,
>;

/// The notifier's side.
#[derive(Debug)]
pub struct FutexHandle<E> {
    /// Into the notifier's mapping of the listener's storage, which the enclosing
    /// `EventImpl` handle owns and drops after this one.
    word: *const AtomicU32,
    _e: PhantomData<E>,
}

// SAFETY: the pointer is to an atomic in shared memory that lives as long as the handle (see
// the field); every access is atomic.
unsafe impl<E> Send for FutexHandle<E> {}
// SAFETY: as for Send.
unsafe impl<E> Sync for FutexHandle<E> {}

impl<E> Abandonable for FutexHandle<E> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E> HandlerInterface<E, FutexMgmt, Storage<E>> for FutexHandle<E>
where
    E: iceoryx2_cal::event::event_state::EventState,
    Storage<E>: DynamicStorage<State<E, FutexMgmt>>,
{
    fn open(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &FutexMgmt,
    ) -> Result<Self, NotifierOpenError> {
        Ok(Self {
            word: &mgmt.word,
            _e: PhantomData,
        })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        // SAFETY: see the field.
        let word = unsafe { &*self.word };
        word.fetch_add(1, Ordering::Release);
        // SAFETY: FUTEX_WAKE on a valid, aligned u32 of a shared mapping; no other argument is
        // read for this operation.
        let r = unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.word,
                libc::FUTEX_WAKE,
                i32::MAX,
                core::ptr::null::<libc::timespec>(),
            )
        };
        if r < 0 {
            return Err(NotifierNotifyError::InternalFailure);
        }
        Ok(())
    }
}

/// The listener's side.
#[derive(Debug)]
pub struct FutexWaiter<E> {
    /// Into the listener's own storage, owned by the enclosing `EventImpl` waiter and dropped
    /// after this one.
    word: *const AtomicU32,
    /// The counter's value when this listener last took its notifications.
    seen: AtomicU32,
    _e: PhantomData<E>,
}

// SAFETY: as for FutexHandle.
unsafe impl<E> Send for FutexWaiter<E> {}
// SAFETY: as for FutexHandle.
unsafe impl<E> Sync for FutexWaiter<E> {}

impl<E> Abandonable for FutexWaiter<E> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E> FutexWaiter<E> {
    fn word(&self) -> &AtomicU32 {
        // SAFETY: see the field.
        unsafe { &*self.word }
    }

    /// Takes the notifications that arrived since the last look; true if there were any.
    fn take(&self) -> bool {
        let now = self.word().load(Ordering::Acquire);
        self.seen.swap(now, Ordering::AcqRel) != now
    }

    /// Sleeps until the counter moves or `deadline` (CLOCK_MONOTONIC) passes. A signal ends the
    /// sleep like a timeout: the caller looks at the clock and its termination flag again.
    fn sleep(&self, deadline: Option<libc::timespec>) -> Result<(), ListenerWaitError> {
        loop {
            if self.take() {
                return Ok(());
            }
            let seen = self.seen.load(Ordering::Relaxed);
            let ts = deadline
                .as_ref()
                .map_or(core::ptr::null(), |t| t as *const _);
            // SAFETY: FUTEX_WAIT_BITSET on a valid, aligned u32 of a shared mapping, with an
            // absolute CLOCK_MONOTONIC timeout (no FUTEX_CLOCK_REALTIME) or none.
            let r = unsafe {
                libc::syscall(
                    libc::SYS_futex,
                    self.word,
                    libc::FUTEX_WAIT_BITSET,
                    seen,
                    ts,
                    core::ptr::null::<u32>(),
                    libc::FUTEX_BITSET_MATCH_ANY,
                )
            };
            if r == 0 {
                continue;
            }
            match std::io::Error::last_os_error().raw_os_error() {
                // The word moved before the kernel looked: notifications are there.
                Some(libc::EAGAIN) => continue,
                Some(libc::ETIMEDOUT) | Some(libc::EINTR) => {
                    self.take();
                    return Ok(());
                }
                _ => return Err(ListenerWaitError::InternalFailure),
            }
        }
    }
}

/// `now + timeout` on CLOCK_MONOTONIC, the clock the stack's deadlines are on.
fn deadline_after(timeout: Duration) -> libc::timespec {
    let end = crate::time::monotonic_ns().saturating_add(timeout.as_nanos() as u64);
    libc::timespec {
        tv_sec: (end / 1_000_000_000) as libc::time_t,
        tv_nsec: (end % 1_000_000_000) as libc::c_long,
    }
}

impl<E> WaiterInterface<E, FutexMgmt, Storage<E>> for FutexWaiter<E>
where
    E: iceoryx2_cal::event::event_state::EventState,
    Storage<E>: DynamicStorage<State<E, FutexMgmt>>,
{
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    /// Nothing outside the management storage, which iceoryx2-cal removes itself.
    unsafe fn remove(
        _name: &FileName,
        _config: &Configuration,
    ) -> Result<bool, NamedConceptRemoveError> {
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &mut MaybeUninit<FutexMgmt>,
    ) -> Result<Self, ListenerCreateError> {
        let m = mgmt.write(FutexMgmt {
            word: AtomicU32::new(0),
        });
        Ok(Self {
            word: &m.word,
            seen: AtomicU32::new(0),
            _e: PhantomData,
        })
    }

    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        self.take();
        Ok(())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        self.sleep(Some(deadline_after(timeout)))
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        self.sleep(None)
    }

    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        self.take();
        Ok(())
    }
}
