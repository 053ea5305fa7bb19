//! Behaviour cloning: regress the policy mean on demonstration pairs (mean squared error),
//! the paper's BC baseline.

use super::nets::{Mlp, tensor2};
use crate::rng::Rng;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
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
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig {
            learning_rate: 1e-3,
            minibatch: 256,
            updates: 200,
            rollout_std: 0.1,
        }
    }
}

/// Fits `mean` to map `obs` (n × d) to `actions` (n × k) with a fresh optimizer; returns
/// it and the last loss.
pub fn fit_bc(
    mean: Mlp,
    obs: &[f32],
    actions: &[f32],
    n: usize,
    config: &BcConfig,
    rng: &mut Rng,
    device: &Device,
) -> (Mlp, f32) {
    let mut optim = AdamConfig::new().init();
    bc_steps(mean, &mut optim, obs, actions, n, config, rng, device)
}

/// `config.updates` minibatch steps of mean squared error with `optim`.
#[allow(clippy::too_many_arguments)]
pub fn bc_steps(
    mut mean: Mlp,
    optim: &mut ModuleOptimizer,
    obs: &[f32],
    actions: &[f32],
    n: usize,
    config: &BcConfig,
    rng: &mut Rng,
    device: &Device,
) -> (Mlp, f32) {
    let (d, k) = (obs.len() / n, actions.len() / n);
    let m = config.minibatch.min(n);
    let mut last = f32::NAN;
    for _ in 0..config.updates {
        let (mut x, mut y) = (Vec::with_capacity(m * d), Vec::with_capacity(m * k));
        for _ in 0..m {
            let i = (rng.next_u64() % n as u64) as usize;
            x.extend_from_slice(&obs[i * d..(i + 1) * d]);
            y.extend_from_slice(&actions[i * k..(i + 1) * k]);
        }
        let pred = mean.forward(tensor2(&x, m, d, device));
        let loss = (pred - tensor2(&y, m, k, device)).powf_scalar(2.0).mean();
        last = loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &mean);
        mean = optim.step(config.learning_rate, mean, grads);
    }
    (mean, last)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::values;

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
        };
        let (fitted, loss) = fit_bc(linear, &obs, &actions, n, &config, &mut rng, &device);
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
}
