//! goalspace-hiro: the HIRO-style two-level agent (reference §2–§3), TD3 at both levels, goals
//! as deltas in representation space, and the off-policy goal relabelling.

pub mod agent;
pub mod relabel;
pub mod td3;

pub use agent::{Hiro, HiroConfig};

use goalspace_core::Registry;

/// Register every agent of this crate.
pub fn register(r: &mut Registry) {
    r.add_agent::<HiroConfig>(
        "hiro",
        "Two-level TD3 with relative goals in representation space and off-policy relabelling",
        |cfg, ctx| Ok(Box::new(Hiro::new(cfg, ctx.env, ctx.repr, ctx.rng)?)),
    );
}
