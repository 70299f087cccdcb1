//! bf16 matrix multiplies with AVX512_BF16's VDPBF16PS, for CPUs that have it but no AMX tiles
//! (AMD Zen 4 and 5; Intel Cooper Lake): `precision = "bf16"` there runs this kernel path,
//! `avx512-bf16`, recorded in provenance as its own path. Inputs are rounded to bf16 (nearest
//! even, amx §4), products and sums are f32; master weights, gradients and Adam stay f32.
//!
//! VDPBF16PS adds, in each of 16 f32 lanes, the dot product of a pair of bf16 values of one
//! operand with a pair of the other (amx §4). So K is taken in pairs: B is packed as
//! `[k/2][n]` 32-bit pairs (B[2r][j], B[2r+1][j]) and A as the same pairs per row, broadcast one
//! 32-bit pair at a time; an 8 × 32 block of C (16 zmm accumulators) stays in registers over the
//! whole K loop.
//!
//! Determinism: each C entry depends on its row of A, its column of B and the sequential pair
//! order only, so results do not change with the batch a row comes in. The pair's products are
//! rounded as the CPU's VDPBF16PS does (Intel documents them folded in one at a time, with
//! denormals flushed), so bits may differ between CPU makers: the kernel path is recorded and
//! tests compare with a tolerance ([`crate::amx::error_bound`], the same bound as the tiles').

use std::sync::OnceLock;

/// Why VDPBF16PS cannot be used here, or Ok where it can.
pub fn status() -> &'static Result<(), String> {
    static STATE: OnceLock<Result<(), String>> = OnceLock::new();
    STATE.get_or_init(detect)
}

/// AVX512_BF16 (with AVX512F and BW) is present and not turned off by `GS_BF16=off`.
pub fn available() -> bool {
    status().is_ok()
}

fn detect() -> Result<(), String> {
    if std::env::var("GS_BF16").is_ok_and(|v| v == "off" || v == "0") {
        return Err("AVX512_BF16 is turned off by GS_BF16".into());
    }
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512bf16")
        {
            return Ok(());
        }
        Err("the CPU has no AVX512_BF16".into())
    }
    #[cfg(not(target_arch = "x86_64"))]
    Err("AVX512_BF16 needs x86-64".into())
}

/// Whether an m-row, k-deep multiply runs faster here than in f32 (`bench-kernels`): packing
/// costs a pass over A and B per call, which a few rows or a shallow sum do not pay back.
pub fn pays(m: usize, k: usize) -> bool {
    m >= 32 && k >= 32
}

#[derive(Default)]
struct Scratch {
    a: Vec<u32>,
    b: Vec<u32>,
    t: Vec<u32>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// `dst (m×n) = [dst +] a (m×k) · b (k×n)` with bf16 inputs and f32 sums, in the layout of
/// [`crate::nn::matmul`] (`ta`: a stored k×m; `tb`: b stored n×k). Callers check [`available`].
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    ta: bool,
    b: &[f32],
    tb: bool,
    dst: &mut [f32],
    accumulate: bool,
) {
    assert!(available(), "dpbf16::matmul without AVX512_BF16");
    assert!(a.len() >= m * k && b.len() >= k * n && dst.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    SCRATCH.with(|s| {
        let s = &mut *s.borrow_mut();
        // SAFETY: `available` checked the CPU features; the packers and the kernel stay within
        // the lengths they are given, which the assert above bounds.
        unsafe { imp::matmul(m, n, k, a, ta, b, tb, dst, accumulate, s) }
    });
}

#[cfg(target_arch = "x86_64")]
mod imp {
    use super::Scratch;
    use std::arch::x86_64::*;

    const MR: usize = 8;
    const NR: usize = 32;

    fn grow(v: &mut Vec<u32>, len: usize) -> &mut [u32] {
        if v.len() < len {
            v.resize(len, 0);
        }
        &mut v[..len]
    }

    fn mask(len: usize) -> __mmask16 {
        if len >= 16 { 0xffff } else { ((1u32 << len) - 1) as __mmask16 }
    }

    /// 16 pairs (x[2t], x[2t+1]) of a contiguous f32 run of `len` values (zeros past it).
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pairs_of_run(x: *const f32, len: usize) -> __m512i {
        unsafe {
            let lo = _mm512_maskz_loadu_ps(mask(len), x);
            let hi =
                if len > 16 { _mm512_maskz_loadu_ps(mask(len - 16), x.add(16)) } else { _mm512_setzero_ps() };
            // b fills lanes 0–15, a lanes 16–31 (amx §4's argument-order trap).
            std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(hi, lo))
        }
    }

    /// 16 pairs (x[t], y[t]) of two f32 runs of `len` values each (zeros past them).
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pairs_of_rows(x: *const f32, y: Option<*const f32>, len: usize) -> __m512i {
        unsafe {
            let lo = _mm512_maskz_loadu_ps(mask(len), x);
            let hi = match y {
                Some(y) => _mm512_maskz_loadu_ps(mask(len), y),
                None => _mm512_setzero_ps(),
            };
            let v = std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(hi, lo));
            let idx = _mm512_set_epi16(
                31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5, 20, 4, 19,
                3, 18, 2, 17, 1, 16, 0,
            );
            _mm512_permutexvar_epi16(idx, v)
        }
    }

    /// Rows of `rows` f32 values each, `stride` apart, as `[rows][pp]` pairs (`pp` ≥ len/2).
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pack_runs(src: &[f32], rows: usize, len: usize, stride: usize, out: &mut [u32], pp: usize) {
        unsafe {
            for r in 0..rows {
                let row = src.as_ptr().add(r * stride);
                let o = out.as_mut_ptr().add(r * pp);
                let mut c = 0;
                while c < len {
                    let v = pairs_of_run(row.add(c), len - c);
                    _mm512_storeu_si512(o.add(c / 2) as *mut __m512i, v);
                    c += 32;
                }
            }
        }
    }

    /// A k×w row-major matrix (rows `stride` apart) as `[k/2][wp]` pairs of consecutive rows.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pack_row_pairs(src: &[f32], k: usize, w: usize, stride: usize, out: &mut [u32], wp: usize) {
        unsafe {
            for r in 0..k.div_ceil(2) {
                let x = src.as_ptr().add(2 * r * stride);
                let y = (2 * r + 1 < k).then(|| src.as_ptr().add((2 * r + 1) * stride));
                let o = out.as_mut_ptr().add(r * wp);
                let mut c = 0;
                while c < w {
                    let v = pairs_of_rows(x.add(c), y.map(|y| y.add(c)), w - c);
                    _mm512_storeu_si512(o.add(c) as *mut __m512i, v);
                    c += 16;
                }
            }
        }
    }

    /// One block of up to MR rows × NR columns: C += Σ_r A pairs · B pairs.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn block<const R: usize>(
        ap: *const u32,
        sa_i: usize,
        sa_r: usize,
        bp: *const u32,
        np: usize,
        kp: usize,
        dst: *mut f32,
        n: usize,
        cols: usize,
        accumulate: bool,
    ) {
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); 2]; R];
            for r in 0..kp {
                let b0 = std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(
                    bp.add(r * np) as *const __m512i
                ));
                let b1 = std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(
                    bp.add(r * np + 16) as *const __m512i
                ));
                for (i, row) in acc.iter_mut().enumerate() {
                    let a = std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(
                        *ap.add(i * sa_i + r * sa_r) as i32,
                    ));
                    row[0] = _mm512_dpbf16_ps(row[0], a, b0);
                    row[1] = _mm512_dpbf16_ps(row[1], a, b1);
                }
            }
            let (m0, m1) = (mask(cols), mask(cols.saturating_sub(16)));
            for (i, row) in acc.iter().enumerate() {
                let d = dst.add(i * n);
                let (mut v0, mut v1) = (row[0], row[1]);
                if accumulate {
                    v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, d));
                    v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, d.add(16)));
                }
                _mm512_mask_storeu_ps(d, m0, v0);
                if cols > 16 {
                    _mm512_mask_storeu_ps(d.add(16), m1, v1);
                }
            }
        }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn matmul(
        m: usize,
        n: usize,
        k: usize,
        a: &[f32],
        ta: bool,
        b: &[f32],
        tb: bool,
        dst: &mut [f32],
        accumulate: bool,
        s: &mut Scratch,
    ) {
        unsafe {
            let kp = k.div_ceil(2);
            let np = n.div_ceil(NR) * NR;
            // B as [kp][np] pairs along k; zero columns past n.
            let bp = grow(&mut s.b, kp * np);
            if tb {
                // b is n×k: each of its rows is one column's run along k; pack, then transpose.
                let pp = kp.div_ceil(16) * 16;
                let t = grow(&mut s.t, n * pp);
                pack_runs(b, n, k, k, t, pp);
                for r in 0..kp {
                    let row = &mut bp[r * np..(r + 1) * np];
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = if j < n { t[j * pp + r] } else { 0 };
                    }
                }
            } else {
                pack_row_pairs(b, k, n, n, bp, np);
                if np > n.div_ceil(16) * 16 {
                    for r in 0..kp {
                        bp[r * np + n.div_ceil(16) * 16..(r + 1) * np].fill(0);
                    }
                }
            }
            // A as pairs per row: [m][pp] (rows contiguous along k) or [kp][mp] (a stored k×m).
            let (ap, sa_i, sa_r) = if ta {
                let mp = m.div_ceil(16) * 16;
                let ap = grow(&mut s.a, kp * mp);
                pack_row_pairs(a, k, m, m, ap, mp);
                (ap.as_ptr(), 1, mp)
            } else {
                let pp = kp.div_ceil(16) * 16;
                let ap = grow(&mut s.a, m * pp);
                pack_runs(a, m, k, k, ap, pp);
                (ap.as_ptr(), pp, 1)
            };
            let bp = s.b.as_ptr();
            let d = dst.as_mut_ptr();
            let mut i0 = 0;
            while i0 < m {
                let rows = (m - i0).min(MR);
                let mut j0 = 0;
                while j0 < n {
                    let cols = (n - j0).min(NR);
                    let (a0, b0, d0) = (ap.add(i0 * sa_i), bp.add(j0), d.add(i0 * n + j0));
                    macro_rules! go {
                        ($r:literal) => {
                            block::<$r>(a0, sa_i, sa_r, b0, np, kp, d0, n, cols, accumulate)
                        };
                    }
                    match rows {
                        8 => go!(8),
                        7 => go!(7),
                        6 => go!(6),
                        5 => go!(5),
                        4 => go!(4),
                        3 => go!(3),
                        2 => go!(2),
                        _ => go!(1),
                    }
                    j0 += NR;
                }
                i0 += MR;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::amx::{error_bound, from_bf16, to_bf16};

    fn reference(m: usize, n: usize, k: usize, a: &[f32], ta: bool, b: &[f32], tb: bool) -> Vec<(f64, f64)> {
        // (exact product of the bf16-rounded inputs in f64, Σ|a||b| of the f32 inputs)
        let at = |i: usize, l: usize| if ta { a[l * m + i] } else { a[i * k + l] };
        let bt = |l: usize, j: usize| if tb { b[j * k + l] } else { b[l * n + j] };
        let mut out = Vec::with_capacity(m * n);
        for i in 0..m {
            for j in 0..n {
                let (mut s, mut abs) = (0f64, 0f64);
                for l in 0..k {
                    let (x, y) = (at(i, l), bt(l, j));
                    s += from_bf16(to_bf16(x)) as f64 * from_bf16(to_bf16(y)) as f64;
                    abs += (x as f64 * y as f64).abs();
                }
                out.push((s, abs));
            }
        }
        out
    }

    fn data(len: usize, seed: u32) -> Vec<f32> {
        let mut x = seed.wrapping_mul(2654435761).wrapping_add(1);
        (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn every_layout_and_edge_matches_the_bf16_product_within_the_bound() {
        if !available() {
            eprintln!("skipped: {}", status().as_ref().unwrap_err());
            return;
        }
        for &(m, n, k) in &[(1, 1, 1), (8, 32, 2), (9, 33, 3), (100, 300, 30), (37, 17, 301), (64, 2, 65)] {
            for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
                for acc in [false, true] {
                    let (a, b) = (data(m * k, 1), data(k * n, 2));
                    let mut dst = data(m * n, 3);
                    let before = dst.clone();
                    matmul(m, n, k, &a, ta, &b, tb, &mut dst, acc);
                    for (idx, (exact, abs)) in reference(m, n, k, &a, ta, &b, tb).into_iter().enumerate() {
                        let want = exact + if acc { before[idx] as f64 } else { 0.0 };
                        // Against the bf16 inputs' exact product only f32 sums err: k·2⁻²³ of Σ|ab|.
                        let tol = (k as f64 + 2.0) * 2f64.powi(-23) * (abs + want.abs()) + 1e-30;
                        let got = dst[idx] as f64;
                        assert!(
                            (got - want).abs() <= tol && (got - want).abs() <= error_bound(k, abs),
                            "{m}×{n}×{k} ta {ta} tb {tb} acc {acc} at {idx}: {got} vs {want} (Σ|ab| {abs})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn rows_do_not_depend_on_the_batch_they_come_in() {
        if !available() {
            return;
        }
        let (m, n, k) = (45, 70, 90);
        let (a, b) = (data(m * k, 7), data(k * n, 8));
        let mut whole = vec![0.0; m * n];
        matmul(m, n, k, &a, false, &b, false, &mut whole, false);
        for (lo, hi) in [(0, 1), (1, 9), (9, 45)] {
            let rows = hi - lo;
            let mut part = vec![0.0; rows * n];
            matmul(rows, n, k, &a[lo * k..hi * k], false, &b, false, &mut part, false);
            assert_eq!(part, whole[lo * n..hi * n], "rows {lo}..{hi}");
        }
    }
}
