//! The environment's share of `agvuav train`'s options, for the Python envs: episodes that
//! start from states of a demo (`demo_starts`, src/sim/starts.rs) and the potential-based
//! path shaping (`shaping`, src/shaping.rs), so a user's own trainer (SB3, RLlib) gets
//! what the CLI's does, on the same episodes.

use agvuav::scene::Scene;
use agvuav::shaping::{PathShaping, ShapingConfig};
use agvuav::sim::env::Env;
use agvuav::sim::obs::ObsLayout;
use agvuav::sim::starts::{DemoStarts, StartDraw};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;

/// The demo states new episodes may start from, and the share that does.
pub struct DemoStartOption {
    starts: Arc<DemoStarts>,
    share: f32,
}

/// A share of episodes is in [0, 1].
pub fn checked_share(share: f32) -> PyResult<f32> {
    if (0.0..=1.0).contains(&share) {
        Ok(share)
    } else {
        Err(PyValueError::new_err(format!(
            "demo_share is a share of episodes, in [0, 1], not {share}"
        )))
    }
}

impl DemoStartOption {
    /// The episodes of the demo files at `paths` (recorded every step, one coalition, with
    /// the env's observation layout), a `share` of new episodes starting in them.
    pub fn load(paths: &[String], share: f32, layout: &ObsLayout) -> PyResult<DemoStartOption> {
        let share = checked_share(share)?;
        if paths.is_empty() {
            return Err(PyValueError::new_err(
                "demo_starts needs at least one demo file",
            ));
        }
        let paths: Vec<PathBuf> = paths.iter().map(PathBuf::from).collect();
        let starts = agvuav::train::load_demo_starts(&paths, layout, None, false)
            .map_err(PyValueError::new_err)?;
        Ok(DemoStartOption {
            starts: Arc::new(starts),
            share,
        })
    }

    /// Sets the share of `starts`, an env's demo starts (`what` names the env in the error
    /// when it has none).
    pub fn set_share_of(
        starts: Option<&mut DemoStartOption>,
        share: f32,
        what: &str,
    ) -> PyResult<()> {
        let starts = starts.ok_or_else(|| {
            PyRuntimeError::new_err(format!(
                "this {what} has no demo starts: make it with demo_starts=[...]"
            ))
        })?;
        starts.share = checked_share(share)?;
        Ok(())
    }

    pub fn share(&self) -> f32 {
        self.share
    }
}

/// Resets `env` into the episode drawn from `seed`: its own fresh layout, or, for the
/// share of episodes `starts` picks (by `seed`, as the trainer's vector env does), a demo
/// state reached by resetting with the demo episode's seed and replaying its actions.
/// Returns that demo episode's seed when the episode starts from the demo.
pub fn reset_env(starts: Option<&DemoStartOption>, env: &mut Env, seed: u64) -> Option<u64> {
    let picked = starts.and_then(|s| s.starts.pick(seed, StartDraw::anywhere(s.share)));
    match picked {
        Some(start) => {
            start.replay(env);
            Some(start.seed)
        }
        None => {
            env.reset_in_place(seed);
            None
        }
    }
}

/// The path shaping at `per_m` per metre with discount `gamma` for `agents` envs; `None`
/// at 0 (off).
pub fn path_shaping(
    scene: &Scene,
    layout: &ObsLayout,
    per_m: f32,
    gamma: f32,
    agents: usize,
) -> PyResult<Option<PathShaping>> {
    if per_m == 0.0 {
        return Ok(None);
    }
    if !per_m.is_finite() || per_m < 0.0 {
        return Err(PyValueError::new_err(format!(
            "shaping is a reward per metre, ≥ 0, not {per_m}"
        )));
    }
    if !(0.0..=1.0).contains(&gamma) {
        return Err(PyValueError::new_err(format!(
            "gamma is a discount in [0, 1], not {gamma}"
        )));
    }
    PathShaping::new(scene, layout, ShapingConfig { per_m }, gamma, agents)
        .map(Some)
        .map_err(PyValueError::new_err)
}
