//! The networks' inputs: the running mean and variance that normalise them
//! ([`RunningNorm`], Welford) and the per-target features derived from the observation
//! ([`TargetFeatures`]: offset direction and log distance).

use super::config::TrainConfig;
use serde::{Deserialize, Serialize};

/// Where one target's entries sit in the observation, for [`TargetFeatures`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetEntries {
    pub dx: usize,
    pub dz: usize,
    pub collected: usize,
}

/// Features derived from the observation's target entries (`target_directions`).
///
/// The observation gives a target's offset over the floor's size, so on the 50 m paper
/// scene the 0.75 m pick-up radius is 0.015 of a unit and a target 5 m away differs from
/// one under the AGV by 0.1, next to 200 ray entries of order 1: a network fitted to the
/// planner's labels took "stopped 5 m short of the target" for "cruising with the target
/// elsewhere" (their nearest demo states, docs/training.md) and stalled there.
/// Per target these add `dir_x`, `dir_z` (the offset over its length) and `ln(r + 10⁻³)`
/// of the length `r` in floor units, which resolve every scale from millimetres to the
/// whole floor. A collected target reads `(0, 0, 0)`: no direction, as far as the floor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetFeatures {
    pub targets: Vec<TargetEntries>,
}

impl TargetFeatures {
    /// Features per target.
    pub const PER_TARGET: usize = 3;

    /// The features `config.target_directions` asks for, on entries `names`.
    pub fn for_config(config: &TrainConfig, names: &[String]) -> Result<TargetFeatures, String> {
        if config.target_directions {
            TargetFeatures::for_names(names)
        } else {
            Ok(TargetFeatures::default())
        }
    }

    /// Finds every `target/<name>/dx` with its `dz` and `collected` among `names`.
    pub fn for_names(names: &[String]) -> Result<TargetFeatures, String> {
        let find = |name: String| {
            names
                .iter()
                .position(|n| *n == name)
                .ok_or_else(|| format!("target_directions: the observation has no entry {name:?}"))
        };
        let mut targets = Vec::new();
        for (dx, name) in names.iter().enumerate() {
            if let Some(target) = name
                .strip_prefix("target/")
                .and_then(|rest| rest.strip_suffix("/dx"))
            {
                targets.push(TargetEntries {
                    dx,
                    dz: find(format!("target/{target}/dz"))?,
                    collected: find(format!("target/{target}/collected"))?,
                });
            }
        }
        if targets.is_empty() {
            return Err("target_directions: the observation has no target/<name>/dx entry".into());
        }
        Ok(TargetFeatures { targets })
    }

    /// Entries added after the observation.
    pub fn len(&self) -> usize {
        self.targets.len() * Self::PER_TARGET
    }

    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Appends the features of the raw observation `raw` to `out`.
    pub fn append(&self, raw: &[f32], out: &mut Vec<f32>) {
        for t in &self.targets {
            let (dx, dz) = (raw[t.dx], raw[t.dz]);
            let r = (dx * dx + dz * dz).sqrt();
            if raw[t.collected] > 0.5 || !r.is_finite() {
                out.extend_from_slice(&[0.0, 0.0, 0.0]);
            } else if r < 1e-6 {
                out.extend_from_slice(&[0.0, 0.0, (r + 1e-3).ln()]);
            } else {
                out.extend_from_slice(&[dx / r, dz / r, (r + 1e-3).ln()]);
            }
        }
    }
}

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

    /// `(x − mean) / std` of the raw observation `x` and its derived features, clipped
    /// to ±5.
    pub fn normalize(&self, x: &[f32]) -> Vec<f32> {
        self.inputs(x)
            .iter()
            .enumerate()
            .map(|(i, v)| {
                if self.hidden.contains(&i) {
                    return 0.0;
                }
                let var = if self.count > 1.0 {
                    self.m2[i] / self.count
                } else {
                    1.0
                };
                ((f64::from(*v) - self.mean[i]) / var.sqrt().max(1e-4)).clamp(-5.0, 5.0) as f32
            })
            .collect()
    }

    /// [`RunningNorm::normalize`] of every row of `rows` (raw, [`RunningNorm::raw_dim`]
    /// wide).
    pub fn normalize_rows(&self, rows: &[f32]) -> Vec<f32> {
        rows.chunks(self.raw_dim().max(1))
            .flat_map(|r| self.normalize(r))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_features_are_the_offsets_direction_and_log_distance() {
        let names: Vec<String> = [
            "agv/x",
            "target/red/dx",
            "target/red/dz",
            "target/red/dy",
            "target/red/collected",
            "target/blue/dx",
            "target/blue/dz",
            "target/blue/dy",
            "target/blue/collected",
        ]
        .iter()
        .map(|n| n.to_string())
        .collect();
        let features = TargetFeatures::for_names(&names).unwrap();
        assert_eq!(features.len(), 6);
        // red 3-4-5 away over the floor's size; blue collected.
        let raw = [0.5, 0.03, -0.04, 0.2, 0.0, 0.4, 0.1, 0.3, 1.0];
        let mut out = Vec::new();
        features.append(&raw, &mut out);
        let want = [0.6, -0.8, (0.05f32 + 1e-3).ln(), 0.0, 0.0, 0.0];
        for (got, want) in out.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{out:?} against {want:?}");
        }
        // Right under a target: no direction, the smallest distance.
        let mut under = Vec::new();
        features.append(&[0.5, 0.0, 0.0, 0.2, 0.0, 0.4, 0.1, 0.3, 1.0], &mut under);
        assert_eq!(&under[..3], &[0.0, 0.0, 1e-3f32.ln()]);
        // A layout without targets, or with a target's entry missing, is refused.
        assert!(TargetFeatures::for_names(&names[..1]).is_err());
        assert!(TargetFeatures::for_names(&names[..3]).is_err());
    }
}
