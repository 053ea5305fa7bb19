//! N environment instances stepped in parallel across all cores (rayon), with automatic
//! reset: a finished episode's last observation is kept for bootstrapping and the env
//! starts its next episode from its own seed stream, so runs are reproducible. Each
//! instance keeps its unfinished episode's actions: a [`VecEnvSnapshot`] of them rebuilds
//! the same states in fresh worlds (the simulation is deterministic), which is how a
//! resumed training run continues exactly.

use super::env::{Env, Transition};
use super::obs::ObsLayout;
use crate::rng::derive_seed;
use crate::scene::Scene;
use rayon::prelude::*;
use std::sync::Arc;

/// N envs and their flat observation buffer (`envs × obs_len`, env-major).
pub struct VecEnv {
    envs: Vec<Slot>,
    obs_len: usize,
    obs: Vec<f32>,
    transitions: Vec<Transition>,
    repeated: Vec<(Transition, u32)>,
}

struct Slot {
    env: Env,
    seed: u64,
    episodes: u64,
    /// The observation that ended the last episode, when the last step ended one.
    final_obs: Option<Vec<f32>>,
    /// The actions of the episode under way.
    actions: Vec<[f32; 3]>,
}

/// Where every instance stands: episodes started and the unfinished episode's actions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VecEnvSnapshot {
    pub episodes_started: Vec<u64>,
    pub actions: Vec<Vec<[f32; 3]>>,
}

impl Slot {
    fn next_episode_seed(&mut self) -> u64 {
        let s = derive_seed(self.seed, self.episodes);
        self.episodes += 1;
        s
    }

    /// Holds `action` for up to `period` steps ([`Env::step_held`]), resets a finished env,
    /// writes the observation to `out`; the summed reward and the steps taken.
    fn step_held(&mut self, action: [f32; 3], period: u32, out: &mut [f32]) -> (Transition, u32) {
        let (t, taken) = self.env.step_held(action, period);
        if t.terminated || t.truncated {
            self.final_obs = Some(self.env.observation().to_vec());
            let seed = self.next_episode_seed();
            self.env.reset_in_place(seed);
            self.actions.clear();
        } else {
            self.final_obs = None;
            self.actions
                .extend(std::iter::repeat_n(action, taken as usize));
        }
        out.copy_from_slice(self.env.observation());
        (t, taken)
    }
}

impl VecEnv {
    /// `n` instances of `scene`; instance `i` draws its episodes from seed stream `(seed, i)`.
    pub fn new(scene: impl Into<Arc<Scene>>, n: usize, seed: u64) -> Self {
        let scene: Arc<Scene> = scene.into();
        let envs: Vec<Slot> = (0..n)
            .into_par_iter()
            .map(|i| Slot {
                env: Env::new(scene.clone()),
                seed: derive_seed(seed, i as u64),
                episodes: 0,
                final_obs: None,
                actions: Vec::new(),
            })
            .collect();
        let obs_len = ObsLayout::for_scene(&scene).len();
        VecEnv {
            envs,
            obs_len,
            obs: vec![0.0; n * obs_len],
            transitions: Vec::with_capacity(n),
            repeated: Vec::with_capacity(n),
        }
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    pub fn obs_len(&self) -> usize {
        self.obs_len
    }

    pub fn layout(&self) -> &ObsLayout {
        self.envs[0].env.layout()
    }

    /// Resets every instance; returns the observations (`len() × obs_len()`).
    pub fn reset(&mut self) -> &[f32] {
        let obs_len = self.obs_len;
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(obs_len))
            .for_each(|(slot, out)| {
                let seed = slot.next_episode_seed();
                slot.env.reset_in_place(seed);
                out.copy_from_slice(slot.env.observation());
                slot.final_obs = None;
                slot.actions.clear();
            });
        &self.obs
    }

    /// Every instance's place, for [`VecEnv::restore`].
    pub fn snapshot(&self) -> VecEnvSnapshot {
        VecEnvSnapshot {
            episodes_started: self.envs.iter().map(|s| s.episodes).collect(),
            actions: self.envs.iter().map(|s| s.actions.clone()).collect(),
        }
    }

    /// Rebuilds a [`VecEnv::new`]`(scene, n, seed)` that was reset and stepped to `snapshot`:
    /// each instance restarts its unfinished episode from that episode's seed and replays
    /// its actions.
    pub fn restore(
        scene: impl Into<Arc<Scene>>,
        seed: u64,
        snapshot: &VecEnvSnapshot,
    ) -> Result<Self, String> {
        let n = snapshot.episodes_started.len();
        if n == 0 || snapshot.actions.len() != n {
            return Err("the environment snapshot is empty or garbled".into());
        }
        let mut vec_env = VecEnv::new(scene, n, seed);
        let obs_len = vec_env.obs_len;
        let results: Vec<Result<(), String>> = vec_env
            .envs
            .par_iter_mut()
            .zip(vec_env.obs.par_chunks_mut(obs_len))
            .enumerate()
            .map(|(i, (slot, out))| {
                let started = snapshot.episodes_started[i];
                if started == 0 {
                    return Err(format!("environment {i} never started an episode"));
                }
                slot.episodes = started - 1;
                let seed = slot.next_episode_seed();
                slot.env.reset_in_place(seed);
                for action in &snapshot.actions[i] {
                    let t = slot.env.step_in_place(*action);
                    if t.terminated || t.truncated {
                        return Err(format!(
                            "environment {i}'s replayed episode ended early: the snapshot is from another scene or build"
                        ));
                    }
                }
                slot.actions = snapshot.actions[i].clone();
                out.copy_from_slice(slot.env.observation());
                Ok(())
            })
            .collect();
        results.into_iter().collect::<Result<Vec<()>, String>>()?;
        Ok(vec_env)
    }

    /// Steps instance `i` with `actions[i]`, in parallel. A finished instance is reset at
    /// once: its row of [`VecEnv::observations`] is the new episode's first observation and
    /// [`VecEnv::final_observation`] holds the one that ended the old episode.
    pub fn step(&mut self, actions: &[[f32; 3]]) -> &[Transition] {
        self.step_repeated(actions, 1);
        self.transitions.clear();
        self.transitions
            .extend(self.repeated.iter().map(|(t, _)| *t));
        &self.transitions
    }

    /// Like [`VecEnv::step`], but each instance holds its action for up to `period` steps
    /// (a decision period, as ML-Agents' DecisionRequester), stopping early when its
    /// episode ends. The answer sums the rewards of the steps taken; its `info` is the last
    /// step's.
    pub fn step_repeated(&mut self, actions: &[[f32; 3]], period: u32) -> &[(Transition, u32)] {
        assert_eq!(actions.len(), self.envs.len(), "one action per environment");
        let obs_len = self.obs_len;
        let period = period.max(1);
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(obs_len))
            .zip(actions.par_iter())
            .map(|((slot, out), action)| slot.step_held(*action, period, out))
            .collect_into_vec(&mut self.repeated);
        &self.repeated
    }

    /// The current observations, env-major.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// The observation that ended instance `i`'s episode in the last step, if one ended.
    pub fn final_observation(&self, i: usize) -> Option<&[f32]> {
        self.envs[i].final_obs.as_deref()
    }

    pub fn env(&self, i: usize) -> &Env {
        &self.envs[i].env
    }

    pub fn env_mut(&mut self, i: usize) -> &mut Env {
        &mut self.envs[i].env
    }
}
