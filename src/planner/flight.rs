//! The planner's flight leg in a `Free` scene: where to fly from (the staging point each
//! objective weighs, every leg timed from rest to rest), the flight's path, and its actions
//! under way (take-off, out, back over the AGV, landing). docs/environment.md, "The
//! planner's flight leg".

use super::{CRUISE_SHARE, Mover, Planner, SETTLE_M, SETTLE_MPS, brake, pursue, xz};
use crate::floor_grid::FloorGrid;
use crate::sim::Action;
use crate::sim::coalition::{RELEASE_ACTION, dock_tolerance_m};
use crate::sim::env::{CoalitionState, TargetView};
use bevy::math::Vec2;
use serde::Serialize;

/// Free flight: cruise speed as a share of the UAV's limit.
pub(super) const FLY_SHARE: f32 = 0.9;
/// Free flight: airborne time a flight costs beyond its legs (take-off, docking), seconds;
/// it keeps the planner from flights that save less than that.
pub(super) const FLIGHT_OVERHEAD_S: f32 = 1.5;
/// Free flight: the UAV starts across once its lift is this close to its flight level, m.
const TAKEOFF_MARGIN_M: f32 = 0.2;
/// Free flight: above the AGV within this distance and slower than this, it lands (m, m/s).
const LAND_ALIGN_M: f32 = 0.08;
const LAND_ALIGN_MPS: f32 = 0.1;
/// A chain's leg down to a lower target comes down within this horizontal distance of it, m.
const DESCEND_M: f32 = 0.3;

/// A flight leg: the AGV waits at `staging`, the UAV flies `path` to the target at its
/// height (and on to the chain's next targets, `then`) and back, then lands on the AGV.
#[derive(Clone, Debug)]
pub(super) struct FlightPlan {
    pub(super) target: usize,
    pub(super) staging: Vec2,
    /// The UAV's A* path at its flight level, from the staging point (or the chain's last
    /// target) to the target.
    pub(super) path: Vec<Vec2>,
    /// The lift at the target: the UAV's centre at its height.
    pub(super) lift_m: f32,
    /// The lift it flies this leg at: `lift_m`, or on a chain's leg down to a lower target
    /// the higher one's, until it is over the target.
    pub(super) cruise_lift_m: f32,
    /// On a chain's leg up to a higher target: it climbs there before it goes across.
    pub(super) climb_first: bool,
    /// A final flight chain's targets after this one.
    pub(super) then: Vec<ChainLeg>,
    /// The paths of the chain's legs flown so far, for the way home.
    pub(super) flown: Vec<Vec2>,
    /// Whether the UAV has set off.
    pub(super) launched: bool,
    /// With [`Planner::coarse_hands`]: whether it has begun to come down over the AGV.
    pub(super) landing: bool,
}

/// One leg of a final flight chain after its first: from the last target to `target`.
#[derive(Clone, Debug)]
pub(super) struct ChainLeg {
    pub(super) target: usize,
    /// At the flight level of the higher of the two targets.
    pub(super) path: Vec<Vec2>,
    pub(super) lift_m: f32,
}

impl FlightPlan {
    /// A flight to `target` from `staging` along `path` at `lift_m`, not yet set off.
    fn new(target: usize, staging: Vec2, path: Vec<Vec2>, lift_m: f32) -> Self {
        FlightPlan {
            target,
            staging,
            path,
            lift_m,
            cruise_lift_m: lift_m,
            climb_first: false,
            then: Vec::new(),
            flown: Vec::new(),
            launched: false,
            landing: false,
        }
    }

    /// On the pick-up of its target, the chain's next leg (`false` where none is left).
    fn next_leg(&mut self) -> bool {
        if self.then.is_empty() {
            return false;
        }
        let leg = self.then.remove(0);
        self.flown.extend(self.path.iter().rev());
        self.climb_first = leg.lift_m > self.lift_m;
        self.cruise_lift_m = leg.lift_m.max(self.lift_m);
        (self.target, self.path, self.lift_m) = (leg.target, leg.path, leg.lift_m);
        true
    }
}

/// What the planner weighs a flight leg by, in a `Free` scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlightObjective {
    /// The return: fly where the flight's airborne cost is less than the driving it saves
    /// (the task's own objective; the default).
    #[default]
    Return,
    /// The time: fly where the flight is quicker than the driving it saves.
    Steps,
    /// Fly to every high target in range, from the first point of the AGV's path in range.
    Always,
}

impl Planner {
    /// The flight's action while one is under way: take-off at the staging point, out
    /// along its path, back over the AGV, landing. `None` when the AGV should drive.
    pub(super) fn act_in_flight(
        &mut self,
        state: &CoalitionState,
        targets: &[TargetView],
    ) -> Option<Action> {
        if self.flight.is_none() && !state.uav_carried {
            // Off the AGV with no flight of its own (noise flew it off): home, and land.
            let mut stray = FlightPlan::new(
                usize::MAX,
                xz(state.agv_position),
                vec![xz(state.uav_position)],
                state.uav_lift_m,
            );
            stray.launched = true;
            self.flight = Some(stray);
        }
        let coarse = self.coarse_hands;
        let flight = self.flight.as_mut()?;
        let scene = &self.scene;
        let (agv, agv_vel) = (xz(state.agv_position), xz(state.agv_velocity));
        let (uav, uav_vel) = (xz(state.uav_position), state.uav_horizontal_velocity_mps);
        let (lift, lift_speed) = (state.uav_lift_m, state.uav_vertical_speed_mps);
        // A stray flight (no target of its own) only goes home.
        let collected = targets.get(flight.target).is_none_or(|t| t.collected);
        let uav_mover = Mover {
            max_speed_mps: scene.uav.max_speed_mps,
            max_accel_mps2: scene.uav.max_accel_mps2,
            drag_per_s: 0.0,
            cruise_share: FLY_SHARE,
        };
        if state.uav_carried {
            if collected {
                // Back on the AGV with the target: the flight is over.
                self.flight = None;
                return None;
            }
            let flight = self.flight.as_ref()?;
            let at_staging =
                agv.distance(flight.staging) < SETTLE_M && agv_vel.length() < SETTLE_MPS;
            if !at_staging {
                return None;
            }
            let mut a = brake(
                scene,
                agv_vel - (flight.staging - agv),
                lift,
                lift_speed,
                flight.lift_m,
            );
            if lift >= flight.lift_m - TAKEOFF_MARGIN_M {
                let goal = *flight.path.last().unwrap_or(&uav);
                // Setting off takes a deliberate command (`RELEASE_ACTION`): at least that
                // large, in the direction pursuit asks for.
                let h = Vec2::from(pursue(&flight.path, uav, uav_vel, goal, &uav_mover));
                let h = h.normalize_or_zero() * h.length().max(RELEASE_ACTION);
                [a[3], a[4]] = [h.x.clamp(-1.0, 1.0), h.y.clamp(-1.0, 1.0)];
                if let Some(f) = self.flight.as_mut().filter(|f| !f.launched) {
                    f.launched = true;
                    self.flights += 1;
                }
            }
            return Some(a);
        }
        // Flying: the AGV waits (its action is ignored), the UAV goes out (on along a
        // chain), then home.
        let collected = collected && !flight.next_leg();
        let home: Vec<Vec2>;
        let (path, goal, lift_goal): (&[Vec2], Vec2, f32) = if collected {
            home = (flight.path.iter().rev())
                .chain(flight.flown.iter().rev())
                .copied()
                .chain([agv])
                .collect();
            let over_agv = if coarse {
                flight.landing |= uav.distance(agv) < 0.5 * dock_tolerance_m(scene);
                flight.landing
            } else {
                uav.distance(agv) < LAND_ALIGN_M && uav_vel.length() < LAND_ALIGN_MPS
            };
            (
                &home,
                agv,
                if over_agv { 0.0 } else { flight.cruise_lift_m },
            )
        } else {
            let goal = *flight.path.last().unwrap_or(&uav);
            let over = uav.distance(goal) < DESCEND_M;
            flight.climb_first &= lift < flight.cruise_lift_m - TAKEOFF_MARGIN_M;
            let lift_goal = if over {
                flight.lift_m
            } else {
                flight.cruise_lift_m
            };
            (&flight.path, goal, lift_goal)
        };
        let mut a = brake(scene, Vec2::ZERO, lift, lift_speed, lift_goal);
        [a[0], a[1]] = [0.0, 0.0];
        [a[3], a[4]] = if flight.climb_first {
            // Up to the next target's level first: hold still across.
            pursue(&[uav], uav, uav_vel, uav, &uav_mover)
        } else {
            pursue(path, uav, uav_vel, goal, &uav_mover)
        };
        Some(a)
    }

    /// In a `Free` scene, the cheapest way to a high target: a flight from a floor point
    /// within range (the AGV drives there, the UAV flies the rest and back), when its
    /// expected cost beats driving below the target, and always for a target on a rack's
    /// top. Costs are the scene's step penalties over the time each leg takes: the drive
    /// at cruise speed over its path length, the flight at cruise speed with a start and a
    /// stop per leg, the climb to the target's height (and, flying out and back, the way
    /// down), which a tethered UAV climbs too while the AGV arrives.
    /// Where the order ends with a final flight chain ([`super::chain`]) that begins at
    /// this target, the flight takes the chain's targets in turn from its staging point.
    pub(super) fn plan_flight(
        &mut self,
        index: usize,
        targets: &[TargetView],
    ) -> Option<FlightPlan> {
        let range = self.scene.uav.mode.range_m()?;
        let target = &targets[index];
        let goal = xz(target.center);
        // No AGV stands below a target on a rack's top: fly, whatever it costs.
        let must_fly = self.ground_goal(target) != goal;
        let level = self.flight_grid(self.flight_bottom_m(target));
        let lift_m = self.lift_to(target);
        let chain = self
            .chain
            .clone()
            .filter(|c| c.targets.len() > 1 && c.targets == self.order);
        let staging = if let Some(chain) = &chain {
            chain.staging
        } else if self.flight_objective == FlightObjective::Always {
            self.first_staging_in_range(level, goal, range)?
        } else {
            self.cheapest_staging(level, goal, range, lift_m, must_fly)?
        };
        let grid = &self.flight_grids[level].1;
        let (path, _) = grid.plan(staging, goal)?;
        let path = grid.shortcut(&path);
        let from = *self.path.first()?;
        self.path = self
            .grid
            .plan(from, staging)
            .map_or_else(|| vec![from, staging], |p| p.0);
        let mut plan = FlightPlan::new(index, staging, path, lift_m);
        if let Some(chain) = chain {
            plan.then = chain
                .targets
                .windows(2)
                .map(|w| self.chain_leg(&targets[w[0]], w[1], &targets[w[1]]))
                .collect();
        }
        Some(plan)
    }

    /// A chain's leg from target `from` to `to` (scene index `index`): the path at the
    /// flight level of the higher of the two, straight where no path is found.
    fn chain_leg(&mut self, from: &TargetView, index: usize, to: &TargetView) -> ChainLeg {
        let bottom = self.flight_bottom_m(from).max(self.flight_bottom_m(to));
        let level = self.flight_grid(bottom);
        let (a, b) = (xz(from.center), xz(to.center));
        let grid = &self.flight_grids[level].1;
        let path = grid
            .plan(a, b)
            .map_or_else(|| vec![a, b], |(path, _)| grid.shortcut(&path));
        ChainLeg {
            target: index,
            path,
            lift_m: self.lift_to(to),
        }
    }

    /// The bottom of the UAV's box with its centre at `target`'s height.
    fn flight_bottom_m(&self, target: &TargetView) -> f32 {
        target.center.y - self.scene.uav.half_extents_m[1]
    }

    /// The UAV's lift with its centre at `target`'s height.
    fn lift_to(&self, target: &TargetView) -> f32 {
        target.center.y - self.scene.uav_docked_center_m()
    }

    /// `FlightObjective::Always`: the first point of the AGV's path within range of the
    /// target by air.
    fn first_staging_in_range(&self, level: usize, goal: Vec2, range: f32) -> Option<Vec2> {
        let grid = &self.flight_grids[level].1;
        let costs = grid.costs_to(goal, range);
        self.path
            .iter()
            .copied()
            .find(|p| grid.cost_at(&costs, *p).is_finite() && p.distance(goal) <= range)
    }

    /// The floor point whose drive there and flight out (and back, unless it is the last
    /// target) cost least, where that beats driving below the target (`None`: drive), or
    /// wherever a rack's target (`must_fly`) is in range.
    fn cheapest_staging(
        &self,
        level: usize,
        goal: Vec2,
        range: f32,
        lift_m: f32,
        must_fly: bool,
    ) -> Option<Vec2> {
        let scene = &self.scene;
        let hz = scene.physics.step_hz;
        let agv_per_s = scene.rewards.agv_step.abs() * hz;
        let uav_per_s = scene.rewards.uav_airborne_step.abs() * hz;
        let (fly_mps, uav_accel) = (
            FLY_SHARE * scene.uav.max_speed_mps,
            scene.uav.max_accel_mps2,
        );
        let drive_mps = CRUISE_SHARE * scene.agv.max_speed_mps;
        let legs = if self.order.len() <= 1 { 1.0 } else { 2.0 };
        let climb_s = rest_to_rest_s(lift_m, scene.uav.max_speed_mps, uav_accel);
        let from = *self.path.first()?;
        let below = *self.path.last()?;
        let drive_lengths = self.grid.lengths_to(from);
        // Driving below it: the way there, then the climb (the AGV waits for the rest of
        // it); the tethered UAV is airborne up and back down.
        let drive_s = self.grid.length_at(&drive_lengths, below, from) / drive_mps + climb_s;
        let grid = &self.flight_grids[level].1;
        let flight_costs = grid.costs_to(goal, range);
        let mut best: Option<(f32, usize)> = None;
        for q in 0..grid.cells() {
            let (flight, to_staging) = (flight_costs[q], drive_lengths[q]);
            if !(flight.is_finite() && to_staging.is_finite()) {
                continue;
            }
            let staging = grid.cell_center(q);
            if staging.distance(goal) > range {
                continue;
            }
            // Out (and back), each leg from rest to rest, the climb, the way down after a
            // flight out and back, and the take-off and docking.
            let fly_s = legs * (flight / fly_mps + fly_mps / uav_accel)
                + climb_s * legs
                + FLIGHT_OVERHEAD_S;
            let drive_there_s = to_staging / drive_mps;
            let saved_s = drive_s - drive_there_s - fly_s;
            // `Steps` weighs time alone (`Always` never comes here).
            let gain = if self.flight_objective == FlightObjective::Return {
                agv_per_s * saved_s + uav_per_s * (2.0 * climb_s - fly_s)
            } else {
                saved_s
            };
            if (gain > 0.0 || must_fly) && best.is_none_or(|(best_gain, _)| gain > best_gain) {
                best = Some((gain, q));
            }
        }
        best.map(|(_, q)| grid.cell_center(q))
    }

    /// The index in `flight_grids` of the free UAV's grid at the flight level `bottom_m`,
    /// built once per level.
    pub(super) fn flight_grid(&mut self, bottom_m: f32) -> usize {
        let found = self.flight_grids.iter().position(|(b, _)| *b == bottom_m);
        found.unwrap_or_else(|| {
            let grid = FloorGrid::at_altitude(&self.scene, bottom_m);
            self.flight_grids.push((bottom_m, grid));
            self.flight_grids.len() - 1
        })
    }
}

/// Seconds to cover `distance` from rest to rest at top speed `speed` and acceleration
/// `accel` (a triangle profile where it is too short to reach the top speed).
pub(super) fn rest_to_rest_s(distance: f32, speed: f32, accel: f32) -> f32 {
    if distance * accel >= speed * speed {
        distance / speed + speed / accel
    } else {
        2.0 * (distance / accel).sqrt()
    }
}
