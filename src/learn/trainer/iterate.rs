//! One training iteration in named stages, as docs/architecture.md draws it:
//! collect → imitation rewards → critic → advantages → policy update → BC auxiliary
//! (or, for `bc`, one cloning fit in place of the last four). Each stage draws from the
//! trainer's RNG in this order, so a resumed run repeats a straight one bit for bit.

use super::Trainer;
use crate::learn::batch::{Batch, normal};
use crate::learn::config::Model;
use crate::learn::envs::{Envs, EpisodeEnd};
use crate::learn::gae::{GaeStep, gae, scale_by_std};
use crate::learn::gail::{DiscriminatorStats, Pairs, absorbing_bonus};
use crate::learn::nets::regress;
use crate::learn::policy::Policy;
use crate::learn::report::{
    Diagnostics, IterationReport, RolloutDiagnostics, explained_variance_of,
};
use std::borrow::Cow;
use std::time::Instant;

/// The BC auxiliary's strength factor after `env_steps`: 1 fading linearly to 0 at
/// `over` steps (ML-Agents' linear schedule); constant 1 when `over` is 0.
pub fn auxiliary_fade(env_steps: u64, over: u64) -> f64 {
    if over == 0 {
        1.0
    } else {
        (1.0 - env_steps as f64 / over as f64).max(0.0)
    }
}

/// One iteration's rollout, raw: sample `i = t·envs + e` is env `e`'s step `t`.
struct Rollout {
    horizon: usize,
    envs: usize,
    raw_obs: Vec<f32>,
    /// The sampled (unclipped) actions.
    sampled: Vec<f32>,
    /// The sampled actions clipped to the bounds, in the policy's entries (what the envs
    /// executed, unless `release_choice` or `uav_velocity_gain`
    /// maps them).
    executed: Vec<f32>,
    env_rewards: Vec<f32>,
    /// (terminated, truncated, index into `raw_final_obs`) per sample.
    ends: Vec<(bool, bool, Option<usize>)>,
    raw_final_obs: Vec<f32>,
    episodes: Vec<EpisodeEnd>,
    /// The behaviour policy's mean and variance per sample.
    means: Vec<f32>,
    vars: Vec<f32>,
}

impl Rollout {
    fn len(&self) -> usize {
        self.horizon * self.envs
    }
}

/// The rollout's states through the normaliser as it is after the rollout, what every
/// update reads (ppocma scales the iteration's states once, after updating its scaler).
struct Normalised {
    obs: Vec<f32>,
    final_obs: Vec<f32>,
    /// The states after the last step, for bootstrapping.
    after_last: Vec<f32>,
}

/// One iteration's rollout as GAE reads it: sample `t·envs + e` is env `e`'s step `t`;
/// `ends` holds (terminated, truncated, index into `final_obs`) per sample.
#[derive(Clone, Copy)]
struct Samples<'a> {
    obs: &'a [f32],
    after_last: &'a [f32],
    final_obs: &'a [f32],
    rewards: &'a [f32],
    ends: &'a [(bool, bool, Option<usize>)],
    horizon: usize,
    envs: usize,
}

/// What the update stages report besides the networks they change.
#[derive(Default)]
struct Learned {
    losses: Vec<(String, f32)>,
    explained_variance: Option<f32>,
    positive_advantages: Option<f32>,
    discriminator: Option<DiscriminatorStats>,
    /// Mean imitation reward on the policy's samples and on the demos.
    imitation_reward: Option<(f32, f32)>,
}

impl Trainer {
    /// One iteration: roll the policy out for `samples_per_iteration` steps over `envs`,
    /// then update the discriminator, the critic and the policy.
    pub fn iterate(&mut self, envs: &mut dyn Envs) -> IterationReport {
        let start = Instant::now();
        let mut rollout = self.collect(envs);
        let norm = &self.state.norm;
        let seen = Normalised {
            obs: norm.normalize_rows(&rollout.raw_obs),
            final_obs: norm.normalize_rows(&rollout.raw_final_obs),
            after_last: norm.normalize_rows(envs.observations()),
        };
        let rollout_diagnostics = RolloutDiagnostics::of(&rollout.sampled, &rollout.means);
        let rollout_seconds = start.elapsed().as_secs_f64();
        // The updates run where networks of this size train fastest (see learn::on_learner_threads).
        let widest = self.config.widest_layer();
        let report = crate::learn::on_learner_threads(widest, || {
            let start = Instant::now();
            let policy_std = mean_std(&rollout.vars, self.act_dim);
            let learned = self.learn(&mut rollout, &seen);
            let episodes = std::mem::take(&mut rollout.episodes);
            IterationReport {
                iteration: self.state.iteration,
                env_steps: self.state.env_steps,
                samples: rollout.len(),
                episodes_total: self.state.episodes,
                mean_episode_return: mean_return(&episodes),
                episodes,
                policy_std,
                losses: learned.losses,
                discriminator: learned.discriminator,
                imitation_reward: learned.imitation_reward,
                diagnostics: Diagnostics {
                    positive_advantages: learned.positive_advantages,
                    clipped_actions: rollout_diagnostics.clipped_actions,
                    saturated_means: rollout_diagnostics.saturated_means,
                    explained_variance: learned.explained_variance,
                },
                rollout_seconds,
                update_seconds: start.elapsed().as_secs_f64(),
            }
        });
        self.state.iteration += 1;
        report
    }

    /// Collect: `samples_per_iteration` steps over `envs` (rounded up to whole steps of
    /// every env), actions drawn from the policy and clipped to the bounds; the normaliser
    /// learns each state after acting on it.
    fn collect(&mut self, envs: &mut dyn Envs) -> Rollout {
        let (d, k, m_envs) = (self.obs_dim, self.act_dim, envs.len());
        let horizon = self.config.samples_per_iteration.div_ceil(m_envs);
        let n = horizon * m_envs;
        let mut r = Rollout {
            horizon,
            envs: m_envs,
            raw_obs: Vec::with_capacity(n * d),
            sampled: Vec::with_capacity(n * k),
            executed: Vec::with_capacity(n * k),
            env_rewards: Vec::with_capacity(n),
            ends: Vec::with_capacity(n),
            raw_final_obs: Vec::new(),
            episodes: Vec::new(),
            means: Vec::with_capacity(n * k),
            vars: Vec::with_capacity(n * k),
        };
        for _ in 0..horizon {
            let raw = envs.observations().to_vec();
            let o = self.state.norm.normalize_rows(&raw);
            let (mean, var) = self.policy.mean_var(&o, m_envs);
            let sampled: Vec<f32> = (0..m_envs * k)
                .map(|i| mean[i] + var[i].sqrt() * normal(&mut self.state.rng))
                .collect();
            let clipped: Vec<f32> = sampled.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
            let outcomes = envs.step(&self.env_actions(&raw, &clipped));
            for row in raw.chunks(d) {
                self.state.norm.update(row);
            }
            for outcome in outcomes {
                self.state.env_steps += u64::from(outcome.steps);
                r.env_rewards.push(outcome.reward);
                match &outcome.final_obs {
                    Some(f) => {
                        let index = r.raw_final_obs.len() / d;
                        r.ends
                            .push((outcome.terminated, outcome.truncated, Some(index)));
                        r.raw_final_obs.extend_from_slice(f);
                    }
                    None => r.ends.push((false, false, None)),
                }
                if let Some(mut end) = outcome.ended {
                    end.at_step = self.state.env_steps;
                    end.index = self.state.episodes;
                    self.state.episodes += 1;
                    r.episodes.push(end);
                }
            }
            r.raw_obs.extend_from_slice(&raw);
            r.sampled.extend_from_slice(&sampled);
            r.executed.extend_from_slice(&clipped);
            r.means.extend_from_slice(&mean);
            r.vars.extend_from_slice(&var);
        }
        r
    }

    /// Every update of one iteration on its rollout, in the stages' order.
    fn learn(&mut self, rollout: &mut Rollout, seen: &Normalised) -> Learned {
        let mut learned = Learned::default();
        // The demos through today's normaliser: the discriminator, BC and the BC
        // auxiliary all read them, and the normaliser does not move until the next rollout.
        let expert_obs = if self.config.model.needs_demos() {
            self.state.norm.normalize_rows(&self.expert.obs)
        } else {
            Vec::new()
        };
        let rewards = self.training_rewards(rollout, seen, &expert_obs, &mut learned);
        if self.config.model == Model::Bc {
            let loss = self.clone_demos_once(&expert_obs);
            learned.losses.push(("bc".into(), loss));
            return learned;
        }
        let samples = Samples {
            obs: &seen.obs,
            after_last: &seen.after_last,
            final_obs: &seen.final_obs,
            rewards: &rewards,
            ends: &rollout.ends,
            horizon: rollout.horizon,
            envs: rollout.envs,
        };
        let value_loss = self.fit_critic(&samples);
        learned.losses.push(("value".into(), value_loss));
        let advantages = self.scaled_advantages(&samples, &mut learned);
        self.update_policy(rollout, advantages, &mut learned);
        if let Some(loss) = self.behavioural_cloning_auxiliary(&expert_obs) {
            learned.losses.push(("bc_auxiliary".into(), loss));
        }
        learned
    }

    /// Imitation rewards: each sample's training reward, the env's (weighted by the model)
    /// plus, with a discriminator, its imitation reward (from the discriminator as it was
    /// before this iteration's update, as ML-Agents evaluates the reward signals when it
    /// processes the trajectory, then updates them) and the absorbing-state bonus; all
    /// times `reward_scale`. Updates the discriminator.
    fn training_rewards(
        &mut self,
        rollout: &Rollout,
        seen: &Normalised,
        expert_obs: &[f32],
        learned: &mut Learned,
    ) -> Vec<f32> {
        let env_weight = self.config.model.env_reward_weight();
        let mut rewards: Vec<f32> = rollout.env_rewards.iter().map(|r| env_weight * r).collect();
        let k = self.act_dim;
        if let Some(disc) = self.discriminator.as_mut() {
            let rows = self.expert.demonstrated;
            let expert = Pairs {
                obs: &expert_obs[..rows * self.input_dim],
                actions: &self.expert.actions[..rows * k],
            };
            let policy_pairs = Pairs {
                obs: &seen.obs,
                actions: &rollout.executed,
            };
            let imitation = disc.imitation_reward(policy_pairs);
            let expert_reward = disc.imitation_reward(expert);
            let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
            let expert_mean = mean(&expert_reward);
            learned.imitation_reward = Some((mean(&imitation), expert_mean));
            let stats = disc.update(expert, policy_pairs, &mut self.state.rng);
            learned.losses.push(("discriminator".into(), stats.loss));
            learned.discriminator = Some(stats);
            let (strength, gamma) = (self.config.gail.strength, self.config.gamma);
            for (i, r) in rewards.iter_mut().enumerate() {
                *r += strength * imitation[i];
                if self.config.gail.absorbing_terminal && rollout.ends[i].0 {
                    *r += absorbing_bonus(expert_mean, strength, gamma);
                }
            }
        }
        for r in &mut rewards {
            *r *= self.config.reward_scale;
        }
        rewards
    }

    /// `bc`'s whole update: one fit of the policy mean on the demos.
    fn clone_demos_once(&mut self, expert_obs: &[f32]) -> f32 {
        let Policy::Ppo(p) = &mut self.policy else {
            unreachable!("BC clones into a PPO-shaped policy")
        };
        let bc = &self.config.bc;
        let pairs = self.expert.actions.len() / self.act_dim;
        let optim = self.bc_optim.as_mut().expect("BC has its optimizer");
        let (mean, loss) = regress(
            p.policy.mean.clone(),
            optim,
            expert_obs,
            &self.expert.actions,
            pairs,
            bc.minibatch,
            bc.updates,
            bc.learning_rate,
            &mut self.state.rng,
        );
        p.policy.mean = mean;
        loss
    }

    /// Critic: fitted on this iteration's λ-returns first, in rounds on refreshed targets
    /// (PPO-CMA's order, its Algorithm 1: a stale critic biases the advantages, and
    /// PPO-CMA, which learns from the positive ones, then sees almost none). Returns the
    /// last round's loss.
    fn fit_critic(&mut self, samples: &Samples) -> f32 {
        let rounds = self.config.value_rounds.max(1);
        let n = samples.horizon * samples.envs;
        let mut value_loss = f32::NAN;
        for _ in 0..rounds {
            let (_, returns) = self.advantages(samples);
            (self.value, value_loss) = regress(
                self.value.clone(),
                &mut self.value_optim,
                samples.obs,
                &returns,
                n,
                self.config.value_minibatch,
                self.config.value_updates_per_iteration / rounds,
                self.config.value_learning_rate,
                &mut self.state.rng,
            );
        }
        value_loss
    }

    /// Advantages: GAE under the fitted critic, with the critic's explained variance and
    /// the share of positive advantages, then divided by their std (not centred).
    fn scaled_advantages(&self, samples: &Samples, learned: &mut Learned) -> Vec<f32> {
        let n = samples.horizon * samples.envs;
        let (mut advantages, returns) = self.advantages(samples);
        learned.explained_variance = Some(explained_variance_of(&advantages, &returns));
        let positive = advantages.iter().filter(|a| **a > 0.0).count();
        learned.positive_advantages = Some(positive as f32 / n.max(1) as f32);
        scale_by_std(&mut advantages, 1e-8);
        advantages
    }

    /// Policy update: the model's (PPO-CMA or PPO) on the rollout's raw states, which it
    /// normalises with today's normaliser; the rollout's vectors move into its batch.
    fn update_policy(
        &mut self,
        rollout: &mut Rollout,
        advantages: Vec<f32>,
        learned: &mut Learned,
    ) {
        let batch = Batch {
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            obs: std::mem::take(&mut rollout.raw_obs),
            actions: std::mem::take(&mut rollout.sampled),
            executed: std::mem::take(&mut rollout.executed),
            advantages,
            old_mean: std::mem::take(&mut rollout.means),
            old_var: std::mem::take(&mut rollout.vars),
        };
        let norm = &self.state.norm;
        let normalize = |rows: &[f32]| norm.normalize_rows(rows);
        for (name, loss) in self.policy.update(&batch, &normalize, &mut self.state.rng) {
            learned.losses.push((name.into(), loss));
        }
    }

    /// BC auxiliary: ML-Agents' `behavioral_cloning`, for models with demos and a positive
    /// `bc.auxiliary_strength`: the policy mean regressed on the demos at the policy's
    /// learning rate times a strength that fades linearly over `bc.auxiliary_steps` env
    /// steps. Returns its loss.
    fn behavioural_cloning_auxiliary(&mut self, expert_obs: &[f32]) -> Option<f32> {
        let bc = &self.config.bc;
        if !self.config.model.needs_demos() || bc.auxiliary_strength <= 0.0 {
            return None;
        }
        let fade = auxiliary_fade(self.state.env_steps, bc.auxiliary_steps);
        if fade <= 0.0 {
            return None;
        }
        let policy_lr = match &self.policy {
            Policy::Cma(p) => p.config.learning_rate,
            Policy::Ppo(p) => p.config.learning_rate,
        };
        let lr = policy_lr * f64::from(bc.auxiliary_strength) * fade;
        let (obs, actions) = match &self.bc_auxiliary_rows {
            None => (
                Cow::Borrowed(expert_obs),
                Cow::Borrowed(&self.expert.actions[..]),
            ),
            Some(rows) => {
                let (d, k) = (self.input_dim, self.act_dim);
                let pick = |all: &[f32], w: usize| -> Vec<f32> {
                    rows.iter()
                        .flat_map(|&r| &all[r * w..(r + 1) * w])
                        .copied()
                        .collect()
                };
                (
                    Cow::Owned(pick(expert_obs, d)),
                    Cow::Owned(pick(&self.expert.actions, k)),
                )
            }
        };
        Some(self.policy.clone_behaviour(
            &obs,
            &actions,
            bc.minibatch,
            bc.updates,
            lr,
            &mut self.state.rng,
        ))
    }

    /// GAE advantages and λ-returns of one iteration's samples under the current critic.
    fn advantages(&self, samples: &Samples) -> (Vec<f32>, Vec<f32>) {
        let Samples {
            obs,
            after_last,
            final_obs,
            rewards,
            ends,
            horizon,
            envs: m_envs,
        } = *samples;
        let n = horizon * m_envs;
        let v = self.values_normalized(obs);
        let v_last = self.values_normalized(after_last);
        let v_final = self.values_normalized(final_obs);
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
            let (adv, ret) = gae(&steps, self.config.gamma, self.config.gae_lambda);
            for t in 0..horizon {
                advantages[t * m_envs + e] = adv[t];
                returns[t * m_envs + e] = ret[t];
            }
        }
        (advantages, returns)
    }
}

/// The policy's std per action entry, averaged over the rollout's samples.
fn mean_std(vars: &[f32], k: usize) -> Vec<f32> {
    let n = vars.len() / k.max(1);
    let mut std = vec![0.0; k];
    for (t, v) in vars.iter().enumerate() {
        std[t % k] += v.sqrt() / n as f32;
    }
    std
}

/// The mean env return of the episodes that ended (NaN without any).
fn mean_return(episodes: &[EpisodeEnd]) -> f32 {
    if episodes.is_empty() {
        return f32::NAN;
    }
    (episodes.iter().map(|e| e.env_return).sum::<f64>() / episodes.len() as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bc_auxiliary_fades_linearly_and_stops() {
        assert_eq!(auxiliary_fade(0, 1000), 1.0);
        assert_eq!(auxiliary_fade(250, 1000), 0.75);
        assert_eq!(auxiliary_fade(1000, 1000), 0.0);
        assert_eq!(auxiliary_fade(5000, 1000), 0.0);
        assert_eq!(auxiliary_fade(5000, 0), 1.0, "0 means constant");
    }

    #[test]
    fn the_policy_std_is_the_mean_over_samples_per_entry() {
        // Two samples of two entries: variances (1, 4) and (9, 16).
        assert_eq!(mean_std(&[1.0, 4.0, 9.0, 16.0], 2), vec![2.0, 3.0]);
    }
}
