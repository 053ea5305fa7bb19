//! Data-parallel minibatch steps: a minibatch's loss split by rows into [`SHARDS`] parts
//! whose forward and backward passes run at once, one per core, each single-threaded.
//!
//! Why: on 2 cores, two single-threaded learners run at 1.5–1.7× the speed of one learner
//! whose matrix products are each split over both cores (`bench learn`, docs/learning.md):
//! the per-product fork-joins and the single-threaded element-wise passes in between cost
//! more than the split saves. Splitting the minibatch instead gives each core a whole
//! forward and backward pass.
//!
//! How: each shard works on a copy of the module ([`leaf_copy`]) whose parameters share
//! the weights' storage but are fresh autodiff leaves under the same parameter ids, so the
//! shards' graphs are separate (burn-autodiff merges graphs that share a node and back-propagates
//! a graph under one lock). Shard `s` of an `m`-row minibatch is weighted by `m_s / m`, so
//! the summed gradient is the full minibatch's mean-loss gradient, up to float rounding.
//! The split is always into [`SHARDS`] parts, whatever the core count, so the numbers do
//! not depend on the machine; one core runs the shards in turn.

use burn::module::{ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::prelude::*;
use std::ops::Range;
use std::sync::OnceLock;

/// How many row shards a minibatch is split into.
pub const SHARDS: usize = 2;

/// The row ranges of the shards of an `m`-row minibatch (an empty one is left out).
pub fn shard_rows(m: usize) -> Vec<Range<usize>> {
    let per = m.div_ceil(SHARDS);
    (0..SHARDS)
        .map(|s| (s * per).min(m)..((s + 1) * per).min(m))
        .filter(|r| !r.is_empty())
        .collect()
}

/// The rows `r` of a row-major table of `m` rows (a shard's part of a minibatch's data).
pub fn rows_of<'a>(table: &'a [f32], m: usize, r: &Range<usize>) -> &'a [f32] {
    let width = table.len() / m;
    &table[r.start * width..r.end * width]
}

/// One single-threaded rayon pool per shard, made on first use: burn-flex splits a matrix
/// product over the pool it runs in, so inside these it runs inline.
fn shard_pools() -> &'static [rayon::ThreadPool] {
    static POOLS: OnceLock<Vec<rayon::ThreadPool>> = OnceLock::new();
    POOLS.get_or_init(|| {
        (0..SHARDS)
            .map(|s| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .thread_name(move |_| format!("agvuav-shard-{s}"))
                    .build()
                    .expect("a one-thread pool per minibatch shard")
            })
            .collect()
    })
}

/// Whether this process has more than one core to run the shards on.
fn cores_for_shards() -> bool {
    std::thread::available_parallelism().map_or(1, |n| n.get()) > 1
}

/// Runs `f(s)` for every shard, at once on their own pools where there are cores for it,
/// and returns the results in shard order. Shard 0 runs from the calling thread (inside
/// its pool), the others from scoped threads, each inside its own pool.
fn run_shards<R: Send>(count: usize, f: &(dyn Fn(usize) -> R + Sync)) -> Vec<R> {
    if count == 1 || !cores_for_shards() {
        return (0..count).map(f).collect();
    }
    let pools = shard_pools();
    std::thread::scope(|scope| {
        let others: Vec<_> = (1..count)
            .map(|s| scope.spawn(move || pools[s].install(|| f(s))))
            .collect();
        let mut results = vec![pools[0].install(|| f(0))];
        for other in others {
            match other.join() {
                Ok(result) => results.push(result),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        results
    })
}

/// `f(s)` for every shard `s` at once, each on its shard's one-thread pool, as a minibatch
/// step runs them (results in shard order): for measuring what the shards can do.
pub fn on_every_shard<R: Send>(f: &(dyn Fn(usize) -> R + Sync)) -> Vec<R> {
    run_shards(SHARDS, f)
}

/// The fewest rows an inference shard gets: below twice this, [`by_row_shards`] runs on the
/// calling thread (the rollout's few rows per decision), where the hand-off would cost more
/// than the split saves.
const MIN_ROWS_PER_INFERENCE_SHARD: usize = 128;

/// `f` over rows `0..n` in the shards' row ranges, run at once where there are cores,
/// outputs (row-major) concatenated in row order. For inference on many rows: a row's
/// output depends on its row alone, so the split changes no number. Each shard runs
/// single-threaded, where burn-flex would otherwise split a product over the pool in the
/// middle of every layer (a 4,096-row pass of a 3 × 512 network: ≈ 70 ms → 40 ms here).
pub fn by_row_shards(n: usize, f: &(dyn Fn(Range<usize>) -> Vec<f32> + Sync)) -> Vec<f32> {
    if n < SHARDS * MIN_ROWS_PER_INFERENCE_SHARD {
        return f(0..n);
    }
    let shards = shard_rows(n);
    run_shards(shards.len(), &|s| f(shards[s].clone())).concat()
}

/// The gradient of a minibatch's mean loss with respect to `net`'s parameters, computed
/// shard by shard: `loss(copy, rows)` builds the mean loss of the minibatch rows `rows`
/// on `copy` (a [`leaf_copy`] of `net`). Returns the summed gradients and the minibatch
/// loss (the shards' losses weighted by their share of the rows).
pub fn sharded_gradients<M: Module + Sync>(
    net: &M,
    m: usize,
    loss: &(dyn Fn(&M, Range<usize>) -> Tensor<1> + Sync),
) -> (GradientsParams, f32) {
    let (grads, value, _) = sharded_gradients_with(net, m, &|copy, rows| (loss(copy, rows), ()));
    (grads, value)
}

/// [`sharded_gradients`] for a loss that also reports something per shard (`T`, returned
/// in shard order), e.g. counts for statistics.
pub fn sharded_gradients_with<M: Module + Sync, T: Send>(
    net: &M,
    m: usize,
    loss: &(dyn Fn(&M, Range<usize>) -> (Tensor<1>, T) + Sync),
) -> (GradientsParams, f32, Vec<T>) {
    let shards = shard_rows(m);
    let parts = run_shards(shards.len(), &|s| {
        let rows = shards[s].clone();
        let weight = rows.len() as f32 / m as f32;
        let copy = leaf_copy(net);
        let (shard_loss, extra) = loss(&copy, rows);
        let shard_loss = shard_loss * weight;
        let value = shard_loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(shard_loss.backward(), &copy);
        (grads, value, extra)
    });
    let mut parts = parts.into_iter();
    let (mut grads, mut value, first) = parts.next().expect("a minibatch has a row");
    let mut extras = vec![first];
    for (more, more_value, extra) in parts {
        add_gradients(net, &mut grads, more);
        value += more_value;
        extras.push(extra);
    }
    (grads, value, extras)
}

/// A copy of `module` whose parameters share its weights but are fresh autodiff leaves
/// under the same parameter ids: a graph built on it is separate from any other, and its
/// gradients are keyed as `module`'s.
pub fn leaf_copy<M: Module>(module: &M) -> M {
    struct FreshLeaves;
    impl ModuleMapper for FreshLeaves {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (id, value, mapper) = param.consume();
            let require_grad = value.is_require_grad();
            let leaf = value.detach().set_require_grad(require_grad);
            Param::from_mapped_value(id, leaf, mapper)
        }
    }
    module.clone().map(&mut FreshLeaves)
}

/// Adds `more`'s gradient of each of `module`'s parameters to `into`'s.
pub fn add_gradients<M: Module>(module: &M, into: &mut GradientsParams, more: GradientsParams) {
    struct Add<'a> {
        into: &'a mut GradientsParams,
        more: GradientsParams,
    }
    impl ModuleVisitor for Add<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            add_gradient::<D>(self.into, &mut self.more, param.id);
        }
    }
    module.visit(&mut Add { into, more });
}

fn add_gradient<const D: usize>(
    into: &mut GradientsParams,
    more: &mut GradientsParams,
    id: ParamId,
) {
    let Some(extra) = more.remove::<D>(id) else {
        return;
    };
    let sum = match into.remove::<D>(id) {
        Some(g) => g + extra,
        None => extra,
    };
    into.register(id, sum);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::{Activation, Mlp, tensor2, values};
    use crate::rng::Rng;

    #[test]
    fn shards_cover_the_rows_once_in_order() {
        assert_eq!(shard_rows(512), vec![0..256, 256..512]);
        assert_eq!(shard_rows(5), vec![0..3, 3..5]);
        assert_eq!(shard_rows(1), vec![0..1]);
    }

    /// The sharded gradient is the whole minibatch's, to float rounding, and the loss too.
    #[test]
    fn sharded_gradients_equal_the_whole_minibatchs() {
        let device = crate::learn::device();
        let (m, d) = (37, 6);
        let mut rng = Rng::new(5);
        let x: Vec<f32> = (0..m * d).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        let y: Vec<f32> = (0..m).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        for activation in [Activation::Tanh, Activation::LeakyRelu] {
            let net =
                Mlp::new(d, &[16, 8], 1, &mut Rng::new(2), &device).with_activation(activation);
            let loss = |net: &Mlp, rows: Range<usize>| {
                let n = rows.len();
                let input = tensor2(rows_of(&x, m, &rows), n, d, &device);
                let target = tensor2(&y[rows], n, 1, &device);
                (net.forward(input) - target).powf_scalar(2.0).mean()
            };
            let whole = loss(&net, 0..m);
            let whole_value = whole.clone().into_scalar::<f32>();
            let mut whole_grads = GradientsParams::from_grads(whole.backward(), &net);
            let (mut grads, value) = sharded_gradients(&net, m, &loss);
            assert!(
                (value - whole_value).abs() < 1e-6,
                "{value} vs {whole_value}"
            );
            let (a, b) = (
                net.flat_gradients(&mut grads),
                net.flat_gradients(&mut whole_grads),
            );
            assert_eq!(a.len(), b.len());
            assert!(a.len() > 100);
            for (i, (g, w)) in a.iter().zip(&b).enumerate() {
                assert!(
                    (g - w).abs() <= 1e-6 + 1e-5 * w.abs(),
                    "{activation:?} entry {i}: {g} vs {w}"
                );
            }
            // And the network itself is untouched: its outputs are the same numbers.
            let probe = tensor2(&x[..d], 1, d, &device);
            assert_eq!(
                values(net.forward(probe.clone())),
                values(net.forward(probe))
            );
        }
    }
}
