//! The path guide (`path_guide`): three input features that say which way the AGV's
//! cheapest path to the nearest uncollected target leaves, over the planner's floor grid
//! ([`crate::floor_grid`]), and how long it is. A network that reads only positions and
//! straight-line offsets has to learn the racks' places from its own collisions; with the
//! rays hidden (docs/training.md, "What the networks see") this is its one rack-aware
//! input. A map-based navigation cue, as a warehouse AGV's own planner has; not the
//! paper's observation, so off by default and in `configs/paper/`.
//!
//! The features are read off the raw observation (the AGV's position, each target's
//! offset and collected flag), like [`crate::shaping`]'s potential, so a demo recorded
//! without them gets them on load. The floor plan travels in the checkpoint
//! ([`FloorPlan`]): a policy acts without the scene file.

use crate::floor_grid::{CELL_M, FloorGrid, FloorPlan};
use bevy::math::Vec2;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Grid moves the guide looks ahead along the path (≈ 1.5 m at 0.25–0.35 m a move).
pub const LOOK_AHEAD_CELLS: usize = 6;
/// Grid moves of the far look-ahead (`path_guide_far`, ≈ 6 m): about the AGV's stopping
/// distance from its top speed, so the turn after next shows before it must brake.
pub const FAR_LOOK_AHEAD_CELLS: usize = 24;
/// A metre the UAV flies weighs as this many driven (`chain`): on the shelves scene the
/// airborne coalition's 0.07 a step at the UAV's ≈ 1.6 m/s cruise against the AGV's 0.01
/// at its ≈ 3 m/s is ≈ 13.
pub const FLIGHT_METRE_COST: f32 = 10.0;
/// The chain's staging keeps this far inside the UAV's range of each target, metres, as
/// the planner's does.
pub const CHAIN_RANGE_MARGIN_M: f32 = 0.5;
/// Memory the cost fields may take (one per target cell seen) before the oldest half go:
/// 1,600 fields of the paper scene's 200 × 200 grid. PPO-CMA renormalises its history of
/// past iterations every iteration, so a run whose episodes end fast asks again for the
/// targets of ≈ 10 iterations × 25 episodes; 512 fields could not hold them, and such a
/// run spent 98 % of its time redoing Dijkstras (3,000 env steps/s against 20,000).
const FIELD_CACHE_BYTES: usize = 256 << 20;
/// Fields kept whatever their size.
const MIN_CACHED_FIELDS: usize = 512;

/// The guide's settings and where it reads the observation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PathGuide {
    /// The floor the paths run over; `None` in a trainer built to load a checkpoint,
    /// which brings its own ([`PathGuide::adopt_plan`]).
    pub plan: Option<FloorPlan>,
    /// `agv/x` and `agv/z` (positions over half the floor's size).
    pub agv: (usize, usize),
    /// Three features more (`obstacle_guide`): [`PathGuide::obstacle_features`]. Absent
    /// in checkpoints from before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub obstacles: bool,
    /// Two features more (`path_guide_far`): the direction to the path's point
    /// [`FAR_LOOK_AHEAD_CELLS`] moves on. Absent in checkpoints from before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub far: bool,
    /// `chain_staging`: where two or more targets are left and all stand over racks, the
    /// guide leads to where the UAV's one flight takes them all
    /// ([`Fields::chain_field`]). Absent in checkpoints from before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub chain: bool,
    /// `path_guide_in_sight`: the near look-ahead is the farthest point of the walk the
    /// AGV reaches in a straight line ([`FloorGrid::path_ahead_in_sight`]). Absent in
    /// checkpoints from before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub in_sight: bool,
    #[serde(skip)]
    cache: FieldCache,
}

impl PartialEq for PathGuide {
    fn eq(&self, other: &Self) -> bool {
        self.plan == other.plan
            && self.agv == other.agv
            && self.obstacles == other.obstacles
            && self.far == other.far
            && self.chain == other.chain
            && self.in_sight == other.in_sight
    }
}

/// The grid, built on first use, and each target cell's cost field.
#[derive(Clone, Debug, Default)]
struct FieldCache(Arc<Mutex<Fields>>);

#[derive(Debug, Default)]
struct Fields {
    grid: Option<Arc<FloorGrid>>,
    /// Each target cell's field and when it was last asked for ([`Fields::clock`]).
    by_cell: HashMap<(i32, i32), (Arc<Vec<f32>>, u64)>,
    /// Each set of rack targets' staging field (`chain`), by their cells; `None` where no
    /// floor cell is in range of them all.
    by_chain: HashMap<Vec<(i32, i32)>, (Option<Arc<Vec<f32>>>, u64)>,
    clock: u64,
}

impl PathGuide {
    /// Features of the path.
    pub const LEN: usize = 3;
    /// Features of the nearest obstacle (`obstacle_guide`).
    pub const OBSTACLE_LEN: usize = 3;
    /// Features of the far look-ahead (`path_guide_far`).
    pub const FAR_LEN: usize = 2;
    /// The smallest gap [`PathGuide::obstacle_features`] resolves, metres (its log's offset).
    pub const GAP_FLOOR_M: f32 = 0.05;

    /// Features the guide adds.
    pub fn feature_count(&self) -> usize {
        Self::LEN
            + usize::from(self.far) * Self::FAR_LEN
            + usize::from(self.obstacles) * Self::OBSTACLE_LEN
    }

    /// A guide over `plan` reading the AGV's position from entries `names`.
    pub fn new(plan: Option<FloorPlan>, names: &[String]) -> Result<PathGuide, String> {
        let find = |name: &str| {
            names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| format!("path_guide: the observation has no entry {name:?}"))
        };
        Ok(PathGuide {
            plan,
            agv: (find("agv/x")?, find("agv/z")?),
            obstacles: false,
            far: false,
            chain: false,
            in_sight: false,
            cache: FieldCache::default(),
        })
    }

    /// Whether the target at floor offset `offset` (over the floor's size) from the AGV of
    /// raw observation `raw` stands over a rack's footprint.
    pub fn over_a_rack(&self, raw: &[f32], offset: Vec2) -> bool {
        let Some(plan) = &self.plan else {
            return false;
        };
        let floor = Vec2::new(plan.size_x_m, plan.size_z_m);
        let at = (Vec2::new(raw[self.agv.0], raw[self.agv.1]) / 2.0 + offset) * floor;
        plan.racks.iter().any(|r| {
            (at.x - r.center_m.0).abs() <= r.size_m[0] / 2.0
                && (at.y - r.center_m.1).abs() <= r.size_m[2] / 2.0
        })
    }

    /// Takes the plan of `loaded` (a checkpoint's guide) where this one has none; where
    /// the loaded plan has no AGV motion (a checkpoint from before it), drops this one's,
    /// so such a run resumes as it was written.
    pub fn adopt_plan(&mut self, loaded: &PathGuide) {
        match (&mut self.plan, &loaded.plan) {
            (None, _) => self.plan = loaded.plan.clone(),
            (Some(mine), Some(theirs)) if theirs.agv_motion.is_none() => mine.agv_motion = None,
            _ => {}
        }
    }

    /// `[dir_x, dir_z, ln(cost + 0.01)]` for raw observation `raw`, whose uncollected
    /// targets' floor offsets (over the floor's size) are `offsets`: the unit direction
    /// from the AGV to where its cheapest path to the path-nearest of them stands
    /// [`LOOK_AHEAD_CELLS`] moves on (0, 0 at the goal), and that path's cost in metres
    /// (clearance weighed as the planner weighs it). Zeros with no target left, or none
    /// reachable.
    pub fn features(&self, raw: &[f32], offsets: impl Iterator<Item = Vec2>) -> [f32; 3] {
        let mut out = Vec::with_capacity(Self::LEN + Self::FAR_LEN);
        self.path_features(raw, offsets, &mut out);
        [out[0], out[1], out[2]]
    }

    /// Appends every feature the guide adds for raw observation `raw` (see
    /// [`PathGuide::features`]): the path's three, then with `far` the direction to the
    /// point [`FAR_LOOK_AHEAD_CELLS`] moves on, then with `obstacles`
    /// [`PathGuide::obstacle_features`].
    pub fn append(&self, raw: &[f32], offsets: impl Iterator<Item = Vec2>, out: &mut Vec<f32>) {
        self.path_features(raw, offsets, out);
        if self.obstacles {
            out.extend_from_slice(&self.obstacle_features(raw));
        }
    }

    /// The features at the end of a path (`idle_parks`: a coalition with no target left
    /// to it reads as arrived where it stands): no direction, a cost of 0; the obstacle
    /// features as ever.
    pub fn append_arrived(&self, raw: &[f32], out: &mut Vec<f32>) {
        out.extend_from_slice(&[0.0, 0.0, 0.01f32.ln()]);
        if self.far {
            out.extend_from_slice(&[0.0, 0.0]);
        }
        if self.obstacles {
            out.extend_from_slice(&self.obstacle_features(raw));
        }
    }

    /// The path's features, and the far point's direction with `far`.
    fn path_features(
        &self,
        raw: &[f32],
        mut offsets: impl Iterator<Item = Vec2>,
        out: &mut Vec<f32>,
    ) {
        let Some(plan) = &self.plan else {
            panic!("path_guide: a trainer without a floor plan acted; load a checkpoint first")
        };
        let floor = Vec2::new(plan.size_x_m, plan.size_z_m);
        let agv = Vec2::new(raw[self.agv.0], raw[self.agv.1]) * floor / 2.0;
        // One lock a row: the grid and every target's field come from the cache together.
        let mut fields = self.cache.0.lock().expect("path guide cache");
        let grid = fields
            .grid
            .get_or_insert_with(|| Arc::new(FloorGrid::of_plan(plan)))
            .clone();
        let near = |field: &[f32]| match self.in_sight {
            true => grid.path_ahead_in_sight(field, agv, LOOK_AHEAD_CELLS, |to| plan.sees(agv, to)),
            false => grid.path_ahead(field, agv, LOOK_AHEAD_CELLS),
        };
        let nearest = |fields: &mut Fields, offsets: &mut dyn Iterator<Item = Vec2>| {
            offsets
                .filter_map(|offset| {
                    let field = fields.field(&grid, agv + offset * floor);
                    near(&field).map(|(ahead, cost)| (ahead, cost, field))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
        };
        // Only `chain` reads the offsets twice (whether all stand over racks, then their
        // fields), so only it collects them.
        let best = if self.chain {
            let listed: Vec<Vec2> = offsets.collect();
            let chained = listed.len() >= 2 && listed.iter().all(|&o| self.over_a_rack(raw, o));
            let staging = plan.uav_range_m.filter(|_| chained).and_then(|range| {
                let targets: Vec<Vec2> = listed.iter().map(|&o| agv + o * floor).collect();
                fields.chain_field(&grid, &targets, range - CHAIN_RANGE_MARGIN_M)
            });
            match staging {
                Some(field) => near(&field).map(|(ahead, cost)| (ahead, cost, field)),
                None => nearest(&mut fields, &mut listed.into_iter()),
            }
        } else {
            nearest(&mut fields, &mut offsets)
        };
        // Over its own length (not `normalize_or_zero`'s reciprocal, a last bit apart), as
        // the shipped policies were trained.
        let towards = |point: Vec2| {
            let way = point - agv;
            if way.length() > 1e-3 {
                way / way.length()
            } else {
                Vec2::ZERO
            }
        };
        match &best {
            Some((ahead, cost, _)) => {
                let dir = towards(*ahead);
                out.extend_from_slice(&[dir.x, dir.y, (cost + 0.01).ln()]);
            }
            None => out.extend_from_slice(&[0.0; Self::LEN]),
        }
        if self.far {
            let far = best
                .and_then(|(_, _, field)| grid.path_ahead(&field, agv, FAR_LOOK_AHEAD_CELLS))
                .map_or(Vec2::ZERO, |(point, _)| towards(point));
            out.extend_from_slice(&[far.x, far.y]);
        }
    }
}

impl PathGuide {
    /// `[dir_x, dir_z, ln(gap + GAP_FLOOR_M)]` for raw observation `raw`: the unit
    /// direction from the AGV's centre towards the nearest wall or rack, and the gap in
    /// metres between its footprint and that obstacle (0 in contact). The rays give the
    /// same, scattered over 16 entries scaled by their 20 m length; the log resolves the
    /// last metre, where a collision is decided.
    pub fn obstacle_features(&self, raw: &[f32]) -> [f32; 3] {
        let Some(plan) = &self.plan else {
            panic!("obstacle_guide: a trainer without a floor plan acted; load a checkpoint first")
        };
        let floor = Vec2::new(plan.size_x_m, plan.size_z_m);
        let agv = Vec2::new(raw[self.agv.0], raw[self.agv.1]) * floor / 2.0;
        let (gap, toward) = nearest_obstacle(plan, agv);
        [toward.x, toward.y, (gap + Self::GAP_FLOOR_M).ln()]
    }

    /// `wanted` (the AGV's velocity over the floor, units of its top speed) as the safety
    /// field `margin_m` lets it through at the AGV of raw observation `raw`
    /// ([`super::safety_field`]).
    pub fn safe_velocity(&self, raw: &[f32], wanted: [f32; 2], margin_m: f32) -> [f32; 2] {
        let Some(plan) = &self.plan else {
            panic!(
                "agv_safety_margin_m: a trainer without a floor plan acted; load a checkpoint first"
            )
        };
        let Some(motion) = plan.agv_motion else {
            panic!(
                "agv_safety_margin_m: the floor plan has no AGV motion (a checkpoint from before it)"
            )
        };
        let floor = Vec2::new(plan.size_x_m, plan.size_z_m);
        let agv = Vec2::new(raw[self.agv.0], raw[self.agv.1]) * floor / 2.0;
        let w = super::safety_field::limit_approach(plan, motion, margin_m, agv, wanted.into());
        [w.x, w.y]
    }
}

/// The gap between the AGV's footprint at `agv` and the nearest wall or rack of `plan`,
/// and the unit direction towards it.
fn nearest_obstacle(plan: &FloorPlan, agv: Vec2) -> (f32, Vec2) {
    plan.obstacle_gaps(agv)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .expect("four walls")
}

impl Fields {
    /// The cost field towards `goal`'s cell, from the cache or a new Dijkstra.
    fn field(&mut self, grid: &FloorGrid, goal: Vec2) -> Arc<Vec<f32>> {
        let cell = (
            (goal.x / CELL_M).floor() as i32,
            (goal.y / CELL_M).floor() as i32,
        );
        self.clock += 1;
        if let Some((f, used)) = self.by_cell.get_mut(&cell) {
            *used = self.clock;
            return f.clone();
        }
        let capacity = (FIELD_CACHE_BYTES / (grid.cells() * 4).max(1)).max(MIN_CACHED_FIELDS);
        if self.by_cell.len() >= capacity {
            self.forget_older_half();
        }
        let field = Arc::new(grid.costs_to(goal, f32::INFINITY));
        self.by_cell.insert(cell, (field.clone(), self.clock));
        field
    }

    /// The staging field of rack targets at `targets` (floor points): from every cell, the
    /// drive's cost to a free cell within `reach` of them all and on, at that cell, a
    /// flight to the nearest of them at [`FLIGHT_METRE_COST`] a metre (less the least
    /// such flight: 0 where the flight is shortest). The planner's final flight chain
    /// stages so (`crate::planner`, its `chain`), from its own timing of the flight.
    /// `None` where no cell is in range of them all.
    fn chain_field(
        &mut self,
        grid: &FloorGrid,
        targets: &[Vec2],
        reach: f32,
    ) -> Option<Arc<Vec<f32>>> {
        let mut key: Vec<(i32, i32)> = targets
            .iter()
            .map(|t| ((t.x / CELL_M).floor() as i32, (t.y / CELL_M).floor() as i32))
            .collect();
        key.sort_unstable();
        self.clock += 1;
        if let Some((f, used)) = self.by_chain.get_mut(&key) {
            *used = self.clock;
            return f.clone();
        }
        let flights: Vec<(usize, f32)> = (0..grid.cells())
            .filter_map(|i| {
                let at = grid.cell_center(i);
                let far = targets.iter().map(|t| at.distance(*t)).fold(0.0, f32::max);
                let near = targets
                    .iter()
                    .map(|t| at.distance(*t))
                    .fold(f32::INFINITY, f32::min);
                (far <= reach).then_some((i, near))
            })
            .collect();
        let least = flights.iter().map(|f| f.1).fold(f32::INFINITY, f32::min);
        let sources: Vec<(usize, f32)> = flights
            .iter()
            .map(|&(i, near)| (i, FLIGHT_METRE_COST * (near - least)))
            .collect();
        let field = grid.costs_to_any(&sources);
        let field = field.iter().any(|c| c.is_finite()).then(|| Arc::new(field));
        if self.by_chain.len() >= MIN_CACHED_FIELDS {
            self.by_chain.clear();
        }
        self.by_chain.insert(key, (field.clone(), self.clock));
        field
    }

    /// Drops the half of the fields asked for longest ago; the demos' targets and the
    /// running episodes' are asked for every iteration and stay.
    fn forget_older_half(&mut self) {
        let mut ages: Vec<u64> = self.by_cell.values().map(|(_, used)| *used).collect();
        let middle = ages.len() / 2;
        let (_, median, _) = ages.select_nth_unstable(middle);
        let median = *median;
        self.by_cell.retain(|_, (_, used)| *used >= median);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    fn guide() -> (PathGuide, Vec2) {
        let scene = Scene::load(std::path::Path::new("scenes/small.ron")).expect("small scene");
        let names: Vec<String> = ["agv/x", "agv/z"].iter().map(|n| n.to_string()).collect();
        let plan = FloorPlan::of_scene(&scene);
        let floor = Vec2::new(plan.size_x_m, plan.size_z_m);
        (PathGuide::new(Some(plan), &names).unwrap(), floor)
    }

    /// The raw `agv/x`, `agv/z` of a floor point, and the offset to another.
    fn at(p: Vec2, floor: Vec2) -> [f32; 2] {
        [p.x / (floor.x / 2.0), p.y / (floor.y / 2.0)]
    }

    #[test]
    fn a_checkpoint_from_before_the_agv_motion_is_adopted_without_it() {
        let (mut fresh, _) = guide();
        let mut old = fresh.clone();
        old.plan.as_mut().unwrap().agv_motion = None;
        assert_ne!(fresh, old);
        fresh.adopt_plan(&old);
        assert_eq!(fresh, old);
        // A plan with it stays as it is.
        let (mut fresh, _) = guide();
        let (written, _) = guide();
        fresh.adopt_plan(&written);
        assert!(fresh.plan.unwrap().agv_motion.is_some());
    }

    /// Where the walk down `field` from `from` ends.
    fn walk_down(grid: &FloorGrid, field: &[f32], from: Vec2) -> Vec2 {
        let mut at = from;
        for _ in 0..400 {
            match grid.path_ahead(field, at, 1) {
                Some((next, _)) if next.distance(at) > 1e-4 => at = next,
                _ => break,
            }
        }
        at
    }

    #[test]
    fn two_rack_targets_out_of_one_range_from_either_foot_stage_the_chain_between_them() {
        // The shelves floor; one target on rack A2 (x in [−4, 4], z in [−13, −11]) nearer
        // its far side, one on B2 (z in [−1, 1]), 13.3 m apart: from the AGV south of A2
        // the first target's foot is on A2's far side, 14 m from the other, past the
        // UAV's 12 m range.
        let scene = Scene::load(std::path::Path::new("scenes/warehouse-shelves.ron")).unwrap();
        let plan = FloorPlan::of_scene(&scene);
        let grid = FloorGrid::of_plan(&plan);
        let (a2, b2) = (Vec2::new(3.4, -12.6), Vec2::new(-0.1, 0.3));
        let agv = Vec2::new(8.0, -16.0);
        let mut fields = Fields::default();
        let foot = walk_down(&grid, &fields.field(&grid, a2), agv);
        assert!(
            foot.distance(a2) < 2.0 && foot.distance(b2) > 12.0,
            "{foot}"
        );
        // The chain's field leads where one flight reaches both, 0.5 m inside the range.
        let reach = 12.0 - CHAIN_RANGE_MARGIN_M;
        let staging = fields.chain_field(&grid, &[a2, b2], reach).unwrap();
        let end = walk_down(&grid, &staging, agv);
        let slack = CELL_M;
        assert!(
            end.distance(a2) <= reach + slack && end.distance(b2) <= reach + slack,
            "{end}"
        );
        // The walk ends where only the flight is left to pay, on this side of A2 (the
        // foot it would have stood at is 14 m from B2's target).
        let flight = end.distance(a2).min(end.distance(b2));
        assert!(
            grid.cost_at(&staging, end) <= FLIGHT_METRE_COST * flight,
            "{end}"
        );
        assert!(end.y > -11.0, "{end}");
        // No cell in range of targets 30 m apart: no chain field.
        let far = Vec2::new(-14.0, 12.0);
        assert!(
            fields
                .chain_field(&grid, &[a2, far + Vec2::new(0.0, 10.0)], reach)
                .is_none()
        );
        // The guide's features take the chain's field only with `chain` on.
        let names: Vec<String> = ["agv/x", "agv/z"].iter().map(|n| n.to_string()).collect();
        let mut guide = PathGuide::new(Some(plan.clone()), &names).unwrap();
        let floor = Vec2::new(plan.size_x_m, plan.size_z_m);
        let offsets = [(a2 - agv) / floor, (b2 - agv) / floor];
        let raw = at(agv, floor);
        let nearest = guide.features(&raw, offsets.into_iter());
        guide.chain = true;
        let chained = guide.features(&raw, offsets.into_iter());
        let (ahead, cost) = grid.path_ahead(&staging, agv, LOOK_AHEAD_CELLS).unwrap();
        let towards = (ahead - agv).normalize();
        assert!((chained[0] - towards.x).abs() < 1e-5 && (chained[1] - towards.y).abs() < 1e-5);
        assert!((chained[2] - (cost + 0.01).ln()).abs() < 1e-5);
        assert_ne!(nearest, chained);
        // One target left: its own field, chain or not.
        let one = [(a2 - agv) / floor];
        let alone = guide.features(&raw, one.into_iter());
        guide.chain = false;
        assert_eq!(guide.features(&raw, one.into_iter()), alone);
    }

    #[test]
    fn in_the_open_the_guide_points_at_the_target_and_reads_its_distance() {
        let (guide, floor) = guide();
        let (agv, goal) = (Vec2::new(1.0, -5.0), Vec2::new(5.0, -5.0));
        let f = guide.features(&at(agv, floor), [(goal - agv) / floor].into_iter());
        assert!(f[0] > 0.95 && f[1].abs() < 0.3, "{f:?}");
        // Cost ≈ length 4 m in the open (clearance weighs near the wall).
        assert!(f[2] > 4.0f32.ln() - 0.1 && f[2] < 8.0f32.ln(), "{f:?}");
        // No target left: zeros.
        assert_eq!(
            guide.features(&at(agv, floor), std::iter::empty()),
            [0.0; 3]
        );
    }

    #[test]
    fn across_a_rack_the_guide_points_around_it_not_through_it() {
        let (guide, floor) = guide();
        // Rack A spans x in [-5, -1], z in [-0.75, 0.75]: the line from (-3, -3) to
        // (-3, 3) runs through it, the path leaves sideways, round one of its ends.
        let (agv, goal) = (Vec2::new(-3.0, -3.0), Vec2::new(-3.0, 3.0));
        let f = guide.features(&at(agv, floor), [(goal - agv) / floor].into_iter());
        assert!(f[0].abs() > 0.5, "the path turns aside: {f:?}");
        assert!(f[2] > 8.0f32.ln(), "longer than the 6 m line: {f:?}");
        // The nearer of two targets by path wins, not by line: a target 4 m off in the
        // open beats one 6 m off behind the rack.
        let open = Vec2::new(1.0, -3.0);
        let both = [(goal - agv) / floor, (open - agv) / floor];
        let g = guide.features(&at(agv, floor), both.into_iter());
        assert!(g[0] > 0.9, "towards the open target: {g:?}");
        // The cached field gives the same answer again.
        assert_eq!(guide.features(&at(agv, floor), both.into_iter()), g);
    }

    #[test]
    fn the_far_look_ahead_shows_the_turn_round_the_rack_before_the_near_one() {
        let (mut guide, floor) = guide();
        guide.far = true;
        // Below rack A's east end (x = -1), heading for a goal north of the rack's middle:
        // the near point (1.5 m on) still leads east along the rack's face, the far one
        // (6 m on) has turned north round its end.
        let (agv, goal) = (Vec2::new(-4.0, -2.0), Vec2::new(-3.0, 3.0));
        let mut out = Vec::new();
        guide.append(
            &at(agv, floor),
            [(goal - agv) / floor].into_iter(),
            &mut out,
        );
        assert_eq!(out.len(), PathGuide::LEN + PathGuide::FAR_LEN);
        let (near, far) = (Vec2::new(out[0], out[1]), Vec2::new(out[3], out[4]));
        assert!((far.length() - 1.0).abs() < 1e-4, "{out:?}");
        assert!(
            far.y > near.y + 0.2,
            "the far point is further round: {out:?}"
        );
        // The near features are the guide's own.
        assert_eq!(
            &out[..3],
            &guide.features(&at(agv, floor), [(goal - agv) / floor].into_iter())
        );
    }

    #[test]
    fn the_obstacle_features_point_at_the_nearest_rack_or_wall_with_the_log_gap() {
        let (guide, floor) = guide();
        let close =
            |f: [f32; 3], want: [f32; 3]| f.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-4);
        let ln_gap = |gap: f32| (gap + PathGuide::GAP_FLOOR_M).ln();
        // Rack A (x in [-5, -1], z in [-0.75, 0.75]) 2 m north of the AGV's centre: the
        // 0.6 m half footprint leaves 0.65 m.
        let f = guide.obstacle_features(&at(Vec2::new(-3.0, -2.0), floor));
        assert!(close(f, [0.0, 1.0, ln_gap(0.65)]), "{f:?}");
        // Off the rack's corner: the gap is the diagonal, the direction along it.
        let f = guide.obstacle_features(&at(Vec2::new(0.0, -1.75), floor));
        let d = Vec2::new(-0.4, 0.4);
        assert!(
            close(f, [d.normalize().x, d.normalize().y, ln_gap(d.length())]),
            "{f:?}"
        );
        // Nearer the east wall (x = 8) than any rack.
        let f = guide.obstacle_features(&at(Vec2::new(7.0, -6.0), floor));
        assert!(close(f, [1.0, 0.0, ln_gap(0.4)]), "{f:?}");
        // Overlapping a rack (pressed into it): gap 0, towards its nearer face.
        let f = guide.obstacle_features(&at(Vec2::new(-3.0, -1.2), floor));
        assert!(close(f, [0.0, 1.0, ln_gap(0.0)]), "{f:?}");
    }
}
