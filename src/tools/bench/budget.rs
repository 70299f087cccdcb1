//! The time budget: each part's share of the step, and what is left to the env and the rest.

#[allow(unused_imports)]
use super::*;

/// Per component, µs per agent step: total, forward, backward, Adam, Polyak, the rest (its
/// nested components excluded: relabelling is inside the meta update, its own row).
pub(crate) type BudgetRow = (String, f64, f64, f64, f64, f64, f64);

pub(crate) fn budget_table(
    wall: f64,
    rec: &[(&'static str, &'static str, f64, u64)],
    steps: u64,
) -> Vec<BudgetRow> {
    const OUTSIDE: &str = "(outside any scope)";
    let per = |s: f64| s / steps as f64 * 1e6;
    let get = |sc: &str, op: &str| rec.iter().filter(|r| r.0 == sc && r.1 == op).map(|r| r.2).sum::<f64>();
    let mut scopes: Vec<&str> = vec![];
    for r in rec {
        if !scopes.contains(&r.0) {
            scopes.push(r.0);
        }
    }
    let mut rows: Vec<BudgetRow> = scopes
        .iter()
        .map(|sc| {
            let total = if *sc == OUTSIDE { wall - get(OUTSIDE, "nested scopes") } else { get(sc, "total") };
            let (f, b, a, p) = (get(sc, "forward"), get(sc, "backward"), get(sc, "adam"), get(sc, "polyak"));
            let nested = if *sc == OUTSIDE { 0.0 } else { get(sc, "nested scopes") };
            let other = total - f - b - a - p - nested;
            let name = if *sc == OUTSIDE { "rest (episode starts, loop)" } else { sc };
            // (+ 0.0 turns the −0.0 of an empty sum into 0.0.)
            (
                name.to_string(),
                per(total) + 0.0,
                per(f) + 0.0,
                per(b) + 0.0,
                per(a) + 0.0,
                per(p) + 0.0,
                per(other) + 0.0,
            )
        })
        .collect();
    rows.push(("full step (wall)".into(), per(wall), 0.0, 0.0, 0.0, 0.0, 0.0));
    rows
}

pub(crate) fn print_budget(rows: &[BudgetRow], threads: usize) {
    if threads == 1 {
        println!("time budget, µs per agent step (profiled run, one thread):");
    } else {
        println!(
            "time budget, µs per agent step (profiled run; the helper thread's work shows as `other` of its component: --serial for a complete budget):"
        );
    }
    println!(
        "  {:<36} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}",
        "component", "total", "forward", "backward", "adam", "polyak", "other"
    );
    for (name, t, f, b, a, p, o) in rows {
        println!("  {name:<36} {t:>9.1} {f:>9.1} {b:>9.1} {a:>8.1} {p:>8.1} {o:>9.1}");
    }
}

/// Per component: MFLOP per agent step in its multiplies, the µs per step those multiplies take
/// when each shape is timed alone (the GEMM-bound limit of the component), and its total µs.
pub(crate) struct Roofline {
    pub(crate) rows: Vec<(String, f64, f64, f64)>,
    pub(crate) wall_us: f64,
}

/// The step's multiplies (`core::profile::take_matmuls`), each distinct shape timed alone on
/// this thread through the same `matmul_in` dispatch (best of 3, ≈ 20 ms each), summed per
/// component: what the step would cost if it were nothing but its matrix products at the rate
/// this machine reaches on each shape.
pub(crate) fn roofline(
    wall: f64,
    rec: &[(&'static str, &'static str, f64, u64)],
    mm: &[(&'static str, goalspace_core::profile::MatmulShape, u64)],
    steps: u64,
) -> Roofline {
    use goalspace_core::nn::{Precision, matmul_in};
    let mut alone: Vec<(goalspace_core::profile::MatmulShape, f64)> = Vec::new();
    for (_, sh, _) in mm {
        if alone.iter().any(|(s, _)| s == sh) {
            continue;
        }
        let (m, n, k, ta, tb, bf16) = *sh;
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 104_729) % 1000) as f32 / 500.0 - 1.0).collect();
        let mut dst = vec![0.0; m * n];
        let p = if bf16 { Precision::Bf16 } else { Precision::F32 };
        let reps = ((4e7 / (2.0 * (m * n * k).max(1) as f64)) as usize).clamp(3, 20_000);
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let t0 = Instant::now();
            for _ in 0..reps {
                matmul_in(p, m, n, k, &a, ta, &b, tb, &mut dst, false);
            }
            best = best.min(t0.elapsed().as_secs_f64() / reps as f64);
        }
        alone.push((*sh, best));
    }
    let per = |s: f64| s / steps as f64 * 1e6;
    let mut scopes: Vec<&str> = Vec::new();
    for (sc, _, _) in mm {
        if !scopes.contains(sc) {
            scopes.push(sc);
        }
    }
    let rows = scopes
        .iter()
        .map(|sc| {
            let (mut flop, mut secs) = (0.0, 0.0);
            for (_, sh, calls) in mm.iter().filter(|r| r.0 == *sc) {
                let (m, n, k, ..) = *sh;
                flop += 2.0 * (m * n * k) as f64 * *calls as f64;
                secs += alone.iter().find(|(s, _)| s == sh).map_or(0.0, |(_, t)| *t) * *calls as f64;
            }
            // The component's own time: a nested component (relabelling in the meta update) has its row.
            let sum = |op: &str| rec.iter().filter(|r| r.0 == *sc && r.1 == op).map(|r| r.2).sum::<f64>();
            let total = sum("total") - sum("nested scopes");
            let name = if *sc == "(outside any scope)" { "rest (episode starts, loop)" } else { sc };
            (name.to_string(), flop / steps as f64 / 1e6, per(secs), per(total))
        })
        .collect();
    Roofline { rows, wall_us: per(wall) }
}

pub(crate) fn print_roofline(r: &Roofline) {
    println!("roofline, per agent step (the step's matrix products, each shape timed alone on this thread):");
    println!(
        "  {:<36} {:>8} {:>12} {:>12} {:>10} {:>9}",
        "component", "MFLOP", "GEMM µs", "GFLOP/s", "own µs", "GEMM %"
    );
    let (mut flop, mut gemm) = (0.0, 0.0);
    for (name, mf, g, t) in &r.rows {
        flop += mf;
        gemm += g;
        let share = if *t > 0.0 { format!("{:.0}%", 100.0 * g / t) } else { "—".into() };
        println!("  {name:<36} {mf:>8.1} {g:>12.1} {:>12.0} {t:>10.1} {share:>9}", mf * 1e3 / g.max(1e-9));
    }
    println!(
        "  full step: {flop:.1} MFLOP; its products alone {gemm:.0} µs of the step's {:.0} µs: {:.0}% of the \
         GEMM-bound limit ({:.0} agent steps/s at that limit, {:.0} GFLOP/s over the whole step)",
        r.wall_us,
        100.0 * gemm / r.wall_us,
        1e6 / gemm.max(1e-9),
        flop * 1e3 / r.wall_us
    );
}
