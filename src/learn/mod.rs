//! Learners in burn 0.22 on the `flex` CPU backend, independent of the window: networks,
//! GAE, and the policy updates of PPO and PPO-CMA(-m), proven on known-answer problems
//! (the paper's Fig. 1 task in [`toy`]).

pub mod bc;
pub mod checkpoint;
pub mod gae;
pub mod gail;
pub mod gym_train;
pub mod nets;
pub mod store;
pub mod toy;
pub mod trainer;
pub mod updates;

use burn::prelude::Device;

/// The device every learner uses: burn's pure-Rust CPU backend, with autodiff.
pub fn device() -> Device {
    Device::flex().autodiff()
}
