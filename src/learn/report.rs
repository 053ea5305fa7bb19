//! What one training iteration reports ([`IterationReport`]): losses, rewards, episodes and
//! the diagnostics of a learner that does not learn (share of positive advantages, clipped
//! actions, the critic's explained variance, the discriminator's accuracy).

use super::envs::EpisodeEnd;
use super::gail::DiscriminatorStats;
use serde::Serialize;

/// One iteration's outcome.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IterationReport {
    pub iteration: usize,
    pub env_steps: u64,
    /// Samples (decisions) this iteration took.
    pub samples: usize,
    pub episodes_total: u64,
    /// Episodes that ended in this iteration.
    pub episodes: Vec<EpisodeEnd>,
    /// Mean env return of those episodes (NaN if none).
    pub mean_episode_return: f32,
    /// The policy's exploration std per action entry (mean over the iteration's states).
    pub policy_std: Vec<f32>,
    /// Each network's last minibatch loss: `value`, `policy`/`policy_mean`/
    /// `policy_variance`, `discriminator`, `bc`.
    pub losses: Vec<(String, f32)>,
    pub discriminator: Option<DiscriminatorStats>,
    /// Mean imitation reward `−log(1 − D)` on the policy's and on the expert's pairs.
    pub imitation_reward: Option<(f32, f32)>,
    /// What makes a failing run visible: advantages, clipping, the critic.
    pub diagnostics: Diagnostics,
    /// Wall seconds of the rollout and of the updates.
    pub rollout_seconds: f64,
    pub update_seconds: f64,
}

/// An iteration's health figures (`progress.jsonl`, Rerun `diagnostics/*`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Diagnostics {
    /// Share of samples with a positive advantage (PPO-CMA learns its mean from these).
    pub positive_advantages: Option<f32>,
    /// Share of sampled action entries outside [−1, 1] (executed clipped).
    pub clipped_actions: f32,
    /// Share of the policy's mean entries with |μ| ≥ 0.99 (at the bound).
    pub saturated_means: f32,
    /// The critic's explained variance of the λ-returns after its fit,
    /// `1 − Var(R − V) / Var(R)` (1 is perfect, ≤ 0 no better than a constant).
    pub explained_variance: Option<f32>,
}

/// The rollout's share of clipped actions and saturated means.
pub(super) struct RolloutDiagnostics {
    pub clipped_actions: f32,
    pub saturated_means: f32,
}

impl RolloutDiagnostics {
    pub(super) fn of(sampled: &[f32], means: &[f32]) -> Self {
        let share = |v: &[f32], f: &dyn Fn(f32) -> bool| {
            v.iter().filter(|x| f(**x)).count() as f32 / v.len().max(1) as f32
        };
        RolloutDiagnostics {
            clipped_actions: share(sampled, &|a| a.abs() > 1.0),
            saturated_means: share(means, &|m| m.abs() >= 0.99),
        }
    }
}

/// `1 − Var(A) / Var(R)` with `A = R − V` the advantages and `R` the λ-returns.
pub fn explained_variance_of(advantages: &[f32], returns: &[f32]) -> f32 {
    let var = |v: &[f32]| {
        let n = v.len().max(1) as f64;
        let mean = v.iter().map(|x| f64::from(*x)).sum::<f64>() / n;
        v.iter()
            .map(|x| (f64::from(*x) - mean).powi(2))
            .sum::<f64>()
            / n
    };
    let total = var(returns);
    if total <= 0.0 {
        return 0.0;
    }
    (1.0 - var(advantages) / total) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explained_variance_is_one_for_a_perfect_critic_and_zero_for_a_constant() {
        let returns = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(explained_variance_of(&[0.0; 4], &returns), 1.0);
        // V = mean(R): the advantages are R − 2.5, as spread as R.
        let adv: Vec<f32> = returns.iter().map(|r| r - 2.5).collect();
        assert!(explained_variance_of(&adv, &returns).abs() < 1e-9);
    }
}
