//! A researcher's own binary: goalspace with one more representation learner, registered in a
//! few lines and then usable by name from every manifest and subcommand (`run`, `sweep`, `check`,
//! `repr score`, …):
//!
//!     cargo run --release --example custom_learner -- run my_manifest.toml
//!
//! with `[representation] name = "scaled_xy"` in the manifest. The learner here is deliberately
//! small: f(s) = scale · (x, y), a fixed representation, so it implements only the four methods
//! every learner must (goal space, encode, save, load). A trained one adds `trainable` and
//! `update`; the optional capabilities (agent hints, the paper's segment reward, E2E's goal
//! gradient) are opted into one method each.

use goalspace_core::{BoxSpace, PluginConfig, ReprContext, RepresentationLearner, Result};
use serde::{Deserialize, Serialize};

/// Settings of `scaled_xy`, each with a default (what `goalspace check` prints).
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
struct ScaledXyConfig {
    /// f(s) = scale · (x, y).
    scale: f32,
    /// Goals g ∈ [−goal_range, goal_range]² in f's units.
    goal_range: f32,
}

impl Default for ScaledXyConfig {
    fn default() -> Self {
        Self { scale: 0.5, goal_range: 5.0 }
    }
}

impl PluginConfig for ScaledXyConfig {
    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        if !(self.scale.is_finite() && self.scale != 0.0) {
            p.push(("scale".into(), format!("must be finite and non-zero, got {}", self.scale)));
        }
        if self.goal_range.is_nan() || self.goal_range <= 0.0 {
            p.push(("goal_range".into(), format!("must be > 0, got {}", self.goal_range)));
        }
        p
    }
}

struct ScaledXy {
    xy: [usize; 2],
    obs_dim: usize,
    scale: f32,
    space: BoxSpace,
}

impl RepresentationLearner for ScaledXy {
    fn goal_space(&self) -> &BoxSpace {
        &self.space
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        for r in 0..rows {
            for (j, &i) in self.xy.iter().enumerate() {
                out[r * 2 + j] = self.scale * obs[r * self.obs_dim + i];
            }
        }
    }
    fn save(&self) -> Vec<u8> {
        Vec::new()
    }
    fn load(&mut self, _: &[u8]) -> Result<()> {
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    let mut reg = goalspace::registry();
    reg.add_representation::<ScaledXyConfig>(
        "scaled_xy",
        "Example plugin: f(s) = scale · (x, y) (examples/custom_learner.rs)",
        |c: ScaledXyConfig, ctx: &mut ReprContext| {
            Ok(Box::new(ScaledXy {
                xy: ctx.env.obs.xy,
                obs_dim: ctx.env.obs_dim(),
                scale: c.scale,
                space: BoxSpace::symmetric(2, c.goal_range),
            }))
        },
    );
    goalspace::main_with(reg)
}
