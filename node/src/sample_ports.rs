//! The sample types of the stack's topics, and the functions that open their ports.
//!
//! A port opened through a generic function instantiates iceoryx2's service builder (its
//! shared-memory set-up, the static config's serde) in every crate that opens one, and again
//! for that crate's unit tests. Opened here, by one non-generic function per sample type, that
//! code is compiled once: the controller library went from 443 510 to 89 565 lines of LLVM IR
//! (`cargo llvm-lines --release -p controller --lib`, docs/TESTING.md).

use crate::bus::{Bus, BusError, Pub, Sub};
use iceoryx2::prelude::ZeroCopySend;
use ipc_types::services::Topic;
use std::fmt::Debug;

/// Samples that carry a [`ipc_types::Header`].
pub trait Stamped {
    fn header(&self) -> &ipc_types::Header;
    fn header_mut(&mut self) -> &mut ipc_types::Header;
}

/// A sample type of the stack's topics, whose ports [`Bus::publisher`] and [`Bus::subscriber`]
/// open through the functions of this module. Implemented for the samples of `ipc_types` only.
pub trait Sample: Debug + ZeroCopySend + Copy + 'static {
    #[doc(hidden)]
    fn open_publisher(bus: &Bus, topic: Topic) -> Result<Pub<Self>, BusError>;
    #[doc(hidden)]
    fn open_subscriber(bus: &Bus, topic: Topic) -> Result<Sub<Self>, BusError>;
    #[doc(hidden)]
    fn open_counts(bus: &Bus, topic: Topic) -> Result<PortCounts, BusError>;
}

/// The ports connected to a topic's service.
#[doc(hidden)]
#[derive(Debug, Clone, Copy)]
pub struct PortCounts {
    pub publishers: usize,
    pub subscribers: usize,
}

macro_rules! samples {
    ($($t:ty),*) => {$(
        impl Stamped for $t {
            fn header(&self) -> &ipc_types::Header { &self.header }
            fn header_mut(&mut self) -> &mut ipc_types::Header { &mut self.header }
        }
        impl Sample for $t {
            #[inline(never)]
            fn open_publisher(bus: &Bus, topic: Topic) -> Result<Pub<Self>, BusError> {
                bus.open_publisher::<Self>(topic)
            }
            #[inline(never)]
            fn open_subscriber(bus: &Bus, topic: Topic) -> Result<Sub<Self>, BusError> {
                bus.open_subscriber::<Self>(topic)
            }
            #[inline(never)]
            fn open_counts(bus: &Bus, topic: Topic) -> Result<PortCounts, BusError> {
                bus.open_counts::<Self>(topic)
            }
        }
    )*};
}
samples!(
    ipc_types::StateSample,
    ipc_types::TorqueSample,
    ipc_types::FdiSample,
    ipc_types::GainsSample,
    ipc_types::FaultCommand,
    ipc_types::ControlRequest,
    ipc_types::ControlResponse,
    ipc_types::GuardEventSample,
    ipc_types::StateSampleV3,
    ipc_types::TorqueSampleV3,
    ipc_types::GainsSampleV3,
    ipc_types::FdiSampleV3
);
