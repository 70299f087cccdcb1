//! The fixed representations (xy, x alone, shuffled, random, constant), learned ones through the learner contract, and the default maze.

#[allow(unused_imports)]
use super::*;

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
pub struct GridTraining {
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
    t: GridTraining,
) -> anyhow::Result<Vec<Vec<f64>>> {
    use goalspace_core::replay::SegmentBatch;
    use rand::Rng;
    let GridTraining { updates, batch, seed } = t;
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
