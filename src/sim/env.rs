//! The environment API over a headless Bevy world: `reset(seed) -> obs` and
//! `step(action) -> (obs, reward, terminated, truncated, info)`. Each step runs the same
//! [`SimStep`] schedule the window runs; there is no second copy of physics or rewards.
//! A scene with several coalitions is one env with several agents: the `*_all` calls take
//! one action per coalition and answer one transition per coalition; the single-agent
//! calls act for coalition 0 (the others stand still) and read coalition 0.

use super::coalition::{Coalition, Coalitions, Uav, uav_center};
use super::episode::{EpisodeState, Episodes, StepInfo, StepInfos};
use super::obs::ObsLayout;
use super::sensors::Observation;
use super::targets::Cargo;
use super::{Action, Control, SenseNow, SimCommand, SimPlugin, SimStep, SkipSensing};
use crate::rng::Hasher;
use crate::scene::Scene;
use bevy::prelude::*;
use bevy_rapier3d::prelude::Velocity;
use serde::Serialize;
use std::sync::Arc;

/// Steps between Bevy's change-tick maintenance (its App does it every frame).
const CHANGE_TICK_CHECK_INTERVAL: u64 = 4096;

/// What one step returns besides the observation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Transition {
    pub reward: f32,
    /// Every target collected: the episode ended for real.
    pub terminated: bool,
    /// The step limit was reached: the episode was cut, bootstrap the value.
    pub truncated: bool,
    /// This step's reward terms, collisions and pick-ups.
    pub info: StepInfo,
    /// Totals of the episode so far.
    pub episode: EpisodeState,
}

/// `step`'s full answer, gym-style.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResult {
    pub obs: Vec<f32>,
    pub reward: f32,
    pub terminated: bool,
    pub truncated: bool,
    pub info: StepInfo,
    pub episode: EpisodeState,
}

/// The coalition's physical state, for tests, hashes and displays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoalitionState {
    pub agv_position: Vec3,
    pub agv_velocity: Vec3,
    pub uav_position: Vec3,
    pub uav_lift_m: f32,
    pub uav_vertical_speed_mps: f32,
    /// The UAV's own horizontal velocity (X, Z) in free flight, m/s (0 while carried).
    pub uav_horizontal_velocity_mps: Vec2,
    /// Whether the AGV carries the UAV (always, when tethered).
    pub uav_carried: bool,
}

impl CoalitionState {
    /// The state as numbers, in hashing order: AGV position (3), AGV velocity (3), UAV
    /// position (3), UAV lift, UAV vertical speed.
    pub fn values(&self) -> [f32; 11] {
        let [a, b, c] = self.agv_position.to_array();
        let [d, e, f] = self.agv_velocity.to_array();
        let [g, h, i] = self.uav_position.to_array();
        [
            a,
            b,
            c,
            d,
            e,
            f,
            g,
            h,
            i,
            self.uav_lift_m,
            self.uav_vertical_speed_mps,
        ]
    }

    pub fn hash_into(&self, hasher: &mut Hasher) {
        hasher.write_f32s(&self.values());
    }
}

/// A target as a planner sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetView {
    pub center: Vec3,
    pub radius_m: f32,
    pub collected: bool,
}

/// What a window needs to show an env as it is: every coalition, each target's place and
/// state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EnvView {
    /// In coalition order.
    pub coalitions: Vec<CoalitionView>,
    /// Per target, in scene order: its centre and whether it is collected.
    pub targets: Vec<(Vec3, bool)>,
}

/// One coalition as shown: its transforms (the UAV's is local to the AGV), the UAV's
/// state, its episode and its last step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoalitionView {
    pub agv: Transform,
    pub uav: Transform,
    pub uav_state: Uav,
    pub episode: EpisodeState,
    pub info: StepInfo,
}

/// One environment instance: a Bevy world holding the simulation plugins.
pub struct Env {
    world: World,
    scene: Arc<Scene>,
    layout: ObsLayout,
    coalitions: Vec<Coalition>,
    transitions: Vec<Transition>,
    /// [`Env::step_held_all`]'s per-coalition sums, kept to reuse the allocation.
    held_rewards: Vec<f32>,
    steps_since_tick_check: u64,
}

impl Env {
    /// Builds the world for a validated scene (see [`Scene::load`]).
    pub fn new(scene: impl Into<Arc<Scene>>) -> Self {
        let scene: Arc<Scene> = scene.into();
        let mut app = App::new();
        app.add_plugins((
            TaskPoolPlugin::default(),
            TransformPlugin,
            SimPlugin {
                scene: scene.clone(),
            },
        ));
        app.init_resource::<Time>();
        app.finish();
        app.cleanup();
        // Runs the startup schedules: the rapier context and every entity are spawned.
        app.update();
        let world = std::mem::take(app.world_mut());
        let coalitions = world.resource::<Coalitions>().0.clone();
        let layout = ObsLayout::for_scene(&scene);
        Env {
            world,
            scene,
            layout,
            transitions: Vec::with_capacity(coalitions.len()),
            held_rewards: Vec::with_capacity(coalitions.len()),
            coalitions,
            steps_since_tick_check: 0,
        }
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn layout(&self) -> &ObsLayout {
        &self.layout
    }

    /// The number of coalitions (agents) in this env.
    pub fn coalitions(&self) -> usize {
        self.coalitions.len()
    }

    /// Starts an episode with spawns drawn from `seed`; returns the first observation.
    pub fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.reset_in_place(seed);
        self.observation().to_vec()
    }

    /// Takes one step with `action = [a_x, a_y, a_z]` (each clamped to [−1, 1]).
    pub fn step(&mut self, action: Action) -> StepResult {
        let t = self.step_in_place(action);
        StepResult {
            obs: self.observation().to_vec(),
            reward: t.reward,
            terminated: t.terminated,
            truncated: t.truncated,
            info: t.info,
            episode: t.episode,
        }
    }

    /// [`Env::reset`] without copying the observation out; read it with [`Env::observation`].
    pub fn reset_in_place(&mut self, seed: u64) {
        *self.world.resource_mut::<SimCommand>() = SimCommand::Reset { seed };
        self.world.resource_mut::<Control>().actions.clear();
        self.run_step();
    }

    /// [`Env::step`] without copying the observation out.
    pub fn step_in_place(&mut self, action: Action) -> Transition {
        self.step_all_in_place(&[action])[0]
    }

    /// One step with `actions[i]` for coalition `i` (missing entries stand still); the
    /// transition of every coalition. Observations: [`Env::observation_of`].
    pub fn step_all_in_place(&mut self, actions: &[Action]) -> &[Transition] {
        *self.world.resource_mut::<SimCommand>() = SimCommand::Step;
        {
            let mut control = self.world.resource_mut::<Control>();
            control.actions.clear();
            control.actions.extend_from_slice(actions);
        }
        self.run_step();
        let infos = self.world.resource::<StepInfos>();
        let episodes = self.world.resource::<Episodes>();
        self.transitions.clear();
        self.transitions
            .extend(
                infos
                    .iter()
                    .zip(episodes.iter())
                    .map(|(info, episode)| Transition {
                        reward: info.reward,
                        terminated: episode.terminated,
                        truncated: episode.truncated,
                        info: *info,
                        episode: *episode,
                    }),
            );
        &self.transitions
    }

    /// [`Env::step_in_place`] without the sensors: the same physics, pick-ups, contacts and
    /// reward, but [`Env::observation`] is stale until a sensed step or [`Env::sense`].
    /// For the steps inside a decision period, whose observations nobody reads.
    pub fn step_in_place_unsensed(&mut self, action: Action) -> Transition {
        self.step_all_unsensed(&[action])[0]
    }

    /// [`Env::step_all_in_place`] without the sensors.
    pub fn step_all_unsensed(&mut self, actions: &[Action]) -> &[Transition] {
        self.world.resource_mut::<SkipSensing>().0 = true;
        self.step_all_in_place(actions);
        self.world.resource_mut::<SkipSensing>().0 = false;
        &self.transitions
    }

    /// Holds `action` for up to `period` steps, stopping early when the episode ends (a
    /// decision period, as ML-Agents' DecisionRequester). The answer sums the rewards of the
    /// steps taken and keeps the last step's `info`; the second value is the steps taken.
    /// Only the observation at the end is read, so the steps before it skip the sensors
    /// (about half of a step's cost); an episode that ends early is sensed there.
    pub fn step_held(&mut self, action: Action, period: u32) -> (Transition, u32) {
        let taken = self.step_held_all(&[action], period);
        (self.transitions[0], taken)
    }

    /// [`Env::step_held`] for every coalition at once: `actions[i]` held by coalition `i`.
    /// The episode ends for all coalitions together, so all take the same steps; the
    /// transitions (each with its summed reward) are in [`Env::transitions`].
    pub fn step_held_all(&mut self, actions: &[Action], period: u32) -> u32 {
        let period = period.max(1);
        let mut rewards = std::mem::take(&mut self.held_rewards);
        rewards.clear();
        rewards.resize(self.coalitions.len(), 0.0);
        let mut taken = 0;
        loop {
            let last = taken + 1 >= period;
            let t = if last {
                self.step_all_in_place(actions)
            } else {
                self.step_all_unsensed(actions)
            };
            for (sum, t) in rewards.iter_mut().zip(t) {
                *sum += t.reward;
            }
            let ended = t[0].terminated || t[0].truncated;
            taken += 1;
            if ended {
                if !last {
                    self.sense();
                }
                break;
            }
            if last {
                break;
            }
        }
        for (t, reward) in self.transitions.iter_mut().zip(&rewards) {
            t.reward = *reward;
        }
        self.held_rewards = rewards;
        taken
    }

    /// Every coalition's transition from the last step (or held step).
    pub fn transitions(&self) -> &[Transition] {
        &self.transitions
    }

    /// Refreshes the observation from the state as it is (after unsensed steps).
    pub fn sense(&mut self) {
        self.world.run_schedule(SenseNow);
    }

    fn run_step(&mut self) {
        self.world.run_schedule(SimStep);
        // What Bevy's App::update does after every frame.
        self.world.clear_trackers();
        self.steps_since_tick_check += 1;
        if self.steps_since_tick_check >= CHANGE_TICK_CHECK_INTERVAL {
            self.world.check_change_ticks();
            self.steps_since_tick_check = 0;
        }
    }

    /// Coalition 0's latest observation, laid out as [`Env::layout`].
    pub fn observation(&self) -> &[f32] {
        self.observation_of(0)
    }

    /// Coalition `i`'s latest observation.
    pub fn observation_of(&self, i: usize) -> &[f32] {
        let len = self.layout.len();
        &self.world.resource::<Observation>().0[i * len..(i + 1) * len]
    }

    /// Every coalition's latest observation, coalition-major.
    pub fn observations(&self) -> &[f32] {
        &self.world.resource::<Observation>().0
    }

    /// Coalition 0's episode.
    pub fn episode(&self) -> EpisodeState {
        self.world.resource::<Episodes>()[0]
    }

    /// Every coalition's episode.
    pub fn episodes(&self) -> &[EpisodeState] {
        &self.world.resource::<Episodes>().0
    }

    /// Coalition 0's physical state.
    pub fn state(&self) -> CoalitionState {
        self.state_of(0)
    }

    /// Coalition `i`'s physical state.
    pub fn state_of(&self, i: usize) -> CoalitionState {
        let coalition = self.coalitions[i];
        let agv = self
            .world
            .get::<Transform>(coalition.agv)
            .map_or(Vec3::ZERO, |t| t.translation);
        let velocity = self
            .world
            .get::<Velocity>(coalition.agv)
            .map_or(Vec3::ZERO, |v| v.linear);
        let uav = self
            .world
            .get::<Uav>(coalition.uav)
            .copied()
            .unwrap_or_default();
        CoalitionState {
            agv_position: agv,
            agv_velocity: velocity,
            uav_position: uav_center(&self.scene, agv, &uav),
            uav_lift_m: uav.lift_m,
            uav_vertical_speed_mps: uav.vertical_speed_mps,
            uav_horizontal_velocity_mps: uav.horizontal_velocity_mps,
            uav_carried: uav.carried,
        }
    }

    /// Every target: its centre, radius and whether it is collected, in scene order.
    pub fn targets(&mut self) -> Vec<TargetView> {
        let mut views: Vec<TargetView> = self
            .scene
            .targets
            .iter()
            .map(|t| TargetView {
                center: Vec3::ZERO,
                radius_m: t.radius_m,
                collected: false,
            })
            .collect();
        let mut query = self.world.query::<(&Cargo, &Transform)>();
        for (cargo, transform) in query.iter(&self.world) {
            views[cargo.index].center = transform.translation;
            views[cargo.index].collected = cargo.collected;
        }
        views
    }

    /// The state to show, see [`EnvView`].
    pub fn view(&mut self) -> EnvView {
        let get = |e: Entity| self.world.get::<Transform>(e).copied().unwrap_or_default();
        let infos = self.world.resource::<StepInfos>();
        let episodes = self.world.resource::<Episodes>();
        let coalitions = self
            .coalitions
            .iter()
            .enumerate()
            .map(|(i, c)| CoalitionView {
                agv: get(c.agv),
                uav: get(c.uav),
                uav_state: self.world.get::<Uav>(c.uav).copied().unwrap_or_default(),
                episode: episodes[i],
                info: infos[i],
            })
            .collect();
        EnvView {
            coalitions,
            targets: self
                .targets()
                .iter()
                .map(|t| (t.center, t.collected))
                .collect(),
        }
    }

    /// The world, for tests and tools that inspect entities.
    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }
}
