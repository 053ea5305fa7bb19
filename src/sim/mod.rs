//! The environment as Bevy plugins: one fixed-step schedule, [`SimStep`], run once per
//! environment step (by [`env::Env`] headless, by a `FixedUpdate` system in the window).
//! The frame is ordered by one chained [`SimSet`]; rendering knows nothing of it.

pub mod arena;
pub mod coalition;
pub mod contacts;
pub mod env;
pub mod episode;
pub mod obs;
pub mod sensors;
pub mod starts;
pub mod targets;
pub mod transforms;
pub mod vec_env;

pub use crate::scene::action::{
    ACTION_MAX, ACTION_NAMES, Action, NO_ACTION, action_from, tethered,
};

use crate::scene::Scene;
use bevy::ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;
use std::sync::Arc;

/// One environment step: begin an episode or act, physics, pick-ups, contacts, rewards, sensors.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct SimStep;

/// The sensors alone, on the state as it is: the observation after steps taken with
/// [`SkipSensing`] on (the trainer skips them inside a decision period).
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct SenseNow;

/// While true, [`SimStep`] leaves [`SimSet::Sense`] out: physics, pick-ups, contacts and
/// rewards are the same, only the observation is not refreshed (ray casts are about half
/// of a step's cost).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SkipSensing(pub bool);

/// The order of a step, configured once.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum SimSet {
    /// Start of an episode: draw the layout from the seed (only on [`SimCommand::Reset`]).
    BeginEpisode,
    /// Put the bodies where the layout says (only on [`SimCommand::Reset`]).
    Place,
    /// Turn the action into velocities (only on [`SimCommand::Step`]).
    Act,
    /// Rapier: sync, step, write back.
    Physics,
    /// Targets touched by the AGV or the UAV.
    Pickup,
    /// New contacts with racks and walls.
    Contacts,
    /// Reward terms, termination and truncation.
    Reward,
    /// Ray casts and the coalition's state into the observation.
    Sense,
}

/// The scene the simulation runs, shared read-only.
#[derive(Resource, Clone, Deref)]
pub struct SimScene(pub Arc<Scene>);

/// What the next run of [`SimStep`] does.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub enum SimCommand {
    /// Start a new episode with spawns drawn from this seed.
    Reset { seed: u64 },
    /// Advance one step with the action in [`Control`].
    Step,
}

/// The actions applied at the next step, one per coalition, each entry in [−1, 1]
/// (clamped; see [`ACTION_NAMES`]). `a[0]`, `a[1]` accelerate the AGV along Bevy's X and Z;
/// `a[2]` lifts the UAV along Y; in a `Free` scene `a[3]`, `a[4]` fly the UAV along X and Z
/// (a tethered scene ignores them). A coalition without an entry stands still.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct Control {
    pub actions: Vec<Action>,
}

impl Control {
    /// Coalition `i`'s action (zeros when it has none).
    pub fn action_of(&self, i: usize) -> Action {
        self.actions.get(i).copied().unwrap_or(NO_ACTION)
    }

    /// Sets coalition `i`'s action, growing the list with zeros as needed.
    pub fn set(&mut self, i: usize, action: Action) {
        if self.actions.len() <= i {
            self.actions.resize(i + 1, NO_ACTION);
        }
        self.actions[i] = action;
    }
}

/// The simulation, for a given scene.
pub struct SimPlugin {
    pub scene: Arc<Scene>,
}

impl Plugin for SimPlugin {
    fn build(&self, app: &mut App) {
        let scene = &self.scene;
        app.insert_resource(SimScene(scene.clone()))
            .insert_resource(SimCommand::Reset { seed: 0 })
            .init_resource::<Control>();
        app.init_resource::<SkipSensing>();
        for label in [SimStep.intern(), SenseNow.intern()] {
            app.init_schedule(label);
            app.edit_schedule(label, |schedule| {
                schedule.set_executor(SingleThreadedExecutor::new());
            });
        }
        app.configure_sets(
            SimStep,
            (
                SimSet::BeginEpisode.run_if(resetting),
                SimSet::Place.run_if(resetting),
                SimSet::Act.run_if(stepping),
                SimSet::Physics,
                SimSet::Pickup.run_if(stepping),
                SimSet::Contacts,
                SimSet::Reward.run_if(stepping),
                SimSet::Sense.run_if(sensing),
            )
                .chain(),
        );
        app.configure_sets(
            SimStep,
            (
                PhysicsSet::SyncBackend,
                PhysicsSet::StepSimulation,
                PhysicsSet::Writeback,
            )
                .in_set(SimSet::Physics),
        );
        let gravity_free = RapierContextInitialization::InitializeDefaultRapierContext {
            integration_parameters: Default::default(),
            rapier_configuration: RapierConfiguration {
                gravity: Vec3::ZERO,
                ..RapierConfiguration::new(1.0)
            },
        };
        // The `SyncBackend` systems come from `transforms`: bevy_rapier's, with transform
        // propagation that stays serial in the windowed build too.
        app.add_plugins(
            RapierPhysicsPlugin::<NoUserData>::default()
                .with_custom_initialization(gravity_free)
                .with_physics_sets_systems(
                    [PhysicsSet::StepSimulation, PhysicsSet::Writeback]
                        .into_iter()
                        .collect(),
                )
                .in_schedule(SimStep),
        );
        transforms::plugin(app, SimStep);
        app.insert_resource(TimestepMode::Fixed {
            dt: scene.dt_s(),
            substeps: scene.physics.substeps as usize,
        });
        app.add_plugins((
            arena::plugin,
            coalition::plugin,
            targets::plugin,
            contacts::plugin,
            episode::plugin,
            sensors::plugin,
        ));
    }
}

fn resetting(command: Res<SimCommand>) -> bool {
    matches!(*command, SimCommand::Reset { .. })
}

fn sensing(skip: Res<SkipSensing>) -> bool {
    !skip.0
}

fn stepping(command: Res<SimCommand>) -> bool {
    matches!(*command, SimCommand::Step)
}

/// Where the bodies start this episode (drawn by [`crate::scene::spawn`] at each reset).
#[derive(Resource, Clone, Debug)]
pub struct EpisodeLayout(pub crate::scene::spawn::Layout);
