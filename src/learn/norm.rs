//! The networks' inputs normalised: the running mean and variance of the observation and
//! of the features derived from it ([`RunningNorm`], Welford; the features are
//! [`TargetFeatures`], in `target_features`).

use super::target_features::TargetFeatures;
use serde::{Deserialize, Serialize};

/// Running mean and variance of the networks' inputs (Welford), used to normalise them:
/// the observation's entries, then the [`TargetFeatures`] derived from them, if any.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    pub count: f64,
    pub mean: Vec<f64>,
    pub m2: Vec<f64>,
    /// Entries no network sees (`hidden_observations`): normalised to 0.
    #[serde(default)]
    pub hidden: Vec<usize>,
    /// Features derived from each raw observation and appended to it.
    #[serde(default)]
    pub derived: TargetFeatures,
    /// The inputs pass through as they are, the statistics only kept
    /// (`normalize_observations: false`, ML-Agents' default `normalize: false`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub pass_through: bool,
    /// The smallest standard deviation an entry is divided by (`normalize_min_std`).
    #[serde(
        default = "default_min_std",
        skip_serializing_if = "is_default_min_std"
    )]
    pub min_std: f64,
}

/// [`RunningNorm::min_std`] unless a config sets it: small enough that every entry
/// that varies at all is scaled to unit variance.
pub const DEFAULT_MIN_STD: f64 = 1e-4;

fn default_min_std() -> f64 {
    DEFAULT_MIN_STD
}

pub(crate) fn is_default_min_std(v: &f64) -> bool {
    *v == DEFAULT_MIN_STD
}

impl RunningNorm {
    /// A normaliser of `dim` raw entries and no derived features.
    pub fn new(dim: usize) -> Self {
        RunningNorm::with_features(dim, TargetFeatures::default())
    }

    /// A normaliser of `dim` raw entries followed by `derived`'s features.
    pub fn with_features(dim: usize, derived: TargetFeatures) -> Self {
        let width = dim + derived.len();
        RunningNorm {
            count: 0.0,
            mean: vec![0.0; width],
            m2: vec![0.0; width],
            hidden: Vec::new(),
            derived,
            pass_through: false,
            min_std: DEFAULT_MIN_STD,
        }
    }

    /// Entries of a raw observation.
    pub fn raw_dim(&self) -> usize {
        self.mean.len().saturating_sub(self.derived.len())
    }

    /// Entries of a network input: the raw observation's and the derived ones.
    pub fn input_dim(&self) -> usize {
        self.mean.len()
    }

    /// The raw observation `x` with its derived features appended.
    fn inputs<'a>(&self, x: &'a [f32]) -> std::borrow::Cow<'a, [f32]> {
        if self.derived.is_empty() {
            return std::borrow::Cow::Borrowed(x);
        }
        let mut row = Vec::with_capacity(self.mean.len());
        row.extend_from_slice(x);
        self.derived.append(x, &mut row);
        std::borrow::Cow::Owned(row)
    }

    pub fn update(&mut self, x: &[f32]) {
        if self.derived.is_empty() {
            self.accumulate(x);
        } else {
            let row = self.inputs(x).into_owned();
            self.accumulate(&row);
        }
    }

    fn accumulate(&mut self, x: &[f32]) {
        self.count += 1.0;
        for (i, v) in x.iter().enumerate() {
            let d = f64::from(*v) - self.mean[i];
            self.mean[i] += d / self.count;
            self.m2[i] += d * (f64::from(*v) - self.mean[i]);
        }
    }

    /// `(x − mean) / max(std, min_std)` of the raw observation `x` and its derived
    /// features, clipped to ±5 (or `x` and its features as they are, with `pass_through`);
    /// hidden entries read 0.
    pub fn normalize(&self, x: &[f32]) -> Vec<f32> {
        self.normalize_masked(x, &self.hidden_mask())
    }

    /// Which network inputs are hidden, one flag per entry: `hidden` as a lookup, so a
    /// row costs the same with 200 hidden entries as with one.
    fn hidden_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.mean.len()];
        for &i in &self.hidden {
            if let Some(m) = mask.get_mut(i) {
                *m = true;
            }
        }
        mask
    }

    fn normalize_masked(&self, x: &[f32], hidden: &[bool]) -> Vec<f32> {
        self.inputs(x)
            .iter()
            .enumerate()
            .map(|(i, v)| {
                if hidden[i] {
                    return 0.0;
                }
                if self.pass_through {
                    return *v;
                }
                let var = if self.count > 1.0 {
                    self.m2[i] / self.count
                } else {
                    1.0
                };
                ((f64::from(*v) - self.mean[i]) / var.sqrt().max(self.min_std)).clamp(-5.0, 5.0)
                    as f32
            })
            .collect()
    }

    /// [`RunningNorm::normalize`] of every row of `rows` (raw, [`RunningNorm::raw_dim`]
    /// wide).
    pub fn normalize_rows(&self, rows: &[f32]) -> Vec<f32> {
        let hidden = self.hidden_mask();
        rows.chunks(self.raw_dim().max(1))
            .flat_map(|r| self.normalize_masked(r, &hidden))
            .collect()
    }
}
