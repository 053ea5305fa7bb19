//! The data commands: `rollout` (a fixed policy's statistics), `expert` (the planner's
//! demos, keyboard demos, DAgger) and `demo info`.

use super::{DEFAULT_SCENE, load_scene, print_report, resolve_scene_path};
use crate::rollout::{Policy, rollout};
use std::path::PathBuf;

/// Runs episodes back to back under a fixed policy and prints their statistics.
#[derive(clap::Args, Debug)]
pub struct RolloutArgs {
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    #[arg(long, value_enum, default_value = "random")]
    pub policy: Policy,
    #[arg(long, default_value_t = 10_000)]
    pub steps: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

impl RolloutArgs {
    pub fn run(self) -> Result<(), String> {
        let RolloutArgs {
            scene,
            policy,
            steps,
            seed,
            json,
        } = self;
        load_scene(&scene).map(|scene| {
                let stats = rollout(scene, policy, steps, seed);
                print_report(json, &stats, || {
                    format!(
                        "scene {}: {} steps, {} episodes ({} finished, {} completed), return {:.2} \
                         (mean per finished episode {:.2}), {} collisions, {} targets collected, hash {}",
                        stats.scene,
                        stats.steps,
                        stats.episodes,
                        stats.finished_episodes,
                        stats.completed_episodes,
                        stats.total_return,
                        stats.mean_episode_return,
                        stats.collisions,
                        stats.targets_collected,
                        stats.trajectory_hash
                    )
                });
            })
    }
}

/// Drives with the scripted planner (A* + lift) headless; writes a demo file.
#[derive(clap::Args, Debug)]
pub struct ExpertArgs {
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    /// Env steps to drive (the paper's demo size); the last episode may be cut.
    #[arg(long, default_value_t = 10_000)]
    pub steps: u64,
    /// Drive this many whole episodes (layouts) instead of `--steps`.
    #[arg(long, conflicts_with = "steps")]
    pub episodes: Option<u64>,
    /// Env steps each decision is held for (the trained models' period; default 5, and
    /// 1 with --keyboard).
    #[arg(long)]
    pub decision_period: Option<u32>,
    /// Drive as a person at the window's keys does: each entry −1 / 0 / +1, a key
    /// changing no faster than a person reacts (0.2 s), recorded every env step with no
    /// clean label, as `record` writes a person's drive (docs/demos.md).
    #[arg(long, conflicts_with_all = ["noise", "dagger"])]
    pub keyboard: bool,
    /// Gaussian noise (std) added to each executed decision (DART); the demo keeps
    /// the planner's clean choice as the label learners imitate.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f32,
    /// DAgger: this trained policy (a run or checkpoint folder) drives and the planner
    /// labels each decision; the demo then covers the states the policy reaches.
    #[arg(long)]
    pub dagger: Option<PathBuf>,
    /// With --dagger: the share of decisions the planner executes itself.
    #[arg(long, default_value_t = 0.0, requires = "dagger")]
    pub beta: f32,
    /// Stop each episode after this many env steps (default: the scene's limit).
    #[arg(long)]
    pub max_episode_steps: Option<u32>,
    /// Write only the decision steps (a fifth of the file at period 5): enough for
    /// training, not for `replay`.
    #[arg(long)]
    pub decisions_only: bool,
    /// On a `Free`-flight scene: what the planner weighs a flight leg by (`return`,
    /// `steps` or `always`; see docs/environment.md).
    #[arg(long, value_enum, default_value_t = crate::planner::FlightObjective::Return)]
    pub flights: crate::planner::FlightObjective,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The demo file to write (omit to only print the statistics). An existing file is
    /// refused unless --force.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file (once the new demo is complete).
    #[arg(long, requires = "out")]
    pub force: bool,
    #[arg(long)]
    pub json: bool,
}

impl ExpertArgs {
    pub fn run(self) -> Result<(), String> {
        let ExpertArgs {
            scene,
            steps,
            episodes,
            decision_period,
            keyboard,
            noise,
            dagger,
            beta,
            max_episode_steps,
            decisions_only,
            flights,
            seed,
            out,
            force,
            json,
        } = self;
        load_scene(&scene).and_then(|scene| {
            let decision_period = decision_period.unwrap_or(if keyboard { 1 } else { 5 });
            if keyboard && decision_period != 1 {
                return Err("error: --keyboard decides every env step, as a person at the keys does; drop --decision-period".into());
            }
            let run = crate::planner::ExpertRun { steps, episodes, decision_period, noise, max_episode_steps, decisions_only, flights, keyboard };
            let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
            let policy = dagger
                .map(|dir| crate::loaded_policy::LoadedPolicy::load(&resolve_scene_path(&dir), &layout))
                .transpose()
                .map_err(|e| format!("error: {e}"))?;
            if !(0.0..=1.0).contains(&beta) {
                return Err(format!("error: --beta is a share of decisions, in [0, 1]; got {beta}"));
            }
            let dagger = policy.as_ref().map(|policy| crate::planner::Dagger { policy, beta });
            if let Some(why) = crate::planner::Planner::cannot_finish(&scene) {
                return Err(format!("error: {why}"));
            }
            let stats = crate::planner::run_expert(scene, run, seed, out.as_deref(), force, dagger)
                .map_err(|e| format!("error: cannot write the demo file: {e}"))?;
            print_report(json, &stats, || {
                format!(
                    "{} on {}: {} steps, {} episodes ({} finished, {} completed, {} cut), {} collisions, \
                     mean finished-episode return {:.2} over {:.0} steps{}",
                    if policy.is_some() { "policy labelled by the planner (DAgger)" } else if keyboard { "planner at the keyboard" } else { "planner" },
                    stats.scene,
                    stats.steps,
                    stats.episodes,
                    stats.finished_episodes,
                    stats.completed_episodes,
                    stats.cut_episodes,
                    stats.collisions,
                    stats.mean_episode_return,
                    stats.mean_episode_steps,
                    out.map(|p| format!("; wrote {}", p.display())).unwrap_or_default()
                )
            });
            Ok(())
        })
    }
}

/// Prints a demo's header, steps, episodes and mean return.
#[derive(clap::Args, Debug)]
pub struct DemoInfoArgs {
    pub file: PathBuf,
    #[arg(long)]
    pub json: bool,
}

impl DemoInfoArgs {
    pub fn run(self) -> Result<(), String> {
        let DemoInfoArgs { file, json } = self;
        let (file, partial) = crate::demo::locate(&file);
        crate::demo::Demo::load(&file).map_err(|e| format!("error: {e}")).map(|demo| {
                let info = crate::demo::DemoInfo { partial, ..demo.info(&file) };
                print_report(json, &info, || {
                    format!(
                        "{}: scene {} (hash {}), layout v{} ({} entries), seed {}, recorded {} by {}\n\
                         {} steps, {} episodes ({} finished, {} completed), mean return {:.2}, \
                         mean finished-episode length {:.0} steps{}{}",
                        info.file,
                        info.scene,
                        info.scene_hash,
                        info.layout_version,
                        info.obs_len,
                        info.seed,
                        info.date,
                        info.source,
                        info.steps,
                        info.episodes,
                        info.finished_episodes,
                        info.completed_episodes,
                        info.mean_return,
                        info.mean_steps_per_finished_episode,
                        if info.truncated { "; the file is cut after its last complete step" } else { "" },
                        info.partial.as_ref().map(|n| format!("\n{n}")).unwrap_or_default()
                    )
                });
            })
    }
}
