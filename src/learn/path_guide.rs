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
/// Cost fields kept before the cache starts over (one per target cell seen).
const CACHED_FIELDS: usize = 512;

/// The guide's settings and where it reads the observation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PathGuide {
    /// The floor the paths run over; `None` in a trainer built to load a checkpoint,
    /// which brings its own ([`PathGuide::adopt_plan`]).
    pub plan: Option<FloorPlan>,
    /// `agv/x` and `agv/z` (positions over half the floor's size).
    pub agv: (usize, usize),
    #[serde(skip)]
    cache: FieldCache,
}

impl PartialEq for PathGuide {
    fn eq(&self, other: &Self) -> bool {
        self.plan == other.plan && self.agv == other.agv
    }
}

/// The grid, built on first use, and each target cell's cost field.
#[derive(Clone, Debug, Default)]
struct FieldCache(Arc<Mutex<Fields>>);

#[derive(Debug, Default)]
struct Fields {
    grid: Option<Arc<FloorGrid>>,
    by_cell: HashMap<(i32, i32), Arc<Vec<f32>>>,
}

impl PathGuide {
    /// Features the guide adds.
    pub const LEN: usize = 3;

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
            cache: FieldCache::default(),
        })
    }

    /// Takes the plan of `loaded` (a checkpoint's guide) where this one has none.
    pub fn adopt_plan(&mut self, loaded: &PathGuide) {
        if self.plan.is_none() {
            self.plan = loaded.plan.clone();
        }
    }

    /// `[dir_x, dir_z, ln(cost + 0.01)]` for raw observation `raw`, whose uncollected
    /// targets' floor offsets (over the floor's size) are `offsets`: the unit direction
    /// from the AGV to where its cheapest path to the path-nearest of them stands
    /// [`LOOK_AHEAD_CELLS`] moves on (0, 0 at the goal), and that path's cost in metres
    /// (clearance weighed as the planner weighs it). Zeros with no target left, or none
    /// reachable.
    pub fn features(&self, raw: &[f32], offsets: impl Iterator<Item = Vec2>) -> [f32; 3] {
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
        let best = offsets
            .filter_map(|offset| {
                let field = fields.field(&grid, agv + offset * floor);
                grid.path_ahead(&field, agv, LOOK_AHEAD_CELLS)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((ahead, cost)) => {
                let way = ahead - agv;
                let dir = if way.length() > 1e-3 {
                    way / way.length()
                } else {
                    Vec2::ZERO
                };
                [dir.x, dir.y, (cost + 0.01).ln()]
            }
            None => [0.0; 3],
        }
    }
}

impl Fields {
    /// The cost field towards `goal`'s cell, from the cache or a new Dijkstra.
    fn field(&mut self, grid: &FloorGrid, goal: Vec2) -> Arc<Vec<f32>> {
        let cell = (
            (goal.x / CELL_M).floor() as i32,
            (goal.y / CELL_M).floor() as i32,
        );
        if let Some(f) = self.by_cell.get(&cell) {
            return f.clone();
        }
        if self.by_cell.len() >= CACHED_FIELDS {
            self.by_cell.clear();
        }
        let field = Arc::new(grid.costs_to(goal, f32::INFINITY));
        self.by_cell.insert(cell, field.clone());
        field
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
}
