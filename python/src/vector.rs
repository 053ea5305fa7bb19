//! `RawVectorEnv`: N envs stepped in parallel on rayon's pool with the GIL released,
//! writing straight into NumPy arrays the caller owns (no copy on the way out), with
//! gymnasium 1.x's two autoreset modes:
//! - next-step (gymnasium's default): the step that ends an episode returns its last
//!   observation; the env's next step ignores its action and returns the reset;
//! - same-step: the ending step resets at once, returns the new episode's first
//!   observation, and the last one goes to `final_obs`.
//!
//! An env that started a new episode in a call is marked in `reset_mask`, with the
//! episode's seed in `episode_seeds`; its info is the reset's, as in gymnasium.
//!
//! Env `i` draws its episodes from the stream `derive_seed(seed, i)`, episode `k` from
//! `derive_seed(derive_seed(seed, i), k)`, as the trainer's `VecEnv` does; with demo starts,
//! the episode seed also picks whether and where in the demos the episode starts, as there.
//! The path shaping is added after the parallel step, serially (its cost fields are one
//! cache for the whole vector).

use crate::env::{INFO_KEYS, checked_action, checked_period, info_values};
use crate::options::{DemoStartOption, path_shaping, reset_env};
use crate::scene::{layout_lists, resolve};
use agvuav::rng::derive_seed;
use agvuav::shaping::PathShaping;
use agvuav::sim::env::Env;
use agvuav::sim::{Action, action_from};
use numpy::prelude::*;
use numpy::{PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use rayon::prelude::*;

struct Slot {
    env: Env,
    stream: u64,
    episodes: u64,
    /// Next-step mode: the last step ended the episode; the next step resets.
    needs_reset: bool,
}

impl Slot {
    /// Resets into the stream's next episode (from a demo state for the share `starts`
    /// picks); its seed, and whether it started from the demo.
    fn start_next_episode(&mut self, starts: Option<&DemoStartOption>) -> (u64, bool) {
        let seed = derive_seed(self.stream, self.episodes);
        self.episodes += 1;
        let demo = reset_env(starts, &mut self.env, seed);
        self.needs_reset = false;
        (seed, demo.is_some())
    }
}

/// What a step leaves for the arrays that are not written in parallel.
#[derive(Clone, Copy, Default)]
struct Outcome {
    reward: f32,
    terminated: bool,
    truncated: bool,
    /// The env started a new episode in this call (from `episode_seed`), from a demo state
    /// when `from_demo`.
    reset: bool,
    episode_seed: u64,
    from_demo: bool,
    info: [f64; INFO_KEYS.len()],
}

/// The vector's output arrays, a dict the Python side allocates once.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct Buffers<'py> {
    obs: PyReadwriteArray2<'py, f32>,
    rewards: PyReadwriteArray1<'py, f64>,
    terminated: PyReadwriteArray1<'py, bool>,
    truncated: PyReadwriteArray1<'py, bool>,
    info: PyReadwriteArray2<'py, f64>,
    final_obs: PyReadwriteArray2<'py, f32>,
    reset_mask: PyReadwriteArray1<'py, bool>,
    episode_seeds: PyReadwriteArray1<'py, u64>,
    demo_start: PyReadwriteArray1<'py, bool>,
    shaping: PyReadwriteArray1<'py, f64>,
}

#[pyclass(module = "agvuav._agvuav")]
pub struct RawVectorEnv {
    slots: Vec<Slot>,
    obs_len: usize,
    period: u32,
    same_step: bool,
    started: bool,
    starts: Option<DemoStartOption>,
    shaping: Option<PathShaping>,
    /// The observations the last call returned, which the shaping's potential reads.
    last_obs: Vec<f32>,
}

fn shape_error(name: &str, want: &[usize], got: &[usize]) -> PyErr {
    PyValueError::new_err(format!("{name} must have shape {want:?}, got {got:?}"))
}

fn contiguous<'a, T>(
    slice: Result<&'a mut [T], numpy::AsSliceError>,
    name: &str,
) -> PyResult<&'a mut [T]> {
    slice.map_err(|_| PyValueError::new_err(format!("{name} must be a C-contiguous array")))
}

#[pymethods]
impl RawVectorEnv {
    /// `demo_starts`, `demo_share`, `shaping` and `gamma` as `RawEnv`'s.
    #[new]
    #[pyo3(signature = (scene, num_envs, decision_period = 1, autoreset = "next_step", demo_starts = None, demo_share = 0.5, shaping = 0.0, gamma = 0.99))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scene: &str,
        num_envs: usize,
        decision_period: u32,
        autoreset: &str,
        demo_starts: Option<Vec<String>>,
        demo_share: f32,
        shaping: f32,
        gamma: f32,
    ) -> PyResult<Self> {
        let period = checked_period(decision_period)?;
        if num_envs == 0 || num_envs > 4096 {
            return Err(PyValueError::new_err(format!(
                "num_envs must be in 1..=4096, got {num_envs}"
            )));
        }
        let same_step = match autoreset {
            "next_step" => false,
            "same_step" => true,
            other => {
                return Err(PyValueError::new_err(format!(
                    "autoreset must be \"next_step\" or \"same_step\", got {other:?}"
                )));
            }
        };
        let scene = resolve(scene)?;
        crate::scene::single_coalition(&scene)?;
        let envs: Vec<Env> = py.detach(|| {
            (0..num_envs)
                .into_par_iter()
                .map(|_| Env::new(scene.clone()))
                .collect()
        });
        let obs_len = envs[0].layout().len();
        let starts = demo_starts
            .map(|paths| DemoStartOption::load(&paths, demo_share, envs[0].layout()))
            .transpose()?;
        let shaping = path_shaping(&scene, envs[0].layout(), shaping, gamma, num_envs)?;
        let slots = envs
            .into_iter()
            .map(|env| Slot {
                env,
                stream: 0,
                episodes: 0,
                needs_reset: false,
            })
            .collect();
        Ok(RawVectorEnv {
            slots,
            obs_len,
            period,
            same_step,
            started: false,
            starts,
            shaping,
            last_obs: vec![0.0; num_envs * obs_len],
        })
    }

    /// The share of new episodes that starts from the demo states (`None` without them).
    #[getter]
    fn demo_share(&self) -> Option<f32> {
        self.starts.as_ref().map(DemoStartOption::share)
    }

    /// From the next episode on, a `share` of episodes starts from the demo states.
    fn set_demo_share(&mut self, share: f32) -> PyResult<()> {
        DemoStartOption::set_share_of(self.starts.as_mut(), share, "vector")
    }

    fn layout(&self) -> (Vec<String>, Vec<f32>, Vec<f32>) {
        layout_lists(self.slots[0].env.layout())
    }

    /// The action's entries, in order (see `RawEnv.action_names`).
    #[getter]
    fn action_names(&self) -> Vec<String> {
        let names = self.slots[0].env.scene().action_names();
        names.iter().map(|n| n.to_string()).collect()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    #[getter]
    fn decision_period(&self) -> u32 {
        self.period
    }

    #[getter]
    fn max_episode_steps(&self) -> u32 {
        self.slots[0].env.scene().episode.max_steps
    }

    /// Starts an episode in every env. With `seed`, env `i`'s stream restarts from
    /// `derive_seed(seed, i)`; with `seeds` (one per env), from `seeds[i]` itself; with
    /// neither, every env goes on with its stream. Returns, per env, whether its episode
    /// starts from a demo state.
    #[pyo3(signature = (obs, episode_seeds, seed = None, seeds = None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut episode_seeds: PyReadwriteArray1<'_, u64>,
        seed: Option<u64>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<Vec<bool>> {
        let (n, len) = (self.slots.len(), self.obs_len);
        if obs.shape() != [n, len] {
            return Err(shape_error("obs", &[n, len], obs.shape()));
        }
        if episode_seeds.shape() != [n] {
            return Err(shape_error("episode_seeds", &[n], episode_seeds.shape()));
        }
        let out = contiguous(obs.as_slice_mut(), "obs")?;
        let seeds_out = contiguous(episode_seeds.as_slice_mut(), "episode_seeds")?;
        let streams: Option<Vec<u64>> = match (seed, seeds) {
            (Some(_), Some(_)) => {
                return Err(PyValueError::new_err("give seed or seeds, not both"));
            }
            (Some(seed), None) => Some((0..n as u64).map(|i| derive_seed(seed, i)).collect()),
            (None, Some(seeds)) if seeds.len() != n => {
                return Err(PyValueError::new_err(format!(
                    "seeds must hold one seed per env ({n}), got {}",
                    seeds.len()
                )));
            }
            (None, seeds) => seeds,
        };
        if let Some(streams) = streams {
            for (slot, stream) in self.slots.iter_mut().zip(streams) {
                slot.stream = stream;
                slot.episodes = 0;
            }
        }
        let (slots, starts) = (&mut self.slots, self.starts.as_ref());
        let mut from_demo = vec![false; n];
        py.detach(|| {
            slots
                .par_iter_mut()
                .zip(out.par_chunks_mut(len))
                .zip(seeds_out.par_iter_mut())
                .zip(from_demo.par_iter_mut())
                .for_each(|(((slot, row), seed_out), demo)| {
                    (*seed_out, *demo) = slot.start_next_episode(starts);
                    row.copy_from_slice(slot.env.observation());
                })
        });
        self.last_obs.copy_from_slice(out);
        self.started = true;
        Ok(from_demo)
    }

    /// Steps env `i` with row `i` of `actions` (shape `(num_envs, 3)`), in parallel,
    /// writing every output into `buffers`.
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        mut buffers: Buffers<'_>,
    ) -> PyResult<()> {
        let (n, len) = (self.slots.len(), self.obs_len);
        if !self.started {
            return Err(PyRuntimeError::new_err("call reset() before step()"));
        }
        let names = self.slots[0].env.scene().action_names();
        let k = names.len();
        if actions.shape() != [n, k] {
            return Err(shape_error("actions", &[n, k], actions.shape()));
        }
        let rows = actions
            .as_slice()
            .map_err(|_| PyValueError::new_err("actions must be a C-contiguous array"))?;
        if let Some(bad) = rows.iter().position(|v| !v.is_finite()) {
            let i = bad / k;
            checked_action(&rows[i * k..(i + 1) * k], names, &format!("action {i}"))?;
        }
        let actions: Vec<Action> = rows.chunks_exact(k).map(action_from).collect();
        check_buffers(&buffers, n, len)?;
        let obs = contiguous(buffers.obs.as_slice_mut(), "obs")?;
        let final_obs = contiguous(buffers.final_obs.as_slice_mut(), "final_obs")?;
        let (slots, period, same_step) = (&mut self.slots, self.period, self.same_step);
        let mut outcomes = vec![Outcome::default(); n];
        let starts = self.starts.as_ref();
        py.detach(|| {
            let work = Work {
                slots,
                obs,
                final_obs,
                actions: &actions,
                outcomes: &mut outcomes,
                starts,
            };
            work.run(len, period, same_step)
        });
        let shaped = match self.shaping.as_mut() {
            Some(shaping) => py
                .detach(|| shaped_rewards(shaping, &self.last_obs, obs, final_obs, &outcomes, len)),
            None => vec![0.0; n],
        };
        self.last_obs.copy_from_slice(obs);
        scatter(&outcomes, &shaped, &mut buffers)
    }
}

fn check_buffers(b: &Buffers<'_>, n: usize, len: usize) -> PyResult<()> {
    let want2 = [
        ("obs", b.obs.shape(), len),
        ("final_obs", b.final_obs.shape(), len),
    ];
    for (name, shape, width) in want2 {
        if shape != [n, width] {
            return Err(shape_error(name, &[n, width], shape));
        }
    }
    if b.info.shape() != [n, INFO_KEYS.len()] {
        return Err(shape_error("info", &[n, INFO_KEYS.len()], b.info.shape()));
    }
    let want1 = [
        ("rewards", b.rewards.shape()),
        ("terminated", b.terminated.shape()),
        ("truncated", b.truncated.shape()),
        ("reset_mask", b.reset_mask.shape()),
        ("episode_seeds", b.episode_seeds.shape()),
        ("demo_start", b.demo_start.shape()),
        ("shaping", b.shaping.shape()),
    ];
    for (name, shape) in want1 {
        if shape != [n] {
            return Err(shape_error(name, &[n], shape));
        }
    }
    Ok(())
}

/// One call's envs and their rows of every buffer.
struct Work<'a> {
    slots: &'a mut [Slot],
    obs: &'a mut [f32],
    final_obs: &'a mut [f32],
    actions: &'a [Action],
    outcomes: &'a mut [Outcome],
    starts: Option<&'a DemoStartOption>,
}

impl Work<'_> {
    /// Steps every env, split in one contiguous share per core. The calling thread (Python's)
    /// steps the first share itself while [`helpers`] (one thread per other core) step the
    /// rest: one hand-off per call, and never more busy threads than cores.
    fn run(self, len: usize, period: u32, same_step: bool) {
        let starts = self.starts;
        let pool = helpers();
        let shares = (pool.current_num_threads() + 1).clamp(1, self.slots.len());
        let per = self.slots.len().div_ceil(shares);
        let mut parts = self
            .slots
            .chunks_mut(per)
            .zip(self.obs.chunks_mut(per * len))
            .zip(self.final_obs.chunks_mut(per * len))
            .zip(self.actions.chunks(per))
            .zip(self.outcomes.chunks_mut(per));
        let step_share = |((((slots, obs), final_obs), actions), outcomes): Share<'_>| {
            for (i, slot) in slots.iter_mut().enumerate() {
                let rows = i * len..(i + 1) * len;
                outcomes[i] = step_slot(
                    slot,
                    Step {
                        action: actions[i],
                        period,
                        same_step,
                        starts,
                    },
                    &mut obs[rows.clone()],
                    &mut final_obs[rows],
                );
            }
        };
        let first = parts.next();
        pool.in_place_scope(|scope| {
            for part in parts {
                scope.spawn(move |_| step_share(part));
            }
            if let Some(part) = first {
                step_share(part);
            }
        });
    }
}

/// The threads that step a vector's envs beside the caller: one per core but one.
fn helpers() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        rayon::ThreadPoolBuilder::new()
            .num_threads(cores.saturating_sub(1).max(1))
            .thread_name(|i| format!("agvuav-env-{i}"))
            .build()
            .expect("a thread pool for the vector env")
    })
}

type Share<'a> = (
    (
        ((&'a mut [Slot], &'a mut [f32]), &'a mut [f32]),
        &'a [Action],
    ),
    &'a mut [Outcome],
);

/// What one env's step is asked to do.
#[derive(Clone, Copy)]
struct Step<'a> {
    action: Action,
    period: u32,
    same_step: bool,
    starts: Option<&'a DemoStartOption>,
}

/// One env's step under the vector's autoreset mode.
fn step_slot(slot: &mut Slot, step: Step<'_>, row: &mut [f32], final_row: &mut [f32]) -> Outcome {
    let Step {
        action,
        period,
        same_step,
        starts,
    } = step;
    if slot.needs_reset {
        let (episode_seed, from_demo) = slot.start_next_episode(starts);
        row.copy_from_slice(slot.env.observation());
        // Reward 0, not done, and the step's info is the reset's.
        return Outcome {
            reset: true,
            episode_seed,
            from_demo,
            ..Outcome::default()
        };
    }
    let (t, taken) = slot.env.step_held(action, period);
    let done = t.terminated || t.truncated;
    let mut outcome = Outcome {
        reward: t.reward,
        terminated: t.terminated,
        truncated: t.truncated,
        info: info_values(&t, taken),
        ..Outcome::default()
    };
    if done && same_step {
        final_row.copy_from_slice(slot.env.observation());
        (outcome.episode_seed, outcome.from_demo) = slot.start_next_episode(starts);
        outcome.reset = true;
    } else if done {
        slot.needs_reset = true;
    }
    row.copy_from_slice(slot.env.observation());
    outcome
}

/// The path shaping of each env's step, `F = γΦ(s′) − Φ(s)` from the observations the
/// last call returned (`before`) to this step's: 0 for an env whose call was its reset
/// (next-step mode), `Φ(s′) = 0` for a terminated episode, and a truncated one's last
/// observation (in `final_obs` in same-step mode, else in `obs`).
fn shaped_rewards(
    shaping: &mut PathShaping,
    before: &[f32],
    obs: &[f32],
    final_obs: &[f32],
    outcomes: &[Outcome],
    len: usize,
) -> Vec<f32> {
    outcomes
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let rows = i * len..(i + 1) * len;
            let done = o.terminated || o.truncated;
            if o.reset && !done {
                return 0.0;
            }
            let after = if o.terminated {
                None
            } else if done && o.reset {
                Some(&final_obs[rows.clone()])
            } else {
                Some(&obs[rows.clone()])
            };
            shaping.reward(i, &before[rows], after)
        })
        .collect()
}

/// Writes the per-env scalars and info rows of `outcomes` (their rewards plus `shaped`)
/// into the buffers.
fn scatter(outcomes: &[Outcome], shaped: &[f32], b: &mut Buffers<'_>) -> PyResult<()> {
    let rewards = contiguous(b.rewards.as_slice_mut(), "rewards")?;
    for ((r, o), f) in rewards.iter_mut().zip(outcomes).zip(shaped) {
        *r = f64::from(o.reward + f);
    }
    let shaping = contiguous(b.shaping.as_slice_mut(), "shaping")?;
    for (r, f) in shaping.iter_mut().zip(shaped) {
        *r = f64::from(*f);
    }
    let demo_start = contiguous(b.demo_start.as_slice_mut(), "demo_start")?;
    for (r, o) in demo_start.iter_mut().zip(outcomes) {
        *r = o.from_demo;
    }
    let terminated = contiguous(b.terminated.as_slice_mut(), "terminated")?;
    for (r, o) in terminated.iter_mut().zip(outcomes) {
        *r = o.terminated;
    }
    let truncated = contiguous(b.truncated.as_slice_mut(), "truncated")?;
    for (r, o) in truncated.iter_mut().zip(outcomes) {
        *r = o.truncated;
    }
    let reset_mask = contiguous(b.reset_mask.as_slice_mut(), "reset_mask")?;
    for (r, o) in reset_mask.iter_mut().zip(outcomes) {
        *r = o.reset;
    }
    let episode_seeds = contiguous(b.episode_seeds.as_slice_mut(), "episode_seeds")?;
    for (r, o) in episode_seeds.iter_mut().zip(outcomes) {
        *r = o.episode_seed;
    }
    let info = contiguous(b.info.as_slice_mut(), "info")?;
    for (row, o) in info.chunks_mut(INFO_KEYS.len()).zip(outcomes) {
        row.copy_from_slice(&o.info);
    }
    Ok(())
}
