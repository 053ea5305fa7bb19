//! `agvuav train`: the training loop with checkpoints (every K iterations, at the end and
//! on Ctrl-C), exact resume, a progress line and the Rerun series.

use super::demos::{load_demo_starts, load_experts_limited};
use super::envs::{SharedLiveView, WarehouseEnvs};
use super::keep_best;
use crate::guard::FolderLock;
use crate::learn::checkpoint::{CHECKPOINT_FORMAT_VERSION, CheckpointMeta};
use crate::learn::config::{Model, TrainConfig};
use crate::learn::envs::Envs;
use crate::learn::report::IterationReport;
use crate::learn::trainer::Trainer;
use crate::loaded_policy::checkpoint_folder;
use crate::rng::derive_seed;
use crate::scene::Scene;
use crate::shaping::PathShaping;
use crate::sim::obs::ObsLayout;
use crate::telemetry::{LogRequest, TrainLog};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How `agvuav train` was asked to run.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    pub model: Model,
    pub scene: Arc<Scene>,
    /// Demo files, pooled (none: the models that need demos refuse to start).
    pub demos: Vec<PathBuf>,
    pub config: TrainConfig,
    pub seed: u64,
    pub rrd: Option<PathBuf>,
    /// `Some(None)`: spawn or reuse a local viewer; `Some(Some(url))`: connect there.
    pub rerun: Option<Option<String>>,
    pub out: PathBuf,
    pub resume: bool,
    /// Episodes of env 0 between two 3D trajectories in the log.
    pub trajectory_every: u64,
    /// Print the progress line (stderr).
    pub progress: bool,
    /// A window showing env 0 and the progress (train without `--no-render`).
    pub live: Option<SharedLiveView>,
    /// Use only the first N env steps of the pooled demos (`--demo-steps`; the study's
    /// demo sizes, the paper's Fig. 7).
    pub demo_steps: Option<usize>,
    /// The Rerun recording id (`--recording`): the segments of a resumed run, written to
    /// several `.rrd` files, open as one recording.
    pub recording: Option<String>,
    /// Where the run's env step count goes after every iteration (the study's progress).
    pub steps_done: Option<Arc<std::sync::atomic::AtomicU64>>,
    /// Start a new run from this trained policy (a checkpoint or an exported policy):
    /// its policy networks and normalisation, no behaviour-cloning pretraining
    /// (`--init-from`). Ignored by `--resume`, which has its own checkpoint.
    pub init_from: Option<PathBuf>,
    /// Behaviour-cloning minibatch steps on the demos applied to the `init_from` policy
    /// before the first iteration (`--finetune-updates`; a DAgger step on a trained
    /// policy). 0: none.
    pub finetune_updates: usize,
    /// What a fresh run (not `resume`) does with an `out` that holds a run already.
    pub existing: ExistingRun,
}

/// What a fresh run does with a run folder that holds something already.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExistingRun {
    /// Refuse, naming `--resume` and `--force` (`train`'s default).
    Refuse,
    /// Move the old run aside to `<out>.replaced-N`, then start (`train --force`).
    MoveAside,
    /// Start over in place: the caller owns the folder (`experiment`, for a run cut
    /// before its first checkpoint, under the study's lock).
    StartOver,
}

impl TrainOptions {
    /// A new headless run of `config` on `scene` into `out`: no demos, seed 0, no Rerun,
    /// no progress line, nothing resumed or started from; set the rest by struct update.
    pub fn new(scene: Arc<Scene>, config: TrainConfig, out: PathBuf) -> Self {
        TrainOptions {
            model: config.model,
            scene,
            demos: Vec::new(),
            config,
            seed: 0,
            rrd: None,
            rerun: None,
            out,
            resume: false,
            trajectory_every: 1_000_000,
            progress: false,
            live: None,
            demo_steps: None,
            recording: None,
            steps_done: None,
            init_from: None,
            finetune_updates: 0,
            existing: ExistingRun::Refuse,
        }
    }
}

/// What a finished (or interrupted) run reports.
#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    pub model: String,
    pub iterations: usize,
    pub env_steps: u64,
    pub episodes: u64,
    pub seconds: f64,
    /// End-to-end env steps per second of this invocation (rollouts and updates).
    pub steps_per_s: f64,
    pub last_mean_episode_return: f32,
    pub checkpoint: String,
    pub interrupted: bool,
}

/// The checkpoint's `meta.ron` for `trainer` on `layout`, its files not yet recorded.
pub(crate) fn checkpoint_meta(trainer: &Trainer, layout: &ObsLayout) -> CheckpointMeta {
    CheckpointMeta {
        format_version: CHECKPOINT_FORMAT_VERSION,
        algo: trainer.config.model,
        layout: layout.clone(),
        act_dim: trainer.act_dim(),
        hidden: trainer.config.policy_hidden.clone(),
        config: trainer.config.to_ron(),
        files: Vec::new(),
    }
}

/// Writes the checkpoint to `<out>/checkpoint` by way of a partial folder, `meta.ron`
/// (with every other file's checksum) last; the checkpoint it replaces becomes
/// `<out>/checkpoint.prev`, which `--resume` falls back to when the newest is damaged.
fn save_checkpoint(out: &Path, trainer: &Trainer, envs: &WarehouseEnvs) -> Result<PathBuf, String> {
    let partial = out.join("checkpoint.partial");
    let done = out.join("checkpoint");
    let prev = out.join("checkpoint.prev");
    if partial.exists() {
        std::fs::remove_dir_all(&partial)
            .map_err(|e| format!("cannot clear {}: {e}", partial.display()))?;
    }
    std::fs::create_dir_all(&partial)
        .map_err(|e| format!("cannot create {}: {e}", partial.display()))?;
    envs.save(&partial.join("envs.bin"))?;
    trainer.save(&partial)?;
    let mut meta = checkpoint_meta(trainer, envs.layout());
    meta.record_files(&partial)?;
    meta.save(&partial)?;
    if done.exists() {
        if prev.exists() {
            std::fs::remove_dir_all(&prev)
                .map_err(|e| format!("cannot replace {}: {e}", prev.display()))?;
        }
        std::fs::rename(&done, &prev)
            .map_err(|e| format!("cannot keep {} as {}: {e}", done.display(), prev.display()))?;
    }
    std::fs::rename(&partial, &done)
        .map_err(|e| format!("cannot write {}: {e}", done.display()))?;
    Ok(done)
}

/// The checkpoint `--resume` continues from: `checkpoint/`, or, when that one is damaged or
/// incomplete, `checkpoint.prev/`, saying so on stderr.
fn resumable_checkpoint(out: &Path) -> Result<(PathBuf, CheckpointMeta), String> {
    let newest = out.join("checkpoint");
    match CheckpointMeta::load(&newest) {
        Ok(meta) => Ok((newest, meta)),
        Err(newest_err) => {
            let prev = out.join("checkpoint.prev");
            match CheckpointMeta::load(&prev) {
                Ok(meta) => {
                    eprintln!(
                        "warning: {newest_err}\n  resuming from the previous checkpoint, {}",
                        prev.display()
                    );
                    Ok((prev, meta))
                }
                Err(_) if !prev.exists() => Err(newest_err),
                Err(prev_err) => Err(format!("{newest_err}; and the previous one: {prev_err}")),
            }
        }
    }
}

/// Keeps the lines of `progress.jsonl` for the iterations before `iteration`: those after
/// the checkpoint a run resumes from were logged by the run that was cut, and run again.
fn trim_progress(path: &Path, iteration: u64) -> Result<(), String> {
    retain_lines(path, |i| i < iteration)
}

/// Keeps the lines of the JSON-lines file at `path` whose `iteration` passes `keep` (a
/// missing file is left missing): a run folder's per-iteration logs trimmed on resume.
pub(super) fn retain_lines(path: &Path, keep: impl Fn(u64) -> bool) -> Result<(), String> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let kept: String = text
        .lines()
        .filter(|line| {
            serde_json::from_str::<serde_json::Value>(line)
                .ok()
                .and_then(|v| v["iteration"].as_u64())
                .is_some_and(&keep)
        })
        .map(|line| format!("{line}\n"))
        .collect();
    if kept.len() != text.len() {
        std::fs::write(path, kept)
            .map_err(|e| format!("cannot rewrite {}: {e}", path.display()))?;
    }
    Ok(())
}

/// Takes `options.out` for this process ([`FolderLock`]: a second writer is refused,
/// naming the first). A fresh run into a folder that holds anything is refused unless
/// `options.existing` says otherwise, so a re-run from the shell's history never
/// replaces a run silently.
pub fn claim_run_folder(options: &TrainOptions) -> Result<FolderLock, String> {
    let out = &options.out;
    // Nothing to resume: say so before the lock creates the folder or its lock file.
    if options.resume
        && !["checkpoint", "checkpoint.prev"]
            .iter()
            .any(|c| out.join(c).exists())
    {
        return Err(format!(
            "{} holds no run to resume (no checkpoint/ or checkpoint.prev/); start one \
             without --resume, or name the run folder that holds it",
            out.display()
        ));
    }
    let lock = FolderLock::acquire(out, "agvuav train")?;
    let held = folder_contents(out)?;
    if options.resume || held.is_empty() || options.existing == ExistingRun::StartOver {
        return Ok(lock);
    }
    let what = if held.iter().any(|n| RUN_FILES.contains(&n.as_str())) {
        let iterations =
            std::fs::read_to_string(out.join("progress.jsonl")).map_or(0, |t| t.lines().count());
        format!("a training run ({iterations} iterations logged)")
    } else {
        format!("files that are not a run's ({})", held.join(", "))
    };
    if options.existing == ExistingRun::Refuse {
        return Err(format!(
            "{} holds {what}; pass --resume to continue it, or --force to start over \
             (the old run is moved aside, not deleted), or choose another --out",
            out.display()
        ));
    }
    let aside = crate::guard::move_aside(out)?;
    drop(lock);
    eprintln!("moved the old run to {}", aside.display());
    FolderLock::acquire(out, "agvuav train")
}

/// What a run folder holds when it holds a run.
const RUN_FILES: [&str; 4] = [
    "checkpoint",
    "checkpoint.prev",
    "checkpoint.partial",
    "progress.jsonl",
];

/// The names in `dir` besides its lock file.
fn folder_contents(dir: &Path) -> Result<Vec<String>, String> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
    let mut names: Vec<String> = entries
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != crate::guard::LOCK_FILE)
        .collect();
    names.sort();
    Ok(names)
}

/// Runs (or resumes) a training run; returns its summary.
pub fn train(options: &TrainOptions, stop: &AtomicBool) -> Result<TrainSummary, String> {
    let config = &options.config;
    let _writer = claim_run_folder(options)?;
    let layout = ObsLayout::for_scene(&options.scene);
    let trainer = fresh_trainer(options, &layout)?;
    let (mut trainer, mut envs) = resume_or_start(options, trainer, &layout)?;
    set_up_envs(options, &layout, &mut envs, trainer.state.env_steps)?;
    let iterations = config.iterations();
    if options.resume {
        trim_progress(
            &options.out.join("progress.jsonl"),
            trainer.state.iteration as u64,
        )?;
        keep_best::trim_log(&options.out, trainer.state.iteration)?;
        validate_if_due(options, &trainer, iterations)?;
    }
    let mut log = TrainLog::open(&LogRequest {
        scene: &options.scene,
        rrd: options.rrd.as_deref(),
        rerun: options.rerun.as_ref().map(|url| url.as_deref()),
        recording: options.recording.as_deref(),
        trajectory_every: options.trajectory_every,
    })?;
    let mut progress_file = std::fs::OpenOptions::new()
        .create(true)
        .append(options.resume)
        .write(true)
        .truncate(!options.resume)
        .open(options.out.join("progress.jsonl"))
        .map_err(|e| format!("cannot write {}/progress.jsonl: {e}", options.out.display()))?;
    let start = Instant::now();
    let first_steps = trainer.state.env_steps;
    let mut last_return = f32::NAN;
    let mut interrupted = false;
    let mut saved_at = trainer.state.iteration;
    while trainer.state.iteration < iterations {
        let report = trainer.iterate(&mut envs);
        if let Some(done) = &options.steps_done {
            done.store(report.env_steps, Ordering::Relaxed);
        }
        if let Some(e) = report.episodes.last() {
            last_return = e.env_return as f32;
        }
        log.iteration(&report)?;
        write_progress(&mut progress_file, &report)?;
        let line = progress_line(
            &report,
            iterations,
            config.total_steps,
            start,
            first_steps,
            last_return,
        );
        if options.progress {
            print_progress(&line);
        }
        if let Some(live) = &options.live
            && let Ok(mut l) = live.lock()
        {
            l.progress = line;
        }
        if trainer.state.iteration % config.checkpoint_every == 0 {
            save_checkpoint(&options.out, &trainer, &envs)?;
            saved_at = trainer.state.iteration;
            validate_if_due(options, &trainer, iterations)?;
        }
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
    }
    let checkpoint = options.out.join("checkpoint");
    if saved_at != trainer.state.iteration || !checkpoint.exists() {
        save_checkpoint(&options.out, &trainer, &envs)?;
        validate_if_due(options, &trainer, iterations)?;
    }
    if options.progress {
        eprintln!();
    }
    log.finish()?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(TrainSummary {
        model: options.model.name().into(),
        iterations: trainer.state.iteration,
        env_steps: trainer.state.env_steps,
        episodes: trainer.state.episodes,
        seconds,
        steps_per_s: (trainer.state.env_steps - first_steps) as f64 / seconds.max(1e-9),
        last_mean_episode_return: last_return,
        checkpoint: checkpoint.display().to_string(),
        interrupted,
    })
}

/// With `keep_best`, evaluates the checkpoint just written (the trainer's state) where it is
/// a validation point no line of `validation.jsonl` has weighed yet ([`keep_best`]).
fn validate_if_due(
    options: &TrainOptions,
    trainer: &Trainer,
    iterations: usize,
) -> Result<(), String> {
    let Some(keep) = &options.config.keep_best else {
        return Ok(());
    };
    let (iteration, env_steps) = (trainer.state.iteration, trainer.state.env_steps);
    let every = options.config.checkpoint_every;
    if !keep_best::is_validation_point(keep, iteration, every, iterations, env_steps)
        || keep_best::is_validated(&options.out, iteration)
    {
        return Ok(());
    }
    keep_best::validate_checkpoint(
        &options.out,
        options.scene.clone(),
        keep,
        iteration,
        env_steps,
    )
    .map(|_| ())
    .map_err(|e| format!("keep_best: {e}"))
}

/// The trainer a run starts from: fresh networks for the config (cloned from the demos
/// where the config asks), or the policy of `--init-from`, fine-tuned on the demos.
fn fresh_trainer(options: &TrainOptions, layout: &ObsLayout) -> Result<Trainer, String> {
    let config = &options.config;
    if config.model != options.model {
        return Err(format!(
            "the config is for model {}, but --algo asks for {}",
            config.model.name(),
            options.model.name()
        ));
    }
    let deadbeat =
        crate::learn::uav_commands::deadbeat_gain(&options.scene, config.decision_period);
    if config.uav_velocity_gain > deadbeat * (1.0 + 1e-4) {
        return Err(format!(
            "uav_velocity_gain {} is above this scene's deadbeat gain {deadbeat:.4} at decision \
             period {} (the UAV's top speed over its acceleration times the decision's \
             seconds): the held command would overshoot the velocity it asks for",
            config.uav_velocity_gain, config.decision_period
        ));
    }
    let agv_deadbeat =
        crate::learn::agv_commands::deadbeat_gain(&options.scene, config.decision_period);
    if config.agv_path_velocity_gain > agv_deadbeat * (1.0 + 1e-4) {
        return Err(format!(
            "agv_path_velocity_gain {} is above this scene's deadbeat gain {agv_deadbeat:.4} at \
             decision period {} (the AGV's top speed over its acceleration times the decision's \
             seconds): the held command would overshoot the velocity it asks for",
            config.agv_path_velocity_gain, config.decision_period
        ));
    }
    let expert = load_experts_limited(&options.demos, layout, options.demo_steps)?;
    std::fs::create_dir_all(&options.out)
        .map_err(|e| format!("cannot create {}: {e}", options.out.display()))?;
    let names = layout.names();
    // A resumed run loads its cloned networks from the checkpoint: no second clone.
    let clone_now = !options.resume && options.init_from.is_none();
    let mut trainer = Trainer::for_layout(
        config.clone(),
        &names,
        options.scene.action_len(),
        expert,
        options.seed,
        clone_now,
        Some(crate::floor_grid::FloorPlan::of_scene(&options.scene)),
    )?;
    trainer.hide_from_discriminator(&names)?;
    if let Some(from) = options.init_from.as_ref().filter(|_| !options.resume) {
        let dir = checkpoint_folder(from);
        let meta = CheckpointMeta::load(&dir)?;
        meta.check_fits(layout, &config.policy_hidden)
            .map_err(|e| format!("--init-from {}: {e}", dir.join("meta.ron").display()))?;
        if meta.algo.uses_cma() != config.model.uses_cma() {
            return Err(format!(
                "--init-from {}: a {} policy cannot start a {} run (PPO-CMA and PPO policies differ)",
                dir.display(),
                meta.algo.name(),
                config.model.name()
            ));
        }
        trainer = trainer
            .start_from_policy(&dir)
            .map_err(|e| format!("--init-from {}: {e}", dir.display()))?;
        if options.finetune_updates > 0 {
            trainer.clone_demos(options.finetune_updates)?;
        }
    } else if options.finetune_updates > 0 && !options.resume {
        return Err("--finetune-updates fine-tunes the policy of --init-from; give one".into());
    }
    Ok(trainer)
}

/// With `--resume`, the trainer and the envs as the last checkpoint left them (the same
/// config, only `total_steps` may change); else `trainer` and fresh envs.
fn resume_or_start(
    options: &TrainOptions,
    trainer: Trainer,
    layout: &ObsLayout,
) -> Result<(Trainer, WarehouseEnvs), String> {
    let config = &options.config;
    let env_seed = derive_seed(options.seed, 0xe4);
    if !options.resume {
        let envs = WarehouseEnvs::new(
            options.scene.clone(),
            config.envs,
            env_seed,
            config.decision_period,
        );
        return Ok((trainer, envs));
    }
    let (checkpoint, meta) = resumable_checkpoint(&options.out)?;
    let meta_file = checkpoint.join("meta.ron");
    if meta.algo != options.model {
        return Err(format!(
            "{}: the checkpoint is of model {}, not {}",
            meta_file.display(),
            meta.algo.name(),
            options.model.name()
        ));
    }
    meta.check_fits(layout, &config.policy_hidden)
        .map_err(|e| format!("{}: {e}", meta_file.display()))?;
    let saved: TrainConfig = ron::from_str(&meta.config)
        .map_err(|e| format!("{}: its config does not parse: {e}", meta_file.display()))?;
    // Only the length of the run, and which policy it keeps besides the last, may change
    // on resume: neither changes what it trains.
    let mut same = saved.clone();
    same.total_steps = config.total_steps;
    same.keep_best = config.keep_best.clone();
    if &same != config {
        return Err(format!(
            "{}: the checkpoint was trained with another config; resume with the same one (only total_steps and keep_best may change)",
            checkpoint.display()
        ));
    }
    let trainer = trainer
        .load(&checkpoint)
        .map_err(|e| format!("{}: {e}", checkpoint.display()))?;
    let snapshot =
        WarehouseEnvs::load_snapshot(&checkpoint.join("envs.bin"), options.scene.action_len())?;
    let envs = WarehouseEnvs::restore(
        options.scene.clone(),
        env_seed,
        config.decision_period,
        &snapshot,
    )?;
    Ok((trainer, envs))
}

/// The envs' options: the window's live view, demo starts and shaping.
fn set_up_envs(
    options: &TrainOptions,
    layout: &ObsLayout,
    envs: &mut WarehouseEnvs,
    env_steps: u64,
) -> Result<(), String> {
    let config = &options.config;
    envs.live = options.live.clone();
    if !config.demo_starts.is_off() {
        let starts = load_demo_starts(
            &options.demos,
            layout,
            options.demo_steps,
            config.demo_starts.anchor_dockings,
        )?;
        envs.start_from_demos(Arc::new(starts), config.demo_starts, env_steps);
    }
    envs.collision_extra = (config.collision_weight - 1.0) * options.scene.rewards.collision;
    if config.shaping.is_on() {
        let mut shaping = PathShaping::new(
            &options.scene,
            envs.layout(),
            config.shaping,
            config.gamma,
            envs.len(),
        )?;
        shaping.rack_targets_last = config.rack_targets_last;
        envs.shaping = Some(shaping);
    }
    Ok(())
}

/// One JSON line per iteration (without the trajectories): what resume tests compare.
fn write_progress(file: &mut std::fs::File, report: &IterationReport) -> Result<(), String> {
    let mut report = report.clone();
    for e in &mut report.episodes {
        e.path = None;
    }
    report.rollout_seconds = 0.0;
    report.update_seconds = 0.0;
    let line = serde_json::to_string(&report).map_err(|e| e.to_string())?;
    writeln!(file, "{line}").map_err(|e| format!("cannot write progress.jsonl: {e}"))
}

fn progress_line(
    report: &IterationReport,
    iterations: usize,
    total_steps: u64,
    start: Instant,
    first_steps: u64,
    last_return: f32,
) -> String {
    let elapsed = start.elapsed().as_secs_f64();
    let sps = (report.env_steps - first_steps) as f64 / elapsed.max(1e-9);
    let left = total_steps.saturating_sub(report.env_steps) as f64 / sps.max(1e-9);
    format!(
        "iteration {}/{}  steps {}/{}  {:.0} SPS  episodes {}  last episode reward {:.1}  ETA {}",
        report.iteration + 1,
        iterations,
        report.env_steps,
        total_steps,
        sps,
        report.episodes_total,
        last_return,
        format_duration(left)
    )
}

pub(crate) fn print_progress(line: &str) {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        eprint!("\r{line}\x1b[K");
    } else {
        eprintln!("{line}");
    }
}

pub(crate) fn format_duration(seconds: f64) -> String {
    let s = seconds.round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else {
        format!("{}m{:02}s", s / 60, s % 60)
    }
}

/// Sets `stop` on Ctrl-C (the loop then checkpoints and returns).
pub fn stop_on_ctrl_c() -> &'static AtomicBool {
    static STOP: AtomicBool = AtomicBool::new(false);
    let _ = ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\nCtrl-C: writing a checkpoint after this iteration (again to quit now)");
    });
    &STOP
}
