//! goalspace-autodiff: write a representation learner as a loss over tensors and get its
//! gradients for free (the hand-derived `core::nn` path stays for the hot loop).
//!
//! A learner author writes networks ([`Net`]) and a loss made of [`Var`] operations on a
//! [`SegmentBatch`]; [`Autodiff`] turns that into a [`RepresentationLearner`]: `encode` through f,
//! `update` as backward + Adam on every network, the state inside goalspace's checkpoints, initial
//! weights from the run's seed. The engine is dfdx 0.13 on the CPU, hidden behind this module: no
//! learner names a dfdx type, so another engine would replace this file only.
//!
//! One tape per [`Graph`] records every operation; a `Var` is a value on it, so `&a - &b`,
//! `a.relu()`, `g.input(…)` all extend the same graph and `Graph::backward` differentiates the
//! scalar loss with respect to every network's parameters. Each update and each encode runs on
//! one thread (the rest of the step is the agent's).

use dfdx::prelude::*;
use goalspace_core::nn::{Adam, Mlp, MlpSpec, Workspace};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{BoxSpace, Error, MetricSink, RepresentationLearner, Result, Rng};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::rc::Rc;

type T2 = Tensor<(usize, usize), f32, Cpu>;
type Tape = OwnedTape<f32, Cpu>;

struct Inner {
    dev: Cpu,
    tape: Option<Tape>,
    /// The leaf tensor of each network parameter used so far (one per parameter and graph, so
    /// a network applied twice accumulates both gradients into it).
    leaves: Vec<(u64, T2)>,
}

/// One loss evaluation: the tape every [`Var`] of it is recorded on.
#[derive(Clone)]
pub struct Graph(Rc<RefCell<Inner>>);

/// A 2-D value (rows × cols, f32) on a [`Graph`]. Operations take `&self` and record onto the
/// graph; use a `Var` in as many places as you like.
#[derive(Clone)]
pub struct Var {
    t: T2,
    g: Graph,
}

impl Default for Graph {
    fn default() -> Self {
        Self::new()
    }
}

impl Graph {
    pub fn new() -> Self {
        let dev = Cpu::default();
        // A leaky tape keeps every gradient, so any leaf's can be read after `backward`.
        let zero: Tensor<Rank0, f32, Cpu> = dev.zeros();
        let (_, tape) = zero.leaky_traced().split_tape();
        Graph(Rc::new(RefCell::new(Inner { dev, tape: Some(tape), leaves: Vec::new() })))
    }

    /// A constant (no gradient): `data` row-major, rows × cols.
    pub fn input(&self, data: &[f32], rows: usize, cols: usize) -> Var {
        assert_eq!(data.len(), rows * cols, "input: {} values for {rows} × {cols}", data.len());
        let t = self.0.borrow().dev.tensor_from_vec(data.to_vec(), (rows, cols));
        Var { t, g: self.clone() }
    }

    /// A rows × cols constant, 1 at the given (row, col) places and 0 elsewhere.
    fn selection(&self, rows: usize, cols: usize, ones: impl Iterator<Item = (usize, usize)>) -> Var {
        let mut m = vec![0.0; rows * cols];
        for (r, c) in ones {
            m[r * cols + c] = 1.0;
        }
        self.input(&m, rows, cols)
    }

    /// rows × cols of `value`.
    pub fn full(&self, value: f32, rows: usize, cols: usize) -> Var {
        self.input(&vec![value; rows * cols], rows, cols)
    }

    fn param(&self, key: u64, data: &[f32], rows: usize, cols: usize) -> Var {
        let found = self.0.borrow().leaves.iter().find(|(k, _)| *k == key).map(|(_, t)| t.clone());
        let t = found.unwrap_or_else(|| {
            let t = self.0.borrow().dev.tensor_from_vec(data.to_vec(), (rows, cols));
            self.0.borrow_mut().leaves.push((key, t.clone()));
            t
        });
        Var { t, g: self.clone() }
    }

    /// d(loss)/d(parameter) for every parameter the loss used, by parameter key.
    fn backward(&self, loss: &Var) -> Vec<(u64, Vec<f32>)> {
        let tape = self.0.borrow_mut().tape.take().expect("backward once per graph");
        let mut grads = loss.t.clone().put_tape(tape).sum::<Rank0, _>().backward();
        let leaves = std::mem::take(&mut self.0.borrow_mut().leaves);
        leaves
            .iter()
            .map(|(k, t)| (*k, grads.get_or_alloc_mut(t).expect("gradient buffer").iter().copied().collect()))
            .collect()
    }

    /// Record a unary operation on `x`.
    fn unary(
        &self,
        x: &T2,
        f: impl FnOnce(Tensor<(usize, usize), f32, Cpu, Tape>) -> Tensor<(usize, usize), f32, Cpu, Tape>,
    ) -> Var {
        let tape = self.0.borrow_mut().tape.take().expect("the graph was differentiated already");
        let (t, tape) = f(x.clone().put_tape(tape)).split_tape();
        self.0.borrow_mut().tape = Some(tape);
        Var { t, g: self.clone() }
    }

    fn binary(
        &self,
        a: &T2,
        b: &T2,
        f: impl FnOnce(Tensor<(usize, usize), f32, Cpu, Tape>, T2) -> Tensor<(usize, usize), f32, Cpu, Tape>,
    ) -> Var {
        self.unary(a, |a| f(a, b.clone()))
    }
}

impl Var {
    /// (rows, cols).
    pub fn shape(&self) -> (usize, usize) {
        *self.t.shape()
    }
    pub fn rows(&self) -> usize {
        self.shape().0
    }
    pub fn cols(&self) -> usize {
        self.shape().1
    }
    /// The values, row-major.
    pub fn values(&self) -> Vec<f32> {
        self.t.as_vec()
    }
    /// The value of a 1 × 1 Var.
    pub fn item(&self) -> f32 {
        assert_eq!(self.shape(), (1, 1), "item() of a {:?} Var", self.shape());
        self.t.as_vec()[0]
    }
    fn same(&self, o: &Var, what: &str) {
        assert_eq!(self.shape(), o.shape(), "{what}: shapes {:?} and {:?}", self.shape(), o.shape());
    }

    /// Matrix product: (n, k) · (k, m).
    pub fn matmul(&self, o: &Var) -> Var {
        assert_eq!(self.cols(), o.rows(), "matmul: {:?} · {:?}", self.shape(), o.shape());
        self.g.binary(&self.t, &o.t, |a, b| a.matmul(b))
    }
    /// (n, m)ᵀ.
    pub fn t(&self) -> Var {
        self.g.unary(&self.t, |a| a.permute::<(usize, usize), Axes2<1, 0>>())
    }
    /// A (1, m) row added to every row (a bias), or an (n, 1) column to every column.
    pub fn add_broadcast(&self, o: &Var) -> Var {
        self + &o.broadcast_to(self.rows(), self.cols())
    }
    /// A (1, m) row repeated to (n, m), or an (n, 1) column to (n, m).
    pub fn broadcast_to(&self, rows: usize, cols: usize) -> Var {
        let (r, c) = self.shape();
        match (r, c) {
            (1, c) if c == cols => {
                self.g.unary(&self.t, |a| a.reshape_like(&(c,)).broadcast_like::<_, Axis<0>>(&(rows, cols)))
            }
            (r, 1) if r == rows => {
                self.g.unary(&self.t, |a| a.reshape_like(&(r,)).broadcast_like::<_, Axis<1>>(&(rows, cols)))
            }
            _ if (r, c) == (rows, cols) => self.clone(),
            _ => panic!("broadcast_to: a {:?} Var to ({rows}, {cols})", self.shape()),
        }
    }
    pub fn relu(&self) -> Var {
        self.g.unary(&self.t, |a| a.relu())
    }
    pub fn tanh(&self) -> Var {
        self.g.unary(&self.t, |a| a.tanh())
    }
    pub fn sigmoid(&self) -> Var {
        self.g.unary(&self.t, |a| a.sigmoid())
    }
    pub fn exp(&self) -> Var {
        self.g.unary(&self.t, |a| a.exp())
    }
    pub fn ln(&self) -> Var {
        self.g.unary(&self.t, |a| a.ln())
    }
    pub fn square(&self) -> Var {
        self.g.unary(&self.t, |a| a.square())
    }
    pub fn sqrt(&self) -> Var {
        self.g.unary(&self.t, |a| a.sqrt())
    }
    pub fn abs(&self) -> Var {
        self.g.unary(&self.t, |a| a.abs())
    }
    /// Each value clamped to [lo, hi] (gradient 1 inside, 0 outside).
    pub fn clamp(&self, lo: f32, hi: f32) -> Var {
        self.g.unary(&self.t, |a| a.clamp(lo, hi))
    }
    /// Huber of each value: x²/2 for |x| ≤ delta, delta·(|x| − delta/2) beyond.
    pub fn huber(&self, delta: f32) -> Var {
        let zeros = self.g.0.borrow().dev.zeros_like(self.t.shape());
        self.g.binary(&self.t, &zeros, |a, z| a.huber_error(z, delta))
    }
    pub fn scale(&self, s: f32) -> Var {
        self.g.unary(&self.t, |a| a * s)
    }
    pub fn shift(&self, s: f32) -> Var {
        self.g.unary(&self.t, |a| a + s)
    }
    /// Each row's sum: (n, m) → (n, 1).
    pub fn sum_rows(&self) -> Var {
        let n = self.rows();
        self.g.unary(&self.t, |a| a.sum::<(usize,), Axis<1>>().reshape_like(&(n, 1)))
    }
    /// Each row's log Σ exp: (n, m) → (n, 1).
    pub fn logsumexp_rows(&self) -> Var {
        let n = self.rows();
        self.g.unary(&self.t, |a| a.logsumexp::<(usize,), Axis<1>>().reshape_like(&(n, 1)))
    }
    /// The sum of every value: (1, 1).
    pub fn sum(&self) -> Var {
        self.g.unary(&self.t, |a| a.sum::<Rank0, _>().reshape_like(&(1, 1)))
    }
    /// The mean of every value: (1, 1).
    pub fn mean(&self) -> Var {
        self.g.unary(&self.t, |a| a.mean::<Rank0, _>().reshape_like(&(1, 1)))
    }
    /// Columns `from..to`. (As a product with a 0/1 selection matrix: dfdx 0.13's `slice`
    /// lost gradients on these runtime shapes in this module's gradient test.)
    pub fn cols_range(&self, from: usize, to: usize) -> Var {
        assert!(from < to && to <= self.cols(), "cols_range {from}..{to} of {:?}", self.shape());
        self.matmul(&self.g.selection(self.cols(), to - from, (0..to - from).map(|j| (from + j, j))))
    }
    /// Rows `from..to`.
    pub fn rows_range(&self, from: usize, to: usize) -> Var {
        assert!(from < to && to <= self.rows(), "rows_range {from}..{to} of {:?}", self.shape());
        self.g.selection(to - from, self.rows(), (0..to - from).map(|i| (i, from + i))).matmul(self)
    }
    /// [self, o] side by side: (n, a) and (n, b) → (n, a + b).
    pub fn concat_cols(&self, o: &Var) -> Var {
        assert_eq!(self.rows(), o.rows(), "concat_cols: {:?} and {:?}", self.shape(), o.shape());
        let (a, b) = (self.cols(), o.cols());
        let left = self.g.selection(a, a + b, (0..a).map(|i| (i, i)));
        let right = self.g.selection(b, a + b, (0..b).map(|i| (i, a + i)));
        &self.matmul(&left) + &o.matmul(&right)
    }
    /// ‖self_i − o_j‖² for every pair of rows: (n, d) and (m, d) → (n, m).
    pub fn pairwise_sq_dist(&self, o: &Var) -> Var {
        assert_eq!(self.cols(), o.cols(), "pairwise_sq_dist: {:?} and {:?}", self.shape(), o.shape());
        let (n, m) = (self.rows(), o.rows());
        let a2 = self.square().sum_rows().broadcast_to(n, m);
        let b2 = o.square().sum_rows().t().broadcast_to(n, m);
        &(&a2 + &b2) - &self.matmul(&o.t()).scale(2.0)
    }
}

macro_rules! elementwise {
    ($tr:ident, $m:ident, $op:tt) => {
        impl std::ops::$tr<&Var> for &Var {
            type Output = Var;
            fn $m(self, o: &Var) -> Var {
                self.same(o, stringify!($m));
                self.g.binary(&self.t, &o.t, |a, b| a $op b)
            }
        }
    };
}
elementwise!(Add, add, +);
elementwise!(Sub, sub, -);
elementwise!(Mul, mul, *);
elementwise!(Div, div, /);

static NEXT_KEY: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

fn fresh_key() -> u64 {
    NEXT_KEY.fetch_add(1000, std::sync::atomic::Ordering::Relaxed)
}

/// Hidden layers' nonlinearity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    Relu,
    Tanh,
}

/// A multilayer perceptron whose parameters live in a `core::nn::Mlp` (so a checkpoint holds
/// them, inference needs no graph, and `core::nn::Adam` steps them) and enter a [`Graph`] as
/// leaves when it is applied. Hidden layers take `activation`, the last is linear. An input mask
/// (the env's: 0 for the time feature and the Images variant's hidden x,y) zeroes those inputs,
/// as every goalspace learner does.
#[derive(Clone, Serialize, Deserialize)]
pub struct Net {
    /// Graph keys of this net's parameters: key + 2k for layer k's weights, + 1 for its biases.
    #[serde(skip, default = "fresh_key")]
    key: u64,
    mlp: Mlp,
    opt: Adam,
    activation: Activation,
    #[serde(skip)]
    workspace: Scratch,
}

/// `eval`'s activations, kept between calls (HIRO encodes a few rows at every env step).
#[derive(Default)]
struct Scratch(std::sync::Mutex<Workspace>);

impl Clone for Scratch {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl Net {
    /// Widths `[input, hidden…, output]`; weights and biases U(±1/√fan_in) from `rng` (the run's
    /// init stream, so the seed fixes them).
    pub fn new(widths: &[usize], activation: Activation, rng: &mut Rng) -> Self {
        assert!(widths.len() >= 2 && widths.iter().all(|&w| w > 0), "Net widths {widths:?}");
        use rand::Rng as _;
        let mut params = Vec::new();
        for w in widths.windows(2) {
            let bound = 1.0 / (w[0] as f32).sqrt();
            params.extend((0..w[0] * w[1] + w[1]).map(|_| rng.gen_range(-bound..bound)));
        }
        Self::from_params(widths, activation, &params)
    }
    /// A net with the given parameters (layout as [`Net::params`], `core::nn::Mlp`'s).
    pub fn from_params(widths: &[usize], activation: Activation, params: &[f32]) -> Self {
        let spec = MlpSpec::new(widths[0], &widths[1..widths.len() - 1], widths[widths.len() - 1]);
        let mut mlp = Mlp::new(spec, &mut <Rng as rand::SeedableRng>::seed_from_u64(0));
        mlp.params.copy_from_slice(params);
        let opt = Adam::new(mlp.num_params(), 1e-3);
        Self { key: fresh_key(), mlp, opt, activation, workspace: Scratch::default() }
    }
    /// Zero the inputs where `mask` is 0 (`EnvSpec::obs.mask`).
    pub fn with_input_mask(mut self, mask: &[f32]) -> Self {
        let d = self.input_dim();
        assert_eq!(mask.len(), d, "input mask of {} values for a {d}-wide net", mask.len());
        self.mlp.spec.input_mask = Some(mask.to_vec());
        self
    }
    pub fn input_dim(&self) -> usize {
        self.mlp.input_dim()
    }
    pub fn output_dim(&self) -> usize {
        self.mlp.output_dim()
    }
    pub fn num_params(&self) -> usize {
        self.mlp.num_params()
    }
    /// Every parameter, layer by layer (weights in × out row-major, then biases).
    pub fn params(&self) -> Vec<f32> {
        self.mlp.params.clone()
    }
    pub fn set_params(&mut self, p: &[f32]) {
        self.mlp.params.copy_from_slice(p);
    }
    /// (fan_in, fan_out, offset of the weights) per layer; the biases follow the weights.
    fn layers(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        let s = &self.mlp.spec;
        let widths: Vec<usize> =
            std::iter::once(s.input).chain(s.hidden.iter().copied()).chain([s.output]).collect();
        let mut at = 0;
        (0..widths.len() - 1).map(move |k| {
            let (i, o) = (widths[k], widths[k + 1]);
            let w = at;
            at += i * o + o;
            (i, o, w)
        })
    }

    /// The net applied to the rows of `x` (rows × input_dim), recorded on `x`'s graph.
    pub fn forward(&self, x: &Var) -> Var {
        assert_eq!(x.cols(), self.input_dim(), "a {}-wide net given {:?}", self.input_dim(), x.shape());
        let mut h = match &self.mlp.spec.input_mask {
            Some(m) => x * &x.g.input(m, 1, m.len()).broadcast_to(x.rows(), m.len()),
            None => x.clone(),
        };
        let n = self.mlp.spec.hidden.len() + 1;
        for (k, (i, o, at)) in self.layers().enumerate() {
            let key = self.key + 2 * k as u64;
            let w = x.g.param(key, &self.mlp.params[at..at + i * o], i, o);
            let b = x.g.param(key + 1, &self.mlp.params[at + i * o..at + i * o + o], 1, o);
            h = h.matmul(&w).add_broadcast(&b);
            if k + 1 < n {
                h = match self.activation {
                    Activation::Relu => h.relu(),
                    Activation::Tanh => h.tanh(),
                };
            }
        }
        h
    }

    /// The net's outputs for `rows` rows of plain data (no gradient): ReLU nets through
    /// `core::nn`'s forward, without a graph (equal to the graph's to float rounding).
    pub fn eval(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let x = &x[..rows * self.input_dim()];
        match self.activation {
            Activation::Relu => {
                let mut w = self.workspace.0.lock().expect("eval workspace");
                self.mlp.forward_with(&mut w, x, None, rows).to_vec()
            }
            Activation::Tanh => self.forward(&Graph::new().input(x, rows, self.input_dim())).values(),
        }
    }

    /// This net's gradient out of a graph's (by parameter key), in [`Net::params`]' layout;
    /// parameters the loss did not use get 0.
    fn gradient(&self, grads: &[(u64, Vec<f32>)]) -> Vec<f32> {
        let mut g = vec![0.0; self.num_params()];
        for (k, (i, o, at)) in self.layers().enumerate() {
            for (key, from, len) in
                [(self.key + 2 * k as u64, at, i * o), (self.key + 2 * k as u64 + 1, at + i * o, o)]
            {
                if let Some((_, v)) = grads.iter().find(|(gk, _)| *gk == key) {
                    g[from..from + len].copy_from_slice(v);
                }
            }
        }
        g
    }

    /// One `core::nn::Adam` step with this net's gradient.
    fn step(&mut self, grads: &[(u64, Vec<f32>)], lr: f32) {
        self.mlp.grads = self.gradient(grads);
        self.opt.lr = lr;
        self.opt.step(&mut self.mlp);
    }
}

/// A representation learner written as a loss over tensors: `f` is the representation, `nets`
/// every network the loss trains (f among them), `loss` one batch's scalar loss.
pub trait Learner: Send + Sync + 'static {
    fn f(&self) -> &Net;
    fn nets_mut(&mut self) -> Vec<&mut Net>;
    fn nets(&self) -> Vec<&Net>;
    /// The (1, 1) loss of one batch of c-step segments; `rng` for anything it samples.
    fn loss(&self, g: &Graph, batch: &SegmentBatch, rng: &mut Rng) -> Var;
    /// f(s) of `rows` observations (row-major), no gradient; by default `f` applied to them.
    fn encode(&self, obs: &[f32], rows: usize) -> Vec<f32> {
        self.f().eval(obs, rows)
    }
    /// Dimension of f(s); by default f's output width.
    fn goal_dim(&self) -> usize {
        self.f().output_dim()
    }
    /// Before each update's loss: state that is not a network (running statistics, say).
    fn prepare(&mut self, _batch: &SegmentBatch) {}
    /// That state, for checkpoints.
    fn save_extra(&self) -> Vec<u8> {
        Vec::new()
    }
    fn load_extra(&mut self, _bytes: &[u8]) -> Result<()> {
        Ok(())
    }
}

/// A [`Learner`] as a goalspace [`RepresentationLearner`].
pub struct Autodiff<L: Learner> {
    learner: L,
    space: BoxSpace,
    hints: Option<goalspace_core::AgentHints>,
    lr: f32,
    updates: u64,
    pool: rayon::ThreadPool,
}

impl<L: Learner> Autodiff<L> {
    /// Goals in [−goal_range, goal_range]^dim(f); Adam with learning rate `lr`.
    pub fn new(learner: L, goal_range: f32, lr: f32) -> Self {
        let d = learner.goal_dim();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a one-thread pool");
        Self { learner, space: BoxSpace::symmetric(d, goal_range), hints: None, lr, updates: 0, pool }
    }
    /// Defaults the learner suggests to the agent (`RepresentationLearner::agent_hints`).
    pub fn with_agent_hints(mut self, hints: goalspace_core::AgentHints) -> Self {
        self.hints = Some(hints);
        self
    }
    pub fn learner(&self) -> &L {
        &self.learner
    }
    pub fn learner_mut(&mut self) -> &mut L {
        &mut self.learner
    }
    /// The loss and its gradient by parameter key, on one thread.
    fn evaluate(&self, batch: &SegmentBatch, rng: &mut Rng) -> (f32, Vec<(u64, Vec<f32>)>) {
        self.pool.install(|| {
            let g = Graph::new();
            let loss = self.learner.loss(&g, batch, rng);
            (loss.item(), g.backward(&loss))
        })
    }
    /// The loss and d(loss)/d(every parameter, net by net) on one batch, without a step
    /// (gradient checks).
    pub fn loss_and_gradients(&self, batch: &SegmentBatch, rng: &mut Rng) -> (f32, Vec<Vec<f32>>) {
        let (loss, grads) = self.evaluate(batch, rng);
        (loss, self.learner.nets().iter().map(|n| n.gradient(&grads)).collect())
    }
}

#[derive(Serialize, Deserialize)]
struct Saved {
    nets: Vec<Net>,
    updates: u64,
    extra: Vec<u8>,
}

impl<L: Learner> RepresentationLearner for Autodiff<L> {
    fn goal_space(&self) -> &BoxSpace {
        &self.space
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        let od = self.learner.f().input_dim();
        // On the caller's thread: a hand-off to the one-thread pool would cost more than the few
        // rows HIRO encodes per env step (and `core::nn` runs ReLU nets on one thread anyway).
        let y = self.learner.encode(&obs[..rows * od], rows);
        out[..y.len()].copy_from_slice(&y);
    }
    fn trainable(&self) -> bool {
        true
    }
    fn update(&mut self, batch: &SegmentBatch, rng: &mut Rng, metrics: &mut dyn MetricSink) -> Result<()> {
        self.learner.prepare(batch);
        let (loss, grads) = self.evaluate(batch, rng);
        if !loss.is_finite() {
            return Err(Error::NonFinite { what: "autodiff representation loss".into(), step: self.updates });
        }
        let lr = self.lr;
        for n in self.learner.nets_mut() {
            n.step(&grads, lr);
        }
        self.updates += 1;
        metrics.record("repr/loss", loss as f64);
        Ok(())
    }
    fn save(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&Saved {
            nets: self.learner.nets().into_iter().cloned().collect(),
            updates: self.updates,
            extra: self.learner.save_extra(),
        })
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        let s: Saved = goalspace_core::from_bytes(bytes, "autodiff learner")?;
        let mut nets = self.learner.nets_mut();
        if s.nets.len() != nets.len()
            || s.nets.iter().zip(&nets).any(|(a, b)| a.num_params() != b.num_params())
        {
            return Err(Error::Checkpoint(
                "the saved learner's networks have other shapes than this one's".into(),
            ));
        }
        for (n, saved) in nets.iter_mut().zip(s.nets) {
            let key = n.key;
            **n = Net { key, ..saved };
        }
        self.updates = s.updates;
        self.learner.load_extra(&s.extra)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A loss made of every operation, on two networks, with the gradients dfdx gives against
    /// central differences.
    struct Every {
        f: Net,
        h: Net,
        /// Which term: 0 all, else one of them.
        term: usize,
    }

    impl Learner for Every {
        fn f(&self) -> &Net {
            &self.f
        }
        fn nets(&self) -> Vec<&Net> {
            vec![&self.f, &self.h]
        }
        fn nets_mut(&mut self) -> Vec<&mut Net> {
            vec![&mut self.f, &mut self.h]
        }
        fn loss(&self, g: &Graph, b: &SegmentBatch, _: &mut Rng) -> Var {
            let n = b.len;
            let a = self.f.forward(&g.input(&b.start, n, b.obs_dim));
            let e = self.f.forward(&g.input(&b.end, n, b.obs_dim));
            let both = a.concat_cols(&e);
            let h = self.h.forward(&both);
            let d = a.pairwise_sq_dist(&e).scale(-0.5);
            let nce = (&d.logsumexp_rows() - &(&a - &e).square().sum_rows().scale(-0.5)).mean();
            let hub = h.cols_range(0, 1).huber(0.3).mean();
            let smooth = (&h.cols_range(1, 2).tanh().exp().shift(1.0).ln()
                / &h.rows_range(0, n).cols_range(1, 2).sigmoid().shift(0.5))
                .mean();
            let norms = a.square().sum_rows().shift(1e-3).sqrt().abs().mean();
            let bias = e.add_broadcast(&g.full(0.2, 1, e.cols())).relu().sum().scale(0.01);
            let t_a = h.cols_range(1, 2).tanh().exp().shift(1.0).ln().mean();
            let t_b = h.rows_range(0, n).cols_range(1, 2).sigmoid().mean();
            let t_c = h.rows_range(0, n).mean();
            let t_d = h.cols_range(1, 2).tanh().mean();
            let t_e = h.cols_range(1, 2).exp().mean();
            let terms = [nce, hub, smooth, norms, &bias * &g.full(1.0, 1, 1), t_a, t_b, t_c, t_d, t_e];
            match self.term {
                0 => terms.iter().skip(1).fold(terms[0].clone(), |acc, t| &acc + t),
                k => terms[k - 1].clone(),
            }
        }
    }

    fn batch(n: usize, od: usize, rng: &mut Rng) -> SegmentBatch {
        use rand::Rng as _;
        let mut u = |k: usize| (0..k).map(|_| rng.gen_range(-1.0..1.0f32)).collect::<Vec<_>>();
        SegmentBatch {
            len: n,
            meta_period: 1,
            obs_dim: od,
            action_dim: 1,
            start: u(n * od),
            end: u(n * od),
            ..Default::default()
        }
    }

    #[test]
    fn gradients_of_every_operation_match_finite_differences() {
        let mut rng = Rng::seed_from_u64(3);
        let (od, n) = (5, 6);
        let f = Net::new(&[od, 8, 3], Activation::Tanh, &mut rng).with_input_mask(&[1.0, 1.0, 0.0, 1.0, 1.0]);
        let h = Net::new(&[6, 7, 2], Activation::Relu, &mut rng);
        let b = batch(n, od, &mut rng);
        // Each term alone (so a wrong operation is named), then all of them.
        for term in [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 0] {
            let learner = Autodiff::new(Every { f: f.clone(), h: h.clone(), term }, 10.0, 1e-3);
            let (_, grads) = learner.loss_and_gradients(&b, &mut rng);
            for (which, g) in grads.iter().enumerate() {
                let x = learner.learner().nets()[which].params();
                let mut loss = |p: &[f32]| {
                    let mut nets: Vec<Net> = learner.learner().nets().into_iter().cloned().collect();
                    nets[which].set_params(p);
                    let (f, h) = (nets.remove(0), nets.remove(0));
                    let l = Autodiff::new(Every { f, h, term }, 10.0, 1e-3);
                    l.loss_and_gradients(&b, &mut Rng::seed_from_u64(0)).0 as f64
                };
                let (err, at) = goalspace_core::gradcheck::max_relative_error(&mut loss, &x, g, 3e-3, 80);
                assert!(err < 5e-3, "term {term}, net {which}: relative error {err} at parameter {at}");
                // The masked input's weights get no gradient.
                if which == 0 {
                    assert!((0..8).all(|j| g[2 * 8 + j] == 0.0), "the masked input's row of W₁");
                }
            }
        }
    }

    #[test]
    fn updates_lower_the_loss_and_the_seed_fixes_every_number() {
        let run = |seed: u64| {
            let mut rng = Rng::seed_from_u64(seed);
            let f = Net::new(&[4, 16, 2], Activation::Relu, &mut rng);
            let h = Net::new(&[4, 8, 2], Activation::Relu, &mut rng);
            let mut l = Autodiff::new(Every { f, h, term: 0 }, 10.0, 1e-2);
            let b = batch(16, 4, &mut rng);
            let first = l.loss_and_gradients(&b, &mut rng).0;
            for _ in 0..200 {
                l.update(&b, &mut rng, &mut goalspace_core::NoMetrics).unwrap();
            }
            let last = l.loss_and_gradients(&b, &mut rng).0;
            (first, last, l.save())
        };
        let (first, last, saved) = run(1);
        assert!(last < first - 0.1, "loss {first} → {last}");
        assert_eq!(saved, run(1).2, "same seed, same bits");
        assert_ne!(saved, run(2).2);
        // A checkpoint round trip continues with the same numbers.
        let mut rng = Rng::seed_from_u64(1);
        let f = Net::new(&[4, 16, 2], Activation::Relu, &mut rng);
        let h = Net::new(&[4, 8, 2], Activation::Relu, &mut rng);
        let mut l = Autodiff::new(Every { f, h, term: 0 }, 10.0, 1e-2);
        l.load(&saved).unwrap();
        assert_eq!(l.save(), saved);
        let mut wrong = Autodiff::new(
            Every {
                f: Net::new(&[4, 3, 2], Activation::Relu, &mut rng),
                h: Net::new(&[4, 8, 2], Activation::Relu, &mut rng),
                term: 0,
            },
            10.0,
            1e-2,
        );
        assert!(wrong.load(&saved).is_err());
    }
}
