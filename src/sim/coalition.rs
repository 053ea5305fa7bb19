//! The AGV–UAV coalition: the AGV is a dynamic rapier body driven by horizontal
//! accelerations; the UAV is a second collider on that body, lifted vertically by its own
//! acceleration. So the UAV rides on the AGV, takes off only vertically and its horizontal
//! position is the AGV's, exactly (paper §4.2.1), and rapier resolves both against racks.
//! A scene may hold several coalitions ([`crate::scene::Scene::coalitions`]); each pair's
//! entities carry its [`CoalitionId`] and follow its own entry of [`Control`].

use super::arena::{RayTag, Solid};
use super::episode::EpisodeLayout;
use super::{Control, SimScene, SimSet, SimStep};
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Startup, spawn_coalitions);
    app.add_systems(
        SimStep,
        (
            place_coalition.in_set(SimSet::Place),
            apply_action.in_set(SimSet::Act),
        ),
    );
}

/// The ground vehicle's body.
#[derive(Component, Clone, Copy, Debug)]
pub struct Agv;

/// The drone: its lift above the docked position and its vertical speed.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Uav {
    pub lift_m: f32,
    pub vertical_speed_mps: f32,
}

/// Which coalition an AGV or UAV belongs to: its index in [`Coalitions`].
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct CoalitionId(pub usize);

/// One coalition's entities, for systems that need both.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coalition {
    pub agv: Entity,
    pub uav: Entity,
}

/// Every coalition's entities, in index order.
#[derive(Resource, Clone, Debug, Deref)]
pub struct Coalitions(pub Vec<Coalition>);

/// Offset of the UAV's centre above the AGV's centre when docked, metres.
pub fn docked_offset_m(scene: &crate::scene::Scene) -> f32 {
    scene.agv.half_extents_m[1] + scene.uav.half_extents_m[1]
}

/// The UAV's centre in the world, from the AGV's position and the UAV's lift.
pub fn uav_center(scene: &crate::scene::Scene, agv_translation: Vec3, uav: &Uav) -> Vec3 {
    agv_translation + Vec3::Y * (docked_offset_m(scene) + uav.lift_m)
}

/// Radius of the AGV collider's rounded edges and corners, metres.
const AGV_EDGE_RADIUS_M: f32 = 0.005;

fn spawn_coalitions(mut commands: Commands, scene: Res<SimScene>) {
    let coalitions = (0..scene.coalition_count())
        .map(|i| spawn_coalition(&mut commands, &scene, i))
        .collect();
    commands.insert_resource(Coalitions(coalitions));
}

fn spawn_coalition(commands: &mut Commands, scene: &SimScene, index: usize) -> Coalition {
    let name = |what: &str| match index {
        0 => Name::new(what.to_string()),
        i => Name::new(format!("{what} {i}")),
    };
    let agv_half = Vec3::from_array(scene.agv.half_extents_m);
    let uav_half = Vec3::from_array(scene.uav.half_extents_m);
    // Soft CCD: contacts are predicted one step of full speed ahead, so the solver stops
    // the AGV at a wall instead of letting it sink in for a step.
    let prediction = 1.5 * scene.agv.max_speed_mps * scene.dt_s();
    let agv = commands
        .spawn((
            name("AGV"),
            Agv,
            CoalitionId(index),
            // What the other coalitions' rays report (their own rays never see it).
            RayTag::Coalition,
            Transform::from_xyz(0.0, agv_half.y, 0.0),
            RigidBody::Dynamic,
            LockedAxes::TRANSLATION_LOCKED_Y | LockedAxes::ROTATION_LOCKED,
            Velocity::zero(),
            Sleeping::disabled(),
            SoftCcd { prediction },
            // Rounded vertical edges: two sharp boxes meeting corner to corner give rapier
            // no speculative contact points (the face-axis clip is empty), so the AGV sank
            // 5 cm into a rack corner for a step; a round box gets a diagonal normal.
            Collider::round_cuboid(
                agv_half.x - AGV_EDGE_RADIUS_M,
                agv_half.y - AGV_EDGE_RADIUS_M,
                agv_half.z - AGV_EDGE_RADIUS_M,
                AGV_EDGE_RADIUS_M,
            ),
            Friction::coefficient(0.0),
            Restitution::coefficient(0.0),
            Solid {
                half_extents: agv_half,
            },
        ))
        .id();
    let uav = commands
        .spawn((
            name("UAV"),
            Uav::default(),
            CoalitionId(index),
            RayTag::Coalition,
            ChildOf(agv),
            Transform::from_xyz(0.0, docked_offset_m(scene), 0.0),
            Collider::cuboid(uav_half.x, uav_half.y, uav_half.z),
            Friction::coefficient(0.0),
            Restitution::coefficient(0.0),
            Solid {
                half_extents: uav_half,
            },
        ))
        .id();
    Coalition { agv, uav }
}

fn place_coalition(
    scene: Res<SimScene>,
    layout: Res<EpisodeLayout>,
    mut agv: Query<(&mut Transform, &mut Velocity, &CoalitionId), (With<Agv>, Without<Uav>)>,
    mut uav: Query<(&mut Uav, &mut Transform), Without<Agv>>,
) {
    for (mut transform, mut velocity, id) in &mut agv {
        let [x, z] = layout.0.agvs_xz[id.0];
        *transform = Transform::from_xyz(x, scene.agv.half_extents_m[1], z);
        *velocity = Velocity::zero();
    }
    for (mut state, mut transform) in &mut uav {
        *state = Uav::default();
        transform.translation = Vec3::new(0.0, docked_offset_m(&scene), 0.0);
    }
}

/// Integrates each coalition's action into its AGV's velocity (speed-limited, with drag)
/// and its UAV's lift (speed-limited, between docked and `max_lift_m`). Non-finite actions
/// count as 0.
fn apply_action(
    scene: Res<SimScene>,
    control: Res<Control>,
    mut agv: Query<(&mut Velocity, &CoalitionId), With<Agv>>,
    mut uav: Query<(&mut Uav, &mut Transform, &CoalitionId)>,
) {
    let dt = scene.dt_s();
    let action = |id: &CoalitionId| {
        control.action_of(id.0).map(|v| {
            if v.is_finite() {
                v.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        })
    };
    for (mut velocity, id) in &mut agv {
        let a = action(id);
        let spec = &scene.agv;
        let mut v = Vec2::new(velocity.linear.x, velocity.linear.z);
        v += Vec2::new(a[0], a[1]) * spec.max_accel_mps2 * dt;
        v *= (1.0 - spec.drag_per_s * dt).max(0.0);
        v = v.clamp_length_max(spec.max_speed_mps);
        velocity.linear = Vec3::new(v.x, 0.0, v.y);
        velocity.angular = Vec3::ZERO;
    }
    for (mut state, mut transform, id) in &mut uav {
        let a = action(id);
        let spec = &scene.uav;
        let mut speed = state.vertical_speed_mps + a[2] * spec.max_accel_mps2 * dt;
        speed = speed.clamp(-spec.max_speed_mps, spec.max_speed_mps);
        let mut lift = state.lift_m + speed * dt;
        if lift <= 0.0 {
            // Docked: it sits on the AGV and cannot push through it.
            lift = 0.0;
            speed = speed.max(0.0);
        } else if lift >= spec.max_lift_m {
            lift = spec.max_lift_m;
            speed = speed.min(0.0);
        }
        *state = Uav {
            lift_m: lift,
            vertical_speed_mps: speed,
        };
        transform.translation.y = docked_offset_m(&scene) + lift;
    }
}
