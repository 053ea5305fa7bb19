//! The AGV–UAV coalition: the AGV is a dynamic rapier body driven by horizontal
//! accelerations; the UAV is a second collider on that body, lifted vertically by its own
//! acceleration. So the UAV rides on the AGV, takes off only vertically and its horizontal
//! position is the AGV's, exactly (paper §4.2.1), and rapier resolves both against racks.
//! A scene may hold several coalitions ([`crate::scene::Scene::coalitions`]); each pair's
//! entities carry its [`CoalitionId`] and follow its own entry of [`Control`].

use super::arena::{RayTag, Solid};
use super::{Control, EpisodeLayout, SimScene, SimSet, SimStep};
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    let scene = app.world().resource::<SimScene>().0.clone();
    let half = scene.uav.half_extents_m;
    app.insert_resource(UavShape(Collider::cuboid(half[0], half[1], half[2])));
    app.add_systems(Startup, spawn_coalitions);
    app.add_systems(
        SimStep,
        (
            place_coalition.in_set(SimSet::Place),
            apply_action.in_set(SimSet::Act),
        ),
    );
}

/// The UAV's box, swept along its motion in free flight.
#[derive(Resource)]
struct UavShape(Collider);

/// The ground vehicle's body.
#[derive(Component, Clone, Copy, Debug)]
pub struct Agv;

/// The drone: its lift above the docked position and its vertical speed; in a `Free`
/// scene also its own horizontal offset and velocity, and whether the AGV carries it.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Uav {
    pub lift_m: f32,
    pub vertical_speed_mps: f32,
    /// Horizontal offset (X, Z) of its centre from the AGV's, metres (0 while carried).
    pub offset_m: Vec2,
    /// Its own horizontal velocity (X, Z), m/s (0 while carried).
    pub horizontal_velocity_mps: Vec2,
    /// Above the AGV and carried along by it: always when tethered; in a `Free` scene
    /// until it flies off, and again once it lands back on the AGV (docks).
    pub carried: bool,
}

impl Default for Uav {
    fn default() -> Self {
        Uav {
            lift_m: 0.0,
            vertical_speed_mps: 0.0,
            offset_m: Vec2::ZERO,
            horizontal_velocity_mps: Vec2::ZERO,
            carried: true,
        }
    }
}

impl Uav {
    /// Whether it pays the airborne cost this step: lifted past the threshold, or flying
    /// free of the AGV at any height.
    pub fn is_airborne(&self, scene: &crate::scene::Scene) -> bool {
        !self.carried || self.lift_m > scene.uav.airborne_threshold_m
    }
}

/// A horizontal UAV command must reach this norm (of the action's ±1 per entry) to fly a
/// carried UAV off its AGV: a deliberate, near-full command, so that noise on those
/// entries (a policy's exploration, DART's σ = 0.2) does not fly it off and stop the AGV.
/// At 0.5, DART's noise flew it off about once in 23 lifted decisions and the planner's
/// demo episodes took 71 % longer.
pub const RELEASE_ACTION: f32 = 0.9;

/// How far (horizontally) from the AGV's centre a descending free UAV docks: its
/// footprint then lies on the AGV's top, metres.
pub fn dock_tolerance_m(scene: &crate::scene::Scene) -> f32 {
    let (agv, uav) = (scene.agv.half_extents_m, scene.uav.half_extents_m);
    (agv[0] - uav[0])
        .min(agv[2] - uav[2])
        .max(scene.physics.contact_tolerance_m)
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

/// The UAV's centre in the world, from the AGV's position and the UAV's lift and offset.
pub fn uav_center(scene: &crate::scene::Scene, agv_translation: Vec3, uav: &Uav) -> Vec3 {
    agv_translation + uav_local(scene, uav)
}

/// The UAV's centre relative to the AGV's (its transform as the AGV's child).
pub fn uav_local(scene: &crate::scene::Scene, uav: &Uav) -> Vec3 {
    Vec3::new(
        uav.offset_m.x,
        docked_offset_m(scene) + uav.lift_m,
        uav.offset_m.y,
    )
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
/// and its UAV's motion (speed-limited, between docked and `max_lift_m`; in free flight
/// also horizontally, within range, sliding along what it flies into). While its UAV flies
/// free, the AGV holds still. Non-finite actions count as 0.
fn apply_action(
    rapier: ReadRapierContext,
    scene: Res<SimScene>,
    control: Res<Control>,
    shape: Res<UavShape>,
    coalitions: Res<Coalitions>,
    mut agv: Query<(&mut Velocity, &Transform), With<Agv>>,
    mut uav: Query<(&mut Uav, &mut Transform), Without<Agv>>,
) {
    let context = rapier.single().ok();
    for (i, coalition) in coalitions.iter().enumerate() {
        let a = control.action_of(i).map(|v| {
            if v.is_finite() {
                v.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        });
        let (Ok((mut velocity, agv_transform)), Ok((mut state, mut transform))) =
            (agv.get_mut(coalition.agv), uav.get_mut(coalition.uav))
        else {
            continue;
        };
        *state = match scene.uav.mode.range_m() {
            Some(range) if !state.carried || released(&scene, &state, &a) => {
                let flight = Flight {
                    scene: &scene,
                    agv_translation: agv_transform.translation,
                    range_m: range,
                };
                match context.as_ref() {
                    Some(context) => flight.fly(&state, &a, |from, delta| {
                        sweep(context, &shape.0, coalition.agv, &scene, from, delta)
                    }),
                    None => flight.fly(&state, &a, |_, _| 1.0),
                }
            }
            _ => lift(&scene, &state, a[2]),
        };
        velocity.linear = if state.carried {
            drive(&scene, velocity.linear, [a[0], a[1]])
        } else {
            Vec3::ZERO
        };
        velocity.angular = Vec3::ZERO;
        transform.translation = uav_local(&scene, &state);
    }
}

/// The AGV's new velocity under horizontal action `a`.
fn drive(scene: &crate::scene::Scene, velocity: Vec3, a: [f32; 2]) -> Vec3 {
    let spec = &scene.agv;
    let dt = scene.dt_s();
    let mut v = Vec2::new(velocity.x, velocity.z);
    v += Vec2::new(a[0], a[1]) * spec.max_accel_mps2 * dt;
    v *= (1.0 - spec.drag_per_s * dt).max(0.0);
    v = v.clamp_length_max(spec.max_speed_mps);
    Vec3::new(v.x, 0.0, v.y)
}

/// The new vertical state under vertical action `a` (lift and speed only).
fn lift(scene: &crate::scene::Scene, state: &Uav, a: f32) -> Uav {
    let spec = &scene.uav;
    let dt = scene.dt_s();
    let mut speed = state.vertical_speed_mps + a * spec.max_accel_mps2 * dt;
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
    Uav {
        lift_m: lift,
        vertical_speed_mps: speed,
        ..*state
    }
}

/// Whether a carried UAV flies off now: airborne and commanded horizontally.
fn released(scene: &crate::scene::Scene, state: &Uav, a: &crate::sim::Action) -> bool {
    state.carried
        && state.lift_m > scene.uav.airborne_threshold_m
        && Vec2::new(a[3], a[4]).length() >= RELEASE_ACTION
}

/// One step of free flight for one UAV.
struct Flight<'a> {
    scene: &'a crate::scene::Scene,
    agv_translation: Vec3,
    range_m: f32,
}

impl Flight<'_> {
    /// The new state: accelerate, sweep the box along the motion (`sweep` answers the
    /// fraction of a move that is free), slide along what it touches, keep within range,
    /// dock when it lands on the AGV.
    fn fly(
        &self,
        state: &Uav,
        a: &crate::sim::Action,
        sweep: impl FnMut(Vec3, Vec3) -> f32,
    ) -> Uav {
        let (scene, spec) = (self.scene, &self.scene.uav);
        let dt = scene.dt_s();
        let mut next = lift(scene, state, a[2]);
        let mut horizontal = if state.carried {
            Vec2::ZERO
        } else {
            state.horizontal_velocity_mps
        };
        horizontal += Vec2::new(a[3], a[4]) * spec.max_accel_mps2 * dt;
        horizontal = horizontal.clamp_length_max(spec.max_speed_mps);
        let from = uav_center(scene, self.agv_translation, state);
        let delta = Vec3::new(
            horizontal.x * dt,
            next.lift_m - state.lift_m,
            horizontal.y * dt,
        );
        let (moved, blocked) = slide(from, delta, sweep);
        // What it flew into stops the motion along that axis (the contact is charged).
        next.lift_m = state.lift_m + moved.y;
        if blocked.y {
            next.vertical_speed_mps = 0.0;
        }
        if blocked.x {
            horizontal.x = 0.0;
        }
        if blocked.z {
            horizontal.y = 0.0;
        }
        let mut offset = state.offset_m + Vec2::new(moved.x, moved.z);
        if offset.length() > self.range_m {
            offset = offset.clamp_length_max(self.range_m);
            let outward = offset.normalize_or_zero();
            horizontal -= outward * horizontal.dot(outward).max(0.0);
        }
        next.offset_m = offset;
        next.horizontal_velocity_mps = horizontal;
        next.carried = false;
        if next.lift_m <= 0.0 && offset.length() <= dock_tolerance_m(scene) {
            // Landed on the AGV: docked, carried on from here.
            next.offset_m = Vec2::ZERO;
            next.horizontal_velocity_mps = Vec2::ZERO;
            next.vertical_speed_mps = 0.0;
            next.carried = true;
        }
        next
    }
}

/// The part of `delta` the UAV's box can move from `from`, and along which axes it was
/// stopped. The whole move where it is free; else each axis on its own, vertical first
/// and each swept from where the one before left it, so a UAV that touches a rack slides
/// along it instead of sticking (a box pressed against a face moves freely along it).
fn slide(from: Vec3, delta: Vec3, mut sweep: impl FnMut(Vec3, Vec3) -> f32) -> (Vec3, BVec3) {
    if sweep(from, delta).clamp(0.0, 1.0) >= 1.0 {
        return (delta, BVec3::FALSE);
    }
    let (mut at, mut moved, mut blocked) = (from, Vec3::ZERO, BVec3::FALSE);
    for axis in [Vec3::Y, Vec3::X, Vec3::Z] {
        let part = delta * axis;
        if part == Vec3::ZERO {
            continue;
        }
        let free = sweep(at, part).clamp(0.0, 1.0);
        at += part * free;
        moved += part * free;
        if free < 1.0 {
            blocked |= BVec3::new(axis.x > 0.0, axis.y > 0.0, axis.z > 0.0);
        }
    }
    (moved, blocked)
}

/// The fraction of `delta` the UAV's box can move from `from` before it comes within half
/// the contact tolerance of anything solid but its own coalition's body (1: all of it).
/// A box that starts that close to a face and moves along it or away (the hit's normal
/// against the motion, with room for the rounding in a face-to-face normal) is stopped
/// only by a real touch on the way, so it can slide along the face it rests against.
fn sweep(
    context: &RapierContext,
    shape: &Collider,
    own_agv: Entity,
    scene: &crate::scene::Scene,
    from: Vec3,
    delta: Vec3,
) -> f32 {
    if delta == Vec3::ZERO {
        return 1.0;
    }
    let filter = QueryFilter::new()
        .exclude_sensors()
        .exclude_rigid_body(own_agv);
    let cast = |target_distance: f32| {
        let options = ShapeCastOptions {
            max_time_of_impact: 1.0,
            target_distance,
            stop_at_penetration: false,
            compute_impact_geometry_on_penetration: true,
        };
        context
            .with_query_pipeline(filter, |pipeline| {
                pipeline.cast_shape(from, Quat::IDENTITY, delta, &*shape.raw, options)
            })
            .map(|(_, hit)| hit)
    };
    match cast(0.5 * scene.physics.contact_tolerance_m) {
        None => 1.0,
        Some(hit)
            if hit.time_of_impact < START_TOUCH_TOI
                && hit.details.is_some_and(|d| along_or_away(d.normal1, delta)) =>
        {
            cast(0.0).map_or(1.0, |hit| hit.time_of_impact)
        }
        Some(hit) => hit.time_of_impact,
    }
}

/// Whether `delta` moves along or away from a face with outward normal `normal` (racks,
/// walls and AGVs never rotate, so the obstacle's local normal is the world's).
fn along_or_away(normal: Vec3, delta: Vec3) -> bool {
    normal.dot(delta.normalize()) > -TANGENT_SLACK
}

/// A hit this early in a sweep started within the target distance (parry's own bound).
const START_TOUCH_TOI: f32 = 1.0e-4;
/// How far a face-to-face normal may lean into a motion along the face (GJK rounding).
const TANGENT_SLACK: f32 = 1.0e-3;

#[cfg(test)]
mod tests {
    use super::*;

    /// A floor at y = 0: a move that starts on it and goes down is blocked at once.
    fn floor(from: Vec3, delta: Vec3) -> f32 {
        if delta.y < 0.0 && from.y + delta.y < 0.0 {
            (from.y / -delta.y).max(0.0)
        } else {
            1.0
        }
    }

    #[test]
    fn slide_keeps_the_free_axes_of_a_blocked_move() {
        let (moved, blocked) = slide(Vec3::ZERO, Vec3::new(0.1, -0.1, 0.05), floor);
        assert_eq!(moved, Vec3::new(0.1, 0.0, 0.05));
        assert_eq!(blocked, BVec3::new(false, true, false));
        // Half a move down to the floor from 0.05 m above it: it stops on the floor.
        let (moved, blocked) = slide(Vec3::Y * 0.05, Vec3::new(0.2, -0.1, 0.0), floor);
        assert_eq!(moved, Vec3::new(0.2, -0.05, 0.0));
        assert_eq!(blocked, BVec3::new(false, true, false));
        // A free move is taken whole, blocking nothing.
        let (moved, blocked) = slide(Vec3::Y, Vec3::new(0.1, -0.1, 0.05), floor);
        assert_eq!(moved, Vec3::new(0.1, -0.1, 0.05));
        assert_eq!(blocked, BVec3::FALSE);
    }
}
