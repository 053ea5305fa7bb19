//! Episodes back to back under a fixed policy (random or zero actions), with totals and a
//! trajectory hash over every state and reward: the `rollout` command and the
//! determinism tests.

use crate::rng::{Hasher, Rng, derive_seed};
use crate::scene::Scene;
use crate::sim::env::Env;
use crate::sim::{ACTION_MAX, Action, NO_ACTION};
use serde::Serialize;
use std::sync::Arc;

/// A fixed policy for rollouts and benchmarks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Policy {
    /// Each action entry uniform in [−1, 1], from the run's seed.
    Random,
    /// All zeros: the coalition stands still.
    Zero,
}

/// Statistics of a rollout; `rollout --json` prints them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RolloutStats {
    pub scene: String,
    pub seed: u64,
    pub steps: u64,
    /// Episodes that ran at least one step (the last may be unfinished).
    pub episodes: u64,
    /// Episodes that ended (terminated or truncated).
    pub finished_episodes: u64,
    /// Episodes that collected every target.
    pub completed_episodes: u64,
    /// Sum of all rewards.
    #[serde(rename = "return")]
    pub total_return: f64,
    /// Mean return of the finished episodes (0 when none finished).
    pub mean_episode_return: f64,
    pub collisions: u64,
    pub targets_collected: u64,
    /// FNV-1a over every state, reward and episode end, as 16 hex digits.
    pub trajectory_hash: String,
}

/// A source of actions for [`rollout`].
pub struct PolicyActions {
    policy: Policy,
    rng: Rng,
    /// Entries drawn per action (the scene's [`Scene::action_len`]).
    len: usize,
}

impl PolicyActions {
    /// Actions for `scene` (as many entries as its action has), drawn from `seed`.
    pub fn new(policy: Policy, seed: u64, scene: &Scene) -> Self {
        Self::with_len(policy, seed, scene.action_len())
    }

    /// Actions of `len` entries (the rest 0), drawn from `seed`.
    pub fn with_len(policy: Policy, seed: u64, len: usize) -> Self {
        Self {
            policy,
            rng: Rng::new(seed ^ 0xA11C_E5ED),
            len: len.min(ACTION_MAX),
        }
    }

    pub fn action(&mut self) -> Action {
        let mut action = NO_ACTION;
        if let Policy::Random = self.policy {
            for v in &mut action[..self.len] {
                *v = self.rng.range_f32(-1.0, 1.0);
            }
        }
        action
    }
}

/// Runs `steps` steps of `policy` on one env, episode `e` seeded `derive_seed(seed, e)`.
/// On a scene with several coalitions every coalition draws its action from the one
/// stream in turn (coalition order), and the hash takes every coalition's state and
/// reward; returns, collisions and pick-ups are the team's sums. One coalition hashes
/// exactly as it always has.
pub fn rollout(scene: Arc<Scene>, policy: Policy, steps: u64, seed: u64) -> RolloutStats {
    let mut env = Env::new(scene.clone());
    let coalitions = scene.coalition_count();
    let mut actions = PolicyActions::new(policy, seed, &scene);
    let mut hasher = Hasher::default();
    let mut stats = RolloutStats {
        scene: scene.name.clone(),
        seed,
        steps,
        episodes: 0,
        finished_episodes: 0,
        completed_episodes: 0,
        total_return: 0.0,
        mean_episode_return: 0.0,
        collisions: 0,
        targets_collected: 0,
        trajectory_hash: String::new(),
    };
    let hash_states = |env: &Env, hasher: &mut Hasher| {
        for i in 0..coalitions {
            env.state_of(i).hash_into(hasher);
        }
    };
    let mut finished_return = 0.0;
    let mut need_reset = true;
    let mut team: Vec<Action> = Vec::with_capacity(coalitions);
    let mut rewards: Vec<f32> = Vec::with_capacity(coalitions);
    for _ in 0..steps {
        if need_reset {
            env.reset_in_place(derive_seed(seed, stats.episodes));
            hash_states(&env, &mut hasher);
            stats.episodes += 1;
            need_reset = false;
        }
        team.clear();
        team.extend((0..coalitions).map(|_| actions.action()));
        let transitions = env.step_all_in_place(&team);
        rewards.clear();
        rewards.extend(transitions.iter().map(|t| t.reward));
        let first = transitions[0];
        for t in transitions {
            stats.total_return += f64::from(t.reward);
            stats.collisions += u64::from(t.info.new_collisions);
            stats.targets_collected += u64::from(t.info.new_targets);
        }
        let episode_return: f64 = transitions.iter().map(|t| t.episode.episode_return).sum();
        hash_states(&env, &mut hasher);
        hasher.write_f32s(&rewards);
        // The episode ends for every coalition together.
        if first.terminated || first.truncated {
            hasher.write(&[u8::from(first.terminated), u8::from(first.truncated)]);
            stats.finished_episodes += 1;
            stats.completed_episodes += u64::from(first.terminated);
            finished_return += episode_return;
            need_reset = true;
        }
    }
    if stats.finished_episodes > 0 {
        stats.mean_episode_return = finished_return / stats.finished_episodes as f64;
    }
    stats.trajectory_hash = format!("{:016x}", hasher.finish());
    stats
}
