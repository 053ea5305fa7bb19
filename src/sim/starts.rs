//! Episodes that start from demonstrated states: a share of a [`super::vec_env::VecEnv`]'s
//! episodes begins at a state of a demo, reached exactly by resetting with the demo
//! episode's seed and replaying its recorded actions (the simulation is deterministic),
//! after Salimans & Chen 2018 (arXiv 1812.03381) and the resets to demo states of Nair et
//! al. 2018. A learner then meets the states near each pick-up from the first iteration,
//! not only once its own exploration gets there. Which episodes start where is a function
//! of the episode's own seed, so a run is as reproducible as without.

use super::Action;
use crate::rng::{Rng, derive_seed};
use serde::{Deserialize, Serialize};

/// How many episodes start from demo states, as a training config holds it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoStartsConfig {
    /// The share of new episodes that starts from a demo state at first; 0: off.
    #[serde(default)]
    pub share: f32,
    /// Over this many env steps the share fades linearly to 0, so training ends on whole
    /// episodes from fresh layouts, as evaluation runs them (JSRL's shrinking guide
    /// share); 0: the share stays.
    #[serde(default)]
    pub fade_steps: u64,
}

impl DemoStartsConfig {
    pub fn is_off(&self) -> bool {
        self.share == 0.0
    }

    /// The share after `env_steps` env steps of training.
    pub fn share_at(&self, env_steps: u64) -> f32 {
        if self.fade_steps == 0 {
            return self.share;
        }
        let left = 1.0 - env_steps as f64 / self.fade_steps as f64;
        (f64::from(self.share) * left.max(0.0)) as f32
    }
}

/// Stream id of the draw that decides an episode's start.
const START_STREAM: u64 = 0x57a7;

/// The demo episodes episodes may start in, and the share that does.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoStarts {
    /// Per demo episode: its seed and its actions, one per env step.
    episodes: Vec<(u64, Vec<Action>)>,
    /// Total of the start points over the episodes (each episode's steps but its last).
    points: usize,
}

/// Where one episode starts: reset with `seed`, then replay `prefix`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemoStart<'a> {
    pub seed: u64,
    pub prefix: &'a [Action],
}

impl DemoStarts {
    /// Start points over `episodes` (seed, actions per env step): every step of an episode
    /// but its last (whose replay would end the episode). Episodes of fewer than two
    /// steps offer none; `None` when no episode offers one.
    pub fn new(episodes: Vec<(u64, Vec<Action>)>) -> Option<DemoStarts> {
        let episodes: Vec<(u64, Vec<Action>)> =
            episodes.into_iter().filter(|(_, a)| a.len() >= 2).collect();
        let points = episodes.iter().map(|(_, a)| a.len() - 1).sum();
        (points > 0).then_some(DemoStarts { episodes, points })
    }

    /// Start points in all.
    pub fn points(&self) -> usize {
        self.points
    }

    /// The start of the episode seeded `episode_seed` when a `share` of episodes starts
    /// from the demo: `None` for a fresh layout of its own; else a demo state drawn
    /// uniformly over all start points (so the demo's first state too, a full episode).
    pub fn pick(&self, episode_seed: u64, share: f32) -> Option<DemoStart<'_>> {
        let mut rng = Rng::new(derive_seed(episode_seed, START_STREAM));
        if rng.unit_f32() >= share {
            return None;
        }
        let mut k = (rng.unit_f32() * self.points as f32) as usize % self.points;
        for (seed, actions) in &self.episodes {
            let here = actions.len() - 1;
            if k < here {
                return Some(DemoStart {
                    seed: *seed,
                    prefix: &actions[..k],
                });
            }
            k -= here;
        }
        unreachable!("k < points")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::NO_ACTION;

    #[test]
    fn the_share_fades_to_zero_over_its_steps() {
        let c = DemoStartsConfig {
            share: 0.6,
            fade_steps: 1000,
        };
        assert_eq!(c.share_at(0), 0.6);
        assert!((c.share_at(500) - 0.3).abs() < 1e-6);
        assert_eq!(c.share_at(1000), 0.0);
        assert_eq!(c.share_at(5000), 0.0);
        let kept = DemoStartsConfig { fade_steps: 0, ..c };
        assert_eq!(kept.share_at(5000), 0.6);
    }

    #[test]
    fn starts_follow_the_share_and_never_replay_an_episodes_last_step() {
        let starts = DemoStarts::new(vec![
            (7, vec![NO_ACTION; 5]),
            (8, vec![NO_ACTION; 1]),
            (9, vec![NO_ACTION; 3]),
        ])
        .expect("start points");
        assert_eq!(starts.points(), 4 + 2);
        let mut from_demo = 0;
        for s in 0..2000 {
            assert_eq!(starts.pick(s, 0.0), None);
            if let Some(start) = starts.pick(s, 0.3) {
                from_demo += 1;
                let len = if start.seed == 7 { 5 } else { 3 };
                assert!(start.seed != 8 && start.prefix.len() < len - 1 + 1);
                assert!(start.prefix.len() <= len - 2);
            }
            // The same seed, the same start.
            assert_eq!(starts.pick(s, 0.3), starts.pick(s, 0.3));
        }
        assert!((500..700).contains(&from_demo), "{from_demo}");
        assert!(DemoStarts::new(vec![(1, vec![NO_ACTION])]).is_none());
    }
}
