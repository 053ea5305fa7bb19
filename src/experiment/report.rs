//! The study's report: the table (mean ± std over seeds, with random actions at the same
//! decision period and the planner as references), the paper's claims checked against
//! ours, the figures (one PNG per paper figure) and how everything was made.

use super::figures::{mean_std, smooth};
use super::study_figures::{SMOOTHING, draw_figures, main_run};
use super::{RunRecord, RunSpec, StudyOptions, read_json};
use crate::learn::config::Model;
use crate::train::EvalReport;
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// An episode as `progress.jsonl` lists it.
#[derive(Clone, Debug, Deserialize)]
struct EpisodeRow {
    index: u64,
    env_return: f64,
    steps: u32,
    collisions: u32,
    completion: f32,
    #[serde(default)]
    from_demo: bool,
}

#[derive(Deserialize)]
struct ProgressLine {
    episodes: Vec<EpisodeRow>,
}

/// One run's training episodes from fresh layouts, in order, as series (episodes that
/// started from a demo state, `demo_starts`, are left out: their figures include the
/// demo's replayed prefix).
#[derive(Clone, Debug, Default)]
pub(super) struct Episodes {
    pub(super) returns: Vec<f64>,
    pub(super) steps: Vec<f64>,
    pub(super) collisions: Vec<f64>,
    pub(super) completion: Vec<f64>,
}

fn read_episodes(dir: &Path) -> Result<Episodes, String> {
    let path = dir.join("progress.jsonl");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut rows: Vec<EpisodeRow> = Vec::new();
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let parsed: ProgressLine = serde_json::from_str(line)
            .map_err(|e| format!("{}, line {}: {e}", path.display(), n + 1))?;
        rows.extend(parsed.episodes.into_iter().filter(|e| !e.from_demo));
    }
    rows.sort_by_key(|r| r.index);
    Ok(Episodes {
        returns: rows.iter().map(|r| r.env_return).collect(),
        steps: rows.iter().map(|r| f64::from(r.steps)).collect(),
        collisions: rows.iter().map(|r| f64::from(r.collisions)).collect(),
        completion: rows.iter().map(|r| f64::from(r.completion)).collect(),
    })
}

/// A finished run as the report reads it.
pub(super) struct RunResult {
    pub(super) spec: RunSpec,
    pub(super) record: RunRecord,
    pub(super) eval: EvalReport,
    pub(super) episodes: Episodes,
}

/// The finished runs (those with an `eval.json`).
fn load_runs(out: &Path, runs: &[RunSpec]) -> Result<Vec<RunResult>, String> {
    runs.iter()
        .filter(|spec| out.join("runs").join(&spec.name).join("eval.json").exists())
        .map(|spec| {
            let dir = out.join("runs").join(&spec.name);
            Ok(RunResult {
                spec: spec.clone(),
                record: read_json(&dir.join("run.json"))?,
                eval: read_json(&dir.join("eval.json"))?,
                episodes: read_episodes(&dir)?,
            })
        })
        .collect()
}

/// A table cell: mean ± std over the seeds' values.
fn cell(values: &[f64], digits: usize) -> String {
    let (m, s) = mean_std(values);
    if !m.is_finite() {
        return "—".into();
    }
    if values.len() < 2 {
        format!("{m:.digits$}")
    } else {
        format!("{m:.digits$} ± {s:.digits$}")
    }
}

/// One model's row over its seeds.
struct ModelRow {
    model: Model,
    runs: Vec<usize>,
}

fn model_rows(results: &[RunResult], models: &[Model]) -> Vec<ModelRow> {
    models
        .iter()
        .map(|&model| ModelRow {
            model,
            runs: (0..results.len())
                .filter(|i| main_run(model)(&results[*i]))
                .collect(),
        })
        .collect()
}

/// The demo sizes of the study's Fig. 7 runs, smallest first.
pub(super) fn demo_sizes(results: &[RunResult]) -> Vec<usize> {
    let mut sizes: Vec<usize> = results.iter().filter_map(|r| r.spec.demo_steps).collect();
    sizes.sort_unstable();
    sizes.dedup();
    sizes
}

/// The best of a run's smoothed training returns (the paper's "best accumulated reward").
fn best_training_reward(e: &Episodes) -> f64 {
    smooth(&e.returns, SMOOTHING)
        .into_iter()
        .fold(f64::NAN, f64::max)
}

/// The first training episode (1-based) from which the smoothed completion stays ≥ 0.99.
fn completes_from(e: &Episodes) -> Option<usize> {
    let s = smooth(&e.completion, SMOOTHING);
    let last_below = s.iter().rposition(|c| *c < 0.99);
    match last_below {
        None if !s.is_empty() => Some(1),
        Some(i) if i + 1 < s.len() => Some(i + 2),
        _ => None,
    }
}

/// Writes `report.md` and the figures; returns the report's path.
pub fn write_report(
    options: &StudyOptions,
    runs: &[RunSpec],
    demo_len: usize,
) -> Result<PathBuf, String> {
    let out = &options.out;
    let results = load_runs(out, runs)?;
    let random: EvalReport = read_json(&out.join("reference").join("random.json"))?;
    let planner: EvalReport = read_json(&out.join("reference").join("planner.json"))?;
    let rows = model_rows(&results, &options.models);
    draw_figures(options, &results)?;
    let mut md = String::new();
    header(&mut md, options, &results);
    if results.len() < runs.len() {
        let missing: Vec<&str> = runs
            .iter()
            .filter(|r| !results.iter().any(|f| f.spec.name == r.name))
            .map(|r| r.name.as_str())
            .collect();
        let _ = writeln!(
            md,
            "**A partial report: {} of {} runs finished.** Not in the tables and figures yet: {}. \
             Run the same command again to go on.\n",
            results.len(),
            runs.len(),
            missing.join(", ")
        );
    }
    results_table(&mut md, options, &results, &rows, &random, &planner);
    paper_claims(&mut md, &results, &rows);
    demo_size_table(&mut md, &results, demo_len);
    figures_section(&mut md, options);
    runs_section(&mut md, &results);
    let path = out.join("report.md");
    std::fs::write(&path, md).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(path)
}

fn header(md: &mut String, options: &StudyOptions, results: &[RunResult]) {
    let wall: f64 = results
        .iter()
        .map(|r| r.record.train_seconds + r.record.eval_seconds)
        .sum();
    let _ = writeln!(
        md,
        "# Study: {} on `{}`\n\n\
         Made by `{}` on {} with agvuav {}{}; {}.\n\n\
         Models {}, training seeds 0–{}, each evaluated with its policy's mean action on \
         {} episodes from seed {} (episode seeds `derive_seed({}, i)`, never trained on). \
         Training wall time of all runs: {} (summed; runs went {} side by side).\n",
        study_title(options),
        options.scene_path.display(),
        options.command_line,
        crate::demo::utc_now_iso8601(),
        env!("CARGO_PKG_VERSION"),
        git_commit()
            .map(|c| format!(" (commit {c})"))
            .unwrap_or_default(),
        machine(),
        options
            .models
            .iter()
            .map(|m| format!("`{}`", m.name()))
            .collect::<Vec<_>>()
            .join(", "),
        options.seeds.saturating_sub(1),
        options.eval_episodes,
        options.eval_seed,
        options.eval_seed,
        crate::train::format_duration(wall),
        options.jobs,
    );
}

fn study_title(options: &StudyOptions) -> String {
    format!("{}, {} seeds", options.scene.name, options.seeds)
}

fn results_table(
    md: &mut String,
    options: &StudyOptions,
    results: &[RunResult],
    rows: &[ModelRow],
    random: &EvalReport,
    planner: &EvalReport,
) {
    let _ = writeln!(
        md,
        "## Results\n\n\
         Mean ± std over training seeds of each run's evaluation; for the two reference rows, \
         ± is the spread over episodes. Steps / planner: mean episode length over the \
         planner's on the same seeds. Best training reward: the highest smoothed return of \
         a training episode (the paper's Fig. 5 figure).\n\n\
         | model | seeds | completion | episodes completed | steps | steps / planner | collisions | return | best training reward | wall time per run |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for (name, r) in [
        (
            format!("random actions, decision period {}", random.decision_period),
            random,
        ),
        ("planner (A*, privileged)".to_string(), planner),
    ] {
        let _ = writeln!(
            md,
            "| {name} | — | {:.3} ± {:.3} | {:.2} | {:.0} ± {:.0} | {:.2} | {:.2} ± {:.2} | {:.1} ± {:.1} | | |",
            r.completion_rate,
            r.completion_std,
            r.completed_episodes,
            r.mean_steps,
            r.std_steps,
            r.mean_steps / planner.mean_steps.max(1.0),
            r.mean_collisions,
            r.std_collisions,
            r.mean_return,
            r.std_return,
        );
    }
    for row in rows.iter().filter(|r| !r.runs.is_empty()) {
        let of = |f: &dyn Fn(&RunResult) -> f64| -> Vec<f64> {
            row.runs.iter().map(|i| f(&results[*i])).collect()
        };
        let ratio: Vec<f64> = of(&|r| r.eval.mean_steps / planner.mean_steps.max(1.0));
        let _ = writeln!(
            md,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            row.model.name(),
            row.runs.len(),
            cell(&of(&|r| r.eval.completion_rate), 3),
            cell(&of(&|r| r.eval.completed_episodes), 2),
            cell(&of(&|r| r.eval.mean_steps), 0),
            cell(&ratio, 2),
            cell(&of(&|r| r.eval.mean_collisions), 2),
            cell(&of(&|r| r.eval.mean_return), 1),
            cell(&of(&|r| best_training_reward(&r.episodes)), 1),
            crate::train::format_duration(mean_std(&of(&|r| r.record.train_seconds)).0),
        );
    }
    let _ = writeln!(
        md,
        "\nConfigs: `{}/<model>.ron`{}.\n",
        options.configs.display(),
        options
            .steps
            .map(|s| format!(", each cut to {s} env steps (`--steps`)"))
            .unwrap_or_default()
    );
}

/// Whether `proposed` exceeds `baseline` by more than a tenth of the baseline's size (the
/// paper's "> 10 %"), for returns of either sign.
fn beats_by_a_tenth(proposed: f64, baseline: f64) -> bool {
    proposed - baseline > 0.1 * baseline.abs()
}

/// The paper's claims (SPEC.md, the paper's §4.2), each with what this study measured.
fn paper_claims(md: &mut String, results: &[RunResult], rows: &[ModelRow]) {
    let mean_of = |model: Model, f: &dyn Fn(&RunResult) -> f64| -> Option<f64> {
        let row = rows
            .iter()
            .find(|r| r.model == model && !r.runs.is_empty())?;
        Some(mean_std(&row.runs.iter().map(|i| f(&results[*i])).collect::<Vec<_>>()).0)
    };
    let _ = writeln!(
        md,
        "## The paper's claims, here\n\n| the paper (Guo & Li 2023, §4.2) | this study |\n| --- | --- |"
    );
    let best = |m| mean_of(m, &|r| best_training_reward(&r.episodes));
    let claim = match (best(Model::PpoCmaGail), best(Model::Iadrl)) {
        (Some(p), Some(i)) => format!(
            "best training reward {p:.1} (proposed) vs {i:.1} (IADRL): {} ({:+.0} %)",
            if beats_by_a_tenth(p, i) {
                "holds"
            } else {
                "does not hold"
            },
            100.0 * (p - i) / i.abs().max(1e-9)
        ),
        _ => "needs both `ppo-cma-gail` and `iadrl` in the study".into(),
    };
    let _ = writeln!(
        md,
        "| best accumulated training reward ≈ 4,400 for the proposed model vs < 4,000 for IADRL (> 10 %) | {claim} |"
    );
    let mut order: Vec<(Model, f64)> = rows
        .iter()
        .filter_map(|r| mean_of(r.model, &|x| x.eval.mean_return).map(|v| (r.model, v)))
        .collect();
    order.sort_by(|a, b| b.1.total_cmp(&a.1));
    let ordering = order
        .iter()
        .map(|(m, v)| format!("{} ({v:.1})", m.name()))
        .collect::<Vec<_>>()
        .join(" > ");
    let _ = writeln!(
        md,
        "| evaluation return: proposed > IADRL > PPO > GAIL, BC | {ordering} |"
    );
    for model in [Model::Bc, Model::Gail] {
        if let Some(c) = mean_of(model, &|r| r.eval.completed_episodes) {
            let _ = writeln!(
                md,
                "| {} never finishes an episode (always the step limit) | {:.0} % of evaluation episodes completed |",
                model.name(),
                100.0 * c
            );
        }
    }
    if let Some(row) = rows
        .iter()
        .find(|r| r.model == Model::PpoCmaGail && !r.runs.is_empty())
    {
        let from: Vec<String> = row
            .runs
            .iter()
            .map(|i| {
                completes_from(&results[*i].episodes)
                    .map_or("never".into(), |e| format!("episode {e}"))
            })
            .collect();
        let _ = writeln!(
            md,
            "| the proposed model's completion rate reaches 1.0 after ≈ 250 episodes and stays | smoothed training completion ≥ 0.99 from then on, per seed: {} |",
            from.join(", ")
        );
    }
    let collisions: Vec<String> = order
        .iter()
        .filter_map(|(m, _)| {
            mean_of(*m, &|r| r.eval.mean_collisions).map(|c| format!("{} {c:.2}", m.name()))
        })
        .collect();
    let _ = writeln!(
        md,
        "| PPO, IADRL and the proposed model drive collisions to a minimum; BC and GAIL keep colliding | evaluation collisions per episode: {} |\n",
        collisions.join(", ")
    );
}

fn demo_size_table(md: &mut String, results: &[RunResult], demo_len: usize) {
    let sizes = demo_sizes(results);
    if sizes.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Demo size (Fig. 7)\n\n`ppo-cma-gail` trained on the first N env steps of the demo \
         (the whole demo: {demo_len} steps).\n\n\
         | demo steps | seeds | completion | collisions | return | best training reward |\n| --- | --- | --- | --- | --- | --- |"
    );
    let size_rows = sizes
        .iter()
        .map(|s| (Some(*s), *s))
        .chain([(None, demo_len)]);
    for (size, steps) in size_rows {
        let runs: Vec<&RunResult> = results
            .iter()
            .filter(|r| r.spec.model == Model::PpoCmaGail && r.spec.demo_steps == size)
            .collect();
        if runs.is_empty() {
            continue;
        }
        let of = |f: &dyn Fn(&RunResult) -> f64| runs.iter().map(|r| f(r)).collect::<Vec<_>>();
        let _ = writeln!(
            md,
            "| {steps} | {} | {} | {} | {} | {} |",
            runs.len(),
            cell(&of(&|r| r.eval.completion_rate), 3),
            cell(&of(&|r| r.eval.mean_collisions), 2),
            cell(&of(&|r| r.eval.mean_return), 1),
            cell(&of(&|r| best_training_reward(&r.episodes)), 1),
        );
    }
    let _ = writeln!(md);
}

fn figures_section(md: &mut String, options: &StudyOptions) {
    let _ = writeln!(
        md,
        "## Figures\n\nMean over seeds, the band ± one standard deviation; training curves \
         smoothed as TensorBoard's slider at {SMOOTHING}, by training episode.\n"
    );
    let captions = [
        (
            "fig1-toy.png",
            "Fig. 1: the toy task (reward −‖a‖²): sampled actions of every 4th iteration, green where the advantage is positive, and the mean's path, for PPO-CMA, PPO and the unclipped policy gradient.",
        ),
        (
            "fig2-gym-reward.png",
            "Fig. 2: Pendulum, PPO-CMA vs PPO, mean episode return per iteration.",
        ),
        (
            "fig3-gym-std.png",
            "Fig. 3: Pendulum, the policies' exploration std per iteration.",
        ),
        (
            "fig5-reward.png",
            "Fig. 5: accumulated (environment) reward per training episode, the five models.",
        ),
        (
            "fig6-steps-gail-bc.png",
            "Fig. 6: steps per training episode of GAIL (a) and BC (b).",
        ),
        (
            "fig7-data-size.png",
            "Fig. 7: (a) the proposed model's reward by demo size (green small, orange medium, red large); (b) the proposed model, IADRL and PPO over the first third of training (the small-data period).",
        ),
        (
            "fig8-collisions.png",
            "Fig. 8: collisions per training episode (log scale).",
        ),
        (
            "fig9-iadrl-vs-proposed.png",
            "Fig. 9: IADRL vs the proposed model: (a) completion rate per episode, (b) steps per episode.",
        ),
    ];
    for (file, caption) in captions {
        if options.out.join(file).exists() {
            let _ = writeln!(md, "![{file}]({file})\n\n{caption}\n");
        }
    }
    let _ = writeln!(
        md,
        "The same series are in Rerun, one recording per run: `rerun {}/runs/*/train-*.rrd`.\n",
        options.out.display()
    );
}

fn runs_section(md: &mut String, results: &[RunResult]) {
    let _ = writeln!(
        md,
        "## Runs\n\nEach run alone, the same way (add `--resume` to continue one):\n\n\
         | run | env steps | invocations | train | eval | completion | command |\n| --- | --- | --- | --- | --- | --- | --- |"
    );
    for r in results {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.3} | `{}` |",
            r.spec.name,
            r.record.env_steps,
            r.record.segments,
            crate::train::format_duration(r.record.train_seconds),
            crate::train::format_duration(r.record.eval_seconds),
            r.eval.completion_rate,
            r.record.command
        );
    }
}

fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// `2 cores, Intel(R) Xeon(R) …, 24 GiB`.
fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.into());
    let memory = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| format!(", {:.0} GiB", kb / 1024.0 / 1024.0))
        .unwrap_or_default();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{cores} cores, {cpu}{memory}, {}", std::env::consts::OS)
}

// ---- figures -------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    #[test]
    fn the_ten_percent_claim_holds_only_for_a_larger_return_of_either_sign() {
        assert!(beats_by_a_tenth(4400.0, 3900.0));
        assert!(!beats_by_a_tenth(4200.0, 3900.0));
        // Negative returns: -208 is worse than -207.3, and -180 is better by 13 %.
        assert!(!beats_by_a_tenth(-208.0, -207.3));
        assert!(beats_by_a_tenth(-180.0, -207.3));
        assert!(!beats_by_a_tenth(-200.0, -207.3));
    }

    use super::*;

    fn episodes(completion: &[f64]) -> Episodes {
        Episodes {
            completion: completion.to_vec(),
            ..Episodes::default()
        }
    }

    #[test]
    fn completion_counts_from_the_episode_after_the_last_dip() {
        assert_eq!(completes_from(&episodes(&[1.0; 5])), Some(1));
        assert_eq!(completes_from(&episodes(&[0.0, 0.0, 0.0])), None);
        // The smoothed curve climbs slowly: with a dip early, it stays below until late.
        let mut c = vec![0.0; 3];
        c.extend([1.0; 200]);
        let from = completes_from(&episodes(&c)).unwrap();
        assert!(from > 3 && from < 203, "{from}");
    }

    #[test]
    fn a_cell_gives_the_spread_only_over_several_seeds() {
        assert_eq!(cell(&[0.5], 2), "0.50");
        assert_eq!(cell(&[0.0, 1.0], 1), "0.5 ± 0.5");
    }
}
