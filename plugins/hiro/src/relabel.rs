//! HIRO's off-policy correction (reference §3.5): relabel each stored meta action with the
//! candidate goal under which the *current* low-level policy best reproduces the stored actions.

use goalspace_core::replay::SegmentBatch;
use goalspace_core::{BoxSpace, Rng};

/// A batched function of `rows` rows: input (rows × in) → output (rows × out).
pub type BatchFn<'a> = dyn FnMut(&[f32], usize, &mut [f32]) + 'a;

/// Reusable buffers for relabelling.
#[derive(Default, Clone)]
pub struct RelabelScratch {
    pub inv_h2: Vec<f32>,
    pub f_states: Vec<f32>,
    pub f_end: Vec<f32>,
    pub candidates: Vec<f32>,
    pub inputs: Vec<f32>,
    pub predicted: Vec<f32>,
    pub scores: Vec<f32>,
    /// Per segment: the candidate chosen, and its score's lead over the runner-up relative to
    /// |its score| (how robust the choice is to perturbed predictions).
    pub picks: Vec<usize>,
    pub margins: Vec<f32>,
}

/// Of two relabellings of the same segments (the same candidates): the fraction that chose the
/// same candidate, over all segments and over those whose lead in `reference` exceeds
/// `min_margin`, with the count of the latter.
pub fn agreement(reference: &RelabelScratch, other: &RelabelScratch, min_margin: f32) -> (f64, f64, usize) {
    let n = reference.picks.len();
    assert_eq!(n, other.picks.len());
    let (mut same, mut clear, mut clear_same) = (0, 0, 0);
    for b in 0..n {
        let s = reference.picks[b] == other.picks[b];
        same += s as usize;
        if reference.margins[b] > min_margin {
            clear += 1;
            clear_same += s as usize;
        }
    }
    let frac = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    (frac(same, n), frac(clear_same, clear), clear)
}

/// Settings of the relabelling.
pub struct Relabel<'a> {
    pub candidates: usize,
    /// σ = sigma_scale · half-range of the goal space, per dim (reference: 0.5).
    pub sigma_scale: f32,
    pub goal_space: &'a BoxSpace,
    pub action_space: &'a BoxSpace,
}

/// Write the relabelled goals (batch.len × goal_dim) into `out`. Candidates per element: the
/// original goal, Δ = f(s_end) − f(s_start), and `candidates − 2` draws from N(Δ, σ²), all
/// clipped to the goal bounds. Each is unrolled along the segment as g̃_i = g̃ + f(s_0) − f(s_i)
/// and scored −Σ_i Σ_d ((a_i − π_low(s_i, g̃_i)) / halfrange_a)². Returns how many elements kept
/// their original goal.
#[allow(clippy::too_many_arguments)]
pub fn relabel_goals(
    r: &Relabel,
    batch: &SegmentBatch,
    encode: &mut BatchFn,
    low_policy: &mut BatchFn,
    rng: &mut Rng,
    sc: &mut RelabelScratch,
    out: &mut [f32],
) -> usize {
    let (n, c, od, ad) = (batch.len, batch.meta_period, batch.obs_dim, batch.action_dim);
    let gd = r.goal_space.dim();
    let k = r.candidates.max(1);
    sc.f_states.resize(n * c * gd, 0.0);
    encode(&batch.states, n * c, &mut sc.f_states);
    sc.f_end.resize(n * gd, 0.0);
    encode(&batch.end, n, &mut sc.f_end);
    // Candidates (n × k × gd).
    sc.candidates.clear();
    for b in 0..n {
        let f0 = &sc.f_states[b * c * gd..b * c * gd + gd];
        let fe = &sc.f_end[b * gd..(b + 1) * gd];
        for j in 0..k {
            for d in 0..gd {
                let delta = fe[d] - f0[d];
                let v = match j {
                    0 => batch.goal[b * gd + d],
                    1 => delta,
                    _ => delta + r.sigma_scale * r.goal_space.half_range(d) * goalspace_core::normal(rng),
                };
                sc.candidates.push(v.clamp(r.goal_space.low[d], r.goal_space.high[d]));
            }
        }
    }
    // Low-level inputs [s_i, g̃ + f(s_0) − f(s_i)] for every (element, candidate, step).
    let w = od + gd;
    sc.inputs.clear();
    sc.inputs.reserve(n * k * c * w);
    for b in 0..n {
        let f0 = b * c * gd;
        for j in 0..k {
            let g = &sc.candidates[(b * k + j) * gd..(b * k + j + 1) * gd];
            for i in 0..c {
                sc.inputs.extend_from_slice(&batch.states[(b * c + i) * od..(b * c + i + 1) * od]);
                let fi = f0 + i * gd;
                for (d, gv) in g.iter().enumerate() {
                    sc.inputs.push(gv + sc.f_states[f0 + d] - sc.f_states[fi + d]);
                }
            }
        }
    }
    sc.predicted.resize(n * k * c * ad, 0.0);
    low_policy(&sc.inputs, n * k * c, &mut sc.predicted);
    sc.inv_h2.clear();
    sc.inv_h2.extend((0..ad).map(|d| 1.0 / (r.action_space.half_range(d).powi(2))));
    let inv_h2 = &sc.inv_h2;
    let mut kept = 0;
    sc.scores.resize(k, 0.0);
    sc.picks.clear();
    sc.margins.clear();
    for b in 0..n {
        for j in 0..k {
            let mut s = 0.0;
            for i in 0..c {
                let a = &batch.actions[(b * c + i) * ad..(b * c + i + 1) * ad];
                let p = &sc.predicted[((b * k + j) * c + i) * ad..((b * k + j) * c + i + 1) * ad];
                for d in 0..ad {
                    let e = a[d] - p[d];
                    s -= e * e * inv_h2[d];
                }
            }
            sc.scores[j] = s;
        }
        let mut best = 0;
        for j in 1..k {
            if sc.scores[j] > sc.scores[best] {
                best = j;
            }
        }
        kept += (best == 0) as usize;
        let second = (0..k).filter(|&j| j != best).map(|j| sc.scores[j]).fold(f32::NEG_INFINITY, f32::max);
        sc.picks.push(best);
        sc.margins.push((sc.scores[best] - second) / sc.scores[best].abs().max(f32::MIN_POSITIVE));
        out[b * gd..(b + 1) * gd]
            .copy_from_slice(&sc.candidates[(b * k + best) * gd..(b * k + best + 1) * gd]);
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Segments of a 2-D point whose low policy outputs "move toward the goal offset": a = g_i / 10.
    fn batch(goals: &[[f32; 2]], true_goals: &[[f32; 2]]) -> SegmentBatch {
        let c = 4;
        let mut b = SegmentBatch {
            len: goals.len(),
            meta_period: c,
            obs_dim: 2,
            action_dim: 2,
            ..Default::default()
        };
        for (g, tg) in goals.iter().zip(true_goals) {
            let mut s = [1.0f32, -1.0];
            let s0 = s;
            b.start.extend_from_slice(&s);
            b.goal.extend_from_slice(g);
            for _ in 0..c {
                b.states.extend_from_slice(&s);
                // g_i = g + f(s_0) − f(s_i): the policy that produced the data saw the true goal.
                let gi = [tg[0] + s0[0] - s[0], tg[1] + s0[1] - s[1]];
                let a = [gi[0] / 10.0, gi[1] / 10.0];
                b.actions.extend_from_slice(&a);
                s = [s[0] + a[0], s[1] + a[1]];
            }
            b.end.extend_from_slice(&s);
        }
        b
    }

    fn run(b: &SegmentBatch) -> (Vec<f32>, usize) {
        let gs = BoxSpace::symmetric(2, 10.0);
        let asp = BoxSpace::symmetric(2, 1.0);
        let r = Relabel { candidates: 10, sigma_scale: 0.5, goal_space: &gs, action_space: &asp };
        let mut enc = |o: &[f32], n: usize, out: &mut [f32]| out[..2 * n].copy_from_slice(&o[..2 * n]);
        let mut pol = |x: &[f32], n: usize, out: &mut [f32]| {
            for i in 0..n {
                out[2 * i] = x[4 * i + 2] / 10.0;
                out[2 * i + 1] = x[4 * i + 3] / 10.0;
            }
        };
        let mut out = vec![0.0; b.len * 2];
        let mut rng = Rng::seed_from_u64(0);
        let kept =
            relabel_goals(&r, b, &mut enc, &mut pol, &mut rng, &mut RelabelScratch::default(), &mut out);
        (out, kept)
    }

    #[test]
    fn keeps_the_goal_that_reproduces_the_actions() {
        let b = batch(&[[6.0, -3.0], [2.0, 8.0]], &[[6.0, -3.0], [2.0, 8.0]]);
        let (out, kept) = run(&b);
        assert_eq!(kept, 2);
        assert_eq!(out, vec![6.0, -3.0, 2.0, 8.0]);
    }

    #[test]
    fn replaces_a_stale_goal_with_the_one_that_explains_the_actions() {
        // The stored goal is stale; the data was produced under the goal (5, 5). The candidate
        // Δ = f(s_end) − f(s_start) and the Gaussian draws around it are nearer than (−9, 9).
        let b = batch(&[[-9.0, 9.0]], &[[5.0, 5.0]]);
        let (out, kept) = run(&b);
        assert_eq!(kept, 0);
        // The unrolled-goal score of the chosen candidate beats the stale goal's and it lies
        // near the true goal.
        let d = ((out[0] - 5.0).powi(2) + (out[1] - 5.0).powi(2)).sqrt();
        assert!(d < 5.0, "chosen {out:?} is {d} from the true goal");
    }

    /// bf16 picks the f32 candidate wherever the choice is clear (a lead above
    /// `RELABEL_CLEAR_MARGIN`), on an actor trained to imitate a nonlinear policy, with segments
    /// that policy produced: the relabelling's real situation.
    #[test]
    fn bf16_relabelling_agrees_with_f32_on_a_trained_actor() {
        use goalspace_core::nn::{Adam, Mlp, MlpSpec, Precision, Workspace};
        use rand::Rng as _;
        if !goalspace_core::nn::bf16_available() {
            eprintln!("skipped: {}", goalspace_core::amx::status().as_ref().unwrap_err());
            return;
        }
        let (od, gd, ad, c, n) = (30, 2, 8, 10, 300);
        let mut rng = Rng::seed_from_u64(11);
        let bounds = (vec![-1.0; ad], vec![1.0; ad]);
        let spec = MlpSpec::new(od + gd, &[300, 300], ad).with_tanh_bounds(&bounds.0, &bounds.1);
        let mut teacher = Mlp::new(spec.clone(), &mut rng);
        let out_w = teacher.params.len() - ad - 300 * ad;
        for p in &mut teacher.params[out_w..] {
            *p = rng.gen_range(-0.3..0.3);
        }
        let sample =
            |rng: &mut Rng, rows: usize| -> Vec<f32> {
                (0..rows * (od + gd))
                    .map(|i| {
                        if i % (od + gd) >= od {
                            rng.gen_range(-10.0..10.0)
                        } else {
                            rng.gen_range(-3.0..3.0)
                        }
                    })
                    .collect()
            };
        let mut actor = Mlp::new(spec, &mut rng);
        let mut opt = Adam::new(actor.num_params(), 1e-3);
        let rows = 256;
        let (mut first, mut last) = (0.0, 0.0);
        for step in 0..600 {
            let x = sample(&mut rng, rows);
            let want = teacher.forward(&x, None, rows).to_vec();
            let y = actor.forward(&x, None, rows).to_vec();
            let mse = y.iter().zip(&want).map(|(a, b)| (a - b) * (a - b)).sum::<f32>() / y.len() as f32;
            if step == 0 {
                first = mse;
            }
            last = mse;
            let dy: Vec<f32> = y.iter().zip(&want).map(|(a, b)| 2.0 * (a - b) / y.len() as f32).collect();
            actor.backward(&dy, true, false);
            opt.step(&mut actor);
        }
        assert!(last < 0.2 * first, "the actor learns its teacher: mse {first} → {last}");
        // Segments: f = the first two obs dims, goals g_i = g + f(s_0) − f(s_i), actions from
        // the teacher plus a little noise.
        let mut b =
            SegmentBatch { len: n, meta_period: c, obs_dim: od, action_dim: ad, ..Default::default() };
        for _ in 0..n {
            let g: Vec<f32> = (0..gd).map(|_| rng.gen_range(-10.0..10.0)).collect();
            let mut s: Vec<f32> = (0..od).map(|_| rng.gen_range(-3.0..3.0)).collect();
            let s0 = s.clone();
            b.start.extend_from_slice(&s);
            b.goal.extend_from_slice(&g);
            for _ in 0..c {
                b.states.extend_from_slice(&s);
                let mut x = s.clone();
                x.extend((0..gd).map(|d| g[d] + s0[d] - s[d]));
                let a = teacher.forward(&x, None, 1).to_vec();
                b.actions.extend(a.iter().map(|v| v + 0.05 * goalspace_core::normal(&mut rng)));
                for d in 0..gd {
                    s[d] += 0.3 * a[d];
                }
            }
            b.end.extend_from_slice(&s);
        }
        let gs = BoxSpace::symmetric(gd, 10.0);
        let asp = BoxSpace::symmetric(ad, 1.0);
        let r = Relabel { candidates: 10, sigma_scale: 0.5, goal_space: &gs, action_space: &asp };
        let relabel = |p: Precision| {
            let mut ws = Workspace::default();
            let mut enc = |o: &[f32], rows: usize, out: &mut [f32]| {
                for i in 0..rows {
                    out[i * gd..(i + 1) * gd].copy_from_slice(&o[i * od..i * od + gd]);
                }
            };
            let mut pol = |x: &[f32], rows: usize, out: &mut [f32]| {
                out[..rows * ad].copy_from_slice(actor.forward_in(p, &mut ws, x, None, rows));
            };
            let mut sc = RelabelScratch::default();
            let mut out = vec![0.0; n * gd];
            relabel_goals(&r, &b, &mut enc, &mut pol, &mut Rng::seed_from_u64(5), &mut sc, &mut out);
            sc
        };
        let (f32s, bf16s) = (relabel(Precision::F32), relabel(Precision::Bf16));
        let (all, clear, count) = agreement(&f32s, &bf16s, crate::agent::RELABEL_CLEAR_MARGIN);
        eprintln!("bf16 vs f32 relabelling: {all:.3} of all {n}, {clear:.3} of the {count} clear choices");
        assert!(count >= n / 2, "most choices are clear on a trained actor ({count} of {n})");
        assert!(clear >= 0.99, "bf16 agrees on {clear} of the clear choices");
    }
}
