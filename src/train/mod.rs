//! `agvuav train`, `agvuav eval`: the warehouse as [`Envs`] for the shared trainer, the
//! training loop with checkpoints (every K iterations, at the end and on Ctrl-C), exact
//! resume, a progress line and the Rerun series; and the headless evaluation of a
//! checkpoint (or of a random policy, the baseline).
//!
//! A checkpoint folder (`<out>/checkpoint`) holds `meta.ron` (format, model, observation
//! layout, sizes, the config), `trainer.ron` (iteration, steps, normalisation, RNG), the
//! networks and optimizer states (`*.bpk`), PPO-CMA's history and `envs.bin` (each env's
//! unfinished episode, replayed on resume). It is written to `checkpoint.partial` and then
//! renamed, so an interrupted write never leaves a half checkpoint behind. With
//! `keep_best` the run folder also holds `validation.jsonl` and `best/`, the policy of the
//! best validation evaluation ([`keep_best`]).

mod demos;
mod envs;
mod eval;
pub mod keep_best;
mod run;

pub use demos::{load_demo_starts, load_expert, load_experts, load_experts_limited};
pub use envs::*;
pub use eval::*;
pub use run::*;
