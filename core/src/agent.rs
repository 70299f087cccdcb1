//! The agent contract.

use crate::replay::SegmentBatch;
use crate::repr::RepresentationLearner;
use crate::{MetricSink, Result};
use rand_chacha::ChaCha8Rng;

/// What the build of an agent knows: the env, the learner whose goal space it acts in, and the
/// stream its initial parameters come from.
pub struct AgentContext<'a> {
    pub env: &'a crate::EnvSpec,
    pub repr: &'a mut dyn RepresentationLearner,
    pub rng: &'a mut ChaCha8Rng,
}

/// Training episodes explore and fill the replay buffers; evaluation episodes are deterministic
/// and leave no trace. The agent keeps one episode state per mode, so an evaluation in the middle
/// of a training episode does not disturb it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Train,
    Eval,
}

/// One env step as the agent sees it.
pub struct StepRecord<'a> {
    pub obs: &'a [f32],
    pub action: &'a [f32],
    pub next_obs: &'a [f32],
    /// r_task(s′, G) (reference §2), before any scaling.
    pub task_reward: f32,
    pub task_goal: &'a [f32],
    pub next_task_goal: &'a [f32],
}

/// A goal-conditioned agent that reaches its goal representation only through the trait.
pub trait Agent: Send {
    fn reset(&mut self, mode: Mode, obs: &[f32], task_goal: &[f32], repr: &mut dyn RepresentationLearner);
    /// Write the action for `obs` (exploration noise in `Mode::Train`).
    fn act(
        &mut self,
        mode: Mode,
        obs: &[f32],
        task_goal: &[f32],
        repr: &mut dyn RepresentationLearner,
        rng: &mut ChaCha8Rng,
        action: &mut [f32],
    );
    /// Record the step just taken; advance goals (and, in training, fill replay).
    fn observe(
        &mut self,
        mode: Mode,
        step: &StepRecord,
        repr: &mut dyn RepresentationLearner,
        rng: &mut ChaCha8Rng,
    );
    /// The training updates that follow env step number `env_steps` (1-based).
    fn update(
        &mut self,
        env_steps: u64,
        repr: &mut dyn RepresentationLearner,
        rng: &mut ChaCha8Rng,
        metrics: &mut dyn MetricSink,
    ) -> Result<()>;
    /// The low-level goal currently in force, for a two-level agent (`trace` reads it); `None`
    /// for an agent without one.
    fn low_goal(&self, _mode: Mode) -> Option<&[f32]> {
        None
    }
    /// Steps before updates start (warm-up with the noisy untrained policies).
    fn warmup_steps(&self) -> u64;
    fn save(&self) -> Vec<u8>;
    fn load(&mut self, bytes: &[u8]) -> Result<()>;
    /// The trained networks alone, without replay buffers or optimiser state (`goalspace
    /// snapshot`): enough to act, evaluate and trace as the checkpoint does, not to resume.
    /// `None`: this agent has no smaller form than `save`.
    fn save_snapshot(&self) -> Option<Vec<u8>> {
        None
    }
    /// Load what `save_snapshot` wrote into an agent built by the same settings.
    fn load_snapshot(&mut self, _bytes: &[u8]) -> Result<()> {
        Err(crate::Error::Checkpoint("this agent does not read snapshots (it writes none)".into()))
    }
    /// The deterministic low-level action toward an externally chosen goal (offline data from a
    /// random high level over a trained low level). `false`: this agent has no such low level.
    fn act_toward(&mut self, _obs: &[f32], _goal: &[f32], _action: &mut [f32]) -> bool {
        false
    }
    /// The update split into named parts, for `goalspace bench`'s breakdown; `None`: this agent
    /// reports its update as a whole.
    fn update_parts(&mut self) -> Option<&mut dyn UpdateParts> {
        None
    }
    /// Draw `n` c-step segments from the agent's own replay (offline fitting on a saved replay).
    /// `false`: the agent keeps no segments.
    fn sample_segments(&self, _n: usize, _rng: &mut ChaCha8Rng, _out: &mut SegmentBatch) -> bool {
        false
    }
}

/// An agent's training update in named parts, each runnable alone (`goalspace bench`).
pub trait UpdateParts {
    /// Each part's name and how many times it runs per env step (1/10 for an update every 10th).
    fn parts(&self, repr: &dyn RepresentationLearner) -> Vec<(&'static str, f64)>;
    /// Run part `i` of `parts` once.
    fn run_part(
        &mut self,
        i: usize,
        repr: &mut dyn RepresentationLearner,
        rng: &mut ChaCha8Rng,
        metrics: &mut dyn MetricSink,
    ) -> Result<()>;
    /// Each replay buffer: name, rows held, capacity.
    fn replay(&self) -> Vec<(&'static str, usize, usize)>;
}
