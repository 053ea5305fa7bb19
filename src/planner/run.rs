//! `agvuav expert`: the planner over episodes back to back, with DART noise, DAgger or a
//! person's keys ([`KeyboardHands`]), every step written to a demo file.

use super::FlightObjective;
use super::Planner;
use super::dagger::{DAGGER_SOURCE, Dagger};
use super::team_writer::TeamWriter;
use crate::demo::{DemoHeader, DemoStep, DemoWriter};
use crate::keyboard_hands::KeyboardHands;
use crate::learn::batch::normal;
use crate::rng::{Rng, derive_seed};
use crate::scene::Scene;
use crate::sim::env::{Env, Transition};
use crate::sim::{Action, NO_ACTION};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;

/// What an expert run did; `expert` prints it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ExpertStats {
    pub scene: String,
    pub seed: u64,
    pub steps: u64,
    pub episodes: u64,
    pub finished_episodes: u64,
    pub completed_episodes: u64,
    /// Episodes stopped at `max_episode_steps` (DAgger), neither finished nor completed.
    pub cut_episodes: u64,
    pub collisions: u64,
    /// Mean return and length of the finished episodes: the reference cost.
    pub mean_episode_return: f64,
    pub mean_episode_steps: f64,
}

/// How much the expert drives and how often it decides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpertRun {
    /// Stop after this many env steps (the last episode may be cut)…
    pub steps: u64,
    /// …or, when set, after this many whole episodes (`steps` is then ignored).
    pub episodes: Option<u64>,
    /// Env steps each action is held for: the expert decides at steps `0, P, 2P, …` of an
    /// episode, as a policy with that decision period does.
    pub decision_period: u32,
    /// Standard deviation of Gaussian noise added to each decision before it is executed
    /// (DART, Laskey et al. 2017): the planner then shows how to recover from the states a
    /// cloned policy drifts into; the demo keeps its clean choice as each step's label.
    /// 0: no noise.
    pub noise: f32,
    /// Write only the decision steps and each episode's last step (a fifth of the file
    /// at period 5; `replay` refuses such a demo).
    pub decisions_only: bool,
    /// Stop an episode after this many env steps (a DAgger policy that is stuck would
    /// otherwise fill the demo with one place); `None`: the scene's limit.
    pub max_episode_steps: Option<u32>,
    /// In a `Free` scene: what the planner weighs a flight leg by.
    pub flights: FlightObjective,
    /// Drive as a person at the keyboard does ([`KeyboardHands`]): the planner is asked
    /// every env step, each entry is snapped to −1 / 0 / +1 and held for a person's
    /// reaction time; the demo is written as `record` writes one (source `keyboard`-style,
    /// decision period 1, no labels). `decision_period` and `noise` must be 1 and 0.
    pub keyboard: bool,
}

/// The demo header's `source` for a keyboard-style planner demo (`expert --keyboard`).
pub const KEYBOARD_PLANNER_SOURCE: &str = "keyboard-planner";

/// Runs the expert (episodes back to back, episode `e` seeded `derive_seed(seed, e)`),
/// writing every step to `out` when given (an existing file only when `replace`; see
/// [`DemoWriter::create`]); with `dagger`, the policy drives and the expert labels.
pub fn run_expert(
    scene: Arc<Scene>,
    run: ExpertRun,
    seed: u64,
    out: Option<&Path>,
    replace: bool,
    dagger: Option<Dagger>,
) -> std::io::Result<ExpertStats> {
    let period = run.decision_period.max(1);
    let mut env = Env::new(scene.clone());
    let coalitions = env.coalitions();
    if let Some(why) = Planner::cannot_finish(&scene) {
        return Err(std::io::Error::other(why));
    }
    let mut team = Planner::team(scene.clone());
    for expert in &mut team {
        expert.flight_objective = run.flights;
        expert.coarse_hands = run.keyboard;
    }
    if run.keyboard && (period != 1 || run.noise > 0.0 || dagger.is_some() || coalitions != 1) {
        return Err(std::io::Error::other(
            "a keyboard demo drives one coalition and decides every env step, \
             with no noise and no DAgger policy",
        ));
    }
    let mut hands = Hands {
        dagger,
        noise: run.noise,
        noise_rng: Rng::new(derive_seed(seed, 0xda27)),
        beta_rng: Rng::new(derive_seed(seed, 0xda66)),
        keys: run
            .keyboard
            .then(|| KeyboardHands::new(scene.physics.step_hz)),
    };
    let mut writer = match out {
        Some(path) => Some(open_demo(
            &scene,
            seed,
            &run,
            dagger.is_some(),
            path,
            replace,
            coalitions,
        )?),
        None => None,
    };
    let mut stats = ExpertStats {
        scene: scene.name.clone(),
        seed,
        ..Default::default()
    };
    let (mut returns, mut lengths) = (0.0, 0.0);
    let mut need_reset = true;
    let mut obs: Vec<f32> = Vec::new();
    let action_len = scene.action_len();
    let mut actions = vec![NO_ACTION; coalitions];
    let mut labels = vec![NO_ACTION; coalitions];
    let done = |stats: &ExpertStats| match run.episodes {
        Some(n) => stats.finished_episodes + stats.cut_episodes >= n,
        None => stats.steps >= run.steps,
    };
    let obs_len = env.layout().len();
    while !done(&stats) {
        if need_reset {
            let episode_seed = derive_seed(seed, stats.episodes);
            env.reset_in_place(episode_seed);
            Planner::begin_team(&mut team, &mut env);
            if let Some(keys) = hands.keys.as_mut() {
                keys.release();
            }
            if let Some(w) = writer.as_mut() {
                w.begin_episode(stats.episodes, episode_seed)?;
            }
            stats.episodes += 1;
            need_reset = false;
        }
        obs.clear();
        obs.extend_from_slice(env.observations());
        let step_in_episode = env.episode().step;
        if step_in_episode.is_multiple_of(period) {
            labels = Planner::act_team(&mut team, &mut env);
            hands.execute(&labels, &obs, obs_len, action_len, &mut actions);
        }
        let transitions = env.step_all_in_place(&actions).to_vec();
        let t = transitions[0];
        let cut = !(t.terminated || t.truncated)
            && run
                .max_episode_steps
                .is_some_and(|cap| env.episode().step >= cap);
        let kept = !run.decisions_only
            || step_in_episode.is_multiple_of(period)
            || t.terminated
            || t.truncated
            || cut;
        if let Some(w) = writer.as_mut().filter(|_| kept) {
            let labelled = run.noise > 0.0 || dagger.is_some();
            let labels = labelled.then_some(&labels[..]);
            write_step(w, step_in_episode, &obs, &actions, labels, &transitions)?;
        }
        stats.steps += 1;
        stats.collisions += transitions
            .iter()
            .map(|t| u64::from(t.info.new_collisions))
            .sum::<u64>();
        if t.terminated || t.truncated {
            stats.finished_episodes += 1;
            stats.completed_episodes += u64::from(t.terminated);
            // With several coalitions, the team's return (as `eval` reports it).
            returns += transitions
                .iter()
                .map(|t| t.episode.episode_return)
                .sum::<f64>();
            lengths += f64::from(t.episode.step);
            need_reset = true;
        } else if cut {
            stats.cut_episodes += 1;
            need_reset = true;
        }
        if need_reset && let Some(w) = writer.as_mut() {
            w.end_episode()?;
        }
    }
    if let Some(w) = writer {
        w.finish()?;
    }
    if stats.finished_episodes > 0 {
        stats.mean_episode_return = returns / stats.finished_episodes as f64;
        stats.mean_episode_steps = lengths / stats.finished_episodes as f64;
    }
    Ok(stats)
}

/// The demo file a run writes to, its header naming where its steps come from.
fn open_demo(
    scene: &Scene,
    seed: u64,
    run: &ExpertRun,
    dagger: bool,
    path: &Path,
    replace: bool,
    coalitions: usize,
) -> std::io::Result<TeamWriter> {
    let source = if dagger {
        DAGGER_SOURCE
    } else if run.keyboard {
        KEYBOARD_PLANNER_SOURCE
    } else {
        "planner"
    };
    let mut header = DemoHeader::new(scene, seed, source);
    header.decision_period = run.decision_period.max(1);
    header.decisions_only = run.decisions_only;
    Ok(TeamWriter::new(
        DemoWriter::create(path, &header, replace)?,
        coalitions,
    ))
}

/// What turns the planner's choices into the executed actions: DAgger's policy, DART's
/// noise, a person's keys.
struct Hands<'a> {
    dagger: Option<Dagger<'a>>,
    noise: f32,
    noise_rng: Rng,
    beta_rng: Rng,
    keys: Option<KeyboardHands>,
}

impl Hands<'_> {
    /// Each coalition's executed action from its label (the planner's choice) and its
    /// observation (a row of `obs`).
    fn execute(
        &mut self,
        labels: &[Action],
        obs: &[f32],
        obs_len: usize,
        action_len: usize,
        actions: &mut [Action],
    ) {
        for (c, action) in actions.iter_mut().enumerate() {
            let own = &obs[c * obs_len..(c + 1) * obs_len];
            *action = match self.dagger {
                Some(d) => d.executed(own, labels[c], &mut self.beta_rng),
                None => labels[c],
            };
            if self.noise > 0.0 {
                for a in action[..action_len].iter_mut() {
                    *a = (*a + self.noise * normal(&mut self.noise_rng)).clamp(-1.0, 1.0);
                }
            }
        }
        if let (Some(keys), [action]) = (self.keys.as_mut(), actions) {
            *action = keys.press(action);
        }
    }
}

/// Every coalition's step (`obs` one row each) into the demo, with the planner's labels
/// where the executed actions differ from them by design (noise, DAgger).
fn write_step(
    writer: &mut TeamWriter,
    step: u32,
    obs: &[f32],
    actions: &[Action],
    labels: Option<&[Action]>,
    transitions: &[Transition],
) -> std::io::Result<()> {
    let obs_len = obs.len() / actions.len().max(1);
    for (c, t) in transitions.iter().enumerate() {
        let demo_step = DemoStep {
            episode: 0,
            step,
            obs: obs[c * obs_len..(c + 1) * obs_len].to_vec(),
            action: actions[c],
            reward: t.reward,
            terms: t.info,
            terminated: t.terminated,
            truncated: t.truncated,
            label: labels.map(|l| l[c]),
        };
        writer.step(c, demo_step)?;
    }
    Ok(())
}
