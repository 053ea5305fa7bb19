//! The floor as a grid of 0.25 m cells with their clearance from racks and walls, and the
//! paths over it: A* between two points (the planner's routes) and Dijkstra from one point
//! to every cell (flight staging, reward shaping's path distance).

use crate::scene::{Rack, Scene};
use bevy::math::Vec2;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Grid cell size, metres.
pub const CELL_M: f32 = 0.25;
/// Cells whose AGV footprint comes closer than this to a rack or wall are blocked, metres.
pub const HARD_CLEARANCE_M: f32 = 0.2;
/// The step [`FloorPlan::sees`] samples a straight line at, metres.
const SIGHT_STEP_M: f32 = 0.05;
/// The gap to every rack and wall a line in sight keeps ([`FloorPlan::sees`]), metres.
pub const SIGHT_GAP_M: f32 = 0.1;
/// Below this clearance a cell costs extra, so paths keep their distance when they can.
pub const SOFT_CLEARANCE_M: f32 = 1.2;
/// How strongly the planner avoids low clearance (extra cost at zero clearance, × length).
pub const CLEARANCE_WEIGHT: f32 = 4.0;
/// The floor as free cells with their clearance.
#[derive(Clone, Debug)]
pub struct FloorGrid {
    nx: usize,
    nz: usize,
    origin: Vec2,
    /// Distance from the AGV's footprint centred on the cell to the nearest rack or wall.
    clearance: Vec<f32>,
}

/// What the AGV's grid is built from: the floor's size, the AGV's footprint and the
/// racks. Small enough to travel in a checkpoint, so a policy whose inputs read paths
/// over the grid (`path_guide`) rebuilds it without the scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorPlan {
    pub size_x_m: f32,
    pub size_z_m: f32,
    /// The AGV's half extents over the floor (X, Z), metres.
    pub agv_half_m: (f32, f32),
    pub racks: Vec<Rack>,
    /// The UAV's flight range on a `Free` scene (absent on a tethered one), which scales
    /// its offset entries for `flight_guide`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uav_range_m: Option<f32>,
    /// The AGV's top speed and acceleration, which the safety field
    /// (`agv_safety_margin_m`) brakes by. Absent in checkpoints from before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agv_motion: Option<AgvMotion>,
}

/// How fast the AGV goes and turns its velocity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgvMotion {
    pub top_speed_mps: f32,
    pub max_accel_mps2: f32,
}

impl FloorPlan {
    /// The AGV's floor plan of `scene`.
    pub fn of_scene(scene: &Scene) -> Self {
        FloorPlan {
            size_x_m: scene.room.size_x_m,
            size_z_m: scene.room.size_z_m,
            agv_half_m: (scene.agv.half_extents_m[0], scene.agv.half_extents_m[2]),
            racks: scene.racks.clone(),
            uav_range_m: scene.uav.mode.range_m(),
            agv_motion: Some(AgvMotion {
                top_speed_mps: scene.agv.max_speed_mps,
                max_accel_mps2: scene.agv.max_accel_mps2,
            }),
        }
    }

    /// Each wall's and rack's gap to the AGV's footprint centred at `agv` (metres, 0 where
    /// they touch or overlap) and the unit direction from the AGV towards it (for an
    /// overlapping rack, towards its nearer face).
    pub fn obstacle_gaps(&self, agv: Vec2) -> impl Iterator<Item = (f32, Vec2)> + '_ {
        let half = Vec2::new(self.agv_half_m.0, self.agv_half_m.1);
        let room = Vec2::new(self.size_x_m, self.size_z_m) / 2.0;
        let walls = [
            (room.x - half.x - agv.x, Vec2::X),
            (room.x - half.x + agv.x, Vec2::NEG_X),
            (room.y - half.y - agv.y, Vec2::Y),
            (room.y - half.y + agv.y, Vec2::NEG_Y),
        ];
        let racks = self.racks.iter().map(move |r| {
            let from_rack = agv - Vec2::new(r.center_m.0, r.center_m.1);
            let reach = Vec2::new(r.size_m[0], r.size_m[2]) / 2.0 + half;
            // Per axis, how far the footprint is outside the rack (negative: overlapping).
            let outside = from_rack.abs() - reach;
            let sign = Vec2::new(from_rack.x.signum(), from_rack.y.signum());
            if outside.x > 0.0 || outside.y > 0.0 {
                let gap = outside.max(Vec2::ZERO);
                (gap.length(), -(gap * sign).normalize_or_zero())
            } else if outside.x > outside.y {
                (0.0, Vec2::new(-sign.x, 0.0))
            } else {
                (0.0, Vec2::new(0.0, -sign.y))
            }
        });
        walls
            .into_iter()
            .map(|(gap, dir)| (gap.max(0.0), dir))
            .chain(racks)
    }

    /// Whether the AGV's footprint moves from `from` to `to` in a straight line keeping
    /// its distance: every 5 cm, a gap to each rack and wall of at least
    /// [`SIGHT_GAP_M`], or, where it stands nearer already, of what it has at `from` (less
    /// 1 cm), so from beside a face only a line along it or away from it is in sight.
    pub fn sees(&self, from: Vec2, to: Vec2) -> bool {
        let least = |at: Vec2| {
            self.obstacle_gaps(at)
                .map(|(gap, _)| gap)
                .fold(f32::INFINITY, f32::min)
        };
        let kept = least(from).min(SIGHT_GAP_M) - 0.01;
        let n = (from.distance(to) / SIGHT_STEP_M).ceil().max(1.0) as usize;
        (1..=n).all(|k| least(from.lerp(to, k as f32 / n as f32)) >= kept.max(1e-3))
    }
}

impl FloorGrid {
    /// The AGV's grid: every rack blocks.
    pub fn new(scene: &Scene) -> Self {
        Self::of_plan(&FloorPlan::of_scene(scene))
    }

    /// The AGV's grid of a floor plan.
    pub fn of_plan(plan: &FloorPlan) -> Self {
        let half = Vec2::new(plan.agv_half_m.0, plan.agv_half_m.1);
        Self::for_footprint((plan.size_x_m, plan.size_z_m), &plan.racks, half, 0.0)
    }

    /// The free UAV's grid at a flight level whose box bottom is `bottom_m` above the
    /// floor: only racks reaching above that level (less the hard clearance) block.
    pub fn at_altitude(scene: &Scene, bottom_m: f32) -> Self {
        let half = Vec2::new(scene.uav.half_extents_m[0], scene.uav.half_extents_m[2]);
        let size = (scene.room.size_x_m, scene.room.size_z_m);
        Self::for_footprint(size, &scene.racks, half, bottom_m - HARD_CLEARANCE_M)
    }

    /// Cells of a floor of `size` for a footprint of half size `half`, among the racks
    /// taller than `above_m`.
    fn for_footprint((sx, sz): (f32, f32), racks: &[Rack], half: Vec2, above_m: f32) -> Self {
        let (nx, nz) = (
            (sx / CELL_M).floor() as usize,
            (sz / CELL_M).floor() as usize,
        );
        let origin = Vec2::new(-sx / 2.0, -sz / 2.0);
        let mut clearance = vec![0.0; nx * nz];
        for j in 0..nz {
            for i in 0..nx {
                let c = origin + Vec2::new((i as f32 + 0.5) * CELL_M, (j as f32 + 0.5) * CELL_M);
                let to_walls = (sx / 2.0 - c.x.abs() - half.x).min(sz / 2.0 - c.y.abs() - half.y);
                let to_racks = racks
                    .iter()
                    .filter(|r| r.size_m[1] > above_m)
                    .map(|r| {
                        let rc = Vec2::new(r.center_m.0, r.center_m.1);
                        let rh = Vec2::new(r.size_m[0], r.size_m[2]) / 2.0;
                        let d = ((c - rc).abs() - rh - half).max(Vec2::ZERO);
                        let inside = (c - rc).abs().cmplt(rh + half).all();
                        if inside { -1.0 } else { d.length() }
                    })
                    .fold(f32::INFINITY, f32::min);
                clearance[j * nx + i] = to_walls.min(to_racks);
            }
        }
        FloorGrid {
            nx,
            nz,
            origin,
            clearance,
        }
    }

    fn cell_of(&self, p: Vec2) -> (usize, usize) {
        let q = (p - self.origin) / CELL_M;
        (
            (q.x.max(0.0) as usize).min(self.nx - 1),
            (q.y.max(0.0) as usize).min(self.nz - 1),
        )
    }

    fn center(&self, (i, j): (usize, usize)) -> Vec2 {
        self.origin + Vec2::new((i as f32 + 0.5) * CELL_M, (j as f32 + 0.5) * CELL_M)
    }

    fn clearance(&self, (i, j): (usize, usize)) -> f32 {
        self.clearance[j * self.nx + i]
    }

    fn free(&self, c: (usize, usize)) -> bool {
        self.clearance(c) >= HARD_CLEARANCE_M
    }

    fn cost(&self, c: (usize, usize)) -> f32 {
        1.0 + CLEARANCE_WEIGHT
            * ((SOFT_CLEARANCE_M - self.clearance(c)) / SOFT_CLEARANCE_M).max(0.0)
    }

    /// The cheapest 8-connected path from `from` to `to` (no corner cutting), as floor
    /// points from start to goal, with its cost in metres; `None` when unreachable.
    pub fn plan(&self, from: Vec2, to: Vec2) -> Option<(Vec<Vec2>, f32)> {
        let (start, goal) = (self.cell_of(from), self.cell_of(to));
        let index = |c: (usize, usize)| c.1 * self.nx + c.0;
        let mut best = vec![f32::INFINITY; self.nx * self.nz];
        let mut came_from = vec![usize::MAX; self.nx * self.nz];
        let mut open = BinaryHeap::new();
        let h = |c: (usize, usize)| {
            let (dx, dz) = (
                (c.0 as f32 - goal.0 as f32).abs(),
                (c.1 as f32 - goal.1 as f32).abs(),
            );
            CELL_M * (dx.max(dz) + (std::f32::consts::SQRT_2 - 1.0) * dx.min(dz))
        };
        best[index(start)] = 0.0;
        open.push(Open {
            f: h(start),
            cell: start,
        });
        while let Some(Open { cell, .. }) = open.pop() {
            if cell == goal {
                let mut path = vec![to];
                let mut k = index(goal);
                while k != index(start) {
                    k = came_from[k];
                    path.push(self.center((k % self.nx, k / self.nx)));
                }
                path.push(from);
                path.reverse();
                return Some((path, best[index(goal)]));
            }
            let g = best[index(cell)];
            for (next, step) in self.steps(cell, goal) {
                let cost = g + step * self.cost(next);
                if cost < best[index(next)] {
                    best[index(next)] = cost;
                    came_from[index(next)] = index(cell);
                    open.push(Open {
                        f: cost + h(next),
                        cell: next,
                    });
                }
            }
        }
        None
    }

    /// `path` with its corners cut where a straight line keeps as much clearance as the
    /// stretch it replaces (up to the soft margin): greedy string pulling, so a flight goes
    /// straight where the grid's 45° steps would make it jog (and pursuit slow for each
    /// jog). The first and last points stay, and each straight stretch is resampled every
    /// cell, so the points are as dense as the grid's (pursuit reads the closest one).
    pub fn shortcut(&self, path: &[Vec2]) -> Vec<Vec2> {
        if path.len() <= 2 {
            return path.to_vec();
        }
        let corners = self.string_pulled(path);
        let mut out = vec![corners[0]];
        for w in corners.windows(2) {
            let n = (w[0].distance(w[1]) / CELL_M).ceil().max(1.0) as usize;
            out.extend((1..=n).map(|k| w[0].lerp(w[1], k as f32 / n as f32)));
        }
        out
    }

    /// The corners of [`FloorGrid::shortcut`]: from each corner, the farthest point of
    /// `path` a straight line reaches with the clearance kept.
    fn string_pulled(&self, path: &[Vec2]) -> Vec<Vec2> {
        let mut out = vec![path[0]];
        let mut i = 0;
        while i + 1 < path.len() {
            let mut farthest = i + 1;
            let mut kept = self.clearance(self.cell_of(path[i]));
            for j in i + 1..path.len() {
                kept = kept.min(self.clearance(self.cell_of(path[j])));
                if self.segment_clearance(path[i], path[j]) >= kept.min(SOFT_CLEARANCE_M) {
                    farthest = j;
                }
            }
            out.push(path[farthest]);
            i = farthest;
        }
        out
    }

    /// The least clearance of the cells along the straight line from `a` to `b`, sampled
    /// every half cell.
    fn segment_clearance(&self, a: Vec2, b: Vec2) -> f32 {
        let n = (a.distance(b) / (0.5 * CELL_M)).ceil().max(1.0) as usize;
        (0..=n)
            .map(|k| self.clearance(self.cell_of(a.lerp(b, k as f32 / n as f32))))
            .fold(f32::INFINITY, f32::min)
    }

    /// The cells one move from `cell`, 8-connected without cutting corners, with the
    /// move's length; the cell `goal` may sit in the soft margin, never in a rack.
    fn steps(
        &self,
        cell: (usize, usize),
        goal: (usize, usize),
    ) -> impl Iterator<Item = ((usize, usize), f32)> + '_ {
        const MOVES: [(i64, i64); 8] = [
            (-1, 0),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (-1, 1),
            (1, -1),
            (1, 1),
        ];
        MOVES.into_iter().filter_map(move |(di, dj)| {
            let (ni, nj) = (cell.0 as i64 + di, cell.1 as i64 + dj);
            if ni < 0 || nj < 0 || ni >= self.nx as i64 || nj >= self.nz as i64 {
                return None;
            }
            let next = (ni as usize, nj as usize);
            let diagonal = di != 0 && dj != 0;
            let cuts_corner =
                diagonal && !(self.free((next.0, cell.1)) && self.free((cell.0, next.1)));
            if !(self.free(next) || next == goal) || cuts_corner {
                return None;
            }
            let step = if diagonal {
                std::f32::consts::SQRT_2
            } else {
                1.0
            } * CELL_M;
            Some((next, step))
        })
    }

    /// Where the footprint goes to be below `p`: `p` itself where [`FloorGrid::plan`] can
    /// end there (its cell, or one a move from it, is free), else the centre of the free
    /// cell nearest to it (a target on a rack's top: the AGV stops beside the rack, and
    /// only a flying UAV goes on). `None` on a grid without a free cell.
    pub fn ground_goal(&self, p: Vec2) -> Option<Vec2> {
        let cell = self.cell_of(p);
        if self.free(cell) || self.cells_within(cell, CELL_M).any(|c| self.free(c)) {
            return Some(p);
        }
        (0..self.nz)
            .flat_map(|j| (0..self.nx).map(move |i| (i, j)))
            .filter(|&c| self.free(c))
            .map(|c| (self.center(c).distance_squared(p), c))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, c)| self.center(c))
    }

    /// Cells of the grid (the length of every field [`FloorGrid::costs_to`] answers).
    pub fn cells(&self) -> usize {
        self.nx * self.nz
    }

    /// The field index of the cell holding `p`.
    pub fn cells_to_index(&self, p: Vec2) -> usize {
        let (i, j) = self.cell_of(p);
        j * self.nx + i
    }

    /// The centre of the cell a field's entry `index` stands for. Grids of one floor
    /// (the AGV's, the UAV's at any level) number their cells alike.
    pub fn cell_center(&self, index: usize) -> Vec2 {
        self.center((index % self.nx, index / self.nx))
    }

    /// The cost (as [`FloorGrid::plan`] counts it) of the cheapest path from every cell to
    /// `to`, at most `limit` (cells beyond it stay infinite): a Dijkstra from `to`.
    pub fn costs_to(&self, to: Vec2, limit: f32) -> Vec<f32> {
        self.dijkstra_from(to, limit, true)
    }

    /// The length in metres of the shortest free path from every cell to `to`, clearance
    /// not weighed (infinite where no path leads).
    pub fn lengths_to(&self, to: Vec2) -> Vec<f32> {
        self.dijkstra_from(to, f32::INFINITY, false)
    }

    /// [`FloorGrid::lengths_to`]'s path length from `p`: its cell's entry, or where that
    /// cell is blocked (the AGV pressed against a rack), the cheapest way through the
    /// cells within 1 m (their length plus the straight line to them); the straight line
    /// to `to` when none of them leads anywhere.
    pub fn length_at(&self, lengths: &[f32], p: Vec2, to: Vec2) -> f32 {
        let (i, j) = self.cell_of(p);
        let own = lengths[j * self.nx + i];
        if own.is_finite() {
            return own;
        }
        let best = self
            .cells_within((i, j), 1.0)
            .map(|cell| lengths[cell.1 * self.nx + cell.0] + p.distance(self.center(cell)))
            .fold(f32::INFINITY, f32::min);
        if best.is_finite() {
            best
        } else {
            p.distance(to)
        }
    }

    /// Dijkstra from `to`'s cell over the free cells, in metres, each move weighted
    /// by the cost of the cell it leaves when `weigh_clearance`. A `to` no footprint can
    /// stand below (on a rack's top) counts from its [`FloorGrid::ground_goal`].
    fn dijkstra_from(&self, to: Vec2, limit: f32, weigh_clearance: bool) -> Vec<f32> {
        let start = self.cell_of(self.ground_goal(to).unwrap_or(to));
        self.dijkstra(&[(start, 0.0)], start, limit, weigh_clearance)
    }

    /// The cost (as [`FloorGrid::plan`] counts it) of the cheapest way from every cell to
    /// one of `sources` (field indices of free cells; others are left out) and on at that
    /// source's own cost: a Dijkstra from them all. Infinite everywhere without a source.
    pub fn costs_to_any(&self, sources: &[(usize, f32)]) -> Vec<f32> {
        let starts: Vec<((usize, usize), f32)> = sources
            .iter()
            .map(|&(i, cost)| ((i % self.nx, i / self.nx), cost))
            .filter(|&(cell, _)| self.free(cell))
            .collect();
        match starts.first() {
            Some(&(goal, _)) => self.dijkstra(&starts, goal, f32::INFINITY, true),
            None => vec![f32::INFINITY; self.nx * self.nz],
        }
    }

    /// Dijkstra from `starts` (cells with the cost they begin at); `goal` is the cell a
    /// move may enter in the soft margin ([`FloorGrid::steps`]).
    fn dijkstra(
        &self,
        starts: &[((usize, usize), f32)],
        goal: (usize, usize),
        limit: f32,
        weigh_clearance: bool,
    ) -> Vec<f32> {
        let index = |c: (usize, usize)| c.1 * self.nx + c.0;
        let mut best = vec![f32::INFINITY; self.nx * self.nz];
        let mut open = BinaryHeap::new();
        for &(cell, f) in starts {
            if f < best[index(cell)] {
                best[index(cell)] = f;
                open.push(Open { f, cell });
            }
        }
        while let Some(Open { f, cell }) = open.pop() {
            if f > best[index(cell)] {
                continue;
            }
            for (next, step) in self.steps(cell, goal) {
                // Moves are symmetric but for the cost of the cell entered: charge the
                // cell left, as the path from `next` towards `to` does.
                let weight = if weigh_clearance {
                    self.cost(cell)
                } else {
                    1.0
                };
                let cost = f + step * weight;
                if cost <= limit && cost < best[index(next)] {
                    best[index(next)] = cost;
                    open.push(Open {
                        f: cost,
                        cell: next,
                    });
                }
            }
        }
        best
    }

    /// [`FloorGrid::costs_to`]'s entry for the cell holding `p`.
    pub fn cost_at(&self, costs: &[f32], p: Vec2) -> f32 {
        costs[self.cells_to_index(p)]
    }

    /// Where the cheapest path from `p` down `field` (a [`FloorGrid::costs_to`] or
    /// [`FloorGrid::lengths_to`] towards a goal) stands after `cells` moves, with the
    /// field's value at `p`: from `p`'s cell, or where that cell is blocked (the AGV
    /// pressed against a rack) from the cell within 1 m that is cheapest counting the
    /// straight line to it. Each move goes to the neighbour with the lowest value and the
    /// walk stops at the goal. `None` when no path leads from `p`.
    pub fn path_ahead(&self, field: &[f32], p: Vec2, cells: usize) -> Option<(Vec2, f32)> {
        let (start, at_p) = self.walk_start(field, p)?;
        let walk = self.walk_from(field, start, cells);
        Some((
            self.center(*walk.last().expect("a walk holds its start")),
            at_p,
        ))
    }

    /// [`FloorGrid::path_ahead`], but the point is the farthest cell of the walk that
    /// `sees` (whether the AGV moves from `p` to a point in a straight line without
    /// touching, [`FloorPlan::sees`]) reaches, so near a rack the direction runs along its
    /// face instead of across the corner the path turns round; where `p`'s own cell is
    /// blocked (closer to a rack or wall than [`HARD_CLEARANCE_M`]: an AGV hugging a
    /// face), the walk starts from the cheapest cell within 1 m in sight. The value is
    /// [`FloorGrid::path_ahead`]'s; where no cell is in sight, so is the walk.
    pub fn path_ahead_in_sight(
        &self,
        field: &[f32],
        p: Vec2,
        cells: usize,
        sees: impl Fn(Vec2) -> bool,
    ) -> Option<(Vec2, f32)> {
        let own = self.cell_of(p);
        let (mut start, at_p) = self.walk_start(field, p)?;
        if !self.free(own) {
            let value = |c: (usize, usize)| field[c.1 * self.nx + c.0];
            let mut near: Vec<((usize, usize), f32)> = self
                .cells_within(own, 1.0)
                .filter(|&c| value(c).is_finite())
                .map(|c| (c, value(c) + p.distance(self.center(c))))
                .collect();
            near.sort_by(|a, b| a.1.total_cmp(&b.1));
            if let Some(&(seen, _)) = near.iter().find(|(c, _)| sees(self.center(*c))) {
                start = seen;
            }
        }
        let walk = self.walk_from(field, start, cells);
        let last = self.center(*walk.last().expect("a walk holds its start"));
        let seen = walk
            .iter()
            .rev()
            .map(|&c| self.center(c))
            .find(|&to| sees(to))
            .unwrap_or(last);
        Some((seen, at_p))
    }

    /// Where [`FloorGrid::path_ahead`]'s walk from `p` starts, with the field's value at
    /// `p`: `p`'s cell, or where it is blocked the cell within 1 m that is cheapest
    /// counting the straight line to it.
    fn walk_start(&self, field: &[f32], p: Vec2) -> Option<((usize, usize), f32)> {
        let value = |c: (usize, usize)| field[c.1 * self.nx + c.0];
        let own = self.cell_of(p);
        if value(own).is_finite() {
            return Some((own, value(own)));
        }
        self.cells_within(own, 1.0)
            .map(|c| (c, value(c) + p.distance(self.center(c))))
            .filter(|(_, v)| v.is_finite())
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The cells of up to `cells` moves down the field from `start` (each to the
    /// neighbour with the lowest value, stopping at the goal), `start` first.
    fn walk_from(&self, field: &[f32], start: (usize, usize), cells: usize) -> Vec<(usize, usize)> {
        let value = |c: (usize, usize)| field[c.1 * self.nx + c.0];
        let mut walk = Vec::with_capacity(cells + 1);
        walk.push(start);
        let mut cell = start;
        for _ in 0..cells {
            let next = self
                .steps(cell, cell)
                .map(|(c, _)| c)
                .min_by(|a, b| value(*a).total_cmp(&value(*b)));
            match next {
                Some(c) if value(c) < value(cell) => {
                    cell = c;
                    walk.push(c);
                }
                _ => break,
            }
        }
        walk
    }

    /// The cells within `radius_m` (a square) of `cell`, on the grid.
    fn cells_within(
        &self,
        (i, j): (usize, usize),
        radius_m: f32,
    ) -> impl Iterator<Item = (usize, usize)> + '_ {
        let reach = (radius_m / CELL_M).ceil() as i64;
        (-reach..=reach).flat_map(move |dj| {
            (-reach..=reach).filter_map(move |di| {
                let (ni, nj) = (i as i64 + di, j as i64 + dj);
                let inside = ni >= 0 && nj >= 0 && ni < self.nx as i64 && nj < self.nz as i64;
                inside.then_some((ni as usize, nj as usize))
            })
        })
    }
}

#[derive(PartialEq)]
struct Open {
    f: f32,
    cell: (usize, usize),
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.cell.cmp(&self.cell))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_from_several_sources_is_the_cheapest_of_them_on_their_own_costs() {
        let grid = plan(Vec::new());
        let index = |p: Vec2| grid.cells_to_index(p);
        let (a, b) = (Vec2::new(-5.0, 0.0), Vec2::new(5.0, 0.0));
        let costs = grid.costs_to_any(&[(index(a), 0.0), (index(b), 4.0)]);
        assert_eq!(grid.cost_at(&costs, a), 0.0);
        assert_eq!(grid.cost_at(&costs, b), 4.0);
        // Midway, 5 m from each: a's 5 beats b's 4 + 5.
        let mid = grid.cost_at(&costs, Vec2::new(0.0, 0.0));
        assert!((mid - 5.0).abs() < 0.3, "{mid}");
        // 1 m from b: b's 4 + 1 beats a's 9.
        let near_b = grid.cost_at(&costs, Vec2::new(4.0, 0.0));
        assert!((near_b - 5.0).abs() < 0.3, "{near_b}");
        // One source is the one-goal field.
        let one = grid.costs_to_any(&[(index(a), 0.0)]);
        assert_eq!(
            one,
            grid.costs_to(grid.cell_center(index(a)), f32::INFINITY)
        );
        assert!(grid.costs_to_any(&[]).iter().all(|c| c.is_infinite()));
    }

    fn floor_plan(racks: Vec<Rack>) -> FloorPlan {
        FloorPlan {
            size_x_m: 20.0,
            size_z_m: 20.0,
            agv_half_m: (0.35, 0.35),
            racks,
            uav_range_m: None,
            agv_motion: None,
        }
    }

    fn plan(racks: Vec<Rack>) -> FloorGrid {
        FloorGrid::of_plan(&floor_plan(racks))
    }

    #[test]
    fn hugging_a_face_the_look_ahead_in_sight_runs_along_it_not_across_the_corner() {
        // An 8 × 2 m rack at the centre; the AGV (0.35 m half size) 0.1 m off its −Z
        // face, 0.5 m short of its +X end; the goal north of it, round that end.
        let floor = floor_plan(vec![Rack {
            name: "r".into(),
            center_m: (0.0, 0.0),
            size_m: [8.0, 2.0, 2.0],
        }]);
        let grid = FloorGrid::of_plan(&floor);
        let field = grid.costs_to(Vec2::new(3.5, 3.0), f32::INFINITY);
        let p = Vec2::new(3.5, -1.0 - 0.35 - 0.1);
        assert!(!grid.free(grid.cell_of(p)));
        let sees = |to: Vec2| floor.sees(p, to);
        let (plain, cost) = grid.path_ahead(&field, p, 6).unwrap();
        assert!(!sees(plain), "{plain}");
        let (seen, seen_cost) = grid.path_ahead_in_sight(&field, p, 6, sees).unwrap();
        assert!(sees(seen), "{seen}");
        let along = (seen - p).normalize();
        assert!(along.x > 0.9, "{along}");
        assert_eq!(seen_cost, cost);
        // Clear of the face, the same point as ever.
        let clear = Vec2::new(3.5, -2.5);
        assert_eq!(
            grid.path_ahead_in_sight(&field, clear, 6, |to| floor.sees(clear, to)),
            grid.path_ahead(&field, clear, 6)
        );
        // The line test: along the face or away from it in sight, into it, across the
        // corner or closer than it stands not; 0.1 m kept on open floor.
        assert!(floor.sees(p, p + Vec2::new(0.4, 0.0)));
        assert!(floor.sees(p, p + Vec2::new(0.0, -1.0)));
        assert!(!floor.sees(p, p + Vec2::new(0.0, 0.05)));
        assert!(!floor.sees(p, Vec2::new(4.6, -0.5)));
        let open = Vec2::new(3.5, -3.0);
        assert!(floor.sees(open, Vec2::new(3.5, -1.0 - 0.35 - 0.12)));
        assert!(!floor.sees(open, Vec2::new(3.5, -1.0 - 0.35 - 0.08)));
    }

    #[test]
    fn a_shortcut_goes_straight_on_open_floor_and_keeps_the_clearance_round_a_rack() {
        let open = plan(Vec::new());
        let (from, to) = (Vec2::new(-5.0, -5.0), Vec2::new(5.0, 2.0));
        let (path, _) = open.plan(from, to).unwrap();
        let cut = open.shortcut(&path);
        assert_eq!((cut[0], *cut.last().unwrap()), (from, to));
        // One straight stretch, resampled every cell.
        let turn = |w: &[Vec2]| (w[1] - w[0]).angle_to(w[2] - w[1]).abs();
        assert!(cut.windows(3).all(|w| turn(w) < 1e-3), "{cut:?}");
        assert!(cut.windows(2).all(|w| w[0].distance(w[1]) <= CELL_M + 1e-4));
        let length: f32 = cut.windows(2).map(|w| w[0].distance(w[1])).sum();
        assert!((length - from.distance(to)).abs() < 1e-3);
        // A rack across the line: the shortcut goes round it no closer than the A* path.
        let blocked = plan(vec![Rack {
            name: "r".into(),
            center_m: (0.0, -1.5),
            size_m: [4.0, 2.0, 4.0],
        }]);
        let (path, _) = blocked.plan(from, to).unwrap();
        let least = |p: &[Vec2]| {
            p.iter()
                .map(|q| blocked.clearance(blocked.cell_of(*q)))
                .fold(f32::INFINITY, f32::min)
        };
        let cut = blocked.shortcut(&path);
        assert!(least(&cut) >= least(&path).min(SOFT_CLEARANCE_M) - 1e-6);
        let cut_length: f32 = cut.windows(2).map(|w| w[0].distance(w[1])).sum();
        let path_length: f32 = path.windows(2).map(|w| w[0].distance(w[1])).sum();
        assert!(
            cut_length < path_length,
            "{cut_length} against {path_length}"
        );
    }
}
