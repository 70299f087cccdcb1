//! The data an offline fit learns from: episodes of the chosen behaviour, their c-step segments, the observation projection onto the learner's layout.

#[allow(unused_imports)]
use super::*;

/// Running mean of `repr/loss` between reads.
#[derive(Default)]
pub(crate) struct LossSink {
    pub(crate) sum: f64,
    pub(crate) n: u64,
}

impl MetricSink for LossSink {
    fn record(&mut self, name: &str, value: f64) {
        if name == "repr/loss" {
            self.sum += value;
            self.n += 1;
        }
    }
}

pub(crate) fn behaviour_plugins(reg: &Registry, run: &Path) -> anyhow::Result<Plugins> {
    crate::train::open_run(reg, run).map(|(_, p)| p).with_context(|| format!("--from {}", run.display()))
}

/// The learner's env as the behaviour sees it: the observation of the behaviour's own env, its
/// dims picked by name (so a policy trained without images drives the Images variant of its
/// env), while every full observation is kept for the learner.
pub(crate) struct Projected<'a> {
    pub(crate) inner: &'a mut dyn Env,
    pub(crate) spec: EnvSpec,
    pub(crate) proj: &'a [usize],
    pub(crate) full: Vec<f32>,
    /// The full observations of the episode so far.
    pub(crate) states: Vec<f32>,
}

impl Projected<'_> {
    pub(crate) fn project(&mut self, obs: &mut [f32]) {
        self.states.extend_from_slice(&self.full);
        for (o, &i) in obs.iter_mut().zip(self.proj) {
            *o = self.full[i];
        }
    }
}

impl Env for Projected<'_> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, rng: &mut goalspace_core::Rng, obs: &mut [f32]) {
        self.inner.reset(rng, &mut self.full);
        self.project(obs);
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) {
        self.inner.step(action, &mut self.full);
        self.project(obs);
    }
    fn save_state(&self) -> Vec<u8> {
        self.inner.save_state()
    }
    fn load_state(&mut self, bytes: &[u8]) -> goalspace_core::Result<()> {
        self.inner.load_state(bytes)
    }
}

/// One episode of the behaviour in `env`: (states, actions), `len` steps (len + 1 states). A
/// policy behaviour reaches for `goal` if given, else for goals from the training box.
#[allow(clippy::too_many_arguments)]
pub(crate) fn episode(
    b: Behaviour,
    bp: Option<&mut Plugins>,
    proj: &[usize],
    env: &mut dyn Env,
    goal: Option<&[f32]>,
    c: usize,
    len: usize,
    rng: &mut goalspace_core::Rng,
) -> anyhow::Result<(Vec<f32>, Vec<f32>)> {
    let aspace = env.spec().action.clone();
    // The behaviour's own task (its goals are in its own observation's terms).
    let bspec = bp.as_ref().map(|p| p.env.spec().clone()).unwrap_or_else(|| env.spec().clone());
    let full = vec![0.0; env.spec().obs_dim()];
    let mut world = Projected { inner: env, spec: bspec.clone(), proj, full, states: Vec::new() };
    let mut actions = Vec::with_capacity(len * aspace.dim());
    match (b, bp) {
        (Behaviour::Policy | Behaviour::Replay, Some(p)) => {
            // Its trained policies, deterministic, through the rollout engine as in evaluation.
            let mut rollout = Rollout::new(&bspec, Mode::Eval);
            let mut ep = Episode::new(&bspec);
            let mut a = Actors { env: &mut world, agent: p.agent.as_mut(), repr: p.repr.as_mut() };
            let g = goal.map_or(Goal::Train, Goal::Given);
            rollout.begin(&mut a, g, rng, &mut ep);
            for _ in 0..len {
                rollout.step(&mut a, rng, &mut ep)?;
                actions.extend_from_slice(rollout.action());
            }
        }
        (Behaviour::RandomHigh, Some(p)) => {
            // A goal drawn from the run's goal space every c steps, held between by the goal
            // transition, reached for by the trained low level.
            let (mut obs, mut next) = (vec![0.0; bspec.obs_dim()], vec![0.0; bspec.obs_dim()]);
            let mut action = vec![0.0; aspace.dim()];
            let gs = p.repr.goal_space().clone();
            let (mut goal, mut held) = (vec![0.0; gs.dim()], vec![0.0; gs.dim()]);
            let (mut pair, mut f_pair) = (Vec::new(), vec![0.0; 2 * gs.dim()]);
            world.reset(rng, &mut obs);
            for t in 0..len {
                if t % c == 0 {
                    for (i, g) in goal.iter_mut().enumerate() {
                        *g = rng.gen_range(gs.low[i]..=gs.high[i]);
                    }
                }
                p.agent.act_toward(&obs, &goal, &mut action);
                aspace.clip(&mut action);
                world.step(&action, &mut next);
                pair.clear();
                pair.extend_from_slice(&obs);
                pair.extend_from_slice(&next);
                p.repr.encode(&pair, 2, &mut f_pair);
                let gd = goal.len();
                goalspace_core::goal_transition(&goal, &f_pair[..gd], &f_pair[gd..], &mut held);
                std::mem::swap(&mut goal, &mut held);
                actions.extend_from_slice(&action);
                std::mem::swap(&mut obs, &mut next);
            }
        }
        _ => {
            let (mut obs, mut action) = (vec![0.0; bspec.obs_dim()], vec![0.0; aspace.dim()]);
            world.reset(rng, &mut obs);
            for _ in 0..len {
                for (i, a) in action.iter_mut().enumerate() {
                    *a = rng.gen_range(aspace.low[i]..=aspace.high[i]);
                }
                world.step(&action, &mut obs);
                actions.extend_from_slice(&action);
            }
        }
    }
    Ok((world.states, actions))
}

/// Cut an episode into consecutive c-step segments (s_t, s_t..s_{t+c−1}, a_t..a_{t+c−1}, s_{t+c}).
pub(crate) fn push_segments(
    replay: &mut SegmentReplay,
    states: &[f32],
    actions: &[f32],
    od: usize,
    ad: usize,
    c: usize,
) {
    let steps = actions.len() / ad;
    let zeros_g = vec![0.0; replay.goal_dim];
    let zeros_t = vec![0.0; replay.task_goal_dim];
    let mut t = 0;
    while t + c <= steps {
        replay.push(&Segment {
            start: &states[t * od..(t + 1) * od],
            goal: &zeros_g,
            reward: 0.0,
            end: &states[(t + c) * od..(t + c + 1) * od],
            states: &states[t * od..(t + c) * od],
            actions: &actions[t * ad..(t + c) * ad],
            task_goal: &zeros_t,
            next_task_goal: &zeros_t,
        });
        t += c;
    }
}

/// Where each of the behaviour's observation dims sits in the learner's observation (by name).
pub(crate) fn projection(data: &EnvSpec, learner: &EnvSpec, from: &Path) -> anyhow::Result<Vec<usize>> {
    let refuse = |why: String| {
        anyhow::anyhow!(
            "--from {} was trained on {} ({}-D observations) but the manifest's env is {} ({}-D): {why}; the \
             behaviour must act in the env the representation learns on (its Images variant is fine)",
            from.display(),
            data.name,
            data.obs_dim(),
            learner.name,
            learner.obs_dim()
        )
    };
    if data.name != learner.name || data.action_dim() != learner.action_dim() {
        return Err(refuse("another env".into()));
    }
    data.obs
        .names
        .iter()
        .map(|n| {
            learner
                .obs
                .names
                .iter()
                .position(|m| m == n)
                .ok_or_else(|| refuse(format!("no `{n}` in its observation")))
        })
        .collect()
}

/// An episode's agent x,y per state and its actions, as little-endian bytes (appended to `out`):
/// what a fingerprint of the experience covers, the same whether the learner sees images or not.
pub(crate) fn experience_bytes(spec: &EnvSpec, states: &[f32], actions: &[f32], out: &mut Vec<u8>) {
    let (od, [ix, iy]) = (spec.obs_dim(), spec.obs.xy);
    for s in states.chunks_exact(od) {
        out.extend_from_slice(&s[ix].to_le_bytes());
        out.extend_from_slice(&s[iy].to_le_bytes());
    }
    for a in actions {
        out.extend_from_slice(&a.to_le_bytes());
    }
}
