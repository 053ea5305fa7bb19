//! Episodes and rewards: the seeded layout at the start, then each step's reward terms
//! (paper §4.2.1), termination when every target is collected and truncation at the step
//! limit.

use super::coalition::{Coalition, Uav};
use super::contacts::Contacts;
use super::spawn::{Layout, sample_layout};
use super::targets::Pickups;
use super::{SimCommand, SimScene, SimSet, SimStep};
use crate::rng::Rng;
use bevy::prelude::*;
use serde::{Deserialize, Serialize};

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<EpisodeState>()
        .init_resource::<StepInfo>()
        .insert_resource(EpisodeLayout(Layout {
            agv_xz: [0.0; 2],
            targets_xz: Vec::new(),
        }));
    app.add_systems(
        SimStep,
        (
            begin_episode.in_set(SimSet::BeginEpisode),
            score_step.in_set(SimSet::Reward),
        ),
    );
}

/// Where the bodies start this episode.
#[derive(Resource, Clone, Debug)]
pub struct EpisodeLayout(pub Layout);

/// The running episode.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct EpisodeState {
    /// Seed the layout was drawn from.
    pub seed: u64,
    /// Steps taken in this episode.
    pub step: u32,
    /// Sum of rewards so far.
    pub episode_return: f64,
    pub targets_collected: u32,
    pub collisions: u32,
    /// All targets collected (a true end: no bootstrapping).
    pub terminated: bool,
    /// The step limit was reached (bootstrap the value).
    pub truncated: bool,
}

impl EpisodeState {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// The last step's reward, term by term, and what happened in it.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// Sum of the terms below.
    pub reward: f32,
    /// The AGV's step penalty.
    pub agv_step: f32,
    /// The UAV's extra penalty, when it is airborne.
    pub uav_airborne: f32,
    /// The collision penalty, for the contacts that began this step.
    pub collision: f32,
    /// The reward for targets collected this step.
    pub target: f32,
    /// The bonus for collecting the last target.
    pub all_targets: f32,
    pub new_collisions: u32,
    pub new_targets: u32,
    pub airborne: bool,
}

fn begin_episode(
    command: Res<SimCommand>,
    scene: Res<SimScene>,
    mut layout: ResMut<EpisodeLayout>,
    mut state: ResMut<EpisodeState>,
    mut info: ResMut<StepInfo>,
) {
    let SimCommand::Reset { seed } = *command else {
        return;
    };
    let mut rng = Rng::new(seed);
    // The scene was validated drawable; a rare unlucky stream just draws again.
    let drawn = (0..64).find_map(|_| sample_layout(&scene, &mut rng).ok());
    layout.0 = drawn.unwrap_or_else(|| {
        panic!(
            "scene {:?}: no spawn layout found for seed {seed}",
            scene.name
        )
    });
    *state = EpisodeState { seed, ..default() };
    *info = StepInfo::default();
}

fn score_step(
    scene: Res<SimScene>,
    coalition: Res<Coalition>,
    uav: Query<&Uav>,
    contacts: Res<Contacts>,
    pickups: Res<Pickups>,
    mut state: ResMut<EpisodeState>,
    mut info: ResMut<StepInfo>,
) {
    let rewards = &scene.rewards;
    let airborne = uav
        .get(coalition.uav)
        .is_ok_and(|u| u.lift_m > scene.uav.airborne_threshold_m);
    state.step += 1;
    state.collisions += contacts.new;
    state.targets_collected += pickups.new;
    let all_collected = state.targets_collected as usize == scene.targets.len();
    let mut terms = StepInfo {
        agv_step: rewards.agv_step,
        uav_airborne: if airborne {
            rewards.uav_airborne_step
        } else {
            0.0
        },
        collision: if contacts.new > 0 {
            contacts.new as f32 * rewards.collision
        } else {
            0.0
        },
        target: if pickups.new > 0 {
            pickups.new as f32 * rewards.target
        } else {
            0.0
        },
        all_targets: if all_collected && pickups.new > 0 {
            rewards.all_targets
        } else {
            0.0
        },
        new_collisions: contacts.new,
        new_targets: pickups.new,
        airborne,
        reward: 0.0,
    };
    terms.reward =
        terms.agv_step + terms.uav_airborne + terms.collision + terms.target + terms.all_targets;
    state.episode_return += f64::from(terms.reward);
    state.terminated = all_collected;
    state.truncated = !all_collected && state.step >= scene.episode.max_steps;
    *info = terms;
}
