//! `goalspace repr panels FIT_DIR...`: the paper's Figure 2 from offline fits (`repr fit`) of the
//! same experience. One held-out trajectory over the maze, coloured by time (black → yellow), then
//! per method f(s) of the same states in the same colours (STEM.png), every panel its own entity
//! (STEM.rrd), and per method the fidelity of its fits, median over their seeds (STEM.csv).
//! Fits of one method with several seeds make its median; the figure draws each method's fit of
//! the first seed, and all drawn fits must have embedded the same held-out states (their
//! `held_out_fingerprint`), else the panels would not show the same trajectory.

use crate::config::Manifest;
use crate::train::rerun::sdk;
use anyhow::{Context, bail};
use goalspace_analysis::{Column, ColumnData, write_table};
use goalspace_core::{GridMap, Registry};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One fit directory as `repr panels` reads it.
pub struct Fit {
    pub dir: PathBuf,
    /// The method: the representation, with " (Images)" when its env saw images.
    pub label: String,
    pub seed: u64,
    pub affine_r2: f64,
    pub geodesic: Option<f64>,
    pub held_out: String,
    pub data: String,
    /// The held-out embedding rows: (episode, x, y, e0, e1).
    pub rows: Vec<(u64, f32, f32, f32, f32)>,
    manifest: PathBuf,
    sets: Vec<String>,
}

fn read_fit(dir: &Path) -> anyhow::Result<Fit> {
    let what = |f: &str| {
        format!("{}: reading {f} (a directory that `goalspace repr fit --out` wrote)", dir.display())
    };
    let j: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("fit.json")).with_context(|| what("fit.json"))?,
    )
    .with_context(|| what("fit.json"))?;
    let field = |k: &str| {
        j.get(k).filter(|v| !v.is_null()).with_context(|| {
            format!(
                "{}: fit.json has no `{k}` (written by a `repr fit` older than `repr panels`): fit it again",
                dir.display()
            )
        })
    };
    let sets: Vec<String> = field("sets")?
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_str().map(String::from)).collect())
        .unwrap_or_default();
    // The last `env.images` wins, as in `--set`.
    let images =
        sets.iter().rev().find_map(|s| s.strip_prefix("env.images=")).is_some_and(|v| v.trim() == "true");
    let rep = field("representation")?.as_str().unwrap_or("?").to_string();
    let label = if images { format!("{rep} (Images)") } else { rep };
    let text = std::fs::read_to_string(dir.join("embedding.csv")).with_context(|| what("embedding.csv"))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        head.iter()
            .position(|h| *h == n)
            .with_context(|| format!("{}: embedding.csv has no column {n}", dir.display()))
    };
    let (ce, cx, cy, c0) = (col("episode")?, col("x")?, col("y")?, col("e0")?);
    let c1 = col("e1").ok();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let cells: Vec<&str> = l.split(',').collect();
        let num = |c: usize| -> anyhow::Result<f64> {
            cells.get(c).and_then(|v| v.parse().ok()).with_context(|| {
                format!("{}: embedding.csv line {}: column {} is not a number", dir.display(), i + 2, head[c])
            })
        };
        let e1 = match c1 {
            Some(c) => num(c)? as f32,
            None => 0.0,
        };
        rows.push((num(ce)? as u64, num(cx)? as f32, num(cy)? as f32, num(c0)? as f32, e1));
    }
    Ok(Fit {
        dir: dir.to_path_buf(),
        label,
        seed: field("seed")?.as_u64().unwrap_or(0),
        affine_r2: field("affine_r2")?.as_f64().unwrap_or(f64::NAN),
        geodesic: j.get("geodesic_spearman").and_then(|v| v.as_f64()),
        held_out: field("held_out_fingerprint")?.as_str().unwrap_or("").to_string(),
        data: field("data_fingerprint")?.as_str().unwrap_or("").to_string(),
        rows,
        manifest: PathBuf::from(field("manifest")?.as_str().unwrap_or("")),
        sets,
    })
}

/// Per method: its fits (seed order) and the medians of their fidelity.
pub struct Method {
    pub label: String,
    pub fits: Vec<Fit>,
    pub r2_median: f64,
    pub geodesic_median: Option<f64>,
}

pub struct Panels {
    pub methods: Vec<Method>,
    pub png: PathBuf,
    pub rrd: PathBuf,
    pub table: PathBuf,
    /// The held-out episode drawn and its states.
    pub episode: u64,
    pub states: usize,
    /// Whether the maze's walls are drawn (its manifest could be read).
    pub walls: bool,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    goalspace_analysis::aggregate::quantile_sorted(&v, 0.5)
}

pub fn panels(reg: &Registry, dirs: &[PathBuf], out: &Path, episode: u64) -> anyhow::Result<Panels> {
    if dirs.is_empty() {
        bail!("no fit directories: give the --out directories of `goalspace repr fit`");
    }
    let mut methods: Vec<Method> = Vec::new();
    for d in dirs {
        let f = read_fit(d)?;
        match methods.iter_mut().find(|m| m.label == f.label) {
            Some(m) => {
                if let Some(o) = m.fits.iter().find(|o| o.seed == f.seed) {
                    bail!(
                        "{} and {} are both {} with seed {}: one fit per method and seed",
                        o.dir.display(),
                        d.display(),
                        f.label,
                        f.seed
                    );
                }
                m.fits.push(f)
            }
            None => methods.push(Method {
                label: f.label.clone(),
                fits: vec![f],
                r2_median: 0.0,
                geodesic_median: None,
            }),
        }
    }
    for m in &mut methods {
        m.fits.sort_by_key(|f| f.seed);
        m.r2_median = median(m.fits.iter().map(|f| f.affine_r2).collect());
        let g: Vec<f64> = m.fits.iter().filter_map(|f| f.geodesic).collect();
        m.geodesic_median = (g.len() == m.fits.len()).then(|| median(g));
    }
    // The drawn fits (each method's first seed) must share their held-out states and their data.
    let first = &methods[0].fits[0];
    for m in &methods[1..] {
        let f = &m.fits[0];
        if f.held_out != first.held_out || f.data != first.data {
            bail!(
                "{} ({}, seed {}) learned from or embedded other experience than {} ({}, seed {}): fingerprints \
                 data {} / {}, held-out {} / {}. Fit every method with the same --behaviour, --from, --seed, \
                 --episodes, --eval-episodes and --held-out-goal",
                f.dir.display(),
                f.label,
                f.seed,
                first.dir.display(),
                first.label,
                first.seed,
                f.data,
                first.data,
                f.held_out,
                first.held_out
            );
        }
    }
    let traj: Vec<(f32, f32, f32, f32)> =
        first.rows.iter().filter(|r| r.0 == episode).map(|r| (r.1, r.2, r.3, r.4)).collect();
    if traj.is_empty() {
        let have: std::collections::BTreeSet<u64> = first.rows.iter().map(|r| r.0).collect();
        bail!("--episode {episode}: the fits hold held-out episodes {have:?}");
    }
    // The maze from the first fit's manifest and sets (absent if the manifest has moved).
    let map = Manifest::load_any(reg, &first.manifest, &first.sets)
        .ok()
        .and_then(|m| m.runs(reg).ok())
        .and_then(|mut r| (!r.is_empty()).then(|| r.remove(0)))
        .and_then(|cfg| reg.build_env(&cfg.env.name, cfg.env.settings.clone()).ok())
        .and_then(|env| env.spec().map.clone());
    if let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))?;
    }
    let png = out.with_extension("png");
    let rrd = out.with_extension("rrd");
    draw_png(&png, map.as_ref(), &methods, episode)?;
    write_rrd(&rrd, map.as_ref(), &methods, episode)?;
    // The table: one row per method.
    let seeds = |m: &Method| m.fits.iter().map(|f| f.seed.to_string()).collect::<Vec<_>>().join(" ");
    let each = |m: &Method, g: &dyn Fn(&Fit) -> Option<f64>| {
        m.fits.iter().map(|f| g(f).map_or("-".into(), |v| format!("{v:.4}"))).collect::<Vec<_>>().join(" ")
    };
    let table = out.with_extension("csv");
    write_table(
        out,
        vec![
            Column::new("method", ColumnData::Str(methods.iter().map(|m| m.label.clone()).collect())),
            Column::new("fits", ColumnData::U64(methods.iter().map(|m| m.fits.len() as u64).collect())),
            Column::new("seeds", ColumnData::Str(methods.iter().map(seeds).collect())),
            Column::new(
                "affine_r2_median",
                ColumnData::F64(methods.iter().map(|m| Some(m.r2_median)).collect()),
            ),
            Column::new(
                "geodesic_spearman_median",
                ColumnData::F64(methods.iter().map(|m| m.geodesic_median).collect()),
            ),
            Column::new(
                "affine_r2_each",
                ColumnData::Str(methods.iter().map(|m| each(m, &|f| Some(f.affine_r2))).collect()),
            ),
            Column::new(
                "geodesic_spearman_each",
                ColumnData::Str(methods.iter().map(|m| each(m, &|f| f.geodesic)).collect()),
            ),
        ],
    )?;
    Ok(Panels { methods, png, rrd, table, episode, states: traj.len(), walls: map.is_some() })
}

fn colour(t: usize, n: usize) -> RGBColor {
    let c = crate::train::rerun::time_colour(t, n);
    RGBColor(c[0], c[1], c[2])
}

/// A panel's chart, captioned when a font is there (the figure needs none).
fn titled<'a, DB: DrawingBackend>(
    a: &'a DrawingArea<DB, plotters::coord::Shift>,
    s: &str,
    font: bool,
) -> ChartBuilder<'a, 'static, DB> {
    let mut b = ChartBuilder::on(a);
    b.margin(10);
    if font {
        b.caption(s, ("sans-serif", 15));
    }
    b
}

fn draw_png(path: &Path, map: Option<&GridMap>, methods: &[Method], episode: u64) -> anyhow::Result<()> {
    let err = |e: String| anyhow::anyhow!("drawing {}: {e}", path.display());
    let font = crate::report::plot::load_font();
    let cols = (methods.len() + 1).min(4);
    let rows = (methods.len() + 1).div_ceil(cols);
    let root = BitMapBackend::new(path, (300 * cols as u32, 320 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((rows, cols));
    let traj: Vec<(f32, f32, f32, f32)> =
        methods[0].fits[0].rows.iter().filter(|r| r.0 == episode).map(|r| (r.1, r.2, r.3, r.4)).collect();
    let n = traj.len();
    // Panel 0: the maze and the trajectory's x,y.
    let (xr, yr) = match map {
        Some(m) => {
            let h = 0.5 * m.cell;
            let (x1, y1) = (m.x0 + (m.cols as f32 - 1.0) * m.cell, m.y0 + (m.rows as f32 - 1.0) * m.cell);
            crate::train::figure::bounds([(m.x0 - h, m.y0 - h), (x1 + h, y1 + h)].into_iter())
        }
        None => crate::train::figure::bounds(traj.iter().map(|r| (r.0, r.1))),
    };
    let title = |a, s: &str| titled(a, s, font);
    let mut c =
        title(&areas[0], "x, y over the maze").build_cartesian_2d(xr, yr).map_err(|e| err(e.to_string()))?;
    if let Some(m) = map {
        c.draw_series(crate::train::figure::wall_rects(m)).map_err(|e| err(e.to_string()))?;
    }
    c.draw_series(traj.iter().enumerate().map(|(i, r)| Circle::new((r.0, r.1), 2, colour(i, n).filled())))
        .map_err(|e| err(e.to_string()))?;
    // One panel per method: f(s) of the same states, the same colours.
    for (m, area) in methods.iter().zip(&areas[1..]) {
        let f = &m.fits[0];
        let pts: Vec<(f32, f32)> = f.rows.iter().filter(|r| r.0 == episode).map(|r| (r.3, r.4)).collect();
        let (er, fr) = crate::train::figure::bounds(pts.iter().copied());
        let geo = m.geodesic_median.map_or(String::new(), |g| format!("  ρ {g:.2}"));
        let name = format!("{}  R² {:.2}{geo}", m.label, m.r2_median);
        let mut e = title(area, &name).build_cartesian_2d(er, fr).map_err(|e| err(e.to_string()))?;
        e.draw_series(pts.iter().enumerate().map(|(i, p)| Circle::new(*p, 2, colour(i, n).filled())))
            .map_err(|e| err(e.to_string()))?;
    }
    for a in &areas {
        let (w, h) = a.dim_in_pixel();
        a.draw(&Rectangle::new([(1, 1), (w as i32 - 2, h as i32 - 2)], BLACK.stroke_width(1)))
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// An entity-path-safe name of a method: `norl (Images)` → `norl_images`.
fn entity(label: &str) -> String {
    let s: String =
        label.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '_' }).collect();
    s.split('_').filter(|p| !p.is_empty()).collect::<Vec<_>>().join("_")
}

fn write_rrd(path: &Path, map: Option<&GridMap>, methods: &[Method], episode: u64) -> anyhow::Result<()> {
    use sdk::blueprint::{Blueprint, BlueprintActivation, Grid, Spatial2DView};
    let rec = sdk::RecordingStreamBuilder::new("goalspace-figure2")
        .save(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let mut views = vec![Spatial2DView::new("x, y over the maze").with_origin("maze").into()];
    views.extend(methods.iter().map(|m| {
        Spatial2DView::new(m.label.as_str()).with_origin(format!("panels/{}", entity(&m.label))).into()
    }));
    Blueprint::new(Grid::new(views))
        .send(&rec, BlueprintActivation { make_active: true, make_default: true })?;
    let traj: Vec<(f32, f32)> =
        methods[0].fits[0].rows.iter().filter(|r| r.0 == episode).map(|r| (r.1, r.2)).collect();
    let n = traj.len();
    let colours: Vec<sdk::Color> = (0..n)
        .map(|k| {
            let c = crate::train::rerun::time_colour(k, n);
            sdk::Color::from_rgb(c[0], c[1], c[2])
        })
        .collect();
    if let Some(m) = map {
        let h = m.cell / 2.0;
        let (mut centres, mut halves) = (Vec::new(), Vec::new());
        for i in (0..m.rows * m.cols).filter(|&i| m.blocked[i]) {
            centres.push((m.x0 + (i % m.cols) as f32 * m.cell, m.y0 + (i / m.cols) as f32 * m.cell));
            halves.push((h, h));
        }
        rec.log_static(
            "maze/walls",
            &sdk::Boxes2D::from_centers_and_half_sizes(centres, halves).with_colors([[140u8, 140, 155]]),
        )?;
    }
    rec.log_static(
        "maze/trajectory",
        &sdk::Points2D::new(traj).with_colors(colours.clone()).with_radii([0.15f32]),
    )?;
    for m in methods {
        let pts: Vec<(f32, f32)> =
            m.fits[0].rows.iter().filter(|r| r.0 == episode).map(|r| (r.3, r.4)).collect();
        rec.log_static(
            format!("panels/{}/embedding", entity(&m.label)),
            &sdk::Points2D::new(pts).with_colors(colours.clone()).with_radii([0.02f32]),
        )?;
    }
    rec.flush_blocking()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entity_names_are_path_safe() {
        assert_eq!(entity("norl (Images)"), "norl_images");
        assert_eq!(entity("beta_vae"), "beta_vae");
    }

    #[test]
    fn median_of_three_is_the_middle_one() {
        assert_eq!(median(vec![0.9, 0.1, 0.5]), 0.5);
        assert!((median(vec![0.2, 0.4]) - 0.3).abs() < 1e-12);
    }
}
