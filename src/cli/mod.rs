//! The command line: the command tree and a dispatch of one line per command. Each
//! command's flags are a struct in the file of its group, whose `run` does the work:
//! [`window`] (play, record, replay, watch), [`data`] (rollout, expert, demo info),
//! [`train`] (train, experiment, eval, export, config, gym) and [`bench`] (bench, soak, toy).

mod bench;
mod data;
mod experiment;
mod train;
mod window;

pub use window::{Camera, View, WindowArgs};

use crate::scene::Scene;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use window::open_window;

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
    Play(window::PlayArgs),
    /// Opens the window in record mode: every step you drive goes to a demo file.
    Record(window::RecordArgs),
    /// Plays a demo file back in the window.
    Replay(window::ReplayArgs),
    /// Opens the window with a trained policy driving; a key or a stick takes over.
    Watch(window::WatchArgs),
    /// Runs episodes back to back under a fixed policy and prints their statistics.
    Rollout(data::RolloutArgs),
    /// Drives with the scripted planner (A* + lift) headless; writes a demo file.
    Expert(data::ExpertArgs),
    /// Copies what acting needs from a checkpoint (meta, normalisation, the policy's
    /// weights) to a small folder that `eval` and `watch` read, e.g. to ship a policy.
    Export(train::ExportArgs),
    /// Demonstration files.
    Demo {
        #[command(subcommand)]
        what: DemoCommand,
    },
    /// Trains one of the paper's models on a scene, headless (`--no-render`), with
    /// checkpoints, resume and Rerun curves.
    Train(train::TrainArgs),
    /// The paper's experiment in one command: trains every (model, seed) run with the
    /// scene's shipped configs, evaluates each on unseen seeds, and writes `report.md`
    /// and the paper's figures (PNG). Resumable: run it again to go on.
    Experiment(experiment::ExperimentArgs),
    /// Prints a model's default config (the paper's setup) as RON, to copy and edit.
    Config(train::ConfigArgs),
    /// Evaluates a checkpoint (or a random policy) headless: completion, steps, collisions
    /// and return, mean ± std over N episodes.
    Eval(train::EvalArgs),
    /// The paper's Fig. 1 task: PPO-CMA, PPO and the unclipped surrogate on reward −‖a‖².
    Toy(bench::ToyArgs),
    /// Trains PPO-CMA or PPO on a gym port (the paper's §4.1 check).
    Gym(train::GymArgs),
    /// Millions of env steps, then a long training run, with resident memory sampled:
    /// fails when either grows more than --max-growth-pct past its warm-up.
    Soak(bench::SoakArgs),
    /// Throughput benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

#[derive(Subcommand, Debug)]
pub enum DemoCommand {
    /// Prints a demo's header, steps, episodes and mean return.
    Info(data::DemoInfoArgs),
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Samples per second of one PPO-CMA iteration at the paper's sizes (burn, CPU).
    Learn(bench::BenchLearnArgs),
    /// End-to-end training steps per second of a model on a scene (rollouts + updates).
    Train(bench::BenchTrainArgs),
    /// Environment steps per second (sensors on, random actions), one env and N in parallel.
    Env(bench::BenchEnvArgs),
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
pub(crate) fn load_policy(
    checkpoint: &Path,
    scene: Option<PathBuf>,
) -> Result<(PathBuf, Arc<Scene>, crate::loaded_policy::LoadedPolicy), String> {
    let asked = resolve_scene_path(checkpoint);
    if let Some(note) = crate::loaded_policy::run_in_progress(&asked) {
        eprintln!("{note}");
    }
    let dir = crate::loaded_policy::checkpoint_folder(&asked);
    let meta =
        crate::learn::checkpoint::CheckpointMeta::load(&dir).map_err(|e| format!("error: {e}"))?;
    let scene_path =
        scene.unwrap_or_else(|| PathBuf::from(format!("scenes/{}.ron", meta.layout.scene)));
    let scene = load_scene(&scene_path)?;
    let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
    let policy = crate::loaded_policy::LoadedPolicy::load(&dir, &layout)
        .map_err(|e| format!("error: {e}"))?;
    Ok((scene_path, scene, policy))
}

pub fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        None => open_window(WindowArgs::drive(
            Path::new(DEFAULT_SCENE),
            0,
            View::default(),
        )),
        Some(Command::Play(args)) => args.run(),
        Some(Command::Record(args)) => args.run(),
        Some(Command::Replay(args)) => args.run(),
        Some(Command::Watch(args)) => args.run(),
        Some(Command::Rollout(args)) => args.run(),
        Some(Command::Expert(args)) => args.run(),
        Some(Command::Export(args)) => args.run(),
        Some(Command::Demo {
            what: DemoCommand::Info(args),
        }) => args.run(),
        Some(Command::Gym(args)) => args.run(),
        Some(Command::Train(args)) => args.run(),
        Some(Command::Experiment(args)) => args.run(),
        Some(Command::Config(args)) => args.run(),
        Some(Command::Eval(args)) => args.run(),
        Some(Command::Toy(args)) => args.run(),
        Some(Command::Soak(args)) => args.run(),
        Some(Command::Bench {
            what: BenchCommand::Learn(args),
        }) => args.run(),
        Some(Command::Bench {
            what: BenchCommand::Train(args),
        }) => args.run(),
        Some(Command::Bench {
            what: BenchCommand::Env(args),
        }) => args.run(),
    };
    finish(result)
}

/// The planner demo shipped for `scene` (`demos/planner-<name>.ron`).
pub(crate) fn shipped_demo(scene: &crate::scene::Scene) -> PathBuf {
    resolve_scene_path(Path::new(&format!("demos/planner-{}.ron", scene.name)))
}

/// A command's result on stdout: one JSON object with `--json`, else the line `text` makes.
pub(crate) fn print_report(
    json: bool,
    report: &impl serde::Serialize,
    text: impl FnOnce() -> String,
) {
    if json {
        println!(
            "{}",
            serde_json::to_string(report).expect("reports serialise")
        );
    } else {
        println!("{}", text());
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
