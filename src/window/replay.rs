//! Replay mode: a demo file's actions drive the coalition again, from each episode's
//! recorded seed, so the run repeats exactly. `+`/`-` change the speed (steps per tick),
//! `P` pauses and `N` steps once; `--from-step N` runs the first N steps at once.

use crate::demo::Demo;
use bevy::prelude::*;

pub fn plugin(app: &mut App) {
    app.add_systems(Update, speed_keys.run_if(resource_exists::<Replayer>));
}

/// The demo being replayed and where in it we are.
#[derive(Resource)]
pub struct Replayer {
    pub demo: Demo,
    /// Index of the next step to replay.
    pub cursor: usize,
    /// Steps per fixed tick: 1 is real time.
    pub speed: usize,
    /// The demo episode being replayed.
    pub current: Option<u64>,
    /// Largest difference between a replayed observation and the recorded one (the
    /// demo's 4-decimal rounding gives up to 5e-5; more means the run diverged).
    pub max_divergence: f32,
    /// Steps still to run at once, paused or not, before the replay shows
    /// (`replay --from-step`).
    pub skip: usize,
}

impl Replayer {
    pub fn new(demo: Demo, speed: usize) -> Self {
        Replayer {
            demo,
            cursor: 0,
            speed: speed.max(1),
            current: None,
            max_divergence: 0.0,
            skip: 0,
        }
    }

    /// Whether the replay is running through its first steps at once (`--from-step`).
    pub(super) fn skipping(&self) -> bool {
        self.skip > 0 && self.current.is_some()
    }

    fn next_episode(&self) -> Option<u64> {
        self.demo.steps.get(self.cursor).map(|s| s.episode)
    }

    /// The next step belongs to another episode than the one on screen.
    pub(super) fn starts_new_episode(&self) -> bool {
        self.next_episode().is_some_and(|e| Some(e) != self.current)
    }

    /// Enters the episode of the next step (or, on `restart`, rewinds to the start of the
    /// current one) and returns its recorded seed.
    pub(super) fn enter_episode(&mut self, restart: bool) -> Option<u64> {
        if restart && let Some(current) = self.current {
            self.cursor = self
                .demo
                .steps
                .iter()
                .position(|s| s.episode == current)
                .unwrap_or(self.cursor);
        }
        self.current = self.next_episode();
        self.episode_seed()
    }

    pub(super) fn steps_per_tick(&self) -> usize {
        if self.skipping() {
            self.skip
        } else {
            self.speed
        }
    }

    /// The seed of the episode the next step belongs to.
    fn episode_seed(&self) -> Option<u64> {
        let episode = self.demo.steps.get(self.cursor)?.episode;
        self.demo
            .episodes
            .iter()
            .find(|e| e.0 == episode)
            .map(|e| e.1)
    }

    /// The next recorded action, `None` at the end of the demo; `obs` is what the
    /// replayed run sees now, compared with what was recorded.
    pub(super) fn next_action(&mut self, obs: &[f32]) -> Option<crate::sim::Action> {
        let step = self.demo.steps.get(self.cursor)?;
        let divergence = step
            .obs
            .iter()
            .zip(obs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        self.max_divergence = self.max_divergence.max(divergence);
        self.cursor += 1;
        Some(step.action)
    }
}

fn speed_keys(keys: Res<ButtonInput<KeyCode>>, mut replay: ResMut<Replayer>) {
    if keys.just_pressed(KeyCode::Equal) || keys.just_pressed(KeyCode::NumpadAdd) {
        replay.speed = (replay.speed * 2).min(64);
    }
    if keys.just_pressed(KeyCode::Minus) || keys.just_pressed(KeyCode::NumpadSubtract) {
        replay.speed = (replay.speed / 2).max(1);
    }
}
