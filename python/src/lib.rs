//! Python bindings of agvuav (the extension module `agvuav._agvuav`): one env, a vector
//! of envs stepped in parallel with the GIL released, every coalition of a scene as agents, demo files as NumPy arrays, and the
//! seed and action streams the CLI uses. The gymnasium classes around them are Python
//! (`agvuav/env.py`); everything that steps the simulation is here.

mod demo;
mod env;
mod options;
mod scene;
mod team;
mod vector;

use agvuav::rollout::{Policy, PolicyActions};
use numpy::PyArray2;
use pyo3::prelude::*;

/// The seed of item `index` of stream `seed`, as the CLI derives episode and env seeds.
#[pyfunction]
fn derive_seed(seed: u64, index: u64) -> u64 {
    agvuav::rng::derive_seed(seed, index)
}

/// The first `n` actions of `agvuav rollout --policy random --seed SEED` on a scene whose
/// action has `len` entries (3 tethered, 5 free), shape `(n, len)`.
#[pyfunction]
#[pyo3(signature = (seed, n, len = 3))]
fn random_actions(py: Python<'_>, seed: u64, n: usize, len: usize) -> Bound<'_, PyArray2<f32>> {
    let len = len.clamp(1, agvuav::sim::ACTION_MAX);
    let mut actions = PolicyActions::with_len(Policy::Random, seed, len);
    let rows: Vec<Vec<f32>> = (0..n).map(|_| actions.action()[..len].to_vec()).collect();
    PyArray2::from_vec2(py, &rows).expect("rows of equal length")
}

/// `agvuav bench env`'s vectorized figure (random actions, `envs` envs holding each action
/// `period` steps) measured for `seconds` in this process, for python/bench.
#[pyfunction]
fn bench_rust_vectorized(
    py: Python<'_>,
    scene: &str,
    envs: usize,
    period: u32,
    seconds: f64,
) -> PyResult<f64> {
    let scene = scene::resolve(scene)?;
    let budget = std::time::Duration::from_secs_f64(seconds.max(0.01));
    Ok(py.detach(|| agvuav::bench::vectorized_rate(&scene, envs.max(1), period.max(1), budget)))
}

#[pymodule]
fn _agvuav(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::RawEnv>()?;
    m.add_class::<vector::RawVectorEnv>()?;
    m.add_class::<team::RawTeamEnv>()?;
    m.add_function(wrap_pyfunction!(derive_seed, m)?)?;
    m.add_function(wrap_pyfunction!(random_actions, m)?)?;
    m.add_function(wrap_pyfunction!(bench_rust_vectorized, m)?)?;
    m.add_function(wrap_pyfunction!(demo::load_demo, m)?)?;
    m.add_function(wrap_pyfunction!(scene::bundled_scenes, m)?)?;
    m.add("INFO_KEYS", env::INFO_KEYS.to_vec())?;
    m.add("ACTION_NAMES", agvuav::sim::ACTION_NAMES[..3].to_vec())?;
    Ok(())
}
