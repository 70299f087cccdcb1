//! The network building blocks: row-major matrices, an MLP with hand-written backprop on a
//! BLAS-style kernel, Adam, soft target updates and save/load.
//!
//! Why not dfdx tensors directly: the agent needs gradients *into inputs* (TD3's dQ/da, E2E's
//! ∂loss/∂f(s)), runtime-sized layers (obs dims differ per env) and allocation-free updates. A
//! flat parameter vector per network makes Adam, Polyak averaging and checkpoints one loop each.
//! The matmul kernel is `gemm` 0.19 with its AVX-512 path (`x86-v4`); dfdx pins gemm 0.15 without
//! it, which ran these shapes 20–40 % slower here (BENCHMARKS.md).

use rand::Rng;
use serde::{Deserialize, Serialize};

/// The number format of a network's matrix multiplies. Mixed precision in the usual sense:
/// with `bf16`, the inputs of each multiply are rounded to bf16 and the products summed in f32
/// on the AMX tiles (`crate::amx`); master weights, gradients, their sums and Adam's state stay
/// f32, and so do the element-wise passes. Where AMX is absent or refused, `bf16` runs the f32
/// path (one warning line per process).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    #[default]
    F32,
    Bf16,
}

impl Precision {
    /// The kernel path this precision takes in this process: `f32`, `amx-bf16` (the tiles),
    /// `avx512-bf16` (VDPBF16PS where there are no tiles) or `f32-fallback`.
    pub fn kernel_path(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 if crate::amx::available() => "amx-bf16",
            Precision::Bf16 if crate::dpbf16::available() => "avx512-bf16",
            Precision::Bf16 => "f32-fallback",
        }
    }
}

/// Whether `bf16` networks run in bf16 here (AMX tiles or AVX512_BF16), not the f32 fallback.
pub fn bf16_available() -> bool {
    crate::amx::available() || crate::dpbf16::available()
}

/// `dst (m×n) = [dst +] a (m×k) · b (k×n)` on row-major slices, with optional transposes.
/// `ta`: `a` is stored as k×m (use its transpose); `tb`: `b` is stored as n×k.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    ta: bool,
    b: &[f32],
    tb: bool,
    dst: &mut [f32],
    accumulate: bool,
) {
    matmul_in(Precision::F32, m, n, k, a, ta, b, tb, dst, accumulate)
}

/// [`matmul`] in a given precision. The few-rows and few-units shapes stay on their f32
/// kernels in either (the tiles would be mostly padding there).
#[allow(clippy::too_many_arguments)]
pub fn matmul_in(
    precision: Precision,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    ta: bool,
    b: &[f32],
    tb: bool,
    dst: &mut [f32],
    accumulate: bool,
) {
    assert!(a.len() >= m * k && b.len() >= k * n && dst.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    crate::profile::matmul((m, n, k, ta, tb, precision == Precision::Bf16));
    if k == 0 {
        if !accumulate {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    if m <= 4 && !ta && !tb {
        // A few rows (acting, one state at a time): row-times-matrix as axpys beats packing.
        for r in 0..m {
            let out = &mut dst[r * n..(r + 1) * n];
            if !accumulate {
                out.fill(0.0);
            }
            for (kk, &av) in a[r * k..(r + 1) * k].iter().enumerate() {
                if av != 0.0 {
                    crate::simd::axpy(out, av, &b[kk * n..(kk + 1) * n]);
                }
            }
        }
        return;
    }
    // An output layer of a few units (f's and φ's 2, a critic's 1): gemm packs for tiles these
    // shapes do not fill (≈ 12 GFLOP/s at 1100×2×100); dots and axpys run them 3–6× faster.
    if m > 4 && n <= NARROW && !ta && !tb {
        narrow_forward(m, n, k, a, b, dst, accumulate);
        return;
    }
    if k <= NARROW && !ta && tb {
        narrow_input_grad(m, n, k, a, b, dst, accumulate);
        return;
    }
    if n <= NARROW && ta && !tb {
        narrow_weight_grad(m, n, k, a, b, dst, accumulate);
        return;
    }
    if precision == Precision::Bf16 && crate::amx::available() {
        if tiles_pay(m, k) {
            crate::amx::matmul(m, n, k, a, ta, b, tb, dst, accumulate);
            return;
        }
    } else if precision == Precision::Bf16 && crate::dpbf16::pays(m, k) && crate::dpbf16::available() {
        crate::dpbf16::matmul(m, n, k, a, ta, b, tb, dst, accumulate);
        return;
    }
    let (a_rs, a_cs) = if ta { (1, m as isize) } else { (k as isize, 1) };
    let (b_rs, b_cs) = if tb { (1, k as isize) } else { (n as isize, 1) };
    // SAFETY: the asserts above bound every index the strides reach.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The shallowest sum (k) a bf16 network sends to the AMX tiles with fewer than
/// [`AMX_MANY_ROWS`] rows.
pub const AMX_MIN_DEPTH: usize = 64;
/// From this many rows (m) the tiles pay at any depth.
pub const AMX_MANY_ROWS: usize = 256;

/// Whether an m-row, k-deep multiply runs faster on the tiles than in f32. Shallow sums give a
/// 32×32 block one or two TDPBF16PS steps against its fixed cost (loading, draining and storing
/// four C tiles), and few rows leave most of a block padding; measured by `bench-kernels`:
/// 100×300×40 18 µs either way, 40×300×100ᵀ 20 µs in f32 against 22, but 500×300×32 68 against
/// 32.
pub fn tiles_pay(m: usize, k: usize) -> bool {
    (k >= AMX_MIN_DEPTH && m >= AMX_MIN_DEPTH) || m >= AMX_MANY_ROWS
}

/// Widest "few units" side the narrow kernels take.
const NARROW: usize = 4;

thread_local! {
    static NARROW_SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `scratch` ← the n×k transpose of the k×n row-major `b`, then `f(scratch)`.
fn with_transpose<R>(k: usize, n: usize, b: &[f32], f: impl FnOnce(&[f32]) -> R) -> R {
    NARROW_SCRATCH.with(|s| {
        let mut s = s.borrow_mut();
        s.clear();
        s.resize(n * k, 0.0);
        for (kk, row) in b[..k * n].chunks_exact(n).enumerate() {
            for (j, v) in row.iter().enumerate() {
                s[j * k + kk] = *v;
            }
        }
        f(&s)
    })
}

/// dst (m×n) [+]= a (m×k) · b (k×n), n small: one dot per output.
fn narrow_forward(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], dst: &mut [f32], acc: bool) {
    with_transpose(k, n, b, |bt| crate::simd::rows_dot(&a[..m * k], bt, k, &mut dst[..m * n], acc))
}

/// dst (m×n) [+]= a (m×k) · bᵀ, b stored n×k, k small (δ Wᵀ through an output layer).
fn narrow_input_grad(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], dst: &mut [f32], acc: bool) {
    with_transpose(n, k, b, |bt| crate::simd::rows_combine(&a[..m * k], bt, k, &mut dst[..m * n], acc))
}

/// dst (m×n) [+]= aᵀ · b, a stored k×m, b k×n, n small (an output layer's xᵀδ): an n×m
/// accumulator, added transposed.
fn narrow_weight_grad(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], dst: &mut [f32], acc: bool) {
    NARROW_SCRATCH.with(|s| {
        let mut s = s.borrow_mut();
        s.clear();
        s.resize(n * m, 0.0);
        crate::simd::outer_accumulate(&a[..k * m], &b[..k * n], m, &mut s);
        for i in 0..m {
            for j in 0..n {
                let v = s[j * m + i];
                dst[i * n + j] = if acc { dst[i * n + j] + v } else { v };
            }
        }
    })
}

/// Activation applied after a layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    Relu,
    Identity,
    /// `mid + half·tanh(z)` per output dim (the actors' bounded output, reference §3.2).
    ScaledTanh,
}

/// Shape of one dense layer. Its input is `[previous output, extra input]` when `extra > 0`
/// (the critic's re-concatenated action, reference §3.2).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Layer {
    input: usize,
    extra: usize,
    output: usize,
    act: Activation,
    w: usize,
    b: usize,
}

/// Architecture of an MLP.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MlpSpec {
    pub input: usize,
    pub hidden: Vec<usize>,
    pub output: usize,
    /// Width of an extra input concatenated to the input of hidden layer `extra_at` (0 = none).
    pub extra: usize,
    pub extra_at: usize,
    pub output_act: Activation,
    /// Per-input multiplier (0 hides a dim, e.g. x,y with images, reference §1.4).
    pub input_mask: Option<Vec<f32>>,
    /// For `ScaledTanh`: mid and half-range per output dim.
    pub out_mid: Vec<f32>,
    pub out_half: Vec<f32>,
}

impl MlpSpec {
    pub fn new(input: usize, hidden: &[usize], output: usize) -> Self {
        Self {
            input,
            hidden: hidden.to_vec(),
            output,
            extra: 0,
            extra_at: 0,
            output_act: Activation::Identity,
            input_mask: None,
            out_mid: vec![],
            out_half: vec![],
        }
    }
    /// Concatenate an `extra`-wide input to the input of layer `at` (1 = second layer).
    pub fn with_extra(mut self, extra: usize, at: usize) -> Self {
        self.extra = extra;
        self.extra_at = at;
        self
    }
    pub fn with_mask(mut self, mask: Option<Vec<f32>>) -> Self {
        if let Some(m) = &mask {
            assert_eq!(m.len(), self.input, "input mask width");
        }
        self.input_mask = mask.filter(|m| m.iter().any(|&v| v != 1.0));
        self
    }
    pub fn with_tanh_bounds(mut self, low: &[f32], high: &[f32]) -> Self {
        assert_eq!(low.len(), self.output);
        self.output_act = Activation::ScaledTanh;
        self.out_mid = low.iter().zip(high).map(|(l, h)| 0.5 * (l + h)).collect();
        self.out_half = low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect();
        self
    }
}

/// A multilayer perceptron with a flat parameter vector and cached activations for backprop.
#[derive(Clone, Serialize, Deserialize)]
pub struct Mlp {
    pub spec: MlpSpec,
    layers: Vec<Layer>,
    /// All weights and biases, layer by layer (weights row-major `in × out`).
    pub params: Vec<f32>,
    pub grads: Vec<f32>,
    /// Set by the owner from its settings (not saved: a checkpoint's weights are f32 either way).
    #[serde(skip)]
    precision: Precision,
    #[serde(skip)]
    cache: Workspace,
}

/// Activations of one forward pass (reusable across calls, so steady state allocates nothing).
#[derive(Clone, Default)]
pub struct Workspace {
    rows: usize,
    /// `acts[i]` is the (masked) input of layer i; `acts[L]` is the output.
    acts: Vec<Vec<f32>>,
    /// Pre-activation of the last layer is not needed: tanh' comes from the output.
    extra: Vec<f32>,
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
    dx: Vec<f32>,
    dextra: Vec<f32>,
}

impl Mlp {
    /// Initialised per reference §3.2: hidden weights U(±1/√fan_in), output weights U(±0.003),
    /// biases 0.
    pub fn new(spec: MlpSpec, rng: &mut impl Rng) -> Self {
        let mut layers = Vec::new();
        let mut widths = vec![spec.input];
        widths.extend(&spec.hidden);
        widths.push(spec.output);
        let mut n = 0;
        let nl = widths.len() - 1;
        for i in 0..nl {
            let extra = if spec.extra > 0 && spec.extra_at == i { spec.extra } else { 0 };
            let act = if i + 1 == nl { spec.output_act } else { Activation::Relu };
            let (input, output) = (widths[i], widths[i + 1]);
            let w = n;
            n += (input + extra) * output;
            let b = n;
            n += output;
            layers.push(Layer { input, extra, output, act, w, b });
        }
        let mut params = vec![0.0; n];
        for (i, l) in layers.iter().enumerate() {
            let bound = if i + 1 == nl { 0.003 } else { 1.0 / ((l.input + l.extra) as f32).sqrt() };
            for p in &mut params[l.w..l.w + (l.input + l.extra) * l.output] {
                *p = rng.gen_range(-bound..bound);
            }
        }
        let grads = vec![0.0; n];
        Self { spec, layers, params, grads, precision: Precision::F32, cache: Workspace::default() }
    }

    pub fn input_dim(&self) -> usize {
        self.spec.input
    }
    pub fn output_dim(&self) -> usize {
        self.spec.output
    }
    pub fn num_params(&self) -> usize {
        self.params.len()
    }
    pub fn precision(&self) -> Precision {
        self.precision
    }
    /// The precision of this network's multiplies (forward and backward).
    pub fn set_precision(&mut self, p: Precision) {
        if p == Precision::Bf16 {
            crate::amx::warn_if_unavailable();
        }
        self.precision = p;
    }

    /// Forward pass over `rows` rows; caches what `backward` needs. Returns the output (rows × out).
    pub fn forward(&mut self, x: &[f32], extra: Option<&[f32]>, rows: usize) -> &[f32] {
        let mut c = std::mem::take(&mut self.cache);
        self.forward_with(&mut c, x, extra, rows);
        self.cache = c;
        self.output()
    }

    /// Forward pass into a caller's workspace (inference from several threads at once).
    pub fn forward_with<'w>(
        &self,
        c: &'w mut Workspace,
        x: &[f32],
        extra: Option<&[f32]>,
        rows: usize,
    ) -> &'w [f32] {
        self.forward_in(self.precision, c, x, extra, rows)
    }

    /// [`Mlp::forward_with`] in a given precision (e.g. inference in bf16 of an f32-trained net).
    pub fn forward_in<'w>(
        &self,
        precision: Precision,
        c: &'w mut Workspace,
        x: &[f32],
        extra: Option<&[f32]>,
        rows: usize,
    ) -> &'w [f32] {
        let _op = crate::profile::op("forward");
        let nl = self.layers.len();
        c.rows = rows;
        if c.acts.len() != nl + 1 {
            c.acts = vec![Vec::new(); nl + 1];
        }
        let input = self.spec.input;
        assert!(x.len() >= rows * input, "mlp input has {} values, need {}", x.len(), rows * input);
        let a0 = &mut c.acts[0];
        a0.resize(rows * input, 0.0);
        a0.copy_from_slice(&x[..rows * input]);
        if let Some(mask) = &self.spec.input_mask {
            for row in a0.chunks_exact_mut(input) {
                for (v, m) in row.iter_mut().zip(mask) {
                    *v *= m;
                }
            }
        }
        if self.spec.extra > 0 {
            let e = extra.expect("this network takes an extra input");
            assert!(e.len() >= rows * self.spec.extra);
            c.extra.resize(rows * self.spec.extra, 0.0);
            c.extra.copy_from_slice(&e[..rows * self.spec.extra]);
        }
        for (i, l) in self.layers.iter().enumerate() {
            let (head, tail) = c.acts.split_at_mut(i + 1);
            let inp = &head[i];
            let out = &mut tail[0];
            out.resize(rows * l.output, 0.0);
            let w = &self.params[l.w..];
            matmul_in(precision, rows, l.output, l.input, inp, false, w, false, out, false);
            if l.extra > 0 {
                let we = &self.params[l.w + l.input * l.output..];
                matmul_in(precision, rows, l.output, l.extra, &c.extra, false, we, false, out, true);
            }
            let bias = &self.params[l.b..l.b + l.output];
            crate::simd::bias_act(out, bias, l.output, l.act == Activation::Relu);
            match l.act {
                Activation::Relu | Activation::Identity => {}
                Activation::ScaledTanh => {
                    for row in out.chunks_exact_mut(l.output) {
                        for (j, v) in row.iter_mut().enumerate() {
                            *v = self.spec.out_mid[j] + self.spec.out_half[j] * v.tanh();
                        }
                    }
                }
            }
        }
        &c.acts[nl][..rows * self.spec.output]
    }

    /// Output of the last forward pass.
    pub fn output(&self) -> &[f32] {
        &self.cache.acts[self.layers.len()][..self.cache.rows * self.spec.output]
    }

    /// Backprop `dy` (∂loss/∂output, rows × out) through the last forward pass. Adds parameter
    /// gradients into `grads` when `param_grads`; `dx()`/`dextra()` hold input gradients after.
    pub fn backward(&mut self, dy: &[f32], param_grads: bool, input_grads: bool) {
        let _op = crate::profile::op("backward");
        self.backward_impl(dy, param_grads, input_grads, false)
    }

    /// ∂loss/∂extra input only (TD3's dQ/da): stops at the layer the extra input enters.
    pub fn backward_extra_only(&mut self, dy: &[f32]) {
        assert!(self.spec.extra > 0, "this network has no extra input");
        let _op = crate::profile::op("backward");
        self.backward_impl(dy, false, true, true)
    }

    fn backward_impl(&mut self, dy: &[f32], param_grads: bool, input_grads: bool, extra_only: bool) {
        let nl = self.layers.len();
        let rows = self.cache.rows;
        let p = self.precision;
        let c = &mut self.cache;
        let lo = &self.layers[nl - 1];
        c.delta.resize(rows * lo.output, 0.0);
        c.delta.copy_from_slice(&dy[..rows * lo.output]);
        for i in (0..nl).rev() {
            let l = &self.layers[i];
            // Through the activation: δ ← δ ⊙ act'(z), using the stored output.
            let out = &c.acts[i + 1];
            match l.act {
                Activation::Relu => crate::simd::relu_mask(&mut c.delta, out),
                Activation::Identity => {}
                Activation::ScaledTanh => {
                    for (drow, orow) in c.delta.chunks_exact_mut(l.output).zip(out.chunks_exact(l.output)) {
                        for j in 0..l.output {
                            let h = self.spec.out_half[j];
                            let t = if h != 0.0 { (orow[j] - self.spec.out_mid[j]) / h } else { 0.0 };
                            drow[j] *= h * (1.0 - t * t);
                        }
                    }
                }
            }
            let inp = &c.acts[i];
            if param_grads {
                // dW = xᵀ δ, db = Σ_rows δ
                let gw = &mut self.grads[l.w..l.w + l.input * l.output];
                matmul_in(p, l.input, l.output, rows, inp, true, &c.delta, false, gw, true);
                if l.extra > 0 {
                    let o = l.w + l.input * l.output;
                    let gwe = &mut self.grads[o..o + l.extra * l.output];
                    matmul_in(p, l.extra, l.output, rows, &c.extra, true, &c.delta, false, gwe, true);
                }
                crate::simd::col_sum_add(&mut self.grads[l.b..l.b + l.output], &c.delta, l.output);
            }
            if l.extra > 0 && input_grads {
                let we = &self.params[l.w + l.input * l.output..];
                c.dextra.resize(rows * l.extra, 0.0);
                matmul_in(p, rows, l.extra, l.output, &c.delta, false, we, true, &mut c.dextra, false);
            }
            if i == 0 && !input_grads || (extra_only && i == self.spec.extra_at) {
                break;
            }
            // δ_prev = δ Wᵀ (only the main-input block of W)
            c.delta_prev.resize(rows * l.input, 0.0);
            let w = &self.params[l.w..];
            matmul_in(p, rows, l.input, l.output, &c.delta, false, w, true, &mut c.delta_prev, false);
            std::mem::swap(&mut c.delta, &mut c.delta_prev);
        }
        if input_grads && !extra_only {
            c.dx.resize(rows * self.spec.input, 0.0);
            c.dx.copy_from_slice(&c.delta[..rows * self.spec.input]);
            if let Some(mask) = &self.spec.input_mask {
                for row in c.dx.chunks_exact_mut(self.spec.input) {
                    for (v, m) in row.iter_mut().zip(mask) {
                        *v *= m;
                    }
                }
            }
        }
    }

    /// ∂loss/∂input of the last `backward(.., input_grads = true)`.
    pub fn dx(&self) -> &[f32] {
        &self.cache.dx
    }
    /// ∂loss/∂extra input of the last `backward(.., input_grads = true)`.
    pub fn dextra(&self) -> &[f32] {
        &self.cache.dextra
    }
    pub fn zero_grad(&mut self) {
        self.grads.fill(0.0);
    }

    /// Polyak averaging `self ← τ·src + (1−τ)·self` (reference §3.3 soft target update).
    pub fn soft_update_from(&mut self, src: &Mlp, tau: f32) {
        let _op = crate::profile::op("polyak");
        assert_eq!(self.params.len(), src.params.len());
        crate::simd::polyak(&mut self.params, &src.params, tau);
    }

    /// A copy with the same parameters and an empty cache (a target network).
    pub fn target_copy(&self) -> Mlp {
        Mlp {
            spec: self.spec.clone(),
            layers: self.layers.clone(),
            params: self.params.clone(),
            grads: vec![0.0; self.params.len()],
            precision: self.precision,
            cache: Workspace::default(),
        }
    }
}

/// Adam (Kingma & Ba), β1 0.9, β2 0.999, ε 1e-8 as TF's defaults (reference §3.3).
#[derive(Clone, Serialize, Deserialize)]
pub struct Adam {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub t: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    pub fn new(n: usize, lr: f32) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, t: 0, m: vec![0.0; n], v: vec![0.0; n] }
    }
    /// One step on `net.grads`, then zero them.
    pub fn step(&mut self, net: &mut Mlp) {
        let _op = crate::profile::op("adam");
        assert_eq!(self.m.len(), net.params.len());
        self.t += 1;
        let b1t = 1.0 - self.beta1.powi(self.t as i32);
        let b2t = 1.0 - self.beta2.powi(self.t as i32);
        // TF's form: lr_t = lr·√(1−β2ᵗ)/(1−β1ᵗ), ε added to √v (not bias-corrected).
        let lr_t = self.lr * b2t.sqrt() / b1t;
        let h = [self.beta1, self.beta2, lr_t, self.eps];
        crate::simd::adam(&mut net.params, &mut net.grads, &mut self.m, &mut self.v, h);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn loss(net: &mut Mlp, x: &[f32], e: &[f32], rows: usize) -> f64 {
        let y = net.forward(x, Some(e), rows);
        y.iter().enumerate().map(|(i, v)| (*v as f64) * ((i % 3) as f64 + 0.5)).sum()
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let spec = MlpSpec::new(4, &[7, 5], 3)
            .with_extra(2, 1)
            .with_mask(Some(vec![0.0, 1.0, 1.0, 1.0]))
            .with_tanh_bounds(&[-1.0, -0.5, 0.0], &[1.0, 0.5, 2.0]);
        let mut net = Mlp::new(spec, &mut rng);
        // Larger output weights so the tanh is not trivially linear.
        for p in net.params.iter_mut() {
            *p = rng.gen_range(-0.8..0.8);
        }
        let rows = 3;
        let x: Vec<f32> = (0..rows * 4).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let e: Vec<f32> = (0..rows * 2).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let dy: Vec<f32> = (0..rows * 3).map(|i| (i % 3) as f32 + 0.5).collect();
        net.forward(&x, Some(&e), rows);
        net.zero_grad();
        net.backward(&dy, true, true);
        let (dx, de, g) = (net.dx().to_vec(), net.dextra().to_vec(), net.grads.clone());
        let tol = crate::gradcheck::Tolerance { abs: 2e-3, rel: 2e-3 };
        let p0 = net.params.clone();
        let mut by_param = |p: &[f32]| {
            net.params.copy_from_slice(p);
            loss(&mut net, &x, &e, rows)
        };
        crate::gradcheck::check("param", &mut by_param, &p0, &g, 1e-3, 3, tol).unwrap();
        net.params.copy_from_slice(&p0);
        crate::gradcheck::check("x", &mut |xp: &[f32]| loss(&mut net, xp, &e, rows), &x, &dx, 1e-3, 1, tol)
            .unwrap();
        assert!(dx.iter().step_by(4).all(|v| *v == 0.0), "masked input gets no gradient");
        crate::gradcheck::check(
            "extra",
            &mut |ep: &[f32]| loss(&mut net, &x, ep, rows),
            &e,
            &de,
            1e-3,
            1,
            tol,
        )
        .unwrap();
    }

    /// Every path of `matmul` (gemm, few rows, the narrow output-layer kernels) against the
    /// definition, with and without transposes and accumulation.
    #[test]
    fn matmul_paths_match_the_definition() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for (m, n, k) in
            [(37, 2, 100), (37, 100, 2), (100, 2, 37), (3, 5, 7), (50, 40, 30), (9, 1, 19), (9, 19, 1)]
        {
            for (ta, tb) in [(false, false), (false, true), (true, false), (true, true)] {
                let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let at = |i: usize, l: usize| if ta { a[l * m + i] } else { a[i * k + l] };
                let bt = |l: usize, j: usize| if tb { b[j * k + l] } else { b[l * n + j] };
                for acc in [false, true] {
                    let init: Vec<f32> = (0..m * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    let mut dst = init.clone();
                    matmul(m, n, k, &a, ta, &b, tb, &mut dst, acc);
                    for i in 0..m {
                        for j in 0..n {
                            let want: f32 = (0..k).map(|l| at(i, l) * bt(l, j)).sum::<f32>()
                                + if acc { init[i * n + j] } else { 0.0 };
                            let got = dst[i * n + j];
                            assert!(
                                (got - want).abs() < 1e-4 * (1.0 + want.abs()),
                                "{m}×{n}×{k} ta {ta} tb {tb} acc {acc}: [{i},{j}] {got} vs {want}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn init_follows_reference_bounds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let net = Mlp::new(MlpSpec::new(9, &[300, 300], 2), &mut rng);
        let l0 = &net.params[..9 * 300];
        let b = 1.0 / 3.0f32;
        assert!(l0.iter().all(|v| v.abs() <= b) && l0.iter().any(|v| v.abs() > 0.9 * b));
        let out = &net.params[net.params.len() - 2 - 600..net.params.len() - 2];
        assert!(out.iter().all(|v| v.abs() <= 0.003));
        assert!(net.params[net.params.len() - 2..].iter().all(|v| *v == 0.0));
    }

    #[test]
    fn adam_fits_a_linear_map() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut net = Mlp::new(MlpSpec::new(3, &[32], 1), &mut rng);
        let rows = 64;
        let x: Vec<f32> = (0..rows * 3).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let t: Vec<f32> = x.chunks(3).map(|r| 2.0 * r[0] - r[1] + 0.5 * r[2]).collect();
        let (first, last) = fit_mse(&mut net, 1e-2, &x, &t, rows, 500);
        assert!(last < 0.01 * first, "mse {first} -> {last}");
    }

    /// `steps` Adam steps on the mean squared error of `net` (one output) against `t`: the
    /// error before and after.
    fn fit_mse(net: &mut Mlp, lr: f32, x: &[f32], t: &[f32], rows: usize, steps: usize) -> (f32, f32) {
        let mut opt = Adam::new(net.num_params(), lr);
        let mse = |net: &mut Mlp| {
            let y = net.forward(x, None, rows);
            y.iter().zip(t).map(|(a, b)| (a - b) * (a - b)).sum::<f32>() / rows as f32
        };
        let first = mse(net);
        for _ in 0..steps {
            let y = net.forward(x, None, rows).to_vec();
            let dy: Vec<f32> = y.iter().zip(t).map(|(a, b)| 2.0 * (a - b) / rows as f32).collect();
            net.backward(&dy, true, false);
            opt.step(net);
        }
        (first, mse(net))
    }

    #[test]
    fn soft_update_moves_by_tau() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let a = Mlp::new(MlpSpec::new(2, &[4], 1), &mut rng);
        let mut t = a.target_copy();
        let b = Mlp::new(MlpSpec::new(2, &[4], 1), &mut rng);
        t.soft_update_from(&b, 0.25);
        for i in 0..a.params.len() {
            let want = 0.75 * a.params[i] + 0.25 * b.params[i];
            assert!((t.params[i] - want).abs() < 1e-6);
        }
    }

    /// Mixed precision: a bf16 network's outputs and gradients stay near the f32 network's,
    /// and it learns as well (Adam and the master weights are f32).
    #[test]
    fn a_bf16_network_follows_its_f32_twin_and_learns() {
        if !bf16_available() {
            eprintln!("skipped: {}", crate::amx::status().as_ref().unwrap_err());
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let (inp, rows) = (96, 100);
        let mut f32_net = Mlp::new(MlpSpec::new(inp, &[128, 128], 3), &mut rng);
        for p in f32_net.params.iter_mut() {
            *p *= 3.0;
        }
        let mut bf16_net = f32_net.target_copy();
        bf16_net.set_precision(Precision::Bf16);
        let x: Vec<f32> = (0..rows * inp).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let (a, b) = (f32_net.forward(&x, None, rows).to_vec(), bf16_net.forward(&x, None, rows).to_vec());
        let scale = a.iter().fold(0f32, |m, v| m.max(v.abs()));
        let err = a.iter().zip(&b).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
        assert!(err > 0.0 && err < 2e-2 * scale, "forward: max error {err} of max |y| {scale}");
        let dy: Vec<f32> = (0..rows * 3).map(|i| ((i % 7) as f32 - 3.0) / rows as f32).collect();
        f32_net.backward(&dy, true, false);
        bf16_net.backward(&dy, true, false);
        let dot: f64 =
            f32_net.grads.iter().zip(&bf16_net.grads).map(|(p, q)| (*p as f64) * (*q as f64)).sum();
        let norm = |g: &[f32]| g.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt();
        let cos = dot / (norm(&f32_net.grads) * norm(&bf16_net.grads));
        assert!(cos > 0.999, "gradient direction: cosine {cos}");
        // Learning: fit y = a nonlinear map of x, in bf16.
        let mut net = Mlp::new(MlpSpec::new(inp, &[128, 128], 1), &mut rng);
        net.set_precision(Precision::Bf16);
        let t: Vec<f32> = x.chunks(inp).map(|r| (2.0 * r[0] - r[1]).tanh() + 0.5 * r[2] * r[3]).collect();
        let (first, last) = fit_mse(&mut net, 1e-3, &x, &t, rows, 400);
        assert!(last < 0.01 * first, "bf16 mse {first} -> {last}");
    }

    /// Shallow sums over few rows stay on the f32 kernels in bf16 too, on either bf16 path
    /// (below the tiles' depth and AVX512_BF16's rows and depth): the same bits.
    #[test]
    fn bf16_below_the_tile_depth_is_f32() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let (m, n, k) = (20, 40, 20);
        assert!(!tiles_pay(m, k) && !crate::dpbf16::pays(m, k));
        let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let (mut x, mut y) = (vec![0.0; m * n], vec![0.0; m * n]);
        matmul_in(Precision::F32, m, n, k, &a, false, &b, false, &mut x, false);
        matmul_in(Precision::Bf16, m, n, k, &a, false, &b, false, &mut y, false);
        assert_eq!(x, y);
    }
}
