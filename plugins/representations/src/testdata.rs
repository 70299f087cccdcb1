//! Synthetic data with a known 2-D latent for the learners' tests: a point walking in a box;
//! observation = an invertible non-linear mix of its x,y, then high-variance distractors.

use goalspace_core::replay::SegmentBatch;
use goalspace_core::{EnvSpec, Rng};
use rand::Rng as _;

pub const DISTRACT: usize = 4;
pub const OBS_DIM: usize = 2 + DISTRACT;

pub fn env_spec(obs_dim: usize) -> EnvSpec {
    EnvSpec::synthetic(obs_dim, 2)
}

pub fn observe(x: f32, y: f32, rng: &mut Rng, out: &mut Vec<f32>) {
    // (u, v) = (x + 0.3·tanh(y/4)·4, y + 0.05·x²/8) is invertible on the box.
    out.push(0.25 * (x + 1.2 * (y / 4.0).tanh()));
    out.push(0.25 * (y + 0.05 * x * x / 8.0));
    for _ in 0..DISTRACT {
        out.push(3.0 * goalspace_core::normal(rng));
    }
}

/// `n` segments of `c` uniform random steps in [−1, 1]² from uniform starts in ±8; returns the
/// batch and the true start x,y.
pub fn segments(n: usize, c: usize, rng: &mut Rng) -> (SegmentBatch, Vec<[f32; 2]>) {
    let mut b =
        SegmentBatch { len: n, meta_period: c, obs_dim: OBS_DIM, action_dim: 2, ..Default::default() };
    let mut xy = Vec::new();
    for _ in 0..n {
        let (mut x, mut y) = (rng.gen_range(-8.0..8.0f32), rng.gen_range(-8.0..8.0f32));
        let mut s = Vec::new();
        observe(x, y, rng, &mut s);
        b.start.extend_from_slice(&s);
        xy.push([x, y]);
        for i in 0..c {
            if i > 0 {
                s.clear();
                observe(x, y, rng, &mut s);
            }
            b.states.extend_from_slice(&s);
            let a = [rng.gen_range(-1.0..1.0f32), rng.gen_range(-1.0..1.0f32)];
            b.actions.extend_from_slice(&a);
            x = (x + a[0]).clamp(-10.0, 10.0);
            y = (y + a[1]).clamp(-10.0, 10.0);
        }
        s.clear();
        observe(x, y, rng, &mut s);
        b.end.extend_from_slice(&s);
    }
    (b, xy)
}

/// Affine R² of predicting x and y from f, fitted and scored on the same states.
pub fn affine_r2(f: &[f32], xy: &[[f32; 2]]) -> f64 {
    let t: Vec<f32> = xy.iter().flatten().copied().collect();
    let all: Vec<usize> = (0..xy.len()).collect();
    goalspace_core::fidelity::affine_r2(f, 2, &t, 2, &all, &all)
}
