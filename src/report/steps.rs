//! Step counts as people write them (1M, 2.5M, 600k).

#[allow(unused_imports)]
use super::*;

/// Steps as the figure and tables write them: 600k, 1M, 2.5M.
pub fn fmt_steps(step: u64) -> String {
    if step >= 1_000_000 {
        let m = format!("{:.2}", step as f64 / 1e6);
        format!("{}M", m.trim_end_matches('0').trim_end_matches('.'))
    } else if step >= 1_000 {
        let k = format!("{:.1}", step as f64 / 1e3);
        format!("{}k", k.trim_end_matches('0').trim_end_matches('.'))
    } else {
        step.to_string()
    }
}

/// `1M,2M,3M`, `500k` or plain numbers: the steps of `--at`.
pub fn parse_steps(text: &str) -> Result<Vec<u64>, String> {
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (num, mult) = match part.as_bytes().last() {
            Some(b'M' | b'm') => (&part[..part.len() - 1], 1e6),
            Some(b'k' | b'K') => (&part[..part.len() - 1], 1e3),
            _ => (part, 1.0),
        };
        let v: f64 =
            num.parse().map_err(|_| format!("`{part}` is not a step count (e.g. 1M, 500k, 250000)"))?;
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("`{part}`: a step count is positive"));
        }
        out.push((v * mult).round() as u64);
    }
    if out.is_empty() {
        return Err("no steps given (e.g. --at 1M,2M,3M)".into());
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// What one method's curve on a panel stands on: its seeds and how far each got, from the seed
/// count of every evaluation step: "3 seeds to 600k, 2 to 3M" (three seeds evaluated up to
/// 600k, two of them on to 3M); one seed says it has no band.
pub(crate) fn reach_label(points: &[(u64, u64)]) -> String {
    let mut pts = points.to_vec();
    pts.sort_unstable();
    let max_n = pts.iter().map(|p| p.1).max().unwrap_or(0);
    // For c seeds, the last step at least c seeds reached; equal reaches merge into the largest c.
    let mut groups: Vec<(u64, u64)> = Vec::new();
    for c in (1..=max_n).rev() {
        let reach = pts.iter().filter(|p| p.1 >= c).map(|p| p.0).max().unwrap_or(0);
        match groups.last() {
            Some(&(_, r)) if r == reach => {}
            _ => groups.push((c, reach)),
        }
    }
    let mut text = String::new();
    for (i, (c, reach)) in groups.iter().enumerate() {
        let seeds = if i > 0 {
            format!(", {c}")
        } else if *c == 1 {
            "1 seed".to_string()
        } else {
            format!("{c} seeds")
        };
        text += &format!("{seeds} to {}", fmt_steps(*reach));
    }
    match groups.as_slice() {
        [(1, _)] => text += " (no band)",
        [.., (_, before), (1, _)] => text += &format!(" (no band past {})", fmt_steps(*before)),
        _ => {}
    }
    text
}
