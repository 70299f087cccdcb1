//! `goalspace theory`: the paper's bound (§3, docs/paper.md "The bound") checked exactly on
//! small grid MDPs, deterministic or slippery. For a representation f and a meta period c it
//! computes the sub-optimality of the hierarchy (eq. 2: sup_s V*(s) − V^hier*(s)), where the high
//! level picks a goal every c steps and the low level Ψ(s, g) is the c-step policy that is optimal
//! for the low-level objective Σ_k γ^{k−1} w_k (−D(f(s_{t+k}), g)); the bound's ε (the weighted
//! total variation between what a c-step policy reaches and what the best goal makes Ψ reach), its
//! constant C = 2γ/(1−γ^c) · R_max · W̄, and the ε of the main claim's KL form (uniform ρ).
//!
//! Two ε. `eps_tv` is the sup over states and every c-step action sequence (open-loop policies,
//! the form §4 learns from); with deterministic moves every deterministic c-step policy is one.
//! `eps_opt` is the same at the optimal policy π* alone: the theorem's proof only compares the
//! hierarchy with π*'s c-step segments, so SubOpt ≤ C·ε* already, a statement at least as strong
//! (ε* ≤ sup over all policies). With slip, π* is closed-loop and the sup over every policy is not
//! enumerable; ε* is still exact, and it is what the check uses. Every number is exact (no
//! sampling): distributions over states are propagated, not simulated.

use anyhow::{bail, ensure};

/// Moves of the grid worlds: up, down, left, right, stay.
const MOVES: [(i64, i64); 5] = [(0, 1), (0, -1), (-1, 0), (1, 0), (0, 0)];

/// A distribution over states: (state, probability), states ascending, no zero entries.
type Dist = Vec<(usize, f64)>;

/// A finite MDP whose reward is paid on arrival: `trans[s * m + a]` is P(s′ | s, a), `arrive[s′]`
/// the reward of arriving in s′, `reward[s * m + a]` its expectation; `next[s * m + a]` is the
/// cell the move aims at, and each state has its cell (x, y).
pub struct Mdp {
    pub n: usize,
    pub m: usize,
    pub next: Vec<usize>,
    pub trans: Vec<Dist>,
    pub arrive: Vec<f64>,
    pub reward: Vec<f64>,
    pub xy: Vec<(f64, f64)>,
    /// The probability that a move is replaced by a uniformly random one (0: deterministic).
    pub slip: f64,
}

impl Mdp {
    /// A deterministic grid world, [`Mdp::grid_slip`] with slip 0.
    pub fn grid(map: &str) -> anyhow::Result<Mdp> {
        Self::grid_slip(map, 0.0)
    }

    /// A grid world from rows of text, top row first: `#` a wall, `.` a free cell, `G` a goal cell.
    /// Five actions (up, down, left, right, stay); a move into a wall stays; with probability
    /// `slip` the move taken is a uniformly random one of the five instead. Reward 1 for every step
    /// that ends on a goal cell, else 0 (so R_max = 1).
    pub fn grid_slip(map: &str, slip: f64) -> anyhow::Result<Mdp> {
        ensure!((0.0..=1.0).contains(&slip), "the slip probability is in [0, 1], not {slip}");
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
        let arrive: Vec<f64> = goal.iter().map(|g| if *g { 1.0 } else { 0.0 }).collect();
        let mut next = vec![0; n * m];
        for s in 0..n {
            let (x, y) = (xy[s].0 as i64, xy[s].1 as i64);
            for (a, (dx, dy)) in MOVES.iter().enumerate() {
                next[s * m + a] = *cell.get(&(x + dx, y + dy)).unwrap_or(&s);
            }
        }
        let mut trans = Vec::with_capacity(n * m);
        for s in 0..n {
            for a in 0..m {
                let mut p = std::collections::BTreeMap::new();
                *p.entry(next[s * m + a]).or_insert(0.0) += 1.0 - slip;
                for b in 0..m {
                    *p.entry(next[s * m + b]).or_insert(0.0) += slip / m as f64;
                }
                trans.push(p.into_iter().filter(|(_, q)| *q > 0.0).collect::<Dist>());
            }
        }
        let reward = trans.iter().map(|d| d.iter().map(|(t, q)| q * arrive[*t]).sum()).collect();
        Ok(Mdp { n, m, next, trans, arrive, reward, xy, slip })
    }

    /// The largest reward of one step (rewards are paid on arrival, so this bounds each step's).
    pub fn r_max(&self) -> f64 {
        self.arrive.iter().fold(0.0, |a, r| a.max(r.abs()))
    }

    /// Q(s, a) = R(s, a) + γ Σ_s′ P(s′ | s, a) v(s′).
    fn q(&self, s: usize, a: usize, gamma: f64, v: &[f64]) -> f64 {
        let i = s * self.m + a;
        self.reward[i] + gamma * self.trans[i].iter().map(|(t, p)| p * v[*t]).sum::<f64>()
    }

    /// V* by value iteration.
    pub fn optimal_values(&self, gamma: f64) -> Vec<f64> {
        value_iteration(self.n, |s, v| {
            (0..self.m).map(|a| self.q(s, a, gamma, v)).fold(f64::NEG_INFINITY, f64::max)
        })
    }

    /// π*: in each state the lowest action within 1e-12 of the best Q* (any optimal policy serves
    /// the proof).
    pub fn optimal_policy(&self, gamma: f64) -> Vec<usize> {
        let v = self.optimal_values(gamma);
        (0..self.n)
            .map(|s| {
                let best = (0..self.m).map(|a| self.q(s, a, gamma, &v)).fold(f64::NEG_INFINITY, f64::max);
                (0..self.m).find(|&a| self.q(s, a, gamma, &v) >= best - 1e-12).unwrap_or(0)
            })
            .collect()
    }

    /// Where one step from distribution `d` lands when state x takes action `act(x)`.
    fn step(&self, d: &[(usize, f64)], act: impl Fn(usize) -> usize, scratch: &mut [f64]) -> Dist {
        for &(x, p) in d {
            for &(y, q) in &self.trans[x * self.m + act(x)] {
                scratch[y] += p * q;
            }
        }
        let mut out = Vec::new();
        for (y, p) in scratch.iter_mut().enumerate() {
            if *p > 0.0 {
                out.push((y, *p));
                *p = 0.0;
            }
        }
        out
    }

    /// s′ drawn from P(· | s, a) with `u` uniform in [0, 1).
    pub fn sample(&self, s: usize, a: usize, u: f64) -> usize {
        let d = &self.trans[s * self.m + a];
        let mut acc = 0.0;
        for &(t, p) in d {
            acc += p;
            if u < acc {
                return t;
            }
        }
        d.last().map_or(s, |(t, _)| *t)
    }
}

impl Mdp {
    /// The optimal path from the state farthest from the goal (lowest V*) until it reaches a goal
    /// cell, each move landing where it aims: the corridor walk of the paper's Figure 2.
    pub fn optimal_path(&self, gamma: f64) -> Vec<usize> {
        let v = self.optimal_values(gamma);
        let pi = self.optimal_policy(gamma);
        let mut s = (0..self.n).min_by(|a, b| v[*a].total_cmp(&v[*b])).unwrap_or(0);
        let mut path = vec![s];
        for _ in 0..self.n {
            s = self.next[s * self.m + pi[s]];
            path.push(s);
            if self.arrive[s] > 0.0 {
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

/// Total variation ½ Σ |p − q| of two distributions.
fn tv(p: &[(usize, f64)], q: &[(usize, f64)]) -> f64 {
    let (mut i, mut j, mut sum) = (0, 0, 0.0);
    while i < p.len() || j < q.len() {
        match (p.get(i), q.get(j)) {
            (Some(a), Some(b)) if a.0 == b.0 => {
                sum += (a.1 - b.1).abs();
                i += 1;
                j += 1;
            }
            (Some(a), Some(b)) if a.0 < b.0 => {
                sum += a.1;
                i += 1;
            }
            (Some(a), None) => {
                sum += a.1;
                i += 1;
            }
            (_, Some(b)) => {
                sum += b.1;
                j += 1;
            }
            (None, None) => break,
        }
    }
    0.5 * sum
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

/// Which optimal low level Ψ the hierarchy gets where several actions tie for the low-level
/// objective. The theorem's Ψ is any optimal one, so the bound must hold for the worst.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TieBreak {
    /// Among the tied actions, the ones that minimise the hierarchy's value (exact: a max-min
    /// value iteration, the high level maximising over goals, the low level's tied choices
    /// minimising inside each segment).
    Worst,
    /// The ones that maximise it (the luckiest optimal Ψ).
    Best,
    /// Every tied action with equal probability (a stochastic optimal Ψ).
    Uniform,
}

/// SubOpt and the ε of one optimal Ψ.
#[derive(Clone, Debug)]
pub struct TieCase {
    pub v_hier: Vec<f64>,
    pub subopt: f64,
    pub eps_tv: f64,
    pub eps_opt: f64,
}

/// What `check` finds for one representation. `subopt`, `eps_tv`, `eps_opt` and `v_hier` are
/// the worst optimal Ψ's ([`TieBreak::Worst`]), which `holds` checks; `best` and `uniform` the
/// other tie-breaks'.
#[derive(Clone, Debug)]
pub struct Report {
    pub v_star: Vec<f64>,
    pub v_hier: Vec<f64>,
    /// eq. 2: sup_s V*(s) − V^hier*(s).
    pub subopt: f64,
    /// The weighted TV of the theorem, at its sup over states and c-step action sequences.
    pub eps_tv: f64,
    /// The weighted TV at the optimal policy π*'s c-step segments, sup over states: the ε the
    /// theorem's proof needs (SubOpt ≤ C·ε*), which `holds` checks.
    pub eps_opt: f64,
    /// ε of the KL claim, sqrt(8 · sup of the weighted KL(P_π ‖ K)) over action sequences,
    /// K ∝ exp(−D(f(s′), g)) with uniform ρ and the best goal: how well f's K models what c-step
    /// policies reach (what the paper's representation loss minimises). The claim bounds SubOpt
    /// by C·ε_KL for the entropy-regularised low level, which is stochastic; Ψ here is the
    /// deterministic optimum of the plain objective, so no bound is drawn from ε_KL.
    pub eps_kl: f64,
    /// C = 2γ/(1−γ^c) · R_max · W̄.
    pub c_const: f64,
    pub w_bar: f64,
    pub best: TieCase,
    pub uniform: TieCase,
}

impl Report {
    /// C·ε*, the bound on SubOpt the theorem's proof gives (the worst optimal Ψ's ε*).
    pub fn bound(&self) -> f64 {
        self.c_const * self.eps_opt
    }
    /// SubOpt ≤ C·ε* (to 1e-9) for the worst optimal Ψ.
    pub fn holds(&self) -> bool {
        self.subopt <= self.bound() + 1e-9
    }
    /// SubOpt ≤ C·ε* for each of the three optimal Ψ, each with its own ε*.
    pub fn holds_for_every_tie_break(&self) -> bool {
        self.holds()
            && [&self.best, &self.uniform].iter().all(|t| t.subopt <= self.c_const * t.eps_opt + 1e-9)
    }
}

/// Two low-level values within this of each other (relative to their size) tie.
const TIE: f64 = 1e-9;

/// A low-level policy per step and state as a distribution over actions: `[k][x]` → (a, p).
type LowPolicy = Vec<Vec<Vec<(usize, f64)>>>;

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

/// What a c-step policy does from one state: the distributions of s_1..s_c and its expected
/// discounted env reward Σ_k γ^k R(s_k, a_k).
struct Segment {
    states: Vec<Dist>,
    reward: f64,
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

    /// The c steps from s of the policy that takes `act(k, x)` in state x at step k.
    fn segment(&self, s: usize, act: impl Fn(usize, usize) -> usize, scratch: &mut [f64]) -> Segment {
        let mdp = self.mdp;
        let (mut d, mut reward) = (vec![(s, 1.0)], 0.0);
        let states = (0..self.c)
            .map(|k| {
                reward += self.gamma.powi(k as i32)
                    * d.iter().map(|&(x, p)| p * mdp.reward[x * mdp.m + act(k, x)]).sum::<f64>();
                d = mdp.step(&d, |x| act(k, x), scratch);
                d.clone()
            })
            .collect();
        Segment { states, reward }
    }

    /// The optimal actions of Ψ(·, g) at each (step, state): those within [`TIE`] of the best
    /// E Σ_k γ^{k−1} w_k (−D(f(s_k), g)) (finite-horizon dynamic programming; any choice among
    /// them is an optimal Ψ, and the value to go does not depend on the choice). It does not depend
    /// on the start state. `[k][x]` → the tied actions, ascending.
    fn low_ties(&self, g: &[f64], weights: &[f64]) -> Vec<Vec<Vec<usize>>> {
        let (mdp, n, m, c) = (self.mdp, self.mdp.n, self.mdp.m, self.c);
        let cost: Vec<f64> = (0..n).map(|x| self.distance.of(&self.f[x], g)).collect();
        let value = |k: usize, x: usize, a: usize, u: &[f64]| -> f64 {
            mdp.trans[x * m + a].iter().map(|&(y, p)| p * (-weights[k] * cost[y] + u[y])).sum()
        };
        // u: the best value of steps k+1..c from each state at step k, from k = c down.
        let (mut u, mut ties) = (vec![0.0; n], vec![vec![Vec::new(); n]; c]);
        for k in (0..c).rev() {
            let mut nu = vec![0.0; n];
            for x in 0..n {
                let q: Vec<f64> = (0..m).map(|a| value(k, x, a, &u)).collect();
                let best = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let tol = TIE * best.abs().max(1.0);
                ties[k][x] = (0..m).filter(|&a| q[a] >= best - tol).collect();
                nu[x] = best;
            }
            u = nu;
        }
        ties
    }

    /// The tied choices of every goal resolved by `tie`: for `Uniform` each tied action with equal
    /// probability; for `Worst` (`Best`) the choices that minimise (maximise) the hierarchy's value.
    /// Those come from the max-min (max-max) value iteration V(s) = max_g W_0^g(s), with W_c^g = V
    /// and W_k^g(x) = min (max) over the tied a of R(x, a) + γ Σ P(y | x, a) W_{k+1}^g(y): the
    /// high level best-responds to a low level that, among its optimal policies, takes the one
    /// worst (best) for it. The fixed point is exactly min (max) over optimal Ψ of V^hier*_Ψ (the
    /// operator is a γ^c-contraction below (above) every fixed Ψ's, and the Ψ of its argmins
    /// attains it), so the policy read off at the fixed point is a worst (best) optimal Ψ.
    fn resolve(&self, ties: &[Vec<Vec<Vec<usize>>>], tie: TieBreak) -> Vec<LowPolicy> {
        let (mdp, n, m, c, gamma) = (self.mdp, self.mdp.n, self.mdp.m, self.c, self.gamma);
        if tie == TieBreak::Uniform {
            return ties
                .iter()
                .map(|t| {
                    t.iter()
                        .map(|kx| {
                            kx.iter()
                                .map(|acts| acts.iter().map(|&a| (a, 1.0 / acts.len() as f64)).collect())
                                .collect()
                        })
                        .collect()
                })
                .collect();
        }
        let worse = |a: f64, b: f64| if tie == TieBreak::Worst { a < b } else { a > b };
        let q = |x: usize, a: usize, w: &[f64]| {
            let i = x * m + a;
            mdp.reward[i] + gamma * mdp.trans[i].iter().map(|(y, p)| p * w[*y]).sum::<f64>()
        };
        // W_0^g for every goal given the continuation v; with `pick`, the chosen action too.
        let segment_values = |t: &Vec<Vec<Vec<usize>>>, v: &[f64], mut pick: Option<&mut Vec<Vec<usize>>>| {
            let mut w = v.to_vec();
            for k in (0..c).rev() {
                let mut nw = vec![0.0; n];
                for x in 0..n {
                    let (mut val, mut arg) = (f64::NAN, 0);
                    for &a in &t[k][x] {
                        let qa = q(x, a, &w);
                        if val.is_nan() || worse(qa, val) {
                            (val, arg) = (qa, a);
                        }
                    }
                    nw[x] = val;
                    if let Some(p) = pick.as_deref_mut() {
                        p[k][x] = arg;
                    }
                }
                w = nw;
            }
            w
        };
        let mut v = vec![0.0; n];
        loop {
            let mut nv = vec![f64::NEG_INFINITY; n];
            for t in ties {
                for (x, w) in segment_values(t, &v, None).into_iter().enumerate() {
                    nv[x] = nv[x].max(w);
                }
            }
            let change = nv.iter().zip(&v).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            v = nv;
            if change < 1e-12 {
                break;
            }
        }
        ties.iter()
            .map(|t| {
                let mut pick = vec![vec![0; n]; c];
                segment_values(t, &v, Some(&mut pick));
                pick.into_iter().map(|kx| kx.into_iter().map(|a| vec![(a, 1.0)]).collect()).collect()
            })
            .collect()
    }

    /// The c steps from s of a (possibly stochastic) low-level policy.
    fn low_segment(&self, s: usize, pol: &LowPolicy, scratch: &mut [f64]) -> Segment {
        let mdp = self.mdp;
        let (mut d, mut reward) = (vec![(s, 1.0)], 0.0);
        let states = (0..self.c)
            .map(|k| {
                for &(x, p) in &d {
                    for &(a, pa) in &pol[k][x] {
                        let i = x * mdp.m + a;
                        reward += self.gamma.powi(k as i32) * p * pa * mdp.reward[i];
                        for &(y, q) in &mdp.trans[i] {
                            scratch[y] += p * pa * q;
                        }
                    }
                }
                d = scratch.iter().enumerate().filter(|(_, p)| **p > 0.0).map(|(y, p)| (y, *p)).collect();
                scratch.iter_mut().for_each(|p| *p = 0.0);
                d.clone()
            })
            .collect();
        Segment { states, reward }
    }

    /// Every number of the bound for this f.
    pub fn check(&self) -> anyhow::Result<Report> {
        let (mdp, n, m, c, gamma) = (self.mdp, self.mdp.n, self.mdp.m, self.c, self.gamma);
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
        let v_star = mdp.optimal_values(gamma);
        let mut scratch = vec![0.0; n];
        let ng = self.goals.len();
        // The best goal's weighted TV between a policy's segment from s and Ψ's (`psi`).
        let mismatch = |psi: &[Segment], s: usize, states: &[Dist]| -> f64 {
            (0..ng)
                .map(|g| (0..c).map(|k| weights[k] * tv(&states[k], &psi[s * ng + g].states[k])).sum::<f64>())
                .fold(f64::INFINITY, f64::min)
                / w_bar
        };
        // Ψ's optimal actions for every goal, then one optimal Ψ per tie-break: for every (state,
        // goal) where its c steps go and the env reward on the way.
        let ties: Vec<Vec<Vec<Vec<usize>>>> = self.goals.iter().map(|g| self.low_ties(g, &weights)).collect();
        let gc = gamma.powi(c as i32);
        let pi = mdp.optimal_policy(gamma);
        let optimal: Vec<Vec<Dist>> =
            (0..n).map(|s| self.segment(s, |_, x| pi[x], &mut scratch).states).collect();
        let mut cases = Vec::new();
        let mut psis = Vec::new();
        for tie in [TieBreak::Worst, TieBreak::Best, TieBreak::Uniform] {
            let policies = self.resolve(&ties, tie);
            let mut psi = Vec::with_capacity(n * ng);
            for s in 0..n {
                for pol in &policies {
                    psi.push(self.low_segment(s, pol, &mut scratch));
                }
            }
            // V^hier*: value iteration of the high level over goals, discount γ^c per decision.
            let v = value_iteration(n, |s, v| {
                (0..ng)
                    .map(|g| {
                        let seg = &psi[s * ng + g];
                        seg.reward + gc * seg.states[c - 1].iter().map(|(x, p)| p * v[*x]).sum::<f64>()
                    })
                    .fold(f64::NEG_INFINITY, f64::max)
            });
            let subopt = v_star.iter().zip(&v).fold(f64::NEG_INFINITY, |a, (x, y)| a.max(x - y));
            let eps_opt = (0..n).map(|s| mismatch(&psi, s, &optimal[s])).fold(0.0f64, f64::max);
            cases.push(TieCase { v_hier: v, subopt, eps_tv: 0.0, eps_opt });
            psis.push(psi);
        }
        // ε over every state and action sequence, and the weighted KL(P ‖ K(·|s, g)),
        // K ∝ exp(−D(f(s′), g)): Σ_x P(x) (log P(x) + D(f(x), g) + log Z_g).
        let dist: Vec<Vec<f64>> =
            self.goals.iter().map(|g| (0..n).map(|x| self.distance.of(&self.f[x], g)).collect()).collect();
        let log_z: Vec<f64> = dist
            .iter()
            .map(|d| {
                let top = d.iter().map(|v| -v).fold(f64::NEG_INFINITY, f64::max);
                top + d.iter().map(|v| (-v - top).exp()).sum::<f64>().ln()
            })
            .collect();
        let mut kl_sup = 0.0f64;
        let mut seq = vec![0usize; c];
        for s in 0..n {
            loop {
                let states = self.segment(s, |k, _| seq[k], &mut scratch).states;
                for (case, psi) in cases.iter_mut().zip(&psis) {
                    case.eps_tv = case.eps_tv.max(mismatch(psi, s, &states));
                }
                // Σ_k w_k Σ_x P ln P, the same for every goal; Σ_x P = 1 leaves W̄ log Z_g.
                let neg_entropy: f64 = (0..c)
                    .map(|k| weights[k] * states[k].iter().map(|&(_, p)| p * p.ln()).sum::<f64>())
                    .sum();
                let kl = (0..ng)
                    .map(|g| {
                        let expected: f64 = (0..c)
                            .map(|k| weights[k] * states[k].iter().map(|&(x, p)| p * dist[g][x]).sum::<f64>())
                            .sum();
                        neg_entropy + expected + w_bar * log_z[g]
                    })
                    .fold(f64::INFINITY, f64::min);
                kl_sup = kl_sup.max(kl / w_bar);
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
        let c_const = 2.0 * gamma / (1.0 - gc) * mdp.r_max() * w_bar;
        let mut cases = cases.into_iter();
        let (worst, best, uniform) = (cases.next().unwrap(), cases.next().unwrap(), cases.next().unwrap());
        Ok(Report {
            v_star,
            v_hier: worst.v_hier,
            subopt: worst.subopt,
            eps_tv: worst.eps_tv,
            eps_opt: worst.eps_opt,
            eps_kl: (8.0 * kl_sup.max(0.0)).sqrt(),
            c_const,
            w_bar,
            best,
            uniform,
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
                    // Deterministic moves draw nothing more (the same segments as before slip).
                    x = if mdp.slip > 0.0 {
                        mdp.sample(x, a, rng.r#gen::<f64>())
                    } else {
                        mdp.next[x * mdp.m + a]
                    };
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
            let map = random_map(&mut rng);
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
            // π*'s segments are among the sequences, so ε* ≤ ε, and the proof's bound holds too,
            // for the worst optimal Ψ and for the other two tie-breaks, each with its own ε*.
            assert!(r.eps_opt <= r.eps_tv + 1e-12 && r.holds(), "case {case}:\n{map}{r:?}");
            assert!(r.holds_for_every_tie_break(), "case {case}:\n{map}{r:?}");
            // The worst optimal Ψ is no better than the others, the best no worse.
            for t in [&r.best, &r.uniform] {
                assert!(
                    t.subopt <= r.subopt + 1e-9 && r.best.subopt <= t.subopt + 1e-9,
                    "case {case}:\n{map}{r:?}"
                );
            }
            assert!(r.eps_kl.is_finite() && r.eps_kl >= 0.0, "case {case}: {r:?}");
            tight += (r.subopt > 0.0) as usize;
        }
        assert!(tight > 40, "too few instances with SubOpt > 0 to test anything: {tight}");
    }

    /// The maze and its mirror images give the same SubOpt, for every tie-break, to every
    /// representation the mirror maps onto itself: the hierarchy of the mirrored maze is the
    /// original's with up and down (left and right) swapped, so only a tie-break that prefers one
    /// direction (the lowest action, up) could tell them apart.
    #[test]
    fn a_maze_and_its_mirror_images_give_the_same_sub_optimality() {
        let top_bottom: String = MAZE.lines().rev().map(|l| format!("{l}\n")).collect();
        let left_right: String =
            MAZE.lines().map(|l| format!("{}\n", l.chars().rev().collect::<String>())).collect();
        let maze = Mdp::grid(MAZE).unwrap();
        for (mirror, names) in
            [(&top_bottom, &["xy", "x_only", "constant"][..]), (&left_right, &["xy", "x_only", "constant"])]
        {
            let other = Mdp::grid(mirror).unwrap();
            for name in names {
                for c in 1..=3 {
                    let a = hierarchy(&maze, representation(name, &maze, 0).unwrap(), c, 0.9);
                    let b = hierarchy(&other, representation(name, &other, 0).unwrap(), c, 0.9);
                    for (what, x, y) in [
                        ("worst", a.subopt, b.subopt),
                        ("best", a.best.subopt, b.best.subopt),
                        ("uniform", a.uniform.subopt, b.uniform.subopt),
                        ("ε* worst", a.eps_opt, b.eps_opt),
                    ] {
                        assert!((x - y).abs() < 1e-9, "{name} c {c} {what}: {x} against {y} on\n{mirror}");
                    }
                }
            }
        }
        // f = x at c = 3: the worst optimal Ψ stands still once at the goal's x (staying ties
        // with moving up or down), so from the bottom corridor the hierarchy never reaches G;
        // the tie-break that prefers up is the luckiest one here, and the mirror of the issue's
        // report (G on the inner row of the bottom corridor) gives the same worst case.
        let r = hierarchy(&maze, representation("x_only", &maze, 0).unwrap(), 3, 0.9);
        assert!((r.subopt - 10.0).abs() < 1e-6 && r.best.subopt.abs() < 1e-9, "{r:?}");
        assert!(r.uniform.subopt > 1.0 && r.uniform.subopt < r.subopt, "{r:?}");
        let reported = Mdp::grid(
            "##########\n##########\n##......##\n##......##\n######..##\n######..##\n##G.....##\n##......##\n##########\n##########\n",
        )
        .unwrap();
        let m = hierarchy(&reported, representation("x_only", &reported, 0).unwrap(), 3, 0.9);
        assert!((m.subopt - r.subopt).abs() < 1e-9, "{m:?}");
    }

    /// A random 5 × 5 grid world with a quarter of its cells walls and one goal cell.
    fn random_map(rng: &mut goalspace_core::Rng) -> String {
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
        map
    }

    /// Slip makes every P(· | s, a) a distribution: the intended cell gets 1 − slip + slip/5.
    #[test]
    fn slip_spreads_each_move_over_the_five() {
        let mdp = Mdp::grid_slip("#####\n#G..#\n#####", 0.25).unwrap();
        for d in &mdp.trans {
            assert!((d.iter().map(|(_, p)| p).sum::<f64>() - 1.0).abs() < 1e-12, "{d:?}");
            assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "{d:?}");
        }
        // The middle cell (x = 2) moving right: 0.75 + 0.05 right, 0.05 left, 0.15 stays
        // (up, down into walls, and stay).
        let s = mdp.xy.iter().position(|p| *p == (2.0, 1.0)).unwrap();
        let (left, right) = (s - 1, s + 1);
        let d = &mdp.trans[s * mdp.m + 3];
        let p = |t: usize| d.iter().find(|(x, _)| *x == t).map_or(0.0, |(_, p)| *p);
        assert!(
            (p(right) - 0.8).abs() < 1e-12 && (p(left) - 0.05).abs() < 1e-12 && (p(s) - 0.15).abs() < 1e-12
        );
        assert!((mdp.reward[s * mdp.m + 2] - 0.8).abs() < 1e-12, "moving left onto G pays 0.8 on average");
        assert!(Mdp::grid_slip(MAZE, 1.5).err().unwrap().to_string().contains("[0, 1]"));
    }

    /// With slip 1 no action matters: every policy reaches the same distributions, so ε = ε* = 0
    /// and the hierarchy loses nothing, whatever f is.
    #[test]
    fn with_slip_1_every_policy_is_the_same() {
        let mdp = Mdp::grid_slip(MAZE, 1.0).unwrap();
        for name in ["xy", "constant"] {
            let r = hierarchy(&mdp, representation(name, &mdp, 0).unwrap(), 3, 0.9);
            assert!(r.subopt.abs() < 1e-9 && r.eps_tv < 1e-12 && r.eps_opt < 1e-12, "{name}: {r:?}");
        }
    }

    /// The theorem on random slippery grid worlds: SubOpt ≤ C·ε* on every instance, where ε* is
    /// the weighted TV at π*'s c-step segments. Rewards are paid on arrival and lie in [0, R_max],
    /// so the proof's telescoping gives SubOpt ≤ R_max·W̄·ε*/(1−γ^c), which C·ε* covers for γ ≥ ½;
    /// that tighter form is checked too.
    #[test]
    fn the_proofs_bound_holds_on_random_slippery_grid_worlds() {
        let mut rng = goalspace_core::rng_stream(11, 0);
        let mut tight = 0usize;
        for case in 0..200 {
            let map = random_map(&mut rng);
            let slip = [0.1, 0.3, 0.7][case % 3];
            let mdp = Mdp::grid_slip(&map, slip).unwrap();
            let name = REPRESENTATIONS[case % REPRESENTATIONS.len()];
            let f = representation(name, &mdp, case as u64).unwrap();
            let (c, gamma) = (1 + (case / 3) % 3, [0.5, 0.8, 0.95][(case / 9) % 3]);
            let r = hierarchy(&mdp, f, c, gamma);
            let why = || format!("case {case} ({name}, slip {slip}, c {c}, γ {gamma}):\n{map}{r:?}");
            assert!(r.subopt >= -1e-9, "V^hier above V*: {}", why());
            assert!(r.holds(), "{}", why());
            let proof = mdp.r_max() * r.w_bar * r.eps_opt / (1.0 - gamma.powi(c as i32));
            assert!(r.subopt <= proof + 1e-9, "{proof}: {}", why());
            assert!(r.eps_kl.is_finite() && r.eps_kl >= 0.0, "{}", why());
            tight += (r.subopt > 1e-6) as usize;
        }
        assert!(tight > 60, "too few instances with SubOpt > 0 to test anything: {tight}");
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
        // The worst optimal Ψ of f = x is as bad as a constant f's (both can stand still below
        // the goal forever); with the tied actions mixed uniformly, aliasing y costs less than
        // aliasing everything.
        assert!(
            xy.subopt.abs() < 1e-9 && x_only.subopt > 0.5 && constant.subopt >= x_only.subopt - 1e-9,
            "{x_only:?}"
        );
        assert!(constant.uniform.subopt > x_only.uniform.subopt + 1.0, "{x_only:?}\n{constant:?}");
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
