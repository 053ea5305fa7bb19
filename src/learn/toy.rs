//! The paper's Fig. 1 task: one state, a 2-D action, reward −‖a‖² (optimum a = 0). Three
//! updates on the same samples show why PPO-CMA: the unclipped surrogate run for many
//! minibatches drifts (negative-advantage actions push the mean away), PPO's clipped
//! surrogate stalls short of the optimum as its variance shrinks, PPO-CMA gets there.

use super::batch::{Batch, normal};
use super::gae::scale_by_std;
use super::nets::Mlp;
use super::policy::Policy;
use super::ppo::{PpoConfig, PpoPolicy};
use super::ppo_cma::{CmaConfig, CmaPolicy};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// The toy's actions lie in `[−3, 3]²` (PPO-CMA's soft clip needs bounds; the optimum
/// and the start `(1, 1)` are well inside).
pub const TOY_ACTION_BOUND: f32 = 3.0;

/// The toy's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ToyConfig {
    pub iterations: usize,
    /// Actions sampled per iteration.
    pub samples: usize,
    pub initial_mean: [f32; 2],
    pub initial_std: f32,
    pub learning_rate: f64,
    pub minibatch: usize,
    /// Minibatch updates per network per iteration.
    pub updates_per_iteration: usize,
}

impl Default for ToyConfig {
    fn default() -> Self {
        ToyConfig {
            iterations: 60,
            samples: 128,
            initial_mean: [1.0, 1.0],
            initial_std: 0.2,
            learning_rate: 0.01,
            minibatch: 32,
            updates_per_iteration: 20,
        }
    }
}

/// The three methods of Fig. 1's rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ToyMethod {
    /// The PPO surrogate without clipping, many minibatches on the same data.
    PolicyGradient,
    /// PPO's clipped surrogate (ε = 0.2).
    Ppo,
    /// PPO-CMA with mirroring.
    PpoCma,
}

/// One iteration: the policy before the update and the actions it sampled.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ToyIteration {
    pub mean: [f32; 2],
    pub std: [f32; 2],
    pub actions: Vec<[f32; 2]>,
    pub advantages: Vec<f32>,
}

/// Runs `method` on the toy and returns every iteration, then the final policy.
pub fn run_toy(
    method: ToyMethod,
    config: &ToyConfig,
    seed: u64,
) -> (Vec<ToyIteration>, ToyIteration) {
    let device = super::device();
    let mean_net = Mlp::new(1, &[], 2, &mut Rng::new(seed), &device)
        .with_output(&config.initial_mean, &device);
    let mut learner = match method {
        ToyMethod::PpoCma => {
            let var_net = Mlp::new(1, &[], 2, &mut Rng::new(seed), &device);
            let cma = CmaConfig {
                learning_rate: config.learning_rate,
                minibatch: config.minibatch,
                updates_per_iteration: config.updates_per_iteration,
                ..CmaConfig::default()
            };
            Policy::Cma(Box::new(
                CmaPolicy::new(mean_net, var_net, TOY_ACTION_BOUND, cma, &device)
                    .starting_at(&config.initial_mean, &[config.initial_std; 2]),
            ))
        }
        ToyMethod::Ppo | ToyMethod::PolicyGradient => {
            let ppo = PpoConfig {
                learning_rate: config.learning_rate,
                minibatch: config.minibatch,
                updates_per_iteration: config.updates_per_iteration,
                clip: (method == ToyMethod::Ppo).then_some(0.2),
                entropy: 0.0,
            };
            let std = [config.initial_std; 2];
            Policy::Ppo(Box::new(PpoPolicy::new(mean_net, &std, ppo, &device)))
        }
    };
    let mut rng = Rng::new(seed);
    let n = config.samples;
    let obs = vec![1.0f32; n];
    let policy_now = |learner: &Policy| learner.mean_var(&obs, n);
    let mut history = Vec::new();
    for _ in 0..config.iterations {
        let (mean, var) = policy_now(&learner);
        let actions: Vec<f32> = (0..2 * n)
            .map(|i| mean[i] + var[i].sqrt() * normal(&mut rng))
            .collect();
        let rewards: Vec<f32> = actions
            .chunks(2)
            .map(|a| -(a[0] * a[0] + a[1] * a[1]))
            .collect();
        // One state, one step: the advantage is the reward minus its mean (the value).
        let baseline = rewards.iter().sum::<f32>() / n as f32;
        let mut advantages: Vec<f32> = rewards.iter().map(|r| r - baseline).collect();
        scale_by_std(&mut advantages, 1e-8);
        history.push(ToyIteration {
            mean: [mean[0], mean[1]],
            std: [var[0].sqrt(), var[1].sqrt()],
            actions: actions.chunks(2).map(|a| [a[0], a[1]]).collect(),
            advantages: advantages.clone(),
        });
        let batch = Batch {
            obs_dim: 1,
            act_dim: 2,
            obs: obs.clone(),
            executed: actions.clone(),
            actions,
            advantages,
            old_mean: mean,
            old_var: var,
        };
        learner.update(&batch, &|rows| rows.to_vec(), &mut rng);
    }
    let (mean, var) = policy_now(&learner);
    let last = ToyIteration {
        mean: [mean[0], mean[1]],
        std: [var[0].sqrt(), var[1].sqrt()],
        actions: Vec::new(),
        advantages: Vec::new(),
    };
    (history, last)
}

/// ‖μ‖ of an iteration.
pub fn mean_norm(it: &ToyIteration) -> f32 {
    (it.mean[0] * it.mean[0] + it.mean[1] * it.mean[1]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ppo_cma_reaches_the_optimum_without_collapsing_its_variance_on_the_way() {
        let config = ToyConfig::default();
        let (history, last) = run_toy(ToyMethod::PpoCma, &config, 0);
        assert!(
            mean_norm(&last) < 0.05,
            "PPO-CMA ends at ‖μ‖ = {}",
            mean_norm(&last)
        );
        // While still far from the optimum, its exploration stays wide.
        for it in history.iter().filter(|it| mean_norm(it) > 0.3) {
            assert!(
                it.std[0].min(it.std[1]) > 0.05,
                "variance collapsed at ‖μ‖ = {}: σ = {:?}",
                mean_norm(it),
                it.std
            );
        }
    }
}
