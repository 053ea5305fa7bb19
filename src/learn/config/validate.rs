//! The rules a [`TrainConfig`] must meet ([`TrainConfig::validate`]), in one place.

use super::*;

impl TrainConfig {
    /// Sanity of the numbers, as sentences: counts at least 1 and below limits that keep
    /// a damaged or mistyped file from asking for terabytes, rates and scales finite and
    /// in range. One flat list of checks, each a condition and its sentence, kept in one
    /// piece so every rule a config must meet reads in one place.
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
            ("cpus", self.cpus.unwrap_or(1), 4096),
            (
                "keep_best.episodes",
                self.keep_best.as_ref().map_or(1, |k| k.episodes),
                1 << 20,
            ),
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
        if !(self.uav_velocity_gain.is_finite() && self.uav_velocity_gain >= 0.0) {
            return Err(format!(
                "uav_velocity_gain must be 0 (off) or above, not {}",
                self.uav_velocity_gain
            ));
        }
        if !(self.agv_path_velocity_gain.is_finite() && self.agv_path_velocity_gain >= 0.0) {
            return Err(format!(
                "agv_path_velocity_gain must be 0 (off) or above, not {}",
                self.agv_path_velocity_gain
            ));
        }
        if self.agv_path_velocity_gain > 0.0 && !self.path_guide {
            return Err(
                "agv_path_velocity_gain commands the AGV along the path guide: set path_guide too"
                    .into(),
            );
        }
        if !(self.agv_safety_margin_m.is_finite() && self.agv_safety_margin_m >= 0.0) {
            return Err(format!(
                "agv_safety_margin_m must be 0 (off) or above, not {}",
                self.agv_safety_margin_m
            ));
        }
        if self.final_flight_lift && !self.final_flight_release {
            return Err("final_flight_lift holds the UAV down where final_flight_release masks the release: set both".into());
        }
        if self.agv_safety_margin_m > 0.0 && self.agv_path_velocity_gain == 0.0 {
            return Err(
                "agv_safety_margin_m limits the velocity the policy commands: set agv_path_velocity_gain too"
                    .into(),
            );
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
        if let Some(v) = self
            .initial_std_by_entry
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0))
        {
            return Err(format!(
                "initial_std_by_entry holds positive numbers, not {v}"
            ));
        }
        let positive = [
            ("reward_scale", self.reward_scale),
            ("initial_std", self.initial_std),
            ("cma.min_std", self.cma.min_std),
            ("normalize_min_std", self.normalize_min_std as f32),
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
            ("collision_weight", self.collision_weight),
        ];
        if !(0.0..=1.0).contains(&self.demo_starts.share) {
            return Err(format!(
                "demo_starts.share is a share of episodes, in [0, 1], not {}",
                self.demo_starts.share
            ));
        }
        if self.demo_starts.anchor_dockings && self.demo_starts.before_pickup == 0 {
            return Err(
                "demo_starts.anchor_dockings ends the window of before_pickup at the dockings \
                 too; set before_pickup above 0"
                    .to_string(),
            );
        }
        if self.bc.auxiliary_airborne_only && self.bc.auxiliary_strength <= 0.0 {
            return Err(
                "bc.auxiliary_airborne_only picks the rows of the BC auxiliary; set \
                 bc.auxiliary_strength above 0"
                    .to_string(),
            );
        }
        if self.demo_starts.fresh_episode_steps > 0 && self.demo_starts.is_off() {
            return Err(
                "demo_starts.fresh_episode_steps cuts the fresh episodes among demo-started \
                 ones; set demo_starts.share above 0"
                    .to_string(),
            );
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
