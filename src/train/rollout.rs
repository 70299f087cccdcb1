//! The rollout engine: one episode at a time, act → env step → observe, with the episode's goal
//! drawn (training) or given (evaluation), made absolute at the start and handed to the agent in
//! its own terms at every step (relative to the position in the Images tasks, reference §2).
//! Training, evaluation, `bench` and `repr fit`'s policy behaviour all step through it.

use anyhow::bail;
use goalspace_core::{Agent, Env, EnvSpec, Mode, RepresentationLearner, Rng, StepRecord};
use serde::{Deserialize, Serialize};

/// Where an episode's randomness comes from. Training draws the env's reset noise, the episode's
/// goal and the agent's exploration from three streams, so that a new draw in one shifts no
/// number in the others; evaluation and offline behaviours draw everything from one.
pub trait Streams {
    fn env(&mut self) -> &mut Rng;
    fn goals(&mut self) -> &mut Rng;
    fn agent(&mut self) -> &mut Rng;
}

impl Streams for Rng {
    fn env(&mut self) -> &mut Rng {
        self
    }
    fn goals(&mut self) -> &mut Rng {
        self
    }
    fn agent(&mut self) -> &mut Rng {
        self
    }
}

/// Training's three streams (see `train::streams`).
pub struct TrainStreams<'a> {
    pub env: &'a mut Rng,
    pub goals: &'a mut Rng,
    pub agent: &'a mut Rng,
}

impl Streams for TrainStreams<'_> {
    fn env(&mut self) -> &mut Rng {
        self.env
    }
    fn goals(&mut self) -> &mut Rng {
        self.goals
    }
    fn agent(&mut self) -> &mut Rng {
        self.agent
    }
}

/// The episode in progress: a checkpoint holds it, so a run resumes in the middle of one.
#[derive(Clone, Serialize, Deserialize)]
pub struct Episode {
    /// Steps taken in this episode; 0 before the first (the next step begins a new episode).
    pub t: usize,
    pub obs: Vec<f32>,
    /// The episode's goal G in absolute terms (what the task reward measures against).
    pub task_goal: Vec<f32>,
}

impl Episode {
    pub fn new(spec: &EnvSpec) -> Self {
        Self { t: 0, obs: vec![0.0; spec.obs_dim()], task_goal: vec![0.0; spec.task.goal_dim()] }
    }
}

/// The goal of a new episode.
#[derive(Clone, Copy)]
pub enum Goal<'a> {
    /// Drawn from the task's training box (from the goals stream).
    Train,
    /// An evaluation goal (relative to the start in the Images tasks).
    Given(&'a [f32]),
}

/// What one step gave.
#[derive(Clone, Copy, Debug)]
pub struct Step {
    /// r_task(s′, G) (reference §2).
    pub reward: f32,
    /// The episode reached its length with this step; the next step begins a new one.
    pub ended: bool,
}

/// The agent, the learner it reads f from and the world it acts in, borrowed for one step.
pub struct Actors<'a> {
    pub env: &'a mut dyn Env,
    pub agent: &'a mut dyn Agent,
    pub repr: &'a mut dyn RepresentationLearner,
}

/// The loop's buffers, reused for every step (the training loop allocates nothing per step).
pub struct Rollout {
    spec: EnvSpec,
    mode: Mode,
    next: Vec<f32>,
    action: Vec<f32>,
    goal: Vec<f32>,
    next_goal: Vec<f32>,
    sampled: Vec<f32>,
}

impl Rollout {
    pub fn new(spec: &EnvSpec, mode: Mode) -> Self {
        let gd = spec.task.goal_dim();
        Self {
            spec: spec.clone(),
            mode,
            next: vec![0.0; spec.obs_dim()],
            action: vec![0.0; spec.action_dim()],
            goal: vec![0.0; gd],
            next_goal: vec![0.0; gd],
            sampled: vec![0.0; gd],
        }
    }

    /// The action of the last step.
    pub fn action(&self) -> &[f32] {
        &self.action
    }

    /// Reset the env, fix the episode's goal and reset the agent's episode state.
    pub fn begin(&mut self, a: &mut Actors, goal: Goal, rng: &mut impl Streams, ep: &mut Episode) {
        let task = &self.spec.task;
        a.env.reset(rng.env(), &mut ep.obs);
        match goal {
            Goal::Train => task.train_goals.sample(rng.goals(), &mut self.sampled),
            Goal::Given(g) => self.sampled.copy_from_slice(g),
        }
        task.absolute_goal(&self.sampled, &ep.obs, &mut ep.task_goal);
        task.agent_goal(&ep.task_goal, &ep.obs, &mut self.goal);
        a.agent.reset(self.mode, &ep.obs, &self.goal, a.repr);
        ep.t = 0;
    }

    /// One env step of the agent's policy (exploring in `Mode::Train`); the agent observes it.
    /// A non-finite action or observation stops here, before it reaches the env or the replay.
    pub fn step(&mut self, a: &mut Actors, rng: &mut impl Streams, ep: &mut Episode) -> anyhow::Result<Step> {
        let task = &self.spec.task;
        task.agent_goal(&ep.task_goal, &ep.obs, &mut self.goal);
        let act = goalspace_core::profile::scope("act");
        a.agent.act(self.mode, &ep.obs, &self.goal, a.repr, rng.agent(), &mut self.action);
        drop(act);
        if self.action.iter().any(|v| !v.is_finite()) {
            bail!(
                "the agent produced a non-finite action {:?}: its networks diverged (check the learning rates)",
                self.action
            );
        }
        let env = goalspace_core::profile::scope("env step");
        a.env.step(&self.action, &mut self.next);
        drop(env);
        if self.next.iter().any(|v| !v.is_finite()) {
            bail!("the environment returned a non-finite observation; the action was {:?}", self.action);
        }
        let reward = task.reward(&self.next, &ep.task_goal);
        task.agent_goal(&ep.task_goal, &self.next, &mut self.next_goal);
        let rec = StepRecord {
            obs: &ep.obs,
            action: &self.action,
            next_obs: &self.next,
            task_reward: reward,
            task_goal: &self.goal,
            next_task_goal: &self.next_goal,
        };
        let observe = goalspace_core::profile::scope("observe (goal transition, replay)");
        a.agent.observe(self.mode, &rec, a.repr, rng.agent());
        drop(observe);
        std::mem::swap(&mut ep.obs, &mut self.next);
        ep.t += 1;
        let ended = ep.t == self.spec.episode_len;
        if ended {
            ep.t = 0;
        }
        Ok(Step { reward, ended })
    }

    /// `step`, beginning a training episode first where the last one ended (Algorithm 1's loop).
    pub fn train_step(
        &mut self,
        a: &mut Actors,
        rng: &mut impl Streams,
        ep: &mut Episode,
    ) -> anyhow::Result<Step> {
        if ep.t == 0 {
            self.begin(a, Goal::Train, rng, ep);
        }
        self.step(a, rng, ep)
    }
}
