//! `agvuav soak`: millions of env steps, then a long training run, with the process's
//! resident memory sampled along the way. What a user who leaves a run overnight relies
//! on: memory that stays flat once the pools, buffers and caches have warmed up.
//!
//! Growth is measured from a warm mark (a fifth of the way in) to the end, so one-time
//! allocations (Bevy worlds, rayon's pool, the first minibatches) are not counted.

use crate::rollout::{Policy, PolicyActions};
use crate::scene::Scene;
use crate::sim::vec_env::VecEnv;
use crate::train::{TrainOptions, train};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Resident memory now, from `/proc/self/status` (`VmRSS`), in MiB; `None` where the
/// system has no such file.
pub fn resident_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Resident memory along one phase: `(env steps done, MiB)` samples.
#[derive(Clone, Debug, Default, Serialize)]
pub struct MemoryTrace {
    pub samples: Vec<(u64, f64)>,
    /// Steps at the warm mark, and the memory there and at the end.
    pub warm_at_steps: u64,
    pub warm_mib: f64,
    pub end_mib: f64,
    pub peak_mib: f64,
    /// `100 × (end − warm) / warm`.
    pub growth_pct: f64,
}

impl MemoryTrace {
    fn push(&mut self, steps: u64) {
        if let Some(mib) = resident_mib() {
            self.samples.push((steps, mib));
        }
    }

    /// Fills in the warm mark (the first sample at or past a fifth of `total`), the end and
    /// the growth.
    fn finish(mut self, total: u64) -> Self {
        let warm = self
            .samples
            .iter()
            .find(|(s, _)| *s >= total / 5)
            .or(self.samples.first())
            .copied()
            .unwrap_or((0, 0.0));
        (self.warm_at_steps, self.warm_mib) = warm;
        self.end_mib = self.samples.last().map_or(0.0, |s| s.1);
        self.peak_mib = self.samples.iter().map(|s| s.1).fold(0.0, f64::max);
        self.growth_pct = if self.warm_mib > 0.0 {
            100.0 * (self.end_mib - self.warm_mib) / self.warm_mib
        } else {
            0.0
        };
        self
    }
}

/// `agvuav soak`'s answer.
#[derive(Clone, Debug, Serialize)]
pub struct SoakReport {
    pub env_scene: String,
    pub envs: usize,
    pub decision_period: u32,
    pub env_steps: u64,
    pub env_seconds: f64,
    pub env_episodes: u64,
    pub env_memory: MemoryTrace,
    pub train_scene: String,
    pub train_model: String,
    pub train_steps: u64,
    pub train_seconds: f64,
    pub train_memory: MemoryTrace,
    /// The limit on either phase's growth, percent, and whether both stayed within it.
    pub max_growth_pct: f64,
    pub flat: bool,
}

/// Steps `envs` envs of `scene` under random actions held for `period` steps until
/// `steps` env steps are done, sampling memory 50 times on the way. Returns the trace,
/// the seconds and the episodes finished.
pub fn soak_envs(
    scene: Arc<Scene>,
    envs: usize,
    period: u32,
    steps: u64,
) -> (MemoryTrace, f64, u64) {
    let mut actions = PolicyActions::new(Policy::Random, 1, &scene);
    let mut vec_env = VecEnv::new(scene, envs, 3);
    vec_env.reset();
    let mut batch = vec![crate::sim::NO_ACTION; envs];
    let mut trace = MemoryTrace::default();
    let every = (steps / 50).max(1);
    let (mut done, mut next_sample, mut episodes) = (0u64, 0u64, 0u64);
    let start = Instant::now();
    // On a rayon worker, as the trainer steps its envs.
    rayon::scope(|_| {
        while done < steps {
            if done >= next_sample {
                trace.push(done);
                next_sample += every;
            }
            batch.iter_mut().for_each(|a| *a = actions.action());
            for (t, n) in vec_env.step_repeated(&batch, period) {
                done += u64::from(*n);
                episodes += u64::from(t.terminated || t.truncated);
            }
        }
    });
    trace.push(done);
    (trace.finish(steps), start.elapsed().as_secs_f64(), episodes)
}

/// Runs `options` (a new training run) to its end, sampling memory every 200 ms against
/// the run's env step count. Returns the trace and the seconds.
pub fn soak_training(mut options: TrainOptions) -> Result<(MemoryTrace, f64), String> {
    let steps_done = Arc::new(AtomicU64::new(0));
    options.steps_done = Some(steps_done.clone());
    let total = options.config.total_steps;
    let finished = AtomicBool::new(false);
    let stop = AtomicBool::new(false);
    let start = Instant::now();
    let (result, trace) = std::thread::scope(|s| {
        let sampler = s.spawn(|| {
            let mut trace = MemoryTrace::default();
            while !finished.load(Ordering::Relaxed) {
                trace.push(steps_done.load(Ordering::Relaxed));
                std::thread::sleep(Duration::from_millis(200));
            }
            trace.push(steps_done.load(Ordering::Relaxed));
            trace
        });
        let result = train(&options, &stop);
        finished.store(true, Ordering::Relaxed);
        (result, sampler.join().expect("the memory sampler"))
    });
    result?;
    Ok((trace.finish(total), start.elapsed().as_secs_f64()))
}
