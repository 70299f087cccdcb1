//! `goalspace trace RUN`: what a trained run's high level asks of its low level. Deterministic
//! episodes toward one goal from the run's checkpoint. For each meta period it records the
//! subgoal's target f(s_t) + g_t (HIRO's goals are deltas in the representation's space, carried
//! by the goal transition, so the target is the same at every step of the period). The target is
//! mapped into the maze by the least-squares affine map f → x,y fitted on the traced states
//! (exact for `xy`). The record says whether the target lies in a wall or outside the maze, and
//! how near the agent came to it when the period ended, and where each episode ends, how far
//! random actions move the agent from there (a still agent held by a wall's corner or lying on
//! its back moves less than from the start; one that only its policy holds, as much). Issue 14's
//! gate asks these questions of a method that does not learn: are the high level's goals
//! reachable in c steps, and does the low level follow them?

use crate::train::rollout::{Actors, Episode, Goal, Rollout};
use crate::train::goal_label;
use anyhow::{Context, bail, ensure};
use goalspace_analysis::{Column, ColumnData, write_table};
use goalspace_core::fidelity::{affine_fit, affine_predict, affine_r2};
use goalspace_core::{Mode, Registry, Scene, rng_stream};
use std::path::Path;

/// One meta period of a traced episode, in maze units.
#[derive(Clone, Debug)]
pub struct Period {
    pub episode: usize,
    /// The env step the period starts at.
    pub t: usize,
    /// The agent's x,y at the start, the subgoal's target, and the agent's x,y at the end.
    pub start: (f32, f32),
    pub target: (f32, f32),
    pub end: (f32, f32),
    /// The target lies in a wall cell or outside the maze's grid (no agent can stand there).
    pub in_wall: bool,
    /// The straight line from the start to the target touches a wall cell or leaves the maze
    /// (in_wall included): the target is reachable, if at all, only around a wall.
    pub line_blocked: bool,
    /// The high level's goal g at the period's start is at its action bound in some dim (within 1 %
    /// of the range): it asks for more than its goal space lets it.
    pub at_bound: bool,
    /// For bodies with an orientation in the observation (the ant's `qw, qx, qy, qz`): whether it
    /// is upside down at the period's end (its up axis below the horizontal).
    pub upside_down: Option<bool>,
}

impl Period {
    /// ‖target − start‖: how far the high level asked the agent to go.
    pub fn asked(&self) -> f32 {
        dist(self.start, self.target)
    }
    /// ‖end − start‖: how far the agent moved in the period.
    pub fn moved(&self) -> f32 {
        dist(self.start, self.end)
    }
    /// ‖target − end‖: how far from the target the agent was when the period ended.
    pub fn missed_by(&self) -> f32 {
        dist(self.end, self.target)
    }
}

fn dist(a: (f32, f32), b: (f32, f32)) -> f32 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

pub struct Trace {
    pub step: u64,
    pub goal: Vec<f32>,
    pub meta_period: usize,
    /// R² of the affine map f → x,y on the traced states (1 for `xy`).
    pub map_r2: f64,
    pub periods: Vec<Period>,
    /// Each episode's x,y path and its final distance to the goal.
    pub paths: Vec<Vec<(f32, f32)>>,
    pub final_distance: Vec<f32>,
    /// The largest change of a period's target in f-units from one of its steps to the next (the
    /// goal transition keeps it fixed; more than rounding means the agent does not).
    pub target_drift: f32,
    /// The world at the first episode's start and at the last one's end (for the picture).
    pub scenes: Option<(Scene, Scene)>,
    /// The maze's grid, where the env has one.
    pub map: Option<goalspace_core::GridMap>,
    /// Per episode, how far random actions move the agent from where the episode ended, and
    /// the same from the first episode's start ([`mobility`]): whether a still agent is held
    /// by the world (a jam, a flip) or by its policy.
    pub mobility: Vec<f64>,
    pub start_mobility: f64,
}

/// Tries and steps of the mobility probe.
pub const MOBILITY_TRIES: usize = 8;
pub const MOBILITY_STEPS: usize = 100;

/// The mean ‖Δx,y‖ from `here` (the agent's x,y now) after [`MOBILITY_STEPS`] steps of actions
/// drawn uniformly within the action bounds (the strongest undirected push the agent has), over
/// [`MOBILITY_TRIES`] tries, each from the env's current state; the env is left in that state.
pub fn mobility(
    env: &mut dyn goalspace_core::Env,
    here: (f32, f32),
    rng: &mut impl rand::Rng,
) -> anyhow::Result<f64> {
    let spec = env.spec().clone();
    let [ix, iy] = spec.obs.xy;
    let state = env.save_state();
    let (mut obs, mut a) = (vec![0.0; spec.obs_dim()], vec![0.0; spec.action_dim()]);
    let mut sum = 0.0;
    for _ in 0..MOBILITY_TRIES {
        env.load_state(&state)?;
        for _ in 0..MOBILITY_STEPS {
            for (d, v) in a.iter_mut().enumerate() {
                *v = rng.gen_range(spec.action.low[d]..=spec.action.high[d]);
            }
            env.step(&a, &mut obs);
        }
        sum += (((obs[ix] - here.0).powi(2) + (obs[iy] - here.1).powi(2)) as f64).sqrt();
    }
    env.load_state(&state)?;
    Ok(sum / MOBILITY_TRIES as f64)
}

/// Trace `episodes` deterministic episodes toward `goal` (default: the env's headline goal).
pub fn trace(
    reg: &Registry,
    run: &Path,
    goal: Option<Vec<f32>>,
    episodes: usize,
    seed: u64,
    env_sets: &[String],
) -> anyhow::Result<Trace> {
    ensure!(episodes >= 1, "--episodes must be at least 1");
    // Only the env may change: the policy and f are the checkpoint's.
    if let Some(bad) = env_sets.iter().find(|s| !s.starts_with("env.") || s.starts_with("env.name=")) {
        bail!(
            "--set {bad}: trace changes env settings only (env.KEY=VALUE, not env.name): the policy and f are the run's"
        );
    }
    let (cfg, mut p, step) = crate::train::open_run_with(reg, run, env_sets)?;
    let spec = p.eval_env.spec().clone();
    let goals = &spec.task.eval_goals;
    let goal = match goal {
        Some(g) => {
            ensure!(
                g.len() == spec.task.goal_dim(),
                "--goal has {} values; {}'s goals have {} (its evaluation goals: {})",
                g.len(),
                cfg.env.name,
                spec.task.goal_dim(),
                goals.iter().map(|g| goal_label(g)).collect::<Vec<_>>().join(" ")
            );
            g
        }
        None => spec.task.headline().context("the env has no headline goal; give --goal")?.to_vec(),
    };
    let c = cfg
        .agent
        .settings
        .get("meta_period")
        .and_then(|v| v.as_u64())
        .context("the run's agent has no meta_period: trace reads HIRO's subgoals")? as usize;
    let gd = p.repr.goal_dim();
    let space = p.repr.goal_space().clone();
    let at_bound = |g: &[f32]| {
        g.iter().enumerate().any(|(i, v)| {
            let tol = 0.01 * (space.high[i] - space.low[i]);
            *v >= space.high[i] - tol || *v <= space.low[i] + tol
        })
    };
    let [ix, iy] = spec.obs.xy;
    let named = |n: &str| spec.obs.names.iter().position(|x| x == n);
    // The body's up axis in the world: its z component is 1 − 2(qx² + qy²).
    let quat = named("qx").zip(named("qy"));
    let upside_down = |obs: &[f32]| quat.map(|(a, b)| 1.0 - 2.0 * (obs[a].powi(2) + obs[b].powi(2)) < 0.0);
    let mut flips = Vec::new();
    let mut rng = rng_stream(seed, 91);
    // Per step of every episode: x,y, f(s) and the target f(s′) + g′ in force for the step.
    let (mut xy, mut fs, mut targets, mut at) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut paths, mut final_distance) = (Vec::new(), Vec::new());
    let mut target_drift = 0.0f32;
    let mut f_next = vec![0.0; gd];
    let mut first_scene = None;
    let (mut mobilities, mut start_mobility, mut probe_rng) = (Vec::new(), 0.0, rng_stream(seed, 92));
    for e in 0..episodes {
        let mut rollout = Rollout::new(&spec, Mode::Eval);
        let mut ep = Episode::new(&spec);
        let mut a = Actors { env: p.eval_env.as_mut(), agent: p.agent.as_mut(), repr: p.repr.as_mut() };
        rollout.begin(&mut a, Goal::Given(&goal), &mut rng, &mut ep);
        if first_scene.is_none() {
            first_scene = a.env.scene();
            // The probe has its own random stream: the episodes are the same with or without it.
            start_mobility = mobility(a.env, (ep.obs[ix], ep.obs[iy]), &mut probe_rng)?;
        }
        let g = a.agent.low_goal(Mode::Eval).len();
        if g != gd {
            bail!("the agent's low-level goal has {g} dims, the representation {gd}: nothing to trace");
        }
        let mut path = Vec::new();
        let mut flipped = Vec::new();
        let mut d = f32::NAN;
        for t in 0..spec.episode_len {
            let (x, y) = (ep.obs[ix], ep.obs[iy]);
            fs.resize(fs.len() + gd, 0.0);
            let f_now = fs.len() - gd;
            a.repr.encode(&ep.obs, 1, &mut fs[f_now..]);
            d = -rollout.step(&mut a, &mut rng, &mut ep).context("in a traced episode")?.reward;
            a.repr.encode(&ep.obs, 1, &mut f_next);
            let target: Vec<f32> =
                f_next.iter().zip(a.agent.low_goal(Mode::Eval)).map(|(f, g)| f + g).collect();
            if t % c != 0 {
                let prev = &targets[targets.len() - gd..];
                target_drift = target
                    .iter()
                    .zip(prev)
                    .map(|(a, b): (&f32, &f32)| (a - b).abs())
                    .fold(target_drift, f32::max);
            }
            path.push((x, y));
            flipped.push(upside_down(&ep.obs));
            xy.extend([x, y]);
            targets.extend(target);
            at.push((e, t));
        }
        path.push((ep.obs[ix], ep.obs[iy]));
        mobilities.push(mobility(a.env, (ep.obs[ix], ep.obs[iy]), &mut probe_rng)?);
        paths.push(path);
        flips.push(flipped);
        final_distance.push(d);
    }
    // f → x,y on the traced states, then the targets through it.
    let n = at.len();
    let rows: Vec<usize> = (0..n).collect();
    let w = affine_fit(&fs, gd, &xy, 2, &rows);
    let map_r2 = affine_r2(&fs, gd, &xy, 2, &rows, &rows);
    let to_xy = |f: &[f32]| (affine_predict(&w, 2, f, 0) as f32, affine_predict(&w, 2, f, 1) as f32);
    let in_wall = |(x, y): (f32, f32)| spec.map.as_ref().is_some_and(|m| m.is_wall(x, y));
    let line_blocked = |a, b| spec.map.as_ref().is_some_and(|m| m.line_blocked(a, b));
    let mut periods = Vec::new();
    for (i, &(e, t)) in at.iter().enumerate() {
        if t % c != 0 {
            continue;
        }
        let tf = &targets[i * gd..(i + 1) * gd];
        let target = to_xy(tf);
        // The goal emitted at the period's start: its target less f(s_t).
        let g: Vec<f32> = tf.iter().zip(&fs[i * gd..(i + 1) * gd]).map(|(t, f)| t - f).collect();
        let last = (t + c).min(paths[e].len() - 1);
        // flips[e][k] is the state after step k, so the period's last state is k = last − 1.
        let upside_down = flips[e][last - 1];
        let (start, end) = (paths[e][t], paths[e][last]);
        let (in_wall, at_bound) = (in_wall(target), at_bound(&g));
        let line_blocked = line_blocked(start, target);
        periods.push(Period {
            episode: e,
            t,
            start,
            target,
            end,
            in_wall,
            line_blocked,
            at_bound,
            upside_down,
        });
    }
    let scenes = first_scene.zip(p.eval_env.scene());
    let map = spec.map.clone();
    Ok(Trace {
        step,
        goal,
        meta_period: c,
        map_r2,
        periods,
        paths,
        final_distance,
        target_drift,
        scenes,
        map,
        mobility: mobilities,
        start_mobility,
    })
}

impl Trace {
    /// Every meta period as a table: episode, t, x, y, target_x, target_y, end_x, end_y, asked,
    /// missed_by, in_wall, moved, at_bound, line_blocked, and upside_down where the body has an
    /// orientation.
    pub fn write(&self, stem: &Path) -> anyhow::Result<()> {
        let p = &self.periods;
        let f = |g: &dyn Fn(&Period) -> f32| ColumnData::F64(p.iter().map(|x| Some(g(x) as f64)).collect());
        write_table(
            stem,
            vec![
                Column::new("episode", ColumnData::U64(p.iter().map(|x| x.episode as u64).collect())),
                Column::new("t", ColumnData::U64(p.iter().map(|x| x.t as u64).collect())),
                Column::new("x", f(&|x| x.start.0)),
                Column::new("y", f(&|x| x.start.1)),
                Column::new("target_x", f(&|x| x.target.0)),
                Column::new("target_y", f(&|x| x.target.1)),
                Column::new("end_x", f(&|x| x.end.0)),
                Column::new("end_y", f(&|x| x.end.1)),
                Column::new("asked", f(&|x| x.asked())),
                Column::new("missed_by", f(&|x| x.missed_by())),
                Column::new("in_wall", ColumnData::Bool(p.iter().map(|x| x.in_wall).collect())),
                Column::new("moved", f(&|x| x.moved())),
                Column::new("at_bound", ColumnData::Bool(p.iter().map(|x| x.at_bound).collect())),
                Column::new("line_blocked", ColumnData::Bool(p.iter().map(|x| x.line_blocked).collect())),
            ]
            .into_iter()
            .chain(p.first().and_then(|x| x.upside_down).map(|_| {
                let v = p.iter().map(|x| x.upside_down.unwrap_or(false)).collect();
                Column::new("upside_down", ColumnData::Bool(v))
            }))
            .collect(),
        )
    }

    /// The picture: the maze, each episode's path (blue → red), and per meta period a line from
    /// where the agent was to the subgoal's target (orange dot; a black one where it lies in a
    /// wall), the goal a green cross.
    pub fn png(&self, out: &Path) -> anyhow::Result<()> {
        let (first, last) = self.scenes.as_ref().context("this env has no top-down scene to draw")?;
        let asks: Vec<_> = self.periods.iter().map(|p| (p.start, p.target, p.in_wall)).collect();
        crate::tools::world::draw(out, first, last, &self.paths, &[(self.goal[0], self.goal[1])], &asks)
    }

    /// The summary `goalspace trace` prints.
    pub fn print(&self, run: &Path) {
        let n = self.periods.len().max(1) as f32;
        let mean = |g: &dyn Fn(&Period) -> f32| self.periods.iter().map(g).sum::<f32>() / n;
        println!(
            "{}: checkpoint at step {}, {} episodes toward {}, meta period {}",
            run.display(),
            self.step,
            self.paths.len(),
            goal_label(&self.goal),
            self.meta_period
        );
        let fd: Vec<String> = self.final_distance.iter().map(|d| format!("{d:.1}")).collect();
        println!("final distance to the goal per episode: {}", fd.join(" "));
        println!("map f -> x,y: affine R² {:.4} on the traced states", self.map_r2);
        println!("periods {}", self.periods.len());
        println!("asked {:.3} (mean ‖target − start‖, maze units)", mean(&|p| p.asked()));
        println!("missed_by {:.3} (mean ‖target − end‖ after the period)", mean(&|p| p.missed_by()));
        println!("progress {:.3} (mean asked − missed_by)", mean(&|p| p.asked() - p.missed_by()));
        let walls = self.periods.iter().filter(|p| p.in_wall).count();
        println!("in_wall {walls} of {} targets (in a wall cell or outside the maze)", self.periods.len());
        println!(
            "target_drift {:.2e} (largest change of a target within its period, f-units)",
            self.target_drift
        );
        let bound = self.periods.iter().filter(|p| p.at_bound).count();
        println!(
            "at_bound {bound} of {} goals (at the high level's action bound in some dim)",
            self.periods.len()
        );
        let still = self.periods.iter().filter(|p| p.moved() < 0.1).count();
        println!("still {still} of {} periods (moved less than 0.1 in the period)", self.periods.len());
        // A low level that heads straight for its target and meets a wall stays put (the
        // point's collision undoes the whole step): how many still periods are that.
        let blocked = self.periods.iter().filter(|p| p.line_blocked).count();
        let both = self.periods.iter().filter(|p| p.line_blocked && p.moved() < 0.1).count();
        println!(
            "line_blocked {blocked} of {} targets, {both} of the {still} still periods \
             (the straight line to the target crosses a wall or leaves the maze)",
            self.periods.len()
        );
        if self.periods.iter().any(|p| p.upside_down.is_some()) {
            let down = self.periods.iter().filter(|p| p.upside_down == Some(true)).count();
            println!(
                "upside_down {down} of {} periods (the body's up axis below the horizontal at the period's end)",
                self.periods.len()
            );
        }
        let m = &self.mobility;
        println!(
            "mobility {:.2} at the episodes' ends (mean; min {:.2}), {:.2} from the first start \
             (‖Δx,y‖ after {MOBILITY_STEPS} steps of uniform random actions, {MOBILITY_TRIES} tries each)",
            m.iter().sum::<f64>() / m.len().max(1) as f64,
            m.iter().copied().fold(f64::INFINITY, f64::min),
            self.start_mobility
        );
        // Where each episode's last periods asked to go: the high level's intent at the end.
        for (e, path) in self.paths.iter().enumerate() {
            let last: Vec<String> = self
                .periods
                .iter()
                .filter(|p| p.episode == e)
                .rev()
                .take(3)
                .map(|p| format!("({:.1},{:.1})", p.target.0, p.target.1))
                .collect();
            let end = path.last().copied().unwrap_or_default();
            // How near the body ends to a wall (the ant's feet reach up to ≈ 1.1 from its centre).
            let beside = match &self.map {
                Some(m) => format!(", {:.1} from a wall", m.wall_distance(end.0, end.1)),
                None => String::new(),
            };
            let mine: Vec<&Period> = self.periods.iter().filter(|p| p.episode == e).collect();
            // From which step on the agent stayed put (every later period moved < 0.1).
            let stuck = mine.iter().rev().take_while(|p| p.moved() < 0.1).last().map(|p| p.t);
            let mut how = String::new();
            if let Some(t) = stuck {
                how += &format!(", still from step {t}");
                if mine.last().is_some_and(|p| p.line_blocked) {
                    how += " with a wall on the straight line to its target";
                }
                if let Some(m) = self.mobility.get(e) {
                    how += &format!(", random actions move it {m:.2}");
                }
            }
            if let Some(t) = mine.iter().find(|p| p.upside_down == Some(true)).map(|p| p.t) {
                how += &format!(", upside down in the period from step {t}");
            }
            println!(
                "episode {e}: ends at ({:.1},{:.1}){beside}{how}; its last targets {}",
                end.0,
                end.1,
                last.join(" ")
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The probe leaves the env as it found it (the traced episode goes on from the same state),
    /// is deterministic in its own random stream, and a free point is moved by random actions.
    #[test]
    fn mobility_leaves_the_env_as_it_was_and_measures_a_free_body_moving() {
        let reg = crate::registry();
        let mut env = crate::tools::world::build(&reg, "point_maze", &[]).unwrap();
        let spec = env.spec().clone();
        let [ix, iy] = spec.obs.xy;
        let mut obs = vec![0.0; spec.obs_dim()];
        env.reset(&mut rng_stream(1, 0), &mut obs);
        let before = env.save_state();
        let here = (obs[ix], obs[iy]);
        let m = mobility(env.as_mut(), here, &mut rng_stream(1, 92)).unwrap();
        assert_eq!(env.save_state(), before, "the env is back in its state");
        assert_eq!(m, mobility(env.as_mut(), here, &mut rng_stream(1, 92)).unwrap(), "deterministic");
        // A free point goes somewhere in 100 random steps (forward actions up to the bound).
        assert!(m > 0.5, "{m}");
        // Measured from a point it is not at, the probe says how far that is.
        let far = mobility(env.as_mut(), (here.0 + 100.0, here.1), &mut rng_stream(1, 92)).unwrap();
        assert!((far - 100.0).abs() < m + 1e-3, "{far} {m}");
    }
}
