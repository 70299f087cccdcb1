use super::*;

fn row(repr: &str, step: u64, n: u64) -> aggregate::Row {
    aggregate::Row {
        env: "ant_maze".into(),
        representation: repr.into(),
        variant: "default".into(),
        eval_goal: "(0,16)".into(),
        step,
        n,
        median: 0.0,
        p30: 0.0,
        p70: 0.0,
        mean: 0.0,
        iqm: 0.0,
        iqm_low: 0.0,
        iqm_high: 0.0,
    }
}

/// A panel widens to its longest legend entry: a hand-named variant's label is not cut off.
#[test]
fn a_long_legend_entry_widens_the_panel() {
    let d = std::env::temp_dir().join(format!("gs-legend-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let labels = BTreeMap::from([("ant_maze".to_string(), (String::new(), "final < 5".to_string()))]);
    let headline = BTreeMap::from([("ant_maze".to_string(), "(0,16)".to_string())]);
    let width = |variant: &str| {
        let mut rows = vec![row("norl", 100_000, 1), row("norl", 200_000, 1)];
        rows.iter_mut().for_each(|r| r.variant = variant.into());
        let path = d.join("f.png");
        draw(&path, &rows, &labels, &headline, &YAxis::success()).unwrap();
        let png = std::fs::read(&path).unwrap();
        u32::from_be_bytes(png[16..20].try_into().unwrap())
    };
    assert_eq!(width("default"), 520);
    let long = "velocity_decay_0.82_wrapped_heading_and_a_much_longer_name";
    let label = format!("norl ({long}): 1 seed to 200k (no band)");
    assert!(width(long) as f64 >= 6.5 * label.chars().count() as f64, "{label}");
    std::fs::remove_dir_all(&d).ok();
}

/// Two methods' runs of one hand-named variant pair: the method's own name leaves the label.
#[test]
fn a_variant_named_after_its_method_is_one_variant_of_both() {
    let l = variant_label;
    assert_eq!(l("norl_velocity_decay_0.82_wrapped_heading", "norl"), "velocity_decay_0.82_wrapped_heading");
    assert_eq!(l("xy_velocity_decay_0.82_wrapped_heading", "xy"), "velocity_decay_0.82_wrapped_heading");
    assert_eq!(
        l("env.name=point_maze,representation.name=norl,representation.variant=paper", "norl"),
        "representation.variant=paper"
    );
    assert_eq!(l("env.name=ant_maze,representation.name=xy", "xy"), "default");
    assert_eq!(l("norl", "norl"), "default");
    // Another method's name, or the name not followed by `_`, stays.
    assert_eq!(l("xy_wrapped", "norl"), "xy_wrapped");
    assert_eq!(l("norlish", "norl"), "norlish");
}

/// A curve's legend says how many seeds stand behind it and how far each got, from the
/// seed count at each evaluation step.
#[test]
fn legends_say_how_far_each_curves_seeds_got() {
    let pts = |v: &[(u64, u64)]| reach_label(v);
    assert_eq!(pts(&[(100_000, 2), (200_000, 2)]), "2 seeds to 200k");
    assert_eq!(pts(&[(100_000, 1), (500_000, 1)]), "1 seed to 500k (no band)");
    // Three seeds to 600k, two of them on to 3M (the campaign's xy group at session 4).
    let mut xy: Vec<(u64, u64)> = (1..=6).map(|i| (i * 100_000, 3)).collect();
    xy.extend((7..=30).map(|i| (i * 100_000, 2)));
    assert_eq!(pts(&xy), "3 seeds to 600k, 2 to 3M");
    assert_eq!(
        pts(&[(1_000_000, 3), (2_000_000, 2), (2_500_000, 1)]),
        "3 seeds to 1M, 2 to 2M, 1 to 2.5M (no band past 2M)"
    );
}

/// The milestone table takes each method's row at each step, counts the seeds that reached it
/// against the group's, and leaves a step nobody reached out unless asked for.
#[test]
fn milestones_take_each_methods_seeds_at_each_step() {
    let d = std::env::temp_dir().join(format!("gs-milestones-{}", std::process::id()));
    let mut rows = vec![row("xy", 1_000_000, 3), row("xy", 2_000_000, 2), row("norl", 1_000_000, 1)];
    rows[1].median = 0.5;
    let headline = BTreeMap::from([("ant_maze".to_string(), "(0,16)".to_string())]);
    let key = |r: &str| ("ant_maze".to_string(), r.to_string(), "default".to_string());
    let seeds = BTreeMap::from([(key("xy"), [0, 1, 2].into()), (key("norl"), [0].into())]);
    let commits = BTreeMap::from([(key("xy"), ["aaaa".to_string(), "bbbb".to_string()].into())]);
    // Headline evaluations: xy seed 0 peaks at 1.5M and falls, seed 1 stops at 1.5M.
    let pt = |rep: &str, seed, step, success| HeadlinePoint {
        env: "ant_maze".into(),
        representation: rep.into(),
        variant: "default".into(),
        seed,
        step,
        success,
    };
    let series = vec![
        pt("xy", 0, 1_000_000, 0.2),
        pt("xy", 0, 1_500_000, 0.9),
        pt("xy", 0, 2_000_000, 0.1),
        pt("xy", 1, 1_000_000, 0.4),
        pt("xy", 1, 1_500_000, 0.3),
        pt("xy", 2, 1_000_000, 0.0),
        pt("xy", 2, 2_000_000, 0.6),
        pt("norl", 0, 1_000_000, 0.5),
    ];
    let planned = BTreeMap::from([(key("norl"), 1_500_000)]);
    let groups = Groups { seeds: &seeds, commits: &commits, planned: &planned };
    let m = milestones(&rows, &series, &headline, &groups, (None, None), &d).unwrap();
    assert_eq!(m.steps, vec![1_000_000, 2_000_000]);
    let norl = &m.rows[0];
    assert_eq!((norl.representation.as_str(), norl.seeds), ("norl", 1));
    assert!(norl.cells[0].is_some() && norl.cells[1].is_none());
    let xy = &m.rows[1];
    assert_eq!(xy.cells[1].as_ref().map(|r| (r.n, r.median)), Some((2, 0.5)));
    // Best up to 1M: 0.2, 0.4, 0.0 → median 0.2, p30 0.12, p70 0.28; up to 2M over the two
    // seeds that reached it: 0.9 (seed 0's peak, not its last 0.1) and 0.6 → median 0.75.
    let b = |x: &Option<Best>| x.as_ref().map(|b| (b.n, b.median, b.p30, b.p70));
    let close = |a: Option<(usize, f64, f64, f64)>, e: (usize, f64, f64, f64)| {
        a.is_some_and(|a| {
            a.0 == e.0 && (a.1 - e.1).abs() < 1e-12 && (a.2 - e.2).abs() < 1e-12 && (a.3 - e.3).abs() < 1e-12
        })
    };
    assert!(close(b(&xy.best[0]), (3, 0.2, 0.12, 0.28)), "{:?}", xy.best);
    assert!(close(b(&xy.best[1]), (2, 0.75, 0.69, 0.81)), "{:?}", xy.best);
    assert!(close(b(&norl.best[0]), (1, 0.5, 0.5, 0.5)) && norl.best[1].is_none(), "{:?}", norl.best);
    let csv = std::fs::read_to_string(&m.csv).unwrap();
    assert!(
        csv.contains("ant_maze,xy,default,\"(0,16)\",2000000,3,2,0.5,0,0,0,0,0,0.99,0.01,aaaa bbbb,2,0.75,"),
        "{csv}"
    );
    assert!(
        csv.contains("ant_maze,norl,default,\"(0,16)\",2000000,1,0,,,,,,,0.99,0.01,,0,,,,1500000,,,,,\n"),
        "{csv}"
    );
    assert_eq!((norl.planned, xy.planned), (Some(1_500_000), None));
    // The mean over (step − 600k, step]: at 2M, xy seed 0 (0.9 + 0.1) / 2 and seed 2 0.6 (seed
    // 1 stopped at 1.5M) → median 0.55; at 1M each seed's one evaluation.
    let m = milestones(&rows, &series, &headline, &groups, (None, Some(600_000)), &d).unwrap();
    let (norl, xy) = (&m.rows[0], &m.rows[1]);
    assert!(close(b(&xy.window[1]), (2, 0.55, 0.53, 0.57)), "{:?}", xy.window);
    assert!(close(b(&xy.window[0]), (3, 0.2, 0.12, 0.28)), "{:?}", xy.window);
    assert!(close(b(&norl.window[0]), (1, 0.5, 0.5, 0.5)) && norl.window[1].is_none(), "{:?}", norl.window);
    let csv = std::fs::read_to_string(&m.csv).unwrap();
    assert!(csv.contains(",600000,2,0.55,"), "{csv}");
    let m = milestones(&rows, &series, &headline, &groups, (Some(vec![3_000_000]), None), &d).unwrap();
    assert_eq!(m.steps, vec![3_000_000]);
    assert!(m.rows.iter().all(|r| r.cells[0].is_none()));
    std::fs::remove_dir_all(&d).ok();
}

/// A censored median is known only where the runs that have not learned cannot move it.
#[test]
fn distance_rows_take_quantiles_over_seeds_at_the_headline_goal() {
    let k = |rep: &str| ("point_maze".to_string(), rep.to_string(), "default".to_string());
    let ev = |d: &[(u64, &str, f64)]| d.iter().map(|(s, g, x)| (*s, g.to_string(), *x)).collect();
    let runs: Vec<RunDistances> = vec![
        (k("xy"), 0, ev(&[(100, "(0,8)", 2.0), (100, "(8,0)", 0.5), (200, "(0,8)", 1.0)])),
        (k("xy"), 1, ev(&[(100, "(0,8)", 4.0), (200, "(0,8)", f64::NAN)])),
        (k("xy"), 2, ev(&[(100, "(0,8)", 9.0)])),
        (("ant_maze".into(), "xy".into(), "default".into()), 0, ev(&[(100, "(0,16)", 3.0)])),
    ];
    let headline: BTreeMap<String, String> = [("point_maze".to_string(), "(0,8)".to_string())].into();
    let r = distance_rows(&runs, &headline);
    // Only the headline goal of an env that has one; a NaN distance is no seed's value.
    assert_eq!(r.len(), 2);
    let (a, b) = (&r[0], &r[1]);
    assert_eq!((a.step, a.n, a.eval_goal.as_str()), (100, 3, "(0,8)"));
    // [2, 4, 9]: linear quantiles 3.2, 4, 6.
    assert!((a.p30 - 3.2).abs() < 1e-12 && a.median == 4.0 && (a.p70 - 6.0).abs() < 1e-12);
    assert!((a.mean - 5.0).abs() < 1e-12);
    assert_eq!((b.step, b.n, b.median), (200, 1, 1.0));
    // The paired distance norl − xy: seeds 0 and 2 have both at 100 (3 − 2, 5 − 9), seed 1
    // only xy; at 200 seed 0's pair is 0.5 − 1.
    let mut runs = runs;
    runs.push((k("norl"), 0, ev(&[(100, "(0,8)", 3.0), (200, "(0,8)", 0.5)])));
    runs.push((k("norl"), 2, ev(&[(100, "(0,8)", 5.0)])));
    let series = distance_series(&runs, &headline);
    assert_eq!(series.len(), 3 + 1 + 3, "the NaN and the goals that are not the headline are left out");
    let out = std::env::temp_dir().join(format!("goalspace-pairs-distance-{}", std::process::id()));
    let p = paired(&series, &BTreeMap::new(), ("xy", "norl"), 200, 1, &out, Measure::Distance).unwrap();
    let at = |st: u64| p.summary[&("point_maze".to_string(), "default".to_string(), st)];
    assert_eq!((at(100).0, at(100).1), (2, -1.5));
    assert_eq!((at(200).0, at(200).1), (1, -0.5));
    let csv = std::fs::read_to_string(out.join("pairs_distance.csv")).unwrap();
    assert!(csv.starts_with("env,variant,step,seed,distance_xy,distance_norl,difference,"), "{csv}");
    assert!(csv.contains("point_maze,\"default\",100,2,9,5,-4,unknown,unknown\n"), "{csv}");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn first_learned_judges_the_mean_of_the_last_evaluations() {
    let e = [(100, 0.0), (200, 0.7), (300, 0.1), (400, 0.6), (500, 0.6)];
    assert_eq!(first_learned(&e, 0.5, 1), Some(200));
    // Means of two: 0, 0.35, 0.4, 0.35, 0.6.
    assert_eq!(first_learned(&e, 0.5, 2), Some(500));
    // Means of three: 0, 0.35, 0.27, 0.47, 0.43.
    assert_eq!(first_learned(&e, 0.5, 3), None);
    // A run's first evaluations average over fewer.
    assert_eq!(first_learned(&[(100, 0.9), (200, 0.0)], 0.5, 3), Some(100));
    assert_eq!(first_learned(&[], 0.5, 3), None);
}

#[test]
fn censored_median_is_given_only_where_censoring_cannot_move_it() {
    assert_eq!(censored_median(&[(Some(300), 300), (Some(100), 300), (Some(200), 300)]), Some(200.0));
    assert_eq!(censored_median(&[(Some(100), 300), (Some(200), 200), (None, 300)]), Some(200.0));
    // The censored run stopped at 150: it may yet learn at 160 and be the median.
    assert_eq!(censored_median(&[(Some(100), 300), (Some(200), 200), (None, 150)]), None);
    assert_eq!(censored_median(&[(Some(100), 300), (Some(300), 300)]), Some(200.0));
    assert_eq!(censored_median(&[(Some(100), 300), (None, 900)]), None);
    assert_eq!(censored_median(&[]), None);
    assert_eq!(StepDiff::of((Some(100), 300), (Some(400), 500)), StepDiff::Exact(300));
    assert_eq!(StepDiff::of((Some(100), 300), (None, 600)), StepDiff::Above(500));
    assert_eq!(StepDiff::of((None, 300), (Some(200), 600)), StepDiff::Below(-100));
    assert_eq!(StepDiff::of((None, 300), (None, 600)), StepDiff::Unknown);
    assert_eq!(StepDiff::Below(-1_500_000).label(), "<−1.5M");
    assert_eq!(StepDiff::Above(0).label(), ">+0");
}

#[test]
fn steps_are_written_and_read_in_k_and_m() {
    assert_eq!(fmt_steps(600_000), "600k");
    assert_eq!(fmt_steps(2_500_000), "2.5M");
    assert_eq!(fmt_steps(10_000_000), "10M");
    assert_eq!(fmt_steps(25_500), "25.5k");
    assert_eq!(fmt_steps(900), "900");
    assert_eq!(parse_steps("3M, 1M,500k,250000,1m").unwrap(), vec![250_000, 500_000, 1_000_000, 3_000_000]);
    assert!(parse_steps("1X").unwrap_err().contains("`1X` is not a step count"));
    assert!(parse_steps("-1M").is_err() && parse_steps(",").is_err());
}
