//! Commands on the plugins and worlds: `list`, `describe`, `render`, `bench-env`, `noise-probe`, `bench-kernels`, `bench`.

#[allow(unused_imports)]
use super::*;

pub(crate) fn cmd_list(reg: &Registry) -> Done {
    for (k, n, s) in reg.list() {
        println!("{}\t{n}\t{s}", k.section());
    }
    Ok(())
}

pub(crate) fn cmd_describe(reg: &Registry, c: DescribeCmd) -> Done {
    match c {
        DescribeCmd::Env { name, settings: true, .. } => describe_settings(reg, Kind::Env, &name),
        DescribeCmd::Agent { name } => describe_settings(reg, Kind::Agent, &name),
        DescribeCmd::Representation { name } => describe_settings(reg, Kind::Representation, &name),
        DescribeCmd::Env { name, set, .. } => {
            let env = world::build(reg, &name, &set).map_err(Failure::Usage)?;
            println!("{}", serde_json::to_string_pretty(&world::describe(env.as_ref())).unwrap_or_default());
            Ok(())
        }
    }
}

pub(crate) fn cmd_render(reg: &Registry, c: RenderCmd) -> Done {
    match c {
        RenderCmd::Env { name, out, steps, policy, seed, set, from } => {
            match &from {
                Some(run) => world::render_run(reg, run, &out, seed)?,
                None => world::build(reg, &name, &set)
                    .and_then(|mut env| world::render(env.as_mut(), &out, steps, &policy, seed))?,
            }
            println!("wrote {}", out.display());
            Ok(())
        }
    }
}

pub(crate) fn cmd_bench_env(reg: &Registry, a: BenchEnvArgs) -> Done {
    let BenchEnvArgs { envs, steps, json } = a;
    bench_env(reg, &envs, steps, json)
}

pub(crate) fn cmd_noise_probe(reg: &Registry, a: NoiseProbeArgs) -> Done {
    let NoiseProbeArgs { env, set, sd, trials, seed, json } = a;
    if trials == 0 || sd.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(Failure::Usage(anyhow::anyhow!(
            "--trials must be ≥ 1 and every --sd a finite number ≥ 0 (got {trials}, {sd:?})"
        )));
    }
    let mut e = world::build(reg, &env, &set).map_err(|e| Failure::Usage(e.context(env.clone())))?;
    let rows = world::noise_probe(e.as_mut(), &sd, trials, seed);
    if json {
        let rows: Vec<_> = rows
            .iter()
            .map(|(sd, d10, d100)| serde_json::json!({"sd": sd, "after_10": d10, "after_100": d100}))
            .collect();
        println!("{}", serde_json::json!({"env": env, "set": set, "trials": trials, "rows": rows}));
    } else {
        let sets: String = set.iter().map(|s| format!(" {s}")).collect();
        println!("{env}{sets}: mean ‖Δx,y‖ over {trials} episodes per sd");
        println!("{:>8} {:>14} {:>15}", "sd", "after 10 steps", "after 100 steps");
        for (sd, d10, d100) in rows {
            println!("{sd:>8} {d10:>14.4} {d100:>15.4}");
        }
    }
    Ok(())
}

pub(crate) fn cmd_bench_kernels(_reg: &Registry, a: BenchKernelsArgs) -> Done {
    let BenchKernelsArgs { json } = a;
    Ok(bench::kernels(json)?)
}

pub(crate) fn cmd_bench(reg: &Registry, a: BenchArgs) -> Done {
    let BenchArgs {
        steps,
        fill_replay,
        json,
        serial,
        agent,
        profile,
        representation,
        env,
        mut repr_set,
        mut agent_set,
        set,
    } = a;
    for raw in set {
        match raw.split_once('.') {
            Some(("agent", rest)) => agent_set.push(rest.to_string()),
            Some(("representation", rest)) => repr_set.push(rest.to_string()),
            _ => {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "--set {raw}: bench takes agent.KEY=VALUE or representation.KEY=VALUE (the env is --env)"
                )));
            }
        }
    }
    let args = bench::BenchArgs {
        steps,
        fill_replay,
        json,
        serial,
        agent: &agent,
        repr: &representation,
        env_name: &env,
        repr_sets: &repr_set,
        agent_sets: &agent_set,
        profile,
    };
    Ok(bench::run(reg, args)?)
}

/// Every setting of a plugin with its default and doc.
pub(crate) fn describe_settings(reg: &Registry, kind: Kind, name: &str) -> Done {
    print!("{}", crate::tools::describe::settings(reg, kind, name).map_err(Failure::Usage)?);
    Ok(())
}

/// Env steps/s per env, `name:key=value,…` setting env settings.
pub(crate) fn bench_env(reg: &Registry, envs: &[String], steps: usize, json: bool) -> Done {
    let mut rows = Vec::new();
    for spec in envs {
        let (name, sets) = match spec.split_once(':') {
            Some((n, s)) => (n, s.split(',').map(String::from).collect::<Vec<_>>()),
            None => (spec.as_str(), vec![]),
        };
        let mut env = world::build(reg, name, &sets).map_err(|e| Failure::Usage(e.context(spec.clone())))?;
        let sps = world::bench_env(env.as_mut(), steps, 0);
        if !json {
            println!("{spec:<40} {sps:>9.0} env steps/s  (obs {}-D, {steps} steps)", env.spec().obs_dim());
        }
        rows.push(serde_json::json!({"env": spec, "env_steps_per_s": sps, "steps": steps}));
    }
    if json {
        println!("{}", serde_json::Value::Array(rows));
    }
    Ok(())
}
