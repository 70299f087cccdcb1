//! `bench-kernels`: GFLOP/s of each matmul shape of the ant step, f32 against bf16.

#[allow(unused_imports)]
use super::*;

/// One matrix-multiply shape of the networks, as `core::nn::matmul` takes it.
pub(crate) struct Shape {
    pub(crate) what: &'static str,
    pub(crate) m: usize,
    pub(crate) n: usize,
    pub(crate) k: usize,
    pub(crate) ta: bool,
    pub(crate) tb: bool,
}

/// The shapes of the ant_maze + norl step (obs 30, action 8, goal 2, hidden 300-300, batch 100;
/// f 100-100, φ 400-300; relabelling chunks of 500 and the whole 10 000-row pass).
pub(crate) fn kernel_shapes() -> Vec<Shape> {
    let s = |what, m, n, k, ta, tb| Shape { what, m, n, k, ta, tb };
    vec![
        s("critic layer 1 forward x·W", 100, 300, 40, false, false),
        s("hidden forward x·W", 100, 300, 300, false, false),
        s("hidden input grad δ·Wᵀ", 100, 300, 300, false, true),
        s("hidden weight grad xᵀ·δ", 300, 300, 100, true, false),
        s("critic layer 1 weight grad", 40, 300, 100, true, false),
        s("φ layer 1 forward", 100, 400, 110, false, false),
        s("φ layer 2 forward", 100, 300, 400, false, false),
        s("φ layer 2 weight grad", 400, 300, 100, true, false),
        s("f hidden forward", 100, 100, 100, false, false),
        s("relabel chunk layer 1", 500, 300, 32, false, false),
        s("relabel chunk layer 2", 500, 300, 300, false, false),
        s("relabel chunk output layer", 500, 8, 300, false, false),
        s("relabel whole pass layer 2", 10_000, 300, 300, false, false),
    ]
}

/// GFLOP/s of each shape in f32 (the gemm path) and bf16 (AMX through `matmul_in`, or the
/// AVX512_BF16 kernel itself, so that its column shows where it pays), one thread.
pub fn kernels(json: bool) -> anyhow::Result<()> {
    use goalspace_core::nn::{Precision, matmul_in};
    let amx = goalspace_core::amx::status();
    let dp = goalspace_core::dpbf16::available() && amx.is_err();
    let path = Precision::Bf16.kernel_path();
    // The AMX peak at its measured clock: 1024 flop per cycle per core at 3.09 GHz
    // (`docs/amx.md` §6).
    let peak = 1024.0 * 3.09;
    let mut rows = Vec::new();
    for sh in kernel_shapes() {
        let (m, n, k) = (sh.m, sh.n, sh.k);
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 104_729) % 1000) as f32 / 500.0 - 1.0).collect();
        let mut dst = vec![0.0; m * n];
        let flop = 2.0 * (m * n * k) as f64;
        let mut time = |p: Precision| {
            let reps = ((2e9 / flop) as usize).clamp(3, 20_000);
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t0 = Instant::now();
                for _ in 0..reps {
                    if p == Precision::Bf16 && dp {
                        goalspace_core::dpbf16::matmul(m, n, k, &a, sh.ta, &b, sh.tb, &mut dst, false);
                    } else {
                        matmul_in(p, m, n, k, &a, sh.ta, &b, sh.tb, &mut dst, false);
                    }
                }
                best = best.min(t0.elapsed().as_secs_f64() / reps as f64);
            }
            best
        };
        let f32_s = time(Precision::F32);
        let bf16_s = (amx.is_ok() || dp).then(|| time(Precision::Bf16));
        rows.push((sh, f32_s, bf16_s, flop));
    }
    if json {
        let v: Vec<_> = rows
            .iter()
            .map(|(sh, f, b, flop)| {
                serde_json::json!({
                    "shape": sh.what, "m": sh.m, "n": sh.n, "k": sh.k, "ta": sh.ta, "tb": sh.tb,
                    "f32_us": f * 1e6, "f32_gflops": flop / f / 1e9,
                    "bf16_us": b.map(|b| b * 1e6), "bf16_gflops": b.map(|b| flop / b / 1e9),
                    "bf16_peak_fraction": b.filter(|_| amx.is_ok()).map(|b| flop / b / 1e9 / peak),
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "amx": amx.as_ref().err(), "bf16_path": path, "kernels": v })
            )?
        );
        return Ok(());
    }
    match amx {
        Ok(()) => println!("goalspace bench-kernels: one thread; AMX bf16 peak {peak:.0} GFLOP/s per core"),
        Err(_) if dp => {
            println!("goalspace bench-kernels: one thread; bf16 on AVX512_BF16 (VDPBF16PS, {path})")
        }
        Err(why) => println!("goalspace bench-kernels: one thread; no bf16 column: {why}"),
    }
    println!(
        "{:<30} {:>17} {:>9} {:>8} {:>9} {:>8} {:>6} {:>7}",
        "shape", "m×n×k", "f32 µs", "GFLOP/s", "bf16 µs", "GFLOP/s", "×f32", "% peak"
    );
    for (sh, f, b, flop) in &rows {
        let t = if sh.ta {
            "ᵀ"
        } else if sh.tb {
            "ᵗᵇ"
        } else {
            ""
        };
        let dims = format!("{}×{}×{}{t}", sh.m, sh.n, sh.k);
        match b {
            Some(b) => println!(
                "{:<30} {:>17} {:>9.1} {:>8.0} {:>9.1} {:>8.0} {:>6.2} {:>7}",
                sh.what,
                dims,
                f * 1e6,
                flop / f / 1e9,
                b * 1e6,
                flop / b / 1e9,
                f / b,
                if amx.is_ok() { format!("{:.1}%", 100.0 * flop / b / 1e9 / peak) } else { "—".into() }
            ),
            None => println!("{:<30} {:>17} {:>9.1} {:>8.0}", sh.what, dims, f * 1e6, flop / f / 1e9),
        }
    }
    Ok(())
}
