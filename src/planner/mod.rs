//! The scripted expert: A* on a floor grid around the racks to below each target, in the
//! cheapest order, then the UAV lifts to the target and comes back down while the AGV drives
//! on. It makes demonstrations headlessly (`agvuav expert`) and gives the reference cost a
//! learned policy is compared with. It reads the true target positions (privileged).
//! [`run`] drives it over episodes and writes demos (with [`dagger`] and [`team_writer`]);
//! [`flight`] is its flight leg in a `Free` scene.

mod chain;
pub mod dagger;
mod flight;
pub mod run;
mod team_writer;

use chain::{FlightChain, OrderFlights};
pub use dagger::{DAGGER_SOURCE, Dagger};
pub use flight::FlightObjective;
use flight::FlightPlan;
pub use run::{ExpertRun, ExpertStats, KEYBOARD_PLANNER_SOURCE, run_expert};

use crate::floor_grid::FloorGrid;
use crate::scene::Scene;
use crate::sim::Action;
use crate::sim::env::{Env, TargetView};
use bevy::math::{Vec2, Vec3};
use std::sync::Arc;

/// Pure-pursuit look-ahead along the path, metres.
const LOOKAHEAD_M: f32 = 1.0;
/// Cruise speed as a share of the AGV's limit.
const CRUISE_SHARE: f32 = 0.85;
/// Speed through sharp turns, m/s.
const TURN_SPEED_MPS: f32 = 1.2;
/// Braking used to plan the approach, as a share of the AGV's acceleration.
const BRAKE_SHARE: f32 = 0.5;
/// Velocity-tracking gain, 1/s.
const VELOCITY_GAIN: f32 = 4.0;
/// Within this horizontal distance of a high target the UAV climbs to its height while
/// the AGV arrives, metres.
const LIFT_RADIUS_M: f32 = 2.0;
/// Farther than this from its path (pushed off it, or under DAgger, where a policy drives),
/// the expert chooses its order again from where the AGV is and plans a new path, metres.
const REPLAN_M: f32 = 1.0;
/// Below a target: close enough to lift, metres and m/s.
const SETTLE_M: f32 = 0.15;
const SETTLE_MPS: f32 = 0.15;
/// The expert's controller for one coalition of one env.
pub struct Planner {
    scene: Arc<Scene>,
    grid: FloorGrid,
    /// The coalition it drives.
    coalition: usize,
    /// The targets it may visit (scene indices); `None`: all of them.
    assigned: Option<Vec<usize>>,
    /// Targets left to visit, in order (scene indices).
    order: Vec<usize>,
    path: Vec<Vec2>,
    path_target: Option<usize>,
    /// In a `Free` scene: the free UAV's grid per flight level (its box's bottom, metres).
    flight_grids: Vec<(f32, FloorGrid)>,
    /// In a `Free` scene: the flight planned or under way for the current target.
    flight: Option<FlightPlan>,
    /// In a `Free` scene: the order's final flight chain, where it ends with one.
    chain: Option<FlightChain>,
    /// In a `Free` scene: what a flight leg is weighed by.
    pub flight_objective: FlightObjective,
    /// Flights flown (taken off for a target), for reports.
    pub flights: u64,
    /// Each target floor point seen lately with its [`FloorGrid::ground_goal`], which for
    /// a target on a rack's top scans the grid: asked at every decision, found once.
    grounds: Vec<(Vec2, Vec2)>,
    /// Its choices go through a person's keys ([`crate::keyboard_hands::KeyboardHands`]:
    /// −1 / 0 / +1, each held ≥ 0.2 s), which cannot trim the UAV's speed below 0.6 m/s
    /// (3 m/s² for 0.2 s) to the [`LAND_ALIGN_MPS`] a landing otherwise waits for. Set,
    /// the UAV comes down once within half the dock tolerance of its AGV, whatever its
    /// speed, and keeps coming down while it aligns; it docks when it passes within the
    /// tolerance at the docked height.
    pub coarse_hands: bool,
}

/// How a vehicle is steered along a path: its limits and the share of its top speed to
/// cruise at.
struct Mover {
    max_speed_mps: f32,
    max_accel_mps2: f32,
    drag_per_s: f32,
    cruise_share: f32,
}

impl Planner {
    pub fn new(scene: Arc<Scene>) -> Self {
        let grid = FloorGrid::new(&scene);
        Planner {
            scene,
            grid,
            coalition: 0,
            assigned: None,
            order: Vec::new(),
            path: Vec::new(),
            path_target: None,
            flight_grids: Vec::new(),
            flight: None,
            chain: None,
            flight_objective: FlightObjective::default(),
            flights: 0,
            grounds: Vec::new(),
            coarse_hands: false,
        }
    }

    /// One expert per coalition of `scene`, in coalition order (see [`Planner::begin_team`]).
    pub fn team(scene: Arc<Scene>) -> Vec<Planner> {
        (0..scene.coalition_count())
            .map(|i| Planner {
                coalition: i,
                ..Planner::new(scene.clone())
            })
            .collect()
    }

    /// Plans the visiting order for the episode that `env` just started: the permutation
    /// of targets with the cheapest sum of A* path costs.
    pub fn begin_episode(&mut self, env: &mut Env) {
        self.plan_order(env);
    }

    /// [`Planner::begin_episode`] for a team from [`Planner::team`]: each target is first
    /// given to the coalition with the cheapest A* path to it (ties to the lower index),
    /// then each coalition plans its own order over its share. The planner treats the
    /// other coalitions as absent: it does not steer round them.
    pub fn begin_team(team: &mut [Planner], env: &mut Env) {
        if let [alone] = team {
            alone.begin_episode(env);
            return;
        }
        let targets = env.targets();
        let starts: Vec<Vec2> = (0..team.len())
            .map(|i| xz(env.state_of(i).agv_position))
            .collect();
        let mut shares = vec![Vec::new(); team.len()];
        for (t, target) in targets.iter().enumerate() {
            let below = team[0].ground_goal(target);
            let cost = |start: Vec2| {
                team[0]
                    .grid
                    .plan(start, below)
                    .map_or(f32::INFINITY, |p| p.1)
            };
            let best = (0..team.len())
                .min_by(|&a, &b| cost(starts[a]).total_cmp(&cost(starts[b])))
                .unwrap_or(0);
            shares[best].push(t);
        }
        for (expert, share) in team.iter_mut().zip(shares) {
            expert.assigned = Some(share);
            expert.plan_order(env);
        }
    }

    /// Every coalition's action for `env`'s current state.
    pub fn act_team(team: &mut [Planner], env: &mut Env) -> Vec<Action> {
        team.iter_mut().map(|e| e.act(env)).collect()
    }

    /// The cheapest order (sum of A* path costs) over the targets not yet collected,
    /// starting where the AGV is; the path to the first is planned on the next action.
    fn plan_order(&mut self, env: &mut Env) {
        let targets = env.targets();
        let start = xz(env.state_of(self.coalition).agv_position);
        let mine = |i: &usize| self.assigned.as_ref().is_none_or(|a| a.contains(i));
        let left: Vec<usize> = (0..targets.len())
            .filter(|&i| !targets[i].collected)
            .filter(mine)
            .collect();
        let points: Vec<Vec2> = left
            .iter()
            .map(|&i| self.ground_goal(&targets[i]))
            .collect();
        let n = points.len();
        if n == 0 {
            self.chain = None;
            self.order.clear();
            self.path.clear();
            self.path_target = None;
            return;
        }
        let cost = |a: Vec2, b: Vec2| self.grid.plan(a, b).map_or(f32::INFINITY, |p| p.1);
        let from_start: Vec<f32> = points.iter().map(|p| cost(start, *p)).collect();
        let between: Vec<Vec<f32>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        if i < j {
                            cost(points[i], points[j])
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect();
        let pair = |i: usize, j: usize| if i < j { between[i][j] } else { between[j][i] };
        let views: Vec<TargetView> = left.iter().map(|&i| targets[i]).collect();
        let flights = OrderFlights::new(&self.scene, &self.grid, &views, &points, start);
        let mut best = (f32::INFINITY, (0..n).collect::<Vec<_>>(), None);
        for order in permutations(n) {
            let (total, chain) = match &flights {
                Some(flights) => flights.order_cost(&self.grid, &order, &from_start, &pair),
                None => {
                    let mut total = from_start[order[0]];
                    for w in order.windows(2) {
                        total += pair(w[0], w[1]);
                    }
                    (total, None)
                }
            };
            if total < best.0 {
                best = (total, order, chain);
            }
        }
        self.chain = best.2.map(|(from, staging)| FlightChain {
            targets: best.1[from..].iter().map(|&i| left[i]).collect(),
            staging,
        });
        self.order = best.1.into_iter().map(|i| left[i]).collect();
        self.path.clear();
        self.path_target = None;
        self.flight = None;
    }

    /// Where the AGV goes to be below `target`: its floor point, or for one on a rack's
    /// top the free floor nearest to it ([`FloorGrid::ground_goal`]).
    fn ground_goal(&mut self, target: &TargetView) -> Vec2 {
        let at = xz(target.center);
        if let Some(&(_, below)) = self.grounds.iter().find(|(p, _)| *p == at) {
            return below;
        }
        if self.grounds.len() >= 16 {
            self.grounds.clear();
        }
        let below = self.grid.ground_goal(at).unwrap_or(at);
        self.grounds.push((at, below));
        below
    }

    /// Why the planner cannot finish an episode of `scene`, if it cannot: a target on a
    /// rack's top (no AGV stands below it) in a scene whose UAV is tethered.
    pub fn cannot_finish(scene: &Scene) -> Option<String> {
        if !scene.uav.mode.is_tethered() {
            return None;
        }
        let target = scene
            .targets
            .iter()
            .find(|t| t.placement.rack().is_some())?;
        Some(format!(
            "the planner cannot finish {:?}: target {:?} stands on rack {:?}, where no AGV can stand below it, and a tethered UAV only lifts straight up from its AGV (uav.mode: Free(range_m: …) lets it fly there)",
            scene.name,
            target.name,
            target.placement.rack().unwrap_or_default()
        ))
    }

    /// Distance from `pos` to the nearest point of the current path (infinite without one).
    fn off_path(&self, pos: Vec2) -> f32 {
        self.path
            .iter()
            .map(|p| p.distance(pos))
            .fold(f32::INFINITY, f32::min)
    }

    /// The action of its coalition for `env`'s current state.
    pub fn act(&mut self, env: &mut Env) -> Action {
        let targets = env.targets();
        self.order.retain(|&i| !targets[i].collected);
        let state = env.state_of(self.coalition);
        if let Some(action) = self.act_in_flight(&state, &targets) {
            return action;
        }
        let (pos, vel) = (xz(state.agv_position), xz(state.agv_velocity));
        let Some(&next) = self.order.first() else {
            return brake(
                &self.scene,
                vel,
                state.uav_lift_m,
                state.uav_vertical_speed_mps,
                0.0,
            );
        };
        let next = if self.path_target == Some(next) && self.off_path(pos) > REPLAN_M {
            self.plan_order(env);
            self.order[0]
        } else {
            next
        };
        let target = targets[next];
        let needs_uav = target.center.y - target.radius_m >= self.scene.agv_top_m();
        let below = self.ground_goal(&target);
        if self.path_target != Some(next) {
            self.path = self
                .grid
                .plan(pos, below)
                .map_or_else(|| vec![pos, below], |p| p.0);
            self.path_target = Some(next);
            self.flight = if needs_uav {
                self.plan_flight(next, &targets)
            } else {
                None
            };
        }
        // With a flight planned the AGV drives to its staging point, else below the target.
        let goal = self.flight.as_ref().map_or(below, |f| f.staging);
        let settled = pos.distance(goal) < SETTLE_M && vel.length() < SETTLE_MPS;
        if needs_uav && settled {
            // Below the target: hold the AGV, lift the UAV's centre to the target's height.
            let lift_goal = target.center.y - self.scene.uav_docked_center_m();
            return brake(
                &self.scene,
                vel - (goal - pos),
                state.uav_lift_m,
                state.uav_vertical_speed_mps,
                lift_goal,
            );
        }
        let [ax, az] = self.follow(pos, vel, goal);
        // Near a high target the UAV already climbs to its height while the AGV arrives
        // (a smooth, imitable rule); elsewhere it rides docked.
        let lift_goal = if needs_uav && pos.distance(goal) < LIFT_RADIUS_M {
            target.center.y - self.scene.uav_docked_center_m()
        } else {
            0.0
        };
        let ay = brake(
            &self.scene,
            Vec2::ZERO,
            state.uav_lift_m,
            state.uav_vertical_speed_mps,
            lift_goal,
        )[2];
        [ax, az, ay, 0.0, 0.0]
    }

    /// Pure pursuit along the AGV's path (see [`pursue`]).
    fn follow(&self, pos: Vec2, vel: Vec2, goal: Vec2) -> [f32; 2] {
        let agv = &self.scene.agv;
        let mover = Mover {
            max_speed_mps: agv.max_speed_mps,
            max_accel_mps2: agv.max_accel_mps2,
            drag_per_s: agv.drag_per_s,
            cruise_share: CRUISE_SHARE,
        };
        pursue(&self.path, pos, vel, goal, &mover)
    }
}

/// Pure pursuit along `path` with a speed profile: cruise, slow for sharp turns, brake to
/// stop at `goal`; the horizontal action, in [−1, 1].
fn pursue(path: &[Vec2], pos: Vec2, vel: Vec2, goal: Vec2, mover: &Mover) -> [f32; 2] {
    if path.is_empty() {
        return [0.0, 0.0];
    }
    // Closest path point, then the point LOOKAHEAD_M further along.
    let closest = (0..path.len())
        .min_by(|&a, &b| path[a].distance(pos).total_cmp(&path[b].distance(pos)))
        .unwrap_or(0);
    let rest = &path[closest..];
    let mut ahead = goal;
    let mut along = 0.0;
    for w in rest.windows(2) {
        along += w[0].distance(w[1]);
        if along >= LOOKAHEAD_M {
            ahead = w[1];
            break;
        }
    }
    // The sharpest turn within the next 3 m.
    let mut turn = 0.0f32;
    let mut along = 0.0;
    for w in rest.windows(3) {
        let (a, b) = (w[1] - w[0], w[2] - w[1]);
        along += a.length();
        if along > 3.0 {
            break;
        }
        if a.length() > 0.0 && b.length() > 0.0 {
            turn = turn.max(a.angle_to(b).abs());
        }
    }
    let remaining: f32 = pos.distance(path[closest])
        + path[closest..]
            .windows(2)
            .map(|w| w[0].distance(w[1]))
            .sum::<f32>();
    let brake_speed = (2.0 * BRAKE_SHARE * mover.max_accel_mps2 * remaining).sqrt();
    let turn_speed = if turn > 0.6 {
        TURN_SPEED_MPS
    } else {
        f32::INFINITY
    };
    let speed = (mover.cruise_share * mover.max_speed_mps)
        .min(brake_speed)
        .min(turn_speed);
    let to = ahead - pos;
    let desired = if to.length() > 1e-3 {
        to.normalize() * speed.min(to.length() * VELOCITY_GAIN)
    } else {
        Vec2::ZERO
    };
    // Track the desired velocity and cancel the drag.
    let accel = (desired - vel) * VELOCITY_GAIN + vel * mover.drag_per_s;
    let a = accel / mover.max_accel_mps2;
    [a.x.clamp(-1.0, 1.0), a.y.clamp(-1.0, 1.0)]
}

/// Stops the AGV (the velocity error `vel` → 0) and drives the UAV's lift to `lift_goal`.
fn brake(scene: &Scene, vel: Vec2, lift: f32, lift_speed: f32, lift_goal: f32) -> Action {
    let a = (-vel * VELOCITY_GAIN + vel * scene.agv.drag_per_s) / scene.agv.max_accel_mps2;
    let uav = &scene.uav;
    let error = lift_goal - lift;
    let stop_speed = (2.0 * 0.8 * uav.max_accel_mps2 * error.abs())
        .sqrt()
        .min(uav.max_speed_mps);
    let desired = error.signum() * stop_speed.min(error.abs() * 4.0);
    let az = (desired - lift_speed) * VELOCITY_GAIN / uav.max_accel_mps2;
    [
        a.x.clamp(-1.0, 1.0),
        a.y.clamp(-1.0, 1.0),
        az.clamp(-1.0, 1.0),
        0.0,
        0.0,
    ]
}

fn xz(v: Vec3) -> Vec2 {
    Vec2::new(v.x, v.z)
}

fn permutations(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![Vec::new()];
    }
    let mut out = Vec::new();
    for rest in permutations(n - 1) {
        for i in 0..=rest.len() {
            let mut p = rest.clone();
            p.insert(i, n - 1);
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn there_are_n_factorial_permutations() {
        let p = permutations(3);
        assert_eq!(p.len(), 6);
        let mut sorted = p.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 6);
    }
}
