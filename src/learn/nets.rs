//! Networks: MLPs (tanh or leaky-ReLU hidden layers), and the regression helpers built
//! on them.

use super::shards::{by_row_shards, rows_of, sharded_gradients};
use crate::rng::Rng;
use burn::module::Param;
use burn::nn::{Linear, LinearConfig};
#[cfg(test)]
use burn::optim::GradientsParams;
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// The hidden layers' nonlinearity. `Tanh` is this project's first choice and the default
/// (every config and checkpoint without the field); `LeakyRelu` is ppocma's (`MLP.py`,
/// `tf.nn.leaky_relu(h, alpha=0.1)`). Both run at about the same speed: the fused layers
/// compute `tanh` as Eigen's and MLAS's rational approximation, vectorised
/// (`agvuav_kernels::tanh`, docs/learning.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    #[default]
    Tanh,
    LeakyRelu,
}

/// ppocma's leaky-ReLU slope for negative inputs.
pub const LEAKY_RELU_SLOPE: f64 = 0.1;

impl Activation {
    /// The nonlinearity alone, composed of burn's own operations: the reference the fused
    /// layers ([`super::fused`]) are tested against.
    #[cfg(test)]
    pub fn apply(self, x: Tensor<2>) -> Tensor<2> {
        use burn::tensor::activation::{relu, tanh};
        match self {
            Activation::Tanh => tanh(x),
            // `(1 − s)·relu(x) + s·x`: the same function as burn's `leaky_relu`, whose
            // `mask_where` form took 27 % of an update here (a profile of `bench learn`);
            // relu and scalar products are single SIMD passes forward and backward.
            Activation::LeakyRelu => {
                relu(x.clone()) * (1.0 - LEAKY_RELU_SLOPE) + x * LEAKY_RELU_SLOPE
            }
        }
    }

    /// `f(x·W + b)` for a hidden layer `layer`: the product, the bias and the
    /// nonlinearity in one fused operation, forward and backward ([`super::fused`]).
    fn hidden_layer(self, x: Tensor<2>, layer: &Linear) -> Tensor<2> {
        let (weight, bias) = weight_and_bias(layer);
        match self {
            Activation::Tanh => super::fused::linear_tanh(x, weight, bias),
            Activation::LeakyRelu => {
                super::fused::linear_leaky_relu(x, weight, bias, LEAKY_RELU_SLOPE as f32)
            }
        }
    }

    /// The derivative at the pre-activation, written in terms of the layer's output `h`
    /// (both nonlinearities are monotone, so the output determines it): `1 − h²` for
    /// tanh, `1` or the slope for leaky ReLU (a constant, so its own gradient is zero).
    fn derivative_from_output(self, h: &Tensor<2>) -> Tensor<2> {
        match self {
            Activation::Tanh => h.clone().powf_scalar(2.0).neg() + 1.0,
            Activation::LeakyRelu => {
                let negative = h.clone().detach().lower_elem(0.0).float();
                negative * (LEAKY_RELU_SLOPE - 1.0) + 1.0
            }
        }
    }
}

/// A layer's weights and bias (every layer here has one).
fn weight_and_bias(layer: &Linear) -> (Tensor<2>, Tensor<1>) {
    let bias = layer.bias.as_ref().expect("every layer has a bias").val();
    (layer.weight.val(), bias)
}

/// A multilayer perceptron with `activation` between layers and a linear output.
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    #[module(skip)]
    activation: Activation,
}

impl Mlp {
    /// `input → hidden[0] → … → output`, initialised from `rng` as burn's `Linear` is by
    /// default (weights and biases uniform in ±1/√fan_in). Our RNG, not burn's global one,
    /// so a seeded run starts from the same networks in any thread.
    pub fn new(
        input: usize,
        hidden: &[usize],
        output: usize,
        rng: &mut Rng,
        device: &Device,
    ) -> Self {
        let sizes: Vec<usize> = std::iter::once(input)
            .chain(hidden.iter().copied())
            .chain([output])
            .collect();
        let layers = sizes
            .windows(2)
            .map(|w| {
                let (fan_in, fan_out) = (w[0], w[1]);
                let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
                let mut uniform = |n: usize| -> Vec<f32> {
                    (0..n).map(|_| rng.range_f32(-bound, bound)).collect()
                };
                let mut layer = LinearConfig::new(fan_in, fan_out).init(device);
                layer.weight = Param::from_tensor(Tensor::from_data(
                    TensorData::new(uniform(fan_in * fan_out), [fan_in, fan_out]),
                    device,
                ));
                layer.bias = Some(Param::from_tensor(Tensor::from_data(
                    TensorData::new(uniform(fan_out), [fan_out]),
                    device,
                )));
                layer
            })
            .collect();
        Mlp {
            layers,
            activation: Activation::Tanh,
        }
    }

    /// The same network with another hidden-layer nonlinearity (the weights are kept).
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }

    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// Sets the output layer to zero weights and the given bias, so the network starts at
    /// a known output (a policy's initial mean or log-variance).
    pub fn with_output(mut self, bias: &[f32], device: &Device) -> Self {
        let last = self.layers.last_mut().expect("an MLP has an output layer");
        let [fan_in, fan_out] = last.weight.val().dims();
        assert_eq!(fan_out, bias.len(), "one bias per output");
        last.weight = Param::from_tensor(Tensor::zeros([fan_in, fan_out], device));
        last.bias = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(bias.to_vec(), [bias.len()]),
            device,
        )));
        self
    }

    /// Width of the output layer.
    pub fn output_size(&self) -> usize {
        self.layers.last().map_or(0, |l| l.weight.val().dims()[1])
    }

    /// Every layer is one fused operation ([`super::fused`]): product, bias and, but for
    /// the output layer, the nonlinearity.
    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        for i in 0..self.layers.len() {
            x = self.layer_forward(i, x);
        }
        x
    }

    /// The outputs (row-major) on `rows` rows of the row-major `inputs`, without autodiff:
    /// inference, split by rows over the cores ([`by_row_shards`], the same numbers).
    pub fn infer(&self, inputs: &[f32], rows: usize) -> Vec<f32> {
        if rows == 0 {
            return Vec::new();
        }
        let width = inputs.len() / rows;
        let net = self.valid();
        let device = self.devices()[0].clone();
        by_row_shards(rows, &|r| {
            let x = tensor2(rows_of(inputs, rows, &r), r.len(), width, &device);
            values(net.forward(x.inner()))
        })
    }

    /// Layer `i` on `x`: `f(x·W + b)` for a hidden layer, `x·W + b` for the output layer
    /// (burn's `Linear::forward`).
    fn layer_forward(&self, i: usize, x: Tensor<2>) -> Tensor<2> {
        let layer = &self.layers[i];
        if i + 1 < self.layers.len() {
            self.activation.hidden_layer(x, layer)
        } else {
            let (weight, bias) = weight_and_bias(layer);
            super::fused::linear(x, weight, bias)
        }
    }
}

#[cfg(test)]
impl Mlp {
    /// Every parameter's gradient in `grads`, layer by layer (weights, then bias), as one
    /// list; a parameter without one is left out (for tests that compare gradients).
    pub(crate) fn flat_gradients(&self, grads: &mut GradientsParams) -> Vec<f32> {
        let mut flat = Vec::new();
        for layer in &self.layers {
            if let Some(g) = grads.remove::<2>(layer.weight.id) {
                flat.extend(values(g));
            }
            if let Some(g) = layer.bias.as_ref().and_then(|b| grads.remove::<1>(b.id)) {
                flat.extend(values(g));
            }
        }
        flat
    }
}

impl Mlp {
    /// The network's output (one column) and its gradient with respect to the input, per
    /// row, built from tensor operations so autodiff can differentiate it again (GAIL's
    /// gradient penalty). For `h_i = f(h_{i−1} W_i + b_i)`, the backward pass is
    /// `g ← (g ⊙ f′) W_iᵀ`, starting from the output layer's weights (`f′ = 1 − h_i²` for
    /// tanh).
    pub fn forward_with_input_gradient(&self, x: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let rows = x.dims()[0];
        let n = self.layers.len();
        let mut hidden = Vec::with_capacity(n);
        let mut h = x;
        for i in 0..n {
            h = self.layer_forward(i, h);
            if i + 1 < n {
                hidden.push(h.clone());
            }
        }
        let out_weight = self.layers[n - 1].weight.val();
        assert_eq!(
            out_weight.dims()[1],
            1,
            "the input gradient needs a scalar output"
        );
        let device = out_weight.device();
        let mut g = Tensor::<2>::ones([rows, 1], &device).matmul(out_weight.transpose());
        for i in (0..n - 1).rev() {
            g = g * self.activation.derivative_from_output(&hidden[i]);
            g = g.matmul(self.layers[i].weight.val().transpose());
        }
        (h, g)
    }
}

/// `updates` Adam steps of mean squared error between `net(inputs)` and `targets` on
/// minibatches of `minibatch` rows drawn with replacement (`rows` rows in all); returns the
/// network and the last minibatch's loss (NaN for no updates). The critic's fit, BC's
/// regression and the benchmark's value update.
#[allow(clippy::too_many_arguments)]
pub fn regress(
    mut net: Mlp,
    optim: &mut ModuleOptimizer,
    inputs: &[f32],
    targets: &[f32],
    rows: usize,
    minibatch: usize,
    updates: usize,
    learning_rate: f64,
    rng: &mut Rng,
) -> (Mlp, f32) {
    let (d, k) = (inputs.len() / rows, targets.len() / rows);
    let m = minibatch.min(rows);
    let device = net.devices()[0].clone();
    let mut last = f32::NAN;
    for update in 0..updates {
        let (x, y) = sample_rows(inputs, targets, rows, m, rng);
        let (grads, loss) = sharded_gradients(&net, m, &|net, rows| {
            let n = rows.len();
            let input = tensor2(rows_of(&x, m, &rows), n, d, &device);
            let target = tensor2(rows_of(&y, m, &rows), n, k, &device);
            (net.forward(input) - target).powf_scalar(2.0).mean()
        });
        if update + 1 == updates {
            last = loss;
        }
        net = optim.step(learning_rate, net, grads);
    }
    (net, last)
}

/// `m` rows drawn with replacement from the paired row-major tables `a` and `b` (`rows`
/// rows each), the same rows from both: a regression minibatch.
pub fn sample_rows(
    a: &[f32],
    b: &[f32],
    rows: usize,
    m: usize,
    rng: &mut Rng,
) -> (Vec<f32>, Vec<f32>) {
    let (da, db) = (a.len() / rows, b.len() / rows);
    let (mut x, mut y) = (Vec::with_capacity(m * da), Vec::with_capacity(m * db));
    for _ in 0..m {
        let i = (rng.next_u64() % rows as u64) as usize;
        x.extend_from_slice(&a[i * da..(i + 1) * da]);
        y.extend_from_slice(&b[i * db..(i + 1) * db]);
    }
    (x, y)
}

/// Rows of `data` (`rows × cols`, row-major) as a tensor.
pub fn tensor2(data: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(data.to_vec(), [rows, cols]), device)
}

/// A tensor's values, row-major.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().expect("float tensor")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_input_gradient_matches_finite_differences() {
        let device = crate::learn::device();
        for activation in [Activation::Tanh, Activation::LeakyRelu] {
            let net =
                Mlp::new(3, &[5, 4], 1, &mut Rng::new(1), &device).with_activation(activation);
            let x = [0.3f32, -0.7, 1.1];
            let (out, grad) = net.forward_with_input_gradient(tensor2(&x, 1, 3, &device));
            let at = |x: &[f32]| values(net.forward(tensor2(x, 1, 3, &device)))[0];
            assert!((values(out)[0] - at(&x)).abs() < 1e-6);
            let grad = values(grad);
            for j in 0..3 {
                let (mut hi, mut lo) = (x, x);
                hi[j] += 1e-3;
                lo[j] -= 1e-3;
                let numeric = (at(&hi) - at(&lo)) / 2e-3;
                assert!(
                    (grad[j] - numeric).abs() < 1e-3,
                    "{activation:?} ∂/∂x{j}: {} vs {numeric}",
                    grad[j]
                );
            }
        }
    }

    /// Inference split over the cores gives the one-pass forward's numbers, bit for bit,
    /// on enough rows to be split and on too few.
    #[test]
    fn inference_in_row_shards_equals_the_whole_forward() {
        let device = crate::learn::device();
        let d = 6;
        let net = Mlp::new(d, &[32, 16], 2, &mut Rng::new(8), &device)
            .with_activation(Activation::LeakyRelu);
        let mut rng = Rng::new(9);
        for rows in [301, 5] {
            let x: Vec<f32> = (0..rows * d).map(|_| rng.range_f32(-1.0, 1.0)).collect();
            let whole = values(net.forward(tensor2(&x, rows, d, &device)));
            let inferred = net.infer(&x, rows);
            assert_eq!(inferred.len(), rows * 2);
            let same = whole
                .iter()
                .zip(&inferred)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{rows} rows: the split changed the outputs");
        }
        assert!(net.infer(&[], 0).is_empty());
    }

    #[test]
    fn leaky_relu_is_ppocmas_and_tanh_stays_the_default() {
        let device = crate::learn::device();
        let x = tensor2(&[-2.0, -0.5, 0.0, 1.5], 1, 4, &device);
        let y = values(Activation::LeakyRelu.apply(x.clone()));
        for (got, want) in y.iter().zip([-0.2f32, -0.05, 0.0, 1.5]) {
            assert!((got - want).abs() < 1e-6, "{y:?}");
        }
        let t = values(Activation::Tanh.apply(x));
        assert!((t[0] - (-2.0f32).tanh()).abs() < 1e-6 && (t[3] - 1.5f32.tanh()).abs() < 1e-6);
        let net = Mlp::new(2, &[3], 1, &mut Rng::new(1), &device);
        assert_eq!(net.activation(), Activation::Tanh);
        // A one-hidden-unit network by hand: out = w2 · f(w1 · x + b1) + b2.
        let net = net.with_activation(Activation::LeakyRelu);
        let layers = &net.layers;
        let (w1, b1) = (
            values(layers[0].weight.val()),
            values(layers[0].bias.clone().unwrap().val()),
        );
        let (w2, b2) = (
            values(layers[1].weight.val()),
            values(layers[1].bias.clone().unwrap().val()),
        );
        let input = [0.7f32, -1.3];
        let mut expected = b2[0];
        for u in 0..3 {
            let pre = input[0] * w1[u] + input[1] * w1[3 + u] + b1[u];
            let act = if pre >= 0.0 { pre } else { 0.1 * pre };
            expected += act * w2[u];
        }
        let got = values(net.forward(tensor2(&input, 1, 2, &device)))[0];
        assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
    }
}
