//! Synthetic run directories with a known answer, for the tests and for trying analyze.

#[allow(unused_imports)]
use super::*;

/// Synthetic finished runs (for the `analyze` benchmark): `runs` runs spread over 7 envs × 5
/// methods × seeds, each with `evals` evaluations of `goals` × `episodes` episodes whose success
/// probability rises with the step.
pub fn synth_runs(
    dir: &Path,
    runs: usize,
    evals: usize,
    goals: usize,
    episodes: usize,
) -> anyhow::Result<()> {
    use goalspace_analysis::{Column, ColumnData, write_table};
    use rand::{Rng, SeedableRng};
    let mut rng = goalspace_core::Rng::seed_from_u64(0);
    for i in 0..runs {
        let (env, method, seed) = (i % 7, (i / 7) % 5, i / 35);
        let d = dir.join(format!("synth/env{env}-m{method}/seed-{seed}"));
        std::fs::create_dir_all(&d)?;
        std::fs::write(
            d.join("config.toml"),
            format!(
                "[env]\nname = \"env{env}\"\nsuccess_rule = \"final\"\nsuccess_threshold = 5.0\n\
                 [representation]\nname = \"m{method}\"\n[train]\nseed = {seed}\n[output]\nvariant = \"default\"\n"
            ),
        )?;
        let n = evals * goals * episodes;
        let (mut step, mut goal, mut ep, mut succ, mut dist, mut ret) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for e in 0..evals {
            let p = (e as f64 / evals as f64) * (method as f64 + 1.0) / 5.0;
            for g in 0..goals {
                for k in 0..episodes {
                    step.push((e as u64 + 1) * 50_000);
                    goal.push(format!("goal{g}"));
                    ep.push(k as u64);
                    succ.push(rng.gen_bool(p.clamp(0.0, 1.0)));
                    dist.push(Some(rng.gen_range(0.0..20.0)));
                    ret.push(Some(-rng.gen_range(0.0..5000.0)));
                }
            }
        }
        write_table(
            &d.join("eval"),
            vec![
                Column::new("step", ColumnData::U64(step)),
                Column::new("eval_goal", ColumnData::Str(goal)),
                Column::new("episode", ColumnData::U64(ep)),
                Column::new("success", ColumnData::Bool(succ)),
                Column::new("final_distance", ColumnData::F64(dist)),
                Column::new("return", ColumnData::F64(ret)),
            ],
        )?;
        std::fs::write(d.join("done"), "")?;
    }
    Ok(())
}
