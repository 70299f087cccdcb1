//! bf16 matrix multiplies on the CPU's AMX tile units (Sapphire Rapids and later), for the
//! networks whose `precision` is `bf16`: inputs rounded to bf16, products and sums in f32.
//!
//! Stable Rust has no AMX intrinsics, so the kernel is inline assembly (`docs/amx.md`
//! §5). Shape of the work (amx §6): A is converted to a row-major bf16 copy padded to 32 rows
//! × 32 columns; B to the VNNI pair layout TDPBF16PS wants (§3); C is computed in 32×32 blocks,
//! four accumulator tiles that stay in registers for the whole K loop, and stored straight into
//! the destination where the block lies inside it (a staged copy at the edges).
//!
//! Determinism: each C entry depends on its row of A, its column of B and the fixed 32-deep K
//! split only, so results do not change with the number of rows or how a batch is chunked.
//! Error: each product carries the rounding of two bf16 inputs (unit roundoff 2⁻⁸ each), so
//! |C − C_f32| ≤ (2⁻⁷ + k·2⁻²³)·Σ_l |a_il|·|b_lj| ≤ (2⁻⁷ + k·2⁻²³)·‖a_i‖·‖b_j‖ (the tests'
//! bound, [`error_bound`]).

use std::sync::OnceLock;

/// Why AMX bf16 cannot be used here, or Ok where it can.
pub fn status() -> &'static Result<(), String> {
    static STATE: OnceLock<Result<(), String>> = OnceLock::new();
    STATE.get_or_init(detect)
}

/// AMX bf16 tiles are present, enabled by the OS and granted to this process.
pub fn available() -> bool {
    status().is_ok()
}

/// Print, once per process, that bf16 was asked for but runs in f32 (and why): neither the
/// tiles nor AVX512_BF16 (`crate::dpbf16`) can be used.
pub fn warn_if_unavailable() {
    static WARNED: std::sync::Once = std::sync::Once::new();
    if let (Err(why), Err(dp)) = (status(), crate::dpbf16::status()) {
        WARNED.call_once(|| {
            eprintln!(
                "warning: precision = \"bf16\" asked for, but {why}, and {dp}; those networks run in f32"
            )
        });
    }
}

/// The bound on |C − C_f32| of one entry, given Σ_l |a_il|·|b_lj| (see the module doc).
pub fn error_bound(k: usize, abs_dot: f64) -> f64 {
    (2f64.powi(-7) + k as f64 * 2f64.powi(-23)) * abs_dot
}

fn detect() -> Result<(), String> {
    if std::env::var("GS_AMX").is_ok_and(|v| v == "off" || v == "0") {
        return Err("AMX is turned off by GS_AMX".into());
    }
    imp::detect()
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
mod imp {
    use std::arch::x86_64::__cpuid_count;

    pub fn detect() -> Result<(), String> {
        // Leaf 7 edx: bit 22 AMX-BF16, bit 24 AMX-TILE (amx §5).
        let l7 = __cpuid_count(7, 0);
        let (bf16, tile) = ((l7.edx >> 22) & 1 == 1, (l7.edx >> 24) & 1 == 1);
        if !(bf16 && tile) {
            return Err("this CPU has no AMX-BF16 tile unit".into());
        }
        if !std::arch::is_x86_feature_detected!("avx512f")
            || !std::arch::is_x86_feature_detected!("avx512bw")
            || !std::arch::is_x86_feature_detected!("avx512bf16")
        {
            return Err("this CPU has AMX but not AVX-512F/BW/BF16 (the bf16 packing)".into());
        }
        // OSXSAVE (cpuid 1 ecx bit 27) makes xgetbv legal; XCR0 bits 17/18 = tile state enabled.
        let l1 = __cpuid_count(1, 0);
        if (l1.ecx >> 27) & 1 == 0 {
            return Err("the OS has not enabled XSAVE".into());
        }
        let (lo, _hi): (u32, u32);
        // SAFETY: xgetbv with ecx = 0 reads XCR0, legal once OSXSAVE is set (checked above).
        unsafe {
            std::arch::asm!("xgetbv", in("ecx") 0u32, out("eax") lo, out("edx") _hi, options(nomem, nostack))
        };
        if (lo >> 17) & 3 != 3 {
            return Err("the OS has not enabled the AMX tile state (XCR0 bits 17, 18)".into());
        }
        // arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA): tile data for this process (amx §1).
        let ret: isize;
        // SAFETY: a plain Linux syscall with integer arguments; rcx and r11 are clobbered by it.
        unsafe {
            std::arch::asm!("syscall", inlateout("rax") 158isize => ret, in("rdi") 0x1023usize, in("rsi") 18usize,
                lateout("rcx") _, lateout("r11") _, options(nostack));
        }
        if ret != 0 {
            return Err(format!("Linux refused the AMX tile state (arch_prctl returned {ret})"));
        }
        Ok(())
    }
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
mod imp {
    pub fn detect() -> Result<(), String> {
        Err("AMX needs Linux on x86-64".into())
    }
}

/// Round to bf16, nearest even (amx §4; NaN stays a quiet NaN).
#[inline(always)]
pub fn to_bf16(x: f32) -> u16 {
    let b = x.to_bits();
    if b & 0x7fff_ffff > 0x7f80_0000 {
        ((b >> 16) | 0x40) as u16
    } else {
        (b.wrapping_add(0x7fff + ((b >> 16) & 1)) >> 16) as u16
    }
}

/// The f32 a bf16 stands for.
#[inline(always)]
pub fn from_bf16(h: u16) -> f32 {
    f32::from_bits((h as u32) << 16)
}

const BLOCK: usize = 32;

fn round_up(v: usize) -> usize {
    v.div_ceil(BLOCK) * BLOCK
}

/// One 64-byte line of bf16: the packed operands start on a cache line, so no tile row or
/// 64-byte store straddles two lines.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u16; 32]);

/// A 64-byte-aligned u16 buffer.
#[derive(Default)]
struct Aligned {
    lines: Vec<Line>,
    len: usize,
}

impl Aligned {
    /// `len` u16 (a multiple of 32), contents unspecified. The buffer only grows: shrinking
    /// and growing again would zero the regrown part on every call of another shape.
    fn get(&mut self, len: usize) -> &mut [u16] {
        debug_assert!(len.is_multiple_of(32));
        if self.lines.len() < len / 32 {
            self.lines.resize(len / 32, Line([0; 32]));
        }
        self.len = len;
        // SAFETY: `lines` holds at least len/32 lines of 32 u16 each, contiguous and initialised.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr() as *mut u16, len) }
    }
    fn view(&self) -> &[u16] {
        // SAFETY: as in `get`, for the length it last gave.
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr() as *const u16, self.len) }
    }
}

#[derive(Default)]
struct Scratch {
    a: Aligned,
    b: Aligned,
    tmp: Aligned,
    /// A 32×32 block of C at the edges of the destination.
    stage: Vec<f32>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
    /// Packed B operands kept by [`reusing_packed_weights`]: (address, k, n, tb) → packed.
    static KEPT: std::cell::RefCell<Option<Vec<(Key, Aligned)>>> = const { std::cell::RefCell::new(None) };
}

type Key = (usize, usize, usize, bool);

/// Run `f` with every B operand (a network's weights) packed once per distinct slice on this
/// thread instead of once per multiply: for many forward passes through unchanged weights
/// (the relabelling's chunks). The caller promises that no B slice passed to [`matmul`] inside
/// `f` changes while `f` runs (hold the network by `&` for its whole duration).
pub fn reusing_packed_weights<R>(f: impl FnOnce() -> R) -> R {
    struct Clear;
    impl Drop for Clear {
        fn drop(&mut self) {
            KEPT.with(|k| *k.borrow_mut() = None);
        }
    }
    KEPT.with(|k| *k.borrow_mut() = Some(Vec::new()));
    let _clear = Clear;
    f()
}

/// `dst (m×n) = [dst +] a (m×k) · b (k×n)` with bf16 inputs and f32 sums, the layout of
/// [`crate::nn::matmul`] (`ta`: a stored k×m; `tb`: b stored n×k). Callers check
/// [`available`] first.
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
    assert!(available(), "amx::matmul without AMX");
    assert!(a.len() >= m * k && b.len() >= k * n && dst.len() >= m * n);
    if m == 0 || n == 0 || k == 0 {
        if k == 0 && !accumulate {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    SCRATCH.with(|s| {
        let s = &mut *s.borrow_mut();
        let (mp, kp, np) = (round_up(m), round_up(k), round_up(n));
        let pa = s.a.get(mp * kp);
        // SAFETY: AVX-512F/BW/BF16 are checked by `detect`, which `available` ran.
        unsafe { pack_a(m, k, kp, a, ta, pa, &mut s.tmp) };
        let key = (b.as_ptr() as usize, k, n, tb);
        KEPT.with(|kept| {
            let mut kept = kept.borrow_mut();
            let pb: &[u16] = match kept.as_mut() {
                Some(list) => {
                    let at = match list.iter().position(|(k, _)| *k == key) {
                        Some(at) => at,
                        None => {
                            let mut buf = Aligned::default();
                            // SAFETY: as above.
                            unsafe { pack_b(k, n, np, b, tb, buf.get(kp * np), &mut s.tmp) };
                            list.push((key, buf));
                            list.len() - 1
                        }
                    };
                    list[at].1.view()
                }
                None => {
                    let pb = s.b.get(kp * np);
                    // SAFETY: as above.
                    unsafe { pack_b(k, n, np, b, tb, pb, &mut s.tmp) };
                    pb
                }
            };
            // SAFETY: as above; pa and pb hold the packed operands.
            unsafe { kernel(m, n, kp, np, pa, pb, dst, accumulate, &mut s.stage) };
        })
    })
}

/// `out` (mp × kp, row-major bf16) ← a (m × k, or k × m when `ta`), zero-padded. The
/// transposed case packs a's row pairs like a VNNI B (each 32-bit word then holds two
/// neighbouring k of one output row) and gathers those words into rows.
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pack_a(m: usize, k: usize, kp: usize, a: &[f32], ta: bool, out: &mut [u16], tmp: &mut Aligned) {
    if ta {
        let mp = round_up(m);
        let tmp = tmp.get(kp * mp);
        // SAFETY: the features are this function's own.
        unsafe {
            pack_pairs(k, m, mp, a, tmp, false);
            gather_words(mp, kp / 2, kp / 2, tmp, out, false);
        }
    } else {
        for (i, o) in out.chunks_exact_mut(kp).enumerate() {
            if i < m {
                // SAFETY: as above.
                unsafe { convert_row(&a[i * k..(i + 1) * k], o) };
            } else {
                o.fill(0);
            }
        }
    }
}

/// `out` (kp/2 rows × np pairs in 32-pair panels, amx §3's VNNI layout: row r holds
/// (B[2r][j], B[2r+1][j]) for every j) ← b (k × n, or n × k when `tb`), zero-padded. Transposed, each converted row of b
/// is a run of such pairs already, and the words are gathered into VNNI rows.
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pack_b(k: usize, n: usize, np: usize, b: &[f32], tb: bool, out: &mut [u16], tmp: &mut Aligned) {
    let kp = round_up(k);
    if tb {
        let tmp = tmp.get(np * kp);
        for (j, o) in tmp.chunks_exact_mut(kp).enumerate() {
            if j < n {
                // SAFETY: the features are this function's own.
                unsafe { convert_row(&b[j * k..(j + 1) * k], o) };
            } else {
                o.fill(0);
            }
        }
        // SAFETY: as above.
        unsafe { gather_words(kp / 2, np, n, tmp, out, true) };
    } else {
        // SAFETY: as above.
        unsafe { pack_pairs(k, n, np, b, out, true) };
    }
}

/// `out` (kp bf16) ← `src` rounded, zero-padded, 32 values per step (VCVTNE2PS2BF16, amx §4).
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn convert_row(src: &[f32], out: &mut [u16]) {
    use std::arch::x86_64::*;
    debug_assert!(out.len().is_multiple_of(BLOCK) && out.len() >= src.len());
    for (c, o) in out.chunks_exact_mut(BLOCK).enumerate() {
        let lo = load16(src, c * BLOCK);
        let hi = load16(src, c * BLOCK + 16);
        // b fills lanes 0–15, a lanes 16–31 (amx §4's argument-order trap).
        // SAFETY: 32 bf16 are 64 bytes either way.
        let v: __m512i = unsafe { std::mem::transmute(_mm512_cvtne2ps_pbh(hi, lo)) };
        // SAFETY: `o` is 32 u16 = 64 bytes.
        unsafe { _mm512_storeu_si512(o.as_mut_ptr() as *mut __m512i, v) };
    }
}

/// 16 f32 of `src` from `at`, zeros past its end.
#[target_feature(enable = "avx512f")]
#[inline]
fn load16(src: &[f32], at: usize) -> std::arch::x86_64::__m512 {
    use std::arch::x86_64::*;
    let left = src.len().saturating_sub(at).min(16);
    let mask: __mmask16 = ((1u32 << left) - 1) as u16;
    // SAFETY: the mask covers only the `left` in-bounds values from `at`.
    unsafe { _mm512_maskz_loadu_ps(mask, src.as_ptr().add(at.min(src.len()))) }
}

/// `out` (kp/2 rows × wp pairs) ← the row pairs (2r, 2r+1) of x (rows × w, rows < kp)
/// interleaved: row r holds (x[2r][j], x[2r+1][j]) for every j. With `panels`, stored as
/// 32-pair-wide column panels one after another (see [`panel_offset`]).
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pack_pairs(rows: usize, w: usize, wp: usize, x: &[f32], out: &mut [u16], panels: bool) {
    use std::arch::x86_64::*;
    // x0 y0 x1 y1 … from [x0..x15, y0..y15].
    let idx = _mm512_set_epi16(
        31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18,
        2, 17, 1, 16, 0,
    );
    let empty: &[f32] = &[];
    let out_rows = out.len() / (2 * wp);
    let dst = out.as_mut_ptr();
    for r in 0..out_rows {
        let row = |l: usize| if l < rows { &x[l * w..(l + 1) * w] } else { empty };
        let (xr, yr) = (row(2 * r), row(2 * r + 1));
        for c in 0..wp / 16 {
            // SAFETY: 32 bf16 are 64 bytes either way.
            let v: __m512i =
                unsafe { std::mem::transmute(_mm512_cvtne2ps_pbh(load16(yr, c * 16), load16(xr, c * 16))) };
            let v = _mm512_permutexvar_epi16(idx, v);
            let at = if panels { panel_offset(out_rows, r, 16 * c) } else { r * 2 * wp + 32 * c };
            // SAFETY: `at` + 32 ≤ out.len() for r < out_rows, c < wp/16 in either layout.
            unsafe { _mm512_storeu_si512(dst.add(at) as *mut __m512i, v) };
        }
    }
}

/// Where pair column j (a multiple of 16) of VNNI row r starts, in u16, when B is stored as
/// 32-pair panels (`rows` VNNI rows of 128 bytes each): a 32×32 block's B is then one
/// contiguous run, which streams from L2 far better than rows `n·4` bytes apart (measured:
/// 1005 against 1863 GFLOP/s for one block).
#[inline(always)]
fn panel_offset(rows: usize, r: usize, j: usize) -> usize {
    (j / BLOCK) * rows * 64 + r * 64 + (j % BLOCK) * 2
}

/// The 32-bit-word transpose: `out` word [r][j] (rows × cols, cols a multiple of 16; in panels
/// with `panels`) ← `src` word [j][r] (a `rows`-word row per j) for j < `valid`, 0 beyond.
#[target_feature(enable = "avx512f")]
unsafe fn gather_words(rows: usize, cols: usize, valid: usize, src: &[u16], out: &mut [u16], panels: bool) {
    use std::arch::x86_64::*;
    assert!(src.len() >= 2 * rows * valid && out.len() >= 2 * rows * cols && cols.is_multiple_of(16));
    let lanes = _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
    let stride = _mm512_set1_epi32(rows as i32);
    let base = src.as_ptr() as *const i32;
    let dst = out.as_mut_ptr();
    for j0 in (0..cols).step_by(16) {
        let left = valid.saturating_sub(j0).min(16);
        let mask: __mmask16 = ((1u32 << left) - 1) as u16;
        let first = _mm512_mullo_epi32(_mm512_add_epi32(lanes, _mm512_set1_epi32(j0 as i32)), stride);
        for r in 0..rows {
            let vindex = _mm512_add_epi32(first, _mm512_set1_epi32(r as i32));
            // SAFETY: masked lanes read src words (j0+t)·rows + r with j0+t < valid.
            unsafe {
                let v = _mm512_mask_i32gather_epi32::<4>(_mm512_setzero_si512(), mask, vindex, base);
                let at = if panels { panel_offset(rows, r, j0) } else { 2 * (r * cols + j0) };
                _mm512_storeu_si512(dst.add(at) as *mut __m512i, v);
            }
        }
    }
}

/// The 64-byte tile configuration (amx §2): palette 1, eight 16-row × 64-byte tiles.
#[repr(C, align(64))]
struct TileConfig {
    palette: u8,
    start_row: u8,
    reserved: [u8; 14],
    colsb: [u16; 16],
    rows: [u8; 16],
}

const CONFIG: TileConfig = TileConfig {
    palette: 1,
    start_row: 0,
    reserved: [0; 14],
    colsb: [64, 64, 64, 64, 64, 64, 64, 64, 0, 0, 0, 0, 0, 0, 0, 0],
    rows: [16, 16, 16, 16, 16, 16, 16, 16, 0, 0, 0, 0, 0, 0, 0, 0],
};

/// C (m × n) [+]= A·B over packed operands, in 32×32 blocks.
///
/// # Safety
/// AMX must be granted (`available`); `a` holds mp × kp and `b` kp × np bf16 as packed above.
#[allow(clippy::too_many_arguments)]
unsafe fn kernel(
    m: usize,
    n: usize,
    kp: usize,
    np: usize,
    a: &[u16],
    b: &[u16],
    dst: &mut [f32],
    acc: bool,
    stage: &mut Vec<f32>,
) {
    let mp = round_up(m);
    debug_assert!(a.len() >= mp * kp && b.len() >= kp * np);
    stage.resize(BLOCK * BLOCK, 0.0);
    // SAFETY: CONFIG is a valid palette-1 configuration, 64-byte aligned.
    unsafe { std::arch::asm!("ldtilecfg [{}]", in(reg) &CONFIG, options(nostack, readonly)) };
    let ksteps = kp / BLOCK;
    for i0 in (0..mp).step_by(BLOCK) {
        let a_ptr = a[i0 * kp..].as_ptr();
        for j0 in (0..np).step_by(BLOCK) {
            let b_ptr = b[panel_offset(kp / 2, 0, j0)..].as_ptr();
            let inside = i0 + BLOCK <= m && j0 + BLOCK <= n;
            let (rows, cols) = ((m - i0.min(m)).min(BLOCK), (n - j0.min(n)).min(BLOCK));
            if rows == 0 || cols == 0 {
                continue;
            }
            // SAFETY: a_ptr/b_ptr index the packed buffers (32 rows of kp, kp/2 rows of np pairs
            // from column j0); C is dst's in-range block (stride n) or the 32×32 stage.
            unsafe {
                if inside {
                    let c = dst[i0 * n + j0..].as_mut_ptr();
                    block(a_ptr, kp * 2, b_ptr, 128, c, n * 4, ksteps, acc);
                } else {
                    for r in 0..BLOCK {
                        let s = &mut stage[r * BLOCK..(r + 1) * BLOCK];
                        s.fill(0.0);
                        if acc && r < rows {
                            s[..cols].copy_from_slice(&dst[(i0 + r) * n + j0..(i0 + r) * n + j0 + cols]);
                        }
                    }
                    block(a_ptr, kp * 2, b_ptr, 128, stage.as_mut_ptr(), BLOCK * 4, ksteps, true);
                    for r in 0..rows {
                        dst[(i0 + r) * n + j0..(i0 + r) * n + j0 + cols]
                            .copy_from_slice(&stage[r * BLOCK..r * BLOCK + cols]);
                    }
                }
            }
        }
    }
    // Back to INIT: the tiles need no saving on a context switch between calls.
    // SAFETY: tilerelease takes no operands.
    unsafe { std::arch::asm!("tilerelease", options(nostack, nomem)) };
}

/// One 32×32 block of C: tmm0–3 accumulate it (loaded from `c` when `load`, else zero), tmm4/5
/// hold two 16-row strips of A and tmm6/7 two 16-column strips of B for each 32-deep step (spec
/// §6's 2×2 register blocking: one tile load per TDPBF16PS).
///
/// # Safety
/// The tile config is loaded; `a` points at 32 rows of `a_stride` bytes, `b` at kp/2 rows of
/// `b_stride` bytes with 32 columns (128 bytes) readable, `c` at 32 rows of `c_stride` bytes
/// with 32 f32 each, and `ksteps` ≥ 1.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn block(
    a: *const u16,
    a_stride: usize,
    b: *const u16,
    b_stride: usize,
    c: *mut f32,
    c_stride: usize,
    ksteps: usize,
    load: bool,
) {
    // SAFETY: the caller's contract bounds every address; tmm0–7 are declared clobbered.
    unsafe {
        std::arch::asm!(
            "test {load}, {load}",
            "jz 2f",
            "tileloadd tmm0, [{c} + {cs}*1]",
            "tileloadd tmm1, [{c} + {cs}*1 + 64]",
            "tileloadd tmm2, [{c1} + {cs}*1]",
            "tileloadd tmm3, [{c1} + {cs}*1 + 64]",
            "jmp 3f",
            "2:",
            "tilezero tmm0",
            "tilezero tmm1",
            "tilezero tmm2",
            "tilezero tmm3",
            "3:",
            "tileloadd tmm4, [{a} + {as_}*1]",
            "tileloadd tmm5, [{a1} + {as_}*1]",
            "tileloadd tmm6, [{b} + {bs}*1]",
            "tileloadd tmm7, [{b} + {bs}*1 + 64]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm1, tmm4, tmm7",
            "tdpbf16ps tmm2, tmm5, tmm6",
            "tdpbf16ps tmm3, tmm5, tmm7",
            "add {a}, 64",
            "add {a1}, 64",
            "add {b}, {bstep}",
            "dec {k}",
            "jnz 3b",
            "tilestored [{c} + {cs}*1], tmm0",
            "tilestored [{c} + {cs}*1 + 64], tmm1",
            "tilestored [{c1} + {cs}*1], tmm2",
            "tilestored [{c1} + {cs}*1 + 64], tmm3",
            load = in(reg) load as usize,
            c = in(reg) c,
            c1 = in(reg) c.byte_add(16 * c_stride),
            cs = in(reg) c_stride,
            a = inout(reg) a => _,
            a1 = inout(reg) a.byte_add(16 * a_stride) => _,
            as_ = in(reg) a_stride,
            b = inout(reg) b => _,
            bs = in(reg) b_stride,
            bstep = in(reg) 16 * b_stride,
            k = inout(reg) ksteps => _,
            out("tmm0") _, out("tmm1") _, out("tmm2") _, out("tmm3") _,
            out("tmm4") _, out("tmm5") _, out("tmm6") _, out("tmm7") _,
            options(nostack),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn bf16_rounding_is_nearest_even() {
        assert_eq!(to_bf16(1.0), 0x3f80);
        // 1 + 2⁻⁸ is a tie between 1 and 1 + 2⁻⁷: even (1.0) wins; a hair above rounds up.
        assert_eq!(to_bf16(1.0 + 2f32.powi(-8)), 0x3f80);
        assert_eq!(to_bf16(f32::from_bits(0x3f80_8001)), 0x3f81);
        assert_eq!(to_bf16(1.0 + 3.0 * 2f32.powi(-8)), 0x3f82);
        assert_eq!(to_bf16(f32::MAX), 0x7f80);
        assert_eq!(to_bf16(f32::from_bits(0x7f80_0001)), 0x7fc0);
        assert_eq!(from_bf16(to_bf16(-2.5)), -2.5);
    }

    /// Every shape class of the networks (1 to 10 000 rows, widths 2–400, K tails) and every
    /// transposition against an f64 definition, within the stated bound of every entry.
    #[test]
    fn kernel_matches_the_definition_within_the_bf16_bound() {
        if !available() {
            eprintln!("skipped: {}", status().as_ref().unwrap_err());
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let shapes = [
            (1, 300, 32),
            (100, 300, 300),
            (100, 300, 8),
            (300, 300, 100),
            (32, 32, 32),
            (33, 47, 65),
            (7, 2, 400),
            (100, 400, 338),
            (2500, 300, 300),
            (10_000, 8, 300),
            (16, 17, 3),
        ];
        for (m, n, k) in shapes {
            for (ta, tb) in [(false, false), (false, true), (true, false), (true, true)] {
                let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-2.0..2.0)).collect();
                let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let at = |i: usize, l: usize| if ta { a[l * m + i] } else { a[i * k + l] } as f64;
                let bt = |l: usize, j: usize| if tb { b[j * k + l] } else { b[l * n + j] } as f64;
                for acc in [false, true] {
                    if m * n * k > 5_000_000 && (ta || tb || acc) {
                        continue;
                    }
                    let init: Vec<f32> = (0..m * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    let mut dst = init.clone();
                    matmul(m, n, k, &a, ta, &b, tb, &mut dst, acc);
                    let step = if m * n > 100_000 { 97 } else { 1 };
                    for idx in (0..m * n).step_by(step) {
                        let (i, j) = (idx / n, idx % n);
                        let (mut want, mut abs) = (if acc { init[idx] as f64 } else { 0.0 }, 0.0);
                        for l in 0..k {
                            want += at(i, l) * bt(l, j);
                            abs += (at(i, l) * bt(l, j)).abs();
                        }
                        let err = (dst[idx] as f64 - want).abs();
                        let bound = error_bound(k, abs) + 1e-6 * want.abs();
                        assert!(
                            err <= bound,
                            "{m}×{n}×{k} ta {ta} tb {tb} acc {acc}: [{i},{j}] {} vs {want} (err {err:.3e} > {bound:.3e})",
                            dst[idx]
                        );
                    }
                }
            }
        }
    }

    /// Exact where the inputs are bf16 already and the sums are exact in f32 (small integers).
    #[test]
    fn exact_on_bf16_representable_integers() {
        if !available() {
            return;
        }
        let (m, n, k) = (45, 70, 100);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-8i32..8) as f32).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-8i32..8) as f32).collect();
        let mut dst = vec![0.0; m * n];
        matmul(m, n, k, &a, false, &b, false, &mut dst, false);
        for i in 0..m {
            for j in 0..n {
                let want: f32 = (0..k).map(|l| a[i * k + l] * b[l * n + j]).sum();
                assert_eq!(dst[i * n + j], want, "[{i},{j}]");
            }
        }
    }

    /// Row i of C depends on row i of A only: chunking a batch gives the same bits.
    #[test]
    fn rows_do_not_depend_on_the_batch_they_come_in() {
        if !available() {
            return;
        }
        let (m, n, k) = (77, 300, 300);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let a: Vec<f32> = (0..m * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut whole = vec![0.0; m * n];
        matmul(m, n, k, &a, false, &b, false, &mut whole, false);
        let mut parts = vec![0.0; m * n];
        for (start, len) in [(0, 5), (5, 40), (45, 32)] {
            matmul(len, n, k, &a[start * k..], false, &b, false, &mut parts[start * n..], false);
        }
        assert!(whole.iter().zip(&parts).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    /// Weights packed once and kept for a scope give the bits of packing them per multiply, and
    /// the scope's end forgets them.
    #[test]
    fn kept_weights_give_the_same_bits() {
        if !available() {
            return;
        }
        let (n, k) = (300, 300);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let w: Vec<f32> = (0..k * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let x: Vec<f32> = (0..120 * k).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut plain = vec![0.0; 120 * n];
        for c in 0..3 {
            matmul(40, n, k, &x[c * 40 * k..], false, &w, false, &mut plain[c * 40 * n..], false);
        }
        let mut kept = vec![0.0; 120 * n];
        reusing_packed_weights(|| {
            for c in 0..3 {
                matmul(40, n, k, &x[c * 40 * k..], false, &w, false, &mut kept[c * 40 * n..], false);
            }
            assert_eq!(KEPT.with(|k| k.borrow().as_ref().map(|l| l.len())), Some(1), "packed once");
        });
        assert!(KEPT.with(|k| k.borrow().is_none()));
        assert!(plain.iter().zip(&kept).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
