//! Keyboard and gamepad → the coalition's action. Analog stick and trigger values pass
//! through unchanged; the keyboard gives ±1. Key map (world-fixed; on the top-down view W
//! is up the screen): W/S or ↑/↓ drive along −Z/+Z, A/D or ←/→ along −X/+X, R or Space
//! lifts the UAV, F or Left Shift lowers it. Gamepad: left stick drives, the right stick's
//! Y or the triggers (right up, left down) move the UAV.

use bevy::input::gamepad::{GamepadConnection, GamepadConnectionEvent};
use bevy::prelude::*;

/// Reads keyboard and gamepads into [`PilotInput`] every frame (needs Bevy's `InputPlugin`).
pub fn plugin(app: &mut App) {
    app.init_resource::<PilotInput>();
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

/// The pilot's action this frame, and gamepad plug events.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct PilotInput {
    /// `[a_x, a_y, a_z]`, each in [−1, 1].
    pub action: [f32; 3],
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
pub fn keyboard_action(keys: &ButtonInput<KeyCode>) -> [f32; 3] {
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
    ]
}

/// The action a gamepad's sticks and triggers ask for.
pub fn gamepad_action(pad: &Gamepad) -> [f32; 3] {
    let stick = pad.left_stick();
    let right_y = pad.get(GamepadAxis::RightStickY).unwrap_or(0.0);
    let triggers = pad.get(GamepadButton::RightTrigger2).unwrap_or(0.0)
        - pad.get(GamepadButton::LeftTrigger2).unwrap_or(0.0);
    let lift = if right_y.abs() >= triggers.abs() {
        right_y
    } else {
        triggers
    };
    // Stick up means forward, which is −Z (as W on the keyboard).
    [stick.x, -stick.y, lift].map(|v| v.clamp(-1.0, 1.0))
}

fn read_pilot_input(
    keys: Res<ButtonInput<KeyCode>>,
    pads: Query<&Gamepad>,
    mut connections: MessageReader<GamepadConnectionEvent>,
    mut pilot: ResMut<PilotInput>,
) {
    let keyboard = keyboard_action(&keys);
    let pad = pads
        .iter()
        .map(gamepad_action)
        .find(|a| a.iter().any(|v| *v != 0.0));
    let (action, source) = if keyboard.iter().any(|v| *v != 0.0) {
        (keyboard, InputSource::Keyboard)
    } else if let Some(a) = pad {
        (a, InputSource::Gamepad)
    } else {
        ([0.0; 3], InputSource::None)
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
