//! The fixed world: floor, ceiling, four walls and the racks, as rapier colliders. Walls
//! and racks are obstacles (a contact costs a collision); floor and ceiling are only seen
//! by the rays and never touch the coalition.

use super::SimScene;
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Startup, spawn_arena);
}

/// What a ray reports it hit (ML-Agents' detectable tags, in one-hot order).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayTag {
    Rack,
    Wall,
    Target,
    /// Another coalition's AGV or UAV (seen only in scenes with several coalitions).
    Coalition,
}

impl RayTag {
    /// The tags of a one-coalition scene, the paper's.
    pub const ALL: [RayTag; 3] = [RayTag::Rack, RayTag::Wall, RayTag::Target];
    /// The tags of a scene with several coalitions: the paper's, then the other coalitions.
    pub const WITH_COALITIONS: [RayTag; 4] = [
        RayTag::Rack,
        RayTag::Wall,
        RayTag::Target,
        RayTag::Coalition,
    ];

    /// The tags a ray of `scene` reports, in one-hot order.
    pub fn for_scene(scene: &crate::scene::Scene) -> &'static [RayTag] {
        if scene.coalitions > 1 {
            &Self::WITH_COALITIONS
        } else {
            &Self::ALL
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            RayTag::Rack => "rack",
            RayTag::Wall => "wall",
            RayTag::Target => "target",
            RayTag::Coalition => "coalition",
        }
    }
}

/// A rack or wall: touching it is a collision.
#[derive(Component, Clone, Copy, Debug)]
pub struct Obstacle;

/// An axis-aligned box body (for whoever draws it): half sizes in metres.
#[derive(Component, Clone, Copy, Debug)]
pub struct Solid {
    pub half_extents: Vec3,
}

/// Floor and ceiling: seen by rays, outside every contact.
fn ray_only() -> CollisionGroups {
    CollisionGroups::new(Group::GROUP_2, Group::NONE)
}

fn spawn_arena(mut commands: Commands, scene: Res<SimScene>) {
    let room = &scene.room;
    let (hx, hz, h, t) = (
        room.size_x_m / 2.0,
        room.size_z_m / 2.0,
        room.height_m,
        room.wall_thickness_m,
    );
    let slab = |name: &str, center: Vec3, half: Vec3| {
        (
            Name::new(name.to_string()),
            Transform::from_translation(center),
            Collider::cuboid(half.x, half.y, half.z),
            Solid { half_extents: half },
        )
    };
    commands.spawn((
        slab(
            "floor",
            Vec3::new(0.0, -t / 2.0, 0.0),
            Vec3::new(hx + t, t / 2.0, hz + t),
        ),
        ray_only(),
    ));
    commands.spawn((
        slab(
            "ceiling",
            Vec3::new(0.0, h + t / 2.0, 0.0),
            Vec3::new(hx + t, t / 2.0, hz + t),
        ),
        ray_only(),
    ));
    let walls = [
        (
            "wall +x",
            Vec3::new(hx + t / 2.0, h / 2.0, 0.0),
            Vec3::new(t / 2.0, h / 2.0, hz + t),
        ),
        (
            "wall -x",
            Vec3::new(-hx - t / 2.0, h / 2.0, 0.0),
            Vec3::new(t / 2.0, h / 2.0, hz + t),
        ),
        (
            "wall +z",
            Vec3::new(0.0, h / 2.0, hz + t / 2.0),
            Vec3::new(hx, h / 2.0, t / 2.0),
        ),
        (
            "wall -z",
            Vec3::new(0.0, h / 2.0, -hz - t / 2.0),
            Vec3::new(hx, h / 2.0, t / 2.0),
        ),
    ];
    for (name, center, half) in walls {
        commands.spawn((slab(name, center, half), Obstacle, RayTag::Wall));
    }
    for rack in &scene.racks {
        let half = Vec3::from_array(rack.size_m) / 2.0;
        let center = Vec3::new(rack.center_m.0, half.y, rack.center_m.1);
        commands.spawn((
            slab(&format!("rack {}", rack.name), center, half),
            Obstacle,
            RayTag::Rack,
        ));
    }
}
