//! The gym ports (Pendulum, MountainCarContinuous) as [`Envs`] for the shared trainer, and
//! the settings that prove PPO-CMA and PPO on them (the paper's §4.1 check).

use super::config::{Model, TrainConfig};
use super::envs::{EnvOutcome, Envs, EpisodeEnd, ExpertData};
use super::report::IterationReport;
use super::trainer::Trainer;
use crate::gym::GymEnv;
use crate::rng::Rng;

/// Copies of one gym task with automatic reset and gymnasium's time limit.
pub struct GymEnvs {
    envs: Vec<Box<dyn GymEnv>>,
    rng: Rng,
    obs: Vec<f32>,
    steps: Vec<u32>,
    returns: Vec<f64>,
    /// Env steps each action is held for (1: the plain task).
    pub decision_period: u32,
}

impl GymEnvs {
    pub fn new(mut envs: Vec<Box<dyn GymEnv>>, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let obs = envs.iter_mut().flat_map(|e| e.reset(&mut rng)).collect();
        let n = envs.len();
        GymEnvs {
            envs,
            rng,
            obs,
            steps: vec![0; n],
            returns: vec![0.0; n],
            decision_period: 1,
        }
    }
}

impl Envs for GymEnvs {
    fn len(&self) -> usize {
        self.envs.len()
    }
    fn obs_dim(&self) -> usize {
        self.envs[0].obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.envs[0].act_dim()
    }
    fn observations(&self) -> &[f32] {
        &self.obs
    }
    fn step(&mut self, actions: &[f32]) -> Vec<EnvOutcome> {
        let (d, k) = (self.obs_dim(), self.act_dim());
        let mut outcomes = Vec::with_capacity(self.envs.len());
        for (e, env) in self.envs.iter_mut().enumerate() {
            let scale = env.action_scale();
            let a: Vec<f32> = actions[e * k..(e + 1) * k]
                .iter()
                .map(|x| x * scale)
                .collect();
            // Hold the action for the decision period, stopping at the episode's end.
            let (mut next, mut reward, mut terminated, mut truncated) =
                (Vec::new(), 0.0, false, false);
            let mut taken = 0;
            while taken < self.decision_period.max(1) && !(terminated || truncated) {
                let (o, r, t) = env.step(&a);
                (next, terminated) = (o, t);
                reward += r;
                taken += 1;
                self.steps[e] += 1;
                self.returns[e] += f64::from(r);
                truncated = !terminated && self.steps[e] >= env.max_steps();
            }
            let mut outcome = EnvOutcome {
                steps: taken,
                reward,
                terminated,
                truncated,
                final_obs: None,
                ended: None,
            };
            if terminated || truncated {
                outcome.ended = Some(EpisodeEnd {
                    env: e,
                    at_step: 0,
                    index: 0,
                    env_return: self.returns[e],
                    steps: self.steps[e],
                    collisions: 0,
                    completion: if terminated { 1.0 } else { 0.0 },
                    path: None,
                    from_demo: false,
                });
                outcome.final_obs = Some(next);
                self.steps[e] = 0;
                self.returns[e] = 0.0;
                let first = env.reset(&mut self.rng);
                self.obs[e * d..(e + 1) * d].copy_from_slice(&first);
            } else {
                self.obs[e * d..(e + 1) * d].copy_from_slice(&next);
            }
            outcomes.push(outcome);
        }
        outcomes
    }
}

/// The settings of a gym run: 2 × 64 tanh networks, 16 envs, the references' rates.
pub fn gym_config(
    model: Model,
    iterations: usize,
    samples: usize,
    initial_std: f32,
) -> TrainConfig {
    let mut config = TrainConfig::for_model(model);
    config.total_steps = (iterations * samples) as u64;
    config.samples_per_iteration = samples;
    config.decision_period = 1;
    config.policy_hidden = vec![64, 64];
    config.value_hidden = vec![64, 64];
    config.initial_std = initial_std;
    config.ppo.updates_per_iteration = (10 * samples / config.ppo.minibatch).max(1);
    config
}

/// Trains `config.model` (PPO or PPO-CMA) on `envs`; returns every iteration's report.
pub fn train_gym(
    envs: Vec<Box<dyn GymEnv>>,
    config: &TrainConfig,
    seed: u64,
    mut on_iteration: impl FnMut(&IterationReport),
) -> Result<Vec<IterationReport>, String> {
    let mut envs = GymEnvs::new(envs, seed ^ 0x6a9);
    envs.decision_period = config.decision_period;
    let (d, k) = (envs.obs_dim(), envs.act_dim());
    let mut trainer = Trainer::new(config.clone(), d, k, ExpertData::default(), seed)?;
    let mut reports = Vec::new();
    for _ in 0..config.iterations() {
        let report = trainer.iterate(&mut envs);
        on_iteration(&report);
        reports.push(report);
    }
    Ok(reports)
}

/// The gym ports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GymTask {
    Pendulum,
    MountainCar,
}

/// One `agvuav gym` run's settings.
pub struct GymRun {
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
pub fn train_gym_task(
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
