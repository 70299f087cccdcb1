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
