//! The window's run as every plugin reads it: the [`Mode`] (what drives the coalition)
//! and the [`Session`] (pause, reset, the episode seeds, the last action).

use bevy::prelude::*;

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
