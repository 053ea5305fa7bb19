//! PPO-CMA(-m) (Hämäläinen et al. 2020, after the authors' `ppocma` code): the reference
//! formulas as plain numbers (soft clip, mirror kernel, the mean and variance losses), and
//! [`CmaPolicy`], the separate mean and variance networks with the variance history.

use super::batch::Batch;
use super::nets::{Mlp, tensor2, values};
use super::shards::{rows_of, sharded_gradients};
use super::weights::{load_trained, save_trained};
use crate::rng::Rng;
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use burn::tensor::activation::sigmoid;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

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

/// σ_k of the mirroring kernel, in units of the policy's std (ppocma Agent.py:
/// `negativeAdvantageAvoidanceSigma = 1` for PPO-CMA-m).
pub const MIRROR_KERNEL_SIGMA: f32 = 1.0;

/// `lo + (hi − lo) · σ(x)`: ppocma's `softClip`, which keeps the mean inside the action
/// bounds and the log-variance between its limits with a gradient everywhere.
pub fn soft_clip(x: f32, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) / (1.0 + (-x).exp())
}

/// The `x` with `soft_clip(x, lo, hi) = y` (`y` strictly inside the bounds).
pub fn soft_clip_inverse(y: f32, lo: f32, hi: f32) -> f32 {
    let p = ((y - lo) / (hi - lo)).clamp(1e-6, 1.0 - 1e-6);
    (p / (1.0 - p)).ln()
}

/// ppocma's Gaussian log-density without the constant: `−Σ_j ½((a − μ)²/c + log c)`.
pub fn log_density(a: &[f32], mean: &[f32], var: &[f32]) -> f32 {
    (0..a.len())
        .map(|j| -0.5 * ((a[j] - mean[j]).powi(2) / var[j] + var[j].ln()))
        .sum()
}

/// The mirroring kernel of PPO-CMA-m (ppocma policy.py `avoidanceKernel`):
/// `ψ = mean_j exp(−½ (a_j − μ_old,j)² / (σ_k² · c_j))`, `c` the current variance.
pub fn mirror_kernel(a: &[f32], old_mean: &[f32], var: &[f32]) -> f32 {
    let width = MIRROR_KERNEL_SIGMA * MIRROR_KERNEL_SIGMA;
    (0..a.len())
        .map(|j| (-0.5 * (a[j] - old_mean[j]).powi(2) / (width * var[j])).exp())
        .sum::<f32>()
        / a.len().max(1) as f32
}

/// The variance network's loss on a minibatch, as plain numbers (ppocma
/// `policySigmaLoss`): `−mean_i relu(A_i) · log N(a_i; μ_i, c_i)`, over all rows (a
/// non-positive advantage weighs 0).
pub fn variance_loss(actions: &[f32], adv: &[f32], mean: &[f32], var: &[f32], k: usize) -> f32 {
    let rows = adv.len();
    -(0..rows)
        .map(|i| {
            let r = i * k..(i + 1) * k;
            adv[i].max(0.0) * log_density(&actions[r.clone()], &mean[r.clone()], &var[r])
        })
        .sum::<f32>()
        / rows.max(1) as f32
}

/// The mean network's loss on a minibatch, as plain numbers (ppocma `policyMeanLoss`):
/// `−mean_i relu(A_i) · log N(a_i; μ_i, c_i)`, and with mirroring also
/// `− mean_i relu(−A_i) · ψ_i · log N(2μ_old,i − a_i; μ_i, c_i)`.
pub fn mean_loss(
    actions: &[f32],
    adv: &[f32],
    mean: &[f32],
    var: &[f32],
    old_mean: &[f32],
    k: usize,
    mirror: bool,
) -> f32 {
    let rows = adv.len();
    let mut total = 0.0;
    for (i, &advantage) in adv.iter().enumerate() {
        let r = i * k..(i + 1) * k;
        let (a, mu, c, old) = (
            &actions[r.clone()],
            &mean[r.clone()],
            &var[r.clone()],
            &old_mean[r],
        );
        total -= advantage.max(0.0) * log_density(a, mu, c);
        if mirror {
            let mirrored: Vec<f32> = (0..k).map(|j| 2.0 * old[j] - a[j]).collect();
            total -=
                (-advantage).max(0.0) * mirror_kernel(a, old, c) * log_density(&mirrored, mu, c);
        }
    }
    total / rows.max(1) as f32
}

/// One iteration's samples as the variance history keeps them (ppocma policy.py): the raw
/// states (normalised with the normaliser as it is when they are used), the actions and
/// the scaled advantages.
#[derive(Clone, Debug)]
struct HistoryEntry {
    obs: Vec<f32>,
    actions: Vec<f32>,
    advantages: Vec<f32>,
}

/// What one PPO-CMA iteration did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CmaStats {
    pub variance_loss: f32,
    pub mean_loss: f32,
    /// Samples in the variance history.
    pub history_samples: usize,
    /// Seconds of the variance fit and of the mean fit (the latter with μ_old's inference).
    pub variance_seconds: f64,
    pub mean_seconds: f64,
    /// Rows the held-fixed and old-policy passes ran the networks on (the distinct rows of
    /// each fit, and μ_old on every sample): what `bench learn` counts as inference work.
    pub held_fixed_rows: usize,
}

/// The PPO-CMA policy (ppocma policy.py with `separateVarAdapt`): the mean and the
/// log-variance come from separate networks, each with its own Adam optimizer, and each
/// network's output goes through a soft clip: `μ = lo + (hi − lo)·σ(m(s))` inside the
/// action bounds `[−bound, bound]`, `log c = log σ_min² + (log σ_max² − log σ_min²)·σ(v(s))`
/// with `σ_max = 1.0 × (hi − lo)`.
pub struct CmaPolicy {
    /// The mean network, before its soft clip.
    pub mean: Mlp,
    /// The log-variance network, before its soft clip.
    pub log_var: Mlp,
    mean_optim: ModuleOptimizer,
    var_optim: ModuleOptimizer,
    history: VecDeque<HistoryEntry>,
    pub config: CmaConfig,
    bound: f32,
    device: Device,
}

impl CmaPolicy {
    /// A policy over actions in `[−bound, bound]` from two networks (their output layers
    /// are set by [`CmaPolicy::starting_at`]).
    pub fn new(mean: Mlp, log_var: Mlp, bound: f32, config: CmaConfig, device: &Device) -> Self {
        CmaPolicy {
            mean,
            log_var,
            mean_optim: crate::learn::adam::adam(),
            var_optim: crate::learn::adam::adam(),
            history: VecDeque::new(),
            config,
            bound,
            device: device.clone(),
        }
    }

    /// Zero output weights and the biases that make every state start at `mean` and
    /// `std` (ppocma pretrains its networks to the same initial Gaussian).
    pub fn starting_at(mut self, mean: &[f32], std: &[f32]) -> Self {
        let (lo, hi) = self.log_var_limits();
        let mean_bias: Vec<f32> = mean
            .iter()
            .map(|m| soft_clip_inverse(*m, -self.bound, self.bound))
            .collect();
        let var_bias: Vec<f32> = std
            .iter()
            .map(|s| soft_clip_inverse(2.0 * s.ln(), lo, hi))
            .collect();
        self.mean = self.mean.with_output(&mean_bias, &self.device);
        self.log_var = self.log_var.with_output(&var_bias, &self.device);
        self
    }

    /// `(log σ_min², log σ_max²)`.
    fn log_var_limits(&self) -> (f32, f32) {
        let max_std = 2.0 * self.bound;
        (2.0 * self.config.min_std.ln(), 2.0 * max_std.ln())
    }

    fn mean_of(&self, net_out: Tensor<2>) -> Tensor<2> {
        sigmoid(net_out) * (2.0 * self.bound) - self.bound
    }

    fn var_of(&self, net_out: Tensor<2>) -> Tensor<2> {
        let (lo, hi) = self.log_var_limits();
        (sigmoid(net_out) * (hi - lo) + lo).exp()
    }

    /// Writes both networks, both optimizers' states and the variance history into `dir`.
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
            .flat_map(|h| [&h.obs[..], &h.actions[..], &h.advantages[..]])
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
            .map(|c| HistoryEntry {
                obs: c[0].clone(),
                actions: c[1].clone(),
                advantages: c[2].clone(),
            })
            .collect();
        Ok(self)
    }

    /// Mean and variance for `n` (normalised) observations.
    pub fn mean_var(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        (self.mean_only(obs, n), self.var_only(obs, n))
    }

    /// The mean alone for `n` observations (what [`CmaPolicy::mean_var`] gives first).
    fn mean_only(&self, obs: &[f32], n: usize) -> Vec<f32> {
        let out = self.soft_clip_input(self.mean.infer(obs, n), n);
        values(self.mean_of(out))
    }

    /// The variance alone for `n` observations (what [`CmaPolicy::mean_var`] gives second).
    fn var_only(&self, obs: &[f32], n: usize) -> Vec<f32> {
        let out = self.soft_clip_input(self.log_var.infer(obs, n), n);
        values(self.var_of(out))
    }

    /// A network's inferred outputs (`n` rows) as a plain tensor for the soft clips.
    fn soft_clip_input(&self, out: Vec<f32>, n: usize) -> Tensor<2> {
        tensor2(&out, n, out.len() / n.max(1), &self.device).inner()
    }

    /// One PPO-CMA iteration (ppocma `Policy.train`): the variance network first, K
    /// minibatches from the last `history` iterations with the mean held fixed; then the
    /// mean network, K minibatches of this iteration with the new variance held fixed and,
    /// in PPO-CMA-m, negative-advantage actions mirrored through the pre-update mean.
    /// `batch.obs` are raw; `normalize` maps raw rows to the network's input.
    pub fn update(
        &mut self,
        batch: &Batch,
        normalize: &dyn Fn(&[f32]) -> Vec<f32>,
        rng: &mut Rng,
    ) -> CmaStats {
        let (d, k, n) = (batch.obs_dim, batch.act_dim, batch.len());
        self.history.push_back(HistoryEntry {
            obs: batch.obs.clone(),
            actions: batch.executed.clone(),
            advantages: batch.advantages.clone(),
        });
        while self.history.len() > self.config.history.max(1) {
            self.history.pop_front();
        }
        let mut stats = CmaStats {
            history_samples: self.history.iter().map(|h| h.advantages.len()).sum(),
            ..Default::default()
        };
        if n == 0 {
            return stats;
        }
        let current_x = normalize(&batch.obs);
        // The networks' input width: the observation's entries and any derived ones.
        let width = current_x.len() / n.max(1);
        let m = self.config.minibatch.min(n).max(1);
        let (lr, updates) = (self.config.learning_rate, self.config.updates_per_iteration);
        let start = std::time::Instant::now();
        // Every minibatch's rows, drawn up front in the order the fit would draw them one
        // by one: (history entry, row) as a row index into the history laid end to end.
        let offsets: Vec<usize> = self
            .history
            .iter()
            .scan(0, |at, h| {
                let first = *at;
                *at += h.advantages.len();
                Some(first)
            })
            .collect();
        let picks: Vec<(usize, usize)> = (0..updates * m)
            .map(|_| {
                let h = (rng.next_u64() % self.history.len() as u64) as usize;
                let rows = self.history[h].advantages.len();
                (h, (rng.next_u64() % rows as u64) as usize)
            })
            .collect();
        let (distinct, slots) = distinct_rows(
            picks.iter().map(|&(h, i)| offsets[h] + i),
            stats.history_samples,
        );
        // The distinct rows on today's normalisation, and the held-fixed mean on each of
        // them, once (the same numbers as per minibatch: the network does not move here).
        let mut distinct_x = Vec::with_capacity(distinct.len() * width);
        for &row in &distinct {
            let h = offsets.partition_point(|&first| first <= row) - 1;
            let i = row - offsets[h];
            distinct_x.extend(normalize(&self.history[h].obs[i * d..(i + 1) * d]));
        }
        let held_mean = self.mean_only(&distinct_x, distinct.len());
        stats.held_fixed_rows += distinct.len();
        for step in 0..updates {
            let (mut x, mut a, mut adv, mut mean) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for p in step * m..(step + 1) * m {
                let ((h, i), slot) = (picks[p], slots[p]);
                let h = &self.history[h];
                x.extend_from_slice(&distinct_x[slot * width..(slot + 1) * width]);
                mean.extend_from_slice(&held_mean[slot * k..(slot + 1) * k]);
                a.extend_from_slice(&h.actions[i * k..(i + 1) * k]);
                adv.push(h.advantages[i]);
            }
            let (grads, loss) = sharded_gradients(&self.log_var, m, &|log_var, r| {
                let (x, a, mean) = (
                    rows_of(&x, m, &r),
                    rows_of(&a, m, &r),
                    rows_of(&mean, m, &r),
                );
                self.variance_loss_graph(log_var, x, a, &adv[r.clone()], mean, r.len())
            });
            stats.variance_loss = loss;
            self.log_var = self.var_optim.step(lr, self.log_var.clone(), grads);
        }
        stats.variance_seconds = start.elapsed().as_secs_f64();
        let start = std::time::Instant::now();
        // μ_old: the mean network before this iteration's update, on today's normalisation
        // (the mean network has not moved yet: only the variance was fitted above).
        let old_mean = self.mean_only(&current_x, n);
        stats.held_fixed_rows += n;
        let picks: Vec<usize> = (0..updates * m)
            .map(|_| (rng.next_u64() % n as u64) as usize)
            .collect();
        let (distinct, slots) = distinct_rows(picks.iter().copied(), n);
        let distinct_x: Vec<f32> = distinct
            .iter()
            .flat_map(|&i| &current_x[i * width..(i + 1) * width])
            .copied()
            .collect();
        // The held-fixed (new) variance on each distinct row, once.
        let held_var = self.var_only(&distinct_x, distinct.len());
        stats.held_fixed_rows += distinct.len();
        for step in 0..updates {
            let (mut x, mut a, mut adv, mut old, mut var) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for p in step * m..(step + 1) * m {
                let (i, slot) = (picks[p], slots[p]);
                x.extend_from_slice(&current_x[i * width..(i + 1) * width]);
                a.extend_from_slice(&batch.executed[i * k..(i + 1) * k]);
                adv.push(batch.advantages[i]);
                old.extend_from_slice(&old_mean[i * k..(i + 1) * k]);
                var.extend_from_slice(&held_var[slot * k..(slot + 1) * k]);
            }
            let (grads, loss) = sharded_gradients(&self.mean, m, &|mean, r| {
                let (x, a) = (rows_of(&x, m, &r), rows_of(&a, m, &r));
                let (old, var) = (rows_of(&old, m, &r), rows_of(&var, m, &r));
                self.mean_loss_graph(mean, x, a, &adv[r.clone()], old, var, r.len())
            });
            stats.mean_loss = loss;
            self.mean = self.mean_optim.step(lr, self.mean.clone(), grads);
        }
        stats.mean_seconds = start.elapsed().as_secs_f64();
        stats
    }

    /// [`variance_loss`] as a burn graph over the variance network, with the mean held
    /// fixed at `mean` (the mean network's output on these rows, computed beforehand).
    fn variance_loss_graph(
        &self,
        log_var: &Mlp,
        x: &[f32],
        a: &[f32],
        adv: &[f32],
        mean: &[f32],
        m: usize,
    ) -> Tensor<1> {
        let (d, k) = (x.len() / m, a.len() / m);
        let dev = &self.device;
        let weight = tensor2(adv, m, 1, dev).clamp_min(0.0);
        let var = self.var_of(log_var.forward(tensor2(x, m, d, dev)));
        let log_p = gaussian_log_density(tensor2(a, m, k, dev), tensor2(mean, m, k, dev), var);
        -(weight * log_p).mean()
    }

    /// [`mean_loss`] as a burn graph over the mean network, with the variance held fixed
    /// at `var` (the variance network's output on these rows, computed beforehand).
    #[allow(clippy::too_many_arguments)]
    fn mean_loss_graph(
        &self,
        mean: &Mlp,
        x: &[f32],
        a: &[f32],
        adv: &[f32],
        old: &[f32],
        var: &[f32],
        m: usize,
    ) -> Tensor<1> {
        let (d, k) = (x.len() / m, a.len() / m);
        let dev = &self.device;
        let adv = tensor2(adv, m, 1, dev);
        let var = tensor2(var, m, k, dev);
        let mean = self.mean_of(mean.forward(tensor2(x, m, d, dev)));
        let a = tensor2(a, m, k, dev);
        let positive = adv.clone().clamp_min(0.0);
        let mut loss =
            -(positive * gaussian_log_density(a.clone(), mean.clone(), var.clone())).mean();
        if self.config.mirror {
            let old = tensor2(old, m, k, dev);
            let width = MIRROR_KERNEL_SIGMA * MIRROR_KERNEL_SIGMA;
            let kernel = ((a.clone() - old.clone()).powf_scalar(2.0) / (var.clone() * width)
                * -0.5)
                .exp()
                .mean_dim(1);
            let mirrored = old * 2.0 - a;
            let negative = adv.neg().clamp_min(0.0);
            loss = loss - (negative * kernel * gaussian_log_density(mirrored, mean, var)).mean();
        }
        loss
    }

    /// One minibatch step of behaviour cloning: the (soft-clipped) mean regressed on
    /// demonstrated actions by mean squared error, with the mean network's optimizer.
    /// Returns the loss.
    pub fn clone_step(&mut self, x: &[f32], a: &[f32], m: usize, learning_rate: f64) -> f32 {
        let (d, k) = (x.len() / m, a.len() / m);
        let dev = &self.device;
        let (grads, value) = sharded_gradients(&self.mean, m, &|mean, r| {
            let n = r.len();
            let mean = self.mean_of(mean.forward(tensor2(rows_of(x, m, &r), n, d, dev)));
            (mean - tensor2(rows_of(a, m, &r), n, k, dev))
                .powf_scalar(2.0)
                .mean()
        });
        self.mean = self
            .mean_optim
            .step(learning_rate, self.mean.clone(), grads);
        value
    }

    /// The two losses the graphs compute on a minibatch of normalised states, for tests
    /// against [`variance_loss`] and [`mean_loss`].
    pub fn graph_losses(&self, x: &[f32], a: &[f32], adv: &[f32], old: &[f32]) -> (f32, f32) {
        let m = adv.len();
        let (mean, var) = self.mean_var(x, m);
        (
            self.variance_loss_graph(&self.log_var, x, a, adv, &mean, m)
                .into_scalar::<f32>(),
            self.mean_loss_graph(&self.mean, x, a, adv, old, &var, m)
                .into_scalar::<f32>(),
        )
    }
}

/// The distinct rows among `picks` (row indices below `rows`), in the order first picked,
/// and for each pick its row's place in that list: what a held-fixed network is evaluated
/// on once per fit instead of once per minibatch.
fn distinct_rows(picks: impl Iterator<Item = usize>, rows: usize) -> (Vec<usize>, Vec<usize>) {
    let mut place = vec![usize::MAX; rows];
    let mut distinct = Vec::new();
    let slots = picks
        .map(|row| {
            if place[row] == usize::MAX {
                place[row] = distinct.len();
                distinct.push(row);
            }
            place[row]
        })
        .collect();
    (distinct, slots)
}

/// `−Σ_j ½((a − μ)²/c + log c)` per row, as a column.
fn gaussian_log_density(a: Tensor<2>, mean: Tensor<2>, var: Tensor<2>) -> Tensor<2> {
    (((a - mean).powf_scalar(2.0) / var.clone() + var.log()).sum_dim(1)) * -0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn the_soft_clip_is_ppocmas_sigmoid_and_inverts() {
        // lo + (hi − lo)·σ(x): σ(0) = ½, σ(ln 3) = ¾.
        assert!(close(soft_clip(0.0, -1.0, 1.0), 0.0, 1e-7));
        assert!(close(soft_clip(3f32.ln(), -1.0, 1.0), 0.5, 1e-6));
        assert!(close(soft_clip(3f32.ln(), 2.0, 6.0), 5.0, 1e-6));
        assert!(close(soft_clip_inverse(0.5, -1.0, 1.0), 3f32.ln(), 1e-6));
        assert!(soft_clip(80.0, -1.0, 1.0) <= 1.0 && soft_clip(-80.0, -1.0, 1.0) >= -1.0);
    }

    #[test]
    fn the_mirror_kernel_is_the_mean_over_action_entries() {
        // a − μ_old = (1, 0), c = (1, 4): ψ = (e^{−½} + e^0) / 2 = 0.803265.
        let psi = mirror_kernel(&[1.0, 2.0], &[0.0, 2.0], &[1.0, 4.0]);
        assert!(close(psi, 0.803_265_3, 1e-6), "{psi}");
        // The product over entries (the old formula) would be e^{−½} = 0.6065.
    }

    #[test]
    fn the_reference_losses_match_hand_computed_values() {
        // Two rows, 1-D: a = (1, 0.5), A = (2, −1), μ = (0, 0), c = (1, 0.25), μ_old = (0, 0).
        // log N(1; 0, 1) = −½; log N(0.5; 0, 0.25) = −½(1 + ln 0.25) = 0.193147.
        // variance loss = −(2·(−½) + 0) / 2 = 0.5 (the negative row weighs nothing).
        let (a, adv, mu, c, old) = ([1.0, 0.5], [2.0, -1.0], [0.0, 0.0], [1.0, 0.25], [0.0, 0.0]);
        assert!(close(variance_loss(&a, &adv, &mu, &c, 1), 0.5, 1e-6));
        // mean loss without mirroring: the same 0.5. With it, row 2 adds
        // −1·ψ·log N(−0.5; 0, 0.25)/2, ψ = exp(−½·0.25/0.25) = e^{−½}:
        // 0.5 − 0.606531·0.193147/2 = 0.441425.
        assert!(close(
            mean_loss(&a, &adv, &mu, &c, &old, 1, false),
            0.5,
            1e-6
        ));
        let mirrored = mean_loss(&a, &adv, &mu, &c, &old, 1, true);
        assert!(close(mirrored, 0.441_425, 1e-5), "{mirrored}");
    }

    fn policy(bound: f32) -> CmaPolicy {
        let device = crate::learn::device();
        let mut rng = Rng::new(7);
        let mean = Mlp::new(2, &[8], 2, &mut rng, &device);
        let var = Mlp::new(2, &[8], 2, &mut rng, &device);
        CmaPolicy::new(mean, var, bound, CmaConfig::default(), &device)
    }

    #[test]
    fn a_fresh_policy_starts_at_the_asked_mean_and_std_inside_the_bounds() {
        let p = policy(3.0).starting_at(&[1.0, -0.5], &[0.2, 0.5]);
        let (mean, var) = p.mean_var(&[0.3, -2.0, 1.0, 0.0], 2);
        for row in 0..2 {
            assert!(close(mean[2 * row], 1.0, 1e-5) && close(mean[2 * row + 1], -0.5, 1e-5));
            assert!(close(var[2 * row].sqrt(), 0.2, 1e-4), "{var:?}");
            assert!(close(var[2 * row + 1].sqrt(), 0.5, 1e-4), "{var:?}");
        }
        // Far from the data the soft clips still hold: |μ| ≤ bound, σ ≤ 2·bound.
        let wild = policy(1.0);
        let (mean, var) = wild.mean_var(&[1e4, -1e4], 1);
        assert!(mean.iter().all(|m| m.abs() <= 1.0), "{mean:?}");
        assert!(
            var.iter().all(|v| *v <= 4.0 + 1e-4 && *v >= 1e-4 - 1e-9),
            "{var:?}"
        );
    }

    #[test]
    fn the_burn_losses_are_the_reference_formulas() {
        let p = policy(1.0);
        let x = [0.2f32, -0.4, 1.0, 0.3, -0.7, 0.9];
        let a = [0.5f32, -0.2, 0.9, 1.0, -1.0, 0.1];
        let adv = [1.5f32, -0.7, 0.0];
        let old = [0.1f32, 0.0, -0.2, 0.3, 0.0, 0.0];
        let (mean, var) = p.mean_var(&x, 3);
        let (lv, lm) = p.graph_losses(&x, &a, &adv, &old);
        assert!(
            close(lv, variance_loss(&a, &adv, &mean, &var, 2), 1e-5),
            "{lv}"
        );
        let reference = mean_loss(&a, &adv, &mean, &var, &old, 2, true);
        assert!(close(lm, reference, 1e-5), "{lm} vs {reference}");
    }

    #[test]
    fn the_variance_history_keeps_raw_states_and_normalises_them_when_used() {
        // Raw states with a normaliser give what the normalised states give unnormalised.
        let raw = Batch {
            obs_dim: 2,
            act_dim: 2,
            obs: vec![10.0, 20.0, 12.0, 18.0],
            actions: vec![0.5, -0.5, 0.2, 0.1],
            executed: vec![0.5, -0.5, 0.2, 0.1],
            advantages: vec![1.0, -1.0],
            old_mean: vec![0.0; 4],
            old_var: vec![1.0; 4],
        };
        let scaled = Batch {
            obs: raw.obs.iter().map(|v| v / 10.0).collect(),
            ..raw.clone()
        };
        let scale = |rows: &[f32]| rows.iter().map(|v| v / 10.0).collect::<Vec<_>>();
        let identity = |rows: &[f32]| rows.to_vec();
        let mut p = policy(1.0).starting_at(&[0.0, 0.0], &[1.0, 1.0]);
        p.update(&raw, &scale, &mut Rng::new(1));
        let mut q = policy(1.0).starting_at(&[0.0, 0.0], &[1.0, 1.0]);
        q.update(&scaled, &identity, &mut Rng::new(1));
        assert_eq!(p.mean_var(&[1.0, 2.0], 1), q.mean_var(&[1.0, 2.0], 1));
        assert_eq!(p.history[0].obs, raw.obs, "the history keeps raw states");
        // A later iteration reads the old rows through the normaliser of that moment.
        let shifted = |rows: &[f32]| rows.iter().map(|v| v / 10.0 - 1.0).collect::<Vec<_>>();
        let (mut p2, mut q2) = (p, q);
        p2.update(&raw, &shifted, &mut Rng::new(2));
        q2.update(&raw, &scale, &mut Rng::new(2));
        assert_ne!(p2.mean_var(&[1.0, 2.0], 1), q2.mean_var(&[1.0, 2.0], 1));
    }

    #[test]
    fn distinct_rows_lists_each_picked_row_once_in_first_pick_order() {
        let (distinct, slots) = distinct_rows([4, 1, 4, 0, 1, 4].into_iter(), 6);
        assert_eq!(distinct, vec![4, 1, 0]);
        assert_eq!(slots, vec![0, 1, 0, 2, 1, 0]);
        for (pick, slot) in [4, 1, 4, 0, 1, 4].iter().zip(&slots) {
            assert_eq!(distinct[*slot], *pick);
        }
    }
}
