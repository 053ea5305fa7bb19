//! On-policy training on the gym ports (Pendulum, MountainCarContinuous): the shared layer
//! of rollouts, observation normalisation, a value network and GAE under either policy
//! update (PPO-CMA or PPO). It proves the learners on tasks with published scores.

use super::gae::{GaeStep, gae, scale_by_std};
use super::nets::{Mlp, tensor2, values};
use super::updates::{Batch, CmaConfig, CmaPolicy, PpoConfig, PpoPolicy, normal};
use crate::gym::GymEnv;
use crate::rng::Rng;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// Which policy update.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Algo {
    PpoCma,
    Ppo,
}

/// Settings of a gym training run (shared by both updates).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GymTrainConfig {
    pub iterations: usize,
    /// Env steps per iteration (ppocma: 4,000–8,000).
    pub samples_per_iteration: usize,
    pub hidden: Vec<usize>,
    pub gamma: f32,
    pub gae_lambda: f32,
    /// Rewards are multiplied by this before GAE (keeps value targets near 1).
    pub reward_scale: f32,
    pub initial_std: f32,
    pub value_learning_rate: f64,
    pub value_updates_per_iteration: usize,
    /// Rounds the critic's updates are split into, each on λ-returns recomputed with it.
    pub value_rounds: usize,
    pub minibatch: usize,
    /// Policy updates per network per iteration.
    pub policy_updates_per_iteration: usize,
    pub policy_learning_rate: f64,
}

impl Default for GymTrainConfig {
    fn default() -> Self {
        GymTrainConfig {
            iterations: 50,
            samples_per_iteration: 4000,
            hidden: vec![64, 64],
            gamma: 0.99,
            gae_lambda: 0.95,
            reward_scale: 0.01,
            initial_std: 1.0,
            value_learning_rate: 1e-3,
            value_updates_per_iteration: 200,
            value_rounds: 4,
            minibatch: 512,
            policy_updates_per_iteration: 100,
            policy_learning_rate: 5e-4,
        }
    }
}

/// One iteration's outcome.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IterationReport {
    pub iteration: usize,
    pub env_steps: u64,
    /// Mean return (unscaled) of the episodes that ended in this iteration.
    pub mean_episode_return: f32,
    pub episodes: usize,
    /// The policy's exploration std per action entry (mean over the iteration's states).
    pub policy_std: Vec<f32>,
    pub value_loss: f32,
}

/// Running mean and variance of observations (Welford), used to normalise them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    pub count: f64,
    pub mean: Vec<f64>,
    pub m2: Vec<f64>,
}

impl RunningNorm {
    pub fn new(dim: usize) -> Self {
        RunningNorm {
            count: 0.0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }

    pub fn update(&mut self, x: &[f32]) {
        self.count += 1.0;
        for (i, v) in x.iter().enumerate() {
            let d = f64::from(*v) - self.mean[i];
            self.mean[i] += d / self.count;
            self.m2[i] += d * (f64::from(*v) - self.mean[i]);
        }
    }

    /// `(x − mean) / std`, clipped to ±5.
    pub fn normalize(&self, x: &[f32]) -> Vec<f32> {
        x.iter()
            .enumerate()
            .map(|(i, v)| {
                let var = if self.count > 1.0 {
                    self.m2[i] / self.count
                } else {
                    1.0
                };
                ((f64::from(*v) - self.mean[i]) / var.sqrt().max(1e-4)).clamp(-5.0, 5.0) as f32
            })
            .collect()
    }
}

enum Policy {
    Cma(Box<CmaPolicy>),
    Ppo(Box<PpoPolicy>),
}

impl Policy {
    fn mean_var(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        match self {
            Policy::Cma(p) => p.mean_var(obs, n),
            Policy::Ppo(p) => p.mean_var(obs, n),
        }
    }

    fn update(&mut self, batch: &Batch, rng: &mut Rng) {
        match self {
            Policy::Cma(p) => {
                p.update(batch, rng);
            }
            Policy::Ppo(p) => {
                p.update(batch, rng);
            }
        }
    }
}

/// Trains `algo` on `env` and returns every iteration's report.
pub fn train_gym(
    env: &mut dyn GymEnv,
    algo: Algo,
    config: &GymTrainConfig,
    seed: u64,
    mut on_iteration: impl FnMut(&IterationReport),
) -> Vec<IterationReport> {
    let device = super::device();
    let (d, k) = (env.obs_dim(), env.act_dim());
    let mean_net = Mlp::new(d, &config.hidden, k, &device).with_output(&vec![0.0; k], &device);
    let mut policy = match algo {
        Algo::PpoCma => {
            let log_var = 2.0 * config.initial_std.ln();
            let var_net =
                Mlp::new(d, &config.hidden, k, &device).with_output(&vec![log_var; k], &device);
            let cma = CmaConfig {
                learning_rate: config.policy_learning_rate,
                minibatch: config.minibatch,
                updates_per_iteration: config.policy_updates_per_iteration,
                ..CmaConfig::default()
            };
            Policy::Cma(Box::new(CmaPolicy::new(mean_net, var_net, cma, &device)))
        }
        Algo::Ppo => {
            let ppo = PpoConfig {
                learning_rate: config.policy_learning_rate,
                minibatch: config.minibatch,
                // PPO's usual 10 epochs of minibatches over the data.
                updates_per_iteration: (10 * config.samples_per_iteration
                    / config.minibatch.max(1))
                .max(1),
                clip: Some(0.2),
                entropy: 0.0,
            };
            Policy::Ppo(Box::new(PpoPolicy::new(
                mean_net,
                &vec![config.initial_std; k],
                ppo,
                &device,
            )))
        }
    };
    let mut value = Mlp::new(d, &config.hidden, 1, &device);
    let mut value_optim: ModuleOptimizer = AdamConfig::new().init();
    let mut norm = RunningNorm::new(d);
    let mut rng = Rng::new(seed);
    let mut raw_obs = env.reset(&mut rng);
    let mut episode_steps = 0u32;
    let mut episode_return = 0.0f32;
    let mut env_steps = 0u64;
    let mut reports = Vec::new();
    let n = config.samples_per_iteration;
    for iteration in 0..config.iterations {
        // Collect n steps; normalisation statistics are frozen within the iteration.
        let mut obs = Vec::with_capacity(n * d);
        let mut actions = Vec::with_capacity(n * k);
        let mut rewards = Vec::with_capacity(n);
        let mut ends = Vec::with_capacity(n); // (terminated, truncated, final normalised obs)
        let mut finished = Vec::new();
        let mut means = Vec::with_capacity(n * k);
        let mut vars = Vec::with_capacity(n * k);
        for _ in 0..n {
            let o = norm.normalize(&raw_obs);
            let (mean, var) = policy.mean_var(&o, 1);
            let a: Vec<f32> = (0..k)
                .map(|j| mean[j] + var[j].sqrt() * normal(&mut rng))
                .collect();
            let (next, reward, terminated) = env.step(&a);
            env_steps += 1;
            episode_steps += 1;
            episode_return += reward;
            let truncated = !terminated && episode_steps >= env.max_steps();
            obs.extend_from_slice(&o);
            actions.extend_from_slice(&a);
            means.extend_from_slice(&mean);
            vars.extend_from_slice(&var);
            rewards.push(reward * config.reward_scale);
            norm.update(&raw_obs);
            if terminated || truncated {
                ends.push((terminated, truncated, Some(norm.normalize(&next))));
                finished.push(episode_return);
                episode_return = 0.0;
                episode_steps = 0;
                raw_obs = env.reset(&mut rng);
            } else {
                ends.push((false, false, None));
                raw_obs = next;
            }
        }
        // PPO-CMA's order (Algorithm 1): train the critic on this iteration's λ-returns
        // first, then compute the advantages with the updated critic. With a stale critic
        // the advantages are biased and PPO-CMA, which learns from the positive ones only,
        // sees almost none.
        let gae_steps = |value: &Mlp| -> Vec<GaeStep> {
            let valid = value.valid();
            let v = values(valid.forward(tensor2(&obs, n, d, &device).inner()));
            let after_last = norm.normalize(&raw_obs);
            let v_last = values(valid.forward(tensor2(&after_last, 1, d, &device).inner()))[0];
            (0..n)
                .map(|t| {
                    let (terminated, truncated, ref final_obs) = ends[t];
                    let next_value = match final_obs {
                        Some(f) => values(valid.forward(tensor2(f, 1, d, &device).inner()))[0],
                        None if t + 1 < n => v[t + 1],
                        None => v_last,
                    };
                    GaeStep {
                        reward: rewards[t],
                        value: v[t],
                        next_value,
                        terminated,
                        truncated,
                    }
                })
                .collect()
        };
        // The λ-returns lean on the critic's own bootstrap, so a stale critic's bias would
        // survive one fit: refit on refreshed targets a few rounds.
        let mut value_loss = 0.0;
        let rounds = config.value_rounds.max(1);
        for _ in 0..rounds {
            let (_, returns) = gae(&gae_steps(&value), config.gamma, config.gae_lambda);
            for _ in 0..config.value_updates_per_iteration / rounds {
                let m = config.minibatch.min(n);
                let (mut x, mut y) = (Vec::with_capacity(m * d), Vec::with_capacity(m));
                for _ in 0..m {
                    let i = (rng.next_u64() % n as u64) as usize;
                    x.extend_from_slice(&obs[i * d..(i + 1) * d]);
                    y.push(returns[i]);
                }
                let pred = value.forward(tensor2(&x, m, d, &device));
                let loss = (pred - tensor2(&y, m, 1, &device)).powf_scalar(2.0).mean();
                value_loss = loss.clone().into_scalar::<f32>();
                let grads = GradientsParams::from_grads(loss.backward(), &value);
                value = value_optim.step(config.value_learning_rate, value, grads);
            }
        }
        let (mut advantages, _) = gae(&gae_steps(&value), config.gamma, config.gae_lambda);
        scale_by_std(&mut advantages, 1e-8);
        let policy_std: Vec<f32> = (0..k)
            .map(|j| (0..n).map(|t| vars[t * k + j].sqrt()).sum::<f32>() / n as f32)
            .collect();
        let batch = Batch {
            obs_dim: d,
            act_dim: k,
            obs,
            actions,
            advantages,
            old_mean: means,
            old_var: vars,
        };
        policy.update(&batch, &mut rng);
        let report = IterationReport {
            iteration,
            env_steps,
            mean_episode_return: if finished.is_empty() {
                f32::NAN
            } else {
                finished.iter().sum::<f32>() / finished.len() as f32
            },
            episodes: finished.len(),
            policy_std,
            value_loss,
        };
        on_iteration(&report);
        reports.push(report);
    }
    reports
}
