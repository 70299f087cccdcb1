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
