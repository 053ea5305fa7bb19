//! The study as separate tasks, for a driver that runs them on other machines
//! (`agvuav experiment --ray`, which hands the study to `python -m agvuav.experiment`).
//! `--plan-json` lists the tasks and writes nothing; `--run TASK` does one of them: a
//! training run (train, then evaluate), the reference rows (`references`) or the Pendulum
//! curves (`gym`). A task writes what the local study writes, where it writes it, so a
//! local `experiment` afterwards finds every run finished, skips it, and writes the
//! same report. A run task takes its run folder's lock (as `train` does), not the
//! study's, so tasks of one study run at once.

use super::{RunSpec, StudyOptions};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64};

/// The task that writes the reference rows (random actions and the planner).
pub const REFERENCES: &str = "references";
/// The task that writes the Pendulum curves (PPO-CMA vs PPO).
pub const GYM: &str = "gym";

/// What `--plan-json` prints.
#[derive(Debug, Serialize)]
pub struct TaskPlan {
    /// The study folder, absolute.
    pub out: PathBuf,
    pub tasks: Vec<TaskEntry>,
}

/// One task of the study.
#[derive(Debug, Serialize)]
pub struct TaskEntry {
    /// What `--run` takes.
    pub name: String,
    /// `run`, `references` or `gym`.
    pub kind: &'static str,
    /// CPUs the run's config asks a cluster for (`cpus`); `None`: the driver's default.
    pub cpus: Option<usize>,
    /// Env steps the run trains for (0 for the other tasks).
    pub total_steps: u64,
    /// Whether its results are on disk already.
    pub finished: bool,
}

/// The study's tasks: every run of [`super::plan`], then the reference rows and the gym
/// curves.
pub fn task_plan(options: &StudyOptions) -> Result<TaskPlan, String> {
    let (runs, configs) = runs_and_configs(options)?;
    let run_dir = |name: &str| options.out.join("runs").join(name);
    let mut tasks: Vec<TaskEntry> = runs
        .iter()
        .zip(&configs)
        .map(|(spec, config)| TaskEntry {
            name: spec.name.clone(),
            kind: "run",
            cpus: config.cpus,
            total_steps: config.total_steps,
            finished: super::is_finished(&run_dir(&spec.name)),
        })
        .collect();
    tasks.push(TaskEntry {
        name: REFERENCES.into(),
        kind: REFERENCES,
        cpus: None,
        total_steps: 0,
        finished: ["random", "planner"].iter().all(|n| {
            options
                .out
                .join("reference")
                .join(format!("{n}.json"))
                .exists()
        }),
    });
    tasks.push(TaskEntry {
        name: GYM.into(),
        kind: GYM,
        cpus: None,
        total_steps: 0,
        finished: gym_finished(options),
    });
    let out =
        std::path::absolute(&options.out).map_err(|e| format!("{}: {e}", options.out.display()))?;
    Ok(TaskPlan { out, tasks })
}

/// Does the task `name` of the study (see [`task_plan`]); a finished run is left as it is.
pub fn run_task(options: &StudyOptions, name: &str, stop: &AtomicBool) -> Result<(), String> {
    let (runs, configs) = runs_and_configs(options)?;
    let run = runs.iter().position(|r| r.name == name);
    if run.is_none() && name != REFERENCES && name != GYM {
        let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
        return Err(format!(
            "--run {name}: the study has no such task (its runs: {}; and {REFERENCES}, {GYM})",
            names.join(", ")
        ));
    }
    std::fs::create_dir_all(options.out.join("runs"))
        .map_err(|e| format!("cannot create {}: {e}", options.out.display()))?;
    match run {
        None if name == REFERENCES => {
            let period = configs.first().map_or(5, |c| c.decision_period);
            super::references(options, period)
        }
        None => super::gym_runs(options, stop),
        Some(i) => {
            if super::is_finished(&options.out.join("runs").join(name)) {
                eprintln!("study: {name} already finished, skipped");
                return Ok(());
            }
            let counter = Arc::new(AtomicU64::new(0));
            match super::train_and_evaluate(options, &runs[i], &configs[i], counter, stop)? {
                true => Ok(()),
                false => Err(format!(
                    "{name} was interrupted; its checkpoint stays, run the task again to go on"
                )),
            }
        }
    }
}

fn runs_and_configs(
    options: &StudyOptions,
) -> Result<(Vec<RunSpec>, Vec<crate::learn::config::TrainConfig>), String> {
    let demo_len = super::demo_length(options)?;
    let runs = super::plan(options, demo_len)?;
    let configs = runs
        .iter()
        .map(|r| super::run_config(options, r))
        .collect::<Result<_, _>>()?;
    Ok((runs, configs))
}

/// Whether every Pendulum curve the study asks for is on disk.
fn gym_finished(options: &StudyOptions) -> bool {
    options.gym_iterations == 0
        || ["ppo-cma", "ppo"].iter().all(|algo| {
            (0..options.seeds).all(|seed| {
                options
                    .out
                    .join("gym")
                    .join(format!("{algo}-s{seed}.json"))
                    .exists()
            })
        })
}
