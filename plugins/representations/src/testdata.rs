//! Synthetic data with a known 2-D latent for the learners' tests: a point walking in a box;
//! observation = an invertible non-linear mix of its x,y, then high-variance distractors.
//!
//! The mix is two sinusoidal shears, y′ = y + 4·sin(x/2) then x′ = x + 4·sin(y′/2): each shear
//! is invertible, so their composition is, and it is far enough from affine that the raw
//! observation predicts x,y with affine R² < 0.8 (tested below): a learner has to unwarp it.

use goalspace_core::replay::SegmentBatch;
use goalspace_core::{EnvSpec, Rng};
use rand::Rng as _;

pub const DISTRACT: usize = 4;
pub const OBS_DIM: usize = 2 + DISTRACT;

pub fn env_spec(obs_dim: usize) -> EnvSpec {
    EnvSpec::synthetic(obs_dim, 2)
}

/// Amplitude and length scale of the shears.
pub const SHEAR: (f32, f32) = (3.5, 2.0);

pub fn observe(x: f32, y: f32, rng: &mut Rng, out: &mut Vec<f32>) {
    let (a, b) = SHEAR;
    let y2 = y + a * (x / b).sin();
    let x2 = x + a * (y2 / b).sin();
    out.push(0.25 * x2);
    out.push(0.25 * y2);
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

/// `n` states of a 2-D latent in ±2 seen through a smooth mix of 4 noisy channels and one
/// uniform distractor (the VAE's test data, where reconstruction finds the latent); returns the
/// 5-D observations and the latent x,y.
pub fn smooth_mix(n: usize, rng: &mut Rng) -> (Vec<f32>, Vec<[f32; 2]>) {
    let (mut o, mut xy) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let (x, y): (f32, f32) = (rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0));
        let noise = |rng: &mut Rng| 0.05 * goalspace_core::normal(rng);
        o.extend_from_slice(&[
            3.0 * x + noise(rng),
            y + 0.3 * x * x + noise(rng),
            (x + y).tanh() + noise(rng),
            x - 2.0 * y + noise(rng),
            0.7 * rng.gen_range(0.0..1.0),
        ]);
        xy.push([x, y]);
    }
    (o, xy)
}

/// Affine R² of predicting x and y from f, fitted and scored on the same states.
pub fn affine_r2(f: &[f32], xy: &[[f32; 2]]) -> f64 {
    let t: Vec<f32> = xy.iter().flatten().copied().collect();
    let all: Vec<usize> = (0..xy.len()).collect();
    goalspace_core::fidelity::affine_r2(f, 2, &t, 2, &all, &all)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The raw observation is a poor affine predictor of the latent, so a learner's R² ≥ 0.9
    /// means it learned the unwarping.
    #[test]
    fn raw_observations_predict_the_latent_poorly() {
        let mut rng = Rng::seed_from_u64(0);
        let (b, xy) = segments(2000, 3, &mut rng);
        let r2 = affine_r2_of(&b.start, OBS_DIM, &xy);
        println!("raw obs affine R² {r2}");
        assert!(r2 < 0.8, "raw obs affine R² {r2}");
        assert!(r2 > 0.3, "the latent is still in there: {r2}");
    }

    fn affine_r2_of(x: &[f32], d: usize, xy: &[[f32; 2]]) -> f64 {
        let t: Vec<f32> = xy.iter().flatten().copied().collect();
        let all: Vec<usize> = (0..xy.len()).collect();
        goalspace_core::fidelity::affine_r2(x, d, &t, 2, &all, &all)
    }
}
