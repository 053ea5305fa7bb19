//! On-policy training on the gym ports (Pendulum, MountainCarContinuous): the shared layer
//! of rollouts, observation normalisation, a value network and GAE under either policy
//! update (PPO-CMA or PPO). It proves the learners on tasks with published scores.

use super::gae::{GaeStep, gae, scale_by_std};
use super::nets::{Mlp, tensor2, values};
use super::updates::{Batch, CmaConfig, CmaPolicy, Policy, PpoConfig, PpoPolicy, normal};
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
    /// Env steps per iteration, over all envs (ppocma: 4,000–8,000).
    pub samples_per_iteration: usize,
    /// Envs stepped side by side (one policy evaluation per step for all of them).
    pub envs: usize,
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
            envs: 16,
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

/// Trains `algo` on `envs` (copies of one task) and returns every iteration's report.
pub fn train_gym(
    envs: &mut [Box<dyn GymEnv>],
    algo: Algo,
    config: &GymTrainConfig,
    seed: u64,
    mut on_iteration: impl FnMut(&IterationReport),
) -> Vec<IterationReport> {
    let device = super::device();
    let (d, k) = (envs[0].obs_dim(), envs[0].act_dim());
    let m_envs = envs.len();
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
    let mut raw_obs: Vec<Vec<f32>> = envs.iter_mut().map(|e| e.reset(&mut rng)).collect();
    let mut episode_steps = vec![0u32; m_envs];
    let mut episode_return = vec![0.0f32; m_envs];
    let mut env_steps = 0u64;
    let mut reports = Vec::new();
    // Steps per env per iteration; sample i = t·M + e is env e's step t.
    let horizon = config.samples_per_iteration.div_ceil(m_envs);
    let n = horizon * m_envs;
    for iteration in 0..config.iterations {
        let mut obs = Vec::with_capacity(n * d);
        let mut actions = Vec::with_capacity(n * k);
        let mut rewards = Vec::with_capacity(n);
        let mut ends: Vec<(bool, bool, Option<usize>)> = Vec::with_capacity(n); // final obs index
        let mut final_obs: Vec<f32> = Vec::new();
        let mut finished = Vec::new();
        let mut means = Vec::with_capacity(n * k);
        let mut vars = Vec::with_capacity(n * k);
        for _ in 0..horizon {
            // One policy evaluation for all envs.
            let o: Vec<f32> = raw_obs.iter().flat_map(|x| norm.normalize(x)).collect();
            let (mean, var) = policy.mean_var(&o, m_envs);
            for (e, env) in envs.iter_mut().enumerate() {
                let a: Vec<f32> = (0..k)
                    .map(|j| mean[e * k + j] + var[e * k + j].sqrt() * normal(&mut rng))
                    .collect();
                let (next, reward, terminated) = env.step(&a);
                env_steps += 1;
                episode_steps[e] += 1;
                episode_return[e] += reward;
                let truncated = !terminated && episode_steps[e] >= env.max_steps();
                actions.extend_from_slice(&a);
                rewards.push(reward * config.reward_scale);
                norm.update(&raw_obs[e]);
                if terminated || truncated {
                    ends.push((terminated, truncated, Some(final_obs.len() / d)));
                    final_obs.extend(norm.normalize(&next));
                    finished.push(episode_return[e]);
                    episode_return[e] = 0.0;
                    episode_steps[e] = 0;
                    raw_obs[e] = env.reset(&mut rng);
                } else {
                    ends.push((false, false, None));
                    raw_obs[e] = next;
                }
            }
            obs.extend_from_slice(&o);
            means.extend_from_slice(&mean);
            vars.extend_from_slice(&var);
        }
        // PPO-CMA's order (Algorithm 1): train the critic on this iteration's λ-returns
        // first, then compute the advantages with the updated critic. With a stale critic
        // the advantages are biased and PPO-CMA, which learns from the positive ones only,
        // sees almost none.
        let after_last: Vec<f32> = raw_obs.iter().flat_map(|x| norm.normalize(x)).collect();
        let gae_all = |value: &Mlp| -> (Vec<f32>, Vec<f32>) {
            let valid = value.valid();
            let eval = |x: &[f32]| {
                if x.is_empty() {
                    Vec::new()
                } else {
                    values(valid.forward(tensor2(x, x.len() / d, d, &device).inner()))
                }
            };
            let (v, v_last, v_final) = (eval(&obs), eval(&after_last), eval(&final_obs));
            let (mut advantages, mut returns) = (vec![0.0; n], vec![0.0; n]);
            for e in 0..m_envs {
                let steps: Vec<GaeStep> = (0..horizon)
                    .map(|t| {
                        let i = t * m_envs + e;
                        let (terminated, truncated, final_index) = ends[i];
                        let next_value = match final_index {
                            Some(f) => v_final[f],
                            None if t + 1 < horizon => v[i + m_envs],
                            None => v_last[e],
                        };
                        GaeStep {
                            reward: rewards[i],
                            value: v[i],
                            next_value,
                            terminated,
                            truncated,
                        }
                    })
                    .collect();
                let (adv, ret) = gae(&steps, config.gamma, config.gae_lambda);
                for t in 0..horizon {
                    advantages[t * m_envs + e] = adv[t];
                    returns[t * m_envs + e] = ret[t];
                }
            }
            (advantages, returns)
        };
        // The λ-returns lean on the critic's own bootstrap, so a stale critic's bias would
        // survive one fit: refit on refreshed targets a few rounds.
        let mut value_loss = 0.0;
        let rounds = config.value_rounds.max(1);
        for _ in 0..rounds {
            let (_, returns) = gae_all(&value);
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
        let (mut advantages, _) = gae_all(&value);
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
