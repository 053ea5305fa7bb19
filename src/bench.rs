//! `agvuav bench env`: environment steps per second with sensors and random actions, for
//! one env on one thread and for N envs stepped in parallel.

use crate::rollout::{Policy, PolicyActions};
use crate::scene::Scene;
use crate::sim::env::Env;
use crate::sim::vec_env::VecEnv;
use serde::Serialize;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Clone, Debug, Serialize)]
pub struct EnvBench {
    pub scene: String,
    pub obs_len: usize,
    pub seconds_each: f64,
    pub single_env_steps_per_s: f64,
    pub envs: usize,
    pub threads: usize,
    pub vectorized_steps_per_s: f64,
}

/// Measures for about `seconds` each: one env alone, then `envs` envs in parallel.
pub fn bench_env(scene: Arc<Scene>, envs: usize, seconds: f64) -> EnvBench {
    let budget = Duration::from_secs_f64(seconds);
    let mut actions = PolicyActions::new(Policy::Random, 1);

    let mut env = Env::new(scene.clone());
    env.reset_in_place(0);
    let (mut steps, mut episode) = (0u64, 0u64);
    let start = Instant::now();
    while start.elapsed() < budget {
        for _ in 0..100 {
            let t = env.step_in_place(actions.action());
            if t.terminated || t.truncated {
                episode += 1;
                env.reset_in_place(episode);
            }
        }
        steps += 100;
    }
    let single = steps as f64 / start.elapsed().as_secs_f64();

    let mut vec_env = VecEnv::new(scene.clone(), envs, 2);
    vec_env.reset();
    let mut batch = vec![[0.0f32; 3]; envs];
    // The loop runs on a rayon worker, as a trainer's does: each step's fork-join then
    // takes the pool's fast path instead of waking it from outside.
    let vectorized = rayon::scope(|_| {
        let mut vec_steps = 0u64;
        let start = Instant::now();
        while start.elapsed() < budget {
            for _ in 0..20 {
                batch.iter_mut().for_each(|a| *a = actions.action());
                vec_env.step(&batch);
            }
            vec_steps += 20 * envs as u64;
        }
        vec_steps as f64 / start.elapsed().as_secs_f64()
    });
    EnvBench {
        scene: scene.name.clone(),
        obs_len: env.layout().len(),
        seconds_each: seconds,
        single_env_steps_per_s: single,
        envs,
        threads: rayon::current_num_threads(),
        vectorized_steps_per_s: vectorized,
    }
}
