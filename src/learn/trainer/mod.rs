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
//! continues exactly where the saved one stopped. One iteration, stage by stage, is
//! [`iterate`]: collect → imitation rewards → critic → advantages → policy update → BC.

use super::agv_commands::AgvCommands;
use super::config::{Model, TrainConfig};
use super::envs::ExpertData;
use super::gail::Discriminator;
use super::nets::Mlp;
use super::norm::RunningNorm;
use super::policy::Policy;
use super::ppo::PpoPolicy;
use super::ppo_cma::CmaPolicy;
use super::target_features::TargetFeatures;
use super::uav_commands::UavCommands;
use super::weights::{load_trained, save_trained};
use crate::floor_grid::FloorPlan;
use crate::rng::Rng;
use burn::optim::ModuleOptimizer;
use entries::{bc_auxiliary_rows, hidden_entries, initial_stds};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::path::Path;

mod entries;
mod iterate;

/// What a checkpoint's `trainer.ron` holds besides the networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerState {
    pub iteration: usize,
    pub env_steps: u64,
    pub episodes: u64,
    pub norm: RunningNorm,
    pub rng: Rng,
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
    /// With `release_choice` or `uav_velocity_gain`: how the policy's entries map onto
    /// the env's.
    uav_commands: Option<UavCommands>,
    /// With `agv_path_velocity_gain`: how the policy's AGV entries map onto the env's.
    agv_commands: Option<AgvCommands>,
    /// With `bc.auxiliary_airborne_only`: the demo rows the BC auxiliary regresses.
    bc_auxiliary_rows: Option<Vec<usize>>,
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
        if !config.hidden_observations.is_empty()
            || config.target_directions
            || config.bc.auxiliary_airborne_only
        {
            return Err(
                "hidden_observations, target_directions and bc.auxiliary_airborne_only name \
                 layout entries: build the trainer with Trainer::for_layout"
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
    /// `floor`: the scene's floor plan, which `path_guide` needs.
    /// `env_act_dim`: the scene's action entries; with `release_choice` the policy has
    /// one more, and the demos' actions are read as the policy's.
    pub fn for_layout(
        config: TrainConfig,
        names: &[String],
        env_act_dim: usize,
        mut expert: ExpertData,
        seed: u64,
        pretrain: bool,
        floor: Option<FloorPlan>,
    ) -> Result<Trainer, String> {
        let hidden = hidden_entries(&config.hidden_observations, names)?;
        if config.path_guide && floor.is_none() {
            return Err("path_guide needs the scene's floor plan".into());
        }
        let derived = TargetFeatures::for_config(&config, names, floor)?;
        let uav_commands = UavCommands::for_config(&config, names)?;
        let agv_commands = AgvCommands::for_config(&config, names)?;
        let bc_auxiliary_rows = bc_auxiliary_rows(&config, names, &expert)?;
        let mut act_dim = env_act_dim;
        if let Some(commands) = &uav_commands {
            act_dim += commands.extra_entries();
            expert.actions =
                commands.policy_actions(&expert.obs, names.len(), &expert.actions, |row| {
                    derived.flight_directions(row)
                });
        }
        if let Some(commands) = &agv_commands {
            commands.map_policy_rows(
                &expert.obs,
                names.len(),
                &mut expert.actions,
                act_dim,
                |row| derived.path_direction(row).unwrap_or_default(),
            );
        }
        let mut trainer = Trainer::build(
            config,
            names.len(),
            act_dim,
            expert,
            seed,
            true,
            hidden,
            derived,
            pretrain,
        )?;
        trainer.uav_commands = uav_commands;
        trainer.agv_commands = agv_commands;
        trainer.bc_auxiliary_rows = bc_auxiliary_rows;
        Ok(trainer)
    }

    /// A trainer to load a checkpoint into and act with, on observations with these entry
    /// `names`: no demonstrations needed.
    /// `act_dim`: the policy's entries, as its checkpoint records them.
    pub fn for_inference(
        config: TrainConfig,
        names: &[String],
        act_dim: usize,
    ) -> Result<Trainer, String> {
        let derived = TargetFeatures::for_config(&config, names, None)?;
        let uav_commands = UavCommands::for_config(&config, names)?;
        let agv_commands = AgvCommands::for_config(&config, names)?;
        let mut trainer = Trainer::build(
            config,
            names.len(),
            act_dim,
            ExpertData::default(),
            0,
            false,
            Vec::new(),
            derived,
            false,
        )?;
        trainer.uav_commands = uav_commands;
        trainer.agv_commands = agv_commands;
        Ok(trainer)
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
        norm.pass_through = !config.normalize_observations;
        norm.min_std = config.normalize_min_std;
        for row in expert.obs.chunks(obs_dim) {
            norm.update(row);
        }
        let (d, k, hidden) = (norm.input_dim(), act_dim, &config.policy_hidden);
        let mut init = Rng::new(crate::rng::derive_seed(seed, 0x1417));
        let act = config.activation;
        let mean_net = Mlp::new(d, hidden, k, &mut init, &device)
            .with_activation(act)
            .with_output(&vec![0.0; k], &device);
        let initial_std = initial_stds(&config, k)?;
        let policy = if model.uses_cma() {
            let var_net = Mlp::new(d, hidden, k, &mut init, &device).with_activation(act);
            Policy::Cma(Box::new(
                CmaPolicy::new(mean_net, var_net, 1.0, config.cma.clone(), &device)
                    .starting_at(&vec![0.0; k], &initial_std),
            ))
        } else {
            let std = if model == Model::Bc {
                vec![config.bc.rollout_std; k]
            } else {
                initial_std
            };
            Policy::Ppo(Box::new(PpoPolicy::new(
                mean_net,
                &std,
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
            uav_commands: None,
            agv_commands: None,
            bc_auxiliary_rows: None,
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

    /// The env's actions for the policy's (clipped) `actions` taken on the raw
    /// observations `raw_obs`: the same, unless `release_choice`, `uav_velocity_gain` or
    /// `agv_path_velocity_gain` maps them.
    pub fn env_actions<'a>(&self, raw_obs: &[f32], actions: &'a [f32]) -> Cow<'a, [f32]> {
        let mut env = match &self.uav_commands {
            Some(commands) => {
                let derived = &self.state.norm.derived;
                Cow::Owned(commands.env_actions(
                    raw_obs,
                    self.obs_dim,
                    actions,
                    |row| derived.flight_directions(row),
                    |row| derived.one_flight_takes_all(row),
                ))
            }
            None => Cow::Borrowed(actions),
        };
        if let Some(commands) = &self.agv_commands {
            let env_dim = env.len() / (raw_obs.len() / self.obs_dim).max(1);
            let derived = &self.state.norm.derived;
            let guide = derived
                .path
                .as_ref()
                .filter(|_| commands.safety_margin_m > 0.0);
            commands.map_env_rows(
                raw_obs,
                self.obs_dim,
                env.to_mut(),
                env_dim,
                |row| derived.path_direction(row).unwrap_or_default(),
                |row, wanted| match guide {
                    Some(g) => g.safe_velocity(row, wanted, commands.safety_margin_m),
                    None => wanted,
                },
            );
        }
        env
    }

    /// Sets the AGV's safety field to `margin_m` (0: off) on a trainer that commands the
    /// AGV along its path, taking the AGV's motion from `scene` where the checkpoint's
    /// floor plan has none (`eval --agv-safety-margin`).
    pub fn set_agv_safety_margin(
        &mut self,
        margin_m: f32,
        scene: &crate::scene::Scene,
    ) -> Result<(), String> {
        let config = self.switched_config(|c| c.agv_safety_margin_m = margin_m)?;
        let (Some(commands), Some(guide)) =
            (&mut self.agv_commands, &mut self.state.norm.derived.path)
        else {
            return Err("the policy does not command the AGV along its path".into());
        };
        commands.safety_margin_m = margin_m;
        if let Some(plan) = &mut guide.plan {
            plan.agv_motion = plan.agv_motion.or(FloorPlan::of_scene(scene).agv_motion);
        }
        self.config = config;
        Ok(())
    }

    /// This trainer's config with `change` made, validated (what a switch stores once it
    /// has set its piece).
    fn switched_config(
        &self,
        change: impl FnOnce(&mut TrainConfig),
    ) -> Result<TrainConfig, String> {
        let mut config = self.config.clone();
        change(&mut config);
        config.validate()?;
        Ok(config)
    }

    /// Switches the release mask (`final_flight_release`) on or off on a trainer whose
    /// policy guides the AGV along its path on a scene whose UAV flies
    /// (`eval --final-flight-release`).
    pub fn set_final_flight_release(&mut self, on: bool) -> Result<(), String> {
        let config = self.switched_config(|c| c.final_flight_release = on)?;
        let with_range = |g: &super::path_guide::PathGuide| {
            g.plan.as_ref().is_some_and(|p| p.uav_range_m.is_some())
        };
        if !self
            .state
            .norm
            .derived
            .path
            .as_ref()
            .is_some_and(with_range)
        {
            return Err("the policy has no path guide over a floor whose UAV flies".into());
        }
        let Some(commands) = &mut self.uav_commands else {
            return Err("the policy does not command a UAV that flies (release_choice or uav_velocity_gain)".into());
        };
        commands.set_final_flight_release(on);
        self.config = config;
        Ok(())
    }

    /// Switches the lift mask (`final_flight_lift`) on or off on a trainer whose release
    /// is masked (`eval --final-flight-lift`).
    pub fn set_final_flight_lift(&mut self, on: bool) -> Result<(), String> {
        let config = self.switched_config(|c| c.final_flight_lift = on)?;
        let Some(commands) = &mut self.uav_commands else {
            return Err("the policy does not command a UAV that flies".into());
        };
        commands.set_final_flight_lift(on);
        self.config = config;
        Ok(())
    }

    /// Switches the path guide's line of sight (`path_guide_in_sight`) on or off on a
    /// trainer with a path guide (`eval --path-guide-in-sight`).
    pub fn set_path_guide_in_sight(&mut self, on: bool) -> Result<(), String> {
        let config = self.switched_config(|c| c.path_guide_in_sight = on)?;
        let Some(guide) = &mut self.state.norm.derived.path else {
            return Err("the policy has no path guide".into());
        };
        guide.in_sight = on;
        self.config = config;
        Ok(())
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
        let text = self.state_ron()?;
        std::fs::write(dir.join("trainer.ron"), text)
            .map_err(|e| format!("cannot write {}/trainer.ron: {e}", dir.display()))
    }

    /// What `trainer.ron` holds: counters, normalisation and RNG, as RON.
    pub fn state_ron(&self) -> Result<String, String> {
        ron::ser::to_string_pretty(&self.state, ron::ser::PrettyConfig::default())
            .map_err(|e| e.to_string())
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
        let mut derived = self.state.norm.derived.clone();
        self.state = ron::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        derived.adopt_plan(&self.state.norm.derived);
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
mod tests;
