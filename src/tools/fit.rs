//! `goalspace repr fit MANIFEST`: learn the manifest's representation offline, on data from a
//! stated behaviour (the paper's Figures 2 and 7), then write f, the embedding of held-out
//! episodes and its fidelity.

use crate::config::Manifest;
use crate::train::rollout::{Actors, Episode, Goal, Rollout};
use crate::train::Plugins;
use anyhow::{Context, bail};
use goalspace_analysis::{Column, ColumnData, write_table};
use goalspace_core::replay::{Segment, SegmentBatch, SegmentReplay};
use goalspace_core::{Env, EnvSpec, MetricSink, Mode, Registry, RepresentationLearner, rng_stream};
use rand::Rng as _;
use std::path::{Path, PathBuf};

/// Where the data come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Behaviour {
    /// Uniform random actions (no checkpoint needed).
    RandomActions,
    /// A random high level over a trained low level (`--from RUN`): every c steps a goal drawn
    /// uniformly from the run's goal space, held and transitioned as in training (Figure 7).
    RandomHigh,
    /// The run's trained policies, deterministic, toward goals drawn from the training box.
    Policy,
    /// The run's saved meta replay (its checkpoint); held-out states come from its policy.
    Replay,
}

#[derive(clap::Args)]
pub struct FitArgs {
    pub manifest: PathBuf,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    #[arg(long, value_enum, default_value = "random-actions")]
    pub behaviour: Behaviour,
    /// The run whose checkpoint supplies the low level, the policy or the replay.
    #[arg(long)]
    pub from: Option<PathBuf>,
    /// Episodes of training data.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Representation updates.
    #[arg(long, default_value_t = 5000)]
    pub updates: usize,
    #[arg(long, default_value_t = 100)]
    pub batch: usize,
    /// Held-out episodes for the embedding table and the fidelity.
    #[arg(long, default_value_t = 10)]
    pub eval_episodes: usize,
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Random state pairs for the geodesic correlation.
    #[arg(long, default_value_t = 2000)]
    pub pairs: usize,
    /// Take the learner, trained, from this run's checkpoint and only score it on the collected
    /// data (no updates): an online representation (e2e, or any other) on the same data as the
    /// offline ones. The run must have the manifest's env and observation.
    #[arg(long, value_name = "RUN")]
    pub representation_from: Option<PathBuf>,
}

pub struct FitReport {
    pub out: PathBuf,
    pub segments: usize,
    pub first_loss: Option<f64>,
    pub last_loss: Option<f64>,
    pub states: usize,
    pub affine_r2: f64,
    pub geodesic: Option<(f64, usize)>,
    /// What the fitted f responds to on the held-out states (as `repr score`'s).
    pub sensitivity: Vec<(String, f64, f64)>,
}

/// Running mean of `repr/loss` between reads.
#[derive(Default)]
struct LossSink {
    sum: f64,
    n: u64,
}

impl MetricSink for LossSink {
    fn record(&mut self, name: &str, value: f64) {
        if name == "repr/loss" {
            self.sum += value;
            self.n += 1;
        }
    }
}

fn behaviour_plugins(reg: &Registry, run: &Path) -> anyhow::Result<Plugins> {
    crate::train::open_run(reg, run).map(|(_, p)| p).with_context(|| format!("--from {}", run.display()))
}

/// The learner's env as the behaviour sees it: the observation of the behaviour's own env, its
/// dims picked by name (so a policy trained without images drives the Images variant of its
/// env), while every full observation is kept for the learner.
struct Projected<'a> {
    inner: &'a mut dyn Env,
    spec: EnvSpec,
    proj: &'a [usize],
    full: Vec<f32>,
    /// The full observations of the episode so far.
    states: Vec<f32>,
}

impl Projected<'_> {
    fn project(&mut self, obs: &mut [f32]) {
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

/// One episode of the behaviour in `env`: (states, actions), `len` steps (len + 1 states).
fn episode(
    b: Behaviour,
    bp: Option<&mut Plugins>,
    proj: &[usize],
    env: &mut dyn Env,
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
            rollout.begin(&mut a, Goal::Train, rng, &mut ep);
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
fn push_segments(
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
fn projection(data: &EnvSpec, learner: &EnvSpec, from: &Path) -> anyhow::Result<Vec<usize>> {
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

pub fn fit(reg: &Registry, a: FitArgs) -> anyhow::Result<FitReport> {
    let m = Manifest::load_any(reg, &a.manifest, &a.set).map_err(|p| anyhow::anyhow!("{p}"))?;
    let cfg = m.runs(reg).map_err(|p| anyhow::anyhow!("{p}"))?.remove(0);
    let mut env = reg.build_env(&cfg.env.name, cfg.env.settings.clone())?;
    let spec = env.spec().clone();
    let mut init = rng_stream(a.seed, 1);
    let mut learner: Box<dyn RepresentationLearner> = reg.build_representation(
        &cfg.representation.name,
        cfg.representation.settings.clone(),
        &spec,
        &cfg.agent.settings,
        &mut init,
    )?;
    if let Some(run) = &a.representation_from {
        let (_, p) = crate::train::open_run(reg, run)
            .with_context(|| format!("--representation-from {}", run.display()))?;
        let od = p.eval_env.spec().obs_dim();
        if od != spec.obs_dim() {
            bail!(
                "--representation-from {}: its learner reads {od}-D observations, the manifest's env gives {}-D",
                run.display(),
                spec.obs_dim()
            );
        }
        learner = p.repr;
    } else if learner.end_to_end().is_some() {
        bail!(
            "`{}` learns only from the agent's meta critic, so it cannot be fitted offline: train it with \
             `goalspace run` and score it here with --representation-from RUN",
            cfg.representation.name
        );
    }
    let fit_updates = if a.representation_from.is_some() { 0 } else { a.updates };
    // Segments as long as the manifest's agent holds a goal (its meta period).
    let c = goalspace_core::registry::meta_period(&cfg.agent.settings).unwrap_or(10);
    let needs_run = a.behaviour != Behaviour::RandomActions;
    let mut proj: Vec<usize> = (0..spec.obs_dim()).collect();
    let mut bp = match (&a.from, needs_run) {
        (Some(r), true) => {
            let p = behaviour_plugins(reg, r)?;
            proj = projection(p.env.spec(), &spec, r)?;
            Some(p)
        }
        (None, true) => bail!("--behaviour {:?} needs --from RUN_DIR (a run with a checkpoint)", a.behaviour),
        (_, false) => None,
    };
    let out = a.out.clone().unwrap_or_else(|| {
        Path::new(&cfg.output.dir)
            .join(format!("{}-fit", cfg.output.experiment))
            .join(format!("{}-{:?}", cfg.representation.name, a.behaviour))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let (od, ad) = (spec.obs_dim(), spec.action_dim());
    let len = spec.episode_len;
    // Training data.
    let mut rng = rng_stream(a.seed, 2);
    let mut replay = SegmentReplay::new(
        od,
        ad,
        learner.goal_dim(),
        spec.task.goal_dim(),
        c,
        (a.episodes * len / c).max(1),
    );
    if a.behaviour != Behaviour::Replay {
        for _ in 0..a.episodes {
            let (s, act) = episode(a.behaviour, bp.as_mut(), &proj, env.as_mut(), c, len, &mut rng)?;
            push_segments(&mut replay, &s, &act, od, ad, c);
        }
    }
    let segments = if a.behaviour == Behaviour::Replay {
        let mut probe = SegmentBatch::default();
        let p = bp.as_ref().expect("replay has a run");
        if !p.agent.sample_segments(1, &mut rng, &mut probe) {
            bail!("the run's agent holds no segments in its replay");
        }
        if probe.obs_dim != od {
            bail!(
                "the run's replay holds {}-D observations, the manifest's env {od}-D: learn from a replay on the \
                 same env and settings (a random-high or policy behaviour can drive the Images variant instead)",
                probe.obs_dim
            );
        }
        if probe.meta_period != c || probe.action_dim != ad {
            bail!(
                "the run's segments are {}-step ({} actions), the learner needs {c}-step",
                probe.meta_period,
                probe.action_dim
            );
        }
        0
    } else {
        replay.len()
    };
    // Fit.
    let mut batch = SegmentBatch::default();
    let mut sink = LossSink::default();
    let (mut steps, mut losses) = (Vec::new(), Vec::new());
    if learner.trainable() {
        for u in 1..=fit_updates {
            match (&bp, a.behaviour) {
                (Some(p), Behaviour::Replay) => {
                    p.agent.sample_segments(a.batch, &mut rng, &mut batch);
                }
                _ => replay.sample(a.batch, &mut rng, &mut batch),
            }
            learner
                .update(&batch, &mut rng, &mut sink)
                .with_context(|| format!("representation update {u}"))?;
            if u % 100 == 0 || u == fit_updates {
                steps.push(u as u64);
                losses.push(Some(sink.sum / sink.n.max(1) as f64));
                sink = LossSink::default();
            }
        }
    }
    write_table(
        &out.join("fit_metrics"),
        vec![
            Column::new("update", ColumnData::U64(steps)),
            Column::new("repr_loss", ColumnData::F64(losses.clone())),
        ],
    )?;
    std::fs::write(out.join("representation.bin"), learner.save())?;
    // Held-out episodes from the same behaviour (the replay's run: its policy), new seed.
    let mut rng = rng_stream(a.seed, 3);
    let held_b = if a.behaviour == Behaviour::Replay { Behaviour::Policy } else { a.behaviour };
    let (mut states, mut ep_of, mut t_of) = (Vec::new(), Vec::new(), Vec::new());
    for e in 0..a.eval_episodes.max(2) {
        let (s, _) = episode(held_b, bp.as_mut(), &proj, env.as_mut(), c, len, &mut rng)?;
        let n = s.len() / od;
        states.extend_from_slice(&s);
        ep_of.extend(std::iter::repeat_n(e, n));
        t_of.extend(0..n as u64);
    }
    let n = ep_of.len();
    let gd = learner.goal_dim();
    let mut emb = vec![0.0; n * gd];
    learner.encode(&states, n, &mut emb);
    let embedded = crate::tools::repr_score::Embedded {
        spec: &spec,
        states: &states,
        episode_of: &ep_of,
        t_of: &t_of,
        emb: &emb,
        gd,
    };
    write_table(&out.join("embedding"), embedded.columns())?;
    // The Figure 2 panel of the first three held-out episodes (the first two embedding dims).
    if gd >= 2 {
        embedded.figure(&out.join("embedding.png"), 0..3.min(a.eval_episodes.max(2)))?;
    }
    let (r2, geo) = crate::tools::repr_score::fidelity(&spec, &states, &ep_of, &emb, gd, a.pairs, &mut rng)?;
    let sensitivity = crate::tools::repr_score::sensitivity(learner.as_mut(), &spec, &states, &emb);
    // What made this f: the schedule, the data's source, the resolved learner and the binary.
    let canonical = |p: &Path| std::fs::canonicalize(p).unwrap_or(p.to_path_buf()).display().to_string();
    let schedule = serde_json::json!({
        "manifest": canonical(&a.manifest),
        "sets": a.set,
        "behaviour": format!("{:?}", a.behaviour),
        "from": a.from.as_deref().map(canonical),
        "representation_from": a.representation_from.as_deref().map(canonical),
        "episodes": a.episodes,
        "updates": fit_updates,
        "batch": a.batch,
        "meta_period": c,
        "eval_episodes": a.eval_episodes.max(2),
        "pairs": a.pairs,
        "seed": a.seed,
        "segments": segments,
        "env": cfg.env.name,
        "representation": cfg.representation.name,
        "representation_settings": cfg.representation.settings,
        "commit": crate::rundir::provenance::commit_label(),
        "kernel": crate::rundir::provenance::kernel(),
    });
    std::fs::write(out.join("fit.json"), serde_json::to_string_pretty(&schedule)?)?;
    Ok(FitReport {
        out,
        segments,
        first_loss: losses.first().copied().flatten(),
        last_loss: losses.last().copied().flatten(),
        states: n,
        affine_r2: r2,
        geodesic: geo,
        sensitivity,
    })
}
