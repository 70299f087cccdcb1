//! The representation contract: f(s), the goal space it defines, and its training.

use crate::replay::SegmentBatch;
use crate::spec::{BoxSpace, EnvSpec};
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
    /// ∂(meta critic loss)/∂f(s) back through `EndToEnd::apply_goal_gradient`.
    Representation { with_obs: bool },
}

/// What the build of a learner knows: the env and the agent's meta period c (declared once, in
/// `[agent]`), and the stream its initial parameters come from.
pub struct ReprContext<'a> {
    pub env: &'a EnvSpec,
    /// The agent's meta period; `None` where the agent has none.
    pub meta_period: Option<usize>,
    pub rng: &'a mut ChaCha8Rng,
}

impl ReprContext<'_> {
    /// c, for a learner that learns from c-step segments.
    pub fn meta_period(&self, learner: &str) -> Result<usize> {
        self.meta_period.ok_or_else(|| {
            crate::Error::config(
                "agent.meta_period",
                format!("`{learner}` learns from c-step segments but the agent declares no meta period"),
            )
        })
    }
}

/// f: observation → goal space, and how it learns. Goals g are deltas in this space (reference
/// §2). The agent reads the optional capabilities below where a learner opts into one.
pub trait RepresentationLearner: Send {
    /// Bounds of the high level's action (the goal g).
    fn goal_space(&self) -> &BoxSpace;
    /// Dimension of f(s) and of the goals the high level emits.
    fn goal_dim(&self) -> usize {
        self.goal_space().dim()
    }
    /// f(s) for `rows` observations (rows × obs_dim, row-major) into `out` (rows × goal_dim).
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]);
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
    fn save(&self) -> Vec<u8>;
    fn load(&mut self, bytes: &[u8]) -> Result<()>;

    /// Defaults this learner suggests to the agent; `None`: the agent's own.
    fn agent_hints(&self) -> Option<AgentHints> {
        None
    }
    /// The paper's eq. 18 low-level reward, which needs whole segments; `None`: the low level
    /// learns from per-step transitions with −‖f(s) + g − f(s′)‖ (`negative_distance_reward`).
    fn segment_reward(&mut self) -> Option<&mut dyn SegmentReward> {
        None
    }
    /// E2E: f read by the meta level and trained through its critic; `None`: the meta level
    /// reads the observation.
    fn end_to_end(&mut self) -> Option<&mut dyn EndToEnd> {
        None
    }
}

/// A learner whose low-level reward comes from whole c-step segments (the paper's eq. 18).
pub trait SegmentReward {
    /// Eq. 18 rewards of the transitions into step `k[b]` ∈ 1..=c of segment b, into `out[b]`.
    fn segment_low_reward(&mut self, segments: &SegmentBatch, k: &[usize], out: &mut [f32]);
}

/// A learner trained by the agent's meta critic (the E2E baseline).
pub trait EndToEnd {
    /// The meta level sees [f(s), s] rather than [f(s)].
    fn with_obs(&self) -> bool;
    /// Backpropagate the agent's ∂loss/∂f(s) (rows × goal_dim) for `obs` (rows × obs_dim)
    /// through f and take one step.
    fn apply_goal_gradient(
        &mut self,
        obs: &[f32],
        rows: usize,
        d_f: &[f32],
        metrics: &mut dyn MetricSink,
    ) -> Result<()>;
}

/// How the meta level sees the observation with this learner.
pub fn meta_input(repr: &mut dyn RepresentationLearner) -> MetaInput {
    match repr.end_to_end() {
        Some(e) => MetaInput::Representation { with_obs: e.with_obs() },
        None => MetaInput::Observation,
    }
}

/// The goal's transition as the state moves s → s′, g′ = g + f(s) − f(s′), which holds its
/// target f(s) + g fixed (reference §2, `relative_context_transition_fn`): the high level's goal
/// between its choices, and a random high level's in offline data.
pub fn goal_transition(goal: &[f32], f_s: &[f32], f_next: &[f32], out: &mut [f32]) {
    for d in 0..goal.len() {
        out[d] = goal[d] + f_s[d] - f_next[d];
    }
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
pub struct Frozen {
    inner: Box<dyn RepresentationLearner>,
    /// The inner learner's `EndToEnd::with_obs`, where it has that capability.
    with_obs: Option<bool>,
}

impl Frozen {
    pub fn new(mut inner: Box<dyn RepresentationLearner>) -> Self {
        let with_obs = inner.end_to_end().map(|e| e.with_obs());
        Self { inner, with_obs }
    }
}

impl RepresentationLearner for Frozen {
    fn goal_space(&self) -> &BoxSpace {
        self.inner.goal_space()
    }
    fn goal_dim(&self) -> usize {
        self.inner.goal_dim()
    }
    fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
        self.inner.encode(obs, rows, out)
    }
    fn save(&self) -> Vec<u8> {
        self.inner.save()
    }
    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        self.inner.load(bytes)
    }
    fn agent_hints(&self) -> Option<AgentHints> {
        self.inner.agent_hints()
    }
    fn segment_reward(&mut self) -> Option<&mut dyn SegmentReward> {
        self.inner.segment_reward()
    }
    fn end_to_end(&mut self) -> Option<&mut dyn EndToEnd> {
        if self.with_obs.is_some() { Some(self) } else { None }
    }
}

/// The meta level still reads the frozen f; its gradient is dropped.
impl EndToEnd for Frozen {
    fn with_obs(&self) -> bool {
        self.with_obs.unwrap_or(false)
    }
    fn apply_goal_gradient(&mut self, _: &[f32], _: usize, _: &[f32], _: &mut dyn MetricSink) -> Result<()> {
        Ok(())
    }
}
