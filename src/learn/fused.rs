//! A hidden layer's bias and nonlinearity in one pass: `f(y + b)` for the matrix product
//! `y = x·W`, with its backward in one pass too (`∂y = g ⊙ f′`, `∂b = Σ_rows ∂y`).
//!
//! Why: burn-autodiff has no leaky ReLU of its own (its default is a mask, a scaled copy and
//! a select, 27 % of an update here), so [`Activation::LeakyRelu`](super::nets::Activation)
//! was written as `0.9·relu(x) + 0.1·x`: with the bias, five element-wise passes forward and
//! five backward per hidden layer, where PyTorch runs one each. `tanh` was the bias pass,
//! burn-flex's `tanh` and, backward, autodiff's recomputation of `tanh` from the input and
//! four passes more.
//!
//! How: a burn backend extension (`#[backend_extension]`) with a hand-written autodiff
//! implementation. The forward pass is computed in place in the product's buffer where it
//! owns it; the backward pass keeps the layer's output (as PyTorch's saves it) and writes
//! the pre-activation gradient into the incoming gradient's buffer while it sums the bias
//! gradient over the rows. Both run on the shard's own thread (`learn::shards`).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, TensorMetadata, backend_extension};
use burn::prelude::*;
use burn_flex::{Flex, FlexTensor};

/// A hidden layer's nonlinearity, as the fused kernels name it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// `x` where `x > 0`, else `slope · x` (ppocma's `tf.nn.leaky_relu`, gradient likewise).
    LeakyRelu(f32),
    Tanh,
}

impl Kind {
    fn code(self) -> (bool, f32) {
        match self {
            Kind::LeakyRelu(slope) => (true, slope),
            Kind::Tanh => (false, 0.0),
        }
    }

    fn of_code(leaky: bool, slope: f32) -> Self {
        if leaky {
            Kind::LeakyRelu(slope)
        } else {
            Kind::Tanh
        }
    }
}

/// The backend operation: `f(y + bias)`, `bias` broadcast over the rows of `y`.
#[backend_extension(Flex, Autodiff)]
pub trait FusedBiasActivation: Backend {
    /// `leaky`: leaky ReLU with `slope`, else tanh (`slope` unused).
    fn bias_activation(
        y: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        leaky: bool,
        slope: f32,
    ) -> FloatTensor<Self>;
}

/// `f(y + bias)` on burn tensors: leaky ReLU with `slope` for negative inputs.
pub fn bias_leaky_relu(y: Tensor<2>, bias: Tensor<1>, slope: f32) -> Tensor<2> {
    apply(y, bias, Kind::LeakyRelu(slope))
}

/// `tanh(y + bias)` on burn tensors.
pub fn bias_tanh(y: Tensor<2>, bias: Tensor<1>) -> Tensor<2> {
    apply(y, bias, Kind::Tanh)
}

fn apply(y: Tensor<2>, bias: Tensor<1>, kind: Kind) -> Tensor<2> {
    let (leaky, slope) = kind.code();
    Tensor::from_dispatch(<Dispatch as FusedBiasActivation>::bias_activation(
        y.into_dispatch(),
        bias.into_dispatch(),
        leaky,
        slope,
    ))
}

impl FusedBiasActivation for Flex {
    fn bias_activation(y: FlexTensor, bias: FlexTensor, leaky: bool, slope: f32) -> FlexTensor {
        forward(y, &bias, Kind::of_code(leaky, slope))
    }
}

/// The backward step: the layer's output is its state (the derivative of both nonlinearities
/// is a function of the output, since both are monotone).
#[derive(Debug)]
struct BiasActivationBackward;

impl Backward<Flex, 2> for BiasActivationBackward {
    type State = (FlexTensor, bool, f32);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (output, leaky, slope) = ops.state;
        let grad = grads.consume::<Flex>(&ops.node);
        let [y_parent, bias_parent] = ops.parents;
        let (grad_y, grad_bias) = backward(&output, grad, Kind::of_code(leaky, slope));
        if let Some(node) = bias_parent {
            grads.register::<Flex>(node.id, grad_bias);
        }
        if let Some(node) = y_parent {
            grads.register::<Flex>(node.id, grad_y);
        }
    }
}

impl<C: CheckpointStrategy> FusedBiasActivation for Autodiff<Flex, C> {
    fn bias_activation(
        y: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        leaky: bool,
        slope: f32,
    ) -> FloatTensor<Self> {
        let kind = Kind::of_code(leaky, slope);
        let prep = BiasActivationBackward
            .prepare::<C>([y.node(), bias.node()])
            .compute_bound()
            .stateful();
        let bias = bias.into_primitive();
        let output = forward(y.into_primitive(), &bias, kind);
        match prep {
            OpsKind::Tracked(prep) => prep.finish((output.clone(), leaky, slope), output),
            OpsKind::UnTracked(prep) => prep.finish(output),
        }
    }
}

/// `t` as a contiguous f32 tensor whose storage is exactly its elements (a copy only where
/// it is a view): what the in-place loops here and in [`super::adam`] write through.
pub(super) fn dense(t: FlexTensor) -> FlexTensor {
    let n = t.shape().num_elements();
    match t.layout().contiguous_offsets() {
        Some((0, end)) if end == n && t.storage::<f32>().len() == n => t,
        _ => t.to_contiguous(),
    }
}

fn forward(y: FlexTensor, bias: &FlexTensor, kind: Kind) -> FlexTensor {
    let dims = y.shape().dims::<2>();
    let width = dims[1];
    assert_eq!(
        bias.shape().num_elements(),
        width,
        "one bias per output column"
    );
    let bias = dense(bias.clone());
    let bias = bias.storage::<f32>();
    let mut out = dense(y);
    // In place where the product's buffer is ours alone (copy-on-write otherwise).
    let values = out.storage_mut::<f32>();
    for row in values.chunks_exact_mut(width) {
        match kind {
            Kind::LeakyRelu(slope) => {
                for (v, b) in row.iter_mut().zip(bias) {
                    let x = *v + b;
                    *v = if x > 0.0 { x } else { slope * x };
                }
            }
            Kind::Tanh => {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v = (*v + b).tanh();
                }
            }
        }
    }
    out
}

/// The gradients of the product and of the bias, given the layer's output and the
/// gradient arriving at it.
fn backward(output: &FlexTensor, grad: FlexTensor, kind: Kind) -> (FlexTensor, FlexTensor) {
    let width = output.shape().dims::<2>()[1];
    let output = dense(output.clone());
    let output = output.storage::<f32>();
    let mut grad = dense(grad);
    assert_eq!(
        grad.shape().num_elements(),
        output.len(),
        "a gradient per output"
    );
    let mut bias = vec![0.0f32; width];
    let values = grad.storage_mut::<f32>();
    for (g_row, out_row) in values
        .chunks_exact_mut(width)
        .zip(output.chunks_exact(width))
    {
        match kind {
            Kind::LeakyRelu(slope) => {
                for ((g, out), sum) in g_row.iter_mut().zip(out_row).zip(bias.iter_mut()) {
                    *g = if *out > 0.0 { *g } else { slope * *g };
                    *sum += *g;
                }
            }
            Kind::Tanh => {
                for ((g, out), sum) in g_row.iter_mut().zip(out_row).zip(bias.iter_mut()) {
                    *g *= 1.0 - out * out;
                    *sum += *g;
                }
            }
        }
    }
    let bias = FlexTensor::from_data(TensorData::new(bias, [width]));
    (grad, bias)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::{tensor2, values};
    use crate::rng::Rng;
    use burn::tensor::activation::tanh;

    /// Against the unfused composition, forward and both gradients, for both kinds.
    #[test]
    fn the_fused_layer_equals_bias_then_activation_with_its_gradients() {
        let device = crate::learn::device();
        let (m, n) = (7, 5);
        let mut rng = Rng::new(3);
        let yv: Vec<f32> = (0..m * n).map(|_| rng.range_f32(-2.0, 2.0)).collect();
        let bv: Vec<f32> = (0..n).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        let wv: Vec<f32> = (0..m * n).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        for leaky in [true, false] {
            let run = |fused: bool| {
                let y = tensor2(&yv, m, n, &device).require_grad();
                let b = Tensor::<1>::from_data(TensorData::new(bv.clone(), [n]), &device)
                    .require_grad();
                let pre = || y.clone() + b.clone().unsqueeze::<2>();
                let out = match (fused, leaky) {
                    (true, true) => bias_leaky_relu(y.clone(), b.clone(), 0.1),
                    (true, false) => bias_tanh(y.clone(), b.clone()),
                    (false, true) => {
                        let x = pre();
                        let negative = x.clone().lower_equal_elem(0.0);
                        x.clone().mask_where(negative, x * 0.1)
                    }
                    (false, false) => tanh(pre()),
                };
                // A weighted sum, so every entry's gradient differs.
                let loss = (out.clone() * tensor2(&wv, m, n, &device)).sum();
                let grads = loss.backward();
                (
                    values(out),
                    values(y.grad(&grads).map(Tensor::from_inner).unwrap()),
                    values(b.grad(&grads).map(Tensor::from_inner).unwrap()),
                )
            };
            let (fused, plain) = (run(true), run(false));
            for (what, a, b) in [
                ("output", &fused.0, &plain.0),
                ("∂y", &fused.1, &plain.1),
                ("∂b", &fused.2, &plain.2),
            ] {
                assert_eq!(a.len(), b.len());
                for (x, z) in a.iter().zip(b) {
                    assert!(
                        (x - z).abs() <= 1e-6 + 1e-6 * z.abs(),
                        "leaky {leaky} {what}: {a:?} vs {b:?}"
                    );
                }
            }
        }
    }

    /// On a tensor without autodiff (inference), the same values as with it.
    #[test]
    fn inference_takes_the_plain_backend_path() {
        let device = crate::learn::device();
        let y = tensor2(&[-1.0, 0.5, 2.0, -0.25], 2, 2, &device);
        let b = Tensor::<1>::from_data(TensorData::new(vec![0.5f32, -1.0], [2]), &device);
        let tracked = values(bias_leaky_relu(y.clone(), b.clone(), 0.1));
        let plain = values(Tensor::from_inner(bias_leaky_relu(
            y.inner(),
            b.inner(),
            0.1,
        )));
        assert_eq!(tracked, plain);
        let want = [-0.05f32, -0.05, 2.5, -0.125];
        for (got, want) in plain.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{plain:?}");
        }
    }
}
