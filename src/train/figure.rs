//! The paper's Figure 2 panel as a PNG: the agent's x,y trajectories over the maze's walls (left)
//! beside their 2-D embeddings f(s) (right), each point coloured by its time step from black to
//! yellow. Drawn without text so it needs no fonts.

use goalspace_core::GridMap;
use plotters::prelude::*;
use std::path::Path;

/// One trajectory: positions and the embedding of each state.
pub struct Trajectory {
    pub xy: Vec<(f32, f32)>,
    pub emb: Vec<(f32, f32)>,
}

fn time_colour(t: usize, n: usize) -> RGBColor {
    let u = if n > 1 { t as f64 / (n - 1) as f64 } else { 1.0 };
    RGBColor((255.0 * u) as u8, (230.0 * u) as u8, 0)
}

/// Square ranges around points, with a margin.
pub(crate) fn bounds(pts: impl Iterator<Item = (f32, f32)>) -> (std::ops::Range<f32>, std::ops::Range<f32>) {
    let (mut x0, mut x1, mut y0, mut y1) =
        (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
    for (x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    // Square, with a margin, so the embedding's shape is not distorted.
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let h = 0.55 * (x1 - x0).max(y1 - y0).max(1e-3);
    ((cx - h)..(cx + h), (cy - h)..(cy + h))
}

/// The maze's wall cells as filled grey squares.
pub(crate) fn wall_rects(m: &GridMap) -> impl Iterator<Item = Rectangle<(f32, f32)>> + '_ {
    let h = 0.5 * m.cell;
    (0..m.rows * m.cols).filter(|&i| m.blocked[i]).map(move |i| {
        let (x, y) = (m.x0 + (i % m.cols) as f32 * m.cell, m.y0 + (i / m.cols) as f32 * m.cell);
        Rectangle::new([(x - h, y - h), (x + h, y + h)], RGBColor(150, 150, 160).filled())
    })
}

/// Write the two-panel figure.
pub fn embedding_png(path: &Path, map: Option<&GridMap>, trajs: &[Trajectory]) -> anyhow::Result<()> {
    let err = |e: String| anyhow::anyhow!("drawing {}: {e}", path.display());
    let root = BitMapBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (left, right) = root.split_horizontally(500);
    // Left: the maze and the x,y trajectories.
    let (xr, yr) = match map {
        Some(m) => {
            let h = 0.5 * m.cell;
            let (x1, y1) = (m.x0 + (m.cols as f32 - 1.0) * m.cell, m.y0 + (m.rows as f32 - 1.0) * m.cell);
            bounds([(m.x0 - h, m.y0 - h), (x1 + h, y1 + h)].into_iter())
        }
        None => bounds(trajs.iter().flat_map(|t| t.xy.iter().copied())),
    };
    let mut c =
        ChartBuilder::on(&left).margin(12).build_cartesian_2d(xr, yr).map_err(|e| err(e.to_string()))?;
    if let Some(m) = map {
        c.draw_series(wall_rects(m)).map_err(|e| err(e.to_string()))?;
    }
    // Right: the embeddings.
    let (er, fr) = bounds(trajs.iter().flat_map(|t| t.emb.iter().copied()));
    let mut e =
        ChartBuilder::on(&right).margin(12).build_cartesian_2d(er, fr).map_err(|e| err(e.to_string()))?;
    let frame = |a: &DrawingArea<BitMapBackend, plotters::coord::Shift>| {
        let (w, h) = a.dim_in_pixel();
        a.draw(&Rectangle::new([(1, 1), (w as i32 - 2, h as i32 - 2)], BLACK.stroke_width(1)))
    };
    frame(&left).map_err(|e| err(e.to_string()))?;
    frame(&right).map_err(|e| err(e.to_string()))?;
    for t in trajs {
        let n = t.xy.len();
        c.draw_series(LineSeries::new(t.xy.iter().copied(), RGBColor(60, 60, 200).stroke_width(1)))
            .map_err(|e| err(e.to_string()))?;
        c.draw_series(t.xy.iter().enumerate().map(|(i, p)| Circle::new(*p, 2, time_colour(i, n).filled())))
            .map_err(|e| err(e.to_string()))?;
        e.draw_series(t.emb.iter().enumerate().map(|(i, p)| Circle::new(*p, 2, time_colour(i, n).filled())))
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}
