//! goalspace: goal-conditioned hierarchical RL with learned goal representations, as a library
//! behind the `goalspace` binary. [`registry`] holds every built-in plugin; a researcher's own
//! binary adds one and hands it to [`main_with`] (examples/custom_learner.rs), and every
//! subcommand (`run`, `sweep`, `analyze`, …) then knows the new plugin by name.

pub mod analyze;
pub mod bench;
pub mod cli;
pub mod describe;
mod figure;
pub mod fit;
pub mod manifest;
pub mod observers;
pub mod perturb;
pub mod preempt;
pub mod provenance;
pub mod repr_cmd;
pub mod rollout;
pub mod rr;
pub mod runner;
pub mod slurm;
pub mod snapshot;
pub mod sweep;
pub mod theory;
pub mod trace;
pub mod world_cmd;

pub use cli::main_with;
pub use goalspace_core::Registry;

/// A registry with every built-in plugin (envs, the HIRO agent, every representation learner).
pub fn registry() -> Registry {
    let mut r = Registry::new();
    goalspace_envs::register(&mut r);
    goalspace_hiro::register(&mut r);
    goalspace_representations::register(&mut r);
    r
}
