//! One demo file from every coalition's steps (`agvuav expert` on a scene with several).

use crate::demo::{DemoStep, DemoWriter};

/// Writes the steps of every coalition into one demo: with one coalition each step as it
/// comes (a killed run keeps every step written); with several, each episode's steps
/// gathered per coalition and written at its end as episodes `e·N + c`, one after another.
pub(super) struct TeamWriter {
    writer: DemoWriter,
    coalitions: usize,
    /// The run's episode under way and its seed.
    episode: (u64, u64),
    /// Several coalitions: each one's steps of the episode under way.
    pending: Vec<Vec<DemoStep>>,
}

impl TeamWriter {
    pub(super) fn new(writer: DemoWriter, coalitions: usize) -> Self {
        TeamWriter {
            writer,
            coalitions,
            episode: (0, 0),
            pending: vec![Vec::new(); coalitions],
        }
    }

    pub(super) fn begin_episode(&mut self, index: u64, seed: u64) -> std::io::Result<()> {
        self.episode = (index, seed);
        if self.coalitions == 1 {
            self.writer.begin_episode(index, seed)?;
        }
        Ok(())
    }

    pub(super) fn step(&mut self, coalition: usize, mut step: DemoStep) -> std::io::Result<()> {
        let n = self.coalitions as u64;
        step.episode = self.episode.0 * n + coalition as u64;
        if self.coalitions == 1 {
            return self.writer.step(&step);
        }
        self.pending[coalition].push(step);
        Ok(())
    }

    /// Several coalitions: writes the episode's gathered steps.
    pub(super) fn end_episode(&mut self) -> std::io::Result<()> {
        if self.coalitions == 1 {
            return Ok(());
        }
        let n = self.coalitions as u64;
        let (index, seed) = self.episode;
        for (c, steps) in self.pending.iter_mut().enumerate() {
            if steps.is_empty() {
                continue;
            }
            self.writer.begin_episode(index * n + c as u64, seed)?;
            for step in steps.drain(..) {
                self.writer.step(&step)?;
            }
        }
        Ok(())
    }

    /// Writes what is pending (a run that stopped inside an episode) and flushes.
    pub(super) fn finish(mut self) -> std::io::Result<()> {
        self.end_episode()?;
        self.writer.finish()
    }
}
