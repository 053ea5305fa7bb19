//! Episodes that start from demonstrated states: a share of a [`super::vec_env::VecEnv`]'s
//! episodes begins at a state of a demo, reached exactly by resetting with the demo
//! episode's seed and replaying its recorded actions (the simulation is deterministic),
//! after Salimans & Chen 2018 (arXiv 1812.03381) and the resets to demo states of Nair et
//! al. 2018. A learner then meets the states near each pick-up from the first iteration,
//! not only once its own exploration gets there. Which episodes start where is a function
//! of the episode's own seed, so a run is as reproducible as without.
//!
//! Optionally backwards from the pick-ups, as Salimans & Chen move the start back from the
//! demo's end: at first only the states at most `before_pickup` env steps before one of
//! the demo's pick-ups, the window widening to every state over `widen_steps` of
//! training. Anchored on every pick-up rather than the demo's end (three short stretches
//! per demo episode instead of one), and widened on a clock of env steps rather than on
//! the success rate, so the schedule, like the share's fade, is a function of the step
//! count alone and a resumed run draws the same starts. On a Free scene the dockings of the
//! demo's UAV may anchor the window too (`anchor_dockings`), so the flight back and the
//! landing after a pick-up are learnt from their end as the pick-ups are.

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
    /// When above 0, a demo start is first drawn only among the states at most this many
    /// env steps before the demo's next pick-up; 0: among every state from the start.
    #[serde(default, skip_serializing_if = "is_zero_u32")]
    pub before_pickup: u32,
    /// Over this many env steps the window of `before_pickup` widens linearly to the
    /// demos' longest stretch between pick-ups, then to every state; 0: it stays.
    #[serde(default, skip_serializing_if = "is_zero_u64")]
    pub widen_steps: u64,
    /// On a Free scene, the window of `before_pickup` also ends at each docking of the
    /// demo's UAV back on its AGV, not only at its pick-ups: the flight back and the landing
    /// come after a pick-up, where a window before the pick-ups never starts an episode.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub anchor_dockings: bool,
    /// When above 0, an episode that starts from a demo state is cut (truncated: the value
    /// bootstrapped) this many env steps after its start, so that the states near the
    /// demo's events start episodes many times over instead of once per full episode;
    /// 0: it runs to the scene's step limit.
    #[serde(default, skip_serializing_if = "is_zero_u32")]
    pub episode_steps: u32,
    /// When above 0, an episode from a fresh layout is cut (truncated) this many env steps
    /// after its start, so that fresh layouts start episodes as often as the demo's states
    /// do instead of one per full failed episode; 0: it runs to the scene's step limit.
    /// Evaluation always runs to the limit.
    #[serde(default, skip_serializing_if = "is_zero_u32")]
    pub fresh_episode_steps: u32,
}

fn is_zero_u32(v: &u32) -> bool {
    *v == 0
}

fn is_zero_u64(v: &u64) -> bool {
    *v == 0
}

/// How a new episode's start is drawn at one moment of training: the share of episodes
/// from the demo, and the window before a pick-up (see [`DemoStartsConfig`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartDraw {
    pub share: f32,
    /// `None`: any demo state. `Some((steps, widened))`: states at most `steps` env steps
    /// before a pick-up, the window grown by the fraction `widened` of the way from there to
    /// the demos' longest stretch between pick-ups.
    pub window: Option<(u32, f32)>,
}

impl StartDraw {
    /// A share of episodes from any demo state.
    pub fn anywhere(share: f32) -> StartDraw {
        StartDraw {
            share,
            window: None,
        }
    }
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

    /// The draw after `env_steps` env steps of training.
    pub fn draw_at(&self, env_steps: u64) -> StartDraw {
        let window = (self.before_pickup > 0)
            .then(|| {
                let widened = if self.widen_steps == 0 {
                    0.0
                } else {
                    env_steps as f64 / self.widen_steps as f64
                };
                (widened < 1.0).then_some((self.before_pickup, widened as f32))
            })
            .flatten();
        StartDraw {
            share: self.share_at(env_steps),
            window,
        }
    }
}

/// Stream id of the draw that decides an episode's start.
const START_STREAM: u64 = 0x57a7;

/// The demo episodes episodes may start in, and the share that does.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoStarts {
    /// Per demo episode: its seed and its actions, one per env step.
    episodes: Vec<(u64, Vec<Action>)>,
    /// Per demo episode and start point (the state after that many of its actions): the env
    /// steps to its next pick-up, `u32::MAX` after the last one.
    to_pickup: Vec<Vec<u32>>,
    /// The longest of those stretches that ends in a pick-up (0 without pick-ups).
    longest_stretch: u32,
    /// Total of the start points over the episodes (each episode's steps but its last).
    points: usize,
}

/// Where one episode starts: reset with `seed`, then replay `prefix`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemoStart<'a> {
    pub seed: u64,
    pub prefix: &'a [Action],
}

impl DemoStart<'_> {
    /// Puts `env` in this state: a reset with the demo episode's seed, then its prefix of
    /// recorded actions replayed.
    pub fn replay(&self, env: &mut super::env::Env) {
        env.reset_in_place(self.seed);
        for action in self.prefix {
            env.step_all_in_place(std::slice::from_ref(action));
        }
    }
}

impl DemoStarts {
    /// Start points over `episodes` (seed, actions per env step): every step of an episode
    /// but its last (whose replay would end the episode). Episodes of fewer than two
    /// steps offer none; `None` when no episode offers one.
    pub fn new(episodes: Vec<(u64, Vec<Action>)>) -> Option<DemoStarts> {
        Self::with_pickups(
            episodes
                .into_iter()
                .map(|(s, a)| (s, a, Vec::new()))
                .collect(),
        )
    }

    /// [`DemoStarts::new`] with, per episode, the steps whose action collected a target
    /// (from 0), which a window before the pick-ups draws from.
    pub fn with_pickups(episodes: Vec<(u64, Vec<Action>, Vec<u32>)>) -> Option<DemoStarts> {
        let episodes: Vec<_> = episodes.into_iter().filter(|e| e.1.len() >= 2).collect();
        let to_pickup: Vec<Vec<u32>> = episodes
            .iter()
            .map(|(_, actions, pickups)| steps_to_pickup(actions.len() - 1, pickups))
            .collect();
        let longest_stretch = to_pickup
            .iter()
            .flatten()
            .copied()
            .filter(|&g| g != u32::MAX)
            .max()
            .unwrap_or(0);
        let episodes: Vec<(u64, Vec<Action>)> =
            episodes.into_iter().map(|(s, a, _)| (s, a)).collect();
        let points = episodes.iter().map(|(_, a)| a.len() - 1).sum();
        (points > 0).then_some(DemoStarts {
            episodes,
            to_pickup,
            longest_stretch,
            points,
        })
    }

    /// Start points in all.
    pub fn points(&self) -> usize {
        self.points
    }

    /// The events the window before a pick-up ends at, over the episodes: the pick-ups (and
    /// the dockings, where they anchor it too) but those of an episode's last step.
    pub fn anchors(&self) -> usize {
        self.to_pickup.iter().flatten().filter(|&&g| g == 1).count()
    }

    /// The steps before a pick-up that `window` admits (see [`StartDraw::window`]).
    fn window_steps(&self, (steps, widened): (u32, f32)) -> u32 {
        let longest = self.longest_stretch.max(steps);
        steps + ((longest - steps) as f32 * widened.clamp(0.0, 1.0)) as u32
    }

    /// The start of the episode seeded `episode_seed` under `draw`: `None` for a fresh
    /// layout of its own (for the share of episodes that does not start from the demo);
    /// else a demo state drawn uniformly over the start points the window admits (with no
    /// window, every start point, so the demo's first state too, a full episode; a window
    /// that admits none, as for demos without pick-ups, admits every one).
    pub fn pick(&self, episode_seed: u64, draw: StartDraw) -> Option<DemoStart<'_>> {
        let mut rng = Rng::new(derive_seed(episode_seed, START_STREAM));
        if rng.unit_f32() >= draw.share {
            return None;
        }
        let u = rng.unit_f32();
        let within = draw.window.map(|w| self.window_steps(w));
        let admitted = |gap: u32| within.is_none_or(|w| gap <= w);
        let eligible = match within {
            None => self.points,
            Some(_) => self
                .to_pickup
                .iter()
                .flatten()
                .filter(|&&g| admitted(g))
                .count(),
        };
        if eligible == 0 {
            return self.pick(episode_seed, StartDraw::anywhere(draw.share));
        }
        let mut k = (u * eligible as f32) as usize % eligible;
        for ((seed, actions), gaps) in self.episodes.iter().zip(&self.to_pickup) {
            let here = match within {
                None => gaps.len(),
                Some(_) => gaps.iter().filter(|&&g| admitted(g)).count(),
            };
            if k < here {
                let point = match within {
                    None => k,
                    Some(_) => (0..gaps.len())
                        .filter(|&i| admitted(gaps[i]))
                        .nth(k)
                        .expect("k < admitted points"),
                };
                return Some(DemoStart {
                    seed: *seed,
                    prefix: &actions[..point],
                });
            }
            k -= here;
        }
        unreachable!("k < eligible points")
    }
}

/// For each of an episode's `points` start points (the state after that many actions), the
/// env steps until the next of `pickups` (steps whose action collected a target) has
/// collected: `p + 1 − k` for the first pick-up step `p ≥ k`; `u32::MAX` after the last.
fn steps_to_pickup(points: usize, pickups: &[u32]) -> Vec<u32> {
    let mut sorted = pickups.to_vec();
    sorted.sort_unstable();
    (0..points as u32)
        .map(|k| {
            sorted
                .iter()
                .find(|&&p| p >= k)
                .map_or(u32::MAX, |&p| p + 1 - k)
        })
        .collect()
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
            ..DemoStartsConfig::default()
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
            assert_eq!(starts.pick(s, StartDraw::anywhere(0.0)), None);
            if let Some(start) = starts.pick(s, StartDraw::anywhere(0.3)) {
                from_demo += 1;
                let len = if start.seed == 7 { 5 } else { 3 };
                assert!(start.seed != 8 && start.prefix.len() < len - 1 + 1);
                assert!(start.prefix.len() <= len - 2);
            }
            // The same seed, the same start.
            assert_eq!(
                starts.pick(s, StartDraw::anywhere(0.3)),
                starts.pick(s, StartDraw::anywhere(0.3))
            );
        }
        assert!((500..700).contains(&from_demo), "{from_demo}");
        assert!(DemoStarts::new(vec![(1, vec![NO_ACTION])]).is_none());
    }
    #[test]
    fn steps_to_the_next_pickup_count_the_collecting_step() {
        // Pick-ups by the actions at steps 2 and 5 of an episode with 8 start points.
        assert_eq!(
            steps_to_pickup(8, &[5, 2]),
            vec![3, 2, 1, 3, 2, 1, u32::MAX, u32::MAX]
        );
        assert_eq!(steps_to_pickup(2, &[]), vec![u32::MAX; 2]);
    }

    #[test]
    fn the_window_before_a_pickup_widens_on_its_clock_then_opens() {
        let c = DemoStartsConfig {
            share: 0.5,
            fade_steps: 0,
            before_pickup: 10,
            widen_steps: 1000,
            ..DemoStartsConfig::default()
        };
        assert_eq!(c.draw_at(0).window, Some((10, 0.0)));
        assert_eq!(c.draw_at(500).window, Some((10, 0.5)));
        assert_eq!(c.draw_at(1000).window, None);
        assert_eq!(c.draw_at(1000).share, 0.5);
        let fixed = DemoStartsConfig {
            widen_steps: 0,
            ..c
        };
        assert_eq!(fixed.draw_at(1_000_000).window, Some((10, 0.0)));
        let off = DemoStartsConfig {
            before_pickup: 0,
            ..c
        };
        assert_eq!(off.draw_at(0).window, None);
    }

    #[test]
    fn starts_in_a_window_lie_that_close_before_a_pickup() {
        // Episode 7: 40 steps, pick-ups at steps 9 and 29; episode 8: 20 steps, none.
        let starts = DemoStarts::with_pickups(vec![
            (7, vec![NO_ACTION; 40], vec![9, 29]),
            (8, vec![NO_ACTION; 20], vec![]),
        ])
        .expect("start points");
        assert_eq!(starts.longest_stretch, 20);
        let mut seen = std::collections::BTreeSet::new();
        for s in 0..3000 {
            let draw = StartDraw {
                share: 1.0,
                window: Some((3, 0.0)),
            };
            let start = starts.pick(s, draw).expect("share 1");
            assert_eq!(start.seed, 7);
            let k = start.prefix.len() as u32;
            assert!((7..=9).contains(&k) || (27..=29).contains(&k), "{k}");
            seen.insert(k);
            // Widened halfway: 3 + (20 - 3) / 2 = 11 steps before a pick-up.
            let half = StartDraw {
                window: Some((3, 0.5)),
                ..draw
            };
            let k = starts.pick(s, half).unwrap().prefix.len() as u32;
            assert!(k <= 9 || (19..=29).contains(&k), "{k}");
        }
        assert_eq!(seen.len(), 6, "every admitted point is drawn: {seen:?}");
        // Without pick-ups a window admits nothing, so every state is drawn from.
        let none = DemoStarts::new(vec![(8, vec![NO_ACTION; 20])]).unwrap();
        let draw = StartDraw {
            share: 1.0,
            window: Some((3, 0.0)),
        };
        assert_eq!(none.pick(5, draw), none.pick(5, StartDraw::anywhere(1.0)));
    }
}
