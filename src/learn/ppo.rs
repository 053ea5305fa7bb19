//! PPO's clipped surrogate (Schulman et al. 2017) with a state-independent log standard
//! deviation, and the same surrogate unclipped (plain policy gradient run for many
//! minibatches: the drift of the paper's Fig. 1).

use super::batch::{Batch, gaussian_log_prob};
use super::nets::{Mlp, tensor2, values};
use super::shards::{rows_of, sharded_gradients};
use super::weights::{load_trained, save_trained};
use crate::rng::Rng;
use burn::module::Param;
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// PPO's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Adam learning rate.
    pub learning_rate: f64,
    pub minibatch: usize,
    /// Minibatch updates per iteration.
    pub updates_per_iteration: usize,
    /// Clip range ε of the probability ratio (PPO: 0.2); `None` is the unclipped surrogate.
    pub clip: Option<f32>,
    /// Entropy bonus coefficient.
    pub entropy: f32,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            learning_rate: 5e-4,
            minibatch: 512,
            updates_per_iteration: 100,
            clip: Some(0.2),
            entropy: 0.0,
        }
    }
}

/// PPO's policy: a mean network and a state-independent log standard deviation.
#[derive(Module, Debug)]
pub struct GaussPolicy {
    pub mean: Mlp,
    pub log_std: Param<Tensor<1>>,
}

/// A PPO learner: the policy and its optimizer.
pub struct PpoPolicy {
    pub policy: GaussPolicy,
    optim: ModuleOptimizer,
    pub config: PpoConfig,
    device: Device,
}

impl PpoPolicy {
    pub fn new(mean: Mlp, initial_std: &[f32], config: PpoConfig, device: &Device) -> Self {
        let log_std: Vec<f32> = initial_std.iter().map(|s| s.ln()).collect();
        let log_std = Param::from_tensor(Tensor::from_data(
            TensorData::new(log_std, [initial_std.len()]),
            device,
        ));
        PpoPolicy {
            policy: GaussPolicy { mean, log_std },
            optim: crate::learn::adam::adam(),
            config,
            device: device.clone(),
        }
    }

    /// Writes the policy and its optimizer's state into `dir`.
    pub fn save(&self, dir: &std::path::Path) -> Result<(), String> {
        save_trained(&self.policy, &self.optim, dir, "policy", "policy")
    }

    /// Loads what [`PpoPolicy::save`] wrote; other shapes are an error.
    pub fn load(mut self, dir: &std::path::Path) -> Result<Self, String> {
        (self.policy, self.optim) = load_trained(self.policy, self.optim, dir, "policy", "policy")?;
        Ok(self)
    }

    /// One minibatch step of behaviour cloning: the mean regressed on demonstrated
    /// actions by mean squared error. Returns the loss.
    pub fn clone_step(&mut self, x: &[f32], a: &[f32], m: usize, learning_rate: f64) -> f32 {
        let (d, k) = (x.len() / m, a.len() / m);
        let dev = &self.device;
        let (grads, value) = sharded_gradients(&self.policy, m, &|policy, r| {
            let n = r.len();
            let mean = policy.mean.forward(tensor2(rows_of(x, m, &r), n, d, dev));
            (mean - tensor2(rows_of(a, m, &r), n, k, dev))
                .powf_scalar(2.0)
                .mean()
        });
        self.policy = self.optim.step(learning_rate, self.policy.clone(), grads);
        value
    }

    pub fn mean_var(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        let mean = self.policy.mean.infer(obs, n);
        let var: Vec<f32> = values(self.policy.log_std.val().inner())
            .iter()
            .map(|s| (2.0 * s).exp())
            .collect();
        let k = var.len();
        (mean, (0..n * k).map(|i| var[i % k]).collect())
    }

    /// `updates_per_iteration` minibatch steps on the (clipped) surrogate; `batch.obs` are
    /// raw, `normalize` maps them to the network's input.
    pub fn update(
        &mut self,
        batch: &Batch,
        normalize: &dyn Fn(&[f32]) -> Vec<f32>,
        rng: &mut Rng,
    ) -> f32 {
        let (k, n) = (batch.act_dim, batch.len());
        let obs = normalize(&batch.obs);
        // The networks' input width: the observation's entries and any derived ones.
        let d = obs.len() / n.max(1);
        let m = self.config.minibatch.min(n).max(1);
        let mut last = 0.0;
        for _ in 0..self.config.updates_per_iteration {
            let (mut x, mut a, mut adv, mut logp_old) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for _ in 0..m {
                let i = (rng.next_u64() % n as u64) as usize;
                x.extend_from_slice(&obs[i * d..(i + 1) * d]);
                a.extend_from_slice(&batch.actions[i * k..(i + 1) * k]);
                adv.push(batch.advantages[i]);
                logp_old.push(gaussian_log_prob(
                    &batch.actions[i * k..(i + 1) * k],
                    &batch.old_mean[i * k..(i + 1) * k],
                    &batch.old_var[i * k..(i + 1) * k],
                ));
            }
            let dev = &self.device;
            let (grads, loss) = sharded_gradients(&self.policy, m, &|policy, r| {
                let n = r.len();
                let (x, a) = (
                    tensor2(rows_of(&x, m, &r), n, d, dev),
                    tensor2(rows_of(&a, m, &r), n, k, dev),
                );
                let adv = tensor2(&adv[r.clone()], n, 1, dev);
                let logp_old = tensor2(&logp_old[r.clone()], n, 1, dev);
                self.surrogate_loss(policy, x, a, adv, logp_old)
            });
            last = loss;
            self.policy = self
                .optim
                .step(self.config.learning_rate, self.policy.clone(), grads);
        }
        last
    }
}

impl PpoPolicy {
    /// The (clipped) surrogate loss of a minibatch, less the entropy bonus, on `policy`.
    fn surrogate_loss(
        &self,
        policy: &GaussPolicy,
        x: Tensor<2>,
        a: Tensor<2>,
        adv: Tensor<2>,
        logp_old: Tensor<2>,
    ) -> Tensor<1> {
        let k = a.dims()[1];
        let mean = policy.mean.forward(x);
        let log_std = policy.log_std.val().reshape([1, k]);
        let var = (log_std.clone() * 2.0).exp();
        let log_2pi = (std::f32::consts::TAU).ln();
        let logp =
            ((a - mean).powf_scalar(2.0) / var * -0.5 - log_std.clone() - 0.5 * log_2pi).sum_dim(1);
        let ratio = (logp - logp_old).exp();
        let surrogate = match self.config.clip {
            Some(eps) => {
                let clipped = ratio.clone().clamp(1.0 - eps, 1.0 + eps) * adv.clone();
                let plain = ratio * adv;
                let take_plain = plain.clone().lower_equal(clipped.clone());
                clipped.mask_where(take_plain, plain)
            }
            None => ratio * adv,
        };
        let entropy = log_std.sum() * self.config.entropy;
        -surrogate.mean() - entropy
    }
}
