//! What flights add to a visiting order's cost in a `Free` scene with targets on rack tops
//! (only a flight reaches them), and the order's final flight chain: its last rack targets
//! taken in one flight from a floor point in range of them all, so the episode ends in the
//! air instead of with a landing between them. docs/environment.md, "The planner's flight
//! leg".

use super::flight::{FLIGHT_OVERHEAD_S, FLY_SHARE, rest_to_rest_s};
use super::{CRUISE_SHARE, xz};
use crate::floor_grid::FloorGrid;
use crate::scene::Scene;
use crate::sim::env::TargetView;
use bevy::math::Vec2;

/// The staging point keeps this far inside the UAV's range of each chain target, metres,
/// so a path that bends on the way is not held back by the range.
const RANGE_MARGIN_M: f32 = 0.5;

/// The order's last targets, each on a rack's top, taken in one flight from `staging`.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct FlightChain {
    /// Scene indices, in the order the UAV flies to them.
    pub(super) targets: Vec<usize>,
    pub(super) staging: Vec2,
}

/// The flights' share of an order's cost, in the A* cost units of the drive (a metre of
/// open floor costs 1): a rack target's flight costs its seconds (timed as the planner
/// times a flight leg) at the airborne and waiting AGV's step costs, against a driven
/// metre's.
pub(super) struct OrderFlights {
    /// Per target left: whether only a flight reaches it.
    must_fly: Vec<bool>,
    /// Per target left: its floor point and its lift (the UAV's centre at its height).
    centers: Vec<Vec2>,
    lifts: Vec<f32>,
    /// Per target left: the AGV's floor point below it ([`super::Planner::ground_goal`]).
    points: Vec<Vec2>,
    /// The drive's cost from every floor cell to the start (`n`) and to each target the
    /// order may come from to a chain.
    drive_from: Vec<Vec<f32>>,
    range_m: f32,
    /// A second airborne (the AGV waiting), in driven metres.
    airborne_s: f32,
    /// The UAV's cruise speed, top speed and acceleration.
    fly_mps: f32,
    top_mps: f32,
    accel_mps2: f32,
}

impl OrderFlights {
    /// `None` in a tethered scene, or where no target in `left` stands on a rack's top:
    /// the order is then the drive's alone.
    pub(super) fn new(
        scene: &Scene,
        grid: &FloorGrid,
        left: &[TargetView],
        points: &[Vec2],
        start: Vec2,
    ) -> Option<Self> {
        let range_m = scene.uav.mode.range_m()?;
        let must_fly: Vec<bool> = left
            .iter()
            .zip(points)
            .map(|(t, p)| *p != xz(t.center))
            .collect();
        if !must_fly.contains(&true) {
            return None;
        }
        let hz = scene.physics.step_hz;
        let agv_per_s = scene.rewards.agv_step.abs() * hz;
        let airborne_per_s = scene.rewards.uav_airborne_step.abs() * hz + agv_per_s;
        let drive_m = agv_per_s / (CRUISE_SHARE * scene.agv.max_speed_mps);
        let drive_from = points
            .iter()
            .chain([&start])
            .map(|p| grid.costs_to(*p, f32::INFINITY))
            .collect();
        Some(OrderFlights {
            must_fly,
            centers: left.iter().map(|t| xz(t.center)).collect(),
            lifts: left
                .iter()
                .map(|t| t.center.y - scene.uav_docked_center_m())
                .collect(),
            points: points.to_vec(),
            drive_from,
            range_m,
            airborne_s: airborne_per_s / drive_m,
            fly_mps: FLY_SHARE * scene.uav.max_speed_mps,
            top_mps: scene.uav.max_speed_mps,
            accel_mps2: scene.uav.max_accel_mps2,
        })
    }

    /// The cost of visiting the targets in `order` (indices into `left`), given the drive
    /// from the start to each (`from_start`) and between two (`pair`): the drive, a flight
    /// out and back from below each rack target, except that the order's last rack targets
    /// may be one chain, flown to from the cheapest floor point in range of them all (the
    /// drive there, the flight out). The chain is returned where it is cheaper.
    pub(super) fn order_cost(
        &self,
        grid: &FloorGrid,
        order: &[usize],
        from_start: &[f32],
        pair: &dyn Fn(usize, usize) -> f32,
    ) -> (f32, Option<(usize, Vec2)>) {
        let n = order.len();
        let chained_from = order
            .iter()
            .rposition(|&i| !self.must_fly[i])
            .map_or(0, |p| p + 1);
        let separate = |upto: usize| {
            (0..upto)
                .map(|k| {
                    let i = order[k];
                    let drive = if k == 0 {
                        from_start[i]
                    } else {
                        pair(order[k - 1], i)
                    };
                    let flight = if self.must_fly[i] {
                        self.round_trip(i)
                    } else {
                        0.0
                    };
                    drive + flight
                })
                .sum::<f32>()
        };
        // Each suffix of rack targets may be the chain (the longest that is in range of
        // one floor cell, or a shorter one where it costs less); or none.
        let mut best = (separate(n), None);
        for from in chained_from..n {
            let after = from.checked_sub(1).map(|k| order[k]);
            if let Some((cost, staging)) = self.chain_cost(grid, &order[from..], after) {
                let total = separate(from) + cost;
                if total <= best.0 {
                    best = (total, Some((from, staging)));
                }
            }
        }
        best
    }

    /// A flight out and back from below target `i`: as the planner times a flight leg
    /// ([`super::flight`]), each way from rest to rest, the climb both ways, the take-off
    /// and docking.
    fn round_trip(&self, i: usize) -> f32 {
        let way =
            self.across_s(self.points[i].distance(self.centers[i])) + self.climb_s(self.lifts[i]);
        self.airborne_s * (2.0 * way + FLIGHT_OVERHEAD_S)
    }

    /// Seconds across `distance` metres from rest to rest, at cruise speed.
    fn across_s(&self, distance: f32) -> f32 {
        distance / self.fly_mps + self.fly_mps / self.accel_mps2
    }

    /// Seconds up or down `height` metres from rest to rest.
    fn climb_s(&self, height: f32) -> f32 {
        rest_to_rest_s(height, self.top_mps, self.accel_mps2)
    }

    /// The cheapest drive from `after` (the floor target before the chain, or the start)
    /// to a floor cell in range of every target of `chain`, and the flight from there to
    /// each in turn: `None` where no cell is in range of them all.
    fn chain_cost(
        &self,
        grid: &FloorGrid,
        chain: &[usize],
        after: Option<usize>,
    ) -> Option<(f32, Vec2)> {
        let drive = &self.drive_from[after.unwrap_or(self.points.len())];
        let first = chain[0];
        let mut air_s = self.climb_s(self.lifts[first]) + FLIGHT_OVERHEAD_S;
        for w in chain.windows(2) {
            air_s += self.across_s(self.centers[w[0]].distance(self.centers[w[1]]))
                + self.climb_s((self.lifts[w[0]] - self.lifts[w[1]]).abs());
        }
        let air = self.airborne_s * air_s;
        let reach = self.range_m - RANGE_MARGIN_M;
        let mut best: Option<(f32, Vec2)> = None;
        for (q, cost) in drive.iter().enumerate() {
            if !cost.is_finite() {
                continue;
            }
            let staging = grid.cell_center(q);
            if chain
                .iter()
                .any(|&i| staging.distance(self.centers[i]) > reach)
            {
                continue;
            }
            let cost =
                cost + self.airborne_s * self.across_s(staging.distance(self.centers[first]));
            if best.is_none_or(|(b, _)| cost < b) {
                best = Some((cost, staging));
            }
        }
        best.map(|(cost, staging)| (cost + air, staging))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::floor_grid::FloorPlan;

    /// An open 20 × 20 m floor; a floor target at index 0, two rack targets (1, 2) at
    /// ±4 m, lifts 4 and 6 m, their floor points 1 m off; the UAV at 2 m/s, 3 m/s².
    fn setup(range_m: f32) -> (FloorGrid, OrderFlights) {
        let grid = FloorGrid::of_plan(&FloorPlan {
            size_x_m: 20.0,
            size_z_m: 20.0,
            agv_half_m: (0.35, 0.35),
            racks: Vec::new(),
            uav_range_m: Some(range_m),
            agv_motion: None,
        });
        let centers = vec![
            Vec2::new(0.0, -6.0),
            Vec2::new(-4.0, 0.0),
            Vec2::new(4.0, 0.0),
        ];
        let points = vec![centers[0], Vec2::new(-4.0, -1.0), Vec2::new(4.0, -1.0)];
        let start = Vec2::new(0.0, -8.0);
        let flights = OrderFlights {
            must_fly: vec![false, true, true],
            drive_from: [points[0], points[1], points[2], start]
                .iter()
                .map(|p| grid.costs_to(*p, f32::INFINITY))
                .collect(),
            centers,
            lifts: vec![0.0, 4.0, 6.0],
            points,
            range_m,
            airborne_s: 10.0,
            fly_mps: 1.8,
            top_mps: 2.0,
            accel_mps2: 3.0,
        };
        (grid, flights)
    }

    #[test]
    fn a_round_trip_is_timed_each_way_from_rest_to_rest_with_its_climb_and_overhead() {
        let (_, f) = setup(12.0);
        // Across 1 m: 1/1.8 + 1.8/3 s; up 4 m at 2 m/s, 3 m/s²: 4/2 + 2/3 s; twice, + 1.5.
        let way = (1.0 / 1.8 + 0.6) + (2.0 + 2.0 / 3.0);
        assert!((f.round_trip(1) - 10.0 * (2.0 * way + 1.5)).abs() < 1e-3);
    }

    #[test]
    fn the_chain_flies_from_a_cell_in_range_of_both_and_wins_where_it_is_cheaper() {
        let (grid, f) = setup(12.0);
        let (cost, staging) = f.chain_cost(&grid, &[1, 2], Some(0)).unwrap();
        for c in &f.centers[1..] {
            assert!(staging.distance(*c) <= 12.0 - RANGE_MARGIN_M);
        }
        // The flight alone: up 4 m, across 8 m to the second, up 2 m more, the overhead.
        let air =
            10.0 * ((2.0 + 2.0 / 3.0) + (8.0 / 1.8 + 0.6) + 2.0 * (2.0f32 / 3.0).sqrt() + 1.5);
        assert!(cost > air, "{cost} vs {air}");
        let from_start = [2.0, 8.2, 8.2];
        let pair = |i: usize, j: usize| if i == 0 || j == 0 { 6.1 } else { 8.0 };
        let (total, chain) = f.order_cost(&grid, &[0, 1, 2], &from_start, &pair);
        assert_eq!(
            chain.map(|c| c.0),
            Some(1),
            "the chain after the floor target"
        );
        let separate = 2.0 + 6.1 + f.round_trip(1) + 8.0 + f.round_trip(2);
        assert!(total < separate, "{total} vs {separate}");
    }

    #[test]
    fn no_chain_where_no_floor_cell_is_in_range_of_both() {
        let (grid, f) = setup(4.5);
        // 8 m apart, 4 m of reach each: no cell lies within it of both.
        assert_eq!(f.chain_cost(&grid, &[1, 2], Some(0)), None);
        let from_start = [2.0, 8.2, 8.2];
        let pair = |i: usize, j: usize| if i == 0 || j == 0 { 6.1 } else { 8.0 };
        let (_, chain) = f.order_cost(&grid, &[0, 1, 2], &from_start, &pair);
        assert_eq!(
            chain.map(|c| c.0),
            Some(2),
            "the last rack target alone, one way"
        );
    }
}
