//! `agvuav eval`: a checkpoint, the planner or random actions over N episodes on seeds of
//! their own, headless; completion, steps, collisions and return, mean ± std.

use crate::loaded_policy::LoadedPolicy;
use crate::planner::Planner;
use crate::rng::{Rng, derive_seed};
use crate::scene::Scene;
use crate::sim::Action;
use crate::sim::env::{Env, Transition};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::Arc;

/// `agvuav eval`'s answer.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct EvalReport {
    pub policy: String,
    /// Actions sampled from the policy rather than its mean.
    pub stochastic: bool,
    /// Env steps each action was held for.
    pub decision_period: u32,
    pub scene: String,
    pub episodes: usize,
    pub completion_rate: f64,
    pub completion_std: f64,
    /// Share of episodes that collected every target.
    pub completed_episodes: f64,
    pub mean_steps: f64,
    pub std_steps: f64,
    pub mean_collisions: f64,
    pub std_collisions: f64,
    pub mean_return: f64,
    pub std_return: f64,
    /// In a `Free` scene only: how much the UAV flew.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_flight: Option<FreeFlightFigures>,
    /// With several coalitions only: how the work and the contacts split between them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub team: Option<TeamFigures>,
    /// The episodes that did not collect every target, to look at (`watch` them, or
    /// `play --seed`): what they missed and where they ended.
    pub unfinished: Vec<UnfinishedEpisode>,
}

/// What an evaluation on a `Free` scene adds: coalition 0's airborne and free-flying steps
/// per episode, and the flight legs the planner flew per episode (0 for other drivers).
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct FreeFlightFigures {
    pub mean_airborne_steps: f64,
    /// Steps its UAV flew free of (was not carried by) its AGV, per episode.
    pub mean_free_steps: f64,
    pub flights_per_episode: f64,
    /// Per episode, coalition 0's UAV flying off its AGV, docking back on it, and the
    /// targets it collected while flying free: what a policy's flights achieve.
    #[serde(default)]
    pub releases_per_episode: f64,
    #[serde(default)]
    pub dockings_per_episode: f64,
    #[serde(default)]
    pub targets_flown_to_per_episode: f64,
}

/// What an evaluation with several coalitions adds, per episode: each coalition's mean
/// targets collected and contacts (a contact between two coalitions counts for both, as
/// it is charged), and the contacts that began between two coalitions' AGVs (their boxes
/// within the contact tolerance; each pair once), which tell those from racks and walls.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct TeamFigures {
    pub targets_by_coalition: Vec<f64>,
    pub collisions_by_coalition: Vec<f64>,
    pub agv_contacts_between_coalitions: f64,
    /// The contacts that began between an AGV and a wall, all coalitions together (each
    /// AGV's stretch at a wall once, corners included): the team's collisions less these
    /// and the AGV–AGV ones (twice) are those with racks, and the UAVs'.
    #[serde(default)]
    pub agv_wall_contacts: f64,
}

/// One evaluation episode that did not collect every target.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct UnfinishedEpisode {
    /// Its index in the evaluation and the seed it ran from.
    pub index: usize,
    pub seed: u64,
    /// The targets it did not collect, by name.
    pub missed: Vec<String>,
    pub steps: u32,
    pub collisions: u32,
    /// Where the coalition was at the end: AGV (x, z) and the UAV's lift, metres.
    pub agv_xz: [f32; 2],
    pub uav_lift_m: f32,
}

/// One evaluation episode's figures.
struct EpisodeFigures {
    completion: f64,
    steps: f64,
    collisions: f64,
    episode_return: f64,
    /// Steps coalition 0's UAV was airborne, and flying free of its AGV.
    airborne_steps: f64,
    free_steps: f64,
    /// Flight legs the planner flew (all coalitions).
    flights: f64,
    /// Coalition 0's UAV: flights off its AGV, dockings, targets collected flying free.
    releases: f64,
    dockings: f64,
    targets_flown_to: f64,
    /// Each coalition's targets and contacts, and the AGV–AGV contacts that began.
    by_coalition: Vec<(f64, f64)>,
    agv_contacts: f64,
    agv_wall_contacts: f64,
    unfinished: Option<UnfinishedEpisode>,
}

/// Who drives in an evaluation.
#[derive(Clone, Copy)]
pub enum Driver<'a> {
    /// A trained policy: its mean action, or `stochastic`, actions sampled from it.
    Policy {
        policy: &'a LoadedPolicy,
        stochastic: bool,
    },
    /// Uniform random actions in [−1, 1]³, the baseline.
    Random,
    /// The A* planner expert (privileged: it reads the true target positions), weighing
    /// flight legs by this objective in a `Free` scene.
    Planner(crate::planner::FlightObjective),
}

impl Driver<'_> {
    /// The action this driver takes on `obs` at a decision; `planned` is the planner's
    /// (which a planner driver keeps).
    fn decide(&self, obs: &[f32], planned: Action, action_len: usize, rng: &mut Rng) -> Action {
        match *self {
            Driver::Policy {
                policy,
                stochastic: true,
            } => policy.sampled_action(obs, rng),
            Driver::Policy { policy, .. } => policy.action(obs),
            Driver::Random => {
                let mut a = crate::sim::NO_ACTION;
                for v in &mut a[..action_len] {
                    *v = rng.range_f32(-1.0, 1.0);
                }
                a
            }
            Driver::Planner(_) => planned,
        }
    }

    pub fn name(&self) -> String {
        match self {
            Driver::Policy { policy, .. } => policy.meta.algo.name().into(),
            Driver::Random => "random".into(),
            Driver::Planner(_) => "planner".into(),
        }
    }
}

/// Episodes begun at a demo's states rather than fresh layouts (`eval --from-demo`): each
/// at a state drawn at most `before_events` env steps before one of the demo's pick-ups
/// (and dockings, with `anchor_dockings`), as training's backward demo starts draw them,
/// and cut `episode_steps` env steps later. What the driver does from there (targets,
/// dockings) says which stretch of the task it has learnt, as Salimans & Chen measure
/// their backward curriculum's success per start point.
#[derive(Clone, Debug)]
pub struct FromDemo {
    pub starts: Arc<crate::sim::starts::DemoStarts>,
    pub before_events: u32,
    pub episode_steps: u32,
}

/// Runs `episodes` episodes of `scene` (episode i from seed `derive_seed(seed, i)`) with
/// `driver` deciding every `decision_period` env steps and the action held in between.
pub fn evaluate(
    scene: Arc<Scene>,
    driver: Driver,
    decision_period: u32,
    episodes: usize,
    seed: u64,
) -> EvalReport {
    evaluate_from(scene, driver, decision_period, episodes, seed, None)
}

/// [`evaluate`], each episode begun at a demo state when `from_demo` is set: its figures
/// then count from that state on (completion: the share of the targets left there).
pub fn evaluate_from(
    scene: Arc<Scene>,
    driver: Driver,
    decision_period: u32,
    episodes: usize,
    seed: u64,
    from_demo: Option<&FromDemo>,
) -> EvalReport {
    let period = decision_period.max(1);
    let free_flight = !scene.uav.mode.is_tethered();
    let results: Vec<EpisodeFigures> = (0..episodes)
        .into_par_iter()
        .map(|i| {
            let episode_seed = derive_seed(seed, i as u64);
            eval_episode(&scene, driver, period, i, episode_seed, from_demo)
        })
        .collect();
    let stats = |f: &dyn Fn(&EpisodeFigures) -> f64| {
        let n = results.len().max(1) as f64;
        let mean = results.iter().map(f).sum::<f64>() / n;
        let var = results.iter().map(|r| (f(r) - mean).powi(2)).sum::<f64>() / n;
        (mean, var.sqrt())
    };
    let (completion_rate, completion_std) = stats(&|r| r.completion);
    let (mean_steps, std_steps) = stats(&|r| r.steps);
    let (mean_collisions, std_collisions) = stats(&|r| r.collisions);
    let (mean_return, std_return) = stats(&|r| r.episode_return);
    let free_flight = free_flight.then(|| FreeFlightFigures {
        mean_airborne_steps: stats(&|r| r.airborne_steps).0,
        mean_free_steps: stats(&|r| r.free_steps).0,
        flights_per_episode: stats(&|r| r.flights).0,
        releases_per_episode: stats(&|r| r.releases).0,
        dockings_per_episode: stats(&|r| r.dockings).0,
        targets_flown_to_per_episode: stats(&|r| r.targets_flown_to).0,
    });
    let coalitions = scene.coalition_count();
    let team = (coalitions > 1).then(|| {
        let mean_of = |f: &dyn Fn(&EpisodeFigures) -> f64| stats(f).0;
        TeamFigures {
            targets_by_coalition: (0..coalitions)
                .map(|c| mean_of(&|r| r.by_coalition[c].0))
                .collect(),
            collisions_by_coalition: (0..coalitions)
                .map(|c| mean_of(&|r| r.by_coalition[c].1))
                .collect(),
            agv_contacts_between_coalitions: mean_of(&|r| r.agv_contacts),
            agv_wall_contacts: mean_of(&|r| r.agv_wall_contacts),
        }
    });
    EvalReport {
        policy: driver.name(),
        stochastic: matches!(
            driver,
            Driver::Policy {
                stochastic: true,
                ..
            }
        ),
        decision_period: period,
        scene: scene.name.clone(),
        episodes,
        completion_rate,
        completion_std,
        completed_episodes: stats(&|r| if r.completion >= 1.0 { 1.0 } else { 0.0 }).0,
        mean_steps,
        std_steps,
        mean_collisions,
        std_collisions,
        mean_return,
        std_return,
        free_flight,
        team,
        unfinished: results.into_iter().filter_map(|r| r.unfinished).collect(),
    }
}

/// Episode `index` of an evaluation, from `episode_seed` (or at the demo state it draws),
/// driven to its end (or its cut).
fn eval_episode(
    scene: &Arc<Scene>,
    driver: Driver,
    period: u32,
    index: usize,
    episode_seed: u64,
    from_demo: Option<&FromDemo>,
) -> EpisodeFigures {
    let mut env = Env::new(scene.clone());
    env.reset_in_place(episode_seed);
    let mut cut_at = u32::MAX;
    if let Some(from) = from_demo {
        let draw = crate::sim::starts::StartDraw {
            share: 1.0,
            window: Some((from.before_events, 0.0)),
        };
        let start = from
            .starts
            .pick(episode_seed, draw)
            .expect("a share of 1 always starts");
        start.replay(&mut env);
        cut_at = env.episode().step.saturating_add(from.episode_steps);
    }
    let at_start = env.episodes().to_vec();
    let mut rng = Rng::new(episode_seed ^ 0x5eed);
    let mut planners = match driver {
        Driver::Planner(objective) => {
            let mut team = Planner::team(scene.clone());
            for expert in &mut team {
                expert.flight_objective = objective;
            }
            Planner::begin_team(&mut team, &mut env);
            Some(team)
        }
        _ => None,
    };
    let free_flight = !scene.uav.mode.is_tethered();
    let mut airborne_steps = 0u32;
    let mut flying = FlightCounts::starting(env.state().uav_carried);
    let mut actions = vec![crate::sim::NO_ACTION; env.coalitions()];
    let mut agv_contacts = AgvContacts::default();
    for step in 0.. {
        if step % period == 0 {
            if let Some(team) = planners.as_mut() {
                actions = Planner::act_team(team, &mut env);
            }
            for (c, action) in actions.iter_mut().enumerate() {
                *action =
                    driver.decide(env.observation_of(c), *action, scene.action_len(), &mut rng);
            }
        }
        let mut t = env.step_all_in_place(&actions)[0];
        t.truncated |= !t.terminated && t.episode.step >= cut_at;
        airborne_steps += u32::from(t.info.airborne);
        agv_contacts.after_step(&env, scene);
        if free_flight {
            flying.after_step(env.state().uav_carried, t.info.new_targets);
        }
        if t.terminated || t.truncated {
            let flights = planners
                .as_ref()
                .map_or(0, |team| team.iter().map(|e| e.flights).sum::<u64>());
            let mut figures = ended_episode(&mut env, scene, t, index, episode_seed, &at_start);
            figures.airborne_steps = f64::from(airborne_steps);
            figures.free_steps = f64::from(flying.free_steps);
            figures.flights = flights as f64;
            (figures.releases, figures.dockings, figures.targets_flown_to) = (
                f64::from(flying.releases),
                f64::from(flying.dockings),
                f64::from(flying.targets_flown_to),
            );
            figures.agv_contacts = f64::from(agv_contacts.begun);
            figures.agv_wall_contacts = f64::from(agv_contacts.wall_begun);
            return figures;
        }
    }
    unreachable!("an episode ends at its step limit")
}

/// The figures of the episode `env` just ended, counted from `at_start` (the episode's
/// totals where the driver took over: zero, unless it began at a demo state). With several
/// coalitions they are the team's: targets, contacts and returns summed over the
/// coalitions.
fn ended_episode(
    env: &mut Env,
    scene: &Scene,
    last: Transition,
    index: usize,
    seed: u64,
    at_start: &[crate::sim::episode::EpisodeState],
) -> EpisodeFigures {
    let team: Vec<_> = env
        .episodes()
        .iter()
        .zip(at_start)
        .map(|(e, s)| crate::sim::episode::EpisodeState {
            step: e.step - s.step,
            targets_collected: e.targets_collected - s.targets_collected,
            collisions: e.collisions - s.collisions,
            episode_return: e.episode_return - s.episode_return,
            ..*e
        })
        .collect();
    let left_at_start = scene.targets.len()
        - at_start
            .iter()
            .map(|e| e.targets_collected as usize)
            .sum::<usize>();
    let by_coalition: Vec<(f64, f64)> = team
        .iter()
        .map(|e| (f64::from(e.targets_collected), f64::from(e.collisions)))
        .collect();
    let collected: u32 = team.iter().map(|e| e.targets_collected).sum();
    let collisions: u32 = team.iter().map(|e| e.collisions).sum();
    let episode_return: f64 = team.iter().map(|e| e.episode_return).sum();
    let steps = team[0].step;
    let unfinished = (!last.terminated).then(|| {
        let state = env.state();
        UnfinishedEpisode {
            index,
            seed,
            missed: env
                .targets()
                .iter()
                .zip(&scene.targets)
                .filter(|(t, _)| !t.collected)
                .map(|(_, spec)| spec.name.clone())
                .collect(),
            steps,
            collisions,
            agv_xz: [state.agv_position.x, state.agv_position.z],
            uav_lift_m: state.uav_lift_m,
        }
    });
    EpisodeFigures {
        completion: f64::from(collected) / left_at_start.max(1) as f64,
        steps: f64::from(steps),
        collisions: f64::from(collisions),
        episode_return,
        airborne_steps: 0.0,
        free_steps: 0.0,
        flights: 0.0,
        releases: 0.0,
        dockings: 0.0,
        targets_flown_to: 0.0,
        by_coalition,
        agv_contacts: 0.0,
        agv_wall_contacts: 0.0,
        unfinished,
    }
}

/// Coalition 0's UAV over an episode: its steps flying free, its flights off the AGV, its
/// dockings, and the targets it collected while free.
struct FlightCounts {
    carried: bool,
    free_steps: u32,
    releases: u32,
    dockings: u32,
    targets_flown_to: u32,
}

impl FlightCounts {
    /// The counts from a state whose UAV is `carried` (or not).
    fn starting(carried: bool) -> Self {
        FlightCounts {
            carried,
            free_steps: 0,
            releases: 0,
            dockings: 0,
            targets_flown_to: 0,
        }
    }

    /// After a step that left the UAV `carried` (or not) and collected `new_targets`.
    fn after_step(&mut self, carried: bool, new_targets: u32) {
        self.free_steps += u32::from(!carried);
        self.releases += u32::from(self.carried && !carried);
        self.dockings += u32::from(!self.carried && carried);
        if !carried {
            self.targets_flown_to += new_targets;
        }
        self.carried = carried;
    }
}

/// The pairs of coalitions whose AGVs touch (their boxes closer than the contact
/// tolerance), the coalitions whose AGV touches a wall (its box within the tolerance of the
/// room's inner face), and how many such contacts began in an episode: the instruments
/// that tell the team's contacts apart (the rest are racks, and UAVs).
#[derive(Default)]
struct AgvContacts {
    touching: Vec<(usize, usize)>,
    begun: u32,
    at_wall: Vec<usize>,
    wall_begun: u32,
}

impl AgvContacts {
    fn after_step(&mut self, env: &Env, scene: &Scene) {
        let n = env.coalitions();
        if n < 2 {
            return;
        }
        let reach =
            |k: usize| 2.0 * scene.agv.half_extents_m[k] + scene.physics.contact_tolerance_m;
        let at: Vec<_> = (0..n).map(|c| env.state_of(c).agv_position).collect();
        let mut touching = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                let d = at[a] - at[b];
                if d.x.abs() < reach(0) && d.z.abs() < reach(2) {
                    touching.push((a, b));
                }
            }
        }
        self.begun += touching
            .iter()
            .filter(|p| !self.touching.contains(p))
            .count() as u32;
        self.touching = touching;
        let at_wall: Vec<usize> = (0..n).filter(|&c| touches_wall(scene, at[c])).collect();
        self.wall_begun += at_wall.iter().filter(|c| !self.at_wall.contains(c)).count() as u32;
        self.at_wall = at_wall;
    }
}

/// Whether an AGV centred at `position` touches one of the room's walls: its box reaches
/// within the contact tolerance of the inner face.
fn touches_wall(scene: &Scene, position: bevy::math::Vec3) -> bool {
    let (half, t) = (scene.agv.half_extents_m, scene.physics.contact_tolerance_m);
    position.x.abs() + half[0] + t >= scene.room.size_x_m / 2.0
        || position.z.abs() + half[2] + t >= scene.room.size_z_m / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_agv_touches_a_wall_when_its_box_reaches_the_inner_face() {
        // The paper's room: 50 m square, the AGV's half width 0.6 m, tolerance 0.01 m, so
        // its centre touches from 25 − 0.61 = 24.39 m off the middle, on either axis.
        let scene = Scene::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/warehouse-2x.ron"),
        )
        .unwrap();
        let at = |x: f32, z: f32| touches_wall(&scene, bevy::math::Vec3::new(x, 0.25, z));
        assert!(!at(0.0, 0.0));
        assert!(!at(24.3, -24.3));
        assert!(at(24.4, 0.0));
        assert!(at(-24.4, 3.0));
        assert!(at(5.0, 24.4));
        assert!(at(-10.0, -24.5));
    }
}
