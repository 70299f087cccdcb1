//! `goalspace perturb RUN` (the paper's Figure 4), `goalspace view RUN` and `goalspace rrd-info`.

use crate::train::eval_episode;
use crate::train::rerun::sdk;
use anyhow::{Context, bail};
use goalspace_analysis::{Column, ColumnData, write_table};
use goalspace_core::{Registry, rng_stream};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub struct PerturbReport {
    /// The goal of the traced episode.
    pub goal: Vec<f32>,
    pub ratio: f64,
    pub ant_mean: f64,
    pub block_mean: f64,
    pub table: PathBuf,
    pub rrd: PathBuf,
}

/// Along one deterministic trajectory of the run's policy toward `goal` (default: the env's
/// headline goal, which Figure 4 uses),
/// at `times` evenly spaced steps, f of the observation with the ant's x,y and, separately, the
/// block's x,y moved over a `grid`×`grid` lattice of offsets within ±`radius`. The sensitivity
/// ratio is mean ‖f(block moved) − f(s)‖ / mean ‖f(ant moved) − f(s)‖. Only the observation's
/// entries move: with images the top-down view is not redrawn.
pub fn perturb(
    reg: &Registry,
    run: &Path,
    times: usize,
    grid: usize,
    radius: f32,
    goal: Option<Vec<f32>>,
) -> anyhow::Result<PerturbReport> {
    let (cfg, mut p) = crate::train::open_run(reg, run)?;
    let spec = p.eval_env.spec().clone();
    let find = |n: &str| spec.obs.names.iter().position(|m| m == n);
    let (Some(bx), Some(by)) = (find("block_x"), find("block_y")) else {
        bail!(
            "perturb needs a Block task (ant_block, ant_block_maze): the observation of {} has no block_x, block_y",
            spec.name
        );
    };
    let [ix, iy] = spec.obs.xy;
    if spec.obs.mask[ix] == 0.0 || spec.obs.mask[iy] == 0.0 {
        bail!(
            "perturb moves the ant's x,y in the observation, which the Images variant of {} hides from the \
             networks (its top-down view would have to be redrawn for the move to be seen): run it on the \
             task without images",
            spec.name
        );
    }
    let (od, gd) = (spec.obs_dim(), p.repr.goal_dim());
    let mut rng = rng_stream(cfg.train.seed, 91);
    let mut states = Vec::new();
    let goal = match goal {
        Some(g) if g.len() == spec.task.goal_dim() => g,
        Some(g) => bail!(
            "--goal has {} values; {}'s goals have {} (its evaluation goals: {})",
            g.len(),
            spec.name,
            spec.task.goal_dim(),
            spec.task.eval_goals.iter().map(|g| crate::train::goal_label(g)).collect::<Vec<_>>().join(" ")
        ),
        None => spec.task.headline().context("the env has no headline goal; give --goal")?.to_vec(),
    };
    eval_episode(&mut p, &goal, &mut rng, &mut |o| states.extend_from_slice(o))?;
    let n = states.len() / od;
    let mut traj = vec![0.0; n * gd];
    p.repr.encode(&states, n, &mut traj);
    let rrd = run.join("perturb.rrd");
    let rec = sdk::RecordingStreamBuilder::new("goalspace-perturb").save(&rrd)?;
    let pt = |v: &[f32], i: usize| (v[i * gd], if gd > 1 { v[i * gd + 1] } else { 0.0 });
    let colours: Vec<sdk::Color> = (0..n)
        .map(|k| {
            let c = crate::train::rerun::time_colour(k, n);
            sdk::Color::from_rgb(c[0], c[1], c[2])
        })
        .collect();
    rec.log_static(
        "perturb/trajectory",
        &sdk::Points2D::new((0..n).map(|i| pt(&traj, i))).with_colors(colours),
    )?;
    let offsets: Vec<(f32, f32)> = (0..grid * grid)
        .map(|k| {
            let u =
                |j: usize| if grid > 1 { -radius + 2.0 * radius * j as f32 / (grid - 1) as f32 } else { 0.0 };
            (u(k % grid), u(k / grid))
        })
        .collect();
    let mut cols: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let (mut t_col, mut kind_col) = (Vec::new(), Vec::new());
    let (mut ant_sum, mut block_sum, mut count) = (0.0f64, 0.0f64, 0usize);
    for i in 0..times.max(1) {
        let t = if times > 1 { i * (n - 1) / (times - 1) } else { 0 };
        let base = &states[t * od..(t + 1) * od];
        let f0 = pt(&traj, t);
        for (kind, (a, b)) in [("ant", (ix, iy)), ("block", (bx, by))] {
            let mut batch = Vec::with_capacity(offsets.len() * od);
            for &(dx, dy) in &offsets {
                let mut o = base.to_vec();
                o[a] += dx;
                o[b] += dy;
                batch.extend_from_slice(&o);
            }
            let mut e = vec![0.0; offsets.len() * gd];
            p.repr.encode(&batch, offsets.len(), &mut e);
            let pts: Vec<(f32, f32)> = (0..offsets.len()).map(|k| pt(&e, k)).collect();
            rec.log_static(
                format!("perturb/t{t}/{kind}"),
                &sdk::Points2D::new(pts.clone()).with_radii([0.03f32]),
            )?;
            for (k, &(dx, dy)) in offsets.iter().enumerate() {
                let d = (((pts[k].0 - f0.0).powi(2) + (pts[k].1 - f0.1).powi(2)) as f64).sqrt();
                if kind == "ant" {
                    ant_sum += d;
                } else {
                    block_sum += d;
                }
                t_col.push(t as u64);
                kind_col.push(kind.to_string());
                cols.entry("dx").or_default().push(dx as f64);
                cols.entry("dy").or_default().push(dy as f64);
                cols.entry("e0").or_default().push(pts[k].0 as f64);
                cols.entry("e1").or_default().push(pts[k].1 as f64);
                cols.entry("base_e0").or_default().push(f0.0 as f64);
                cols.entry("base_e1").or_default().push(f0.1 as f64);
                cols.entry("shift").or_default().push(d);
            }
        }
        count += offsets.len();
    }
    rec.flush_blocking()?;
    let mut table =
        vec![Column::new("t", ColumnData::U64(t_col)), Column::new("perturbed", ColumnData::Str(kind_col))];
    for (k, v) in cols {
        table.push(Column::new(k, ColumnData::F64(v.into_iter().map(Some).collect())));
    }
    let stem = run.join("perturb");
    write_table(&stem, table)?;
    let (am, bm) = (ant_sum / count.max(1) as f64, block_sum / count.max(1) as f64);
    if !(am > 0.0 && am.is_finite() && bm.is_finite()) {
        bail!(
            "f does not move when the ant's x,y move (mean shift {am}, block {bm}): the sensitivity ratio \
             is undefined for this representation (table written to {})",
            stem.with_extension("csv").display()
        );
    }
    Ok(PerturbReport {
        goal: goal.clone(),
        ratio: bm / am,
        ant_mean: am,
        block_mean: bm,
        table: stem.with_extension("parquet"),
        rrd,
    })
}

/// Open a run's recordings in the Rerun viewer, or say how to get it.
pub fn view(run: &Path) -> anyhow::Result<()> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(run)
        .with_context(|| format!("reading {}", run.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rrd"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{} has no .rrd recording (was it run with [output.rerun] mode = \"off\"?)", run.display());
    }
    match std::process::Command::new("rerun").args(&files).status() {
        Ok(s) if s.success() => Ok(()),
        Ok(s) => bail!("the Rerun viewer exited with {s}"),
        Err(_) => bail!(
            "the Rerun viewer is not on PATH. Install the version that matches these files with\n    \
             pip install rerun-sdk=={}\nand run `goalspace view {}` again (or `rerun {}`)",
            RERUN_VERSION,
            run.display(),
            files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(" ")
        ),
    }
}

pub const RERUN_VERSION: &str = "0.36.3";

/// Rows, the timelines it is logged on, and the number of points (positions) of one entity.
pub type EntityInfo = (usize, Vec<String>, usize);

/// Per entity path of an .rrd: its [`EntityInfo`].
pub fn rrd_info(path: &Path) -> anyhow::Result<BTreeMap<String, EntityInfo>> {
    use re_log_encoding::DecoderApp;
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let dec = DecoderApp::decode_eager(std::io::BufReader::new(f))
        .with_context(|| format!("decoding {}", path.display()))?;
    let mut out: BTreeMap<String, EntityInfo> = BTreeMap::new();
    for msg in dec {
        let msg = msg.with_context(|| format!("decoding {}", path.display()))?;
        let re_log_types::LogMsg::ArrowMsg(store, arrow) = msg else { continue };
        if store.kind() != re_log_types::StoreKind::Recording {
            continue;
        }
        let chunk = re_chunk::Chunk::from_arrow_msg(&arrow)?;
        let e = out.entry(chunk.entity_path().to_string()).or_default();
        e.0 += chunk.num_rows();
        for t in chunk.timelines().keys() {
            let t = t.to_string();
            if !e.1.contains(&t) {
                e.1.push(t);
            }
        }
        for desc in chunk.component_descriptors() {
            if desc.component.as_str().ends_with("positions") {
                // The flattened values of the component's list column: one per point.
                if let Some(values) = chunk.raw_component_array(desc.component) {
                    use sdk::arrow::array::Array as _;
                    e.2 += values.len();
                }
            }
        }
    }
    Ok(out)
}
