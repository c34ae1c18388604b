//! Model files: a fixed header (magic, format version, payload length, CRC-32) before a bincode
//! payload. A file that is not ours, of another format version, truncated or corrupted is a clear
//! error, never a panic or a silently wrong model.
//!
//! Layout (little endian): `b"FTCFDIM\0"` · u32 format version · u64 payload length ·
//! u32 CRC-32 (IEEE) of the payload · payload (bincode 2, standard config, of [`ModelFile`]).

use crate::cusum::CusumModel;
use crate::manfis::ManfisModel;
use crate::observer::ObserverModel;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"FTCFDIM\0";
/// Bumped whenever [`ModelFile`] changes shape.
pub const FORMAT_VERSION: u32 = 2;
const HEADER_LEN: usize = 8 + 4 + 8 + 4;
/// The most a payload's decoding may claim (bincode counts each value at its in-memory size, a
/// container at its claimed length times its element size) before it is refused. A length
/// prefix is read before the bytes it counts, so without a bound a few corrupt bytes claiming
/// gigabytes make the decoder allocate them. The largest model that [`ModelFile::validate`] or
/// [`crate::anfis_file::AnfisFile::validate`] accepts is one ANFIS of `MAX_INPUTS` = 8 inputs with
/// `MAX_MFS` = 4 functions each, 4^8 rules × 9 consequents × 8 bytes = 4.7 MB (the shipped
/// model's payload is 34 kB): 16 MiB leaves a margin of three.
pub const DECODE_LIMIT: usize = 16 << 20;

#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    #[error("cannot read model file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{0} is not an fdi model file (bad magic)")]
    BadMagic(String),
    #[error("{path} has model format version {found}; this build reads version {expected} (retrain with `fdi train`)")]
    Version {
        path: String,
        found: u32,
        expected: u32,
    },
    #[error("{path} is truncated: {found} of {expected} bytes")]
    Truncated {
        path: String,
        found: usize,
        expected: usize,
    },
    #[error("{path} is corrupt: checksum {computed:08x} does not match the stored {stored:08x}")]
    Checksum {
        path: String,
        stored: u32,
        computed: u32,
    },
    #[error("{path} cannot be decoded: {detail}")]
    Decode { path: String, detail: String },
    #[error("{path} holds an invalid model: {detail}")]
    Invalid { path: String, detail: String },
}

/// How a model was made: enough to reproduce it and to judge it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingMeta {
    /// Seed of the protocol's trajectory draw used for training.
    pub seed: u64,
    /// Protocol description, e.g. "146 trajectories, train 0-75, calibrate 26-105".
    pub protocol: String,
    /// Rows of training data per estimator / approximator.
    pub data_rows: BTreeMap<String, u64>,
    /// Training and held-out metrics (RMSE etc.).
    pub metrics: BTreeMap<String, f64>,
    /// The command and build that produced the file.
    pub created_by: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    pub meta: TrainingMeta,
    pub manfis: ManfisModel,
    pub observer: ObserverModel,
    /// Version 2 on: the `cusum` method's residual model and thresholds.
    pub cusum: CusumModel,
}

impl ModelFile {
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let payload = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| e.to_string())?;
        let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        Ok(out)
    }

    /// Decodes and validates; `name` is used in error messages.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Self, ModelFileError> {
        let path = name.to_string();
        if bytes.len() < MAGIC.len() || &bytes[..8] != MAGIC {
            return Err(ModelFileError::BadMagic(path));
        }
        if bytes.len() < HEADER_LEN {
            return Err(ModelFileError::Truncated {
                path,
                found: bytes.len(),
                expected: HEADER_LEN,
            });
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if version != FORMAT_VERSION {
            return Err(ModelFileError::Version {
                path,
                found: version,
                expected: FORMAT_VERSION,
            });
        }
        let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes")) as usize;
        let stored = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
        let payload = &bytes[HEADER_LEN..];
        if payload.len() < len {
            return Err(ModelFileError::Truncated {
                path,
                found: bytes.len(),
                expected: HEADER_LEN.saturating_add(len),
            });
        }
        let payload = &payload[..len];
        let computed = crc32fast::hash(payload);
        if computed != stored {
            return Err(ModelFileError::Checksum {
                path,
                stored,
                computed,
            });
        }
        let config = bincode::config::standard().with_limit::<DECODE_LIMIT>();
        let (model, _): (ModelFile, usize) = bincode::serde::decode_from_slice(payload, config)
            .map_err(|e| ModelFileError::Decode {
                path: path.clone(),
                detail: e.to_string(),
            })?;
        model.validate().map_err(|detail| ModelFileError::Invalid {
            path: path.clone(),
            detail,
        })?;
        Ok(model)
    }

    pub fn load(path: &Path) -> Result<Self, ModelFileError> {
        let bytes = std::fs::read(path).map_err(|source| ModelFileError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    pub fn save(&self, path: &Path) -> Result<(), String> {
        let bytes = self.to_bytes()?;
        std::fs::write(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
    }

    pub fn validate(&self) -> Result<(), String> {
        self.observer.validate()?;
        // `ObserverModel::validate` checks the gain and the bands only, and the observer trusts
        // its durations as much: a NaN isolation window never isolates, a negative forgetting
        // time makes α̂ diverge. Found by tests/tests/fuzz.rs.
        let o = &self.observer;
        for (name, v) in [
            ("isolation_window_s", o.isolation_window_s),
            ("alpha_tau_s", o.alpha_tau_s),
            ("clear_after_s", o.clear_after_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("observer {name} = {v}"));
            }
        }
        self.cusum.validate()?;
        self.manfis.validate()
    }
}
