//! Generalised advantage estimation (Schulman et al. 2016) over a rollout of one env, with
//! the two episode ends told apart: after a termination the next value is 0; after a
//! truncation it is the value of the final observation (bootstrapping), and in both cases
//! the advantage chain stops there.

/// One step of a rollout, as GAE needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaeStep {
    pub reward: f32,
    /// V(s_t).
    pub value: f32,
    /// V(s_{t+1}): the next state's value, or on truncation the final observation's.
    pub next_value: f32,
    pub terminated: bool,
    pub truncated: bool,
}

/// Advantages and value targets (`advantage + value`) for `steps`, in order.
pub fn gae(steps: &[GaeStep], gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    let mut advantages = vec![0.0; steps.len()];
    let mut next_advantage = 0.0;
    for (t, s) in steps.iter().enumerate().rev() {
        let next_value = if s.terminated { 0.0 } else { s.next_value };
        let delta = s.reward + gamma * next_value - s.value;
        let carry = if s.terminated || s.truncated {
            0.0
        } else {
            next_advantage
        };
        next_advantage = delta + gamma * lambda * carry;
        advantages[t] = next_advantage;
    }
    let returns = advantages
        .iter()
        .zip(steps)
        .map(|(a, s)| a + s.value)
        .collect();
    (advantages, returns)
}

/// Divides by the standard deviation without centring (PPO-CMA's advantage scaling,
/// ppocma Agent.py); `eps` guards a zero spread.
pub fn scale_by_std(advantages: &mut [f32], eps: f32) {
    let n = advantages.len().max(1) as f32;
    let mean = advantages.iter().sum::<f32>() / n;
    let var = advantages.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / n;
    let std = var.sqrt().max(eps);
    advantages.iter_mut().for_each(|a| *a /= std);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(end: (bool, bool)) -> Vec<GaeStep> {
        let s = |reward, value, next_value| GaeStep {
            reward,
            value,
            next_value,
            terminated: false,
            truncated: false,
        };
        let mut v = vec![s(1.0, 0.5, 1.0), s(2.0, 1.0, 1.5), s(3.0, 1.5, 2.0)];
        (v[2].terminated, v[2].truncated) = end;
        v
    }

    fn close(a: &[f32], b: &[f32]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
    }

    #[test]
    fn truncation_bootstraps_from_the_final_observation() {
        // δ2 = 3 + 0.9·2 − 1.5 = 3.3; δ1 = 2 + 0.9·1.5 − 1 = 2.35; δ0 = 1 + 0.9·1 − 0.5 = 1.4;
        // A2 = 3.3, A1 = 2.35 + 0.72·3.3 = 4.726, A0 = 1.4 + 0.72·4.726 = 4.80272.
        let (adv, ret) = gae(&steps((false, true)), 0.9, 0.8);
        assert!(close(&adv, &[4.80272, 4.726, 3.3]), "{adv:?}");
        assert!(close(&ret, &[5.30272, 5.726, 4.8]), "{ret:?}");
    }

    #[test]
    fn termination_has_no_next_value() {
        // δ2 = 3 − 1.5 = 1.5; A1 = 2.35 + 0.72·1.5 = 3.43; A0 = 1.4 + 0.72·3.43 = 3.8696.
        let (adv, _) = gae(&steps((true, false)), 0.9, 0.8);
        assert!(close(&adv, &[3.8696, 3.43, 1.5]), "{adv:?}");
    }

    #[test]
    fn the_advantage_chain_stops_at_an_episode_end() {
        let mut s = steps((false, false));
        s[0].terminated = true;
        let (adv, _) = gae(&s, 0.9, 0.8);
        // Step 0 ends its episode: A0 = δ0 = 1 − 0.5 (no next value, no carry).
        assert!((adv[0] - 0.5).abs() < 1e-6, "{adv:?}");
    }

    #[test]
    fn scaling_divides_by_the_std_without_centring() {
        let mut a = vec![1.0, 3.0];
        scale_by_std(&mut a, 1e-8);
        assert_eq!(a, vec![1.0, 3.0]);
        let mut b = vec![0.0, 4.0];
        scale_by_std(&mut b, 1e-8);
        assert_eq!(b, vec![0.0, 2.0]);
    }
}
