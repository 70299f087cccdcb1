//! `sweep status`: where each run stands, its rate, the time left and when it ends with N processes.

#[allow(unused_imports)]
use super::*;

/// Where a run of a local sweep stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stand {
    Done,
    /// Finished with other settings than the manifest's: left as it is.
    Conflict,
    /// A process holds its lock.
    Running,
    /// Its last process ended with an error (its log says which).
    Failed,
    /// It has a checkpoint and no process: the next sweep resumes it.
    Interrupted,
    NotStarted,
}

impl Stand {
    /// As `sweep status` prints it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Done => "done",
            Self::Conflict => "conflict",
            Self::Running => "running",
            Self::Failed => "failed",
            Self::Interrupted => "interrupted",
            Self::NotStarted => "not started",
        }
    }

    /// Finished, one way or the other: nothing left to train.
    pub fn finished(self) -> bool {
        matches!(self, Self::Done | Self::Conflict)
    }
}

impl std::fmt::Display for Stand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// One run of a local sweep as `sweep status MANIFEST` reports it.
pub struct RunStanding {
    pub dir: PathBuf,
    pub overrides: String,
    pub state: Stand,
    pub detail: String,
    /// The last step logged (metrics.csv) or checkpointed.
    pub step: Option<u64>,
    pub steps: u64,
    /// The latest provenance segment's median steps/s; for a finished run the steps-weighted
    /// median over its segments.
    pub rate: Option<f64>,
    /// For a run whose latest segment has no rate yet: its own rate in an earlier segment (it
    /// was just resumed), else the median rate of the sweep's runs of the same env and
    /// representation, else of the same env.
    pub estimated_rate: Option<f64>,
    /// (env, representation) names.
    pub group: (String, String),
    /// The last evaluation at the env's headline goal: (goal, step, success).
    pub headline: Option<(String, u64, f64)>,
}

impl RunStanding {
    /// Seconds left at the run's own rate, for runs that are not finished.
    pub fn remaining_s(&self) -> Option<f64> {
        if self.state.finished() {
            return None;
        }
        let left = self.steps.saturating_sub(self.step.unwrap_or(0)) as f64;
        self.rate.or(self.estimated_rate).filter(|r| *r > 0.0).map(|r| left / r)
    }
}

/// When each run ends, in seconds from now, if the sweep goes on with `jobs` processes: the
/// running runs keep their slots (more running than `jobs` add slots), then every run still to
/// go (interrupted or not started) takes the first slot free, in the sweep's order, as
/// `goalspace sweep` starts them. `(seconds, lower_bound)`: a run without a rate counts as taking
/// no time, so it and every run after it in the order get lower bounds (it may shift which slot
/// each takes). None for runs that are done, failed or in conflict (the sweep does not train
/// those).
pub fn projected_ends(runs: &[RunStanding], jobs: usize) -> Vec<Option<(f64, bool)>> {
    let running = runs.iter().filter(|p| p.state == Stand::Running).count();
    // Each slot: (free at, lower bound).
    let mut slots: Vec<(f64, bool)> = Vec::new();
    let mut out = vec![None; runs.len()];
    for (i, p) in runs.iter().enumerate().filter(|(_, p)| p.state == Stand::Running) {
        let end = p.remaining_s().map_or((0.0, true), |r| (r, false));
        slots.push(end);
        out[i] = Some(end);
    }
    slots.resize(jobs.max(running).max(1), (0.0, false));
    let mut unknown = false;
    for (i, p) in runs.iter().enumerate() {
        if !matches!(p.state, Stand::Interrupted | Stand::NotStarted) {
            continue;
        }
        let k = (0..slots.len()).min_by(|a, b| slots[*a].0.total_cmp(&slots[*b].0)).unwrap_or(0);
        let (free, lower) = slots[k];
        let r = p.remaining_s();
        unknown |= r.is_none();
        let end = (free + r.unwrap_or(0.0), lower || unknown);
        slots[k] = end;
        out[i] = Some(end);
    }
    out
}

/// The process holding a run's lock (`goalspace run` holds it for its whole life), read from
/// /proc/locks: asking takes no lock, so it never makes a run that is starting fail.
#[cfg(target_os = "linux")]
pub(crate) fn lock_holder(lock: &Path) -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(lock).ok()?;
    let dev = m.dev();
    let (major, minor) =
        (((dev >> 8) & 0xfff) | ((dev >> 32) & !0xfff), (dev & 0xff) | ((dev >> 12) & !0xff));
    let want = (major, minor, m.ino());
    let locks = std::fs::read_to_string("/proc/locks").ok()?;
    for line in locks.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        // "1: FLOCK ADVISORY WRITE PID MAJ:MIN:INODE 0 EOF"; a waiter has "->" after the number.
        if t.contains(&"->") {
            continue;
        }
        let Some(k) = t.iter().position(|w| w.matches(':').count() == 2) else { continue };
        let mut id = t[k].split(':');
        let (Some(a), Some(b), Some(c)) = (id.next(), id.next(), id.next()) else { continue };
        let got = (u64::from_str_radix(a, 16).ok(), u64::from_str_radix(b, 16).ok(), c.parse::<u64>().ok());
        if got == (Some(want.0), Some(want.1), Some(want.2)) && k > 0 {
            return t[k - 1].parse().ok();
        }
    }
    None
}

#[cfg(not(target_os = "linux"))]
pub(crate) fn lock_holder(_lock: &Path) -> Option<u32> {
    None
}

/// The step of the last row of a run's metrics.csv.
pub(crate) fn last_logged_step(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).ok()?;
    text.lines().rev().find(|l| !l.trim().is_empty())?.split(',').next()?.parse().ok()
}

/// The median of the segments' rates, each weighted by the steps it trained: the rate most of
/// the run's steps went at.
pub(crate) fn steps_weighted_rate(segments: &[crate::rundir::provenance::Segment]) -> Option<f64> {
    let mut v: Vec<(f64, u64)> = segments
        .iter()
        .filter_map(|s| Some((s.median_steps_per_s?, s.last_step.saturating_sub(s.first_step))))
        .filter(|(_, n)| *n > 0)
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let half = v.iter().map(|(_, n)| n).sum::<u64>() as f64 / 2.0;
    let mut acc = 0.0;
    v.into_iter()
        .find(|(_, n)| {
            acc += *n as f64;
            acc >= half
        })
        .map(|(r, _)| r)
}

/// Where each run of a local sweep stands: its state, how far it got, its rate and its last
/// evaluation at the headline goal. Reads the run directories only.
pub fn local_status(reg: &goalspace_core::Registry, runs: &[RunConfig]) -> Vec<RunStanding> {
    let mut out: Vec<RunStanding> = runs
        .iter()
        .map(|r| {
            let d = r.run_dir();
            let log = queue_dir(r).join(format!("{}.log", stem(r)));
            let ck = crate::sweep::slurm::checkpoint_step(&d);
            let holder = lock_holder(&d.with_extension("lock"));
            let failed = || {
                let line = error_line(&log);
                (log.exists() && line.starts_with("error")).then_some(line)
            };
            let (state, detail) = match plan(reg, r) {
                Start::Done => (Stand::Done, String::new()),
                Start::Conflict(why) => (Stand::Conflict, why),
                _ if holder.is_some() => (Stand::Running, format!("pid {}", holder.unwrap_or(0))),
                _ => match failed() {
                    Some(line) => (Stand::Failed, format!("{line} — log: {}", log.display())),
                    None if ck.is_some() => {
                        (Stand::Interrupted, "resumes from its checkpoint at the next sweep".into())
                    }
                    None => (Stand::NotStarted, String::new()),
                },
            };
            let step = match state {
                Stand::Done => Some(r.train.steps),
                Stand::NotStarted => None,
                _ => last_logged_step(&d).into_iter().chain(ck).max(),
            };
            let segments =
                crate::rundir::provenance::Provenance::read(&d).map(|p| p.segments).unwrap_or_default();
            // A finished run's rate is typical of its whole history, so one slow segment (cores
            // shared for a while) does not stand for it in its peers' estimates; any other run's
            // is its latest segment's (none yet: an estimate below).
            let rate = match state {
                Stand::Done | Stand::Conflict => steps_weighted_rate(&segments),
                _ => segments.last().and_then(|s| s.median_steps_per_s),
            };
            // Just resumed, no log of this segment yet: the run's own rate before, as an estimate.
            let earlier = || steps_weighted_rate(&segments[..segments.len().saturating_sub(1)]);
            RunStanding {
                dir: d.clone(),
                overrides: describe_overrides(&r.overrides),
                state,
                detail,
                step,
                steps: r.train.steps,
                rate,
                estimated_rate: if rate.is_none() { earlier() } else { None },
                group: (r.env.name.clone(), r.representation.name.clone()),
                headline: crate::rundir::discover::last_headline(reg, &d),
            }
        })
        .collect();
    estimate_rates(&mut out);
    out
}

/// The body an env's agent has: its name before the first `_` (`ant_push` → `ant`). Envs of one
/// body cost about the same per step (the physics and the networks' shapes), whatever the maze.
pub(crate) fn body(env: &str) -> &str {
    env.split('_').next().unwrap_or(env)
}

/// An estimated rate for each run without a measured one: its own earlier segments' if it has
/// them, else the median over its sweep's runs of the same env and representation, the same env,
/// the same body and representation, the same body (Ant Push's first run takes Ant Maze's rate).
pub(crate) fn estimate_rates(out: &mut [RunStanding]) {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| goalspace_analysis::aggregate::quantile_sorted(&v, 0.5))
    };
    // Peers' measured rates first; right after a resume no run has one, so then their own
    // earlier segments' rates (still measured, only older).
    let rates = |same: &dyn Fn(&RunStanding) -> bool| {
        let peers = || out.iter().filter(|p| same(p));
        median(peers().filter_map(|p| p.rate).collect())
            .or_else(|| median(peers().filter_map(|p| p.estimated_rate).collect()))
    };
    let estimates: Vec<Option<f64>> = out
        .iter()
        .map(|p| {
            if p.rate.is_some() {
                return None;
            }
            let (env, rep) = (&p.group.0, &p.group.1);
            p.estimated_rate
                .or_else(|| rates(&|q| q.group == p.group))
                .or_else(|| rates(&|q| &q.group.0 == env))
                .or_else(|| rates(&|q| body(&q.group.0) == body(env) && &q.group.1 == rep))
                .or_else(|| rates(&|q| body(&q.group.0) == body(env)))
        })
        .collect();
    for (p, e) in out.iter_mut().zip(estimates) {
        p.estimated_rate = e;
    }
}
