//! Potential-based reward shaping on the path distance (Ng, Harada & Russell 1999), an
//! opt-in option of the environment, not the paper's reward: each decision's reward gets
//! `F = γ·Φ(s′) − Φ(s)`, with `Φ(s) = −per_m · min over uncollected targets of (the AGV's
//! path length to below the target on the planner's floor grid, plus, for a target only
//! the UAV reaches, the UAV's height error)`, and `Φ = 0` once the episode terminates. The
//! optimal policies of the shaped task are those of the paper's (the theorem's guarantee);
//! what changes is how soon a learner hears that it is getting closer.
//!
//! On a scene whose UAV flies (`uav.mode: Free`) the path also counts the flights. For a
//! target on a rack's top (`OnRack`): the AGV's path to the floor beside it, then the
//! UAV's flight out (from above that floor point, at the UAV's height, to the target) and
//! back (to the AGV's top); once the UAV flies free, its straight distance to the target
//! plus the one back. A free UAV and a target on the floor: the UAV's distance back to its
//! AGV, then the AGV's path. So each stretch of the lift, flight, pick-up, return and
//! docking gets nearer by the metres it covers, and releasing the UAV at the rack leaves
//! the potential where it was.
//!
//! Φ is read off the observation itself (the AGV's position, each target's offset, height
//! error and collected flag), so a final observation after an env reset shapes like any
//! other and every front end (the trainer, the Python env) gets the same numbers. Path
//! lengths come from one Dijkstra per target layout, cached per agent.

use crate::floor_grid::{CELL_M, FloorGrid};
use crate::scene::Scene;
use crate::sim::obs::ObsLayout;
use bevy::math::Vec2;
use serde::{Deserialize, Serialize};

/// The shaping's settings, as a training config or an env option holds them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapingConfig {
    /// Reward per metre of path (and height) gained towards the nearest target; 0: off.
    #[serde(default)]
    pub per_m: f32,
}

impl ShapingConfig {
    pub fn is_on(&self) -> bool {
        self.per_m != 0.0
    }

    pub fn is_off(&self) -> bool {
        !self.is_on()
    }
}

/// Where a target's entries sit in the observation.
#[derive(Clone, Debug)]
struct TargetEntries {
    dx: usize,
    dz: usize,
    dy: usize,
    collected: usize,
    needs_uav: bool,
    /// Stands on a rack's top (`OnRack`): reached by a flight.
    on_rack: bool,
}

/// Where the UAV's own entries sit on a `Free` scene, and their scales.
#[derive(Clone, Copy, Debug)]
struct UavEntries {
    lift: usize,
    dx: usize,
    dz: usize,
    carried: usize,
    range_m: f32,
    max_lift_m: f32,
}

/// The path-distance potential over a scene's observations.
#[derive(Clone, Debug)]
pub struct PathShaping {
    per_m: f32,
    gamma: f32,
    grid: FloorGrid,
    floor: Vec2,
    height_m: f32,
    agv_x: usize,
    agv_z: usize,
    targets: Vec<TargetEntries>,
    /// On a `Free` scene: the UAV's entries, which count the flights.
    uav: Option<UavEntries>,
    /// Per agent and target: the target cell the lengths were computed for, and them, and
    /// the floor point the AGV goes to for it (its ground goal).
    fields: Vec<Vec<Option<((i32, i32), Vec<f32>, Vec2)>>>,
    /// The training config's `rack_targets_last`: while a floor target is left, Φ counts
    /// only those, the targets on rack tops after.
    pub rack_targets_last: bool,
}

impl PathShaping {
    /// Shaping for `agents` agents acting on `scene` with observations of `layout`, at the
    /// discount `gamma` per decision.
    pub fn new(
        scene: &Scene,
        layout: &ObsLayout,
        config: ShapingConfig,
        gamma: f32,
        agents: usize,
    ) -> Result<PathShaping, String> {
        let names = layout.names();
        let find = |name: String| {
            names
                .iter()
                .position(|n| *n == name)
                .ok_or_else(|| format!("reward shaping needs the observation entry {name}"))
        };
        let targets = scene
            .targets
            .iter()
            .map(|t| {
                let entry = |axis: &str| find(format!("target/{}/{axis}", t.name));
                Ok(TargetEntries {
                    dx: entry("dx")?,
                    dz: entry("dz")?,
                    dy: entry("dy")?,
                    collected: entry("collected")?,
                    needs_uav: t.height_m - t.radius_m >= scene.agv_top_m(),
                    on_rack: t.placement.rack().is_some(),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let uav = match scene.uav.mode.range_m() {
            Some(range_m) => Some(UavEntries {
                lift: find("uav/lift".into())?,
                dx: find("uav/dx".into())?,
                dz: find("uav/dz".into())?,
                carried: find("uav/carried".into())?,
                range_m,
                max_lift_m: scene.uav.max_lift_m,
            }),
            None => None,
        };
        Ok(PathShaping {
            per_m: config.per_m,
            gamma,
            grid: FloorGrid::new(scene),
            floor: Vec2::new(scene.room.size_x_m, scene.room.size_z_m),
            height_m: scene.room.height_m,
            agv_x: find("agv/x".into())?,
            agv_z: find("agv/z".into())?,
            fields: vec![vec![None; targets.len()]; agents],
            rack_targets_last: false,
            targets,
            uav,
        })
    }

    /// `F = γ·Φ(after) − Φ(before)` for one decision of `agent`; `after` is `None` when the
    /// episode terminated (Φ = 0 there). A truncated episode's `after` is its final
    /// observation: the learner bootstraps there, so the potential stays.
    pub fn reward(&mut self, agent: usize, before: &[f32], after: Option<&[f32]>) -> f32 {
        let end = after.map_or(0.0, |o| self.potential(agent, o));
        self.gamma * end - self.potential(agent, before)
    }

    /// Φ of one observation of `agent` (≤ 0; 0 with every target collected).
    pub fn potential(&mut self, agent: usize, obs: &[f32]) -> f32 {
        let agv = Vec2::new(
            obs[self.agv_x] * self.floor.x / 2.0,
            obs[self.agv_z] * self.floor.y / 2.0,
        );
        let mut nearest = f32::INFINITY;
        let left = |e: &TargetEntries| obs[e.collected] <= 0.5;
        let floor_first =
            self.rack_targets_last && self.targets.iter().any(|e| left(e) && !e.on_rack);
        for t in 0..self.targets.len() {
            let e = &self.targets[t];
            if !left(e) || (floor_first && e.on_rack) {
                continue;
            }
            let below = agv + Vec2::new(obs[e.dx], obs[e.dz]) * self.floor;
            let height = if e.needs_uav {
                obs[e.dy].abs() * self.height_m
            } else {
                0.0
            };
            let flights = match self.uav {
                Some(uav) => self.metres_left_with_flights(agent, t, obs, agv, below, uav),
                None => None,
            };
            let to_go = match flights {
                Some(metres) => metres,
                None => self.path_length(agent, t, agv, below) + height,
            };
            nearest = nearest.min(to_go);
        }
        if nearest.is_finite() {
            -self.per_m * nearest
        } else {
            0.0
        }
    }

    /// The metres left to target `t` on a `Free` scene where a flight counts (see the
    /// module's doc): `below` is the target's floor point, `agv` the AGV's. `None` for a
    /// floor target while the UAV is carried, which counts as on a tethered scene.
    fn metres_left_with_flights(
        &mut self,
        agent: usize,
        t: usize,
        obs: &[f32],
        agv: Vec2,
        below: Vec2,
        uav: UavEntries,
    ) -> Option<f32> {
        let e = &self.targets[t];
        let (on_rack, needs_uav) = (e.on_rack, e.needs_uav);
        let lift = obs[uav.lift] * uav.max_lift_m;
        // The target's height above the UAV's centre, and above a docked UAV's.
        let up = obs[e.dy] * self.height_m;
        let up_from_dock = up + lift;
        let carried = obs[uav.carried] > 0.5;
        let offset = Vec2::new(obs[uav.dx], obs[uav.dz]) * uav.range_m;
        let length = |h: Vec2, v: f32| h.extend(v).length();
        Some(match (carried, on_rack) {
            (false, true) => length(below - (agv + offset), up) + length(below - agv, up_from_dock),
            (false, false) => {
                let height = if needs_uav { up_from_dock.abs() } else { 0.0 };
                length(offset, lift) + self.path_length(agent, t, agv, below) + height
            }
            (true, true) => {
                let path = self.path_length(agent, t, agv, below);
                let goal = self.ground_goal(agent, t);
                path + length(below - goal, up) + length(below - goal, up_from_dock)
            }
            (true, false) => return None,
        })
    }

    /// The AGV's path length from `agv` to `below` (target `t`'s floor point), from the
    /// agent's cached lengths to that target, computed anew when the target moved to
    /// another cell (a new episode).
    fn path_length(&mut self, agent: usize, t: usize, agv: Vec2, below: Vec2) -> f32 {
        let cell = (
            (below.x / CELL_M).floor() as i32,
            (below.y / CELL_M).floor() as i32,
        );
        let field = &mut self.fields[agent][t];
        if field.as_ref().is_none_or(|(c, _, _)| *c != cell) {
            let goal = self.grid.ground_goal(below).unwrap_or(below);
            *field = Some((cell, self.grid.lengths_to(below), goal));
        }
        let lengths = &field.as_ref().expect("just set").1;
        self.grid.length_at(lengths, agv, below)
    }

    /// The floor point the AGV goes to for target `t` (after [`PathShaping::path_length`]
    /// cached it for the target's place).
    fn ground_goal(&self, agent: usize, t: usize) -> Vec2 {
        self.fields[agent][t].as_ref().expect("path_length first").2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use crate::sim::env::Env;
    use std::sync::Arc;

    fn small() -> Arc<Scene> {
        Arc::new(Scene::load(std::path::Path::new("scenes/small.ron")).expect("small scene"))
    }

    #[test]
    fn the_potential_is_minus_the_path_to_the_nearest_target_and_zero_when_done() {
        let scene = small();
        let mut env = Env::new(scene.clone());
        env.reset_in_place(3);
        let layout = ObsLayout::for_scene(&scene);
        let config = ShapingConfig { per_m: 2.0 };
        let mut shaping = PathShaping::new(&scene, &layout, config, 0.99, 1).expect("shaping");
        let obs = env.observations().to_vec();
        let phi = shaping.potential(0, &obs);
        // The path is never shorter than the straight line to the nearest target.
        let agv = env.state_of(0).agv_position;
        let straight = env
            .targets()
            .iter()
            .map(|t| Vec2::new(t.center.x - agv.x, t.center.z - agv.z).length())
            .fold(f32::INFINITY, f32::min);
        assert!(phi <= -2.0 * straight + 1e-3, "{phi} vs {straight}");
        assert!(phi > -2.0 * 60.0, "{phi}");
        // Termination: F = −Φ(s), the potential handed back.
        assert_eq!(shaping.reward(0, &obs, None), -phi);
        // Standing still costs (1 − γ)·|Φ|: the shaping's whole effect on a held state.
        let still = shaping.reward(0, &obs, Some(&obs));
        assert!((still - (0.99 * phi - phi)).abs() < 1e-5);
    }

    /// The shelves scene's observation at a reset with every target but red collected,
    /// and a setter for its entries by name.
    fn shelves_obs_with_only_red_left() -> (Arc<Scene>, ObsLayout, Vec<f32>) {
        let scene = Arc::new(
            Scene::load(std::path::Path::new("scenes/warehouse-shelves.ron")).expect("shelves"),
        );
        let mut env = Env::new(scene.clone());
        env.reset_in_place(5);
        let layout = ObsLayout::for_scene(&scene);
        let mut obs = env.observations().to_vec();
        for name in ["green", "purple"] {
            set(&layout, &mut obs, &format!("target/{name}/collected"), 1.0);
        }
        (scene, layout, obs)
    }

    fn set(layout: &ObsLayout, obs: &mut [f32], name: &str, v: f32) {
        let i = layout.names().iter().position(|n| n == name).expect(name);
        obs[i] = v;
    }

    #[test]
    fn a_free_uav_counts_its_straight_flight_to_a_rack_target_and_back_to_its_agv() {
        let (scene, layout, mut obs) = shelves_obs_with_only_red_left();
        let config = ShapingConfig { per_m: 2.0 };
        let mut shaping = PathShaping::new(&scene, &layout, config, 0.99, 1).expect("shaping");
        // The target 9 m along X and 12 m along Z of the AGV (15 m), the UAV flying 9 m
        // and 8 m off it at 5 m of lift, 3 m below the target: 5 m to fly there (0, 4, 3),
        // then 17 m back down to the AGV's top (15, 8).
        for (name, v) in [
            ("target/red/dx", 9.0 / 50.0),
            ("target/red/dz", 12.0 / 50.0),
            ("target/red/dy", 3.0 / 10.0),
            ("uav/carried", 0.0),
            ("uav/dx", 9.0 / 12.0),
            ("uav/dz", 8.0 / 12.0),
            ("uav/lift", 5.0 / 8.5),
        ] {
            set(&layout, &mut obs, name, v);
        }
        let phi = shaping.potential(0, &obs);
        assert!((phi - -2.0 * (5.0 + 17.0)).abs() < 1e-3, "{phi}");
    }

    #[test]
    fn with_rack_targets_last_the_potential_counts_the_floor_target_while_it_is_left() {
        let (scene, layout, mut obs) = shelves_obs_with_only_red_left();
        let config = ShapingConfig { per_m: 1.0 };
        let mut shaping = PathShaping::new(&scene, &layout, config, 0.99, 1).expect("shaping");
        let red_only = shaping.potential(0, &obs);
        // Green left too, 20 m off along X (or where the floor ends): the nearest of the
        // two without the option; green's path alone with it.
        set(&layout, &mut obs, "target/green/collected", 0.0);
        set(&layout, &mut obs, "target/green/dx", 20.0 / 50.0);
        set(&layout, &mut obs, "target/green/dz", 0.0);
        set(&layout, &mut obs, "target/green/dy", 0.0);
        let nearest = shaping.potential(0, &obs);
        assert!(nearest >= red_only - 1e-3, "{nearest} vs {red_only}");
        shaping.rack_targets_last = true;
        let green = shaping.potential(0, &obs);
        assert!(
            green < 0.0 && (green - red_only).abs() > 0.1,
            "{green} vs {red_only}"
        );
        set(&layout, &mut obs, "target/red/collected", 1.0);
        shaping.rack_targets_last = false;
        assert!(
            (green - shaping.potential(0, &obs)).abs() < 1e-3,
            "green's path alone"
        );
        // Green collected: red counts again.
        set(&layout, &mut obs, "target/red/collected", 0.0);
        set(&layout, &mut obs, "target/green/collected", 1.0);
        shaping.rack_targets_last = true;
        assert!((shaping.potential(0, &obs) - red_only).abs() < 1e-3);
    }

    #[test]
    fn releasing_the_uav_where_the_agv_stops_for_a_rack_target_keeps_the_potential() {
        let (scene, layout, mut obs) = shelves_obs_with_only_red_left();
        let grid = FloorGrid::new(&scene);
        let red = scene.targets.iter().position(|t| t.name == "red").unwrap();
        let mut env = Env::new(scene.clone());
        env.reset_in_place(5);
        let p = env.targets()[red].center;
        let target = Vec2::new(p.x, p.z);
        let goal = grid.ground_goal(target).expect("a floor beside the rack");
        assert!(goal.distance(target) > 1.0, "the rack's top is no floor");
        // The AGV at that floor point, its UAV lifted 2 m, still carried.
        for (name, v) in [
            ("agv/x", goal.x / 25.0),
            ("agv/z", goal.y / 25.0),
            ("target/red/dx", (target.x - goal.x) / 50.0),
            ("target/red/dz", (target.y - goal.y) / 50.0),
            ("uav/lift", 2.0 / 8.5),
            ("uav/carried", 1.0),
            ("uav/dx", 0.0),
            ("uav/dz", 0.0),
        ] {
            set(&layout, &mut obs, name, v);
        }
        let config = ShapingConfig { per_m: 1.0 };
        let mut shaping = PathShaping::new(&scene, &layout, config, 0.99, 1).expect("shaping");
        let carried = shaping.potential(0, &obs);
        set(&layout, &mut obs, "uav/carried", 0.0);
        let free = shaping.potential(0, &obs);
        // Out and back: twice the flight, less the lift already climbed on the way back.
        let up = obs[layout
            .names()
            .iter()
            .position(|n| n == "target/red/dy")
            .unwrap()]
            * 10.0;
        let h = target.distance(goal);
        let flights = h.hypot(up) + h.hypot(up + 2.0);
        assert!((free + flights).abs() < 1e-3, "{free} vs {flights}");
        assert!((carried - free).abs() < 0.2, "{carried} vs {free}");
        // Driving away from that floor point lowers it.
        set(&layout, &mut obs, "uav/carried", 1.0);
        set(&layout, &mut obs, "agv/x", (goal.x + 6.0) / 25.0);
        set(
            &layout,
            &mut obs,
            "target/red/dx",
            (target.x - goal.x - 6.0) / 50.0,
        );
        assert!(shaping.potential(0, &obs) < carried - 5.0);
    }

    #[test]
    fn a_rack_between_makes_the_path_longer_than_the_line() {
        let scene = small();
        let grid = FloorGrid::new(&scene);
        // Rack A spans x in [-5, -1], z in [-1.5, 1.5]: from one side of it to the other.
        let (from, to) = (Vec2::new(-3.0, -3.0), Vec2::new(-3.0, 3.0));
        let lengths = grid.lengths_to(to);
        let path = grid.length_at(&lengths, from, to);
        assert!(path > 6.0 + 2.0, "{path}");
        assert!(path < 6.0 + 8.0, "{path}");
        // In the open the path is the line, to within a cell's diagonal.
        let open = grid.length_at(
            &grid.lengths_to(Vec2::new(5.0, -5.0)),
            Vec2::new(1.0, -5.0),
            to,
        );
        assert!((open - 4.0).abs() < 0.4, "{open}");
    }
}
