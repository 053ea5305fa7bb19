//! The shared training layer: rollouts over N envs, observation normalisation, a value
//! network and GAE, under the policy update each model composes (paper Fig. 5):
//!
//! | model | generator | reward |
//! | --- | --- | --- |
//! | `ppo` | PPO | env |
//! | `ppo-cma` | PPO-CMA | env |
//! | `bc` | behaviour cloning of the demos | — |
//! | `gail` | PPO | imitation only |
//! | `iadrl` | PPO | env + λ · imitation |
//! | `ppo-cma-gail` (proposed) | PPO-CMA | env + λ · imitation |
//!
//! The [`Trainer`] holds every piece of state an iteration changes (networks, optimizers,
//! PPO-CMA's history, normalisation, RNG), saves it all and loads it back, so a resumed run
//! continues exactly where the saved one stopped.

use super::bc::BcConfig;
use super::checkpoint::{load_trained, save_trained};
use super::gae::{GaeStep, gae, scale_by_std};
use super::gail::{Discriminator, DiscriminatorStats, GailConfig, Pairs, absorbing_bonus};
use super::nets::{Activation, Mlp, regress};
use super::updates::{Batch, CmaConfig, CmaPolicy, Policy, PpoConfig, PpoPolicy, normal};
use crate::rng::Rng;
use crate::shaping::ShapingConfig;
use crate::sim::starts::DemoStartsConfig;
use burn::optim::ModuleOptimizer;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The paper's five models, plus PPO-CMA alone (the gym check).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Model {
    Ppo,
    PpoCma,
    Bc,
    Gail,
    Iadrl,
    PpoCmaGail,
}

impl Model {
    pub fn name(self) -> &'static str {
        match self {
            Model::Ppo => "ppo",
            Model::PpoCma => "ppo-cma",
            Model::Bc => "bc",
            Model::Gail => "gail",
            Model::Iadrl => "iadrl",
            Model::PpoCmaGail => "ppo-cma-gail",
        }
    }

    /// The generator is PPO-CMA (else PPO, or BC's regression).
    pub fn uses_cma(self) -> bool {
        matches!(self, Model::PpoCma | Model::PpoCmaGail)
    }

    /// It trains a discriminator and pays the imitation reward.
    pub fn uses_gail(self) -> bool {
        matches!(self, Model::Gail | Model::Iadrl | Model::PpoCmaGail)
    }

    /// It needs demonstrations.
    pub fn needs_demos(self) -> bool {
        self == Model::Bc || self.uses_gail()
    }

    /// Weight of the environment's reward in the training reward.
    pub fn env_reward_weight(self) -> f32 {
        if self == Model::Gail { 0.0 } else { 1.0 }
    }
}

/// Every hyperparameter of a training run, loadable from RON (`configs/*.ron`); fields left
/// out keep these defaults, the paper's sizes and the references' settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Which model this config is for (`--algo` must agree).
    pub model: Model,
    /// Env steps to train for, over all envs.
    pub total_steps: u64,
    /// Env steps per iteration, over all envs (ppocma: 4,000–8,000).
    pub samples_per_iteration: usize,
    /// Env instances stepped side by side.
    pub envs: usize,
    /// Env steps each action is held for (ML-Agents' DecisionRequester period, 5 by
    /// default there): one sample per decision. Gym tasks use 1.
    pub decision_period: u32,
    /// Hidden layers of the policy's networks (paper: 3 × 512).
    pub policy_hidden: Vec<usize>,
    /// Hidden layers of the value network (paper: 3 × 512).
    pub value_hidden: Vec<usize>,
    /// Discount γ.
    pub gamma: f32,
    /// GAE's λ.
    pub gae_lambda: f32,
    /// Rewards are multiplied by this before GAE (keeps value targets near 1).
    pub reward_scale: f32,
    /// The policy's initial standard deviation, per action entry.
    pub initial_std: f32,
    /// Adam learning rate of the value network.
    pub value_learning_rate: f64,
    /// Value minibatch updates per iteration.
    pub value_updates_per_iteration: usize,
    /// Rounds the value updates are split into, each on λ-returns recomputed with the
    /// refitted critic (PPO-CMA trains the critic before computing advantages).
    pub value_rounds: usize,
    /// Value minibatch size.
    pub value_minibatch: usize,
    /// Iterations between checkpoints (one is always written at the end).
    pub checkpoint_every: usize,
    /// Behaviour-cloning pretraining of the policy mean on the demos before the first
    /// iteration, in minibatch steps (`bc.minibatch`, `bc.learning_rate`); 0 is the
    /// paper's setup (no pretraining). Models with demos only.
    pub bc_pretrain_updates: usize,
    /// PPO-CMA's update (models `ppo-cma`, `ppo-cma-gail`).
    pub cma: CmaConfig,
    /// PPO's update (models `ppo`, `gail`, `iadrl`).
    pub ppo: PpoConfig,
    /// The discriminator and the imitation reward (models `gail`, `iadrl`, `ppo-cma-gail`).
    pub gail: GailConfig,
    /// Behaviour cloning (model `bc`).
    pub bc: BcConfig,
    /// Observation entries (by layout name, e.g. `"episode/progress"`) that no network
    /// sees: they are normalised to 0 for the policy, the critic and the discriminator.
    /// Empty by default (the paper's agent sees everything).
    pub hidden_observations: Vec<String>,
    /// Every network's hidden-layer nonlinearity (policy, critic, discriminator): `Tanh`
    /// (default) or `LeakyRelu` (ppocma's, slope 0.1, faster here).
    pub activation: Activation,
    /// Adds, for each target, features derived from its `target/<name>/dx`, `dz` and
    /// `collected` entries: the unit direction of its horizontal offset and the log of its
    /// horizontal distance ([`TargetFeatures`]). Every network reads them after the
    /// observation. Off by default (the paper's agent reads the observation as it is).
    pub target_directions: bool,
    /// Potential-based reward shaping on the path distance to the nearest target
    /// ([`crate::shaping`]); off by default and in `configs/paper/` (not the paper's
    /// reward). Not written when off, so configs without it read and print as before.
    #[serde(skip_serializing_if = "ShapingConfig::is_off")]
    pub shaping: ShapingConfig,
    /// A share of episodes starts from states of the demos ([`crate::sim::starts`]),
    /// fading over `fade_steps`; off by default and in `configs/paper/`. Not written when
    /// off.
    #[serde(skip_serializing_if = "DemoStartsConfig::is_off")]
    pub demo_starts: DemoStartsConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig::for_model(Model::PpoCmaGail)
    }
}

impl TrainConfig {
    /// The paper's setup for `model`.
    pub fn for_model(model: Model) -> Self {
        let samples = 4096;
        let minibatch = 512;
        TrainConfig {
            model,
            total_steps: 5_000_000,
            samples_per_iteration: samples,
            envs: 16,
            decision_period: 5,
            policy_hidden: vec![512, 512, 512],
            value_hidden: vec![512, 512, 512],
            gamma: 0.99,
            gae_lambda: 0.95,
            reward_scale: 0.01,
            initial_std: 1.0,
            value_learning_rate: 1e-3,
            value_updates_per_iteration: 200,
            value_rounds: 4,
            value_minibatch: minibatch,
            checkpoint_every: 10,
            bc_pretrain_updates: 0,
            hidden_observations: Vec::new(),
            activation: Activation::Tanh,
            target_directions: false,
            shaping: ShapingConfig::default(),
            demo_starts: DemoStartsConfig::default(),
            cma: CmaConfig::default(),
            ppo: PpoConfig {
                // PPO's usual 10 epochs of minibatches over the samples.
                updates_per_iteration: 10 * samples / minibatch,
                ..PpoConfig::default()
            },
            gail: GailConfig {
                // Pure GAIL learns from the imitation reward alone, at full weight.
                strength: if model == Model::Gail { 1.0 } else { 0.1 },
                ..GailConfig::default()
            },
            bc: BcConfig::default(),
        }
    }

    /// Reads a RON config; errors name the file and line.
    pub fn load(path: &Path) -> Result<TrainConfig, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let config: TrainConfig = ron::from_str(&text)
            .map_err(|e| format!("{}:{}: {}", path.display(), e.span.start.line, e.code))?;
        config
            .validate()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(config)
    }

    pub fn to_ron(&self) -> String {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .expect("a config serialises")
    }

    /// Iterations `total_steps` takes (each of `samples_per_iteration` decisions).
    /// The widest hidden layer of the policy and value networks (which decides where the
    /// updates run, [`crate::learn::on_learner_threads`]).
    pub fn widest_layer(&self) -> usize {
        self.policy_hidden
            .iter()
            .chain(&self.value_hidden)
            .copied()
            .max()
            .unwrap_or(0)
    }

    pub fn iterations(&self) -> usize {
        let per_iteration =
            self.samples_per_iteration.max(1) * self.decision_period.max(1) as usize;
        (self.total_steps as usize).div_ceil(per_iteration)
    }

    /// Sanity of the numbers, as sentences: counts at least 1 and below limits that keep
    /// a damaged or mistyped file from asking for terabytes, rates and scales finite and
    /// in range.
    pub fn validate(&self) -> Result<(), String> {
        const MANY: usize = 1 << 24;
        let counts = [
            ("samples_per_iteration", self.samples_per_iteration, MANY),
            ("envs", self.envs, 4096),
            ("decision_period", self.decision_period as usize, 10_000),
            ("value_minibatch", self.value_minibatch, MANY),
            ("value_rounds", self.value_rounds, 1000),
            ("checkpoint_every", self.checkpoint_every, MANY),
            ("cma.minibatch", self.cma.minibatch, MANY),
            ("cma.history", self.cma.history, 1000),
            ("ppo.minibatch", self.ppo.minibatch, MANY),
            ("gail.minibatch", self.gail.minibatch, MANY),
            ("bc.minibatch", self.bc.minibatch, MANY),
        ];
        for (name, v, most) in counts {
            if v == 0 || v > most {
                return Err(format!("{name} must be between 1 and {most}, not {v}"));
            }
        }
        let updates = [
            (
                "value_updates_per_iteration",
                self.value_updates_per_iteration,
            ),
            ("bc_pretrain_updates", self.bc_pretrain_updates),
            ("cma.updates_per_iteration", self.cma.updates_per_iteration),
            ("ppo.updates_per_iteration", self.ppo.updates_per_iteration),
            (
                "gail.updates_per_iteration",
                self.gail.updates_per_iteration,
            ),
            ("bc.updates", self.bc.updates),
        ];
        for (name, v) in updates {
            if v > 100 * MANY {
                return Err(format!("{name} must be at most {}, not {v}", 100 * MANY));
            }
        }
        for (name, layers) in [
            ("policy_hidden", &self.policy_hidden),
            ("value_hidden", &self.value_hidden),
            ("gail.hidden", &self.gail.hidden),
        ] {
            if layers.len() > 16 || layers.iter().any(|&n| n == 0 || n > 65_536) {
                return Err(format!(
                    "{name} must be at most 16 layers of 1 to 65,536 units, not {layers:?}"
                ));
            }
        }
        if self.total_steps > 1 << 50 {
            return Err(format!(
                "total_steps must be at most 2^50, not {}",
                self.total_steps
            ));
        }
        if !(0.0..1.0).contains(&self.gamma) {
            return Err(format!("gamma must be in [0, 1), not {}", self.gamma));
        }
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return Err(format!(
                "gae_lambda must be in [0, 1], not {}",
                self.gae_lambda
            ));
        }
        let rates = [
            ("value_learning_rate", self.value_learning_rate),
            ("cma.learning_rate", self.cma.learning_rate),
            ("ppo.learning_rate", self.ppo.learning_rate),
            ("gail.learning_rate", self.gail.learning_rate),
            ("bc.learning_rate", self.bc.learning_rate),
        ];
        for (name, v) in rates {
            if !(v > 0.0 && v <= 1.0) {
                return Err(format!("{name} must be in (0, 1], not {v}"));
            }
        }
        let positive = [
            ("reward_scale", self.reward_scale),
            ("initial_std", self.initial_std),
            ("cma.min_std", self.cma.min_std),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, not {v}"));
            }
        }
        let not_negative = [
            ("gail.strength", self.gail.strength),
            ("gail.gradient_penalty", self.gail.gradient_penalty),
            ("bc.rollout_std", self.bc.rollout_std),
            ("bc.auxiliary_strength", self.bc.auxiliary_strength),
            ("ppo.entropy", self.ppo.entropy),
            ("shaping.per_m", self.shaping.per_m),
        ];
        if !(0.0..=1.0).contains(&self.demo_starts.share) {
            return Err(format!(
                "demo_starts.share is a share of episodes, in [0, 1], not {}",
                self.demo_starts.share
            ));
        }
        if !self.demo_starts.is_off() && !self.model.needs_demos() {
            return Err(format!(
                "demo_starts needs demos, which model {} does not read",
                self.model.name()
            ));
        }
        for (name, v) in not_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be zero or positive, not {v}"));
            }
        }
        if self.shaping.is_on() && self.model.env_reward_weight() == 0.0 {
            return Err(format!(
                "shaping adds to the environment's reward, which model {} does not train on",
                self.model.name()
            ));
        }
        if let Some(clip) = self.ppo.clip
            && !(clip.is_finite() && clip > 0.0)
        {
            return Err(format!("ppo.clip must be a positive number, not {clip}"));
        }
        Ok(())
    }
}

/// Where one target's entries sit in the observation, for [`TargetFeatures`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetEntries {
    pub dx: usize,
    pub dz: usize,
    pub collected: usize,
}

/// Features derived from the observation's target entries (`target_directions`).
///
/// The observation gives a target's offset over the floor's size, so on the 50 m paper
/// scene the 0.75 m pick-up radius is 0.015 of a unit and a target 5 m away differs from
/// one under the AGV by 0.1, next to 200 ray entries of order 1: a network fitted to the
/// planner's labels took "stopped 5 m short of the target" for "cruising with the target
/// elsewhere" (their nearest demo states, docs/training.md) and stalled there.
/// Per target these add `dir_x`, `dir_z` (the offset over its length) and `ln(r + 10⁻³)`
/// of the length `r` in floor units, which resolve every scale from millimetres to the
/// whole floor. A collected target reads `(0, 0, 0)`: no direction, as far as the floor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetFeatures {
    pub targets: Vec<TargetEntries>,
}

impl TargetFeatures {
    /// Features per target.
    pub const PER_TARGET: usize = 3;

    /// The features `config.target_directions` asks for, on entries `names`.
    pub fn for_config(config: &TrainConfig, names: &[String]) -> Result<TargetFeatures, String> {
        if config.target_directions {
            TargetFeatures::for_names(names)
        } else {
            Ok(TargetFeatures::default())
        }
    }

    /// Finds every `target/<name>/dx` with its `dz` and `collected` among `names`.
    pub fn for_names(names: &[String]) -> Result<TargetFeatures, String> {
        let find = |name: String| {
            names
                .iter()
                .position(|n| *n == name)
                .ok_or_else(|| format!("target_directions: the observation has no entry {name:?}"))
        };
        let mut targets = Vec::new();
        for (dx, name) in names.iter().enumerate() {
            if let Some(target) = name
                .strip_prefix("target/")
                .and_then(|rest| rest.strip_suffix("/dx"))
            {
                targets.push(TargetEntries {
                    dx,
                    dz: find(format!("target/{target}/dz"))?,
                    collected: find(format!("target/{target}/collected"))?,
                });
            }
        }
        if targets.is_empty() {
            return Err("target_directions: the observation has no target/<name>/dx entry".into());
        }
        Ok(TargetFeatures { targets })
    }

    /// Entries added after the observation.
    pub fn len(&self) -> usize {
        self.targets.len() * Self::PER_TARGET
    }

    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Appends the features of the raw observation `raw` to `out`.
    pub fn append(&self, raw: &[f32], out: &mut Vec<f32>) {
        for t in &self.targets {
            let (dx, dz) = (raw[t.dx], raw[t.dz]);
            let r = (dx * dx + dz * dz).sqrt();
            if raw[t.collected] > 0.5 || !r.is_finite() {
                out.extend_from_slice(&[0.0, 0.0, 0.0]);
            } else if r < 1e-6 {
                out.extend_from_slice(&[0.0, 0.0, (r + 1e-3).ln()]);
            } else {
                out.extend_from_slice(&[dx / r, dz / r, (r + 1e-3).ln()]);
            }
        }
    }
}

/// Running mean and variance of the networks' inputs (Welford), used to normalise them:
/// the observation's entries, then the [`TargetFeatures`] derived from them, if any.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    pub count: f64,
    pub mean: Vec<f64>,
    pub m2: Vec<f64>,
    /// Entries no network sees (`hidden_observations`): normalised to 0.
    #[serde(default)]
    pub hidden: Vec<usize>,
    /// Features derived from each raw observation and appended to it.
    #[serde(default)]
    pub derived: TargetFeatures,
}

impl RunningNorm {
    /// A normaliser of `dim` raw entries and no derived features.
    pub fn new(dim: usize) -> Self {
        RunningNorm::with_features(dim, TargetFeatures::default())
    }

    /// A normaliser of `dim` raw entries followed by `derived`'s features.
    pub fn with_features(dim: usize, derived: TargetFeatures) -> Self {
        let width = dim + derived.len();
        RunningNorm {
            count: 0.0,
            mean: vec![0.0; width],
            m2: vec![0.0; width],
            hidden: Vec::new(),
            derived,
        }
    }

    /// Entries of a raw observation.
    pub fn raw_dim(&self) -> usize {
        self.mean.len().saturating_sub(self.derived.len())
    }

    /// Entries of a network input: the raw observation's and the derived ones.
    pub fn input_dim(&self) -> usize {
        self.mean.len()
    }

    /// The raw observation `x` with its derived features appended.
    fn inputs<'a>(&self, x: &'a [f32]) -> std::borrow::Cow<'a, [f32]> {
        if self.derived.is_empty() {
            return std::borrow::Cow::Borrowed(x);
        }
        let mut row = Vec::with_capacity(self.mean.len());
        row.extend_from_slice(x);
        self.derived.append(x, &mut row);
        std::borrow::Cow::Owned(row)
    }

    pub fn update(&mut self, x: &[f32]) {
        if self.derived.is_empty() {
            self.accumulate(x);
        } else {
            let row = self.inputs(x).into_owned();
            self.accumulate(&row);
        }
    }

    fn accumulate(&mut self, x: &[f32]) {
        self.count += 1.0;
        for (i, v) in x.iter().enumerate() {
            let d = f64::from(*v) - self.mean[i];
            self.mean[i] += d / self.count;
            self.m2[i] += d * (f64::from(*v) - self.mean[i]);
        }
    }

    /// `(x − mean) / std` of the raw observation `x` and its derived features, clipped
    /// to ±5.
    pub fn normalize(&self, x: &[f32]) -> Vec<f32> {
        self.inputs(x)
            .iter()
            .enumerate()
            .map(|(i, v)| {
                if self.hidden.contains(&i) {
                    return 0.0;
                }
                let var = if self.count > 1.0 {
                    self.m2[i] / self.count
                } else {
                    1.0
                };
                ((f64::from(*v) - self.mean[i]) / var.sqrt().max(1e-4)).clamp(-5.0, 5.0) as f32
            })
            .collect()
    }

    /// [`RunningNorm::normalize`] of every row of `rows` (raw, [`RunningNorm::raw_dim`]
    /// wide).
    pub fn normalize_rows(&self, rows: &[f32]) -> Vec<f32> {
        rows.chunks(self.raw_dim().max(1))
            .flat_map(|r| self.normalize(r))
            .collect()
    }
}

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

/// One iteration's outcome.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IterationReport {
    pub iteration: usize,
    pub env_steps: u64,
    /// Samples (decisions) this iteration took.
    pub samples: usize,
    pub episodes_total: u64,
    /// Episodes that ended in this iteration.
    pub episodes: Vec<EpisodeEnd>,
    /// Mean env return of those episodes (NaN if none).
    pub mean_episode_return: f32,
    /// The policy's exploration std per action entry (mean over the iteration's states).
    pub policy_std: Vec<f32>,
    /// Each network's last minibatch loss: `value`, `policy`/`policy_mean`/
    /// `policy_variance`, `discriminator`, `bc`.
    pub losses: Vec<(String, f32)>,
    pub discriminator: Option<DiscriminatorStats>,
    /// Mean imitation reward `−log(1 − D)` on the policy's and on the expert's pairs.
    pub imitation_reward: Option<(f32, f32)>,
    /// What makes a failing run visible: advantages, clipping, the critic.
    pub diagnostics: Diagnostics,
    /// Wall seconds of the rollout and of the updates.
    pub rollout_seconds: f64,
    pub update_seconds: f64,
}

/// An iteration's health figures (`progress.jsonl`, Rerun `diagnostics/*`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Diagnostics {
    /// Share of samples with a positive advantage (PPO-CMA learns its mean from these).
    pub positive_advantages: Option<f32>,
    /// Share of sampled action entries outside [−1, 1] (executed clipped).
    pub clipped_actions: f32,
    /// Share of the policy's mean entries with |μ| ≥ 0.99 (at the bound).
    pub saturated_means: f32,
    /// The critic's explained variance of the λ-returns after its fit,
    /// `1 − Var(R − V) / Var(R)` (1 is perfect, ≤ 0 no better than a constant).
    pub explained_variance: Option<f32>,
}

/// The rollout's share of clipped actions and saturated means.
struct RolloutDiagnostics {
    clipped_actions: f32,
    saturated_means: f32,
}

impl RolloutDiagnostics {
    fn of(sampled: &[f32], means: &[f32]) -> Self {
        let share = |v: &[f32], f: &dyn Fn(f32) -> bool| {
            v.iter().filter(|x| f(**x)).count() as f32 / v.len().max(1) as f32
        };
        RolloutDiagnostics {
            clipped_actions: share(sampled, &|a| a.abs() > 1.0),
            saturated_means: share(means, &|m| m.abs() >= 0.99),
        }
    }
}

/// The BC auxiliary's strength factor after `env_steps`: 1 fading linearly to 0 at
/// `over` steps (ML-Agents' linear schedule); constant 1 when `over` is 0.
pub fn auxiliary_fade(env_steps: u64, over: u64) -> f64 {
    if over == 0 {
        1.0
    } else {
        (1.0 - env_steps as f64 / over as f64).max(0.0)
    }
}

/// `1 − Var(A) / Var(R)` with `A = R − V` the advantages and `R` the λ-returns.
pub fn explained_variance_of(advantages: &[f32], returns: &[f32]) -> f32 {
    let var = |v: &[f32]| {
        let n = v.len().max(1) as f64;
        let mean = v.iter().map(|x| f64::from(*x)).sum::<f64>() / n;
        v.iter()
            .map(|x| (f64::from(*x) - mean).powi(2))
            .sum::<f64>()
            / n
    };
    let total = var(returns);
    if total <= 0.0 {
        return 0.0;
    }
    (1.0 - var(advantages) / total) as f32
}

/// What a checkpoint's `trainer.ron` holds besides the networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerState {
    pub iteration: usize,
    pub env_steps: u64,
    pub episodes: u64,
    pub norm: RunningNorm,
    pub rng: Rng,
}

/// One iteration's rollout as GAE reads it: sample `t·envs + e` is env `e`'s step `t`;
/// `ends` holds (terminated, truncated, index into `final_obs`) per sample.
#[derive(Clone, Copy)]
struct Samples<'a> {
    obs: &'a [f32],
    after_last: &'a [f32],
    final_obs: &'a [f32],
    rewards: &'a [f32],
    ends: &'a [(bool, bool, Option<usize>)],
    horizon: usize,
    envs: usize,
}

/// A model being trained: everything an iteration reads and writes.
pub struct Trainer {
    pub config: TrainConfig,
    obs_dim: usize,
    act_dim: usize,
    pub policy: Policy,
    /// Entries of a network input: the observation's and any derived ones.
    input_dim: usize,
    value: Mlp,
    value_optim: ModuleOptimizer,
    discriminator: Option<Discriminator>,
    bc_optim: Option<ModuleOptimizer>,
    expert: ExpertData,
    pub state: TrainerState,
}

impl Trainer {
    /// Fresh networks for `config.model` on `obs_dim → act_dim`. Models that imitate take
    /// the demonstration pairs; their observations seed the normalisation.
    pub fn new(
        config: TrainConfig,
        obs_dim: usize,
        act_dim: usize,
        expert: ExpertData,
        seed: u64,
    ) -> Result<Trainer, String> {
        if !config.hidden_observations.is_empty() || config.target_directions {
            return Err(
                "hidden_observations and target_directions name layout entries: build the \
                 trainer with Trainer::for_layout"
                    .into(),
            );
        }
        Trainer::build(
            config,
            obs_dim,
            act_dim,
            expert,
            seed,
            true,
            Vec::new(),
            TargetFeatures::default(),
            true,
        )
    }

    /// [`Trainer::new`] for observations with these entry `names`, which resolve the
    /// config's `hidden_observations`; an unknown name is an error.
    /// `pretrain`: run `bc_pretrain_updates` of behaviour cloning now (a new run); false
    /// for a trainer that a checkpoint is about to be loaded into (`--resume`).
    pub fn for_layout(
        config: TrainConfig,
        names: &[String],
        act_dim: usize,
        expert: ExpertData,
        seed: u64,
        pretrain: bool,
    ) -> Result<Trainer, String> {
        let hidden = config
            .hidden_observations
            .iter()
            .map(|hidden| {
                names.iter().position(|n| n == hidden).ok_or_else(|| {
                    format!(
                        "hidden_observations names {hidden:?}, which is not an observation entry"
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let derived = TargetFeatures::for_config(&config, names)?;
        Trainer::build(
            config,
            names.len(),
            act_dim,
            expert,
            seed,
            true,
            hidden,
            derived,
            pretrain,
        )
    }

    /// A trainer to load a checkpoint into and act with, on observations with these entry
    /// `names`: no demonstrations needed.
    pub fn for_inference(
        config: TrainConfig,
        names: &[String],
        act_dim: usize,
    ) -> Result<Trainer, String> {
        let derived = TargetFeatures::for_config(&config, names)?;
        Trainer::build(
            config,
            names.len(),
            act_dim,
            ExpertData::default(),
            0,
            false,
            Vec::new(),
            derived,
            false,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn build(
        config: TrainConfig,
        obs_dim: usize,
        act_dim: usize,
        expert: ExpertData,
        seed: u64,
        require_demos: bool,
        hidden_entries: Vec<usize>,
        derived: TargetFeatures,
        pretrain: bool,
    ) -> Result<Trainer, String> {
        config.validate()?;
        let model = config.model;
        if require_demos && model.needs_demos() && expert.actions.is_empty() {
            return Err(format!(
                "the {} model learns from demonstrations: pass --demos FILE",
                model.name()
            ));
        }
        let device = super::device();
        let mut norm = RunningNorm::with_features(obs_dim, derived);
        norm.hidden = hidden_entries;
        for row in expert.obs.chunks(obs_dim) {
            norm.update(row);
        }
        let (d, k, hidden) = (norm.input_dim(), act_dim, &config.policy_hidden);
        let mut init = Rng::new(crate::rng::derive_seed(seed, 0x1417));
        let act = config.activation;
        let mean_net = Mlp::new(d, hidden, k, &mut init, &device)
            .with_activation(act)
            .with_output(&vec![0.0; k], &device);
        let policy = if model.uses_cma() {
            let var_net = Mlp::new(d, hidden, k, &mut init, &device).with_activation(act);
            Policy::Cma(Box::new(
                CmaPolicy::new(mean_net, var_net, 1.0, config.cma.clone(), &device)
                    .starting_at(&vec![0.0; k], config.initial_std),
            ))
        } else {
            let std = if model == Model::Bc {
                config.bc.rollout_std
            } else {
                config.initial_std
            };
            Policy::Ppo(Box::new(PpoPolicy::new(
                mean_net,
                &vec![std; k],
                config.ppo.clone(),
                &device,
            )))
        };
        let discriminator = model.uses_gail().then(|| {
            Discriminator::new(d, k, config.gail.clone(), &mut init, &device).with_activation(act)
        });
        let clone_first = pretrain && require_demos && model.needs_demos();
        let pretrain_updates = config.bc_pretrain_updates;
        let mut trainer = Trainer {
            value: Mlp::new(d, &config.value_hidden, 1, &mut init, &device).with_activation(act),
            value_optim: crate::learn::adam::adam(),
            bc_optim: (model == Model::Bc).then(crate::learn::adam::adam),
            discriminator,
            policy,
            expert,
            obs_dim,
            input_dim: d,
            act_dim: k,
            state: TrainerState {
                iteration: 0,
                env_steps: 0,
                episodes: 0,
                norm,
                rng: Rng::new(seed),
            },
            config,
        };
        if clone_first && pretrain_updates > 0 {
            trainer.clone_demos(pretrain_updates)?;
        }
        Ok(trainer)
    }

    /// `updates` minibatch steps of behaviour cloning on the demos, from the policy as it
    /// is (`bc.minibatch`, `bc.learning_rate`, the current normalisation).
    pub fn clone_demos(&mut self, updates: usize) -> Result<(), String> {
        if self.expert.actions.is_empty() {
            return Err("behaviour cloning needs demos (--demos)".into());
        }
        let x = self.state.norm.normalize_rows(&self.expert.obs);
        let widest = self.config.widest_layer();
        let (bc, state) = (&self.config.bc, &mut self.state);
        let policy = &mut self.policy;
        super::on_learner_threads(widest, || {
            policy.clone_behaviour(
                &x,
                &self.expert.actions,
                bc.minibatch,
                updates,
                bc.learning_rate,
                &mut state.rng,
            )
        });
        Ok(())
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Resolves `gail.unseen` against the observation entries' `names` and hides those
    /// entries from the discriminator; an unknown name is an error.
    pub fn hide_from_discriminator(&mut self, names: &[String]) -> Result<(), String> {
        let Some(disc) = self.discriminator.as_mut() else {
            return Ok(());
        };
        let indices = self
            .config
            .gail
            .unseen
            .iter()
            .map(|unseen| {
                names.iter().position(|n| n == unseen).ok_or_else(|| {
                    format!("gail.unseen names {unseen:?}, which is not an observation entry")
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        disc.mask_entries(&indices);
        Ok(())
    }

    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// The policy's mean and variance for raw observations (normalised here).
    pub fn act(&self, raw_obs: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let n = raw_obs.len() / self.obs_dim;
        self.policy
            .mean_var(&self.state.norm.normalize_rows(raw_obs), n)
    }

    /// The value estimate (in the training reward's scale) of raw observations.
    pub fn value_of(&self, raw_obs: &[f32]) -> Vec<f32> {
        let x = self.state.norm.normalize_rows(raw_obs);
        self.values_normalized(&x)
    }

    fn values_normalized(&self, x: &[f32]) -> Vec<f32> {
        self.value.infer(x, x.len() / self.input_dim)
    }

    /// One iteration: roll the policy out for `samples_per_iteration` steps over `envs`,
    /// then update the discriminator, the critic and the policy.
    pub fn iterate(&mut self, envs: &mut dyn Envs) -> IterationReport {
        let start = std::time::Instant::now();
        let (d, k, m_envs) = (self.obs_dim, self.act_dim, envs.len());
        // A network input is wider than an observation by the derived features, if any.
        let input_width = self.input_dim;
        let config = self.config.clone();
        let horizon = config.samples_per_iteration.div_ceil(m_envs);
        let n = horizon * m_envs;
        // Sample i = t·M + e is env e's step t.
        let mut raw_obs = Vec::with_capacity(n * d);
        let mut actions = Vec::with_capacity(n * k);
        let mut executed = Vec::with_capacity(n * k);
        let mut env_rewards = Vec::with_capacity(n);
        let mut ends: Vec<(bool, bool, Option<usize>)> = Vec::with_capacity(n);
        let mut raw_final_obs: Vec<f32> = Vec::new();
        let mut episodes = Vec::new();
        let mut means = Vec::with_capacity(n * k);
        let mut vars = Vec::with_capacity(n * k);
        for _ in 0..horizon {
            let raw = envs.observations().to_vec();
            let o = self.state.norm.normalize_rows(&raw);
            let (mean, var) = self.policy.mean_var(&o, m_envs);
            let sampled: Vec<f32> = (0..m_envs * k)
                .map(|i| mean[i] + var[i].sqrt() * normal(&mut self.state.rng))
                .collect();
            let clipped: Vec<f32> = sampled.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
            let outcomes = envs.step(&clipped);
            for row in raw.chunks(d) {
                self.state.norm.update(row);
            }
            for outcome in outcomes {
                self.state.env_steps += u64::from(outcome.steps);
                env_rewards.push(outcome.reward);
                match &outcome.final_obs {
                    Some(f) => {
                        ends.push((
                            outcome.terminated,
                            outcome.truncated,
                            Some(raw_final_obs.len() / d),
                        ));
                        raw_final_obs.extend_from_slice(f);
                    }
                    None => ends.push((false, false, None)),
                }
                if let Some(mut end) = outcome.ended {
                    end.at_step = self.state.env_steps;
                    end.index = self.state.episodes;
                    self.state.episodes += 1;
                    episodes.push(end);
                }
            }
            raw_obs.extend_from_slice(&raw);
            actions.extend_from_slice(&sampled);
            executed.extend_from_slice(&clipped);
            means.extend_from_slice(&mean);
            vars.extend_from_slice(&var);
        }
        // The updates see every state through the normaliser as it is now, after the
        // rollout (ppocma scales the iteration's states once, after updating its scaler).
        let obs = self.state.norm.normalize_rows(&raw_obs);
        let final_obs = self.state.norm.normalize_rows(&raw_final_obs);
        let after_last = self.state.norm.normalize_rows(envs.observations());
        let diagnostics_rollout = RolloutDiagnostics::of(&actions, &means);
        let rollout_seconds = start.elapsed().as_secs_f64();
        // The updates run where networks of this size train fastest (see learn::on_learner_threads).
        let widest = config.widest_layer();
        let report = super::on_learner_threads(widest, || {
            let start = std::time::Instant::now();

            let mut losses: Vec<(String, f32)> = Vec::new();
            let (mut explained_variance, mut positive_advantages) = (None, None);
            let mut discriminator_stats = None;
            let mut imitation_means = None;
            // The training reward of every sample.
            let env_weight = config.model.env_reward_weight();
            let mut rewards: Vec<f32> = env_rewards.iter().map(|r| env_weight * r).collect();
            // The demos through today's normaliser: the discriminator, BC and the BC
            // auxiliary all read them, and the normaliser does not move until the next rollout.
            let expert_obs = if config.model.needs_demos() {
                self.state.norm.normalize_rows(&self.expert.obs)
            } else {
                Vec::new()
            };
            if let Some(disc) = self.discriminator.as_mut() {
                let rows = self.expert.demonstrated;
                let expert = Pairs {
                    obs: &expert_obs[..rows * input_width],
                    actions: &self.expert.actions[..rows * k],
                };
                let policy_pairs = Pairs {
                    obs: &obs,
                    actions: &executed,
                };
                // The iteration's imitation reward comes from the discriminator as it was
                // before this iteration's update (ML-Agents evaluates the reward signals when
                // it processes the trajectory, then updates them).
                let imitation = disc.imitation_reward(policy_pairs);
                let expert_reward = disc.imitation_reward(expert);
                let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
                let (policy_mean, expert_mean) = (mean(&imitation), mean(&expert_reward));
                imitation_means = Some((policy_mean, expert_mean));
                let stats = disc.update(expert, policy_pairs, &mut self.state.rng);
                losses.push(("discriminator".into(), stats.loss));
                discriminator_stats = Some(stats);
                let strength = config.gail.strength;
                for (i, r) in rewards.iter_mut().enumerate() {
                    *r += strength * imitation[i];
                    if config.gail.absorbing_terminal && ends[i].0 {
                        *r += absorbing_bonus(expert_mean, strength, config.gamma);
                    }
                }
            }
            for r in &mut rewards {
                *r *= config.reward_scale;
            }

            let mut policy_std = vec![0.0; k];
            for (t, v) in vars.iter().enumerate() {
                policy_std[t % k] += v.sqrt() / n as f32;
            }
            if config.model == Model::Bc {
                let Policy::Ppo(p) = &mut self.policy else {
                    unreachable!("BC clones into a PPO-shaped policy")
                };
                let pairs = self.expert.actions.len() / k;
                let optim = self.bc_optim.as_mut().expect("BC has its optimizer");
                let (mean, loss) = regress(
                    p.policy.mean.clone(),
                    optim,
                    &expert_obs,
                    &self.expert.actions,
                    pairs,
                    config.bc.minibatch,
                    config.bc.updates,
                    config.bc.learning_rate,
                    &mut self.state.rng,
                );
                p.policy.mean = mean;
                losses.push(("bc".into(), loss));
            } else {
                // PPO-CMA's order (its Algorithm 1): fit the critic on this iteration's
                // λ-returns first, in rounds on refreshed targets, then compute the advantages
                // with it. A stale critic biases the advantages, and PPO-CMA, which learns from
                // the positive ones, then sees almost none.
                let samples = Samples {
                    obs: &obs,
                    after_last: &after_last,
                    final_obs: &final_obs,
                    rewards: &rewards,
                    ends: &ends,
                    horizon,
                    envs: m_envs,
                };
                let rounds = config.value_rounds.max(1);
                let mut value_loss = f32::NAN;
                for _ in 0..rounds {
                    let (_, returns) = self.advantages(&samples);
                    (self.value, value_loss) = regress(
                        self.value.clone(),
                        &mut self.value_optim,
                        &obs,
                        &returns,
                        n,
                        config.value_minibatch,
                        config.value_updates_per_iteration / rounds,
                        config.value_learning_rate,
                        &mut self.state.rng,
                    );
                }
                losses.push(("value".into(), value_loss));
                let (mut advantages, returns) = self.advantages(&samples);
                explained_variance = Some(explained_variance_of(&advantages, &returns));
                positive_advantages =
                    Some(advantages.iter().filter(|a| **a > 0.0).count() as f32 / n.max(1) as f32);
                scale_by_std(&mut advantages, 1e-8);
                let batch = Batch {
                    obs_dim: d,
                    act_dim: k,
                    obs: raw_obs,
                    actions,
                    executed,
                    advantages,
                    old_mean: means,
                    old_var: vars,
                };
                let norm = &self.state.norm;
                let normalize = |rows: &[f32]| norm.normalize_rows(rows);
                for (name, loss) in self.policy.update(&batch, &normalize, &mut self.state.rng) {
                    losses.push((name.into(), loss));
                }
                if let Some(loss) = self.behavioural_cloning_auxiliary(&expert_obs) {
                    losses.push(("bc_auxiliary".into(), loss));
                }
            }
            IterationReport {
                iteration: self.state.iteration,
                env_steps: self.state.env_steps,
                samples: n,
                episodes_total: self.state.episodes,
                mean_episode_return: if episodes.is_empty() {
                    f32::NAN
                } else {
                    (episodes.iter().map(|e| e.env_return).sum::<f64>() / episodes.len() as f64)
                        as f32
                },
                episodes,
                policy_std,
                losses,
                discriminator: discriminator_stats,
                imitation_reward: imitation_means,
                diagnostics: Diagnostics {
                    positive_advantages,
                    clipped_actions: diagnostics_rollout.clipped_actions,
                    saturated_means: diagnostics_rollout.saturated_means,
                    explained_variance,
                },
                rollout_seconds,
                update_seconds: start.elapsed().as_secs_f64(),
            }
        });
        self.state.iteration += 1;
        report
    }

    /// ML-Agents' `behavioral_cloning` auxiliary, for models with demos and a positive
    /// `bc.auxiliary_strength`: the policy mean regressed on the demos at the policy's
    /// learning rate times a strength that fades linearly over `bc.auxiliary_steps` env
    /// steps. Returns its loss.
    fn behavioural_cloning_auxiliary(&mut self, expert_obs: &[f32]) -> Option<f32> {
        let bc = &self.config.bc;
        if !self.config.model.needs_demos() || bc.auxiliary_strength <= 0.0 {
            return None;
        }
        let fade = auxiliary_fade(self.state.env_steps, bc.auxiliary_steps);
        if fade <= 0.0 {
            return None;
        }
        let policy_lr = match &self.policy {
            Policy::Cma(p) => p.config.learning_rate,
            Policy::Ppo(p) => p.config.learning_rate,
        };
        let lr = policy_lr * f64::from(bc.auxiliary_strength) * fade;
        Some(self.policy.clone_behaviour(
            expert_obs,
            &self.expert.actions,
            bc.minibatch,
            bc.updates,
            lr,
            &mut self.state.rng,
        ))
    }

    /// GAE advantages and λ-returns of one iteration's samples under the current critic.
    fn advantages(&self, samples: &Samples) -> (Vec<f32>, Vec<f32>) {
        let Samples {
            obs,
            after_last,
            final_obs,
            rewards,
            ends,
            horizon,
            envs: m_envs,
        } = *samples;
        let n = horizon * m_envs;
        let v = self.values_normalized(obs);
        let v_last = self.values_normalized(after_last);
        let v_final = self.values_normalized(final_obs);
        let (mut advantages, mut returns) = (vec![0.0; n], vec![0.0; n]);
        for e in 0..m_envs {
            let steps: Vec<GaeStep> = (0..horizon)
                .map(|t| {
                    let i = t * m_envs + e;
                    let (terminated, truncated, final_index) = ends[i];
                    let next_value = match final_index {
                        Some(f) => v_final[f],
                        None if t + 1 < horizon => v[i + m_envs],
                        None => v_last[e],
                    };
                    GaeStep {
                        reward: rewards[i],
                        value: v[i],
                        next_value,
                        terminated,
                        truncated,
                    }
                })
                .collect();
            let (adv, ret) = gae(&steps, self.config.gamma, self.config.gae_lambda);
            for t in 0..horizon {
                advantages[t * m_envs + e] = adv[t];
                returns[t * m_envs + e] = ret[t];
            }
        }
        (advantages, returns)
    }

    /// Writes every network, optimizer and piece of state into `dir` (`trainer.ron` last,
    /// so a folder with it is complete).
    pub fn save(&self, dir: &Path) -> Result<(), String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        self.policy.save(dir)?;
        save_trained(
            &self.value,
            &self.value_optim,
            dir,
            "value",
            "value network",
        )?;
        if let Some(disc) = &self.discriminator {
            disc.save(dir)?;
        }
        if let Some(optim) = &self.bc_optim {
            optim
                .save(dir.join("bc_adam"))
                .map_err(|e| format!("cannot save the BC optimizer: {e}"))?;
        }
        let text = ron::ser::to_string_pretty(&self.state, ron::ser::PrettyConfig::default())
            .map_err(|e| e.to_string())?;
        std::fs::write(dir.join("trainer.ron"), text)
            .map_err(|e| format!("cannot write {}/trainer.ron: {e}", dir.display()))
    }

    /// Loads what [`Trainer::save`] wrote into this trainer's (same-shaped) networks.
    pub fn load(mut self, dir: &Path) -> Result<Trainer, String> {
        self.load_state(dir)?;
        self.policy = self.policy.load(dir)?;
        (self.value, self.value_optim) =
            load_trained(self.value, self.value_optim, dir, "value", "value network")?;
        if let Some(disc) = self.discriminator.take() {
            self.discriminator = Some(disc.load(dir)?);
        }
        if let Some(optim) = self.bc_optim.take() {
            self.bc_optim = Some(
                optim
                    .load(dir.join("bc_adam.bpk"))
                    .map_err(|e| format!("the checkpoint's BC optimizer does not fit: {e}"))?,
            );
        }
        Ok(self)
    }

    /// What acting needs from `dir`: the normalisation and the policy's networks. Reads
    /// a full checkpoint or an exported policy (`agvuav export`).
    pub fn load_for_acting(mut self, dir: &Path) -> Result<Trainer, String> {
        self.load_state(dir)?;
        self.policy = self.policy.load_weights(dir)?;
        Ok(self)
    }

    /// A new run that starts from a trained policy (`train --init-from`): the policy's
    /// networks and the observation normalisation from `dir` (a checkpoint or an exported
    /// policy); counters, RNG, critic, discriminator and optimizers are this trainer's own,
    /// fresh.
    pub fn start_from_policy(mut self, dir: &Path) -> Result<Trainer, String> {
        let fresh = self.state.clone();
        self.load_state(dir)?;
        let norm = self.state.norm.clone();
        self.state = fresh;
        self.state.norm = norm;
        self.policy = self.policy.load_weights(dir)?;
        Ok(self)
    }

    /// The files [`Trainer::load_for_acting`] reads.
    pub fn acting_files(&self) -> Vec<&'static str> {
        let mut files = vec!["trainer.ron"];
        files.extend_from_slice(self.policy.weight_files());
        files
    }

    /// `trainer.ron`: counters, normalisation and RNG.
    fn load_state(&mut self, dir: &Path) -> Result<(), String> {
        let path = dir.join("trainer.ron");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let derived = self.state.norm.derived.clone();
        self.state = ron::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if self.state.norm.derived != derived {
            return Err(format!(
                "{}: its derived target features do not match the config's target_directions \
                 on this observation layout",
                path.display()
            ));
        }
        if self.state.norm.mean.len() != self.input_dim {
            return Err(format!(
                "{}: normalisation of {} entries where the networks read {}",
                path.display(),
                self.state.norm.mean.len(),
                self.input_dim
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bc_auxiliary_fades_linearly_and_stops() {
        assert_eq!(auxiliary_fade(0, 1000), 1.0);
        assert_eq!(auxiliary_fade(250, 1000), 0.75);
        assert_eq!(auxiliary_fade(1000, 1000), 0.0);
        assert_eq!(auxiliary_fade(5000, 1000), 0.0);
        assert_eq!(auxiliary_fade(5000, 0), 1.0, "0 means constant");
    }

    #[test]
    fn shaping_and_demo_starts_are_checked_and_left_out_of_a_config_without_them() {
        let plain = TrainConfig::for_model(Model::PpoCmaGail);
        assert!(!plain.to_ron().contains("shaping") && !plain.to_ron().contains("demo_starts"));
        let mut on = plain.clone();
        on.shaping.per_m = 2.0;
        on.demo_starts = DemoStartsConfig {
            share: 0.5,
            fade_steps: 1000,
        };
        on.validate().unwrap();
        let back: TrainConfig = ron::from_str(&on.to_ron()).unwrap();
        assert_eq!(back, on);
        let gail = TrainConfig {
            shaping: on.shaping,
            ..TrainConfig::for_model(Model::Gail)
        };
        assert!(gail.validate().unwrap_err().contains("shaping"));
        let no_demos = TrainConfig {
            demo_starts: on.demo_starts,
            ..TrainConfig::for_model(Model::PpoCma)
        };
        assert!(no_demos.validate().unwrap_err().contains("demo_starts"));
        let too_many = TrainConfig {
            demo_starts: DemoStartsConfig {
                share: 1.5,
                fade_steps: 0,
            },
            ..plain.clone()
        };
        assert!(
            too_many
                .validate()
                .unwrap_err()
                .contains("demo_starts.share")
        );
        let negative = TrainConfig {
            shaping: ShapingConfig { per_m: -1.0 },
            ..plain
        };
        assert!(negative.validate().unwrap_err().contains("shaping.per_m"));
    }

    #[test]
    fn explained_variance_is_one_for_a_perfect_critic_and_zero_for_a_constant() {
        let returns = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(explained_variance_of(&[0.0; 4], &returns), 1.0);
        // V = mean(R): the advantages are R − 2.5, as spread as R.
        let adv: Vec<f32> = returns.iter().map(|r| r - 2.5).collect();
        assert!(explained_variance_of(&adv, &returns).abs() < 1e-9);
    }

    #[test]
    fn target_features_are_the_offsets_direction_and_log_distance() {
        let names: Vec<String> = [
            "agv/x",
            "target/red/dx",
            "target/red/dz",
            "target/red/dy",
            "target/red/collected",
            "target/blue/dx",
            "target/blue/dz",
            "target/blue/dy",
            "target/blue/collected",
        ]
        .iter()
        .map(|n| n.to_string())
        .collect();
        let features = TargetFeatures::for_names(&names).unwrap();
        assert_eq!(features.len(), 6);
        // red 3-4-5 away over the floor's size; blue collected.
        let raw = [0.5, 0.03, -0.04, 0.2, 0.0, 0.4, 0.1, 0.3, 1.0];
        let mut out = Vec::new();
        features.append(&raw, &mut out);
        let want = [0.6, -0.8, (0.05f32 + 1e-3).ln(), 0.0, 0.0, 0.0];
        for (got, want) in out.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{out:?} against {want:?}");
        }
        // Right under a target: no direction, the smallest distance.
        let mut under = Vec::new();
        features.append(&[0.5, 0.0, 0.0, 0.2, 0.0, 0.4, 0.1, 0.3, 1.0], &mut under);
        assert_eq!(&under[..3], &[0.0, 0.0, 1e-3f32.ln()]);
        // A layout without targets, or with a target's entry missing, is refused.
        assert!(TargetFeatures::for_names(&names[..1]).is_err());
        assert!(TargetFeatures::for_names(&names[..3]).is_err());
    }

    #[test]
    fn target_directions_widen_every_network_and_survive_a_checkpoint() {
        let names: Vec<String> = ["a", "target/t/dx", "target/t/dz", "target/t/collected"]
            .iter()
            .map(|n| n.to_string())
            .collect();
        let config = TrainConfig {
            policy_hidden: vec![8],
            value_hidden: vec![8],
            target_directions: true,
            ..TrainConfig::for_model(Model::PpoCma)
        };
        let trainer =
            Trainer::for_layout(config.clone(), &names, 2, ExpertData::default(), 1, true).unwrap();
        assert_eq!(trainer.state.norm.input_dim(), 7);
        assert_eq!(trainer.state.norm.raw_dim(), 4);
        // Two observations that differ only in the target's direction: the critic, which
        // starts random, reads the derived entries.
        let (east, north) = ([0.1, 0.2, 0.0, 0.0], [0.1, 0.0, 0.2, 0.0]);
        let values = trainer.value_of(&[east, north].concat());
        assert_eq!(values.len(), 2);
        assert_ne!(values[0], values[1]);
        let dir = std::env::temp_dir().join(format!("agvuav-derived-{}", std::process::id()));
        trainer.save(&dir).unwrap();
        let acting = Trainer::for_inference(config.clone(), &names, 2)
            .unwrap()
            .load_for_acting(&dir)
            .unwrap();
        assert_eq!(acting.act(&east), trainer.act(&east));
        // A checkpoint without the features does not load into a trainer that wants them.
        let plain = TrainConfig {
            target_directions: false,
            ..config
        };
        let err = Trainer::for_inference(plain, &names, 2)
            .unwrap()
            .load_for_acting(&dir)
            .err()
            .unwrap();
        assert!(err.contains("target_directions"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn hidden_observations_reach_no_network() {
        // Entry 1 ("b") hidden: the networks answer the same whatever its value, and the
        // normaliser writes 0 there; an unknown name and the layout-less constructor are
        // refused.
        let names: Vec<String> = ["a", "b", "c"].iter().map(|n| n.to_string()).collect();
        let config = TrainConfig {
            policy_hidden: vec![8],
            value_hidden: vec![8],
            hidden_observations: vec!["b".into()],
            ..TrainConfig::for_model(Model::PpoCma)
        };
        let trainer =
            Trainer::for_layout(config.clone(), &names, 2, ExpertData::default(), 1, true).unwrap();
        assert_eq!(trainer.state.norm.hidden, vec![1]);
        // The critic (randomly initialised, unlike the policy mean's zero start).
        let v1 = trainer.value_of(&[0.3, -4.0, 0.7]);
        assert_eq!(v1, trainer.value_of(&[0.3, 9.0, 0.7]));
        assert_ne!(
            v1,
            trainer.value_of(&[0.9, -4.0, 0.7]),
            "a seen entry still matters"
        );
        assert_eq!(trainer.state.norm.normalize(&[0.3, 9.0, 0.7])[1], 0.0);
        let unknown = TrainConfig {
            hidden_observations: vec!["nope".into()],
            ..config.clone()
        };
        let err = Trainer::for_layout(unknown, &names, 2, ExpertData::default(), 1, true)
            .err()
            .unwrap();
        assert!(err.contains("\"nope\""), "{err}");
        assert!(Trainer::new(config, 3, 2, ExpertData::default(), 1).is_err());
    }

    #[test]
    fn bc_pretraining_starts_the_policy_at_the_demonstrated_actions() {
        // Demos of a = (0.5, −0.3, 0.8) whatever the state: after pretraining the mean of
        // a fresh PPO-CMA policy is there; without it, at 0.
        let (d, k, n) = (4, 3, 256);
        let mut rng = Rng::new(3);
        let expert = ExpertData::demonstrated(
            (0..n * d).map(|_| rng.range_f32(-1.0, 1.0)).collect(),
            (0..n).flat_map(|_| [0.5, -0.3, 0.8]).collect(),
            k,
        );
        let config = |updates| TrainConfig {
            policy_hidden: vec![16],
            value_hidden: vec![16],
            bc_pretrain_updates: updates,
            bc: BcConfig {
                learning_rate: 1e-2,
                minibatch: 64,
                ..BcConfig::default()
            },
            ..TrainConfig::for_model(Model::PpoCmaGail)
        };
        let probe = expert.obs[..d].to_vec();
        let pretrained = Trainer::new(config(400), d, k, expert.clone(), 1).unwrap();
        let (mean, _) = pretrained.act(&probe);
        for (m, want) in mean.iter().zip([0.5, -0.3, 0.8]) {
            assert!((m - want).abs() < 0.05, "{mean:?}");
        }
        let fresh = Trainer::new(config(0), d, k, expert, 1).unwrap();
        assert!(fresh.act(&probe).0.iter().all(|m| m.abs() < 1e-6));
    }
}
