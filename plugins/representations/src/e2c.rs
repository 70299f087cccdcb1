//! Embed to Control (Watter et al. 2015), the E2C baseline (paper: Baselines).
//!
//! On a segment (s_t, u, s_{t+c}) with u = the c actions of the segment (scaled by the action
//! half-range), so E2C sees exactly the data norl's φ sees:
//! - encoder q(z | x) = N(μ(x), diag e^(lv(x))) on the standardized observation (as the VAE's);
//! - transition net h(z̄) → (A, B, o) with A = I + h_A, z̄ ~ q(z | x_t), and the locally linear
//!   step ẑ = A z̄ + B u + o, i.e. q̂(ẑ | z̄, u) = N(A μ_t + B u + o, A Σ_t Aᵀ);
//! - decoder p(x | z): a Gaussian with learned variance per dim (as the VAE's, see vae.rs).
//!
//! Loss per segment (E2C eq. 12): reconstruction_weight·[−log p(x_t | z̄) − log p(x_{t+c} | ẑ)]
//! + prior_weight·KL(q(z | x_t) ‖ N(0, I)) + transition_weight·KL(q̂(ẑ | z̄, u) ‖ q(z | x_{t+c})).
//!
//! f(s) = μ(s).

use crate::vae::{Stats, encode_mean, gaussian_nll};
use crate::{non_negative, positive, shape};
use goalspace_core::nn::{Adam, Mlp, MlpSpec};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{
    AgentHints, BoxSpace, EnvSpec, Error, MetricSink, PluginConfig, RepresentationLearner, Result, Rng,
};
use serde::{Deserialize, Serialize};

/// Settings of `e2c`.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct E2cConfig {
    /// Dimension of f(s) and of the goals (the paper: 2).
    pub goal_dim: usize,
    /// Goals g ∈ [−goal_range, goal_range]^goal_dim (the latent is ≈ N(0, 1)).
    pub goal_range: f32,
    /// Suggested meta exploration std in goal units (the agent's `meta_explore_std = "auto"` takes it).
    pub meta_explore_std: f32,
    /// Encoder and decoder hidden layers.
    pub hidden: Vec<usize>,
    /// Number format of the networks' matrix multiplies: `"f32"`, or `"bf16"` (AMX tiles, f32
    /// sums, f32 master weights and Adam; f32 where the CPU has no AMX).
    pub precision: goalspace_core::nn::Precision,
    /// Transition net h hidden layers.
    pub transition_hidden: Vec<usize>,
    /// Adam learning rate (reference: 1e-4).
    pub lr: f32,
    /// Weight of the two reconstruction terms.
    pub reconstruction_weight: f32,
    /// Weight of the KL of q(z | x_t) to the N(0, I) prior.
    pub prior_weight: f32,
    /// λ of E2C eq. 12 (the transition-consistency KL weight).
    pub transition_weight: f32,
    /// c: the transition spans one segment of c actions; the agent's meta period, given at
    /// build (not a setting).
    #[serde(skip)]
    #[schemars(skip)]
    pub meta_period: usize,
}

impl Default for E2cConfig {
    fn default() -> Self {
        Self {
            meta_period: 10,
            goal_dim: 2,
            goal_range: 3.0,
            meta_explore_std: 1.0,
            hidden: vec![100, 100],
            transition_hidden: vec![100, 100],
            precision: goalspace_core::nn::Precision::F32,
            lr: 1e-3,
            reconstruction_weight: 1.0,
            prior_weight: 1.0,
            transition_weight: 0.25,
        }
    }
}

impl PluginConfig for E2cConfig {
    const PRECISION: &'static [&'static str] = &["precision"];

    fn validate(&self) -> Vec<(String, String)> {
        let mut p = positive(&[
            ("goal_range", self.goal_range),
            ("lr", self.lr),
            ("meta_explore_std", self.meta_explore_std),
        ]);
        p.extend(non_negative(&[
            ("reconstruction_weight", self.reconstruction_weight),
            ("prior_weight", self.prior_weight),
            ("transition_weight", self.transition_weight),
        ]));
        p.extend(shape(
            self.goal_dim,
            &[("hidden", &self.hidden), ("transition_hidden", &self.transition_hidden)],
        ));
        p
    }
}

#[derive(Clone, Serialize, Deserialize)]
struct State {
    enc: Mlp,
    dec: Mlp,
    trans: Mlp,
    enc_opt: Adam,
    dec_opt: Adam,
    trans_opt: Adam,
    stats: Stats,
    updates: u64,
}

/// Terms of one loss evaluation (means over the batch, unweighted).
#[derive(Clone, Copy, Debug, Default)]
pub struct E2cLoss {
    pub reconstruction: f32,
    pub kl: f32,
    pub transition_kl: f32,
    pub loss: f32,
}

pub struct E2c {
    cfg: E2cConfig,
    gd: usize,
    od: usize,
    /// Width of u: c × action dim.
    ud: usize,
    action_half: Vec<f32>,
    visible: Vec<f32>,
    space: BoxSpace,
    st: State,
    eps: Vec<f32>,
    x: Vec<f32>,
    u: Vec<f32>,
}

const LV_MAX: f32 = 10.0;
const MIN_DET: f32 = 1e-4;

/// ln |det A| and A⁻ᵀ (into `inv_t`) for a small d×d row-major matrix (Gauss–Jordan with
/// partial pivoting, `work` scratch); `None` when |det A| < MIN_DET.
fn log_det_inv_t(a: &[f32], d: usize, work: &mut Vec<f64>, inv_t: &mut [f32]) -> Option<f32> {
    work.clear();
    work.extend(a.iter().map(|&v| v as f64));
    work.extend((0..d * d).map(|q| if q / d == q % d { 1.0 } else { 0.0 }));
    let (m, inv) = work.split_at_mut(d * d);
    let mut log_det = 0.0f64;
    for col in 0..d {
        let piv = (col..d).max_by(|&p, &q| m[p * d + col].abs().total_cmp(&m[q * d + col].abs()))?;
        let pv = m[piv * d + col];
        if pv.abs() < 1e-12 {
            return None;
        }
        if piv != col {
            for j in 0..d {
                m.swap(piv * d + j, col * d + j);
                inv.swap(piv * d + j, col * d + j);
            }
        }
        log_det += pv.abs().ln();
        for j in 0..d {
            m[col * d + j] /= pv;
            inv[col * d + j] /= pv;
        }
        for r in 0..d {
            if r != col {
                let f = m[r * d + col];
                for j in 0..d {
                    m[r * d + j] -= f * m[col * d + j];
                    inv[r * d + j] -= f * inv[col * d + j];
                }
            }
        }
    }
    if (log_det as f32) < MIN_DET.ln() {
        return None;
    }
    for i in 0..d {
        for j in 0..d {
            inv_t[i * d + j] = inv[j * d + i] as f32;
        }
    }
    Some(log_det as f32)
}

impl E2c {
    pub fn new(cfg: E2cConfig, env: &EnvSpec, rng: &mut Rng) -> Result<Self> {
        let (od, gd) = (env.obs_dim(), cfg.goal_dim);
        let ud = cfg.meta_period * env.action_dim();
        let mut visible = env.obs.mask.clone();
        if let Some(t) = env.obs.time_index {
            visible[t] = 0.0;
        }
        let enc = Mlp::new(MlpSpec::new(od, &cfg.hidden, 2 * gd).with_mask(Some(visible.clone())), rng);
        let dec = Mlp::new(MlpSpec::new(gd, &cfg.hidden, 2 * od), rng);
        let trans = Mlp::new(MlpSpec::new(gd, &cfg.transition_hidden, gd * gd + gd * ud + gd), rng);
        let half = env.action.high.iter().zip(&env.action.low).map(|(h, l)| (0.5 * (h - l)).max(1e-6));
        let action_half: Vec<f32> = half.collect();
        let st = State {
            enc_opt: Adam::new(enc.num_params(), cfg.lr),
            dec_opt: Adam::new(dec.num_params(), cfg.lr),
            trans_opt: Adam::new(trans.num_params(), cfg.lr),
            enc,
            dec,
            trans,
            stats: Stats::new(od),
            updates: 0,
        };
        let mut st = st;
        for net in [&mut st.enc, &mut st.dec, &mut st.trans] {
            net.set_precision(cfg.precision);
        }
        Ok(Self {
            space: BoxSpace::symmetric(gd, cfg.goal_range),
            gd,
            od,
            ud,
            action_half,
            visible,
            cfg,
            st,
            eps: Vec::new(),
            x: Vec::new(),
            u: Vec::new(),
        })
    }

    /// u = the segment's actions over the action half-range (so B's entries are O(1)).
    fn scaled_actions(&mut self, actions: &[f32], rows: usize) {
        let ad = self.action_half.len();
        self.u.clear();
        self.u
            .extend(actions[..rows * self.ud].iter().enumerate().map(|(i, a)| a / self.action_half[i % ad]));
    }

    /// The loss on a batch (noise in `self.eps`: rows × d), gradients into the networks' `grads`
    /// (zeroed first).
    #[allow(clippy::needless_range_loop)] // index arithmetic across A, B, μ and Σ
    fn loss_and_grads(&mut self, batch: &SegmentBatch) -> E2cLoss {
        let (n, gd, od, ud) = (batch.len, self.gd, self.od, self.ud);
        let (wr, wp, wt) =
            (self.cfg.reconstruction_weight, self.cfg.prior_weight, self.cfg.transition_weight);
        let nf = n as f32;
        // Encoder on [x_t; x_{t+c}].
        let mut x = std::mem::take(&mut self.x);
        let mut both = Vec::with_capacity(2 * n * od);
        both.extend_from_slice(&batch.start[..n * od]);
        both.extend_from_slice(&batch.end[..n * od]);
        self.st.stats.standardize(&both, 2 * n, &mut x);
        self.scaled_actions(&batch.actions, n);
        let he = self.st.enc.forward(&x, None, 2 * n).to_vec();
        let mu = |r: usize, j: usize| he[r * 2 * gd + j];
        let lv = |r: usize, j: usize| he[r * 2 * gd + gd + j].clamp(-LV_MAX, LV_MAX);
        let lv_live = |r: usize, j: usize| he[r * 2 * gd + gd + j].abs() <= LV_MAX;
        let mut z = vec![0.0f32; n * gd];
        for r in 0..n {
            for j in 0..gd {
                z[r * gd + j] = mu(r, j) + (0.5 * lv(r, j)).exp() * self.eps[r * gd + j];
            }
        }
        // Transition: A = I + h_A(z̄), B, o.
        let tw = gd * gd + gd * ud + gd;
        let ht = self.st.trans.forward(&z, None, n).to_vec();
        let a_at = |r: usize, i: usize, j: usize| ht[r * tw + i * gd + j] + if i == j { 1.0 } else { 0.0 };
        let b_at = |r: usize, i: usize, k: usize| ht[r * tw + gd * gd + i * ud + k];
        let o_at = |r: usize, i: usize| ht[r * tw + gd * gd + gd * ud + i];
        // ẑ = A z̄ + B u + o (the decoder's input for x_{t+c}) and m = A μ + B u + o.
        let (mut zhat, mut m) = (vec![0.0f32; n * gd], vec![0.0f32; n * gd]);
        for r in 0..n {
            for i in 0..gd {
                let bu: f32 = (0..ud).map(|k| b_at(r, i, k) * self.u[r * ud + k]).sum::<f32>() + o_at(r, i);
                let (mut az, mut am) = (0.0, 0.0);
                for j in 0..gd {
                    az += a_at(r, i, j) * z[r * gd + j];
                    am += a_at(r, i, j) * mu(r, j);
                }
                zhat[r * gd + i] = az + bu;
                m[r * gd + i] = am + bu;
            }
        }
        // Decoder on [z̄; ẑ] against [x_t; x_{t+c}].
        let mut dec_in = z.clone();
        dec_in.extend_from_slice(&zhat);
        let xh = self.st.dec.forward(&dec_in, None, 2 * n);
        let mut d_dec = Vec::new();
        let rec = gaussian_nll(xh, &x, &self.visible, 2 * n, nf, &mut d_dec);
        for v in &mut d_dec {
            *v *= wr;
        }
        self.st.dec.zero_grad();
        self.st.dec.backward(&d_dec, true, true);
        let dz_dec = self.st.dec.dx().to_vec();
        let mut d_enc = vec![0.0f32; 2 * n * 2 * gd];
        let mut d_trans = vec![0.0f32; n * tw];
        let mut dz: Vec<f32> = dz_dec[..n * gd].to_vec();
        let (mut kl, mut tkl) = (0.0f32, 0.0f32);
        // Per-row scratch for A, A⁻ᵀ and the elimination.
        let (mut a, mut inv_t, mut work) = (vec![0.0f32; gd * gd], vec![0.0f32; gd * gd], Vec::new());
        for r in 0..n {
            let zh_grad = &dz_dec[(n + r) * gd..(n + r + 1) * gd];
            // Through ẑ = A z̄ + B u + o.
            for i in 0..gd {
                for j in 0..gd {
                    d_trans[r * tw + i * gd + j] += zh_grad[i] * z[r * gd + j];
                    dz[r * gd + j] += zh_grad[i] * a_at(r, i, j);
                }
                for k in 0..ud {
                    d_trans[r * tw + gd * gd + i * ud + k] += zh_grad[i] * self.u[r * ud + k];
                }
                d_trans[r * tw + gd * gd + gd * ud + i] += zh_grad[i];
            }
            // Prior KL on x_t.
            for j in 0..gd {
                let var = lv(r, j).exp();
                kl += 0.5 * (mu(r, j) * mu(r, j) + var - lv(r, j) - 1.0);
                d_enc[r * 2 * gd + j] += wp * mu(r, j) / nf;
                if lv_live(r, j) {
                    d_enc[r * 2 * gd + gd + j] += wp * 0.5 * (var - 1.0) / nf;
                }
            }
            // Transition KL(N(m, A Σ Aᵀ) ‖ N(μ′, Σ′)).
            let r2 = n + r;
            for (q, v) in a.iter_mut().enumerate() {
                *v = a_at(r, q / gd, q % gd);
            }
            let ld = log_det_inv_t(&a, gd, &mut work, &mut inv_t);
            let mut t = -(gd as f32);
            for i in 0..gd {
                let p = (-lv(r2, i)).exp();
                let e = mu(r2, i) - m[r * gd + i];
                let mut tr = 0.0;
                for j in 0..gd {
                    tr += a[i * gd + j] * a[i * gd + j] * lv(r, j).exp();
                }
                t += p * tr + p * e * e + lv(r2, i);
                let g = wt / nf;
                // ∂/∂μ′, ∂/∂lv′.
                d_enc[r2 * 2 * gd + i] += g * p * e;
                if lv_live(r2, i) {
                    d_enc[r2 * 2 * gd + gd + i] += g * 0.5 * (1.0 - p * tr - p * e * e);
                }
                // ∂/∂o, ∂/∂B, ∂/∂A (mean and covariance parts), ∂/∂μ through m, ∂/∂lv through Σ.
                d_trans[r * tw + gd * gd + gd * ud + i] -= g * p * e;
                for k in 0..ud {
                    d_trans[r * tw + gd * gd + i * ud + k] -= g * p * e * self.u[r * ud + k];
                }
                for j in 0..gd {
                    let s2 = lv(r, j).exp();
                    d_trans[r * tw + i * gd + j] += g * (p * a[i * gd + j] * s2 - p * e * mu(r, j));
                    d_enc[r * 2 * gd + j] -= g * p * e * a[i * gd + j];
                    if lv_live(r, j) {
                        d_enc[r * 2 * gd + gd + j] += g * 0.5 * p * a[i * gd + j] * a[i * gd + j] * s2;
                    }
                }
            }
            for j in 0..gd {
                t -= lv(r, j);
                if lv_live(r, j) {
                    d_enc[r * 2 * gd + gd + j] -= wt / nf * 0.5;
                }
            }
            // −2 ln |det A| (held constant where A is near singular).
            if let Some(l) = ld {
                t -= 2.0 * l;
                for q in 0..gd * gd {
                    d_trans[r * tw + q] -= wt / nf * inv_t[q];
                }
            } else {
                t -= 2.0 * MIN_DET.ln();
            }
            tkl += 0.5 * t;
        }
        // Back through h(z̄) into z̄, then z̄ = μ + σ ε into the encoder.
        self.st.trans.zero_grad();
        self.st.trans.backward(&d_trans, true, true);
        let dz_t = self.st.trans.dx();
        for r in 0..n {
            for j in 0..gd {
                let g = dz[r * gd + j] + dz_t[r * gd + j];
                d_enc[r * 2 * gd + j] += g;
                if lv_live(r, j) {
                    d_enc[r * 2 * gd + gd + j] += g * 0.5 * (0.5 * lv(r, j)).exp() * self.eps[r * gd + j];
                }
            }
        }
        self.st.enc.zero_grad();
        self.st.enc.backward(&d_enc, true, false);
        self.x = x;
        let (rec, kl, tkl) = (rec / nf, kl / nf, tkl / nf);
        E2cLoss { reconstruction: rec, kl, transition_kl: tkl, loss: wr * rec + wp * kl + wt * tkl }
    }

    fn check(&self, b: &SegmentBatch) -> Result<()> {
        if b.obs_dim != self.od || b.meta_period * b.action_dim != self.ud {
            return Err(Error::Dimension {
                what: "segments given to e2c (obs dim + meta period × action dim)".into(),
                got: b.obs_dim + b.meta_period * b.action_dim,
                expected: self.od + self.ud,
            });
        }
        Ok(())
    }

    /// One update; returns the loss terms before the step.
    pub fn train_on(&mut self, batch: &SegmentBatch, rng: &mut Rng) -> Result<E2cLoss> {
        self.check(batch)?;
        let od = self.od;
        for r in 0..batch.len {
            self.st.stats.push(&batch.start[r * od..(r + 1) * od]);
            self.st.stats.push(&batch.end[r * od..(r + 1) * od]);
        }
        self.eps.clear();
        for _ in 0..batch.len * self.gd {
            self.eps.push(goalspace_core::normal(rng));
        }
        let l = self.loss_and_grads(batch);
        if !l.loss.is_finite() {
            return Err(Error::NonFinite { what: "E2C loss".into(), step: self.st.updates });
        }
        self.st.enc_opt.step(&mut self.st.enc);
        self.st.dec_opt.step(&mut self.st.dec);
        self.st.trans_opt.step(&mut self.st.trans);
        self.st.updates += 1;
        Ok(l)
    }

    /// The loss terms with fixed noise `eps` (rows × d), gradients left in `grads`.
    pub fn evaluate(&mut self, batch: &SegmentBatch, eps: &[f32]) -> E2cLoss {
        self.eps = eps.to_vec();
        self.loss_and_grads(batch)
    }

    /// The predicted next latent A(μ) μ + B(μ) u + o(μ) from the segments' starts and actions.
    pub fn predict(&mut self, batch: &SegmentBatch) -> Vec<f32> {
        let (n, gd, ud) = (batch.len, self.gd, self.ud);
        let mut mu = vec![0.0; n * gd];
        self.encode(&batch.start, n, &mut mu);
        self.scaled_actions(&batch.actions, n);
        let tw = gd * gd + gd * ud + gd;
        let ht = self.st.trans.forward(&mu, None, n);
        let mut out = vec![0.0; n * gd];
        for r in 0..n {
            for i in 0..gd {
                let h = &ht[r * tw..(r + 1) * tw];
                let mut v = h[gd * gd + gd * ud + i] + mu[r * gd + i];
                for j in 0..gd {
                    v += h[i * gd + j] * mu[r * gd + j];
                }
                for k in 0..ud {
                    v += h[gd * gd + i * ud + k] * self.u[r * ud + k];
                }
                out[r * gd + i] = v;
            }
        }
        out
    }

    pub fn nets_mut(&mut self) -> [&mut Mlp; 3] {
        [&mut self.st.enc, &mut self.st.dec, &mut self.st.trans]
    }
}

impl RepresentationLearner for E2c {
    fn goal_dim(&self) -> usize {
        self.gd
    }
    fn goal_space(&self) -> &BoxSpace {
        &self.space
    }
    fn agent_hints(&self) -> Option<AgentHints> {
        Some(AgentHints { meta_explore_std: self.cfg.meta_explore_std, low_zero_xy: false })
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        encode_mean(&self.st.stats, &mut self.st.enc, &mut self.x, obs, rows, out);
    }
    fn trainable(&self) -> bool {
        true
    }
    fn update(&mut self, segments: &SegmentBatch, rng: &mut Rng, metrics: &mut dyn MetricSink) -> Result<()> {
        let l = self.train_on(segments, rng)?;
        metrics.record("repr/loss", l.loss as f64);
        metrics.record("repr/reconstruction", l.reconstruction as f64);
        metrics.record("repr/kl", l.kl as f64);
        metrics.record("repr/transition_kl", l.transition_kl as f64);
        Ok(())
    }
    fn save(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.st)
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        let st: State = goalspace_core::from_bytes(bytes, "E2C representation")?;
        if st.enc.spec != self.st.enc.spec
            || st.dec.spec != self.st.dec.spec
            || st.trans.spec != self.st.trans.spec
        {
            return Err(Error::Checkpoint(
                "the saved E2C networks have other shapes than this manifest builds".into(),
            ));
        }
        self.st = st;
        let p = self.cfg.precision;
        for net in self.nets_mut() {
            net.set_precision(p);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::env_spec;
    use rand::{Rng as _, SeedableRng};

    const A_TRUE: [[f32; 2]; 2] = [[0.9, -0.3], [0.3, 0.9]];
    const B_TRUE: [[f32; 2]; 2] = [[0.6, 0.0], [0.2, 0.5]];

    /// A linear system x′ = A x + B u seen through a fixed 6×2 linear mix plus small noise.
    fn linear_segments(n: usize, rng: &mut Rng) -> (SegmentBatch, Vec<[f32; 2]>, Vec<[f32; 2]>) {
        const MIX: [[f32; 2]; 6] =
            [[1.0, 0.5], [-0.3, 1.0], [0.7, -0.7], [0.2, 0.1], [1.5, 0.0], [0.0, -1.2]];
        let obs = |x: [f32; 2], rng: &mut Rng, out: &mut Vec<f32>| {
            for w in MIX {
                out.push(w[0] * x[0] + w[1] * x[1] + 0.02 * goalspace_core::normal(rng));
            }
        };
        let mut b = SegmentBatch { len: n, meta_period: 1, obs_dim: 6, action_dim: 2, ..Default::default() };
        let (mut xs, mut next) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let x = [rng.gen_range(-2.0..2.0f32), rng.gen_range(-2.0..2.0f32)];
            let u = [rng.gen_range(-1.0..1.0f32), rng.gen_range(-1.0..1.0f32)];
            let x2 = [
                A_TRUE[0][0] * x[0] + A_TRUE[0][1] * x[1] + B_TRUE[0][0] * u[0] + B_TRUE[0][1] * u[1],
                A_TRUE[1][0] * x[0] + A_TRUE[1][1] * x[1] + B_TRUE[1][0] * u[0] + B_TRUE[1][1] * u[1],
            ];
            obs(x, rng, &mut b.start);
            let l = b.start.len();
            b.states.extend_from_slice(&b.start[l - 6..]);
            b.actions.extend_from_slice(&u);
            obs(x2, rng, &mut b.end);
            xs.push(x);
            next.push(x2);
        }
        (b, xs, next)
    }

    fn e2c(c: usize, cfg: E2cConfig, rng: &mut Rng) -> E2c {
        E2c::new(E2cConfig { meta_period: c, ..cfg }, &env_spec(6), rng).unwrap()
    }

    #[test]
    fn recovers_a_linear_system_up_to_a_change_of_basis() {
        let mut rng = Rng::seed_from_u64(1);
        let mut m = e2c(
            1,
            E2cConfig { hidden: vec![64, 64], transition_hidden: vec![32], ..Default::default() },
            &mut rng,
        );
        let (held, held_x, held_next) = linear_segments(500, &mut rng);
        // Normalised transition error ‖μ(x′) − A μ − B u − o‖² / Var μ(x′) on held-out segments.
        let err = |m: &mut E2c| {
            let pred = m.predict(&held);
            let mut f = vec![0.0; 1000];
            m.encode(&held.end, 500, &mut f);
            let mean = [0, 1].map(|j| (0..500).map(|r| f[r * 2 + j]).sum::<f32>() / 500.0);
            let var: f32 = (0..1000).map(|q| (f[q] - mean[q % 2]).powi(2)).sum();
            let e: f32 = (0..1000).map(|q| (f[q] - pred[q]).powi(2)).sum();
            (e / var, pred, f)
        };
        let (warm, _, _) = linear_segments(100, &mut rng);
        m.train_on(&warm, &mut rng).unwrap();
        let (e0, _, _) = err(&mut m);
        for _ in 0..3000 {
            let (b, _, _) = linear_segments(100, &mut rng);
            m.train_on(&b, &mut rng).unwrap();
        }
        let (e1, pred, _) = err(&mut m);
        // The change of basis P: μ(x) → x, fitted by least squares on the held-out starts...
        let mut mu = vec![0.0; 1000];
        m.encode(&held.start, 500, &mut mu);
        let xs: Vec<f32> = held_x.iter().flatten().copied().collect();
        let idx: Vec<usize> = (0..500).collect();
        let r2_state = goalspace_core::fidelity::affine_r2(&mu, 2, &xs, 2, &idx, &idx);
        // ...maps the predicted latent step onto the true next state A x + B u.
        let nx: Vec<f32> = held_next.iter().flatten().copied().collect();
        let mut stacked_z = mu.clone();
        stacked_z.extend_from_slice(&pred);
        let mut stacked_x = xs.clone();
        stacked_x.extend_from_slice(&nx);
        let fit: Vec<usize> = (0..500).collect();
        let score: Vec<usize> = (500..1000).collect();
        let r2_dyn = goalspace_core::fidelity::affine_r2(&stacked_z, 2, &stacked_x, 2, &fit, &score);
        println!(
            "transition error {e0:.3} -> {e1:.4}; R² of μ to x {r2_state:.3}; R² of P(prediction) to A x + B u {r2_dyn:.3}"
        );
        assert!(e1 < 0.05 && e1 < 0.2 * e0, "transition error {e0} -> {e1}");
        assert!(r2_state > 0.95, "μ recovers the state up to an affine map: R² {r2_state}");
        assert!(r2_dyn > 0.9, "the same map takes the predicted latent to A x + B u: R² {r2_dyn}");
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = Rng::seed_from_u64(2);
        let mut m = e2c(
            1,
            E2cConfig {
                hidden: vec![8],
                transition_hidden: vec![8],
                prior_weight: 0.7,
                transition_weight: 1.3,
                ..Default::default()
            },
            &mut rng,
        );
        let (b, _, _) = linear_segments(7, &mut rng);
        m.train_on(&b, &mut rng).unwrap();
        for net in m.nets_mut() {
            for p in net.params.iter_mut() {
                *p = rng.gen_range(-0.4..0.4);
            }
        }
        let eps: Vec<f32> = (0..14).map(|_| goalspace_core::normal(&mut rng)).collect();
        m.evaluate(&b, &eps);
        let grads: Vec<Vec<f32>> = m.nets_mut().iter().map(|n| n.grads.clone()).collect();
        let tol = goalspace_core::gradcheck::Tolerance { abs: 3e-3, rel: 0.02 };
        let mut checked = 0;
        for (which, gw) in grads.iter().enumerate() {
            let x = m.nets_mut()[which].params.clone();
            let mut loss = |p: &[f32]| {
                m.nets_mut()[which].params.copy_from_slice(p);
                m.evaluate(&b, &eps).loss as f64
            };
            let what = format!("net {which}");
            checked +=
                goalspace_core::gradcheck::check(&what, &mut loss, &x, gw, 1e-3, 3, tol).unwrap().coordinates;
            m.nets_mut()[which].params.copy_from_slice(&x);
        }
        assert!(checked > 30);
    }

    #[test]
    fn log_det_and_inverse_of_a_known_matrix() {
        let (mut work, mut inv_t) = (Vec::new(), [0.0f32; 4]);
        let l = log_det_inv_t(&[2.0, 1.0, 0.0, 3.0], 2, &mut work, &mut inv_t).unwrap();
        assert!((l - 6f32.ln()).abs() < 1e-6);
        // A⁻¹ = [[1/2, −1/6], [0, 1/3]], so A⁻ᵀ = [[1/2, 0], [−1/6, 1/3]].
        for (a, b) in inv_t.iter().zip([0.5, 0.0, -1.0 / 6.0, 1.0 / 3.0]) {
            assert!((a - b).abs() < 1e-6);
        }
        assert!(log_det_inv_t(&[1.0, 2.0, 2.0, 4.0], 2, &mut work, &mut inv_t).is_none());
    }

    #[test]
    fn save_load_round_trips_exactly() {
        let mut rng = Rng::seed_from_u64(3);
        let mut m = e2c(1, E2cConfig::default(), &mut rng);
        for _ in 0..10 {
            let (b, _, _) = linear_segments(30, &mut rng);
            m.train_on(&b, &mut rng).unwrap();
        }
        let mut w = e2c(1, E2cConfig::default(), &mut Rng::seed_from_u64(8));
        w.load(&m.save()).unwrap();
        let (probe, _, _) = linear_segments(10, &mut rng);
        let (mut a, mut b) = (vec![0.0; 20], vec![0.0; 20]);
        m.encode(&probe.start, 10, &mut a);
        w.encode(&probe.start, 10, &mut b);
        assert_eq!(a, b);
        assert_eq!(m.predict(&probe), w.predict(&probe));
        let mut other = e2c(2, E2cConfig::default(), &mut rng);
        assert!(other.load(&m.save()).is_err());
        // Wrong segment shapes are refused with the dimensions.
        let (bad, _) = crate::testdata::segments(5, 3, &mut rng);
        assert!(matches!(m.train_on(&bad, &mut rng), Err(Error::Dimension { .. })));
    }
}
