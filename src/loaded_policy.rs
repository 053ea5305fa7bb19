//! A trained policy as `eval`, `watch` and DAgger use it: loaded from a checkpoint or an
//! exported folder, acting on one observation.

use crate::learn::checkpoint::CheckpointMeta;
use crate::learn::config::TrainConfig;
use crate::learn::trainer::Trainer;
use crate::rng::Rng;
use crate::sim::obs::ObsLayout;
use crate::sim::{Action, action_from};
use std::path::{Path, PathBuf};

/// `dir` itself when it is a checkpoint folder (holds `meta.ron`), else `dir/checkpoint`
/// (a run folder), or `dir/checkpoint.prev` in the moment a training run swaps them.
pub fn checkpoint_folder(dir: &Path) -> PathBuf {
    let newest = dir.join("checkpoint");
    let prev = dir.join("checkpoint.prev");
    if is_checkpoint(dir) {
        dir.to_path_buf()
    } else if !newest.join("meta.ron").exists() && prev.join("meta.ron").exists() {
        // A run being trained swaps checkpoint/ for a new one every few iterations.
        prev
    } else {
        newest
    }
}

/// Whether `dir` is a checkpoint folder itself (holds `meta.ron`), not a run folder.
fn is_checkpoint(dir: &Path) -> bool {
    dir.join("meta.ron").exists()
}

/// A note when a training process writes the run that `dir` (a run or checkpoint
/// folder) belongs to: reading it works, and the caller says it is in progress.
pub fn run_in_progress(dir: &Path) -> Option<String> {
    let run = if is_checkpoint(dir) {
        dir.parent()?
    } else {
        dir
    };
    crate::guard::writer_of(run).map(|holder| {
        format!(
            "note: {} is in progress ({holder} is training it); this reads its newest checkpoint",
            run.display()
        )
    })
}

/// A trained policy loaded for evaluation or watching.
pub struct LoadedPolicy {
    pub meta: CheckpointMeta,
    pub trainer: Trainer,
}

impl std::fmt::Debug for LoadedPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedPolicy")
            .field("model", &self.meta.algo)
            .field("iteration", &self.trainer.state.iteration)
            .finish()
    }
}

impl LoadedPolicy {
    /// Loads `<dir>` (a checkpoint folder, or a run folder holding `checkpoint/`) and checks
    /// it fits `layout`.
    pub fn load(dir: &Path, layout: &ObsLayout) -> Result<LoadedPolicy, String> {
        let dir = checkpoint_folder(dir);
        let meta = CheckpointMeta::load(&dir)?;
        let config: TrainConfig = ron::from_str(&meta.config)
            .map_err(|e| format!("{}/meta.ron: its config does not parse: {e}", dir.display()))?;
        meta.check_fits(layout, &config.policy_hidden)
            .map_err(|e| format!("{}: {e}", dir.join("meta.ron").display()))?;
        let names = layout.names();
        let trainer = Trainer::for_inference(config, &names, meta.act_dim)?
            .load_for_acting(&dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        Ok(LoadedPolicy { meta, trainer })
    }

    /// Writes what acting needs (meta, normalisation, the policy's weights; no
    /// optimizer state, value network, discriminator or PPO-CMA history) to `out`, by
    /// way of a partial folder, and checks the result loads; an existing `out` is moved
    /// aside ([`crate::guard::move_aside`]). Returns the bytes written.
    pub fn export(&self, from: &Path, out: &Path) -> Result<u64, String> {
        let from = checkpoint_folder(from);
        let partial = out.with_extension("partial");
        if partial.exists() {
            std::fs::remove_dir_all(&partial)
                .map_err(|e| format!("cannot clear {}: {e}", partial.display()))?;
        }
        std::fs::create_dir_all(&partial)
            .map_err(|e| format!("cannot create {}: {e}", partial.display()))?;
        let mut bytes = 0;
        for name in self.trainer.acting_files() {
            bytes += std::fs::copy(from.join(name), partial.join(name))
                .map_err(|e| format!("cannot copy {}: {e}", from.join(name).display()))?;
        }
        let mut meta = self.meta.clone();
        meta.record_files(&partial)?;
        meta.save(&partial)?;
        bytes += std::fs::metadata(partial.join("meta.ron")).map_or(0, |m| m.len());
        LoadedPolicy::load(&partial, &self.meta.layout)
            .map_err(|e| format!("the exported policy does not load: {e}"))?;
        if out.exists() {
            let aside = crate::guard::move_aside(out)?;
            eprintln!("moved the old {} to {}", out.display(), aside.display());
        }
        std::fs::rename(&partial, out)
            .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
        Ok(bytes)
    }

    /// The deterministic action (the policy's mean, clipped) for one raw observation.
    pub fn action(&self, obs: &[f32]) -> Action {
        let (mean, _) = self.trainer.act(obs);
        let clipped: Vec<f32> = mean.iter().map(|m| m.clamp(-1.0, 1.0)).collect();
        action_from(&self.trainer.env_actions(obs, &clipped))
    }

    /// An action drawn from the policy's Gaussian, clipped, as in training (and as
    /// ML-Agents runs a policy unless told to be deterministic).
    pub fn sampled_action(&self, obs: &[f32], rng: &mut Rng) -> Action {
        let (mean, var) = self.trainer.act(obs);
        let drawn: Vec<f32> = mean
            .iter()
            .zip(&var)
            .map(|(m, v)| (m + v.sqrt() * crate::learn::batch::normal(rng)).clamp(-1.0, 1.0))
            .collect();
        action_from(&self.trainer.env_actions(obs, &drawn))
    }
}
