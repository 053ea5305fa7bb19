//! Potential-based reward shaping on the path distance (Ng, Harada & Russell 1999), an
//! opt-in option of the environment, not the paper's reward: each decision's reward gets
//! `F = γ·Φ(s′) − Φ(s)`, with `Φ(s) = −per_m · min over uncollected targets of (the AGV's
//! path length to below the target on the planner's floor grid, plus, for a target only
//! the UAV reaches, the UAV's height error)`, and `Φ = 0` once the episode terminates. The
//! optimal policies of the shaped task are those of the paper's (the theorem's guarantee);
//! what changes is how soon a learner hears that it is getting closer.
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
    /// Per agent and target: the target cell the lengths were computed for, and them.
    fields: Vec<Vec<Option<((i32, i32), Vec<f32>)>>>,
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
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(PathShaping {
            per_m: config.per_m,
            gamma,
            grid: FloorGrid::new(scene),
            floor: Vec2::new(scene.room.size_x_m, scene.room.size_z_m),
            height_m: scene.room.height_m,
            agv_x: find("agv/x".into())?,
            agv_z: find("agv/z".into())?,
            fields: vec![vec![None; targets.len()]; agents],
            targets,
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
        for t in 0..self.targets.len() {
            let e = &self.targets[t];
            if obs[e.collected] > 0.5 {
                continue;
            }
            let below = agv + Vec2::new(obs[e.dx], obs[e.dz]) * self.floor;
            let height = if e.needs_uav {
                obs[e.dy].abs() * self.height_m
            } else {
                0.0
            };
            let path = self.path_length(agent, t, agv, below);
            nearest = nearest.min(path + height);
        }
        if nearest.is_finite() {
            -self.per_m * nearest
        } else {
            0.0
        }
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
        if field.as_ref().is_none_or(|(c, _)| *c != cell) {
            *field = Some((cell, self.grid.lengths_to(below)));
        }
        let lengths = &field.as_ref().expect("just set").1;
        self.grid.length_at(lengths, agv, below)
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
