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
    /// Env steps per action of the vectorized figures (the trainer's decision period).
    pub period: u32,
    /// `envs` envs stepped in parallel on all `threads`, each holding its action for
    /// `period` steps, as the trainer steps them.
    pub vectorized_steps_per_s: f64,
    /// The same `envs` envs on one thread: what the parallel figure scales from (16 worlds
    /// do not fit one core's cache as one does, so this is below the single-env figure).
    pub one_thread_same_envs_steps_per_s: f64,
    /// `vectorized_steps_per_s / one_thread_same_envs_steps_per_s`.
    pub parallel_scaling: f64,
    /// One env per thread on `threads` plain threads that never synchronise: the ceiling
    /// the vectorized figure can reach on this machine.
    pub independent_threads_steps_per_s: f64,
}

/// Measures for about `seconds` each: one env alone, `envs` envs in parallel, the same
/// envs on one thread, and one env per thread without synchronisation.
pub fn bench_env(scene: Arc<Scene>, envs: usize, period: u32, seconds: f64) -> EnvBench {
    let budget = Duration::from_secs_f64(seconds);
    let mut env = Env::new(scene.clone());
    let single = single_env(&mut env, 1, budget);
    let vectorized = vectorized_rate(&scene, envs, period, budget);
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool")
        .install(|| vectorized_rate(&scene, envs, period, budget));
    let threads = rayon::current_num_threads();
    EnvBench {
        scene: scene.name.clone(),
        obs_len: env.layout().len(),
        seconds_each: seconds,
        single_env_steps_per_s: single,
        envs,
        threads,
        period,
        vectorized_steps_per_s: vectorized,
        one_thread_same_envs_steps_per_s: one_thread,
        parallel_scaling: vectorized / one_thread,
        independent_threads_steps_per_s: independent_threads(&scene, threads, budget),
    }
}

/// Steps per second of `env` alone under random actions drawn from `seed`.
fn single_env(env: &mut Env, seed: u64, budget: Duration) -> f64 {
    let mut actions = PolicyActions::new(Policy::Random, seed, env.scene());
    env.reset_in_place(seed);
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
    steps as f64 / start.elapsed().as_secs_f64()
}

/// Steps per second of a [`VecEnv`] of `envs` on the current rayon pool: `bench env`'s
/// `vectorized_steps_per_s` (the Python bindings' benchmark calls it in its own process).
pub fn vectorized_rate(scene: &Arc<Scene>, envs: usize, period: u32, budget: Duration) -> f64 {
    let mut actions = PolicyActions::new(Policy::Random, 1, scene);
    let mut vec_env = VecEnv::new(scene.clone(), envs, 2);
    vec_env.reset();
    let mut batch = vec![crate::sim::NO_ACTION; envs];
    // The loop runs on a rayon worker, as a trainer's does: each step's fork-join then
    // takes the pool's fast path instead of waking it from outside.
    rayon::scope(|_| {
        let mut vec_steps = 0u64;
        let start = Instant::now();
        while start.elapsed() < budget {
            for _ in 0..20 {
                batch.iter_mut().for_each(|a| *a = actions.action());
                let taken: u32 = vec_env
                    .step_repeated(&batch, period)
                    .iter()
                    .map(|(_, n)| n)
                    .sum();
                vec_steps += taken as u64;
            }
        }
        vec_steps as f64 / start.elapsed().as_secs_f64()
    })
}

/// Steps per second, summed, of `threads` threads each stepping its own env.
fn independent_threads(scene: &Arc<Scene>, threads: usize, budget: Duration) -> f64 {
    let totals: Vec<f64> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let scene = scene.clone();
                s.spawn(move || single_env(&mut Env::new(scene), 7 + t as u64, budget))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("bench thread"))
            .collect()
    });
    totals.iter().sum()
}

/// What one PPO-CMA iteration at the paper's sizes costs (`agvuav bench learn`).
#[derive(Clone, Debug, Serialize)]
pub struct LearnBench {
    pub obs_dim: usize,
    pub hidden: Vec<usize>,
    pub activation: crate::learn::nets::Activation,
    pub samples: usize,
    pub minibatch: usize,
    pub updates_per_network: usize,
    /// Seconds of the variance-then-mean policy update…
    pub policy_update_s: f64,
    /// …of which the variance fit, and the mean fit (with μ_old's inference on all N).
    pub variance_update_s: f64,
    pub mean_update_s: f64,
    /// Seconds of the critic's updates (same count and minibatch).
    pub value_update_s: f64,
    /// Seconds to evaluate the policy on all samples (the rollout's inference).
    pub inference_s: f64,
    /// `samples / (policy_update_s + value_update_s + inference_s)`.
    pub samples_per_s: f64,
    /// Floating-point operations (10⁹) of the iteration's matrix products: every
    /// minibatch's forward pass, weight gradients and input gradients (none for the input
    /// layer), and the inference, held-fixed and old-policy passes, counted exactly.
    pub matmul_gflop: f64,
    /// `matmul_gflop` over the iteration's seconds.
    pub achieved_gflop_per_s: f64,
    /// What the learner's shards multiply at when that is all they do: one hidden-layer
    /// product of a minibatch shard (its rows × width · width × width) repeated on every
    /// shard at once, each single-threaded, as the fits run them.
    pub shard_product_gflop_per_s: f64,
    /// The roofline: `samples` over the time the products alone take at
    /// `shard_product_gflop_per_s`, with nothing else (no packing beyond the product's own,
    /// no nonlinearity, loss, Adam, gather or hand-off). No learner doing this iteration's
    /// arithmetic on these cores' gemm runs faster.
    pub roofline_samples_per_s: f64,
}

/// Multiply-adds of one row through a network of layer widths `widths` (input first,
/// output last): forward (one product a layer), and training (forward, the weight
/// gradient of every layer, the input gradient of every layer but the first).
fn multiply_adds_per_row(widths: &[usize]) -> (f64, f64) {
    let layers: Vec<f64> = widths.windows(2).map(|w| (w[0] * w[1]) as f64).collect();
    let forward: f64 = layers.iter().sum();
    let input_gradients: f64 = layers.iter().skip(1).sum();
    (forward, 2.0 * forward + input_gradients)
}

/// [`LearnBench::shard_product_gflop_per_s`]: `rows × width · width × width` products,
/// repeated on every shard at once for about a third of a second.
fn shard_product_gflop_per_s(rows: usize, width: usize) -> f64 {
    use agvuav_kernels::{Matrix, product};
    let lhs = vec![0.5f32; rows * width];
    let rhs = vec![0.25f32; width * width];
    let flop = 2.0 * (rows * width * width) as f64;
    let reps = ((0.3 * 90e9 / flop) as usize).max(3);
    let (lhs, rhs) = (
        Matrix {
            values: &lhs,
            rows,
            cols: width,
            transposed: false,
        },
        Matrix {
            values: &rhs,
            rows: width,
            cols: width,
            transposed: false,
        },
    );
    let seconds = crate::learn::shards::on_every_shard(&|_| {
        let start = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(product(lhs, rhs));
        }
        start.elapsed().as_secs_f64()
    });
    let slowest = seconds.iter().copied().fold(0.0, f64::max);
    seconds.len() as f64 * reps as f64 * flop / slowest / 1e9
}

/// Times one PPO-CMA iteration at the paper's sizes (3 × 512 policy and value networks,
/// N = 4,096 samples, minibatch 512, K = 100 updates per network) on random data shaped
/// like the warehouse's (220 observations, 3 actions).
pub fn bench_learn(
    hidden: &[usize],
    samples: usize,
    obs_dim: usize,
    activation: crate::learn::nets::Activation,
) -> LearnBench {
    // Where the trainer runs networks of this size (one thread below 512 wide).
    let widest = hidden.iter().copied().max().unwrap_or(0);
    crate::learn::on_learner_threads(widest, || {
        learn_iteration(hidden, samples, obs_dim, activation)
    })
}

fn learn_iteration(
    hidden: &[usize],
    samples: usize,
    obs_dim: usize,
    activation: crate::learn::nets::Activation,
) -> LearnBench {
    use crate::learn::batch::Batch;
    use crate::learn::nets::{Mlp, regress};
    use crate::learn::ppo_cma::{CmaConfig, CmaPolicy};
    use crate::learn::shards::SHARDS;
    use crate::rng::Rng;

    let device = crate::learn::device();
    let k = 3;
    let config = CmaConfig::default();
    let (minibatch, updates) = (config.minibatch, config.updates_per_iteration);
    let mean = Mlp::new(obs_dim, hidden, k, &mut Rng::new(1), &device).with_activation(activation);
    let log_var =
        Mlp::new(obs_dim, hidden, k, &mut Rng::new(2), &device).with_activation(activation);
    let mut policy =
        CmaPolicy::new(mean, log_var, 1.0, config, &device).starting_at(&[0.0; 3], &[1.0; 3]);
    let mut rng = Rng::new(3);
    let obs: Vec<f32> = (0..samples * obs_dim)
        .map(|_| rng.range_f32(-1.0, 1.0))
        .collect();

    let start = Instant::now();
    let (old_mean, old_var) = policy.mean_var(&obs, samples);
    let inference_s = start.elapsed().as_secs_f64();
    let actions: Vec<f32> = old_mean
        .iter()
        .map(|m| (m + rng.range_f32(-1.0, 1.0)).clamp(-1.0, 1.0))
        .collect();
    let batch = Batch {
        obs_dim,
        act_dim: k,
        executed: actions.clone(),
        actions,
        advantages: (0..samples).map(|_| rng.range_f32(-1.0, 1.0)).collect(),
        obs: obs.clone(),
        old_mean,
        old_var,
    };
    let start = Instant::now();
    let stats = policy.update(&batch, &|rows| rows.to_vec(), &mut rng);
    let policy_update_s = start.elapsed().as_secs_f64();

    let value = Mlp::new(obs_dim, hidden, 1, &mut Rng::new(3), &device).with_activation(activation);
    let mut optim = crate::learn::adam::adam();
    let returns: Vec<f32> = (0..samples).map(|_| rng.range_f32(-1.0, 1.0)).collect();
    let start = Instant::now();
    regress(
        value, &mut optim, &obs, &returns, samples, minibatch, updates, 5e-4, &mut rng,
    );
    let value_update_s = start.elapsed().as_secs_f64();
    let seconds = policy_update_s + value_update_s + inference_s;
    let widths = |outputs: usize| -> Vec<usize> {
        let mut w = vec![obs_dim];
        w.extend_from_slice(hidden);
        w.push(outputs);
        w
    };
    let (policy_forward, policy_train) = multiply_adds_per_row(&widths(k));
    let (_, value_train) = multiply_adds_per_row(&widths(1));
    let trained_rows = (updates * minibatch) as f64;
    // Inference: the mean and the variance networks on every sample, then the fits' passes.
    let inferred_rows = (2 * samples + stats.held_fixed_rows) as f64;
    let matmul_gflop = 2.0
        * (2.0 * trained_rows * policy_train
            + trained_rows * value_train
            + inferred_rows * policy_forward)
        / 1e9;
    let widest = hidden.iter().copied().max().unwrap_or(1);
    let shard_rate = shard_product_gflop_per_s(minibatch.div_ceil(SHARDS), widest);
    LearnBench {
        obs_dim,
        hidden: hidden.to_vec(),
        activation,
        samples,
        minibatch,
        updates_per_network: updates,
        policy_update_s,
        variance_update_s: stats.variance_seconds,
        mean_update_s: stats.mean_seconds,
        value_update_s,
        inference_s,
        samples_per_s: samples as f64 / seconds,
        matmul_gflop,
        achieved_gflop_per_s: matmul_gflop / seconds,
        shard_product_gflop_per_s: shard_rate,
        roofline_samples_per_s: samples as f64 * shard_rate / matmul_gflop,
    }
}

/// End-to-end training throughput (`agvuav bench train`): a few iterations of a model on
/// a scene, rollouts and updates together, as `train --no-render` runs them.
#[derive(Clone, Debug, Serialize)]
pub struct TrainBench {
    pub model: String,
    pub scene: String,
    pub hidden: Vec<usize>,
    pub activation: crate::learn::nets::Activation,
    pub envs: usize,
    pub decision_period: u32,
    pub samples_per_iteration: usize,
    pub iterations: usize,
    pub threads: usize,
    /// Env steps per second, rollouts and updates together.
    pub steps_per_s: f64,
    /// Decisions (policy samples) per second: `steps_per_s / decision_period`.
    pub samples_per_s: f64,
    /// Shares of the wall time spent stepping envs (with the policy) and updating networks.
    pub rollout_share: f64,
    pub update_share: f64,
    /// Wall time `total_steps` env steps would take at this rate, hours.
    pub hours_for: f64,
    pub total_steps: u64,
}

/// Trains `model` for `iterations` on `scene` with `hidden` networks (policy and value)
/// and the paper's other settings; the demos feed the discriminator or BC.
pub fn bench_train(
    scene: Arc<Scene>,
    model: crate::learn::config::Model,
    hidden: &[usize],
    iterations: usize,
    decision_period: Option<u32>,
    activation: crate::learn::nets::Activation,
    expert: crate::learn::envs::ExpertData,
) -> Result<TrainBench, String> {
    use crate::learn::config::TrainConfig;
    use crate::learn::trainer::Trainer;
    let mut config = TrainConfig::for_model(model);
    config.activation = activation;
    config.policy_hidden = hidden.to_vec();
    config.value_hidden = hidden.to_vec();
    if let Some(period) = decision_period {
        config.decision_period = period;
    }
    let layout = crate::sim::obs::ObsLayout::for_scene(&scene);
    let mut trainer = Trainer::new(config.clone(), layout.len(), 3, expert, 0)?;
    let mut envs =
        crate::train::WarehouseEnvs::new(scene.clone(), config.envs, 1, config.decision_period);
    let (mut rollout, mut update) = (0.0, 0.0);
    let start = Instant::now();
    rayon::scope(|_| {
        for _ in 0..iterations {
            let report = trainer.iterate(&mut envs);
            rollout += report.rollout_seconds;
            update += report.update_seconds;
        }
    });
    let seconds = start.elapsed().as_secs_f64();
    let steps_per_s = trainer.state.env_steps as f64 / seconds;
    Ok(TrainBench {
        model: model.name().into(),
        scene: scene.name.clone(),
        hidden: hidden.to_vec(),
        activation,
        envs: config.envs,
        decision_period: config.decision_period,
        samples_per_iteration: config.samples_per_iteration,
        iterations,
        threads: rayon::current_num_threads(),
        steps_per_s,
        samples_per_s: steps_per_s / f64::from(config.decision_period.max(1)),
        rollout_share: rollout / seconds,
        update_share: update / seconds,
        hours_for: config.total_steps as f64 / steps_per_s / 3600.0,
        total_steps: config.total_steps,
    })
}

#[cfg(test)]
mod tests {
    use super::multiply_adds_per_row;

    /// A row through 2 → 3 → 1: forward 2·3 + 3·1 = 9 multiply-adds; training adds both
    /// weight gradients (9 again) and the second layer's input gradient (3), none for the
    /// input layer. And the paper's 220 → 3 × 512 → 3, by hand.
    #[test]
    fn multiply_adds_count_forward_weight_and_input_gradients() {
        assert_eq!(multiply_adds_per_row(&[2, 3, 1]), (9.0, 21.0));
        let forward = 220.0 * 512.0 + 2.0 * 512.0 * 512.0 + 512.0 * 3.0;
        let input_gradients = 2.0 * 512.0 * 512.0 + 512.0 * 3.0;
        assert_eq!(
            multiply_adds_per_row(&[220, 512, 512, 512, 3]),
            (forward, 2.0 * forward + input_gradients)
        );
    }
}
