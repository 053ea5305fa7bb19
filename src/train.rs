//! `agvuav train`, `agvuav eval`: the warehouse as [`Envs`] for the shared trainer, the
//! training loop with checkpoints (every K iterations, at the end and on Ctrl-C), exact
//! resume, a progress line and the Rerun series; and the headless evaluation of a
//! checkpoint (or of a random policy, the baseline).
//!
//! A checkpoint folder (`<out>/checkpoint`) holds `meta.ron` (format, model, observation
//! layout, sizes, the config), `trainer.ron` (iteration, steps, normalisation, RNG), the
//! networks and optimizer states (`*.bpk`), PPO-CMA's history and `envs.bin` (each env's
//! unfinished episode, replayed on resume). It is written to `checkpoint.partial` and then
//! renamed, so an interrupted write never leaves a half checkpoint behind.

use crate::demo::Demo;
use crate::learn::checkpoint::{CHECKPOINT_FORMAT_VERSION, CheckpointMeta};
use crate::learn::config::{Model, TrainConfig};
use crate::learn::envs::{EnvOutcome, Envs, EpisodeEnd, ExpertData};
use crate::learn::report::IterationReport;
use crate::learn::store::{read_arrays, write_arrays};
use crate::learn::trainer::Trainer;
use crate::planner::Planner;
use crate::rng::{Rng, derive_seed};
use crate::scene::Scene;
use crate::shaping::PathShaping;
use crate::sim::env::{Env, Transition};
use crate::sim::obs::ObsLayout;
use crate::sim::starts::{DemoStarts, DemoStartsConfig};
use crate::sim::vec_env::{VecEnv, VecEnvSnapshot};
use crate::sim::{Action, action_from};
use rayon::prelude::*;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What a window shows of a run training beside it: env 0 as it is, the progress line,
/// and how the run ended.
#[derive(Clone, Debug, Default)]
pub struct LiveView {
    pub env: Option<crate::sim::env::EnvView>,
    pub progress: String,
    pub finished: Option<String>,
}

/// Shared between the trainer's thread and the window.
pub type SharedLiveView = Arc<std::sync::Mutex<LiveView>>;

/// The warehouse's N instances for the trainer, as agents (instances × coalitions, one
/// shared policy); agent 0's path is kept for the 3D log.
pub struct WarehouseEnvs {
    vec_env: VecEnv,
    targets: usize,
    path: Vec<[[f32; 3]; 2]>,
    decision_period: u32,
    /// Entries of the scene's action (3, or 5 with `Free` flight).
    action_len: usize,
    /// Where env 0's state goes after each step, when a window watches.
    pub live: Option<SharedLiveView>,
    /// Potential-based shaping added to each decision's reward (`shaping` in the config).
    pub shaping: Option<PathShaping>,
    /// The schedule of the share of new episodes that starts from demo states
    /// (`demo_starts` in the config; the states themselves are the vec env's).
    start_schedule: Option<DemoStartsConfig>,
    /// Env steps taken over all instances (the trainer's count; the share's clock).
    env_steps: u64,
}

impl WarehouseEnvs {
    pub fn new(scene: Arc<Scene>, n: usize, seed: u64, decision_period: u32) -> Self {
        let targets = scene.targets.len();
        let action_len = scene.action_len();
        let mut vec_env = VecEnv::new(scene, n, seed);
        vec_env.reset();
        WarehouseEnvs {
            vec_env,
            targets,
            path: Vec::new(),
            decision_period,
            action_len,
            live: None,
            shaping: None,
            start_schedule: None,
            env_steps: 0,
        }
    }

    /// The instances as `snapshot` left them (see [`VecEnv::restore`]).
    pub fn restore(
        scene: Arc<Scene>,
        seed: u64,
        decision_period: u32,
        snapshot: &VecEnvSnapshot,
    ) -> Result<Self, String> {
        let targets = scene.targets.len();
        let action_len = scene.action_len();
        Ok(WarehouseEnvs {
            vec_env: VecEnv::restore(scene, seed, snapshot)?,
            targets,
            path: Vec::new(),
            decision_period,
            action_len,
            live: None,
            shaping: None,
            start_schedule: None,
            env_steps: 0,
        })
    }

    pub fn layout(&self) -> &ObsLayout {
        self.vec_env.layout()
    }

    /// From now on, new episodes start from `starts` by `schedule`, whose clock stands at
    /// `env_steps` (the trainer's count: 0 for a new run, the checkpoint's on resume).
    pub fn start_from_demos(
        &mut self,
        starts: Arc<DemoStarts>,
        schedule: DemoStartsConfig,
        env_steps: u64,
    ) {
        self.env_steps = env_steps;
        self.vec_env
            .set_demo_starts(Some(starts), schedule.share_at(env_steps));
        self.start_schedule = Some(schedule);
    }

    fn save(&self, path: &Path) -> Result<(), String> {
        let snapshot = self.vec_env.snapshot();
        // Counts as f32 would lose precision past 2^24: store them as two 24-bit halves.
        let mut arrays: Vec<Vec<f32>> = vec![
            snapshot
                .episodes_started
                .iter()
                .flat_map(|e| [(*e >> 24) as f32, (*e & 0xff_ffff) as f32])
                .collect(),
        ];
        for actions in &snapshot.actions {
            arrays.push(
                actions
                    .iter()
                    .flat_map(|a| a[..self.action_len].iter().copied())
                    .collect(),
            );
        }
        // Demo starts under way: per env a flag and the demo seed as four 16-bit quarters.
        if !snapshot.demo_seeds.is_empty() {
            arrays.push(
                snapshot
                    .demo_seeds
                    .iter()
                    .flat_map(|s| {
                        let v = s.unwrap_or(0);
                        [
                            f32::from(u8::from(s.is_some())),
                            (v >> 48) as f32,
                            ((v >> 32) & 0xffff) as f32,
                            ((v >> 16) & 0xffff) as f32,
                            (v & 0xffff) as f32,
                        ]
                    })
                    .collect(),
            );
        }
        let refs: Vec<&[f32]> = arrays.iter().map(|a| &a[..]).collect();
        write_arrays(path, &refs)
    }

    /// Each agent's shaping term `F` for the decision just stepped from `before` (the
    /// observations before the step, taken when shaping is on).
    fn shaped_rewards(
        &mut self,
        before: Option<Vec<f32>>,
        transitions: &[(Transition, u32)],
    ) -> Option<Vec<f32>> {
        let dim = self.vec_env.obs_len();
        let (shaping, before) = (self.shaping.as_mut()?, before?);
        let shaped = transitions
            .iter()
            .enumerate()
            .map(|(i, (t, _))| {
                let after = if t.terminated {
                    None
                } else if t.truncated {
                    self.vec_env.final_observation(i)
                } else {
                    Some(&self.vec_env.observations()[i * dim..(i + 1) * dim])
                };
                shaping.reward(i, &before[i * dim..(i + 1) * dim], after)
            })
            .collect();
        Some(shaped)
    }

    /// Reads what [`WarehouseEnvs::save`] wrote, for a scene with `action_len` entries.
    fn load_snapshot(path: &Path, action_len: usize) -> Result<VecEnvSnapshot, String> {
        let arrays = read_arrays(path)?;
        let garbled = || format!("{}: not an environment snapshot", path.display());
        let counts = arrays.first().ok_or_else(garbled)?;
        let episodes_started: Vec<u64> = counts
            .chunks_exact(2)
            .map(|c| ((c[0] as u64) << 24) | c[1] as u64)
            .collect();
        let n = episodes_started.len();
        if arrays.len() != n + 1 && arrays.len() != n + 2 {
            return Err(garbled());
        }
        let actions: Vec<Vec<Action>> = arrays[1..=n]
            .iter()
            .map(|a| a.chunks_exact(action_len).map(action_from).collect())
            .collect();
        let demo_seeds: Vec<Option<u64>> = match arrays.get(n + 1) {
            Some(seeds) if seeds.len() == 5 * n => seeds
                .chunks_exact(5)
                .map(|c| {
                    (c[0] == 1.0).then(|| c[1..].iter().fold(0u64, |v, q| (v << 16) | *q as u64))
                })
                .collect(),
            Some(_) => return Err(garbled()),
            None => Vec::new(),
        };
        Ok(VecEnvSnapshot {
            episodes_started,
            actions,
            demo_seeds,
        })
    }
}

impl Envs for WarehouseEnvs {
    fn len(&self) -> usize {
        self.vec_env.agents()
    }
    fn obs_dim(&self) -> usize {
        self.vec_env.obs_len()
    }
    fn act_dim(&self) -> usize {
        self.action_len
    }
    fn observations(&self) -> &[f32] {
        self.vec_env.observations()
    }
    fn step(&mut self, actions: &[f32]) -> Vec<EnvOutcome> {
        let batch: Vec<Action> = actions
            .chunks_exact(self.action_len)
            .map(action_from)
            .collect();
        // The state before the step: after it, a finished env is already reset.
        let before = self.vec_env.env(0).state();
        let obs_before = self
            .shaping
            .is_some()
            .then(|| self.vec_env.observations().to_vec());
        self.path.push([
            before.agv_position.to_array(),
            before.uav_position.to_array(),
        ]);
        if let Some(schedule) = &self.start_schedule {
            self.vec_env
                .set_demo_share(schedule.share_at(self.env_steps));
        }
        let transitions = self
            .vec_env
            .step_repeated(&batch, self.decision_period)
            .to_vec();
        self.env_steps += transitions.iter().map(|(_, n)| u64::from(*n)).sum::<u64>();
        // Completion is the team's: the targets every coalition of the instance collected.
        let c = self.vec_env.coalitions();
        let team_collected: Vec<u32> = transitions
            .chunks(c)
            .map(|agents| {
                agents
                    .iter()
                    .map(|(t, _)| t.episode.targets_collected)
                    .sum()
            })
            .collect();
        if let Some(live) = &self.live {
            let view = self.vec_env.env_mut(0).view();
            if let Ok(mut l) = live.lock() {
                l.env = Some(view);
            }
        }
        let shaped = self.shaped_rewards(obs_before, &transitions);
        transitions
            .iter()
            .enumerate()
            .map(|(i, (t, steps))| {
                let done = t.terminated || t.truncated;
                EnvOutcome {
                    steps: *steps,
                    reward: t.reward + shaped.as_ref().map_or(0.0, |f| f[i]),
                    terminated: t.terminated,
                    truncated: t.truncated,
                    final_obs: self.vec_env.final_observation(i).map(<[f32]>::to_vec),
                    ended: done.then(|| EpisodeEnd {
                        env: i,
                        at_step: 0,
                        index: 0,
                        env_return: t.episode.episode_return,
                        steps: t.episode.step,
                        collisions: t.episode.collisions,
                        completion: team_collected[i / c] as f32 / self.targets.max(1) as f32,
                        path: (i == 0).then(|| std::mem::take(&mut self.path)),
                    }),
                }
            })
            .collect()
    }
}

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

/// The demonstration pairs of `path`, checked against the scene's layout.
pub fn load_expert(path: &Path, layout: &ObsLayout) -> Result<ExpertData, String> {
    load_expert_steps(path, layout, usize::MAX).map(|(expert, _)| expert)
}

/// The pairs of the first `limit` env steps of `path`, and how many steps that took.
fn load_expert_steps(
    path: &Path,
    layout: &ObsLayout,
    limit: usize,
) -> Result<(ExpertData, usize), String> {
    let mut demo = Demo::load(path).map_err(|e| e.to_string())?;
    demo.steps.truncate(limit);
    demo.check_layout(layout)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if demo.steps.is_empty() {
        return Err(format!("{}: the demo holds no steps", path.display()));
    }
    if demo.truncated {
        eprintln!(
            "note: {} is cut after its last complete step; using its {} complete steps",
            path.display(),
            demo.steps.len()
        );
    }
    // One pair per decision: the steps where the driver chose the action it then held.
    let period = demo.header.decision_period.max(1);
    let decisions = || demo.steps.iter().filter(move |s| s.step % period == 0);
    let obs: Vec<f32> = decisions().flat_map(|s| s.obs.iter().copied()).collect();
    let action_len = demo.header.action_names.len();
    if !(3..=crate::sim::ACTION_MAX).contains(&action_len) {
        return Err(format!(
            "{}: the demo names {action_len} action entries; this build reads 3 or {}",
            path.display(),
            crate::sim::ACTION_MAX
        ));
    }
    let actions: Vec<f32> = decisions()
        .flat_map(|s| s.imitated_action()[..action_len].to_vec())
        .collect();
    // A DAgger demo's states are the policy's, not the expert's: BC learns from its
    // labels, the discriminator must not take its states for demonstrations.
    let demonstrated = if demo.header.source == crate::planner::DAGGER_SOURCE {
        0
    } else {
        actions.len() / action_len
    };
    Ok((
        ExpertData {
            obs,
            actions,
            demonstrated,
        },
        demo.steps.len(),
    ))
}

/// The demo episodes new episodes may start in (`demo_starts`): each episode of the
/// demonstrated files (not DAgger demos) with its seed and every step's executed action,
/// within the first `limit` env steps of the files in the order given.
pub fn load_demo_starts(
    paths: &[PathBuf],
    layout: &ObsLayout,
    limit: Option<usize>,
) -> Result<DemoStarts, String> {
    let mut left = limit.unwrap_or(usize::MAX);
    let mut episodes = Vec::new();
    for path in paths {
        let mut demo = Demo::load(path).map_err(|e| e.to_string())?;
        demo.check_layout(layout)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        if demo.header.source == crate::planner::DAGGER_SOURCE {
            continue;
        }
        if demo.header.decisions_only || demo.header.coalitions != 1 {
            return Err(format!(
                "{}: demo starts replay every step of one coalition; this demo {}",
                path.display(),
                if demo.header.decisions_only {
                    "stores only the decision steps"
                } else {
                    "holds several coalitions"
                }
            ));
        }
        demo.steps.truncate(left);
        left -= demo.steps.len();
        for &(index, seed) in &demo.episodes {
            let actions: Vec<Action> = demo
                .steps
                .iter()
                .filter(|s| s.episode == index)
                .map(|s| s.action)
                .collect();
            episodes.push((seed, actions));
        }
    }
    DemoStarts::new(episodes).ok_or_else(|| {
        "demo_starts needs a demo episode of at least two steps; the demos hold none".to_string()
    })
}

/// The pairs of several demo files pooled: the demonstrations first, then the DAgger
/// demos, so the discriminator reads the first `demonstrated` rows.
pub fn load_experts(paths: &[PathBuf], layout: &ObsLayout) -> Result<ExpertData, String> {
    load_experts_limited(paths, layout, None)
}

/// [`load_experts`], keeping only the first `limit` env steps of the files in the order
/// given (`None`: all of them).
pub fn load_experts_limited(
    paths: &[PathBuf],
    layout: &ObsLayout,
    limit: Option<usize>,
) -> Result<ExpertData, String> {
    let mut left = limit.unwrap_or(usize::MAX);
    let mut loaded = Vec::new();
    for path in paths {
        if left == 0 {
            break;
        }
        loaded.push(load_expert_steps(path, layout, left)?);
        left -= loaded.last().map_or(0, |(_, steps)| *steps);
    }
    let mut loaded: Vec<ExpertData> = loaded.into_iter().map(|(e, _)| e).collect();
    loaded.sort_by_key(|e| e.demonstrated == 0);
    let mut pooled = ExpertData::default();
    for e in loaded {
        pooled.obs.extend(e.obs);
        pooled.actions.extend(e.actions);
        pooled.demonstrated += e.demonstrated;
    }
    if !paths.is_empty() && pooled.demonstrated == 0 {
        return Err(format!(
            "{}: only DAgger demos given; the discriminator and the observation statistics \
             need a demo the planner drove",
            paths[0].display()
        ));
    }
    Ok(pooled)
}

fn checkpoint_meta(trainer: &Trainer, layout: &ObsLayout) -> CheckpointMeta {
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
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let kept: String = text
        .lines()
        .filter(|line| {
            serde_json::from_str::<serde_json::Value>(line)
                .ok()
                .and_then(|v| v["iteration"].as_u64())
                .is_some_and(|i| i < iteration)
        })
        .map(|line| format!("{line}\n"))
        .collect();
    if kept.len() != text.len() {
        std::fs::write(path, kept)
            .map_err(|e| format!("cannot rewrite {}: {e}", path.display()))?;
    }
    Ok(())
}

/// `dir` itself when it is a checkpoint folder (holds `meta.ron`), else `dir/checkpoint`
/// (a run folder).
pub fn checkpoint_folder(dir: &Path) -> PathBuf {
    if dir.join("meta.ron").exists() {
        dir.to_path_buf()
    } else {
        dir.join("checkpoint")
    }
}

/// A trained policy loaded for evaluation or watching.
pub struct LoadedPolicy {
    pub meta: CheckpointMeta,
    pub trainer: Trainer,
}

impl std::fmt::Debug for LoadedPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedPolicy")
            .field("model", &self.meta.algo)
            .field("iteration", &self.trainer.state.iteration)
            .finish()
    }
}

impl LoadedPolicy {
    /// Loads `<dir>` (a checkpoint folder, or a run folder holding `checkpoint/`) and checks
    /// it fits `layout`.
    pub fn load(dir: &Path, layout: &ObsLayout) -> Result<LoadedPolicy, String> {
        let dir = checkpoint_folder(dir);
        let meta = CheckpointMeta::load(&dir)?;
        let config: TrainConfig = ron::from_str(&meta.config)
            .map_err(|e| format!("{}/meta.ron: its config does not parse: {e}", dir.display()))?;
        meta.check_fits(layout, &config.policy_hidden)
            .map_err(|e| format!("{}: {e}", dir.join("meta.ron").display()))?;
        let names = layout.names();
        let trainer = Trainer::for_inference(config, &names, meta.act_dim)?
            .load_for_acting(&dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        Ok(LoadedPolicy { meta, trainer })
    }

    /// Writes what acting needs (meta, normalisation, the policy's weights; no
    /// optimizer state, value network, discriminator or PPO-CMA history) to `out`, by
    /// way of a partial folder, and checks the result loads. Returns the bytes written.
    pub fn export(&self, from: &Path, out: &Path) -> Result<u64, String> {
        let from = checkpoint_folder(from);
        let partial = out.with_extension("partial");
        if partial.exists() {
            std::fs::remove_dir_all(&partial)
                .map_err(|e| format!("cannot clear {}: {e}", partial.display()))?;
        }
        std::fs::create_dir_all(&partial)
            .map_err(|e| format!("cannot create {}: {e}", partial.display()))?;
        let mut bytes = 0;
        for name in self.trainer.acting_files() {
            bytes += std::fs::copy(from.join(name), partial.join(name))
                .map_err(|e| format!("cannot copy {}: {e}", from.join(name).display()))?;
        }
        let mut meta = self.meta.clone();
        meta.record_files(&partial)?;
        meta.save(&partial)?;
        bytes += std::fs::metadata(partial.join("meta.ron")).map_or(0, |m| m.len());
        LoadedPolicy::load(&partial, &self.meta.layout)
            .map_err(|e| format!("the exported policy does not load: {e}"))?;
        if out.exists() {
            std::fs::remove_dir_all(out)
                .map_err(|e| format!("cannot replace {}: {e}", out.display()))?;
        }
        std::fs::rename(&partial, out)
            .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
        Ok(bytes)
    }

    /// The deterministic action (the policy's mean, clipped) for one raw observation.
    pub fn action(&self, obs: &[f32]) -> Action {
        let (mean, _) = self.trainer.act(obs);
        let clipped: Vec<f32> = mean.iter().map(|m| m.clamp(-1.0, 1.0)).collect();
        action_from(&clipped)
    }

    /// An action drawn from the policy's Gaussian, clipped, as in training (and as
    /// ML-Agents runs a policy unless told to be deterministic).
    pub fn sampled_action(&self, obs: &[f32], rng: &mut Rng) -> Action {
        let (mean, var) = self.trainer.act(obs);
        let drawn: Vec<f32> = mean
            .iter()
            .zip(&var)
            .map(|(m, v)| (m + v.sqrt() * crate::learn::policy::normal(rng)).clamp(-1.0, 1.0))
            .collect();
        action_from(&drawn)
    }
}

/// Runs (or resumes) a training run; returns its summary.
pub fn train(options: &TrainOptions, stop: &AtomicBool) -> Result<TrainSummary, String> {
    let config = &options.config;
    if config.model != options.model {
        return Err(format!(
            "the config is for model {}, but --algo asks for {}",
            config.model.name(),
            options.model.name()
        ));
    }
    let layout = ObsLayout::for_scene(&options.scene);
    let expert = load_experts_limited(&options.demos, &layout, options.demo_steps)?;
    std::fs::create_dir_all(&options.out)
        .map_err(|e| format!("cannot create {}: {e}", options.out.display()))?;
    let env_seed = derive_seed(options.seed, 0xe4);
    let names = layout.names();
    let mut trainer =
        // A resumed run loads its cloned networks from the checkpoint: no second clone.
        Trainer::for_layout(config.clone(), &names, options.scene.action_len(), expert, options.seed, !options.resume && options.init_from.is_none())?;
    trainer.hide_from_discriminator(&names)?;
    if let Some(from) = options.init_from.as_ref().filter(|_| !options.resume) {
        let dir = checkpoint_folder(from);
        let meta = CheckpointMeta::load(&dir)?;
        meta.check_fits(&layout, &config.policy_hidden)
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
    let (mut trainer, mut envs) = if options.resume {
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
        meta.check_fits(&layout, &config.policy_hidden)
            .map_err(|e| format!("{}: {e}", meta_file.display()))?;
        let saved: TrainConfig = ron::from_str(&meta.config)
            .map_err(|e| format!("{}: its config does not parse: {e}", meta_file.display()))?;
        // Only the length of the run may change on resume.
        let mut same = saved.clone();
        same.total_steps = config.total_steps;
        if &same != config {
            return Err(format!(
                "{}: the checkpoint was trained with another config; resume with the same one (only total_steps may change)",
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
        (trainer, envs)
    } else {
        (
            trainer,
            WarehouseEnvs::new(
                options.scene.clone(),
                config.envs,
                env_seed,
                config.decision_period,
            ),
        )
    };
    envs.live = options.live.clone();
    if !config.demo_starts.is_off() {
        let starts = load_demo_starts(&options.demos, &layout, options.demo_steps)?;
        envs.start_from_demos(
            Arc::new(starts),
            config.demo_starts,
            trainer.state.env_steps,
        );
    }
    if config.shaping.is_on() {
        envs.shaping = Some(PathShaping::new(
            &options.scene,
            envs.layout(),
            config.shaping,
            config.gamma,
            envs.len(),
        )?);
    }
    if options.resume {
        trim_progress(
            &options.out.join("progress.jsonl"),
            trainer.state.iteration as u64,
        )?;
    }
    let mut log = crate::telemetry::TrainLog::open(options)?;
    let mut progress_file = std::fs::OpenOptions::new()
        .create(true)
        .append(options.resume)
        .write(true)
        .truncate(!options.resume)
        .open(options.out.join("progress.jsonl"))
        .map_err(|e| format!("cannot write {}/progress.jsonl: {e}", options.out.display()))?;
    let iterations = config.iterations();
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
        }
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
    }
    let checkpoint = options.out.join("checkpoint");
    if saved_at != trainer.state.iteration || !checkpoint.exists() {
        save_checkpoint(&options.out, &trainer, &envs)?;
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

/// `agvuav eval`'s answer.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct EvalReport {
    pub policy: String,
    /// Actions sampled from the policy rather than its mean.
    pub stochastic: bool,
    /// Env steps each action was held for.
    pub decision_period: u32,
    pub scene: String,
    pub episodes: usize,
    pub completion_rate: f64,
    pub completion_std: f64,
    /// Share of episodes that collected every target.
    pub completed_episodes: f64,
    pub mean_steps: f64,
    pub std_steps: f64,
    pub mean_collisions: f64,
    pub std_collisions: f64,
    pub mean_return: f64,
    pub std_return: f64,
    /// In a `Free` scene only: how much the UAV flew.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_flight: Option<FreeFlightFigures>,
    /// The episodes that did not collect every target, to look at (`watch` them, or
    /// `play --seed`): what they missed and where they ended.
    pub unfinished: Vec<UnfinishedEpisode>,
}

/// What an evaluation on a `Free` scene adds: coalition 0's airborne and free-flying steps
/// per episode, and the flight legs the planner flew per episode (0 for other drivers).
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct FreeFlightFigures {
    pub mean_airborne_steps: f64,
    /// Steps its UAV flew free of (was not carried by) its AGV, per episode.
    pub mean_free_steps: f64,
    pub flights_per_episode: f64,
}

/// One evaluation episode that did not collect every target.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct UnfinishedEpisode {
    /// Its index in the evaluation and the seed it ran from.
    pub index: usize,
    pub seed: u64,
    /// The targets it did not collect, by name.
    pub missed: Vec<String>,
    pub steps: u32,
    pub collisions: u32,
    /// Where the coalition was at the end: AGV (x, z) and the UAV's lift, metres.
    pub agv_xz: [f32; 2],
    pub uav_lift_m: f32,
}

/// One evaluation episode's figures.
struct EpisodeFigures {
    completion: f64,
    steps: f64,
    collisions: f64,
    episode_return: f64,
    /// Steps coalition 0's UAV was airborne, and flying free of its AGV.
    airborne_steps: f64,
    free_steps: f64,
    /// Flight legs the planner flew (all coalitions).
    flights: f64,
    unfinished: Option<UnfinishedEpisode>,
}

/// Who drives in an evaluation.
#[derive(Clone, Copy)]
pub enum Driver<'a> {
    /// A trained policy: its mean action, or `stochastic`, actions sampled from it.
    Policy {
        policy: &'a LoadedPolicy,
        stochastic: bool,
    },
    /// Uniform random actions in [−1, 1]³, the baseline.
    Random,
    /// The A* planner expert (privileged: it reads the true target positions), weighing
    /// flight legs by this objective in a `Free` scene.
    Planner(crate::planner::FlightObjective),
}

impl Driver<'_> {
    pub fn name(&self) -> String {
        match self {
            Driver::Policy { policy, .. } => policy.meta.algo.name().into(),
            Driver::Random => "random".into(),
            Driver::Planner(_) => "planner".into(),
        }
    }
}

/// Runs `episodes` episodes of `scene` (episode i from seed `derive_seed(seed, i)`) with
/// `driver` deciding every `decision_period` env steps and the action held in between.
pub fn evaluate(
    scene: Arc<Scene>,
    driver: Driver,
    decision_period: u32,
    episodes: usize,
    seed: u64,
) -> EvalReport {
    let targets = scene.targets.len().max(1) as f64;
    let period = decision_period.max(1);
    let free_flight = !scene.uav.mode.is_tethered();
    let results: Vec<EpisodeFigures> = (0..episodes)
        .into_par_iter()
        .map(|i| {
            let mut env = Env::new(scene.clone());
            let episode_seed = derive_seed(seed, i as u64);
            env.reset_in_place(episode_seed);
            let coalitions = env.coalitions();
            let mut rng = Rng::new(episode_seed ^ 0x5eed);
            let mut planners = match driver {
                Driver::Planner(objective) => {
                    let mut team = Planner::team(scene.clone());
                    for expert in &mut team {
                        expert.flight_objective = objective;
                    }
                    Planner::begin_team(&mut team, &mut env);
                    Some(team)
                }
                _ => None,
            };
            let (mut airborne_steps, mut free_steps) = (0u32, 0u32);
            let mut actions = vec![crate::sim::NO_ACTION; coalitions];
            for step in 0.. {
                if step % period == 0 {
                    if let Some(team) = planners.as_mut() {
                        actions = Planner::act_team(team, &mut env);
                    }
                    for (c, action) in actions.iter_mut().enumerate() {
                        let obs = env.observation_of(c);
                        *action = match driver {
                            Driver::Policy {
                                policy,
                                stochastic: true,
                            } => policy.sampled_action(obs, &mut rng),
                            Driver::Policy { policy, .. } => policy.action(obs),
                            Driver::Random => {
                                let mut a = crate::sim::NO_ACTION;
                                for v in &mut a[..scene.action_len()] {
                                    *v = rng.range_f32(-1.0, 1.0);
                                }
                                a
                            }
                            Driver::Planner(_) => *action,
                        };
                    }
                }
                let t = env.step_all_in_place(&actions)[0];
                airborne_steps += u32::from(t.info.airborne);
                if free_flight {
                    free_steps += u32::from(!env.state().uav_carried);
                }
                if t.terminated || t.truncated {
                    // With several coalitions the figures are the team's: targets, contacts
                    // and returns summed over the coalitions.
                    let team = env.episodes();
                    let collected: u32 = team.iter().map(|e| e.targets_collected).sum();
                    let collisions: u32 = team.iter().map(|e| e.collisions).sum();
                    let episode_return: f64 = team.iter().map(|e| e.episode_return).sum();
                    let steps = t.episode.step;
                    let unfinished = (!t.terminated).then(|| {
                        let state = env.state();
                        UnfinishedEpisode {
                            index: i,
                            seed: episode_seed,
                            missed: env
                                .targets()
                                .iter()
                                .zip(&scene.targets)
                                .filter(|(t, _)| !t.collected)
                                .map(|(_, spec)| spec.name.clone())
                                .collect(),
                            steps,
                            collisions,
                            agv_xz: [state.agv_position.x, state.agv_position.z],
                            uav_lift_m: state.uav_lift_m,
                        }
                    });
                    let flights = planners
                        .as_ref()
                        .map_or(0, |team| team.iter().map(|e| e.flights).sum::<u64>());
                    return EpisodeFigures {
                        completion: f64::from(collected) / targets,
                        steps: f64::from(steps),
                        collisions: f64::from(collisions),
                        episode_return,
                        airborne_steps: f64::from(airborne_steps),
                        free_steps: f64::from(free_steps),
                        flights: flights as f64,
                        unfinished,
                    };
                }
            }
            unreachable!("an episode ends at its step limit")
        })
        .collect();
    let stats = |f: &dyn Fn(&EpisodeFigures) -> f64| {
        let n = results.len().max(1) as f64;
        let mean = results.iter().map(f).sum::<f64>() / n;
        let var = results.iter().map(|r| (f(r) - mean).powi(2)).sum::<f64>() / n;
        (mean, var.sqrt())
    };
    let (completion_rate, completion_std) = stats(&|r| r.completion);
    let (mean_steps, std_steps) = stats(&|r| r.steps);
    let (mean_collisions, std_collisions) = stats(&|r| r.collisions);
    let (mean_return, std_return) = stats(&|r| r.episode_return);
    let free_flight = free_flight.then(|| FreeFlightFigures {
        mean_airborne_steps: stats(&|r| r.airborne_steps).0,
        mean_free_steps: stats(&|r| r.free_steps).0,
        flights_per_episode: stats(&|r| r.flights).0,
    });
    EvalReport {
        policy: driver.name(),
        stochastic: matches!(
            driver,
            Driver::Policy {
                stochastic: true,
                ..
            }
        ),
        decision_period: period,
        scene: scene.name.clone(),
        episodes,
        completion_rate,
        completion_std,
        completed_episodes: stats(&|r| if r.completion >= 1.0 { 1.0 } else { 0.0 }).0,
        mean_steps,
        std_steps,
        mean_collisions,
        std_collisions,
        mean_return,
        std_return,
        free_flight,
        unfinished: results.into_iter().filter_map(|r| r.unfinished).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_demo_limit_keeps_the_decisions_of_the_first_steps_only() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let scene = Scene::load(&root.join("scenes/small.ron")).unwrap();
        let layout = ObsLayout::for_scene(&scene);
        let demo = [root.join("demos/planner-small.ron")];
        let all = load_experts(&demo, &layout).unwrap();
        let first = load_experts_limited(&demo, &layout, Some(1000)).unwrap();
        // The decisions among the first 1,000 steps (about 200 at period 5), in order.
        let steps = Demo::load(&demo[0]).unwrap().steps;
        let decisions = steps[..1000].iter().filter(|s| s.step % 5 == 0).count();
        assert!((195..=205).contains(&decisions), "{decisions}");
        assert_eq!(first.actions.len(), decisions * 3);
        assert_eq!(first.demonstrated, decisions);
        assert_eq!(first.obs[..], all.obs[..first.obs.len()]);
        assert!(all.actions.len() > first.actions.len());
    }
}
