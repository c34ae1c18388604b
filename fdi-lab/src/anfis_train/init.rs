//! The untrained models: MATLAB `genfis1`'s grid, quantile and k-means MF placement, and the
//! same model on raw inputs.

use serde::{Deserialize, Serialize};

use fdi::anfis::{Anfis, AnfisError, Bell, Normalizer};

use super::{check_structure, Dataset};

/// The untrained model of MATLAB `genfis1`: z-score normalizer fitted on
/// `data`, `mfs` bells per input spread over the normalized data range
/// [lo, hi] (a = (hi − lo)/(2(m − 1)), b = 2, centres evenly spaced from lo
/// to hi), consequents 0.
pub fn initial_model(data: &Dataset, mfs: usize) -> Result<Anfis, AnfisError> {
    let n = data.n_inputs();
    check_structure(n, mfs)?;
    let normalizer = Normalizer::fit(data.inputs(), n);
    let mut lo = vec![f64::INFINITY; n];
    let mut hi = vec![f64::NEG_INFINITY; n];
    for (x, _) in data.rows() {
        for j in 0..n {
            let z = normalizer.apply_one(j, x[j]);
            lo[j] = lo[j].min(z);
            hi[j] = hi[j].max(z);
        }
    }
    let mut all = Vec::with_capacity(n);
    for j in 0..n {
        // A constant input normalizes to 0 everywhere; give it a unit range
        // so that a > 0.
        let (l, h) = if hi[j] - lo[j] > 1e-12 {
            (lo[j], hi[j])
        } else {
            (lo[j] - 1.0, lo[j] + 1.0)
        };
        let span = h - l;
        let a = span / (2.0 * (mfs - 1) as f64);
        all.push(
            (0..mfs)
                .map(|k| Bell::new(a, 2.0, l + span * k as f64 / (mfs - 1) as f64))
                .collect(),
        );
    }
    let rules = mfs.pow(n as u32);
    Anfis::new(normalizer, all, vec![0.0; rules * (n + 1)])
}

/// Where the initial membership functions of each input sit.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Init {
    /// MATLAB `genfis1`: centres evenly spaced from the input's minimum to its maximum
    /// ([`initial_model`]).
    #[default]
    Grid,
    /// Centres at the input's quantiles (k + ½)/m, so that each MF covers about the same number
    /// of rows: a skewed input (most rows near 0, a few far out) gets its MFs where the data is.
    Quantile,
    /// Centres by one-dimensional k-means (Lloyd's iterations from the quantile centres) on each
    /// input: the MFs sit at the clusters of the data.
    Kmeans,
}

impl Init {
    pub const ALL: [Init; 3] = [Init::Grid, Init::Quantile, Init::Kmeans];

    pub fn name(self) -> &'static str {
        match self {
            Init::Grid => "grid",
            Init::Quantile => "quantile",
            Init::Kmeans => "kmeans",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| format!("unknown MF initialisation '{s}' (grid, quantile, kmeans)"))
    }
}

/// Lloyd's iterations stop after this many rounds at the latest (1-D k-means on sorted data
/// converges in a few dozen).
const KMEANS_MAX_ITER: usize = 200;

/// The untrained model with the MF centres placed by `init` on the normalized inputs (same
/// normalizer and b = 2 as [`initial_model`]; `Init::Grid` is [`initial_model`] exactly). For
/// quantile and k-means centres c_0 < … < c_{m−1}, the width of MF k is half the mean gap to
/// its neighbours, so that adjacent MFs cross near membership ½ as on the grid.
pub fn initial_model_with(data: &Dataset, mfs: usize, init: Init) -> Result<Anfis, AnfisError> {
    let mut model = initial_model(data, mfs)?;
    if init == Init::Grid {
        return Ok(model);
    }
    let n = data.n_inputs();
    for j in 0..n {
        let mut z: Vec<f64> = data
            .rows()
            .map(|(x, _)| model.normalizer.apply_one(j, x[j]))
            .collect();
        z.sort_by(f64::total_cmp);
        // An input with fewer distinct values than MFs (a switch, a constant) has no m
        // quantiles or clusters worth the name: it keeps the grid.
        let distinct = 1 + z.windows(2).filter(|w| w[1] - w[0] > 1e-9).count();
        if distinct < mfs {
            continue;
        }
        let mut c: Vec<f64> = (0..mfs)
            .map(|k| quantile_sorted(&z, (k as f64 + 0.5) / mfs as f64))
            .collect();
        if init == Init::Kmeans {
            kmeans_1d(&z, &mut c);
        }
        // Coinciding centres would give a zero width.
        if c.windows(2).any(|w| w[1] - w[0] <= 1e-9) {
            continue;
        }
        for (k, mf) in model.mfs[j].iter_mut().enumerate() {
            let left = (k > 0).then(|| c[k] - c[k - 1]);
            let right = (k + 1 < mfs).then(|| c[k + 1] - c[k]);
            let gap = match (left, right) {
                (Some(l), Some(r)) => (l + r) / 2.0,
                (Some(g), None) | (None, Some(g)) => g,
                (None, None) => 1.0,
            };
            *mf = Bell::new(gap / 2.0, 2.0, c[k]);
        }
    }
    model.validate()?;
    Ok(model)
}

/// Linear interpolation between order statistics of sorted, non-empty `z` (p in [0, 1]).
fn quantile_sorted(z: &[f64], p: f64) -> f64 {
    let pos = p * (z.len() - 1) as f64;
    let i = pos.floor() as usize;
    let frac = pos - i as f64;
    match z.get(i + 1) {
        Some(&next) => z[i] + frac * (next - z[i]),
        None => z[i],
    }
}

/// Lloyd's k-means on sorted 1-D data from the sorted centres `c`: each point goes to the
/// nearest centre, which for sorted centres means between the midpoints; an emptied cluster
/// keeps its centre. Deterministic: no random restart.
fn kmeans_1d(z: &[f64], c: &mut [f64]) {
    for _ in 0..KMEANS_MAX_ITER {
        let mut sum = vec![0.0; c.len()];
        let mut count = vec![0usize; c.len()];
        let mut k = 0;
        for &v in z {
            while k + 1 < c.len() && v > (c[k] + c[k + 1]) / 2.0 {
                k += 1;
            }
            sum[k] += v;
            count[k] += 1;
        }
        let mut moved = false;
        for ((ck, s), n) in c.iter_mut().zip(&sum).zip(&count) {
            if *n > 0 {
                let next = s / *n as f64;
                moved |= next != *ck;
                *ck = next;
            }
        }
        if !moved {
            break;
        }
    }
}

/// The same function of the raw inputs with an identity normalizer: every MF's centre and
/// width mapped from z back to x (μ((x − c)/a) is unchanged, b too). Only for an untrained
/// model (all consequents 0), whose output does not depend on the normalizer; a trained one's
/// consequents act on z and would need mapping too.
pub fn without_normalizer(model: Anfis) -> Result<Anfis, AnfisError> {
    if model.consequents.iter().any(|c| *c != 0.0) {
        return Err(AnfisError::InvalidModel(
            "only an untrained model can drop its normalizer".into(),
        ));
    }
    let norm = &model.normalizer;
    let mfs = model
        .mfs
        .iter()
        .enumerate()
        .map(|(j, mfs)| {
            let (m, sd) = (norm.mean[j], norm.std[j]);
            mfs.iter()
                .map(|mf| Bell::new(mf.a * sd, mf.b, mf.c * sd + m))
                .collect()
        })
        .collect();
    Anfis::new(
        Normalizer::identity(model.n_inputs()),
        mfs,
        model.consequents,
    )
}
