//! The E2E baseline (paper: Baselines): f is trained only by the high level's RL gradient.
//!
//! The agent's meta actor and critic take [f(s)] (or [f(s), s] with `with_obs`) in place of s
//! (`MetaInput::Representation`), and after each meta critic step the agent hands
//! ∂(critic loss)/∂f(s_start) back through `apply_goal_gradient`; f takes one Adam step on it.
//! The goals, the goal transition, the relabelling and the low-level reward use the same f, as
//! for every learner. f has no loss of its own, so `update` (the per-step representation
//! update) does nothing.

use crate::{positive, shape};
use goalspace_core::nn::{Adam, Mlp, MlpSpec};
use goalspace_core::{
    AgentHints, BoxSpace, EndToEnd, EnvSpec, Error, MetricSink, PluginConfig, RepresentationLearner, Result,
    Rng,
};
use serde::{Deserialize, Serialize};

/// Settings of `e2e`.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct E2eConfig {
    /// Dimension of f(s) and of the goals (the paper: 2).
    pub goal_dim: usize,
    /// Goals g ∈ [−goal_range, goal_range]^goal_dim (reference: ±10).
    pub goal_range: f32,
    /// Suggested meta exploration std in goal units (the agent's `meta_explore_std = "auto"` takes it).
    pub meta_explore_std: f32,
    /// Whether the meta networks also see the raw observation beside f(s).
    pub with_obs: bool,
    /// Hidden widths of f.
    pub hidden: Vec<usize>,
    /// Number format of the networks' matrix multiplies: `"f32"`, or `"bf16"` (AMX tiles, f32
    /// sums, f32 master weights and Adam; f32 where the CPU has no AMX).
    pub precision: goalspace_core::nn::Precision,
    /// Adam learning rate of f (its gradient is the meta critic's).
    pub lr: f32,
}

impl Default for E2eConfig {
    fn default() -> Self {
        Self {
            goal_dim: 2,
            goal_range: 10.0,
            meta_explore_std: 5.0,
            with_obs: false,
            hidden: vec![100, 100],
            precision: goalspace_core::nn::Precision::F32,
            lr: 1e-4,
        }
    }
}

impl PluginConfig for E2eConfig {
    const PRECISION: &'static [&'static str] = &["precision"];

    fn validate(&self) -> Vec<(String, String)> {
        let mut p = positive(&[
            ("goal_range", self.goal_range),
            ("lr", self.lr),
            ("meta_explore_std", self.meta_explore_std),
        ]);
        p.extend(shape(self.goal_dim, &[("hidden", &self.hidden)]));
        p
    }
}

#[derive(Clone, Serialize, Deserialize)]
struct State {
    f: Mlp,
    opt: Adam,
    updates: u64,
}

pub struct E2e {
    cfg: E2eConfig,
    od: usize,
    space: BoxSpace,
    st: State,
}

impl E2e {
    pub fn new(cfg: E2eConfig, env: &EnvSpec, rng: &mut Rng) -> Result<Self> {
        let od = env.obs_dim();
        let mut mask = env.obs.mask.clone();
        if let Some(t) = env.obs.time_index {
            mask[t] = 0.0;
        }
        let mut f = Mlp::new(MlpSpec::new(od, &cfg.hidden, cfg.goal_dim).with_mask(Some(mask)), rng);
        // The output layer starts like a hidden one (U(±1/√fan_in)), not at U(±0.003): f's only
        // teacher is the meta critic, and a near-constant f would give the low level a constant
        // reward and the critic nothing to read.
        let fan_in = *cfg.hidden.last().unwrap_or(&od);
        let n = f.num_params();
        let (w0, bound) = (n - cfg.goal_dim - fan_in * cfg.goal_dim, 1.0 / (fan_in as f32).sqrt());
        for p in &mut f.params[w0..n - cfg.goal_dim] {
            *p = rand::Rng::gen_range(rng, -bound..bound);
        }
        let st = State { opt: Adam::new(n, cfg.lr), f, updates: 0 };
        let mut st = st;
        st.f.set_precision(cfg.precision);
        Ok(Self { space: BoxSpace::symmetric(cfg.goal_dim, cfg.goal_range), od, cfg, st })
    }
}

impl RepresentationLearner for E2e {
    fn goal_dim(&self) -> usize {
        self.cfg.goal_dim
    }
    fn goal_space(&self) -> &BoxSpace {
        &self.space
    }
    fn agent_hints(&self) -> Option<AgentHints> {
        Some(AgentHints { meta_explore_std: self.cfg.meta_explore_std, low_zero_xy: false })
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        let y = self.st.f.forward(obs, None, rows);
        out[..y.len()].copy_from_slice(y);
    }
    fn end_to_end(&mut self) -> Option<&mut dyn EndToEnd> {
        Some(self)
    }
    fn save(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.st)
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        let st: State = goalspace_core::from_bytes(bytes, "e2e representation")?;
        if st.f.spec != self.st.f.spec {
            return Err(Error::Checkpoint(
                "the saved e2e network has another shape than this manifest builds".into(),
            ));
        }
        self.st = st;
        self.st.f.set_precision(self.cfg.precision);
        Ok(())
    }
}

/// f learns only from the meta critic's gradient.
impl EndToEnd for E2e {
    fn with_obs(&self) -> bool {
        self.cfg.with_obs
    }
    fn apply_goal_gradient(
        &mut self,
        obs: &[f32],
        rows: usize,
        d_f: &[f32],
        metrics: &mut dyn MetricSink,
    ) -> Result<()> {
        let gd = self.cfg.goal_dim;
        if obs.len() < rows * self.od || d_f.len() != rows * gd {
            return Err(Error::Dimension {
                what: "e2e gradient (rows × goal dim)".into(),
                got: d_f.len(),
                expected: rows * gd,
            });
        }
        let norm = d_f.iter().map(|g| (*g as f64).powi(2)).sum::<f64>().sqrt();
        if !norm.is_finite() {
            return Err(Error::NonFinite { what: "e2e gradient into f".into(), step: self.st.updates });
        }
        self.st.f.forward(&obs[..rows * self.od], None, rows);
        self.st.f.zero_grad();
        self.st.f.backward(d_f, true, false);
        self.st.opt.step(&mut self.st.f);
        self.st.updates += 1;
        metrics.record("repr/grad_norm", norm);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::{OBS_DIM, env_spec, segments};
    use rand::{Rng as _, SeedableRng};

    /// Backprop of a given ∂L/∂f through f equals finite differences of L = Σ d_f · f(s).
    #[test]
    fn the_handed_gradient_reaches_f_exactly() {
        let mut rng = Rng::seed_from_u64(1);
        let mut e =
            E2e::new(E2eConfig { hidden: vec![8], ..Default::default() }, &env_spec(OBS_DIM), &mut rng)
                .unwrap();
        let (b, _) = segments(5, 2, &mut rng);
        let d_f: Vec<f32> = (0..10).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let lin = |e: &mut E2e| {
            let mut f = vec![0.0; 10];
            e.encode(&b.start, 5, &mut f);
            f.iter().zip(&d_f).map(|(a, b)| (a * b) as f64).sum::<f64>()
        };
        e.st.f.forward(&b.start, None, 5);
        e.st.f.zero_grad();
        e.st.f.backward(&d_f, true, false);
        let g = e.st.f.grads.clone();
        let x = e.st.f.params.clone();
        let mut loss = |p: &[f32]| {
            e.st.f.params.copy_from_slice(p);
            lin(&mut e)
        };
        let tol = goalspace_core::gradcheck::Tolerance { abs: 2e-3, rel: 0.01 };
        goalspace_core::gradcheck::check("f", &mut loss, &x, &g, 1e-3, 3, tol).unwrap();
        e.st.f.params.copy_from_slice(&x);
        // One step against the gradient lowers L.
        let before = lin(&mut e);
        e.apply_goal_gradient(&b.start, 5, &d_f, &mut goalspace_core::NoMetrics).unwrap();
        assert!(lin(&mut e) < before);
        assert!(e.apply_goal_gradient(&b.start, 5, &d_f[..4], &mut goalspace_core::NoMetrics).is_err());
        let nan = vec![f32::NAN; 10];
        assert!(matches!(
            e.apply_goal_gradient(&b.start, 5, &nan, &mut goalspace_core::NoMetrics),
            Err(Error::NonFinite { .. })
        ));
    }

    #[test]
    fn save_load_round_trips_exactly() {
        let mut rng = Rng::seed_from_u64(2);
        let mut e = E2e::new(E2eConfig::default(), &env_spec(OBS_DIM), &mut rng).unwrap();
        let (b, _) = segments(10, 2, &mut rng);
        let d_f: Vec<f32> = (0..20).map(|_| rng.gen_range(-1.0..1.0)).collect();
        e.apply_goal_gradient(&b.start, 10, &d_f, &mut goalspace_core::NoMetrics).unwrap();
        let mut w = E2e::new(E2eConfig::default(), &env_spec(OBS_DIM), &mut Rng::seed_from_u64(5)).unwrap();
        w.load(&e.save()).unwrap();
        let (mut x, mut y) = (vec![0.0; 20], vec![0.0; 20]);
        e.encode(&b.start, 10, &mut x);
        w.encode(&b.start, 10, &mut y);
        assert_eq!(x, y);
        let mut other =
            E2e::new(E2eConfig { hidden: vec![4], ..Default::default() }, &env_spec(OBS_DIM), &mut rng)
                .unwrap();
        assert!(other.load(&e.save()).is_err());
    }
}
