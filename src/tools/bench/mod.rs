//! `goalspace bench`: agent steps/s of the full training step (env step, act, observe and the
//! agent's update, through the rollout engine as in training) and µs for each part, for any
//! agent and representation in the registry.

use crate::config::{OutputConfig, RunConfig, Section, TrainConfig, parse_set};
use crate::train::rollout::{Actors, Episode, Rollout};
use crate::train::{Plugins, build};
use goalspace_core::{Kind, Mode, NoMetrics, Registry, rng_stream};
use std::time::Instant;

mod budget;
pub(crate) use budget::*;
mod kernels;
pub use kernels::*;

pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// What `goalspace bench` measures.
pub struct BenchArgs<'a> {
    pub steps: u64,
    pub fill_replay: bool,
    pub json: bool,
    pub serial: bool,
    pub agent: &'a str,
    pub repr: &'a str,
    pub env_name: &'a str,
    pub repr_sets: &'a [String],
    pub agent_sets: &'a [String],
    /// Also a time budget of the full step by component (`core::profile`).
    pub profile: bool,
}

/// A plugin's settings from `key=value` flags, resolved through the registry (defaults filled,
/// unknown keys refused by name).
pub(crate) fn settings(
    reg: &Registry,
    kind: Kind,
    name: &str,
    flag: &str,
    sets: &[String],
) -> anyhow::Result<serde_json::Value> {
    let mut table = serde_json::Map::new();
    for raw in sets {
        let (k, v) = parse_set(raw).map_err(|e| anyhow::anyhow!("{flag} {raw}: {e}"))?;
        table.insert(k, serde_json::to_value(v)?);
    }
    reg.resolve(kind, name, serde_json::Value::Object(table)).map_err(|e| {
        anyhow::anyhow!("{flag}: {}", e.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("; "))
    })
}

/// The training episode bench steps through (one rng for everything: no stream is checkpointed).
struct Collect {
    rollout: Rollout,
    ep: Episode,
    rng: goalspace_core::Rng,
}

impl Collect {
    /// `n` training steps: act with exploration, step, observe; new episodes as they end.
    fn steps(&mut self, p: &mut Plugins, n: u64) -> anyhow::Result<()> {
        let mut a = Actors { env: p.env.as_mut(), agent: p.agent.as_mut(), repr: p.repr.as_mut() };
        for _ in 0..n {
            self.rollout.train_step(&mut a, &mut self.rng, &mut self.ep)?;
        }
        Ok(())
    }
}

pub fn run(reg: &Registry, args: BenchArgs) -> anyhow::Result<()> {
    let BenchArgs { steps, fill_replay, json, serial, agent, repr, env_name, repr_sets, agent_sets, profile } =
        args;
    let mut agent_settings = settings(reg, Kind::Agent, agent, "--agent-set", agent_sets)?;
    // Two threads unless --serial (or the flags) say otherwise: the agent's execution switches.
    for key in reg.contract(Kind::Agent, agent).execution {
        let named = agent_sets.iter().any(|s| s.trim_start().starts_with(key));
        if let Some(p) = agent_settings.get_mut(*key).filter(|p| p.is_boolean() && !named) {
            *p = serde_json::Value::Bool(!serial);
        }
    }
    let cfg = RunConfig {
        env: Section::new(reg, Kind::Env, env_name, settings(reg, Kind::Env, env_name, "--env", &[])?),
        agent: Section::new(reg, Kind::Agent, agent, agent_settings),
        representation: Section::new(
            reg,
            Kind::Representation,
            repr,
            settings(reg, Kind::Representation, repr, "--repr-set", repr_sets)?,
        ),
        transfer: Default::default(),
        train: TrainConfig::default(),
        output: OutputConfig::default(),
        overrides: vec![],
    };
    let cfg = if serial { crate::sweep::single_threaded(&cfg) } else { cfg };
    let threads = cfg.threads();
    let mut p = build(reg, &cfg)?;
    let spec = p.env.spec().clone();
    let mut c =
        Collect { rollout: Rollout::new(&spec, Mode::Train), ep: Episode::new(&spec), rng: rng_stream(0, 7) };
    let mut m = NoMetrics;
    // Warm-up as in training, then a few hundred updates to settle caches.
    let warmup = p.agent.warmup_steps();
    c.steps(&mut p, warmup)?;
    for s in 0..300u64 {
        c.steps(&mut p, 1)?;
        p.agent.update(warmup + 1 + s, p.repr.as_mut(), &mut c.rng, &mut m)?;
    }
    // The full training step.
    let t0 = Instant::now();
    for s in 0..steps {
        c.steps(&mut p, 1)?;
        p.agent.update(warmup + 301 + s, p.repr.as_mut(), &mut c.rng, &mut m)?;
    }
    let steps_per_s = steps as f64 / t0.elapsed().as_secs_f64();
    // The same loop again with the profiler on (its spans cost ≈ 1 µs per step), for the budget.
    let budget = if profile {
        goalspace_core::profile::take();
        goalspace_core::profile::take_matmuls();
        goalspace_core::profile::enable(true);
        let t0 = Instant::now();
        for s in 0..steps {
            c.steps(&mut p, 1)?;
            p.agent.update(warmup + 301 + steps + s, p.repr.as_mut(), &mut c.rng, &mut m)?;
        }
        let wall = t0.elapsed().as_secs_f64();
        goalspace_core::profile::enable(false);
        Some((wall, goalspace_core::profile::take(), goalspace_core::profile::take_matmuls()))
    } else {
        None
    };
    // Its parts: the env step alone, the policy's action, then each part of the update.
    let n_env = if spec.obs_dim() > 10 { 2_000 } else { 20_000 };
    let mut next = vec![0.0; spec.obs_dim()];
    let mut a = vec![0.0; spec.action_dim()];
    let t0 = Instant::now();
    for i in 0..n_env {
        for (d, v) in a.iter_mut().enumerate() {
            *v = spec.action.mid(d) + spec.action.half_range(d) * ((i as f32) * 0.37 + d as f32).sin();
        }
        p.env.step(&a, &mut next);
    }
    let env_us = t0.elapsed().as_secs_f64() / n_env as f64 * 1e6;
    let n_act = 5_000;
    let goal = c.ep.task_goal.clone();
    let t0 = Instant::now();
    for _ in 0..n_act {
        p.agent.act(Mode::Train, &c.ep.obs, &goal, p.repr.as_mut(), &mut c.rng, &mut a);
    }
    let act_us = t0.elapsed().as_secs_f64() / n_act as f64 * 1e6;
    let mut parts: Vec<(&'static str, f64, f64)> = Vec::new();
    let repr_ref = p.repr.as_ref();
    let names = p.agent.update_parts().map(|u| u.parts(repr_ref)).unwrap_or_default();
    for (i, (name, per_step)) in names.into_iter().enumerate() {
        let n = if per_step >= 1.0 { 500 } else { 100 };
        let up = p.agent.update_parts().expect("listed parts");
        let t0 = Instant::now();
        for _ in 0..n {
            up.run_part(i, p.repr.as_mut(), &mut c.rng, &mut m)?;
        }
        parts.push((name, t0.elapsed().as_secs_f64() / n as f64 * 1e6, per_step));
    }
    let mut peak = peak_rss_mib();
    let mut filled = None;
    if fill_replay {
        // Until every replay buffer holds its capacity, then a checkpoint (it serializes
        // everything at once: include it in the peak).
        let full = |p: &mut Plugins| {
            p.agent.update_parts().map(|u| u.replay().iter().all(|(_, n, cap)| n >= cap)).unwrap_or(true)
        };
        while !full(&mut p) {
            c.steps(&mut p, 10_000)?;
        }
        for s in 0..200u64 {
            p.agent.update(warmup + 10 + s, p.repr.as_mut(), &mut c.rng, &mut m)?;
        }
        let bytes = p.agent.save().len();
        let rows = p.agent.update_parts().map(|u| u.replay()).unwrap_or_default();
        filled = Some((rows, bytes));
        peak = peak_rss_mib();
    }
    let step_us = env_us + act_us + parts.iter().map(|(_, us, per)| us * per).sum::<f64>();
    let budget_rows = budget.as_ref().map(|(wall, rec, _)| budget_table(*wall, rec, steps));
    let roof = budget.as_ref().map(|(wall, rec, mm)| roofline(*wall, rec, mm, steps));
    if json {
        let mut o = serde_json::json!({
            "env": env_name, "representation": repr, "representation_settings": repr_sets, "agent": agent,
            "agent_settings": agent_sets, "threads": threads,
            "agent_steps_per_s": steps_per_s, "env_step_us": env_us, "act_us": act_us,
            "parts_us": parts.iter().map(|(n, us, per)| serde_json::json!({"part": n, "us": us, "per_step": per})).collect::<Vec<_>>(),
            "sum_of_parts_steps_per_s": 1e6 / step_us,
            "peak_rss_mib": peak,
            "replay_rows": filled.as_ref().map(|(r, _)| r.iter().map(|(n, l, _)| serde_json::json!({"buffer": n, "rows": l})).collect::<Vec<_>>()),
        });
        // The names earlier BENCHMARKS.md rows read (benches/*.sh).
        for (name, key) in [
            ("low-level TD3 update", "low_update_us"),
            ("representation update", "repr_update_us"),
            ("meta update + relabelling", "meta_update_us"),
        ] {
            o[key] = serde_json::json!(parts.iter().find(|p| p.0 == name).map_or(0.0, |p| p.1));
        }
        if let Some(rows) = &budget_rows {
            o["budget_us_per_step"] = serde_json::json!(rows
                .iter()
                .map(|r| serde_json::json!({"component": r.0, "total": r.1, "forward": r.2, "backward": r.3, "adam": r.4, "polyak": r.5, "other": r.6}))
                .collect::<Vec<_>>());
        }
        if let Some(r) = &roof {
            o["roofline_us_per_step"] = serde_json::json!(r
                .rows
                .iter()
                .map(|(c, mf, g, t)| serde_json::json!({"component": c, "mflop": mf, "gemm_alone_us": g, "total_us": t}))
                .collect::<Vec<_>>());
            o["gemm_bound_fraction"] = serde_json::json!(r.rows.iter().map(|x| x.2).sum::<f64>() / r.wall_us);
        }
        println!("{o}");
    } else {
        println!(
            "goalspace bench: {env_name} + {agent} {agent_sets:?} + {repr} {repr_sets:?}, {threads} thread(s)"
        );
        println!("full training step           {steps_per_s:>10.1} agent steps/s  ({steps} steps)");
        println!("  env step                   {env_us:>10.2} µs");
        println!("  act                        {act_us:>10.2} µs");
        for (name, us, per) in &parts {
            let every = if *per < 1.0 { format!("  (1 per {:.0} steps)", 1.0 / per) } else { String::new() };
            println!("  {name:<26} {us:>10.1} µs{every}");
        }
        println!("  sum of parts               {:>10.1} agent steps/s", 1e6 / step_us);
        if let Some((rows, bytes)) = &filled {
            let list: Vec<String> = rows.iter().map(|(n, l, _)| format!("{l} {n}")).collect();
            println!(
                "replay filled: {}; checkpoint of the agent {:.1} MiB",
                list.join(", "),
                *bytes as f64 / 1048576.0
            );
        }
        if let Some(pk) = peak {
            println!("peak resident memory         {pk:>10.1} MiB");
        }
        if let Some(rows) = &budget_rows {
            print_budget(rows, threads);
        }
        if let Some(r) = &roof {
            print_roofline(r);
        }
    }
    Ok(())
}
