//! Checkpoints: a folder with the networks and optimizer states (burnpack `.bpk` files)
//! and `meta.ron` — format version, algorithm, observation layout, network sizes, the
//! config (the trainer's own state, normalisation included, is `trainer.ron`, see
//! [`super::trainer::Trainer::save`]). Loading checks the layout and the sizes
//! first, so a checkpoint from another scene or network size is a sentence, not a panic.
//! `meta.ron` also lists every other file of the folder with its size and an FNV-1a-64
//! checksum; loading verifies them, so a damaged, truncated or missing file is refused
//! with a sentence naming it instead of acting with garbage weights.

use super::config::Model;
use crate::sim::obs::ObsLayout;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Version of the checkpoint folder's format: 2 since PPO-CMA's networks are soft-clipped
/// and its history keeps raw states and advantages (a version-1 folder would load and act
/// wrongly, so it is refused).
pub const CHECKPOINT_FORMAT_VERSION: u32 = 2;

/// `meta.ron`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub format_version: u32,
    pub algo: Model,
    /// The observations the networks were trained on.
    pub layout: ObsLayout,
    pub act_dim: usize,
    /// Hidden layer sizes of the policy networks.
    pub hidden: Vec<usize>,
    /// The training config, as RON.
    pub config: String,
    /// Every other file of the folder, as written (empty in checkpoints written before
    /// checksums were recorded: those load unverified).
    #[serde(default)]
    pub files: Vec<FileDigest>,
}

/// A checkpoint file's name, size and FNV-1a-64 checksum (for damage, not tampering).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileDigest {
    pub name: String,
    pub bytes: u64,
    pub fnv1a64: u64,
}

/// The digest of the file at `path`, recorded under `name`.
pub fn digest_file(path: &Path, name: &str) -> Result<FileDigest, String> {
    let data = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut hasher = crate::rng::Hasher::default();
    hasher.write(&data);
    Ok(FileDigest {
        name: name.to_string(),
        bytes: data.len() as u64,
        fnv1a64: hasher.finish(),
    })
}

impl CheckpointMeta {
    pub fn save(&self, dir: &Path) -> Result<(), String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let text = ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .map_err(|e| e.to_string())?;
        std::fs::write(dir.join("meta.ron"), text)
            .map_err(|e| format!("cannot write {}/meta.ron: {e}", dir.display()))
    }

    pub fn load(dir: &Path) -> Result<CheckpointMeta, String> {
        let path = dir.join("meta.ron");
        let text = std::fs::read_to_string(&path).map_err(|e| {
            format!(
                "{}: not a checkpoint folder (cannot read meta.ron: {e})",
                dir.display()
            )
        })?;
        let meta: CheckpointMeta =
            ron::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if meta.format_version != CHECKPOINT_FORMAT_VERSION {
            return Err(format!(
                "{}: checkpoint format version {} where this build reads {CHECKPOINT_FORMAT_VERSION}",
                path.display(),
                meta.format_version
            ));
        }
        meta.verify_files(dir)?;
        Ok(meta)
    }

    /// Records the digest of every file in `dir` but `meta.ron`, by name.
    pub fn record_files(&mut self, dir: &Path) -> Result<(), String> {
        let entries =
            std::fs::read_dir(dir).map_err(|e| format!("cannot list {}: {e}", dir.display()))?;
        let mut names = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|e| format!("cannot list {}: {e}", dir.display()))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if name != "meta.ron" && entry.path().is_file() {
                names.push(name);
            }
        }
        names.sort();
        self.files = names
            .iter()
            .map(|name| digest_file(&dir.join(name), name))
            .collect::<Result<_, _>>()?;
        Ok(())
    }

    /// Checks every file `meta.ron` lists: present, of its size, with its checksum.
    pub fn verify_files(&self, dir: &Path) -> Result<(), String> {
        for want in &self.files {
            let path = dir.join(&want.name);
            let Ok(stat) = std::fs::metadata(&path) else {
                return Err(format!(
                    "{}: missing (meta.ron lists it); the checkpoint is incomplete",
                    path.display()
                ));
            };
            if stat.len() != want.bytes {
                return Err(format!(
                    "{}: {} bytes where meta.ron records {}; the file is damaged or cut",
                    path.display(),
                    stat.len(),
                    want.bytes
                ));
            }
            if digest_file(&path, &want.name)?.fnv1a64 != want.fnv1a64 {
                return Err(format!(
                    "{}: damaged (its checksum differs from the one meta.ron records)",
                    path.display()
                ));
            }
        }
        Ok(())
    }

    /// Ok when the checkpoint fits `layout` and networks of `hidden` sizes.
    pub fn check_fits(&self, layout: &ObsLayout, hidden: &[usize]) -> Result<(), String> {
        layout.check_same(&self.layout)?;
        if self.hidden != hidden {
            return Err(format!(
                "network size mismatch: the checkpoint's policy has hidden layers {:?}, the config asks for {:?}",
                self.hidden, hidden
            ));
        }
        Ok(())
    }
}

/// The observation layout of a gym task: its entries' names and ranges.
pub fn gym_layout(task: &str, names: &[(&str, f32, f32)]) -> ObsLayout {
    ObsLayout {
        version: crate::sim::obs::OBS_LAYOUT_VERSION,
        scene: task.to_string(),
        entries: names
            .iter()
            .map(|(n, lo, hi)| crate::sim::obs::ObsEntry {
                name: n.to_string(),
                low: *lo,
                high: *hi,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::batch::Batch;
    use crate::learn::nets::Mlp;
    use crate::learn::ppo_cma::{CmaConfig, CmaPolicy};
    use crate::rng::Rng;

    fn policy(hidden: &[usize]) -> CmaPolicy {
        let device = crate::learn::device();
        let mean = Mlp::new(3, hidden, 1, &mut Rng::new(3), &device);
        let var = Mlp::new(3, hidden, 1, &mut Rng::new(4), &device);
        let config = CmaConfig {
            minibatch: 8,
            updates_per_iteration: 5,
            ..CmaConfig::default()
        };
        CmaPolicy::new(mean, var, 1.0, config, &device).starting_at(&[0.0], &[1.0])
    }

    fn layout() -> ObsLayout {
        gym_layout(
            "Pendulum-v1",
            &[
                ("cos", -1.0, 1.0),
                ("sin", -1.0, 1.0),
                ("theta_dot", -8.0, 8.0),
            ],
        )
    }

    /// A PPO-CMA checkpoint's meta for [`layout`], with no files recorded yet.
    fn meta(hidden: &[usize], config: String) -> CheckpointMeta {
        CheckpointMeta {
            format_version: CHECKPOINT_FORMAT_VERSION,
            algo: Model::PpoCma,
            layout: layout(),
            act_dim: 1,
            hidden: hidden.to_vec(),
            config,
            files: Vec::new(),
        }
    }

    #[test]
    fn a_checkpoint_round_trips_and_refuses_other_layouts_and_sizes() {
        let dir = std::env::temp_dir().join(format!("agvuav-ckpt-{}", std::process::id()));
        let mut trained = policy(&[16]);
        let mut rng = Rng::new(1);
        let batch = Batch {
            obs_dim: 3,
            act_dim: 1,
            obs: (0..48).map(|i| (i as f32 * 0.3).sin()).collect(),
            actions: (0..16).map(|i| (i as f32 * 0.7).cos()).collect(),
            executed: (0..16).map(|i| (i as f32 * 0.7).cos()).collect(),
            advantages: (0..16)
                .map(|i| if i % 2 == 0 { 1.0 } else { -0.5 })
                .collect(),
            old_mean: vec![0.0; 16],
            old_var: vec![1.0; 16],
        };
        trained.update(&batch, &|rows| rows.to_vec(), &mut rng);
        let mut meta = meta(&[16], ron::to_string(&trained.config).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        trained.save(&dir).unwrap();
        meta.record_files(&dir).unwrap();
        assert!(
            meta.files.iter().any(|f| f.name == "policy_mean.bpk"),
            "{:?}",
            meta.files
        );
        meta.save(&dir).unwrap();

        let loaded_meta = CheckpointMeta::load(&dir).unwrap();
        assert_eq!(loaded_meta, meta);
        loaded_meta.check_fits(&layout(), &[16]).unwrap();
        let loaded = policy(&[16]).load(&dir).unwrap();
        let probe = [0.1f32, -0.4, 2.0, 0.9, 0.2, -1.0];
        assert_eq!(loaded.mean_var(&probe, 2), trained.mean_var(&probe, 2));

        let other = gym_layout(
            "MountainCarContinuous-v0",
            &[("position", -1.2, 0.6), ("velocity", -0.07, 0.07)],
        );
        let err = loaded_meta.check_fits(&other, &[16]).unwrap_err();
        assert!(err.contains("observation layout mismatch"), "{err}");
        let err = loaded_meta.check_fits(&layout(), &[32]).unwrap_err();
        assert!(err.contains("network size mismatch"), "{err}");
        let err = policy(&[32])
            .load(&dir)
            .err()
            .expect("another size must not load");
        assert!(err.contains("does not fit"), "{err}");
        let err = CheckpointMeta::load(&dir.join("nowhere")).unwrap_err();
        assert!(err.contains("not a checkpoint folder"), "{err}");
    }

    #[test]
    fn a_damaged_cut_or_missing_checkpoint_file_is_refused_naming_it() {
        let dir = std::env::temp_dir().join(format!("agvuav-ckpt-damage-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        policy(&[8]).save(&dir).unwrap();
        let mut meta = meta(&[8], String::new());
        meta.record_files(&dir).unwrap();
        meta.save(&dir).unwrap();
        CheckpointMeta::load(&dir).unwrap();
        let file = dir.join("policy_mean.bpk");
        let good = std::fs::read(&file).unwrap();
        // One flipped bit anywhere in the file: every position a few bytes apart.
        for at in (0..good.len()).step_by(good.len() / 16 + 1) {
            let mut bad = good.clone();
            bad[at] ^= 0x10;
            std::fs::write(&file, &bad).unwrap();
            let err = CheckpointMeta::load(&dir).unwrap_err();
            assert!(
                err.contains("policy_mean.bpk") && err.contains("damaged"),
                "{err}"
            );
        }
        std::fs::write(&file, &good[..good.len() - 3]).unwrap();
        let err = CheckpointMeta::load(&dir).unwrap_err();
        assert!(
            err.contains("policy_mean.bpk") && err.contains("bytes where"),
            "{err}"
        );
        std::fs::remove_file(&file).unwrap();
        let err = CheckpointMeta::load(&dir).unwrap_err();
        assert!(
            err.contains("policy_mean.bpk") && err.contains("missing"),
            "{err}"
        );
        std::fs::write(&file, &good).unwrap();
        CheckpointMeta::load(&dir).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
