//! A person's hands on the window's keys, driven by the planner: what `agvuav expert
//! --keyboard` records. Each action entry is a pair of keys, so it is −1, 0 or +1 (as
//! `window::input::keyboard_action` gives it), and a key changes no faster than a person
//! reacts: once an entry changes it is held for [`REACTION_HOLD_S`] before it may change
//! again. The planner is asked every env step (a person watches continuously) and its
//! continuous choice is snapped to the keys; what is pressed is recorded, with no clean
//! label beside it, as `record` writes a person's drive.

use crate::sim::{ACTION_MAX, Action, NO_ACTION};

/// The shortest time between two changes of one key pair, seconds: a person's simple
/// reaction time to a seen cue is about 0.2 s (choice reactions are slower).
pub const REACTION_HOLD_S: f32 = 0.2;

/// Below this magnitude the planner's entry leaves both keys of its pair up: a person
/// presses a key when the wish is clear, not for a nudge.
pub const PRESS_THRESHOLD: f32 = 0.5;

/// The keys held down now and how long each pair has been as it is.
#[derive(Clone, Debug)]
pub struct KeyboardHands {
    hold_steps: u32,
    pressed: Action,
    /// Env steps since each entry last changed.
    unchanged_for: [u32; ACTION_MAX],
}

impl KeyboardHands {
    /// Hands for a simulation stepping at `step_hz`.
    pub fn new(step_hz: f32) -> Self {
        let hold_steps = (REACTION_HOLD_S * step_hz).round().max(1.0) as u32;
        KeyboardHands {
            hold_steps,
            pressed: NO_ACTION,
            unchanged_for: [hold_steps; ACTION_MAX],
        }
    }

    /// Env steps a key pair is held after a change.
    pub fn hold_steps(&self) -> u32 {
        self.hold_steps
    }

    /// All keys released, ready at once (a new episode: the person lets go).
    pub fn release(&mut self) {
        self.pressed = NO_ACTION;
        self.unchanged_for = [self.hold_steps; ACTION_MAX];
    }

    /// The keys pressed for this env step, given what the planner would do now.
    pub fn press(&mut self, wish: &Action) -> Action {
        for (k, &w) in wish.iter().enumerate() {
            let want = snap(w);
            if want != self.pressed[k] && self.unchanged_for[k] >= self.hold_steps {
                self.pressed[k] = want;
                self.unchanged_for[k] = 0;
            }
            self.unchanged_for[k] = self.unchanged_for[k].saturating_add(1);
        }
        self.pressed
    }
}

/// An entry as a key pair gives it: −1, 0 or +1.
fn snap(wish: f32) -> f32 {
    if wish >= PRESS_THRESHOLD {
        1.0
    } else if wish <= -PRESS_THRESHOLD {
        -1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_are_key_states() {
        let mut hands = KeyboardHands::new(50.0);
        let pressed = hands.press(&[0.9, -0.7, 0.3, -0.2, 0.0]);
        assert_eq!(pressed, [1.0, -1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn a_key_changes_no_faster_than_the_reaction_hold() {
        let mut hands = KeyboardHands::new(50.0);
        assert_eq!(hands.hold_steps(), 10);
        assert_eq!(hands.press(&[1.0, 0.0, 0.0, 0.0, 0.0])[0], 1.0);
        // The wish flips at once, but the key stays down for the hold (10 steps in all)…
        for _ in 1..10 {
            assert_eq!(hands.press(&[-1.0, 0.0, 0.0, 0.0, 0.0])[0], 1.0);
        }
        // …and then follows.
        assert_eq!(hands.press(&[-1.0, 0.0, 0.0, 0.0, 0.0])[0], -1.0);
        // Another entry is a key pair of its own, free to change at once.
        assert_eq!(hands.press(&[-1.0, 1.0, 0.0, 0.0, 0.0])[1], 1.0);
        hands.release();
        assert_eq!(hands.press(&[0.0; 5]), [0.0; 5]);
    }
}
