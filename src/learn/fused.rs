//! A network layer in one operation: `f(x·W + b)`, the matrix product written straight
//! into the layer's own output buffer, then the bias and the nonlinearity in place in one
//! pass; backward, `∂z = g ⊙ f′` in the incoming gradient's buffer while `∂b = Σ_rows ∂z`
//! is summed, then `∂W = xᵀ·∂z` and `∂x = ∂z·Wᵀ` as two more products.
//!
//! Why: burn-autodiff has no leaky ReLU of its own (its default is a mask, a scaled copy and
//! a select, 27 % of an update here), and burn's `tanh` backward recomputes `tanh` and runs
//! four passes more, where PyTorch runs one pass each way. And every burn-flex matrix
//! product allocates its output zero-filled and then copies it once more into a 16-byte
//! aligned buffer (`FlexTensor::empty` → `Bytes::from_bytes_vec`: a `Vec<u8>` declares
//! alignment 1), ≈ 4 % of an update at 3 × 512 (`memset` + `memmove` in a profile); here
//! the product fills a fresh `Vec<f32>`, handed to the tensor as it is.
//!
//! How: a burn backend extension (`#[backend_extension]`) with a hand-written autodiff step
//! whose state is the layer's input, weights and output (as PyTorch's saves them). The loops
//! and the products are `agvuav-kernels` (kernels/, optimised in every build): the products
//! call `gemm`, the crate burn-flex multiplies with, with the arguments burn-flex's matmul and
//! its autodiff backward pass give it (so the same numbers), split over the rayon pool above
//! burn-flex's 192³ threshold, which inside a minibatch shard (`learn::shards`) is one thread.

use agvuav_kernels::{Matrix, Nonlinearity};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, TensorMetadata, backend_extension};
use burn::prelude::*;
use burn::tensor::{Bytes, DType};
use burn_flex::{Flex, FlexTensor, Layout};

/// The nonlinearity as the backend operation's two scalar arguments carry it.
fn code(f: Nonlinearity) -> (u8, f32) {
    match f {
        Nonlinearity::LeakyRelu(slope) => (0, slope),
        Nonlinearity::Tanh => (1, 0.0),
        Nonlinearity::Identity => (2, 0.0),
    }
}

fn of_code(code: u8, slope: f32) -> Nonlinearity {
    match code {
        0 => Nonlinearity::LeakyRelu(slope),
        1 => Nonlinearity::Tanh,
        _ => Nonlinearity::Identity,
    }
}

/// The backend operation: `f(x·weight + bias)`, `bias` broadcast over the rows.
#[backend_extension(Flex, Autodiff)]
pub trait FusedLinear: Backend {
    /// `kind`: 0 leaky ReLU with `slope`, 1 tanh, 2 none (`slope` unused but for 0).
    fn fused_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        kind: u8,
        slope: f32,
    ) -> FloatTensor<Self>;
}

/// `f(x·W + b)` with leaky ReLU of `slope` for negative inputs: a hidden layer.
pub fn linear_leaky_relu(
    x: Tensor<2>,
    weight: Tensor<2>,
    bias: Tensor<1>,
    slope: f32,
) -> Tensor<2> {
    apply(x, weight, bias, Nonlinearity::LeakyRelu(slope))
}

/// `tanh(x·W + b)`: a hidden layer.
pub fn linear_tanh(x: Tensor<2>, weight: Tensor<2>, bias: Tensor<1>) -> Tensor<2> {
    apply(x, weight, bias, Nonlinearity::Tanh)
}

/// `x·W + b`: an output layer (burn's `Linear::forward`).
pub fn linear(x: Tensor<2>, weight: Tensor<2>, bias: Tensor<1>) -> Tensor<2> {
    apply(x, weight, bias, Nonlinearity::Identity)
}

fn apply(x: Tensor<2>, weight: Tensor<2>, bias: Tensor<1>, kind: Nonlinearity) -> Tensor<2> {
    let (code, slope) = code(kind);
    Tensor::from_dispatch(<Dispatch as FusedLinear>::fused_linear(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        code,
        slope,
    ))
}

impl FusedLinear for Flex {
    fn fused_linear(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        kind: u8,
        slope: f32,
    ) -> FlexTensor {
        forward(&dense(x), &dense(weight), &bias, of_code(kind, slope))
    }
}

/// The backward step; its state is the layer's input, weights and output (the derivative
/// of each nonlinearity is a function of the output, since both are monotone).
#[derive(Debug)]
struct LinearBackward;

impl Backward<Flex, 3> for LinearBackward {
    type State = (FlexTensor, FlexTensor, FlexTensor, u8, f32);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (x, weight, output, code, slope) = ops.state;
        let grad = grads.consume::<Flex>(&ops.node);
        let [x_parent, weight_parent, bias_parent] = ops.parents;
        let (grad_z, grad_bias) = pre_activation_gradient(&output, grad, of_code(code, slope));
        if let Some(node) = bias_parent {
            grads.register::<Flex>(node.id, grad_bias);
        }
        if let Some(node) = weight_parent {
            // ∂W = xᵀ·∂z: [in, rows] × [rows, out].
            grads.register::<Flex>(node.id, product(matrix(&x, true), matrix(&grad_z, false)));
        }
        if let Some(node) = x_parent {
            // ∂x = ∂z·Wᵀ: [rows, out] × [out, in].
            grads.register::<Flex>(
                node.id,
                product(matrix(&grad_z, false), matrix(&weight, true)),
            );
        }
    }
}

impl<C: CheckpointStrategy> FusedLinear for Autodiff<Flex, C> {
    fn fused_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        kind: u8,
        slope: f32,
    ) -> FloatTensor<Self> {
        let prep = LinearBackward
            .prepare::<C>([x.node(), weight.node(), bias.node()])
            .compute_bound()
            .stateful();
        let (x, weight) = (dense(x.into_primitive()), dense(weight.into_primitive()));
        let output = forward(&x, &weight, &bias.into_primitive(), of_code(kind, slope));
        match prep {
            OpsKind::Tracked(prep) => prep.finish((x, weight, output.clone(), kind, slope), output),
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

/// A [`dense`] 2-D tensor as a product's operand, as it is or transposed.
fn matrix(t: &FlexTensor, transposed: bool) -> Matrix<'_> {
    let [rows, cols] = t.shape().dims::<2>();
    Matrix {
        values: t.storage::<f32>(),
        rows,
        cols,
        transposed,
    }
}

/// The product of two operands into a new tensor (nothing zero-filled or copied).
fn product(lhs: Matrix, rhs: Matrix) -> FlexTensor {
    let shape = [lhs.shape()[0], rhs.shape()[1]];
    from_vec(agvuav_kernels::product(lhs, rhs), shape)
}

fn from_vec<const D: usize>(values: Vec<f32>, shape: [usize; D]) -> FlexTensor {
    FlexTensor::new(
        Bytes::from_elems(values),
        Layout::contiguous(Shape::from(shape)),
        DType::F32,
    )
}

fn forward(
    x: &FlexTensor,
    weight: &FlexTensor,
    bias: &FlexTensor,
    kind: Nonlinearity,
) -> FlexTensor {
    let mut out = product(matrix(x, false), matrix(weight, false));
    assert_eq!(
        bias.shape().num_elements(),
        out.shape().dims::<2>()[1],
        "one bias per output column"
    );
    let bias = dense(bias.clone());
    let values = out
        .try_storage_mut::<f32>()
        .expect("a fresh product is ours alone");
    agvuav_kernels::add_bias_then(values, bias.storage::<f32>(), kind);
    out
}

/// The gradients of the pre-activation `z = x·W + b` and of the bias, given the layer's
/// output and the gradient arriving at it.
fn pre_activation_gradient(
    output: &FlexTensor,
    grad: FlexTensor,
    kind: Nonlinearity,
) -> (FlexTensor, FlexTensor) {
    let width = output.shape().dims::<2>()[1];
    let output = dense(output.clone());
    let mut grad = dense(grad);
    let bias = agvuav_kernels::pre_activation_gradient(
        grad.storage_mut::<f32>(),
        output.storage::<f32>(),
        width,
        kind,
    );
    (grad, from_vec(bias, [width]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::{tensor2, values};
    use crate::rng::Rng;
    use burn::tensor::activation::tanh;

    /// Against burn's composition (matmul, bias, nonlinearity): the output and the
    /// gradients of the input, the weights and the bias, for every kind.
    #[test]
    fn the_fused_layer_equals_product_bias_then_activation_with_its_gradients() {
        let device = crate::learn::device();
        let (m, d, n) = (7, 4, 5);
        let mut rng = Rng::new(3);
        let mut uniform = |len: usize, bound: f32| -> Vec<f32> {
            (0..len).map(|_| rng.range_f32(-bound, bound)).collect()
        };
        let (xv, wv, bv, lv) = (
            uniform(m * d, 2.0),
            uniform(d * n, 1.0),
            uniform(n, 1.0),
            uniform(m * n, 1.0),
        );
        for kind in [
            Nonlinearity::LeakyRelu(0.1),
            Nonlinearity::Tanh,
            Nonlinearity::Identity,
        ] {
            let run = |fused: bool| {
                let x = tensor2(&xv, m, d, &device).require_grad();
                let w = tensor2(&wv, d, n, &device).require_grad();
                let b = Tensor::<1>::from_data(TensorData::new(bv.clone(), [n]), &device)
                    .require_grad();
                let out = if fused {
                    apply(x.clone(), w.clone(), b.clone(), kind)
                } else {
                    let z = x.clone().matmul(w.clone()) + b.clone().unsqueeze::<2>();
                    match kind {
                        Nonlinearity::LeakyRelu(slope) => {
                            let negative = z.clone().lower_equal_elem(0.0);
                            z.clone().mask_where(negative, z * slope)
                        }
                        Nonlinearity::Tanh => tanh(z),
                        Nonlinearity::Identity => z,
                    }
                };
                // A weighted sum, so every entry's gradient differs.
                let loss = (out.clone() * tensor2(&lv, m, n, &device)).sum();
                let grads = loss.backward();
                let grad = |t: &Tensor<2>| values(t.grad(&grads).map(Tensor::from_inner).unwrap());
                (
                    values(out),
                    grad(&x),
                    grad(&w),
                    values(b.grad(&grads).map(Tensor::from_inner).unwrap()),
                )
            };
            let (fused, plain) = (run(true), run(false));
            for (what, a, b) in [
                ("output", &fused.0, &plain.0),
                ("∂x", &fused.1, &plain.1),
                ("∂W", &fused.2, &plain.2),
                ("∂b", &fused.3, &plain.3),
            ] {
                assert_eq!(a.len(), b.len());
                for (x, z) in a.iter().zip(b) {
                    assert!(
                        (x - z).abs() <= 1e-6 + 1e-6 * z.abs(),
                        "{kind:?} {what}: {a:?} vs {b:?}"
                    );
                }
            }
        }
    }

    /// On tensors without autodiff (inference), the same values as with it, and by hand.
    #[test]
    fn inference_takes_the_plain_backend_path() {
        let device = crate::learn::device();
        // x = [[1, 0], [0, 1]], so x·W = W.
        let x = tensor2(&[1.0, 0.0, 0.0, 1.0], 2, 2, &device);
        let w = tensor2(&[-1.0, 0.5, 2.0, -0.25], 2, 2, &device);
        let b = Tensor::<1>::from_data(TensorData::new(vec![0.5f32, -1.0], [2]), &device);
        let tracked = values(linear_leaky_relu(x.clone(), w.clone(), b.clone(), 0.1));
        let plain = values(Tensor::from_inner(linear_leaky_relu(
            x.clone().inner(),
            w.clone().inner(),
            b.clone().inner(),
            0.1,
        )));
        assert_eq!(tracked, plain);
        for (got, want) in plain.iter().zip([-0.05f32, -0.05, 2.5, -0.125]) {
            assert!((got - want).abs() < 1e-6, "{plain:?}");
        }
        let out = values(linear(x.inner(), w.inner(), b.inner()));
        for (got, want) in out.iter().zip([-0.5f32, -0.5, 2.5, -1.25]) {
            assert!((got - want).abs() < 1e-6, "{out:?}");
        }
    }
}
