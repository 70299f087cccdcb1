//! `goalspace describe env`, `goalspace render env` and `goalspace bench env`: look at a world
//! without training anything.

use anyhow::{Context, bail};
use goalspace_core::{Env, Kind, Registry, Scene, rng_stream};
use plotters::prelude::*;
use rand::Rng;
use serde_json::{Value as Json, json};
use std::path::Path;
use std::time::Instant;

/// Build an env from its name and `key=value` settings (an `env.` prefix is allowed).
pub fn build(reg: &Registry, name: &str, sets: &[String]) -> anyhow::Result<Box<dyn Env>> {
    let mut table = serde_json::Map::new();
    for raw in sets {
        let (k, v) = crate::config::parse_set(raw).map_err(|e| anyhow::anyhow!("--set {raw}: {e}"))?;
        let k = k.strip_prefix("env.").unwrap_or(&k).to_string();
        if k.contains('.') || k == "name" {
            bail!(
                "--set {raw}: expected an env setting like `images=true`; see `goalspace describe env {name}`"
            );
        }
        table.insert(k, serde_json::to_value(v)?);
    }
    let settings = reg.resolve(Kind::Env, name, Json::Object(table)).map_err(|errs| {
        anyhow::anyhow!("{}", errs.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("\n"))
    })?;
    Ok(reg.build_env(name, settings)?)
}

/// The env's spec as JSON.
pub fn describe(env: &dyn Env) -> Json {
    let s = env.spec();
    json!({
        "name": s.name,
        "obs_dim": s.obs_dim(),
        "action_dim": s.action_dim(),
        "action_low": s.action.low,
        "action_high": s.action.high,
        "obs_names": s.obs.names,
        "obs_mask": s.obs.mask,
        "xy": s.obs.xy,
        "time_index": s.obs.time_index,
        "episode_len": s.episode_len,
        "goal_indices": s.task.goal_indices,
        "train_goal_low": s.task.train_goals.low,
        "train_goal_high": s.task.train_goals.high,
        "eval_goals": s.task.eval_goals,
        "headline_goal": s.task.headline(),
        "relative_goal": s.task.relative_goal,
        "success_rule": s.task.success_rule,
        "success_threshold": s.task.success_threshold,
    })
}

/// Roll out `steps` env steps (`random` uniform actions or `zero` actions) and draw the scene,
/// the trajectory and the evaluation goals top-down.
pub fn render(env: &mut dyn Env, out: &Path, steps: usize, policy: &str, seed: u64) -> anyhow::Result<()> {
    let spec = env.spec().clone();
    let mut rng = rng_stream(seed, 0);
    let mut obs = vec![0.0; spec.obs_dim()];
    env.reset(&mut rng, &mut obs);
    let first = env.scene().context("this env has no top-down scene to draw")?;
    let [ix, iy] = spec.obs.xy;
    let mut traj = vec![(obs[ix], obs[iy])];
    let mut action = vec![0.0; spec.action_dim()];
    for _ in 0..steps {
        for (i, a) in action.iter_mut().enumerate() {
            *a = match policy {
                "random" => rng.gen_range(spec.action.low[i]..=spec.action.high[i]),
                "zero" => 0.0,
                other => bail!("unknown --policy `{other}`; allowed: random, zero"),
            };
        }
        let mut next = obs.clone();
        env.step(&action, &mut next);
        obs = next;
        traj.push((obs[ix], obs[iy]));
    }
    let last = env.scene().context("scene")?;
    let goals: Vec<(f32, f32)> = if spec.task.relative_goal {
        // Images tasks: the goals are relative to the start.
        spec.task.eval_goals.iter().map(|g| (g[0] + traj[0].0, g[1] + traj[0].1)).collect()
    } else {
        spec.task.eval_goals.iter().map(|g| (g[0], g[1])).collect()
    };
    draw(out, &first, &last, &[traj], &goals, &[])
}

/// Roll out a trained run's deterministic policy toward each evaluation goal and draw it.
pub fn render_run(reg: &Registry, run: &Path, out: &Path, seed: u64) -> anyhow::Result<()> {
    let (_, mut p) = crate::train::open_run(reg, run)?;
    let spec = p.eval_env.spec().clone();
    let [ix, iy] = spec.obs.xy;
    let mut rng = rng_stream(seed, 0);
    let mut first = None;
    let mut trajs = Vec::new();
    let goals = spec.task.eval_goals.clone();
    for g in &goals {
        let mut traj = Vec::new();
        crate::train::eval_episode(&mut p, g, &mut rng, &mut |o| traj.push((o[ix], o[iy])))?;
        trajs.push(traj);
        if first.is_none() {
            first = p.eval_env.scene();
        }
    }
    let first = first.context("this env has no top-down scene to draw")?;
    let last = p.eval_env.scene().context("scene")?;
    let pts: Vec<(f32, f32)> = goals.iter().map(|g| (g[0], g[1])).collect();
    draw(out, &first, &last, &trajs, &pts, &[])
}

/// A subgoal drawn on a path: from where the agent was to the target, and whether the target is
/// in a wall.
pub type Ask = ((f32, f32), (f32, f32), bool);

/// The scene, each trajectory (blue → red in its own time, from a blue dot to a red one; a run's
/// episodes are drawn apart, not joined), the subgoals asked on the way (`goalspace trace`:
/// thin orange lines to an orange dot, black where it is in a wall) and the goals (green crosses).
pub(crate) fn draw(
    out: &Path,
    first: &Scene,
    last: &Scene,
    trajs: &[Vec<(f32, f32)>],
    goals: &[(f32, f32)],
    asks: &[Ask],
) -> anyhow::Result<()> {
    let err = |e: String| anyhow::anyhow!("drawing {}: {e}", out.display());
    let rects = first.walls.iter().chain(&first.chasms).chain(&first.blocks).chain(&last.blocks);
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for r in rects {
        x0 = x0.min(r.x0);
        y0 = y0.min(r.y0);
        x1 = x1.max(r.x1);
        y1 = y1.max(r.y1);
    }
    for &(x, y) in trajs.iter().flatten().chain(goals).chain(asks.iter().map(|a| &a.1)) {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let (cx, cy, h) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.52 * (x1 - x0).max(y1 - y0).max(1.0));
    let root = BitMapBackend::new(out, (600, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut c = ChartBuilder::on(&root)
        .margin(10)
        .build_cartesian_2d((cx - h)..(cx + h), (cy - h)..(cy + h))
        .map_err(|e| err(e.to_string()))?;
    let rect = |r: &goalspace_core::Rect, col: RGBColor, filled: bool| {
        let style = if filled { col.filled() } else { col.stroke_width(2) };
        Rectangle::new([(r.x0, r.y0), (r.x1, r.y1)], style)
    };
    c.draw_series(first.walls.iter().map(|r| rect(r, RGBColor(120, 120, 135), true)))
        .map_err(|e| err(e.to_string()))?;
    c.draw_series(first.chasms.iter().map(|r| rect(r, RGBColor(20, 20, 60), true)))
        .map_err(|e| err(e.to_string()))?;
    // Blocks: where they started (outline) and where they ended (filled).
    c.draw_series(first.blocks.iter().map(|r| rect(r, RGBColor(200, 120, 40), false)))
        .map_err(|e| err(e.to_string()))?;
    c.draw_series(last.blocks.iter().map(|r| rect(r, RGBColor(230, 150, 60), true)))
        .map_err(|e| err(e.to_string()))?;
    let colour =
        |u: f64| RGBColor((40.0 + 200.0 * u) as u8, (80.0 * (1.0 - u)) as u8, (220.0 * (1.0 - u)) as u8);
    for traj in trajs {
        let n = traj.len().max(2);
        c.draw_series(traj.windows(2).enumerate().map(|(t, w)| {
            PathElement::new(vec![w[0], w[1]], colour(t as f64 / (n - 2).max(1) as f64).stroke_width(2))
        }))
        .map_err(|e| err(e.to_string()))?;
    }
    let orange = RGBColor(245, 150, 20);
    c.draw_series(
        asks.iter().map(|(from, to, _)| PathElement::new(vec![*from, *to], orange.mix(0.6).stroke_width(1))),
    )
    .map_err(|e| err(e.to_string()))?;
    c.draw_series(
        asks.iter()
            .map(|(_, to, wall)| Circle::new(*to, 3, if *wall { BLACK.filled() } else { orange.filled() })),
    )
    .map_err(|e| err(e.to_string()))?;
    c.draw_series(trajs.iter().filter_map(|t| t.last()).map(|&p| Circle::new(p, 4, colour(1.0).filled())))
        .map_err(|e| err(e.to_string()))?;
    c.draw_series(trajs.iter().filter_map(|t| t.first()).map(|&p| Circle::new(p, 6, BLUE.filled())))
        .map_err(|e| err(e.to_string()))?;
    c.draw_series(goals.iter().map(|&p| Cross::new(p, 9, RGBColor(0, 160, 0).stroke_width(3))))
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Env steps per second with uniform random actions on one thread, `steps` steps after 200 of
/// warm-up (resets every episode_len steps, as in training).
pub fn bench_env(env: &mut dyn Env, steps: usize, seed: u64) -> f64 {
    let spec = env.spec().clone();
    let mut rng = rng_stream(seed, 0);
    let mut obs = vec![0.0; spec.obs_dim()];
    let mut next = obs.clone();
    let mut actions = vec![0.0; spec.action_dim() * 4096];
    for (i, a) in actions.iter_mut().enumerate() {
        let d = i % spec.action_dim();
        *a = rng.gen_range(spec.action.low[d]..=spec.action.high[d]);
    }
    let ad = spec.action_dim();
    let mut run = |n: usize, obs: &mut Vec<f32>, next: &mut Vec<f32>| {
        let mut t = 0;
        for i in 0..n {
            if t == 0 {
                env.reset(&mut rng, obs);
            }
            let k = i % 4096;
            env.step(&actions[k * ad..(k + 1) * ad], next);
            std::mem::swap(obs, next);
            t = (t + 1) % spec.episode_len;
        }
    };
    run(200, &mut obs, &mut next);
    let t0 = Instant::now();
    run(steps, &mut obs, &mut next);
    steps as f64 / t0.elapsed().as_secs_f64()
}

/// How far action noise moves the agent, per sd: from each of `trials` resets (its own random
/// stream), 10 zero-action steps to settle, then clip(N(0, sd²)) actions to the action bounds;
/// the mean ‖Δx,y‖ from the settled position after 10 and after 100 of them. For the ant this is
/// `benches/noise_probe_mujoco.py`'s measurement on the MuJoCo side.
pub fn noise_probe(env: &mut dyn Env, sds: &[f32], trials: usize, seed: u64) -> Vec<(f32, f64, f64)> {
    let spec = env.spec().clone();
    let (ix, iy) = (spec.obs.xy[0], spec.obs.xy[1]);
    let mut obs = vec![0.0; spec.obs_dim()];
    let zero = vec![0.0; spec.action_dim()];
    let mut a = zero.clone();
    sds.iter()
        .enumerate()
        .map(|(k, &sd)| {
            let mut rng = rng_stream(seed, k as u64);
            let (mut d10, mut d100) = (0.0, 0.0);
            for _ in 0..trials {
                env.reset(&mut rng, &mut obs);
                for _ in 0..10 {
                    env.step(&zero, &mut obs);
                }
                let (x0, y0) = (obs[ix], obs[iy]);
                let dist = |o: &[f32]| (((o[ix] - x0).powi(2) + (o[iy] - y0).powi(2)) as f64).sqrt();
                for t in 0..100 {
                    for (d, v) in a.iter_mut().enumerate() {
                        *v = (sd * goalspace_core::normal(&mut rng))
                            .clamp(spec.action.low[d], spec.action.high[d]);
                    }
                    env.step(&a, &mut obs);
                    if t == 9 {
                        d10 += dist(&obs);
                    }
                }
                d100 += dist(&obs);
            }
            (sd, d10 / trials as f64, d100 / trials as f64)
        })
        .collect()
}
