//! `vae` / `beta_vae` with `backend = "dfdx"`: the loss of `vae.rs` (learned decoder variance,
//! standardized inputs, the KL weighted by β) on the autodiff path, from the same initial
//! weights and the same noise draws, so the two engines can be compared (tests below).

use crate::vae::{BetaDefault, Stats, VaeConfig};
use goalspace_autodiff::{Activation, Autodiff, Graph, Learner, Net, Var};
use goalspace_core::nn::{Mlp, MlpSpec};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{AgentHints, EnvSpec, Result, Rng};

pub struct VaeDfdx {
    enc: Net,
    dec: Net,
    stats: Stats,
    beta: f32,
    gd: usize,
    all_states: bool,
    /// 1 on the dims the likelihood scores (visible and not time).
    visible: Vec<f32>,
    /// Tests: this noise instead of drawn noise.
    pub fixed_noise: Option<Vec<f32>>,
}

/// The native learner's networks and initial weights (built by the same code from `rng`).
pub fn build<B: BetaDefault>(cfg: VaeConfig<B>, env: &EnvSpec, rng: &mut Rng) -> Result<Autodiff<VaeDfdx>> {
    let (od, gd) = (env.obs_dim(), cfg.goal_dim);
    let visible = env.obs.representation_mask();
    let enc = Mlp::new(MlpSpec::new(od, &cfg.hidden, 2 * gd).with_mask(Some(visible.clone())), rng);
    let dec = Mlp::new(MlpSpec::new(gd, &cfg.hidden, 2 * od), rng);
    let w = |i: usize, o: usize| [&[i][..], &cfg.hidden, &[o]].concat();
    let learner = VaeDfdx {
        enc: Net::from_params(&w(od, 2 * gd), Activation::Relu, &enc.params).with_input_mask(&visible),
        dec: Net::from_params(&w(gd, 2 * od), Activation::Relu, &dec.params),
        stats: Stats::new(od),
        beta: cfg.beta,
        gd,
        all_states: cfg.all_states,
        visible,
        fixed_noise: None,
    };
    let hints = AgentHints { meta_explore_std: cfg.meta_explore_std, low_zero_xy: false };
    Ok(Autodiff::new(learner, cfg.goal_range, cfg.lr).with_agent_hints(hints))
}

impl VaeDfdx {
    /// The states an update learns from: the segments' starts, or every state.
    fn states<'a>(&self, b: &'a SegmentBatch) -> (&'a [f32], usize) {
        if self.all_states { (&b.states, b.len * b.meta_period) } else { (&b.start, b.len) }
    }
    fn standardized(&self, g: &Graph, obs: &[f32], rows: usize) -> Var {
        let mut x = Vec::new();
        self.stats.standardize(obs, rows, &mut x);
        g.input(&x, rows, self.visible.len())
    }
}

impl Learner for VaeDfdx {
    fn f(&self) -> &Net {
        &self.enc
    }
    fn nets(&self) -> Vec<&Net> {
        vec![&self.enc, &self.dec]
    }
    fn nets_mut(&mut self) -> Vec<&mut Net> {
        vec![&mut self.enc, &mut self.dec]
    }
    fn goal_dim(&self) -> usize {
        self.gd
    }
    /// f(s) = μ(s), the encoder's first half on the standardized observation.
    fn encode(&self, obs: &[f32], rows: usize) -> Vec<f32> {
        let mut x = Vec::new();
        self.stats.standardize(obs, rows, &mut x);
        let h = self.enc.eval(&x, rows);
        h.chunks(2 * self.gd).flat_map(|r| r[..self.gd].to_vec()).collect()
    }
    fn prepare(&mut self, b: &SegmentBatch) {
        let (obs, rows) = self.states(b);
        let od = self.visible.len();
        for r in 0..rows {
            self.stats.push(&obs[r * od..(r + 1) * od]);
        }
    }
    fn loss(&self, g: &Graph, b: &SegmentBatch, rng: &mut Rng) -> Var {
        let (obs, rows) = self.states(b);
        let (od, gd, n) = (self.visible.len(), self.gd, rows as f32);
        let eps = match &self.fixed_noise {
            Some(e) => e.clone(),
            None => (0..rows * gd).map(|_| goalspace_core::normal(rng)).collect(),
        };
        let x = self.standardized(g, obs, rows);
        let h = self.enc.forward(&x);
        let (mu, lv) = (h.cols_range(0, gd), h.cols_range(gd, 2 * gd).clamp(-10.0, 10.0));
        let z = &mu + &(&lv.scale(0.5).exp() * &g.input(&eps, rows, gd));
        let xh = self.dec.forward(&z);
        let (mean, v) = (xh.cols_range(0, od), xh.cols_range(od, 2 * od).clamp(-8.0, 4.0));
        // Σ m_i ½[(x̂ − x)² e^(−v) + v] + β Σ ½(μ² + σ² − log σ² − 1), over the batch.
        let nll = &(&(&mean - &x).square() * &v.scale(-1.0).exp()) + &v;
        let rec = (&nll * &g.input(&self.visible, 1, od).broadcast_to(rows, od)).sum().scale(0.5);
        let kl = (&(&mu.square() + &lv.exp()) - &lv).shift(-1.0).sum().scale(0.5);
        (&rec + &kl.scale(self.beta)).scale(1.0 / n)
    }
    fn save_extra(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.stats)
    }
    fn load_extra(&mut self, bytes: &[u8]) -> Result<()> {
        self.stats = goalspace_core::from_bytes(bytes, "VAE input statistics")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::{OBS_DIM, env_spec, segments};
    use crate::vae::{PlainVae, Vae};
    use goalspace_core::RepresentationLearner;
    use rand::SeedableRng;

    /// From the same seed, on the same batch and noise (after the same statistics), the two
    /// engines give the same loss and gradients (relative error ≤ 1e-4) and the same f.
    #[test]
    fn dfdx_vae_matches_the_native_loss_and_gradients() {
        let env = env_spec(OBS_DIM);
        let cfg = VaeConfig::<PlainVae> { beta: 2.0, hidden: vec![32, 32], ..Default::default() };
        let mut native = Vae::new(cfg.clone(), &env, &mut Rng::seed_from_u64(5)).unwrap();
        let mut dfdx = build(cfg, &env, &mut Rng::seed_from_u64(5)).unwrap();
        let mut rng = Rng::seed_from_u64(2);
        // Both see one training batch first, so the input statistics are real ones.
        let (warm, _) = segments(50, 3, &mut rng);
        native.update(&warm, &mut Rng::seed_from_u64(3), &mut goalspace_core::NoMetrics).unwrap();
        dfdx.update(&warm, &mut Rng::seed_from_u64(3), &mut goalspace_core::NoMetrics).unwrap();
        let (b, _) = segments(40, 3, &mut rng);
        let eps: Vec<f32> = (0..40 * 2).map(|_| goalspace_core::normal(&mut rng)).collect();
        let want = native.evaluate(&b.start, 40, &eps).loss;
        dfdx.learner_mut().fixed_noise = Some(eps);
        let (got, grads) = dfdx.loss_and_gradients(&b, &mut rng);
        assert!((got - want).abs() <= 1e-4 * want.abs().max(1.0), "loss: dfdx {got}, native {want}");
        let (enc, dec) = native.nets_mut();
        for (name, native_g, g) in [("encoder", &enc.grads, &grads[0]), ("decoder", &dec.grads, &grads[1])] {
            let scale = native_g.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
            let worst = native_g.iter().zip(g).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max) / scale;
            assert!(worst <= 1e-4, "{name}: relative gradient difference {worst}");
        }
        let (mut a, mut c) = (vec![0.0; 40 * 2], vec![0.0; 40 * 2]);
        native.encode(&b.start, 40, &mut a);
        dfdx.encode(&b.start, 40, &mut c);
        assert!(a.iter().zip(&c).all(|(x, y)| (x - y).abs() <= 1e-4 * x.abs().max(1.0)), "{a:?}\n{c:?}");
        // The statistics are part of the checkpoint.
        let saved = dfdx.save();
        let mut again = build(
            VaeConfig::<PlainVae> { beta: 2.0, hidden: vec![32, 32], ..Default::default() },
            &env,
            &mut Rng::seed_from_u64(1),
        )
        .unwrap();
        again.load(&saved).unwrap();
        let mut d = vec![0.0; 40 * 2];
        again.encode(&b.start, 40, &mut d);
        assert_eq!(c, d);
    }

    /// Trained the same way (seed, batches, noise draws) on the VAE's test data, where it finds
    /// the latent, both engines end with the same fidelity.
    #[test]
    fn both_engines_reach_the_same_fidelity_on_the_known_latent() {
        let env = env_spec(5);
        let cfg = VaeConfig::<PlainVae> { lr: 3e-3, hidden: vec![64, 64], ..Default::default() };
        let r2 = |l: &mut dyn RepresentationLearner| {
            let mut rng = Rng::seed_from_u64(1);
            let (held, xy) = crate::testdata::smooth_mix(500, &mut rng);
            for _ in 0..1500 {
                let (o, _) = crate::testdata::smooth_mix(100, &mut rng);
                let b = SegmentBatch {
                    len: 100,
                    meta_period: 1,
                    obs_dim: 5,
                    action_dim: 1,
                    start: o,
                    ..Default::default()
                };
                l.update(&b, &mut rng, &mut goalspace_core::NoMetrics).unwrap();
            }
            let mut f = vec![0.0; 1000];
            l.encode(&held, 500, &mut f);
            crate::testdata::affine_r2(&f, &xy)
        };
        let native = r2(&mut Vae::new(cfg.clone(), &env, &mut Rng::seed_from_u64(8)).unwrap());
        let dfdx = r2(&mut build(cfg, &env, &mut Rng::seed_from_u64(8)).unwrap());
        println!("affine R²: native {native:.4}, dfdx {dfdx:.4}");
        assert!(native > 0.8 && dfdx > 0.8, "native {native}, dfdx {dfdx}");
        assert!((native - dfdx).abs() < 0.02, "native {native}, dfdx {dfdx}");
    }
}
