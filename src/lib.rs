//! goalspace: goal-conditioned hierarchical RL with learned goal representations, as a library
//! behind the `goalspace` binary. [`registry`] holds every built-in plugin; a researcher's own
//! binary adds one and hands it to [`main_with`] (examples/custom_learner.rs), and every
//! subcommand (`run`, `sweep`, `analyze`, …) then knows the new plugin by name.

// Along a run's life, dependencies one way: config → rundir → train → sweep → report, tools → cli.
pub mod cli;
pub mod config;
pub mod report;
pub mod rundir;
pub mod sweep;
pub mod tools;
pub mod train;

pub use cli::{main_with, main_with_observers};
pub use goalspace_core::Registry;
pub use train::observers::{Observer, ObserverFactory};

/// A registry with every built-in plugin (envs, the HIRO agent, every representation learner).
pub fn registry() -> Registry {
    let mut r = Registry::new();
    goalspace_envs::register(&mut r);
    goalspace_hiro::register(&mut r);
    goalspace_representations::register(&mut r);
    r
}
