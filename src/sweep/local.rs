//! Running a sweep's runs N at a time, each its own `goalspace run` process that dies with the sweep.

#[allow(unused_imports)]
use super::*;

pub(crate) struct Running {
    pub(crate) idx: usize,
    pub(crate) child: Child,
    pub(crate) started: Instant,
    pub(crate) log: PathBuf,
    pub(crate) resumed: bool,
}

pub(crate) fn spawn(r: &RunConfig, resume: bool, overwrite: bool) -> anyhow::Result<(Child, PathBuf)> {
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
pub(crate) fn die_with_parent(c: &mut Command) {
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
pub(crate) fn die_with_parent(_c: &mut Command) {}

/// The last non-empty line of a failed run's log that says what went wrong.
pub(crate) fn error_line(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .rev()
        .find(|l| l.starts_with("error"))
        .or_else(|| text.lines().rev().find(|l| !l.trim().is_empty()))
        .unwrap_or("no output")
        .trim()
        .to_string()
}

/// Every declared execution switch off (`parallel = false`): with several runs at a time the
/// cores are taken, and a second thread per run only competes (the numbers are the same).
pub fn single_threaded(r: &RunConfig) -> RunConfig {
    let mut r = r.clone();
    r.agent.single_threaded();
    r.representation.single_threaded();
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
                        state: Ended::Conflict(why),
                        seconds: 0.0,
                    });
                    continue;
                }
                Start::Done => {
                    status[i] = Some(Status {
                        dir: r.run_dir(),
                        overrides: describe_overrides(&r.overrides),
                        state: Ended::Skipped,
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
                        state: Ended::NotStarted(format!("{e:#}")),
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
                        Ended::Done { resumed: job.resumed }
                    } else {
                        Ended::Failed {
                            code: code.to_string(),
                            error: error_line(&job.log),
                            log: job.log.clone(),
                        }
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
