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
    /// Whether switches were set after loading ([`LoadedPolicy::set_final_flight_release`],
    /// [`LoadedPolicy::set_path_guide_in_sight`]): an export then writes the policy's own
    /// config and state instead of copying the checkpoint's.
    switched: bool,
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
        Ok(LoadedPolicy {
            meta,
            trainer,
            switched: false,
        })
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
        let mut meta = self.meta.clone();
        // A policy whose switches were set after loading (`export --final-flight-release`
        // and the like) writes its own config and state; else the files are copied.
        let switched = self.switched;
        for name in self.trainer.acting_files() {
            if switched && name == "trainer.ron" {
                let text = self.trainer.state_ron()?;
                bytes += text.len() as u64;
                std::fs::write(partial.join(name), text)
                    .map_err(|e| format!("cannot write {}: {e}", partial.join(name).display()))?;
                continue;
            }
            bytes += std::fs::copy(from.join(name), partial.join(name))
                .map_err(|e| format!("cannot copy {}: {e}", from.join(name).display()))?;
        }
        if switched {
            meta.config = self.trainer.config.to_ron();
        }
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

    /// The release mask on or off (`eval`/`export --final-flight-release`).
    pub fn set_final_flight_release(&mut self, on: bool) -> Result<(), String> {
        self.trainer.set_final_flight_release(on)?;
        self.switched = true;
        Ok(())
    }

    /// The lift mask on or off (`eval`/`export --final-flight-lift`).
    pub fn set_final_flight_lift(&mut self, on: bool) -> Result<(), String> {
        self.trainer.set_final_flight_lift(on)?;
        self.switched = true;
        Ok(())
    }

    /// The path guide's line of sight on or off (`eval`/`export --path-guide-in-sight`).
    pub fn set_path_guide_in_sight(&mut self, on: bool) -> Result<(), String> {
        self.trainer.set_path_guide_in_sight(on)?;
        self.switched = true;
        Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::floor_grid::FloorPlan;
    use crate::learn::config::Model;
    use crate::learn::envs::ExpertData;

    /// A small untrained shelves policy with the release choice and the path guide,
    /// saved as a checkpoint into `dir`.
    fn shelves_checkpoint(dir: &Path) -> ObsLayout {
        let scene = crate::scene::Scene::load(Path::new("scenes/warehouse-shelves.ron")).unwrap();
        let layout = ObsLayout::for_scene(&scene);
        let names = layout.names();
        let config = TrainConfig {
            policy_hidden: vec![8],
            value_hidden: vec![8],
            target_directions: true,
            next_target: true,
            path_guide: true,
            release_choice: true,
            ..TrainConfig::for_model(Model::PpoCmaGail)
        };
        let obs = vec![0.0; names.len()];
        let expert = ExpertData::demonstrated(obs, vec![0.0; 5], 5);
        let plan = Some(FloorPlan::of_scene(&scene));
        let trainer = Trainer::for_layout(config, &names, 5, expert, 1, false, plan).unwrap();
        trainer.save(dir).unwrap();
        let mut meta = crate::train::checkpoint_meta(&trainer, &layout);
        meta.record_files(dir).unwrap();
        meta.save(dir).unwrap();
        layout
    }

    #[test]
    fn an_export_with_a_switch_set_ships_it_and_one_without_copies_the_checkpoint() {
        let root = std::env::temp_dir().join(format!("agvuav-export-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (ckpt, plain, switched) = (root.join("ckpt"), root.join("plain"), root.join("on"));
        let layout = shelves_checkpoint(&ckpt);
        let policy = LoadedPolicy::load(&ckpt, &layout).unwrap();
        policy.export(&ckpt, &plain).unwrap();
        let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
        assert_eq!(read(&plain, "trainer.ron"), read(&ckpt, "trainer.ron"));
        assert!(
            !LoadedPolicy::load(&plain, &layout)
                .unwrap()
                .trainer
                .config
                .final_flight_release
        );
        let mut policy = LoadedPolicy::load(&ckpt, &layout).unwrap();
        policy.set_final_flight_release(true).unwrap();
        policy.set_final_flight_lift(true).unwrap();
        policy.set_path_guide_in_sight(true).unwrap();
        policy.export(&ckpt, &switched).unwrap();
        let shipped = LoadedPolicy::load(&switched, &layout).unwrap();
        let config = &shipped.trainer.config;
        assert!(config.final_flight_release && config.final_flight_lift);
        assert!(config.path_guide_in_sight);
        assert!(
            shipped
                .trainer
                .state
                .norm
                .derived
                .path
                .as_ref()
                .unwrap()
                .in_sight
        );
        // It acts as the switched policy did.
        let mut obs = vec![0.0; layout.names().len()];
        let carried = layout
            .names()
            .iter()
            .position(|n| n == "uav/carried")
            .unwrap();
        obs[carried] = 1.0;
        assert_eq!(shipped.action(&obs), policy.action(&obs));
        let _ = std::fs::remove_dir_all(&root);
    }
}
