//! `agvuav experiment`: the paper's study in one command, with the scene's defaults
//! ([`super::train::default_demo`]) and its model and demo-size lists.

use super::load_scene;
use super::resolve_scene_path;
use super::train::default_demo;
use std::path::{Path, PathBuf};

/// The paper's experiment in one command: trains every (model, seed) run with the
/// scene's shipped configs, evaluates each on unseen seeds, and writes `report.md`
/// and the paper's figures (PNG). Resumable: run it again to go on.
#[derive(clap::Args, Debug)]
pub struct ExperimentArgs {
    #[arg(long, default_value = "scenes/small.ron")]
    pub scene: PathBuf,
    /// Comma-separated models, or `all` (the paper's five: ppo, bc, gail, iadrl,
    /// ppo-cma-gail).
    #[arg(long, default_value = "all")]
    pub models: String,
    /// Training seeds 0..N per model.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Env steps per run (default: each config's total_steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Study folder (default: runs/study-<scene>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Runs trained side by side (each already uses every core for its envs and
    /// updates).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Demo sizes (env steps) for the proposed model's Fig. 7 runs, comma-separated,
    /// or `none`. Sizes at or above the demo's length are the main runs.
    #[arg(long, default_value = "1000,5000,10000")]
    pub demo_sizes: String,
    /// Folder of `<model>.ron` configs (default: configs/<scene name>).
    #[arg(long)]
    pub configs: Option<PathBuf>,
    /// Demo files for the models that need them (default: demos/keyboard-<scene>.ron
    /// where shipped, else demos/planner-<scene>.ron).
    #[arg(long, value_delimiter = ',')]
    pub demos: Vec<PathBuf>,
    /// Evaluation episodes per run (and for the reference rows).
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// First evaluation seed (episode i runs from derive_seed(seed, i)).
    #[arg(long, default_value_t = 1000)]
    pub eval_seed: u64,
    /// Pendulum iterations per seed for Figs. 2–3 (PPO-CMA vs PPO); 0 for none.
    #[arg(long, default_value_t = 50)]
    pub gym_iterations: usize,
    /// Run the study on a Ray cluster at ADDRESS (`auto`, `HOST:6379`, `ray://HOST:10001`):
    /// hands it to `python -m agvuav.experiment` (the Python package with its `ray`
    /// extra), one Ray task a run; the study folder must be on storage every node sees.
    /// See docs/experiment.md.
    #[arg(long, value_name = "ADDRESS", conflicts_with_all = ["plan_json", "run"])]
    pub ray: Option<String>,
    /// With --ray: CPUs each run asks the cluster for where its config names none
    /// (`cpus`); default 1.
    #[arg(long, value_name = "N", requires = "ray")]
    pub cpus_per_run: Option<usize>,
    /// Print the study's tasks (its runs, `references`, `gym`) as JSON and exit; writes
    /// nothing. For a driver that runs them elsewhere.
    #[arg(long, conflicts_with = "run")]
    pub plan_json: bool,
    /// Do one task of the study (a run's name from --plan-json, `references` or `gym`)
    /// and exit, writing what the study writes; takes the run folder's lock, not the
    /// study's. What the Ray driver runs on each node.
    #[arg(long, value_name = "TASK")]
    pub run: Option<String>,
}

impl ExperimentArgs {
    pub fn run(self) -> Result<(), String> {
        let ExperimentArgs {
            scene,
            models,
            seeds,
            steps,
            out,
            jobs,
            demo_sizes,
            configs,
            demos,
            episodes,
            eval_seed,
            gym_iterations,
            ray,
            cpus_per_run: _,
            plan_json,
            run,
        } = self;
        if ray.is_some() {
            return hand_to_ray_driver();
        }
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
            configs: configs.unwrap_or_else(|| {
                resolve_scene_path(Path::new(&format!("configs/{}", scene.name)))
            }),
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
        if plan_json {
            let plan =
                crate::experiment::tasks::task_plan(&options).map_err(|e| format!("error: {e}"))?;
            println!(
                "{}",
                serde_json::to_string_pretty(&plan).map_err(|e| e.to_string())?
            );
            return Ok(());
        }
        let stop = crate::train::stop_on_ctrl_c();
        if let Some(task) = run {
            return crate::experiment::tasks::run_task(&options, &task, stop)
                .map_err(|e| format!("error: {e}"));
        }
        let report =
            crate::experiment::run_study(&options, stop).map_err(|e| format!("error: {e}"))?;
        println!("wrote {}", report.display());
        Ok(())
    }
}

/// `experiment --ray`: runs `python3 -m agvuav.experiment` (`AGVUAV_PYTHON` names
/// another interpreter) in this process's place, with the same arguments and this binary
/// as `AGVUAV_BIN`, after checking that the Python package is there.
fn hand_to_ray_driver() -> Result<(), String> {
    use std::os::unix::process::CommandExt;
    let python = std::env::var_os("AGVUAV_PYTHON").unwrap_or_else(|| "python3".into());
    let exe =
        std::env::current_exe().map_err(|e| format!("error: cannot find this binary: {e}"))?;
    let found = std::process::Command::new(&python)
        .args(["-c", "import agvuav.experiment"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status();
    if !found.is_ok_and(|s| s.success()) {
        return Err(format!(
            "error: --ray hands the study to the Python package's driver, and {} cannot import \
             agvuav.experiment: install it with `pip install './python[ray]'` (or name the \
             interpreter that has it in AGVUAV_PYTHON)",
            python.to_string_lossy()
        ));
    }
    // Everything after the subcommand goes to the driver as it was typed.
    let args: Vec<std::ffi::OsString> = std::env::args_os()
        .skip_while(|a| a != "experiment")
        .skip(1)
        .collect();
    let error = std::process::Command::new(&python)
        .args(["-m", "agvuav.experiment"])
        .args(args)
        .env("AGVUAV_BIN", exe)
        .exec();
    Err(format!(
        "error: cannot run {}: {error}",
        python.to_string_lossy()
    ))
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
