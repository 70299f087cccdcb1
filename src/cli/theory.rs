//! `theory`: the paper's bound, exactly, on grid worlds.

#[allow(unused_imports)]
use super::*;

/// `goalspace theory`: a row per meta period and representation, the bound checked on each.
pub(crate) fn theory_cmd(reg: &Registry, a: TheoryArgs) -> Done {
    use crate::tools::theory;
    let usage = |e: anyhow::Error| Failure::Usage(e);
    let (text, label) = match &a.map {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| usage(anyhow::anyhow!("{}: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (theory::MAZE.to_string(), "the ⊃ maze".to_string()),
    };
    let mdp = theory::Mdp::grid_slip(&text, a.slip).map_err(|e| usage(anyhow::anyhow!("{label}: {e}")))?;
    let distance = match a.distance.as_str() {
        "l2" => theory::Distance::L2,
        "huber" if a.kappa > 0.0 => theory::Distance::Huber(a.kappa),
        "huber" => return Err(usage(anyhow::anyhow!("--kappa must be positive, not {}", a.kappa))),
        other => return Err(usage(anyhow::anyhow!("--distance `{other}`: l2 or huber"))),
    };
    let learners = reg.names(goalspace_core::registry::Kind::Representation);
    let names: Vec<String> = if a.representation.is_empty() {
        theory::REPRESENTATIONS.iter().map(|s| s.to_string()).collect()
    } else {
        a.representation.clone()
    };
    if let Some(bad) = names
        .iter()
        .find(|n| !theory::REPRESENTATIONS.contains(&n.as_str()) && !learners.contains(&n.as_str()))
    {
        return Err(usage(anyhow::anyhow!(
            "unknown representation `{bad}`; `theory` knows {} and the registered learners ({})",
            theory::REPRESENTATIONS.join(", "),
            learners.join(", ")
        )));
    }
    if !a.json {
        println!(
            "{label}: {} states, {} actions, slip {}, R_max {}, γ = {}, D = {distance:?}; goals: every state's f(s)",
            mdp.n,
            mdp.m,
            a.slip,
            mdp.r_max(),
            a.gamma
        );
        println!(
            "{:<12} {:>3} {:>10} {:>8} {:>8} {:>10} {:>12} {:>6} {:>12} {:>12} {:>8}",
            "f",
            "c",
            "SubOpt",
            "ε (TV)",
            "ε*",
            "C",
            "bound C·ε*",
            "holds",
            "SubOpt best",
            "SubOpt unif",
            "ε (KL)"
        );
    }
    let mut rows = Vec::new();
    for &c in &a.c {
        for name in &names {
            let f = if theory::REPRESENTATIONS.contains(&name.as_str()) {
                theory::representation(name, &mdp, a.seed).map_err(usage)?
            } else {
                let settings = crate::tools::bench::settings(
                    reg,
                    goalspace_core::registry::Kind::Representation,
                    name,
                    "--repr-set",
                    &a.repr_set,
                )
                .map_err(usage)?;
                let t = theory::GridTraining { updates: a.updates, batch: a.batch, seed: a.seed };
                theory::learned(reg, name, settings, &mdp, c, t)?
            };
            if let Some(dir) = &a.plot {
                std::fs::create_dir_all(dir).map_err(|e| usage(anyhow::anyhow!("{}: {e}", dir.display())))?;
                let png = dir.join(format!("{name}-c{c}.png"));
                if f[0].len() == 2 {
                    let walk = mdp.optimal_path(a.gamma);
                    let traj = crate::train::figure::Trajectory {
                        xy: walk.iter().map(|&s| (mdp.xy[s].0 as f32, mdp.xy[s].1 as f32)).collect(),
                        emb: walk.iter().map(|&s| (f[s][0] as f32, f[s][1] as f32)).collect(),
                    };
                    crate::train::figure::embedding_png(&png, None, &[traj])?;
                    if !a.json {
                        println!("wrote {}", png.display());
                    }
                } else {
                    eprintln!("no plot of {name}: its f is {}-D", f[0].len());
                }
            }
            let goals = theory::goals_of(&f);
            let r = theory::Hierarchy { mdp: &mdp, c, gamma: a.gamma, f, goals, distance }
                .check()
                .map_err(usage)?;
            let (bound, holds) = (r.bound(), r.holds());
            if a.json {
                let case = |t: &theory::TieCase| {
                    serde_json::json!({
                        "subopt": t.subopt.max(0.0), "eps_tv": t.eps_tv, "eps_opt": t.eps_opt,
                        "bound": r.c_const * t.eps_opt, "holds": t.subopt <= r.c_const * t.eps_opt + 1e-9,
                        "v_hier": t.v_hier,
                    })
                };
                rows.push(serde_json::json!({
                    "representation": name, "c": c, "tie_break": "worst", "subopt": r.subopt.max(0.0),
                    "eps_tv": r.eps_tv, "eps_opt": r.eps_opt, "c_const": r.c_const, "w_bar": r.w_bar,
                    "bound": bound, "holds": holds, "eps_kl": r.eps_kl, "v_star": r.v_star, "v_hier": r.v_hier,
                    "best": case(&r.best), "uniform": case(&r.uniform),
                }));
                continue;
            }
            println!(
                "{name:<12} {c:>3} {:>10.4} {:>8.4} {:>8.4} {:>10.4} {bound:>12.4} {:>6} {:>12.4} {:>12.4} {:>8.4}",
                r.subopt.max(0.0),
                r.eps_tv,
                r.eps_opt,
                r.c_const,
                if holds { "yes" } else { "NO" },
                r.best.subopt.max(0.0),
                r.uniform.subopt.max(0.0),
                r.eps_kl
            );
        }
    }
    if a.json {
        let out = serde_json::json!({
            "map": label, "states": mdp.n, "actions": mdp.m, "slip": a.slip, "r_max": mdp.r_max(), "gamma": a.gamma,
            "distance": format!("{distance:?}"), "xy": mdp.xy, "rows": rows,
        });
        println!("{}", serde_json::to_string_pretty(&out).map_err(anyhow::Error::from)?);
    } else {
        println!("C = 2γ/(1−γ^c)·R_max·W̄, W̄ = Σ_k γ^(k−1) w_k (w_k = 1 for k < c, w_c = 1/(1−γ))");
        println!(
            "ε (TV): sup over states and c-step action sequences; ε*: at the optimal policy's c-step segments, \
             the ε the theorem's proof uses (holds: SubOpt ≤ C·ε*)"
        );
        println!(
            "SubOpt, ε, ε*, holds: for the worst optimal low level Ψ (among actions that tie for the low-level \
             objective, those that minimise the hierarchy's value: exact, by max-min value iteration); SubOpt \
             best: the luckiest tie-break; SubOpt unif: every tied action with equal probability"
        );
    }
    Ok(())
}
