//! Record mode: every step the pilot drives goes to a demo file as it happens, with
//! progress `recorded / target` in the HUD. `Delete` throws the current episode away;
//! unplugging a gamepad pauses the recording (nothing recorded is lost); the app exits
//! when the target is reached.

use super::input::PilotInput;
use super::session::Session;
use crate::demo::{DemoStep, DemoWriter};
use crate::sim::episode::{EpisodeState, StepInfo};
use bevy::prelude::*;

/// Adds the discard key; the driver does the recording.
pub fn plugin(app: &mut App) {
    app.add_systems(Update, discard_key.run_if(resource_exists::<Recorder>));
    app.add_systems(
        Last,
        publish_summary
            .run_if(resource_exists::<Recorder>.and_then(resource_exists::<RecordSummary>)),
    );
}

/// Steps recorded and the write error, if any, readable after the app has exited (Bevy
/// empties the `App` when it stops running).
#[derive(Resource, Clone, Default)]
pub struct RecordSummary(pub std::sync::Arc<std::sync::Mutex<(u64, Option<String>)>>);

fn publish_summary(recorder: Res<Recorder>, summary: Res<RecordSummary>) {
    if let Ok(mut s) = summary.0.lock() {
        *s = (recorder.recorded(), recorder.error.clone());
    }
}

/// The open demo file and the recording's progress. The demo is written under its
/// partial name and renamed into place when the recorder is dropped as the app ends
/// (not in a panic: a crash leaves the partial file, every flushed step in it).
#[derive(Resource)]
pub struct Recorder {
    writer: DemoWriter,
    pub target_steps: u64,
    episode: u64,
    unplugs_seen: u64,
    /// The last write error, if any (recording stops then).
    pub error: Option<String>,
    /// Where the error of the final rename goes (read after the app has exited).
    summary: RecordSummary,
}

impl Recorder {
    pub fn new(writer: DemoWriter, target_steps: u64) -> Self {
        Recorder {
            writer,
            target_steps,
            episode: 0,
            unplugs_seen: 0,
            error: None,
            summary: RecordSummary::default(),
        }
    }

    /// Reports the final rename's error to `summary` too.
    pub fn reporting_to(mut self, summary: RecordSummary) -> Self {
        self.summary = summary;
        self
    }

    pub fn recorded(&self) -> u64 {
        self.writer.kept_steps()
    }

    pub fn path(&self) -> &std::path::Path {
        self.writer.path()
    }

    pub fn finished(&self) -> bool {
        self.recorded() >= self.target_steps || self.error.is_some()
    }

    pub(super) fn begin_episode(&mut self, index: u64, seed: u64) {
        self.episode = index;
        let result = self.writer.begin_episode(index, seed);
        self.keep(result);
    }

    pub(super) fn record(
        &mut self,
        obs: Vec<f32>,
        step: u32,
        action: crate::sim::Action,
        info: StepInfo,
        episode: EpisodeState,
    ) {
        if self.finished() {
            return;
        }
        let line = DemoStep {
            episode: self.episode,
            step,
            obs,
            action,
            reward: info.reward,
            terms: info,
            terminated: episode.terminated,
            truncated: episode.truncated,
            label: None,
        };
        let result = self.writer.step(&line);
        self.keep(result);
        if self.finished() {
            let result = self.writer.flush();
            self.keep(result);
        }
    }

    /// A pad unplugged since the last check pauses the recording: returns why.
    pub(super) fn check_pads(&mut self, pilot: &PilotInput) -> Option<String> {
        if pilot.unplugs == self.unplugs_seen {
            return None;
        }
        self.unplugs_seen = pilot.unplugs;
        let result = self.writer.flush();
        self.keep(result);
        Some(format!(
            "gamepad unplugged: recording paused with {} steps safe in {}; plug it back (or use the keyboard) and press P",
            self.recorded(),
            self.writer.partial_path().display()
        ))
    }

    fn keep(&mut self, result: std::io::Result<()>) {
        if let Err(e) = result {
            error!("cannot write {}: {e}", self.path().display());
            self.error = Some(e.to_string());
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        if let Err(e) = self.writer.finish() {
            let message = format!(
                "cannot finish {}: {e}; the recording is kept in {}",
                self.path().display(),
                self.writer.partial_path().display()
            );
            error!("{message}");
            if let Ok(mut s) = self.summary.0.lock() {
                s.1 = Some(message);
            }
        }
    }
}

fn discard_key(
    keys: Res<ButtonInput<KeyCode>>,
    mut recorder: ResMut<Recorder>,
    mut session: ResMut<Session>,
) {
    if keys.just_pressed(KeyCode::Delete) {
        let result = recorder.writer.discard_episode();
        recorder.keep(result);
        session.reset_requested = true;
        session.notice = Some("episode discarded".into());
    }
}
