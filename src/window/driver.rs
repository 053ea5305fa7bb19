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

/// What drives the coalition.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The pilot drives with keyboard or gamepad.
    Drive,
    /// The pilot drives and every step goes to a demo file.
    Record,
    /// A demo file's actions drive, step by step or at speed.
    Replay,
    /// A trained policy drives; the pilot may take over.
    Watch,
    /// The window shows a run training on another thread; nothing steps here.
    Train,
}

impl Mode {
    pub fn label(&self) -> &'static str {
        match self {
            Mode::Drive => "drive",
            Mode::Record => "record",
            Mode::Replay => "replay",
            Mode::Watch => "watch",
            Mode::Train => "train",
        }
    }
}

/// The window's run: mode, pause, and the episode seeds.
#[derive(Resource, Clone, Debug)]
pub struct Session {
    pub mode: Mode,
    pub paused: bool,
    /// Seed of the run; episode `e` is seeded `derive_seed(seed, e)`.
    pub seed: u64,
    /// Episodes started so far.
    pub episodes: u64,
    pub reset_requested: bool,
    /// One step is due while paused (`N`).
    pub single_step: bool,
    /// The action applied at the last step.
    pub last_action: crate::sim::Action,
    /// Why the session paused itself, shown in the HUD.
    pub notice: Option<String>,
}

impl Session {
    pub fn new(mode: Mode, seed: u64) -> Self {
        Session {
            mode,
            paused: false,
            seed,
            episodes: 0,
            reset_requested: false,
            single_step: false,
            last_action: crate::sim::NO_ACTION,
            notice: None,
        }
    }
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
