//! Seeded start layouts: where the AGV and each target appear in an episode. Random
//! placements are drawn by rejection, never inside or against a rack or a wall, and every
//! target stands where the AGV can drive below it. Pure functions, no Bevy.

use super::geometry::{footprint_hits_rack, sphere_hits_rack};
use crate::rng::Rng;
use crate::scene::{Placement, Scene};
use std::fmt;

/// Floor positions (X, Z) of the AGV and of each target, in scene order.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub agv_xz: [f32; 2],
    pub targets_xz: Vec<[f32; 2]>,
}

/// No free place was found within the scene's `max_tries`.
#[derive(Clone, Debug, PartialEq)]
pub struct SpawnError {
    pub what: String,
    pub tries: u32,
}

impl fmt::Display for SpawnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "no free floor found for {} in {} random draws: the racks or clearances leave too little room",
            self.what, self.tries
        )
    }
}

impl std::error::Error for SpawnError {}

/// Draws one episode's layout from `rng`.
pub fn sample_layout(scene: &Scene, rng: &mut Rng) -> Result<Layout, SpawnError> {
    let agv_half = [scene.agv.half_extents_m[0], scene.agv.half_extents_m[2]];
    let clearance = scene.spawn.clearance_m;
    let (room_x, room_z) = (scene.room.size_x_m / 2.0, scene.room.size_z_m / 2.0);
    let agv_free = |xz: [f32; 2]| {
        !scene
            .racks
            .iter()
            .any(|r| footprint_hits_rack(xz, agv_half, clearance, r))
    };

    let agv_xz = match scene.spawn.agv {
        Placement::Fixed(x, z) => [x, z],
        Placement::Random => {
            let (mx, mz) = (
                room_x - agv_half[0] - clearance,
                room_z - agv_half[1] - clearance,
            );
            draw(rng, scene.spawn.max_tries, "the AGV", |rng| {
                let xz = [rng.range_f32(-mx, mx), rng.range_f32(-mz, mz)];
                agv_free(xz).then_some(xz)
            })?
        }
    };

    let mut targets_xz: Vec<[f32; 2]> = Vec::with_capacity(scene.targets.len());
    for (i, target) in scene.targets.iter().enumerate() {
        let xz = match target.placement {
            Placement::Fixed(x, z) => [x, z],
            Placement::Random => {
                let inset_x = agv_half[0].max(target.radius_m) + clearance;
                let inset_z = agv_half[1].max(target.radius_m) + clearance;
                let (mx, mz) = (room_x - inset_x, room_z - inset_z);
                let what = format!("target {:?}", target.name);
                draw(rng, scene.spawn.max_tries, &what, |rng| {
                    let xz = [rng.range_f32(-mx, mx), rng.range_f32(-mz, mz)];
                    let centre = [xz[0], target.height_m, xz[1]];
                    let far_from_agv = dist2(xz, agv_xz) >= scene.spawn.min_target_distance_m;
                    let in_rack = scene
                        .racks
                        .iter()
                        .any(|r| sphere_hits_rack(centre, target.radius_m + clearance, r));
                    let apart = scene.targets[..i]
                        .iter()
                        .zip(&targets_xz)
                        .all(|(other, oxz)| {
                            let dy = other.height_m - target.height_m;
                            let d2 = dist2(xz, *oxz).powi(2) + dy * dy;
                            d2.sqrt() >= other.radius_m + target.radius_m + clearance
                        });
                    (far_from_agv && !in_rack && apart && agv_free(xz)).then_some(xz)
                })?
            }
        };
        targets_xz.push(xz);
    }
    Ok(Layout { agv_xz, targets_xz })
}

fn draw(
    rng: &mut Rng,
    tries: u32,
    what: &str,
    mut attempt: impl FnMut(&mut Rng) -> Option<[f32; 2]>,
) -> Result<[f32; 2], SpawnError> {
    (0..tries)
        .find_map(|_| attempt(rng))
        .ok_or_else(|| SpawnError {
            what: what.to_string(),
            tries,
        })
}

fn dist2(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}
