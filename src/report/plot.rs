//! Figure 3 in the paper's style (success and final distance per env) and the metrics panels, with plotters.

#[allow(unused_imports)]
use super::*;

/// A font for the figure's text: `GOALSPACE_FONT`, else DejaVu Sans where distributions put it.
pub(crate) fn load_font() -> bool {
    let mut paths: Vec<PathBuf> = std::env::var_os("GOALSPACE_FONT").map(PathBuf::from).into_iter().collect();
    paths.extend(
        [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
            "/Library/Fonts/Arial.ttf",
            "/System/Library/Fonts/Supplemental/Arial.ttf",
        ]
        .map(PathBuf::from),
    );
    static LOADED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *LOADED.get_or_init(|| {
        for p in paths {
            if let Ok(bytes) = std::fs::read(&p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
pub(crate) type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A white PNG of `n` panels, three to a row, each `w` × `h` pixels.
pub(crate) fn panel_grid(path: &Path, n: usize, w: u32, h: u32) -> anyhow::Result<(Area<'_>, Vec<Area<'_>>)> {
    let cols = n.clamp(1, 3);
    let nrows = n.div_ceil(cols);
    let root = BitMapBackend::new(path, (w * cols as u32, h * nrows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    let panels = root.split_evenly((nrows, cols));
    Ok((root, panels))
}

/// The legend of a panel's labelled series, at `at`.
pub(crate) fn legend<'a, 'b: 'a>(c: &mut Chart<'a, 'b>, at: SeriesLabelPosition) -> Result<(), String> {
    c.configure_series_labels()
        .label_font(("sans-serif", 11))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(at)
        .draw()
        .map_err(|e| e.to_string())
}

/// Write the PNG; without a font (`text` false) its captions go to a `.txt` beside it.
pub(crate) fn finish(root: Area, path: &Path, text: bool, captions: &[String]) -> anyhow::Result<()> {
    root.present().map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    if !text {
        std::fs::write(path.with_extension("txt"), captions.join("\n") + "\n")?;
    }
    Ok(())
}

pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Figure 3: one panel per env, one colour per method (representation and variant), the median
/// over seeds as a line with its p30–p70 band where two or more seeds stand behind it, steps on
/// the x axis; each legend entry says how many seeds the curve has and how far each got. Text
/// (titles, the success rule, threshold, maze scale, legend) needs a font; without one the
/// panels are drawn bare and the captions are written to `figure3.txt` beside the PNG.
/// What a Figure-3 panel plots: success in [0, 1], or the final distance from 0 to a bit above
/// the highest p70 of the panel, with the env's success radius drawn across.
pub(crate) struct YAxis<'a> {
    pub(crate) desc: &'static str,
    pub(crate) top: Option<f64>,
    pub(crate) radius: Option<&'a BTreeMap<String, f64>>,
    /// Where the curves are not: success starts low, distance high, at the left.
    pub(crate) legend: SeriesLabelPosition,
}

impl<'a> YAxis<'a> {
    pub(crate) fn success() -> Self {
        YAxis { desc: "success", top: Some(1.0), radius: None, legend: SeriesLabelPosition::UpperLeft }
    }
    pub(crate) fn distance(radius: &'a BTreeMap<String, f64>) -> Self {
        YAxis {
            desc: "median final distance to the goal",
            top: None,
            radius: Some(radius),
            legend: SeriesLabelPosition::LowerLeft,
        }
    }
}

pub(crate) fn draw(
    path: &Path,
    rows: &[Row],
    labels: &BTreeMap<String, (String, String)>,
    headline: &BTreeMap<String, String>,
    y: &YAxis,
) -> anyhow::Result<()> {
    let err = |e: String| anyhow::anyhow!("drawing {}: {e}", path.display());
    let text = load_font();
    let envs: Vec<String> = labels.keys().cloned().collect();
    let methods: Vec<(String, String)> = {
        let mut m: Vec<_> = rows.iter().map(|r| (r.representation.clone(), r.variant.clone())).collect();
        m.sort();
        m.dedup();
        m
    };
    let curves: Vec<Vec<(usize, Vec<&Row>)>> =
        envs.iter().map(|env| panel_curves(rows, env, shown_goal(headline, env), &methods)).collect();
    // A panel is wide enough for its longest legend entry (11 px text, ≈ 6.5 px a character,
    // beside the axis, the margins and the entry's line): hand-named variants make long ones.
    let longest = curves
        .iter()
        .flatten()
        .map(|(k, pts)| curve_label(&methods[*k], pts).chars().count())
        .max()
        .unwrap_or(0);
    let (root, panels) = panel_grid(path, envs.len(), 520.max(100 + (longest as f64 * 6.5) as u32), 360)?;
    let mut captions = Vec::new();
    for ((env, panel), mut order) in envs.iter().zip(panels.iter()).zip(curves) {
        let goal = shown_goal(headline, env);
        let (part, rule) = &labels[env];
        let rs: Vec<&Row> = rows.iter().filter(|r| &r.env == env && r.eval_goal == goal).collect();
        let xmax = rs.iter().map(|r| r.step).max().unwrap_or(1).max(1) as f64;
        let mut b = ChartBuilder::on(panel);
        b.margin(8);
        if text {
            b.caption(format!("{env}, goal {goal}{part}"), ("sans-serif", 13))
                .x_label_area_size(28)
                .y_label_area_size(34);
        }
        let radius = y.radius.and_then(|r| r.get(env)).copied().filter(|r| r.is_finite());
        let ymax = y.top.unwrap_or_else(|| {
            let top = rs.iter().map(|r| r.p70.max(r.median)).chain(radius).fold(0.0, f64::max);
            if top > 0.0 { top * 1.05 } else { 1.0 }
        });
        let mut c = b.build_cartesian_2d(0.0..xmax, 0.0..ymax).map_err(|e| err(e.to_string()))?;
        if text {
            c.configure_mesh()
                .x_desc(format!("environment steps ({rule})"))
                .y_desc(y.desc)
                .label_style(("sans-serif", 11))
                .x_labels(5)
                .x_label_formatter(&|x| fmt_steps(x.max(0.0).round() as u64))
                .y_labels(6)
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
        captions.push(format!("{env}, goal {goal}{part}; {rule}"));
        if let Some(r) = radius {
            // The success radius: a run below this line at an evaluation succeeded in half of it.
            c.draw_series(LineSeries::new([(0.0, r), (xmax, r)], BLACK.mix(0.4).stroke_width(1)))
                .map_err(|e| err(e.to_string()))?;
        }
        // Colours follow the methods' order on every panel; the shorter curves are drawn last,
        // so that one that stops early is not hidden under a longer one at the same values.
        order.sort_by_key(|(k, pts)| (std::cmp::Reverse(pts.last().map(|r| r.step)), *k));
        for (k, pts) in order {
            let m = &methods[k];
            let colour = PALETTE[k % PALETTE.len()];
            // One seed has no spread to show: a band would pretend there is one, so the band
            // covers only the stretches with two or more seeds.
            for seg in pts.split(|r| r.n < 2).filter(|seg| seg.len() > 1) {
                let band: Vec<(f64, f64)> = seg
                    .iter()
                    .map(|r| (r.step as f64, r.p70))
                    .chain(seg.iter().rev().map(|r| (r.step as f64, r.p30)))
                    .collect();
                c.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.2).filled())))
                    .map_err(|e| err(e.to_string()))?;
            }
            let label = curve_label(m, &pts);
            // A curve of one evaluation is a point: a line through it would draw nothing.
            let dot = if pts.len() == 1 { 4 } else { 0 };
            let s = c
                .draw_series(
                    LineSeries::new(pts.iter().map(|r| (r.step as f64, r.median)), colour.stroke_width(2))
                        .point_size(dot),
                )
                .map_err(|e| err(e.to_string()))?;
            if text {
                s.label(label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                });
            }
            captions.push(format!("  colour {k}: {label}"));
        }
        if text {
            legend(&mut c, y.legend.clone()).map_err(err)?;
        }
    }
    finish(root, path, text, &captions)
}

/// The curves of one panel: per method (its index in `methods`) with rows of `env` at `goal`,
/// those rows in step order.
pub(crate) fn panel_curves<'r>(
    rows: &'r [Row],
    env: &str,
    goal: &str,
    methods: &[(String, String)],
) -> Vec<(usize, Vec<&'r Row>)> {
    methods
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let mut pts: Vec<&Row> = rows
                .iter()
                .filter(|r| {
                    r.env == env && r.eval_goal == goal && (&r.representation, &r.variant) == (&m.0, &m.1)
                })
                .collect();
            pts.sort_by_key(|r| r.step);
            (k, pts)
        })
        .filter(|(_, pts)| !pts.is_empty())
        .collect()
}

/// A curve's legend entry: its method (and variant) and how far its seeds got.
pub(crate) fn curve_label(m: &(String, String), pts: &[&Row]) -> String {
    let name = if m.1 == "default" { m.0.clone() } else { format!("{} ({})", m.0, m.1) };
    format!("{name}: {}", reach_label(&pts.iter().map(|r| (r.step, r.n)).collect::<Vec<_>>()))
}

/// A run's name on a figure: env, method and seed from its config.toml, else its directory.
pub(crate) fn run_label(reg: &goalspace_core::Registry, dir: &Path) -> String {
    match meta_of(reg, dir) {
        Ok((m, _)) if m.variant == "default" => format!("{} {} seed {}", m.env, m.representation, m.seed),
        Ok((m, _)) => format!("{} {} ({}) seed {}", m.env, m.representation, m.variant, m.seed),
        Err(_) => dir.display().to_string(),
    }
}

/// One run's line on a metrics panel: (window end, mean), `None` where the window has no value.
pub(crate) type Points = Vec<(f64, Option<f64>)>;

/// `goalspace metrics --plot`: one panel per metric, one line per run (its window means against
/// steps; a window without a value breaks the line), so the diagnostics of several runs can be
/// read side by side. Without a font the panels are drawn bare and their captions go to a `.txt`
/// beside the PNG, as figure3's.
pub fn metrics_png(
    path: &Path,
    runs: &[(String, goalspace_analysis::windows::Windows)],
) -> anyhow::Result<()> {
    let err = |e: String| anyhow::anyhow!("drawing {}: {e}", path.display());
    let mut columns: Vec<&str> = Vec::new();
    for (_, w) in runs {
        for c in &w.columns {
            if !columns.contains(&c.as_str()) {
                columns.push(c);
            }
        }
    }
    anyhow::ensure!(!columns.is_empty(), "nothing to plot: the runs have none of the columns");
    let text = load_font();
    let (root, panels) = panel_grid(path, columns.len(), 520, 340)?;
    let mut captions = Vec::new();
    for (col, panel) in columns.iter().zip(panels.iter()) {
        let series: Vec<(usize, Points)> = runs
            .iter()
            .enumerate()
            .filter_map(|(k, (_, w))| {
                let i = w.columns.iter().position(|c| c == col)?;
                Some((k, w.rows.iter().map(|r| (r.0 as f64, r.2[i])).collect()))
            })
            .collect();
        let values = series.iter().flat_map(|(_, p)| p.iter().filter_map(|p| p.1));
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = match (lo.is_finite(), hi - lo) {
            (false, _) => (0.0, 1.0),
            (true, d) if d <= 1e-12 => (lo - 0.5, hi + 0.5),
            (true, d) => (lo - 0.05 * d, hi + 0.05 * d),
        };
        let xmax = series.iter().flat_map(|(_, p)| p.iter().map(|p| p.0)).fold(1.0, f64::max);
        let mut b = ChartBuilder::on(panel);
        b.margin(8);
        if text {
            b.caption(col, ("sans-serif", 13)).x_label_area_size(28).y_label_area_size(48);
        }
        let mut c = b.build_cartesian_2d(0.0..xmax, lo..hi).map_err(|e| err(e.to_string()))?;
        if text {
            c.configure_mesh()
                .x_desc(format!("environment steps (means per {}-step window)", fmt_steps(runs[0].1.window)))
                .label_style(("sans-serif", 11))
                .x_labels(5)
                .x_label_formatter(&|x| fmt_steps(x.max(0.0).round() as u64))
                .y_labels(6)
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
        captions.push(col.to_string());
        for (k, pts) in &series {
            let colour = PALETTE[k % PALETTE.len()];
            let mut labelled = false;
            for seg in pts.split(|p| p.1.is_none()).filter(|s| !s.is_empty()) {
                let s = c
                    .draw_series(LineSeries::new(
                        seg.iter().map(|p| (p.0, p.1.unwrap_or(0.0))),
                        colour.stroke_width(2),
                    ))
                    .map_err(|e| err(e.to_string()))?;
                if text && !labelled {
                    s.label(runs[*k].0.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                    });
                    labelled = true;
                }
            }
            captions.push(format!("  colour {k}: {}", runs[*k].0));
        }
        if text {
            // The legend goes in the corner with the fewest points under it.
            let pts = || {
                series
                    .iter()
                    .flat_map(|(_, p)| p.iter().filter_map(|p| Some((p.0 / xmax, (p.1? - lo) / (hi - lo)))))
            };
            let corners = [
                (SeriesLabelPosition::UpperLeft, false, true),
                (SeriesLabelPosition::UpperRight, true, true),
                (SeriesLabelPosition::LowerRight, true, false),
                (SeriesLabelPosition::LowerLeft, false, false),
            ];
            let under = |right: bool, upper: bool| {
                let side = |v: f64, high: bool, at: f64| if high { v > at } else { v < 1.0 - at };
                pts().filter(|(x, y)| side(*x, right, 0.55) && side(*y, upper, 0.6)).count()
            };
            let corner = corners.into_iter().min_by_key(|(_, r, u)| under(*r, *u)).map(|c| c.0);
            legend(&mut c, corner.unwrap_or(SeriesLabelPosition::UpperLeft)).map_err(err)?;
        }
    }
    finish(root, path, text, &captions)
}
