//! The two-level hierarchy through a representation f (paper §3): the low level Ψ per tie-break, V^hier*, SubOpt (eq. 2), ε and ε*, the bound C·ε.

#[allow(unused_imports)]
use super::*;

/// D of the low-level objective.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Distance {
    /// ‖z‖₂ (the reference's low-level reward, −‖f(s) + g − f(s′)‖₂).
    L2,
    /// Σ_j h_κ(z_j), Huber with κ (the paper's appendix "GridTraining Details").
    Huber(f64),
}

impl Distance {
    pub(crate) fn of(&self, a: &[f64], b: &[f64]) -> f64 {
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
pub struct BoundReport {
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

impl BoundReport {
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
pub(crate) const TIE: f64 = 1e-9;

/// A low-level policy per step and state as a distribution over actions: `[k][x]` → (a, p).
pub(crate) type LowPolicy = Vec<Vec<Vec<(usize, f64)>>>;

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
pub(crate) struct PolicySegment {
    pub(crate) states: Vec<Dist>,
    pub(crate) reward: f64,
}

impl Hierarchy<'_> {
    /// w_k γ^{k−1} for k = 1..=c: w_k = 1 for k < c, w_c = 1/(1−γ).
    pub(crate) fn weights(&self) -> Vec<f64> {
        (1..=self.c)
            .map(|k| {
                let w = if k < self.c { 1.0 } else { 1.0 / (1.0 - self.gamma) };
                w * self.gamma.powi(k as i32 - 1)
            })
            .collect()
    }

    /// The c steps from s of the policy that takes `act(k, x)` in state x at step k.
    pub(crate) fn segment(
        &self,
        s: usize,
        act: impl Fn(usize, usize) -> usize,
        scratch: &mut [f64],
    ) -> PolicySegment {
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
        PolicySegment { states, reward }
    }

    /// The optimal actions of Ψ(·, g) at each (step, state): those within [`TIE`] of the best
    /// E Σ_k γ^{k−1} w_k (−D(f(s_k), g)) (finite-horizon dynamic programming; any choice among
    /// them is an optimal Ψ, and the value to go does not depend on the choice). It does not depend
    /// on the start state. `[k][x]` → the tied actions, ascending.
    pub(crate) fn low_ties(&self, g: &[f64], weights: &[f64]) -> Vec<Vec<Vec<usize>>> {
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
    pub(crate) fn resolve(&self, ties: &[Vec<Vec<Vec<usize>>>], tie: TieBreak) -> Vec<LowPolicy> {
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
    pub(crate) fn low_segment(&self, s: usize, pol: &LowPolicy, scratch: &mut [f64]) -> PolicySegment {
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
        PolicySegment { states, reward }
    }

    /// Every number of the bound for this f.
    pub fn check(&self) -> anyhow::Result<BoundReport> {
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
        let mismatch = |psi: &[PolicySegment], s: usize, states: &[Dist]| -> f64 {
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
        Ok(BoundReport {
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
