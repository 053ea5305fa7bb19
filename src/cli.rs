//! The command line: each sub-command parses its flags and calls one function.

use crate::bench::bench_env;
use crate::rollout::{Policy, rollout};
use crate::scene::Scene;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

/// The bundled paper scene, opened when no scene is named.
pub const DEFAULT_SCENE: &str = "scenes/warehouse.ron";

#[derive(Parser, Debug)]
#[command(
    name = "agvuav",
    version,
    about = "AGV–UAV transport coalition simulator"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Opens the window on a scene and drives the coalition with keyboard or gamepad.
    Play {
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        /// Seed of the first episode.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[command(flatten)]
        view: View,
    },
    /// Opens the window in record mode: every step you drive goes to a demo file.
    Record {
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        /// The demo file (default: demos/human-<scene>-<time>.ron).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Stop after this many recorded steps (paper §4.2.1: 10,000).
        #[arg(long, default_value_t = 10_000)]
        steps: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[command(flatten)]
        view: View,
    },
    /// Plays a demo file back in the window.
    Replay {
        file: PathBuf,
        /// The scene (default: scenes/<the demo's scene name>.ron).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Steps per tick (1 = real time; + and - change it in the window).
        #[arg(long, default_value_t = 1)]
        speed: usize,
        /// Run the first N steps at once, then show (with --screenshot: the picture at
        /// step N).
        #[arg(long, default_value_t = 0)]
        from_step: usize,
        #[command(flatten)]
        view: View,
    },
    /// Opens the window with a trained policy driving; a key or a stick takes over.
    Watch {
        /// A checkpoint folder, or a run folder holding checkpoint/.
        #[arg(long)]
        checkpoint: PathBuf,
        /// Default: the scene the checkpoint was trained on (scenes/<name>.ron).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[command(flatten)]
        view: View,
    },
    /// Runs episodes back to back under a fixed policy and prints their statistics.
    Rollout {
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        #[arg(long, value_enum, default_value = "random")]
        policy: Policy,
        #[arg(long, default_value_t = 10_000)]
        steps: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Drives with the scripted planner (A* + lift) headless; writes a demo file.
    Expert {
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        /// Env steps to drive (the paper's demo size); the last episode may be cut.
        #[arg(long, default_value_t = 10_000)]
        steps: u64,
        /// Drive this many whole episodes (layouts) instead of `--steps`.
        #[arg(long, conflicts_with = "steps")]
        episodes: Option<u64>,
        /// Env steps each decision is held for (the trained models' period; default 5, and
        /// 1 with --keyboard).
        #[arg(long)]
        decision_period: Option<u32>,
        /// Drive as a person at the window's keys does: each entry −1 / 0 / +1, a key
        /// changing no faster than a person reacts (0.2 s), recorded every env step with no
        /// clean label, as `record` writes a person's drive (docs/demos.md).
        #[arg(long, conflicts_with_all = ["noise", "dagger"])]
        keyboard: bool,
        /// Gaussian noise (std) added to each executed decision (DART); the demo keeps
        /// the planner's clean choice as the label learners imitate.
        #[arg(long, default_value_t = 0.0)]
        noise: f32,
        /// DAgger: this trained policy (a run or checkpoint folder) drives and the planner
        /// labels each decision; the demo then covers the states the policy reaches.
        #[arg(long)]
        dagger: Option<PathBuf>,
        /// With --dagger: the share of decisions the planner executes itself.
        #[arg(long, default_value_t = 0.0, requires = "dagger")]
        beta: f32,
        /// Stop each episode after this many env steps (default: the scene's limit).
        #[arg(long)]
        max_episode_steps: Option<u32>,
        /// Write only the decision steps (a fifth of the file at period 5): enough for
        /// training, not for `replay`.
        #[arg(long)]
        decisions_only: bool,
        /// On a `Free`-flight scene: what the planner weighs a flight leg by (`return`,
        /// `steps` or `always`; see docs/environment.md).
        #[arg(long, value_enum, default_value_t = crate::expert::FlightObjective::Return)]
        flights: crate::expert::FlightObjective,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The demo file to write (omit to only print the statistics).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Copies what acting needs from a checkpoint (meta, normalisation, the policy's
    /// weights) to a small folder that `eval` and `watch` read, e.g. to ship a policy.
    Export {
        /// A run folder or checkpoint folder.
        #[arg(long)]
        checkpoint: PathBuf,
        /// The folder to write (replaced if it exists).
        #[arg(long)]
        out: PathBuf,
    },
    /// Demonstration files.
    Demo {
        #[command(subcommand)]
        what: DemoCommand,
    },
    /// Trains one of the paper's models on a scene, headless (`--no-render`), with
    /// checkpoints, resume and Rerun curves.
    Train {
        #[arg(long, value_enum)]
        algo: crate::learn::config::Model,
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        /// Demonstrations for bc, gail, iadrl and ppo-cma-gail (default: the scene's shipped
        /// keyboard demo, demos/keyboard-<scene>.ron, else its planner demo,
        /// demos/planner-<scene>.ron). Several files (repeat
        /// the flag, or separate with commas) are pooled; DAgger demos (`expert --dagger`)
        /// feed behaviour cloning but not the discriminator.
        #[arg(long, value_delimiter = ',')]
        demos: Vec<PathBuf>,
        /// A RON config (see configs/); default: configs/<scene name>/<algo>.ron where it
        /// exists, else the paper's setup for --algo.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Parallel env instances (overrides the config).
        #[arg(long)]
        envs: Option<usize>,
        /// Env steps to train for in all (overrides the config's total_steps).
        #[arg(long)]
        steps: Option<u64>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Train without a window. Without it, a window shows env 0 and the progress as
        /// the run goes (closing it stops the run with a checkpoint).
        #[arg(long)]
        no_render: bool,
        /// Write the Rerun log to this .rrd file.
        #[arg(long, conflicts_with = "rerun")]
        rrd: Option<PathBuf>,
        /// Stream the Rerun log live: to URL, or to a local viewer (started if none runs).
        #[arg(long, num_args = 0..=1, value_name = "URL")]
        rerun: Option<Option<String>>,
        /// Run folder: checkpoint/ and progress.jsonl (default: runs/<algo>-<scene>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue from <out>/checkpoint.
        #[arg(long)]
        resume: bool,
        /// Start from this trained policy (a checkpoint or an exported policy): its
        /// networks and normalisation, no behaviour-cloning pretraining.
        #[arg(long, value_name = "DIR", conflicts_with = "resume")]
        init_from: Option<PathBuf>,
        /// With --init-from: this many behaviour-cloning minibatch steps on the demos
        /// (bc.minibatch, bc.learning_rate) before the first iteration, from that policy.
        #[arg(long, value_name = "N", default_value_t = 0, requires = "init_from")]
        finetune_updates: usize,
        /// Use only the first N env steps of the demos (in the order given).
        #[arg(long, value_name = "N")]
        demo_steps: Option<usize>,
        /// The Rerun recording id, so the .rrd files of a run's resumed segments open as
        /// one recording (default: a new id per invocation).
        #[arg(long, value_name = "ID")]
        recording: Option<String>,
        /// Log one of env 0's trajectories in 3D every this many of its episodes.
        #[arg(long, default_value_t = 5)]
        trajectory_every: u64,
        /// Print the summary as JSON at the end (and no progress line).
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        view: View,
    },
    /// The paper's experiment in one command: trains every (model, seed) run with the
    /// scene's shipped configs, evaluates each on unseen seeds, and writes `report.md`
    /// and the paper's figures (PNG). Resumable: run it again to go on.
    Experiment {
        #[arg(long, default_value = "scenes/small.ron")]
        scene: PathBuf,
        /// Comma-separated models, or `all` (the paper's five: ppo, bc, gail, iadrl,
        /// ppo-cma-gail).
        #[arg(long, default_value = "all")]
        models: String,
        /// Training seeds 0..N per model.
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Env steps per run (default: each config's total_steps).
        #[arg(long)]
        steps: Option<u64>,
        /// Study folder (default: runs/study-<scene>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs trained side by side (each already uses every core for its envs and
        /// updates).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Demo sizes (env steps) for the proposed model's Fig. 7 runs, comma-separated,
        /// or `none`. Sizes at or above the demo's length are the main runs.
        #[arg(long, default_value = "1000,5000,10000")]
        demo_sizes: String,
        /// Folder of `<model>.ron` configs (default: configs/<scene name>).
        #[arg(long)]
        configs: Option<PathBuf>,
        /// Demo files for the models that need them (default: demos/keyboard-<scene>.ron
        /// where shipped, else demos/planner-<scene>.ron).
        #[arg(long, value_delimiter = ',')]
        demos: Vec<PathBuf>,
        /// Evaluation episodes per run (and for the reference rows).
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// First evaluation seed (episode i runs from derive_seed(seed, i)).
        #[arg(long, default_value_t = 1000)]
        eval_seed: u64,
        /// Pendulum iterations per seed for Figs. 2–3 (PPO-CMA vs PPO); 0 for none.
        #[arg(long, default_value_t = 50)]
        gym_iterations: usize,
    },
    /// Prints a model's default config (the paper's setup) as RON, to copy and edit.
    Config {
        #[arg(long, value_enum)]
        algo: crate::learn::config::Model,
    },
    /// Evaluates a checkpoint (or a random policy) headless: completion, steps, collisions
    /// and return, mean ± std over N episodes.
    Eval {
        /// A checkpoint folder, or a run folder holding checkpoint/.
        #[arg(long, required_unless_present_any = ["random", "planner"])]
        checkpoint: Option<PathBuf>,
        /// Evaluate uniform random actions instead (the baseline).
        #[arg(long, conflicts_with_all = ["checkpoint", "planner"])]
        random: bool,
        /// Evaluate the A* planner expert instead (the reference cost).
        #[arg(long, conflicts_with = "checkpoint")]
        planner: bool,
        /// With `--planner` on a `Free`-flight scene: what it weighs a flight leg by
        /// (`return`, the task's objective; `steps`, time; `always`, fly whenever in range).
        #[arg(long, value_enum, default_value_t = crate::expert::FlightObjective::Return, requires = "planner")]
        flights: crate::expert::FlightObjective,
        /// Env steps each action is held for. Default: the checkpoint's period; for
        /// `--random` and `--planner` the trained models' default (5), so the baseline
        /// acts at the same period as the models it is compared with.
        #[arg(long)]
        decision_period: Option<u32>,
        /// Sample actions from the policy's Gaussian (as in training) instead of its mean.
        #[arg(long)]
        stochastic: bool,
        /// Default: the scene the checkpoint was trained on (scenes/<name>.ron).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        #[arg(long, default_value_t = 1000)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// The paper's Fig. 1 task: PPO-CMA, PPO and the unclipped surrogate on reward −‖a‖².
    Toy {
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Log the three panels (actions per iteration, coloured by advantage sign) to this .rrd.
        #[arg(long)]
        rrd: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Trains PPO-CMA or PPO on a gym port (the paper's §4.1 check).
    Gym {
        #[arg(long, value_enum, default_value = "pendulum")]
        env: GymTask,
        #[arg(long, value_enum, default_value = "ppo-cma")]
        algo: crate::learn::config::Model,
        #[arg(long, default_value_t = 50)]
        iterations: usize,
        #[arg(long, default_value_t = 4000)]
        samples: usize,
        /// Policy learning rate (default: the algorithm's).
        #[arg(long)]
        lr: Option<f64>,
        /// Initial exploration std of the policy.
        #[arg(long, default_value_t = 1.0)]
        initial_std: f32,
        /// Env steps each action is held for (frame skip; 1 = the plain task).
        #[arg(long, default_value_t = 1)]
        decision_period: u32,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON object (every iteration's report) at the end.
        #[arg(long)]
        json: bool,
    },
    /// Millions of env steps, then a long training run, with resident memory sampled:
    /// fails when either grows more than --max-growth-pct past its warm-up.
    Soak {
        /// The scene the envs step on.
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        #[arg(long, default_value_t = 10_000_000)]
        env_steps: u64,
        /// Parallel envs (default: the trainer's, 16).
        #[arg(long)]
        envs: Option<usize>,
        /// The training run: scene, config (its demos are the scene's planner demo) and
        /// length.
        #[arg(long, default_value = "scenes/small.ron")]
        train_scene: PathBuf,
        #[arg(long, default_value = "configs/ci/ppo-cma-gail.ron")]
        train_config: PathBuf,
        #[arg(long, default_value_t = 1_000_000)]
        train_steps: u64,
        #[arg(long, default_value_t = 5.0)]
        max_growth_pct: f64,
        #[arg(long)]
        json: bool,
    },
    /// Throughput benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

#[derive(Subcommand, Debug)]
pub enum DemoCommand {
    /// Prints a demo's header, steps, episodes and mean return.
    Info {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Samples per second of one PPO-CMA iteration at the paper's sizes (burn, CPU).
    Learn {
        /// Hidden layers of the policy and value networks (paper: 512 512 512).
        #[arg(long, num_args = 1.., default_values_t = [512usize, 512, 512])]
        hidden: Vec<usize>,
        #[arg(long, default_value_t = 4096)]
        samples: usize,
        /// Hidden-layer nonlinearity (bench/ppo_cma_iteration.py takes the same flag).
        #[arg(long, value_enum, default_value = "tanh")]
        activation: ActivationArg,
        #[arg(long)]
        json: bool,
    },
    /// End-to-end training steps per second of a model on a scene (rollouts + updates).
    Train {
        #[arg(long, value_enum, default_value = "ppo-cma-gail")]
        algo: crate::learn::config::Model,
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        /// Hidden layers of the policy and value networks (the bar: 128 128; paper: 512 512 512).
        #[arg(long, num_args = 1.., default_values_t = [128usize, 128])]
        hidden: Vec<usize>,
        #[arg(long, default_value_t = 3)]
        iterations: usize,
        /// Env steps per decision (default: the config's, 5).
        #[arg(long)]
        decision_period: Option<u32>,
        /// Hidden-layer nonlinearity of every network.
        #[arg(long, value_enum, default_value = "tanh")]
        activation: ActivationArg,
        #[arg(long)]
        json: bool,
    },
    /// Environment steps per second (sensors on, random actions), one env and N in parallel.
    Env {
        #[arg(long, default_value = DEFAULT_SCENE)]
        scene: PathBuf,
        /// Parallel instances (default: the trainer's, 16).
        #[arg(long)]
        envs: Option<usize>,
        /// Steps each action is held in the vectorized figures (default: the trainer's
        /// decision period, 5; 1 measures a fork-join per env step).
        #[arg(long)]
        period: Option<u32>,
        /// Seconds to measure each figure.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        #[arg(long)]
        json: bool,
    },
}

/// `--activation` of the benches: the config's `activation` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ActivationArg {
    Tanh,
    LeakyRelu,
}

impl From<ActivationArg> for crate::learn::nets::Activation {
    fn from(a: ActivationArg) -> Self {
        match a {
            ActivationArg::Tanh => Self::Tanh,
            ActivationArg::LeakyRelu => Self::LeakyRelu,
        }
    }
}

/// The gym ports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GymTask {
    Pendulum,
    MountainCar,
}

/// How the window starts, for every window command.
#[derive(clap::Args, Debug, Clone)]
pub struct View {
    /// Render a few frames, save a PNG here and exit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// The camera to start with (`C` cycles in the window).
    #[arg(long, value_enum, default_value = "follow")]
    pub camera: Camera,
    /// Start with the ray casts shown (`G` toggles them).
    #[arg(long)]
    pub rays: bool,
    /// Start without the HUD panel (`H` toggles it): a clean view for figures, and a
    /// screenshot with nothing over the floor.
    #[arg(long)]
    pub no_hud: bool,
}

impl Default for View {
    fn default() -> Self {
        View {
            screenshot: None,
            camera: Camera::Follow,
            rays: false,
            no_hud: false,
        }
    }
}

/// The window's starting camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Camera {
    Follow,
    Orbit,
    TopDown,
}

/// Finds a scene path given relative to the working directory, or else to the repository.
pub fn resolve_scene_path(path: &Path) -> PathBuf {
    if path.exists() || path.is_absolute() {
        return path.to_path_buf();
    }
    let in_repo = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    if in_repo.exists() {
        in_repo
    } else {
        path.to_path_buf()
    }
}

/// Loads a scene, or prints why not.
pub fn load_scene(path: &Path) -> Result<Arc<Scene>, String> {
    Scene::load(&resolve_scene_path(path))
        .map(Arc::new)
        .map_err(|e| format!("error: {e}"))
}

/// A checkpoint (a checkpoint folder or a run folder) and the scene to run it on: `scene`,
/// or by default the one it was trained on (`scenes/<name>.ron`). Returns the scene's
/// path, the scene and the policy.
fn load_policy(
    checkpoint: &Path,
    scene: Option<PathBuf>,
) -> Result<(PathBuf, Arc<Scene>, crate::train::LoadedPolicy), String> {
    let dir = crate::train::checkpoint_folder(&resolve_scene_path(checkpoint));
    let meta =
        crate::learn::checkpoint::CheckpointMeta::load(&dir).map_err(|e| format!("error: {e}"))?;
    let scene_path =
        scene.unwrap_or_else(|| PathBuf::from(format!("scenes/{}.ron", meta.layout.scene)));
    let scene = load_scene(&scene_path)?;
    let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
    let policy =
        crate::train::LoadedPolicy::load(&dir, &layout).map_err(|e| format!("error: {e}"))?;
    Ok((scene_path, scene, policy))
}

pub fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        None => open_window(WindowArgs::drive(Path::new(DEFAULT_SCENE), 0, View::default())),
        Some(Command::Play { scene, seed, view }) => open_window(WindowArgs::drive(&scene, seed, view)),
        Some(Command::Record { scene, out, steps, seed, view }) => {
            let name = scene.file_stem().map_or("scene".into(), |s| s.to_string_lossy().to_string());
            let stamp = crate::demo::utc_now_iso8601().replace([':', '-'], "");
            let out = out.unwrap_or_else(|| PathBuf::from(format!("demos/human-{name}-{stamp}.ron")));
            let mut args = WindowArgs::drive(&scene, seed, view);
            args.record = Some((out, steps));
            open_window(args)
        }
        Some(Command::Replay { file, scene, speed, from_step, view }) => {
            crate::demo::Demo::load(&file).map_err(|e| format!("error: {e}")).and_then(|demo| {
                if demo.header.decisions_only {
                    return Err(format!(
                        "error: {} holds only the decision steps (expert --decisions-only): it trains, \
                         but replay needs every step; record it without --decisions-only to watch it",
                        file.display()
                    ));
                }
                let scene = scene.unwrap_or_else(|| PathBuf::from(format!("scenes/{}.ron", demo.header.scene)));
                let mut args = WindowArgs::drive(&scene, demo.header.seed, view);
                args.replay = Some((demo, speed, from_step));
                open_window(args)
            })
        }
        Some(Command::Watch { checkpoint, scene, seed, view }) => (|| {
            let (scene, _, policy) = load_policy(&checkpoint, scene)?;
            let mut args = WindowArgs::drive(&scene, seed, view);
            args.watch = Some(policy);
            open_window(args)
        })(),
        Some(Command::Rollout { scene, policy, steps, seed, json }) => {
            load_scene(&scene).map(|scene| {
                let stats = rollout(scene, policy, steps, seed);
                if json {
                    println!("{}", serde_json::to_string(&stats).expect("stats serialise"));
                } else {
                    println!(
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
                    );
                }
            })
        }
        Some(Command::Expert { scene, steps, episodes, decision_period, keyboard, noise, dagger, beta, max_episode_steps, decisions_only, flights, seed, out, json }) => load_scene(&scene).and_then(|scene| {
            let decision_period = decision_period.unwrap_or(if keyboard { 1 } else { 5 });
            if keyboard && decision_period != 1 {
                return Err("error: --keyboard decides every env step, as a person at the keys does; drop --decision-period".into());
            }
            let run = crate::expert::ExpertRun { steps, episodes, decision_period, noise, max_episode_steps, decisions_only, flights, keyboard };
            let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
            let policy = dagger
                .map(|dir| crate::train::LoadedPolicy::load(&resolve_scene_path(&dir), &layout))
                .transpose()
                .map_err(|e| format!("error: {e}"))?;
            if !(0.0..=1.0).contains(&beta) {
                return Err(format!("error: --beta is a share of decisions, in [0, 1]; got {beta}"));
            }
            let dagger = policy.as_ref().map(|policy| crate::expert::Dagger { policy, beta });
            let stats = crate::expert::run_expert(scene, run, seed, out.as_deref(), dagger)
                .map_err(|e| format!("error: cannot write the demo file: {e}"))?;
            if json {
                println!("{}", serde_json::to_string(&stats).expect("stats serialise"));
            } else {
                println!(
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
                );
            }
            Ok(())
        }),
        Some(Command::Export { checkpoint, out }) => (|| {
            let dir = crate::train::checkpoint_folder(&resolve_scene_path(&checkpoint));
            let meta = crate::learn::checkpoint::CheckpointMeta::load(&dir)?;
            let policy = crate::train::LoadedPolicy::load(&dir, &meta.layout)?;
            let bytes = policy.export(&dir, &out)?;
            println!("wrote {} ({} model, {:.1} MB)", out.display(), meta.algo.name(), bytes as f64 / 1e6);
            Ok(())
        })()
        .map_err(|e: String| if e.starts_with("error:") { e } else { format!("error: {e}") }),
        Some(Command::Demo { what: DemoCommand::Info { file, json } }) => {
            crate::demo::Demo::load(&file).map_err(|e| format!("error: {e}")).map(|demo| {
                let info = demo.info(&file);
                if json {
                    println!("{}", serde_json::to_string(&info).expect("info serialises"));
                } else {
                    println!(
                        "{}: scene {} (hash {}), layout v{} ({} entries), seed {}, recorded {} by {}\n\
                         {} steps, {} episodes ({} finished, {} completed), mean return {:.2}, \
                         mean finished-episode length {:.0} steps{}",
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
                        if info.truncated { "; the file is cut after its last complete step" } else { "" }
                    );
                }
            })
        }
        Some(Command::Gym { env, algo, iterations, samples, lr, initial_std, decision_period, seed, json }) => {
            run_gym(env, algo, iterations, samples, lr, initial_std, decision_period, seed, json)
        }
        Some(Command::Train {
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
            init_from,
            finetune_updates,
            demo_steps,
            recording,
            trajectory_every,
            json,
            view,
        }) => (|| {
            let scene_path = resolve_scene_path(&scene);
            let scene = load_scene(&scene_path)?;
            let mut config = match &config {
                Some(path) => crate::learn::config::TrainConfig::load(&resolve_scene_path(path)).map_err(|e| format!("error: {e}"))?,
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
                out: out.unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}", algo.name(), scene.name))),
                resume,
                trajectory_every,
                progress: !json,
                live: None,
                demo_steps,
                recording,
                steps_done: None,
                init_from: init_from.map(|d| resolve_scene_path(&d)),
                finetune_updates,
            };
            let stop = crate::train::stop_on_ctrl_c();
            let summary = if no_render {
                rayon::scope(|_| crate::train::train(&options, stop))
            } else {
                train_in_window(options, &scene_path, seed, view, stop)?
            }
            .map_err(|e| format!("error: {e}"))?;
            if json {
                println!("{}", serde_json::to_string(&summary).expect("summary serialises"));
            } else {
                println!(
                    "{}: {} iterations, {} env steps, {} episodes in {:.1} s ({:.0} steps/s); checkpoint {}{}",
                    summary.model,
                    summary.iterations,
                    summary.env_steps,
                    summary.episodes,
                    summary.seconds,
                    summary.steps_per_s,
                    summary.checkpoint,
                    if summary.interrupted { " (interrupted)" } else { "" }
                );
            }
            Ok(())
        })(),
        Some(Command::Experiment { scene, models, seeds, steps, out, jobs, demo_sizes, configs, demos, episodes, eval_seed, gym_iterations }) => (|| {
            let scene_path = resolve_scene_path(&scene);
            let scene = load_scene(&scene_path)?;
            let models = parse_models(&models)?;
            let demo_sizes = parse_sizes(&demo_sizes)?;
            let mut demos: Vec<PathBuf> = demos.iter().map(|d| resolve_scene_path(d)).collect();
            if demos.is_empty() {
                demos.push(default_demo(&scene));
            }
            if seeds == 0 {
                return Err("error: --seeds must be at least 1".to_string());
            }
            let options = crate::experiment::StudyOptions {
                scene_path: scene_path.clone(),
                configs: configs.unwrap_or_else(|| resolve_scene_path(Path::new(&format!("configs/{}", scene.name)))),
                out: out.unwrap_or_else(|| PathBuf::from(format!("runs/study-{}", scene.name))),
                scene,
                models,
                seeds,
                steps,
                jobs,
                demo_sizes,
                demos,
                eval_episodes: episodes,
                eval_seed,
                gym_iterations,
                command_line: std::env::args().collect::<Vec<_>>().join(" "),
            };
            let stop = crate::train::stop_on_ctrl_c();
            let report = crate::experiment::run_study(&options, stop).map_err(|e| format!("error: {e}"))?;
            println!("wrote {}", report.display());
            Ok(())
        })(),
        Some(Command::Config { algo }) => {
            println!("{}", crate::learn::config::TrainConfig::for_model(algo).to_ron());
            Ok(())
        }
        Some(Command::Eval { checkpoint, random, planner, flights, decision_period, stochastic, scene, episodes, seed, json }) => (|| {
            use crate::train::Driver;
            // `--random` is the other side of `--checkpoint` (clap requires one of them).
            let _ = random;
            let (scene, policy) = match checkpoint {
                Some(dir) => {
                    let (_, scene, policy) = load_policy(&dir, scene)?;
                    (scene, Some(policy))
                }
                None => (load_scene(&scene.unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE)))?, None),
            };
            let default_period = crate::learn::config::TrainConfig::default().decision_period;
            let (driver, period) = match &policy {
                Some(p) => (Driver::Policy { policy: p, stochastic }, p.trainer.config.decision_period),
                None if planner => (Driver::Planner(flights), default_period),
                None => (Driver::Random, default_period),
            };
            let period = decision_period.unwrap_or(period);
            if period == 0 {
                return Err("error: --decision-period must be at least 1".to_string());
            }
            let report = crate::train::evaluate(scene, driver, period, episodes, seed);
            if json {
                println!("{}", serde_json::to_string(&report).expect("report serialises"));
            } else {
                println!(
                    "{}{} (decision period {}) on {}, {} episodes: completion {:.3} ± {:.3} ({:.0} % completed), steps {:.0} ± {:.0}, collisions {:.2} ± {:.2}, return {:.2} ± {:.2}",
                    report.policy, if report.stochastic { " (sampled)" } else { "" }, report.decision_period, report.scene, report.episodes, report.completion_rate, report.completion_std,
                    100.0 * report.completed_episodes, report.mean_steps, report.std_steps,
                    report.mean_collisions, report.std_collisions, report.mean_return, report.std_return
                );
            }
            Ok(())
        })(),
        Some(Command::Toy { seed, rrd, json }) => {
            use crate::learn::toy::{ToyConfig, ToyMethod, mean_norm, run_toy};
            let config = ToyConfig::default();
            let run = |m| run_toy(m, &config, seed);
            let (cma, cma_last) = run(ToyMethod::PpoCma);
            let (ppo, ppo_last) = run(ToyMethod::Ppo);
            let (pg, pg_last) = run(ToyMethod::PolicyGradient);
            let summary = serde_json::json!({
                "iterations": config.iterations,
                "initial_mean_norm": mean_norm(&cma[0]),
                "ppo_cma_final_mean_norm": mean_norm(&cma_last),
                "ppo_cma_final_std": cma_last.std,
                "ppo_final_mean_norm": mean_norm(&ppo_last),
                "ppo_final_std": ppo_last.std,
                "pg_final_mean_norm": mean_norm(&pg_last),
                "pg_final_std": pg_last.std,
                "ppo_cma_mean_norm": cma.iter().map(mean_norm).collect::<Vec<_>>(),
                "ppo_mean_norm": ppo.iter().map(mean_norm).collect::<Vec<_>>(),
                "pg_mean_norm": pg.iter().map(mean_norm).collect::<Vec<_>>(),
            });
            let logged = rrd.as_ref().map_or(Ok(()), |path| -> Result<(), String> {
                let rec = crate::telemetry::to_file("agvuav-toy", path)?;
                for (method, history) in [("ppo_cma", &cma), ("ppo", &ppo), ("pg", &pg)] {
                    crate::telemetry::log_toy_panel(&rec, method, history)?;
                }
                rec.flush_blocking().map_err(|e| format!("cannot write {}: {e}", path.display()))
            });
            if let Err(e) = logged {
                return finish(Err(format!("error: {e}")));
            }
            if json {
                println!("{summary}");
            } else {
                println!(
                    "Fig. 1 task, {} iterations from ‖μ‖ = {:.3}: PPO-CMA ends at ‖μ‖ = {:.4} (σ {:.4}), \
                     PPO {:.4} (σ {:.4}), unclipped surrogate {:.4} (σ {:.4})",
                    config.iterations,
                    mean_norm(&cma[0]),
                    mean_norm(&cma_last),
                    cma_last.std[0],
                    mean_norm(&ppo_last),
                    ppo_last.std[0],
                    mean_norm(&pg_last),
                    pg_last.std[0]
                );
            }
            Ok(())
        }
        Some(Command::Soak { scene, env_steps, envs, train_scene, train_config, train_steps, max_growth_pct, json }) => (|| {
            let scene = load_scene(&resolve_scene_path(&scene))?;
            let train_scene = load_scene(&resolve_scene_path(&train_scene))?;
            let mut config = crate::learn::config::TrainConfig::load(&resolve_scene_path(&train_config))
                .map_err(|e| format!("error: {e}"))?;
            config.total_steps = train_steps;
            let defaults = crate::learn::config::TrainConfig::default();
            let envs = envs.unwrap_or(defaults.envs).max(1);
            eprintln!("soak: {env_steps} env steps on {} ({envs} envs, period {})…", scene.name, defaults.decision_period);
            let (env_memory, env_seconds, env_episodes) =
                crate::soak::soak_envs(scene.clone(), envs, defaults.decision_period, env_steps);
            let out = std::env::temp_dir().join(format!("agvuav-soak-{}", std::process::id()));
            let demos = vec![shipped_demo(&train_scene)];
            let model = config.model;
            let options = crate::train::TrainOptions {
                demos: if model.needs_demos() { demos } else { Vec::new() },
                ..crate::train::TrainOptions::new(train_scene.clone(), config, out.clone())
            };
            eprintln!("soak: a {} run of {train_steps} env steps on {}…", model.name(), train_scene.name);
            let trained = crate::soak::soak_training(options);
            let _ = std::fs::remove_dir_all(&out);
            let (train_memory, train_seconds) = trained.map_err(|e| format!("error: {e}"))?;
            let flat = env_memory.growth_pct <= max_growth_pct && train_memory.growth_pct <= max_growth_pct;
            let report = crate::soak::SoakReport {
                env_scene: scene.name.clone(),
                envs,
                decision_period: defaults.decision_period,
                env_steps,
                env_seconds,
                env_episodes,
                env_memory,
                train_scene: train_scene.name.clone(),
                train_model: model.name().to_string(),
                train_steps,
                train_seconds,
                train_memory,
                max_growth_pct,
                flat,
            };
            if json {
                println!("{}", serde_json::to_string(&report).expect("the report serialises"));
            } else {
                for (what, m, steps, secs) in [
                    ("envs", &report.env_memory, env_steps, env_seconds),
                    ("training", &report.train_memory, train_steps, train_seconds),
                ] {
                    println!(
                        "{what}: {steps} env steps in {secs:.0} s; resident {:.1} MiB at step {} (warm), {:.1} MiB at the end, \
                         peak {:.1} MiB: {:+.2} %",
                        m.warm_mib, m.warm_at_steps, m.end_mib, m.peak_mib, m.growth_pct
                    );
                }
            }
            if flat {
                Ok(())
            } else {
                Err(format!("error: resident memory grew more than {max_growth_pct} % after warm-up"))
            }
        })(),
        Some(Command::Bench { what: BenchCommand::Learn { hidden, samples, activation, json } }) => {
            let b = crate::bench::bench_learn(&hidden, samples, 220, activation.into());
            if json {
                println!("{}", serde_json::to_string(&b).expect("bench serialises"));
            } else {
                println!(
                    "PPO-CMA iteration, {} samples, nets {:?}, minibatch {}, K = {}: {:.0} samples/s \
                     (policy update {:.2} s, value update {:.2} s, inference {:.2} s)",
                    b.samples,
                    b.hidden,
                    b.minibatch,
                    b.updates_per_network,
                    b.samples_per_s,
                    b.policy_update_s,
                    b.value_update_s,
                    b.inference_s
                );
            }
            Ok(())
        }
        Some(Command::Bench { what: BenchCommand::Train { algo, scene, hidden, iterations, decision_period, activation, json } }) => (|| {
            let scene = load_scene(&scene)?;
            let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
            let demos = shipped_demo(&scene);
            let expert = if algo.needs_demos() {
                crate::train::load_expert(&demos, &layout).map_err(|e| format!("error: {e}"))?
            } else {
                crate::learn::envs::ExpertData::default()
            };
            let b = crate::bench::bench_train(scene, algo, &hidden, iterations, decision_period, activation.into(), expert).map_err(|e| format!("error: {e}"))?;
            if json {
                println!("{}", serde_json::to_string(&b).expect("bench serialises"));
            } else {
                println!(
                    "{} on {}, nets {:?}, {} envs, {} iterations of {} decisions (period {}): {:.0} env steps/s \
                     (rollouts {:.0} %, updates {:.0} %); {} steps would take {:.1} h",
                    b.model, b.scene, b.hidden, b.envs, b.iterations, b.samples_per_iteration, b.decision_period,
                    b.steps_per_s, 100.0 * b.rollout_share, 100.0 * b.update_share, b.total_steps, b.hours_for
                );
            }
            Ok(())
        })(),
        Some(Command::Bench { what: BenchCommand::Env { scene, envs, period, seconds, json } }) => {
            load_scene(&scene).map(|scene| {
                let defaults = crate::learn::config::TrainConfig::default();
                let envs = envs.unwrap_or(defaults.envs);
                let period = period.unwrap_or(defaults.decision_period).max(1);
                let b = bench_env(scene, envs.max(1), period, seconds);
                if json {
                    println!("{}", serde_json::to_string(&b).expect("bench serialises"));
                } else {
                    println!(
                        "scene {} (obs {}): single env {:.0} steps/s; {} envs on {} threads, period {}: {:.0} steps/s \
                         ({:.2}x the same envs on one thread, {:.0}); one env per thread, unsynchronised: {:.0} steps/s",
                        b.scene, b.obs_len, b.single_env_steps_per_s, b.envs, b.threads, b.period,
                        b.vectorized_steps_per_s, b.parallel_scaling, b.one_thread_same_envs_steps_per_s,
                        b.independent_threads_steps_per_s
                    );
                }
            })
        }
    };
    finish(result)
}

#[allow(clippy::too_many_arguments)]
fn run_gym(
    env: GymTask,
    algo: crate::learn::config::Model,
    iterations: usize,
    samples: usize,
    lr: Option<f64>,
    initial_std: f32,
    decision_period: u32,
    seed: u64,
    json: bool,
) -> Result<(), String> {
    let task = GymRun {
        env,
        algo,
        iterations,
        samples,
        lr,
        initial_std,
        decision_period,
        seed,
    };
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

/// One `agvuav gym` run's settings.
pub(crate) struct GymRun {
    pub env: GymTask,
    pub algo: crate::learn::config::Model,
    pub iterations: usize,
    pub samples: usize,
    pub lr: Option<f64>,
    pub initial_std: f32,
    pub decision_period: u32,
    pub seed: u64,
}

/// Trains PPO-CMA or PPO on a gym port; every iteration's report.
pub(crate) fn train_gym_task(
    task: &GymRun,
    on_iteration: impl FnMut(&crate::learn::report::IterationReport),
) -> Result<Vec<crate::learn::report::IterationReport>, String> {
    use crate::learn::config::Model;
    use crate::learn::gym_train::{gym_config, train_gym};
    if !matches!(task.algo, Model::Ppo | Model::PpoCma) {
        return Err(format!(
            "the gym tasks have no demonstrations: --algo ppo or ppo-cma, not {}",
            task.algo.name()
        ));
    }
    let mut config = gym_config(task.algo, task.iterations, task.samples, task.initial_std);
    config.decision_period = task.decision_period.max(1);
    config.total_steps *= u64::from(config.decision_period);
    if let Some(lr) = task.lr {
        config.cma.learning_rate = lr;
        config.ppo.learning_rate = lr;
    }
    if task.env == GymTask::MountainCar {
        config.reward_scale = 1.0;
    }
    let tasks: Vec<Box<dyn crate::gym::GymEnv>> = (0..config.envs)
        .map(|_| -> Box<dyn crate::gym::GymEnv> {
            match task.env {
                GymTask::Pendulum => Box::new(crate::gym::Pendulum::default()),
                GymTask::MountainCar => Box::new(crate::gym::MountainCarContinuous::default()),
            }
        })
        .collect();
    train_gym(tasks, &config, task.seed, on_iteration)
}

/// `all` (the paper's five models) or a comma-separated list of model names.
fn parse_models(text: &str) -> Result<Vec<crate::learn::config::Model>, String> {
    use crate::learn::config::Model;
    use clap::ValueEnum;
    if text.trim() == "all" {
        return Ok(vec![
            Model::Ppo,
            Model::Bc,
            Model::Gail,
            Model::Iadrl,
            Model::PpoCmaGail,
        ]);
    }
    text.split(',')
        .map(|name| {
            Model::from_str(name.trim(), true).map_err(|_| {
                format!("error: --models: unknown model {name:?} (ppo, ppo-cma, bc, gail, iadrl, ppo-cma-gail or all)")
            })
        })
        .collect()
}

/// `none` or a comma-separated list of env step counts.
fn parse_sizes(text: &str) -> Result<Vec<usize>, String> {
    if matches!(text.trim(), "" | "none") {
        return Ok(Vec::new());
    }
    text.split(',')
        .map(|n| {
            n.trim()
                .parse::<usize>()
                .ok()
                .filter(|n| *n > 0)
                .ok_or_else(|| format!("error: --demo-sizes: {n:?} is not a positive step count"))
        })
        .collect()
}

/// The planner demo shipped for `scene` (`demos/planner-<name>.ron`).
fn shipped_demo(scene: &crate::scene::Scene) -> PathBuf {
    resolve_scene_path(Path::new(&format!("demos/planner-{}.ron", scene.name)))
}

/// The demo `train` and `experiment` learn from by default: the 10,000-step keyboard demo
/// of `scene` where one is shipped (`demos/keyboard-<name>.ron`, what a person records),
/// else its planner demo.
fn default_demo(scene: &crate::scene::Scene) -> PathBuf {
    let keyboard = resolve_scene_path(Path::new(&format!("demos/keyboard-{}.ron", scene.name)));
    if keyboard.exists() {
        keyboard
    } else {
        shipped_demo(scene)
    }
}

/// The config `train --algo M` uses without `--config`: `configs/<scene>/<M>.ron` where it
/// exists (what `experiment` runs), else the paper's setup for M.
fn default_config(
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

fn finish(result: Result<(), String>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("{message}");
            ExitCode::from(2)
        }
    }
}

/// What the window is opened with, from the command line.
pub struct WindowArgs {
    pub scene: PathBuf,
    pub seed: u64,
    pub view: View,
    pub record: Option<(PathBuf, u64)>,
    pub replay: Option<(crate::demo::Demo, usize, usize)>,
    pub watch: Option<crate::train::LoadedPolicy>,
    pub live: Option<(
        crate::train::SharedLiveView,
        &'static std::sync::atomic::AtomicBool,
    )>,
}

impl WindowArgs {
    fn drive(scene: &Path, seed: u64, view: View) -> Self {
        WindowArgs {
            scene: scene.to_path_buf(),
            seed,
            view,
            record: None,
            replay: None,
            watch: None,
            live: None,
        }
    }
}

/// Trains on a thread of its own while the window shows env 0; returns when both are done
/// (closing the window stops the run after its iteration, with a checkpoint).
fn train_in_window(
    mut options: crate::train::TrainOptions,
    scene_path: &Path,
    seed: u64,
    view: View,
    stop: &'static std::sync::atomic::AtomicBool,
) -> Result<Result<crate::train::TrainSummary, String>, String> {
    if !cfg!(feature = "window") {
        return Err("error: this agvuav was built without the window (`--no-default-features`): pass --no-render".into());
    }
    let live = crate::train::SharedLiveView::default();
    options.live = Some(live.clone());
    let shared = live.clone();
    let trainer = std::thread::spawn(move || {
        let result = rayon::scope(|_| crate::train::train(&options, stop));
        if let Ok(mut l) = shared.lock() {
            l.finished = Some(match &result {
                Ok(s) => format!("training finished: checkpoint {}", s.checkpoint),
                Err(e) => format!("training stopped: {e}"),
            });
        }
        result
    });
    let mut args = WindowArgs::drive(scene_path, seed, view);
    args.live = Some((live, stop));
    let shown = open_window(args);
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let result = trainer
        .join()
        .map_err(|_| "error: the training thread panicked".to_string())?;
    shown?;
    Ok(result)
}

#[cfg(feature = "window")]
fn open_window(args: WindowArgs) -> Result<(), String> {
    use crate::window::camera::CameraChoice;
    use crate::window::{ModeOptions, WindowOptions};
    let scene = load_scene(&args.scene)?;
    if scene.coalitions > 1 && (args.record.is_some() || args.replay.is_some()) {
        return Err(format!(
            "error: scene {:?} has {} coalitions: record and replay drive one (the pilot, \
             a demo's actions); record the planner on it with `agvuav expert`, or play and \
             watch it",
            scene.name, scene.coalitions
        ));
    }
    let mode = match (args.record, args.replay, args.watch, args.live) {
        (Some((out, steps)), ..) => ModeOptions::Record { out, steps },
        (None, Some((demo, speed, from_step)), ..) => ModeOptions::Replay {
            demo: Box::new(demo),
            speed,
            from_step,
        },
        (None, None, Some(policy), _) => ModeOptions::Watch {
            policy: Box::new(policy),
        },
        (None, None, None, Some((view, stop))) => ModeOptions::Train { view, stop },
        (None, None, None, None) => ModeOptions::Drive,
    };
    crate::window::run(WindowOptions {
        scene,
        scene_path: args.scene,
        seed: args.seed,
        screenshot: args.view.screenshot,
        camera: match args.view.camera {
            Camera::Follow => CameraChoice::Follow,
            Camera::Orbit => CameraChoice::Orbit,
            Camera::TopDown => CameraChoice::TopDown,
        },
        mode,
        show_rays: args.view.rays,
        show_hud: !args.view.no_hud,
    })
    .map_err(|e| format!("error: {e}"))
}

#[cfg(not(feature = "window"))]
fn open_window(_args: WindowArgs) -> Result<(), String> {
    Err(
        "this agvuav was built without the window (`--no-default-features`): rebuild with the \
         default features to open it, or use `agvuav rollout` / `agvuav bench env`"
            .into(),
    )
}
