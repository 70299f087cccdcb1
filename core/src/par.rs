//! Two-way fork/join for the networks' independent passes (f and φ, the halves of the
//! relabelling forward pass) on a persistent helper thread that spins between jobs.
//!
//! Why not a fresh thread or rayon: on the 2-core VM waking an idle thread costs 50–90 µs
//! (measured: `both` of two 100 µs jobs took 150–190 µs through rayon), and a norl update makes
//! three such calls ≈ 0.3 ms apart. The helper spins for `SPIN` after each job, so the calls of
//! one update find it awake, and parks after that, so it takes no CPU between updates. A fresh
//! thread per call is worse still: gemm keeps its packing buffers per thread.

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// How long the helper stays awake after a job, waiting for the next.
const SPIN: Duration = Duration::from_micros(500);

const IDLE: u8 = 0;
const CLAIMED: u8 = 1;
const READY: u8 = 2;
const DONE: u8 = 3;

type Job = *mut (dyn FnMut() + Send + 'static);

/// The x86 MXCSR bits that flush denormal results to zero (FTZ, bit 15) and read denormal inputs
/// as zero (DAZ, bit 6).
#[cfg(target_arch = "x86_64")]
const FTZ_DAZ: u32 = 0x8040;

/// This thread's floating-point control word (0 where there is none to read).
pub fn fp_mode() -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        let mut csr: u32 = 0;
        // SAFETY: stmxcsr stores the 32-bit control register to the given address.
        unsafe { std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack, preserves_flags)) };
        csr
    }
    #[cfg(not(target_arch = "x86_64"))]
    0
}

/// Set this thread's floating-point control word (a value `fp_mode` returned).
pub fn set_fp_mode(csr: u32) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: ldmxcsr loads a control word read by stmxcsr (possibly with FTZ/DAZ set), which
    // changes rounding of denormals only; no exception is unmasked.
    unsafe {
        std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, preserves_flags))
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = csr;
}

/// Flush denormals to zero on this thread (and on the helper while it runs this thread's jobs),
/// as TensorFlow's CPU kernels do for the reference. Without it a long run slows down ≈ 2×: Adam's
/// second moments of rarely-used weights decay into the denormal range, where every operation on
/// them takes ≈ 100 cycles (measured: 48 % of an ant run's time in Adam at 450k steps).
pub fn flush_denormals() {
    #[cfg(target_arch = "x86_64")]
    set_fp_mode(fp_mode() | FTZ_DAZ);
}

struct Helper {
    state: AtomicU8,
    /// Written by the claimant between CLAIMED and READY, read by the helper between READY and
    /// DONE: never both at once.
    job: UnsafeCell<Option<Job>>,
    /// The claimant's floating-point mode, set on the helper for its job (same bits as serial).
    mode: std::sync::atomic::AtomicU32,
    panicked: AtomicBool,
    /// None where no thread could be started: then `both` runs serially.
    thread: OnceLock<Option<Thread>>,
}

// SAFETY: `job` is handed over by the state machine above (Release/Acquire on `state`).
unsafe impl Sync for Helper {}

static HELPER: Helper = Helper {
    state: AtomicU8::new(IDLE),
    job: UnsafeCell::new(None),
    mode: std::sync::atomic::AtomicU32::new(0),
    panicked: AtomicBool::new(false),
    thread: OnceLock::new(),
};

fn helper() -> Option<&'static Thread> {
    let h = &HELPER;
    let t = h.thread.get_or_init(|| {
        std::thread::Builder::new()
            .name("goalspace-helper".into())
            .spawn(|| helper_loop(&HELPER))
            .map(|j| j.thread().clone())
            .ok()
    });
    t.as_ref().filter(|t| t.id() != std::thread::current().id())
}

fn helper_loop(h: &'static Helper) {
    loop {
        let since = Instant::now();
        while h.state.load(Ordering::Acquire) != READY {
            if since.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                std::thread::park();
            }
        }
        // SAFETY: READY means the claimant stored a job that stays alive until we say DONE.
        let job = unsafe { (*h.job.get()).take() };
        if let Some(job) = job {
            set_fp_mode(h.mode.load(Ordering::Relaxed));
            // SAFETY: as above; the claimant waits for DONE before its closure goes out of scope.
            let f = unsafe { &mut *job };
            if catch_unwind(AssertUnwindSafe(f)).is_err() {
                h.panicked.store(true, Ordering::Relaxed);
            }
        }
        h.state.store(DONE, Ordering::Release);
    }
}

/// Run `a` and `b`; when `parallel`, `a` on the caller's thread and `b` on the helper. When the
/// helper is busy (another thread is inside `both`, as in parallel tests) both run here, one
/// after the other. The same numbers either way; a panic in either is re-raised here.
pub fn both(parallel: bool, a: impl FnOnce() + Send, b: impl FnOnce() + Send) {
    let h = &HELPER;
    let thread = if parallel { helper() } else { None };
    let claimed = thread.is_some()
        && h.state.compare_exchange(IDLE, CLAIMED, Ordering::Acquire, Ordering::Relaxed).is_ok();
    let Some(thread) = thread.filter(|_| claimed) else {
        a();
        b();
        return;
    };
    let mut b = Some(b);
    let mut call = move || {
        if let Some(b) = b.take() {
            b()
        }
    };
    let ptr: *mut (dyn FnMut() + Send + '_) = &mut call;
    // SAFETY: only the lifetime is erased; we wait below for DONE, after which the helper no
    // longer touches `call`, before `call` (and what `b` borrows) goes out of scope.
    let ptr: Job = unsafe { std::mem::transmute(ptr) };
    unsafe { *h.job.get() = Some(ptr) };
    h.mode.store(fp_mode(), Ordering::Relaxed);
    h.state.store(READY, Ordering::Release);
    thread.unpark();
    let ra = catch_unwind(AssertUnwindSafe(a));
    while h.state.load(Ordering::Acquire) != DONE {
        std::hint::spin_loop();
    }
    let pb = h.panicked.swap(false, Ordering::Relaxed);
    h.state.store(IDLE, Ordering::Release);
    if let Err(e) = ra {
        resume_unwind(e);
    }
    assert!(!pb, "the helper thread's half of `both` panicked");
}

#[cfg(test)]
mod tests {
    use super::both;

    /// One test, so no other test of this crate holds the helper meanwhile.
    #[test]
    fn both_runs_its_halves_re_raises_panics_and_serves_concurrent_callers() {
        for parallel in [true, false] {
            let mut on_helper = 0;
            for n in 0..200 {
                let (mut x, mut y, mut name) = (vec![0u64; 64], vec![0u64; 64], None);
                both(
                    parallel,
                    || x.iter_mut().for_each(|v| *v += n),
                    || {
                        y.iter_mut().for_each(|v| *v += 2 * n);
                        name = std::thread::current().name().map(String::from);
                    },
                );
                assert!(x.iter().all(|&v| v == n) && y.iter().all(|&v| v == 2 * n));
                on_helper += (name.as_deref() == Some("goalspace-helper")) as usize;
            }
            assert_eq!(
                on_helper,
                if parallel { 200 } else { 0 },
                "b ran on the helper {on_helper} times of 200"
            );
        }
        let r = std::panic::catch_unwind(|| both(true, || {}, || panic!("b")));
        assert!(r.is_err());
        let r = std::panic::catch_unwind(|| both(true, || panic!("a"), || {}));
        assert!(r.is_err());
        // The helper is usable afterwards, and by several threads at once (one holds it, the
        // others run both halves themselves).
        let mut v = 0;
        both(true, || {}, || v = 7);
        assert_eq!(v, 7);
        // The helper computes in the caller's floating-point mode: a denormal result is kept
        // by default and flushed after `flush_denormals`, on both halves alike.
        let tiny = std::hint::black_box(1e-20f32);
        for flush in [false, true] {
            std::thread::scope(|s| {
                s.spawn(move || {
                    if flush {
                        super::flush_denormals();
                    }
                    let (mut a, mut b) = (1.0f32, 1.0f32);
                    both(true, || a = tiny * tiny, || b = tiny * tiny);
                    assert_eq!(a.to_bits(), b.to_bits());
                    assert_eq!(a == 0.0, flush, "1e-40 is a denormal unless flushed: {a:e}");
                });
            });
        }
        std::thread::scope(|s| {
            for t in 0..4u64 {
                s.spawn(move || {
                    for _ in 0..500 {
                        let (mut a, mut b) = (0u64, 0u64);
                        both(true, || a = t, || b = t + 1);
                        assert_eq!((a, b), (t, t + 1));
                    }
                });
            }
        });
    }
}
