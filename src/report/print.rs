//! The printed tables: the final and best step per method, the commits behind each group.

#[allow(unused_imports)]
use super::*;

/// The goal an env's table row and panel report: its headline goal, or every goal pooled
/// ("all") where the headline is unknown.
pub(crate) fn shown_goal<'a>(headline: &'a BTreeMap<String, String>, env: &str) -> &'a str {
    headline.get(env).map(String::as_str).unwrap_or("all")
}

/// The commits behind each group, with a warning where a group mixes several.
pub fn print_commits(commits: &BTreeMap<(String, String, String), std::collections::BTreeSet<String>>) {
    println!("commits per group:");
    for ((env, rep, var), cs) in commits {
        let list: Vec<&str> = cs.iter().map(String::as_str).collect();
        println!("  {env} / {rep} / {var}: {}", list.join(", "));
        if cs.len() > 1 {
            println!(
                "  warning: {env} / {rep} / {var} mixes {} commits; its numbers may not come from one code",
                cs.len()
            );
        }
    }
}

/// The rows of the printed table: per method, success at the env's headline goal at the final
/// step and at the step with the best median (summary.csv keeps every goal and "all"); `n` is
/// the seeds behind the row out of the group's (`2/3`: one seed has not got that far).
pub fn print_table(
    rows: &[Row],
    headline: &BTreeMap<String, String>,
    seeds: &BTreeMap<(String, String, String), usize>,
) {
    let mut by: BTreeMap<(String, String, String), Vec<&Row>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.eval_goal == shown_goal(headline, &r.env)) {
        by.entry((r.env.clone(), r.representation.clone(), r.variant.clone())).or_default().push(r);
    }
    println!(
        "{:<22} {:<14} {:<22} {:<12} {:>5} {:>9} {:>5} {:>7} {:>15} {:>6} {:>21}",
        "env",
        "representation",
        "variant",
        "goal",
        "at",
        "step",
        "n",
        "median",
        "[p30, p70]",
        "mean",
        "IQM [bootstrap]"
    );
    let mut any_few = false;
    for ((env, rep, var), rs) in by {
        let last = rs.iter().max_by_key(|r| r.step).unwrap();
        let best = rs.iter().max_by(|a, b| a.median.total_cmp(&b.median).then(b.step.cmp(&a.step))).unwrap();
        let of = seeds.get(&(env.clone(), rep.clone(), var.clone())).copied();
        for (at, r) in [("final", last), ("best", best)] {
            let n = match of {
                Some(all) if all as u64 != r.n => format!("{}/{all}", r.n),
                _ => r.n.to_string(),
            };
            let few = (r.n as usize) < small_n::MIN_N_FOR_BOOTSTRAP;
            any_few |= few;
            println!(
                "{env:<22} {rep:<14} {var:<22} {:<12} {at:>5} {:>9} {n:>5} {:>7.3} [{:>5.3}, {:>5.3}] {:>6.3} {:>5.3} [{:.3}, {:.3}]{}",
                r.eval_goal,
                r.step,
                r.median,
                r.p30,
                r.p70,
                r.mean,
                r.iqm,
                r.iqm_low,
                r.iqm_high,
                if few { "†" } else { "" }
            );
        }
    }
    if any_few {
        println!(
            "† fewer than 6 seeds: the IQM's bracket is its percentile bootstrap, which at this n spans about the \
             values' range and is not a 95% interval"
        );
    }
}
