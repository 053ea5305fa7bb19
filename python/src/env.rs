//! `RawEnv`: one simulation instance with a decision period, the core of `agvuav.Env`.
//! Actions are checked here (shape, finite values) so a bad call raises instead of
//! silently acting as zeros, which is what the simulation itself does with NaN. Optionally
//! with the trainer's demo starts and path shaping (`crate::options`).

use crate::options::{DemoStartOption, path_shaping, reset_env};
use crate::scene::{layout_lists, resolve};
use agvuav::scene::Scene;
use agvuav::shaping::PathShaping;
use agvuav::sim::env::{Env, Transition};
use agvuav::sim::{Action, action_from};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::sync::Arc;

/// The numbers every step reports besides the reward, in this order (`INFO_KEYS`):
/// the env steps taken, the reward terms, this step's events, the episode's totals.
pub const INFO_KEYS: [&str; 13] = [
    "steps",
    "agv_step",
    "uav_airborne",
    "collision",
    "target",
    "all_targets",
    "new_collisions",
    "new_targets",
    "airborne",
    "episode_step",
    "episode_return",
    "targets_collected",
    "collisions",
];

/// [`INFO_KEYS`]' values of a step that took `taken` env steps.
pub fn info_values(t: &Transition, taken: u32) -> [f64; INFO_KEYS.len()] {
    let i = &t.info;
    let e = &t.episode;
    [
        f64::from(taken),
        f64::from(i.agv_step),
        f64::from(i.uav_airborne),
        f64::from(i.collision),
        f64::from(i.target),
        f64::from(i.all_targets),
        f64::from(i.new_collisions),
        f64::from(i.new_targets),
        f64::from(u8::from(i.airborne)),
        f64::from(e.step),
        e.episode_return,
        f64::from(e.targets_collected),
        f64::from(e.collisions),
    ]
}

/// `action` as the scene's `names.len()` finite numbers (three for a tethered scene, five
/// for a free-flying UAV), or the error to raise.
pub fn checked_action(action: &[f32], names: &[&str], what: &str) -> PyResult<Action> {
    if action.len() != names.len() {
        return Err(PyValueError::new_err(format!(
            "{what} must hold {} numbers ({}), got {}",
            names.len(),
            names.join(", "),
            action.len()
        )));
    }
    if let Some(bad) = action.iter().find(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what} holds {bad}: actions must be finite (they are clipped to [-1, 1])"
        )));
    }
    Ok(action_from(action))
}

pub fn checked_period(decision_period: u32) -> PyResult<u32> {
    if decision_period == 0 {
        return Err(PyValueError::new_err("decision_period must be at least 1"));
    }
    Ok(decision_period)
}

/// `step`'s answer: observation, reward, terminated, truncated, `INFO_KEYS`' values.
type StepAnswer<'py> = (Bound<'py, PyArray1<f32>>, f32, bool, bool, Vec<f64>, f32);

type FloorPlan = (
    (f32, f32),
    Vec<(f32, f32, f32, f32, f32)>,
    [f32; 3],
    [f32; 3],
    f32,
    Vec<[f32; 3]>,
);

/// One env: `reset(seed)`, `step(action)` holding the action for `decision_period` steps.
#[pyclass(module = "agvuav._agvuav")]
pub struct RawEnv {
    env: Env,
    scene: Arc<Scene>,
    period: u32,
    /// Whether an episode is under way (stepping before `reset` or after an end raises).
    running: bool,
    starts: Option<DemoStartOption>,
    shaping: Option<PathShaping>,
}

#[pymethods]
impl RawEnv {
    /// `demo_starts`: demo files a `demo_share` of episodes starts in; `shaping`: the path
    /// shaping's reward per metre (0: off) with discount `gamma` per decision.
    #[new]
    #[pyo3(signature = (scene, decision_period = 1, demo_starts = None, demo_share = 0.5, shaping = 0.0, gamma = 0.99))]
    fn new(
        py: Python<'_>,
        scene: &str,
        decision_period: u32,
        demo_starts: Option<Vec<String>>,
        demo_share: f32,
        shaping: f32,
        gamma: f32,
    ) -> PyResult<Self> {
        let period = checked_period(decision_period)?;
        let scene = resolve(scene)?;
        crate::scene::single_coalition(&scene)?;
        let env = py.detach(|| Env::new(scene.clone()));
        let starts = demo_starts
            .map(|paths| DemoStartOption::load(&paths, demo_share, env.layout()))
            .transpose()?;
        let shaping = path_shaping(&scene, env.layout(), shaping, gamma, 1)?;
        Ok(RawEnv {
            env,
            scene,
            period,
            running: false,
            starts,
            shaping,
        })
    }

    /// The share of new episodes that starts from the demo states (`None` without them).
    #[getter]
    fn demo_share(&self) -> Option<f32> {
        self.starts.as_ref().map(DemoStartOption::share)
    }

    /// From the next reset on, a `share` of episodes starts from the demo states (to fade
    /// it as the trainer's `fade_steps` does).
    fn set_demo_share(&mut self, share: f32) -> PyResult<()> {
        DemoStartOption::set_share_of(self.starts.as_mut(), share, "env")
    }

    /// Observation names, lows and highs, in layout order.
    fn layout(&self) -> (Vec<String>, Vec<f32>, Vec<f32>) {
        layout_lists(self.env.layout())
    }

    /// The action's entries, in order: three for a tethered scene, five when the UAV flies
    /// free.
    #[getter]
    fn action_names(&self) -> Vec<String> {
        crate::scene::action_name_list(&self.scene)
    }

    #[getter]
    fn layout_version(&self) -> u32 {
        self.env.layout().version
    }

    /// The scene's content hash as demo headers write it (16 hex digits).
    #[getter]
    fn scene_hash(&self) -> String {
        format!("{:016x}", self.scene.content_hash())
    }

    #[getter]
    fn scene_name(&self) -> String {
        self.scene.name.clone()
    }

    /// Env steps before an episode is truncated.
    #[getter]
    fn max_episode_steps(&self) -> u32 {
        self.scene.episode.max_steps
    }

    #[getter]
    fn decision_period(&self) -> u32 {
        self.period
    }

    /// Starts an episode drawn from `seed` (the episode seed itself, not a stream):
    /// `(obs, demo episode seed)`, the latter when it starts from a demo state.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> (Bound<'py, PyArray1<f32>>, Option<u64>) {
        let (env, starts) = (&mut self.env, self.starts.as_ref());
        let demo = py.detach(|| reset_env(starts, env, seed));
        self.running = true;
        (PyArray1::from_slice(py, self.env.observation()), demo)
    }

    /// `(obs, reward, terminated, truncated, info values)`; see `INFO_KEYS`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepAnswer<'py>> {
        let names = self.scene.action_names();
        let action = checked_action(action.as_slice()?, names, "the action")?;
        if !self.running {
            return Err(PyRuntimeError::new_err(
                "no episode under way: call reset() first (and again after an episode ends)",
            ));
        }
        let before = self
            .shaping
            .is_some()
            .then(|| self.env.observation().to_vec());
        let (env, period) = (&mut self.env, self.period);
        let (t, taken) = py.detach(|| env.step_held(action, period));
        self.running = !(t.terminated || t.truncated);
        // F = γΦ(s′) − Φ(s), Φ = 0 once every target is collected (a terminated episode).
        let after = (!t.terminated).then(|| self.env.observation());
        let shaped = match (self.shaping.as_mut(), before) {
            (Some(shaping), Some(before)) => shaping.reward(0, &before, after),
            _ => 0.0,
        };
        Ok((
            PyArray1::from_slice(py, self.env.observation()),
            t.reward + shaped,
            t.terminated,
            t.truncated,
            info_values(&t, taken).to_vec(),
            shaped,
        ))
    }

    /// The coalition's state in the order `agvuav rollout` hashes it
    /// ([`agvuav::sim::env::CoalitionState::values`]).
    fn state_values(&self) -> Vec<f32> {
        self.env.state().values().to_vec()
    }

    /// What a top-down picture needs that does not change within an episode: the room's
    /// size `(x, z)`, the racks `(center_x, center_z, size_x, size_z, height)`, the AGV's
    /// half extents, the UAV's half extents and lift range, the targets' colours.
    fn floor_plan(&self) -> FloorPlan {
        let s = &self.scene;
        (
            (s.room.size_x_m, s.room.size_z_m),
            s.racks
                .iter()
                .map(|r| {
                    (
                        r.center_m.0,
                        r.center_m.1,
                        r.size_m[0],
                        r.size_m[2],
                        r.size_m[1],
                    )
                })
                .collect(),
            s.agv.half_extents_m,
            s.uav.half_extents_m,
            s.uav.max_lift_m,
            s.targets.iter().map(|t| t.color_rgb).collect(),
        )
    }

    /// Every target: `(x, y, z, radius, collected)`, in scene order.
    fn targets(&mut self) -> Vec<(f32, f32, f32, f32, bool)> {
        self.env
            .targets()
            .iter()
            .map(|t| (t.center.x, t.center.y, t.center.z, t.radius_m, t.collected))
            .collect()
    }
}
