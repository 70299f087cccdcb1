//! One finite-difference gradient checker for every learner's tests (native and autodiff).

/// (loss(p + eps·e_i) − loss(p − eps·e_i)) / 2eps, leaving p as it was.
fn central(loss: &mut dyn FnMut(&[f32]) -> f64, p: &mut [f32], i: usize, eps: f32) -> f64 {
    let x = p[i];
    p[i] = x + eps;
    let up = loss(p);
    p[i] = x - eps;
    let down = loss(p);
    p[i] = x;
    (up - down) / (2.0 * eps as f64)
}

/// Central differences of `loss` at `x` against `grad` = ∂loss/∂x, at up to `max` coordinates
/// spread over x (all if x is shorter). Returns the largest error relative to
/// max(‖grad‖∞, 1e-3) and the coordinate where it occurs. `loss` is evaluated in f64 so the
/// differences are limited by f32 rounding of x ± eps only.
pub fn max_relative_error(
    loss: &mut dyn FnMut(&[f32]) -> f64,
    x: &[f32],
    grad: &[f32],
    eps: f32,
    max: usize,
) -> (f64, usize) {
    assert_eq!(x.len(), grad.len(), "{} coordinates, {} gradient entries", x.len(), grad.len());
    let scale = grad.iter().fold(0.0f64, |m, g| m.max(g.abs() as f64)).max(1e-3);
    let step = (x.len() / max.max(1)).max(1);
    let mut p = x.to_vec();
    let (mut worst, mut at) = (0.0, 0);
    for i in (0..x.len()).step_by(step) {
        let fd = central(loss, &mut p, i, eps);
        let err = (fd - grad[i] as f64).abs() / scale;
        if err > worst {
            (worst, at) = (err, i);
        }
    }
    (worst, at)
}

/// How far a finite difference may be from the gradient: |fd − g| < abs + rel·|fd|.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    pub abs: f64,
    pub rel: f64,
}

/// What `check` saw.
#[derive(Clone, Copy, Debug, Default)]
pub struct Checked {
    /// Coordinates compared.
    pub coordinates: usize,
    /// Of them, where |fd| > `tol.abs` (a check must see real gradients, not only zeros).
    pub nonzero: usize,
}

/// Central differences of `loss` at every `stride`-th coordinate of `x` against `grad`: what was
/// checked, or the first coordinate outside `tol`, described with `what`.
pub fn check(
    what: &str,
    loss: &mut dyn FnMut(&[f32]) -> f64,
    x: &[f32],
    grad: &[f32],
    eps: f32,
    stride: usize,
    tol: Tolerance,
) -> Result<Checked, String> {
    assert_eq!(x.len(), grad.len(), "{what}: {} coordinates, {} gradient entries", x.len(), grad.len());
    let mut p = x.to_vec();
    let mut seen = Checked::default();
    for i in (0..x.len()).step_by(stride.max(1)) {
        let fd = central(loss, &mut p, i, eps);
        let g = grad[i] as f64;
        if (fd - g).abs() >= tol.abs + tol.rel * fd.abs() {
            return Err(format!("{what}, coordinate {i}: finite difference {fd} against gradient {g}"));
        }
        seen.coordinates += 1;
        seen.nonzero += usize::from(fd.abs() > tol.abs);
    }
    Ok(seen)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_checker_finds_a_wrong_gradient() {
        let x = [0.5f32, -1.0, 2.0];
        let mut f = |p: &[f32]| p.iter().map(|v| (*v as f64).powi(3)).sum::<f64>();
        let good: Vec<f32> = x.iter().map(|v| 3.0 * v * v).collect();
        assert!(super::max_relative_error(&mut f, &x, &good, 1e-3, 10).0 < 1e-3);
        let mut bad = good.clone();
        bad[1] += 0.5;
        assert_eq!(super::max_relative_error(&mut f, &x, &bad, 1e-3, 10).1, 1);
        let tol = super::Tolerance { abs: 1e-3, rel: 0.01 };
        assert_eq!(super::check("cube", &mut f, &x, &good, 1e-3, 1, tol).unwrap().coordinates, 3);
        let e = super::check("cube", &mut f, &x, &bad, 1e-3, 1, tol).unwrap_err();
        assert!(e.contains("cube, coordinate 1"), "{e}");
    }
}
