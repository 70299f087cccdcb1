//! Rerun: a run's learned goal space as the paper's Figure 2, live. At each evaluation
//! the embedding f(s) of one trajectory per evaluation goal (points coloured by time, black to
//! yellow) beside its x,y path over the maze's walls; training curves as scalars. Timelines:
//! `step` (training step) and `episode_step`.

use anyhow::Context;
use goalspace_core::GridMap;
use std::path::Path;

/// The Rerun SDK under one name: the recording stream, the 2-D archetypes, colours and the
/// blueprint API, as the `rerun` facade crate re-exports them.
pub mod sdk {
    pub use re_sdk::external::arrow;
    pub use re_sdk::{RecordingStream, RecordingStreamBuilder, blueprint};
    pub use re_sdk_types::archetypes::{Boxes2D, LineStrips2D, Points2D, Scalars};
    pub use re_sdk_types::components::Color;
}

pub use crate::config::rerun::{Mode, RerunConfig};

/// One evaluation trajectory for Figure 2.
pub struct LoggedTrajectory {
    pub label: String,
    pub xy: Vec<(f32, f32)>,
    pub emb: Vec<Vec<f32>>,
}

/// Black → yellow by time (the paper's Figure 2 colouring).
pub fn time_colour(t: usize, n: usize) -> [u8; 3] {
    let u = if n > 1 { t as f64 / (n - 1) as f64 } else { 1.0 };
    [(255.0 * u) as u8, (230.0 * u) as u8, 0]
}

pub struct Recorder {
    rec: Option<sdk::RecordingStream>,
    /// Where it goes (for messages).
    target: String,
    /// Set when a flush failed or timed out (a full disk stops the SDK's file writer): nothing
    /// more is logged, so training goes on without waiting on it.
    failed: std::sync::atomic::AtomicBool,
}

/// How long a flush of the recording may take before it is given up.
const FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(15);

/// Entity-path-safe name of an evaluation goal: `(16,0)` → `goal_16_0`.
pub fn goal_entity(label: &str) -> String {
    let s: String =
        label.chars().map(|c| if c.is_ascii_alphanumeric() || c == '.' { c } else { '_' }).collect();
    format!("goal{}", s.trim_end_matches('_').replace("__", "_"))
}

impl Recorder {
    /// Open the recording for a run directory. `first_step` > 0 (a resumed run) writes
    /// `embeddings.<step>.rrd` beside the first file; both share the run's recording id, so the
    /// viewer merges them.
    pub fn open(cfg: &RerunConfig, dir: &Path, recording_id: &str, first_step: u64) -> anyhow::Result<Self> {
        let builder = sdk::RecordingStreamBuilder::new("goalspace").recording_id(recording_id.to_string());
        let rec = match cfg.mode {
            Mode::Off => return Ok(Self { rec: None, target: String::new(), failed: Default::default() }),
            Mode::File => {
                let f = if first_step == 0 {
                    dir.join("embeddings.rrd")
                } else {
                    dir.join(format!("embeddings.{first_step}.rrd"))
                };
                builder.save(&f).with_context(|| format!("opening {}", f.display()))?
            }
            Mode::Connect => builder
                .connect_grpc_opts(cfg.url.clone())
                .with_context(|| format!("connecting to {}", cfg.url))?,
            Mode::Spawn => builder.spawn().context("spawning the Rerun viewer (is `rerun` on PATH?)")?,
        };
        let target = match cfg.mode {
            Mode::File if first_step == 0 => dir.join("embeddings.rrd").display().to_string(),
            Mode::File => dir.join(format!("embeddings.{first_step}.rrd")).display().to_string(),
            _ => cfg.url.clone(),
        };
        let r = Self { rec: Some(rec), target, failed: Default::default() };
        r.blueprint();
        Ok(r)
    }

    /// The viewer layout: the embedding and the maze side by side, the curves below.
    fn blueprint(&self) {
        use sdk::blueprint::{Blueprint, Horizontal, Spatial2DView, TimeSeriesView, Vertical};
        let Some(rec) = self.live() else { return };
        let bp = Blueprint::new(Vertical::new([
            Horizontal::new([
                Spatial2DView::new("embedding f(s)").with_origin("embedding").into(),
                Spatial2DView::new("x, y over the maze").with_origin("maze").into(),
            ])
            .into(),
            Horizontal::new([
                TimeSeriesView::new("evaluation").with_origin("eval").into(),
                TimeSeriesView::new("training").with_origin("train").into(),
            ])
            .into(),
        ]));
        let _ = bp.send(rec, sdk::blueprint::BlueprintActivation { make_active: true, make_default: true });
    }

    /// The stream, unless there is none or it has failed.
    fn live(&self) -> Option<&sdk::RecordingStream> {
        self.rec.as_ref().filter(|_| !self.failed.load(std::sync::atomic::Ordering::Relaxed))
    }

    pub fn enabled(&self) -> bool {
        self.rec.is_some() && !self.failed.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The maze's walls, once (static).
    pub fn log_map(&self, map: &GridMap) {
        let Some(rec) = self.live() else { return };
        let h = map.cell / 2.0;
        let (mut centres, mut halves) = (Vec::new(), Vec::new());
        for i in 0..map.rows * map.cols {
            if map.blocked[i] {
                centres.push((
                    map.x0 + (i % map.cols) as f32 * map.cell,
                    map.y0 + (i / map.cols) as f32 * map.cell,
                ));
                halves.push((h, h));
            }
        }
        let _ = rec.log_static(
            "maze/walls",
            &sdk::Boxes2D::from_centers_and_half_sizes(centres, halves).with_colors([[140u8, 140, 155]]),
        );
    }

    /// Figure 2 at training step `step`: per goal, the embedding points and the x,y path, and the
    /// agent's position along the `episode_step` timeline.
    pub fn log_eval(&self, step: u64, trajs: &[LoggedTrajectory]) {
        let Some(rec) = self.live() else { return };
        rec.reset_time();
        rec.set_time_sequence("step", step as i64);
        for t in trajs {
            let n = t.xy.len();
            let e = goal_entity(&t.label);
            let colours: Vec<[u8; 3]> = (0..n).map(|k| time_colour(k, n)).collect();
            let pts: Vec<(f32, f32)> = t.emb.iter().map(|v| (v[0], *v.get(1).unwrap_or(&0.0))).collect();
            let _ = rec.log(
                format!("embedding/{e}"),
                &sdk::Points2D::new(pts)
                    .with_colors(colours.iter().map(|c| sdk::Color::from_rgb(c[0], c[1], c[2])))
                    .with_radii([0.02f32]),
            );
            let _ = rec.log(
                format!("maze/trajectory/{e}"),
                &sdk::LineStrips2D::new([t.xy.clone()]).with_colors([[40u8, 90, 220]]),
            );
            for (k, &(x, y)) in t.xy.iter().enumerate() {
                rec.set_time_sequence("episode_step", k as i64);
                let _ =
                    rec.log(format!("maze/agent/{e}"), &sdk::Points2D::new([(x, y)]).with_radii([0.3f32]));
            }
            rec.disable_timeline("episode_step");
        }
        self.flush();
    }

    /// Scalars at training step `step` (`train/…`, `eval/…`).
    pub fn log_scalars(&self, step: u64, values: &[(String, f64)]) {
        let Some(rec) = self.live() else { return };
        rec.reset_time();
        rec.set_time_sequence("step", step as i64);
        for (k, v) in values {
            if v.is_finite() {
                let _ = rec.log(k.as_str(), &sdk::Scalars::single(*v));
            }
        }
    }

    /// Make what was logged reach its sink (a crashed run keeps everything up to here).
    /// A flush that fails or takes longer than `FLUSH_TIMEOUT` (the SDK's file writer stops
    /// on a full disk, and a flush then waits forever) ends the recording with a warning; the
    /// run's tables and checkpoints do not depend on it.
    pub fn flush(&self) {
        if !self.enabled() {
            return;
        }
        if let Some(rec) = &self.rec
            && let Err(e) = rec.flush_with_timeout(FLUSH_TIMEOUT)
        {
            self.failed.store(true, std::sync::atomic::Ordering::Relaxed);
            eprintln!(
                "warning: the Rerun recording {} stopped ({e}; a full disk?); the run goes on without it, \
                 its tables and checkpoints are written as before",
                self.target
            );
        }
    }
}
