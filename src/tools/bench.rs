//! `goalspace bench`: agent steps/s of the full training step (env step, act, observe and the
//! agent's update, through the rollout engine as in training) and µs for each part, for any
//! agent and representation in the registry.

use crate::config::{OutputConfig, RunConfig, Section, TrainConfig, parse_set};
use crate::train::rollout::{Actors, Episode, Rollout};
use crate::train::{Plugins, build};
use goalspace_core::{Kind, Mode, NoMetrics, Registry, rng_stream};
use std::time::Instant;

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
    // Two threads unless --serial (or the flags) say otherwise.
    let named_parallel = agent_sets.iter().any(|s| s.trim_start().starts_with("parallel"));
    if let Some(p) = agent_settings.get_mut("parallel").filter(|p| p.is_boolean() && !named_parallel) {
        *p = serde_json::Value::Bool(!serial);
    }
    let cfg = RunConfig {
        env: Section { name: env_name.into(), settings: settings(reg, Kind::Env, env_name, "--env", &[])? },
        agent: Section { name: agent.into(), settings: agent_settings },
        representation: Section {
            name: repr.into(),
            settings: settings(reg, Kind::Representation, repr, "--repr-set", repr_sets)?,
        },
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
        goalspace_core::profile::enable(true);
        let t0 = Instant::now();
        for s in 0..steps {
            c.steps(&mut p, 1)?;
            p.agent.update(warmup + 301 + steps + s, p.repr.as_mut(), &mut c.rng, &mut m)?;
        }
        let wall = t0.elapsed().as_secs_f64();
        goalspace_core::profile::enable(false);
        Some((wall, goalspace_core::profile::take()))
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
    let budget_rows = budget.as_ref().map(|(wall, rec)| budget_table(*wall, rec, steps));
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
    }
    Ok(())
}

/// Per component, µs per agent step: total, forward, backward, Adam, Polyak, the rest (its
/// nested components excluded: relabelling is inside the meta update, its own row).
type BudgetRow = (String, f64, f64, f64, f64, f64, f64);

fn budget_table(wall: f64, rec: &[(&'static str, &'static str, f64, u64)], steps: u64) -> Vec<BudgetRow> {
    const OUTSIDE: &str = "(outside any scope)";
    let per = |s: f64| s / steps as f64 * 1e6;
    let get = |sc: &str, op: &str| rec.iter().filter(|r| r.0 == sc && r.1 == op).map(|r| r.2).sum::<f64>();
    let mut scopes: Vec<&str> = vec![];
    for r in rec {
        if !scopes.contains(&r.0) {
            scopes.push(r.0);
        }
    }
    let mut rows: Vec<BudgetRow> = scopes
        .iter()
        .map(|sc| {
            let total = if *sc == OUTSIDE { wall - get(OUTSIDE, "nested scopes") } else { get(sc, "total") };
            let (f, b, a, p) = (get(sc, "forward"), get(sc, "backward"), get(sc, "adam"), get(sc, "polyak"));
            let nested = if *sc == OUTSIDE { 0.0 } else { get(sc, "nested scopes") };
            let other = total - f - b - a - p - nested;
            let name = if *sc == OUTSIDE { "rest (episode starts, loop)" } else { sc };
            // (+ 0.0 turns the −0.0 of an empty sum into 0.0.)
            (
                name.to_string(),
                per(total) + 0.0,
                per(f) + 0.0,
                per(b) + 0.0,
                per(a) + 0.0,
                per(p) + 0.0,
                per(other) + 0.0,
            )
        })
        .collect();
    rows.push(("full step (wall)".into(), per(wall), 0.0, 0.0, 0.0, 0.0, 0.0));
    rows
}

fn print_budget(rows: &[BudgetRow], threads: usize) {
    if threads == 1 {
        println!("time budget, µs per agent step (profiled run, one thread):");
    } else {
        println!(
            "time budget, µs per agent step (profiled run; the helper thread's work shows as `other` of its component: --serial for a complete budget):"
        );
    }
    println!(
        "  {:<36} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}",
        "component", "total", "forward", "backward", "adam", "polyak", "other"
    );
    for (name, t, f, b, a, p, o) in rows {
        println!("  {name:<36} {t:>9.1} {f:>9.1} {b:>9.1} {a:>8.1} {p:>8.1} {o:>9.1}");
    }
}

/// One matrix-multiply shape of the networks, as `core::nn::matmul` takes it.
struct Shape {
    what: &'static str,
    m: usize,
    n: usize,
    k: usize,
    ta: bool,
    tb: bool,
}

/// The shapes of the ant_maze + norl step (obs 30, action 8, goal 2, hidden 300-300, batch 100;
/// f 100-100, φ 400-300; relabelling chunks of 500 and the whole 10 000-row pass).
fn kernel_shapes() -> Vec<Shape> {
    let s = |what, m, n, k, ta, tb| Shape { what, m, n, k, ta, tb };
    vec![
        s("critic layer 1 forward x·W", 100, 300, 40, false, false),
        s("hidden forward x·W", 100, 300, 300, false, false),
        s("hidden input grad δ·Wᵀ", 100, 300, 300, false, true),
        s("hidden weight grad xᵀ·δ", 300, 300, 100, true, false),
        s("critic layer 1 weight grad", 40, 300, 100, true, false),
        s("φ layer 1 forward", 100, 400, 110, false, false),
        s("φ layer 2 forward", 100, 300, 400, false, false),
        s("φ layer 2 weight grad", 400, 300, 100, true, false),
        s("f hidden forward", 100, 100, 100, false, false),
        s("relabel chunk layer 1", 500, 300, 32, false, false),
        s("relabel chunk layer 2", 500, 300, 300, false, false),
        s("relabel chunk output layer", 500, 8, 300, false, false),
        s("relabel whole pass layer 2", 10_000, 300, 300, false, false),
    ]
}

/// GFLOP/s of each shape in f32 (the gemm path) and bf16 (AMX), one thread.
pub fn kernels(json: bool) -> anyhow::Result<()> {
    use goalspace_core::nn::{Precision, matmul_in};
    let amx = goalspace_core::amx::status();
    // The AMX peak at its measured clock: 1024 flop per cycle per core at 3.09 GHz
    // (`docs/amx.md` §6).
    let peak = 1024.0 * 3.09;
    let mut rows = Vec::new();
    for sh in kernel_shapes() {
        let (m, n, k) = (sh.m, sh.n, sh.k);
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 104_729) % 1000) as f32 / 500.0 - 1.0).collect();
        let mut dst = vec![0.0; m * n];
        let flop = 2.0 * (m * n * k) as f64;
        let mut time = |p: Precision| {
            let reps = ((2e9 / flop) as usize).clamp(3, 20_000);
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t0 = Instant::now();
                for _ in 0..reps {
                    matmul_in(p, m, n, k, &a, sh.ta, &b, sh.tb, &mut dst, false);
                }
                best = best.min(t0.elapsed().as_secs_f64() / reps as f64);
            }
            best
        };
        let f32_s = time(Precision::F32);
        let bf16_s = amx.is_ok().then(|| time(Precision::Bf16));
        rows.push((sh, f32_s, bf16_s, flop));
    }
    if json {
        let v: Vec<_> = rows
            .iter()
            .map(|(sh, f, b, flop)| {
                serde_json::json!({
                    "shape": sh.what, "m": sh.m, "n": sh.n, "k": sh.k, "ta": sh.ta, "tb": sh.tb,
                    "f32_us": f * 1e6, "f32_gflops": flop / f / 1e9,
                    "bf16_us": b.map(|b| b * 1e6), "bf16_gflops": b.map(|b| flop / b / 1e9),
                    "bf16_peak_fraction": b.map(|b| flop / b / 1e9 / peak),
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "amx": amx.as_ref().err(), "kernels": v }))?
        );
        return Ok(());
    }
    match amx {
        Ok(()) => println!("goalspace bench-kernels: one thread; AMX bf16 peak {peak:.0} GFLOP/s per core"),
        Err(why) => println!("goalspace bench-kernels: one thread; no bf16 column: {why}"),
    }
    println!(
        "{:<30} {:>17} {:>9} {:>8} {:>9} {:>8} {:>6} {:>7}",
        "shape", "m×n×k", "f32 µs", "GFLOP/s", "bf16 µs", "GFLOP/s", "×f32", "% peak"
    );
    for (sh, f, b, flop) in &rows {
        let t = if sh.ta {
            "ᵀ"
        } else if sh.tb {
            "ᵗᵇ"
        } else {
            ""
        };
        let dims = format!("{}×{}×{}{t}", sh.m, sh.n, sh.k);
        match b {
            Some(b) => println!(
                "{:<30} {:>17} {:>9.1} {:>8.0} {:>9.1} {:>8.0} {:>6.2} {:>6.1}%",
                sh.what,
                dims,
                f * 1e6,
                flop / f / 1e9,
                b * 1e6,
                flop / b / 1e9,
                f / b,
                100.0 * flop / b / 1e9 / peak
            ),
            None => println!("{:<30} {:>17} {:>9.1} {:>8.0}", sh.what, dims, f * 1e6, flop / f / 1e9),
        }
    }
    Ok(())
}
