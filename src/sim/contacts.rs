//! Collisions: the AGV or the UAV touching a rack, a wall or another coalition's AGV or
//! UAV, counted once when the contact begins (not once per step it lasts), and charged to
//! every coalition involved. Touching is tested after rapier's step, at the
//! bodies' new poses, with each body's box grown by the scene's contact tolerance.
//! (Rapier's narrow-phase manifolds date from the start of the step and are not refreshed
//! for a body resting on a wall, so they cannot tell when a contact ends.)

use super::arena::Obstacle;
use super::coalition::{Agv, CoalitionId, Coalitions, Uav, uav_center};
use super::{SimCommand, SimScene, SimSet, SimStep};
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    let scene = app.world().resource::<SimScene>().0.clone();
    let grown = |half: [f32; 3]| {
        let t = scene.physics.contact_tolerance_m;
        Collider::cuboid(half[0] + t, half[1] + t, half[2] + t)
    };
    app.insert_resource(ContactProbes {
        agv: grown(scene.agv.half_extents_m),
        uav: grown(scene.uav.half_extents_m),
    });
    app.init_resource::<Contacts>();
    app.add_systems(SimStep, track_contacts.in_set(SimSet::Contacts));
}

/// The coalition's boxes grown by the contact tolerance.
#[derive(Resource)]
struct ContactProbes {
    agv: Collider,
    uav: Collider,
}

/// The (coalition collider, obstacle or other coalition's collider) pairs touching now,
/// and how many began this step, per coalition.
#[derive(Resource, Clone, Debug, Default)]
pub struct Contacts {
    pub touching: Vec<(Entity, Entity)>,
    pub new: Vec<u32>,
}

fn track_contacts(
    rapier: ReadRapierContext,
    scene: Res<SimScene>,
    command: Res<SimCommand>,
    coalitions: Res<Coalitions>,
    probes: Res<ContactProbes>,
    agv: Query<&Transform, With<Agv>>,
    uav: Query<&Uav>,
    obstacles: Query<(), With<Obstacle>>,
    members: Query<&CoalitionId>,
    mut contacts: ResMut<Contacts>,
) {
    let Ok(context) = rapier.single() else {
        return;
    };
    let mut touching = Vec::new();
    let mut begun = vec![0; coalitions.len()];
    for (i, coalition) in coalitions.iter().enumerate() {
        let (Ok(agv), Ok(uav)) = (agv.get(coalition.agv), uav.get(coalition.uav)) else {
            continue;
        };
        let bodies = [
            (coalition.agv, agv.translation, &probes.agv),
            (
                coalition.uav,
                uav_center(&scene, agv.translation, uav),
                &probes.uav,
            ),
        ];
        // Everything solid but this coalition's own body (its AGV and the UAV on it).
        let filter = QueryFilter::new()
            .exclude_sensors()
            .exclude_rigid_body(coalition.agv);
        let mut mine = Vec::new();
        for (body, position, probe) in bodies {
            context.intersect_shape(position, Quat::IDENTITY, &*probe.raw, filter, |hit| {
                let other_coalition = members.get(hit).is_ok_and(|id| id.0 != i);
                if obstacles.contains(hit) || other_coalition {
                    mine.push((body, hit));
                }
                true
            });
        }
        mine.sort();
        begun[i] = mine
            .iter()
            .filter(|p| !contacts.touching.contains(p))
            .count() as u32;
        touching.extend(mine);
    }
    touching.sort();
    contacts.new = match *command {
        SimCommand::Step => begun,
        SimCommand::Reset { .. } => vec![0; coalitions.len()],
    };
    contacts.touching = touching;
}
