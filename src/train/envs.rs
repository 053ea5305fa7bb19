//! The warehouse as the trainer's [`Envs`]: N vectorised instances at the config's decision
//! period, the shaping and demo-start options, env 0 for a window beside the run, and the
//! snapshot (`envs.bin`) that makes resume exact.

use crate::learn::envs::{EnvOutcome, Envs, EpisodeEnd};
use crate::learn::store::{read_arrays, write_arrays};
use crate::scene::Scene;
use crate::shaping::PathShaping;
use crate::sim::env::Transition;
use crate::sim::obs::ObsLayout;
use crate::sim::starts::{DemoStarts, DemoStartsConfig};
use crate::sim::vec_env::{VecEnv, VecEnvSnapshot};
use crate::sim::{Action, action_from};
use std::path::Path;
use std::sync::Arc;

/// What a window shows of a run training beside it: env 0 as it is, the progress line,
/// and how the run ended.
#[derive(Clone, Debug, Default)]
pub struct LiveView {
    pub env: Option<crate::sim::env::EnvView>,
    pub progress: String,
    pub finished: Option<String>,
}

/// Shared between the trainer's thread and the window.
pub type SharedLiveView = Arc<std::sync::Mutex<LiveView>>;

/// The warehouse's N instances for the trainer, as agents (instances × coalitions, one
/// shared policy); agent 0's path is kept for the 3D log.
pub struct WarehouseEnvs {
    vec_env: VecEnv,
    targets: usize,
    path: Vec<[[f32; 3]; 2]>,
    decision_period: u32,
    /// Entries of the scene's action (3, or 5 with `Free` flight).
    action_len: usize,
    /// Where env 0's state goes after each step, when a window watches.
    pub live: Option<SharedLiveView>,
    /// Potential-based shaping added to each decision's reward (`shaping` in the config).
    pub shaping: Option<PathShaping>,
    /// The schedule of the share of new episodes that starts from demo states
    /// (`demo_starts` in the config; the states themselves are the vec env's).
    start_schedule: Option<DemoStartsConfig>,
    /// Env steps taken over all instances (the trainer's count; the share's clock).
    env_steps: u64,
    /// Paid per contact on top of the scene's collision reward (`collision_weight` − 1
    /// times it; 0: the scene's reward as it is).
    pub collision_extra: f32,
}

impl WarehouseEnvs {
    pub fn new(scene: Arc<Scene>, n: usize, seed: u64, decision_period: u32) -> Self {
        let mut vec_env = VecEnv::new(scene.clone(), n, seed);
        vec_env.reset();
        Self::around(vec_env, &scene, decision_period)
    }

    /// The instances as `snapshot` left them (see [`VecEnv::restore`]).
    pub fn restore(
        scene: Arc<Scene>,
        seed: u64,
        decision_period: u32,
        snapshot: &VecEnvSnapshot,
    ) -> Result<Self, String> {
        let vec_env = VecEnv::restore(scene.clone(), seed, snapshot)?;
        Ok(Self::around(vec_env, &scene, decision_period))
    }

    /// `vec_env` as the trainer's envs, with no options set.
    fn around(vec_env: VecEnv, scene: &Scene, decision_period: u32) -> Self {
        WarehouseEnvs {
            collision_extra: 0.0,
            vec_env,
            targets: scene.targets.len(),
            path: Vec::new(),
            decision_period,
            action_len: scene.action_len(),
            live: None,
            shaping: None,
            start_schedule: None,
            env_steps: 0,
        }
    }

    pub fn layout(&self) -> &ObsLayout {
        self.vec_env.layout()
    }

    /// Per agent, the contacts its episode under way has counted (taken before a step
    /// when a collision weight is set).
    fn collisions_under_way(&self) -> Option<Vec<u32>> {
        (self.collision_extra != 0.0).then(|| {
            let c = self.vec_env.coalitions();
            (0..self.vec_env.agents())
                .map(|a| self.vec_env.env(a / c).episodes()[a % c].collisions)
                .collect()
        })
    }

    /// Each agent's extra collision charge for the decision just stepped from `before`
    /// (the contacts counted before it; the transition holds the episode's totals after,
    /// of the episode that ended where one did).
    fn collision_charges(
        &self,
        before: Option<Vec<u32>>,
        transitions: &[(Transition, u32)],
    ) -> Option<Vec<f32>> {
        let before = before?;
        let charges = transitions
            .iter()
            .zip(before)
            .map(|((t, _), seen)| {
                self.collision_extra * t.episode.collisions.saturating_sub(seen) as f32
            })
            .collect();
        Some(charges)
    }

    /// From now on, new episodes start from `starts` by `schedule`, whose clock stands at
    /// `env_steps` (the trainer's count: 0 for a new run, the checkpoint's on resume).
    pub fn start_from_demos(
        &mut self,
        starts: Arc<DemoStarts>,
        schedule: DemoStartsConfig,
        env_steps: u64,
    ) {
        self.env_steps = env_steps;
        self.vec_env.set_demo_starts(Some(starts), 0.0);
        self.vec_env.set_demo_draw(schedule.draw_at(env_steps));
        self.vec_env
            .set_demo_episode_steps((schedule.episode_steps > 0).then_some(schedule.episode_steps));
        self.vec_env.set_fresh_episode_steps(
            (schedule.fresh_episode_steps > 0).then_some(schedule.fresh_episode_steps),
        );
        self.start_schedule = Some(schedule);
    }

    pub(super) fn save(&self, path: &Path) -> Result<(), String> {
        let snapshot = self.vec_env.snapshot();
        // Counts as f32 would lose precision past 2^24: store them as two 24-bit halves.
        let mut arrays: Vec<Vec<f32>> = vec![
            snapshot
                .episodes_started
                .iter()
                .flat_map(|e| [(*e >> 24) as f32, (*e & 0xff_ffff) as f32])
                .collect(),
        ];
        for actions in &snapshot.actions {
            arrays.push(
                actions
                    .iter()
                    .flat_map(|a| a[..self.action_len].iter().copied())
                    .collect(),
            );
        }
        // Demo starts under way: per env a flag and the demo seed as four 16-bit quarters.
        if !snapshot.demo_seeds.is_empty() {
            arrays.push(
                snapshot
                    .demo_seeds
                    .iter()
                    .flat_map(|s| {
                        let v = s.unwrap_or(0);
                        [
                            f32::from(u8::from(s.is_some())),
                            (v >> 48) as f32,
                            ((v >> 32) & 0xffff) as f32,
                            ((v >> 16) & 0xffff) as f32,
                            (v & 0xffff) as f32,
                        ]
                    })
                    .collect(),
            );
            // And the steps of each one's actions that replayed the demo, where any did.
            if !snapshot.demo_prefixes.is_empty() {
                arrays.push(snapshot.demo_prefixes.iter().map(|&p| p as f32).collect());
            }
        }
        let refs: Vec<&[f32]> = arrays.iter().map(|a| &a[..]).collect();
        write_arrays(path, &refs)
    }

    /// Each agent's shaping term `F` for the decision just stepped from `before` (the
    /// observations before the step, taken when shaping is on).
    fn shaped_rewards(
        &mut self,
        before: Option<Vec<f32>>,
        transitions: &[(Transition, u32)],
    ) -> Option<Vec<f32>> {
        let dim = self.vec_env.obs_len();
        let (shaping, before) = (self.shaping.as_mut()?, before?);
        let shaped = transitions
            .iter()
            .enumerate()
            .map(|(i, (t, _))| {
                let after = if t.terminated {
                    None
                } else if t.truncated {
                    self.vec_env.final_observation(i)
                } else {
                    Some(&self.vec_env.observations()[i * dim..(i + 1) * dim])
                };
                shaping.reward(i, &before[i * dim..(i + 1) * dim], after)
            })
            .collect();
        Some(shaped)
    }

    /// Reads what [`WarehouseEnvs::save`] wrote, for a scene with `action_len` entries.
    pub(super) fn load_snapshot(path: &Path, action_len: usize) -> Result<VecEnvSnapshot, String> {
        let arrays = read_arrays(path)?;
        let garbled = || format!("{}: not an environment snapshot", path.display());
        let counts = arrays.first().ok_or_else(garbled)?;
        let episodes_started: Vec<u64> = counts
            .chunks_exact(2)
            .map(|c| ((c[0] as u64) << 24) | c[1] as u64)
            .collect();
        let n = episodes_started.len();
        if !(n + 1..=n + 3).contains(&arrays.len()) {
            return Err(garbled());
        }
        let actions: Vec<Vec<Action>> = arrays[1..=n]
            .iter()
            .map(|a| a.chunks_exact(action_len).map(action_from).collect())
            .collect();
        let demo_seeds: Vec<Option<u64>> = match arrays.get(n + 1) {
            Some(seeds) if seeds.len() == 5 * n => seeds
                .chunks_exact(5)
                .map(|c| {
                    (c[0] == 1.0).then(|| c[1..].iter().fold(0u64, |v, q| (v << 16) | *q as u64))
                })
                .collect(),
            Some(_) => return Err(garbled()),
            None => Vec::new(),
        };
        let demo_prefixes: Vec<u32> = match arrays.get(n + 2) {
            Some(prefixes) if prefixes.len() == n => prefixes.iter().map(|&p| p as u32).collect(),
            Some(_) => return Err(garbled()),
            None => Vec::new(),
        };
        Ok(VecEnvSnapshot {
            episodes_started,
            actions,
            demo_seeds,
            demo_prefixes,
        })
    }
}

impl Envs for WarehouseEnvs {
    fn len(&self) -> usize {
        self.vec_env.agents()
    }
    fn obs_dim(&self) -> usize {
        self.vec_env.obs_len()
    }
    fn act_dim(&self) -> usize {
        self.action_len
    }
    fn observations(&self) -> &[f32] {
        self.vec_env.observations()
    }
    fn step(&mut self, actions: &[f32]) -> Vec<EnvOutcome> {
        let batch: Vec<Action> = actions
            .chunks_exact(self.action_len)
            .map(action_from)
            .collect();
        // The state before the step: after it, a finished env is already reset.
        let before = self.vec_env.env(0).state();
        let collisions_before = self.collisions_under_way();
        let obs_before = self
            .shaping
            .is_some()
            .then(|| self.vec_env.observations().to_vec());
        self.path.push([
            before.agv_position.to_array(),
            before.uav_position.to_array(),
        ]);
        if let Some(schedule) = &self.start_schedule {
            self.vec_env.set_demo_draw(schedule.draw_at(self.env_steps));
        }
        let transitions = self
            .vec_env
            .step_repeated(&batch, self.decision_period)
            .to_vec();
        self.env_steps += transitions.iter().map(|(_, n)| u64::from(*n)).sum::<u64>();
        // Completion is the team's: the targets every coalition of the instance collected.
        let c = self.vec_env.coalitions();
        let team_collected: Vec<u32> = transitions
            .chunks(c)
            .map(|agents| {
                agents
                    .iter()
                    .map(|(t, _)| t.episode.targets_collected)
                    .sum()
            })
            .collect();
        if let Some(live) = &self.live {
            let view = self.vec_env.env_mut(0).view();
            if let Ok(mut l) = live.lock() {
                l.env = Some(view);
            }
        }
        let shaped = self.shaped_rewards(obs_before, &transitions);
        let charged = self.collision_charges(collisions_before, &transitions);
        transitions
            .iter()
            .enumerate()
            .map(|(i, (t, steps))| {
                let done = t.terminated || t.truncated;
                EnvOutcome {
                    steps: *steps,
                    reward: t.reward
                        + shaped.as_ref().map_or(0.0, |f| f[i])
                        + charged.as_ref().map_or(0.0, |c| c[i]),
                    terminated: t.terminated,
                    truncated: t.truncated,
                    final_obs: self.vec_env.final_observation(i).map(<[f32]>::to_vec),
                    ended: done.then(|| EpisodeEnd {
                        env: i,
                        at_step: 0,
                        index: 0,
                        env_return: t.episode.episode_return,
                        steps: t.episode.step,
                        collisions: t.episode.collisions,
                        completion: team_collected[i / c] as f32 / self.targets.max(1) as f32,
                        path: (i == 0).then(|| std::mem::take(&mut self.path)),
                        from_demo: self.vec_env.ended_from_demo(i),
                    }),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The small room, one env, its AGV driven into the wall ahead for 60 decisions: each
    /// decision's reward, and the contacts it began.
    fn into_the_wall(collision_extra: f32) -> Vec<(f32, u32)> {
        let scene = Arc::new(Scene::load(Path::new("scenes/small.ron")).expect("small scene"));
        let mut envs = WarehouseEnvs::new(scene, 1, 3, 5);
        envs.collision_extra = collision_extra;
        let mut before = 0;
        (0..60)
            .map(|_| {
                let outcome = envs.step(&[1.0, 0.3, 0.0]).remove(0);
                let now = envs.vec_env.env(0).episodes()[0].collisions;
                let begun = now - before;
                before = now;
                (outcome.reward, begun)
            })
            .collect()
    }

    #[test]
    fn a_collision_weight_charges_each_contact_again_in_the_decision_it_begins() {
        let plain = into_the_wall(0.0);
        let weighted = into_the_wall(-60.0);
        let contacts: u32 = plain.iter().map(|(_, n)| n).sum();
        assert!(contacts > 0, "the AGV never reached the wall");
        for ((r, n), (w, m)) in plain.iter().zip(&weighted) {
            assert_eq!(n, m, "the same run");
            assert!(
                (w - (r - 60.0 * *n as f32)).abs() < 1e-4,
                "{w} vs {r} with {n} contacts"
            );
        }
    }
}
