//! Episodes and rewards: the seeded layout at the start, then each step's reward terms
//! (paper §4.2.1), termination when every target is collected and truncation at the step
//! limit. With several coalitions each has its own return, pick-ups and collisions; the
//! step count, termination (every target collected, by anyone) and truncation are shared,
//! and the last target's bonus goes to every coalition (they finish the job together).

use super::coalition::{Coalitions, Uav};
use super::contacts::Contacts;
use super::targets::Pickups;
use super::{EpisodeLayout, SimCommand, SimScene, SimSet, SimStep};
use crate::rng::Rng;
use crate::scene::spawn::{Layout, sample_layout};
use bevy::prelude::*;
use serde::{Deserialize, Serialize};

pub(super) fn plugin(app: &mut App) {
    let n = app.world().resource::<SimScene>().coalition_count();
    app.insert_resource(Episodes(vec![EpisodeState::default(); n]))
        .insert_resource(StepInfos(vec![StepInfo::default(); n]))
        .insert_resource(EpisodeLayout(Layout {
            agvs_xz: vec![[0.0; 2]; n],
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

/// The running episode of every coalition, in index order.
#[derive(Resource, Clone, Debug, PartialEq, Deref)]
pub struct Episodes(pub Vec<EpisodeState>);

/// The last step of every coalition, in index order.
#[derive(Resource, Clone, Debug, PartialEq, Deref)]
pub struct StepInfos(pub Vec<StepInfo>);

/// The running episode, as one coalition lives it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct EpisodeState {
    /// Seed the layout was drawn from.
    pub seed: u64,
    /// Steps taken in this episode.
    pub step: u32,
    /// Sum of this coalition's rewards so far.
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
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
    mut episodes: ResMut<Episodes>,
    mut infos: ResMut<StepInfos>,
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
    for state in episodes.0.iter_mut() {
        *state = EpisodeState { seed, ..default() };
    }
    for info in infos.0.iter_mut() {
        *info = StepInfo::default();
    }
}

fn score_step(
    scene: Res<SimScene>,
    coalitions: Res<Coalitions>,
    uav: Query<&Uav>,
    contacts: Res<Contacts>,
    pickups: Res<Pickups>,
    mut episodes: ResMut<Episodes>,
    mut infos: ResMut<StepInfos>,
) {
    let rewards = &scene.rewards;
    let collected_before: u32 = episodes.iter().map(|e| e.targets_collected).sum();
    let new_targets: u32 = pickups.new.iter().sum();
    let all_collected = (collected_before + new_targets) as usize == scene.targets.len();
    for (i, coalition) in coalitions.iter().enumerate() {
        let (new_collisions, new_picked) = (contacts.new[i], pickups.new[i]);
        let airborne = uav.get(coalition.uav).is_ok_and(|u| u.is_airborne(&scene));
        let state = &mut episodes.0[i];
        state.step += 1;
        state.collisions += new_collisions;
        state.targets_collected += new_picked;
        let mut terms = StepInfo {
            agv_step: rewards.agv_step,
            uav_airborne: if airborne {
                rewards.uav_airborne_step
            } else {
                0.0
            },
            collision: if new_collisions > 0 {
                new_collisions as f32 * rewards.collision
            } else {
                0.0
            },
            target: if new_picked > 0 {
                new_picked as f32 * rewards.target
            } else {
                0.0
            },
            all_targets: if all_collected && new_targets > 0 {
                rewards.all_targets
            } else {
                0.0
            },
            new_collisions,
            new_targets: new_picked,
            airborne,
            reward: 0.0,
        };
        terms.reward = terms.agv_step
            + terms.uav_airborne
            + terms.collision
            + terms.target
            + terms.all_targets;
        state.episode_return += f64::from(terms.reward);
        state.terminated = all_collected;
        state.truncated = !all_collected && state.step >= scene.episode.max_steps;
        infos.0[i] = terms;
    }
}
