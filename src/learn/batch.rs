//! One iteration's samples as the policy updates read them ([`Batch`]), and the Gaussian
//! helpers PPO, PPO-CMA and the rollouts share.

use crate::rng::Rng;

/// One iteration's samples, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Raw observations (the updates normalise them with the normaliser of the moment).
    pub obs: Vec<f32>,
    /// The sampled (unclipped) actions: PPO's likelihood ratio.
    pub actions: Vec<f32>,
    /// The actions the env executed (clipped to the bounds): PPO-CMA learns from these,
    /// as ppocma memorises the clipped action.
    pub executed: Vec<f32>,
    /// One per sample, already scaled (PPO-CMA: divided by their std, not centred).
    pub advantages: Vec<f32>,
    /// The behaviour policy's mean and variance when the actions were sampled (PPO's
    /// likelihood ratio; PPO-CMA recomputes its μ_old at update time, as ppocma does).
    pub old_mean: Vec<f32>,
    pub old_var: Vec<f32>,
}

impl Batch {
    pub fn len(&self) -> usize {
        self.advantages.len()
    }

    pub fn is_empty(&self) -> bool {
        self.advantages.is_empty()
    }
}

/// Standard normal draws (Box–Muller).
pub fn normal(rng: &mut Rng) -> f32 {
    let u1 = rng.unit_f32().max(f32::MIN_POSITIVE);
    let u2 = rng.unit_f32();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// log N(a; μ, diag c).
pub fn gaussian_log_prob(a: &[f32], mean: &[f32], var: &[f32]) -> f32 {
    a.iter()
        .zip(mean)
        .zip(var)
        .map(|((a, m), c)| -0.5 * ((a - m).powi(2) / c + c.ln() + std::f32::consts::TAU.ln()))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_log_prob_of_the_mean_is_the_normaliser() {
        let lp = gaussian_log_prob(&[0.0], &[0.0], &[1.0]);
        assert!((lp - -0.918_938_5).abs() < 1e-6);
    }
}
