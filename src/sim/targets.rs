//! The cargo: sensor spheres placed at the start of each episode, collected when the AGV
//! (low targets) or the UAV (high targets) touches one. A collected target leaves the
//! rays' world until the next episode. With several coalitions a target counts for
//! whoever reaches it; when two reach it in the same step, the lower index has it.

use super::arena::RayTag;
use super::coalition::{Agv, Coalitions, Uav, uav_center};
use super::{EpisodeLayout, SimScene, SimSet, SimStep};
use crate::scene::geometry::box_distance_sq;
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<Pickups>();
    app.add_systems(Startup, spawn_targets);
    app.add_systems(
        SimStep,
        (
            place_targets.in_set(SimSet::Place),
            pick_up.in_set(SimSet::Pickup),
        ),
    );
}

/// A target sphere; `index` is its position in the scene's list.
#[derive(Component, Clone, Copy, Debug)]
pub struct Cargo {
    pub index: usize,
    pub collected: bool,
}

/// Targets collected in the last step, per coalition.
#[derive(Resource, Clone, Debug, Default)]
pub struct Pickups {
    pub new: Vec<u32>,
}

fn spawn_targets(mut commands: Commands, scene: Res<SimScene>) {
    for (index, target) in scene.targets.iter().enumerate() {
        commands.spawn((
            Name::new(format!("target {}", target.name)),
            Cargo {
                index,
                collected: false,
            },
            RayTag::Target,
            Transform::from_xyz(0.0, target.height_m, 0.0),
            Collider::ball(target.radius_m),
            Sensor,
        ));
    }
}

fn place_targets(
    mut commands: Commands,
    scene: Res<SimScene>,
    layout: Res<EpisodeLayout>,
    mut targets: Query<(Entity, &mut Cargo, &mut Transform)>,
) {
    for (entity, mut cargo, mut transform) in &mut targets {
        let [x, z] = layout.0.targets_xz[cargo.index];
        transform.translation = Vec3::new(x, scene.targets[cargo.index].height_m, z);
        cargo.collected = false;
        commands.entity(entity).remove::<ColliderDisabled>();
    }
}

fn pick_up(
    mut commands: Commands,
    scene: Res<SimScene>,
    coalitions: Res<Coalitions>,
    bodies: Query<&Transform, With<Agv>>,
    uav: Query<&Uav>,
    mut targets: Query<(Entity, &mut Cargo, &Transform), Without<Agv>>,
    mut pickups: ResMut<Pickups>,
) {
    pickups.new.clear();
    pickups.new.resize(coalitions.len(), 0);
    let tolerance = scene.physics.contact_tolerance_m;
    for (i, coalition) in coalitions.iter().enumerate() {
        let (Ok(agv), Ok(uav)) = (bodies.get(coalition.agv), uav.get(coalition.uav)) else {
            continue;
        };
        let agv_center = agv.translation.to_array();
        let uav_center = uav_center(&scene, agv.translation, uav).to_array();
        for (entity, mut cargo, transform) in &mut targets {
            if cargo.collected {
                continue;
            }
            let reach = scene.targets[cargo.index].radius_m + tolerance;
            let p = transform.translation.to_array();
            let touched = box_distance_sq(p, agv_center, scene.agv.half_extents_m) <= reach * reach
                || box_distance_sq(p, uav_center, scene.uav.half_extents_m) <= reach * reach;
            if touched {
                cargo.collected = true;
                pickups.new[i] += 1;
                commands.entity(entity).insert(ColliderDisabled);
            }
        }
    }
}
