//! `goalspace sweep`: a manifest's grid run N at a time, each run a separate `goalspace run`
//! process. A run that is done is skipped, one with a checkpoint is resumed, a failed
//! run keeps its log and does not stop the others. If the sweep itself is killed its children die
//! with it (Linux: parent-death signal), so a restarted sweep never races an orphan.

pub mod slurm;

use crate::config::{RunConfig, describe_overrides};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod plan;
pub use plan::*;
mod local;
pub use local::*;
mod status;
pub use status::*;

/// What happened to one run.
pub struct Status {
    pub dir: PathBuf,
    pub overrides: String,
    pub state: Ended,
    pub seconds: f64,
}

/// How one run of a local sweep ended; printed as the sweep's last lines say it.
#[derive(Clone, Debug, PartialEq)]
pub enum Ended {
    Done {
        resumed: bool,
    },
    /// Finished before, with the same settings.
    Skipped,
    /// Finished before with other settings: left as it is.
    Conflict(String),
    /// The process could not be started.
    NotStarted(String),
    /// The process failed: its exit status, the log's error line, the log.
    Failed {
        code: String,
        error: String,
        log: PathBuf,
    },
}

impl Ended {
    /// A run that did not end as asked: the sweep exits non-zero.
    pub fn failed(&self) -> bool {
        matches!(self, Self::Conflict(_) | Self::NotStarted(_) | Self::Failed { .. })
    }
}

impl std::fmt::Display for Ended {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Done { resumed: false } => write!(f, "done"),
            Self::Done { resumed: true } => write!(f, "done (resumed from its checkpoint)"),
            Self::Skipped => write!(f, "skipped (already done)"),
            Self::Conflict(why) => {
                write!(f, "CONFLICT ({why}); left as it is: --overwrite it or change output.variant")
            }
            Self::NotStarted(e) => write!(f, "failed to start: {e}"),
            Self::Failed { code, error, log } => {
                write!(f, "FAILED ({code}): {error} — log: {}", log.display())
            }
        }
    }
}

/// Where a sweep keeps each run's resolved manifest and log: `dir/experiment/.sweep/`.
fn queue_dir(r: &RunConfig) -> PathBuf {
    Path::new(&r.output.dir).join(&r.output.experiment).join(".sweep")
}

fn stem(r: &RunConfig) -> String {
    format!("{}-seed-{}", r.output.variant, r.train.seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(state: &str, step: u64, steps: u64, rate: Option<f64>) -> RunStanding {
        let state = [
            Stand::Done,
            Stand::Conflict,
            Stand::Running,
            Stand::Failed,
            Stand::Interrupted,
            Stand::NotStarted,
        ]
        .into_iter()
        .find(|s| s.as_str() == state)
        .expect("a state sweep status prints");
        RunStanding {
            dir: PathBuf::new(),
            overrides: String::new(),
            state,
            detail: String::new(),
            step: Some(step),
            steps,
            rate,
            estimated_rate: None,
            group: (String::new(), String::new()),
            headline: None,
        }
    }

    fn segment(first: u64, last: u64, rate: Option<f64>) -> crate::rundir::provenance::Segment {
        crate::rundir::provenance::Segment {
            first_step: first,
            last_step: last,
            median_steps_per_s: rate,
            ..Default::default()
        }
    }

    /// A run that trained 900k steps at 154/s and its last 100k at 42/s (shared cores) is a
    /// 154/s run; a segment without a rate or without steps does not count.
    #[test]
    fn a_finished_runs_rate_is_the_one_most_of_its_steps_went_at() {
        let s = [
            segment(0, 900_000, Some(154.0)),
            segment(900_000, 1_000_000, Some(42.0)),
            segment(1_000_000, 1_000_000, Some(5.0)),
            segment(1_000_000, 1_200_000, None),
        ];
        assert_eq!(steps_weighted_rate(&s), Some(154.0));
        assert_eq!(
            steps_weighted_rate(&[segment(0, 100, Some(10.0)), segment(100, 400, Some(30.0))]),
            Some(30.0)
        );
        assert_eq!(steps_weighted_rate(&s[2..]), None);
        assert_eq!(steps_weighted_rate(&[]), None);
    }

    fn of(env: &str, rep: &str, rate: Option<f64>) -> RunStanding {
        RunStanding { group: (env.into(), rep.into()), ..run("not started", 0, 100, rate) }
    }

    /// A run without a rate takes its peers': the same env and representation first, then the
    /// same env, then the same body (and representation); another body never.
    #[test]
    fn a_run_without_a_rate_is_estimated_from_its_nearest_peers() {
        let mut out = vec![
            of("ant_maze", "norl", Some(100.0)),
            of("ant_maze", "norl", Some(120.0)),
            of("ant_maze", "xy", Some(150.0)),
            of("point_maze", "xy", Some(400.0)),
            of("ant_maze", "norl", None),   // its group: 110
            of("ant_maze", "vae", None),    // its env: the median of 100, 120, 150
            of("ant_push", "xy", None),     // its body and representation: 150
            of("ant_fall", "e2c", None),    // its body: 120
            of("point_push", "norl", None), // its body (point), any representation: 400
            of("swimmer_maze", "xy", None), // no peer of its body
        ];
        estimate_rates(&mut out);
        let got: Vec<Option<f64>> = out.iter().map(|p| p.estimated_rate).collect();
        assert_eq!(got[..4], [None; 4], "a measured rate is not estimated");
        assert_eq!(got[4..], [Some(110.0), Some(120.0), Some(150.0), Some(120.0), Some(400.0), None]);
        // Its own earlier rate comes before any peer's.
        let mut out = vec![of("ant_maze", "norl", Some(100.0)), of("ant_push", "norl", None)];
        out[1].estimated_rate = Some(90.0);
        estimate_rates(&mut out);
        assert_eq!(out[1].estimated_rate, Some(90.0));
    }

    /// Two slots: the running runs keep theirs, the queue takes the first free in order; a run
    /// without a rate makes itself and every later projection a lower bound.
    #[test]
    fn projected_ends_schedule_the_queue_on_the_free_slots() {
        let runs = [
            run("running", 0, 100, Some(1.0)),     // ends at 100
            run("done", 100, 100, Some(1.0)),      // not trained
            run("running", 0, 300, Some(1.0)),     // ends at 300
            run("not started", 0, 50, Some(1.0)),  // slot 1 at 100 → 150
            run("interrupted", 25, 75, Some(1.0)), // slot 1 at 150 → 200
            run("failed", 0, 10, Some(1.0)),       // not trained
            run("not started", 0, 500, Some(1.0)), // slot 1 at 200 → 700
            run("not started", 0, 10, None),       // slot 2 at 300, no rate → ≥ 300
            run("not started", 0, 20, Some(1.0)),  // slot 2 → ≥ 320
        ];
        let e = projected_ends(&runs, 2);
        let want = [
            Some((100.0, false)),
            None,
            Some((300.0, false)),
            Some((150.0, false)),
            Some((200.0, false)),
            None,
            Some((700.0, false)),
            Some((300.0, true)),
            Some((320.0, true)),
        ];
        assert_eq!(e, want);
        // Asked for one process while two run: the two running keep their slots, the same.
        assert_eq!(projected_ends(&runs, 1), want);
        // Three processes: the first queued run starts now.
        assert_eq!(projected_ends(&runs, 3)[3], Some((50.0, false)));
    }
}
