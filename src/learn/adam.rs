//! Adam in one pass per parameter tensor: burn's `Adam` formula for formula (the same f32
//! operations in the same order, so the same numbers), and burn's `AdamState` as its state
//! (so checkpoints keep their format), but the moments and the parameter are updated in
//! place in one loop over the elements, split over the rayon pool it runs in.
//!
//! Why: burn's Adam is about a dozen element-wise tensor operations per parameter tensor,
//! each a pass over memory (with an allocation where the buffer is shared), and it runs on
//! the calling thread between minibatch steps while the shard threads wait: ≈ 8 % of a
//! 3 × 512 fit's wall time (docs/learning.md).

use super::fused::dense;
use agvuav_kernels::AdamStep;
use burn::backend::{BackendTensor, DispatchAutodiffContext, DispatchTensor, DispatchTensorKind};
use burn::optim::{Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate};
use burn::optim::{ModuleOptimizer, Optimizer};
use burn::prelude::*;
use burn_flex::FlexTensor;
use rayon::prelude::*;

/// burn's `AdamConfig` defaults: β₁, β₂, ε.
const BETA_1: f32 = 0.9;
const BETA_2: f32 = 0.999;
const EPSILON: f32 = 1e-5;

/// The learner's optimizer: Adam with burn's defaults, in one pass per tensor.
pub fn adam() -> ModuleOptimizer {
    ModuleOptimizer::from(FusedAdam {
        reference: AdamConfig::new().build(),
    })
}

/// See the module docs. `reference` takes the steps the fused loop does not (the first,
/// which creates the state, and any tensor not on the flex backend).
#[derive(Clone)]
struct FusedAdam {
    reference: Adam,
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let Some(state) = state else {
            return self.reference.step(lr, tensor, grad, None);
        };
        let momentum = state.momentum;
        if momentum.max_moment_2.is_some() {
            // AMSGrad: not ours to fuse.
            return self
                .reference
                .step(lr, tensor, grad, Some(AdamState::new(momentum)));
        }
        let parts = (
            flex(tensor.clone()),
            flex(grad.clone()),
            flex(momentum.moment_1.clone()),
            flex(momentum.moment_2.clone()),
        );
        let (Some((param, context)), Some((g, _)), Some((m, _)), Some((v, _))) = parts else {
            return self
                .reference
                .step(lr, tensor, grad, Some(AdamState::new(momentum)));
        };
        // Only the flex tensors hold the buffers now, so they are updated in place.
        drop((tensor, grad, momentum.moment_1, momentum.moment_2));
        let time = momentum.time + 1;
        let (param, m, v) = fused_step(lr, time, param, g, m, v);
        #[cfg(test)]
        FUSED_STEPS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let (m, v) = (tensor_of(m, context), tensor_of(v, context));
        let state = AdamState::new(AdaptiveMomentumState::new(time, m, v));
        (tensor_of(param, context), Some(state))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        <Adam as Optimizer>::to_device(state, device)
    }
}

/// One Adam step in place: `m ← β₁m + (1 − β₁)g`, `v ← β₂v + (1 − β₂)g²`,
/// `θ ← θ − lr · (m·f) / (√v + ε·√(1 − β₂ᵗ))` with `f = √(1 − β₂ᵗ) / (1 − β₁ᵗ)`, each
/// in burn's operation order.
fn fused_step(
    lr: LearningRate,
    time: usize,
    param: FlexTensor,
    grad: FlexTensor,
    m: FlexTensor,
    v: FlexTensor,
) -> (FlexTensor, FlexTensor, FlexTensor) {
    let t = time as i32;
    let bias_correction2_sqrt = (1.0 - BETA_2.powi(t)).sqrt();
    let combined_factor = bias_correction2_sqrt / (1.0 - BETA_1.powi(t));
    let epsilon = EPSILON * bias_correction2_sqrt;
    let step = AdamStep {
        beta_1: BETA_1,
        beta_2: BETA_2,
        learning_rate: lr as f32,
        combined_factor,
        epsilon,
    };
    let (mut param, grad, mut m, mut v) = (dense(param), dense(grad), dense(m), dense(v));
    {
        let g = grad.storage::<f32>();
        let (p, m, v) = (
            param.storage_mut::<f32>(),
            m.storage_mut::<f32>(),
            v.storage_mut::<f32>(),
        );
        // Contiguous, and (checked here) storage of exactly the elements, all four alike.
        assert!(p.len() == g.len() && m.len() == g.len() && v.len() == g.len());
        const CHUNK: usize = 1 << 14;
        p.par_chunks_mut(CHUNK)
            .zip(m.par_chunks_mut(CHUNK))
            .zip(v.par_chunks_mut(CHUNK))
            .zip(g.par_chunks(CHUNK))
            .for_each(|(((p, m), v), g)| step.apply(p, m, v, g));
    }
    (param, m, v)
}

/// The flex tensor inside a plain (non-autodiff) f32 tensor, with its autodiff context, if
/// that is what it is.
fn flex<const D: usize>(t: Tensor<D>) -> Option<(FlexTensor, DispatchAutodiffContext)> {
    let dispatch = t.into_dispatch();
    match dispatch.kind {
        DispatchTensorKind::Flex(BackendTensor::Float(f))
            if f.dtype() == burn::tensor::DType::F32 =>
        {
            Some((f, dispatch.autodiff))
        }
        _ => None,
    }
}

fn tensor_of<const D: usize>(f: FlexTensor, autodiff: DispatchAutodiffContext) -> Tensor<D> {
    Tensor::from_dispatch(DispatchTensor {
        kind: DispatchTensorKind::Flex(BackendTensor::Float(f)),
        autodiff,
    })
}

/// Steps the fused loop took (tests check the fused path is the one they measure).
#[cfg(test)]
static FUSED_STEPS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::{Mlp, tensor2, values};
    use crate::rng::Rng;
    use burn::optim::GradientsParams;

    /// Several steps of the fused Adam give burn's Adam's parameters, bit for bit.
    #[test]
    fn fused_adam_takes_burns_adam_steps_exactly() {
        let device = crate::learn::device();
        let (m, d) = (16, 5);
        let mut rng = Rng::new(8);
        let x: Vec<f32> = (0..m * d).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        let y: Vec<f32> = (0..m).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        let train = |mut optim: ModuleOptimizer| {
            let mut net = Mlp::new(d, &[8, 8], 1, &mut Rng::new(1), &device);
            for _ in 0..4 {
                let loss = (net.forward(tensor2(&x, m, d, &device)) - tensor2(&y, m, 1, &device))
                    .powf_scalar(2.0)
                    .mean();
                let grads = GradientsParams::from_grads(loss.backward(), &net);
                net = optim.step(3e-2, net, grads);
            }
            values(net.forward(tensor2(&x, m, d, &device)))
        };
        let before = FUSED_STEPS.load(std::sync::atomic::Ordering::Relaxed);
        let fused = train(adam());
        // 4 steps of 6 tensors, the first of each made by burn's Adam (it creates the state).
        assert!(FUSED_STEPS.load(std::sync::atomic::Ordering::Relaxed) - before >= 18);
        let reference = train(AdamConfig::new().init());
        assert_eq!(fused.len(), m);
        for (a, b) in fused.iter().zip(&reference) {
            assert_eq!(a.to_bits(), b.to_bits(), "{fused:?} vs {reference:?}");
        }
    }
}
