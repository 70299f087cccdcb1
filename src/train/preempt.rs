//! Stopping a run cleanly on a signal. SIGTERM is what Slurm sends on preemption, on
//! `scontrol requeue` and on `scancel` (and what `kill` sends); SIGUSR1 is the warning a Slurm
//! task asks for before its time limit (`sbatch --signal=B:USR1@N`). Either makes the training
//! loop write its checkpoint and tables at the next step boundary and stop; `--resume` then
//! continues from there with no evaluation row lost or written twice.

use std::path::PathBuf;
use std::sync::atomic::{AtomicI32, Ordering};

static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    SIGNAL.store(sig, Ordering::Relaxed);
}

/// Catch SIGTERM and SIGUSR1 from here on (for the training loop to check between steps).
pub fn install() {
    #[cfg(unix)]
    // SAFETY: `on_signal` only stores to an atomic, which is async-signal-safe.
    unsafe {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGTERM, handler);
        libc::signal(libc::SIGUSR1, handler);
    }
}

/// The signal received since `install`, if any.
pub fn requested() -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

pub fn name(sig: i32) -> &'static str {
    match sig {
        libc::SIGTERM => "SIGTERM",
        libc::SIGUSR1 => "SIGUSR1",
        _ => "a signal",
    }
}

/// Run `cmd` to its end with SIGTERM ignored in it. `scontrol requeue` of the job it runs in
/// makes Slurm send SIGTERM to every process of the job, scontrol's own included, often before
/// scontrol has returned: a default SIGTERM would then report a requeue that took place as a
/// failure. An ignored signal stays ignored across exec; Slurm's SIGKILL after KillWait still ends it.
pub fn status_ignoring_sigterm(cmd: &mut std::process::Command) -> std::io::Result<std::process::ExitStatus> {
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: between fork and exec only `signal`, which is async-signal-safe, is called.
        unsafe {
            cmd.pre_exec(|| {
                libc::signal(libc::SIGTERM, libc::SIG_IGN);
                Ok(())
            });
        }
    }
    cmd.status()
}

/// A run that stopped on a signal after writing its checkpoint.
#[derive(Debug)]
pub struct Preempted {
    pub signal: i32,
    pub step: u64,
    pub dir: PathBuf,
    /// Whether the run asked Slurm to requeue its task (the time-limit warning).
    pub requeued: bool,
}

impl std::fmt::Display for Preempted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} stopped by {} at step {}: checkpoint and tables written{}",
            self.dir.display(),
            name(self.signal),
            self.step,
            if self.requeued { "; its Slurm task is requeued" } else { "; --resume continues it" }
        )
    }
}

impl std::error::Error for Preempted {}

#[cfg(test)]
mod tests {
    use super::*;

    /// A command sent SIGTERM while it runs (as scontrol is by the requeue it asks for) still
    /// runs to its own exit status; without the guard the same command dies of the signal.
    #[cfg(unix)]
    #[test]
    fn a_command_sent_sigterm_runs_to_its_end() {
        let script = "kill -TERM $$; sleep 0.1; exit 3";
        let guarded = status_ignoring_sigterm(std::process::Command::new("sh").args(["-c", script])).unwrap();
        assert_eq!(guarded.code(), Some(3), "{guarded}");
        let plain = std::process::Command::new("sh").args(["-c", script]).status().unwrap();
        assert_eq!(plain.code(), None, "{plain}");
    }
}
