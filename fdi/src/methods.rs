//! The fdi methods the shipped binary offers, and where their models come from.

use crate::model_file::ModelFile;
use crate::observer::Observer;
use crate::Diagnoser;
use std::path::Path;

/// An fdi method: `--method` of `fdi serve` and `method` of a supervisor fdi variant, under the
/// same names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The best M-ANFIS variant (default).
    Manfis,
    /// The paper's M-ANFIS variant, as published.
    ManfisPaper,
    /// Generalized-momentum observer on the nominal model.
    Observer,
    /// Momentum residual corrected by an identified healthy-residual model, CUSUM tests of a
    /// loss of effectiveness per joint.
    Cusum,
}

impl Method {
    pub const ALL: [Method; 4] = [
        Method::Manfis,
        Method::ManfisPaper,
        Method::Observer,
        Method::Cusum,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Manfis => "manfis",
            Method::ManfisPaper => "manfis-paper",
            Method::Observer => "observer",
            Method::Cusum => "cusum",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                format!("unknown fdi method '{s}' (manfis, manfis-paper, observer, cusum)")
            })
    }
}

/// The model trained by `fdi train` from the default seed, built into the binary so that the
/// stack runs from a fresh clone.
pub const DEFAULT_MODEL: &[u8] = include_bytes!("../models/default.fdim");

pub fn load_model(path: Option<&Path>) -> anyhow::Result<ModelFile> {
    Ok(match path {
        Some(p) => ModelFile::load(p)?,
        None => ModelFile::from_bytes(DEFAULT_MODEL, "<built-in default model>")?,
    })
}

/// The diagnoser of `method` from a model file already in memory (the one builder: the fdi
/// process, the evaluation and the tests all go through it).
pub fn diagnoser(method: Method, file: &ModelFile, instance: u32) -> Box<dyn Diagnoser + Send> {
    use crate::manfis::{ManfisDiagnoser, Variant};
    match method {
        Method::Observer => Box::new(Observer::new(file.observer, instance)),
        Method::Cusum => Box::new(crate::cusum::CusumDiagnoser::new(file.cusum, instance)),
        Method::Manfis => Box::new(ManfisDiagnoser::new(&file.manfis, Variant::Best, instance)),
        Method::ManfisPaper => {
            Box::new(ManfisDiagnoser::new(&file.manfis, Variant::Paper, instance))
        }
    }
}

/// Loads the model (`None`: the built-in default) and builds the diagnoser of `method`.
pub fn build(
    method: Method,
    model: Option<&Path>,
    instance: u32,
) -> anyhow::Result<Box<dyn Diagnoser + Send>> {
    Ok(diagnoser(method, &load_model(model)?, instance))
}
