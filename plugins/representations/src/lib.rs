//! goalspace-representations: one module per representation learner.

pub mod cpc;
pub mod cpc_dfdx;
pub mod e2c;
pub mod e2e;
pub mod fixed;
pub mod norl;
pub mod temporal_nce;
#[cfg(test)]
mod testdata;
pub mod vae;
pub mod vae_dfdx;

use goalspace_core::Registry;

/// Which engine computes a learner's gradients (`cpc`, `vae`, `beta_vae`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// Hand-derived gradients on `core::nn`.
    Native,
    /// The same objective on the autodiff path (goalspace-autodiff on dfdx), from the same
    /// initial weights: for comparing engines.
    Dfdx,
}

/// A problem per setting that is not finite and > 0.
pub(crate) fn positive(vals: &[(&str, f32)]) -> Vec<(String, String)> {
    vals.iter()
        .filter(|(_, v)| !(v.is_finite() && *v > 0.0))
        .map(|(k, v)| (k.to_string(), format!("must be > 0, got {v}")))
        .collect()
}

/// A problem per setting that is not finite and ≥ 0.
pub(crate) fn non_negative(vals: &[(&str, f32)]) -> Vec<(String, String)> {
    vals.iter()
        .filter(|(_, v)| !(v.is_finite() && *v >= 0.0))
        .map(|(k, v)| (k.to_string(), format!("must be ≥ 0, got {v}")))
        .collect()
}

/// The shape checks every network learner makes: a goal space of at least one dim, and no
/// hidden layer of width 0 in any of its networks.
pub(crate) fn shape(goal_dim: usize, hidden: &[(&str, &[usize])]) -> Vec<(String, String)> {
    let mut p = Vec::new();
    if goal_dim == 0 {
        p.push(("goal_dim".into(), "must be ≥ 1".into()));
    }
    for (k, h) in hidden {
        if h.contains(&0) {
            p.push((k.to_string(), format!("layer widths must be ≥ 1, got {h:?}")));
        }
    }
    p
}

/// Register every learner of this crate.
pub fn register(r: &mut Registry) {
    r.add_representation::<fixed::XyConfig>(
        "xy",
        "Oracle goal space: the agent's x, y (reference hiro_xy)",
        |c, ctx| Ok(Box::new(fixed::xy(c, ctx.env)?)),
    );
    r.add_representation::<norl::NorlConfig>(
        "norl",
        "The paper's learned representation (variant = reference | paper): f and φ trained with the near-optimal loss",
        |c, ctx| {
            let c = norl::NorlConfig { meta_period: ctx.meta_period("norl")?, ..c };
            Ok(Box::new(norl::Norl::new(c, ctx.env, ctx.rng)?))
        },
    );
    r.add_representation::<vae::VaeConfig<vae::PlainVae>>(
        "vae",
        "VAE baseline: f(s) = μ(s) of a 2-D Gaussian latent, trained on replay states (β = 1)",
        |c, ctx| {
            Ok(match c.backend {
                Backend::Native => Box::new(vae::Vae::new(c, ctx.env, ctx.rng)?),
                Backend::Dfdx => Box::new(vae_dfdx::build(c, ctx.env, ctx.rng)?),
            })
        },
    );
    r.add_representation::<vae::VaeConfig<vae::BetaVae>>(
        "beta_vae",
        "β-VAE baseline: the VAE with the KL weighted by β (default 4)",
        |c, ctx| {
            Ok(match c.backend {
                Backend::Native => Box::new(vae::Vae::new(c, ctx.env, ctx.rng)?),
                Backend::Dfdx => Box::new(vae_dfdx::build(c, ctx.env, ctx.rng)?),
            })
        },
    );
    r.add_representation::<cpc::CpcConfig>(
        "cpc",
        "CPC-style variant of the paper's objective: InfoNCE over batch negatives, energy = distance | dot",
        |c, ctx| {
            let c = cpc::CpcConfig { meta_period: ctx.meta_period("cpc")?, ..c };
            Ok(match c.backend {
                cpc::Backend::Native => Box::new(cpc::Cpc::new(c, ctx.env, ctx.rng)?),
                cpc::Backend::Dfdx => Box::new(cpc_dfdx::build(c, ctx.env, ctx.rng)?),
            })
        },
    );
    r.add_representation::<e2c::E2cConfig>(
        "e2c",
        "E2C baseline: a variational 2-D latent with locally linear dynamics over each segment's c actions, f(s) = μ(s)",
        |c, ctx| {
            let c = e2c::E2cConfig { meta_period: ctx.meta_period("e2c")?, ..c };
            Ok(Box::new(e2c::E2c::new(c, ctx.env, ctx.rng)?))
        },
    );
    r.add_representation::<e2e::E2eConfig>(
        "e2e",
        "E2E baseline: the meta actor and critic take f(s), and f learns only from the meta critic's gradient",
        |c, ctx| Ok(Box::new(e2e::E2e::new(c, ctx.env, ctx.rng)?)),
    );
    r.add_representation::<temporal_nce::TemporalNceConfig>(
        "temporal_nce",
        "Not in the paper: temporal InfoNCE with a learned metric, written on the autodiff path (dfdx)",
        temporal_nce::build,
    );
    r.add_representation::<fixed::HiroOrigConfig>(
        "hiro_orig",
        "HIRO's original goal space: the position subset of the observation, per-dim bounds",
        |c, ctx| Ok(Box::new(fixed::hiro_orig(c, ctx.env)?)),
    );
    r.add_representation::<fixed::WholeObsConfig>(
        "whole_obs",
        "The whole observation (less time) as the goal space",
        |c, ctx| Ok(Box::new(fixed::whole_obs(c, ctx.env)?)),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setting_checks_name_each_bad_value() {
        let p = positive(&[
            ("lr", 0.0),
            ("goal_range", f32::INFINITY),
            ("meta_explore_std", 1.0),
            ("x", f32::NAN),
        ]);
        let keys: Vec<&str> = p.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, ["lr", "goal_range", "x"]);
        assert_eq!(p[0].1, "must be > 0, got 0");
        let n = non_negative(&[("beta", 0.0), ("prior_weight", -1.0)]);
        assert_eq!(n, [("prior_weight".to_string(), "must be ≥ 0, got -1".to_string())]);
        assert!(shape(2, &[("hidden", &[300, 300]), ("transition_hidden", &[])]).is_empty());
        let s = shape(0, &[("hidden", &[300]), ("transition_hidden", &[0])]);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].0, "goal_dim");
        assert_eq!(s[1], ("transition_hidden".to_string(), "layer widths must be ≥ 1, got [0]".to_string()));
    }
}
