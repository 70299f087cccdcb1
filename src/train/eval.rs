//! Deterministic evaluation on the task's goals (reference §3.6), the embedding figure, the eval rows.

#[allow(unused_imports)]
use super::*;
pub use crate::rundir::{env_label, goal_label};

/// One deterministic episode toward `goal` from a fresh reset of the evaluation env. `visit`
/// sees each observation before the step taken from it. Returns (Σ r_task, final distance,
/// smallest distance).
pub fn eval_episode(
    p: &mut Plugins,
    goal: &[f32],
    rng: &mut Rng,
    visit: &mut dyn FnMut(&[f32]),
) -> anyhow::Result<(f64, f32, f32)> {
    let spec = p.eval_env.spec().clone();
    let mut rollout = Rollout::new(&spec, Mode::Eval);
    let mut ep = Episode::new(&spec);
    let mut a = Actors { env: p.eval_env.as_mut(), agent: p.agent.as_mut(), repr: p.repr.as_mut() };
    rollout.begin(&mut a, Goal::Given(goal), rng, &mut ep);
    let (mut ret, mut min_d, mut d) = (0.0f64, f32::INFINITY, spec.task.distance(&ep.obs, &ep.task_goal));
    for _ in 0..spec.episode_len {
        visit(&ep.obs);
        let r = rollout.step(&mut a, rng, &mut ep).context("in an evaluation episode")?.reward;
        ret += r as f64;
        d = -r;
        min_d = min_d.min(d);
    }
    Ok((ret, d, min_d))
}

/// Evaluate deterministic policies: `episodes` per evaluation goal, starting from fresh resets.
pub fn evaluate(p: &mut Plugins, episodes: usize, step: u64, seed: u64) -> anyhow::Result<Vec<EvalRow>> {
    let task = p.eval_env.spec().task.clone();
    let mut rng = rng_stream(seed, streams::EVAL + step);
    let mut rows = Vec::new();
    for goal in &task.eval_goals {
        for e in 0..episodes {
            let (ret, d, min_d) = eval_episode(p, goal, &mut rng, &mut |_| {})?;
            let success = match task.success_rule {
                SuccessRule::Final => d < task.success_threshold,
                SuccessRule::Any => min_d < task.success_threshold,
            };
            rows.push(EvalRow {
                step,
                eval_goal: goal_label(goal),
                episode: e as u64,
                success,
                final_distance: d as f64,
                ret,
            });
        }
    }
    Ok(rows)
}

/// `embedding.png`: one deterministic trajectory per evaluation goal, its x,y over the maze
/// beside its f(s) (the first two dims of f), coloured by time (the paper's Figure 2).
/// One deterministic trajectory per evaluation goal with its embedding (Figure 2's data), from
/// the random stream `stream` (so drawing never touches training's streams).
pub fn figure_trajectories(
    p: &mut Plugins,
    seed: u64,
    stream: u64,
) -> anyhow::Result<Vec<crate::train::rerun::LoggedTrajectory>> {
    let spec = p.eval_env.spec().clone();
    let (od, gd) = (spec.obs_dim(), p.repr.goal_dim());
    let mut rng = rng_stream(seed, stream);
    let mut trajs = Vec::new();
    for goal in &spec.task.eval_goals {
        let mut states = Vec::new();
        eval_episode(p, goal, &mut rng, &mut |o| states.extend_from_slice(o))?;
        let n = states.len() / od;
        let mut emb = vec![0.0; n * gd];
        p.repr.encode(&states, n, &mut emb);
        let [ix, iy] = spec.obs.xy;
        trajs.push(crate::train::rerun::LoggedTrajectory {
            label: goal_label(goal),
            xy: (0..n).map(|i| (states[i * od + ix], states[i * od + iy])).collect(),
            emb: (0..n).map(|i| emb[i * gd..(i + 1) * gd].to_vec()).collect(),
        });
    }
    Ok(trajs)
}

pub fn write_figure(p: &mut Plugins, dir: &Path, seed: u64) -> anyhow::Result<PathBuf> {
    let spec = p.eval_env.spec().clone();
    let trajs: Vec<crate::train::figure::Trajectory> = figure_trajectories(p, seed, streams::FIGURE)?
        .into_iter()
        .map(|t| crate::train::figure::Trajectory {
            xy: t.xy,
            emb: t.emb.iter().map(|e| (e[0], *e.get(1).unwrap_or(&0.0))).collect(),
        })
        .collect();
    let path = dir.join("embedding.png");
    crate::train::figure::embedding_png(&path, spec.map.as_ref(), &trajs)?;
    Ok(path)
}

pub fn last_success_rate(rows: &[EvalRow]) -> Option<f64> {
    let last = rows.last()?.step;
    let r: Vec<_> = rows.iter().filter(|r| r.step == last).collect();
    Some(r.iter().filter(|r| r.success).count() as f64 / r.len() as f64)
}

pub fn read_eval_rows(dir: &Path) -> anyhow::Result<Vec<EvalRow>> {
    let df = goalspace_analysis::read_parquet(&dir.join("eval.parquet"))?;
    let step = df.column("step")?.u64()?.clone();
    let goal = df.column("eval_goal")?.str()?.clone();
    let ep = df.column("episode")?.u64()?.clone();
    let succ = df.column("success")?.bool()?.clone();
    let fd = df.column("final_distance")?.f64()?.clone();
    let ret = df.column("return")?.f64()?.clone();
    Ok((0..df.height())
        .map(|i| EvalRow {
            step: step.get(i).unwrap_or(0),
            eval_goal: goal.get(i).unwrap_or("").to_string(),
            episode: ep.get(i).unwrap_or(0),
            success: succ.get(i).unwrap_or(false),
            final_distance: fd.get(i).unwrap_or(f64::NAN),
            ret: ret.get(i).unwrap_or(f64::NAN),
        })
        .collect())
}

/// The table printed at the end of a run: success per evaluation goal at the last evaluation.
pub fn success_table(rows: &[EvalRow]) -> String {
    let Some(last) = rows.last().map(|r| r.step) else {
        return "no evaluation yet\n".into();
    };
    let mut goals: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| r.step == last) {
        if !goals.contains(&r.eval_goal.as_str()) {
            goals.push(&r.eval_goal);
        }
    }
    let mut s = format!(
        "evaluation at step {last}\n{:<16} {:>9} {:>9} {:>16} {:>12}\n",
        "eval_goal", "episodes", "success", "final_dist_med", "return_mean"
    );
    for g in goals {
        let r: Vec<&EvalRow> = rows.iter().filter(|r| r.step == last && r.eval_goal == g).collect();
        let n = r.len();
        let succ = r.iter().filter(|r| r.success).count() as f64 / n as f64;
        let mut d: Vec<f64> = r.iter().map(|r| r.final_distance).collect();
        d.sort_by(|a, b| a.total_cmp(b));
        let med = if n % 2 == 1 { d[n / 2] } else { 0.5 * (d[n / 2 - 1] + d[n / 2]) };
        let ret = r.iter().map(|r| r.ret).sum::<f64>() / n as f64;
        s += &format!("{g:<16} {n:>9} {succ:>9.2} {med:>16.2} {ret:>12.1}\n");
    }
    s
}
