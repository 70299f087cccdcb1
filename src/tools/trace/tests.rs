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
