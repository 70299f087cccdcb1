//! `goalspace theory`: the paper's bound (§3, shared/spec/paper.md "The bound") checked exactly on
//! small deterministic MDPs. For a representation f and a meta period c it computes the
//! sub-optimality of the hierarchy (eq. 2: sup_s V*(s) − V^hier*(s)), where the high level picks a
//! goal every c steps and the low level Ψ(s, g) is the c-step policy that is optimal for the
//! low-level objective Σ_k γ^{k−1} w_k (−D(f(s_{t+k}), g)); and the bound's ε (the weighted
//! total variation between what any c-step policy reaches and what the best goal makes Ψ reach),
//! its constant C = 2γ/(1−γ^c) · R_max · W̄, and the ε of the main claim's KL form (uniform ρ).
//!
//! Deterministic dynamics make every c-step policy from s an action sequence, so the sup over
//! policies is a finite enumeration and every number here is exact (no sampling).

use anyhow::{bail, ensure};

/// Moves of the grid worlds: up, down, left, right, stay.
const MOVES: [(i64, i64); 5] = [(0, 1), (0, -1), (-1, 0), (1, 0), (0, 0)];

/// A deterministic MDP: `next[s * m + a]`, `reward[s * m + a]`, and each state's cell (x, y).
pub struct Mdp {
    pub n: usize,
    pub m: usize,
    pub next: Vec<usize>,
    pub reward: Vec<f64>,
    pub xy: Vec<(f64, f64)>,
}

impl Mdp {
    /// A grid world from rows of text, top row first: `#` a wall, `.` a free cell, `G` a goal cell.
    /// Five actions (up, down, left, right, stay); a move into a wall stays; reward 1 for every
    /// step that ends on a goal cell, else 0 (so R_max = 1).
    pub fn grid(map: &str) -> anyhow::Result<Mdp> {
        let rows: Vec<&str> = map.lines().map(str::trim_end).filter(|l| !l.is_empty()).collect();
        let h = rows.len() as i64;
        let mut cell = std::collections::HashMap::new();
        let (mut xy, mut goal) = (Vec::new(), Vec::new());
        for (r, line) in rows.iter().enumerate() {
            for (x, ch) in line.chars().enumerate() {
                let y = h - 1 - r as i64;
                match ch {
                    '#' | ' ' => continue,
                    '.' | 'G' => {
                        cell.insert((x as i64, y), xy.len());
                        xy.push((x as f64, y as f64));
                        goal.push(ch == 'G');
                    }
                    other => {
                        bail!("map row {}: `{other}` is not a cell (`#` wall, `.` free, `G` goal)", r + 1)
                    }
                }
            }
        }
        ensure!(!xy.is_empty(), "the map has no free cell");
        ensure!(goal.iter().any(|g| *g), "the map has no goal cell `G`");
        let (n, m) = (xy.len(), MOVES.len());
        let (mut next, mut reward) = (vec![0; n * m], vec![0.0; n * m]);
        for s in 0..n {
            let (x, y) = (xy[s].0 as i64, xy[s].1 as i64);
            for (a, (dx, dy)) in MOVES.iter().enumerate() {
                let t = *cell.get(&(x + dx, y + dy)).unwrap_or(&s);
                next[s * m + a] = t;
                reward[s * m + a] = if goal[t] { 1.0 } else { 0.0 };
            }
        }
        Ok(Mdp { n, m, next, reward, xy })
    }

    pub fn r_max(&self) -> f64 {
        self.reward.iter().fold(0.0, |a, r| a.max(r.abs()))
    }

    /// V* by value iteration.
    pub fn optimal_values(&self, gamma: f64) -> Vec<f64> {
        value_iteration(self.n, |s, v| {
            (0..self.m)
                .map(|a| self.reward[s * self.m + a] + gamma * v[self.next[s * self.m + a]])
                .fold(f64::NEG_INFINITY, f64::max)
        })
    }
}

impl Mdp {
    /// The optimal path from the state farthest from the goal (lowest V*) until it reaches a goal
    /// cell: the corridor walk of the paper's Figure 2.
    pub fn optimal_path(&self, gamma: f64) -> Vec<usize> {
        let v = self.optimal_values(gamma);
        let mut s = (0..self.n).min_by(|a, b| v[*a].total_cmp(&v[*b])).unwrap_or(0);
        let mut path = vec![s];
        for _ in 0..self.n {
            let q = |a: usize| self.reward[s * self.m + a] + gamma * v[self.next[s * self.m + a]];
            let a = (0..self.m).max_by(|x, y| q(*x).total_cmp(&q(*y)).then(y.cmp(x))).unwrap_or(0);
            let done = self.reward[s * self.m + a] > 0.0;
            s = self.next[s * self.m + a];
            path.push(s);
            if done {
                break;
            }
        }
        path
    }
}

/// The fixed point of a γ-contraction `backup(s, v)` over n states, from v = 0 until the
/// sup-norm change is below 1e-12 (V* and the high level's V^hier*).
fn value_iteration(n: usize, backup: impl Fn(usize, &[f64]) -> f64) -> Vec<f64> {
    let mut v = vec![0.0; n];
    loop {
        let nv: Vec<f64> = (0..n).map(|s| backup(s, &v)).collect();
        let change = nv.iter().zip(&v).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        v = nv;
        if change < 1e-12 {
            return v;
        }
    }
}

/// D of the low-level objective.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Distance {
    /// ‖z‖₂ (the reference's low-level reward, −‖f(s) + g − f(s′)‖₂).
    L2,
    /// Σ_j h_κ(z_j), Huber with κ (the paper's appendix "Training Details").
    Huber(f64),
}

impl Distance {
    fn of(&self, a: &[f64], b: &[f64]) -> f64 {
        match self {
            Distance::L2 => a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt(),
            Distance::Huber(k) => a
                .iter()
                .zip(b)
                .map(|(x, y)| {
                    let z = (x - y).abs();
                    if z <= *k { z * z / (2.0 * k) } else { z - k / 2.0 }
                })
                .sum(),
        }
    }
}

/// What `check` finds for one representation.
#[derive(Clone, Debug)]
pub struct Report {
    pub v_star: Vec<f64>,
    pub v_hier: Vec<f64>,
    /// eq. 2: sup_s V*(s) − V^hier*(s).
    pub subopt: f64,
    /// The weighted TV of the theorem, at its sup over states and c-step policies.
    pub eps_tv: f64,
    /// ε of the KL claim, sqrt(8 · sup of the weighted KL(P_π ‖ K)), K ∝ exp(−D(f(s′), g)) with
    /// uniform ρ and the best goal: how well f's K models what c-step policies reach (what the
    /// paper's representation loss minimises). The claim bounds SubOpt by C·ε_KL for the
    /// entropy-regularised low level, which is stochastic; Ψ here is the deterministic optimum of
    /// the plain objective, so no bound is drawn from ε_KL.
    pub eps_kl: f64,
    /// C = 2γ/(1−γ^c) · R_max · W̄.
    pub c_const: f64,
    pub w_bar: f64,
}

/// The hierarchy of f on an MDP: goals are points of f's space, `goals` the high level's choices.
pub struct Hierarchy<'a> {
    pub mdp: &'a Mdp,
    pub c: usize,
    pub gamma: f64,
    /// f(s), one row per state.
    pub f: Vec<Vec<f64>>,
    pub goals: Vec<Vec<f64>>,
    pub distance: Distance,
}

impl Hierarchy<'_> {
    /// w_k γ^{k−1} for k = 1..=c: w_k = 1 for k < c, w_c = 1/(1−γ).
    fn weights(&self) -> Vec<f64> {
        (1..=self.c)
            .map(|k| {
                let w = if k < self.c { 1.0 } else { 1.0 / (1.0 - self.gamma) };
                w * self.gamma.powi(k as i32 - 1)
            })
            .collect()
    }

    /// The states s_1..s_c an action sequence reaches from s.
    fn trajectory(&self, s: usize, actions: &[usize]) -> Vec<usize> {
        let mut x = s;
        actions
            .iter()
            .map(|a| {
                x = self.mdp.next[x * self.mdp.m + a];
                x
            })
            .collect()
    }

    /// Ψ(s, g): the actions of the c-step policy that maximises Σ_k γ^{k−1} w_k (−D(f(s_k), g))
    /// (finite-horizon dynamic programming; ties go to the lowest action).
    fn low_policy(&self, s: usize, g: &[f64], weights: &[f64]) -> Vec<usize> {
        let (n, m, c) = (self.mdp.n, self.mdp.m, self.c);
        let cost: Vec<f64> = (0..n).map(|x| self.distance.of(&self.f[x], g)).collect();
        // u[k][x]: the best value of steps k+1..c from x at step k.
        let mut u = vec![vec![0.0; n]; c + 1];
        for k in (0..c).rev() {
            for x in 0..n {
                u[k][x] = (0..m)
                    .map(|a| {
                        let y = self.mdp.next[x * m + a];
                        -weights[k] * cost[y] + u[k + 1][y]
                    })
                    .fold(f64::NEG_INFINITY, f64::max);
            }
        }
        let mut x = s;
        (0..c)
            .map(|k| {
                let value = |a: usize| {
                    let y = self.mdp.next[x * m + a];
                    -weights[k] * cost[y] + u[k + 1][y]
                };
                let a = (0..m).find(|&a| value(a) >= u[k][x] - 1e-12).unwrap_or(0);
                x = self.mdp.next[x * m + a];
                a
            })
            .collect()
    }

    /// Every number of the bound for this f.
    pub fn check(&self) -> anyhow::Result<Report> {
        let (n, m, c, gamma) = (self.mdp.n, self.mdp.m, self.c, self.gamma);
        ensure!(c >= 1, "the meta period c is at least 1");
        ensure!(gamma > 0.0 && gamma < 1.0, "γ is in (0, 1), not {gamma}");
        ensure!(self.f.len() == n, "f has {} rows for {n} states", self.f.len());
        ensure!(!self.goals.is_empty(), "the high level needs at least one goal");
        ensure!(
            m.checked_pow(c as u32).is_some_and(|k| k * n <= 5_000_000),
            "{m}^{c} action sequences per state are too many to enumerate"
        );
        let weights = self.weights();
        let w_bar: f64 = weights.iter().sum();
        let v_star = self.mdp.optimal_values(gamma);
        // Ψ for every (state, goal): its states, the env reward of its c steps, where it ends.
        let (ng, mut psi) = (self.goals.len(), Vec::with_capacity(n * self.goals.len()));
        for s in 0..n {
            for g in &self.goals {
                let actions = self.low_policy(s, g, &weights);
                let states = self.trajectory(s, &actions);
                let mut x = s;
                let reward: f64 = actions
                    .iter()
                    .zip(&states)
                    .enumerate()
                    .map(|(k, (a, y))| {
                        let r = gamma.powi(k as i32) * self.mdp.reward[x * m + a];
                        x = *y;
                        r
                    })
                    .sum();
                psi.push((states, reward));
            }
        }
        // V^hier*: value iteration of the high level over goals, discount γ^c per decision.
        let gc = gamma.powi(c as i32);
        let v = value_iteration(n, |s, v| {
            (0..ng)
                .map(|g| {
                    let (states, r) = &psi[s * ng + g];
                    r + gc * v[states[c - 1]]
                })
                .fold(f64::NEG_INFINITY, f64::max)
        });
        let subopt = v_star.iter().zip(&v).fold(f64::NEG_INFINITY, |a, (x, y)| a.max(x - y));
        // ε: over every state and action sequence, the best goal's weighted mismatch (TV of two
        // point masses is 0 or 1) and weighted KL(δ ‖ K(·|s, g)), K ∝ exp(−D(f(s′), g)).
        let log_z: Vec<f64> = self
            .goals
            .iter()
            .map(|g| {
                let d: Vec<f64> = (0..n).map(|x| -self.distance.of(&self.f[x], g)).collect();
                let top = d.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                top + d.iter().map(|v| (v - top).exp()).sum::<f64>().ln()
            })
            .collect();
        let (mut eps_tv, mut kl_sup) = (0.0f64, 0.0f64);
        let mut seq = vec![0usize; c];
        for s in 0..n {
            loop {
                let states = self.trajectory(s, &seq);
                let (mut tv, mut kl) = (f64::INFINITY, f64::INFINITY);
                for (g, goal) in self.goals.iter().enumerate() {
                    let reached = &psi[s * ng + g].0;
                    let t: f64 = (0..c).filter(|&k| states[k] != reached[k]).map(|k| weights[k]).sum();
                    let l: f64 = (0..c)
                        .map(|k| weights[k] * (self.distance.of(&self.f[states[k]], goal) + log_z[g]))
                        .sum();
                    tv = tv.min(t / w_bar);
                    kl = kl.min(l / w_bar);
                }
                eps_tv = eps_tv.max(tv);
                kl_sup = kl_sup.max(kl);
                // The next action sequence (odometer order).
                let mut i = 0;
                while i < c {
                    seq[i] += 1;
                    if seq[i] < m {
                        break;
                    }
                    seq[i] = 0;
                    i += 1;
                }
                if i == c {
                    break;
                }
            }
        }
        let c_const = 2.0 * gamma / (1.0 - gc) * self.mdp.r_max() * w_bar;
        Ok(Report {
            v_star,
            v_hier: v,
            subopt,
            eps_tv,
            eps_kl: (8.0 * kl_sup.max(0.0)).sqrt(),
            c_const,
            w_bar,
        })
    }
}

/// The representations `goalspace theory` compares, by name.
pub const REPRESENTATIONS: [&str; 5] = ["xy", "x_only", "shuffled", "random", "constant"];

/// f of a named representation on a grid world: `xy` the cell's coordinates (the oracle),
/// `x_only` its x alone (aliasing every column), `shuffled` the coordinates of another cell (one
/// to one, but far from the geometry), `random` Gaussian 2-D points, `constant` one point.
pub fn representation(name: &str, mdp: &Mdp, seed: u64) -> anyhow::Result<Vec<Vec<f64>>> {
    use rand::{Rng, seq::SliceRandom};
    let mut rng = goalspace_core::rng_stream(seed, 0);
    Ok(match name {
        "xy" => mdp.xy.iter().map(|(x, y)| vec![*x, *y]).collect(),
        "x_only" => mdp.xy.iter().map(|(x, _)| vec![*x, 0.0]).collect(),
        "shuffled" => {
            let mut p: Vec<usize> = (0..mdp.n).collect();
            p.shuffle(&mut rng);
            p.iter().map(|&i| vec![mdp.xy[i].0, mdp.xy[i].1]).collect()
        }
        "random" => (0..mdp.n).map(|_| vec![rng.gen_range(-3.0..3.0), rng.gen_range(-3.0..3.0)]).collect(),
        "constant" => vec![vec![0.0, 0.0]; mdp.n],
        other => bail!("unknown representation `{other}`; `theory` knows {}", REPRESENTATIONS.join(", ")),
    })
}

/// How a registered learner is trained on the grid: `updates` batches of `batch` segments, and
/// the seed of its initialisation and of the segments.
#[derive(Clone, Copy, Debug)]
pub struct Training {
    pub updates: usize,
    pub batch: usize,
    pub seed: u64,
}

/// f of a registered learner (`norl`, `vae`, …), trained offline on the grid world through the
/// learner contract: observations are the cell's (x, y) scaled to [−1, 1], actions the move as a
/// 2-D vector, `updates` batches of `batch` segments of c uniform random moves from uniform
/// states; then f(s) for every state.
pub fn learned(
    reg: &goalspace_core::Registry,
    name: &str,
    settings: serde_json::Value,
    mdp: &Mdp,
    c: usize,
    t: Training,
) -> anyhow::Result<Vec<Vec<f64>>> {
    use goalspace_core::replay::SegmentBatch;
    use rand::Rng;
    let Training { updates, batch, seed } = t;
    let spec = goalspace_core::EnvSpec::synthetic(2, 2);
    let agent = serde_json::json!({ "meta_period": c });
    let mut learner =
        reg.build_representation(name, settings, &spec, &agent, &mut goalspace_core::rng_stream(seed, 1))?;
    if learner.end_to_end().is_some() {
        bail!(
            "`{name}` learns only through the agent's meta critic, so it cannot be trained on the grid alone"
        );
    }
    let (lo, hi) = mdp.xy.iter().fold(((f64::MAX, f64::MAX), (f64::MIN, f64::MIN)), |(l, h), (x, y)| {
        ((l.0.min(*x), l.1.min(*y)), (h.0.max(*x), h.1.max(*y)))
    });
    let scale = |v: f64, a: f64, b: f64| if b > a { (2.0 * (v - a) / (b - a) - 1.0) as f32 } else { 0.0 };
    let obs = |s: usize| [scale(mdp.xy[s].0, lo.0, hi.0), scale(mdp.xy[s].1, lo.1, hi.1)];
    let mut rng = goalspace_core::rng_stream(seed, 2);
    let mut sink = goalspace_core::NoMetrics;
    if learner.trainable() {
        for _ in 0..updates {
            let mut b =
                SegmentBatch { len: batch, meta_period: c, obs_dim: 2, action_dim: 2, ..Default::default() };
            for _ in 0..batch {
                let mut x = rng.gen_range(0..mdp.n);
                b.start.extend_from_slice(&obs(x));
                for _ in 0..c {
                    b.states.extend_from_slice(&obs(x));
                    let a = rng.gen_range(0..mdp.m);
                    b.actions.extend_from_slice(&[MOVES[a].0 as f32, MOVES[a].1 as f32]);
                    x = mdp.next[x * mdp.m + a];
                }
                b.end.extend_from_slice(&obs(x));
            }
            learner.update(&b, &mut rng, &mut sink)?;
        }
    }
    let all: Vec<f32> = (0..mdp.n).flat_map(obs).collect();
    let d = learner.goal_dim();
    let mut out = vec![0.0f32; mdp.n * d];
    learner.encode(&all, mdp.n, &mut out);
    ensure!(out.iter().all(|v| v.is_finite()), "`{name}` gave a non-finite f(s) after {updates} updates");
    Ok(out.chunks(d).map(|r| r.iter().map(|v| *v as f64).collect()).collect())
}

/// The goal set of f: the distinct points f takes (every state's embedding).
pub fn goals_of(f: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut g: Vec<Vec<f64>> = Vec::new();
    for p in f {
        if !g.iter().any(|q| q == p) {
            g.push(p.clone());
        }
    }
    g
}

/// The paper's ⊃-shaped maze on a grid: Ant Maze's blocks (reference §1) at 2 × 2 cells per
/// block, the goal in the corner of the top corridor, above the start's corridor.
pub const MAZE: &str = "\
##########
##########
##G.....##
##......##
######..##
######..##
##......##
##......##
##########
##########
";

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn hierarchy(mdp: &Mdp, f: Vec<Vec<f64>>, c: usize, gamma: f64) -> Report {
        let goals = goals_of(&f);
        Hierarchy { mdp, c, gamma, f, goals, distance: Distance::L2 }.check().unwrap()
    }

    /// A corridor: V* of a cell d steps from the goal is γ^{d−1}/(1−γ), the goal's own 1/(1−γ).
    #[test]
    fn optimal_values_of_a_corridor() {
        let mdp = Mdp::grid("######\n#G...#\n######").unwrap();
        let v = mdp.optimal_values(0.9);
        for (s, (x, _)) in mdp.xy.iter().enumerate() {
            let d = (*x as i32) - 1;
            let want = if d == 0 { 10.0 } else { 0.9f64.powi(d - 1) / 0.1 };
            assert!((v[s] - want).abs() < 1e-9, "cell {x}: {} vs {want}", v[s]);
        }
    }

    /// With c = 1 and a one-to-one f, a goal names each next state: the hierarchy can follow any
    /// policy, ε = 0 and SubOpt = 0. A constant f leaves one fixed low-level policy: ε > 0, SubOpt > 0,
    /// and the bound holds.
    #[test]
    fn one_to_one_f_with_c_1_is_exact_and_a_constant_f_is_not() {
        let mdp = Mdp::grid(MAZE).unwrap();
        let r = hierarchy(&mdp, representation("xy", &mdp, 0).unwrap(), 1, 0.9);
        assert!(r.subopt.abs() < 1e-9 && r.eps_tv == 0.0, "{r:?}");
        let r = hierarchy(&mdp, representation("constant", &mdp, 0).unwrap(), 3, 0.9);
        assert!(r.subopt > 1.0 && r.eps_tv > 0.5, "{r:?}");
        assert!(r.subopt <= r.c_const * r.eps_tv, "{r:?}");
        // C at c = 1 is 2γ/(1−γ)² R_max (the paper's special case).
        let r1 = hierarchy(&mdp, representation("constant", &mdp, 0).unwrap(), 1, 0.9);
        assert!((r1.c_const - 2.0 * 0.9 / 0.01).abs() < 1e-9, "{}", r1.c_const);
    }

    /// The theorem on random grid worlds, random f and several c and γ: SubOpt ≤ C·ε (TV) on
    /// every instance.
    #[test]
    fn the_bound_holds_on_random_grid_worlds() {
        let mut rng = goalspace_core::rng_stream(7, 0);
        let mut tight = 0usize;
        for case in 0..200 {
            let mut map = String::new();
            let goal = (rng.gen_range(0..5), rng.gen_range(0..5));
            for y in 0..5 {
                for x in 0..5 {
                    map.push(if (x, y) == goal {
                        'G'
                    } else if rng.gen_bool(0.25) {
                        '#'
                    } else {
                        '.'
                    });
                }
                map.push('\n');
            }
            let mdp = Mdp::grid(&map).unwrap();
            let name = REPRESENTATIONS[case % REPRESENTATIONS.len()];
            let f = representation(name, &mdp, case as u64).unwrap();
            let (c, gamma) = (1 + case % 3, [0.5, 0.8, 0.95][case % 3]);
            let r = hierarchy(&mdp, f, c, gamma);
            assert!(r.subopt >= -1e-9, "case {case}: V^hier above V*: {r:?}");
            assert!(
                r.subopt <= r.c_const * r.eps_tv + 1e-9,
                "case {case} ({name}, c {c}, γ {gamma}):\n{map}{r:?}"
            );
            assert!(r.eps_kl.is_finite() && r.eps_kl >= 0.0, "case {case}: {r:?}");
            tight += (r.subopt > 0.0) as usize;
        }
        assert!(tight > 40, "too few instances with SubOpt > 0 to test anything: {tight}");
    }

    /// On the maze the oracle's ε is the smallest: the shuffled f (one to one, so every state is
    /// still a goal and SubOpt stays 0 at c = 3) leaves more c-step behaviour out of reach of any
    /// goal; at c = 5 aliasing y costs value (SubOpt of x alone > 0) and a constant f the most.
    #[test]
    fn the_oracle_has_the_smallest_epsilon_and_aliasing_costs_value_on_the_maze() {
        let mdp = Mdp::grid(MAZE).unwrap();
        assert_eq!(mdp.n, 28);
        let s = |name: &str, c: usize| hierarchy(&mdp, representation(name, &mdp, 1).unwrap(), c, 0.9);
        let (xy, shuffled) = (s("xy", 3), s("shuffled", 3));
        assert!(xy.subopt.abs() < 1e-9 && shuffled.subopt.abs() < 1e-9, "{xy:?}\n{shuffled:?}");
        assert!(xy.eps_tv < shuffled.eps_tv && xy.eps_kl < shuffled.eps_kl, "{xy:?}\n{shuffled:?}");
        let (xy, x_only, constant) = (s("xy", 5), s("x_only", 5), s("constant", 5));
        assert!(
            xy.subopt.abs() < 1e-9 && x_only.subopt > 0.5 && constant.subopt > x_only.subopt,
            "{x_only:?}"
        );
        for r in [&xy, &x_only, &constant] {
            assert!(r.subopt <= r.c_const * r.eps_tv, "{r:?}");
        }
    }

    /// The paper's learner through the learner contract: untrained, its f aliases the maze
    /// (positive SubOpt, ε near 1); trained on random c-step segments of the grid it reaches the
    /// oracle's ε and brings the KL claim's ε below the untrained f's.
    #[test]
    fn norl_trained_on_the_grid_reaches_the_oracles_epsilon() {
        let (reg, mdp) = (crate::registry(), Mdp::grid(MAZE).unwrap());
        let check = |f: Vec<Vec<f64>>| {
            let goals = goals_of(&f);
            Hierarchy { mdp: &mdp, c: 3, gamma: 0.9, f, goals, distance: Distance::Huber(0.1) }
                .check()
                .unwrap()
        };
        let before = check(
            learned(
                &reg,
                "norl",
                serde_json::json!({}),
                &mdp,
                3,
                Training { updates: 0, batch: 100, seed: 0 },
            )
            .unwrap(),
        );
        let after = check(
            learned(
                &reg,
                "norl",
                serde_json::json!({}),
                &mdp,
                3,
                Training { updates: 3000, batch: 100, seed: 0 },
            )
            .unwrap(),
        );
        let oracle = check(representation("xy", &mdp, 0).unwrap());
        assert!(before.subopt > 0.1 && before.eps_tv > 0.5, "{before:?}");
        assert!(after.subopt.abs() < 1e-9 && (after.eps_tv - oracle.eps_tv).abs() < 1e-9, "{after:?}");
        assert!(after.eps_kl < before.eps_kl - 1.0, "{} vs {}", after.eps_kl, before.eps_kl);
        assert!(
            learned(&reg, "e2e", serde_json::json!({}), &mdp, 3, Training { updates: 1, batch: 10, seed: 0 })
                .err()
                .unwrap()
                .to_string()
                .contains("meta critic")
        );
    }

    /// The maze's corridor walk: from the closed end of the bottom corridor to the goal, one cell
    /// a step.
    #[test]
    fn the_optimal_path_walks_the_corridor_to_the_goal() {
        let mdp = Mdp::grid(MAZE).unwrap();
        let path = mdp.optimal_path(0.9);
        let (first, last) = (mdp.xy[path[0]], mdp.xy[*path.last().unwrap()]);
        assert_eq!(last, (2.0, 7.0), "ends on the goal cell: {path:?}");
        assert_eq!(first.0, 2.0, "starts at the bottom corridor's closed end: {first:?}");
        for w in path.windows(2) {
            let (a, b) = (mdp.xy[w[0]], mdp.xy[w[1]]);
            assert_eq!((a.0 - b.0).abs() + (a.1 - b.1).abs(), 1.0, "one cell a step: {a:?} → {b:?}");
        }
    }

    #[test]
    fn bad_maps_and_names_say_what_is_allowed() {
        assert!(Mdp::grid("#x#").err().unwrap().to_string().contains("`x` is not a cell"));
        assert!(Mdp::grid("#..#").err().unwrap().to_string().contains("no goal cell"));
        let mdp = Mdp::grid(MAZE).unwrap();
        assert!(representation("vae", &mdp, 0).err().unwrap().to_string().contains("xy, x_only"));
    }
}
