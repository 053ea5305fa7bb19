//! Learners in burn 0.22 on the `flex` CPU backend, independent of the window: networks,
//! GAE, and the policy updates of PPO (`ppo`) and PPO-CMA(-m) (`ppo_cma`), proven on known-answer problems
//! (the paper's Fig. 1 task in [`toy`]).

pub mod adam;
pub mod agv_commands;
pub mod batch;
pub mod bc;
pub mod checkpoint;
pub mod claims;
pub mod config;
pub mod envs;
pub mod flight_guide;
pub mod fused;
pub mod gae;
pub mod gail;
pub mod gym_train;
pub mod nets;
pub mod norm;
pub mod path_guide;
pub mod policy;
pub mod ppo;
pub mod ppo_cma;
pub mod report;
pub mod safety_field;
pub mod shards;
pub mod store;
pub mod target_features;
pub mod toy;
pub mod trainer;
pub mod uav_commands;
pub mod weights;

use burn::prelude::Device;

/// The device every learner uses: burn's pure-Rust CPU backend, with autodiff.
pub fn device() -> Device {
    Device::flex().autodiff()
}

/// The narrowest widest-hidden-layer at which the learner's tensor work runs on every core.
pub const PARALLEL_MIN_WIDTH: usize = 512;

/// Runs `f`, a learner's updates for networks whose widest hidden layer is `widest`, where
/// they train fastest. burn-flex (feature `rayon`) splits matmuls above 192³ multiply-adds
/// and long element-wise loops over the rayon pool it is called from. At the paper's 3 × 512
/// that pays (`bench learn` +16 %, `bench train` +28 % on 2 cores); at 2 × 128 and 2 × 256
/// the hand-offs cost more than they save (−27 %, −11 %). So below [`PARALLEL_MIN_WIDTH`]
/// `f` runs on a one-thread pool of the calling thread's own, where those splits run
/// inline. The numbers do not depend on it: the splits are over rows and output blocks, not
/// over sums (a unit test trains a 512-wide network on both paths and compares bit for bit).
pub fn on_learner_threads<R: Send>(widest: usize, f: impl FnOnce() -> R + Send) -> R {
    if widest >= PARALLEL_MIN_WIDTH {
        return f();
    }
    // One pool per calling thread: trainers on several threads (`experiment --jobs`, the
    // tests) keep their own core each instead of queueing on a shared one.
    thread_local! {
        static ONE_THREAD: rayon::ThreadPool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .thread_name(|_| "agvuav-learner".into())
            .build()
            .expect("a one-thread pool for small networks");
    }
    ONE_THREAD.with(|pool| pool.install(f))
}

#[cfg(test)]
mod tests {
    use super::nets::{Activation, Mlp, regress, tensor2, values};
    use crate::rng::Rng;

    /// Two Adam steps of a 2 × 512 network on 512 rows, then its outputs, on the pool
    /// `on_learner_threads` picks for `widest`.
    fn trained_outputs(widest: usize) -> Vec<f32> {
        super::on_learner_threads(widest, || {
            let device = super::device();
            let (rows, d) = (512, 64);
            let mut rng = Rng::new(9);
            let x: Vec<f32> = (0..rows * d).map(|_| rng.range_f32(-1.0, 1.0)).collect();
            let y: Vec<f32> = (0..rows).map(|_| rng.range_f32(-1.0, 1.0)).collect();
            let net = Mlp::new(d, &[512, 512], 1, &mut Rng::new(4), &device)
                .with_activation(Activation::LeakyRelu);
            let mut optim = crate::learn::adam::adam();
            let (net, _) = regress(net, &mut optim, &x, &y, rows, rows, 2, 1e-3, &mut rng);
            values(net.forward(tensor2(&x, rows, d, &device)))
        })
    }

    #[test]
    fn the_learner_computes_the_same_numbers_on_every_core_as_on_one() {
        assert!(
            rayon::current_num_threads() > 1
                || std::thread::available_parallelism().map_or(1, |n| n.get()) == 1
        );
        let all_cores = trained_outputs(super::PARALLEL_MIN_WIDTH);
        let one_thread = trained_outputs(super::PARALLEL_MIN_WIDTH - 1);
        assert_eq!(all_cores.len(), 512);
        let same = all_cores
            .iter()
            .zip(&one_thread)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "burn-flex's parallel splits changed the numbers");
    }
}
