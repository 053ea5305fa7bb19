//! Networks: tanh MLPs, and the diagonal-Gaussian policy heads built from them.

use burn::module::Param;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::tanh;

/// A multilayer perceptron with tanh between layers and a linear output.
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    /// `input → hidden[0] → … → output`.
    pub fn new(input: usize, hidden: &[usize], output: usize, device: &Device) -> Self {
        let sizes: Vec<usize> = std::iter::once(input)
            .chain(hidden.iter().copied())
            .chain([output])
            .collect();
        let layers = sizes
            .windows(2)
            .map(|w| LinearConfig::new(w[0], w[1]).init(device))
            .collect();
        Mlp { layers }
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

    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i + 1 < n {
                x = tanh(x);
            }
        }
        x
    }
}

/// Rows of `data` (`rows × cols`, row-major) as a tensor.
pub fn tensor2(data: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(data.to_vec(), [rows, cols]), device)
}

/// A tensor's values, row-major.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().expect("float tensor")
}
