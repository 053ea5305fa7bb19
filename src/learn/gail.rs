//! GAIL's discriminator (Ho & Ermon 2016; paper Eq. 1): `D(o, a)` tells expert pairs
//! (label 1) from policy pairs (label 0) by binary cross-entropy, and gives the policy the
//! imitation reward `−log(1 − D)` (expert = 1, as the `imitation` library and ML-Agents).
//! The augmented reward is `r_env + λ_gail · r_gail` ([`augmented_reward`]).

use super::nets::{Mlp, tensor2, values};
use super::shards::sharded_gradients_with;
use super::weights::{load_trained, save_trained};
use crate::rng::Rng;
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use burn::tensor::activation::log_sigmoid;
use serde::{Deserialize, Serialize};

/// The discriminator's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GailConfig {
    /// Hidden layers (paper: 2 × 128).
    pub hidden: Vec<usize>,
    /// Adam learning rate (ML-Agents: 3e-4).
    pub learning_rate: f64,
    /// Expert and policy pairs per minibatch, each.
    pub minibatch: usize,
    /// Discriminator updates per iteration.
    pub updates_per_iteration: usize,
    /// λ_gail, the weight of the imitation reward (ML-Agents advises ≈ 0.1 with imperfect demos).
    pub strength: f32,
    /// Weight of the gradient penalty `(‖∇D(x̂)‖ − 1)²` on points between expert and policy
    /// pairs (Gulrajani et al. 2017; ML-Agents uses 10); 0 turns it off.
    pub gradient_penalty: f32,
    /// Treat the end of a finished episode as an absorbing state that keeps paying the
    /// expert's mean imitation reward (after DAC, Kostrikov et al. 2019), so finishing is
    /// never worth less than lingering: the survival bias of `−log(1 − D) ≥ 0`.
    pub absorbing_terminal: bool,
    /// The discriminator sees the action beside the observation, `D(o, a)`; off, it sees
    /// the observation only, `D(o)` (ML-Agents' `use_actions`, false by default there).
    pub use_actions: bool,
    /// Observation entries (by name, e.g. `"episode/progress"`) the discriminator does not
    /// see: they reach it as 0. Not in ML-Agents, which shows it the policy's whole
    /// observation; empty by default.
    pub unseen: Vec<String>,
}

impl Default for GailConfig {
    fn default() -> Self {
        GailConfig {
            hidden: vec![128, 128],
            learning_rate: 3e-4,
            minibatch: 256,
            updates_per_iteration: 10,
            strength: 0.1,
            gradient_penalty: 10.0,
            absorbing_terminal: true,
            use_actions: false,
            unseen: Vec::new(),
        }
    }
}

/// Pairs `(o, a)`, row-major.
#[derive(Clone, Copy, Debug)]
pub struct Pairs<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
}

impl Pairs<'_> {
    fn len(&self, act_dim: usize) -> usize {
        self.actions.len() / act_dim.max(1)
    }
}

/// What one discriminator update saw (on its last minibatch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct DiscriminatorStats {
    pub loss: f32,
    /// Share of expert pairs with D > ½.
    pub expert_accuracy: f32,
    /// Share of policy pairs with D < ½.
    pub policy_accuracy: f32,
}

/// `D(o, a) = σ(MLP([o, a]))`, or `σ(MLP(o))` without `use_actions`.
pub struct Discriminator {
    pub net: Mlp,
    optim: ModuleOptimizer,
    /// Observation entries it sees as 0 (`GailConfig::unseen`, resolved to indices).
    masked: Vec<usize>,
    obs_dim: usize,
    act_dim: usize,
    pub config: GailConfig,
    device: Device,
}

impl Discriminator {
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        config: GailConfig,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let inputs = obs_dim + if config.use_actions { act_dim } else { 0 };
        let net = Mlp::new(inputs, &config.hidden, 1, rng, device);
        Discriminator {
            net,
            optim: crate::learn::adam::adam(),
            masked: Vec::new(),
            obs_dim,
            act_dim,
            config,
            device: device.clone(),
        }
    }

    /// The same discriminator with another hidden-layer nonlinearity.
    pub fn with_activation(mut self, activation: crate::learn::nets::Activation) -> Self {
        self.net = self.net.with_activation(activation);
        self
    }

    /// Hides observation entries `indices` from the discriminator (they read as 0).
    pub fn mask_entries(&mut self, indices: &[usize]) {
        self.masked = indices.to_vec();
    }

    fn inputs(&self, pairs: Pairs, rows: &[usize]) -> Tensor<2> {
        let x = self.input_rows(pairs, rows);
        let width = x.len() / rows.len().max(1);
        tensor2(&x, rows.len(), width, &self.device)
    }

    /// The network's input rows (row-major) for the pairs `rows`.
    fn input_rows(&self, pairs: Pairs, rows: &[usize]) -> Vec<f32> {
        let (d, k) = (self.obs_dim, self.act_dim);
        let width = d + if self.config.use_actions { k } else { 0 };
        let mut x = Vec::with_capacity(rows.len() * width);
        for &i in rows {
            let start = x.len();
            x.extend_from_slice(&pairs.obs[i * d..(i + 1) * d]);
            for &j in &self.masked {
                x[start + j] = 0.0;
            }
            if self.config.use_actions {
                x.extend_from_slice(&pairs.actions[i * k..(i + 1) * k]);
            }
        }
        x
    }

    /// D for every pair.
    pub fn prob_expert(&self, pairs: Pairs) -> Vec<f32> {
        let rows: Vec<usize> = (0..pairs.len(self.act_dim)).collect();
        let logits = self.net.infer(&self.input_rows(pairs, &rows), rows.len());
        logits.iter().map(|l| 1.0 / (1.0 + (-l).exp())).collect()
    }

    /// `−log(1 − D)` for every pair: high where the pair looks like the expert's.
    pub fn imitation_reward(&self, pairs: Pairs) -> Vec<f32> {
        let rows: Vec<usize> = (0..pairs.len(self.act_dim)).collect();
        let logits = self.net.infer(&self.input_rows(pairs, &rows), rows.len());
        // −log(1 − σ(l)) = softplus(l), computed stably.
        logits
            .iter()
            .map(|l| l.max(0.0) + (-l.abs()).exp().ln_1p())
            .collect()
    }

    /// `updates_per_iteration` minibatch steps of binary cross-entropy.
    pub fn update(&mut self, expert: Pairs, policy: Pairs, rng: &mut Rng) -> DiscriminatorStats {
        let (ne, np) = (expert.len(self.act_dim), policy.len(self.act_dim));
        let mut stats = DiscriminatorStats::default();
        if ne == 0 || np == 0 {
            return stats;
        }
        let m = self.config.minibatch;
        for _ in 0..self.config.updates_per_iteration {
            let pick = |n: usize, rng: &mut Rng| {
                (0..m)
                    .map(|_| (rng.next_u64() % n as u64) as usize)
                    .collect::<Vec<_>>()
            };
            let (re, rp) = (pick(ne, rng), pick(np, rng));
            let penalty_weight = self.config.gradient_penalty;
            let eps: Vec<f32> = if penalty_weight > 0.0 {
                (0..m).map(|_| rng.unit_f32()).collect()
            } else {
                Vec::new()
            };
            // Each shard's loss over its rows; it also counts the pairs it tells right.
            let (grads, loss, right) = sharded_gradients_with(&self.net, m, &|net, r| {
                let (xe, xp) = (
                    self.inputs(expert, &re[r.clone()]),
                    self.inputs(policy, &rp[r.clone()]),
                );
                let le = net.forward(xe.clone());
                let lp = net.forward(xp.clone());
                let mut loss = -(log_sigmoid(le.clone()).mean() + log_sigmoid(-lp.clone()).mean());
                if penalty_weight > 0.0 {
                    let eps = tensor2(&eps[r.clone()], r.len(), 1, &self.device);
                    let mixed = xe * eps.clone() + xp * (eps.neg() + 1.0);
                    let (_, grad) = net.forward_with_input_gradient(mixed);
                    let norm = (grad.powf_scalar(2.0).sum_dim(1) + 1e-12).sqrt();
                    let penalty = (norm - 1.0).powf_scalar(2.0).mean();
                    loss = loss + penalty * penalty_weight;
                }
                let expert_right = values(le.detach()).iter().filter(|l| **l > 0.0).count();
                let policy_right = values(lp.detach()).iter().filter(|l| **l < 0.0).count();
                (loss, (expert_right, policy_right))
            });
            stats.loss = loss;
            let (expert_right, policy_right) = right
                .iter()
                .fold((0, 0), |(e, p), (de, dp)| (e + de, p + dp));
            stats.expert_accuracy = expert_right as f32 / m as f32;
            stats.policy_accuracy = policy_right as f32 / m as f32;
            self.net = self
                .optim
                .step(self.config.learning_rate, self.net.clone(), grads);
        }
        stats
    }
}

impl Discriminator {
    pub fn save(&self, dir: &std::path::Path) -> Result<(), String> {
        save_trained(
            &self.net,
            &self.optim,
            dir,
            "discriminator",
            "discriminator",
        )
    }

    pub fn load(mut self, dir: &std::path::Path) -> Result<Self, String> {
        (self.net, self.optim) =
            load_trained(self.net, self.optim, dir, "discriminator", "discriminator")?;
        Ok(self)
    }
}

/// The bonus a finished episode's last step gets when `absorbing_terminal` is on: the
/// discounted sum of the expert's mean imitation reward over the absorbing state's
/// endless steps after it, `γ · λ · r̄_E / (1 − γ)`.
pub fn absorbing_bonus(expert_mean_reward: f32, strength: f32, gamma: f32) -> f32 {
    gamma * strength * expert_mean_reward / (1.0 - gamma)
}

/// `r_au = r_env + λ_gail · r_gail` (paper §3; ML-Agents' reward signals).
pub fn augmented_reward(env_reward: f32, imitation: f32, strength: f32) -> f32 {
    env_reward + strength * imitation
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::batch::normal;

    fn gaussian_pairs(center: f32, n: usize, rng: &mut Rng) -> (Vec<f32>, Vec<f32>) {
        let obs = (0..2 * n).map(|_| center + 0.5 * normal(rng)).collect();
        let actions = (0..n).map(|_| center + 0.5 * normal(rng)).collect();
        (obs, actions)
    }

    #[test]
    fn the_discriminator_separates_two_gaussians_and_rewards_the_expert_side() {
        let device = crate::learn::device();
        let config = GailConfig {
            hidden: vec![32, 32],
            learning_rate: 3e-3,
            minibatch: 128,
            updates_per_iteration: 150,
            strength: 0.1,
            gradient_penalty: 0.0,
            absorbing_terminal: true,
            use_actions: true,
            unseen: Vec::new(),
        };
        let mut rng = Rng::new(4);
        let mut d = Discriminator::new(2, 1, config, &mut rng, &device);
        let (eo, ea) = gaussian_pairs(1.0, 1000, &mut rng);
        let (po, pa) = gaussian_pairs(-1.0, 1000, &mut rng);
        let expert = Pairs {
            obs: &eo,
            actions: &ea,
        };
        let policy = Pairs {
            obs: &po,
            actions: &pa,
        };
        let before = d.prob_expert(expert);
        let stats = d.update(expert, policy, &mut rng);
        assert!(
            stats.expert_accuracy > 0.95 && stats.policy_accuracy > 0.95,
            "{stats:?}"
        );
        // Held-out pairs: the Bayes classifier gets ≈ 99.8 % here.
        let (to, ta) = gaussian_pairs(1.0, 500, &mut rng);
        let (qo, qa) = gaussian_pairs(-1.0, 500, &mut rng);
        let on_expert = d.prob_expert(Pairs {
            obs: &to,
            actions: &ta,
        });
        let on_policy = d.prob_expert(Pairs {
            obs: &qo,
            actions: &qa,
        });
        let accuracy = (on_expert.iter().filter(|p| **p > 0.5).count()
            + on_policy.iter().filter(|p| **p < 0.5).count()) as f32
            / 1000.0;
        assert!(
            accuracy > 0.97,
            "held-out accuracy {accuracy} (before training D ≈ {:.2})",
            before[0]
        );
        let r_expert = d.imitation_reward(Pairs {
            obs: &to,
            actions: &ta,
        });
        let r_policy = d.imitation_reward(Pairs {
            obs: &qo,
            actions: &qa,
        });
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        assert!(
            mean(&r_expert) > 1.0 && mean(&r_policy) < 0.1,
            "{} vs {}",
            mean(&r_expert),
            mean(&r_policy)
        );
        assert!(
            r_policy.iter().all(|r| *r >= 0.0),
            "−log(1 − D) is never negative"
        );
    }

    #[test]
    fn with_the_gradient_penalty_the_discriminator_still_separates_and_stays_smooth() {
        let device = crate::learn::device();
        let train = |gradient_penalty: f32| {
            let config = GailConfig {
                hidden: vec![32, 32],
                learning_rate: 3e-3,
                minibatch: 128,
                updates_per_iteration: 150,
                gradient_penalty,
                use_actions: true,
                ..GailConfig::default()
            };
            let mut rng = Rng::new(4);
            let mut d = Discriminator::new(2, 1, config, &mut rng, &device);
            let (eo, ea) = gaussian_pairs(1.0, 1000, &mut rng);
            let (po, pa) = gaussian_pairs(-1.0, 1000, &mut rng);
            let (e, p) = (
                Pairs {
                    obs: &eo,
                    actions: &ea,
                },
                Pairs {
                    obs: &po,
                    actions: &pa,
                },
            );
            let stats = d.update(e, p, &mut rng);
            let (_, grad) =
                d.net
                    .forward_with_input_gradient(tensor2(&[0.0, 0.0, 0.0], 1, 3, &device));
            let g = values(grad);
            (stats, g.iter().map(|v| v * v).sum::<f32>().sqrt())
        };
        let (plain, slope_plain) = train(0.0);
        let (penalised, slope_penalised) = train(10.0);
        assert!(
            penalised.expert_accuracy > 0.9 && penalised.policy_accuracy > 0.9,
            "{penalised:?}"
        );
        // Between the two clouds the unpenalised logit is steep; the penalty holds it near 1.
        assert!(
            slope_penalised < slope_plain,
            "{slope_penalised} vs {slope_plain} ({plain:?})"
        );
        assert!((slope_penalised - 1.0).abs() < 0.6, "{slope_penalised}");
    }

    #[test]
    fn without_use_actions_the_discriminator_sees_observations_only() {
        let device = crate::learn::device();
        let mut rng = Rng::new(5);
        let d = Discriminator::new(2, 1, GailConfig::default(), &mut rng, &device);
        let obs = [0.3f32, -0.2, 1.0, 0.5];
        let r1 = d.imitation_reward(Pairs {
            obs: &obs,
            actions: &[1.0, -1.0],
        });
        let r2 = d.imitation_reward(Pairs {
            obs: &obs,
            actions: &[-0.4, 0.9],
        });
        assert_eq!(r1, r2, "the actions must not matter");
        let with = GailConfig {
            use_actions: true,
            ..GailConfig::default()
        };
        let d = Discriminator::new(2, 1, with, &mut rng, &device);
        let r1 = d.imitation_reward(Pairs {
            obs: &obs,
            actions: &[1.0, -1.0],
        });
        let r2 = d.imitation_reward(Pairs {
            obs: &obs,
            actions: &[-0.4, 0.9],
        });
        assert_ne!(r1, r2, "with use_actions they do");
    }

    #[test]
    fn a_masked_entry_does_not_reach_the_discriminator() {
        let device = crate::learn::device();
        let mut d = Discriminator::new(2, 1, GailConfig::default(), &mut Rng::new(6), &device);
        d.mask_entries(&[1]);
        let reward = |obs: &[f32]| {
            d.imitation_reward(Pairs {
                obs,
                actions: &[0.0],
            })
        };
        assert_eq!(reward(&[0.3, 5.0]), reward(&[0.3, -2.0]));
        assert_ne!(reward(&[0.3, 5.0]), reward(&[0.9, 5.0]));
    }

    #[test]
    fn the_absorbing_bonus_makes_finishing_worth_as_much_as_lingering_like_the_expert() {
        // An episode that lingers forever, earning the expert's mean imitation reward r̄ each
        // step, against one that finishes now with the absorbing bonus: equal returns.
        let (gamma, strength, r) = (0.99f32, 0.5, 0.7);
        let lingering: f32 = (1..5000).map(|t| gamma.powi(t) * strength * r).sum();
        let finishing = absorbing_bonus(r, strength, gamma);
        assert!(
            (lingering - finishing).abs() < 1e-2,
            "{lingering} vs {finishing}"
        );
    }

    #[test]
    fn the_augmented_reward_weighs_the_imitation_term() {
        assert_eq!(augmented_reward(-0.01, 2.0, 0.1), -0.01 + 0.2);
    }
}
