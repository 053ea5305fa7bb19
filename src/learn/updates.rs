//! Policy updates on one iteration's samples: PPO-CMA(-m) (Hämäläinen et al. 2020, after
//! the authors' `ppocma` code), PPO's clipped surrogate, and the same surrogate unclipped
//! (plain policy gradient run for many minibatches: the drift of the paper's Fig. 1).

use super::checkpoint::{load_trained, save_trained};
use super::nets::{Mlp, tensor2, values};
use crate::rng::Rng;
use burn::module::Param;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// One iteration's samples, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub obs: Vec<f32>,
    /// The sampled (unclipped) actions.
    pub actions: Vec<f32>,
    /// One per sample, already scaled (PPO-CMA: divided by their std, not centred).
    pub advantages: Vec<f32>,
    /// The policy's mean and variance when the actions were sampled.
    pub old_mean: Vec<f32>,
    pub old_var: Vec<f32>,
}

impl Batch {
    pub fn len(&self) -> usize {
        self.advantages.len()
    }

    pub fn is_empty(&self) -> bool {
        self.advantages.is_empty()
    }
}

/// Standard normal draws (Box–Muller).
pub fn normal(rng: &mut Rng) -> f32 {
    let u1 = rng.unit_f32().max(f32::MIN_POSITIVE);
    let u2 = rng.unit_f32();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// PPO-CMA's settings (ppocma defaults where the paper's task does not set them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CmaConfig {
    /// Adam learning rate of both networks (ppocma: 5e-4).
    pub learning_rate: f64,
    /// Minibatch size (ppocma: 512).
    pub minibatch: usize,
    /// Minibatch updates per network per iteration (ppocma: 100).
    pub updates_per_iteration: usize,
    /// Iterations of samples the variance network trains on (ppocma: 9).
    pub history: usize,
    /// Mirror negative-advantage actions (PPO-CMA-m, the ppocma default).
    pub mirror: bool,
    /// Lower bound of the policy's standard deviation (ppocma: 0.01).
    pub min_std: f32,
}

impl Default for CmaConfig {
    fn default() -> Self {
        CmaConfig {
            learning_rate: 5e-4,
            minibatch: 512,
            updates_per_iteration: 100,
            history: 9,
            mirror: true,
            min_std: 0.01,
        }
    }
}

/// A training sample for PPO-CMA: state, action and its (non-negative) weight.
#[derive(Clone, Debug)]
struct Weighted {
    obs: Vec<f32>,
    actions: Vec<f32>,
    weights: Vec<f32>,
}

/// The samples PPO-CMA learns from: positive advantages as they are and, when mirroring,
/// each negative-advantage action `a` as `2μ_old − a` with weight `−A·ψ`,
/// `ψ = exp(−½ Σ (a − μ_old)²/c_old)` (PPO-CMA §3.3, ppocma policy.py).
fn weighted_samples(batch: &Batch, mirror: bool) -> Weighted {
    let (d, k) = (batch.obs_dim, batch.act_dim);
    let mut out = Weighted {
        obs: Vec::new(),
        actions: Vec::new(),
        weights: Vec::new(),
    };
    for i in 0..batch.len() {
        let a = &batch.actions[i * k..(i + 1) * k];
        let mu = &batch.old_mean[i * k..(i + 1) * k];
        let c = &batch.old_var[i * k..(i + 1) * k];
        let adv = batch.advantages[i];
        if adv > 0.0 {
            out.obs.extend_from_slice(&batch.obs[i * d..(i + 1) * d]);
            out.actions.extend_from_slice(a);
            out.weights.push(adv);
        } else if mirror && adv < 0.0 {
            let psi = (-0.5 * (0..k).map(|j| (a[j] - mu[j]).powi(2) / c[j]).sum::<f32>()).exp();
            out.obs.extend_from_slice(&batch.obs[i * d..(i + 1) * d]);
            out.actions.extend((0..k).map(|j| 2.0 * mu[j] - a[j]));
            out.weights.push(-adv * psi);
        }
    }
    out
}

/// Mirroring weights, exposed for tests against hand-computed values.
pub fn mirror_weights(batch: &Batch) -> Vec<(Vec<f32>, f32)> {
    let w = weighted_samples(batch, true);
    let k = batch.act_dim;
    (0..w.weights.len())
        .map(|i| (w.actions[i * k..(i + 1) * k].to_vec(), w.weights[i]))
        .collect()
}

/// The PPO-CMA losses on a minibatch, as plain numbers (for tests): the variance loss
/// `mean_i w_i Σ_j ½((a−μ)²/c + log c)` and the mean loss `mean_i w_i Σ_j ½(a−μ)²/c`.
pub fn cma_losses(
    actions: &[f32],
    weights: &[f32],
    mean: &[f32],
    var: &[f32],
    k: usize,
) -> (f32, f32) {
    let n = weights.len() as f32;
    let (mut lv, mut lm) = (0.0, 0.0);
    for (i, w) in weights.iter().enumerate() {
        for j in 0..k {
            let (a, m, c) = (actions[i * k + j], mean[i * k + j], var[i * k + j]);
            lv += w * 0.5 * ((a - m).powi(2) / c + c.ln());
            lm += w * 0.5 * (a - m).powi(2) / c;
        }
    }
    (lv / n, lm / n)
}

/// What one PPO-CMA iteration did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CmaStats {
    pub variance_loss: f32,
    pub mean_loss: f32,
    pub samples: usize,
}

/// The PPO-CMA policy: the mean and the log-variance come from separate networks, each
/// with its own Adam optimizer.
pub struct CmaPolicy {
    pub mean: Mlp,
    pub log_var: Mlp,
    mean_optim: ModuleOptimizer,
    var_optim: ModuleOptimizer,
    history: VecDeque<Weighted>,
    pub config: CmaConfig,
    device: Device,
}

impl CmaPolicy {
    pub fn new(mean: Mlp, log_var: Mlp, config: CmaConfig, device: &Device) -> Self {
        CmaPolicy {
            mean,
            log_var,
            mean_optim: AdamConfig::new().init(),
            var_optim: AdamConfig::new().init(),
            history: VecDeque::new(),
            config,
            device: device.clone(),
        }
    }

    /// Writes both networks and both optimizers' states into `dir` (burnpack files).
    pub fn save(&self, dir: &std::path::Path) -> Result<(), String> {
        save_trained(
            &self.mean,
            &self.mean_optim,
            dir,
            "policy_mean",
            "mean network",
        )?;
        save_trained(
            &self.log_var,
            &self.var_optim,
            dir,
            "policy_log_var",
            "variance network",
        )?;
        let arrays: Vec<&[f32]> = self
            .history
            .iter()
            .flat_map(|h| [&h.obs[..], &h.actions[..], &h.weights[..]])
            .collect();
        super::store::write_arrays(&dir.join("policy_cma_history.bin"), &arrays)
    }

    /// Loads what [`CmaPolicy::save`] wrote into networks of this policy's shapes; a file
    /// of other shapes is an error naming the network.
    pub fn load(mut self, dir: &std::path::Path) -> Result<Self, String> {
        (self.mean, self.mean_optim) = load_trained(
            self.mean,
            self.mean_optim,
            dir,
            "policy_mean",
            "mean network",
        )?;
        (self.log_var, self.var_optim) = load_trained(
            self.log_var,
            self.var_optim,
            dir,
            "policy_log_var",
            "variance network",
        )?;
        let arrays = super::store::read_arrays(&dir.join("policy_cma_history.bin"))?;
        if arrays.len() % 3 != 0 {
            return Err("the checkpoint's PPO-CMA history is garbled".into());
        }
        self.history = arrays
            .chunks_exact(3)
            .map(|c| Weighted {
                obs: c[0].clone(),
                actions: c[1].clone(),
                weights: c[2].clone(),
            })
            .collect();
        Ok(self)
    }

    fn var_of(&self, log_var: Tensor<2>) -> Tensor<2> {
        let min_log_var = 2.0 * self.config.min_std.ln();
        log_var.clamp_min(min_log_var).exp()
    }

    /// Mean and variance for `n` observations.
    pub fn mean_var(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        let x = tensor2(obs, n, obs.len() / n.max(1), &self.device);
        let mean = self.mean.valid().forward(x.clone().inner());
        let min_log_var = 2.0 * self.config.min_std.ln();
        let var = self
            .log_var
            .valid()
            .forward(x.inner())
            .clamp_min(min_log_var)
            .exp();
        (values(mean), values(var))
    }

    /// One PPO-CMA iteration: the variance network first, on the last `history`
    /// iterations' samples with the mean held fixed; then the mean network on this
    /// iteration's samples with the (new) variance held fixed (ppocma Agent.py).
    pub fn update(&mut self, batch: &Batch, rng: &mut Rng) -> CmaStats {
        let (d, k) = (batch.obs_dim, batch.act_dim);
        let current = weighted_samples(batch, self.config.mirror);
        self.history.push_back(current.clone());
        while self.history.len() > self.config.history.max(1) {
            self.history.pop_front();
        }
        let mut stats = CmaStats {
            samples: current.weights.len(),
            ..Default::default()
        };
        if current.weights.is_empty() {
            return stats;
        }
        let lr = self.config.learning_rate;
        let all = Weighted {
            obs: self
                .history
                .iter()
                .flat_map(|h| h.obs.iter().copied())
                .collect(),
            actions: self
                .history
                .iter()
                .flat_map(|h| h.actions.iter().copied())
                .collect(),
            weights: self
                .history
                .iter()
                .flat_map(|h| h.weights.iter().copied())
                .collect(),
        };
        for _ in 0..self.config.updates_per_iteration {
            let (x, a, w) = self.minibatch(&all, d, k, rng);
            let mean = self.mean.forward(x.clone()).detach();
            let var = self.var_of(self.log_var.forward(x));
            let loss =
                (((a - mean).powf_scalar(2.0) / var.clone() + var.log()).sum_dim(1) * w * 0.5)
                    .mean();
            stats.variance_loss = loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &self.log_var);
            self.log_var = self.var_optim.step(lr, self.log_var.clone(), grads);
        }
        for _ in 0..self.config.updates_per_iteration {
            let (x, a, w) = self.minibatch(&current, d, k, rng);
            let var = self.var_of(self.log_var.forward(x.clone())).detach();
            let mean = self.mean.forward(x);
            let loss = (((a - mean).powf_scalar(2.0) / var).sum_dim(1) * w * 0.5).mean();
            stats.mean_loss = loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &self.mean);
            self.mean = self.mean_optim.step(lr, self.mean.clone(), grads);
        }
        stats
    }

    fn minibatch(
        &self,
        s: &Weighted,
        d: usize,
        k: usize,
        rng: &mut Rng,
    ) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
        let n = s.weights.len();
        let m = self.config.minibatch.min(n).max(1);
        let (mut x, mut a, mut w) = (
            Vec::with_capacity(m * d),
            Vec::with_capacity(m * k),
            Vec::with_capacity(m),
        );
        for _ in 0..m {
            let i = (rng.next_u64() % n as u64) as usize;
            x.extend_from_slice(&s.obs[i * d..(i + 1) * d]);
            a.extend_from_slice(&s.actions[i * k..(i + 1) * k]);
            w.push(s.weights[i]);
        }
        (
            tensor2(&x, m, d, &self.device),
            tensor2(&a, m, k, &self.device),
            tensor2(&w, m, 1, &self.device),
        )
    }
}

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
            optim: AdamConfig::new().init(),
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

    pub fn mean_var(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        let x = tensor2(obs, n, obs.len() / n.max(1), &self.device);
        let policy = self.policy.valid();
        let mean = values(policy.mean.forward(x.inner()));
        let var: Vec<f32> = values(policy.log_std.val())
            .iter()
            .map(|s| (2.0 * s).exp())
            .collect();
        let k = var.len();
        (mean, (0..n * k).map(|i| var[i % k]).collect())
    }

    /// `updates_per_iteration` minibatch steps on the (clipped) surrogate.
    pub fn update(&mut self, batch: &Batch, rng: &mut Rng) -> f32 {
        let (d, k) = (batch.obs_dim, batch.act_dim);
        let n = batch.len();
        let m = self.config.minibatch.min(n).max(1);
        let mut last = 0.0;
        for _ in 0..self.config.updates_per_iteration {
            let (mut x, mut a, mut adv, mut logp_old) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for _ in 0..m {
                let i = (rng.next_u64() % n as u64) as usize;
                x.extend_from_slice(&batch.obs[i * d..(i + 1) * d]);
                a.extend_from_slice(&batch.actions[i * k..(i + 1) * k]);
                adv.push(batch.advantages[i]);
                logp_old.push(gaussian_log_prob(
                    &batch.actions[i * k..(i + 1) * k],
                    &batch.old_mean[i * k..(i + 1) * k],
                    &batch.old_var[i * k..(i + 1) * k],
                ));
            }
            let dev = &self.device;
            let (x, a) = (tensor2(&x, m, d, dev), tensor2(&a, m, k, dev));
            let (adv, logp_old) = (tensor2(&adv, m, 1, dev), tensor2(&logp_old, m, 1, dev));
            let mean = self.policy.mean.forward(x);
            let log_std = self.policy.log_std.val().reshape([1, k]);
            let var = (log_std.clone() * 2.0).exp();
            let log_2pi = (std::f32::consts::TAU).ln();
            let logp = ((a - mean).powf_scalar(2.0) / var * -0.5 - log_std.clone() - 0.5 * log_2pi)
                .sum_dim(1);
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
            let loss = -surrogate.mean() - entropy;
            last = loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &self.policy);
            self.policy = self
                .optim
                .step(self.config.learning_rate, self.policy.clone(), grads);
        }
        last
    }
}

/// Either policy, behind one interface for the training loops.
pub enum Policy {
    Cma(Box<CmaPolicy>),
    Ppo(Box<PpoPolicy>),
}

impl Policy {
    /// Mean and variance for `n` observations.
    pub fn mean_var(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        match self {
            Policy::Cma(p) => p.mean_var(obs, n),
            Policy::Ppo(p) => p.mean_var(obs, n),
        }
    }

    /// One iteration's policy update; returns the last minibatch's loss of each network.
    pub fn update(&mut self, batch: &Batch, rng: &mut Rng) -> Vec<(&'static str, f32)> {
        match self {
            Policy::Cma(p) => {
                let stats = p.update(batch, rng);
                vec![
                    ("policy_variance", stats.variance_loss),
                    ("policy_mean", stats.mean_loss),
                ]
            }
            Policy::Ppo(p) => vec![("policy", p.update(batch, rng))],
        }
    }

    pub fn save(&self, dir: &std::path::Path) -> Result<(), String> {
        match self {
            Policy::Cma(p) => p.save(dir),
            Policy::Ppo(p) => p.save(dir),
        }
    }

    pub fn load(self, dir: &std::path::Path) -> Result<Self, String> {
        Ok(match self {
            Policy::Cma(p) => Policy::Cma(Box::new(p.load(dir)?)),
            Policy::Ppo(p) => Policy::Ppo(Box::new(p.load(dir)?)),
        })
    }
}

/// log N(a; μ, diag c).
pub fn gaussian_log_prob(a: &[f32], mean: &[f32], var: &[f32]) -> f32 {
    a.iter()
        .zip(mean)
        .zip(var)
        .map(|((a, m), c)| -0.5 * ((a - m).powi(2) / c + c.ln() + std::f32::consts::TAU.ln()))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch() -> Batch {
        Batch {
            obs_dim: 1,
            act_dim: 1,
            obs: vec![1.0, 1.0, 1.0],
            actions: vec![1.0, -0.5, 0.3],
            advantages: vec![2.0, -1.0, 0.0],
            old_mean: vec![0.0, 0.0, 0.0],
            old_var: vec![1.0, 1.0, 1.0],
        }
    }

    #[test]
    fn mirroring_flips_negative_actions_through_the_mean_with_a_gaussian_weight() {
        let w = mirror_weights(&batch());
        assert_eq!(w.len(), 2, "zero advantages drop out");
        assert_eq!(w[0], (vec![1.0], 2.0));
        // a' = 2·0 − (−0.5) = 0.5, weight 1 · exp(−½ · 0.25) = 0.882497.
        assert_eq!(w[1].0, vec![0.5]);
        assert!((w[1].1 - 0.882_497).abs() < 1e-5, "{}", w[1].1);
        let unmirrored = weighted_samples(&batch(), false);
        assert_eq!(unmirrored.weights, vec![2.0]);
    }

    #[test]
    fn the_cma_losses_match_hand_computed_values() {
        // Two samples, 1-D: a = (1, 0.5), w = (2, 1), μ = (0, 0), c = (1, 0.25).
        // variance loss: [2·½(1/1 + ln 1) + 1·½(0.25/0.25 + ln 0.25)] / 2 = [1 + ½(1 − 1.386294)] / 2
        let (lv, lm) = cma_losses(&[1.0, 0.5], &[2.0, 1.0], &[0.0, 0.0], &[1.0, 0.25], 1);
        assert!(
            (lv - (1.0 + 0.5 * (1.0 - 1.386_294)) / 2.0).abs() < 1e-5,
            "{lv}"
        );
        // mean loss: [2·½·1 + 1·½·1] / 2 = 0.75
        assert!((lm - 0.75).abs() < 1e-6, "{lm}");
    }

    #[test]
    fn the_burn_variance_loss_is_the_hand_computed_one() {
        // The same minibatch through CmaPolicy's burn graph gives the same number.
        let device = crate::learn::device();
        let x = tensor2(&[1.0, 1.0], 2, 1, &device);
        let a = tensor2(&[1.0, 0.5], 2, 1, &device);
        let w = tensor2(&[2.0, 1.0], 2, 1, &device);
        let mean = tensor2(&[0.0, 0.0], 2, 1, &device);
        let var = tensor2(&[1.0, 0.25], 2, 1, &device);
        let _ = x;
        let loss =
            (((a - mean).powf_scalar(2.0) / var.clone() + var.log()).sum_dim(1) * w * 0.5).mean();
        let (lv, _) = cma_losses(&[1.0, 0.5], &[2.0, 1.0], &[0.0, 0.0], &[1.0, 0.25], 1);
        assert!((loss.into_scalar::<f32>() - lv).abs() < 1e-5);
    }

    #[test]
    fn gaussian_log_prob_of_the_mean_is_the_normaliser() {
        let lp = gaussian_log_prob(&[0.0], &[0.0], &[1.0]);
        assert!((lp - -0.918_938_5).abs() < 1e-6);
    }
}
