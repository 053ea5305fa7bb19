//! `load_demo(path)`: a demo file as NumPy arrays and its header, for the Python side
//! (and from there Minari, `imitation`, d3rlpy). The file is checked as `agvuav train`
//! checks it; a damaged one raises `ValueError` naming the file and line.

use agvuav::demo::Demo;
use numpy::PyArray1;
use numpy::prelude::*;
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::Path;

#[pyfunction]
pub fn load_demo<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyDict>> {
    let file = Path::new(path);
    if !file.is_file() {
        return Err(PyFileNotFoundError::new_err(format!(
            "no demo file {path:?}"
        )));
    }
    let demo = py
        .detach(|| Demo::load(file))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let steps = &demo.steps;
    let obs_len = demo.header.layout.entries.len();
    let mut obs = Vec::with_capacity(steps.len() * obs_len);
    // The scene's entries: 3, or 5 when its UAV flies free.
    let width = demo
        .header
        .action_names
        .len()
        .clamp(1, agvuav::sim::ACTION_MAX);
    let (mut actions, mut labels) = (Vec::new(), Vec::new());
    for s in steps {
        obs.extend_from_slice(&s.obs);
        actions.extend_from_slice(&s.action[..width]);
        labels.extend_from_slice(&s.imitated_action()[..width]);
    }
    let starts: Vec<bool> = steps
        .iter()
        .enumerate()
        .map(|(i, s)| i == 0 || steps[i - 1].episode != s.episode)
        .collect();
    let d = PyDict::new(py);
    let rows = |v: Vec<f32>, width: usize| {
        PyArray1::from_vec(py, v)
            .reshape([steps.len(), width])
            .map(|a| a.into_any())
    };
    d.set_item("obs", rows(obs, obs_len)?)?;
    d.set_item("actions", rows(actions, width)?)?;
    d.set_item("labels", rows(labels, width)?)?;
    let column =
        |f: &dyn Fn(&agvuav::demo::DemoStep) -> f32| PyArray1::from_iter(py, steps.iter().map(f));
    d.set_item("rewards", column(&|s| s.reward))?;
    let flags =
        |f: &dyn Fn(&agvuav::demo::DemoStep) -> bool| PyArray1::from_iter(py, steps.iter().map(f));
    d.set_item("terminated", flags(&|s| s.terminated))?;
    d.set_item("truncated", flags(&|s| s.truncated))?;
    d.set_item("dones", flags(&|s| s.terminated || s.truncated))?;
    d.set_item("episode_starts", PyArray1::from_vec(py, starts))?;
    d.set_item(
        "episode",
        PyArray1::from_iter(py, steps.iter().map(|s| s.episode)),
    )?;
    d.set_item(
        "step",
        PyArray1::from_iter(py, steps.iter().map(|s| s.step)),
    )?;
    let h = &demo.header;
    let seeds = PyDict::new(py);
    for (index, seed) in &demo.episodes {
        seeds.set_item(index, seed)?;
    }
    d.set_item("episode_seeds", seeds)?;
    let names: Vec<&str> = h.layout.entries.iter().map(|e| e.name.as_str()).collect();
    d.set_item("obs_names", names)?;
    d.set_item("action_names", h.action_names.clone())?;
    d.set_item("scene", h.scene.clone())?;
    d.set_item("scene_hash", format!("{:016x}", h.scene_hash))?;
    d.set_item("layout_version", h.layout.version)?;
    d.set_item("source", h.source.clone())?;
    d.set_item("seed", h.seed)?;
    d.set_item("date", h.date.clone())?;
    d.set_item("decision_period", h.decision_period)?;
    d.set_item("decisions_only", h.decisions_only)?;
    d.set_item("file_truncated", demo.truncated)?;
    Ok(d)
}
