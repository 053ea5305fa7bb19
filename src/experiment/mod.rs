//! `agvuav experiment`: the paper's comparison as one resumable study. Every (model,
//! seed) run trains with the shipped config of the scene (`configs/<scene>/<model>.ron`)
//! into `<out>/runs/<run>/`, is evaluated on unseen seeds, and the report (`report.md`)
//! and the paper's figures (PNG) are drawn from what the runs wrote. A run with an
//! `eval.json` is finished and skipped; one with a checkpoint resumes from it; so a study
//! longer than one sitting finishes across several invocations.
//!
//! Layout of `<out>`: `runs/<model>-s<seed>/` (and `runs/ppo-cma-gail-demo<N>-s<seed>/`
//! for the demo sizes) with `checkpoint/`, `progress.jsonl`, `train-<k>.rrd` (one per
//! invocation, all of one Rerun recording), `run.json` and `eval.json`;
//! `reference/{random,planner}.json`; `gym/<algo>-s<seed>.json`; the figures and
//! `report.md`.

pub mod figures;
pub mod report;
pub mod study_figures;
pub mod tasks;

use crate::learn::config::{Model, TrainConfig};
use crate::loaded_policy::LoadedPolicy;
use crate::scene::Scene;
use crate::train::{Driver, EvalReport, TrainOptions};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What `agvuav experiment` was asked to do.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    pub scene_path: PathBuf,
    pub scene: Arc<Scene>,
    pub models: Vec<Model>,
    /// Training seeds 0..seeds.
    pub seeds: u64,
    /// Env steps per run (default: each config's total_steps).
    pub steps: Option<u64>,
    pub out: PathBuf,
    /// Runs trained side by side.
    pub jobs: usize,
    /// Demo sizes (env steps) for the proposed model's Fig. 7 runs; sizes at or above the
    /// demo's length are the main runs themselves.
    pub demo_sizes: Vec<usize>,
    /// Where `<model>.ron` configs are read from (default `configs/<scene name>`).
    pub configs: PathBuf,
    /// Demo files for the models that need them (default: the scene's planner demo).
    pub demos: Vec<PathBuf>,
    pub eval_episodes: usize,
    pub eval_seed: u64,
    /// PPO-CMA vs PPO on Pendulum (Figs. 2–3) for this many iterations per seed; 0: none.
    pub gym_iterations: usize,
    /// The command line, for the report.
    pub command_line: String,
}

/// One training run of the study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub name: String,
    pub model: Model,
    pub seed: u64,
    /// The demo size of a Fig. 7 run (`None`: the whole demo).
    pub demo_steps: Option<usize>,
    pub config: PathBuf,
}

/// What `run.json` keeps of a run: its spec, the command that trains it alone, and its
/// wall time over every invocation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    pub spec: RunSpec,
    pub command: String,
    pub env_steps: u64,
    pub train_seconds: f64,
    pub eval_seconds: f64,
    pub segments: u32,
    /// The policy `eval.json` measures: `best/` where the config keeps one, else the last.
    #[serde(default)]
    pub evaluated: Option<PathBuf>,
}

/// The runs of a study, in the order they are trained.
pub fn plan(options: &StudyOptions, demo_len: usize) -> Result<Vec<RunSpec>, String> {
    let mut runs = Vec::new();
    for &model in &options.models {
        let config = config_path(options, model)?;
        for seed in 0..options.seeds {
            runs.push(RunSpec {
                name: format!("{}-s{seed}", model.name()),
                model,
                seed,
                demo_steps: None,
                config: config.clone(),
            });
        }
    }
    if options.models.contains(&Model::PpoCmaGail) {
        let config = config_path(options, Model::PpoCmaGail)?;
        for &size in options.demo_sizes.iter().filter(|s| **s < demo_len) {
            for seed in 0..options.seeds {
                runs.push(RunSpec {
                    name: format!("ppo-cma-gail-demo{size}-s{seed}"),
                    model: Model::PpoCmaGail,
                    seed,
                    demo_steps: Some(size),
                    config: config.clone(),
                });
            }
        }
    }
    Ok(runs)
}

fn config_path(options: &StudyOptions, model: Model) -> Result<PathBuf, String> {
    let path = options.configs.join(format!("{}.ron", model.name()));
    if path.exists() {
        Ok(path)
    } else {
        Err(format!(
            "{}: no config for {} on this scene; put one there (start from `agvuav config --algo {}`) \
             or name another folder with --configs",
            path.display(),
            model.name(),
            model.name()
        ))
    }
}

/// The run's config with the study's `--steps`.
fn run_config(options: &StudyOptions, spec: &RunSpec) -> Result<TrainConfig, String> {
    let mut config = TrainConfig::load(&spec.config).map_err(|e| e.to_string())?;
    if config.model != spec.model {
        return Err(format!(
            "{}: the config is for {}, not {}",
            spec.config.display(),
            config.model.name(),
            spec.model.name()
        ));
    }
    if let Some(steps) = options.steps {
        config.total_steps = steps;
    }
    Ok(config)
}

/// Runs (or resumes) the study and writes its report; returns the report's path.
pub fn run_study(options: &StudyOptions, stop: &AtomicBool) -> Result<PathBuf, String> {
    // One writer per study: a second `experiment` on the same folder is refused.
    let _writer = crate::guard::FolderLock::acquire(&options.out, "agvuav experiment")?;
    std::fs::create_dir_all(options.out.join("runs"))
        .map_err(|e| format!("cannot create {}: {e}", options.out.display()))?;
    let demo_len = demo_length(options)?;
    let runs = plan(options, demo_len)?;
    let configs: Vec<TrainConfig> = runs
        .iter()
        .map(|r| run_config(options, r))
        .collect::<Result<_, _>>()?;
    let period = configs.first().map_or(5, |c| c.decision_period);
    references(options, period)?;
    gym_runs(options, stop)?;
    let trained = train_all(options, &runs, &configs, stop);
    // The report of what has finished, even when a run failed or the study was stopped.
    let report = report::write_report(options, &runs, demo_len);
    trained?;
    let report = report?;
    if stop.load(Ordering::SeqCst) {
        return Err(format!(
            "interrupted: {} holds the finished runs; run the same command again to go on",
            report.display()
        ));
    }
    Ok(report)
}

/// Env steps in the demo files (what the demo sizes are measured against). Only a study
/// with demo-size runs reads them: 0 otherwise, where neither the plan nor the report asks.
fn demo_length(options: &StudyOptions) -> Result<usize, String> {
    if !options.models.contains(&Model::PpoCmaGail) || options.demo_sizes.is_empty() {
        return Ok(0);
    }
    options
        .demos
        .iter()
        .map(|p| {
            crate::demo::Demo::load(p)
                .map(|d| d.steps.len())
                .map_err(|e| e.to_string())
        })
        .sum()
}

/// The two reference rows: random actions at the models' decision period, and the planner.
fn references(options: &StudyOptions, period: u32) -> Result<(), String> {
    let dir = options.out.join("reference");
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    for (name, driver) in [
        ("random", Driver::Random),
        ("planner", Driver::Planner(Default::default())),
    ] {
        let path = dir.join(format!("{name}.json"));
        if path.exists() {
            continue;
        }
        let report = crate::train::evaluate(
            options.scene.clone(),
            driver,
            period,
            options.eval_episodes,
            options.eval_seed,
        );
        write_json(&path, &report)?;
    }
    Ok(())
}

/// One gym run's curve: per iteration, env steps, mean episode return, mean policy std.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GymCurve {
    pub algo: String,
    pub seed: u64,
    pub env_steps: Vec<u64>,
    pub mean_return: Vec<f64>,
    pub std: Vec<f64>,
}

/// PPO-CMA and PPO on Pendulum for every seed (the paper's Figs. 2–3), cached.
fn gym_runs(options: &StudyOptions, stop: &AtomicBool) -> Result<(), String> {
    if options.gym_iterations == 0 {
        return Ok(());
    }
    let dir = options.out.join("gym");
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    for algo in [Model::PpoCma, Model::Ppo] {
        for seed in 0..options.seeds {
            let path = dir.join(format!("{}-s{seed}.json", algo.name()));
            if path.exists() || stop.load(Ordering::SeqCst) {
                continue;
            }
            eprintln!("study: gym pendulum, {} seed {seed}", algo.name());
            let task = crate::learn::gym_train::GymRun {
                env: crate::learn::gym_train::GymTask::Pendulum,
                algo,
                iterations: options.gym_iterations,
                samples: 4000,
                lr: None,
                initial_std: 1.0,
                decision_period: 1,
                seed,
            };
            let reports = crate::learn::gym_train::train_gym_task(&task, |_| {})?;
            let curve = GymCurve {
                algo: algo.name().into(),
                seed,
                env_steps: reports.iter().map(|r| r.env_steps).collect(),
                mean_return: reports
                    .iter()
                    .map(|r| f64::from(r.mean_episode_return))
                    .collect(),
                std: reports
                    .iter()
                    .map(|r| {
                        r.policy_std.iter().map(|s| f64::from(*s)).sum::<f64>()
                            / r.policy_std.len().max(1) as f64
                    })
                    .collect(),
            };
            write_json(&path, &curve)?;
        }
    }
    Ok(())
}

/// A run's state on disk.
fn is_finished(dir: &Path) -> bool {
    dir.join("eval.json").exists()
}

/// What the study's progress line reads while the runs train.
struct Board {
    /// Env steps each run had done before this invocation, and now.
    before: Vec<u64>,
    now: Vec<Arc<AtomicU64>>,
    totals: Vec<u64>,
    finished: Vec<bool>,
    running: Vec<bool>,
}

/// Trains and evaluates every unfinished run, `options.jobs` at a time, with one progress
/// line for the whole study.
fn train_all(
    options: &StudyOptions,
    runs: &[RunSpec],
    configs: &[TrainConfig],
    stop: &AtomicBool,
) -> Result<(), String> {
    let steps_on_disk = |spec: &RunSpec| -> u64 {
        std::fs::read_to_string(options.out.join("runs").join(&spec.name).join("run.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<RunRecord>(&t).ok())
            .map_or(0, |r| r.env_steps)
    };
    let board = Mutex::new(Board {
        before: runs.iter().map(steps_on_disk).collect(),
        now: runs
            .iter()
            .map(|s| Arc::new(AtomicU64::new(steps_on_disk(s))))
            .collect(),
        totals: configs.iter().map(|c| c.total_steps).collect(),
        finished: runs
            .iter()
            .map(|r| is_finished(&options.out.join("runs").join(&r.name)))
            .collect(),
        running: vec![false; runs.len()],
    });
    let skipped = board
        .lock()
        .map(|b| b.finished.iter().filter(|f| **f).count())
        .unwrap_or(0);
    if skipped > 0 {
        eprintln!(
            "study: {skipped} of {} runs already finished, skipped",
            runs.len()
        );
    }
    let queue: Mutex<VecDeque<usize>> = Mutex::new(
        (0..runs.len())
            .filter(|i| board.lock().is_ok_and(|b| !b.finished[*i]))
            .collect(),
    );
    let first_error: Mutex<Option<String>> = Mutex::new(None);
    let all_done = AtomicBool::new(false);
    let start = Instant::now();
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..options.jobs.max(1))
            .map(|_| {
                scope.spawn(|| {
                    loop {
                        if stop.load(Ordering::SeqCst)
                            || first_error.lock().is_ok_and(|e| e.is_some())
                        {
                            return;
                        }
                        let Some(i) = queue.lock().ok().and_then(|mut q| q.pop_front()) else {
                            return;
                        };
                        let counter = board.lock().map(|mut b| {
                            b.running[i] = true;
                            b.now[i].clone()
                        });
                        let Ok(counter) = counter else { return };
                        let result =
                            train_and_evaluate(options, &runs[i], &configs[i], counter, stop);
                        if let Ok(mut b) = board.lock() {
                            b.running[i] = false;
                            b.finished[i] = matches!(result, Ok(true));
                        }
                        if let Err(e) = result
                            && let Ok(mut first) = first_error.lock()
                        {
                            first.get_or_insert(format!("run {}: {e}", runs[i].name));
                        }
                    }
                })
            })
            .collect();
        scope.spawn(|| {
            // On a terminal the line is redrawn every second; in a log, once a minute.
            use std::io::IsTerminal;
            let every = if std::io::stderr().is_terminal() {
                1
            } else {
                60
            };
            let mut tick = 0u64;
            while !all_done.load(Ordering::SeqCst) {
                if tick.is_multiple_of(every)
                    && let Ok(b) = board.lock()
                {
                    crate::train::print_progress(&progress_line(&b, runs, start));
                }
                tick += 1;
                std::thread::sleep(Duration::from_millis(1000));
            }
        });
        // The workers end when the queue is empty (or on a stop or an error); then the
        // progress line stops.
        let panicked = workers.into_iter().filter_map(|w| w.join().err()).next();
        all_done.store(true, Ordering::SeqCst);
        if let Some(panic) = panicked {
            std::panic::resume_unwind(panic);
        }
    });
    eprintln!();
    match first_error.into_inner().ok().flatten() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// `study: 3/15 runs done, running ppo-s1 (40 %), ppo-s2 (12 %); 1.2M of 15M steps; ETA 14 min`.
fn progress_line(board: &Board, runs: &[RunSpec], start: Instant) -> String {
    let done = board.finished.iter().filter(|f| **f).count();
    let now: Vec<u64> = board
        .now
        .iter()
        .map(|n| n.load(Ordering::Relaxed))
        .collect();
    let running: Vec<String> = (0..runs.len())
        .filter(|i| board.running[*i])
        .map(|i| {
            format!(
                "{} ({:.0} %)",
                runs[i].name,
                100.0 * now[i] as f64 / board.totals[i].max(1) as f64
            )
        })
        .collect();
    let steps_now: u64 = (0..runs.len())
        .map(|i| {
            if board.finished[i] {
                board.totals[i]
            } else {
                now[i].min(board.totals[i])
            }
        })
        .sum();
    let total: u64 = board.totals.iter().sum();
    let gained: u64 = now
        .iter()
        .zip(&board.before)
        .map(|(n, b)| n.saturating_sub(*b))
        .sum();
    let rate = gained as f64 / start.elapsed().as_secs_f64().max(1e-9);
    let eta = if rate > 0.0 {
        crate::train::format_duration(total.saturating_sub(steps_now) as f64 / rate)
    } else {
        "?".into()
    };
    format!(
        "study: {done}/{} runs done{}; {} of {} env steps; ETA {eta}",
        runs.len(),
        if running.is_empty() {
            String::new()
        } else {
            format!(", running {}", running.join(", "))
        },
        short_count(steps_now),
        short_count(total),
    )
}

fn short_count(n: u64) -> String {
    if n >= 1_000_000 {
        format!("{:.1}M", n as f64 / 1e6)
    } else if n >= 1_000 {
        format!("{:.0}k", n as f64 / 1e3)
    } else {
        n.to_string()
    }
}

/// Trains one run (resuming it when it has a checkpoint) and evaluates it. `Ok(false)`:
/// the study was interrupted before the run ended.
fn train_and_evaluate(
    options: &StudyOptions,
    spec: &RunSpec,
    config: &TrainConfig,
    steps_done: Arc<AtomicU64>,
    stop: &AtomicBool,
) -> Result<bool, String> {
    let dir = options.out.join("runs").join(&spec.name);
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let record_path = dir.join("run.json");
    let mut record = std::fs::read_to_string(&record_path)
        .ok()
        .and_then(|t| serde_json::from_str::<RunRecord>(&t).ok())
        .unwrap_or_else(|| RunRecord {
            spec: spec.clone(),
            command: train_command(options, spec),
            env_steps: 0,
            train_seconds: 0.0,
            eval_seconds: 0.0,
            segments: 0,
            evaluated: None,
        });
    let resume = dir.join("checkpoint").join("meta.ron").exists()
        || dir.join("checkpoint.prev").join("meta.ron").exists();
    let train_options = TrainOptions {
        model: spec.model,
        scene: options.scene.clone(),
        demos: if spec.model.needs_demos() {
            options.demos.clone()
        } else {
            Vec::new()
        },
        seed: spec.seed,
        rrd: Some(next_segment_rrd(&dir)),
        resume,
        trajectory_every: 5,
        demo_steps: spec.demo_steps,
        recording: Some(format!("{}/{}", study_name(options), spec.name)),
        steps_done: Some(steps_done),
        // The study owns its run folders (under its lock): a run cut before its first
        // checkpoint starts over in place.
        existing: crate::train::ExistingRun::StartOver,
        ..TrainOptions::new(options.scene.clone(), config.clone(), dir.clone())
    };
    let summary = crate::train::train(&train_options, stop)?;
    record.segments += 1;
    record.train_seconds += summary.seconds;
    record.env_steps = summary.env_steps;
    write_json(&record_path, &record)?;
    if summary.interrupted {
        return Ok(false);
    }
    let eval_start = Instant::now();
    let layout = crate::sim::obs::ObsLayout::for_scene(&options.scene);
    // A run that keeps its best (`keep_best`) reports it, as `eval --checkpoint <run>/best`.
    crate::train::keep_best::best_so_far(&dir)?;
    let evaluated = crate::train::keep_best::reported_policy(&dir, config.keep_best.as_ref());
    let policy = LoadedPolicy::load(&evaluated, &layout)?;
    record.evaluated = Some(evaluated);
    let report: EvalReport = crate::train::evaluate(
        options.scene.clone(),
        Driver::Policy {
            policy: &policy,
            stochastic: false,
        },
        config.decision_period,
        options.eval_episodes,
        options.eval_seed,
    );
    record.eval_seconds = eval_start.elapsed().as_secs_f64();
    write_json(&record_path, &record)?;
    // Last: its presence marks the run finished.
    write_json(&dir.join("eval.json"), &report)?;
    Ok(true)
}

/// `train-<k>.rrd` for the first k not written yet: a killed invocation's file stays.
fn next_segment_rrd(dir: &Path) -> PathBuf {
    (0..)
        .map(|k| dir.join(format!("train-{k}.rrd")))
        .find(|p| !p.exists())
        .expect("some segment number is free")
}

/// The study's name in Rerun: the output folder's name.
pub fn study_name(options: &StudyOptions) -> String {
    options
        .out
        .file_name()
        .map_or("study".into(), |n| n.to_string_lossy().into_owned())
}

/// The `agvuav train` command that trains this run alone, the same way.
fn train_command(options: &StudyOptions, spec: &RunSpec) -> String {
    let mut cmd = format!(
        "agvuav train --algo {} --scene {} --config {} --seed {} --no-render --out {}",
        spec.model.name(),
        options.scene_path.display(),
        spec.config.display(),
        spec.seed,
        options.out.join("runs").join(&spec.name).display()
    );
    if spec.model.needs_demos() && !options.demos.is_empty() {
        let demos: Vec<String> = options
            .demos
            .iter()
            .map(|d| d.display().to_string())
            .collect();
        cmd.push_str(&format!(" --demos {}", demos.join(",")));
    }
    if let Some(n) = spec.demo_steps {
        cmd.push_str(&format!(" --demo-steps {n}"));
    }
    if let Some(steps) = options.steps {
        cmd.push_str(&format!(" --steps {steps}"));
    }
    cmd
}

/// Writes `value` as JSON by way of a temporary file, so a reader never sees half a file.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), String> {
    let text = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
    let partial = path.with_extension("json.partial");
    std::fs::write(&partial, text)
        .and_then(|_| std::fs::rename(&partial, path))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Reads a JSON file the study wrote, naming it when it cannot.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}
