//! The VAE and β-VAE baselines (paper: Baselines; Kingma & Welling 2013, Higgins et al. 2017).
//!
//! Encoder: observation → hidden → (μ, log σ²) of a `goal_dim`-D latent; decoder: z → hidden →
//! (mean, log variance) per observation dim. f(s) = μ(s). Observations are standardized per dim
//! with running statistics of every state trained on (no gradient). The likelihood is Gaussian
//! and its variance **is learned**: the decoder outputs a log variance per dim and state (with a
//! fixed unit variance the VAE treats everything below the data's own spread as noise and encodes
//! almost nothing). Loss per state (the negative ELBO up to a constant):
//! Σ_i m_i·½[(x̂_i − x_i)² e^(−v_i) + v_i] + β·KL(N(μ, σ²) ‖ N(0, I)), m the visible dims (the
//! env's mask, time dropped). β = 1 is the plain VAE (`vae`), `beta_vae` defaults to β = 4.

use crate::{non_negative, positive, shape};
use goalspace_core::nn::{Adam, Mlp, MlpSpec};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{
    AgentHints, BoxSpace, EnvSpec, Error, MetricSink, PluginConfig, RepresentationLearner, Result, Rng,
};
use serde::{Deserialize, Serialize};

/// The default β of a registered name, as a type (one config type per name).
pub trait BetaDefault: Clone + std::fmt::Debug + Default + Send + Sync + 'static {
    const BETA: f32;
}
#[derive(Clone, Debug, Default)]
pub struct PlainVae;
impl BetaDefault for PlainVae {
    const BETA: f32 = 1.0;
}
#[derive(Clone, Debug, Default)]
pub struct BetaVae;
impl BetaDefault for BetaVae {
    const BETA: f32 = 4.0;
}

/// Settings of `vae` / `beta_vae`.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default, bound = "")]
#[schemars(bound = "")]
pub struct VaeConfig<B: BetaDefault = PlainVae> {
    /// Weight of the KL term (1: VAE; > 1: β-VAE).
    pub beta: f32,
    /// Dimension of f(s) and of the goals (the paper: 2).
    pub goal_dim: usize,
    /// Goals g ∈ [−goal_range, goal_range]^goal_dim: the latent is ≈ N(0, 1), so ±3 spans it.
    pub goal_range: f32,
    /// Suggested meta exploration std in latent units.
    pub meta_explore_std: f32,
    /// Hidden widths of the encoder and the decoder.
    pub hidden: Vec<usize>,
    /// Number format of the networks' matrix multiplies: `"f32"`, or `"bf16"` (AMX tiles, f32
    /// sums, f32 master weights and Adam; f32 where the CPU has no AMX).
    pub precision: goalspace_core::nn::Precision,
    /// Adam learning rate (reference: 1e-4).
    pub lr: f32,
    /// States per update: the start states of the agent's segment batch, or with `all_states`
    /// every state of every segment.
    pub all_states: bool,
    /// `native` (hand-derived gradients) or `dfdx` (the same loss on the autodiff path).
    pub backend: crate::Backend,
    #[serde(skip)]
    pub(crate) _b: std::marker::PhantomData<B>,
}

impl<B: BetaDefault> Default for VaeConfig<B> {
    fn default() -> Self {
        Self {
            beta: B::BETA,
            goal_dim: 2,
            goal_range: 3.0,
            meta_explore_std: 1.0,
            hidden: vec![100, 100],
            precision: goalspace_core::nn::Precision::F32,
            lr: 1e-3,
            all_states: false,
            backend: crate::Backend::Native,
            _b: std::marker::PhantomData,
        }
    }
}

impl<B: BetaDefault> PluginConfig for VaeConfig<B> {
    const PRECISION: &'static [&'static str] = &["precision"];

    fn validate(&self) -> Vec<(String, String)> {
        let mut p = positive(&[
            ("goal_range", self.goal_range),
            ("lr", self.lr),
            ("meta_explore_std", self.meta_explore_std),
        ]);
        p.extend(non_negative(&[("beta", self.beta)]));
        p.extend(shape(self.goal_dim, &[("hidden", &self.hidden)]));
        p
    }
}

/// Σ over rows and visible dims of the Gaussian NLL ½[(x̂ − x)² e^(−v) + v] (up to a constant),
/// the decoder's output per row being [means (od), log variances (od)] (log variances clamped to
/// [−8, 4]). Writes ∂(NLL/n)/∂output into `d_out` (rows × 2·od).
pub(crate) fn gaussian_nll(
    xh: &[f32],
    x: &[f32],
    visible: &[f32],
    rows: usize,
    n: f32,
    d_out: &mut Vec<f32>,
) -> f32 {
    let od = visible.len();
    let mut rec = 0.0f32;
    d_out.clear();
    d_out.resize(rows * 2 * od, 0.0);
    const LV: std::ops::RangeInclusive<f32> = -8.0..=4.0;
    for r in 0..rows {
        for i in 0..od {
            let m = visible[i];
            let (mean, v_raw) = (xh[r * 2 * od + i], xh[r * 2 * od + od + i]);
            let v = v_raw.clamp(*LV.start(), *LV.end());
            let e = mean - x[r * od + i];
            let prec = (-v).exp();
            rec += m * 0.5 * (e * e * prec + v);
            d_out[r * 2 * od + i] = m * e * prec / n;
            d_out[r * 2 * od + od + i] =
                if LV.contains(&v_raw) { m * 0.5 * (1.0 - e * e * prec) / n } else { 0.0 };
        }
    }
    rec
}

/// f(s) = μ(s): the encoder's first half (of [μ, log σ²]) on the standardized observation,
/// `x` being scratch. Shared by the VAE and E2C.
pub(crate) fn encode_mean(
    stats: &Stats,
    enc: &mut Mlp,
    x: &mut Vec<f32>,
    obs: &[f32],
    rows: usize,
    out: &mut [f32],
) {
    stats.standardize(obs, rows, x);
    let gd = enc.output_dim() / 2;
    let h = enc.forward(x, None, rows);
    for r in 0..rows {
        out[r * gd..(r + 1) * gd].copy_from_slice(&h[r * 2 * gd..r * 2 * gd + gd]);
    }
}

/// Running per-dim mean and variance (Welford), for standardizing observations.
#[derive(Clone, Serialize, Deserialize)]
pub struct Stats {
    n: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Stats {
    pub fn new(dim: usize) -> Self {
        Self { n: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim] }
    }
    /// Standardize `rows` observations into `out`.
    pub fn standardize(&self, obs: &[f32], rows: usize, out: &mut Vec<f32>) {
        let od = self.mean.len();
        out.clear();
        for r in 0..rows {
            for i in 0..od {
                out.push((obs[r * od + i] - self.mean[i] as f32) / self.std(i));
            }
        }
    }
    pub fn push(&mut self, x: &[f32]) {
        self.n += 1.0;
        for (i, &v) in x.iter().enumerate() {
            let d = v as f64 - self.mean[i];
            self.mean[i] += d / self.n;
            self.m2[i] += d * (v as f64 - self.mean[i]);
        }
    }
    fn std(&self, i: usize) -> f32 {
        if self.n < 2.0 { 1.0 } else { ((self.m2[i] / (self.n - 1.0)).sqrt() as f32).max(1e-3) }
    }
}

#[derive(Clone, Serialize, Deserialize)]
struct State {
    enc: Mlp,
    dec: Mlp,
    enc_opt: Adam,
    dec_opt: Adam,
    stats: Stats,
    updates: u64,
}

/// Terms of the last loss evaluation (means over the batch).
#[derive(Clone, Copy, Debug, Default)]
pub struct VaeLoss {
    pub reconstruction: f32,
    pub kl: f32,
    pub loss: f32,
}

pub struct Vae {
    beta: f32,
    gd: usize,
    od: usize,
    all_states: bool,
    /// 1 on the dims the likelihood scores (visible and not time).
    visible: Vec<f32>,
    space: BoxSpace,
    hints: AgentHints,
    precision: goalspace_core::nn::Precision,
    st: State,
    // Scratch.
    x: Vec<f32>,
    z: Vec<f32>,
    eps: Vec<f32>,
    d_out: Vec<f32>,
    d_enc: Vec<f32>,
}

impl Vae {
    pub fn new<B: BetaDefault>(cfg: VaeConfig<B>, env: &EnvSpec, rng: &mut Rng) -> Result<Self> {
        let (od, gd) = (env.obs_dim(), cfg.goal_dim);
        let mut visible = env.obs.mask.clone();
        if let Some(t) = env.obs.time_index {
            visible[t] = 0.0;
        }
        let enc = Mlp::new(MlpSpec::new(od, &cfg.hidden, 2 * gd).with_mask(Some(visible.clone())), rng);
        let dec = Mlp::new(MlpSpec::new(gd, &cfg.hidden, 2 * od), rng);
        let st = State {
            enc_opt: Adam::new(enc.num_params(), cfg.lr),
            dec_opt: Adam::new(dec.num_params(), cfg.lr),
            enc,
            dec,
            stats: Stats::new(od),
            updates: 0,
        };
        let mut st = st;
        st.enc.set_precision(cfg.precision);
        st.dec.set_precision(cfg.precision);
        Ok(Self {
            beta: cfg.beta,
            gd,
            od,
            all_states: cfg.all_states,
            visible,
            space: BoxSpace::symmetric(gd, cfg.goal_range),
            hints: AgentHints { meta_explore_std: cfg.meta_explore_std, low_zero_xy: false },
            precision: cfg.precision,
            st,
            x: Vec::new(),
            z: Vec::new(),
            eps: Vec::new(),
            d_out: Vec::new(),
            d_enc: Vec::new(),
        })
    }

    fn standardize(&self, obs: &[f32], rows: usize, out: &mut Vec<f32>) {
        self.st.stats.standardize(obs, rows, out)
    }

    /// Negative ELBO on `rows` observations with the noise in `self.eps`, gradients into the
    /// networks' `grads` (zeroed first).
    fn loss_and_grads(&mut self, obs: &[f32], rows: usize) -> VaeLoss {
        let (gd, beta) = (self.gd, self.beta);
        let mut x = std::mem::take(&mut self.x);
        self.standardize(obs, rows, &mut x);
        let h = self.st.enc.forward(&x, None, rows).to_vec();
        self.z.clear();
        for r in 0..rows {
            for j in 0..gd {
                let (mu, lv) = (h[r * 2 * gd + j], h[r * 2 * gd + gd + j].clamp(-10.0, 10.0));
                self.z.push(mu + (0.5 * lv).exp() * self.eps[r * gd + j]);
            }
        }
        let xh = self.st.dec.forward(&self.z, None, rows);
        let n = rows as f32;
        let mut kl = 0.0f32;
        let rec = gaussian_nll(xh, &x, &self.visible, rows, n, &mut self.d_out);
        self.st.dec.zero_grad();
        self.st.dec.backward(&self.d_out, true, true);
        let dz = self.st.dec.dx();
        self.d_enc.clear();
        self.d_enc.resize(rows * 2 * gd, 0.0);
        for r in 0..rows {
            for j in 0..gd {
                let (mu, lv_raw) = (h[r * 2 * gd + j], h[r * 2 * gd + gd + j]);
                let lv = lv_raw.clamp(-10.0, 10.0);
                let var = lv.exp();
                kl += 0.5 * (mu * mu + var - lv - 1.0);
                let g = dz[r * gd + j];
                self.d_enc[r * 2 * gd + j] = g + beta * mu / n;
                let dlv = g * 0.5 * (0.5 * lv).exp() * self.eps[r * gd + j] + beta * 0.5 * (var - 1.0) / n;
                self.d_enc[r * 2 * gd + gd + j] = if (-10.0..=10.0).contains(&lv_raw) { dlv } else { 0.0 };
            }
        }
        self.st.enc.zero_grad();
        let d_enc = std::mem::take(&mut self.d_enc);
        self.st.enc.backward(&d_enc, true, false);
        self.d_enc = d_enc;
        self.x = x;
        VaeLoss { reconstruction: rec / n, kl: kl / n, loss: (rec + beta * kl) / n }
    }

    /// One update on `obs` (rows × obs_dim); returns the loss terms before the step.
    pub fn train_on(&mut self, obs: &[f32], rows: usize, rng: &mut Rng) -> VaeLoss {
        for r in 0..rows {
            self.st.stats.push(&obs[r * self.od..(r + 1) * self.od]);
        }
        self.eps.clear();
        for _ in 0..rows * self.gd {
            self.eps.push(goalspace_core::normal(rng));
        }
        let l = self.loss_and_grads(obs, rows);
        self.st.enc_opt.step(&mut self.st.enc);
        self.st.dec_opt.step(&mut self.st.dec);
        self.st.updates += 1;
        l
    }

    /// The loss terms on `obs` with fixed noise `eps`, nothing updated (tests, evaluation).
    pub fn evaluate(&mut self, obs: &[f32], rows: usize, eps: &[f32]) -> VaeLoss {
        self.eps = eps.to_vec();
        self.loss_and_grads(obs, rows)
    }

    /// Encoder and decoder (gradient checks).
    pub fn nets_mut(&mut self) -> (&mut Mlp, &mut Mlp) {
        (&mut self.st.enc, &mut self.st.dec)
    }
}

impl RepresentationLearner for Vae {
    fn goal_dim(&self) -> usize {
        self.gd
    }
    fn goal_space(&self) -> &BoxSpace {
        &self.space
    }
    fn agent_hints(&self) -> Option<AgentHints> {
        Some(self.hints)
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        encode_mean(&self.st.stats, &mut self.st.enc, &mut self.x, obs, rows, out);
    }
    fn trainable(&self) -> bool {
        true
    }
    fn update(&mut self, segments: &SegmentBatch, rng: &mut Rng, metrics: &mut dyn MetricSink) -> Result<()> {
        if segments.obs_dim != self.od {
            return Err(Error::Dimension {
                what: "segments given to the VAE".into(),
                got: segments.obs_dim,
                expected: self.od,
            });
        }
        let l = if self.all_states {
            let rows = segments.len * segments.meta_period;
            let states = segments.states.clone();
            self.train_on(&states, rows, rng)
        } else {
            let start = segments.start.clone();
            self.train_on(&start, segments.len, rng)
        };
        if !l.loss.is_finite() {
            return Err(Error::NonFinite { what: "VAE loss".into(), step: self.st.updates });
        }
        metrics.record("repr/loss", l.loss as f64);
        metrics.record("repr/reconstruction", l.reconstruction as f64);
        metrics.record("repr/kl", l.kl as f64);
        Ok(())
    }
    fn save(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.st)
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        let st: State = goalspace_core::from_bytes(bytes, "VAE representation")?;
        if st.enc.spec != self.st.enc.spec || st.dec.spec != self.st.dec.spec {
            return Err(Error::Checkpoint(
                "the saved VAE networks have other shapes than this manifest builds".into(),
            ));
        }
        self.st = st;
        self.st.enc.set_precision(self.precision);
        self.st.dec.set_precision(self.precision);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng as _, SeedableRng};

    /// The last dim is the time feature (neither seen nor scored).
    fn spec(od: usize) -> EnvSpec {
        let mut s = EnvSpec::synthetic(od, 2);
        s.obs.time_index = Some(od - 1);
        s
    }

    /// Observations: a non-linear mix of a 2-D latent (x, y) plus small noise, then time.
    use crate::testdata::smooth_mix as data;

    fn vae(beta: f32, rng: &mut Rng) -> Vae {
        Vae::new(
            VaeConfig::<PlainVae> { beta, lr: 3e-3, hidden: vec![64, 64], ..Default::default() },
            &spec(5),
            rng,
        )
        .unwrap()
    }

    #[test]
    fn elbo_rises_on_data_with_a_known_latent() {
        let mut rng = Rng::seed_from_u64(1);
        let mut v = vae(1.0, &mut rng);
        let (held, xy) = data(500, &mut rng);
        let eps: Vec<f32> = (0..500 * 2).map(|_| goalspace_core::normal(&mut rng)).collect();
        // Standardization statistics from one pass first, so the held-out loss is comparable.
        let (warm, _) = data(100, &mut rng);
        v.train_on(&warm, 100, &mut rng);
        let before = v.evaluate(&held, 500, &eps);
        for _ in 0..1500 {
            let (b, _) = data(100, &mut rng);
            v.train_on(&b, 100, &mut rng);
        }
        let after = v.evaluate(&held, 500, &eps);
        assert!(after.loss < 0.5 * before.loss, "negative ELBO {before:?} -> {after:?}");
        // μ recovers the latent up to an affine map.
        let mut f = vec![0.0; 1000];
        v.encode(&held, 500, &mut f);
        let xy_flat: Vec<f32> = xy.iter().flat_map(|p| [p[0], p[1]]).collect();
        let idx: Vec<usize> = (0..500).collect();
        let r2 = goalspace_core::fidelity::affine_r2(&f, 2, &xy_flat, 2, &idx, &idx);
        println!("negative ELBO {:.3} -> {:.3}, affine R² {r2:.3}", before.loss, after.loss);
        assert!(r2 > 0.8, "affine R² of μ to the latent {r2}");
    }

    #[test]
    fn beta_controls_the_kl() {
        let kl = |beta: f32| {
            let mut rng = Rng::seed_from_u64(2);
            let mut v = vae(beta, &mut rng);
            let mut last = VaeLoss::default();
            for _ in 0..800 {
                let (b, _) = data(100, &mut rng);
                last = v.train_on(&b, 100, &mut rng);
            }
            last
        };
        let (k1, k8) = (kl(1.0), kl(8.0));
        println!("β = 1: {k1:?}; β = 8: {k8:?}");
        assert!(k8.kl < 0.6 * k1.kl, "β = 8 should squeeze the KL: {k1:?} vs {k8:?}");
        assert!(k8.reconstruction > k1.reconstruction, "and pay in reconstruction: {k1:?} vs {k8:?}");
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = Rng::seed_from_u64(3);
        let mut v = Vae::new(
            VaeConfig::<PlainVae> { beta: 2.0, hidden: vec![8], ..Default::default() },
            &spec(5),
            &mut rng,
        )
        .unwrap();
        let (obs, _) = data(7, &mut rng);
        v.train_on(&obs, 7, &mut rng);
        for net in [&mut v.st.enc, &mut v.st.dec] {
            for p in net.params.iter_mut() {
                *p = rng.gen_range(-0.5..0.5);
            }
        }
        let eps: Vec<f32> = (0..14).map(|_| goalspace_core::normal(&mut rng)).collect();
        v.evaluate(&obs, 7, &eps);
        let (ge, gdc) = (v.st.enc.grads.clone(), v.st.dec.grads.clone());
        let tol = goalspace_core::gradcheck::Tolerance { abs: 2e-3, rel: 0.02 };
        for (which, g) in [ge, gdc].iter().enumerate() {
            fn net(v: &mut Vae, which: usize) -> &mut Vec<f32> {
                if which == 0 { &mut v.st.enc.params } else { &mut v.st.dec.params }
            }
            let x = net(&mut v, which).clone();
            let mut loss = |p: &[f32]| {
                net(&mut v, which).copy_from_slice(p);
                v.evaluate(&obs, 7, &eps).loss as f64
            };
            goalspace_core::gradcheck::check(&format!("net {which}"), &mut loss, &x, g, 1e-3, 3, tol)
                .unwrap();
            net(&mut v, which).copy_from_slice(&x);
        }
    }

    #[test]
    fn save_load_round_trips_exactly() {
        let mut rng = Rng::seed_from_u64(4);
        let mut v = vae(1.0, &mut rng);
        for _ in 0..20 {
            let (b, _) = data(50, &mut rng);
            v.train_on(&b, 50, &mut rng);
        }
        let bytes = v.save();
        let mut w = vae(1.0, &mut Rng::seed_from_u64(99));
        w.load(&bytes).unwrap();
        let (probe, _) = data(30, &mut rng);
        let (mut a, mut b) = (vec![0.0; 60], vec![0.0; 60]);
        v.encode(&probe, 30, &mut a);
        w.encode(&probe, 30, &mut b);
        assert_eq!(a, b);
        let mut other =
            Vae::new(VaeConfig::<PlainVae> { hidden: vec![3], ..Default::default() }, &spec(5), &mut rng)
                .unwrap();
        assert!(other.load(&bytes).is_err());
    }
}
