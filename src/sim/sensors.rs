//! Sensors: the AGV's horizontal ray fan, the UAV's fan sweeping ±45° (paper §4.2.1), and
//! the coalition's own state, written into [`Observation`] in the order of [`ObsLayout`].

use super::arena::RayTag;
use super::coalition::{Agv, Coalition, Uav, uav_center};
use super::episode::EpisodeState;
use super::obs::{ObsLayout, RAY_FIELDS};
use super::targets::Cargo;
use super::{SenseNow, SimScene, SimSet, SimStep};
use crate::scene::Scene;
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;

pub(super) fn plugin(app: &mut App) {
    let scene = app.world().resource::<SimScene>().0.clone();
    let layout = ObsLayout::for_scene(&scene);
    app.insert_resource(Observation(vec![0.0; layout.len()]))
        .insert_resource(RayFans::for_scene(&scene))
        .insert_resource(ObservationLayout(layout));
    app.add_systems(SimStep, sense.in_set(SimSet::Sense))
        .add_systems(SenseNow, sense);
}

/// The latest observation, laid out as [`ObservationLayout`] says.
#[derive(Resource, Clone, Debug, Deref)]
pub struct Observation(pub Vec<f32>);

/// The layout of [`Observation`] for this scene.
#[derive(Resource, Clone, Debug, Deref)]
pub struct ObservationLayout(pub ObsLayout);

/// Every ray of the last step, for whoever draws them; filled only when this resource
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
    coalition: Res<Coalition>,
    episode: Res<EpisodeState>,
    agv: Query<(&Transform, &Velocity), With<Agv>>,
    uav: Query<&Uav>,
    targets: Query<(Entity, &Cargo, &Transform), Without<Agv>>,
    tags: Query<&RayTag>,
    mut observation: ResMut<Observation>,
    mut readings: Option<ResMut<RayReadings>>,
) {
    let (Ok(context), Ok((agv_transform, velocity)), Ok(uav)) = (
        rapier.single(),
        agv.get(coalition.agv),
        uav.get(coalition.uav),
    ) else {
        return;
    };
    let agv_pos = agv_transform.translation;
    let uav_pos = uav_center(&scene, agv_pos, uav);
    let collected: Vec<Entity> = targets
        .iter()
        .filter(|t| t.1.collected)
        .map(|t| t.0)
        .collect();
    let visible = |e: Entity| !collected.contains(&e);
    let length = scene.sensors.ray_length_m;
    let obs = &mut observation.0;
    obs.clear();
    if let Some(readings) = readings.as_mut() {
        readings.0.clear();
    }

    // Rays see only the fixed world (never the coalition itself) and uncollected targets.
    let filter = QueryFilter::only_fixed().predicate(&visible);
    context.with_query_pipeline(filter, |pipeline| {
        let rays = fans
            .agv
            .iter()
            .map(|d| (agv_pos, *d))
            .chain(fans.uav.iter().map(|d| (uav_pos, *d)));
        for (origin, dir) in rays {
            let mut fields = [0.0; RAY_FIELDS];
            let hit = pipeline.cast_ray(origin, dir, length, true);
            let tag = hit.and_then(|(entity, _)| tags.get(entity).ok().copied());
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
                        fields[RayTag::ALL.iter().position(|t| *t == tag).unwrap_or(0)] = 1.0;
                    }
                    fields[RAY_FIELDS - 1] = (toi / length).clamp(0.0, 1.0);
                }
                None => {
                    fields[RAY_FIELDS - 2] = 1.0;
                    fields[RAY_FIELDS - 1] = 1.0;
                }
            }
            obs.extend_from_slice(&fields);
        }
    });

    let (half_x, half_z) = (scene.room.size_x_m / 2.0, scene.room.size_z_m / 2.0);
    let unit = |v: f32| v.clamp(-1.0, 1.0);
    let max_speed = scene.agv.max_speed_mps;
    obs.extend([
        unit(agv_pos.x / half_x),
        unit(agv_pos.z / half_z),
        unit(velocity.linear.x / max_speed),
        unit(velocity.linear.z / max_speed),
        (uav.lift_m / scene.uav.max_lift_m).clamp(0.0, 1.0),
        unit(uav.vertical_speed_mps / scene.uav.max_speed_mps),
        f32::from(uav.lift_m > scene.uav.airborne_threshold_m),
    ]);
    let mut per_target = vec![[0.0f32; 4]; scene.targets.len()];
    for (_, cargo, transform) in &targets {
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
    obs.push((episode.step as f32 / scene.episode.max_steps as f32).clamp(0.0, 1.0));
}
