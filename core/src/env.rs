//! The environment contract.

use crate::Result;
use crate::spec::{EnvSpec, Scene};
use rand_chacha::ChaCha8Rng;

/// A simulated world with a task. Observations are written into caller-owned buffers so the
/// training loop allocates nothing per step.
pub trait Env: Send {
    fn spec(&self) -> &EnvSpec;
    /// Start a new episode (reset noise from `rng`) and write the first observation.
    fn reset(&mut self, rng: &mut ChaCha8Rng, obs: &mut [f32]);
    /// Apply `action` (clipped to the action bounds) for one env step; write the next observation.
    fn step(&mut self, action: &[f32], obs: &mut [f32]);
    /// The simulator state, for checkpoints taken in the middle of an episode.
    fn save_state(&self) -> Vec<u8>;
    fn load_state(&mut self, bytes: &[u8]) -> Result<()>;
    /// Walls, chasms, blocks and the agent, for drawing; `None` for worlds that are not mazes.
    fn scene(&self) -> Option<Scene> {
        None
    }
}
