//! The paper's representation learner ("Near-Optimal Representation Learning for HRL"), the
//! reference code's variant (docs/reference.md §4):
//!
//! f = obs → 100 → 100 → 2 (time zeroed; x,y zeroed with images), φ = [c actions, s_start] →
//! 400 → 300 → 2, ψ = f(s_start) + φ, D(z) = τ·Σ_j h_κ(z_j) (Huber scaled by 1/κ), horizon k drawn
//! with P(k) ∝ 0.99^(k−1) and a ×100 tail at k = c, a 1024-entry FIFO memory of f(s_{t+k}) for the
//! log-partition, loss = attractive + repulsive with the previous element's target as negative.
//!
//! Names against the paper's (paper.md): the network `phi` here is the paper's φ_θ; the
//! prediction ψ = f(s_start) + φ_θ(s_start, a) is the paper's inverse goal model φ(s, π); the
//! paper's Ψ (a goal → a low-level policy) is the low-level TD3 actor. Equations are the
//! published paper's: eqs. 11–13 the objective, eq. 15 the batch log-partition, eq. 18 the
//! low-level reward.

use goalspace_core::nn::{Adam, Mlp, MlpSpec, Precision};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{
    AgentHints, Auto, BoxSpace, EnvSpec, Error, MetricSink, PluginConfig, RepresentationLearner, Result, Rng,
    SegmentReward,
};
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// Which formulation: `reference` (the public code, reference §4) or `paper` (Algorithm 1: the
/// log-partition from an independent batch of replay states and every horizon weighted by
/// w_k γ^(k−1) instead of one sampled). `partition` and `horizon`, when set, override the
/// variant's choice one at a time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum NorlVariant {
    Reference,
    Paper,
}

/// Where the log-partition's states come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Partition {
    /// The reference's FIFO memory of past targets (no gradient); the negative of element b is
    /// the previous element's target.
    Memory,
    /// The paper's eq. 15: an independent batch of replay states S̃, here one state of every
    /// other segment of the same uniformly drawn batch (so independent of element b); L_b =
    /// log mean_{s̃ ∈ S̃} exp(−D(f(s̃), ψ_b)), and b's negative is the next segment's state.
    /// Gradients flow through f(s̃).
    Batch,
}

/// How the horizons k = 1..c enter the loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Horizon {
    /// One k per element drawn with P(k) ∝ w_k γ^(k−1) (the reference).
    Sampled,
    /// Every k, weighted by w_k γ^(k−1)/W̄ (the paper; the same expectation, lower variance,
    /// c times the f evaluations).
    Weighted,
}

/// The low level's reward.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LowReward {
    /// −‖f(s) + g − f(s′)‖₂ per step (reference §3.1).
    Reference,
    /// Eq. 18: w_k·[−D(f(s_{t+k}), f(s_t) + g) + D(f(s_{t+k}), ψ(s_t, a_{t:t+c−1})) + L], learned
    /// from segments, with the transition into k = c terminal (the paper's §4.2 low-level
    /// return Σ_k γ^(k−1) w_k r_k over one segment; w_c = tail_weight stands for the tail).
    Paper,
}

/// The settings norl and cpc share: f, φ, the distance D, the horizon sampler P(k) and the
/// optimiser (defaults: reference §4), flattened into each learner's section.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct PredictorConfig {
    /// Dimension of f(s) and of the goals (the paper: 2).
    pub goal_dim: usize,
    /// Goals g ∈ [−goal_range, goal_range]^goal_dim (reference: ±10).
    pub goal_range: f32,
    /// Suggested meta exploration std in goal units (reference hiro_repr: 5; the agent's
    /// `meta_explore_std = "auto"` takes it).
    pub meta_explore_std: f32,
    /// D's scale τ (reference: 2).
    pub tau: f32,
    /// κ of D's Huber (reference: 0.1).
    pub kappa: f32,
    /// P(k) ∝ horizon_discount^(k−1), times tail_weight at k = c (reference: 0.99).
    pub horizon_discount: f32,
    /// … times tail_weight at k = c (w_c = 1/(1−γ) = 100).
    pub tail_weight: f32,
    /// Adam learning rate (reference: 1e-4).
    pub lr: f32,
    /// Hidden widths of f (reference: [100, 100]).
    pub f_hidden: Vec<usize>,
    /// Hidden widths of φ_θ, the inverse goal model (reference: [400, 300]).
    pub phi_hidden: Vec<usize>,
    /// Run f's and φ's forward and backward passes and Adam steps on two threads (f on the
    /// caller's, φ on a rayon worker). Same numbers either way.
    pub parallel: bool,
    /// Number format of the networks' matrix multiplies: `"f32"`, or `"bf16"` (AMX tiles, f32
    /// sums, f32 master weights and Adam; f32 where the CPU has no AMX).
    pub precision: Precision,
    /// Observation entries f does not see, by name (`goalspace check` lists an env's), zeroed in
    /// its input as the reference zeroes time. Not in the paper or the reference (none hidden):
    /// a diagnostic, e.g. `["theta"]` on Point Maze, whose f otherwise tracks the heading.
    pub hide: Vec<String>,
}

impl Default for PredictorConfig {
    fn default() -> Self {
        Self {
            goal_dim: 2,
            goal_range: 10.0,
            meta_explore_std: 5.0,
            tau: 2.0,
            kappa: 0.1,
            horizon_discount: 0.99,
            tail_weight: 100.0,
            lr: 1e-4,
            f_hidden: vec![100, 100],
            phi_hidden: vec![400, 300],
            parallel: true,
            precision: Precision::F32,
            hide: Vec::new(),
        }
    }
}

impl PredictorConfig {
    pub(crate) fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        let mut need = |ok: bool, k: &str, m: &str| {
            if !ok {
                p.push((k.to_string(), m.to_string()));
            }
        };
        need(self.goal_dim >= 1, "goal_dim", "must be ≥ 1");
        for (k, v) in [
            ("goal_range", self.goal_range),
            ("tau", self.tau),
            ("kappa", self.kappa),
            ("lr", self.lr),
            ("tail_weight", self.tail_weight),
            ("meta_explore_std", self.meta_explore_std),
        ] {
            need(v > 0.0 && v.is_finite(), k, "must be > 0");
        }
        need(
            self.horizon_discount > 0.0 && self.horizon_discount <= 1.0,
            "horizon_discount",
            "must lie in (0, 1]",
        );
        need(self.f_hidden.iter().all(|&h| h > 0), "f_hidden", "layer widths must be ≥ 1");
        need(self.phi_hidden.iter().all(|&h| h > 0), "phi_hidden", "layer widths must be ≥ 1");
        p
    }
}

/// Settings of `norl` (defaults: reference §4, §6).
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct NorlConfig {
    /// `reference` (the public code, reference §4) or `paper` (Algorithm 1): the defaults of `partition`, `horizon` and `low_reward`.
    pub variant: NorlVariant,
    /// `memory` | `batch`; `auto`: the variant's (reference: memory, paper: batch).
    pub partition: Auto<Partition>,
    /// `sampled` | `weighted`; `auto`: the variant's (reference: sampled, paper: weighted).
    pub horizon: Auto<Horizon>,
    /// `reference` | `paper`; `auto`: the variant's.
    pub low_reward: Auto<LowReward>,
    /// The log-partition's states S̃ include this batch's targets, as the reference's memory does
    /// (it takes them before it is read, §4 step 4). `false` leaves them out: eq. 15 literally
    /// for the `batch` partition (S̃ only the other segments' states), and for the `memory` one
    /// the memory read before this batch enters. Without the targets the loss has no lower bound
    /// once f separates ψ_b's target from every s̃, and f spreads without limit online
    /// (DIFFERENCES.md); with them L_b ≥ −D(ψ_b, target_b) − log|S̃| bounds it.
    pub partition_targets: bool,
    /// Rows of the FIFO memory of past f(s_{t+k}) (reference: 1024).
    pub memory_size: usize,
    #[serde(flatten)]
    pub predictor: PredictorConfig,
    /// c, the segments' length: the agent's meta period, given at build (not a setting).
    #[serde(skip)]
    #[schemars(skip)]
    pub meta_period: usize,
}

impl Default for NorlConfig {
    fn default() -> Self {
        Self {
            variant: NorlVariant::Reference,
            partition: Auto::AUTO,
            horizon: Auto::AUTO,
            low_reward: Auto::AUTO,
            partition_targets: true,
            memory_size: 1024,
            predictor: PredictorConfig::default(),
            meta_period: 10,
        }
    }
}

impl PluginConfig for NorlConfig {
    const EXECUTION: &'static [&'static str] = &["parallel"];
    const PRECISION: &'static [&'static str] = &["precision"];

    fn validate(&self) -> Vec<(String, String)> {
        let mut p = self.predictor.validate();
        if self.memory_size == 0 {
            p.push(("memory_size".into(), "must be ≥ 1".into()));
        }
        p
    }
}

/// The Huber-based distance of reference §4: D(z) = τ·Σ_j h(z_j), h(x) = x²/(2κ) for |x| ≤ κ,
/// |x| − κ/2 beyond. Returns D and writes ∂D/∂z.
pub fn distance(z: &[f32], tau: f32, kappa: f32, grad: &mut [f32]) -> f32 {
    let mut d = 0.0;
    for (j, &x) in z.iter().enumerate() {
        if x.abs() <= kappa {
            d += 0.5 * x * x / kappa;
            grad[j] = tau * x / kappa;
        } else {
            d += x.abs() - 0.5 * kappa;
            grad[j] = tau * x.signum();
        }
    }
    tau * d
}

/// log mean_m exp(−D(ψ − n_m)) over the rows n_m of `neg` (ψ's width each), leaving out row
/// `skip`: the log-partition L of eq. 15 / reference §4 step 5. `buf` is scratch.
pub fn log_mean_exp_neg_d(
    psi: &[f32],
    neg: &[f32],
    skip: Option<usize>,
    tau: f32,
    kappa: f32,
    buf: &mut Vec<f32>,
) -> f32 {
    use goalspace_core::simd;
    let rows = neg.len() / psi.len();
    buf.clear();
    buf.resize(rows, 0.0);
    simd::neg_huber_rows(psi, neg, buf, tau, kappa);
    let mut count = rows;
    if let Some(s) = skip.filter(|&s| s < rows) {
        buf[s] = f32::NEG_INFINITY;
        count -= 1;
    }
    let mx = simd::max(buf);
    // The left-out row's e^(−∞) is clamped to e^−87 ≈ 1e-38: nothing next to e^0 = 1.
    simd::exp_shifted(buf, mx);
    mx + simd::sum(buf).ln() - (count.max(1) as f32).ln()
}

/// The paper's weights (§3): w_k = 1 for k < c, w_c = 1/(1−γ); returns (w_k γ^(k−1) for
/// k = 1..=c, W̄ = Σ_k γ^(k−1) w_k).
pub fn paper_weights(c: usize, gamma: f64) -> (Vec<f64>, f64) {
    let w: Vec<f64> =
        (1..=c).map(|k| gamma.powi(k as i32 - 1) * if k == c { 1.0 / (1.0 - gamma) } else { 1.0 }).collect();
    let total = w.iter().sum();
    (w, total)
}

/// f = obs → f_hidden → d and φ = [c actions, s_start] → phi_hidden → d (reference §4): f sees
/// the observation with time zeroed and the env's mask (x,y hidden with images); φ keeps x,y
/// even with images but not time, nor the entries of `hide`. Shared by norl and cpc.
pub(crate) fn predictor_nets(
    env: &EnvSpec,
    c: usize,
    cfg: &PredictorConfig,
    rng: &mut Rng,
) -> Result<(Mlp, Mlp)> {
    let (od, ad, gd) = (env.obs_dim(), env.action_dim(), cfg.goal_dim);
    let (f_hidden, phi_hidden) = (&cfg.f_hidden, &cfg.phi_hidden);
    let mut f_mask = env.obs.representation_mask();
    for name in &cfg.hide {
        let Some(j) = env.obs.names.iter().position(|n| n == name) else {
            return Err(Error::config(
                "representation.hide",
                format!(
                    "`{name}` is not an entry of {}'s observation; its entries are {}",
                    env.name,
                    env.obs.names.join(", ")
                ),
            ));
        };
        f_mask[j] = 0.0;
    }
    let mut phi_mask = vec![1.0; c * ad + od];
    if let Some(t) = env.obs.time_index {
        phi_mask[c * ad + t] = 0.0;
    }
    let f = Mlp::new(MlpSpec::new(od, f_hidden, gd).with_mask(Some(f_mask)), rng);
    let phi = Mlp::new(MlpSpec::new(c * ad + od, phi_hidden, gd).with_mask(Some(phi_mask)), rng);
    // (The owner sets their precision: `set_precision`.)
    Ok((f, phi))
}

/// f and φ forward on their inputs, side by side when `parallel` (shared by norl and cpc).
pub(crate) fn forward_pair(
    parallel: bool,
    nets: (&mut Mlp, &mut Mlp),
    f_in: (&[f32], usize),
    phi_in: (&[f32], usize),
) {
    let (f, phi) = nets;
    goalspace_core::both(
        parallel,
        || {
            f.forward(f_in.0, None, f_in.1);
        },
        || {
            phi.forward(phi_in.0, None, phi_in.1);
        },
    );
}

/// The segments a learner of c-step segments is given have its meta period and action dim.
pub(crate) fn check_segments(learner: &str, seg: &SegmentBatch, c: usize, ad: usize) -> Result<()> {
    if seg.meta_period != c || seg.action_dim != ad {
        return Err(Error::Dimension {
            what: format!("segments given to {learner} (meta period × action dim)"),
            got: seg.meta_period * seg.action_dim,
            expected: c * ad,
        });
    }
    Ok(())
}

/// Eq. 6's prediction ψ = f(s_t) + φ(s_t, a_t … a_{t+c−1}) over a segment batch (shared by norl
/// and cpc): φ's input [actions, s_t] per segment into `phi_in`, f forward on `f_in` (`f_rows`
/// rows, the batch's s_t first) beside φ on it, and ψ into `psi`. Both networks keep their
/// caches for `backward_pair`; f's output is every row of `f_in`.
pub(crate) fn forward_psi(
    parallel: bool,
    nets: (&mut Mlp, &mut Mlp),
    seg: &SegmentBatch,
    f_in: (&[f32], usize),
    phi_in: &mut Vec<f32>,
    psi: &mut Vec<f32>,
) {
    let (b, od, ad, c) = (seg.len, seg.obs_dim, seg.action_dim, seg.meta_period);
    phi_in.clear();
    for i in 0..b {
        phi_in.extend_from_slice(&seg.actions[i * c * ad..(i + 1) * c * ad]);
        phi_in.extend_from_slice(&seg.start[i * od..(i + 1) * od]);
    }
    let (f, phi) = nets;
    forward_pair(parallel, (&mut *f, &mut *phi), f_in, (phi_in, b));
    let gd = phi.spec.output;
    psi.clear();
    psi.extend(f.output()[..b * gd].iter().zip(phi.output()).map(|(a, p)| a + p));
}

/// f's and φ's parameter gradients (zeroed first) from ∂loss/∂output through their last forward
/// passes, side by side when `parallel`.
pub(crate) fn backward_pair(parallel: bool, nets: (&mut Mlp, &mut Mlp), d_f: &[f32], d_phi: &[f32]) {
    let (f, phi) = nets;
    goalspace_core::both(
        parallel,
        || {
            f.zero_grad();
            f.backward(d_f, true, false);
        },
        || {
            phi.zero_grad();
            phi.backward(d_phi, true, false);
        },
    );
}

/// One Adam step on f and one on φ, side by side when `parallel`.
pub(crate) fn step_pair(parallel: bool, nets: (&mut Mlp, &mut Mlp), opts: (&mut Adam, &mut Adam)) {
    let ((f, phi), (f_opt, phi_opt)) = (nets, opts);
    goalspace_core::both(parallel, || f_opt.step(f), || phi_opt.step(phi));
}

/// The cumulative distribution of P(k), for `draw_horizon`.
pub(crate) fn horizon_cdf(p: &[f64]) -> Vec<f64> {
    p.iter()
        .scan(0.0, |s, v| {
            *s += v;
            Some(*s)
        })
        .collect()
}

/// k ∈ 1..=c drawn from its cumulative distribution.
pub(crate) fn draw_horizon(cdf: &[f64], rng: &mut Rng) -> usize {
    let u: f64 = rng.r#gen();
    cdf.iter().position(|&c| u < c).unwrap_or(cdf.len() - 1) + 1
}

/// P(k) for k = 1..=c (reference §4 step 1).
pub fn horizon_probs(c: usize, discount: f32, tail: f32) -> Vec<f64> {
    let mut w: Vec<f64> = (1..=c).map(|k| (discount as f64).powi(k as i32 - 1)).collect();
    w[c - 1] *= tail as f64;
    let s: f64 = w.iter().sum();
    w.iter().map(|v| v / s).collect()
}

#[derive(Clone, Serialize, Deserialize)]
struct State {
    f: Mlp,
    phi: Mlp,
    f_opt: Adam,
    phi_opt: Adam,
    /// Oldest first; `memory_size × goal_dim`.
    memory: Vec<f32>,
    updates: u64,
}

pub struct Norl {
    cfg: NorlConfig,
    partition: Partition,
    weighted: bool,
    low_reward: LowReward,
    /// P(k), k = 1..=c: the sampling distribution, and the weights of `Horizon::Weighted`.
    probs: Vec<f32>,
    obs_dim: usize,
    action_dim: usize,
    space: BoxSpace,
    cdf: Vec<f64>,
    st: State,
    // Scratch (reused every update).
    f_in: Vec<f32>,
    phi_in: Vec<f32>,
    e2: Vec<f32>,
    psi: Vec<f32>,
    d_f: Vec<f32>,
    d_phi: Vec<f32>,
    log_z: Vec<f32>,
    horizon: Vec<usize>,
    gbuf: Vec<f32>,
    zbuf: Vec<f32>,
    dbuf: Vec<f32>,
    s_tilde: Vec<f32>,
    neg_rows: Vec<usize>,
    /// Tests: hold log Z fixed (it is a stop-gradient), so finite differences see the same loss
    /// the gradient is of.
    frozen_log_z: Option<Vec<f32>>,
}

impl Norl {
    pub fn new(cfg: NorlConfig, env: &EnvSpec, rng: &mut Rng) -> Result<Self> {
        let (od, ad, gd, c) = (env.obs_dim(), env.action_dim(), cfg.predictor.goal_dim, cfg.meta_period);
        let (mut f, mut phi) = predictor_nets(env, c, &cfg.predictor, rng)?;
        f.set_precision(cfg.predictor.precision);
        phi.set_precision(cfg.predictor.precision);
        let p = horizon_probs(c, cfg.predictor.horizon_discount, cfg.predictor.tail_weight);
        let cdf = horizon_cdf(&p);
        let st = State {
            f_opt: Adam::new(f.num_params(), cfg.predictor.lr),
            phi_opt: Adam::new(phi.num_params(), cfg.predictor.lr),
            f,
            phi,
            memory: vec![0.0; cfg.memory_size * gd],
            updates: 0,
        };
        let partition = cfg.partition.or(match cfg.variant {
            NorlVariant::Reference => Partition::Memory,
            NorlVariant::Paper => Partition::Batch,
        });
        let weighted = cfg.horizon.or(match cfg.variant {
            NorlVariant::Reference => Horizon::Sampled,
            NorlVariant::Paper => Horizon::Weighted,
        }) == Horizon::Weighted;
        let low_reward = cfg.low_reward.or(match cfg.variant {
            NorlVariant::Reference => LowReward::Reference,
            NorlVariant::Paper => LowReward::Paper,
        });
        Ok(Self {
            partition,
            weighted,
            low_reward,
            probs: p.iter().map(|v| *v as f32).collect(),
            space: BoxSpace::symmetric(gd, cfg.predictor.goal_range),
            obs_dim: od,
            action_dim: ad,
            cdf,
            cfg,
            st,
            f_in: Vec::new(),
            phi_in: Vec::new(),
            e2: Vec::new(),
            psi: Vec::new(),
            d_f: Vec::new(),
            d_phi: Vec::new(),
            log_z: Vec::new(),
            horizon: Vec::new(),
            gbuf: Vec::new(),
            zbuf: Vec::new(),
            dbuf: Vec::new(),
            s_tilde: Vec::new(),
            neg_rows: Vec::new(),
            frozen_log_z: None,
        })
    }

    /// Draw k ∈ 1..=c from P(k).
    pub fn sample_horizon(&self, rng: &mut Rng) -> usize {
        draw_horizon(&self.cdf, rng)
    }

    /// The FIFO memory, oldest row first.
    pub fn memory(&self) -> &[f32] {
        &self.st.memory
    }

    /// Drop the oldest rows and append `rows` (reference §4 step 4).
    fn push_memory(&mut self, rows: &[f32]) {
        let m = &mut self.st.memory;
        let n = rows.len().min(m.len());
        m.rotate_left(n);
        let len = m.len();
        m[len - n..].copy_from_slice(&rows[rows.len() - n..]);
    }

    /// The loss on `batch` and its gradients into `d_f` and `d_phi`; forward passes are left in
    /// the networks' caches. f runs once on [starts (B); targets (B·T)], T = 1 with sampled
    /// horizons (k from `self.horizon`) and T = c with weighted ones, plus, for the `batch`
    /// partition with sampled horizons, the B negatives (with weighted ones every negative, a
    /// position 0..=c of a segment, is already a start or a target row). `self.horizon` also
    /// holds, for the `batch` partition, each segment's negative position (entries B..2B).
    /// Returns (loss, close, far).
    #[allow(clippy::needless_range_loop)] // index arithmetic across ψ, targets and negatives
    fn loss(&mut self, batch: &SegmentBatch) -> (f32, f32, f32) {
        let (b, od, gd, c) = (batch.len, self.obs_dim, self.cfg.predictor.goal_dim, self.cfg.meta_period);
        let (tau, kappa) = (self.cfg.predictor.tau, self.cfg.predictor.kappa);
        let t = if self.weighted { c } else { 1 };
        // f rows: starts 0..B, element i's k-th target (k = 0..T) at B + i·T + k.
        let target_row = |i: usize, k: usize| b + i * t + k;
        self.f_in.clear();
        self.f_in.extend_from_slice(&batch.start[..b * od]);
        for i in 0..b {
            if self.weighted {
                for k in 1..=c {
                    self.f_in.extend_from_slice(batch.state_at(i, k));
                }
            } else {
                self.f_in.extend_from_slice(batch.state_at(i, self.horizon[i]));
            }
        }
        let batch_partition = self.partition == Partition::Batch;
        // The f row of each segment's negative state (batch partition).
        self.neg_rows.clear();
        if batch_partition {
            for i in 0..b {
                let p = self.horizon[b + i];
                let row = if !self.weighted {
                    self.f_in.extend_from_slice(batch.state_at(i, p));
                    b + b * t + i
                } else if p == 0 {
                    i
                } else {
                    target_row(i, p - 1)
                };
                self.neg_rows.push(row);
            }
        }
        let rows = self.f_in.len() / od;
        forward_psi(
            self.cfg.predictor.parallel,
            (&mut self.st.f, &mut self.st.phi),
            batch,
            (&self.f_in, rows),
            &mut self.phi_in,
            &mut self.psi,
        );
        let fo = self.st.f.output();
        // e2: every f row.
        self.e2.clear();
        self.e2.extend_from_slice(&fo[..rows * gd]);
        // The target of element i standing in for "its" target: the sampled one, or k = c.
        let tgt = |i: usize| target_row(i, t - 1);
        self.gbuf.resize(gd, 0.0);
        self.zbuf.resize(gd, 0.0);
        self.log_z.clear();
        // This batch's targets (S̃'s first B rows with `partition_targets`, the memory's input).
        let with_targets = self.cfg.partition_targets;
        self.s_tilde.clear();
        for i in 0..b {
            self.s_tilde.extend_from_slice(&self.e2[tgt(i) * gd..(tgt(i) + 1) * gd]);
        }
        if batch_partition {
            // L_b = log mean over S̃ of exp(−D(ψ_b − f(s̃))) (eq. 15), S̃ = the other segments'
            // states (b's own left out) and, with `partition_targets`, the batch's targets.
            let off = if with_targets { b } else { 0 };
            if !with_targets {
                self.s_tilde.clear();
            }
            for &r in &self.neg_rows {
                self.s_tilde.extend_from_slice(&self.e2[r * gd..(r + 1) * gd]);
            }
            for i in 0..b {
                let skip = (b > 1).then_some(off + i);
                let psi = &self.psi[i * gd..(i + 1) * gd];
                self.log_z.push(log_mean_exp_neg_d(psi, &self.s_tilde, skip, tau, kappa, &mut self.dbuf));
            }
        } else {
            // The memory takes this batch's targets, and is read after them (reference §4 step 4)
            // or, without `partition_targets`, before.
            let targets = std::mem::take(&mut self.s_tilde);
            if with_targets {
                self.push_memory(&targets);
            }
            for i in 0..b {
                // log Z_b = logsumexp_m(−D(ψ_b − M_m)) − log |M| (step 5).
                let psi = &self.psi[i * gd..(i + 1) * gd];
                self.log_z.push(log_mean_exp_neg_d(psi, &self.st.memory, None, tau, kappa, &mut self.dbuf));
            }
            if !with_targets {
                self.push_memory(&targets);
            }
            self.s_tilde = targets;
        }
        if let Some(fz) = &self.frozen_log_z {
            self.log_z.copy_from_slice(fz);
        }
        let z = &mut self.zbuf;
        self.d_f.clear();
        self.d_f.resize(rows * gd, 0.0);
        self.d_phi.clear();
        self.d_phi.resize(b * gd, 0.0);
        // Attractive term: mean_b Σ_k p_k D(ψ_b − f(s_{t+k})) (weighted) or D(ψ_b − e2_b) (step 6).
        let mut close = 0.0;
        for i in 0..b {
            for k in 0..t {
                let w = if self.weighted { self.probs[k] } else { 1.0 };
                let r = target_row(i, k);
                for j in 0..gd {
                    z[j] = self.psi[i * gd + j] - self.e2[r * gd + j];
                }
                close += w * distance(z, tau, kappa, &mut self.gbuf);
                for j in 0..gd {
                    let g = w * self.gbuf[j] / b as f32;
                    self.d_f[i * gd + j] += g;
                    self.d_phi[i * gd + j] += g;
                    self.d_f[r * gd + j] -= g;
                }
            }
        }
        close /= b as f32;
        // Repulsive term: exp(−D(ψ_b − negative_b) − sg(L_b)), averaged (step 7 / eq. 15).
        let mut far = 0.0;
        let pairs = if batch_partition { b } else { b.saturating_sub(1) };
        let nf = pairs.max(1) as f32;
        for p in 0..pairs {
            // (element, f row of its negative): the next segment's state, or the previous
            // element's target.
            let (i, r) = if batch_partition { (p, self.neg_rows[(p + 1) % b]) } else { (p + 1, tgt(p)) };
            for j in 0..gd {
                z[j] = self.psi[i * gd + j] - self.e2[r * gd + j];
            }
            let d = distance(z, tau, kappa, &mut self.gbuf);
            let tt = (-d - self.log_z[i]).exp() / nf;
            far += tt;
            for j in 0..gd {
                let g = -tt * self.gbuf[j];
                self.d_f[i * gd + j] += g;
                self.d_phi[i * gd + j] += g;
                // The memory carries no gradient; f(s̃) and the batch's own targets do.
                self.d_f[r * gd + j] -= g;
            }
        }
        (close + far, close, far)
    }

    /// Fill `self.horizon` for one update: B sampled horizons (ignored when weighted), then, for
    /// the batch partition, B positions 0..=c of each segment's negative state.
    fn draw_horizons(&mut self, b: usize, rng: &mut Rng) {
        self.horizon.clear();
        for _ in 0..b {
            let k = self.sample_horizon(rng);
            self.horizon.push(k);
        }
        if self.partition == Partition::Batch {
            let c = self.cfg.meta_period;
            for _ in 0..b {
                self.horizon.push(rng.gen_range(0..=c));
            }
        }
    }

    /// Eq. 18 for the transition into step k[b] of segment b:
    /// w_k·[−D(f(s_{t+k}) − f(s_t) − g) + D(f(s_{t+k}) − ψ_b) + L_b], L_b from the learner's
    /// partition (the memory as it stands, or the batch's other s_{t+k}), w_k = 1 for k < c and
    /// tail_weight at k = c.
    pub fn eq18_rewards(&mut self, seg: &SegmentBatch, k: &[usize], out: &mut [f32]) {
        let (b, od, gd, c) = (seg.len, self.obs_dim, self.cfg.predictor.goal_dim, self.cfg.meta_period);
        let (tau, kappa) = (self.cfg.predictor.tau, self.cfg.predictor.kappa);
        self.f_in.clear();
        self.f_in.extend_from_slice(&seg.start[..b * od]);
        for (i, &ki) in k.iter().enumerate().take(b) {
            self.f_in.extend_from_slice(seg.state_at(i, ki));
        }
        // Scratch, no per-step allocation: e2 = [f(s_t); f(s_{t+k})], psi = ψ.
        forward_psi(
            self.cfg.predictor.parallel,
            (&mut self.st.f, &mut self.st.phi),
            seg,
            (&self.f_in, 2 * b),
            &mut self.phi_in,
            &mut self.psi,
        );
        self.e2.clear();
        self.e2.extend_from_slice(self.st.f.output());
        let (f_t, f_k) = self.e2.split_at(b * gd);
        self.zbuf.resize(gd, 0.0);
        self.gbuf.resize(gd, 0.0);
        let (z, g) = (&mut self.zbuf, &mut self.gbuf);
        for i in 0..b {
            let r = i * gd..(i + 1) * gd;
            let (ps, fk, ft, goal) = (&self.psi[r.clone()], &f_k[r.clone()], &f_t[r.clone()], &seg.goal[r]);
            for j in 0..gd {
                z[j] = fk[j] - ft[j] - goal[j];
            }
            let to_goal = distance(z, tau, kappa, g);
            for j in 0..gd {
                z[j] = fk[j] - ps[j];
            }
            let to_pred = distance(z, tau, kappa, g);
            let l = match self.partition {
                Partition::Memory => {
                    log_mean_exp_neg_d(ps, &self.st.memory, None, tau, kappa, &mut self.dbuf)
                }
                // S̃ = the batch's s_{t+k}; b's own is the target that `partition_targets` keeps.
                Partition::Batch => {
                    let skip = (b > 1 && !self.cfg.partition_targets).then_some(i);
                    log_mean_exp_neg_d(ps, f_k, skip, tau, kappa, &mut self.dbuf)
                }
            };
            let w = if k[i] == c { self.cfg.predictor.tail_weight } else { 1.0 };
            out[i] = w * (-to_goal + to_pred + l);
        }
    }

    /// f and φ parameters (for gradient checks).
    pub fn nets_mut(&mut self) -> (&mut Mlp, &mut Mlp) {
        (&mut self.st.f, &mut self.st.phi)
    }

    /// The loss on `batch` with fixed horizons, without updating anything (memory included).
    pub fn loss_at(&mut self, batch: &SegmentBatch, horizons: &[usize]) -> f32 {
        let mem = self.st.memory.clone();
        self.horizon = horizons.to_vec();
        let l = self.loss(batch).0;
        self.st.memory = mem;
        l
    }

    /// Gradients of `loss_at` into the networks' `grads` (zeroed first), memory unchanged.
    pub fn grads_at(&mut self, batch: &SegmentBatch, horizons: &[usize]) -> f32 {
        let mem = self.st.memory.clone();
        self.horizon = horizons.to_vec();
        let l = self.backprop(batch);
        self.st.memory = mem;
        l
    }

    fn backprop(&mut self, batch: &SegmentBatch) -> f32 {
        let (loss, _, _) = self.loss(batch);
        // φ's cache holds this batch; f's cache holds [starts; targets (; negatives)].
        backward_pair(
            self.cfg.predictor.parallel,
            (&mut self.st.f, &mut self.st.phi),
            &self.d_f,
            &self.d_phi,
        );
        loss
    }

    pub fn set_memory(&mut self, m: &[f32]) {
        self.st.memory.copy_from_slice(m);
    }

    /// Hold log Z at the values of the last loss evaluation (or release it with `false`).
    pub fn freeze_log_partition(&mut self, on: bool) {
        self.frozen_log_z = if on { Some(self.log_z.clone()) } else { None };
    }
}

/// `low_reward = "paper"`: eq. 18 from whole segments.
impl SegmentReward for Norl {
    fn segment_low_reward(&mut self, segments: &SegmentBatch, k: &[usize], out: &mut [f32]) {
        self.eq18_rewards(segments, k, out)
    }
}

impl RepresentationLearner for Norl {
    fn goal_space(&self) -> &BoxSpace {
        &self.space
    }
    fn agent_hints(&self) -> Option<AgentHints> {
        Some(AgentHints { meta_explore_std: self.cfg.predictor.meta_explore_std, low_zero_xy: false })
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        let y = self.st.f.forward(obs, None, rows);
        out[..y.len()].copy_from_slice(y);
    }
    fn trainable(&self) -> bool {
        true
    }
    fn segment_reward(&mut self) -> Option<&mut dyn SegmentReward> {
        if self.low_reward == LowReward::Paper { Some(self) } else { None }
    }
    fn update(&mut self, segments: &SegmentBatch, rng: &mut Rng, metrics: &mut dyn MetricSink) -> Result<()> {
        check_segments("norl", segments, self.cfg.meta_period, self.action_dim)?;
        self.draw_horizons(segments.len, rng);
        let loss = self.backprop(segments);
        if !loss.is_finite() {
            return Err(Error::NonFinite { what: "norl representation loss".into(), step: self.st.updates });
        }
        let st = &mut self.st;
        step_pair(self.cfg.predictor.parallel, (&mut st.f, &mut st.phi), (&mut st.f_opt, &mut st.phi_opt));
        self.st.updates += 1;
        metrics.record("repr/loss", loss as f64);
        Ok(())
    }
    fn save(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.st)
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        let st: State = goalspace_core::from_bytes(bytes, "norl representation")?;
        if st.f.spec != self.st.f.spec
            || st.phi.spec != self.st.phi.spec
            || st.memory.len() != self.st.memory.len()
        {
            return Err(Error::Checkpoint(
                "the saved norl networks have other shapes than this manifest builds".into(),
            ));
        }
        self.st = st;
        self.st.f.set_precision(self.cfg.predictor.precision);
        self.st.phi.set_precision(self.cfg.predictor.precision);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::{DISTRACT, OBS_DIM, affine_r2, env_spec, segments};
    use rand::SeedableRng;

    #[test]
    fn horizon_sampler_matches_its_distribution() {
        let p = horizon_probs(10, 0.99, 100.0);
        let w9 = 0.99f64.powi(9) * 100.0;
        let z: f64 = (0..9).map(|k| 0.99f64.powi(k)).sum::<f64>() + w9;
        assert!((p[9] - w9 / z).abs() < 1e-6 && (p[0] - 1.0 / z).abs() < 1e-6);
        let mut rng = Rng::seed_from_u64(1);
        let n = norl(&mut rng, 10, NorlConfig::default());
        let mut counts = [0usize; 10];
        let draws = 400_000;
        for _ in 0..draws {
            counts[n.sample_horizon(&mut rng) - 1] += 1;
        }
        for k in 0..10 {
            let f = counts[k] as f64 / draws as f64;
            let sd = (p[k] * (1.0 - p[k]) / draws as f64).sqrt();
            assert!((f - p[k]).abs() < 5.0 * sd, "k = {}: {f} vs {}", k + 1, p[k]);
        }
    }

    fn norl(rng: &mut Rng, c: usize, cfg: NorlConfig) -> Norl {
        Norl::new(NorlConfig { meta_period: c, ..cfg }, &env_spec(2 + DISTRACT), rng).unwrap()
    }

    #[test]
    fn hidden_entries_do_not_move_f_and_unknown_ones_are_refused() {
        let mut rng = Rng::seed_from_u64(6);
        let env = env_spec(2 + DISTRACT);
        let hide = |names: &[&str]| NorlConfig {
            meta_period: 3,
            predictor: PredictorConfig {
                hide: names.iter().map(|s| s.to_string()).collect(),
                ..Default::default()
            },
            ..Default::default()
        };
        let mut n = Norl::new(hide(&["o2"]), &env, &mut rng).unwrap();
        let od = env.obs_dim();
        let s: Vec<f32> = (0..od).map(|j| 0.1 * j as f32).collect();
        let f_of = |n: &mut Norl, s: &[f32]| {
            let mut out = vec![0.0; 2];
            n.encode(s, 1, &mut out);
            out
        };
        let base = f_of(&mut n, &s);
        let (mut hid, mut seen) = (s.clone(), s.clone());
        hid[2] += 5.0;
        seen[3] += 5.0;
        assert_eq!(f_of(&mut n, &hid), base, "o2 is hidden");
        assert_ne!(f_of(&mut n, &seen), base, "o3 is seen");
        let e = Norl::new(hide(&["theta"]), &env, &mut rng).err().expect("refused").to_string();
        assert!(e.contains("representation.hide") && e.contains("`theta`") && e.contains("o0, o1"), "{e}");
    }

    #[test]
    fn segments_of_another_meta_period_are_refused() {
        let mut rng = Rng::seed_from_u64(4);
        let mut n = norl(&mut rng, 3, NorlConfig::default());
        let (b, _) = segments(4, 5, &mut rng);
        let e = n.update(&b, &mut rng, &mut goalspace_core::NoMetrics).unwrap_err().to_string();
        assert!(e.contains("segments given to norl") && e.contains("10") && e.contains("6"), "{e}");
    }

    #[test]
    fn memory_is_a_fifo_of_the_targets() {
        let mut rng = Rng::seed_from_u64(2);
        let mut n = norl(&mut rng, 3, NorlConfig { memory_size: 8, ..Default::default() });
        let start: Vec<f32> = (0..16).map(|i| i as f32).collect();
        n.set_memory(&start);
        let (b, _) = segments(3, 3, &mut rng);
        n.horizon = vec![3, 3, 3];
        n.loss(&b);
        let mem = n.memory().to_vec();
        // The three oldest rows are gone, the rest moved up, this batch's f(s_end) appended.
        assert_eq!(&mem[..10], &start[6..]);
        let mut e2 = vec![0.0; 6];
        n.encode(&b.end, 3, &mut e2);
        for (a, b) in mem[10..].iter().zip(&e2) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn loss_gradients_match_finite_differences() {
        fd_check(NorlVariant::Reference, None, None);
    }

    #[test]
    fn paper_variant_gradients_match_finite_differences() {
        fd_check(NorlVariant::Paper, None, None);
        // Each choice on its own.
        fd_check(NorlVariant::Reference, Some(Partition::Batch), None);
        fd_check(NorlVariant::Reference, None, Some(Horizon::Weighted));
    }

    /// "auto" round-trips through the resolved manifest; "" (as older config.toml files hold
    /// unset choices) reads as "auto".
    #[test]
    fn unset_choices_read_back_as_auto() {
        let v = serde_json::to_value(NorlConfig::default()).unwrap();
        assert_eq!(v["partition"], "auto");
        let back: NorlConfig = serde_json::from_value(v).unwrap();
        assert_eq!(back.partition, Auto::AUTO);
        let old: NorlConfig =
            serde_json::from_value(serde_json::json!({"partition": "", "horizon": "weighted"})).unwrap();
        assert_eq!((old.partition, old.horizon), (Auto::AUTO, Auto::Value(Horizon::Weighted)));
        assert!(serde_json::from_value::<NorlConfig>(serde_json::json!({"partition": "fifo"})).is_err());
    }

    #[test]
    fn paper_weights_match_w_k_gamma_and_w_bar() {
        let (w, total) = paper_weights(10, 0.99);
        for k in 1..10 {
            assert!((w[k - 1] - 0.99f64.powi(k as i32 - 1)).abs() < 1e-12);
        }
        // w_c = 1/(1−γ) = 100: the last weight is 100·0.99⁹.
        assert!((w[9] - 100.0 * 0.99f64.powi(9)).abs() < 1e-9);
        // W̄ = (1 − γ⁹)/(1 − γ) + γ⁹/(1 − γ) = 1/(1 − γ) = 100.
        assert!((total - 100.0).abs() < 1e-9, "W̄ = {total}");
        // The reference samples k with exactly these weights, normalised.
        let p = horizon_probs(10, 0.99, 100.0);
        for k in 0..10 {
            assert!((p[k] - w[k] / total).abs() < 1e-6);
        }
        // c = 1: one weight, 1/(1−γ).
        let (w1, t1) = paper_weights(1, 0.9);
        assert!((w1[0] - 10.0).abs() < 1e-9 && (t1 - 10.0).abs() < 1e-9);
    }

    /// f and φ on two threads give the same bits as on one (resume treats `parallel` as free).
    #[test]
    fn parallel_changes_no_number() {
        let mut params = Vec::new();
        for parallel in [false, true] {
            let mut rng = Rng::seed_from_u64(8);
            let mut n = norl(
                &mut rng,
                4,
                NorlConfig {
                    variant: NorlVariant::Paper,
                    predictor: PredictorConfig {
                        parallel,
                        f_hidden: vec![32],
                        phi_hidden: vec![32],
                        ..Default::default()
                    },
                    ..Default::default()
                },
            );
            for _ in 0..20 {
                let (b, _) = segments(50, 4, &mut rng);
                n.update(&b, &mut rng, &mut goalspace_core::NoMetrics).unwrap();
            }
            params.push((n.st.f.params.clone(), n.st.phi.params.clone()));
        }
        assert!(params[0] == params[1], "parallel norl differs from serial");
    }

    /// The objective J = close + mean_b L_b when every prediction is exact (segments that stand
    /// still, φ ≡ 0, so ψ_b = f(target_b)) and f is scaled by α. Eq. 15 literally (S̃ without the
    /// batch's targets): J falls without bound as α grows, which is how f spreads online. With
    /// the targets in S̃ (the reference's memory does the same): J ≥ −ln|S̃| for every α.
    #[test]
    fn batch_partition_is_bounded_only_with_the_targets() {
        let (nb, c) = (20, 4);
        let mut rng = Rng::seed_from_u64(5);
        let (mut b, _) = segments(nb, c, &mut rng);
        for i in 0..nb {
            let s = b.start[i * OBS_DIM..(i + 1) * OBS_DIM].to_vec();
            b.end[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&s);
            for k in 0..c {
                let o = (i * c + k) * OBS_DIM;
                b.states[o..o + OBS_DIM].copy_from_slice(&s);
            }
        }
        let mut hz: Vec<usize> = (0..nb).map(|i| 1 + i % c).collect();
        hz.extend((0..nb).map(|i| i % (c + 1)));
        let objective = |targets: bool, rng: &mut Rng| {
            let mut n = norl(
                rng,
                c,
                NorlConfig {
                    partition: Auto::Value(Partition::Batch),
                    horizon: Auto::Value(Horizon::Sampled),
                    partition_targets: targets,
                    predictor: PredictorConfig {
                        f_hidden: vec![16],
                        phi_hidden: vec![16],
                        ..Default::default()
                    },
                    ..Default::default()
                },
            );
            let last = n.st.f.params.len() - (16 * 2 + 2);
            for p in n.st.f.params[last..].iter_mut() {
                *p = rng.gen_range(-0.5..0.5);
            }
            n.st.phi.params.iter_mut().for_each(|p| *p = 0.0);
            let base = n.st.f.params.clone();
            let mut j = Vec::new();
            for alpha in [1.0f32, 10.0, 100.0] {
                for (p, q) in n.st.f.params[last..].iter_mut().zip(&base[last..]) {
                    *p = alpha * q;
                }
                n.horizon = hz.clone();
                let (_, close, _) = n.loss(&b);
                assert!(close.abs() < 1e-4, "every prediction is exact: close = {close}");
                j.push(close + n.log_z.iter().sum::<f32>() / nb as f32);
            }
            j
        };
        let floor = -((2 * nb - 1) as f32).ln();
        let with = objective(true, &mut rng.clone());
        let literal = objective(false, &mut rng);
        assert!(with.iter().all(|&v| v >= floor - 1e-4), "with the targets J = {with:?}, floor {floor}");
        assert!(literal[0] > literal[1] && literal[1] > literal[2], "literal J = {literal:?}");
        assert!(literal[2] < 10.0 * floor, "literal J = {literal:?} keeps falling (floor {floor})");
    }

    fn fd_check(variant: NorlVariant, partition: Option<Partition>, horizon: Option<Horizon>) {
        let mut rng = Rng::seed_from_u64(3);
        let mut n = norl(
            &mut rng,
            4,
            NorlConfig {
                variant,
                partition: partition.map_or(Auto::AUTO, Auto::Value),
                horizon: horizon.map_or(Auto::AUTO, Auto::Value),
                memory_size: 16,
                predictor: PredictorConfig { f_hidden: vec![16], phi_hidden: vec![16], ..Default::default() },
                ..Default::default()
            },
        );
        // Larger weights than the init so the Huber's quadratic and linear parts both show up.
        for net in [&mut n.st.f, &mut n.st.phi] {
            for p in net.params.iter_mut() {
                *p = rng.gen_range(-0.5..0.5);
            }
        }
        let (b, _) = segments(6, 4, &mut rng);
        let mem: Vec<f32> = (0..32).map(|_| rng.gen_range(-1.0..1.0)).collect();
        n.set_memory(&mem);
        // Sampled horizons, then (batch partition) each segment's negative position.
        let hz = vec![1, 4, 2, 3, 4, 1, 0, 2, 4, 1, 3, 2];
        n.loss_at(&b, &hz);
        n.freeze_log_partition(true);
        n.grads_at(&b, &hz);
        let (gf, gp) = (n.st.f.grads.clone(), n.st.phi.grads.clone());
        let tol = goalspace_core::gradcheck::Tolerance { abs: 3e-3, rel: 0.02 };
        let mut checked = 0;
        for (which, g) in [gf, gp].iter().enumerate() {
            fn net(n: &mut Norl, which: usize) -> &mut Vec<f32> {
                if which == 0 { &mut n.st.f.params } else { &mut n.st.phi.params }
            }
            let x = net(&mut n, which).clone();
            let mut loss = |p: &[f32]| {
                net(&mut n, which).copy_from_slice(p);
                n.loss_at(&b, &hz) as f64
            };
            let what = format!("{variant:?} {partition:?} {horizon:?}: net {which}");
            checked +=
                goalspace_core::gradcheck::check(&what, &mut loss, &x, g, 1e-3, 7, tol).unwrap().coordinates;
            net(&mut n, which).copy_from_slice(&x);
        }
        assert!(checked > 20);
    }

    /// The attractive distance D(ψ_b, f(s_b+k)) over the negatives' D(ψ_b, f(s_(b−1)+k)) on held-out
    /// segments at k = c: a scale-free measure of how well ψ predicts where the segment ends.
    #[allow(clippy::needless_range_loop)]
    fn predictive_ratio(n: &mut Norl, held: &SegmentBatch) -> f32 {
        // Read with the reference's loss at k = c, whatever the learner trains with.
        let (pa, we) = (n.partition, n.weighted);
        n.partition = Partition::Memory;
        n.weighted = false;
        n.horizon = vec![n.cfg.meta_period; held.len];
        let mem = n.st.memory.clone();
        let (_, close, _) = n.loss(held);
        n.st.memory = mem;
        n.partition = pa;
        n.weighted = we;
        let (mut g, mut z) = (vec![0.0; 2], vec![0.0; 2]);
        let mut neg = 0.0;
        for i in 1..held.len {
            for j in 0..2 {
                z[j] = n.psi[i * 2 + j] - n.e2[(i - 1) * 2 + j];
            }
            neg += distance(&z, n.cfg.predictor.tau, n.cfg.predictor.kappa, &mut g);
        }
        close / (neg / (held.len - 1) as f32)
    }

    /// The objective's scale-free form on held-out segments at k = c: the negative log-likelihood
    /// of each target under K(s′ | s, π) ∝ exp(−D(f(s′), ψ)) normalised over the held-out
    /// targets, mean_i [D(ψ_i, f(s′_i)) + log mean_j exp(−D(ψ_i, f(s′_j)))]. ≈ 0 when f tells
    /// nothing apart, → −ln N when every prediction singles out its own target. (The training
    /// loss itself is not scale-free: its log-partition moves with f, so it need not fall.)
    fn held_out_nll(n: &mut Norl, held: &SegmentBatch) -> f64 {
        predictive_ratio(n, held);
        let mut g = vec![0.0; 2];
        let mut z = vec![0.0; 2];
        let rows = held.len;
        let mut total = 0.0f64;
        for i in 0..rows {
            let d: Vec<f64> = (0..rows)
                .map(|j| {
                    for (k, zk) in z.iter_mut().enumerate() {
                        *zk = n.psi[i * 2 + k] - n.e2[j * 2 + k];
                    }
                    distance(&z, n.cfg.predictor.tau, n.cfg.predictor.kappa, &mut g) as f64
                })
                .collect();
            let m = d.iter().cloned().fold(f64::INFINITY, f64::min);
            let lse = (d.iter().map(|v| (-(v - m)).exp()).sum::<f64>() / rows as f64).ln() - m;
            total += d[i] + lse;
        }
        total / rows as f64
    }

    /// With φ ≡ 0 (ψ = f(s_t)), g = 0 and a memory whose rows all equal v, eq. 18 reduces to
    /// r = −w_k·D(f(s_t) − v): L = −D(ψ − v) and the goal and prediction terms cancel.
    #[test]
    fn eq18_reward_has_its_known_value() {
        let mut rng = Rng::seed_from_u64(8);
        let mut n = norl(
            &mut rng,
            3,
            NorlConfig {
                variant: NorlVariant::Paper,
                partition: Auto::Value(Partition::Memory),
                memory_size: 4,
                ..Default::default()
            },
        );
        assert!(n.segment_reward().is_some());
        n.st.phi.params.fill(0.0);
        for p in n.st.f.params.iter_mut() {
            *p = rng.gen_range(-0.5..0.5);
        }
        let (mut b, _) = segments(4, 3, &mut rng);
        b.goal = vec![0.0; 8];
        let v = [0.3f32, -0.2];
        n.set_memory(&v.repeat(4));
        let k = [1, 3, 2, 3];
        let mut r = vec![0.0; 4];
        n.segment_low_reward(&b, &k, &mut r);
        let mut f = vec![0.0; 8];
        n.encode(&b.start, 4, &mut f);
        let mut g = [0.0; 2];
        for i in 0..4 {
            let d = distance(&[f[2 * i] - v[0], f[2 * i + 1] - v[1]], 2.0, 0.1, &mut g);
            let w = if k[i] == 3 { 100.0 } else { 1.0 };
            assert!((r[i] + w * d).abs() < 1e-3 * (1.0 + w * d), "element {i}: {} vs {}", r[i], -w * d);
        }
        // A goal that points where the segment went raises the reward.
        let mut fk = vec![0.0; 2];
        n.encode(b.state_at(0, 1), 1, &mut fk);
        b.goal[0] = fk[0] - f[0];
        b.goal[1] = fk[1] - f[1];
        let mut r2 = vec![0.0; 4];
        n.segment_low_reward(&b, &k, &mut r2);
        assert!(r2[0] >= r[0], "{} < {}", r2[0], r[0]);
        // The reference variant keeps the per-step reward.
        assert!(norl(&mut rng, 3, NorlConfig::default()).segment_reward().is_none());
    }

    #[test]
    fn learns_the_hidden_xy_and_its_held_out_loss_falls() {
        learns_the_hidden_xy(NorlVariant::Reference);
    }

    #[test]
    fn paper_variant_learns_the_hidden_xy() {
        learns_the_hidden_xy(NorlVariant::Paper);
    }

    /// Keeps every `repr/loss` value.
    struct Losses(Vec<f64>);
    impl MetricSink for Losses {
        fn record(&mut self, name: &'static str, value: f64) {
            if name == "repr/loss" {
                self.0.push(value);
            }
        }
    }

    /// On the sheared test data (raw observations predict x,y with affine R² ≈ 0.78), f must
    /// recover them clearly better than the raw observation does, and the loss must fall.
    /// lr 1e-3, not the default 1e-4: at 1e-4 the same R² takes ≈ 10× the updates, more than a
    /// test should spend; the learning rate is the optimiser's, not part of what is tested.
    fn learns_the_hidden_xy(variant: NorlVariant) {
        let mut rng = Rng::seed_from_u64(4);
        let (updates, lr) = (2000, 1e-3);
        let mut n = norl(
            &mut rng,
            10,
            NorlConfig {
                variant,
                predictor: PredictorConfig { lr, ..Default::default() },
                ..Default::default()
            },
        );
        let (held, held_xy) = segments(500, 10, &mut rng);
        let raw = affine_r2_raw(&held.start, &held_xy);
        let mut f = vec![0.0; 1000];
        let mut m = Losses(Vec::new());
        let r0 = predictive_ratio(&mut n, &held);
        let nll0 = held_out_nll(&mut n, &held);
        let mut ratios = Vec::new();
        for it in 0..updates {
            let (b, _) = segments(100, 10, &mut rng);
            n.update(&b, &mut rng, &mut m).unwrap();
            if it % (updates / 4) == updates / 4 - 1 {
                ratios.push(predictive_ratio(&mut n, &held));
            }
        }
        n.encode(&held.start, 500, &mut f);
        let r2 = affine_r2(&f, &held_xy);
        let nll = held_out_nll(&mut n, &held);
        assert!(m.0.iter().all(|v| v.is_finite()) && !m.0.is_empty(), "training losses {:?}", &m.0[..5]);
        println!(
            "{variant:?}: affine R² {r2} (raw obs {raw}), held-out NLL {nll0} -> {nll}, ratios {r0} -> {ratios:?}"
        );
        assert!(raw < 0.8, "the data must hide x,y from an affine map: {raw}");
        assert!(r2 >= 0.85 && r2 > raw + 0.05, "{variant:?}: affine R² {r2} (raw obs {raw})");
        assert!(nll0.abs() < 0.5, "at init f tells nothing apart: {nll0}");
        assert!(
            nll < nll0 - 1.0,
            "{variant:?}: the held-out loss must fall: {nll0} -> {nll} (floor −ln 500 = −6.2)"
        );
        // The attractive term relative to the negatives must fall from ≈ 1 to well below.
        assert!(r0 > 0.7, "at init ψ predicts nothing: {r0}");
        let last = *ratios.last().unwrap();
        assert!(last < 0.3 && last < r0, "{variant:?}: attractive/negative distance {r0} -> {ratios:?}");
    }

    fn affine_r2_raw(x: &[f32], xy: &[[f32; 2]]) -> f64 {
        let t: Vec<f32> = xy.iter().flatten().copied().collect();
        let all: Vec<usize> = (0..xy.len()).collect();
        goalspace_core::fidelity::affine_r2(x, OBS_DIM, &t, 2, &all, &all)
    }
}
