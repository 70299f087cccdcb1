//! What a few seeds can carry: the exact sign-flip test of a paired mean and Student's t
//! interval, beside (not instead of) the percentile bootstrap.
//!
//! With n values the percentile bootstrap of a mean cannot reach past [min, max], and for
//! n ≤ 5 its 2.5 % and 97.5 % quantiles are min and max themselves: a resample of n copies of
//! the minimum has probability n⁻ⁿ (1/27 at n = 3, 1/256 at n = 4, 1/3125 at n = 5), and the
//! next-lowest resample means pile up just above it, so the interval is the range of the values
//! and covers the true mean far less often than 95 % (about 75 % at n = 3). The sign-flip
//! (randomisation) test is exact at any n: under "no difference" each paired difference is as
//! likely negative as positive, so all 2ⁿ sign patterns are equally likely.

/// Fewer seeds than this: a percentile bootstrap interval is not reported as a 95 % interval.
pub const MIN_N_FOR_BOOTSTRAP: usize = 6;

/// The exact two-sided sign-flip p-value of the mean of paired differences `d`: the fraction of
/// the 2ⁿ sign patterns whose |mean| is at least the observed |mean|. Its smallest possible value
/// is 2/2ⁿ (0.25 at n = 3): three seeds cannot reach p < 0.05 whatever they show. `None` for no
/// values; above 20 values 2²⁰ patterns would be many, so it is `None` there too (use a t-test).
pub fn sign_flip_p(d: &[f64]) -> Option<f64> {
    let n = d.len();
    if n == 0 || n > 20 || d.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let obs = d.iter().sum::<f64>().abs();
    // Ties at the observed value count (the test is conservative); a relative tolerance keeps
    // a pattern that equals it in exact arithmetic from falling just below it in floating point.
    let tol = 1e-12 * d.iter().map(|x| x.abs()).sum::<f64>().max(f64::MIN_POSITIVE);
    let mut hits = 0u64;
    for mask in 0u64..(1 << n) {
        let s: f64 = d.iter().enumerate().map(|(i, x)| if mask >> i & 1 == 1 { -x } else { *x }).sum();
        if s.abs() >= obs - tol {
            hits += 1;
        }
    }
    Some(hits as f64 / (1u64 << n) as f64)
}

/// Student's t interval of the mean at confidence `level` (e.g. 0.95): mean ± t(n−1) · s/√n.
/// `None` below two values.
pub fn t_interval(x: &[f64], level: f64) -> Option<(f64, f64)> {
    let n = x.len();
    if n < 2 || !(0.0..1.0).contains(&level) {
        return None;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = t_quantile(0.5 + level / 2.0, (n - 1) as f64) * (var / n as f64).sqrt();
    Some((mean - half, mean + half))
}

/// The q-quantile of Student's t with `df` degrees of freedom (q in (0, 1)), by bisection on
/// its CDF.
pub fn t_quantile(q: f64, df: f64) -> f64 {
    if q == 0.5 {
        return 0.0;
    }
    if q < 0.5 {
        return -t_quantile(1.0 - q, df);
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    while t_cdf(hi, df) < q {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < q { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// Student's t CDF: 1 − ½ I_{df/(df+t²)}(df/2, ½) for t ≥ 0.
pub fn t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * inc_beta(df / 2.0, 0.5, df / (df + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The regularised incomplete beta function I_x(a, b), by its continued fraction (modified
/// Lentz), with the symmetry I_x(a, b) = 1 − I_{1−x}(b, a) where the fraction converges slowly.
fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - inc_beta(b, a, 1.0 - x);
    }
    let tiny = 1e-300;
    let mut c = 1.0;
    let mut d = 1.0 - (a + b) * x / (a + 1.0);
    d = if d.abs() < tiny { 1.0 / tiny } else { 1.0 / d };
    let mut f = d;
    for m in 1..500 {
        let m = m as f64;
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = if d.abs() < tiny { 1.0 / tiny } else { 1.0 / d };
            c = 1.0 + num / c;
            if c.abs() < tiny {
                c = tiny;
            }
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    ln_front.exp() * f / a
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, nine terms: about 15 digits).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x)Γ(1−x) = π / sin(πx).
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s: f64 = G[0] + G[1..].iter().enumerate().map(|(i, g)| g / (x + i as f64 + 1.0)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95 % critical values, df 1, 2, 4, 9, 29, and the normal limit.
        for (df, want) in [
            (1.0, 12.706_204_7),
            (2.0, 4.302_652_7),
            (4.0, 2.776_445_1),
            (9.0, 2.262_157_2),
            (29.0, 2.045_229_6),
        ] {
            let got = t_quantile(0.975, df);
            assert!((got - want).abs() < 1e-6, "df {df}: {got} against {want}");
        }
        assert!((t_quantile(0.975, 1e7) - 1.959_964).abs() < 1e-5);
        assert!((t_cdf(0.0, 3.0) - 0.5).abs() < 1e-15);
        // df 1 is the Cauchy: F(1) = 3/4.
        assert!((t_cdf(1.0, 1.0) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn three_seeds_give_the_exact_sign_flip_p_and_the_t_interval() {
        // The campaign's Ant Maze pairs at 3M (norl − xy per seed).
        let d = [-0.24, -0.10, -0.08];
        // All negative: only the pattern and its mirror reach |mean| 0.14, 2 of 8.
        assert_eq!(sign_flip_p(&d), Some(0.25));
        let (lo, hi) = t_interval(&d, 0.95).unwrap();
        // mean −0.14, s = √0.0076, t(2) = 4.3027: −0.14 ± 0.2166.
        assert!((lo - (-0.356_57)).abs() < 1e-4 && (hi - 0.076_57).abs() < 1e-4, "[{lo}, {hi}]");
        // The window pairs (−0.34, +0.03, +0.17; sum −0.14): the eight signed sums are ±0.14,
        // ±0.20, ±0.48, ±0.54, none nearer 0 than the observed one, so p = 1.
        let d = [-0.34, 0.03, 0.17];
        let sums: Vec<f64> = (0..8)
            .map(|m: u32| d.iter().enumerate().map(|(i, x)| if m >> i & 1 == 1 { -x } else { *x }).sum())
            .collect();
        let obs = d.iter().sum::<f64>().abs();
        let want = sums.iter().filter(|s| s.abs() >= obs - 1e-12).count() as f64 / 8.0;
        assert_eq!(sign_flip_p(&d), Some(want));
        assert_eq!(want, 1.0, "|−0.14| is the smallest |sum| of the eight: {sums:?}");
        // Identical signs at n = 5 reach 2/32.
        assert_eq!(sign_flip_p(&[0.1, 0.2, 0.3, 0.4, 0.5]), Some(2.0 / 32.0));
        // Zero differences: every pattern ties, p = 1.
        assert_eq!(sign_flip_p(&[0.0, 0.0, 0.0]), Some(1.0));
        assert_eq!(sign_flip_p(&[]), None);
        assert_eq!(t_interval(&[0.3], 0.95), None);
    }
}
