//! Behaviour cloning, the paper's BC baseline: the policy mean regressed on demonstration
//! pairs by mean squared error ([`super::nets::regress`]); this file holds its settings.

use serde::{Deserialize, Serialize};

/// BC's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcConfig {
    /// Adam learning rate (ML-Agents' behavioral cloning: 3e-4).
    pub learning_rate: f64,
    /// Demonstration pairs per minibatch.
    pub minibatch: usize,
    /// Minibatch steps per training iteration.
    pub updates: usize,
    /// Standard deviation of the actions the cloned policy samples while it is rolled out
    /// (for the training curves; evaluation uses the mean).
    pub rollout_std: f32,
    /// The other models with demos: strength of ML-Agents' `behavioral_cloning`
    /// auxiliary, `updates` minibatch steps of this regression after each policy update at
    /// learning rate `strength × the policy's`, fading linearly to 0 over
    /// `auxiliary_steps` env steps (0: constant). 0 turns it off (the paper's setup).
    pub auxiliary_strength: f32,
    pub auxiliary_steps: u64,
    /// The auxiliary regresses only the demo rows whose UAV is airborne (`uav/airborne`:
    /// its lifts and flights), so the drive is left to the reward and GAIL; false: every
    /// row. BC pretraining always reads every row.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub auxiliary_airborne_only: bool,
}

/// The demo rows (of `obs_dim` entries each) whose `uav/airborne` entry, at `airborne`,
/// is set: what `auxiliary_airborne_only` clones.
pub fn airborne_rows(obs: &[f32], obs_dim: usize, airborne: usize) -> Vec<usize> {
    obs.chunks(obs_dim)
        .enumerate()
        .filter(|(_, row)| row[airborne] > 0.5)
        .map(|(i, _)| i)
        .collect()
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig {
            learning_rate: 1e-3,
            minibatch: 256,
            updates: 200,
            rollout_std: 0.1,
            auxiliary_strength: 0.0,
            auxiliary_steps: 0,
            auxiliary_airborne_only: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::{Mlp, regress, tensor2, values};
    use crate::rng::Rng;

    #[test]
    fn bc_recovers_a_known_linear_policy() {
        let device = crate::learn::device();
        let mut rng = Rng::new(8);
        // a = W o + b with W = [[0.5, −0.3, 0.2], [0.1, 0.4, −0.6]], b = [0.05, −0.1].
        let w = [[0.5f32, -0.3, 0.2], [0.1, 0.4, -0.6]];
        let b = [0.05f32, -0.1];
        let n = 2000;
        let obs: Vec<f32> = (0..3 * n).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        let actions: Vec<f32> = (0..n)
            .flat_map(|i| {
                let o = &obs[3 * i..3 * i + 3];
                (0..2)
                    .map(move |r| (0..3).map(|c| w[r][c] * o[c]).sum::<f32>() + b[r])
                    .collect::<Vec<_>>()
            })
            .collect();
        let linear = Mlp::new(3, &[], 2, &mut Rng::new(2), &device);
        let config = BcConfig {
            learning_rate: 1e-2,
            minibatch: 128,
            updates: 600,
            rollout_std: 0.1,
            ..BcConfig::default()
        };
        let (fitted, loss) = regress(
            linear,
            &mut crate::learn::adam::adam(),
            &obs,
            &actions,
            n,
            config.minibatch,
            config.updates,
            config.learning_rate,
            &mut rng,
        );
        assert!(loss < 1e-4, "loss {loss}");
        // Read W and b back through the network: its output at 0 and at the unit vectors.
        let probe = [
            0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let out = values(fitted.forward(tensor2(&probe, 4, 3, &device)));
        for r in 0..2 {
            assert!((out[r] - b[r]).abs() < 0.02, "bias {r}: {}", out[r]);
            for c in 0..3 {
                let got = out[(c + 1) * 2 + r] - out[r];
                assert!((got - w[r][c]).abs() < 0.02, "W[{r}][{c}] = {got}");
            }
        }
    }

    #[test]
    fn the_airborne_rows_are_those_whose_flag_is_set() {
        // Three entries a row, the flag at 1: rows 1 and 3 fly.
        let obs = [0.2, 0.0, 5.0, 0.1, 1.0, 5.0, 0.4, 0.0, 1.0, 0.3, 1.0, 0.0];
        assert_eq!(airborne_rows(&obs, 3, 1), vec![1, 3]);
        assert_eq!(airborne_rows(&obs, 3, 2), vec![0, 1, 2]);
    }
}
