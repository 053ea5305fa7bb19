//! Steps the simulation from `FixedUpdate` at the scene's rate: with the pilot's action
//! (drive and record modes), the demo's (replay mode) or a trained policy's (watch mode). It starts the next episode when
//! one ends and handles pause (`P`), reset (`Backspace`) and single steps (`N`, paused).
//! In a scene with several coalitions the pilot drives coalition 0; in watch mode the
//! policy drives every other coalition (and coalition 0 while the pilot lets go), else the
//! others stand still.

use super::autopilot::Autopilot;
use super::input::PilotInput;
use super::recorder::Recorder;
use super::replay::Replayer;
use super::session::{Mode, Session};
use crate::rng::derive_seed;
use crate::sim::episode::{Episodes, StepInfos};
use crate::sim::sensors::{Observation, ObservationLayout};
use crate::sim::{Control, SimCommand, SimStep};
use bevy::prelude::*;

/// Runs the session: needs [`Session`], Bevy's input, and the sim plugin.
pub fn plugin(app: &mut App) {
    app.add_systems(PostStartup, start_first_episode);
    app.add_systems(Update, session_keys);
    app.add_systems(FixedUpdate, step_simulation);
}

fn begin_episode(world: &mut World) {
    let (index, seed, restart) = {
        let mut session = world.resource_mut::<Session>();
        let index = session.episodes;
        session.episodes += 1;
        let restart = std::mem::take(&mut session.reset_requested);
        (index, derive_seed(session.seed, index), restart)
    };
    // A replay starts each of the demo's episodes from the seed it was recorded with.
    let seed = match world.get_resource_mut::<Replayer>() {
        Some(mut replay) => replay.enter_episode(restart).unwrap_or(seed),
        None => seed,
    };
    *world.resource_mut::<SimCommand>() = SimCommand::Reset { seed };
    world.run_schedule(SimStep);
    world.clear_trackers();
    if let Some(mut recorder) = world.get_resource_mut::<Recorder>() {
        recorder.begin_episode(index, seed);
    }
}

fn start_first_episode(world: &mut World) {
    begin_episode(world);
}

fn session_keys(keys: Res<ButtonInput<KeyCode>>, mut session: ResMut<Session>) {
    if keys.just_pressed(KeyCode::KeyP) {
        session.paused = !session.paused;
        session.notice = None;
    }
    if keys.just_pressed(KeyCode::Backspace) {
        session.reset_requested = true;
    }
    if keys.just_pressed(KeyCode::KeyN) && session.paused {
        session.single_step = true;
    }
}

fn step_simulation(world: &mut World) {
    if world.resource::<Session>().mode == Mode::Train {
        return;
    }
    let pilot = *world.resource::<PilotInput>();
    let notice = world
        .get_resource_mut::<Recorder>()
        .and_then(|mut r| r.check_pads(&pilot));
    if let Some(notice) = notice {
        let mut session = world.resource_mut::<Session>();
        session.paused = true;
        session.notice = Some(notice);
    }
    let steps = world
        .get_resource::<Replayer>()
        .map_or(1, |r| r.steps_per_tick());
    for _ in 0..steps {
        let session = world.resource::<Session>();
        let replay_moves_on = world
            .get_resource::<Replayer>()
            .is_some_and(|r| r.starts_new_episode());
        if session.reset_requested || world.resource::<Episodes>()[0].done() || replay_moves_on {
            begin_episode(world);
            return;
        }
        let session = world.resource::<Session>();
        let skipping = world
            .get_resource::<Replayer>()
            .is_some_and(|r| r.skipping());
        if session.paused && !session.single_step && !skipping {
            return;
        }
        if skipping && let Some(mut replay) = world.get_resource_mut::<Replayer>() {
            replay.skip -= 1;
        }
        world.resource_mut::<Session>().single_step = false;
        let obs_len = world.resource::<ObservationLayout>().len();
        let obs_all = world.resource::<Observation>().0.clone();
        let obs_now = obs_all[..obs_len].to_vec();
        let action = match world.get_resource_mut::<Replayer>() {
            Some(mut replay) => match replay.next_action(&obs_now) {
                Some(action) => action,
                None => {
                    let mut session = world.resource_mut::<Session>();
                    session.paused = true;
                    session.notice = Some("the demo has ended".into());
                    return;
                }
            },
            None => match world.get_resource_mut::<Autopilot>() {
                Some(mut autopilot) => {
                    autopilot.decide(&obs_now, pilot.active().then_some(pilot.action))
                }
                None => pilot.action,
            },
        };
        let obs_before = world.get_resource::<Recorder>().map(|_| obs_now);
        let step_before = world.resource::<Episodes>()[0].step;
        world.resource_mut::<Session>().last_action = action;
        let others = match world.get_resource_mut::<Autopilot>() {
            Some(mut autopilot) => autopilot.decide_others(&obs_all[obs_len..], obs_len),
            None => Vec::new(),
        };
        {
            let mut control = world.resource_mut::<Control>();
            control.actions.clear();
            control.actions.push(action);
            control.actions.extend(others);
        }
        *world.resource_mut::<SimCommand>() = SimCommand::Step;
        world.run_schedule(SimStep);
        if let Some(obs) = obs_before {
            let info = world.resource::<StepInfos>()[0];
            let episode = world.resource::<Episodes>()[0];
            let mut recorder = world.resource_mut::<Recorder>();
            recorder.record(obs, step_before, action, info, episode);
            if recorder.finished() {
                world.write_message(AppExit::Success);
                return;
            }
        }
    }
}
