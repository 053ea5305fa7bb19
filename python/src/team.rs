//! `RawTeamEnv`: one simulation instance with every coalition of its scene an agent, the
//! core of `agvuav.parallel_env` (PettingZoo's `ParallelEnv`). All coalitions act at once
//! and the episode ends for all of them together, as in `agvuav train`.

use crate::env::{checked_action, checked_period, info_values};
use crate::scene::{layout_lists, resolve};
use agvuav::scene::Scene;
use agvuav::sim::Action;
use agvuav::sim::env::Env;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::sync::Arc;

/// `step`'s answer: observations `(agents, obs)`, rewards, terminated, truncated, and
/// `INFO_KEYS`' values `(agents, keys)` ([`crate::env::INFO_KEYS`]).
type TeamAnswer<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    bool,
    bool,
    Bound<'py, PyArray2<f64>>,
);

/// Every coalition of a scene as one agent: `reset(seed)`, `step(actions)` with a row per
/// coalition, each held for `decision_period` steps.
#[pyclass(module = "agvuav._agvuav")]
pub struct RawTeamEnv {
    env: Env,
    scene: Arc<Scene>,
    period: u32,
    running: bool,
}

impl RawTeamEnv {
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let rows: Vec<Vec<f32>> = (0..self.scene.coalition_count())
            .map(|i| self.env.observation_of(i).to_vec())
            .collect();
        PyArray2::from_vec2(py, &rows).expect("rows of equal length")
    }
}

#[pymethods]
impl RawTeamEnv {
    #[new]
    #[pyo3(signature = (scene, decision_period = 1))]
    fn new(py: Python<'_>, scene: &str, decision_period: u32) -> PyResult<Self> {
        let period = checked_period(decision_period)?;
        let scene = resolve(scene)?;
        let env = py.detach(|| Env::new(scene.clone()));
        Ok(RawTeamEnv {
            env,
            scene,
            period,
            running: false,
        })
    }

    /// Observation names, lows and highs (every agent's, in layout order).
    fn layout(&self) -> (Vec<String>, Vec<f32>, Vec<f32>) {
        layout_lists(self.env.layout())
    }

    /// The action's entries (every agent's), in order.
    #[getter]
    fn action_names(&self) -> Vec<String> {
        crate::scene::action_name_list(&self.scene)
    }

    /// Coalitions in the scene: the agents.
    #[getter]
    fn num_agents(&self) -> usize {
        self.scene.coalition_count()
    }

    #[getter]
    fn scene_name(&self) -> String {
        self.scene.name.clone()
    }

    #[getter]
    fn max_episode_steps(&self) -> u32 {
        self.scene.episode.max_steps
    }

    #[getter]
    fn decision_period(&self) -> u32 {
        self.period
    }

    /// Starts an episode drawn from `seed` (the episode seed itself); every agent's
    /// observation, a row each.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> Bound<'py, PyArray2<f32>> {
        let env = &mut self.env;
        py.detach(|| env.reset_in_place(seed));
        self.running = true;
        self.observations(py)
    }

    /// `(observations, rewards, terminated, truncated, info values)`, a row per agent;
    /// the episode ends for every agent at once.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<TeamAnswer<'py>> {
        let (n, names) = (self.scene.coalition_count(), self.scene.action_names());
        if actions.shape() != [n, names.len()] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape [{n}, {}] (a row per coalition: {}), got {:?}",
                names.len(),
                names.join(", "),
                actions.shape()
            )));
        }
        let rows = actions
            .as_slice()
            .map_err(|_| PyValueError::new_err("actions must be a C-contiguous array"))?;
        let team: Vec<Action> = rows
            .chunks_exact(names.len())
            .enumerate()
            .map(|(i, row)| checked_action(row, names, &format!("coalition {i}'s action")))
            .collect::<PyResult<_>>()?;
        if !self.running {
            return Err(PyRuntimeError::new_err(
                "no episode under way: call reset() first (and again after an episode ends)",
            ));
        }
        let (env, period) = (&mut self.env, self.period);
        let taken = py.detach(|| env.step_held_all(&team, period));
        let transitions = self.env.transitions();
        let (terminated, truncated) = (transitions[0].terminated, transitions[0].truncated);
        self.running = !(terminated || truncated);
        let rewards: Vec<f32> = transitions.iter().map(|t| t.reward).collect();
        let infos: Vec<Vec<f64>> = transitions
            .iter()
            .map(|t| info_values(t, taken).to_vec())
            .collect();
        Ok((
            self.observations(py),
            PyArray1::from_vec(py, rewards),
            terminated,
            truncated,
            PyArray2::from_vec2(py, &infos).expect("rows of INFO_KEYS"),
        ))
    }

    /// Every coalition's state in the order `agvuav rollout` hashes it, coalition after
    /// coalition.
    fn state_values(&self) -> Vec<f32> {
        (0..self.scene.coalition_count())
            .flat_map(|i| self.env.state_of(i).values())
            .collect()
    }
}
