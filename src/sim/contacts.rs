//! Collisions: the AGV or the UAV touching a rack or a wall, counted once when the contact
//! begins (not once per step it lasts). Touching is tested after rapier's step, at the
//! bodies' new poses, with each body's box grown by the scene's contact tolerance.
//! (Rapier's narrow-phase manifolds date from the start of the step and are not refreshed
//! for a body resting on a wall, so they cannot tell when a contact ends.)

use super::arena::Obstacle;
use super::coalition::{Agv, Coalition, Uav, uav_center};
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
    probes: Res<ContactProbes>,
    agv: Query<&Transform, With<Agv>>,
    uav: Query<&Uav>,
    obstacles: Query<(), With<Obstacle>>,
    mut contacts: ResMut<Contacts>,
) {
    let (Ok(context), Ok(agv), Ok(uav)) = (
        rapier.single(),
        agv.get(coalition.agv),
        uav.get(coalition.uav),
    ) else {
        return;
    };
    let bodies = [
        (coalition.agv, agv.translation, &probes.agv),
        (
            coalition.uav,
            uav_center(&scene, agv.translation, uav),
            &probes.uav,
        ),
    ];
    let mut touching = Vec::new();
    for (body, position, probe) in bodies {
        let filter = QueryFilter::only_fixed().exclude_sensors();
        context.intersect_shape(position, Quat::IDENTITY, &*probe.raw, filter, |hit| {
            if obstacles.contains(hit) {
                touching.push((body, hit));
            }
            true
        });
    }
    touching.sort();
    contacts.new = match *command {
        SimCommand::Step => touching
            .iter()
            .filter(|p| !contacts.touching.contains(p))
            .count() as u32,
        SimCommand::Reset { .. } => 0,
    };
    contacts.touching = touching;
}
