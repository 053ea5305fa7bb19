//! Sensors: the AGV's horizontal ray fan, the UAV's fan sweeping ±45° (paper §4.2.1), and
//! the coalition's own state, written into [`Observation`] in the order of [`ObsLayout`],
//! one row per coalition, each seen from that coalition (its rays see the others).

use super::arena::RayTag;
use super::coalition::{Agv, Coalition, Coalitions, Uav, uav_center};
use super::episode::Episodes;
use super::obs::{ObsLayout, ray_fields};
use super::targets::Cargo;
use super::{SenseNow, SimScene, SimSet, SimStep};
use crate::scene::Scene;
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    let scene = app.world().resource::<SimScene>().0.clone();
    let layout = ObsLayout::for_scene(&scene);
    let rows = scene.coalition_count() * layout.len();
    app.insert_resource(Observation(vec![0.0; rows]))
        .insert_resource(RayFans::for_scene(&scene))
        .insert_resource(ObservationLayout(layout));
    app.add_systems(SimStep, sense.in_set(SimSet::Sense))
        .add_systems(SenseNow, sense);
}

/// The latest observation of every coalition, each row laid out as [`ObservationLayout`]
/// says, coalition 0 first.
#[derive(Resource, Clone, Debug, Deref)]
pub struct Observation(pub Vec<f32>);

/// The layout of [`Observation`] for this scene.
#[derive(Resource, Clone, Debug, Deref)]
pub struct ObservationLayout(pub ObsLayout);

/// Every ray of the last step, coalition by coalition, for whoever draws them; filled only when this resource
/// exists (the window inserts it, the trainer does not).
#[derive(Resource, Clone, Debug, Default)]
pub struct RayReadings(pub Vec<RayReading>);

/// One ray: where it starts, where it points, how far it went and what it hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayReading {
    pub origin: Vec3,
    pub direction: Vec3,
    /// Distance to the hit, metres; `None` on a miss.
    pub hit_m: Option<f32>,
    pub tag: Option<RayTag>,
}

/// Unit directions of every ray, in layout order.
#[derive(Resource, Clone, Debug)]
pub struct RayFans {
    pub agv: Vec<Vec3>,
    pub uav: Vec<Vec3>,
}

impl RayFans {
    pub fn for_scene(scene: &Scene) -> Self {
        let fan = |count: u32, elevation_deg: f32| {
            let e = elevation_deg.to_radians();
            (0..count).map(move |i| {
                let a = std::f32::consts::TAU * i as f32 / count as f32;
                Vec3::new(e.cos() * a.cos(), e.sin(), e.cos() * a.sin())
            })
        };
        let s = &scene.sensors;
        RayFans {
            agv: fan(s.agv_rays, 0.0).collect(),
            uav: s
                .uav_elevations_deg
                .iter()
                .flat_map(|&e| fan(s.uav_azimuths, e))
                .collect(),
        }
    }
}

fn sense(
    rapier: ReadRapierContext,
    scene: Res<SimScene>,
    fans: Res<RayFans>,
    coalitions: Res<Coalitions>,
    episodes: Res<Episodes>,
    agv: Query<(&Transform, &Velocity), With<Agv>>,
    uav: Query<&Uav>,
    targets: Query<(Entity, &Cargo, &Transform), Without<Agv>>,
    tags: Query<&'static RayTag>,
    mut observation: ResMut<Observation>,
    mut readings: Option<ResMut<RayReadings>>,
) {
    let Ok(context) = rapier.single() else {
        return;
    };
    let collected: Vec<Entity> = targets
        .iter()
        .filter(|t| t.1.collected)
        .map(|t| t.0)
        .collect();
    let obs = &mut observation.0;
    obs.clear();
    if let Some(readings) = readings.as_mut() {
        readings.0.clear();
    }
    let agvs: Vec<Vec3> = coalitions
        .iter()
        .map(|c| agv.get(c.agv).map_or(Vec3::ZERO, |(t, _)| t.translation))
        .collect();
    for (i, coalition) in coalitions.iter().enumerate() {
        let (Ok((agv_transform, velocity)), Ok(uav)) =
            (agv.get(coalition.agv), uav.get(coalition.uav))
        else {
            return;
        };
        let at = Place {
            agv: agv_transform.translation,
            velocity: velocity.linear,
            uav,
        };
        let sight = Sight {
            context: &context,
            scene: &scene,
            tags: &tags,
            collected: &collected,
        };
        sight.cast_rays(&fans, coalition, &at, obs, readings.as_deref_mut());
        write_state(&scene, &at, &targets, obs);
        write_others(&scene, i, &agvs, obs);
        let step = episodes[i].step;
        obs.push((step as f32 / scene.episode.max_steps as f32).clamp(0.0, 1.0));
    }
}

/// Where one coalition is, for its sensors.
struct Place<'a> {
    agv: Vec3,
    velocity: Vec3,
    uav: &'a Uav,
}

/// What the rays need to look at the world.
struct Sight<'a, 'c, 'w, 's> {
    context: &'a RapierContext<'c>,
    scene: &'a Scene,
    tags: &'a Query<'w, 's, &'static RayTag>,
    collected: &'a [Entity],
}

impl Sight<'_, '_, '_, '_> {
    /// Both fans of `coalition`, as ray fields into `obs` (and `readings`, when drawn).
    fn cast_rays(
        &self,
        fans: &RayFans,
        coalition: &Coalition,
        at: &Place,
        obs: &mut Vec<f32>,
        mut readings: Option<&mut RayReadings>,
    ) {
        let uav_pos = uav_center(self.scene, at.agv, at.uav);
        let visible = |e: Entity| !self.collected.contains(&e);
        let length = self.scene.sensors.ray_length_m;
        let tag_order = RayTag::for_scene(self.scene);
        let fields_len = ray_fields(self.scene);
        // Rays see the fixed world, uncollected targets and the other coalitions, never
        // their own coalition (its AGV and the UAV on it are one rigid body).
        let filter = QueryFilter::new()
            .exclude_rigid_body(coalition.agv)
            .predicate(&visible);
        self.context.with_query_pipeline(filter, |pipeline| {
            let rays = fans
                .agv
                .iter()
                .map(|d| (at.agv, *d))
                .chain(fans.uav.iter().map(|d| (uav_pos, *d)));
            for (origin, dir) in rays {
                let mut fields = [0.0; 6];
                let fields = &mut fields[..fields_len];
                let hit = pipeline.cast_ray(origin, dir, length, true);
                let tag = hit.and_then(|(entity, _)| self.tags.get(entity).ok().copied());
                if let Some(readings) = readings.as_mut() {
                    readings.0.push(RayReading {
                        origin,
                        direction: dir,
                        hit_m: hit.map(|h| h.1),
                        tag,
                    });
                }
                match hit {
                    Some((_, toi)) => {
                        if let Some(tag) = tag {
                            fields[tag_order.iter().position(|t| *t == tag).unwrap_or(0)] = 1.0;
                        }
                        fields[fields_len - 1] = (toi / length).clamp(0.0, 1.0);
                    }
                    None => {
                        fields[fields_len - 2] = 1.0;
                        fields[fields_len - 1] = 1.0;
                    }
                }
                obs.extend_from_slice(fields);
            }
        });
    }
}

/// The coalition's own state and its offsets to every target, into `obs`.
fn write_state(
    scene: &Scene,
    at: &Place,
    targets: &Query<(Entity, &Cargo, &Transform), Without<Agv>>,
    obs: &mut Vec<f32>,
) {
    let agv_pos = at.agv;
    let uav = at.uav;
    let uav_pos = uav_center(scene, agv_pos, uav);
    let (half_x, half_z) = (scene.room.size_x_m / 2.0, scene.room.size_z_m / 2.0);
    let unit = |v: f32| v.clamp(-1.0, 1.0);
    let max_speed = scene.agv.max_speed_mps;
    obs.extend([
        unit(agv_pos.x / half_x),
        unit(agv_pos.z / half_z),
        unit(at.velocity.x / max_speed),
        unit(at.velocity.z / max_speed),
        (uav.lift_m / scene.uav.max_lift_m).clamp(0.0, 1.0),
        unit(uav.vertical_speed_mps / scene.uav.max_speed_mps),
        f32::from(uav.is_airborne(scene)),
    ]);
    if let Some(range) = scene.uav.mode.range_m() {
        let uav_speed = scene.uav.max_speed_mps;
        obs.extend([
            unit(uav.offset_m.x / range),
            unit(uav.offset_m.y / range),
            unit(uav.horizontal_velocity_mps.x / uav_speed),
            unit(uav.horizontal_velocity_mps.y / uav_speed),
            f32::from(uav.carried),
        ]);
    }
    let mut per_target = vec![[0.0f32; 4]; scene.targets.len()];
    for (_, cargo, transform) in targets {
        per_target[cargo.index] = if cargo.collected {
            [0.0, 0.0, 0.0, 1.0]
        } else {
            let d = transform.translation - agv_pos;
            let dy = transform.translation.y - uav_pos.y;
            [
                unit(d.x / scene.room.size_x_m),
                unit(d.z / scene.room.size_z_m),
                unit(dy / scene.room.height_m),
                0.0,
            ]
        };
    }
    obs.extend(per_target.into_iter().flatten());
}

/// The other coalitions' AGVs relative to coalition `i`'s, `(i + k) mod N` for k = 1…N−1.
fn write_others(scene: &Scene, i: usize, agvs: &[Vec3], obs: &mut Vec<f32>) {
    let n = agvs.len();
    for k in 1..n {
        let d = agvs[(i + k) % n] - agvs[i];
        obs.push((d.x / scene.room.size_x_m).clamp(-1.0, 1.0));
        obs.push((d.z / scene.room.size_z_m).clamp(-1.0, 1.0));
    }
}
