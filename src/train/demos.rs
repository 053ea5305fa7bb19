//! Demos as the trainer reads them: the decision steps of demo files as (observation,
//! action) pairs, a step limit, and the episodes demo starts replay.

use crate::demo::Demo;
use crate::learn::envs::ExpertData;
use crate::sim::Action;
use crate::sim::obs::ObsLayout;
use crate::sim::starts::DemoStarts;
use std::path::{Path, PathBuf};

/// The demonstration pairs of `path`, checked against the scene's layout.
pub fn load_expert(path: &Path, layout: &ObsLayout) -> Result<ExpertData, String> {
    load_expert_steps(path, layout, usize::MAX).map(|(expert, _)| expert)
}

/// The pairs of the first `limit` env steps of `path`, and how many steps that took.
fn load_expert_steps(
    path: &Path,
    layout: &ObsLayout,
    limit: usize,
) -> Result<(ExpertData, usize), String> {
    let mut demo = Demo::load(path).map_err(|e| e.to_string())?;
    demo.steps.truncate(limit);
    demo.check_layout(layout)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if demo.steps.is_empty() {
        return Err(format!("{}: the demo holds no steps", path.display()));
    }
    if demo.truncated {
        eprintln!(
            "note: {} is cut after its last complete step; using its {} complete steps",
            path.display(),
            demo.steps.len()
        );
    }
    // One pair per decision: the steps where the driver chose the action it then held.
    let period = demo.header.decision_period.max(1);
    let decisions = || demo.steps.iter().filter(move |s| s.step % period == 0);
    let obs: Vec<f32> = decisions().flat_map(|s| s.obs.iter().copied()).collect();
    let action_len = demo.header.action_names.len();
    if !(3..=crate::sim::ACTION_MAX).contains(&action_len) {
        return Err(format!(
            "{}: the demo names {action_len} action entries; this build reads 3 or {}",
            path.display(),
            crate::sim::ACTION_MAX
        ));
    }
    let actions: Vec<f32> = decisions()
        .flat_map(|s| s.imitated_action()[..action_len].to_vec())
        .collect();
    // A DAgger demo's states are the policy's, not the expert's: BC learns from its
    // labels, the discriminator must not take its states for demonstrations.
    let demonstrated = if demo.header.source == crate::planner::DAGGER_SOURCE {
        0
    } else {
        actions.len() / action_len
    };
    Ok((
        ExpertData {
            obs,
            actions,
            demonstrated,
        },
        demo.steps.len(),
    ))
}

/// The demo episodes new episodes may start in (`demo_starts`): each episode of the
/// demonstrated files (not DAgger demos) with its seed, every step's executed action and
/// the steps that collected a target (with `anchor_dockings`, also those whose action
/// docked the UAV on its AGV), within the first `limit` env steps of the files in the order
/// given.
pub fn load_demo_starts(
    paths: &[PathBuf],
    layout: &ObsLayout,
    limit: Option<usize>,
    anchor_dockings: bool,
) -> Result<DemoStarts, String> {
    let carried =
        anchor_dockings
            .then(|| {
                layout.names().iter().position(|n| n == "uav/carried").ok_or_else(|| {
                "demo_starts.anchor_dockings needs a scene whose UAV flies (uav.mode: Free); \
                 this one's UAV never leaves its AGV"
                    .to_string()
            })
            })
            .transpose()?;
    let mut left = limit.unwrap_or(usize::MAX);
    let mut episodes = Vec::new();
    for path in paths {
        let mut demo = Demo::load(path).map_err(|e| e.to_string())?;
        demo.check_layout(layout)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        if demo.header.source == crate::planner::DAGGER_SOURCE {
            continue;
        }
        if demo.header.decisions_only || demo.header.coalitions != 1 {
            return Err(format!(
                "{}: demo starts replay every step of one coalition; this demo {}",
                path.display(),
                if demo.header.decisions_only {
                    "stores only the decision steps"
                } else {
                    "holds several coalitions"
                }
            ));
        }
        demo.steps.truncate(left);
        left -= demo.steps.len();
        for &(index, seed) in &demo.episodes {
            let steps: Vec<_> = demo.steps.iter().filter(|s| s.episode == index).collect();
            let actions: Vec<Action> = steps.iter().map(|s| s.action).collect();
            let docked = |i: usize| {
                carried.is_some_and(|c| {
                    i + 1 < steps.len() && steps[i].obs[c] < 0.5 && steps[i + 1].obs[c] > 0.5
                })
            };
            let pickups: Vec<u32> = (0..steps.len() as u32)
                .filter(|&i| steps[i as usize].terms.new_targets > 0 || docked(i as usize))
                .collect();
            episodes.push((seed, actions, pickups));
        }
    }
    DemoStarts::with_pickups(episodes).ok_or_else(|| {
        "demo_starts needs a demo episode of at least two steps; the demos hold none".to_string()
    })
}

/// The pairs of several demo files pooled: the demonstrations first, then the DAgger
/// demos, so the discriminator reads the first `demonstrated` rows.
pub fn load_experts(paths: &[PathBuf], layout: &ObsLayout) -> Result<ExpertData, String> {
    load_experts_limited(paths, layout, None)
}

/// [`load_experts`], keeping only the first `limit` env steps of the files in the order
/// given (`None`: all of them).
pub fn load_experts_limited(
    paths: &[PathBuf],
    layout: &ObsLayout,
    limit: Option<usize>,
) -> Result<ExpertData, String> {
    let mut left = limit.unwrap_or(usize::MAX);
    let mut loaded = Vec::new();
    for path in paths {
        if left == 0 {
            break;
        }
        loaded.push(load_expert_steps(path, layout, left)?);
        left -= loaded.last().map_or(0, |(_, steps)| *steps);
    }
    let mut loaded: Vec<ExpertData> = loaded.into_iter().map(|(e, _)| e).collect();
    loaded.sort_by_key(|e| e.demonstrated == 0);
    let mut pooled = ExpertData::default();
    for e in loaded {
        pooled.obs.extend(e.obs);
        pooled.actions.extend(e.actions);
        pooled.demonstrated += e.demonstrated;
    }
    if !paths.is_empty() && pooled.demonstrated == 0 {
        return Err(format!(
            "{}: only DAgger demos given; the discriminator and the observation statistics \
             need a demo the planner drove",
            paths[0].display()
        ));
    }
    Ok(pooled)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    #[test]
    fn a_demo_limit_keeps_the_decisions_of_the_first_steps_only() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let scene = Scene::load(&root.join("scenes/small.ron")).unwrap();
        let layout = ObsLayout::for_scene(&scene);
        let demo = [root.join("demos/planner-small.ron")];
        let all = load_experts(&demo, &layout).unwrap();
        let first = load_experts_limited(&demo, &layout, Some(1000)).unwrap();
        // The decisions among the first 1,000 steps (about 200 at period 5), in order.
        let steps = Demo::load(&demo[0]).unwrap().steps;
        let decisions = steps[..1000].iter().filter(|s| s.step % 5 == 0).count();
        assert!((195..=205).contains(&decisions), "{decisions}");
        assert_eq!(first.actions.len(), decisions * 3);
        assert_eq!(first.demonstrated, decisions);
        assert_eq!(first.obs[..], all.obs[..first.obs.len()]);
        assert!(all.actions.len() > first.actions.len());
    }
}
