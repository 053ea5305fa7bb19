//! A coalition's action as a scene defines it: [`ACTION_MAX`] entries at most, the first
//! [`super::Scene::action_len`] used (3 tethered, 5 with free flight), and their names.

/// Entries of the widest action (a `Free` scene's); a scene uses the first
/// [`crate::scene::Scene::action_len`] of them.
pub const ACTION_MAX: usize = 5;
/// One coalition's action. A tethered scene's has zeros in its last two entries.
pub type Action = [f32; ACTION_MAX];
/// The action that does nothing.
pub const NO_ACTION: Action = [0.0; ACTION_MAX];
/// Names of the action entries, in order (the paper's axes: x, y over the floor, z up).
pub const ACTION_NAMES: [&str; ACTION_MAX] = [
    "agv_accel_x",
    "agv_accel_y",
    "uav_accel_z",
    "uav_accel_x",
    "uav_accel_y",
];

/// A tethered scene's three entries as an [`Action`].
pub fn tethered(a: [f32; 3]) -> Action {
    [a[0], a[1], a[2], 0.0, 0.0]
}

/// The first `values.len()` (at most [`ACTION_MAX`]) entries of an action, the rest 0.
pub fn action_from(values: &[f32]) -> Action {
    let mut action = NO_ACTION;
    for (slot, v) in action.iter_mut().zip(values) {
        *slot = *v;
    }
    action
}
