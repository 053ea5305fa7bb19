//! Steps the simulation from `FixedUpdate` at the scene's rate with the pilot's action,
//! starts the next episode when one ends, and handles pause (`P`) and reset (`Backspace`).

use super::input::PilotInput;
use crate::rng::derive_seed;
use crate::sim::episode::EpisodeState;
use crate::sim::{Control, SimCommand, SimStep};
use bevy::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(PostStartup, start_first_episode);
    app.add_systems(Update, session_keys);
    app.add_systems(FixedUpdate, step_simulation);
}

/// What drives the coalition.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The pilot drives with keyboard or gamepad.
    Drive,
}

impl Mode {
    pub fn label(&self) -> &'static str {
        match self {
            Mode::Drive => "drive",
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
    /// The action applied at the last step.
    pub last_action: [f32; 3],
}

impl Session {
    pub fn new(seed: u64) -> Self {
        Session {
            mode: Mode::Drive,
            paused: false,
            seed,
            episodes: 0,
            reset_requested: false,
            last_action: [0.0; 3],
        }
    }
}

fn begin_episode(world: &mut World) {
    let seed = {
        let mut session = world.resource_mut::<Session>();
        let seed = derive_seed(session.seed, session.episodes);
        session.episodes += 1;
        session.reset_requested = false;
        seed
    };
    *world.resource_mut::<SimCommand>() = SimCommand::Reset { seed };
    world.run_schedule(SimStep);
}

fn start_first_episode(world: &mut World) {
    begin_episode(world);
}

fn session_keys(keys: Res<ButtonInput<KeyCode>>, mut session: ResMut<Session>) {
    if keys.just_pressed(KeyCode::KeyP) {
        session.paused = !session.paused;
    }
    if keys.just_pressed(KeyCode::Backspace) {
        session.reset_requested = true;
    }
}

fn step_simulation(world: &mut World) {
    let session = world.resource::<Session>();
    if session.reset_requested || world.resource::<EpisodeState>().done() {
        begin_episode(world);
        return;
    }
    if session.paused {
        return;
    }
    let action = world.resource::<PilotInput>().action;
    world.resource_mut::<Session>().last_action = action;
    world.resource_mut::<Control>().action = action;
    *world.resource_mut::<SimCommand>() = SimCommand::Step;
    world.run_schedule(SimStep);
}
