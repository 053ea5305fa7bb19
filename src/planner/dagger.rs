//! DAgger (Ross et al. 2011) for `agvuav expert --dagger`: a trained policy drives and the
//! planner labels each decision, so the demo covers the states the policy reaches.

use crate::loaded_policy::LoadedPolicy;
use crate::rng::Rng;
use crate::sim::Action;

/// DAgger (Ross et al. 2011): a trained policy drives and the planner labels every
/// decision with what it would do there, so the demo covers the states the policy
/// actually reaches. With probability `beta` a decision is the planner's own.
#[derive(Clone, Copy)]
pub struct Dagger<'a> {
    pub policy: &'a LoadedPolicy,
    pub beta: f32,
}

impl Dagger<'_> {
    /// The decision executed: the policy's on its own observation, or with probability
    /// `beta` the planner's `label`.
    pub fn executed(&self, own_obs: &[f32], label: Action, rng: &mut Rng) -> Action {
        if rng.range_f32(0.0, 1.0) >= self.beta {
            self.policy.action(own_obs)
        } else {
            label
        }
    }
}

/// The demo header's `source` for a DAgger demo: its states are the policy's, so the
/// discriminator does not take them for the expert's.
pub const DAGGER_SOURCE: &str = "dagger";
