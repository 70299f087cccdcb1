use super::*;
use rand::Rng;

fn hierarchy(mdp: &Mdp, f: Vec<Vec<f64>>, c: usize, gamma: f64) -> BoundReport {
    let goals = goals_of(&f);
    Hierarchy { mdp, c, gamma, f, goals, distance: Distance::L2 }.check().unwrap()
}

/// A corridor: V* of a cell d steps from the goal is γ^{d−1}/(1−γ), the goal's own 1/(1−γ).
#[test]
fn optimal_values_of_a_corridor() {
    let mdp = Mdp::grid("######\n#G...#\n######").unwrap();
    let v = mdp.optimal_values(0.9);
    for (s, (x, _)) in mdp.xy.iter().enumerate() {
        let d = (*x as i32) - 1;
        let want = if d == 0 { 10.0 } else { 0.9f64.powi(d - 1) / 0.1 };
        assert!((v[s] - want).abs() < 1e-9, "cell {x}: {} vs {want}", v[s]);
    }
}

/// With c = 1 and a one-to-one f, a goal names each next state: the hierarchy can follow any
/// policy, ε = 0 and SubOpt = 0. A constant f leaves one fixed low-level policy: ε > 0, SubOpt > 0,
/// and the bound holds.
#[test]
fn one_to_one_f_with_c_1_is_exact_and_a_constant_f_is_not() {
    let mdp = Mdp::grid(MAZE).unwrap();
    let r = hierarchy(&mdp, representation("xy", &mdp, 0).unwrap(), 1, 0.9);
    assert!(r.subopt.abs() < 1e-9 && r.eps_tv == 0.0, "{r:?}");
    let r = hierarchy(&mdp, representation("constant", &mdp, 0).unwrap(), 3, 0.9);
    assert!(r.subopt > 1.0 && r.eps_tv > 0.5, "{r:?}");
    assert!(r.subopt <= r.c_const * r.eps_tv, "{r:?}");
    // C at c = 1 is 2γ/(1−γ)² R_max (the paper's special case).
    let r1 = hierarchy(&mdp, representation("constant", &mdp, 0).unwrap(), 1, 0.9);
    assert!((r1.c_const - 2.0 * 0.9 / 0.01).abs() < 1e-9, "{}", r1.c_const);
}

/// The theorem on random grid worlds, random f and several c and γ: SubOpt ≤ C·ε (TV) on
/// every instance.
#[test]
fn the_bound_holds_on_random_grid_worlds() {
    let mut rng = goalspace_core::rng_stream(7, 0);
    let mut tight = 0usize;
    for case in 0..200 {
        let map = random_map(&mut rng);
        let mdp = Mdp::grid(&map).unwrap();
        let name = REPRESENTATIONS[case % REPRESENTATIONS.len()];
        let f = representation(name, &mdp, case as u64).unwrap();
        let (c, gamma) = (1 + case % 3, [0.5, 0.8, 0.95][case % 3]);
        let r = hierarchy(&mdp, f, c, gamma);
        assert!(r.subopt >= -1e-9, "case {case}: V^hier above V*: {r:?}");
        assert!(
            r.subopt <= r.c_const * r.eps_tv + 1e-9,
            "case {case} ({name}, c {c}, γ {gamma}):\n{map}{r:?}"
        );
        // π*'s segments are among the sequences, so ε* ≤ ε, and the proof's bound holds too,
        // for the worst optimal Ψ and for the other two tie-breaks, each with its own ε*.
        assert!(r.eps_opt <= r.eps_tv + 1e-12 && r.holds(), "case {case}:\n{map}{r:?}");
        assert!(r.holds_for_every_tie_break(), "case {case}:\n{map}{r:?}");
        // The worst optimal Ψ is no better than the others, the best no worse.
        for t in [&r.best, &r.uniform] {
            assert!(
                t.subopt <= r.subopt + 1e-9 && r.best.subopt <= t.subopt + 1e-9,
                "case {case}:\n{map}{r:?}"
            );
        }
        assert!(r.eps_kl.is_finite() && r.eps_kl >= 0.0, "case {case}: {r:?}");
        tight += (r.subopt > 0.0) as usize;
    }
    assert!(tight > 40, "too few instances with SubOpt > 0 to test anything: {tight}");
}

/// The maze and its mirror images give the same SubOpt, for every tie-break, to every
/// representation the mirror maps onto itself: the hierarchy of the mirrored maze is the
/// original's with up and down (left and right) swapped, so only a tie-break that prefers one
/// direction (the lowest action, up) could tell them apart.
#[test]
fn a_maze_and_its_mirror_images_give_the_same_sub_optimality() {
    let top_bottom: String = MAZE.lines().rev().map(|l| format!("{l}\n")).collect();
    let left_right: String =
        MAZE.lines().map(|l| format!("{}\n", l.chars().rev().collect::<String>())).collect();
    let maze = Mdp::grid(MAZE).unwrap();
    for (mirror, names) in
        [(&top_bottom, &["xy", "x_only", "constant"][..]), (&left_right, &["xy", "x_only", "constant"])]
    {
        let other = Mdp::grid(mirror).unwrap();
        for name in names {
            for c in 1..=3 {
                let a = hierarchy(&maze, representation(name, &maze, 0).unwrap(), c, 0.9);
                let b = hierarchy(&other, representation(name, &other, 0).unwrap(), c, 0.9);
                for (what, x, y) in [
                    ("worst", a.subopt, b.subopt),
                    ("best", a.best.subopt, b.best.subopt),
                    ("uniform", a.uniform.subopt, b.uniform.subopt),
                    ("ε* worst", a.eps_opt, b.eps_opt),
                ] {
                    assert!((x - y).abs() < 1e-9, "{name} c {c} {what}: {x} against {y} on\n{mirror}");
                }
            }
        }
    }
    // f = x at c = 3: the worst optimal Ψ stands still once at the goal's x (staying ties
    // with moving up or down), so from the bottom corridor the hierarchy never reaches G;
    // the tie-break that prefers up is the luckiest one here, and the mirror of the issue's
    // report (G on the inner row of the bottom corridor) gives the same worst case.
    let r = hierarchy(&maze, representation("x_only", &maze, 0).unwrap(), 3, 0.9);
    assert!((r.subopt - 10.0).abs() < 1e-6 && r.best.subopt.abs() < 1e-9, "{r:?}");
    assert!(r.uniform.subopt > 1.0 && r.uniform.subopt < r.subopt, "{r:?}");
    let reported = Mdp::grid(
        "##########\n##########\n##......##\n##......##\n######..##\n######..##\n##G.....##\n##......##\n##########\n##########\n",
    )
    .unwrap();
    let m = hierarchy(&reported, representation("x_only", &reported, 0).unwrap(), 3, 0.9);
    assert!((m.subopt - r.subopt).abs() < 1e-9, "{m:?}");
}

/// A random 5 × 5 grid world with a quarter of its cells walls and one goal cell.
fn random_map(rng: &mut goalspace_core::Rng) -> String {
    let mut map = String::new();
    let goal = (rng.gen_range(0..5), rng.gen_range(0..5));
    for y in 0..5 {
        for x in 0..5 {
            map.push(if (x, y) == goal {
                'G'
            } else if rng.gen_bool(0.25) {
                '#'
            } else {
                '.'
            });
        }
        map.push('\n');
    }
    map
}

/// Slip makes every P(· | s, a) a distribution: the intended cell gets 1 − slip + slip/5.
#[test]
fn slip_spreads_each_move_over_the_five() {
    let mdp = Mdp::grid_slip("#####\n#G..#\n#####", 0.25).unwrap();
    for d in &mdp.trans {
        assert!((d.iter().map(|(_, p)| p).sum::<f64>() - 1.0).abs() < 1e-12, "{d:?}");
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "{d:?}");
    }
    // The middle cell (x = 2) moving right: 0.75 + 0.05 right, 0.05 left, 0.15 stays
    // (up, down into walls, and stay).
    let s = mdp.xy.iter().position(|p| *p == (2.0, 1.0)).unwrap();
    let (left, right) = (s - 1, s + 1);
    let d = &mdp.trans[s * mdp.m + 3];
    let p = |t: usize| d.iter().find(|(x, _)| *x == t).map_or(0.0, |(_, p)| *p);
    assert!((p(right) - 0.8).abs() < 1e-12 && (p(left) - 0.05).abs() < 1e-12 && (p(s) - 0.15).abs() < 1e-12);
    assert!((mdp.reward[s * mdp.m + 2] - 0.8).abs() < 1e-12, "moving left onto G pays 0.8 on average");
    assert!(Mdp::grid_slip(MAZE, 1.5).err().unwrap().to_string().contains("[0, 1]"));
}

/// With slip 1 no action matters: every policy reaches the same distributions, so ε = ε* = 0
/// and the hierarchy loses nothing, whatever f is.
#[test]
fn with_slip_1_every_policy_is_the_same() {
    let mdp = Mdp::grid_slip(MAZE, 1.0).unwrap();
    for name in ["xy", "constant"] {
        let r = hierarchy(&mdp, representation(name, &mdp, 0).unwrap(), 3, 0.9);
        assert!(r.subopt.abs() < 1e-9 && r.eps_tv < 1e-12 && r.eps_opt < 1e-12, "{name}: {r:?}");
    }
}

/// The theorem on random slippery grid worlds: SubOpt ≤ C·ε* on every instance, where ε* is
/// the weighted TV at π*'s c-step segments. Rewards are paid on arrival and lie in [0, R_max],
/// so the proof's telescoping gives SubOpt ≤ R_max·W̄·ε*/(1−γ^c), which C·ε* covers for γ ≥ ½;
/// that tighter form is checked too.
#[test]
fn the_proofs_bound_holds_on_random_slippery_grid_worlds() {
    let mut rng = goalspace_core::rng_stream(11, 0);
    let mut tight = 0usize;
    for case in 0..200 {
        let map = random_map(&mut rng);
        let slip = [0.1, 0.3, 0.7][case % 3];
        let mdp = Mdp::grid_slip(&map, slip).unwrap();
        let name = REPRESENTATIONS[case % REPRESENTATIONS.len()];
        let f = representation(name, &mdp, case as u64).unwrap();
        let (c, gamma) = (1 + (case / 3) % 3, [0.5, 0.8, 0.95][(case / 9) % 3]);
        let r = hierarchy(&mdp, f, c, gamma);
        let why = || format!("case {case} ({name}, slip {slip}, c {c}, γ {gamma}):\n{map}{r:?}");
        assert!(r.subopt >= -1e-9, "V^hier above V*: {}", why());
        assert!(r.holds(), "{}", why());
        let proof = mdp.r_max() * r.w_bar * r.eps_opt / (1.0 - gamma.powi(c as i32));
        assert!(r.subopt <= proof + 1e-9, "{proof}: {}", why());
        assert!(r.eps_kl.is_finite() && r.eps_kl >= 0.0, "{}", why());
        tight += (r.subopt > 1e-6) as usize;
    }
    assert!(tight > 60, "too few instances with SubOpt > 0 to test anything: {tight}");
}

/// On the maze the oracle's ε is the smallest: the shuffled f (one to one, so every state is
/// still a goal and SubOpt stays 0 at c = 3) leaves more c-step behaviour out of reach of any
/// goal; at c = 5 aliasing y costs value (SubOpt of x alone > 0) and a constant f the most.
#[test]
fn the_oracle_has_the_smallest_epsilon_and_aliasing_costs_value_on_the_maze() {
    let mdp = Mdp::grid(MAZE).unwrap();
    assert_eq!(mdp.n, 28);
    let s = |name: &str, c: usize| hierarchy(&mdp, representation(name, &mdp, 1).unwrap(), c, 0.9);
    let (xy, shuffled) = (s("xy", 3), s("shuffled", 3));
    assert!(xy.subopt.abs() < 1e-9 && shuffled.subopt.abs() < 1e-9, "{xy:?}\n{shuffled:?}");
    assert!(xy.eps_tv < shuffled.eps_tv && xy.eps_kl < shuffled.eps_kl, "{xy:?}\n{shuffled:?}");
    let (xy, x_only, constant) = (s("xy", 5), s("x_only", 5), s("constant", 5));
    // The worst optimal Ψ of f = x is as bad as a constant f's (both can stand still below
    // the goal forever); with the tied actions mixed uniformly, aliasing y costs less than
    // aliasing everything.
    assert!(
        xy.subopt.abs() < 1e-9 && x_only.subopt > 0.5 && constant.subopt >= x_only.subopt - 1e-9,
        "{x_only:?}"
    );
    assert!(constant.uniform.subopt > x_only.uniform.subopt + 1.0, "{x_only:?}\n{constant:?}");
    for r in [&xy, &x_only, &constant] {
        assert!(r.subopt <= r.c_const * r.eps_tv, "{r:?}");
    }
}

/// The paper's learner through the learner contract: untrained, its f aliases the maze
/// (positive SubOpt, ε near 1); trained on random c-step segments of the grid it reaches the
/// oracle's ε and brings the KL claim's ε below the untrained f's.
#[test]
fn norl_trained_on_the_grid_reaches_the_oracles_epsilon() {
    let (reg, mdp) = (crate::registry(), Mdp::grid(MAZE).unwrap());
    let check = |f: Vec<Vec<f64>>| {
        let goals = goals_of(&f);
        Hierarchy { mdp: &mdp, c: 3, gamma: 0.9, f, goals, distance: Distance::Huber(0.1) }.check().unwrap()
    };
    let before = check(
        learned(
            &reg,
            "norl",
            serde_json::json!({}),
            &mdp,
            3,
            GridTraining { updates: 0, batch: 100, seed: 0 },
        )
        .unwrap(),
    );
    let after = check(
        learned(
            &reg,
            "norl",
            serde_json::json!({}),
            &mdp,
            3,
            GridTraining { updates: 3000, batch: 100, seed: 0 },
        )
        .unwrap(),
    );
    let oracle = check(representation("xy", &mdp, 0).unwrap());
    assert!(before.subopt > 0.1 && before.eps_tv > 0.5, "{before:?}");
    assert!(after.subopt.abs() < 1e-9 && (after.eps_tv - oracle.eps_tv).abs() < 1e-9, "{after:?}");
    assert!(after.eps_kl < before.eps_kl - 1.0, "{} vs {}", after.eps_kl, before.eps_kl);
    assert!(
        learned(&reg, "e2e", serde_json::json!({}), &mdp, 3, GridTraining { updates: 1, batch: 10, seed: 0 })
            .err()
            .unwrap()
            .to_string()
            .contains("meta critic")
    );
}

/// The maze's corridor walk: from the closed end of the bottom corridor to the goal, one cell
/// a step.
#[test]
fn the_optimal_path_walks_the_corridor_to_the_goal() {
    let mdp = Mdp::grid(MAZE).unwrap();
    let path = mdp.optimal_path(0.9);
    let (first, last) = (mdp.xy[path[0]], mdp.xy[*path.last().unwrap()]);
    assert_eq!(last, (2.0, 7.0), "ends on the goal cell: {path:?}");
    assert_eq!(first.0, 2.0, "starts at the bottom corridor's closed end: {first:?}");
    for w in path.windows(2) {
        let (a, b) = (mdp.xy[w[0]], mdp.xy[w[1]]);
        assert_eq!((a.0 - b.0).abs() + (a.1 - b.1).abs(), 1.0, "one cell a step: {a:?} → {b:?}");
    }
}

#[test]
fn bad_maps_and_names_say_what_is_allowed() {
    assert!(Mdp::grid("#x#").err().unwrap().to_string().contains("`x` is not a cell"));
    assert!(Mdp::grid("#..#").err().unwrap().to_string().contains("no goal cell"));
    let mdp = Mdp::grid(MAZE).unwrap();
    assert!(representation("vae", &mdp, 0).err().unwrap().to_string().contains("xy, x_only"));
}
