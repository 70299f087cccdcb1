//! CPC-style variants of the paper's objective (paper: appendix; van den Oord et al. 2018).
//!
//! The same f, φ, ψ = f(s_t) + φ([a_t … a_{t+c−1}], s_t) and horizon sampler P(k) as `norl`'s
//! reference variant (docs/reference.md §4), with the loss replaced by InfoNCE over the batch:
//! element b's target s_{t+k_b} is its positive and the other elements' targets are its
//! negatives, L = mean_b [log Σ_j exp E(b, j) − E(b, b)]. Two energies:
//! - `distance`: E(b, j) = −D(ψ_b − f(s′_j)), norl's Huber distance (the paper: "similar");
//! - `dot`: E(b, j) = f(s′_j)ᵀ (W_k ψ_b + c_k), a learned linear map per horizon k (CPC's W_k,
//!   started at the identity; the paper: "worse").

pub use crate::Backend;
use crate::norl::{
    PredictorConfig, backward_pair, check_segments, distance, draw_horizon, forward_psi, horizon_cdf,
    horizon_probs, predictor_nets, step_pair,
};
use goalspace_core::nn::{Adam, Mlp, MlpSpec};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{
    AgentHints, BoxSpace, EnvSpec, Error, MetricSink, PluginConfig, RepresentationLearner, Result, Rng,
};
use serde::{Deserialize, Serialize};

/// The energy whose exp scores a (prediction, target) pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Energy {
    Distance,
    Dot,
}

/// Settings of `cpc` (network and horizon defaults: norl's, reference §4).
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct CpcConfig {
    /// `distance` | `dot`.
    pub energy: Energy,
    /// `native` (hand-derived gradients, `core::nn`) or `dfdx` (the same objective on the
    /// autodiff path, distance energy only; the same initial weights; for comparing engines).
    pub backend: Backend,
    #[serde(flatten)]
    pub predictor: PredictorConfig,
    /// c, the segments' length: the agent's meta period, given at build (not a setting).
    #[serde(skip)]
    #[schemars(skip)]
    pub meta_period: usize,
}

impl Default for CpcConfig {
    fn default() -> Self {
        Self {
            energy: Energy::Distance,
            backend: Backend::Native,
            predictor: PredictorConfig::default(),
            meta_period: 10,
        }
    }
}

impl PluginConfig for CpcConfig {
    const EXECUTION: &'static [&'static str] = &["parallel"];
    const PRECISION: &'static [&'static str] = &["precision"];

    fn validate(&self) -> Vec<(String, String)> {
        self.predictor.validate()
    }
}

#[derive(Clone, Serialize, Deserialize)]
struct State {
    f: Mlp,
    phi: Mlp,
    /// ψ → [W_1 ψ + c_1, …, W_c ψ + c_c] (dot energy only; unused otherwise).
    w: Mlp,
    f_opt: Adam,
    phi_opt: Adam,
    w_opt: Adam,
    updates: u64,
}

/// Terms of one loss evaluation.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpcLoss {
    pub loss: f32,
    /// Fraction of elements whose own target has the highest energy among the batch's.
    pub accuracy: f32,
}

pub struct Cpc {
    cfg: CpcConfig,
    od: usize,
    ad: usize,
    space: BoxSpace,
    cdf: Vec<f64>,
    st: State,
    horizon: Vec<usize>,
    f_in: Vec<f32>,
    phi_in: Vec<f32>,
    psi: Vec<f32>,
    scores: Vec<f32>,
    d_f: Vec<f32>,
    d_psi: Vec<f32>,
    d_w: Vec<f32>,
    // Scratch: f's outputs [starts; targets], the predictions, one distance's argument and gradient.
    fo: Vec<f32>,
    pred: Vec<f32>,
    zbuf: Vec<f32>,
    gbuf: Vec<f32>,
}

impl Cpc {
    pub fn new(cfg: CpcConfig, env: &EnvSpec, rng: &mut Rng) -> Result<Self> {
        let (od, ad, gd, c) = (env.obs_dim(), env.action_dim(), cfg.predictor.goal_dim, cfg.meta_period);
        let (f, phi) = predictor_nets(env, c, &cfg.predictor, rng)?;
        let mut w = Mlp::new(MlpSpec::new(gd, &[], c * gd), rng);
        // W_k = I, c_k = 0 (weights row-major in × out).
        w.params.fill(0.0);
        for k in 0..c {
            for q in 0..gd {
                w.params[q * c * gd + k * gd + q] = 1.0;
            }
        }
        let cdf = horizon_cdf(&horizon_probs(c, cfg.predictor.horizon_discount, cfg.predictor.tail_weight));
        let mut st = State {
            f_opt: Adam::new(f.num_params(), cfg.predictor.lr),
            phi_opt: Adam::new(phi.num_params(), cfg.predictor.lr),
            w_opt: Adam::new(w.num_params(), cfg.predictor.lr),
            f,
            phi,
            w,
            updates: 0,
        };
        for net in [&mut st.f, &mut st.phi, &mut st.w] {
            net.set_precision(cfg.predictor.precision);
        }
        Ok(Self {
            space: BoxSpace::symmetric(gd, cfg.predictor.goal_range),
            cfg,
            od,
            ad,
            cdf,
            st,
            horizon: Vec::new(),
            f_in: Vec::new(),
            phi_in: Vec::new(),
            psi: Vec::new(),
            scores: Vec::new(),
            d_f: Vec::new(),
            d_psi: Vec::new(),
            d_w: Vec::new(),
            fo: Vec::new(),
            pred: Vec::new(),
            zbuf: Vec::new(),
            gbuf: Vec::new(),
        })
    }

    fn draw_horizons(&mut self, b: usize, rng: &mut Rng) {
        self.horizon.clear();
        for _ in 0..b {
            self.horizon.push(draw_horizon(&self.cdf, rng));
        }
    }

    /// InfoNCE on `batch` with the horizons in `self.horizon`; gradients into the networks'
    /// `grads` (zeroed first).
    #[allow(clippy::needless_range_loop)] // index arithmetic across ψ, targets and scores
    fn loss_and_grads(&mut self, batch: &SegmentBatch) -> CpcLoss {
        let (b, od, gd, c) = (batch.len, self.od, self.cfg.predictor.goal_dim, self.cfg.meta_period);
        let (tau, kappa) = (self.cfg.predictor.tau, self.cfg.predictor.kappa);
        let dot = self.cfg.energy == Energy::Dot;
        // f on [starts; targets].
        self.f_in.clear();
        self.f_in.extend_from_slice(&batch.start[..b * od]);
        for i in 0..b {
            self.f_in.extend_from_slice(batch.state_at(i, self.horizon[i]));
        }
        forward_psi(
            self.cfg.predictor.parallel,
            (&mut self.st.f, &mut self.st.phi),
            batch,
            (&self.f_in, 2 * b),
            &mut self.phi_in,
            &mut self.psi,
        );
        self.fo.clear();
        self.fo.extend_from_slice(self.st.f.output());
        let tg = &self.fo[b * gd..];
        // The prediction each target is scored against: ψ_b itself, or W_k ψ_b + c_k.
        self.pred.clear();
        if dot {
            let wo = self.st.w.forward(&self.psi, None, b);
            for i in 0..b {
                let o = i * c * gd + (self.horizon[i] - 1) * gd;
                self.pred.extend_from_slice(&wo[o..o + gd]);
            }
        } else {
            self.pred.extend_from_slice(&self.psi);
        }
        let pred = &self.pred;
        // Energies E(i, j), then softmax over j.
        self.zbuf.resize(gd, 0.0);
        self.gbuf.resize(gd, 0.0);
        let (z, g) = (&mut self.zbuf, &mut self.gbuf);
        self.scores.clear();
        self.scores.resize(b * b, 0.0);
        for i in 0..b {
            for j in 0..b {
                self.scores[i * b + j] = if dot {
                    (0..gd).map(|q| tg[j * gd + q] * pred[i * gd + q]).sum()
                } else {
                    for q in 0..gd {
                        z[q] = pred[i * gd + q] - tg[j * gd + q];
                    }
                    -distance(z, tau, kappa, g)
                };
            }
        }
        self.d_f.clear();
        self.d_f.resize(2 * b * gd, 0.0);
        self.d_psi.clear();
        self.d_psi.resize(b * gd, 0.0);
        let (mut loss, mut hits) = (0.0f32, 0usize);
        let n = b as f32;
        for i in 0..b {
            let row = &self.scores[i * b..(i + 1) * b];
            let mx = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let s: f32 = row.iter().map(|v| (v - mx).exp()).sum();
            loss += mx + s.ln() - row[i];
            if row.iter().enumerate().all(|(j, &v)| j == i || v < row[i]) {
                hits += 1;
            }
            for j in 0..b {
                // ∂L/∂E(i, j) = (softmax_ij − δ_ij)/B.
                let ds = (((row[j] - mx).exp() / s) - if i == j { 1.0 } else { 0.0 }) / n;
                if dot {
                    for q in 0..gd {
                        self.d_f[(b + j) * gd + q] += ds * pred[i * gd + q];
                        self.d_psi[i * gd + q] += ds * tg[j * gd + q];
                    }
                } else {
                    for q in 0..gd {
                        z[q] = pred[i * gd + q] - tg[j * gd + q];
                    }
                    distance(z, tau, kappa, g);
                    // E = −D(ψ_i − t_j).
                    for q in 0..gd {
                        self.d_psi[i * gd + q] -= ds * g[q];
                        self.d_f[(b + j) * gd + q] += ds * g[q];
                    }
                }
            }
        }
        if dot {
            // Back through the per-horizon maps: only block k_i of row i carries a gradient.
            self.d_w.clear();
            self.d_w.resize(b * c * gd, 0.0);
            for i in 0..b {
                let o = i * c * gd + (self.horizon[i] - 1) * gd;
                self.d_w[o..o + gd].copy_from_slice(&self.d_psi[i * gd..(i + 1) * gd]);
            }
            self.st.w.zero_grad();
            self.st.w.backward(&self.d_w, true, true);
            self.d_psi.copy_from_slice(&self.st.w.dx()[..b * gd]);
        }
        // ψ = f(s_start) + φ.
        for i in 0..b * gd {
            self.d_f[i] += self.d_psi[i];
        }
        // f's cache still holds [starts; targets].
        backward_pair(
            self.cfg.predictor.parallel,
            (&mut self.st.f, &mut self.st.phi),
            &self.d_f,
            &self.d_psi,
        );
        CpcLoss { loss: loss / n, accuracy: hits as f32 / n }
    }

    /// The loss on `batch` at fixed horizons (gradients left in `grads`, nothing stepped).
    pub fn evaluate(&mut self, batch: &SegmentBatch, horizons: &[usize]) -> CpcLoss {
        self.horizon = horizons.to_vec();
        self.loss_and_grads(batch)
    }

    pub fn nets_mut(&mut self) -> [&mut Mlp; 3] {
        [&mut self.st.f, &mut self.st.phi, &mut self.st.w]
    }
}

impl RepresentationLearner for Cpc {
    fn goal_dim(&self) -> usize {
        self.cfg.predictor.goal_dim
    }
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
    fn update(&mut self, segments: &SegmentBatch, rng: &mut Rng, metrics: &mut dyn MetricSink) -> Result<()> {
        check_segments("cpc", segments, self.cfg.meta_period, self.ad)?;
        self.draw_horizons(segments.len, rng);
        let l = self.loss_and_grads(segments);
        if !l.loss.is_finite() {
            return Err(Error::NonFinite { what: "cpc representation loss".into(), step: self.st.updates });
        }
        let st = &mut self.st;
        step_pair(self.cfg.predictor.parallel, (&mut st.f, &mut st.phi), (&mut st.f_opt, &mut st.phi_opt));
        if self.cfg.energy == Energy::Dot {
            self.st.w_opt.step(&mut self.st.w);
        }
        self.st.updates += 1;
        metrics.record("repr/loss", l.loss as f64);
        metrics.record("repr/accuracy", l.accuracy as f64);
        Ok(())
    }
    fn save(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.st)
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        let st: State = goalspace_core::from_bytes(bytes, "cpc representation")?;
        if st.f.spec != self.st.f.spec || st.phi.spec != self.st.phi.spec || st.w.spec != self.st.w.spec {
            return Err(Error::Checkpoint(
                "the saved cpc networks have other shapes than this manifest builds".into(),
            ));
        }
        self.st = st;
        let p = self.cfg.predictor.precision;
        for net in self.nets_mut() {
            net.set_precision(p);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::{OBS_DIM, affine_r2, env_spec, segments};
    use rand::{Rng as _, SeedableRng};

    fn cpc(energy: Energy, c: usize, cfg: CpcConfig, rng: &mut Rng) -> Cpc {
        Cpc::new(CpcConfig { energy, meta_period: c, ..cfg }, &env_spec(OBS_DIM), rng).unwrap()
    }

    fn fd_check(energy: Energy) {
        let mut rng = Rng::seed_from_u64(3);
        let mut m = cpc(
            energy,
            4,
            CpcConfig {
                predictor: PredictorConfig { f_hidden: vec![16], phi_hidden: vec![16], ..Default::default() },
                ..Default::default()
            },
            &mut rng,
        );
        for net in m.nets_mut() {
            for p in net.params.iter_mut() {
                *p += rng.gen_range(-0.5..0.5);
            }
        }
        let (b, _) = segments(6, 4, &mut rng);
        let hz = [1, 4, 2, 3, 4, 1];
        m.evaluate(&b, &hz);
        let grads: Vec<Vec<f32>> = m.nets_mut().iter().map(|n| n.grads.clone()).collect();
        let nets = if energy == Energy::Dot { 3 } else { 2 };
        let tol = goalspace_core::gradcheck::Tolerance { abs: 3e-3, rel: 0.02 };
        let mut checked = 0;
        for (which, gw) in grads.iter().enumerate().take(nets) {
            let x = m.nets_mut()[which].params.clone();
            let mut loss = |p: &[f32]| {
                m.nets_mut()[which].params.copy_from_slice(p);
                m.evaluate(&b, &hz).loss as f64
            };
            let what = format!("{energy:?} net {which}");
            checked +=
                goalspace_core::gradcheck::check(&what, &mut loss, &x, gw, 1e-3, 5, tol).unwrap().coordinates;
            m.nets_mut()[which].params.copy_from_slice(&x);
        }
        assert!(checked > 20);
    }

    #[test]
    fn distance_energy_gradients_match_finite_differences() {
        fd_check(Energy::Distance);
    }

    #[test]
    fn dot_energy_gradients_match_finite_differences() {
        fd_check(Energy::Dot);
    }

    #[test]
    fn distance_energy_learns_the_hidden_xy() {
        let mut rng = Rng::seed_from_u64(4);
        let mut m = cpc(
            Energy::Distance,
            10,
            CpcConfig { predictor: PredictorConfig { lr: 1e-3, ..Default::default() }, ..Default::default() },
            &mut rng,
        );
        let (held, held_xy) = segments(100, 10, &mut rng);
        let hz = vec![10; 100];
        let before = m.evaluate(&held, &hz);
        let mut sink = goalspace_core::NoMetrics;
        for _ in 0..1000 {
            let (b, _) = segments(100, 10, &mut rng);
            m.update(&b, &mut rng, &mut sink).unwrap();
        }
        let after = m.evaluate(&held, &hz);
        let mut f = vec![0.0; 200];
        m.encode(&held.start, 100, &mut f);
        let r2 = affine_r2(&f, &held_xy);
        println!("InfoNCE {before:?} -> {after:?}, affine R² {r2:.3}");
        // At init every energy is ≈ equal: loss ≈ ln 100 = 4.6, accuracy ≈ 0.01.
        assert!(before.loss > 4.0, "{before:?}");
        assert!(after.loss < before.loss - 1.0 && after.accuracy > 0.1, "{before:?} -> {after:?}");
        assert!(r2 >= 0.9, "affine R² {r2}");
    }

    #[test]
    fn dot_energy_loss_falls() {
        let mut rng = Rng::seed_from_u64(5);
        let mut m = cpc(
            Energy::Dot,
            10,
            CpcConfig { predictor: PredictorConfig { lr: 1e-3, ..Default::default() }, ..Default::default() },
            &mut rng,
        );
        let (held, _) = segments(100, 10, &mut rng);
        let hz = vec![10; 100];
        let before = m.evaluate(&held, &hz);
        let mut sink = goalspace_core::NoMetrics;
        for _ in 0..600 {
            let (b, _) = segments(100, 10, &mut rng);
            m.update(&b, &mut rng, &mut sink).unwrap();
        }
        let after = m.evaluate(&held, &hz);
        println!("dot InfoNCE {before:?} -> {after:?}");
        assert!(after.loss < before.loss - 0.5, "{before:?} -> {after:?}");
    }

    #[test]
    fn save_load_round_trips_exactly() {
        let mut rng = Rng::seed_from_u64(6);
        let mut m = cpc(Energy::Dot, 3, CpcConfig::default(), &mut rng);
        let mut sink = goalspace_core::NoMetrics;
        for _ in 0..5 {
            let (b, _) = segments(20, 3, &mut rng);
            m.update(&b, &mut rng, &mut sink).unwrap();
        }
        let mut w = cpc(Energy::Dot, 3, CpcConfig::default(), &mut Rng::seed_from_u64(9));
        w.load(&m.save()).unwrap();
        let (probe, _) = segments(10, 3, &mut rng);
        let (mut a, mut b) = (vec![0.0; 20], vec![0.0; 20]);
        m.encode(&probe.start, 10, &mut a);
        w.encode(&probe.start, 10, &mut b);
        assert_eq!(a, b);
        let mut other = cpc(Energy::Dot, 4, CpcConfig::default(), &mut rng);
        assert!(other.load(&m.save()).is_err());
    }
}
