//! The learning commands: `train`, `eval`, `export`, `config` and `gym`, with the
//! defaults they share with `experiment` (the scene's config and demo).

use super::window::{View, train_in_window};
use super::{
    DEFAULT_SCENE, load_policy, load_scene, print_report, resolve_scene_path, shipped_demo,
};
use crate::learn::gym_train::{GymRun, GymTask, train_gym_task};
use std::path::{Path, PathBuf};

/// Copies what acting needs from a checkpoint (meta, normalisation, the policy's
/// weights) to a small folder that `eval` and `watch` read, e.g. to ship a policy.
#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// A run folder or checkpoint folder.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The folder to write; an existing one is refused unless --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing --out (it is moved aside to <out>.replaced-N, not deleted).
    #[arg(long)]
    pub force: bool,
    /// The policy ships with these switches set.
    #[command(flatten)]
    pub switches: PolicySwitches,
}

/// Switches a trained policy's action masks and guide on or off whatever its config
/// says: `eval` runs it so, `export` ships it so.
#[derive(clap::Args, Debug, Default)]
pub struct PolicySwitches {
    /// The release mask (`final_flight_release`: the carried UAV flies off only where one
    /// flight takes every target left).
    #[arg(long)]
    pub final_flight_release: Option<bool>,
    /// The lift mask (`final_flight_lift`: where the release is masked, the carried UAV
    /// is held down).
    #[arg(long)]
    pub final_flight_lift: Option<bool>,
    /// The path guide's line of sight (`path_guide_in_sight`: beside a face, the guide
    /// points along it, not across the corner ahead).
    #[arg(long)]
    pub path_guide_in_sight: Option<bool>,
}

impl PolicySwitches {
    /// Whether any switch is given.
    fn any(&self) -> bool {
        self.final_flight_release.is_some()
            || self.final_flight_lift.is_some()
            || self.path_guide_in_sight.is_some()
    }

    /// Sets the switches given on `policy`.
    fn apply(&self, policy: &mut crate::loaded_policy::LoadedPolicy) -> Result<(), String> {
        let release =
            |policy: &mut crate::loaded_policy::LoadedPolicy| match self.final_flight_release {
                Some(on) => policy
                    .set_final_flight_release(on)
                    .map_err(|e| format!("error: --final-flight-release: {e}")),
                None => Ok(()),
            };
        let lift = |policy: &mut crate::loaded_policy::LoadedPolicy| match self.final_flight_lift {
            Some(on) => policy
                .set_final_flight_lift(on)
                .map_err(|e| format!("error: --final-flight-lift: {e}")),
            None => Ok(()),
        };
        // The lift mask needs the release mask: on, the release first; off, the lift.
        if self.final_flight_release == Some(false) {
            lift(policy)?;
            release(policy)?;
        } else {
            release(policy)?;
            lift(policy)?;
        }
        if let Some(on) = self.path_guide_in_sight {
            policy
                .set_path_guide_in_sight(on)
                .map_err(|e| format!("error: --path-guide-in-sight: {e}"))?;
        }
        Ok(())
    }
}

impl ExportArgs {
    pub fn run(self) -> Result<(), String> {
        let ExportArgs {
            checkpoint,
            out,
            force,
            switches,
        } = self;
        (|| {
            if out.exists() && !force {
                return Err(crate::guard::exists_error(
                    &out,
                    "an exported policy or other folder",
                ));
            }
            let dir = crate::loaded_policy::checkpoint_folder(&resolve_scene_path(&checkpoint));
            let meta = crate::learn::checkpoint::CheckpointMeta::load(&dir)?;
            let mut policy = crate::loaded_policy::LoadedPolicy::load(&dir, &meta.layout)?;
            switches.apply(&mut policy)?;
            let bytes = policy.export(&dir, &out)?;
            println!(
                "wrote {} ({} model, {:.1} MB)",
                out.display(),
                meta.algo.name(),
                bytes as f64 / 1e6
            );
            Ok(())
        })()
        .map_err(|e: String| {
            if e.starts_with("error:") {
                e
            } else {
                format!("error: {e}")
            }
        })
    }
}

/// Trains one of the paper's models on a scene, headless (`--no-render`), with
/// checkpoints, resume and Rerun curves.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    #[arg(long, value_enum)]
    pub algo: crate::learn::config::Model,
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    /// Demonstrations for bc, gail, iadrl and ppo-cma-gail (default: the scene's shipped
    /// keyboard demo, demos/keyboard-<scene>.ron, else its planner demo,
    /// demos/planner-<scene>.ron). Several files (repeat
    /// the flag, or separate with commas) are pooled; DAgger demos (`expert --dagger`)
    /// feed behaviour cloning but not the discriminator.
    #[arg(long, value_delimiter = ',')]
    pub demos: Vec<PathBuf>,
    /// A RON config (see configs/); default: configs/<scene name>/<algo>.ron where it
    /// exists, else the paper's setup for --algo.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Parallel env instances (overrides the config).
    #[arg(long)]
    pub envs: Option<usize>,
    /// Env steps to train for in all (overrides the config's total_steps).
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Train without a window. Without it, a window shows env 0 and the progress as
    /// the run goes (closing it stops the run with a checkpoint).
    #[arg(long)]
    pub no_render: bool,
    /// Write the Rerun log to this .rrd file.
    #[arg(long, conflicts_with = "rerun")]
    pub rrd: Option<PathBuf>,
    /// Stream the Rerun log live: to URL, or to a local viewer (started if none runs).
    #[arg(long, num_args = 0..=1, value_name = "URL")]
    pub rerun: Option<Option<String>>,
    /// Run folder: checkpoint/ and progress.jsonl (default: runs/<algo>-<scene>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue from <out>/checkpoint. Without it, an --out that holds a run is refused.
    #[arg(long)]
    pub resume: bool,
    /// Start over in an --out that holds a run: the old run is moved aside to
    /// <out>.replaced-N, not deleted.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Start from this trained policy (a checkpoint or an exported policy): its
    /// networks and normalisation, no behaviour-cloning pretraining.
    #[arg(long, value_name = "DIR", conflicts_with = "resume")]
    pub init_from: Option<PathBuf>,
    /// With --init-from: this many behaviour-cloning minibatch steps on the demos
    /// (bc.minibatch, bc.learning_rate) before the first iteration, from that policy.
    #[arg(long, value_name = "N", default_value_t = 0, requires = "init_from")]
    pub finetune_updates: usize,
    /// Use only the first N env steps of the demos (in the order given).
    #[arg(long, value_name = "N")]
    pub demo_steps: Option<usize>,
    /// The Rerun recording id, so the .rrd files of a run's resumed segments open as
    /// one recording (default: a new id per invocation).
    #[arg(long, value_name = "ID")]
    pub recording: Option<String>,
    /// Log one of env 0's trajectories in 3D every this many of its episodes.
    #[arg(long, default_value_t = 5)]
    pub trajectory_every: u64,
    /// Print the summary as JSON at the end (and no progress line).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub view: View,
}

impl TrainArgs {
    pub fn run(self) -> Result<(), String> {
        let TrainArgs {
            algo,
            scene,
            demos,
            config,
            envs,
            steps,
            seed,
            no_render,
            rrd,
            rerun,
            out,
            resume,
            force,
            init_from,
            finetune_updates,
            demo_steps,
            recording,
            trajectory_every,
            json,
            view,
        } = self;
        let scene_path = resolve_scene_path(&scene);
        let scene = load_scene(&scene_path)?;
        let mut config = match &config {
            Some(path) => crate::learn::config::TrainConfig::load(&resolve_scene_path(path))
                .map_err(|e| format!("error: {e}"))?,
            None => default_config(&scene, algo)?,
        };
        if let Some(envs) = envs {
            config.envs = envs;
        }
        if let Some(steps) = steps {
            config.total_steps = steps;
        }
        let mut demos: Vec<PathBuf> = demos.iter().map(|d| resolve_scene_path(d)).collect();
        let default = default_demo(&scene);
        if demos.is_empty() && algo.needs_demos() && default.exists() {
            demos.push(default);
        }
        let options = crate::train::TrainOptions {
            model: algo,
            scene: scene.clone(),
            demos,
            config,
            seed,
            rrd,
            rerun,
            out: out
                .unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}", algo.name(), scene.name))),
            resume,
            trajectory_every,
            progress: !json,
            live: None,
            demo_steps,
            recording,
            steps_done: None,
            init_from: init_from.map(|d| resolve_scene_path(&d)),
            finetune_updates,
            existing: if force {
                crate::train::ExistingRun::MoveAside
            } else {
                crate::train::ExistingRun::Refuse
            },
        };
        if let Some(rrd) = options.rrd.as_ref().filter(|p| p.exists() && !force) {
            return Err(format!(
                "error: {}",
                crate::guard::exists_error(
                    rrd,
                    "a Rerun log; a resumed run's segment goes to a new file"
                )
            ));
        }
        let stop = crate::train::stop_on_ctrl_c();
        let summary = if no_render {
            rayon::scope(|_| crate::train::train(&options, stop))
        } else {
            // A refused run folder is said before the window opens, not in its HUD.
            drop(crate::train::claim_run_folder(&options).map_err(|e| format!("error: {e}"))?);
            train_in_window(options, &scene_path, seed, view, stop)?
        }
        .map_err(|e| format!("error: {e}"))?;
        print_report(json, &summary, || {
            format!(
                "{}: {} iterations, {} env steps, {} episodes in {:.1} s ({:.0} steps/s); checkpoint {}{}",
                summary.model,
                summary.iterations,
                summary.env_steps,
                summary.episodes,
                summary.seconds,
                summary.steps_per_s,
                summary.checkpoint,
                if summary.interrupted {
                    " (interrupted)"
                } else {
                    ""
                }
            )
        });
        Ok(())
    }
}

/// Prints a model's default config (the paper's setup) as RON, to copy and edit.
#[derive(clap::Args, Debug)]
pub struct ConfigArgs {
    #[arg(long, value_enum)]
    pub algo: crate::learn::config::Model,
}

impl ConfigArgs {
    pub fn run(self) -> Result<(), String> {
        let ConfigArgs { algo } = self;
        println!(
            "{}",
            crate::learn::config::TrainConfig::for_model(algo).to_ron()
        );
        Ok(())
    }
}

/// Evaluates a checkpoint (or a random policy) headless: completion, steps, collisions
/// and return, mean ± std over N episodes.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// A checkpoint folder, or a run folder holding checkpoint/.
    #[arg(long, required_unless_present_any = ["random", "planner"])]
    pub checkpoint: Option<PathBuf>,
    /// Evaluate uniform random actions instead (the baseline).
    #[arg(long, conflicts_with_all = ["checkpoint", "planner"])]
    pub random: bool,
    /// Evaluate the A* planner expert instead (the reference cost).
    #[arg(long, conflicts_with = "checkpoint")]
    pub planner: bool,
    /// With `--planner` on a `Free`-flight scene: what it weighs a flight leg by
    /// (`return`, the task's objective; `steps`, time; `always`, fly whenever in range).
    #[arg(long, value_enum, default_value_t = crate::planner::FlightObjective::Return, requires = "planner")]
    pub flights: crate::planner::FlightObjective,
    /// Env steps each action is held for. Default: the checkpoint's period; for
    /// `--random` and `--planner` the trained models' default (5), so the baseline
    /// acts at the same period as the models it is compared with.
    #[arg(long)]
    pub decision_period: Option<u32>,
    /// Sample actions from the policy's Gaussian (as in training) instead of its mean.
    #[arg(long)]
    pub stochastic: bool,
    /// The AGV's safety field at this margin (metres; 0: off) whatever the checkpoint's
    /// config says, for a policy that commands the AGV along its path
    /// (`agv_path_velocity_gain`): what the field alone does to a policy trained without.
    #[arg(long, requires = "checkpoint")]
    pub agv_safety_margin: Option<f32>,
    /// The policy runs with these switches set.
    #[command(flatten)]
    pub switches: PolicySwitches,
    /// Default: the scene the checkpoint was trained on (scenes/<name>.ron).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
    /// Begin each episode at a state of this demo (one coalition, every step) instead of a
    /// fresh layout: at most `--before-events` env steps before one of its pick-ups, cut
    /// `--episode-steps` later; the figures count from that state on (completion: the share
    /// of the targets left there). Which stretch of the task a policy has learnt.
    #[arg(long, conflicts_with = "planner")]
    pub from_demo: Option<PathBuf>,
    /// With `--from-demo`: how far before a pick-up (or docking) the state is drawn.
    #[arg(long, default_value_t = 200, requires = "from_demo")]
    pub before_events: u32,
    /// With `--from-demo`: the dockings of the demo's UAV anchor the states too (a Free
    /// scene), as `demo_starts.anchor_dockings` in training.
    #[arg(long, requires = "from_demo")]
    pub anchor_dockings: bool,
    /// With `--from-demo`: env steps each episode runs from its state before it is cut.
    #[arg(long, default_value_t = 1000, requires = "from_demo")]
    pub episode_steps: u32,
}

impl EvalArgs {
    pub fn run(self) -> Result<(), String> {
        let EvalArgs {
            checkpoint,
            random,
            planner,
            flights,
            decision_period,
            stochastic,
            agv_safety_margin,
            switches,
            scene,
            episodes,
            seed,
            json,
            from_demo,
            before_events,
            anchor_dockings,
            episode_steps,
        } = self;
        use crate::train::Driver;
        // `--random` is the other side of `--checkpoint` (clap requires one of them).
        let _ = random;
        let (scene, policy) = match checkpoint {
            Some(dir) => {
                let (_, scene, mut policy) = load_policy(&dir, scene)?;
                if let Some(margin) = agv_safety_margin {
                    policy
                        .trainer
                        .set_agv_safety_margin(margin, &scene)
                        .map_err(|e| format!("error: --agv-safety-margin: {e}"))?;
                }
                switches.apply(&mut policy)?;
                (scene, Some(policy))
            }
            None if switches.any() || agv_safety_margin.is_some() => {
                return Err("error: --agv-safety-margin, --final-flight-release, --final-flight-lift \
                     and --path-guide-in-sight switch a trained policy's masks: they need --checkpoint"
                    .into());
            }
            None => (
                load_scene(&scene.unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE)))?,
                None,
            ),
        };
        let default_period = crate::learn::config::TrainConfig::default().decision_period;
        let (driver, period) = match &policy {
            Some(p) => (
                Driver::Policy {
                    policy: p,
                    stochastic,
                },
                p.trainer.config.decision_period,
            ),
            None if planner => {
                if let Some(why) = crate::planner::Planner::cannot_finish(&scene) {
                    return Err(format!("error: {why}"));
                }
                (Driver::Planner(flights), default_period)
            }
            None => (Driver::Random, default_period),
        };
        let period = decision_period.unwrap_or(period);
        if period == 0 {
            return Err("error: --decision-period must be at least 1".to_string());
        }
        let from_demo = match from_demo {
            Some(path) => {
                let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
                let starts =
                    crate::train::load_demo_starts(&[path], &layout, None, anchor_dockings)
                        .map_err(|e| format!("error: {e}"))?;
                Some(crate::train::FromDemo {
                    starts: std::sync::Arc::new(starts),
                    before_events,
                    episode_steps,
                })
            }
            None => None,
        };
        let report =
            crate::train::evaluate_from(scene, driver, period, episodes, seed, from_demo.as_ref());
        print_report(json, &report, || {
            format!(
                "{}{} (decision period {}) on {}, {} episodes: completion {:.3} ± {:.3} ({:.0} % completed), steps {:.0} ± {:.0}, collisions {:.2} ± {:.2}, return {:.2} ± {:.2}",
                report.policy,
                if report.stochastic { " (sampled)" } else { "" },
                report.decision_period,
                report.scene,
                report.episodes,
                report.completion_rate,
                report.completion_std,
                100.0 * report.completed_episodes,
                report.mean_steps,
                report.std_steps,
                report.mean_collisions,
                report.std_collisions,
                report.mean_return,
                report.std_return
            )
        });
        Ok(())
    }
}

/// Trains PPO-CMA or PPO on a gym port (the paper's §4.1 check).
#[derive(clap::Args, Debug)]
pub struct GymArgs {
    #[arg(long, value_enum, default_value = "pendulum")]
    pub env: GymTask,
    #[arg(long, value_enum, default_value = "ppo-cma")]
    pub algo: crate::learn::config::Model,
    #[arg(long, default_value_t = 50)]
    pub iterations: usize,
    #[arg(long, default_value_t = 4000)]
    pub samples: usize,
    /// Policy learning rate (default: the algorithm's).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Initial exploration std of the policy.
    #[arg(long, default_value_t = 1.0)]
    pub initial_std: f32,
    /// Env steps each action is held for (frame skip; 1 = the plain task).
    #[arg(long, default_value_t = 1)]
    pub decision_period: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object (every iteration's report) at the end.
    #[arg(long)]
    pub json: bool,
}

impl GymArgs {
    pub fn run(self) -> Result<(), String> {
        let task = GymRun {
            env: self.env,
            algo: self.algo,
            iterations: self.iterations,
            samples: self.samples,
            lr: self.lr,
            initial_std: self.initial_std,
            decision_period: self.decision_period,
            seed: self.seed,
        };
        let json = self.json;
        let reports = rayon::scope(|_| {
            train_gym_task(&task, |r| {
                if !json {
                    println!(
                        "iteration {:3}  steps {:7}  episodes {:3}  mean return {:9.2}  std {:?}  losses {:?}",
                        r.iteration,
                        r.env_steps,
                        r.episodes.len(),
                        r.mean_episode_return,
                        r.policy_std,
                        r.losses
                    );
                }
            })
        })?;
        if json {
            println!(
                "{}",
                serde_json::to_string(&reports).expect("reports serialise")
            );
        }
        Ok(())
    }
}

/// The demo `train` and `experiment` learn from by default: the 10,000-step keyboard demo
/// of `scene` where one is shipped (`demos/keyboard-<name>.ron`, what a person records),
/// else its planner demo.
pub(super) fn default_demo(scene: &crate::scene::Scene) -> PathBuf {
    let keyboard = resolve_scene_path(Path::new(&format!("demos/keyboard-{}.ron", scene.name)));
    if keyboard.exists() {
        keyboard
    } else {
        shipped_demo(scene)
    }
}

/// The config `train --algo M` uses without `--config`: `configs/<scene>/<M>.ron` where it
/// exists (what `experiment` runs), else the paper's setup for M.
pub(super) fn default_config(
    scene: &crate::scene::Scene,
    model: crate::learn::config::Model,
) -> Result<crate::learn::config::TrainConfig, String> {
    let shipped = resolve_scene_path(Path::new(&format!(
        "configs/{}/{}.ron",
        scene.name,
        model.name()
    )));
    if shipped.exists() {
        eprintln!(
            "note: using {} (the scene's config for {}; --config picks another)",
            shipped.display(),
            model.name()
        );
        crate::learn::config::TrainConfig::load(&shipped).map_err(|e| format!("error: {e}"))
    } else {
        Ok(crate::learn::config::TrainConfig::for_model(model))
    }
}
