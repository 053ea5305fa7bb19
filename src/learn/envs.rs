//! What a trainer steps and learns from: the [`Envs`] trait over N environment
//! instances, what one step of one instance reports ([`EnvOutcome`], [`EpisodeEnd`]), and
//! the demonstrations ([`ExpertData`]).

use serde::Serialize;

/// An episode that ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeEnd {
    /// Which env instance ran it.
    pub env: usize,
    /// The run's env step count when it ended, and its index among the run's episodes
    /// (both filled in by the trainer).
    pub at_step: u64,
    pub index: u64,
    /// The environment's return (without any imitation reward).
    pub env_return: f64,
    pub steps: u32,
    pub collisions: u32,
    /// Share of targets collected (gym tasks: 1 when terminated).
    pub completion: f32,
    /// The AGV's and UAV's path, for the envs that record it (env 0 of the warehouse).
    pub path: Option<Vec<[[f32; 3]; 2]>>,
    /// The episode started from a demo state (`demo_starts`): its steps, return and
    /// completion include the demo's replayed prefix.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub from_demo: bool,
}

/// One env's step, as the trainer needs it.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvOutcome {
    /// Env steps this decision took (the decision period, or fewer at an episode's end).
    pub steps: u32,
    pub reward: f32,
    pub terminated: bool,
    pub truncated: bool,
    /// The observation that ended the episode (the env has been reset since).
    pub final_obs: Option<Vec<f32>>,
    pub ended: Option<EpisodeEnd>,
}

/// N env instances with automatic reset: the warehouse's [`crate::sim::vec_env::VecEnv`]
/// or the gym ports.
pub trait Envs {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// Current observations, env-major.
    fn observations(&self) -> &[f32];
    /// Steps env `i` with `actions[i·k..(i+1)·k]` (already within the action bounds).
    fn step(&mut self, actions: &[f32]) -> Vec<EnvOutcome>;
}

/// Demonstration pairs (raw observations, actions), row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExpertData {
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    /// The first `demonstrated` rows are states the expert drove into (what the
    /// discriminator learns as "expert"); the rest are DAgger rows: states a policy drove
    /// into, labelled by the expert, for behaviour cloning only.
    pub demonstrated: usize,
}

impl ExpertData {
    /// Pairs the expert drove itself (all rows demonstrated).
    pub fn demonstrated(obs: Vec<f32>, actions: Vec<f32>, act_dim: usize) -> ExpertData {
        let demonstrated = actions.len() / act_dim.max(1);
        ExpertData {
            obs,
            actions,
            demonstrated,
        }
    }
}
