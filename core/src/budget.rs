//! Sizes refused before anything is allocated. A setting that would make the process allocate
//! more than the machine has (a width of 429 496 729 600, a replay of 10¹² rows) is a
//! configuration error naming the key, not an abort.
//!
//! Every plugin's settings pass [`check_settings`] (the registry calls it after the plugin's own
//! `validate`), which reads the conventions goalspace's settings follow: a list named `hidden` or
//! `*_hidden` holds layer widths; an integer named `*_size`, `*batch*`, `*candidates` or `*_len`
//! counts rows held in memory (an episode's steps are kept for figures and traces); `*_dim` and
//! `meta_period` (a segment holds c + 1 observations) are widths; every other integer is a count
//! or a period. A plugin that
//! allocates from other settings checks them itself with [`fits`] (HIRO's replay buffers do, with
//! their exact row size, when it is built).

use serde_json::Value;

/// The widest layer (or goal) a setting may ask for.
pub const MAX_WIDTH: u64 = 1 << 16;
/// The largest count of anything (steps, periods, episodes): 2⁴⁰ ≈ 1.1·10¹².
pub const MAX_COUNT: u64 = 1 << 40;
/// Bytes per row that a `*_size` or batch setting costs at the least (a row of a few dozen f32).
const MIN_ROW_BYTES: u128 = 64;
/// Copies of an MLP's weights a learner keeps: parameters, gradients, two Adam moments, a target.
const MLP_COPIES: u128 = 5;

/// Memory this process may count on: MemAvailable of /proc/meminfo, or 1 TiB where that is not
/// readable (another OS): the caps above still hold.
pub fn available_bytes() -> u128 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find_map(|l| l.strip_prefix("MemAvailable:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u128>().ok())
        })
        .map_or(1 << 40, |kb| kb * 1024)
}

fn gb(b: u128) -> String {
    format!("{:.1} GB", b as f64 / 1e9)
}

/// `None` if `bytes` fit in the memory available, else the message naming both numbers.
pub fn fits(bytes: u128, what: &str) -> Option<String> {
    let have = available_bytes();
    (bytes > have)
        .then(|| format!("{what} needs {} of memory; this machine has {} available", gb(bytes), gb(have)))
}

/// The problems of one plugin section's resolved settings (key, message), by the conventions
/// above.
pub fn check_settings(settings: &Value) -> Vec<(String, String)> {
    let Some(obj) = settings.as_object() else { return Vec::new() };
    let mut problems = Vec::new();
    for (k, v) in obj {
        if k == "seed" || k.ends_with("_seed") {
            continue;
        }
        if let Some(widths) = v.as_array().filter(|_| k == "hidden" || k.ends_with("_hidden")) {
            let w: Vec<u64> = widths.iter().filter_map(Value::as_u64).collect();
            if let Some(bad) = w.iter().find(|x| **x > MAX_WIDTH) {
                problems
                    .push((k.clone(), format!("a layer of {bad} units is over the limit of {MAX_WIDTH}")));
                continue;
            }
            // The weights between consecutive hidden layers (the input and output widths come
            // from the env: the plugin's build adds them).
            let params: u128 = w.windows(2).map(|p| p[0] as u128 * p[1] as u128).sum();
            if let Some(m) = fits(params * 4 * MLP_COPIES, &format!("a network with hidden layers {w:?}")) {
                problems.push((k.clone(), m));
            }
            continue;
        }
        let Some(n) = v.as_u64() else { continue };
        if (k.ends_with("_dim") || k == "meta_period") && n > MAX_WIDTH {
            problems.push((k.clone(), format!("{n} is over the limit of {MAX_WIDTH} dimensions")));
        } else if k.ends_with("_size")
            || k.contains("batch")
            || k.ends_with("candidates")
            || k.ends_with("_len")
        {
            if let Some(m) = fits(
                n as u128 * MIN_ROW_BYTES,
                &format!("{k} = {n} (at {MIN_ROW_BYTES} bytes a row at least)"),
            ) {
                problems.push((k.clone(), m));
            }
        } else if n > MAX_COUNT {
            problems.push((
                k.clone(),
                format!("{n} is over the limit of {MAX_COUNT} (2^40) for any count or period"),
            ));
        }
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absurd_sizes_are_named_and_sane_ones_pass() {
        let ok = serde_json::json!({"hidden": [300, 300], "batch_size": 100, "buffer_size": 1_000_000,
            "meta_period": 10, "goal_dim": 2, "seed": u64::MAX});
        assert!(check_settings(&ok).is_empty(), "{:?}", check_settings(&ok));
        let bad = serde_json::json!({"hidden": [100, 429_496_729_600u64], "f_hidden": [60_000, 60_000, 60_000],
            "buffer_size": 1u64 << 50, "goal_dim": 1u64 << 20, "episode_len": 1u64 << 50});
        let p = check_settings(&bad);
        let keys: Vec<&str> = p.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, ["hidden", "f_hidden", "buffer_size", "goal_dim", "episode_len"], "{p:?}");
        assert!(p[1].1.contains("GB of memory") && p[1].1.contains("available"), "{p:?}");
    }
}
