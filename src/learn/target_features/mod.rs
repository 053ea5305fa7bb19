//! What the networks see beyond the observation itself, derived from it row by row
//! ([`TargetFeatures`]): each target's direction and log distance, the next target, the
//! path guide, the flight guide ([`super::flight_guide`]) and the other coalitions'
//! directions.

use super::config::TrainConfig;
use super::flight_guide::FlightEntries;
use super::path_guide::{CHAIN_RANGE_MARGIN_M, PathGuide};
use crate::floor_grid::FloorPlan;
use bevy::math::Vec2;
use serde::{Deserialize, Serialize};

/// Where one target's entries sit in the observation, for [`TargetFeatures`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetEntries {
    pub dx: usize,
    pub dz: usize,
    pub collected: usize,
    /// `target/<name>/dy`, where [`TargetFeatures::next_target`] reads it (absent in
    /// checkpoints from before it).
    #[serde(default)]
    pub dy: Option<usize>,
}

/// The `coalition/+k/dx`, `dz` entries of every other coalition among `names`.
fn other_coalitions(names: &[String]) -> Result<Vec<(usize, usize)>, String> {
    let mut others = Vec::new();
    for (dx, name) in names.iter().enumerate() {
        if let Some(k) = name
            .strip_prefix("coalition/")
            .and_then(|rest| rest.strip_suffix("/dx"))
        {
            let dz = format!("coalition/{k}/dz");
            let dz = names.iter().position(|n| *n == dz).ok_or_else(|| {
                format!("coalition_directions: the observation has no entry {dz:?}")
            })?;
            others.push((dx, dz));
        }
    }
    if others.is_empty() {
        return Err("coalition_directions needs a scene of several coalitions: the observation has no coalition/+k/dx entry".into());
    }
    Ok(others)
}

/// `[dir_x, dir_z, ln(r + 10⁻³)]` of the offset `(dx, dz)` (zeros but the log at 0).
pub(super) fn direction_and_log_distance(dx: f32, dz: f32) -> [f32; 3] {
    let r = (dx * dx + dz * dz).sqrt();
    if !r.is_finite() {
        [0.0; 3]
    } else if r < 1e-6 {
        [0.0, 0.0, (r + 1e-3).ln()]
    } else {
        [dx / r, dz / r, (r + 1e-3).ln()]
    }
}

/// Features derived from the observation's target entries (`target_directions`).
///
/// The observation gives a target's offset over the floor's size, so on the 50 m paper
/// scene the 0.75 m pick-up radius is 0.015 of a unit and a target 5 m away differs from
/// one under the AGV by 0.1, next to 200 ray entries of order 1: a network fitted to the
/// planner's labels took "stopped 5 m short of the target" for "cruising with the target
/// elsewhere" (their nearest demo states, docs/training.md) and stalled there.
/// Per target these add `dir_x`, `dir_z` (the offset over its length) and `ln(r + 10⁻³)`
/// of the length `r` in floor units, which resolve every scale from millimetres to the
/// whole floor. A collected target reads `(0, 0, 0)`: no direction, as far as the floor.
///
/// With `next_target` ([`TrainConfig::next_target`]) four more follow: the same three of
/// the nearest uncollected target and its `dy`, so the networks read "where to go now"
/// in one place, whichever target that is; with `fine_height` its height offset once
/// more, on a signed log scale.
///
/// With `path_guide` ([`TrainConfig::path_guide`]) three more close the row: which way
/// the cheapest path to the path-nearest uncollected target leaves, and its cost
/// ([`PathGuide`]); with `path_guide_far` two more, the direction to a point 6 m along
/// that path; with `obstacle_guide` three more, where the nearest rack or wall is.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetFeatures {
    pub targets: Vec<TargetEntries>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub next_target: bool,
    /// With `next_target`, one more: the next target's height offset on a signed log
    /// scale ([`TargetFeatures::fine_height`]). Absent in checkpoints from before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fine_height: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathGuide>,
    /// With `flight_guide`: the next target and the AGV seen from the free UAV.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight: Option<FlightEntries>,
    /// With `coalition_directions`: each other coalition's `coalition/+k/dx`, `dz` entries,
    /// whose direction and log distance close the row.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub others: Vec<(usize, usize)>,
    /// With `claimed_targets`: the next target and the path guide count only the targets
    /// this AGV stands nearest to of all the coalitions' (the `others`' offsets).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub claimed: bool,
    /// With `claims_one_each`: another coalition claims only its nearest target, and one
    /// entry more after the next target's, 1 when no target is left to this coalition.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub one_each: bool,
    /// With `idle_parks`: where no target is left to this coalition (but some are left),
    /// the next target and the path guide read as arrived at one under its AGV.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub idle_parks: bool,
    /// With `idle_path_guide`: where no target is left to this coalition, the path guide
    /// leads to the nearest target left all the same.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub idle_path: bool,
    /// With `idle_guide_spares_others`: that guide leads to no target that is another
    /// coalition's nearest, and reads as arrived where each one left is.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub idle_spares_others: bool,
    /// With `rack_targets_last`: while a target on free floor is left, the next target
    /// and the path guide count only those (the racks from the path guide's plan).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub rack_targets_last: bool,
}

impl TargetFeatures {
    /// Features per target.
    pub const PER_TARGET: usize = 3;
    /// Features of the nearest uncollected target, with `next_target`.
    pub const NEXT_TARGET: usize = 4;

    /// The features `config.target_directions`, `next_target` and `path_guide` ask for,
    /// on entries `names`; the path guide runs over `floor` (`None` in a trainer that
    /// loads a checkpoint, whose features bring theirs).
    pub fn for_config(
        config: &TrainConfig,
        names: &[String],
        floor: Option<FloorPlan>,
    ) -> Result<TargetFeatures, String> {
        for (on, name) in [
            (config.fine_height, "fine_height"),
            (config.flight_guide, "flight_guide"),
            (config.claimed_targets, "claimed_targets"),
            (config.claims_one_each, "claims_one_each"),
            (config.idle_parks, "idle_parks"),
            (config.idle_path_guide, "idle_path_guide"),
        ] {
            if on && !config.next_target {
                return Err(format!("{name} adds to next_target: set both"));
            }
        }
        for (on, name) in [
            (config.next_target, "next_target"),
            (config.path_guide, "path_guide"),
            (config.coalition_directions, "coalition_directions"),
        ] {
            if on && !config.target_directions {
                return Err(format!("{name} adds to target_directions: set both"));
            }
        }
        for (on, name) in [
            (config.obstacle_guide, "obstacle_guide"),
            (config.path_guide_far, "path_guide_far"),
            (config.chain_staging, "chain_staging"),
            (config.final_flight_release, "final_flight_release"),
            (config.path_guide_in_sight, "path_guide_in_sight"),
            (config.idle_path_guide, "idle_path_guide"),
        ] {
            if on && !config.path_guide {
                return Err(format!("{name} adds to path_guide: set both"));
            }
        }
        for (on, name) in [
            (config.claims_one_each, "claims_one_each"),
            (config.idle_parks, "idle_parks"),
            (config.idle_path_guide, "idle_path_guide"),
        ] {
            if on && !config.claimed_targets {
                return Err(format!(
                    "{name} changes what claimed_targets reads: set both"
                ));
            }
        }
        if config.rack_targets_last && !config.path_guide {
            return Err(
                "rack_targets_last reads the racks from path_guide's floor plan: set both".into(),
            );
        }
        // idle_path_guide brings the requirements above with it.
        if config.idle_guide_spares_others && !config.idle_path_guide {
            return Err(
                "idle_guide_spares_others changes where idle_path_guide leads: set both".into(),
            );
        }
        if config.target_directions {
            let mut features = TargetFeatures::for_names(names)?;
            if config.next_target {
                features.read_heights(names);
                features.fine_height = config.fine_height;
            }
            if config.flight_guide {
                let mut flight = FlightEntries::for_names(names, floor.as_ref())?;
                flight.goal_in_range = config.uav_goal_frame_in_range;
                features.flight = Some(flight);
            }
            if config.coalition_directions {
                features.others = other_coalitions(names)?;
            }
            if config.claimed_targets {
                if !config.coalition_directions {
                    return Err("claimed_targets compares with the other coalitions' AGVs: set coalition_directions too".into());
                }
                features.claimed = true;
            }
            features.one_each = config.claims_one_each;
            features.idle_parks = config.idle_parks;
            features.idle_path = config.idle_path_guide;
            features.idle_spares_others = config.idle_guide_spares_others;
            features.rack_targets_last = config.rack_targets_last;
            if config.path_guide {
                if config.final_flight_release
                    && floor.as_ref().is_some_and(|f| f.uav_range_m.is_none())
                {
                    return Err("final_flight_release needs a scene whose UAV flies (uav.mode: Free); this one's is tethered".into());
                }
                let mut guide = PathGuide::new(floor, names)?;
                guide.obstacles = config.obstacle_guide;
                guide.far = config.path_guide_far;
                guide.chain = config.chain_staging;
                guide.in_sight = config.path_guide_in_sight;
                features.path = Some(guide);
            }
            Ok(features)
        } else {
            Ok(TargetFeatures::default())
        }
    }

    /// Finds every `target/<name>/dx` with its `dz` and `collected` among `names`.
    pub fn for_names(names: &[String]) -> Result<TargetFeatures, String> {
        let find = |name: String| {
            names
                .iter()
                .position(|n| *n == name)
                .ok_or_else(|| format!("target_directions: the observation has no entry {name:?}"))
        };
        let mut targets = Vec::new();
        for (dx, name) in names.iter().enumerate() {
            if let Some(target) = name
                .strip_prefix("target/")
                .and_then(|rest| rest.strip_suffix("/dx"))
            {
                targets.push(TargetEntries {
                    dx,
                    dz: find(format!("target/{target}/dz"))?,
                    collected: find(format!("target/{target}/collected"))?,
                    dy: None,
                });
            }
        }
        if targets.is_empty() {
            return Err("target_directions: the observation has no target/<name>/dx entry".into());
        }
        Ok(TargetFeatures {
            targets,
            next_target: false,
            fine_height: false,
            path: None,
            flight: None,
            others: Vec::new(),
            claimed: false,
            one_each: false,
            idle_parks: false,
            idle_path: false,
            idle_spares_others: false,
            rack_targets_last: false,
        })
    }

    /// Turns on the next-target features, reading each target's `dy` from `names`
    /// (checkpoints without them keep `dy` unset, so they compare equal as before).
    pub fn read_heights(&mut self, names: &[String]) {
        self.next_target = true;
        for t in &mut self.targets {
            let prefix = names[t.dx].strip_suffix("/dx").unwrap_or_default();
            t.dy = names.iter().position(|n| *n == format!("{prefix}/dy"));
        }
    }

    /// Entries added after the observation.
    pub fn len(&self) -> usize {
        self.targets.len() * Self::PER_TARGET
            + usize::from(self.next_target) * Self::NEXT_TARGET
            + usize::from(self.fine_height)
            + usize::from(self.one_each)
            + self.path.as_ref().map_or(0, PathGuide::feature_count)
            + self.flight.as_ref().map_or(0, |_| FlightEntries::LEN)
            + self.others.len() * Self::PER_TARGET
    }

    /// Takes the floor plan of `loaded` (a checkpoint's features) where the path guide
    /// has none, so a trainer built for acting compares equal to what it loads.
    pub fn adopt_plan(&mut self, loaded: &TargetFeatures) {
        if let (Some(mine), Some(theirs)) = (self.path.as_mut(), loaded.path.as_ref()) {
            mine.adopt_plan(theirs);
        }
        if let (Some(mine), Some(theirs)) = (self.flight.as_mut(), loaded.flight.as_ref()) {
            mine.scale = mine.scale.or(theirs.scale);
        }
    }

    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// With the flight guide: the unit directions, over the floor, of the next target
    /// and of the UAV's own AGV, both seen from the UAV, as its features read them (zeros
    /// where none is left, or the UAV is over its AGV); `None` without the flight guide.
    pub fn flight_directions(&self, raw: &[f32]) -> Option<[[f32; 2]; 2]> {
        let flight = self.flight.as_ref()?;
        let next = self
            .nearest_claimed(raw, self.floor_targets_left(raw))
            .map(|(_, t)| [raw[t.dx], raw[t.dz]])
            .filter(|t| !flight.goal_in_range || flight.within_range(*t));
        let mut out = Vec::with_capacity(FlightEntries::LEN);
        flight.append(raw, next, &mut out);
        Some([[out[0], out[1]], [out[3], out[4]]])
    }

    /// Whether one flight from where the AGV of raw observation `raw` stands takes every
    /// target left (`final_flight_release`): some are left, all stand over racks, and
    /// each lies within the UAV's range less [`CHAIN_RANGE_MARGIN_M`] of the AGV, where
    /// the chain's staging leads. False without the path guide's floor plan or a range.
    pub fn one_flight_takes_all(&self, raw: &[f32]) -> bool {
        let Some(guide) = &self.path else {
            return false;
        };
        let Some((plan, range)) = guide.plan.as_ref().and_then(|p| Some((p, p.uav_range_m?)))
        else {
            return false;
        };
        let floor = Vec2::new(plan.size_x_m, plan.size_z_m);
        let reach = range - CHAIN_RANGE_MARGIN_M;
        let mut left = self
            .targets
            .iter()
            .filter(|t| raw[t.collected] <= 0.5)
            .map(|t| Vec2::new(raw[t.dx], raw[t.dz]))
            .peekable();
        left.peek().is_some()
            && left.all(|o| guide.over_a_rack(raw, o) && (o * floor).length() <= reach)
    }

    /// With the path guide: the unit direction its features give the AGV of raw
    /// observation `raw` (zeros at the path's end, where it reads as arrived, or where no
    /// counted target is reachable); `None` without the path guide.
    pub fn path_direction(&self, raw: &[f32]) -> Option<[f32; 2]> {
        let guide = self.path.as_ref()?;
        let any_left = self
            .targets
            .iter()
            .any(|t| Self::direction_and_distance(raw, t).is_some());
        let floor_first = self.floor_targets_left(raw);
        let idle = self.nearest_claimed(raw, floor_first).is_none();
        Some(match self.guided_to(raw, floor_first, idle, any_left) {
            Some(counted) => {
                let [x, z, _] = guide.features(raw, counted);
                [x, z]
            }
            None => [0.0, 0.0],
        })
    }

    /// The floor offsets of the targets the path guide leads to from raw observation
    /// `raw`; `None` where it reads as arrived (`idle_parks` with nothing left to this
    /// coalition, or sparing every target left). `idle`: no next target is this
    /// coalition's; `any_left`: some target is uncollected.
    fn guided_to<'a>(
        &'a self,
        raw: &'a [f32],
        floor_first: bool,
        idle: bool,
        any_left: bool,
    ) -> Option<impl Iterator<Item = Vec2> + 'a> {
        let parked = self.idle_parks && idle && any_left;
        if parked || self.spares_every_target_left(raw, idle, any_left) {
            return None;
        }
        Some(
            self.targets
                .iter()
                .filter(move |t| raw[t.collected] <= 0.5 && self.guide_counts(raw, t, idle))
                .filter(move |t| self.in_turn(raw, t, floor_first))
                .map(|t| Vec2::new(raw[t.dx], raw[t.dz])),
        )
    }

    /// The next target: the nearest uncollected one this coalition may claim (the first
    /// of equals), with its direction and log distance from the AGV.
    /// `floor_first`: [`TargetFeatures::floor_targets_left`].
    fn nearest_claimed(
        &self,
        raw: &[f32],
        floor_first: bool,
    ) -> Option<([f32; 3], &TargetEntries)> {
        self.targets
            .iter()
            .filter_map(|t| Some((Self::direction_and_distance(raw, t)?, t)))
            .filter(|(_, t)| self.is_claimed(raw, t) && self.in_turn(raw, t, floor_first))
            .min_by(|a, b| a.0[2].total_cmp(&b.0[2]))
    }

    /// Appends the features of the raw observation `raw` to `out`.
    pub fn append(&self, raw: &[f32], out: &mut Vec<f32>) {
        let mut any_left = false;
        let features_before = out.len();
        for t in &self.targets {
            let features = Self::direction_and_distance(raw, t);
            any_left |= features.is_some();
            out.extend_from_slice(&features.unwrap_or([0.0; 3]));
        }
        // With `rack_targets_last`, once a row: whether the floor targets come first.
        let floor_first = self.floor_targets_left(raw);
        let nearest = self.nearest_claimed(raw, floor_first);
        // Nothing left to this coalition though targets are left: `idle` (claims.rs).
        let idle = nearest.is_none();
        let parked = self.idle_parks && idle && any_left;
        if self.next_target {
            match nearest {
                Some((f, t)) => {
                    let dy = t.dy.map_or(0.0, |i| raw[i]);
                    out.extend_from_slice(&[f[0], f[1], f[2], dy]);
                    if self.fine_height {
                        out.push(Self::fine_height(dy));
                    }
                }
                None if parked => {
                    out.extend_from_slice(&direction_and_log_distance(0.0, 0.0));
                    out.push(0.0);
                    if self.fine_height {
                        out.push(0.0);
                    }
                }
                None => {
                    out.extend_from_slice(&[0.0; Self::NEXT_TARGET]);
                    if self.fine_height {
                        out.push(0.0);
                    }
                }
            }
            if self.one_each {
                out.push(if nearest.is_none() { 1.0 } else { 0.0 });
            }
        }
        if let Some(guide) = &self.path {
            match self.guided_to(raw, floor_first, idle, any_left) {
                Some(counted) => guide.append(raw, counted, out),
                None => guide.append_arrived(raw, out),
            }
        }
        if let Some(flight) = &self.flight {
            let next = nearest.map(|(_, t)| [raw[t.dx], raw[t.dz]]);
            flight.append(raw, next, out);
        }
        for &(dx, dz) in &self.others {
            out.extend_from_slice(&direction_and_log_distance(raw[dx], raw[dz]));
        }
        debug_assert_eq!(out.len() - features_before, self.len());
    }

    /// `sign(dy) · ln(1 + |dy| / 0.01)` of a height offset `dy` over the room's height: in
    /// a 10 m room 0.1 m reads 0.69, 1 m 2.4 and 8 m 4.4, where `dy` itself gives the
    /// UAV's 1 m pick-up window as ±0.05 beside offsets up to ±0.8.
    pub fn fine_height(dy: f32) -> f32 {
        dy.signum() * (dy.abs() / 0.01).ln_1p()
    }

    /// A target's direction and log distance; `None` once collected (or unreadable).
    fn direction_and_distance(raw: &[f32], t: &TargetEntries) -> Option<[f32; 3]> {
        let (dx, dz) = (raw[t.dx], raw[t.dz]);
        let readable = (dx * dx + dz * dz).sqrt().is_finite();
        if raw[t.collected] > 0.5 || !readable {
            None
        } else {
            Some(direction_and_log_distance(dx, dz))
        }
    }
}

#[cfg(test)]
mod tests;
