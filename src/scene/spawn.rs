//! Seeded start layouts: where each coalition's AGV and each target appear in an episode.
//! Random placements are drawn by rejection, never inside or against a rack or a wall;
//! every floor target stands where the AGV can drive below it, a rack's target anywhere
//! on its top. Pure functions, no Bevy.

use super::geometry::{footprint_hits_rack, sphere_hits_rack};
use super::{Area, Placement, Scene, TargetPlacement};
use crate::rng::Rng;
use std::fmt;

/// Floor positions (X, Z) of every coalition's AGV and of each target, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// One per coalition: coalition 0 first, drawn exactly as a one-coalition scene draws it.
    pub agvs_xz: Vec<[f32; 2]>,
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

/// Draws one episode's layout from `rng`: the first AGV (where `spawn.agv` says), the other
/// coalitions' AGVs (always at random, each clear of those before it), then the targets
/// (each far enough from every AGV).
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
        Placement::Random | Placement::InArea { .. } => {
            draw_agv(scene, rng, "the AGV", &[], scene.spawn.agv.area())?
        }
    };
    let mut agvs_xz = vec![agv_xz];
    for i in 1..scene.coalition_count() {
        let what = format!("coalition {i}'s AGV");
        let xz = draw_agv(scene, rng, &what, &agvs_xz, None)?;
        agvs_xz.push(xz);
    }

    let mut targets_xz: Vec<[f32; 2]> = Vec::with_capacity(scene.targets.len());
    for (i, target) in scene.targets.iter().enumerate() {
        let xz = match &target.placement {
            TargetPlacement::Fixed(x, z) => [*x, *z],
            TargetPlacement::Random | TargetPlacement::InArea { .. } => {
                let inset_x = agv_half[0].max(target.radius_m) + clearance;
                let inset_z = agv_half[1].max(target.radius_m) + clearance;
                let (mx, mz) = (room_x - inset_x, room_z - inset_z);
                let what = format!("target {:?}", target.name);
                let ((x0, x1), (z0, z1)) = drawn_area(target.placement.area(), mx, mz, &what)?;
                draw(rng, scene.spawn.max_tries, &what, |rng| {
                    let xz = [rng.range_f32(x0, x1), rng.range_f32(z0, z1)];
                    let centre = [xz[0], target.height_m, xz[1]];
                    let in_rack = scene
                        .racks
                        .iter()
                        .any(|r| sphere_hits_rack(centre, target.radius_m + clearance, r));
                    let fits = target_fits(scene, i, xz, &agvs_xz, &targets_xz);
                    (fits && !in_rack && agv_free(xz)).then_some(xz)
                })?
            }
            TargetPlacement::OnRack(_) => {
                let what = format!("target {:?}", target.name);
                let rack = scene.rack_below(target).ok_or_else(|| SpawnError {
                    what: what.clone(),
                    tries: 0,
                })?;
                // Anywhere on the rack's top, the sphere within its footprint. No distance
                // from the AGVs is kept: none stands below it, and an AGV beside a short
                // rack may be within `min_target_distance_m` of all of its top.
                let (cx, cz) = rack.center_m;
                let mx = (rack.size_m[0] / 2.0 - target.radius_m).max(0.0);
                let mz = (rack.size_m[2] / 2.0 - target.radius_m).max(0.0);
                draw(rng, scene.spawn.max_tries, &what, |rng| {
                    let xz = [cx + rng.range_f32(-mx, mx), cz + rng.range_f32(-mz, mz)];
                    target_fits(scene, i, xz, &[], &targets_xz).then_some(xz)
                })?
            }
        };
        targets_xz.push(xz);
    }
    Ok(Layout {
        agvs_xz,
        targets_xz,
    })
}

/// Whether target `i` at `xz` keeps `min_target_distance_m` from every AGV of `agvs_xz`
/// and its clearance from the targets placed before it.
fn target_fits(
    scene: &Scene,
    i: usize,
    xz: [f32; 2],
    agvs_xz: &[[f32; 2]],
    targets_xz: &[[f32; 2]],
) -> bool {
    let target = &scene.targets[i];
    let far_from_agv = agvs_xz
        .iter()
        .all(|agv| dist2(xz, *agv) >= scene.spawn.min_target_distance_m);
    let apart = scene.targets[..i]
        .iter()
        .zip(targets_xz)
        .all(|(other, oxz)| {
            let dy = other.height_m - target.height_m;
            let d2 = dist2(xz, *oxz).powi(2) + dy * dy;
            d2.sqrt() >= other.radius_m + target.radius_m + scene.spawn.clearance_m
        });
    far_from_agv && apart
}

/// A random AGV place (within `area` where given) clear of every rack and of the
/// footprints in `others` (by the scene's clearance).
fn draw_agv(
    scene: &Scene,
    rng: &mut Rng,
    what: &str,
    others: &[[f32; 2]],
    area: Option<Area>,
) -> Result<[f32; 2], SpawnError> {
    let agv_half = [scene.agv.half_extents_m[0], scene.agv.half_extents_m[2]];
    let clearance = scene.spawn.clearance_m;
    let (room_x, room_z) = (scene.room.size_x_m / 2.0, scene.room.size_z_m / 2.0);
    let (mx, mz) = (
        room_x - agv_half[0] - clearance,
        room_z - agv_half[1] - clearance,
    );
    let ((x0, x1), (z0, z1)) = drawn_area(area, mx, mz, what)?;
    draw(rng, scene.spawn.max_tries, what, |rng| {
        let xz = [rng.range_f32(x0, x1), rng.range_f32(z0, z1)];
        let free = !scene
            .racks
            .iter()
            .any(|r| footprint_hits_rack(xz, agv_half, clearance, r));
        let apart = others.iter().all(|o| {
            (xz[0] - o[0]).abs() >= 2.0 * agv_half[0] + clearance
                || (xz[1] - o[1]).abs() >= 2.0 * agv_half[1] + clearance
        });
        (free && apart).then_some(xz)
    })
}

/// The ranges a centre is drawn from: `±mx`, `±mz` (the whole free floor), or the part of
/// `area` within them (none of it: nothing can be placed there).
fn drawn_area(
    area: Option<Area>,
    mx: f32,
    mz: f32,
    what: &str,
) -> Result<((f32, f32), (f32, f32)), SpawnError> {
    match area {
        None => Ok(((-mx, mx), (-mz, mz))),
        Some(area) => area
            .within(mx, mz)
            .map(|a| (a.x_m, a.z_m))
            .ok_or_else(|| SpawnError {
                what: what.to_string(),
                tries: 0,
            }),
    }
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
