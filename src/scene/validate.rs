//! Consistency checks on a parsed scene: sizes, reachability, placements. Each problem is
//! reported with the line of the offending field, found by walking the source text.

use super::geometry::{footprint_hits_rack, sphere_hits_rack};
use super::spawn::sample_layout;
use super::{Area, Placement, Scene, Target, TargetPlacement};

/// The most coalitions a scene may hold.
pub const MAX_COALITIONS: u32 = 16;

/// Checks `scene` (parsed from `source`); on failure returns the 1-based line and a reason.
/// One flat list of checks in the file's order, each a condition and its sentence: kept in
/// one piece so a reader sees every rule a scene must meet in one place.
pub fn validate(scene: &Scene, source: &str) -> Result<(), (usize, String)> {
    let at = |path: &[&str]| locate(source, path);
    let fail = |path: &[&str], msg: String| Err((at(path), msg));

    if scene.format_version != super::SCENE_FORMAT_VERSION {
        return fail(
            &["format_version"],
            format!(
                "format_version is {}, this build reads version {}",
                scene.format_version,
                super::SCENE_FORMAT_VERSION
            ),
        );
    }

    let positive = [
        (&["room", "size_x_m"][..], scene.room.size_x_m),
        (&["room", "size_z_m"], scene.room.size_z_m),
        (&["room", "height_m"], scene.room.height_m),
        (&["room", "wall_thickness_m"], scene.room.wall_thickness_m),
        (&["physics", "step_hz"], scene.physics.step_hz),
        (
            &["physics", "contact_tolerance_m"],
            scene.physics.contact_tolerance_m,
        ),
        (&["agv", "half_extents_m"], scene.agv.half_extents_m[0]),
        (&["agv", "half_extents_m"], scene.agv.half_extents_m[1]),
        (&["agv", "half_extents_m"], scene.agv.half_extents_m[2]),
        (&["agv", "max_accel_mps2"], scene.agv.max_accel_mps2),
        (&["agv", "max_speed_mps"], scene.agv.max_speed_mps),
        (&["uav", "half_extents_m"], scene.uav.half_extents_m[0]),
        (&["uav", "half_extents_m"], scene.uav.half_extents_m[1]),
        (&["uav", "half_extents_m"], scene.uav.half_extents_m[2]),
        (&["uav", "max_accel_mps2"], scene.uav.max_accel_mps2),
        (&["uav", "max_speed_mps"], scene.uav.max_speed_mps),
        (&["uav", "max_lift_m"], scene.uav.max_lift_m),
        (
            &["uav", "airborne_threshold_m"],
            scene.uav.airborne_threshold_m,
        ),
        (&["sensors", "ray_length_m"], scene.sensors.ray_length_m),
    ];
    for (path, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            let field = path[path.len() - 1];
            return fail(
                path,
                format!("{field} must be a positive number, got {value}"),
            );
        }
    }
    let non_negative = [
        (&["agv", "drag_per_s"][..], scene.agv.drag_per_s),
        (&["spawn", "clearance_m"], scene.spawn.clearance_m),
        (
            &["spawn", "min_target_distance_m"],
            scene.spawn.min_target_distance_m,
        ),
    ];
    for (path, value) in non_negative {
        if !(value.is_finite() && value >= 0.0) {
            let field = path[path.len() - 1];
            return fail(
                path,
                format!("{field} must be zero or positive, got {value}"),
            );
        }
    }
    let finite_rewards = [
        ("agv_step", scene.rewards.agv_step),
        ("uav_airborne_step", scene.rewards.uav_airborne_step),
        ("collision", scene.rewards.collision),
        ("target", scene.rewards.target),
        ("all_targets", scene.rewards.all_targets),
    ];
    for (field, value) in finite_rewards {
        if !value.is_finite() {
            return fail(&["rewards", field], format!("reward {field} is not finite"));
        }
    }
    if scene.physics.substeps == 0 {
        return fail(
            &["physics", "substeps"],
            "substeps must be at least 1".into(),
        );
    }
    if scene.episode.max_steps == 0 {
        return fail(
            &["episode", "max_steps"],
            "max_steps must be at least 1".into(),
        );
    }
    if !(1..=MAX_COALITIONS).contains(&scene.coalitions) {
        return fail(
            &["coalitions"],
            format!(
                "coalitions must be between 1 and {MAX_COALITIONS}, got {}",
                scene.coalitions
            ),
        );
    }
    if scene.spawn.max_tries == 0 {
        return fail(
            &["spawn", "max_tries"],
            "max_tries must be at least 1".into(),
        );
    }
    if scene.sensors.agv_rays == 0 || scene.sensors.uav_azimuths == 0 {
        return fail(
            &["sensors"],
            "agv_rays and uav_azimuths must be at least 1".into(),
        );
    }
    if scene.sensors.uav_elevations_deg.is_empty() {
        return fail(
            &["sensors", "uav_elevations_deg"],
            "uav_elevations_deg needs at least one elevation".into(),
        );
    }
    if let Some(e) = scene
        .sensors
        .uav_elevations_deg
        .iter()
        .find(|e| !(e.is_finite() && e.abs() <= 90.0))
    {
        return fail(
            &["sensors", "uav_elevations_deg"],
            format!("elevation {e}° is outside [-90°, 90°]"),
        );
    }

    let (agv, uav) = (&scene.agv.half_extents_m, &scene.uav.half_extents_m);
    if 2.0 * agv[0] >= scene.room.size_x_m || 2.0 * agv[2] >= scene.room.size_z_m {
        return fail(
            &["agv", "half_extents_m"],
            "the AGV is larger than the floor".into(),
        );
    }
    if uav[0] > agv[0] || uav[2] > agv[2] {
        return fail(
            &["uav", "half_extents_m"],
            "the UAV's footprint must lie within the AGV's (it rides on top of it)".into(),
        );
    }
    if scene.reach_top_m() > scene.room.height_m {
        return fail(
            &["uav", "max_lift_m"],
            format!(
                "at full lift the UAV's top is at {:.2} m, above the {:.2} m ceiling",
                scene.reach_top_m(),
                scene.room.height_m
            ),
        );
    }
    if scene.uav.airborne_threshold_m >= scene.uav.max_lift_m {
        return fail(
            &["uav", "airborne_threshold_m"],
            "airborne_threshold_m must be below max_lift_m".into(),
        );
    }

    if let Some(range) = scene.uav.mode.range_m()
        && !(range.is_finite() && range > 0.0)
    {
        return fail(
            &["uav", "mode"],
            format!("the Free flight range_m must be a positive number, got {range}"),
        );
    }

    let (half_x, half_z) = (scene.room.size_x_m / 2.0, scene.room.size_z_m / 2.0);
    for (i, rack) in scene.racks.iter().enumerate() {
        let here = ["racks", &format!("\"{}\"", rack.name), "size_m"];
        if scene.racks[..i].iter().any(|r| r.name == rack.name) {
            return fail(&here[..2], format!("two racks are named {:?}", rack.name));
        }
        if !rack.size_m.iter().all(|s| s.is_finite() && *s > 0.0) {
            return fail(&here, format!("rack {:?} needs a positive size", rack.name));
        }
        let (x, z) = rack.center_m;
        let inside = x - rack.size_m[0] / 2.0 >= -half_x
            && x + rack.size_m[0] / 2.0 <= half_x
            && z - rack.size_m[2] / 2.0 >= -half_z
            && z + rack.size_m[2] / 2.0 <= half_z;
        if !inside {
            return fail(
                &here[..2],
                format!("rack {:?} is not inside the walls", rack.name),
            );
        }
        if rack.size_m[1] > scene.room.height_m {
            return fail(
                &here,
                format!("rack {:?} is taller than the room", rack.name),
            );
        }
    }

    if scene.targets.is_empty() {
        return fail(
            &["targets"],
            "the scene has no targets: add at least one".into(),
        );
    }
    for (i, target) in scene.targets.iter().enumerate() {
        let here = |field: &'static str| {
            locate(source, &["targets", &format!("\"{}\"", target.name), field])
        };
        if scene.targets[..i].iter().any(|t| t.name == target.name) {
            return Err((
                here("name"),
                format!("two targets are named {:?}", target.name),
            ));
        }
        if !(target.radius_m.is_finite() && target.radius_m > 0.0) {
            return Err((
                here("radius_m"),
                format!("target {:?} needs a positive radius", target.name),
            ));
        }
        if !(target.height_m.is_finite() && target.height_m >= target.radius_m) {
            return Err((
                here("height_m"),
                format!(
                    "target {:?} is sunk into the floor (height below its radius)",
                    target.name
                ),
            ));
        }
        if target.height_m + target.radius_m > scene.room.height_m {
            return Err((
                here("height_m"),
                format!("target {:?} pokes through the ceiling", target.name),
            ));
        }
        if target.height_m - target.radius_m > scene.reach_top_m() {
            return Err((
                here("height_m"),
                format!(
                    "target {:?} is out of reach: its lowest point is {:.2} m, the UAV reaches {:.2} m",
                    target.name,
                    target.height_m - target.radius_m,
                    scene.reach_top_m()
                ),
            ));
        }
        if let TargetPlacement::OnRack(name) = &target.placement {
            check_on_rack(scene, target, name).map_err(|m| (here("placement"), m))?;
        }
        if let Some(area) = target.placement.area() {
            let what = format!("target {:?}", target.name);
            check_area(&area, half_x, half_z, &what).map_err(|m| (here("placement"), m))?;
        }
        if let TargetPlacement::Fixed(x, z) = target.placement {
            let centre = [x, target.height_m, z];
            if let Some(rack) = scene
                .racks
                .iter()
                .find(|r| sphere_hits_rack(centre, target.radius_m, r))
            {
                return Err((
                    here("placement"),
                    format!("target {:?} is inside rack {:?}", target.name, rack.name),
                ));
            }
            let margin = agv[0].max(agv[2]);
            if x.abs() > half_x - margin || z.abs() > half_z - margin {
                return Err((
                    here("placement"),
                    format!(
                        "target {:?} is too close to the walls for the AGV to get below it",
                        target.name
                    ),
                ));
            }
            if let Some(rack) = scene
                .racks
                .iter()
                .find(|r| footprint_hits_rack([x, z], [agv[0], agv[2]], 0.0, r))
            {
                return Err((
                    here("placement"),
                    format!(
                        "target {:?} is out of reach: the AGV cannot stand below it (rack {:?} is there)",
                        target.name, rack.name
                    ),
                ));
            }
        }
    }
    if let Placement::Fixed(x, z) = scene.spawn.agv {
        if let Some(rack) = scene
            .racks
            .iter()
            .find(|r| footprint_hits_rack([x, z], [agv[0], agv[2]], 0.0, r))
        {
            return fail(
                &["spawn", "agv"],
                format!("the AGV starts inside rack {:?}", rack.name),
            );
        }
        if x.abs() > half_x - agv[0] || z.abs() > half_z - agv[2] {
            return fail(&["spawn", "agv"], "the AGV starts outside the walls".into());
        }
    }
    if let Some(area) = scene.spawn.agv.area() {
        check_area(&area, half_x, half_z, "the AGV").map_err(|m| (at(&["spawn", "agv"]), m))?;
    }
    // Random placements must be drawable: try a few seeds.
    for seed in 0..8 {
        if let Err(e) = sample_layout(scene, &mut crate::rng::Rng::new(seed)) {
            return fail(&["spawn"], e.to_string());
        }
    }
    Ok(())
}

/// An `InArea` placement: finite bounds, each low below its high, and some of it on the
/// room's floor (`±half_x`, `±half_z`). Whether a body fits there is the spawn check's.
fn check_area(area: &Area, half_x: f32, half_z: f32, what: &str) -> Result<(), String> {
    for (axis, (lo, hi)) in [("x_m", area.x_m), ("z_m", area.z_m)] {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!(
                "{what}'s area {axis} is ({lo}, {hi}): give (low, high) with low < high"
            ));
        }
    }
    if area.within(half_x, half_z).is_none() {
        return Err(format!(
            "{what}'s area x_m {:?}, z_m {:?} lies outside the room (±{half_x} m, ±{half_z} m)",
            area.x_m, area.z_m
        ));
    }
    Ok(())
}

/// A target on a rack's top (`OnRack(name)`): the rack exists, its top holds the sphere,
/// the sphere clears it, and a free UAV's range reaches the middle of the top from the
/// nearest floor an AGV can stand on. A tethered scene may hold one (its planner says it
/// cannot finish, with the reason), since the scene is the same with either rule.
fn check_on_rack(scene: &Scene, target: &Target, name: &str) -> Result<(), String> {
    let who = &target.name;
    let rack = scene.rack_below(target).ok_or_else(|| {
        format!("target {who:?} stands on rack {name:?}, which the scene does not have")
    })?;
    let diameter = 2.0 * target.radius_m;
    if rack.size_m[0] < diameter || rack.size_m[2] < diameter {
        return Err(format!(
            "target {who:?} is wider than the top of rack {name:?}"
        ));
    }
    if target.height_m - target.radius_m < rack.size_m[1] {
        return Err(format!(
            "target {who:?} is sunk into rack {name:?}: its lowest point is {:.2} m, the rack's top {:.2} m (height_m ≥ {:.2})",
            target.height_m - target.radius_m,
            rack.size_m[1],
            rack.size_m[1] + target.radius_m
        ));
    }
    if let Some(range) = scene.uav.mode.range_m() {
        let agv = scene.agv.half_extents_m;
        let reach = rack.size_m[0].min(rack.size_m[2]) / 2.0 + agv[0].max(agv[2]);
        if reach > range {
            return Err(format!(
                "target {who:?} is beyond the UAV's range on rack {name:?}: the middle of its top is {reach:.2} m from where an AGV can stand, the range is {range:.2} m"
            ));
        }
    }
    Ok(())
}

/// The 1-based line of the last of `path` found in order in `source` (each needle searched
/// after the previous one), or 0 when not even the first is found. Comments are skipped.
fn locate(source: &str, path: &[&str]) -> usize {
    let mut line = 0;
    let mut from = 0;
    for needle in path {
        let found = source[from..]
            .match_indices(needle)
            .map(|(i, _)| from + i)
            .find(|&i| !in_comment(source, i));
        match found {
            Some(i) => {
                line = source[..i].matches('\n').count() + 1;
                from = i + needle.len();
            }
            None => break,
        }
    }
    line
}

fn in_comment(source: &str, at: usize) -> bool {
    let line_start = source[..at].rfind('\n').map_or(0, |i| i + 1);
    source[line_start..at].contains("//")
}

#[cfg(test)]
mod tests {
    use super::locate;

    #[test]
    fn locate_walks_the_path_in_order() {
        let src = "A(\n  // size_x_m here is a comment\n  b: (\n    size_x_m: 1,\n  ),\n)";
        assert_eq!(locate(src, &["b", "size_x_m"]), 4);
        assert_eq!(locate(src, &["missing"]), 0);
    }
}
