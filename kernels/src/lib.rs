//! The learner's innermost loops (agvuav's `learn::fused` and `learn::adam`), on plain f32
//! slices: a network layer's bias and nonlinearity forward and backward, one Adam step, and
//! the layer's matrix products through `gemm`.
//!
//! Why a crate of their own: agvuav's dev profile (the tests) compiles agvuav itself
//! unoptimised and only its numeric dependencies (burn, gemm) at `opt-level = 3`; these
//! loops run on every element of every minibatch, so they sit with the dependencies and are
//! optimised in every build (the workspace's `[profile.dev.package.agvuav-kernels]`).

/// A layer's nonlinearity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Nonlinearity {
    /// `z` where `z > 0`, else `slope · z` (ppocma's `tf.nn.leaky_relu`, gradient likewise).
    LeakyRelu(f32),
    Tanh,
    /// None: an output layer.
    Identity,
}

/// `tanh(x)` as a ratio of two polynomials, to within 1 × 10⁻⁶ of the true value (tested):
/// the approximation of Eigen's `generic_fast_tanh_float` and onnxruntime's MLAS
/// (`tanh.cpp`), which PyTorch's and TensorFlow's CPU kernels use in the same form. It is
/// branch-free plain float arithmetic, so a loop over it vectorises, where `f32::tanh` is a
/// scalar libm call per element (40 % of an update at 3 × 512 in a profile); and, with no
/// fused multiply-add, it gives the same bits on every x86-64 CPU. Inputs are clamped to
/// ±7.9053111 (Eigen's bound without FMA, where the ratio has rounded to ±1), and below
/// 0.0004 in magnitude `x` itself is the closer value.
// The constants as Eigen and MLAS write them (so they can be checked against those).
#[allow(clippy::excessive_precision)]
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.90531110763549805;
    const ALPHA: [f32; 7] = [
        -2.76076847742355e-16,
        2.00018790482477e-13,
        -8.60467152213735e-11,
        5.12229709037114e-08,
        1.48572235717979e-05,
        6.37261928875436e-04,
        4.89352455891786e-03,
    ];
    const BETA: [f32; 4] = [
        1.19825839466702e-06,
        1.18534705686654e-04,
        2.26843463243900e-03,
        4.89352518554385e-03,
    ];
    let c = x.clamp(-CLAMP, CLAMP);
    let c2 = c * c;
    let mut p = ALPHA[0];
    for a in &ALPHA[1..] {
        p = p * c2 + a;
    }
    let mut q = BETA[0];
    for b in &BETA[1..] {
        q = q * c2 + b;
    }
    let ratio = (c * p) / q;
    if x.abs() < 4e-4 { x } else { ratio }
}

/// Runs `f` (one of this crate's loops, an `#[inline(always)]` closure, so it is compiled
/// into the caller) built for AVX2 where the CPU has it, so LLVM vectorises the loop 8
/// floats wide instead of the x86-64 baseline's 4. Neither uses fused multiply-adds, so both
/// give the same bits.
#[inline(always)]
fn wide<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { avx2(f) };
        }
    }
    f()
}

/// `values ← f(values + bias)` row by row (`values` row-major, `bias.len()` columns).
pub fn add_bias_then(values: &mut [f32], bias: &[f32], f: Nonlinearity) {
    assert!(
        !bias.is_empty() && values.len().is_multiple_of(bias.len()),
        "one bias per column"
    );
    wide(
        #[inline(always)]
        || add_bias_rows(values, bias, f),
    );
}

#[inline(always)]
fn add_bias_rows(values: &mut [f32], bias: &[f32], f: Nonlinearity) {
    for row in values.chunks_exact_mut(bias.len()) {
        match f {
            Nonlinearity::LeakyRelu(slope) => {
                for (v, b) in row.iter_mut().zip(bias) {
                    let z = *v + b;
                    *v = if z > 0.0 { z } else { slope * z };
                }
            }
            Nonlinearity::Tanh => {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v = tanh(*v + b);
                }
            }
            Nonlinearity::Identity => {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v += b;
                }
            }
        }
    }
}

/// Backward through [`add_bias_then`]: `grad ← grad ⊙ f′` in place, given the layer's
/// `output` (both nonlinearities are monotone, so the output determines the derivative:
/// `1 − h²` for tanh, 1 or the slope for leaky ReLU), and returns the bias gradient, the
/// column sums of the new `grad` (summed row after row).
pub fn pre_activation_gradient(
    grad: &mut [f32],
    output: &[f32],
    width: usize,
    f: Nonlinearity,
) -> Vec<f32> {
    assert!(
        width > 0 && grad.len() == output.len() && grad.len().is_multiple_of(width),
        "a gradient per output"
    );
    wide(
        #[inline(always)]
        || gradient_rows(grad, output, width, f),
    )
}

#[inline(always)]
fn gradient_rows(grad: &mut [f32], output: &[f32], width: usize, f: Nonlinearity) -> Vec<f32> {
    let mut bias = vec![0.0f32; width];
    for (g_row, out_row) in grad.chunks_exact_mut(width).zip(output.chunks_exact(width)) {
        match f {
            Nonlinearity::LeakyRelu(slope) => {
                for ((g, out), sum) in g_row.iter_mut().zip(out_row).zip(bias.iter_mut()) {
                    *g = if *out > 0.0 { *g } else { slope * *g };
                    *sum += *g;
                }
            }
            Nonlinearity::Tanh => {
                for ((g, out), sum) in g_row.iter_mut().zip(out_row).zip(bias.iter_mut()) {
                    *g *= 1.0 - out * out;
                    *sum += *g;
                }
            }
            Nonlinearity::Identity => {
                for (g, sum) in g_row.iter().zip(bias.iter_mut()) {
                    *sum += *g;
                }
            }
        }
    }
    bias
}

/// Adam's constants for one step: β₁, β₂, the learning rate, and the step's bias
/// corrections folded as burn folds them.
#[derive(Clone, Copy, Debug)]
pub struct AdamStep {
    pub beta_1: f32,
    pub beta_2: f32,
    pub learning_rate: f32,
    /// `√(1 − β₂ᵗ) / (1 − β₁ᵗ)`.
    pub combined_factor: f32,
    /// `ε · √(1 − β₂ᵗ)`.
    pub epsilon: f32,
}

impl AdamStep {
    /// `m ← β₁m + (1 − β₁)g`, `v ← β₂v + (1 − β₂)g²`, `θ ← θ − lr · (m·f) / (√v + ε′)`,
    /// element by element in burn's operation order (so burn's numbers).
    pub fn apply(&self, param: &mut [f32], m: &mut [f32], v: &mut [f32], grad: &[f32]) {
        let n = grad.len();
        assert!(
            param.len() == n && m.len() == n && v.len() == n,
            "one moment pair per parameter"
        );
        let s = *self;
        wide(
            #[inline(always)]
            || {
                let (f1, f2) = (1.0 - s.beta_1, 1.0 - s.beta_2);
                for (((p, m), v), g) in param.iter_mut().zip(m).zip(v).zip(grad) {
                    *m = *m * s.beta_1 + *g * f1;
                    *v = *v * s.beta_2 + (*g * *g) * f2;
                    let update = (*m * s.combined_factor) / (v.sqrt() + s.epsilon);
                    *p -= update * s.learning_rate;
                }
            },
        );
    }
}

/// A row-major `rows × cols` matrix operand of [`product`], used as it is or transposed.
#[derive(Clone, Copy, Debug)]
pub struct Matrix<'a> {
    pub values: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub transposed: bool,
}

impl<'a> Matrix<'a> {
    /// Rows and columns of the matrix as used (transposed or not).
    pub fn shape(&self) -> [usize; 2] {
        if self.transposed {
            [self.cols, self.rows]
        } else {
            [self.rows, self.cols]
        }
    }

    /// The matrix as gemm reads it: rows, columns, column stride, row stride.
    fn as_used(&self) -> (usize, usize, isize, isize) {
        assert_eq!(
            self.values.len(),
            self.rows * self.cols,
            "a dense row-major operand"
        );
        let [rows, cols] = self.shape();
        let (cs, rs) = if self.transposed {
            (self.cols as isize, 1)
        } else {
            (1, self.cols as isize)
        };
        (rows, cols, cs, rs)
    }
}

/// Fewest multiply-adds at which a product is split over the rayon pool it runs in:
/// burn-flex's threshold (192³).
const PARALLEL_MULTIPLY_ADDS: usize = 192 * 192 * 192;

/// `lhs · rhs` (each as used: transposed or not) into a new row-major vector, with the
/// strides burn-flex's matmul passes gemm for the same product (so the same numbers); split
/// over the current rayon pool above [`PARALLEL_MULTIPLY_ADDS`]. gemm writes every entry,
/// so nothing is zero-filled first.
pub fn product(lhs: Matrix, rhs: Matrix) -> Vec<f32> {
    let (m, k, lhs_cs, lhs_rs) = lhs.as_used();
    let (k_rhs, n, rhs_cs, rhs_rs) = rhs.as_used();
    assert_eq!(k, k_rhs, "matmul: inner dimensions must match");
    if m == 0 || n == 0 || k == 0 {
        return vec![0.0; m * n];
    }
    let parallelism = if m.saturating_mul(n).saturating_mul(k) >= PARALLEL_MULTIPLY_ADDS {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    let mut out: Vec<f32> = Vec::with_capacity(m * n);
    // SAFETY: `as_used` checked each operand holds exactly its rows × cols entries, and the
    // strides address entry (i, j) of the matrix as used at i·rs + j·cs, inside them; `out`
    // has room for m × n entries, and with `read_dst` false gemm writes each of them once
    // without reading any, so the length is set after it returns, over written entries.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            false,
            lhs.values.as_ptr(),
            lhs_cs,
            lhs_rs,
            rhs.values.as_ptr(),
            rhs_cs,
            rhs_rs,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
        out.set_len(m * n);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|l| a[i * k + l] * b[l * n + j]).sum();
            }
        }
        c
    }

    fn transpose(a: &[f32], rows: usize, cols: usize) -> Vec<f32> {
        (0..cols * rows)
            .map(|i| a[(i % rows) * cols + i / rows])
            .collect()
    }

    #[test]
    fn products_plain_and_transposed_are_the_textbook_ones() {
        let (m, k, n) = (5, 3, 4);
        let a: Vec<f32> = (0..m * k).map(|i| i as f32 * 0.5 - 3.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| 1.0 - i as f32 * 0.25).collect();
        let want = naive(&a, &b, m, k, n);
        let (at, bt) = (transpose(&a, m, k), transpose(&b, k, n));
        let plain = |values, rows, cols| Matrix {
            values,
            rows,
            cols,
            transposed: false,
        };
        let flipped = |values, rows, cols| Matrix {
            values,
            rows,
            cols,
            transposed: true,
        };
        for got in [
            product(plain(&a, m, k), plain(&b, k, n)),
            product(flipped(&at, k, m), plain(&b, k, n)),
            product(plain(&a, m, k), flipped(&bt, n, k)),
            product(flipped(&at, k, m), flipped(&bt, n, k)),
        ] {
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-5, "{got:?} vs {want:?}");
            }
        }
        assert_eq!(
            product(plain(&[], 0, 3), plain(&b[..12], 3, 4)),
            Vec::<f32>::new()
        );
    }

    fn close(got: &[f32], want: &[f32]) {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn tanh_is_within_a_millionth_of_the_true_one_and_odd() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            let got = tanh(x);
            worst = worst.max((got as f64 - (x as f64).tanh()).abs());
            assert_eq!(tanh(-x).to_bits(), (-got).to_bits(), "odd at {x}");
            assert!(got.abs() <= 1.0, "tanh({x}) = {got}");
        }
        assert!(worst < 1e-6, "worst error {worst:e}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(f32::INFINITY), tanh(20.0));
        assert!((tanh(20.0) - 1.0).abs() < 1e-6 && tanh(f32::NAN).is_nan());
    }

    #[test]
    fn the_layer_loops_and_adam_by_hand() {
        let mut v = [-1.0f32, 0.5, 2.0, -0.25];
        add_bias_then(&mut v, &[0.5, -1.0], Nonlinearity::LeakyRelu(0.1));
        close(&v, &[-0.05, -0.05, 2.5, -0.125]);
        let mut g = [1.0f32, 2.0, 3.0, 4.0];
        let bias = pre_activation_gradient(&mut g, &v, 2, Nonlinearity::LeakyRelu(0.1));
        close(&g, &[0.1, 0.2, 3.0, 0.4]);
        close(&bias, &[3.1, 0.6]);
        let mut h = [0.5f32];
        let bias = pre_activation_gradient(&mut h, &[0.5], 1, Nonlinearity::Tanh);
        close(&h, &[0.375]);
        close(&bias, &[0.375]);
        let mut t = [0.25f32];
        add_bias_then(&mut t, &[0.25], Nonlinearity::Tanh);
        close(&t, &[0.5f32.tanh()]);
        let mut id = [1.0f32, 2.0];
        add_bias_then(&mut id, &[1.0], Nonlinearity::Identity);
        close(&id, &[2.0, 3.0]);
        // One Adam step from zero moments: m = 0.1 g, v = 0.001 g², step ≈ lr · sign(g).
        let step = AdamStep {
            beta_1: 0.9,
            beta_2: 0.999,
            learning_rate: 0.01,
            combined_factor: (1.0f32 - 0.999).sqrt() / (1.0 - 0.9),
            epsilon: 1e-5 * (1.0f32 - 0.999).sqrt(),
        };
        let (mut p, mut m, mut v) = ([1.0f32, 1.0], [0.0f32; 2], [0.0f32; 2]);
        step.apply(&mut p, &mut m, &mut v, &[2.0, -0.5]);
        assert!(
            (p[0] - 0.99).abs() < 1e-6 && (p[1] - 1.01).abs() < 1e-6,
            "{p:?}"
        );
        // (1 − β in f32 is a few ulp off: 1 − 0.999 = 0.00100005.)
        assert!(
            (m[0] - 0.2).abs() < 1e-6 && (v[1] - 0.00025).abs() < 1e-7,
            "{m:?} {v:?}"
        );
    }
}
