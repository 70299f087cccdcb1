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

/// What happened to one run.
pub struct Status {
    pub dir: PathBuf,
    pub overrides: String,
    pub state: String,
    pub seconds: f64,
}

/// Where a sweep keeps each run's resolved manifest and log: `dir/experiment/.sweep/`.
fn queue_dir(r: &RunConfig) -> PathBuf {
    Path::new(&r.output.dir).join(&r.output.experiment).join(".sweep")
}

fn stem(r: &RunConfig) -> String {
    format!("{}-seed-{}", r.output.variant, r.train.seed)
}

/// How a run starts: skip, resume, or fresh (a directory without a checkpoint holds nothing to
/// keep, so it is started over).
pub(crate) enum Start {
    Done,
    /// Finished under other settings: neither skipped nor overwritten.
    Conflict(String),
    Resume,
    Fresh,
    Overwrite,
}

/// Why a finished run is not this manifest's answer. Where every difference is a setting the
/// run's config.toml does not name, the run was made by a goalspace without it, under the old
/// behaviour: that binary (provenance.json names it) takes the run as done; this one cannot.
fn conflict_reason(d: &Path, s: &crate::train::Saved) -> String {
    let diffs = s.differences.as_deref().unwrap_or_default();
    if !s.differences_unnamed {
        return format!("finished with other settings: {diffs}");
    }
    let by = crate::rundir::provenance::Provenance::read(d)
        .ok()
        .and_then(|p| p.segments.last().map(|g| g.commit.chars().take(7).collect::<String>()))
        .unwrap_or_else(|| "?".into());
    format!(
        "finished by a goalspace without these settings (commit {by}, provenance.json; its config.toml \
         does not name them): {diffs}; that binary takes it as done, this one with them --set to the saved values"
    )
}

pub(crate) fn plan(reg: &goalspace_core::Registry, r: &RunConfig) -> Start {
    let d = r.run_dir();
    if d.join("done").exists() {
        match crate::train::compare_saved(reg, r, false) {
            Ok(s) if s.differences.is_none() => {}
            Ok(s) => return Start::Conflict(conflict_reason(&d, &s)),
            Err(e) => {
                return Start::Conflict(format!("finished, but its config.toml cannot be compared: {e:#}"));
            }
        }
        // Same steps: finished. A raised train.steps continues from the checkpoint.
        let same = std::fs::read_to_string(d.join("config.toml"))
            .ok()
            .and_then(|s| s.parse::<toml::Table>().ok())
            .and_then(|t| t.get("train")?.get("steps")?.as_integer())
            == Some(r.train.steps as i64);
        return if same { Start::Done } else { Start::Resume };
    }
    let has_ckpt =
        d.join("checkpoint").join("run.bin").exists() || d.join("checkpoint.old").join("run.bin").exists();
    if has_ckpt {
        Start::Resume
    } else if d.exists() {
        Start::Overwrite
    } else {
        Start::Fresh
    }
}

/// Print the plan without running anything.
pub fn dry_run(reg: &goalspace_core::Registry, runs: &[RunConfig]) {
    for (i, r) in runs.iter().enumerate() {
        let conflict;
        let what = match plan(reg, r) {
            Start::Done => "skip (done)",
            Start::Conflict(why) => {
                conflict =
                    format!("CONFLICT, left as it is ({why}; --overwrite it or change output.variant)");
                conflict.as_str()
            }
            Start::Resume => "resume from its checkpoint",
            Start::Fresh => "start",
            Start::Overwrite => "start over (no checkpoint)",
        };
        println!("run {i}: {} -> {}: {what}", describe_overrides(&r.overrides), r.run_dir().display());
    }
}

struct Running {
    idx: usize,
    child: Child,
    started: Instant,
    log: PathBuf,
    resumed: bool,
}

fn spawn(r: &RunConfig, resume: bool, overwrite: bool) -> anyhow::Result<(Child, PathBuf)> {
    let q = queue_dir(r);
    std::fs::create_dir_all(&q).with_context(|| format!("creating {}", q.display()))?;
    let manifest = q.join(format!("{}.toml", stem(r)));
    std::fs::write(&manifest, r.to_toml_string())?;
    let log = q.join(format!("{}.log", stem(r)));
    let out = std::fs::File::create(&log)?;
    let mut c = Command::new(std::env::current_exe()?);
    c.arg("run").arg(&manifest).arg("--quiet");
    if resume {
        c.arg("--resume");
    }
    if overwrite {
        c.arg("--overwrite");
    }
    // The child must not read the sweep's own GOALSPACE_* overrides a second time: its manifest
    // is already resolved.
    for (k, _) in std::env::vars() {
        if k.starts_with("GOALSPACE_") {
            c.env_remove(k);
        }
    }
    c.stdout(out.try_clone()?).stderr(out).stdin(Stdio::null());
    die_with_parent(&mut c);
    Ok((c.spawn().with_context(|| format!("starting the run of {}", r.run_dir().display()))?, log))
}

#[cfg(target_os = "linux")]
fn die_with_parent(c: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe; it only sets this child's parent-death signal.
    unsafe {
        c.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_parent(_c: &mut Command) {}

/// The last non-empty line of a failed run's log that says what went wrong.
fn error_line(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .rev()
        .find(|l| l.starts_with("error"))
        .or_else(|| text.lines().rev().find(|l| !l.trim().is_empty()))
        .unwrap_or("no output")
        .trim()
        .to_string()
}

/// `parallel = false` in every section that has the setting: with several runs at a time the
/// cores are taken, and a second thread per run only competes (the numbers are the same).
pub fn single_threaded(r: &RunConfig) -> RunConfig {
    let mut r = r.clone();
    for s in [&mut r.agent.settings, &mut r.representation.settings] {
        if let Some(p) = s.get_mut("parallel").filter(|p| p.is_boolean()) {
            *p = serde_json::Value::Bool(false);
        }
    }
    r
}

/// Run every run, `jobs` at a time (each on one thread when `jobs` > 1); one status per run, in
/// manifest order.
pub fn run(reg: &goalspace_core::Registry, runs: &[RunConfig], jobs: usize) -> anyhow::Result<Vec<Status>> {
    let jobs = jobs.max(1);
    let owned: Vec<RunConfig>;
    let runs = if jobs > 1 {
        owned = runs.iter().map(single_threaded).collect();
        &owned[..]
    } else {
        runs
    };
    let mut status: Vec<Option<Status>> = (0..runs.len()).map(|_| None).collect();
    let mut pending: std::collections::VecDeque<usize> = (0..runs.len()).collect();
    let mut running: Vec<Running> = Vec::new();
    // Two runs of one sweep must not share a directory.
    let mut dirs: Vec<PathBuf> = runs.iter().map(|r| r.run_dir()).collect();
    dirs.sort();
    if let Some(w) = dirs.windows(2).find(|w| w[0] == w[1]) {
        anyhow::bail!("two runs of the sweep share {}; give them distinct seeds or variants", w[0].display());
    }
    while !pending.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let Some(i) = pending.pop_front() else { break };
            let r = &runs[i];
            let (resume, overwrite) = match plan(reg, r) {
                Start::Conflict(why) => {
                    status[i] = Some(Status {
                        dir: r.run_dir(),
                        overrides: describe_overrides(&r.overrides),
                        state: format!(
                            "CONFLICT ({why}); left as it is: --overwrite it or change output.variant"
                        ),
                        seconds: 0.0,
                    });
                    continue;
                }
                Start::Done => {
                    status[i] = Some(Status {
                        dir: r.run_dir(),
                        overrides: describe_overrides(&r.overrides),
                        state: "skipped (already done)".into(),
                        seconds: 0.0,
                    });
                    continue;
                }
                Start::Resume => (true, false),
                Start::Fresh => (false, false),
                Start::Overwrite => (false, true),
            };
            match spawn(r, resume, overwrite) {
                Ok((child, log)) => {
                    running.push(Running { idx: i, child, started: Instant::now(), log, resumed: resume })
                }
                Err(e) => {
                    status[i] = Some(Status {
                        dir: r.run_dir(),
                        overrides: describe_overrides(&r.overrides),
                        state: format!("failed to start: {e:#}"),
                        seconds: 0.0,
                    })
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
        let mut k = 0;
        while k < running.len() {
            let done = running[k].child.try_wait()?;
            match done {
                None => k += 1,
                Some(code) => {
                    let job = running.swap_remove(k);
                    let r = &runs[job.idx];
                    let state = if code.success() {
                        if job.resumed { "done (resumed from its checkpoint)".into() } else { "done".into() }
                    } else {
                        format!("FAILED ({}): {} — log: {}", code, error_line(&job.log), job.log.display())
                    };
                    status[job.idx] = Some(Status {
                        dir: r.run_dir(),
                        overrides: describe_overrides(&r.overrides),
                        state,
                        seconds: job.started.elapsed().as_secs_f64(),
                    });
                }
            }
        }
    }
    Ok(status.into_iter().map(|s| s.expect("every run has a status")).collect())
}

/// One run of a local sweep as `sweep status MANIFEST` reports it.
pub struct Progress {
    pub dir: PathBuf,
    pub overrides: String,
    /// done, running, failed, interrupted, not started or conflict.
    pub state: &'static str,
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

impl Progress {
    /// Seconds left at the run's own rate, for runs that are not finished.
    pub fn remaining_s(&self) -> Option<f64> {
        if matches!(self.state, "done" | "conflict") {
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
pub fn projected_ends(runs: &[Progress], jobs: usize) -> Vec<Option<(f64, bool)>> {
    let running = runs.iter().filter(|p| p.state == "running").count();
    // Each slot: (free at, lower bound).
    let mut slots: Vec<(f64, bool)> = Vec::new();
    let mut out = vec![None; runs.len()];
    for (i, p) in runs.iter().enumerate().filter(|(_, p)| p.state == "running") {
        let end = p.remaining_s().map_or((0.0, true), |r| (r, false));
        slots.push(end);
        out[i] = Some(end);
    }
    slots.resize(jobs.max(running).max(1), (0.0, false));
    let mut unknown = false;
    for (i, p) in runs.iter().enumerate() {
        if !matches!(p.state, "interrupted" | "not started") {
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
fn lock_holder(lock: &Path) -> Option<u32> {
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
fn lock_holder(_lock: &Path) -> Option<u32> {
    None
}

/// The step of the last row of a run's metrics.csv.
fn last_logged_step(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).ok()?;
    text.lines().rev().find(|l| !l.trim().is_empty())?.split(',').next()?.parse().ok()
}

/// The median of the segments' rates, each weighted by the steps it trained: the rate most of
/// the run's steps went at.
fn steps_weighted_rate(segments: &[crate::rundir::provenance::Segment]) -> Option<f64> {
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
pub fn local_status(reg: &goalspace_core::Registry, runs: &[RunConfig]) -> Vec<Progress> {
    let mut out: Vec<Progress> = runs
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
                Start::Done => ("done", String::new()),
                Start::Conflict(why) => ("conflict", why),
                _ if holder.is_some() => ("running", format!("pid {}", holder.unwrap_or(0))),
                _ => match failed() {
                    Some(line) => ("failed", format!("{line} — log: {}", log.display())),
                    None if ck.is_some() => {
                        ("interrupted", "resumes from its checkpoint at the next sweep".into())
                    }
                    None => ("not started", String::new()),
                },
            };
            let step = match state {
                "done" => Some(r.train.steps),
                "not started" => None,
                _ => last_logged_step(&d).into_iter().chain(ck).max(),
            };
            let segments = crate::rundir::provenance::Provenance::read(&d).map(|p| p.segments).unwrap_or_default();
            // A finished run's rate is typical of its whole history, so one slow segment (cores
            // shared for a while) does not stand for it in its peers' estimates; any other run's
            // is its latest segment's (none yet: an estimate below).
            let rate = match state {
                "done" | "conflict" => steps_weighted_rate(&segments),
                _ => segments.last().and_then(|s| s.median_steps_per_s),
            };
            // Just resumed, no log of this segment yet: the run's own rate before, as an estimate.
            let earlier = || steps_weighted_rate(&segments[..segments.len().saturating_sub(1)]);
            Progress {
                dir: d.clone(),
                overrides: describe_overrides(&r.overrides),
                state,
                detail,
                step,
                steps: r.train.steps,
                rate,
                estimated_rate: if rate.is_none() { earlier() } else { None },
                group: (r.env.name.clone(), r.representation.name.clone()),
                headline: crate::report::last_headline(reg, &d),
            }
        })
        .collect();
    estimate_rates(&mut out);
    out
}

/// The body an env's agent has: its name before the first `_` (`ant_push` → `ant`). Envs of one
/// body cost about the same per step (the physics and the networks' shapes), whatever the maze.
fn body(env: &str) -> &str {
    env.split('_').next().unwrap_or(env)
}

/// An estimated rate for each run without a measured one: its own earlier segments' if it has
/// them, else the median over its sweep's runs of the same env and representation, the same env,
/// the same body and representation, the same body (Ant Push's first run takes Ant Maze's rate).
fn estimate_rates(out: &mut [Progress]) {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| goalspace_analysis::aggregate::quantile_sorted(&v, 0.5))
    };
    // Peers' measured rates first; right after a resume no run has one, so then their own
    // earlier segments' rates (still measured, only older).
    let rates = |same: &dyn Fn(&Progress) -> bool| {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn run(state: &'static str, step: u64, steps: u64, rate: Option<f64>) -> Progress {
        Progress {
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

    fn of(env: &str, rep: &str, rate: Option<f64>) -> Progress {
        Progress { group: (env.into(), rep.into()), ..run("not started", 0, 100, rate) }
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
