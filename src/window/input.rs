//! Keyboard and gamepad → the coalition's action. Analog stick and trigger values pass
//! through unchanged; the keyboard gives ±1. Key map (world-fixed; on the top-down view W
//! is up the screen): W/S or ↑/↓ drive along −Z/+Z, A/D or ←/→ along −X/+X, R or Space
//! lifts the UAV, F or Left Shift lowers it; in a `Free` scene I/K fly the UAV along −Z/+Z
//! and J/L along −X/+X. Gamepad: left stick drives, the right stick's Y or the triggers
//! (right up, left down) move the UAV; in a `Free` scene the right stick flies it and
//! the triggers alone lift it ([`PilotMapping`]).

use crate::sim::{Action, NO_ACTION};
use bevy::input::gamepad::{GamepadConnection, GamepadConnectionEvent};
use bevy::prelude::*;

/// Reads keyboard and gamepads into [`PilotInput`] every frame (needs Bevy's `InputPlugin`).
pub fn plugin(app: &mut App) {
    app.init_resource::<PilotInput>();
    app.init_resource::<PilotMapping>();
    app.add_systems(PreUpdate, read_pilot_input.after(bevy::input::InputSystems));
}

/// Where the current action comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InputSource {
    #[default]
    None,
    Keyboard,
    Gamepad,
}

/// How the gamepad's right stick maps: to the lift (tethered scenes) or to the UAV's
/// horizontal flight (`Free` scenes, where the triggers lift).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PilotMapping {
    pub free_flight: bool,
}

/// The pilot's action this frame, and gamepad plug events.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct PilotInput {
    /// The action (see [`crate::sim::Control`]), each entry in [−1, 1].
    pub action: Action,
    pub source: InputSource,
    /// Gamepad unplug events seen since the start (a counter, so a consumer that does
    /// not run every frame, like the fixed-step recorder, still sees each one).
    pub unplugs: u64,
    /// Gamepads connected now.
    pub pads: usize,
}

impl PilotInput {
    /// Whether the pilot is touching anything (used to take over from a policy).
    pub fn active(&self) -> bool {
        self.source != InputSource::None
    }
}

/// The action the held keys ask for.
pub fn keyboard_action(keys: &ButtonInput<KeyCode>) -> Action {
    let axis = |plus: &[KeyCode], minus: &[KeyCode]| {
        f32::from(keys.any_pressed(plus.iter().copied()))
            - f32::from(keys.any_pressed(minus.iter().copied()))
    };
    [
        axis(
            &[KeyCode::KeyD, KeyCode::ArrowRight],
            &[KeyCode::KeyA, KeyCode::ArrowLeft],
        ),
        axis(
            &[KeyCode::KeyS, KeyCode::ArrowDown],
            &[KeyCode::KeyW, KeyCode::ArrowUp],
        ),
        axis(
            &[KeyCode::KeyR, KeyCode::Space],
            &[KeyCode::KeyF, KeyCode::ShiftLeft],
        ),
        axis(&[KeyCode::KeyL], &[KeyCode::KeyJ]),
        axis(&[KeyCode::KeyK], &[KeyCode::KeyI]),
    ]
}

/// The action a gamepad's sticks and triggers ask for.
pub fn gamepad_action(pad: &Gamepad, mapping: PilotMapping) -> Action {
    let stick = pad.left_stick();
    let right = pad.right_stick();
    let triggers = pad.get(GamepadButton::RightTrigger2).unwrap_or(0.0)
        - pad.get(GamepadButton::LeftTrigger2).unwrap_or(0.0);
    // Stick up means forward, which is −Z (as W on the keyboard).
    let action = if mapping.free_flight {
        [stick.x, -stick.y, triggers, right.x, -right.y]
    } else {
        let lift = if right.y.abs() >= triggers.abs() {
            right.y
        } else {
            triggers
        };
        [stick.x, -stick.y, lift, 0.0, 0.0]
    };
    action.map(|v| v.clamp(-1.0, 1.0))
}

fn read_pilot_input(
    keys: Res<ButtonInput<KeyCode>>,
    pads: Query<&Gamepad>,
    mapping: Res<PilotMapping>,
    mut connections: MessageReader<GamepadConnectionEvent>,
    mut pilot: ResMut<PilotInput>,
) {
    let keyboard = keyboard_action(&keys);
    let pad = pads
        .iter()
        .map(|pad| gamepad_action(pad, *mapping))
        .find(|a| a.iter().any(|v| *v != 0.0));
    let (action, source) = if keyboard.iter().any(|v| *v != 0.0) {
        (keyboard, InputSource::Keyboard)
    } else if let Some(a) = pad {
        (a, InputSource::Gamepad)
    } else {
        (NO_ACTION, InputSource::None)
    };
    let unplugs = pilot.unplugs
        + connections
            .read()
            .filter(|e| matches!(e.connection, GamepadConnection::Disconnected))
            .count() as u64;
    *pilot = PilotInput {
        action,
        source,
        unplugs,
        pads: pads.iter().count(),
    };
}
