//! A sample on the wire: the raw bytes of its `#[repr(C)]` layout (docs/INTERFACES.md), so a
//! client in any language decodes it with the documented offsets alone.

use ipc_types::samples_v3::LAYOUT_VERSION_V3;
use ipc_types::{
    FaultCommand, FdiSample, FdiSampleV3, GainsSample, GainsSampleV3, StateSample, StateSampleV3,
    TorqueSample, TorqueSampleV3, LAYOUT_VERSION,
};

/// A payload that is not a sample of the expected type.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WireError {
    #[error("payload of {got} bytes where a {what} has {want}")]
    Size {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error("a {what} of layout version {got} (this bridge speaks v{want})")]
    Version {
        what: &'static str,
        got: u32,
        want: u32,
    },
}

/// The samples that travel as raw bytes.
///
/// # Safety
/// Implemented only for `#[repr(C)]` samples without padding whose fields are integers and
/// floats, so that every byte pattern of the right length is a value of the type.
pub unsafe trait Wire: Copy + 'static {
    const NAME: &'static str;
    /// The layout version a sample of this type carries (2 or 3).
    const VERSION: u32;
    fn layout_version(&self) -> u32;
}

macro_rules! wire {
    ($version:expr; $($t:ident),*) => {$(
        // SAFETY: the ipc-types samples are #[repr(C)], padding-free (a test there pins the
        // layouts) and made of u32, u64 and f64 fields only.
        unsafe impl Wire for $t {
            const NAME: &'static str = stringify!($t);
            const VERSION: u32 = $version;
            fn layout_version(&self) -> u32 { self.header.layout_version }
        }
    )*};
}
wire!(
    LAYOUT_VERSION;
    StateSample,
    TorqueSample,
    FdiSample,
    GainsSample,
    FaultCommand
);
wire!(
    LAYOUT_VERSION_V3;
    StateSampleV3,
    TorqueSampleV3,
    FdiSampleV3,
    GainsSampleV3
);

/// The sample's bytes, as they lie in shared memory.
pub fn to_bytes<T: Wire>(s: &T) -> &[u8] {
    // SAFETY: T is padding-free plain data (the Wire contract), so all its bytes are initialized.
    unsafe { std::slice::from_raw_parts((s as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// A sample from its bytes; refuses a wrong size or another layout version.
pub fn from_bytes<T: Wire>(b: &[u8]) -> Result<T, WireError> {
    let want = std::mem::size_of::<T>();
    if b.len() != want {
        return Err(WireError::Size {
            what: T::NAME,
            got: b.len(),
            want,
        });
    }
    // SAFETY: the length matches and every byte pattern is a valid T (the Wire contract); the
    // payload buffer need not be aligned, hence read_unaligned.
    let s: T = unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) };
    if s.layout_version() != T::VERSION {
        return Err(WireError::Version {
            what: T::NAME,
            got: s.layout_version(),
            want: T::VERSION,
        });
    }
    Ok(s)
}

/// The header of a state payload of either contract (v2: 200 bytes, v3: 424), for a peer that
/// needs only its tick and stamp (`bridge latency`): the size must be the one its layout
/// version says.
pub fn state_header(b: &[u8]) -> Result<ipc_types::Header, WireError> {
    let (v2, v3) = (
        std::mem::size_of::<StateSample>(),
        std::mem::size_of::<StateSampleV3>(),
    );
    let version = b
        .get(..4)
        .map(|v| u32::from_le_bytes(v.try_into().expect("4 bytes")));
    match version {
        Some(LAYOUT_VERSION_V3) => from_bytes::<StateSampleV3>(b).map(|s| s.header),
        Some(LAYOUT_VERSION) => from_bytes::<StateSample>(b).map(|s| s.header),
        Some(got) if b.len() == v2 || b.len() == v3 => Err(WireError::Version {
            what: "state sample",
            got,
            want: if b.len() == v3 {
                LAYOUT_VERSION_V3
            } else {
                LAYOUT_VERSION
            },
        }),
        _ => Err(WireError::Size {
            what: "state sample (v2 or v3)",
            got: b.len(),
            want: v2,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Header;

    #[test]
    fn a_state_round_trips_and_sits_at_the_documented_offsets() {
        let s = StateSample {
            header: Header::new(42, 0),
            t: 0.42,
            q: [0.1, -0.2],
            deadline_misses: 3,
            ..Default::default()
        };
        let b = to_bytes(&s);
        assert_eq!(b.len(), 200);
        // docs/INTERFACES.md: tick at 8, q at 48, deadline_misses at 136.
        assert_eq!(u64::from_le_bytes(b[8..16].try_into().unwrap()), 42);
        assert_eq!(f64::from_le_bytes(b[48..56].try_into().unwrap()), 0.1);
        assert_eq!(u64::from_le_bytes(b[136..144].try_into().unwrap()), 3);
        assert_eq!(from_bytes::<StateSample>(b), Ok(s));
    }

    #[test]
    fn wrong_sizes_and_versions_are_refused() {
        let f = FdiSample {
            header: Header::new(1, 2),
            ..Default::default()
        };
        let b = to_bytes(&f).to_vec();
        assert!(matches!(
            from_bytes::<FdiSample>(&b[..100]),
            Err(WireError::Size {
                got: 100,
                want: 144,
                ..
            })
        ));
        assert!(from_bytes::<StateSample>(&b).is_err());
        let mut old = f;
        old.header.layout_version = 1;
        assert!(matches!(
            from_bytes::<FdiSample>(to_bytes(&old)),
            Err(WireError::Version { got: 1, .. })
        ));
    }

    #[test]
    fn a_v3_state_sits_at_the_documented_offsets_and_v2_is_refused_as_v3() {
        let mut s = StateSampleV3 {
            header: ipc_types::samples_v3::header_v3(7),
            t: 0.007,
            rate_hz: 1000.0,
            joints: 7,
            deadline_misses: 2,
            ..Default::default()
        };
        s.q[..7].copy_from_slice(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
        let b = to_bytes(&s);
        assert_eq!(b.len(), 424);
        // docs/INTERFACES.md, "Over Zenoh": version at 0, tick at 8, rate_hz at 48, joints at
        // 56, q at 64 (8 doubles), deadline_misses at 392.
        assert_eq!(u32::from_le_bytes(b[0..4].try_into().unwrap()), 3);
        assert_eq!(u64::from_le_bytes(b[8..16].try_into().unwrap()), 7);
        assert_eq!(f64::from_le_bytes(b[48..56].try_into().unwrap()), 1000.0);
        assert_eq!(u64::from_le_bytes(b[56..64].try_into().unwrap()), 7);
        assert_eq!(
            f64::from_le_bytes(b[64 + 6 * 8..64 + 7 * 8].try_into().unwrap()),
            0.7
        );
        assert_eq!(u64::from_le_bytes(b[392..400].try_into().unwrap()), 2);
        assert_eq!(from_bytes::<StateSampleV3>(b), Ok(s));
        assert_eq!(state_header(b).map(|h| h.tick), Ok(7));
        // A v2 state is not a v3 one, by size; a v3 state of version 2, by version.
        let v2 = StateSample {
            header: Header::new(5, 0),
            ..Default::default()
        };
        assert!(matches!(
            from_bytes::<StateSampleV3>(to_bytes(&v2)),
            Err(WireError::Size {
                got: 200,
                want: 424,
                ..
            })
        ));
        assert_eq!(state_header(to_bytes(&v2)).map(|h| h.tick), Ok(5));
        let mut old = s;
        old.header.layout_version = 2;
        assert!(matches!(
            from_bytes::<StateSampleV3>(to_bytes(&old)),
            Err(WireError::Version {
                got: 2,
                want: 3,
                ..
            })
        ));
        assert!(state_header(to_bytes(&old)).is_err());
        assert!(state_header(&[3, 0, 0, 0]).is_err());
    }
}
