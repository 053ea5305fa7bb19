//! `keep_best` (config): the policy that does best on validation layouts, kept beside the
//! run's last. At each scheduled checkpoint from `from_steps` env steps on, and at the
//! run's planned end, the checkpoint just written is evaluated as `eval` runs a policy (its
//! mean action, `episodes` fresh layouts from `seed`); where its mean return beats every
//! evaluation before it, the policy is exported to `<out>/best/` (as `agvuav export`
//! writes one) with its figures in `best/validation.json`. Every evaluation is a line of
//! `<out>/validation.jsonl`, written after `best/` is settled, so a line says its
//! evaluation has been weighed; a resumed run evaluates its checkpoint again where no line
//! says so (the same numbers: an evaluation is deterministic). Stable Baselines3's
//! `EvalCallback` best model, and RLlib's checkpoint kept by a metric.
//!
//! The validation seed should be one the run is never tested on: the figures a run
//! reports come from `eval --checkpoint <out>/best` on other layouts.

use super::eval::{Driver, evaluate};
use crate::learn::checkpoint::CheckpointMeta;
use crate::learn::config::KeepBest;
use crate::loaded_policy::LoadedPolicy;
use crate::scene::Scene;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

/// One evaluation of a checkpoint on the validation layouts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// Iterations and env steps the evaluated checkpoint had trained.
    pub iteration: usize,
    pub env_steps: u64,
    pub episodes: usize,
    pub seed: u64,
    pub completion_rate: f64,
    pub mean_steps: f64,
    pub mean_collisions: f64,
    pub mean_return: f64,
}

const LOG: &str = "validation.jsonl";
const BEST: &str = "best";
/// Where the next best is exported before it replaces `best/`.
const NEXT_BEST: &str = "best.next";
const FIGURES: &str = "validation.json";

/// Whether the checkpoint at `iteration` (of a run of `iterations`, checkpointed every
/// `every`) with `env_steps` behind it is one `keep` evaluates.
pub fn is_validation_point(
    keep: &KeepBest,
    iteration: usize,
    every: usize,
    iterations: usize,
    env_steps: u64,
) -> bool {
    env_steps >= keep.from_steps
        && (iteration.is_multiple_of(every.max(1)) || iteration == iterations)
}

/// Evaluates `<out>/checkpoint` (trained `iteration` iterations, `env_steps` env steps) on
/// `scene`'s validation layouts, keeps it as `<out>/best/` where it beats the best so far,
/// and logs the evaluation. Returns it.
pub fn validate_checkpoint(
    out: &Path,
    scene: Arc<Scene>,
    keep: &KeepBest,
    iteration: usize,
    env_steps: u64,
) -> Result<Validation, String> {
    let dir = out.join("checkpoint");
    let meta = CheckpointMeta::load(&dir)?;
    let policy = LoadedPolicy::load(&dir, &meta.layout)?;
    let period = policy.trainer.config.decision_period;
    let driver = Driver::Policy {
        policy: &policy,
        stochastic: false,
    };
    let report = evaluate(scene, driver, period, keep.episodes, keep.seed);
    let validation = Validation {
        iteration,
        env_steps,
        episodes: keep.episodes,
        seed: keep.seed,
        completion_rate: report.completion_rate,
        mean_steps: report.mean_steps,
        mean_collisions: report.mean_collisions,
        mean_return: report.mean_return,
    };
    let beats = best_so_far(out)?.is_none_or(|best| validation.mean_return > best.mean_return);
    if beats {
        keep_as_best(out, &dir, &policy, &validation)?;
    }
    append_line(&out.join(LOG), &validation)?;
    Ok(validation)
}

/// The figures of `<out>/best/`, if a best is kept (finishing a replacement that was cut
/// after its export, and clearing one cut before).
pub fn best_so_far(out: &Path) -> Result<Option<Validation>, String> {
    let (best, next) = (out.join(BEST), out.join(NEXT_BEST));
    if next.join(FIGURES).exists() {
        // Exported and written whole: only the swap was cut.
        if best.exists() {
            remove(&best)?;
        }
        std::fs::rename(&next, &best)
            .map_err(|e| format!("cannot write {}: {e}", best.display()))?;
    } else if next.exists() {
        remove(&next)?;
    }
    let path = best.join(FIGURES);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| format!("{}: not a validation record: {e}", path.display()))
}

/// The policy a run reports: `<out>/best/` where the run keeps one and it holds a policy
/// (`best_so_far` settled), else the run's last checkpoint, `out` itself.
pub fn reported_policy(out: &Path, keep: Option<&KeepBest>) -> std::path::PathBuf {
    let best = out.join(BEST);
    if keep.is_some() && best.join(FIGURES).exists() && best.join("meta.ron").exists() {
        best
    } else {
        out.to_path_buf()
    }
}

/// Whether `<out>/validation.jsonl` holds the evaluation of `iteration`.
pub fn is_validated(out: &Path, iteration: usize) -> bool {
    logged(out).iter().any(|v| v.iteration == iteration)
}

/// Keeps the lines of `<out>/validation.jsonl` up to `iteration`: those after the
/// checkpoint a run resumes from were logged by the run that was cut, and come again.
pub fn trim_log(out: &Path, iteration: usize) -> Result<(), String> {
    super::run::retain_lines(&out.join(LOG), |i| i <= iteration as u64)
}

/// Every evaluation `<out>/validation.jsonl` holds, in order.
pub fn logged(out: &Path) -> Vec<Validation> {
    std::fs::read_to_string(out.join(LOG))
        .map(|text| {
            text.lines()
                .filter_map(|line| serde_json::from_str(line).ok())
                .collect()
        })
        .unwrap_or_default()
}

/// Exports `policy` (from checkpoint `dir`) to `<out>/best.next/` with its figures, then
/// puts it in the place of `<out>/best/`.
fn keep_as_best(
    out: &Path,
    dir: &Path,
    policy: &LoadedPolicy,
    validation: &Validation,
) -> Result<(), String> {
    let (best, next) = (out.join(BEST), out.join(NEXT_BEST));
    if next.exists() {
        remove(&next)?;
    }
    policy.export(dir, &next)?;
    let figures = serde_json::to_string_pretty(validation).map_err(|e| e.to_string())?;
    std::fs::write(next.join(FIGURES), figures + "\n")
        .map_err(|e| format!("cannot write {}: {e}", next.join(FIGURES).display()))?;
    if best.exists() {
        remove(&best)?;
    }
    std::fs::rename(&next, &best).map_err(|e| format!("cannot write {}: {e}", best.display()))
}

fn append_line(path: &Path, validation: &Validation) -> Result<(), String> {
    let line = serde_json::to_string(validation).map_err(|e| e.to_string())?;
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .and_then(|mut f| writeln!(f, "{line}"))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn remove(dir: &Path) -> Result<(), String> {
    std::fs::remove_dir_all(dir).map_err(|e| format!("cannot clear {}: {e}", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keep(from_steps: u64) -> KeepBest {
        KeepBest {
            episodes: 10,
            seed: 5000,
            from_steps,
        }
    }

    #[test]
    fn validation_points_are_the_scheduled_checkpoints_and_the_end_from_from_steps_on() {
        let k = keep(1000);
        assert!(!is_validation_point(&k, 10, 10, 25, 999));
        assert!(is_validation_point(&k, 10, 10, 25, 1000));
        assert!(!is_validation_point(&k, 11, 10, 25, 5000));
        assert!(is_validation_point(&k, 25, 10, 25, 5000));
    }

    #[test]
    fn a_run_reports_its_best_only_where_it_keeps_one() {
        let out = std::env::temp_dir().join(format!("agvuav-reported-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(out.join(BEST)).unwrap();
        // A best folder without its figures (an export cut short) is not reported.
        std::fs::write(out.join(BEST).join("meta.ron"), "").unwrap();
        assert_eq!(reported_policy(&out, Some(&keep(0))), out);
        std::fs::write(out.join(BEST).join(FIGURES), "{}").unwrap();
        assert_eq!(reported_policy(&out, Some(&keep(0))), out.join(BEST));
        assert_eq!(reported_policy(&out, None), out);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_cut_replacement_of_the_best_is_finished_or_cleared() {
        let out = std::env::temp_dir().join(format!("agvuav-keep-best-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let record = |iteration, mean_return| Validation {
            iteration,
            env_steps: 0,
            episodes: 10,
            seed: 5000,
            completion_rate: 1.0,
            mean_steps: 100.0,
            mean_collisions: 0.0,
            mean_return,
        };
        let write = |dir: &Path, v: &Validation| {
            std::fs::create_dir_all(dir).unwrap();
            std::fs::write(dir.join(FIGURES), serde_json::to_string(v).unwrap()).unwrap();
        };
        std::fs::create_dir_all(&out).unwrap();
        assert_eq!(best_so_far(&out).unwrap(), None);
        write(&out.join(BEST), &record(10, 1.0));
        // Cut during the export (no figures yet): the old best stands.
        std::fs::create_dir_all(out.join(NEXT_BEST)).unwrap();
        assert_eq!(best_so_far(&out).unwrap(), Some(record(10, 1.0)));
        assert!(!out.join(NEXT_BEST).exists());
        // Cut after it, before the swap: the new one takes the place.
        write(&out.join(NEXT_BEST), &record(20, 2.0));
        assert_eq!(best_so_far(&out).unwrap(), Some(record(20, 2.0)));
        assert!(!out.join(NEXT_BEST).exists());
        // The log keeps the lines up to the checkpoint resumed from.
        for v in [record(10, 1.0), record(20, 2.0), record(30, 0.5)] {
            append_line(&out.join(LOG), &v).unwrap();
        }
        trim_log(&out, 20).unwrap();
        assert_eq!(logged(&out), vec![record(10, 1.0), record(20, 2.0)]);
        assert!(is_validated(&out, 20) && !is_validated(&out, 30));
        std::fs::remove_dir_all(&out).unwrap();
    }
}
