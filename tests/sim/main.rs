//! The simulation core on problems with known answers: rewards, contacts, the UAV rule,
//! spawns, determinism, the observation layout, scene validation and the CLI contract
//! ([`environment`]); demo files and the planner ([`demos`]); the gymnasium ports against
//! golden trajectories and the toy's Rerun file ([`gym`]); several coalitions
//! ([`coalitions`]); free flight ([`free_flight`]); cargo on rack tops ([`shelves`]); demo
//! starts and the path-distance shaping ([`starts`]). One test binary; the helpers all share are here.

mod coalitions;
mod demos;
mod environment;
mod free_flight;
mod gym;
mod shelves;
mod starts;
mod wall;

use agvuav::demo::{Demo, DemoHeader, DemoStep, DemoWriter};
use agvuav::planner::{ExpertRun, FlightObjective, Planner, run_expert};
use agvuav::rng::Rng;
use agvuav::rollout::{Policy, rollout};
use agvuav::scene::geometry::{box_distance_sq, rack_box};
use agvuav::scene::{Placement, Scene, TargetPlacement, UavMode};
use agvuav::sim::env::Env;
use agvuav::sim::episode::StepInfo;
use agvuav::sim::obs::{OBS_LAYOUT_VERSION, OBS_LAYOUT_VERSION_FREE, ObsLayout};
use agvuav::sim::vec_env::VecEnv;
use agvuav::sim::{Action, NO_ACTION, tethered};
use bevy::math::{Vec2, Vec3};
use std::path::Path;
use std::sync::Arc;

fn scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name);
    Scene::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// The small room with the AGV and the targets at fixed places.
fn fixed_small(agv: (f32, f32), targets: &[(f32, f32)]) -> Scene {
    let mut s = scene("small.ron");
    place(&mut s, agv, targets);
    agvuav::scene::validate(&s, "").unwrap_or_else(|(_, e)| panic!("{e}"));
    s
}

/// Fixes the AGV's start and the targets' places in `s`.
fn place(s: &mut Scene, agv: (f32, f32), targets: &[(f32, f32)]) {
    s.spawn.agv = Placement::Fixed(agv.0, agv.1);
    for (t, xz) in s.targets.iter_mut().zip(targets) {
        t.placement = TargetPlacement::Fixed(xz.0, xz.1);
    }
}

/// Drives the AGV towards `goal` (X, Z) with a PD law and the UAV towards `lift` metres.
fn steer(env: &Env, goal: (f32, f32), lift: f32) -> Action {
    let s = env.state();
    let ax = 2.0 * (goal.0 - s.agv_position.x) - 2.0 * s.agv_velocity.x;
    let az = 2.0 * (goal.1 - s.agv_position.z) - 2.0 * s.agv_velocity.z;
    let ay = 2.0 * (lift - s.uav_lift_m) - 2.0 * s.uav_vertical_speed_mps;
    tethered([
        ax.clamp(-1.0, 1.0),
        az.clamp(-1.0, 1.0),
        ay.clamp(-1.0, 1.0),
    ])
}

/// How deep an axis-aligned box sinks into another (0 when apart).
fn penetration(
    center: [f32; 3],
    half: [f32; 3],
    other_center: [f32; 3],
    other_half: [f32; 3],
) -> f32 {
    (0..3)
        .map(|i| half[i] + other_half[i] - (center[i] - other_center[i]).abs())
        .fold(f32::INFINITY, f32::min)
        .max(0.0)
}

/// The text of the shipped `scenes/<name>`.
fn scene_text(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenes")
            .join(name),
    )
    .unwrap()
}

/// The error loading `scenes/<name>` edited by `edit` gives (named `edited.ron`).
fn edited_scene_error(name: &str, edit: impl Fn(String) -> String) -> String {
    Scene::from_ron_str(&edit(scene_text(name)), Path::new("edited.ron"))
        .unwrap_err()
        .to_string()
}

fn scene_error(edit: impl Fn(String) -> String) -> String {
    edited_scene_error("small.ron", edit)
}

fn line_of(needle: &str) -> usize {
    scene_text("small.ron")
        .lines()
        .position(|l| l.contains(needle) && !l.trim_start().starts_with("//"))
        .unwrap()
        + 1
}

/// The small room without racks, with `n` coalitions: coalition 0 at `agv`, the targets
/// fixed, the other coalitions where the seed puts them.
fn open_floor(n: u32, agv: (f32, f32), targets: &[(f32, f32)]) -> Scene {
    let mut s = scene("small.ron");
    s.racks.clear();
    s.coalitions = n;
    place(&mut s, agv, targets);
    agvuav::scene::validate(&s, "").unwrap_or_else(|(_, e)| panic!("{e}"));
    s
}

/// Runs the planner (weighing flights by `flights`) on `scene_file` from seeds `0..seeds`;
/// every episode must finish without a collision. Returns the lengths and flights flown.
fn planner_finishes_without_a_collision(
    scene_file: &str,
    flights: FlightObjective,
    seeds: u64,
) -> (Vec<u32>, u64) {
    let (lengths, flights, _) = planner_runs_without_a_collision(scene(scene_file), flights, seeds);
    (lengths, flights)
}

fn demo_step(episode: u64, step: u32, obs_len: usize, k: f32) -> DemoStep {
    DemoStep {
        episode,
        step,
        obs: (0..obs_len)
            .map(|i| ((i as f32 * 0.37 + k).sin()).clamp(-1.0, 1.0))
            .collect(),
        action: tethered([k.cos(), -0.5, 1.0]),
        reward: -0.01,
        terms: StepInfo {
            reward: -0.01,
            agv_step: -0.01,
            ..Default::default()
        },
        terminated: false,
        truncated: step == 2,
        label: None,
    }
}

fn temp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("agvuav-{}-{name}", std::process::id()))
}

/// `expert --keyboard --steps N`: the planner at the keys, every step recorded.
fn keyboard_run(steps: u64) -> ExpertRun {
    ExpertRun {
        steps,
        episodes: None,
        decision_period: 1,
        noise: 0.0,
        max_episode_steps: None,
        flights: Default::default(),
        keyboard: true,
        decisions_only: false,
    }
}

/// [`planner_finishes_without_a_collision`] on a scene given whole; also whether the UAV
/// was ever off its AGV.
fn planner_runs_without_a_collision(
    s: Scene,
    flights: FlightObjective,
    seeds: u64,
) -> (Vec<u32>, u64, bool) {
    let s = Arc::new(s);
    let mut env = Env::new(s.clone());
    let mut expert = Planner::new(s.clone());
    expert.flight_objective = flights;
    let (mut lengths, mut flew) = (Vec::new(), false);
    for seed in 0..seeds {
        env.reset(seed);
        expert.begin_episode(&mut env);
        loop {
            let action = expert.act(&mut env);
            let t = env.step(action);
            assert_eq!(
                t.info.new_collisions, 0,
                "seed {seed}: the planner collided at step {}",
                t.episode.step
            );
            flew |= !env.state().uav_carried;
            if t.terminated || t.truncated {
                assert!(
                    t.terminated,
                    "seed {seed}: the planner did not finish in {} steps",
                    t.episode.step
                );
                lengths.push(t.episode.step);
                break;
            }
        }
    }
    (lengths, expert.flights, flew)
}

/// [`steer`] for coalition `i`.
fn steer_coalition(env: &Env, i: usize, goal: (f32, f32), lift: f32) -> Action {
    let s = env.state_of(i);
    let pd = |to: f32, at: f32, v: f32| (2.0 * (to - at) - 2.0 * v).clamp(-1.0, 1.0);
    tethered([
        pd(goal.0, s.agv_position.x, s.agv_velocity.x),
        pd(goal.1, s.agv_position.z, s.agv_velocity.z),
        pd(lift, s.uav_lift_m, s.uav_vertical_speed_mps),
    ])
}

/// How deep the coalition's boxes sink into any rack, and whether they left the hall or the
/// ceiling, at the env's current state.
fn worst_penetration(env: &Env, s: &Scene) -> f32 {
    let st = env.state();
    let mut worst = 0.0f32;
    for (c, h) in [
        (st.agv_position.to_array(), s.agv.half_extents_m),
        (st.uav_position.to_array(), s.uav.half_extents_m),
    ] {
        for rack in &s.racks {
            let (rc, rh) = rack_box(rack);
            worst = worst.max(penetration(c, h, rc, rh));
        }
        let (hx, hz) = (s.room.size_x_m / 2.0, s.room.size_z_m / 2.0);
        worst = worst
            .max(c[0].abs() + h[0] - hx)
            .max(c[2].abs() + h[2] - hz)
            .max(c[1] + h[1] - s.room.height_m)
            .max(h[1] - c[1]);
    }
    worst
}
