//! The AGV's safety field (`agv_safety_margin_m`, with `agv_path_velocity_gain`; off by
//! default): of the velocity the policy wants, what approaches a rack or wall faster
//! than the AGV could brake to a stop `margin` short of it is taken off, as a warehouse
//! AGV's safety laser scanner slows it inside its protective field (ISO 3691-4). Motion
//! along a face or away from it is left as it is.
//!
//! Per wall and rack, with `g` the gap between the AGV's footprint and it, `o` the unit
//! direction towards it and `h = g − margin`, the approach speed `w · o` may be at most
//! `u(h) = min(h / HORIZON_S, √(2 · a_b · h))` (`a_b`: [`BRAKE_SHARE`] of the AGV's
//! acceleration) and `h / HORIZON_S`, below 0, inside the margin: the AGV backs off.
//! The excess goes along `o`, obstacle after obstacle. A discrete-time control barrier
//! function (Ames et al., 2019) on `h`, with the braking curve's square root where the
//! AGV is too fast for the linear one.
//!
//! Why: the shelves policies, blind to the racks but for the path guide (docs/training.md,
//! "What the networks see"), finished their episodes with 1–3 collisions each, nearly
//! all the AGV scraping a long rack's side while it carried the UAV (docs/training.md,
//! "The AGV's safety field"); at −30 each they are most of the return's gap to the
//! planner's.

use crate::floor_grid::{AgvMotion, FloorPlan};
use bevy::math::Vec2;

/// Time the approach to the margin takes, each second `1 / HORIZON_S` of the gap left:
/// two decisions at period 20 and 50 Hz.
pub const HORIZON_S: f32 = 0.8;
/// Share of the AGV's acceleration the braking curve asks of it; the rest is the held
/// command's slack.
pub const BRAKE_SHARE: f32 = 0.5;

/// The fastest the AGV may approach an obstacle `h` metres beyond the margin (m/s;
/// below 0: backing off).
fn approach_limit(h: f32, motion: AgvMotion) -> f32 {
    let linear = h / HORIZON_S;
    if h <= 0.0 {
        linear
    } else {
        linear.min((2.0 * BRAKE_SHARE * motion.max_accel_mps2 * h).sqrt())
    }
}

/// `wanted` (the AGV's velocity over the floor, in units of its top speed) with its
/// approach to each of `plan`'s racks and walls limited for an AGV at `agv` (metres).
pub fn limit_approach(
    plan: &FloorPlan,
    motion: AgvMotion,
    margin_m: f32,
    agv: Vec2,
    wanted: Vec2,
) -> Vec2 {
    plan.obstacle_gaps(agv).fold(wanted, |w, (gap, towards)| {
        let limit = approach_limit(gap - margin_m, motion) / motion.top_speed_mps;
        let excess = w.dot(towards) - limit;
        if excess > 0.0 {
            w - excess * towards
        } else {
            w
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Rack;

    /// A 20 × 20 m floor, an AGV of 1.2 × 1.2 m, one 8 × 2 m rack at the centre.
    fn floor() -> (FloorPlan, AgvMotion) {
        let motion = AgvMotion {
            top_speed_mps: 4.0,
            max_accel_mps2: 3.0,
        };
        let plan = FloorPlan {
            size_x_m: 20.0,
            size_z_m: 20.0,
            agv_half_m: (0.6, 0.6),
            racks: vec![Rack {
                name: "R".into(),
                center_m: (0.0, 0.0),
                size_m: [8.0, 3.0, 2.0],
            }],
            uav_range_m: None,
            agv_motion: Some(motion),
        };
        (plan, motion)
    }

    #[test]
    fn the_limit_is_the_linear_approach_near_and_the_braking_curve_far() {
        let (_, motion) = floor();
        // h = 0.4 m: 0.4 / 0.8 = 0.5 m/s under √(2 · 1.5 · 0.4) = 1.10.
        assert!((approach_limit(0.4, motion) - 0.5).abs() < 1e-6);
        // h = 3 m: √(2 · 1.5 · 3) = 3 m/s under 3 / 0.8 = 3.75.
        assert!((approach_limit(3.0, motion) - 3.0).abs() < 1e-6);
        // Inside the margin: back off.
        assert!((approach_limit(-0.08, motion) + 0.1).abs() < 1e-6);
    }

    #[test]
    fn the_approach_to_a_face_is_cut_and_the_motion_along_it_kept() {
        let (plan, motion) = floor();
        // The AGV 0.5 m off the rack's +Z side (its centre at z = 1 + 0.6 + 0.5), wanting
        // full speed at 45° into the side: its approach limited to (0.5 − 0.1) / 0.8 =
        // 0.5 m/s = 0.125 of top speed, its speed along X kept.
        let wanted = Vec2::new(0.6, -0.6);
        let w = limit_approach(&plan, motion, 0.1, Vec2::new(0.0, 2.1), wanted);
        assert!((w.x - 0.6).abs() < 1e-6, "{w}");
        assert!((w.y + 0.125).abs() < 1e-6, "{w}");
        // Driving away from it, nothing changes.
        let away = Vec2::new(0.3, 0.6);
        assert_eq!(
            limit_approach(&plan, motion, 0.1, Vec2::new(0.0, 2.1), away),
            away
        );
    }

    #[test]
    fn at_a_corner_both_faces_limit_and_inside_the_margin_the_agv_backs_off() {
        let (plan, motion) = floor();
        // Touching the rack's +X end (centre at x = 4 + 0.6): pushed back at
        // 0.1 / 0.8 = 0.125 m/s whatever it wants into the end.
        let w = limit_approach(
            &plan,
            motion,
            0.1,
            Vec2::new(4.6, 0.0),
            Vec2::new(-1.0, 0.0),
        );
        assert!((w.x - 0.125 / 4.0).abs() < 1e-6, "{w}");
        // Near the room's +X and +Z corner: both walls limit.
        let corner = Vec2::new(10.0 - 0.6 - 0.5, 10.0 - 0.6 - 0.5);
        let w = limit_approach(&plan, motion, 0.1, corner, Vec2::new(0.7, 0.7));
        assert!(
            (w.x - 0.125).abs() < 1e-6 && (w.y - 0.125).abs() < 1e-6,
            "{w}"
        );
    }
}
