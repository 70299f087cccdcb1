//! The HIRO agent (reference §2–§3): a meta policy picks a goal g every c steps, the low-level
//! policy pursues it, goals move with the state as g ← g + f(s) − f(s′), and stored meta actions
//! are relabelled off-policy.

use crate::relabel::{Relabel, RelabelScratch, agreement, relabel_goals};
use crate::td3::{CriticAction, DelayedActor, Prefix, Td3, Td3Batch, Td3Settings};
use goalspace_core::nn::Precision;
use goalspace_core::replay::{Segment, SegmentBatch, SegmentReplay, TransitionBatch, TransitionReplay};
use goalspace_core::{
    Agent, AgentHints, BoxSpace, EnvSpec, Error, MetaInput, MetricSink, Mode, PluginConfig,
    RepresentationLearner, Result, Rng, StepRecord, UpdateParts,
};
use serde::{Deserialize, Serialize};

pub use goalspace_core::{Auto, AutoTag};

/// `relabel = "hiro" | "none"` (reference §3.5; the FuN variant is not offered).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RelabelMode {
    Hiro,
    None,
}

/// Settings of the `hiro` agent. Defaults are the reference's (§3, §6).
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct HiroConfig {
    /// c: steps each goal is held (reference: 10).
    pub meta_period: usize,
    /// Discount of the low level (reference: 0.99).
    pub gamma: f32,
    /// Discount of the meta level, per meta transition (reference: 0.99).
    pub meta_gamma: f32,
    /// Polyak rate of the target networks (reference: 0.005).
    pub tau: f32,
    /// Soft target updates every this many train calls, the first call included (reference: 2).
    pub target_update_period: u64,
    /// The actor learns on every this-many-th critic update (TD3's delay; reference: 2).
    pub actor_update_period: u64,
    /// `zero_grad` (the reference: Adam still steps on skipped updates) or `skip` (Fujimoto's TD3).
    pub delayed_actor: DelayedActor,
    /// Where both levels' critics see the action: `"input_and_hidden"` (the reference's TD3
    /// critic, §3.2: at the input and again after the first layer) or `"hidden"` (after the
    /// first layer only).
    pub critic_action: CriticAction,
    /// Std of the target policy smoothing noise, in action units (reference: 0.2, whatever the scale).
    pub target_noise: f32,
    /// That noise is clipped to ±this (reference: 0.5); a′ itself is not clipped to the bounds.
    pub target_noise_clip: f32,
    /// δ of the critics' Huber loss (reference: 1).
    pub huber_delta: f32,
    /// Adam learning rate of the low-level actor (reference: 1e-4).
    pub actor_lr: f32,
    /// Adam learning rate of the low-level critics (reference: 1e-3).
    pub critic_lr: f32,
    /// Adam learning rate of the meta actor (reference: 1e-4).
    pub meta_actor_lr: f32,
    /// Adam learning rate of the meta critics (reference: 1e-3).
    pub meta_critic_lr: f32,
    /// Hidden widths of every actor and critic, both levels (reference: [300, 300]).
    pub hidden: Vec<usize>,
    /// Transitions per low-level update and segments per meta update (reference: 100).
    pub batch_size: usize,
    /// Rows of each replay buffer, low and meta (reference: 200 000).
    pub buffer_size: usize,
    /// Env steps collected with the noisy untrained policies before any update (reference: 2 500).
    pub warmup_steps: u64,
    /// Gaussian std of low-level exploration, in action units (reference: 1.0).
    pub low_explore_std: f32,
    /// Std of meta exploration in goal units; `"auto"` takes the representation's (1 or 5).
    pub meta_explore_std: Auto<f32>,
    /// Hide x, y from the low level (ZERO_OBS); `"auto"` takes the representation's.
    pub low_zero_xy: Auto<bool>,
    /// The meta reward is this times the sum of task rewards over the c steps (reference: 0.1).
    pub meta_reward_scale: f32,
    /// One meta update every this many env steps (reference: 10).
    pub meta_update_every: u64,
    /// Off-policy correction of stored goals: `hiro` (10 candidates, the argmax of the low level's log-likelihood, reference §3.5) or `none`.
    pub relabel: RelabelMode,
    /// Candidates per segment: the original goal, Δ = f(s_c) − f(s_0), and this minus 2 draws around Δ (reference: 10).
    pub relabel_candidates: usize,
    /// Std of those draws, as a fraction of the goal space's half-range (reference: 0.5).
    pub relabel_sigma_scale: f32,
    /// Segments per representation update (reference: 100).
    pub repr_batch_size: usize,
    /// Use two threads: the twin critics of both levels side by side, and the relabelling
    /// forward pass (10 candidates × c states × batch rows through the low-level actor) split in
    /// two. The results are identical either way; turn it off when runs share the cores.
    pub parallel: bool,
    /// Number format of every actor's and critic's matrix multiplies, both levels: `"f32"`, or
    /// `"bf16"` (AMX tiles, f32 sums, f32 master weights and Adam; f32 where the CPU has no AMX).
    pub precision: Precision,
    /// The relabelling's forward pass (10 candidates × c states × batch rows through the low
    /// actor, inference only); `"auto"` takes `precision`.
    pub relabel_precision: Auto<Precision>,
    /// Where the relabelling runs in bf16: every this-many-th meta update it is also run in f32
    /// on the same candidates, and the agreement is reported (`meta/relabel_bf16_agree*`; 0 = never).
    pub relabel_agreement_every: u64,
}

impl Default for HiroConfig {
    fn default() -> Self {
        Self {
            meta_period: 10,
            gamma: 0.99,
            meta_gamma: 0.99,
            tau: 0.005,
            target_update_period: 2,
            actor_update_period: 2,
            delayed_actor: DelayedActor::ZeroGrad,
            critic_action: CriticAction::InputAndHidden,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            huber_delta: 1.0,
            actor_lr: 1e-4,
            critic_lr: 1e-3,
            meta_actor_lr: 1e-4,
            meta_critic_lr: 1e-3,
            hidden: vec![300, 300],
            batch_size: 100,
            buffer_size: 200_000,
            warmup_steps: 2_500,
            low_explore_std: 1.0,
            meta_explore_std: Auto::Auto(AutoTag::Auto),
            low_zero_xy: Auto::Auto(AutoTag::Auto),
            meta_reward_scale: 0.1,
            meta_update_every: 10,
            relabel: RelabelMode::Hiro,
            relabel_candidates: 10,
            relabel_sigma_scale: 0.5,
            repr_batch_size: 100,
            parallel: true,
            precision: Precision::F32,
            relabel_precision: Auto::Auto(AutoTag::Auto),
            relabel_agreement_every: 100,
        }
    }
}

impl PluginConfig for HiroConfig {
    const EXECUTION: &'static [&'static str] = &["parallel"];
    const PRECISION: &'static [&'static str] = &["precision", "relabel_precision"];

    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        let mut need = |ok: bool, k: &str, m: String| {
            if !ok {
                p.push((k.to_string(), m));
            }
        };
        need(self.meta_period >= 1, "meta_period", "must be ≥ 1".into());
        for (k, v) in [("gamma", self.gamma), ("meta_gamma", self.meta_gamma)] {
            need((0.0..=1.0).contains(&v), k, format!("must lie in [0, 1], got {v}"));
        }
        need(self.tau > 0.0 && self.tau <= 1.0, "tau", format!("must lie in (0, 1], got {}", self.tau));
        need(self.target_update_period >= 1, "target_update_period", "must be ≥ 1".into());
        need(self.actor_update_period >= 1, "actor_update_period", "must be ≥ 1".into());
        for (k, v) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("meta_actor_lr", self.meta_actor_lr),
            ("meta_critic_lr", self.meta_critic_lr),
            ("huber_delta", self.huber_delta),
        ] {
            need(v > 0.0 && v.is_finite(), k, format!("must be > 0, got {v}"));
        }
        for (k, v) in [
            ("target_noise", self.target_noise),
            ("target_noise_clip", self.target_noise_clip),
            ("low_explore_std", self.low_explore_std),
            ("meta_reward_scale", self.meta_reward_scale.abs()),
            ("relabel_sigma_scale", self.relabel_sigma_scale),
        ] {
            need(v >= 0.0 && v.is_finite(), k, format!("must be ≥ 0, got {v}"));
        }
        if let Auto::Value(v) = self.meta_explore_std {
            need(v >= 0.0, "meta_explore_std", format!("must be ≥ 0 or \"auto\", got {v}"));
        }
        need(
            !self.hidden.is_empty() && self.hidden.iter().all(|&h| h > 0),
            "hidden",
            "needs ≥ 1 layer, each ≥ 1 wide".into(),
        );
        need(self.batch_size >= 1, "batch_size", "must be ≥ 1".into());
        need(self.repr_batch_size >= 1, "repr_batch_size", "must be ≥ 1".into());
        need(self.buffer_size >= self.batch_size, "buffer_size", "must be ≥ batch_size".into());
        need(self.meta_update_every >= 1, "meta_update_every", "must be ≥ 1".into());
        need(
            self.relabel_candidates >= 2,
            "relabel_candidates",
            "must be ≥ 2 (the original goal and Δ)".into(),
        );
        p
    }
}

/// Rows per forward pass in relabelling (≈ 0.6 MB of activations per layer).
const RELABEL_CHUNK: usize = 500;

/// A relabelling choice counts as clear when its score leads the runner-up's by more than this
/// fraction of |its score|: 4× bf16's relative rounding (2⁻⁸), the scale of the change bf16
/// predictions can make to a score.
pub const RELABEL_CLEAR_MARGIN: f32 = 1.0 / 64.0;

/// The relabelling's forward pass of `rows` low-level inputs through `actor`: the rows split
/// over two threads (`parallel`), in chunks whose activations stay in L2. It dominates a meta
/// update.
fn low_forward(
    actor: &goalspace_core::nn::Mlp,
    ws: &mut [goalspace_core::nn::Workspace; 2],
    parallel: bool,
    precision: Precision,
    x: &[f32],
    rows: usize,
    out: &mut [f32],
) {
    let (w1, w2) = ws.split_at_mut(1);
    let half = if parallel { rows / 2 } else { rows };
    let (ad, id) = (actor.output_dim(), actor.input_dim());
    let (o1, o2) = out.split_at_mut(half * ad);
    let (x1, x2) = x.split_at(half * id);
    // The actor is borrowed for the whole pass, so its packed bf16 weights can be kept.
    let chunked = |workspace: &mut goalspace_core::nn::Workspace, x: &[f32], o: &mut [f32], rows: usize| {
        goalspace_core::amx::reusing_packed_weights(|| {
            for start in (0..rows).step_by(RELABEL_CHUNK) {
                let chunk = RELABEL_CHUNK.min(rows - start);
                let y =
                    actor.forward_in(precision, workspace, &x[start * id..(start + chunk) * id], None, chunk);
                o[start * ad..(start + chunk) * ad].copy_from_slice(y);
            }
        })
    };
    crate::td3::both(
        parallel,
        || chunked(&mut w1[0], x1, o1, half),
        || chunked(&mut w2[0], x2, o2, rows - half),
    );
}

/// Per-episode state of one mode: the goal in force and the segment being collected.
#[derive(Clone, Default, Serialize, Deserialize)]
struct Episode {
    t: u64,
    goal: Vec<f32>,
    seg_active: bool,
    seg_len: usize,
    seg_reward: f32,
    seg_start: Vec<f32>,
    seg_goal: Vec<f32>,
    seg_task_goal: Vec<f32>,
    seg_states: Vec<f32>,
    seg_actions: Vec<f32>,
}

/// Everything a checkpoint must hold.
#[derive(Clone, Serialize, Deserialize)]
struct Saved {
    low: Td3,
    meta: Td3,
    low_replay: TransitionReplay,
    meta_replay: SegmentReplay,
    train: Episode,
}

/// `Saved` without the replay buffers and the optimiser state (`Agent::save_snapshot`).
#[derive(Serialize, Deserialize)]
struct Snapshot {
    low: crate::td3::Td3Nets,
    meta: crate::td3::Td3Nets,
    train: Episode,
}

#[derive(Default)]
struct Scratch {
    low_batch: TransitionBatch,
    meta_batch: SegmentBatch,
    repr_batch: SegmentBatch,
    f_obs: Vec<f32>,
    f_next: Vec<f32>,
    reward: Vec<f32>,
    goals: Vec<f32>,
    relabel: RelabelScratch,
    /// The f32 relabelling beside a bf16 one (`relabel_agreement_every`).
    relabel_f32: RelabelScratch,
    goals_f32: Vec<f32>,
    pair: Vec<f32>,
    f_pair: Vec<f32>,
    /// E2E: f rows, the meta observations of starts and ends, ∂loss/∂(meta observation), ∂loss/∂f.
    meta_f: Vec<f32>,
    meta_start: Vec<f32>,
    meta_end: Vec<f32>,
    meta_grad: Vec<f32>,
    d_f: Vec<f32>,
    /// Eq. 18: the segments the low level learns from, the step of each, f(s_t), continuation.
    low_segments: SegmentBatch,
    low_steps: Vec<usize>,
    f_start: Vec<f32>,
    not_done: Vec<f32>,
    workspaces: [goalspace_core::nn::Workspace; 2],
}

impl Scratch {
    /// [f(a); f(b)] into `f_pair` (one encode of both rows).
    fn encode_pair(&mut self, repr: &mut dyn RepresentationLearner, a: &[f32], b: &[f32], goal_dim: usize) {
        self.pair.clear();
        self.pair.extend_from_slice(a);
        self.pair.extend_from_slice(b);
        self.f_pair.resize(2 * goal_dim, 0.0);
        repr.encode(&self.pair, 2, &mut self.f_pair);
    }
}

pub struct Hiro {
    cfg: HiroConfig,
    obs_dim: usize,
    goal_dim: usize,
    goal_space: BoxSpace,
    action_space: BoxSpace,
    meta_explore_std: f32,
    /// What the meta networks see: the observation, or f(s) (E2E).
    meta_input: MetaInput,
    saved: Saved,
    eval: Episode,
    scratch: Scratch,
    /// Training segments finished since the last update: Σ‖g₀‖, Σ‖f(s₀) + g₀ − f(s_c)‖, count
    /// (how close the low level gets to its subgoals; reported as `low/subgoal_*`).
    subgoal_acc: (f64, f64, u32),
}

impl Hiro {
    pub fn new(
        cfg: HiroConfig,
        env: &EnvSpec,
        repr: &mut dyn RepresentationLearner,
        rng: &mut Rng,
    ) -> Result<Self> {
        let (od, ad, gd, td) = (env.obs_dim(), env.action_dim(), repr.goal_dim(), env.task.goal_dim());
        let goal_space = repr.goal_space().clone();
        if goal_space.dim() != gd {
            return Err(Error::Dimension {
                what: "goal space of the representation".into(),
                got: goal_space.dim(),
                expected: gd,
            });
        }
        if cfg.meta_period > env.episode_len {
            return Err(Error::config(
                "agent.meta_period",
                format!(
                    "is {} but {}'s episodes last {} steps: no goal would be held for its meta period \
                     (reference: 10 of 500)",
                    cfg.meta_period, env.name, env.episode_len
                ),
            ));
        }
        // Without the learner's suggestions: the reference's HIRO (META_EXPLORE_NOISE 1.0, §3.1).
        let hints = repr.agent_hints().unwrap_or(AgentHints { meta_explore_std: 1.0, low_zero_xy: false });
        let mut low_mask = env.obs.mask.clone();
        if cfg.low_zero_xy.or(hints.low_zero_xy) {
            for &i in &env.obs.xy {
                low_mask[i] = 0.0;
            }
        }
        let settings = |actor_lr, critic_lr, gamma| Td3Settings {
            gamma,
            tau: cfg.tau,
            target_period: cfg.target_update_period,
            actor_period: cfg.actor_update_period,
            target_noise: cfg.target_noise,
            target_noise_clip: cfg.target_noise_clip,
            huber_delta: cfg.huber_delta,
            actor_lr,
            critic_lr,
            hidden: cfg.hidden.clone(),
            delayed_actor: cfg.delayed_actor,
            critic_action: cfg.critic_action,
        };
        let mut low = Td3::new(
            od,
            gd,
            env.action.clone(),
            &low_mask,
            settings(cfg.actor_lr, cfg.critic_lr, cfg.gamma),
            rng,
        );
        // The meta level's observation: s, or [f(s)] / [f(s), s] for E2E (f is always visible).
        let meta_input = goalspace_core::meta_input(repr);
        let meta_mask: Vec<f32> = match meta_input {
            MetaInput::Observation => env.obs.mask.clone(),
            MetaInput::Representation { with_obs } => {
                let mut m = vec![1.0; gd];
                if with_obs {
                    m.extend_from_slice(&env.obs.mask);
                }
                m
            }
        };
        let mut meta = Td3::new(
            meta_mask.len(),
            td,
            goal_space.clone(),
            &meta_mask,
            settings(cfg.meta_actor_lr, cfg.meta_critic_lr, cfg.meta_gamma),
            rng,
        );
        (low.parallel, meta.parallel) = (cfg.parallel, cfg.parallel);
        low.set_precision(cfg.precision);
        meta.set_precision(cfg.precision);
        let saved = Saved {
            low,
            meta,
            low_replay: TransitionReplay::new(od, ad, gd, cfg.buffer_size),
            meta_replay: SegmentReplay::new(od, ad, gd, td, cfg.meta_period, cfg.buffer_size),
            train: Episode::default(),
        };
        Ok(Self {
            meta_explore_std: cfg.meta_explore_std.or(hints.meta_explore_std),
            meta_input,
            cfg,
            obs_dim: od,
            goal_dim: gd,
            goal_space,
            action_space: env.action.clone(),
            saved,
            eval: Episode::default(),
            scratch: Scratch::default(),
            subgoal_acc: (0.0, 0.0, 0),
        })
    }

    /// Draw `n` segments from the meta replay (benchmarks, offline fitting).
    pub fn sample_segments(&self, n: usize, rng: &mut Rng, out: &mut SegmentBatch) {
        self.saved.meta_replay.sample(n, rng, out);
    }

    /// Number of c-step segments the meta replay holds.
    pub fn segments_len(&self) -> usize {
        self.saved.meta_replay.len()
    }

    fn episode(&mut self, mode: Mode) -> &mut Episode {
        match mode {
            Mode::Train => &mut self.saved.train,
            Mode::Eval => &mut self.eval,
        }
    }

    /// The step joins the training segment in progress (its states, actions and scaled reward).
    fn record(&mut self, st: &StepRecord) {
        let ep = &mut self.saved.train;
        if ep.seg_active {
            ep.seg_states.extend_from_slice(st.obs);
            ep.seg_actions.extend_from_slice(st.action);
            ep.seg_reward += self.cfg.meta_reward_scale * st.task_reward;
            ep.seg_len += 1;
        }
    }

    /// g = π_meta(s′, G), with exploration noise in training, clipped to the goal space
    /// (reference §2, §5).
    fn choose_goal(
        &mut self,
        mode: Mode,
        st: &StepRecord,
        repr: &mut dyn RepresentationLearner,
        rng: &mut Rng,
        goal: &mut [f32],
    ) {
        let (obs_dim, goal_dim) = (self.obs_dim, self.goal_dim);
        let scratch = &mut self.scratch;
        let meta_in = meta_obs(
            self.meta_input,
            repr,
            st.next_obs,
            1,
            obs_dim,
            goal_dim,
            &mut scratch.meta_f,
            &mut scratch.meta_start,
        );
        self.saved.meta.act_into(meta_in, st.next_task_goal, 1, goal);
        if mode == Mode::Train {
            for g in goal.iter_mut() {
                *g += self.meta_explore_std * goalspace_core::normal(rng);
            }
        }
        self.goal_space.clip(goal);
    }

    /// A training segment of c steps ends where a new goal is chosen: it goes to the meta replay
    /// (with how close its low level came to the goal), and the next one starts at s′ with `goal`.
    fn finish_segment(&mut self, st: &StepRecord, repr: &mut dyn RepresentationLearner, goal: &[f32]) {
        let (obs_dim, goal_dim) = (self.obs_dim, self.goal_dim);
        let ep = &mut self.saved.train;
        if ep.seg_active && ep.seg_len == self.cfg.meta_period {
            let scratch = &mut self.scratch;
            scratch.encode_pair(repr, &ep.seg_start[..obs_dim], &st.next_obs[..obs_dim], goal_dim);
            let (mut initial, mut last) = (0.0f64, 0.0f64);
            for k in 0..goal_dim {
                let g = ep.seg_goal[k] as f64;
                initial += g * g;
                let r = g + (scratch.f_pair[k] - scratch.f_pair[goal_dim + k]) as f64;
                last += r * r;
            }
            self.subgoal_acc.0 += initial.sqrt();
            self.subgoal_acc.1 += last.sqrt();
            self.subgoal_acc.2 += 1;
            self.saved.meta_replay.push(&Segment {
                start: &ep.seg_start,
                goal: &ep.seg_goal,
                reward: ep.seg_reward,
                end: st.next_obs,
                states: &ep.seg_states,
                actions: &ep.seg_actions,
                task_goal: &ep.seg_task_goal,
                next_task_goal: st.next_task_goal,
            });
        }
        ep.seg_active = true;
        ep.seg_len = 0;
        ep.seg_reward = 0.0;
        ep.seg_start.clear();
        ep.seg_start.extend_from_slice(st.next_obs);
        ep.seg_goal.clear();
        ep.seg_goal.extend_from_slice(goal);
        ep.seg_task_goal.clear();
        ep.seg_task_goal.extend_from_slice(st.next_task_goal);
        ep.seg_states.clear();
        ep.seg_actions.clear();
    }

    /// Between choices the goal keeps its target: g′ = g + f(s) − f(s′) (reference §2).
    fn transition_goal(
        &mut self,
        mode: Mode,
        st: &StepRecord,
        repr: &mut dyn RepresentationLearner,
        next_goal: &mut [f32],
    ) {
        let (obs_dim, goal_dim) = (self.obs_dim, self.goal_dim);
        let scratch = &mut self.scratch;
        scratch.encode_pair(repr, &st.obs[..obs_dim], &st.next_obs[..obs_dim], goal_dim);
        let goal = match mode {
            Mode::Train => &self.saved.train.goal,
            Mode::Eval => &self.eval.goal,
        };
        goalspace_core::goal_transition(
            goal,
            &scratch.f_pair[..goal_dim],
            &scratch.f_pair[goal_dim..],
            next_goal,
        );
    }

    /// The low-level batch cut from c-step segments (the paper's eq. 18) into `scratch.low_batch`, `scratch.reward`
    /// and `scratch.not_done`: step k uniform in 1..=c, goals g_k = g + f(s_t) − f(s_{t+k}) with the
    /// current f, the learner's reward, and the transition into k = c terminal (§4.2: one segment
    /// is the low level's episode).
    fn low_batch_from_segments(&mut self, repr: &mut dyn RepresentationLearner, rng: &mut Rng) {
        let (rows, goal_dim, period) = (self.cfg.batch_size, self.goal_dim, self.cfg.meta_period);
        let scratch = &mut self.scratch;
        self.saved.meta_replay.sample(rows, rng, &mut scratch.low_segments);
        let (low_segments, low_batch) = (&scratch.low_segments, &mut scratch.low_batch);
        let action_dim = low_segments.action_dim;
        scratch.low_steps.clear();
        scratch.low_steps.extend((0..rows).map(|_| rand::Rng::gen_range(rng, 1..=period)));
        for v in [
            &mut low_batch.obs,
            &mut low_batch.next_obs,
            &mut low_batch.action,
            &mut low_batch.goal,
            &mut low_batch.next_goal,
        ] {
            v.clear();
        }
        scratch.not_done.clear();
        for (seg, &k) in scratch.low_steps.iter().enumerate() {
            low_batch.obs.extend_from_slice(low_segments.state_at(seg, k - 1));
            low_batch.next_obs.extend_from_slice(low_segments.state_at(seg, k));
            low_batch.action.extend_from_slice(
                &low_segments.actions[(seg * period + k - 1) * action_dim..(seg * period + k) * action_dim],
            );
            scratch.not_done.push(if k == period { 0.0 } else { 1.0 });
        }
        low_batch.len = rows;
        for v in [&mut scratch.f_start, &mut scratch.f_obs, &mut scratch.f_next] {
            v.resize(rows * goal_dim, 0.0);
        }
        repr.encode(&low_segments.start, rows, &mut scratch.f_start);
        repr.encode(&low_batch.obs, rows, &mut scratch.f_obs);
        repr.encode(&low_batch.next_obs, rows, &mut scratch.f_next);
        for i in 0..rows * goal_dim {
            let target = low_segments.goal[i] + scratch.f_start[i];
            low_batch.goal.push(target - scratch.f_obs[i]);
            low_batch.next_goal.push(target - scratch.f_next[i]);
        }
        scratch.reward.resize(rows, 0.0);
        if let Some(r) = repr.segment_reward() {
            r.segment_low_reward(low_segments, &scratch.low_steps, &mut scratch.reward);
        }
    }

    /// One low-level TD3 update; returns the critic loss.
    pub fn update_low(
        &mut self,
        repr: &mut dyn RepresentationLearner,
        rng: &mut Rng,
        metrics: &mut dyn MetricSink,
    ) -> f64 {
        let _scope = goalspace_core::profile::scope("low-level update");
        let (rows, goal_dim) = (self.cfg.batch_size, self.goal_dim);
        let segments = repr.segment_reward().is_some();
        if segments {
            if self.saved.meta_replay.is_empty() {
                return 0.0;
            }
            self.low_batch_from_segments(repr, rng);
        } else {
            let scratch = &mut self.scratch;
            self.saved.low_replay.sample(rows, rng, &mut scratch.low_batch);
            scratch.f_obs.resize(rows * goal_dim, 0.0);
            scratch.f_next.resize(rows * goal_dim, 0.0);
            repr.encode(&scratch.low_batch.obs, rows, &mut scratch.f_obs);
            repr.encode(&scratch.low_batch.next_obs, rows, &mut scratch.f_next);
            scratch.reward.resize(rows, 0.0);
            // The low-level reward is recomputed at training time with the current f (reference §3.4).
            goalspace_core::negative_distance_reward(
                goal_dim,
                &scratch.f_obs,
                &scratch.low_batch.goal,
                &scratch.f_next,
                rows,
                &mut scratch.reward,
            );
        }
        let scratch = &self.scratch;
        metrics.record("low/reward", scratch.reward.iter().map(|v| *v as f64).sum::<f64>() / rows as f64);
        let low_batch = &scratch.low_batch;
        let mut sink = Tap { inner: metrics, last: 0.0, key: "low/critic_loss" };
        let batch = Td3Batch {
            obs: &low_batch.obs,
            cond: &low_batch.goal,
            action: &low_batch.action,
            reward: &scratch.reward,
            next_obs: &low_batch.next_obs,
            next_cond: &low_batch.next_goal,
            not_done: segments.then_some(&scratch.not_done[..]),
            rows,
        };
        self.saved.low.update(
            &batch,
            rng,
            &mut sink,
            Prefix { critic_loss: "low/critic_loss", actor_loss: "low/actor_loss", q: "low/q" },
            None,
        );
        sink.last
    }

    /// One meta update (with relabelling when on); returns the critic loss. With E2E the critic
    /// loss's gradient into f(s_start) goes to the representation (the target's f(s_end) and the
    /// actor's loss give none).
    pub fn update_meta(
        &mut self,
        repr: &mut dyn RepresentationLearner,
        rng: &mut Rng,
        metrics: &mut dyn MetricSink,
    ) -> Result<f64> {
        let _scope = goalspace_core::profile::scope("meta update");
        let rows = self.cfg.batch_size;
        let (goal_dim, obs_dim) = (self.goal_dim, self.obs_dim);
        let Self { saved, scratch, cfg, goal_space, action_space, meta_input, .. } = self;
        saved.meta_replay.sample(rows, rng, &mut scratch.meta_batch);
        scratch.goals.resize(rows * goal_dim, 0.0);
        match cfg.relabel {
            RelabelMode::None => scratch.goals.copy_from_slice(&scratch.meta_batch.goal),
            RelabelMode::Hiro => {
                let r = Relabel {
                    candidates: cfg.relabel_candidates,
                    sigma_scale: cfg.relabel_sigma_scale,
                    goal_space,
                    action_space,
                };
                let actor = &saved.low.actor;
                let (ws, parallel) = (&mut scratch.workspaces, cfg.parallel);
                let precision = cfg.relabel_precision.or(cfg.precision);
                let every = cfg.relabel_agreement_every;
                let check = precision == Precision::Bf16
                    && goalspace_core::nn::bf16_available()
                    && every > 0
                    && saved.meta.train_calls % every == 0;
                // The same draws for the f32 check: it sees the same candidates.
                let mut check_rng = check.then(|| rng.clone());
                let relabelling = goalspace_core::profile::scope("relabelling");
                let kept = relabel_goals(
                    &r,
                    &scratch.meta_batch,
                    &mut |o, rows, out| repr.encode(o, rows, out),
                    &mut |x, rows, out| low_forward(actor, ws, parallel, precision, x, rows, out),
                    rng,
                    &mut scratch.relabel,
                    &mut scratch.goals,
                );
                if let Some(check_rng) = &mut check_rng {
                    scratch.goals_f32.resize(rows * goal_dim, 0.0);
                    relabel_goals(
                        &r,
                        &scratch.meta_batch,
                        &mut |o, rows, out| repr.encode(o, rows, out),
                        &mut |x, rows, out| low_forward(actor, ws, parallel, Precision::F32, x, rows, out),
                        check_rng,
                        &mut scratch.relabel_f32,
                        &mut scratch.goals_f32,
                    );
                    let (all, clear, _) =
                        agreement(&scratch.relabel_f32, &scratch.relabel, RELABEL_CLEAR_MARGIN);
                    metrics.record("meta/relabel_bf16_agree", all);
                    metrics.record("meta/relabel_bf16_agree_clear", clear);
                }
                drop(relabelling);
                metrics.record("meta/relabel_kept_original", kept as f64 / rows as f64);
            }
        }
        let meta_batch = &scratch.meta_batch;
        metrics.record("meta/reward", meta_batch.reward.iter().map(|v| *v as f64).sum::<f64>() / rows as f64);
        let e2e = *meta_input != MetaInput::Observation;
        let start = meta_obs(
            *meta_input,
            repr,
            &meta_batch.start,
            rows,
            obs_dim,
            goal_dim,
            &mut scratch.meta_f,
            &mut scratch.meta_start,
        );
        let end = meta_obs(
            *meta_input,
            repr,
            &meta_batch.end,
            rows,
            obs_dim,
            goal_dim,
            &mut scratch.meta_f,
            &mut scratch.meta_end,
        );
        let mut sink = Tap { inner: metrics, last: 0.0, key: "meta/critic_loss" };
        let batch = Td3Batch {
            obs: start,
            cond: &meta_batch.task_goal,
            action: &scratch.goals,
            reward: &meta_batch.reward,
            next_obs: end,
            next_cond: &meta_batch.next_task_goal,
            not_done: None,
            rows,
        };
        saved.meta.update(
            &batch,
            rng,
            &mut sink,
            Prefix { critic_loss: "meta/critic_loss", actor_loss: "meta/actor_loss", q: "meta/q" },
            if e2e { Some(&mut scratch.meta_grad) } else { None },
        );
        let loss = sink.last;
        if e2e && loss.is_finite() {
            let width = saved.meta.obs_dim;
            scratch.d_f.clear();
            for r in 0..rows {
                scratch.d_f.extend_from_slice(&scratch.meta_grad[r * width..r * width + goal_dim]);
            }
            if let Some(e) = repr.end_to_end() {
                e.apply_goal_gradient(&meta_batch.start, rows, &scratch.d_f, metrics)?;
            }
        }
        Ok(loss)
    }
}

/// The meta level's observation rows: `obs` itself, or [f(s)] / [f(s), s] (E2E) built in `buf`.
#[allow(clippy::too_many_arguments)]
fn meta_obs<'a>(
    mi: MetaInput,
    repr: &mut dyn RepresentationLearner,
    obs: &'a [f32],
    rows: usize,
    od: usize,
    gd: usize,
    f: &mut Vec<f32>,
    buf: &'a mut Vec<f32>,
) -> &'a [f32] {
    let MetaInput::Representation { with_obs } = mi else {
        return obs;
    };
    f.resize(rows * gd, 0.0);
    repr.encode(&obs[..rows * od], rows, f);
    buf.clear();
    for r in 0..rows {
        buf.extend_from_slice(&f[r * gd..(r + 1) * gd]);
        if with_obs {
            buf.extend_from_slice(&obs[r * od..(r + 1) * od]);
        }
    }
    buf
}

/// Passes metrics through and remembers one of them (to check for NaN).
struct Tap<'a> {
    inner: &'a mut dyn MetricSink,
    key: &'static str,
    last: f64,
}
impl MetricSink for Tap<'_> {
    fn record(&mut self, name: &'static str, value: f64) {
        if name == self.key {
            self.last = value;
        }
        self.inner.record(name, value);
    }
}

/// `update`'s three parts, as `goalspace bench` times them.
impl UpdateParts for Hiro {
    fn parts(&self, repr: &dyn RepresentationLearner) -> Vec<(&'static str, f64)> {
        let mut parts = vec![("low-level TD3 update", 1.0)];
        if repr.trainable() {
            parts.push(("representation update", 1.0));
        }
        parts.push(("meta update + relabelling", 1.0 / self.cfg.meta_update_every as f64));
        parts
    }

    fn run_part(
        &mut self,
        i: usize,
        repr: &mut dyn RepresentationLearner,
        rng: &mut Rng,
        m: &mut dyn MetricSink,
    ) -> Result<()> {
        match self.parts(repr).get(i).map(|p| p.0) {
            Some("low-level TD3 update") => {
                self.update_low(repr, rng, m);
            }
            Some("representation update") => {
                let _scope = goalspace_core::profile::scope("representation update");
                self.saved.meta_replay.sample(self.cfg.repr_batch_size, rng, &mut self.scratch.repr_batch);
                repr.update(&self.scratch.repr_batch, rng, m)?;
            }
            Some(_) => {
                self.update_meta(repr, rng, m)?;
            }
            None => return Err(Error::config("bench", format!("HIRO's update has no part {i}"))),
        }
        Ok(())
    }

    fn replay(&self) -> Vec<(&'static str, usize, usize)> {
        vec![
            ("low-level transitions", self.saved.low_replay.len(), self.cfg.buffer_size),
            ("meta segments", self.saved.meta_replay.len(), self.cfg.buffer_size),
        ]
    }
}

impl Agent for Hiro {
    fn reset(&mut self, mode: Mode, _obs: &[f32], _task_goal: &[f32], _repr: &mut dyn RepresentationLearner) {
        let gd = self.goal_dim;
        let ep = self.episode(mode);
        // The first action of an episode uses g = 0 (reference §5); a partial segment is dropped.
        ep.t = 0;
        ep.goal.clear();
        ep.goal.resize(gd, 0.0);
        ep.seg_active = false;
        ep.seg_len = 0;
    }

    fn act(
        &mut self,
        mode: Mode,
        obs: &[f32],
        _task_goal: &[f32],
        _repr: &mut dyn RepresentationLearner,
        rng: &mut Rng,
        action: &mut [f32],
    ) {
        let goal = match mode {
            Mode::Train => &self.saved.train.goal,
            Mode::Eval => &self.eval.goal,
        };
        self.saved.low.act_into(obs, goal, 1, action);
        if mode == Mode::Train {
            for a in action.iter_mut() {
                *a += self.cfg.low_explore_std * goalspace_core::normal(rng);
            }
            self.action_space.clip(action);
        }
    }

    /// Algorithm 1's bookkeeping after one env step: the training segment records it; every c
    /// steps the high level chooses a new goal (and a finished segment goes to the meta
    /// replay), otherwise the goal follows the state; the low-level transition goes to its
    /// replay with both goals.
    fn observe(&mut self, mode: Mode, st: &StepRecord, repr: &mut dyn RepresentationLearner, rng: &mut Rng) {
        let train = mode == Mode::Train;
        let mut next_goal = std::mem::take(&mut self.scratch.goals);
        next_goal.resize(self.goal_dim, 0.0);
        if train {
            self.record(st);
        }
        if self.episode(mode).t.is_multiple_of(self.cfg.meta_period as u64) {
            // A new subgoal from the state reached after this step (reference §2 timeline).
            self.choose_goal(mode, st, repr, rng, &mut next_goal);
            if train {
                self.finish_segment(st, repr, &next_goal);
            }
        } else {
            self.transition_goal(mode, st, repr, &mut next_goal);
        }
        if train {
            let ep = &self.saved.train;
            self.saved.low_replay.push(st.obs, st.action, st.next_obs, &ep.goal, &next_goal);
        }
        let ep = self.episode(mode);
        std::mem::swap(&mut ep.goal, &mut next_goal);
        ep.t += 1;
        self.scratch.goals = next_goal;
    }

    fn update(
        &mut self,
        env_steps: u64,
        repr: &mut dyn RepresentationLearner,
        rng: &mut Rng,
        metrics: &mut dyn MetricSink,
    ) -> Result<()> {
        if self.subgoal_acc.2 > 0 {
            let (initial, last, segments) = std::mem::take(&mut self.subgoal_acc);
            metrics.record("low/subgoal_initial_distance", initial / segments as f64);
            metrics.record("low/subgoal_final_distance", last / segments as f64);
        }
        if env_steps <= self.cfg.warmup_steps || self.saved.low_replay.is_empty() {
            return Ok(());
        }
        let loss = self.update_low(repr, rng, metrics);
        if !loss.is_finite() {
            return Err(Error::NonFinite { what: "low-level critic loss".into(), step: env_steps });
        }
        if repr.trainable() && !self.saved.meta_replay.is_empty() {
            let _scope = goalspace_core::profile::scope("representation update");
            let rows = self.cfg.repr_batch_size;
            self.saved.meta_replay.sample(rows, rng, &mut self.scratch.repr_batch);
            repr.update(&self.scratch.repr_batch, rng, metrics)?;
        }
        if env_steps.is_multiple_of(self.cfg.meta_update_every) && !self.saved.meta_replay.is_empty() {
            let loss = self.update_meta(repr, rng, metrics)?;
            if !loss.is_finite() {
                return Err(Error::NonFinite { what: "meta critic loss".into(), step: env_steps });
            }
        }
        Ok(())
    }

    fn low_goal(&self, mode: Mode) -> Option<&[f32]> {
        Some(match mode {
            Mode::Train => &self.saved.train.goal,
            Mode::Eval => &self.eval.goal,
        })
    }

    fn warmup_steps(&self) -> u64 {
        self.cfg.warmup_steps
    }

    fn act_toward(&mut self, obs: &[f32], goal: &[f32], action: &mut [f32]) -> bool {
        self.saved.low.act_into(obs, goal, 1, action);
        true
    }

    fn update_parts(&mut self) -> Option<&mut dyn UpdateParts> {
        Some(self)
    }

    fn sample_segments(&self, n: usize, rng: &mut Rng, out: &mut SegmentBatch) -> bool {
        if self.saved.meta_replay.is_empty() {
            return false;
        }
        self.saved.meta_replay.sample(n, rng, out);
        true
    }

    fn save(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.saved)
    }

    fn save_snapshot(&self) -> Option<Vec<u8>> {
        let s = &self.saved;
        Some(goalspace_core::to_bytes(&Snapshot {
            low: s.low.nets(),
            meta: s.meta.nets(),
            train: s.train.clone(),
        }))
    }

    fn load_snapshot(&mut self, bytes: &[u8]) -> Result<()> {
        let p: Snapshot = goalspace_core::from_bytes(bytes, "hiro snapshot")?;
        self.saved.low.load_nets(&p.low, "low-level")?;
        self.saved.meta.load_nets(&p.meta, "meta-level")?;
        self.saved.train = p.train;
        Ok(())
    }

    fn load(&mut self, bytes: &[u8]) -> Result<()> {
        let p: Saved = goalspace_core::from_bytes(bytes, "hiro agent")?;
        let same = |a: &Td3, b: &Td3| a.actor.spec == b.actor.spec && a.critic1.spec == b.critic1.spec;
        if !same(&p.low, &self.saved.low) || !same(&p.meta, &self.saved.meta) {
            return Err(Error::Checkpoint(
                "the saved hiro networks have other shapes than this manifest builds (changed env, representation or hidden sizes?)".into(),
            ));
        }
        self.saved = p;
        (self.saved.low.parallel, self.saved.meta.parallel) = (self.cfg.parallel, self.cfg.parallel);
        self.saved.low.set_precision(self.cfg.precision);
        self.saved.meta.set_precision(self.cfg.precision);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::td3::uniform;
    use rand::SeedableRng;

    /// f(s) = W s, fed to the meta level (E2E-style); keeps the gradient the agent hands back.
    struct Linear {
        w: Vec<f32>,
        od: usize,
        space: BoxSpace,
        got: Vec<f32>,
    }
    impl goalspace_core::EndToEnd for Linear {
        fn with_obs(&self) -> bool {
            false
        }
        fn apply_goal_gradient(
            &mut self,
            _: &[f32],
            _: usize,
            d_f: &[f32],
            _: &mut dyn MetricSink,
        ) -> Result<()> {
            self.got = d_f.to_vec();
            Ok(())
        }
    }
    impl RepresentationLearner for Linear {
        fn goal_space(&self) -> &BoxSpace {
            &self.space
        }
        fn encode(&mut self, obs: &[f32], rows: usize, out: &mut [f32]) {
            for r in 0..rows {
                for i in 0..2 {
                    out[r * 2 + i] =
                        (0..self.od).map(|j| self.w[i * self.od + j] * obs[r * self.od + j]).sum();
                }
            }
        }
        fn end_to_end(&mut self) -> Option<&mut dyn goalspace_core::EndToEnd> {
            Some(self)
        }
        fn save(&self) -> Vec<u8> {
            Vec::new()
        }
        fn load(&mut self, _: &[u8]) -> Result<()> {
            Ok(())
        }
    }

    /// E2E through the agent: the ∂(meta critic loss)/∂f(s) it hands the learner, chained through
    /// f = W s, equals finite differences of the meta critic loss in W (meta γ = 0, so the target
    /// does not move with f; no relabelling, so no argmax).
    #[test]
    fn e2e_gradient_into_f_matches_finite_differences_through_the_agent() {
        let (od, c) = (4, 3);
        let mut rng = Rng::seed_from_u64(1);
        let w: Vec<f32> = (0..2 * od).map(|_| rand::Rng::gen_range(&mut rng, -1.0..1.0)).collect();
        let mut repr = Linear { w, od, space: BoxSpace::symmetric(2, 2.0), got: vec![] };
        let cfg = HiroConfig {
            meta_period: c,
            hidden: vec![16, 16],
            batch_size: 8,
            buffer_size: 64,
            relabel: RelabelMode::None,
            meta_gamma: 0.0,
            meta_critic_lr: 0.0,
            ..Default::default()
        };
        let env = EnvSpec::synthetic(od, 2);
        let mut h = Hiro::new(cfg, &env, &mut repr, &mut rng).unwrap();
        assert_eq!(h.saved.meta.obs_dim, 2, "the meta level sees f(s), not s");
        for _ in 0..20 {
            let (s0, g, s1, st, a, tg) = (
                uniform(od, 1.0, &mut rng),
                uniform(2, 1.0, &mut rng),
                uniform(od, 1.0, &mut rng),
                uniform(c * od, 1.0, &mut rng),
                uniform(c * 2, 1.0, &mut rng),
                uniform(2, 1.0, &mut rng),
            );
            let reward = 3.0 * rand::Rng::gen_range(&mut rng, -1.0..1.0f32);
            h.saved.meta_replay.push(&Segment {
                start: &s0,
                goal: &g,
                reward,
                end: &s1,
                states: &st,
                actions: &a,
                task_goal: &tg,
                next_task_goal: &tg,
            });
        }
        // Weights larger than the init (output layer U(±0.003)), so dQ/df is not ≈ 0.
        for net in [&mut h.saved.meta.critic1, &mut h.saved.meta.critic2] {
            for p in net.params.iter_mut() {
                *p = rand::Rng::gen_range(&mut rng, -0.5..0.5);
            }
        }
        let saved = h.saved.clone();
        let loss_at = |h: &mut Hiro, repr: &mut Linear| {
            h.saved = saved.clone();
            h.update_meta(repr, &mut Rng::seed_from_u64(9), &mut goalspace_core::NoMetrics).unwrap()
        };
        loss_at(&mut h, &mut repr);
        let (d_f, starts) = (repr.got.clone(), h.scratch.meta_batch.start.clone());
        assert_eq!(d_f.len(), 8 * 2);
        // ∂loss/∂W[i, j] = Σ_r ∂loss/∂f_r[i] · s_r[j] for f = W s.
        let analytic: Vec<f32> = (0..2 * od)
            .map(|q| (0..8).map(|r| d_f[r * 2 + q / od] * starts[r * od + q % od]).sum())
            .collect();
        let w = repr.w.clone();
        let mut loss = |p: &[f32]| {
            repr.w.copy_from_slice(p);
            loss_at(&mut h, &mut repr)
        };
        let tol = goalspace_core::gradcheck::Tolerance { abs: 2e-3, rel: 0.02 };
        let seen = goalspace_core::gradcheck::check("W", &mut loss, &w, &analytic, 1e-3, 1, tol).unwrap();
        assert!(seen.nonzero >= 4, "the check must see real gradients ({seen:?})");
    }

    /// The actor's gradient dQ1/da through the agent's own low-level critic (default settings:
    /// the reference's critic, a at the input and after the first layer) equals finite
    /// differences of Q1 in a; and it is not the gradient of one entry point alone.
    #[test]
    fn actor_gradient_dq_da_matches_finite_differences_through_the_agents_critic() {
        let (od, ad, rows) = (6, 3, 4);
        let mut rng = Rng::seed_from_u64(5);
        let mut repr = Linear { w: vec![0.0; 2 * od], od, space: BoxSpace::symmetric(2, 2.0), got: vec![] };
        let env = EnvSpec::synthetic(od, ad);
        let mut h = Hiro::new(HiroConfig::default(), &env, &mut repr, &mut rng).unwrap();
        let low = &mut h.saved.low;
        assert_eq!(low.critic1.input_dim(), od + 2 + ad, "[s, g, a] at the critic's input");
        assert_eq!(low.critic1.spec.extra, ad, "a again after the first layer");
        // The output layer's init (U(±0.003)) makes Q ≈ 0; larger weights give a real signal.
        let n = low.critic1.params.len();
        for p in &mut low.critic1.params[n - 301..] {
            *p = rand::Rng::gen_range(&mut rng, -0.5..0.5);
        }
        let (obs, goal, act) = (
            uniform(rows * od, 1.0, &mut rng),
            uniform(rows * 2, 2.0, &mut rng),
            uniform(rows * ad, 3.0, &mut rng),
        );
        let g = low.critic_action_gradient(&obs, &goal, &act, rows);
        assert_eq!(g.len(), rows * ad);
        let q_extra_only = {
            let x: Vec<f32> = (0..rows)
                .flat_map(|r| [&obs[r * od..(r + 1) * od], &goal[r * 2..r * 2 + 2]].concat())
                .collect();
            let xa: Vec<f32> = (0..rows)
                .flat_map(|r| [&x[r * (od + 2)..(r + 1) * (od + 2)], &act[r * ad..(r + 1) * ad]].concat())
                .collect();
            low.critic1.forward(&xa, Some(&act), rows);
            low.critic1.backward_extra_only(&vec![1.0; rows]);
            low.critic1.dextra().to_vec()
        };
        // Σ_r Q1(s_r, g_r, a_r): row r's Q depends on a_r only, so its gradient is dQ1/da row by row.
        let mut q_sum = |a: &[f32]| low.q1(&obs, &goal, a, rows).iter().map(|q| *q as f64).sum::<f64>();
        let tol = goalspace_core::gradcheck::Tolerance { abs: 1e-3, rel: 0.02 };
        let seen = goalspace_core::gradcheck::check("a", &mut q_sum, &act, &g, 1e-3, 1, tol).unwrap();
        assert_eq!(seen.nonzero, act.len(), "the check must see real gradients: {seen:?}");
        let differs =
            (0..act.len()).filter(|&i| (q_extra_only[i] - g[i]).abs() > 0.05 * g[i].abs().max(1e-3)).count();
        assert!(differs > act.len() / 2, "the input entry point must contribute to dQ/da");
    }

    #[test]
    fn goal_transition_keeps_the_absolute_target() {
        // g is an offset from f(s): the absolute target f(s) + g must not move as s moves.
        let g = [3.0, -1.0];
        let (fs, fn_) = ([1.0, 2.0], [1.5, 1.0]);
        let mut out = [0.0; 2];
        goalspace_core::goal_transition(&g, &fs, &fn_, &mut out);
        assert_eq!(out, [2.5, 0.0]);
        assert_eq!([fs[0] + g[0], fs[1] + g[1]], [fn_[0] + out[0], fn_[1] + out[1]]);
    }
}
