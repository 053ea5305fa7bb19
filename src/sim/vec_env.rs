//! N environment instances stepped in parallel across all cores (rayon), with automatic
//! reset: a finished episode's last observation is kept for bootstrapping and the env
//! starts its next episode from its own seed stream, so runs are reproducible.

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
}

struct Slot {
    env: Env,
    seed: u64,
    episodes: u64,
    /// The observation that ended the last episode, when the last step ended one.
    final_obs: Option<Vec<f32>>,
}

impl Slot {
    fn next_episode_seed(&mut self) -> u64 {
        let s = derive_seed(self.seed, self.episodes);
        self.episodes += 1;
        s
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
            })
            .collect();
        let obs_len = ObsLayout::for_scene(&scene).len();
        VecEnv {
            envs,
            obs_len,
            obs: vec![0.0; n * obs_len],
            transitions: Vec::with_capacity(n),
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
            });
        &self.obs
    }

    /// Steps instance `i` with `actions[i]`, in parallel. A finished instance is reset at
    /// once: its row of [`VecEnv::observations`] is the new episode's first observation and
    /// [`VecEnv::final_observation`] holds the one that ended the old episode.
    pub fn step(&mut self, actions: &[[f32; 3]]) -> &[Transition] {
        assert_eq!(actions.len(), self.envs.len(), "one action per environment");
        let obs_len = self.obs_len;
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(obs_len))
            .zip(actions.par_iter())
            .map(|((slot, out), action)| {
                let t = slot.env.step_in_place(*action);
                if t.terminated || t.truncated {
                    slot.final_obs = Some(slot.env.observation().to_vec());
                    let seed = slot.next_episode_seed();
                    slot.env.reset_in_place(seed);
                } else {
                    slot.final_obs = None;
                }
                out.copy_from_slice(slot.env.observation());
                t
            })
            .collect_into_vec(&mut self.transitions);
        &self.transitions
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
}
