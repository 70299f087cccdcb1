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
