//! goalspace-representations: one module per representation learner.

pub mod cpc;
pub mod e2c;
pub mod e2e;
pub mod fixed;
pub mod norl;
#[cfg(test)]
mod testdata;
pub mod vae;

use goalspace_core::Registry;

/// Register every learner of this crate.
pub fn register(r: &mut Registry) {
    r.add_representation::<fixed::XyConfig>(
        "xy",
        "Oracle goal space: the agent's x, y (reference hiro_xy)",
        |c, env, _| Ok(Box::new(fixed::xy(c, env)?)),
    );
    r.add_representation::<norl::NorlConfig>(
        "norl",
        "The paper's learned representation (variant = reference | paper): f and φ trained with the near-optimal loss",
        |c, env, rng| Ok(Box::new(norl::Norl::new(c, env, rng)?)),
    );
    r.add_representation::<vae::VaeConfig<vae::PlainVae>>(
        "vae",
        "VAE baseline: f(s) = μ(s) of a 2-D Gaussian latent, trained on replay states (β = 1)",
        |c, env, rng| Ok(Box::new(vae::Vae::new(c, env, rng)?)),
    );
    r.add_representation::<vae::VaeConfig<vae::BetaVae>>(
        "beta_vae",
        "β-VAE baseline: the VAE with the KL weighted by β (default 4)",
        |c, env, rng| Ok(Box::new(vae::Vae::new(c, env, rng)?)),
    );
    r.add_representation::<cpc::CpcConfig>(
        "cpc",
        "CPC-style variant of the paper's objective: InfoNCE over batch negatives, energy = distance | dot",
        |c, env, rng| Ok(Box::new(cpc::Cpc::new(c, env, rng)?)),
    );
    r.add_representation::<e2c::E2cConfig>(
        "e2c",
        "E2C baseline: a variational 2-D latent with locally linear dynamics over each segment's c actions, f(s) = μ(s)",
        |c, env, rng| Ok(Box::new(e2c::E2c::new(c, env, rng)?)),
    );
    r.add_representation::<e2e::E2eConfig>(
        "e2e",
        "E2E baseline: the meta actor and critic take f(s), and f learns only from the meta critic's gradient",
        |c, env, rng| Ok(Box::new(e2e::E2e::new(c, env, rng)?)),
    );
    r.add_representation::<fixed::HiroOrigConfig>(
        "hiro_orig",
        "HIRO's original goal space: the position subset of the observation, per-dim bounds",
        |c, env, _| Ok(Box::new(fixed::hiro_orig(c, env)?)),
    );
    r.add_representation::<fixed::WholeObsConfig>(
        "whole_obs",
        "The whole observation (less time) as the goal space",
        |c, env, _| Ok(Box::new(fixed::whole_obs(c, env)?)),
    );
}
