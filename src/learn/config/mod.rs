//! What a training run is: the [`Model`] (the paper's five and PPO-CMA alone) and every
//! hyperparameter of a run ([`TrainConfig`], loadable from RON) with its validation.

use super::bc::BcConfig;
use super::gail::GailConfig;
use super::nets::Activation;
use super::ppo::PpoConfig;
use super::ppo_cma::CmaConfig;
use crate::shaping::ShapingConfig;
use crate::sim::starts::DemoStartsConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

mod validate;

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
    /// When not empty, the initial standard deviation of each action entry in order (as
    /// many as the scene's action has), in place of `initial_std`: on a Free scene, say,
    /// wide noise on the UAV's horizontal entries (which fly it off past the release norm)
    /// and narrow on the others. Not written when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub initial_std_by_entry: Vec<f32>,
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
    /// Observation entries (by layout name, e.g. `"episode/progress"`, or a pattern where
    /// `*` stands for any run of characters, e.g. `"uav/ray/*"`) that no network sees: they
    /// are normalised to 0 for the policy, the critic and the discriminator. Empty by
    /// default (the paper's agent sees everything).
    pub hidden_observations: Vec<String>,
    /// Whether the networks' inputs are normalised by their running mean and variance
    /// (true, the default) or read as the scene gives them, in [−1, 1] (false: ML-Agents'
    /// default, `normalize: false`). Not written when true.
    #[serde(skip_serializing_if = "is_true")]
    pub normalize_observations: bool,
    /// The smallest standard deviation the normalisation divides by (default 10⁻⁴). A
    /// ray's one-hot tag that is almost always 0 has a tiny spread, so at 10⁻⁴ its rare 1
    /// reads as +5 (clipped); a floor such as 0.3 keeps such entries near their scale.
    /// Not written at its default.
    #[serde(skip_serializing_if = "super::norm::is_default_min_std")]
    pub normalize_min_std: f64,
    /// Every network's hidden-layer nonlinearity (policy, critic, discriminator): `Tanh`
    /// (default) or `LeakyRelu` (ppocma's, slope 0.1, faster here).
    pub activation: Activation,
    /// Adds, for each target, features derived from its `target/<name>/dx`, `dz` and
    /// `collected` entries: the unit direction of its horizontal offset and the log of its
    /// horizontal distance ([`TargetFeatures`]). Every network reads them after the
    /// observation. Off by default (the paper's agent reads the observation as it is).
    pub target_directions: bool,
    /// With `target_directions`: four features more, the direction, log distance and
    /// height offset of the nearest uncollected target ([`TargetFeatures`]), so one place
    /// of the input always reads where to go now. Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub next_target: bool,
    /// With `next_target`: one feature more, the next target's height offset on a signed
    /// log scale, which resolves the UAV's pick-up window ([`TargetFeatures`]). Off by
    /// default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fine_height: bool,
    /// With `target_directions`: three features more, which way the AGV's cheapest path
    /// over the planner's floor grid to the nearest uncollected target leaves and its
    /// cost ([`super::path_guide`]), the one rack-aware input once the rays are hidden.
    /// Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub path_guide: bool,
    /// With `path_guide`: three features more, which way the nearest rack or wall is
    /// from the AGV's footprint and the log of the gap ([`super::path_guide`]), a
    /// compact stand-in for the hidden rays. Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub obstacle_guide: bool,
    /// With `path_guide`: two features more, the direction to the path's point ≈ 6 m on
    /// (about the AGV's stopping distance), so a turn shows before the AGV must brake
    /// ([`super::path_guide`]). Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub path_guide_far: bool,
    /// With `path_guide`, on a scene whose UAV flies: where two or more targets are left
    /// and all stand over racks, the path guide leads to the floor cell from which one
    /// flight takes them all (within the UAV's range, less 0.5 m, of each; the drive
    /// there and the flight to the nearest weighed), where the planner's final flight
    /// chain stages, instead of to the nearest one's foot ([`super::path_guide`]). Off by
    /// default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub chain_staging: bool,
    /// With `path_guide`: the guide's near direction points to the farthest point of its
    /// look-ahead that the AGV reaches in a straight line without touching, along a face
    /// instead of across the corner the path turns round; an AGV closer to a face than
    /// the grid's hard clearance (0.2 m) walks from the cheapest such cell within 1 m
    /// ([`crate::floor_grid::FloorGrid::path_ahead_in_sight`]). Off by default; not
    /// written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub path_guide_in_sight: bool,
    /// With `next_target`, on a scene whose UAV flies (`Free`): six features more, the
    /// direction and log distance of the next target and of the UAV's own AGV, both seen
    /// from the UAV ([`super::flight_guide::FlightEntries`]), which the observation gives only as
    /// offsets from the AGV over the floor's size and the UAV's offset over its range.
    /// Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub flight_guide: bool,
    /// On a scene whose UAV flies (`Free`): the policy has a sixth action entry, the
    /// release, and flies its carried UAV off by setting it above 0 instead of by a 0.9
    /// norm of its two horizontal entries ([`super::uav_commands`]). Off by default;
    /// not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub release_choice: bool,
    /// On a scene whose UAV flies (`Free`): where above 0, the policy's lift entry and,
    /// while the UAV flies free, its horizontal entries command a velocity (units of the
    /// UAV's top speed) instead of an acceleration, sent to the env as
    /// `clamp(gain · (wanted − observed), ±1)` ([`super::uav_commands`]); at most the
    /// scene's deadbeat gain at the decision period. 0 (off) by default; not written
    /// when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub uav_velocity_gain: f32,
    /// With `uav_velocity_gain` and `flight_guide`: a free UAV's two horizontal entries
    /// are its velocity towards the next target and towards its own AGV, along the flight
    /// guide's directions, instead of along X and Z ([`super::uav_commands`]). Off by
    /// default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uav_goal_frame: bool,
    /// With `uav_goal_frame`: the frame's target direction counts the next target only
    /// where it lies within the UAV's range of its AGV (else none: the home entry alone
    /// moves a free UAV), so the two entries never pull it apart at the range's edge.
    /// Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uav_goal_frame_in_range: bool,
    /// With `path_guide`, on a scene whose UAV flies (`Free`): the carried UAV flies off
    /// only where one flight from the standing AGV takes every target left (all over
    /// racks, each within the UAV's range less 0.5 m), the planner's final flight chain;
    /// elsewhere its horizontal entries are not sent ([`super::uav_commands`]). Off by
    /// default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub final_flight_release: bool,
    /// With `final_flight_release`: where the release is masked, the carried UAV is also
    /// held down on its AGV (its lift entry commands it down), so it is airborne only for
    /// the final flight ([`super::uav_commands`]). Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub final_flight_lift: bool,
    /// With `path_guide`: while any uncollected target stands on free floor, the next
    /// target, the path guide (and so the flight guide and the goal frame) and the path
    /// shaping count only those; the targets over a rack's top come after, as the
    /// planner's final flight chain takes them (docs/environment.md). Off by default (the
    /// nearest of all); not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub rack_targets_last: bool,
    /// With `path_guide`: where above 0, the policy's two AGV entries command the AGV's
    /// velocity (units of its top speed) along the path guide's direction and across it,
    /// instead of its acceleration along X and Z, sent to the env as
    /// `clamp(gain · (wanted − observed), ±1)` ([`super::agv_commands`]); at most the
    /// scene's deadbeat gain at the decision period. 0 (off) by default; not written
    /// when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub agv_path_velocity_gain: f32,
    /// With `agv_path_velocity_gain`: where above 0, the AGV's safety field keeps it this
    /// many metres off every rack and wall: of the velocity the policy wants, what
    /// approaches one faster than the AGV brakes is taken off ([`super::safety_field`]).
    /// 0 (off) by default; not written when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub agv_safety_margin_m: f32,
    /// With `target_directions`, on a scene of several coalitions: three features more per
    /// other coalition, the unit direction and log distance of its AGV from this one's,
    /// which the observation gives over the floor's size (an AGV's 1.2 m is 0.024 of the
    /// paper floor's unit). Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub coalition_directions: bool,
    /// With `coalition_directions` and `next_target`: the next target and the path guide
    /// lead only to a target this coalition's AGV stands nearer to (in a straight line) than
    /// every other coalition's, and read "none" where no target is; the per-target
    /// features still show every target. So two coalitions do not both drive for the
    /// last one, the planner team's split as a coalition can tell it from where it stands.
    /// Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub claimed_targets: bool,
    /// With `claimed_targets`: another coalition claims only one target, the one nearest
    /// to its AGV (where it stands nearer to it than this one), so a coalition is left
    /// without a target only when every target left is another's next one (the last,
    /// with two coalitions); and one input more, 1 when it is left without (else 0), so
    /// "nothing to do here" reads apart from "a target about a metre away". Off by
    /// default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub claims_one_each: bool,
    /// With `claimed_targets`: where no target is left to this coalition, the next target
    /// and the path guide read as if one stood under its AGV (direction 0, distance 0,
    /// the path's cost 0), so the coalition with nothing to do stops where it is, as it
    /// learnt to at a target, instead of reading "none" (zeros: a target about a metre
    /// away in no direction). Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub idle_parks: bool,
    /// With `claimed_targets` and `path_guide`: where no target is left to this coalition,
    /// the path guide still leads to the nearest target left (the next target reads
    /// "none"), so a coalition that drives on then drives along the racks' aisles rather
    /// than straight at a target. Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub idle_path_guide: bool,
    /// With `idle_path_guide`: that guide leads to the nearest target left that is no
    /// other coalition's nearest (the one it is collecting), and reads as arrived where
    /// each one left is, so the idle coalition makes for work the other leaves it instead
    /// of meeting the other at its target. Off by default; not written when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub idle_guide_spares_others: bool,
    /// Potential-based reward shaping on the path distance to the nearest target
    /// ([`crate::shaping`]); off by default and in `configs/paper/` (not the paper's
    /// reward). Not written when off, so configs without it read and print as before.
    #[serde(skip_serializing_if = "ShapingConfig::is_off")]
    pub shaping: ShapingConfig,
    /// The weight of the scene's collision reward in what the learner is paid: 1 (the
    /// default, not written) pays it as the scene sets it; 3 charges each contact three
    /// times. Not the paper's reward; the curves and `eval` report the scene's.
    #[serde(skip_serializing_if = "is_one")]
    pub collision_weight: f32,
    /// A share of episodes starts from states of the demos ([`crate::sim::starts`]),
    /// fading over `fade_steps`; off by default and in `configs/paper/`. Not written when
    /// off.
    #[serde(skip_serializing_if = "DemoStartsConfig::is_off")]
    pub demo_starts: DemoStartsConfig,
    /// CPUs a run of this config asks a Ray cluster for (`experiment --ray`); unset: the
    /// driver's `--cpus-per-run`. A local run ignores it. Not written when unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpus: Option<usize>,
    /// Keeps the policy that does best on validation layouts ([`KeepBest`]); unset: only
    /// the last. Training does not depend on it, so a run may be resumed with it changed.
    /// Not written when unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub keep_best: Option<KeepBest>,
}

/// `keep_best`: at each checkpoint from `from_steps` env steps on (and at the run's end),
/// the checkpoint's policy is evaluated as `eval` does (its mean action, `episodes` fresh
/// layouts from `seed`, which should be none the run is tested on), each evaluation a line
/// of `<out>/validation.jsonl`; where its mean return beats every one before, the policy
/// is exported to `<out>/best/` with its figures in `best/validation.json`. Stable
/// Baselines3's `EvalCallback` best model, and RLlib's checkpoint kept by a metric.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeepBest {
    pub episodes: usize,
    pub seed: u64,
    /// No evaluation before this many env steps (an early policy's episodes run to the
    /// scene's step limit); 0: from the first checkpoint.
    #[serde(default)]
    pub from_steps: u64,
}

fn is_one(v: &f32) -> bool {
    *v == 1.0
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
            initial_std_by_entry: Vec::new(),
            value_learning_rate: 1e-3,
            value_updates_per_iteration: 200,
            value_rounds: 4,
            value_minibatch: minibatch,
            checkpoint_every: 10,
            bc_pretrain_updates: 0,
            hidden_observations: Vec::new(),
            activation: Activation::Tanh,
            target_directions: false,
            next_target: false,
            fine_height: false,
            path_guide: false,
            obstacle_guide: false,
            path_guide_far: false,
            chain_staging: false,
            path_guide_in_sight: false,
            flight_guide: false,
            release_choice: false,
            uav_velocity_gain: 0.0,
            uav_goal_frame: false,
            uav_goal_frame_in_range: false,
            final_flight_release: false,
            final_flight_lift: false,
            rack_targets_last: false,
            agv_path_velocity_gain: 0.0,
            agv_safety_margin_m: 0.0,
            coalition_directions: false,
            claimed_targets: false,
            claims_one_each: false,
            idle_parks: false,
            idle_path_guide: false,
            idle_guide_spares_others: false,
            normalize_observations: true,
            normalize_min_std: super::norm::DEFAULT_MIN_STD,
            shaping: ShapingConfig::default(),
            collision_weight: 1.0,
            demo_starts: DemoStartsConfig::default(),
            cpus: None,
            keep_best: None,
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
}

fn is_true(v: &bool) -> bool {
    *v
}

/// Whether a float option is at its "off" value, so serde leaves it out.
fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaping_and_demo_starts_are_checked_and_left_out_of_a_config_without_them() {
        let plain = TrainConfig::for_model(Model::PpoCmaGail);
        assert!(!plain.to_ron().contains("shaping") && !plain.to_ron().contains("demo_starts"));
        let mut on = plain.clone();
        on.shaping.per_m = 2.0;
        on.demo_starts = DemoStartsConfig {
            share: 0.5,
            fade_steps: 1000,
            before_pickup: 200,
            widen_steps: 500,
            anchor_dockings: true,
            episode_steps: 1000,
            fresh_episode_steps: 3000,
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
        let fresh_cut_alone = TrainConfig {
            demo_starts: DemoStartsConfig {
                fresh_episode_steps: 3000,
                ..DemoStartsConfig::default()
            },
            ..plain.clone()
        };
        assert!(
            fresh_cut_alone
                .validate()
                .unwrap_err()
                .contains("fresh_episode_steps")
        );
        let unanchored = TrainConfig {
            demo_starts: DemoStartsConfig {
                before_pickup: 0,
                ..on.demo_starts
            },
            ..plain.clone()
        };
        assert!(
            unanchored
                .validate()
                .unwrap_err()
                .contains("anchor_dockings")
        );
        let too_many = TrainConfig {
            demo_starts: DemoStartsConfig {
                share: 1.5,
                ..DemoStartsConfig::default()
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
}
