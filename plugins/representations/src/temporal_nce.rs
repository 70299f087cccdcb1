//! `temporal_nce`, the autodiff path's example (README: "Write your own representation
//! learner"): f learns which states are near in time. Each segment's start s_i is scored against
//! every segment's state k steps on, s′_j, with a learned metric M, E(i, j) = −‖(f(s_i) − f(s′_j)) M‖²;
//! InfoNCE makes its own s′_i the likeliest: L = mean_i [log Σ_j exp E(i, j) − E(i, i)].
//! Not in the paper; a temporal-contrastive learner in the spirit of its CPC variants.

use goalspace_autodiff::{Activation, Autodiff, Graph, Learner, Net, Var};
use goalspace_core::replay::SegmentBatch;
use goalspace_core::{PluginConfig, ReprContext, RepresentationLearner, Result, Rng};
use serde::{Deserialize, Serialize};

/// Settings of `temporal_nce`.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TemporalNceConfig {
    /// Dimension of f(s) and of the goals.
    pub goal_dim: usize,
    /// Goals g ∈ [−goal_range, goal_range]^goal_dim.
    pub goal_range: f32,
    /// Hidden widths of f.
    pub hidden: Vec<usize>,
    /// Adam learning rate.
    pub lr: f32,
}

impl Default for TemporalNceConfig {
    fn default() -> Self {
        Self { goal_dim: 2, goal_range: 10.0, hidden: vec![100, 100], lr: 1e-3 }
    }
}

impl PluginConfig for TemporalNceConfig {
    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        if self.goal_dim == 0 || self.hidden.contains(&0) {
            p.push(("goal_dim".into(), "goal_dim and every hidden width must be ≥ 1".into()));
        }
        if !(self.goal_range > 0.0 && self.lr > 0.0) {
            p.push(("lr".into(), "goal_range and lr must be > 0".into()));
        }
        p
    }
}

pub struct TemporalNce {
    f: Net,
    /// The metric M: a linear map of f's differences (its bias cancels in them).
    metric: Net,
}

/// The learner, ready for the registry: f reads the observation as every learner does (the
/// env's mask and the time feature zeroed).
pub fn build(cfg: TemporalNceConfig, ctx: &mut ReprContext) -> Result<Box<dyn RepresentationLearner>> {
    let widths = [&[ctx.env.obs_dim()][..], &cfg.hidden, &[cfg.goal_dim]].concat();
    let f = Net::new(&widths, Activation::Relu, ctx.rng).with_input_mask(&ctx.env.obs.representation_mask());
    let metric = Net::new(&[cfg.goal_dim, cfg.goal_dim], Activation::Relu, ctx.rng);
    Ok(Box::new(Autodiff::new(TemporalNce { f, metric }, cfg.goal_range, cfg.lr)))
}

impl Learner for TemporalNce {
    fn f(&self) -> &Net {
        &self.f
    }
    fn nets(&self) -> Vec<&Net> {
        vec![&self.f, &self.metric]
    }
    fn nets_mut(&mut self) -> Vec<&mut Net> {
        vec![&mut self.f, &mut self.metric]
    }
    fn loss(&self, g: &Graph, b: &SegmentBatch, rng: &mut Rng) -> Var {
        let (n, k) = (b.len, rand::Rng::gen_range(rng, 1..=b.meta_period));
        let later: Vec<f32> = (0..n).flat_map(|i| b.state_at(i, k).to_vec()).collect();
        let now = self.metric.forward(&self.f.forward(&g.input(&b.start, n, b.obs_dim)));
        let then = self.metric.forward(&self.f.forward(&g.input(&later, n, b.obs_dim)));
        let scores = now.pairwise_sq_dist(&then).scale(-1.0);
        let positive = (&now - &then).square().sum_rows().scale(-1.0);
        (&scores.logsumexp_rows() - &positive).mean()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::{OBS_DIM, affine_r2, env_spec, segments};
    use rand::SeedableRng;

    /// On segments of a random walk seen through sinusoidal shears and distractors (raw affine
    /// R² 0.78), f learns the walk's x,y: the loss falls and f predicts the latent affinely.
    #[test]
    fn temporal_nce_learns_the_known_latent() {
        let mut rng = Rng::seed_from_u64(4);
        let env = env_spec(OBS_DIM);
        let cfg = TemporalNceConfig { hidden: vec![64, 64], ..Default::default() };
        let mut l = build(cfg, &mut ReprContext { env: &env, meta_period: Some(5), rng: &mut rng }).unwrap();
        let (test, xy) = segments(1000, 5, &mut rng);
        let mut loss = Vec::new();
        struct Last<'a>(&'a mut Vec<f64>);
        impl goalspace_core::MetricSink for Last<'_> {
            fn record(&mut self, _: &'static str, v: f64) {
                self.0.push(v);
            }
        }
        for _ in 0..1500 {
            let (b, _) = segments(100, 5, &mut rng);
            l.update(&b, &mut rng, &mut Last(&mut loss)).unwrap();
        }
        let early: f64 = loss[..100].iter().sum::<f64>() / 100.0;
        let late: f64 = loss[loss.len() - 100..].iter().sum::<f64>() / 100.0;
        let mut f = vec![0.0; 1000 * 2];
        l.encode(&test.start, 1000, &mut f);
        let r2 = affine_r2(&f, &xy);
        println!("loss {early:.3} → {late:.3}, affine R² {r2:.3}");
        assert!(late < early - 0.3, "loss {early} → {late}");
        assert!(r2 > 0.85, "affine R² {r2}");
    }
}
