//! The grid-world MDP: moves, slip, exact value iteration and total variation.

#[allow(unused_imports)]
use super::*;

/// Moves of the grid worlds: up, down, left, right, stay.
pub(crate) const MOVES: [(i64, i64); 5] = [(0, 1), (0, -1), (-1, 0), (1, 0), (0, 0)];

/// A distribution over states: (state, probability), states ascending, no zero entries.
pub(crate) type Dist = Vec<(usize, f64)>;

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
    pub(crate) fn q(&self, s: usize, a: usize, gamma: f64, v: &[f64]) -> f64 {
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
    pub(crate) fn step(&self, d: &[(usize, f64)], act: impl Fn(usize) -> usize, scratch: &mut [f64]) -> Dist {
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
pub(crate) fn value_iteration(n: usize, backup: impl Fn(usize, &[f64]) -> f64) -> Vec<f64> {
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
pub(crate) fn tv(p: &[(usize, f64)], q: &[(usize, f64)]) -> f64 {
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
