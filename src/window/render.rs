//! Meshes, colours and light (after the paper's Fig. 4): a grey floor and racks, a
//! cyan-blue AGV, a yellow UAV, target spheres in their scene colours. Collected targets
//! are hidden.

use crate::sim::SimScene;
use crate::sim::arena::{RayTag, Solid};
use crate::sim::coalition::{Agv, CoalitionId, Uav};
use crate::sim::targets::Cargo;
use bevy::light::GlobalAmbientLight;
use bevy::prelude::*;

/// The AGV's colour (cyan-blue, sRGB).
pub const AGV_RGB: [f32; 3] = [0.0, 0.65, 0.95];
/// The UAV's colour (yellow, sRGB).
pub const UAV_RGB: [f32; 3] = [1.0, 0.85, 0.0];
const AGV_COLOR: Color = Color::srgb(AGV_RGB[0], AGV_RGB[1], AGV_RGB[2]);
const UAV_COLOR: Color = Color::srgb(UAV_RGB[0], UAV_RGB[1], UAV_RGB[2]);
const RACK_COLOR: Color = Color::srgb(0.55, 0.55, 0.6);
const WALL_COLOR: Color = Color::srgb(0.8, 0.8, 0.83);
const FLOOR_COLOR: Color = Color::srgb(0.42, 0.42, 0.4);

pub(super) fn plugin(app: &mut App) {
    app.insert_resource(GlobalAmbientLight {
        brightness: 400.0,
        ..default()
    });
    app.add_systems(Startup, spawn_light);
    app.add_systems(Update, (dress_solids, dress_targets, hide_collected));
}

fn spawn_light(mut commands: Commands, scene: Res<SimScene>) {
    let size = scene.room.size_x_m.max(scene.room.size_z_m);
    commands.spawn((
        Name::new("sun"),
        DirectionalLight {
            illuminance: 9_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        // High and a little to the side: short shadows that still show the shapes.
        Transform::from_xyz(0.08 * size, 4.0 * scene.room.height_m, 0.12 * size)
            .looking_at(Vec3::ZERO, Vec3::Y),
    ));
}

fn dress_solids(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    solids: Query<
        (
            Entity,
            &Solid,
            &Name,
            Has<Agv>,
            Has<Uav>,
            Option<&RayTag>,
            Option<&CoalitionId>,
        ),
        Added<Solid>,
    >,
) {
    for (entity, solid, name, is_agv, is_uav, tag, coalition) in &solids {
        // Every coalition after the first in its own hue.
        let hue = 67.0 * coalition.map_or(0, |c| c.0) as f32;
        let color = match (is_agv, is_uav, tag) {
            (true, _, _) => AGV_COLOR.rotate_hue(hue),
            (_, true, _) => UAV_COLOR.rotate_hue(hue),
            (_, _, Some(RayTag::Rack)) => RACK_COLOR,
            (_, _, Some(RayTag::Wall)) => WALL_COLOR,
            _ if name.as_str() == "floor" => FLOOR_COLOR,
            // The ceiling stays invisible so the cameras can look in from above.
            _ => continue,
        };
        let h = solid.half_extents * 2.0;
        commands.entity(entity).insert((
            Mesh3d(meshes.add(Cuboid::new(h.x, h.y, h.z))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: color,
                perceptual_roughness: 0.8,
                ..default()
            })),
        ));
    }
}

fn dress_targets(
    mut commands: Commands,
    scene: Res<SimScene>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    targets: Query<(Entity, &Cargo), Added<Cargo>>,
) {
    for (entity, cargo) in &targets {
        let spec = &scene.targets[cargo.index];
        let [r, g, b] = spec.color_rgb;
        let color = Color::srgb(r, g, b);
        commands.entity(entity).insert((
            Mesh3d(meshes.add(Sphere::new(spec.radius_m).mesh().uv(32, 18))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: color,
                emissive: LinearRgba::from(color) * 0.6,
                ..default()
            })),
        ));
    }
}

fn hide_collected(mut targets: Query<(&Cargo, &mut Visibility), Changed<Cargo>>) {
    for (cargo, mut visibility) in &mut targets {
        *visibility = if cargo.collected {
            Visibility::Hidden
        } else {
            Visibility::Inherited
        };
    }
}
