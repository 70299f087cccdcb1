//! `goalspace repr fit MANIFEST`: learn the manifest's representation offline, on data from a
//! stated behaviour (the paper's Figures 2 and 7), then write f, the embedding of held-out
//! episodes and its fidelity.

use crate::manifest::Manifest;
use crate::runner::Plugins;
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
    crate::runner::open_run(reg, run).map(|(_, p)| p).with_context(|| format!("--from {}", run.display()))
}

/// One episode of the behaviour in `env`: (states, actions), `len` steps (len + 1 states).
/// One episode of the behaviour in `env`: (states, actions), `len` steps (len + 1 states). The
/// behaviour sees `proj` of each observation: the dims of its own env, picked by name (so a
/// policy trained without images can drive the Images variant of its env).
fn episode(
    b: Behaviour,
    bp: Option<&mut Plugins>,
    proj: &[usize],
    env: &mut dyn Env,
    c: usize,
    len: usize,
    rng: &mut goalspace_core::Rng,
) -> (Vec<f32>, Vec<f32>) {
    let spec = env.spec().clone();
    let (od, ad) = (spec.obs_dim(), spec.action_dim());
    let project = |o: &[f32], out: &mut Vec<f32>| {
        out.clear();
        out.extend(proj.iter().map(|&i| o[i]));
    };
    let (mut bo, mut bn) = (Vec::new(), Vec::new());
    // The behaviour's own task (its goals are in its own observation's terms).
    let bspec = bp.as_ref().map(|p| p.env.spec().clone()).unwrap_or_else(|| spec.clone());
    let mut obs = vec![0.0; od];
    let mut next = vec![0.0; od];
    let mut action = vec![0.0; ad];
    env.reset(rng, &mut obs);
    project(&obs, &mut bo);
    let (mut states, mut actions) = (obs.clone(), Vec::with_capacity(len * ad));
    let mut bp = bp;
    // Episode state of the behaviours that need it.
    let (mut goal, mut fpair, mut pair) = (Vec::new(), Vec::new(), Vec::new());
    let (mut abs, mut g_agent, mut g_next) = (Vec::new(), Vec::new(), Vec::new());
    if let (Behaviour::Policy | Behaviour::Replay, Some(p)) = (b, bp.as_deref_mut()) {
        let box_ = &spec.task.train_goals;
        let sampled: Vec<f32> = (0..box_.dim())
            .map(|i| {
                if box_.low[i] < box_.high[i] {
                    rng.gen_range(box_.low[i]..box_.high[i])
                } else {
                    box_.low[i]
                }
            })
            .collect();
        spec.task.absolute_goal(&sampled, &obs, &mut abs);
        g_agent = abs.clone();
        g_next = abs.clone();
        spec.task.agent_goal(&abs, &obs, &mut g_agent);
        p.agent.reset(Mode::Eval, &obs, &g_agent, p.repr.as_mut());
    }
    for t in 0..len {
        match (b, bp.as_deref_mut()) {
            (Behaviour::RandomActions, _) | (_, None) => {
                for (i, a) in action.iter_mut().enumerate() {
                    *a = rng.gen_range(spec.action.low[i]..=spec.action.high[i]);
                }
            }
            (Behaviour::RandomHigh, Some(p)) => {
                if t % c == 0 {
                    let gs = p.repr.goal_space();
                    goal = (0..gs.dim()).map(|i| rng.gen_range(gs.low[i]..=gs.high[i])).collect();
                }
                p.agent.act_toward(&bo, &goal, &mut action);
                spec.action.clip(&mut action);
            }
            (Behaviour::Policy | Behaviour::Replay, Some(p)) => {
                p.agent.act(Mode::Eval, &bo, &g_agent, p.repr.as_mut(), rng, &mut action);
            }
        }
        env.step(&action, &mut next);
        project(&next, &mut bn);
        if let (Behaviour::RandomHigh, Some(p)) = (b, bp.as_deref_mut()) {
            // Hold the goal's absolute target: g ← g + f(s) − f(s′) (reference §2).
            let gd = goal.len();
            pair.clear();
            pair.extend_from_slice(&bo);
            pair.extend_from_slice(&bn);
            fpair.resize(2 * gd, 0.0);
            p.repr.encode(&pair, 2, &mut fpair);
            for k in 0..gd {
                goal[k] += fpair[k] - fpair[gd + k];
            }
        }
        if let (Behaviour::Policy | Behaviour::Replay, Some(p)) = (b, bp.as_deref_mut()) {
            bspec.task.agent_goal(&abs, &bn, &mut g_next);
            let r = bspec.task.reward(&bn, &abs);
            let rec = goalspace_core::StepRecord {
                obs: &bo,
                action: &action,
                next_obs: &bn,
                task_reward: r,
                task_goal: &g_agent,
                next_task_goal: &g_next,
            };
            p.agent.observe(Mode::Eval, &rec, p.repr.as_mut(), rng);
            std::mem::swap(&mut g_agent, &mut g_next);
        }
        actions.extend_from_slice(&action);
        states.extend_from_slice(&next);
        std::mem::swap(&mut obs, &mut next);
        std::mem::swap(&mut bo, &mut bn);
    }
    (states, actions)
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
    let m = Manifest::load(&a.manifest, &a.set).map_err(|p| anyhow::anyhow!("{p}"))?;
    let cfg = m.runs(reg).map_err(|p| anyhow::anyhow!("{p}"))?.remove(0);
    let mut env = reg.build_env(&cfg.env.name, cfg.env.settings.clone())?;
    let spec = env.spec().clone();
    let mut init = rng_stream(a.seed, 1);
    let mut learner: Box<dyn RepresentationLearner> = reg.build_representation(
        &cfg.representation.name,
        cfg.representation.settings.clone(),
        &spec,
        &mut init,
    )?;
    if let Some(run) = &a.representation_from {
        let (_, p) = crate::runner::open_run(reg, run)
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
    } else if learner.meta_input() != goalspace_core::MetaInput::Observation {
        bail!(
            "`{}` learns only from the agent's meta critic, so it cannot be fitted offline: train it with \
             `goalspace run` and score it here with --representation-from RUN",
            cfg.representation.name
        );
    }
    let fit_updates = if a.representation_from.is_some() { 0 } else { a.updates };
    let c = learner.meta_period().unwrap_or(10);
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
            let (s, act) = episode(a.behaviour, bp.as_mut(), &proj, env.as_mut(), c, len, &mut rng);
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
        let (s, _) = episode(held_b, bp.as_mut(), &proj, env.as_mut(), c, len, &mut rng);
        let n = s.len() / od;
        states.extend_from_slice(&s);
        ep_of.extend(std::iter::repeat_n(e, n));
        t_of.extend(0..n as u64);
    }
    let n = ep_of.len();
    let gd = learner.goal_dim();
    let mut emb = vec![0.0; n * gd];
    learner.encode(&states, n, &mut emb);
    let [ix, iy] = spec.obs.xy;
    let mut cols = vec![
        Column::new("episode", ColumnData::U64(ep_of.iter().map(|&e| e as u64).collect())),
        Column::new("t", ColumnData::U64(t_of)),
        Column::new("x", ColumnData::F64((0..n).map(|i| Some(states[i * od + ix] as f64)).collect())),
        Column::new("y", ColumnData::F64((0..n).map(|i| Some(states[i * od + iy] as f64)).collect())),
    ];
    for j in 0..gd {
        cols.push(Column::new(
            format!("e{j}"),
            ColumnData::F64((0..n).map(|i| Some(emb[i * gd + j] as f64)).collect()),
        ));
    }
    write_table(&out.join("embedding"), cols)?;
    // The Figure 2 panel of the first three held-out episodes (the first two embedding dims).
    if gd >= 2 {
        let trajs: Vec<crate::figure::Trajectory> = (0..3.min(a.eval_episodes.max(2)))
            .map(|e| {
                let rows = (0..n).filter(|&i| ep_of[i] == e);
                crate::figure::Trajectory {
                    xy: rows.clone().map(|i| (states[i * od + ix], states[i * od + iy])).collect(),
                    emb: rows.map(|i| (emb[i * gd], emb[i * gd + 1])).collect(),
                }
            })
            .collect();
        crate::figure::embedding_png(&out.join("embedding.png"), spec.map.as_ref(), &trajs)?;
    }
    let (r2, geo) = crate::repr_cmd::fidelity(&spec, &states, &ep_of, &emb, gd, a.pairs, &mut rng)?;
    Ok(FitReport {
        out,
        segments,
        first_loss: losses.first().copied().flatten(),
        last_loss: losses.last().copied().flatten(),
        states: n,
        affine_r2: r2,
        geodesic: geo,
    })
}
