//! What the training loops see of a policy: the [`Policy`] enum over PPO-CMA
//! ([`super::ppo_cma`]) and PPO ([`super::ppo`]), with behaviour cloning, saving and
//! loading.

use super::batch::Batch;
use super::ppo::PpoPolicy;
use super::ppo_cma::CmaPolicy;
use crate::rng::Rng;

/// Either policy, behind one interface for the training loops.
pub enum Policy {
    Cma(Box<CmaPolicy>),
    Ppo(Box<PpoPolicy>),
}

impl Policy {
    /// Mean and variance for `n` observations.
    pub fn mean_var(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        match self {
            Policy::Cma(p) => p.mean_var(obs, n),
            Policy::Ppo(p) => p.mean_var(obs, n),
        }
    }

    /// One iteration's policy update on raw observations (`normalize` maps them to the
    /// networks' input); returns the last minibatch's loss of each network.
    pub fn update(
        &mut self,
        batch: &Batch,
        normalize: &dyn Fn(&[f32]) -> Vec<f32>,
        rng: &mut Rng,
    ) -> Vec<(&'static str, f32)> {
        match self {
            Policy::Cma(p) => {
                let stats = p.update(batch, normalize, rng);
                vec![
                    ("policy_variance", stats.variance_loss),
                    ("policy_mean", stats.mean_loss),
                ]
            }
            Policy::Ppo(p) => vec![("policy", p.update(batch, normalize, rng))],
        }
    }

    /// Behaviour cloning of the policy mean on demonstration pairs (`obs` normalised):
    /// `updates` minibatch steps of mean squared error. Returns the last loss.
    pub fn clone_behaviour(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        minibatch: usize,
        updates: usize,
        learning_rate: f64,
        rng: &mut Rng,
    ) -> f32 {
        let k = match self {
            Policy::Cma(p) => p.mean.output_size(),
            Policy::Ppo(p) => p.policy.mean.output_size(),
        };
        let rows = actions.len() / k.max(1);
        if rows == 0 {
            return f32::NAN;
        }
        let m = minibatch.min(rows).max(1);
        let mut last = f32::NAN;
        for _ in 0..updates {
            let (x, a) = super::nets::sample_rows(obs, actions, rows, m, rng);
            last = match self {
                Policy::Cma(p) => p.clone_step(&x, &a, m, learning_rate),
                Policy::Ppo(p) => p.clone_step(&x, &a, m, learning_rate),
            };
        }
        last
    }

    pub fn save(&self, dir: &std::path::Path) -> Result<(), String> {
        match self {
            Policy::Cma(p) => p.save(dir),
            Policy::Ppo(p) => p.save(dir),
        }
    }

    pub fn load(self, dir: &std::path::Path) -> Result<Self, String> {
        Ok(match self {
            Policy::Cma(p) => Policy::Cma(Box::new(p.load(dir)?)),
            Policy::Ppo(p) => Policy::Ppo(Box::new(p.load(dir)?)),
        })
    }

    /// The weight files acting needs (what `agvuav export` keeps), by name in the folder.
    pub fn weight_files(&self) -> &'static [&'static str] {
        match self {
            Policy::Cma(_) => &["policy_mean.bpk", "policy_log_var.bpk"],
            Policy::Ppo(_) => &["policy.bpk"],
        }
    }

    /// Loads only the networks acting needs (no optimizer state, no PPO-CMA history):
    /// a full checkpoint or an exported policy.
    pub fn load_weights(self, dir: &std::path::Path) -> Result<Self, String> {
        use super::weights::load_weights;
        Ok(match self {
            Policy::Cma(mut p) => {
                p.mean = load_weights(p.mean, dir, "policy_mean", "mean network")?;
                p.log_var = load_weights(p.log_var, dir, "policy_log_var", "variance network")?;
                Policy::Cma(p)
            }
            Policy::Ppo(mut p) => {
                p.policy = load_weights(p.policy, dir, "policy", "policy")?;
                Policy::Ppo(p)
            }
        })
    }
}
