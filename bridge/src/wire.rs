//! A sample on the wire: the raw bytes of its `#[repr(C)]` layout (docs/INTERFACES.md), so a
//! client in any language decodes it with the documented offsets alone.

use ipc_types::{FaultCommand, FdiSample, GainsSample, StateSample, TorqueSample};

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
    fn layout_version(&self) -> u32;
}

macro_rules! wire {
    ($($t:ident),*) => {$(
        // SAFETY: the ipc-types samples are #[repr(C)], padding-free (a test there pins the
        // layouts) and made of u32, u64 and f64 fields only.
        unsafe impl Wire for $t {
            const NAME: &'static str = stringify!($t);
            fn layout_version(&self) -> u32 { self.header.layout_version }
        }
    )*};
}
wire!(
    StateSample,
    TorqueSample,
    FdiSample,
    GainsSample,
    FaultCommand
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
    if s.layout_version() != ipc_types::LAYOUT_VERSION {
        return Err(WireError::Version {
            what: T::NAME,
            got: s.layout_version(),
            want: ipc_types::LAYOUT_VERSION,
        });
    }
    Ok(s)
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
}
