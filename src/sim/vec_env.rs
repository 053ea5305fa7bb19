//! N environment instances stepped in parallel across all cores (rayon), with automatic
//! reset: a finished episode's last observation is kept for bootstrapping and the env
//! starts its next episode from its own seed stream, so runs are reproducible. Each
//! instance keeps its unfinished episode's actions: a [`VecEnvSnapshot`] of them rebuilds
//! the same states in fresh worlds (the simulation is deterministic), which is how a
//! resumed training run continues exactly.
//!
//! A scene with several coalitions makes every instance hold several agents: the buffers,
//! actions and transitions are per agent, agent `e·C + c` being instance `e`'s coalition
//! `c` (so with one coalition an agent is an instance). One policy drives them all, which
//! is ML-Agents' parameter sharing for agents of one behaviour.

use super::Action;
use super::env::{Env, Transition};
use super::obs::ObsLayout;
use super::starts::{DemoStarts, StartDraw};
use crate::rng::derive_seed;
use crate::scene::Scene;
use rayon::prelude::*;
use std::sync::Arc;

/// N envs and their flat observation buffer (`agents × obs_len`, agent-major).
pub struct VecEnv {
    envs: Vec<Slot>,
    /// Coalitions per instance (agents per env).
    coalitions: usize,
    obs_len: usize,
    obs: Vec<f32>,
    transitions: Vec<Transition>,
    repeated: Vec<(Transition, u32)>,
    /// Steps each instance took in the last [`VecEnv::step_repeated`].
    taken: Vec<u32>,
    /// Demo states episodes may start from, and the share that does ([`VecEnv::set_demo_starts`]).
    starts: Option<(Arc<DemoStarts>, StartDraw)>,
    /// When set, training episodes are cut (truncated, the value bootstrapped) this many env
    /// steps after their start ([`VecEnv::set_demo_episode_steps`],
    /// [`VecEnv::set_fresh_episode_steps`]).
    cuts: EpisodeCuts,
}

/// Where training episodes are cut short of the scene's step limit (truncated: the learner
/// bootstraps there), counted in env steps from the episode's start; `None`: they run to
/// the limit.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeCuts {
    /// An episode that started from a demo state (counted after its replayed prefix).
    pub demo: Option<u32>,
    /// An episode from a fresh layout.
    pub fresh: Option<u32>,
}

impl EpisodeCuts {
    /// Whether an episode at env step `step`, begun after `prefix` replayed demo steps (from
    /// a demo state when `from_demo`), has run its length.
    fn reached(&self, from_demo: bool, prefix: u32, step: u32) -> bool {
        let (limit, begun) = match from_demo {
            true => (self.demo, prefix),
            false => (self.fresh, 0),
        };
        limit.is_some_and(|n| step >= begun + n)
    }
}

struct Slot {
    env: Env,
    seed: u64,
    episodes: u64,
    /// The observations (every coalition's, coalition-major) that ended the last episode,
    /// when the last step ended one.
    final_obs: Option<Vec<f32>>,
    /// The actions of the episode under way, step by step, each step's coalitions in order
    /// (a demo start's replayed prefix first).
    actions: Vec<Action>,
    /// The seed the episode under way was reset with, when it started from a demo state
    /// (else it is the slot's own episode seed).
    demo_seed: Option<u64>,
    /// The demo actions replayed to reach that episode's start (0 for a fresh layout).
    demo_prefix: u32,
    /// Whether the episode that ended last had started from a demo state.
    ended_from_demo: bool,
    /// The transitions of the step that ended the last episode, kept when the reset that
    /// followed stepped the env (a demo start's replay); else they are the env's own.
    ended: Option<Vec<Transition>>,
}

/// Where every instance stands: episodes started and the unfinished episode's actions
/// (with several coalitions, each step's actions one after another, coalition 0 first).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VecEnvSnapshot {
    pub episodes_started: Vec<u64>,
    pub actions: Vec<Vec<Action>>,
    /// Per instance, the demo episode's seed its unfinished episode was reset with, when it
    /// started from a demo state (its `actions` then begin with the demo's); empty when no
    /// episode did (as in snapshots written before demo starts existed).
    pub demo_seeds: Vec<Option<u64>>,
    /// Per instance, the steps of its `actions` that replayed the demo (0 for a fresh
    /// layout); empty when none did, or in snapshots written before demo episodes were
    /// cut (`VecEnv::set_demo_episode_steps`).
    pub demo_prefixes: Vec<u32>,
}

impl Slot {
    fn next_episode_seed(&mut self) -> u64 {
        let s = derive_seed(self.seed, self.episodes);
        self.episodes += 1;
        s
    }

    /// Resets for the next episode: a fresh layout from the slot's seed stream, or, for the
    /// share `starts` picks, a demo state (the demo episode's reset and its actions).
    fn begin_episode(&mut self, starts: Option<(&DemoStarts, StartDraw)>) {
        let seed = self.next_episode_seed();
        self.actions.clear();
        match starts.and_then(|(s, draw)| s.pick(seed, draw)) {
            Some(start) => {
                if !start.prefix.is_empty() {
                    self.ended = Some(self.env.transitions().to_vec());
                }
                start.replay(&mut self.env);
                self.actions.extend_from_slice(start.prefix);
                self.demo_seed = Some(start.seed);
                self.demo_prefix = start.prefix.len() as u32;
            }
            None => {
                self.env.reset_in_place(seed);
                self.demo_seed = None;
                self.demo_prefix = 0;
            }
        }
    }

    /// Holds `actions` (one per coalition) for up to `period` steps
    /// ([`Env::step_held_all`]), resets a finished env, writes the observations to `out`;
    /// the steps taken. The transitions are in the env's [`Env::transitions`], or in `ended`.
    /// An episode that has run its length under `cuts` since its start is cut there: its
    /// transitions read truncated.
    fn step_held(
        &mut self,
        actions: &[Action],
        period: u32,
        starts: Option<(&DemoStarts, StartDraw)>,
        cuts: EpisodeCuts,
        out: &mut [f32],
    ) -> u32 {
        let taken = self.env.step_held_all(actions, period);
        let t = self.env.transitions()[0];
        let cut = !(t.terminated || t.truncated)
            && cuts.reached(self.demo_seed.is_some(), self.demo_prefix, t.episode.step);
        if t.terminated || t.truncated || cut {
            self.final_obs = Some(self.env.observations().to_vec());
            let cut_transitions = cut.then(|| {
                let mut ts = self.env.transitions().to_vec();
                for t in &mut ts {
                    t.truncated = true;
                    t.episode.truncated = true;
                }
                ts
            });
            // The reset leaves the transitions of the step that ended the episode alone; a
            // demo start's replay keeps a copy in `ended`, as does a cut.
            self.ended = None;
            self.ended_from_demo = self.demo_seed.is_some();
            self.begin_episode(starts);
            self.ended = cut_transitions.or(self.ended.take());
        } else {
            self.ended = None;
            self.final_obs = None;
            for _ in 0..taken {
                self.actions.extend_from_slice(actions);
            }
        }
        out.copy_from_slice(self.env.observations());
        taken
    }
}

/// The demo starts as [`Slot::begin_episode`] takes them: `None` when unset or at share 0.
fn active(starts: &Option<(Arc<DemoStarts>, StartDraw)>) -> Option<(&DemoStarts, StartDraw)> {
    starts
        .as_ref()
        .filter(|(_, draw)| draw.share > 0.0)
        .map(|(s, draw)| (&**s, *draw))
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
                demo_seed: None,
                demo_prefix: 0,
                ended_from_demo: false,
                ended: None,
            })
            .collect();
        let obs_len = ObsLayout::for_scene(&scene).len();
        let coalitions = scene.coalition_count();
        VecEnv {
            envs,
            coalitions,
            obs_len,
            obs: vec![0.0; n * coalitions * obs_len],
            transitions: Vec::with_capacity(n * coalitions),
            repeated: Vec::with_capacity(n * coalitions),
            taken: Vec::with_capacity(n),
            starts: None,
            cuts: EpisodeCuts::default(),
        }
    }

    /// From now on, a `share` of new episodes starts from a state of `starts` (see
    /// [`DemoStarts::pick`]); `None` or a share of 0: every episode is a fresh layout.
    /// Episodes under way go on as they are. One coalition per instance only.
    pub fn set_demo_starts(&mut self, starts: Option<Arc<DemoStarts>>, share: f32) {
        assert!(
            starts.is_none() || self.coalitions == 1,
            "demo starts drive one coalition"
        );
        self.starts = starts.map(|s| (s, StartDraw::anywhere(share)));
    }

    /// How new episodes start from the demo states set by [`VecEnv::set_demo_starts`]: the
    /// share and the window before a pick-up (no effect without them).
    pub fn set_demo_draw(&mut self, draw: StartDraw) {
        if let Some((_, d)) = self.starts.as_mut() {
            *d = draw;
        }
    }

    /// From now on, an episode that started from a demo state is cut after `steps` env
    /// steps from its start (truncated: the learner bootstraps there), so the starts near
    /// the demo's events are drawn more often than its full episodes allow; `None`: they
    /// run to the scene's step limit.
    pub fn set_demo_episode_steps(&mut self, steps: Option<u32>) {
        self.cuts.demo = steps;
    }

    /// From now on, an episode from a fresh layout is cut after `steps` env steps (truncated),
    /// so fresh layouts start episodes more often for the same env steps; `None`: they run
    /// to the scene's step limit, as evaluation runs them.
    pub fn set_fresh_episode_steps(&mut self, steps: Option<u32>) {
        self.cuts.fresh = steps;
    }

    /// The number of instances (worlds).
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Coalitions per instance.
    pub fn coalitions(&self) -> usize {
        self.coalitions
    }

    /// The number of agents: instances × coalitions.
    pub fn agents(&self) -> usize {
        self.envs.len() * self.coalitions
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

    /// Resets every instance; returns the observations (`agents() × obs_len()`).
    pub fn reset(&mut self) -> &[f32] {
        let row = self.obs_len * self.coalitions;
        let starts = active(&self.starts);
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(row))
            .for_each(|(slot, out)| {
                slot.begin_episode(starts);
                out.copy_from_slice(slot.env.observations());
                slot.final_obs = None;
                slot.ended = None;
            });
        &self.obs
    }

    /// Every instance's place, for [`VecEnv::restore`].
    pub fn snapshot(&self) -> VecEnvSnapshot {
        let demo_seeds: Vec<Option<u64>> = self.envs.iter().map(|s| s.demo_seed).collect();
        let demo_prefixes: Vec<u32> = self.envs.iter().map(|s| s.demo_prefix).collect();
        VecEnvSnapshot {
            episodes_started: self.envs.iter().map(|s| s.episodes).collect(),
            actions: self.envs.iter().map(|s| s.actions.clone()).collect(),
            demo_prefixes: if demo_prefixes.iter().any(|&p| p > 0) {
                demo_prefixes
            } else {
                Vec::new()
            },
            demo_seeds: if demo_seeds.iter().any(Option::is_some) {
                demo_seeds
            } else {
                Vec::new()
            },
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
        let coalitions = vec_env.coalitions;
        let row = vec_env.obs_len * coalitions;
        let results: Vec<Result<(), String>> = vec_env
            .envs
            .par_iter_mut()
            .zip(vec_env.obs.par_chunks_mut(row))
            .enumerate()
            .map(|(i, (slot, out))| {
                let started = snapshot.episodes_started[i];
                if started == 0 {
                    return Err(format!("environment {i} never started an episode"));
                }
                slot.episodes = started - 1;
                let seed = slot.next_episode_seed();
                slot.demo_seed = snapshot.demo_seeds.get(i).copied().flatten();
                slot.demo_prefix = snapshot.demo_prefixes.get(i).copied().unwrap_or(0);
                slot.env.reset_in_place(slot.demo_seed.unwrap_or(seed));
                if !snapshot.actions[i].len().is_multiple_of(coalitions) {
                    return Err(format!(
                        "environment {i}'s replayed actions do not divide among its {coalitions} coalitions: the snapshot is from another scene"
                    ));
                }
                for step in snapshot.actions[i].chunks(coalitions) {
                    let t = slot.env.step_all_in_place(step)[0];
                    if t.terminated || t.truncated {
                        return Err(format!(
                            "environment {i}'s replayed episode ended early: the snapshot is from another scene or build"
                        ));
                    }
                }
                slot.actions = snapshot.actions[i].clone();
                out.copy_from_slice(slot.env.observations());
                Ok(())
            })
            .collect();
        results.into_iter().collect::<Result<Vec<()>, String>>()?;
        Ok(vec_env)
    }

    /// Steps agent `a` with `actions[a]`, in parallel. A finished instance is reset at
    /// once: its rows of [`VecEnv::observations`] are the new episode's first observations
    /// and [`VecEnv::final_observation`] holds the ones that ended the old episode.
    pub fn step(&mut self, actions: &[Action]) -> &[Transition] {
        self.step_repeated(actions, 1);
        self.transitions.clear();
        self.transitions
            .extend(self.repeated.iter().map(|(t, _)| *t));
        &self.transitions
    }

    /// Like [`VecEnv::step`], but each instance holds its actions for up to `period` steps
    /// (a decision period, as ML-Agents' DecisionRequester), stopping early when its
    /// episode ends. The answer, per agent, sums the rewards of the steps taken; its `info`
    /// is the last step's.
    pub fn step_repeated(&mut self, actions: &[Action], period: u32) -> &[(Transition, u32)] {
        assert_eq!(actions.len(), self.agents(), "one action per agent");
        let c = self.coalitions;
        let row = self.obs_len * c;
        let period = period.max(1);
        let starts = active(&self.starts);
        let cuts = self.cuts;
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(row))
            .zip(actions.par_chunks(c))
            .map(|((slot, out), actions)| slot.step_held(actions, period, starts, cuts, out))
            .collect_into_vec(&mut self.taken);
        self.repeated.clear();
        for (slot, &taken) in self.envs.iter().zip(&self.taken) {
            let transitions = slot.ended.as_deref().unwrap_or(slot.env.transitions());
            self.repeated
                .extend(transitions.iter().map(|t| (*t, taken)));
        }
        &self.repeated
    }

    /// The current observations, agent-major.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// The observation that ended agent `a`'s episode in the last step, if one ended.
    /// Whether the last episode that ended in agent `a`'s instance had started from a demo
    /// state ([`VecEnv::set_demo_starts`]).
    pub fn ended_from_demo(&self, a: usize) -> bool {
        self.envs[a / self.coalitions].ended_from_demo
    }

    pub fn final_observation(&self, a: usize) -> Option<&[f32]> {
        let (e, c) = (a / self.coalitions, a % self.coalitions);
        let len = self.obs_len;
        self.envs[e]
            .final_obs
            .as_deref()
            .map(|obs| &obs[c * len..(c + 1) * len])
    }

    pub fn env(&self, i: usize) -> &Env {
        &self.envs[i].env
    }

    pub fn env_mut(&mut self, i: usize) -> &mut Env {
        &mut self.envs[i].env
    }
}
