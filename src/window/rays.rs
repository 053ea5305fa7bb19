//! Ray-cast gizmos, toggled with `G`: each ray drawn to its hit, coloured by what it hit
//! (rack orange, wall white, target magenta, floor or ceiling grey), misses faint.

use crate::sim::arena::RayTag;
use crate::sim::sensors::RayReadings;
use bevy::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<RayReadings>()
        .init_resource::<ShowRays>();
    app.add_systems(Update, (toggle_rays, draw_rays).chain());
}

/// Whether the rays are drawn.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct ShowRays(pub bool);

fn toggle_rays(keys: Res<ButtonInput<KeyCode>>, mut show: ResMut<ShowRays>) {
    if keys.just_pressed(KeyCode::KeyG) {
        show.0 = !show.0;
    }
}

fn draw_rays(
    show: Res<ShowRays>,
    readings: Res<RayReadings>,
    scene: Res<crate::sim::SimScene>,
    mut gizmos: Gizmos,
) {
    if !show.0 {
        return;
    }
    for ray in &readings.0 {
        let (length, color) = match (ray.hit_m, ray.tag) {
            (None, _) => (
                scene.sensors.ray_length_m,
                Color::srgba(0.7, 0.9, 1.0, 0.15),
            ),
            (Some(d), Some(RayTag::Rack)) => (d, Color::srgb(1.0, 0.55, 0.1)),
            (Some(d), Some(RayTag::Wall)) => (d, Color::WHITE),
            (Some(d), Some(RayTag::Target)) => (d, Color::srgb(1.0, 0.1, 0.9)),
            (Some(d), Some(RayTag::Coalition)) => (d, Color::srgb(0.2, 0.9, 1.0)),
            (Some(d), None) => (d, Color::srgb(0.5, 0.5, 0.5)),
        };
        gizmos.line(ray.origin, ray.origin + ray.direction * length, color);
    }
}
