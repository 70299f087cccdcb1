//! `cpc` with `backend = "dfdx"`: the same objective as `cpc.rs` (distance energy) written on the
//! autodiff path, from the same initial weights, so the two engines can be compared: the loss
//! and every gradient agree to 1e-4 (test below).

use crate::cpc::{CpcConfig, Energy};
use crate::norl::{draw_horizon, horizon_cdf, horizon_probs, predictor_nets};
use goalspace_autodiff::{Activation, Autodiff, Graph, Learner, Net, Var};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{AgentHints, EnvSpec, Error, Result, Rng};

pub struct CpcDfdx {
    f: Net,
    phi: Net,
    cdf: Vec<f64>,
    tau: f32,
    kappa: f32,
    /// Tests: these horizons instead of drawn ones.
    pub fixed_horizons: Option<Vec<usize>>,
}

/// The native learner's networks and initial weights (the same draws from `rng`, the unused W
/// of the dot energy included, so everything built after it starts from the same stream).
pub fn build(cfg: CpcConfig, env: &EnvSpec, rng: &mut Rng) -> Result<Autodiff<CpcDfdx>> {
    if cfg.energy == Energy::Dot {
        return Err(Error::config(
            "representation.backend",
            "\"dfdx\" has the distance energy only; use backend = \"native\" for energy = \"dot\"",
        ));
    }
    let p = &cfg.predictor;
    let (od, ad, gd, c) = (env.obs_dim(), env.action_dim(), p.goal_dim, cfg.meta_period);
    let (f, phi) = predictor_nets(env, c, p, rng)?;
    let _w = goalspace_core::nn::Mlp::new(goalspace_core::nn::MlpSpec::new(gd, &[], c * gd), rng);
    let widths = |i: usize, h: &[usize]| [&[i][..], h, &[gd]].concat();
    let net = |m: &goalspace_core::nn::Mlp, w: Vec<usize>| {
        let n = Net::from_params(&w, Activation::Relu, &m.params);
        match &m.spec.input_mask {
            Some(mask) => n.with_input_mask(mask),
            None => n,
        }
    };
    let learner = CpcDfdx {
        f: net(&f, widths(od, &p.f_hidden)),
        phi: net(&phi, widths(c * ad + od, &p.phi_hidden)),
        cdf: horizon_cdf(&horizon_probs(c, p.horizon_discount, p.tail_weight)),
        tau: p.tau,
        kappa: p.kappa,
        fixed_horizons: None,
    };
    let hints = AgentHints { meta_explore_std: p.meta_explore_std, low_zero_xy: false };
    Ok(Autodiff::new(learner, p.goal_range, p.lr).with_agent_hints(hints))
}

impl CpcDfdx {
    /// D(z) = τ Σ_q h_κ(z_q), h_κ(x) = x²/(2κ) for |x| ≤ κ, |x| − κ/2 beyond (reference §4).
    fn distance(&self, z: &Var) -> Var {
        z.huber(self.kappa).sum_rows().scale(self.tau / self.kappa)
    }
}

impl Learner for CpcDfdx {
    fn f(&self) -> &Net {
        &self.f
    }
    fn nets(&self) -> Vec<&Net> {
        vec![&self.f, &self.phi]
    }
    fn nets_mut(&mut self) -> Vec<&mut Net> {
        vec![&mut self.f, &mut self.phi]
    }
    fn loss(&self, g: &Graph, b: &SegmentBatch, rng: &mut Rng) -> Var {
        let (n, od, c, ad) = (b.len, b.obs_dim, b.meta_period, b.action_dim);
        let k: Vec<usize> = match &self.fixed_horizons {
            Some(k) => k.clone(),
            None => (0..n).map(|_| draw_horizon(&self.cdf, rng)).collect(),
        };
        let targets: Vec<f32> = (0..n).flat_map(|i| b.state_at(i, k[i]).to_vec()).collect();
        let phi_in: Vec<f32> = (0..n)
            .flat_map(|i| {
                b.actions[i * c * ad..(i + 1) * c * ad].iter().chain(&b.start[i * od..(i + 1) * od]).copied()
            })
            .collect();
        // ψ = f(s_t) + φ([a_t … a_{t+c−1}], s_t), scored against every element's f(s_{t+k}).
        let psi = &self.f.forward(&g.input(&b.start[..n * od], n, od))
            + &self.phi.forward(&g.input(&phi_in, n, c * ad + od));
        let t = self.f.forward(&g.input(&targets, n, od));
        let gd = psi.cols();
        let mut d = g.full(0.0, n, n);
        for q in 0..gd {
            let diff =
                &psi.cols_range(q, q + 1).broadcast_to(n, n) - &t.cols_range(q, q + 1).t().broadcast_to(n, n);
            d = &d + &diff.huber(self.kappa);
        }
        let scores = d.scale(-self.tau / self.kappa);
        let positive = self.distance(&(&psi - &t)).scale(-1.0);
        (&scores.logsumexp_rows() - &positive).mean()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpc::Cpc;
    use crate::testdata::{OBS_DIM, env_spec, segments};
    use goalspace_core::RepresentationLearner;
    use rand::SeedableRng;

    /// From the same seed the two engines start from the same weights and give the same loss
    /// and gradients on the same batch and horizons (relative error ≤ 1e-4).
    #[test]
    fn dfdx_cpc_matches_the_native_loss_and_gradients() {
        let env = env_spec(OBS_DIM);
        let mut cfg = CpcConfig { meta_period: 4, ..Default::default() };
        cfg.predictor.parallel = false;
        let mut native = Cpc::new(cfg.clone(), &env, &mut Rng::seed_from_u64(7)).unwrap();
        let mut dfdx = build(cfg, &env, &mut Rng::seed_from_u64(7)).unwrap();
        let mut rng = Rng::seed_from_u64(1);
        let (b, _) = segments(64, 4, &mut rng);
        let k: Vec<usize> = (0..64).map(|i| 1 + i % 4).collect();
        let want = native.evaluate(&b, &k).loss;
        dfdx.learner_mut().fixed_horizons = Some(k);
        let (got, grads) = dfdx.loss_and_gradients(&b, &mut rng);
        assert!((got - want).abs() <= 1e-4 * want.abs().max(1.0), "loss: dfdx {got}, native {want}");
        let [f, phi, _] = native.nets_mut();
        for (name, native_g, g) in [("f", &f.grads, &grads[0]), ("φ", &phi.grads, &grads[1])] {
            let scale = native_g.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
            let worst = native_g.iter().zip(g).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max) / scale;
            assert!(worst <= 1e-4, "{name}: relative gradient difference {worst}");
        }
        // The encoders agree too.
        let (mut a, mut c) = (vec![0.0; 64 * 2], vec![0.0; 64 * 2]);
        native.encode(&b.start, 64, &mut a);
        dfdx.encode(&b.start, 64, &mut c);
        assert!(a.iter().zip(&c).all(|(x, y)| (x - y).abs() <= 1e-5 * x.abs().max(1.0)));
    }

    /// Trained the same way (seed, batches, 1000 updates at lr 1e-3: the native test's
    /// schedule), both engines recover the known latent, and equally well.
    #[test]
    fn both_engines_reach_the_same_fidelity_on_the_known_latent() {
        let env = env_spec(OBS_DIM);
        let mut cfg = CpcConfig { meta_period: 10, ..Default::default() };
        cfg.predictor.lr = 1e-3;
        cfg.predictor.parallel = false;
        let r2 = |l: &mut dyn RepresentationLearner| {
            let mut rng = Rng::seed_from_u64(4);
            let (held, held_xy) = segments(100, 10, &mut rng);
            for _ in 0..1000 {
                let (b, _) = segments(100, 10, &mut rng);
                l.update(&b, &mut rng, &mut goalspace_core::NoMetrics).unwrap();
            }
            let mut f = vec![0.0; 200];
            l.encode(&held.start, 100, &mut f);
            crate::testdata::affine_r2(&f, &held_xy)
        };
        let native = r2(&mut Cpc::new(cfg.clone(), &env, &mut Rng::seed_from_u64(9)).unwrap());
        let dfdx = r2(&mut build(cfg, &env, &mut Rng::seed_from_u64(9)).unwrap());
        println!("affine R²: native {native:.4}, dfdx {dfdx:.4}");
        assert!(native >= 0.85 && dfdx >= 0.85, "native {native}, dfdx {dfdx}");
        assert!((native - dfdx).abs() < 0.02, "native {native}, dfdx {dfdx}");
    }
}
