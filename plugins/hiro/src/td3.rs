//! TD3 at one level (reference §3.2–3.3): twin critics with targets, target policy smoothing,
//! a delayed actor, Huber critic loss, Polyak targets every `target_period` calls.

use goalspace_core::nn::{Adam, Mlp, MlpSpec};
use goalspace_core::{BoxSpace, MetricSink, Rng};
use serde::{Deserialize, Serialize};

/// What the delayed actor does on the updates it skips (reference §3.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DelayedActor {
    /// The reference multiplies the actor loss by 0 but still runs Adam, so momentum moves the
    /// weights on skipped updates.
    ZeroGrad,
    /// Fujimoto et al.'s TD3: no actor step at all on skipped updates.
    Skip,
}

/// Where the critic sees the action (reference §3.2, `agents/ddpg_networks.py`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CriticAction {
    /// The reference's TD3 critic: [s, g, a] at the input, then a concatenated again after the
    /// first layer.
    #[default]
    InputAndHidden,
    /// a only after the first layer (DDPG's critic; goalspace's first form).
    Hidden,
}

/// Hyper-parameters of one TD3 level.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Td3Settings {
    pub gamma: f32,
    pub tau: f32,
    pub target_period: u64,
    pub actor_period: u64,
    pub target_noise: f32,
    pub target_noise_clip: f32,
    pub huber_delta: f32,
    pub actor_lr: f32,
    pub critic_lr: f32,
    pub hidden: Vec<usize>,
    pub delayed_actor: DelayedActor,
    pub critic_action: CriticAction,
}

/// Huber loss h(x) (δ = `d`) and its derivative.
pub fn huber(x: f32, d: f32) -> (f32, f32) {
    if x.abs() <= d { (0.5 * x * x, x) } else { (d * (x.abs() - 0.5 * d), d * x.signum()) }
}

#[derive(Clone, Serialize, Deserialize)]
pub struct Td3 {
    pub obs_dim: usize,
    pub cond_dim: usize,
    pub action: BoxSpace,
    pub s: Td3Settings,
    pub actor: Mlp,
    pub actor_target: Mlp,
    pub critic1: Mlp,
    pub critic2: Mlp,
    pub critic1_target: Mlp,
    pub critic2_target: Mlp,
    actor_opt: Adam,
    critic1_opt: Adam,
    critic2_opt: Adam,
    pub critic_updates: u64,
    pub train_calls: u64,
    /// Run the twin critics (and their targets) on two threads (`goalspace_core::both`); the
    /// same numbers either way. Set by the agent, not saved.
    #[serde(skip)]
    pub parallel: bool,
    #[serde(skip)]
    scratch: Scratch,
}

#[derive(Clone, Default)]
struct Scratch {
    x: Vec<f32>,
    x2: Vec<f32>,
    a2: Vec<f32>,
    /// The critic's input rows [s, g, a] (`CriticAction::InputAndHidden`).
    xa: Vec<f32>,
    xa2: Vec<f32>,
    y: Vec<f32>,
    dq: Vec<f32>,
    dq2: Vec<f32>,
    ones: Vec<f32>,
    da: Vec<f32>,
}

/// The critic's main input for rows `x` (width `xw`) and actions `a` (width `aw`): `x` itself,
/// or `[x, a]` built in `buf`.
fn critic_input<'a>(
    mode: CriticAction,
    x: &'a [f32],
    xw: usize,
    a: &[f32],
    aw: usize,
    rows: usize,
    buf: &'a mut Vec<f32>,
) -> &'a [f32] {
    match mode {
        CriticAction::Hidden => x,
        CriticAction::InputAndHidden => {
            concat_rows(x, xw, a, aw, rows, buf);
            buf
        }
    }
}

/// Row-wise `[a, b]` into `out`.
pub fn concat_rows(a: &[f32], da: usize, b: &[f32], db: usize, rows: usize, out: &mut Vec<f32>) {
    out.clear();
    for r in 0..rows {
        out.extend_from_slice(&a[r * da..(r + 1) * da]);
        out.extend_from_slice(&b[r * db..(r + 1) * db]);
    }
}

impl Td3 {
    /// The precision of all six networks' multiplies (`core::nn::Precision`).
    pub fn set_precision(&mut self, p: goalspace_core::nn::Precision) {
        for net in [
            &mut self.actor,
            &mut self.actor_target,
            &mut self.critic1,
            &mut self.critic2,
            &mut self.critic1_target,
            &mut self.critic2_target,
        ] {
            net.set_precision(p);
        }
    }

    /// `obs_mask` hides observation dims from both actor and critics (x,y under images or
    /// ZERO_OBS, reference §3.2); the conditioning input is always visible.
    pub fn new(
        obs_dim: usize,
        cond_dim: usize,
        action: BoxSpace,
        obs_mask: &[f32],
        s: Td3Settings,
        rng: &mut Rng,
    ) -> Self {
        let a = action.dim();
        let inp = obs_dim + cond_dim;
        let mut mask = obs_mask.to_vec();
        mask.resize(inp, 1.0);
        let actor = Mlp::new(
            MlpSpec::new(inp, &s.hidden, a)
                .with_mask(Some(mask.clone()))
                .with_tanh_bounds(&action.low, &action.high),
            rng,
        );
        // Critic: [s, g, a] → FC → concat the raw action again → FC → linear Q (reference §3.2);
        // `CriticAction::Hidden` leaves a out of the input. The mask touches only state dims.
        let cin = match s.critic_action {
            CriticAction::InputAndHidden => inp + a,
            CriticAction::Hidden => inp,
        };
        let mut cmask = mask.clone();
        cmask.resize(cin, 1.0);
        let cspec = MlpSpec::new(cin, &s.hidden, 1).with_extra(a, 1).with_mask(Some(cmask));
        let critic1 = Mlp::new(cspec.clone(), rng);
        let critic2 = Mlp::new(cspec, rng);
        let n_a = actor.num_params();
        let n_c = critic1.num_params();
        Self {
            obs_dim,
            cond_dim,
            action,
            actor_target: actor.target_copy(),
            critic1_target: critic1.target_copy(),
            critic2_target: critic2.target_copy(),
            actor,
            critic1,
            critic2,
            actor_opt: Adam::new(n_a, s.actor_lr),
            critic1_opt: Adam::new(n_c, s.critic_lr),
            critic2_opt: Adam::new(n_c, s.critic_lr),
            s,
            critic_updates: 0,
            train_calls: 0,
            parallel: false,
            scratch: Scratch::default(),
        }
    }

    pub fn action_dim(&self) -> usize {
        self.action.dim()
    }

    /// π(s, cond) for `rows` rows, deterministic.
    pub fn act_into(&mut self, obs: &[f32], cond: &[f32], rows: usize, out: &mut [f32]) {
        let sc = &mut self.scratch;
        concat_rows(obs, self.obs_dim, cond, self.cond_dim, rows, &mut sc.x);
        let a = self.actor.forward(&sc.x, None, rows);
        out[..a.len()].copy_from_slice(a);
    }

    /// The TD3 target y = r + γ·d·min(Q1′, Q2′)(s′, π′(s′) + clip(N(0, σ²), ±c)); a′ is not
    /// clipped to the action bounds (reference §3.3). d = `not_done` per row (1 without it: the
    /// reference never treats a transition as terminal). Written to the scratch `y`, also returned.
    pub fn target(
        &mut self,
        reward: &[f32],
        s2: &[f32],
        cond2: &[f32],
        not_done: Option<&[f32]>,
        rows: usize,
        rng: &mut Rng,
    ) -> &[f32] {
        let ad = self.action_dim();
        let sc = &mut self.scratch;
        concat_rows(s2, self.obs_dim, cond2, self.cond_dim, rows, &mut sc.x2);
        sc.a2.clear();
        sc.a2.extend_from_slice(self.actor_target.forward(&sc.x2, None, rows));
        let (sd, clip) = (self.s.target_noise, self.s.target_noise_clip);
        for v in sc.a2.iter_mut().take(rows * ad) {
            *v += (sd * goalspace_core::normal(rng)).clamp(-clip, clip);
        }
        let (c1, c2) = (&mut self.critic1_target, &mut self.critic2_target);
        let inp = self.obs_dim + self.cond_dim;
        let a2 = &sc.a2;
        let x2 = critic_input(self.s.critic_action, &sc.x2, inp, a2, ad, rows, &mut sc.xa2);
        let y = &mut sc.y;
        both(
            self.parallel,
            || {
                c1.forward(x2, Some(a2), rows);
            },
            || {
                c2.forward(x2, Some(a2), rows);
            },
        );
        y.clear();
        y.extend_from_slice(c1.output());
        for (i, ((y, q2), r)) in y.iter_mut().zip(c2.output()).zip(reward).enumerate() {
            let d = not_done.map_or(1.0, |d| d[i]);
            *y = r + self.s.gamma * d * y.min(*q2);
        }
        &sc.y
    }

    /// One TD3 training call on a batch. With `obs_grad`, also ∂(critic loss)/∂obs (rows ×
    /// obs_dim, both critics, before their step) for a representation trained end to end.
    pub fn update(
        &mut self,
        batch: &Td3Batch,
        rng: &mut Rng,
        metrics: &mut dyn MetricSink,
        prefix: Prefix,
        mut obs_grad: Option<&mut Vec<f32>>,
    ) {
        let Td3Batch { obs, cond, action, reward, next_obs, next_cond, not_done, rows } = *batch;
        self.target(reward, next_obs, next_cond, not_done, rows, rng);
        let sc = &mut self.scratch;
        concat_rows(obs, self.obs_dim, cond, self.cond_dim, rows, &mut sc.x);
        // Critic loss: Huber on both critics, averaged over 2·rows elements (reference §3.3).
        let norm = 1.0 / (2.0 * rows as f32);
        let delta = self.s.huber_delta;
        let ad = self.action.dim();
        let inp = self.obs_dim + self.cond_dim;
        let x = critic_input(self.s.critic_action, &sc.x, inp, action, ad, rows, &mut sc.xa);
        let y = &sc.y;
        let want_dx = obs_grad.is_some();
        let step = |critic: &mut Mlp, opt: &mut Adam, dq: &mut Vec<f32>| -> (f64, f64) {
            let q = critic.forward(x, Some(action), rows);
            let (mut loss, mut qsum) = (0.0f64, 0.0f64);
            dq.clear();
            for (q, y) in q.iter().zip(y) {
                let (h, dh) = huber(q - y, delta);
                loss += h as f64;
                qsum += *q as f64;
                dq.push(dh * norm);
            }
            critic.backward(dq, true, want_dx);
            opt.step(critic);
            (loss, qsum)
        };
        let (mut r1, mut r2) = ((0.0, 0.0), (0.0, 0.0));
        let (c1, o1, c2, o2) =
            (&mut self.critic1, &mut self.critic1_opt, &mut self.critic2, &mut self.critic2_opt);
        let (dq1, dq2) = (&mut sc.dq, &mut sc.dq2);
        both(self.parallel, || r1 = step(c1, o1, dq1), || r2 = step(c2, o2, dq2));
        if let Some(g) = obs_grad.as_deref_mut() {
            g.clear();
            g.resize(rows * self.obs_dim, 0.0);
        }
        // dx rows span the critic's whole input ([s, g] or [s, g, a]); s is the first od.
        let (od, id) = (self.obs_dim, self.critic1.input_dim());
        let add_dx = |g: &mut Vec<f32>, dx: &[f32]| {
            for r in 0..rows {
                for (a, b) in g[r * od..(r + 1) * od].iter_mut().zip(&dx[r * id..r * id + od]) {
                    *a += b;
                }
            }
        };
        if let Some(g) = obs_grad {
            add_dx(g, self.critic1.dx());
            add_dx(g, self.critic2.dx());
        }
        let loss = r1.0 + r2.0;
        let qmean = r1.1 + r2.1;
        metrics.record(prefix.critic_loss, loss * norm as f64);
        metrics.record(prefix.q, qmean * norm as f64);
        // Delayed actor: gradient −dQ1/da scaled as MSE(stopgrad(a + dQ/da), a) (reference §3.3).
        if self.critic_updates.is_multiple_of(self.s.actor_period) {
            let a = self.actor.forward(&sc.x, None, rows).to_vec_into(&mut sc.a2);
            let (mode, c1) = (self.s.critic_action, &mut self.critic1);
            let qm = dq1_da(c1, mode, &sc.x, inp, a, ad, rows, &mut sc.xa, &mut sc.ones, &mut sc.da);
            metrics.record(prefix.actor_loss, -qm);
            let scale = -2.0 / (rows * ad) as f32;
            for g in sc.da.iter_mut() {
                *g *= scale;
            }
            self.actor.backward(&sc.da, true, false);
            self.actor_opt.step(&mut self.actor);
        } else if self.s.delayed_actor == DelayedActor::ZeroGrad {
            self.actor.zero_grad();
            self.actor_opt.step(&mut self.actor);
        }
        self.critic_updates += 1;
        // Soft targets on the first call and every `target_period` calls after.
        if self.train_calls.is_multiple_of(self.s.target_period) {
            let tau = self.s.tau;
            let (at, a, c1t, c1, c2t, c2) = (
                &mut self.actor_target,
                &self.actor,
                &mut self.critic1_target,
                &self.critic1,
                &mut self.critic2_target,
                &self.critic2,
            );
            both(
                self.parallel,
                || {
                    at.soft_update_from(a, tau);
                    c1t.soft_update_from(c1, tau);
                },
                || c2t.soft_update_from(c2, tau),
            );
        }
        self.train_calls += 1;
    }
}

/// dQ1/da at rows (x, a) into `sc.da` (rows × ad), through every place the critic sees a: the
/// input (`InputAndHidden`) and the layer after the first. Returns the mean Q1.
#[allow(clippy::too_many_arguments)]
fn dq1_da(
    critic: &mut Mlp,
    mode: CriticAction,
    x: &[f32],
    inp: usize,
    a: &[f32],
    ad: usize,
    rows: usize,
    xa: &mut Vec<f32>,
    ones: &mut Vec<f32>,
    da: &mut Vec<f32>,
) -> f64 {
    let xin = critic_input(mode, x, inp, a, ad, rows, xa);
    let q = critic.forward(xin, Some(a), rows);
    let qm = q.iter().map(|v| *v as f64).sum::<f64>() / rows as f64;
    ones.clear();
    ones.resize(rows, 1.0);
    da.clear();
    match mode {
        CriticAction::Hidden => {
            critic.backward_extra_only(ones);
            da.extend_from_slice(critic.dextra());
        }
        CriticAction::InputAndHidden => {
            critic.backward(ones, false, true);
            let (dx, de) = (critic.dx(), critic.dextra());
            let w = inp + ad;
            for r in 0..rows {
                for j in 0..ad {
                    da.push(dx[r * w + inp + j] + de[r * ad + j]);
                }
            }
        }
    }
    qm
}

impl Td3 {
    /// dQ1/da at (obs, cond, action), rows × action dims: the actor's gradient (reference §3.3).
    pub fn critic_action_gradient(
        &mut self,
        obs: &[f32],
        cond: &[f32],
        action: &[f32],
        rows: usize,
    ) -> Vec<f32> {
        let sc = &mut self.scratch;
        concat_rows(obs, self.obs_dim, cond, self.cond_dim, rows, &mut sc.x);
        let (inp, ad) = (self.obs_dim + self.cond_dim, self.action.dim());
        let (mode, c1) = (self.s.critic_action, &mut self.critic1);
        dq1_da(c1, mode, &sc.x, inp, action, ad, rows, &mut sc.xa, &mut sc.ones, &mut sc.da);
        sc.da.clone()
    }

    /// Q1 at (obs, cond, action), one value per row.
    pub fn q1(&mut self, obs: &[f32], cond: &[f32], action: &[f32], rows: usize) -> Vec<f32> {
        let sc = &mut self.scratch;
        concat_rows(obs, self.obs_dim, cond, self.cond_dim, rows, &mut sc.x);
        let (inp, ad) = (self.obs_dim + self.cond_dim, self.action.dim());
        let x = critic_input(self.s.critic_action, &sc.x, inp, action, ad, rows, &mut sc.xa);
        self.critic1.forward(x, Some(action), rows).to_vec()
    }
}

pub use goalspace_core::both;

/// One level's trained networks as a snapshot keeps them: the actor and the twin critics with
/// their targets (reference §3.2), parameters only. No optimiser moments and no gradients, so a
/// snapshot acts, evaluates and traces exactly as the checkpoint it came from but cannot resume.
#[derive(Clone, Serialize, Deserialize)]
pub struct Td3Nets {
    pub actor_spec: MlpSpec,
    pub critic_spec: MlpSpec,
    pub actor: Vec<f32>,
    pub actor_target: Vec<f32>,
    pub critic1: Vec<f32>,
    pub critic2: Vec<f32>,
    pub critic1_target: Vec<f32>,
    pub critic2_target: Vec<f32>,
    pub critic_updates: u64,
    pub train_calls: u64,
}

impl Td3 {
    pub fn nets(&self) -> Td3Nets {
        Td3Nets {
            actor_spec: self.actor.spec.clone(),
            critic_spec: self.critic1.spec.clone(),
            actor: self.actor.params.clone(),
            actor_target: self.actor_target.params.clone(),
            critic1: self.critic1.params.clone(),
            critic2: self.critic2.params.clone(),
            critic1_target: self.critic1_target.params.clone(),
            critic2_target: self.critic2_target.params.clone(),
            critic_updates: self.critic_updates,
            train_calls: self.train_calls,
        }
    }

    /// The networks of `n` into this TD3 built by the same settings; `level` names it in errors.
    pub fn load_nets(&mut self, n: &Td3Nets, level: &str) -> goalspace_core::Result<()> {
        if n.actor_spec != self.actor.spec || n.critic_spec != self.critic1.spec {
            return Err(goalspace_core::Error::Checkpoint(format!(
                "the snapshot's {level} networks have other shapes than this manifest builds (saved actor \
                 {:?}, critic {:?}; built actor {:?}, critic {:?})",
                n.actor_spec, n.critic_spec, self.actor.spec, self.critic1.spec
            )));
        }
        let pairs = [
            (&mut self.actor, &n.actor, "actor"),
            (&mut self.actor_target, &n.actor_target, "actor_target"),
            (&mut self.critic1, &n.critic1, "critic1"),
            (&mut self.critic2, &n.critic2, "critic2"),
            (&mut self.critic1_target, &n.critic1_target, "critic1_target"),
            (&mut self.critic2_target, &n.critic2_target, "critic2_target"),
        ];
        for (net, saved, name) in pairs {
            if saved.len() != net.params.len() {
                return Err(goalspace_core::Error::Dimension {
                    what: format!("the snapshot's {level} {name} parameters"),
                    got: saved.len(),
                    expected: net.params.len(),
                });
            }
            net.params.copy_from_slice(saved);
        }
        (self.critic_updates, self.train_calls) = (n.critic_updates, n.train_calls);
        Ok(())
    }
}

/// `n` draws from U(−s, s) (the tests' random inputs and weights).
#[cfg(test)]
pub(crate) fn uniform(n: usize, s: f32, rng: &mut Rng) -> Vec<f32> {
    (0..n).map(|_| rand::Rng::gen_range(rng, -s..s)).collect()
}

/// One batch of transitions (s, c, a, r, s′, c′), row-major, where c is what the policy is
/// conditioned on (the low level's goal, the meta level's task goal).
#[derive(Clone, Copy)]
pub struct Td3Batch<'a> {
    pub obs: &'a [f32],
    pub cond: &'a [f32],
    pub action: &'a [f32],
    pub reward: &'a [f32],
    pub next_obs: &'a [f32],
    pub next_cond: &'a [f32],
    /// 0 where the transition ends the level's episode (no bootstrap), 1 elsewhere; `None`: never
    /// ends (reference §3.3).
    pub not_done: Option<&'a [f32]>,
    pub rows: usize,
}

/// Metric names of one level.
#[derive(Clone, Copy)]
pub struct Prefix {
    pub critic_loss: &'static str,
    pub actor_loss: &'static str,
    pub q: &'static str,
}

trait ToVecInto {
    fn to_vec_into<'a>(&self, buf: &'a mut Vec<f32>) -> &'a [f32];
}
impl ToVecInto for [f32] {
    fn to_vec_into<'a>(&self, buf: &'a mut Vec<f32>) -> &'a [f32] {
        buf.clear();
        buf.extend_from_slice(self);
        buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn settings() -> Td3Settings {
        Td3Settings {
            gamma: 0.99,
            tau: 0.005,
            target_period: 2,
            actor_period: 2,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            huber_delta: 1.0,
            actor_lr: 1e-4,
            critic_lr: 1e-3,
            hidden: vec![8, 8],
            delayed_actor: DelayedActor::ZeroGrad,
            critic_action: CriticAction::InputAndHidden,
        }
    }

    #[test]
    fn target_matches_hand_computation() {
        let mut rng = Rng::seed_from_u64(0);
        let s = Td3Settings { critic_action: CriticAction::Hidden, ..settings() };
        let mut t = Td3::new(2, 1, BoxSpace::symmetric(1, 1.0), &[1.0, 1.0], s, &mut rng);
        // Make the target nets simple: actor′ ≡ 0.5 (tanh of a bias), Q1′ ≡ 3 + 2a, Q2′ ≡ 1 + 4a.
        fn set_linear(net: &mut Mlp, bias: f32, w_extra: f32) {
            net.params.fill(0.0);
            // Layout: layer0 w (3×8), b(8); layer1 w ((8+1)×8), b(8); layer2 w(8×1), b(1).
            // Route the action through hidden unit 0 of layer 1 (ReLU passes a + 10 > 0).
            let l1w = 3 * 8 + 8;
            net.params[l1w + 8 * 8] = w_extra; // extra row 0 → unit 0
            let l1b = l1w + 9 * 8;
            net.params[l1b] = 10.0 * w_extra;
            let l2w = l1b + 8;
            net.params[l2w] = 1.0;
            net.params[l2w + 8] = bias - 10.0 * w_extra;
        }
        set_linear(&mut t.critic1_target, 3.0, 2.0);
        set_linear(&mut t.critic2_target, 1.0, 4.0);
        t.actor_target.params.fill(0.0);
        let n = t.actor_target.params.len();
        t.actor_target.params[n - 1] = 0.5f32.atanh();
        t.s.target_noise = 0.0;
        let y = t.target(&[1.0, -2.0], &[0.3, 0.4, 7.0, 8.0], &[0.0, 1.0], None, 2, &mut rng).to_vec();
        // a′ = 0.5: Q1′ = 4, Q2′ = 3, min = 3 ⇒ y = r + 0.99·3.
        assert!((y[0] - (1.0 + 0.99 * 3.0)).abs() < 1e-5, "{y:?}");
        assert!((y[1] - (-2.0 + 0.99 * 3.0)).abs() < 1e-5);
        // A terminal row (d = 0) keeps only its reward.
        let y = t
            .target(&[1.0, -2.0], &[0.3, 0.4, 7.0, 8.0], &[0.0, 1.0], Some(&[1.0, 0.0]), 2, &mut rng)
            .to_vec();
        assert!((y[0] - (1.0 + 0.99 * 3.0)).abs() < 1e-5 && (y[1] + 2.0).abs() < 1e-6, "{y:?}");
        // With noise clipped at ±0.5 the target stays within the clip's reach.
        t.s.target_noise = 100.0;
        for _ in 0..20 {
            let y = t.target(&[0.0], &[0.0, 0.0], &[0.0], None, 1, &mut rng)[0];
            // a′ ∈ [0, 1] ⇒ Q1′ ∈ [3, 5], Q2′ ∈ [1, 5]; min(Q1′, Q2′) ∈ [1, 5].
            assert!((0.99..=0.99 * 5.0 + 1e-4).contains(&y), "y = {y}");
        }
    }

    struct Last(f64);
    impl MetricSink for Last {
        fn record(&mut self, name: &'static str, value: f64) {
            if name == "c" {
                self.0 = value;
            }
        }
    }

    /// E2E's gradient: ∂(critic loss)/∂obs from `update` equals finite differences of the
    /// critic loss (the same target noise each time: one seed per call).
    #[test]
    fn critic_loss_gradient_into_the_observation_matches_finite_differences() {
        let mut rng = Rng::seed_from_u64(7);
        let mut s = settings();
        s.huber_delta = 0.5;
        let mut t = Td3::new(3, 2, BoxSpace::symmetric(2, 1.0), &[1.0, 1.0, 1.0], s, &mut rng);
        for net in [&mut t.critic1, &mut t.critic2] {
            for p in net.params.iter_mut() {
                *p = rand::Rng::gen_range(&mut rng, -0.6..0.6);
            }
        }
        let rows = 5;
        let (obs, cond, act, rew, obs2, cond2) = (
            uniform(rows * 3, 1.0, &mut rng),
            uniform(rows * 2, 1.0, &mut rng),
            uniform(rows * 2, 1.0, &mut rng),
            uniform(rows, 1.0, &mut rng),
            uniform(rows * 3, 1.0, &mut rng),
            uniform(rows * 2, 1.0, &mut rng),
        );
        let loss_at = |o: &[f32], grad: Option<&mut Vec<f32>>| {
            let mut t = t.clone();
            let mut sink = Last(0.0);
            let batch = Td3Batch {
                obs: o,
                cond: &cond,
                action: &act,
                reward: &rew,
                next_obs: &obs2,
                next_cond: &cond2,
                not_done: None,
                rows,
            };
            t.update(
                &batch,
                &mut Rng::seed_from_u64(1),
                &mut sink,
                Prefix { critic_loss: "c", actor_loss: "a", q: "q" },
                grad,
            );
            sink.0
        };
        let mut g = Vec::new();
        loss_at(&obs, Some(&mut g));
        assert_eq!(g.len(), rows * 3);
        let tol = goalspace_core::gradcheck::Tolerance { abs: 1e-3, rel: 0.02 };
        let mut loss = |o: &[f32]| loss_at(o, None);
        let seen = goalspace_core::gradcheck::check("obs", &mut loss, &obs, &g, 1e-3, 1, tol).unwrap();
        assert!(seen.nonzero > 5, "the check must see real gradients");
    }

    /// Both critic forms: the shapes, and dQ1/da (the actor's gradient) against finite
    /// differences of Q1 with random weights.
    #[test]
    fn dq_da_matches_finite_differences_in_both_critic_forms() {
        for mode in [CriticAction::InputAndHidden, CriticAction::Hidden] {
            let mut rng = Rng::seed_from_u64(11);
            let mut s = settings();
            s.critic_action = mode;
            let mut t = Td3::new(3, 2, BoxSpace::symmetric(2, 1.0), &[0.0, 1.0, 1.0], s, &mut rng);
            let want_in = if mode == CriticAction::InputAndHidden { 7 } else { 5 };
            assert_eq!(t.critic1.input_dim(), want_in, "{mode:?}");
            for p in t.critic1.params.iter_mut() {
                *p = rand::Rng::gen_range(&mut rng, -0.7..0.7);
            }
            let rows = 4;
            let (obs, cond, act) = (
                uniform(rows * 3, 1.0, &mut rng),
                uniform(rows * 2, 1.0, &mut rng),
                uniform(rows * 2, 1.0, &mut rng),
            );
            let g = t.critic_action_gradient(&obs, &cond, &act, rows);
            // Σ_r Q1(s_r, c_r, a_r): row r's Q depends on a_r only.
            let mut q_sum = |a: &[f32]| t.q1(&obs, &cond, a, rows).iter().map(|q| *q as f64).sum::<f64>();
            let tol = goalspace_core::gradcheck::Tolerance { abs: 2e-3, rel: 0.02 };
            let seen =
                goalspace_core::gradcheck::check(&format!("{mode:?} a"), &mut q_sum, &act, &g, 1e-3, 1, tol)
                    .unwrap();
            assert!(seen.nonzero > 4, "{mode:?}: the check must see real gradients");
            // The state dim the mask hides moves no Q.
            let mut o2 = obs.clone();
            o2[0] += 5.0;
            assert_eq!(t.q1(&obs, &cond, &act, rows), t.q1(&o2, &cond, &act, rows));
        }
    }

    #[test]
    fn huber_matches_definition() {
        assert_eq!(huber(0.5, 1.0), (0.125, 0.5));
        assert_eq!(huber(-3.0, 1.0), (2.5, -1.0));
    }

    #[test]
    fn learns_a_one_step_bandit() {
        // r = −(a − 0.3)², γ = 0: the actor should move to 0.3.
        let mut rng = Rng::seed_from_u64(4);
        let mut s = settings();
        s.gamma = 0.0;
        s.hidden = vec![32, 32];
        s.actor_lr = 1e-3;
        let mut t = Td3::new(1, 1, BoxSpace::symmetric(1, 1.0), &[1.0], s, &mut rng);
        let rows = 64;
        let obs = vec![0.0; rows];
        let mut a = vec![0.0; rows];
        let mut r = vec![0.0; rows];
        for _ in 0..3000 {
            for i in 0..rows {
                a[i] = rand::Rng::gen_range(&mut rng, -1.0..1.0);
                r[i] = -(a[i] - 0.3) * (a[i] - 0.3);
            }
            let batch = Td3Batch {
                obs: &obs,
                cond: &obs,
                action: &a,
                reward: &r,
                next_obs: &obs,
                next_cond: &obs,
                not_done: None,
                rows,
            };
            t.update(
                &batch,
                &mut rng,
                &mut goalspace_core::NoMetrics,
                Prefix { critic_loss: "c", actor_loss: "a", q: "q" },
                None,
            );
        }
        let mut out = [0.0];
        t.act_into(&[0.0], &[0.0], 1, &mut out);
        assert!((out[0] - 0.3).abs() < 0.1, "actor at {}", out[0]);
    }
}
