//! Element-wise kernels of the networks, compiled twice: for AVX2+FMA machines (picked at run time)
//! and for baseline x86-64. The bodies use no fused multiply-adds, so both builds give the same
//! bits; only the vector width differs.

macro_rules! dispatch {
    ($(#[$m:meta])* pub fn $name:ident($($a:ident: $t:ty),*) $body:block) => {
        $(#[$m])*
        #[inline]
        pub fn $name($($a: $t),*) {
            #[inline(always)]
            fn imp($($a: $t),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn wide($($a: $t),*) { imp($($a),*) }
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has the features `wide` was compiled for.
                    return unsafe { wide($($a),*) };
                }
            }
            imp($($a),*)
        }
    };
}

dispatch! {
    /// Each row of `out` (width `w`) gets `bias` added, then ReLU if `relu`.
    pub fn bias_act(out: &mut [f32], bias: &[f32], w: usize, relu: bool) {
        for row in out.chunks_exact_mut(w) {
            if relu {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v = (*v + b).max(0.0);
                }
            } else {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v += b;
                }
            }
        }
    }
}

dispatch! {
    /// δ ← 0 where the ReLU output was 0.
    pub fn relu_mask(delta: &mut [f32], out: &[f32]) {
        for (d, o) in delta.iter_mut().zip(out) {
            *d = if *o > 0.0 { *d } else { 0.0 };
        }
    }
}

dispatch! {
    /// g[j] += Σ_rows δ[r, j] (bias gradient).
    pub fn col_sum_add(g: &mut [f32], delta: &[f32], w: usize) {
        for row in delta.chunks_exact(w) {
            for (g, d) in g.iter_mut().zip(row) {
                *g += d;
            }
        }
    }
}

dispatch! {
    /// out += a·b.
    pub fn axpy(out: &mut [f32], a: f32, b: &[f32]) {
        for (o, v) in out.iter_mut().zip(b) {
            *o += a * v;
        }
    }
}

dispatch! {
    /// t ← t + τ·(s − t).
    pub fn polyak(t: &mut [f32], s: &[f32], tau: f32) {
        for (t, s) in t.iter_mut().zip(s) {
            *t += tau * (s - *t);
        }
    }
}

dispatch! {
    /// One Adam step (TF form) over flat parameters; zeroes the gradients.
    pub fn adam(p: &mut [f32], g: &mut [f32], m: &mut [f32], v: &mut [f32], h: [f32; 4]) {
        let [b1, b2, lr_t, eps] = h;
        for (((p, g), m), v) in p.iter_mut().zip(g.iter_mut()).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = b1 * *m + (1.0 - b1) * *g;
            *v = b2 * *v + (1.0 - b2) * *g * *g;
            *p -= lr_t * *m / (v.sqrt() + eps);
            *g = 0.0;
        }
    }
}

dispatch! {
    /// out[m] = −τ·Σ_j h_κ(ψ_j − n_mj) for every row n_m of `neg` (width ψ.len()), h_κ the
    /// Huber x²/(2κ) | |x| − κ/2: the representation's −D against a block of negatives.
    pub fn neg_huber_rows(psi: &[f32], neg: &[f32], out: &mut [f32], tau: f32, kappa: f32) {
        let (half_k, inv_2k) = (0.5 * kappa, 0.5 / kappa);
        let h = |x: f32| {
            let a = x.abs();
            if a <= kappa { a * a * inv_2k } else { a - half_k }
        };
        if psi.len() == 2 {
            let (p0, p1) = (psi[0], psi[1]);
            for (o, r) in out.iter_mut().zip(neg.chunks_exact(2)) {
                *o = -tau * (h(p0 - r[0]) + h(p1 - r[1]));
            }
        } else {
            for (o, r) in out.iter_mut().zip(neg.chunks_exact(psi.len())) {
                *o = -tau * psi.iter().zip(r).map(|(p, n)| h(p - n)).sum::<f32>();
            }
        }
    }
}

dispatch! {
    /// v ← e^(v − shift) for v ≤ shift (clamped below at e^−87): 2^n by the exponent bits times
    /// a degree-7 Taylor polynomial of 2^f on [0, 1), relative error < 1e-5 (f32 range reduction; < 2e-6 for v − shift > −10).
    pub fn exp_shifted(v: &mut [f32], shift: f32) {
        const C: [f32; 7] = [std::f32::consts::LN_2, 0.240_226_5, 0.055_504_11, 0.009_618_129, 0.001_333_355_8, 1.540_353e-4, 1.525_273_4e-5];
        for x in v.iter_mut() {
            let t = ((*x - shift).max(-87.0)) * std::f32::consts::LOG2_E;
            let n = t.floor();
            let f = t - n;
            let p = 1.0 + f * (C[0] + f * (C[1] + f * (C[2] + f * (C[3] + f * (C[4] + f * (C[5] + f * C[6]))))));
            *x = p * f32::from_bits(((n as i32 + 127) << 23) as u32);
        }
    }
}

/// Σ a_i b_i with 16 independent lanes and a tree reduction (so it vectorizes; fixed order).
#[inline(always)]
fn dot16(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ca, cb) = (a.chunks_exact(16), b.chunks_exact(16));
    let rest: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..16 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut w = 8;
    while w > 0 {
        for i in 0..w {
            acc[i] += acc[i + w];
        }
        w /= 2;
    }
    acc[0] + rest
}

dispatch! {
    /// dst row r, column j [+]= a_r · bt_j, for the k-wide rows a_r of `a` and the n rows bt_j of
    /// `bt` (n small: an output layer's forward pass).
    pub fn rows_dot(a: &[f32], bt: &[f32], k: usize, dst: &mut [f32], acc: bool) {
        let n = bt.len() / k;
        for (row, out) in a.chunks_exact(k).zip(dst.chunks_exact_mut(n)) {
            for (o, b) in out.iter_mut().zip(bt.chunks_exact(k)) {
                let d = dot16(row, b);
                *o = if acc { *o + d } else { d };
            }
        }
    }
}

dispatch! {
    /// dst row r [+]= Σ_l a[r, l]·bt_l, for the k rows bt_l (width n) of `bt` (k small: δ Wᵀ
    /// through an output layer).
    pub fn rows_combine(a: &[f32], bt: &[f32], k: usize, dst: &mut [f32], acc: bool) {
        let n = bt.len() / k;
        for (coef, out) in a.chunks_exact(k).zip(dst.chunks_exact_mut(n)) {
            if !acc {
                out.fill(0.0);
            }
            for (c, b) in coef.iter().zip(bt.chunks_exact(n)) {
                for (o, v) in out.iter_mut().zip(b) {
                    *o += c * v;
                }
            }
        }
    }
}

dispatch! {
    /// s row j += Σ_r b[r, j]·a_r over the m-wide rows a_r of `a` (s: n rows of width m; n small:
    /// an output layer's weight gradient xᵀδ, transposed).
    pub fn outer_accumulate(a: &[f32], b: &[f32], m: usize, s: &mut [f32]) {
        let n = s.len() / m;
        for (row, coef) in a.chunks_exact(m).zip(b.chunks_exact(n)) {
            for (c, acc) in coef.iter().zip(s.chunks_exact_mut(m)) {
                for (o, v) in acc.iter_mut().zip(row) {
                    *o += c * v;
                }
            }
        }
    }
}

/// Σ v and max v over a slice with 8 independent lanes (so the loop vectorizes).
pub fn sum(v: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = v.chunks_exact(8);
    let rest: f32 = chunks.remainder().iter().sum();
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a += x;
        }
    }
    acc.iter().sum::<f32>() + rest
}

pub fn max(v: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder().iter().copied().fold(f32::NEG_INFINITY, f32::max);
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a = if *x > *a { *x } else { *a };
        }
    }
    acc.iter().copied().fold(rest, f32::max)
}

#[cfg(test)]
mod tests {
    #[test]
    fn exp_shifted_matches_exp() {
        let mut v: Vec<f32> = (0..2000).map(|i| -(i as f32) * 0.05).collect();
        let want: Vec<f32> = v.iter().map(|x| (x - 0.5).exp()).collect();
        super::exp_shifted(&mut v, 0.5);
        for (a, b) in v.iter().zip(&want) {
            assert!((a - b).abs() <= 1e-5 * b.abs() + 1e-37, "{a} vs {b}");
        }
        let mut near: Vec<f32> = (0..1000).map(|i| -(i as f32) * 0.01).collect();
        let want: Vec<f32> = near.iter().map(|x| x.exp()).collect();
        super::exp_shifted(&mut near, 0.0);
        for (a, b) in near.iter().zip(&want) {
            assert!((a - b).abs() <= 2e-6 * b.abs(), "{a} vs {b}");
        }
    }

    #[test]
    fn neg_huber_rows_matches_the_definition() {
        let psi = [0.3f32, -0.2];
        let neg = [0.3, -0.2, 0.35, 0.0, -1.0, 2.0];
        let mut out = [0.0; 3];
        super::neg_huber_rows(&psi, &neg, &mut out, 2.0, 0.1);
        // Row 0: 0. Row 1: x = −0.05 (quadratic: 0.0125), y = −0.2 (linear: 0.15); ×−2.
        assert!(out[0].abs() < 1e-7 && (out[1] + 2.0 * (0.0125 + 0.15)).abs() < 1e-6, "{out:?}");
        assert!((out[2] + 2.0 * ((1.3 - 0.05) + (2.2 - 0.05))).abs() < 1e-5, "{out:?}");
        let (s, m) =
            (super::sum(&[1.0; 13]), super::max(&[1.0, 5.0, -2.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 7.0]));
        assert_eq!((s, m), (13.0, 7.0));
    }
}
