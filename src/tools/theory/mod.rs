//! `goalspace theory`: the paper's bound (§3, docs/paper.md "The bound") checked exactly on
//! small grid MDPs, deterministic or slippery. For a representation f and a meta period c it
//! computes the sub-optimality of the hierarchy (eq. 2: sup_s V*(s) − V^hier*(s)), where the high
//! level picks a goal every c steps and the low level Ψ(s, g) is the c-step policy that is optimal
//! for the low-level objective Σ_k γ^{k−1} w_k (−D(f(s_{t+k}), g)); the bound's ε (the weighted
//! total variation between what a c-step policy reaches and what the best goal makes Ψ reach), its
//! constant C = 2γ/(1−γ^c) · R_max · W̄, and the ε of the main claim's KL form (uniform ρ).
//!
//! Two ε. `eps_tv` is the sup over states and every c-step action sequence (open-loop policies,
//! the form §4 learns from); with deterministic moves every deterministic c-step policy is one.
//! `eps_opt` is the same at the optimal policy π* alone: the theorem's proof only compares the
//! hierarchy with π*'s c-step segments, so SubOpt ≤ C·ε* already, a statement at least as strong
//! (ε* ≤ sup over all policies). With slip, π* is closed-loop and the sup over every policy is not
//! enumerable; ε* is still exact, and it is what the check uses. Every number is exact (no
//! sampling): distributions over states are propagated, not simulated.

use anyhow::{bail, ensure};

mod mdp;
pub use mdp::*;
mod hierarchy;
pub use hierarchy::*;
mod representations;
pub use representations::*;

#[cfg(test)]
mod tests;
