//! The measuring commands: `bench learn|train|env`, `soak` (resident memory over long
//! runs) and `toy` (the paper's Fig. 1 task).

use super::{DEFAULT_SCENE, load_scene, print_report, resolve_scene_path, shipped_demo};
use crate::bench::bench_env;
use std::path::PathBuf;

/// The paper's Fig. 1 task: PPO-CMA, PPO and the unclipped surrogate on reward −‖a‖².
#[derive(clap::Args, Debug)]
pub struct ToyArgs {
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Log the three panels (actions per iteration, coloured by advantage sign) to this .rrd.
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

impl ToyArgs {
    pub fn run(self) -> Result<(), String> {
        let ToyArgs { seed, rrd, json } = self;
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
            rec.flush_blocking()
                .map_err(|e| format!("cannot write {}: {e}", path.display()))
        });
        if let Err(e) = logged {
            return Err(format!("error: {e}"));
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
}

/// Millions of env steps, then a long training run, with resident memory sampled:
/// fails when either grows more than --max-growth-pct past its warm-up.
#[derive(clap::Args, Debug)]
pub struct SoakArgs {
    /// The scene the envs step on.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    #[arg(long, default_value_t = 10_000_000)]
    pub env_steps: u64,
    /// Parallel envs (default: the trainer's, 16).
    #[arg(long)]
    pub envs: Option<usize>,
    /// The training run: scene, config (its demos are the scene's planner demo) and
    /// length.
    #[arg(long, default_value = "scenes/small.ron")]
    pub train_scene: PathBuf,
    #[arg(long, default_value = "configs/ci/ppo-cma-gail.ron")]
    pub train_config: PathBuf,
    #[arg(long, default_value_t = 1_000_000)]
    pub train_steps: u64,
    #[arg(long, default_value_t = 5.0)]
    pub max_growth_pct: f64,
    #[arg(long)]
    pub json: bool,
}

impl SoakArgs {
    pub fn run(self) -> Result<(), String> {
        let SoakArgs {
            scene,
            env_steps,
            envs,
            train_scene,
            train_config,
            train_steps,
            max_growth_pct,
            json,
        } = self;
        let scene = load_scene(&resolve_scene_path(&scene))?;
        let train_scene = load_scene(&resolve_scene_path(&train_scene))?;
        let mut config =
            crate::learn::config::TrainConfig::load(&resolve_scene_path(&train_config))
                .map_err(|e| format!("error: {e}"))?;
        config.total_steps = train_steps;
        let defaults = crate::learn::config::TrainConfig::default();
        let envs = envs.unwrap_or(defaults.envs).max(1);
        eprintln!(
            "soak: {env_steps} env steps on {} ({envs} envs, period {})…",
            scene.name, defaults.decision_period
        );
        let (env_memory, env_seconds, env_episodes) =
            crate::soak::soak_envs(scene.clone(), envs, defaults.decision_period, env_steps);
        let out = std::env::temp_dir().join(format!("agvuav-soak-{}", std::process::id()));
        let demos = vec![shipped_demo(&train_scene)];
        let model = config.model;
        let options = crate::train::TrainOptions {
            demos: if model.needs_demos() {
                demos
            } else {
                Vec::new()
            },
            existing: crate::train::ExistingRun::StartOver,
            ..crate::train::TrainOptions::new(train_scene.clone(), config, out.clone())
        };
        eprintln!(
            "soak: a {} run of {train_steps} env steps on {}…",
            model.name(),
            train_scene.name
        );
        let trained = crate::soak::soak_training(options);
        let _ = std::fs::remove_dir_all(&out);
        let (train_memory, train_seconds) = trained.map_err(|e| format!("error: {e}"))?;
        let flat =
            env_memory.growth_pct <= max_growth_pct && train_memory.growth_pct <= max_growth_pct;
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
            println!(
                "{}",
                serde_json::to_string(&report).expect("the report serialises")
            );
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
            Err(format!(
                "error: resident memory grew more than {max_growth_pct} % after warm-up"
            ))
        }
    }
}

/// Samples per second of one PPO-CMA iteration at the paper's sizes (burn, CPU).
#[derive(clap::Args, Debug)]
pub struct BenchLearnArgs {
    /// Hidden layers of the policy and value networks (paper: 512 512 512).
    #[arg(long, num_args = 1.., default_values_t = [512usize, 512, 512])]
    pub hidden: Vec<usize>,
    #[arg(long, default_value_t = 4096)]
    pub samples: usize,
    /// Hidden-layer nonlinearity (bench/ppo_cma_iteration.py takes the same flag).
    #[arg(long, value_enum, default_value = "tanh")]
    pub activation: ActivationArg,
    #[arg(long)]
    pub json: bool,
}

impl BenchLearnArgs {
    pub fn run(self) -> Result<(), String> {
        let BenchLearnArgs {
            hidden,
            samples,
            activation,
            json,
        } = self;
        let b = crate::bench::bench_learn(&hidden, samples, 220, activation.into());
        print_report(json, &b, || {
            format!(
                "PPO-CMA iteration, {} samples, nets {:?}, minibatch {}, K = {}: {:.0} samples/s \
                     (policy update {:.2} s, value update {:.2} s, inference {:.2} s); \
                     {:.0} GFLOP of products at {:.0} GFLOP/s, the shards' bare product \
                     {:.0} GFLOP/s, roofline {:.0} samples/s",
                b.samples,
                b.hidden,
                b.minibatch,
                b.updates_per_network,
                b.samples_per_s,
                b.policy_update_s,
                b.value_update_s,
                b.inference_s,
                b.matmul_gflop,
                b.achieved_gflop_per_s,
                b.shard_product_gflop_per_s,
                b.roofline_samples_per_s
            )
        });
        Ok(())
    }
}

/// End-to-end training steps per second of a model on a scene (rollouts + updates).
#[derive(clap::Args, Debug)]
pub struct BenchTrainArgs {
    #[arg(long, value_enum, default_value = "ppo-cma-gail")]
    pub algo: crate::learn::config::Model,
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    /// Hidden layers of the policy and value networks (the bar: 128 128; paper: 512 512 512).
    #[arg(long, num_args = 1.., default_values_t = [128usize, 128])]
    pub hidden: Vec<usize>,
    #[arg(long, default_value_t = 3)]
    pub iterations: usize,
    /// Env steps per decision (default: the config's, 5).
    #[arg(long)]
    pub decision_period: Option<u32>,
    /// Hidden-layer nonlinearity of every network.
    #[arg(long, value_enum, default_value = "tanh")]
    pub activation: ActivationArg,
    #[arg(long)]
    pub json: bool,
}

impl BenchTrainArgs {
    pub fn run(self) -> Result<(), String> {
        let BenchTrainArgs {
            algo,
            scene,
            hidden,
            iterations,
            decision_period,
            activation,
            json,
        } = self;
        let scene = load_scene(&scene)?;
        let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
        let demos = shipped_demo(&scene);
        let expert = if algo.needs_demos() {
            crate::train::load_expert(&demos, &layout).map_err(|e| format!("error: {e}"))?
        } else {
            crate::learn::envs::ExpertData::default()
        };
        let b = crate::bench::bench_train(
            scene,
            algo,
            &hidden,
            iterations,
            decision_period,
            activation.into(),
            expert,
        )
        .map_err(|e| format!("error: {e}"))?;
        print_report(json, &b, || {
            format!(
                "{} on {}, nets {:?}, {} envs, {} iterations of {} decisions (period {}): {:.0} env steps/s \
                     (rollouts {:.0} %, updates {:.0} %); {} steps would take {:.1} h",
                b.model,
                b.scene,
                b.hidden,
                b.envs,
                b.iterations,
                b.samples_per_iteration,
                b.decision_period,
                b.steps_per_s,
                100.0 * b.rollout_share,
                100.0 * b.update_share,
                b.total_steps,
                b.hours_for
            )
        });
        Ok(())
    }
}

/// Environment steps per second (sensors on, random actions), one env and N in parallel.
#[derive(clap::Args, Debug)]
pub struct BenchEnvArgs {
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    /// Parallel instances (default: the trainer's, 16).
    #[arg(long)]
    pub envs: Option<usize>,
    /// Steps each action is held in the vectorized figures (default: the trainer's
    /// decision period, 5; 1 measures a fork-join per env step).
    #[arg(long)]
    pub period: Option<u32>,
    /// Seconds to measure each figure.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    #[arg(long)]
    pub json: bool,
}

impl BenchEnvArgs {
    pub fn run(self) -> Result<(), String> {
        let BenchEnvArgs {
            scene,
            envs,
            period,
            seconds,
            json,
        } = self;
        load_scene(&scene).map(|scene| {
                let defaults = crate::learn::config::TrainConfig::default();
                let envs = envs.unwrap_or(defaults.envs);
                let period = period.unwrap_or(defaults.decision_period).max(1);
                let b = bench_env(scene, envs.max(1), period, seconds);
                print_report(json, &b, || {
                    format!(
                        "scene {} (obs {}): single env {:.0} steps/s; {} envs on {} threads, period {}: {:.0} steps/s \
                         ({:.2}x the same envs on one thread, {:.0}); one env per thread, unsynchronised: {:.0} steps/s",
                        b.scene, b.obs_len, b.single_env_steps_per_s, b.envs, b.threads, b.period,
                        b.vectorized_steps_per_s, b.parallel_scaling, b.one_thread_same_envs_steps_per_s,
                        b.independent_threads_steps_per_s
                    )
                });
            })
    }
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
