//! `goalspace bench`: agent steps/s of the full training step on Point Maze (env step + low-level
//! update + 1/10 meta update with relabelling) and µs for each part, single-threaded.

use crate::manifest::{OutputConfig, RunConfig, Section, TrainConfig};
use crate::runner::{Plugins, build};
use goalspace_core::{Mode, NoMetrics, Registry, StepRecord, rng_stream};
use goalspace_hiro::{Hiro, HiroConfig};
use rand::Rng as _;
use std::time::Instant;

pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Collect `n` env steps into the agent's replay (no updates), as in training.
/// The training episode being collected, with its buffers (reused: the timed loop collects one
/// step per call and must not allocate).
struct Rollout {
    spec: goalspace_core::EnvSpec,
    obs: Vec<f32>,
    next: Vec<f32>,
    a: Vec<f32>,
    goal: Vec<f32>,
    t: usize,
}

impl Rollout {
    fn new(spec: &goalspace_core::EnvSpec) -> Self {
        Self {
            spec: spec.clone(),
            obs: vec![0.0; spec.obs_dim()],
            next: vec![0.0; spec.obs_dim()],
            a: vec![0.0; spec.action_dim()],
            goal: vec![0.0; spec.task.goal_dim()],
            t: 0,
        }
    }
}

fn collect(p: &mut Plugins, hiro: &mut Hiro, n: u64, rng: &mut goalspace_core::Rng, ro: &mut Rollout) {
    use goalspace_core::Agent;
    let Rollout { spec, obs, next, a, goal, t } = ro;
    for _ in 0..n {
        if *t == 0 {
            p.env.reset(rng, obs);
            let b = &spec.task.train_goals;
            for (i, g) in goal.iter_mut().enumerate() {
                *g = rng.gen_range(b.low[i]..b.high[i]);
            }
            hiro.reset(Mode::Train, obs, goal, p.repr.as_mut());
        }
        hiro.act(Mode::Train, obs, goal, p.repr.as_mut(), rng, a);
        p.env.step(a, next);
        let r = spec.task.reward(next, goal);
        let rec = StepRecord {
            obs,
            action: a,
            next_obs: next,
            task_reward: r,
            task_goal: goal,
            next_task_goal: goal,
        };
        hiro.observe(Mode::Train, &rec, p.repr.as_mut(), rng);
        std::mem::swap(obs, next);
        *t = (*t + 1) % spec.episode_len;
    }
}

/// What `goalspace bench` measures.
pub struct BenchArgs<'a> {
    pub steps: u64,
    pub fill_replay: bool,
    pub json: bool,
    pub serial: bool,
    pub repr: &'a str,
    pub env_name: &'a str,
    pub repr_sets: &'a [String],
    pub agent_sets: &'a [String],
}

pub fn run(reg: &Registry, args: BenchArgs) -> anyhow::Result<()> {
    let BenchArgs { steps, fill_replay, json, serial, repr, env_name, repr_sets, agent_sets } = args;
    let mut hv = serde_json::to_value(HiroConfig { parallel: !serial, ..HiroConfig::default() })?;
    for raw in agent_sets {
        let (k, v) =
            crate::manifest::parse_set(raw).map_err(|e| anyhow::anyhow!("--agent-set {raw}: {e}"))?;
        hv[k.as_str()] = serde_json::to_value(v)?;
    }
    let hcfg: HiroConfig = serde_json::from_value(hv).map_err(|e| anyhow::anyhow!("--agent-set: {e}"))?;
    let mut rs = serde_json::Map::new();
    for raw in repr_sets {
        let (k, v) = crate::manifest::parse_set(raw).map_err(|e| anyhow::anyhow!("--repr-set {raw}: {e}"))?;
        rs.insert(k, serde_json::to_value(v)?);
    }
    let rsettings = reg
        .resolve(goalspace_core::Kind::Representation, repr, serde_json::Value::Object(rs))
        .map_err(|e| anyhow::anyhow!("{}", e.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("; ")))?;
    let cfg = RunConfig {
        env: Section {
            name: env_name.into(),
            settings: reg.resolve(goalspace_core::Kind::Env, env_name, serde_json::json!({})).map_err(
                |e| anyhow::anyhow!("{}", e.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("; ")),
            )?,
        },
        agent: Section { name: "hiro".into(), settings: serde_json::to_value(&hcfg)? },
        representation: Section { name: repr.into(), settings: rsettings },
        transfer: Default::default(),
        train: TrainConfig::default(),
        output: OutputConfig::default(),
        overrides: vec![],
    };
    // --serial: the representation's threads off too (the agent's come from `hcfg`).
    let cfg = if serial { crate::sweep::single_threaded(&cfg) } else { cfg };
    let mut p = build(reg, &cfg)?;
    let spec = p.env.spec().clone();
    let mut init = rng_stream(0, 99);
    let mut hiro = Hiro::new(hcfg.clone(), &spec, p.repr.as_ref(), &mut init)?;
    let mut rng = rng_stream(0, 7);
    let mut ro = Rollout::new(&spec);
    // Warm-up as in training (2 500 steps), then a few hundred updates to settle caches.
    collect(&mut p, &mut hiro, 2_500, &mut rng, &mut ro);
    let mut m = NoMetrics;
    use goalspace_core::Agent;
    for s in 0..300u64 {
        collect(&mut p, &mut hiro, 1, &mut rng, &mut ro);
        hiro.update(2_501 + s, p.repr.as_mut(), &mut rng, &mut m)?;
    }
    // Full training step: act + env step + observe + update (low every step, meta every 10th).
    let t0 = Instant::now();
    for s in 0..steps {
        collect(&mut p, &mut hiro, 1, &mut rng, &mut ro);
        hiro.update(2_801 + s, p.repr.as_mut(), &mut rng, &mut m)?;
    }
    let full = t0.elapsed().as_secs_f64();
    let steps_per_s = steps as f64 / full;
    // Parts.
    let n_env = if spec.obs_dim() > 10 { 2_000 } else { 20_000 };
    let mut next = vec![0.0; spec.obs_dim()];
    let t0 = Instant::now();
    let mut a = vec![0.0; spec.action_dim()];
    for i in 0..n_env {
        for (d, v) in a.iter_mut().enumerate() {
            *v = spec.action.mid(d) + spec.action.half_range(d) * ((i as f32) * 0.37 + d as f32).sin();
        }
        p.env.step(&a, &mut next);
    }
    let env_us = t0.elapsed().as_secs_f64() / n_env as f64 * 1e6;
    let n_act = 5_000;
    let mut a = vec![0.0; spec.action_dim()];
    let t0 = Instant::now();
    for _ in 0..n_act {
        hiro.act(Mode::Train, &ro.obs, &ro.goal, p.repr.as_mut(), &mut rng, &mut a);
    }
    let act_us = t0.elapsed().as_secs_f64() / n_act as f64 * 1e6;
    let n_low = 500;
    let t0 = Instant::now();
    for _ in 0..n_low {
        hiro.update_low(p.repr.as_mut(), &mut rng, &mut m);
    }
    let low_us = t0.elapsed().as_secs_f64() / n_low as f64 * 1e6;
    let n_meta = 100;
    let t0 = Instant::now();
    for _ in 0..n_meta {
        hiro.update_meta(p.repr.as_mut(), &mut rng, &mut m)?;
    }
    let meta_us = t0.elapsed().as_secs_f64() / n_meta as f64 * 1e6;
    let mut repr_us = 0.0;
    if p.repr.trainable() {
        let mut sb = goalspace_core::replay::SegmentBatch::default();
        let n_repr = 300;
        let mut total = 0.0;
        for _ in 0..n_repr {
            hiro.sample_segments(hcfg.repr_batch_size, &mut rng, &mut sb);
            let t0 = Instant::now();
            p.repr.update(&sb, &mut rng, &mut m)?;
            total += t0.elapsed().as_secs_f64();
        }
        repr_us = total / n_repr as f64 * 1e6;
    }
    let mut peak = peak_rss_mib();
    let mut filled = None;
    if fill_replay {
        let cap = HiroConfig::default().buffer_size as u64;
        // One meta row per 10 env steps: filling the meta buffer fills the low one ten times over.
        let need = (cap * 10).saturating_sub(hiro.meta_replay_len() as u64 * 10);
        collect(&mut p, &mut hiro, need, &mut rng, &mut ro);
        for s in 0..200u64 {
            hiro.update(10 + s, p.repr.as_mut(), &mut rng, &mut m)?;
        }
        // A checkpoint serializes everything at once: include it in the peak.
        let bytes = hiro.save().len();
        filled = Some((hiro.low_replay_len(), hiro.meta_replay_len(), bytes));
        peak = peak_rss_mib();
    }
    let update_step_us = env_us + act_us + low_us + repr_us + meta_us / 10.0;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "env": env_name, "representation": repr, "representation_settings": repr_sets, "agent": "hiro", "agent_settings": agent_sets, "repr_update_us": repr_us, "threads": if serial { 1 } else { 2 },
                "agent_steps_per_s": steps_per_s, "env_step_us": env_us, "act_us": act_us,
                "low_update_us": low_us, "meta_update_us": meta_us,
                "sum_of_parts_steps_per_s": 1e6 / update_step_us,
                "peak_rss_mib": peak, "replay_rows": filled,
            })
        );
    } else {
        println!(
            "goalspace bench: {env_name} + hiro {agent_sets:?} + {repr} {repr_sets:?}, batch 100, hidden 300-300, {} thread(s)",
            if serial { 1 } else { 2 }
        );
        println!("full training step           {steps_per_s:>10.1} agent steps/s  ({steps} steps)");
        println!("  env step                   {env_us:>10.2} µs");
        println!("  act (low-level actor)      {act_us:>10.2} µs");
        println!("  low-level TD3 update       {low_us:>10.1} µs");
        if repr_us > 0.0 {
            println!("  representation update      {repr_us:>10.1} µs");
        }
        println!("  meta update + relabelling  {meta_us:>10.1} µs  (1 per 10 steps)");
        println!("  sum of parts               {:>10.1} agent steps/s", 1e6 / update_step_us);
        if let Some((l, mrows, bytes)) = filled {
            println!(
                "replay filled: {l} low rows, {mrows} meta rows; checkpoint of the agent {:.1} MiB",
                bytes as f64 / 1048576.0
            );
        }
        if let Some(pk) = peak {
            println!("peak resident memory         {pk:>10.1} MiB");
        }
    }
    Ok(())
}
