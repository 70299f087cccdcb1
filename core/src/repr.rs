//! The representation contract: f(s), the goal space it defines, and its training.

use crate::replay::SegmentBatch;
use crate::spec::BoxSpace;
use crate::{MetricSink, Result};
use rand_chacha::ChaCha8Rng;

/// Defaults a representation suggests to the agent (reference §3.1: hiro_repr explores the meta
/// level with std 5, hiro_orig hides x,y from the low level). The agent's own settings win.
#[derive(Clone, Copy, Debug)]
pub struct AgentHints {
    pub meta_explore_std: f32,
    pub low_zero_xy: bool,
}

/// What the agent's meta actor and critic take as their observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MetaInput {
    /// The raw observation (HIRO, and every learner but E2E).
    Observation,
    /// [f(s)], or [f(s), s] with `with_obs` (the E2E baseline): the agent hands
    /// ∂(meta critic loss)/∂f(s) back through `apply_goal_gradient`.
    Representation { with_obs: bool },
}

/// f: observation → goal space. Goals g are deltas in this space (reference §2).
pub trait RepresentationLearner: Send {
    /// Dimension of f(s) and of the goals the high level emits.
    fn goal_dim(&self) -> usize;
    /// Bounds of the high level's action (the goal g).
    fn goal_space(&self) -> &BoxSpace;
    fn hints(&self) -> AgentHints;
    /// f(s) for `rows` observations (rows × obs_dim, row-major) into `out` (rows × goal_dim).
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]);
    /// The segment length c this learner was built for, if it uses segments' actions; the agent
    /// checks it against its own meta period.
    fn meta_period(&self) -> Option<usize> {
        None
    }
    /// Whether `update` learns anything.
    fn trainable(&self) -> bool {
        false
    }
    /// One update on c-step segments (reference §4: one per low-level update).
    fn update(
        &mut self,
        _segments: &SegmentBatch,
        _rng: &mut ChaCha8Rng,
        _metrics: &mut dyn MetricSink,
    ) -> Result<()> {
        Ok(())
    }
    /// Low-level reward from f(s), g and f(s′), `rows` at once. Reference §3.1:
    /// r = −√(‖f(s) + g − f(s′)‖² + 1e-10).
    fn low_reward(&self, f_s: &[f32], goal: &[f32], f_next: &[f32], rows: usize, out: &mut [f32]) {
        negative_distance_reward(self.goal_dim(), f_s, goal, f_next, rows, out)
    }
    /// Whether the low level learns from c-step segments with `segment_low_reward` (the paper's
    /// eq. 18, which needs the segment's start and actions) instead of per-step transitions.
    fn segment_rewards(&self) -> bool {
        false
    }
    /// Eq. 18 rewards of the transitions into step `k[b]` ∈ 1..=c of segment b, into `out[b]`.
    /// Only called when `segment_rewards()`.
    fn segment_low_reward(&mut self, _segments: &SegmentBatch, _k: &[usize], _out: &mut [f32]) {}
    /// How the meta level sees the observation.
    fn meta_input(&self) -> MetaInput {
        MetaInput::Observation
    }
    /// E2E: backpropagate the agent's ∂loss/∂f(s) (rows × goal_dim) for `obs` (rows × obs_dim)
    /// through f and take one step. Learners with `MetaInput::Observation` are never called.
    fn apply_goal_gradient(
        &mut self,
        _obs: &[f32],
        _rows: usize,
        _d_f: &[f32],
        _metrics: &mut dyn MetricSink,
    ) -> Result<()> {
        Err(crate::Error::config("representation", "this learner takes no gradient from the agent"))
    }
    fn save(&self) -> Vec<u8>;
    fn load(&mut self, bytes: &[u8]) -> Result<()>;
}

/// r = −√(‖f(s) + g − f(s′)‖² + 1e-10) per row (reference §3.1, `negative_distance`).
pub fn negative_distance_reward(
    d: usize,
    f_s: &[f32],
    goal: &[f32],
    f_next: &[f32],
    rows: usize,
    out: &mut [f32],
) {
    for r in 0..rows {
        let mut s = 1e-10f32;
        for j in 0..d {
            let v = f_s[r * d + j] + goal[r * d + j] - f_next[r * d + j];
            s += v * v;
        }
        out[r] = -s.sqrt();
    }
}

/// A learner whose f does not change: `update` and `apply_goal_gradient` do nothing, everything
/// else is the inner learner's (a representation transferred from another run and held fixed,
/// the paper's Appendix "Generalization Capability").
pub struct Frozen(pub Box<dyn RepresentationLearner>);

impl RepresentationLearner for Frozen {
    fn goal_dim(&self) -> usize {
        self.0.goal_dim()
    }
    fn goal_space(&self) -> &BoxSpace {
        self.0.goal_space()
    }
    fn hints(&self) -> AgentHints {
        self.0.hints()
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        self.0.encode(obs, rows, out)
    }
    fn meta_period(&self) -> Option<usize> {
        self.0.meta_period()
    }
    fn trainable(&self) -> bool {
        false
    }
    fn low_reward(&self, f_s: &[f32], goal: &[f32], f_next: &[f32], rows: usize, out: &mut [f32]) {
        self.0.low_reward(f_s, goal, f_next, rows, out)
    }
    fn segment_rewards(&self) -> bool {
        self.0.segment_rewards()
    }
    fn segment_low_reward(&mut self, segments: &SegmentBatch, k: &[usize], out: &mut [f32]) {
        self.0.segment_low_reward(segments, k, out)
    }
    fn meta_input(&self) -> MetaInput {
        self.0.meta_input()
    }
    fn apply_goal_gradient(&mut self, _: &[f32], _: usize, _: &[f32], _: &mut dyn MetricSink) -> Result<()> {
        Ok(())
    }
    fn save(&self) -> Vec<u8> {
        self.0.save()
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        self.0.load(bytes)
    }
}
