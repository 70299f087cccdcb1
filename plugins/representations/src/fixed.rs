//! Fixed representations: f picks observation dims (reference §3.1 hiro_xy / hiro_orig) or takes
//! the whole observation (the paper's "Whole obs" baseline).

use crate::positive;
use goalspace_core::{AgentHints, BoxSpace, EnvSpec, Error, PluginConfig, RepresentationLearner, Result};
use serde::{Deserialize, Serialize};

/// f(s) = s[dims].
pub struct Subset {
    dims: Vec<usize>,
    obs_dim: usize,
    space: BoxSpace,
    hints: AgentHints,
}

impl Subset {
    pub fn new(dims: Vec<usize>, obs_dim: usize, space: BoxSpace, hints: AgentHints) -> Result<Self> {
        if let Some(&d) = dims.iter().find(|&&d| d >= obs_dim) {
            return Err(Error::Dimension { what: "representation dims".into(), got: d, expected: obs_dim });
        }
        assert_eq!(dims.len(), space.dim());
        Ok(Self { dims, obs_dim, space, hints })
    }
    pub fn dims(&self) -> &[usize] {
        &self.dims
    }
}

impl RepresentationLearner for Subset {
    fn goal_dim(&self) -> usize {
        self.dims.len()
    }
    fn goal_space(&self) -> &BoxSpace {
        &self.space
    }
    fn agent_hints(&self) -> Option<AgentHints> {
        Some(self.hints)
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        let (d, k) = (self.obs_dim, self.dims.len());
        for r in 0..rows {
            let s = &obs[r * d..(r + 1) * d];
            for (j, &i) in self.dims.iter().enumerate() {
                out[r * k + j] = s[i];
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

/// Settings of `xy`: the oracle goal space, the agent's x, y.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct XyConfig {
    /// Goals g ∈ [−goal_range, goal_range]² (reference: CONTEXT_RANGE ±10).
    pub goal_range: f32,
    /// Suggested meta exploration std (reference §3.1: 1.0 for hiro_xy).
    pub meta_explore_std: f32,
}
impl Default for XyConfig {
    fn default() -> Self {
        Self { goal_range: 10.0, meta_explore_std: 1.0 }
    }
}
impl PluginConfig for XyConfig {
    fn validate(&self) -> Vec<(String, String)> {
        positive(&[("goal_range", self.goal_range), ("meta_explore_std", self.meta_explore_std)])
    }
}

pub fn xy(cfg: XyConfig, env: &EnvSpec) -> Result<Subset> {
    Subset::new(
        env.obs.xy.to_vec(),
        env.obs_dim(),
        BoxSpace::symmetric(2, cfg.goal_range),
        AgentHints { meta_explore_std: cfg.meta_explore_std, low_zero_xy: false },
    )
}

/// Which observation dims `hiro_orig` takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PositionDims {
    /// The reference: s[0:15] with the qpos-order bounds laid on position by position. On the
    /// Block tasks, whose observation inserts the block's x, y, z at 3..6, that takes the block
    /// (under the z and quaternion bounds) and drops the last three joints.
    Reference,
    /// The robot's own qpos[0:15] wherever the observation puts it (the block left out).
    Robot,
}

/// Settings of `hiro_orig`: HIRO's position subset with per-dim bounds (reference §2).
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct HiroOrigConfig {
    /// Suggested meta exploration std (reference §3.1: 1.0 for hiro_orig).
    pub meta_explore_std: f32,
    /// Reference §3.1: ZERO_OBS = True, the low level does not see x, y.
    pub low_zero_xy: bool,
    /// `"reference"` (s[0:15], default) or `"robot"`; they differ only on the Block tasks.
    pub dims: PositionDims,
}
impl Default for HiroOrigConfig {
    fn default() -> Self {
        Self { meta_explore_std: 1.0, low_zero_xy: true, dims: PositionDims::Reference }
    }
}
impl PluginConfig for HiroOrigConfig {
    fn validate(&self) -> Vec<(String, String)> {
        positive(&[("meta_explore_std", self.meta_explore_std)])
    }
}

pub fn hiro_orig(cfg: HiroOrigConfig, env: &EnvSpec) -> Result<Subset> {
    let n = env.obs.position_dims.len();
    let dims = match cfg.dims {
        PositionDims::Reference => (0..n).collect(),
        PositionDims::Robot => env.obs.position_dims.clone(),
    };
    Subset::new(
        dims,
        env.obs_dim(),
        BoxSpace::from_half_ranges(&env.obs.position_half_range),
        AgentHints { meta_explore_std: cfg.meta_explore_std, low_zero_xy: cfg.low_zero_xy },
    )
}

/// Settings of `whole_obs`: the raw observation (less the time feature) as the goal space.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct WholeObsConfig {
    /// Suggested meta exploration std in observation units.
    pub meta_explore_std: f32,
}
impl Default for WholeObsConfig {
    fn default() -> Self {
        Self { meta_explore_std: 1.0 }
    }
}
impl PluginConfig for WholeObsConfig {
    fn validate(&self) -> Vec<(String, String)> {
        positive(&[("meta_explore_std", self.meta_explore_std)])
    }
}

pub fn whole_obs(cfg: WholeObsConfig, env: &EnvSpec) -> Result<Subset> {
    let dims: Vec<usize> = (0..env.obs_dim()).filter(|&i| Some(i) != env.obs.time_index).collect();
    let half: Vec<f32> = dims.iter().map(|&i| env.obs.half_range[i]).collect();
    Subset::new(
        dims,
        env.obs_dim(),
        BoxSpace::from_half_ranges(&half),
        AgentHints { meta_explore_std: cfg.meta_explore_std, low_zero_xy: false },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a Block-like layout (block x, y, z inserted at 3..6), the reference's s[0:15] takes the
    /// block and stops three joints early; `robot` takes the robot's own coordinates.
    #[test]
    fn hiro_orig_takes_the_references_first_15_dims_or_the_robots() {
        let mut env = EnvSpec::synthetic(33, 8);
        env.obs.position_dims = (0..3).chain(6..18).collect();
        env.obs.position_half_range =
            vec![10.0, 10.0, 0.5, 1.0, 1.0, 1.0, 1.0, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3];
        let obs: Vec<f32> = (0..33).map(|i| i as f32).collect();
        let mut out = vec![0.0; 15];
        let mut r = hiro_orig(HiroOrigConfig::default(), &env).unwrap();
        r.encode(&obs, 1, &mut out);
        assert_eq!(out, (0..15).map(|i| i as f32).collect::<Vec<_>>());
        assert_eq!(r.goal_space().high[3], 1.0, "block x under the first quaternion bound, as the reference");
        let mut r =
            hiro_orig(HiroOrigConfig { dims: PositionDims::Robot, ..Default::default() }, &env).unwrap();
        r.encode(&obs, 1, &mut out);
        assert_eq!(&out[..4], &[0.0, 1.0, 2.0, 6.0]);
        assert_eq!(out[14], 17.0);
    }
}
