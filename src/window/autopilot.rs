//! Watch mode: a trained policy drives (its mean action, or with `watch --stochastic`
//! actions drawn from its Gaussian), and the pilot
//! takes over by touching a key or a stick; letting go hands control back. The HUD shows
//! the policy's action and its value estimate.

use crate::loaded_policy::LoadedPolicy;
use crate::rng::Rng;
use bevy::prelude::*;
use std::sync::Mutex;

/// Prints who drove how long when the window closes (watch mode only).
pub fn plugin(app: &mut App) {
    app.add_systems(Last, report_on_exit);
}

fn report_on_exit(mut exits: MessageReader<AppExit>, autopilot: Option<Res<Autopilot>>) {
    if let (Some(a), Some(_)) = (autopilot, exits.read().last()) {
        println!(
            "watched {}: the policy drove {} steps, the pilot {}",
            a.label, a.policy_steps, a.pilot_steps
        );
    }
}

/// The policy at the wheel and what it last did.
#[derive(Resource)]
pub struct Autopilot {
    policy: Mutex<LoadedPolicy>,
    /// Model name and training iteration, for the HUD.
    pub label: String,
    /// The policy's action for the current observation.
    pub action: crate::sim::Action,
    /// Its value estimate, in the environment's reward units.
    pub value: f32,
    /// The pilot is driving now.
    pub pilot_in_control: bool,
    /// Steps driven by the policy and by the pilot so far.
    pub policy_steps: u64,
    pub pilot_steps: u64,
    reward_scale: f32,
    /// The policy decides every this many steps and holds its action between (as trained).
    decision_period: u32,
    since_decision: u32,
    /// The last decision was taken at this step (the other coalitions decide with it).
    decided_now: bool,
    /// The other coalitions' actions (scenes with several coalitions).
    others: Vec<crate::sim::Action>,
    /// With `watch --stochastic`: the draws for sampled actions.
    draws: Option<Rng>,
}

impl Autopilot {
    /// `draws`: sample each action from the policy's Gaussian with it (else its mean).
    pub fn new(policy: LoadedPolicy, draws: Option<Rng>) -> Self {
        Autopilot {
            label: format!(
                "{} (iteration {}, {} env steps)",
                policy.meta.algo.name(),
                policy.trainer.state.iteration,
                policy.trainer.state.env_steps
            ),
            reward_scale: policy.trainer.config.reward_scale,
            decision_period: policy.trainer.config.decision_period.max(1),
            since_decision: 0,
            decided_now: false,
            others: Vec::new(),
            draws,
            policy: Mutex::new(policy),
            action: crate::sim::NO_ACTION,
            value: 0.0,
            pilot_in_control: false,
            policy_steps: 0,
            pilot_steps: 0,
        }
    }

    /// The step's action: the pilot's while they touch a control, else the policy's
    /// (evaluated either way, so the HUD shows what it would do).
    pub fn decide(&mut self, obs: &[f32], pilot: Option<crate::sim::Action>) -> crate::sim::Action {
        self.decided_now = self.since_decision == 0;
        if self.decided_now {
            let policy = self
                .policy
                .lock()
                .expect("the policy lock is never poisoned");
            self.action = act(&policy, &mut self.draws, obs);
            self.value = policy.trainer.value_of(obs)[0] / self.reward_scale.max(f32::MIN_POSITIVE);
        }
        self.since_decision = (self.since_decision + 1) % self.decision_period;
        self.pilot_in_control = pilot.is_some();
        match pilot {
            Some(action) => {
                self.pilot_steps += 1;
                action
            }
            None => {
                self.policy_steps += 1;
                self.action
            }
        }
    }

    /// The actions of the coalitions after the first, from their observations (`rows`,
    /// `obs_len` each): the same policy, deciding when [`Autopilot::decide`] did.
    pub fn decide_others(&mut self, rows: &[f32], obs_len: usize) -> Vec<crate::sim::Action> {
        let count = rows.len() / obs_len.max(1);
        if self.decided_now || self.others.len() != count {
            let policy = self
                .policy
                .lock()
                .expect("the policy lock is never poisoned");
            let draws = &mut self.draws;
            self.others = rows
                .chunks(obs_len)
                .map(|obs| act(&policy, draws, obs))
                .collect();
        }
        self.others.clone()
    }
}

/// The policy's action: drawn with `draws` where given, else its mean.
fn act(policy: &LoadedPolicy, draws: &mut Option<Rng>, obs: &[f32]) -> crate::sim::Action {
    match draws {
        Some(rng) => policy.sampled_action(obs, rng),
        None => policy.action(obs),
    }
}
