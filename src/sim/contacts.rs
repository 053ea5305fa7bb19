//! Collisions: a contact of the AGV or the UAV with a rack or a wall, from rapier's
//! narrow phase, counted once when it begins (not once per step it lasts).

use super::arena::Obstacle;
use super::coalition::Coalition;
use super::{SimCommand, SimScene, SimSet, SimStep};
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<Contacts>();
    app.add_systems(SimStep, track_contacts.in_set(SimSet::Contacts));
}

/// The (coalition collider, obstacle) pairs touching now, and how many began this step.
#[derive(Resource, Clone, Debug, Default)]
pub struct Contacts {
    pub touching: Vec<(Entity, Entity)>,
    pub new: u32,
}

fn track_contacts(
    rapier: ReadRapierContext,
    scene: Res<SimScene>,
    command: Res<SimCommand>,
    coalition: Res<Coalition>,
    obstacles: Query<(), With<Obstacle>>,
    mut contacts: ResMut<Contacts>,
) {
    let Ok(context) = rapier.single() else {
        return;
    };
    let tolerance = scene.physics.contact_tolerance_m;
    let mut touching = Vec::new();
    for body in [coalition.agv, coalition.uav] {
        for pair in context.contact_pairs_with(body) {
            let other = if pair.collider1() == Some(body) {
                pair.collider2()
            } else {
                pair.collider1()
            };
            let Some(other) = other.filter(|e| obstacles.contains(*e)) else {
                continue;
            };
            let touches = pair
                .manifolds()
                .any(|m| m.points().any(|p| p.dist() <= tolerance));
            if touches {
                touching.push((body, other));
            }
        }
    }
    touching.sort();
    touching.dedup();
    contacts.new = match *command {
        SimCommand::Step => touching
            .iter()
            .filter(|p| !contacts.touching.contains(p))
            .count() as u32,
        SimCommand::Reset { .. } => 0,
    };
    contacts.touching = touching;
}
