//! A time budget of the training step by component, for `goalspace bench --profile`: scopes
//! (the low-level update, the meta update, relabelling, the env step, …) and, inside them, the
//! network operations of `core::nn` (forward, backward, Adam, Polyak). Off by default; when off
//! a span is one relaxed atomic load.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

static ON: AtomicBool = AtomicBool::new(false);

thread_local! {
    static SCOPE: RefCell<&'static str> = const { RefCell::new("(outside any scope)") };
    static ACC: RefCell<Vec<(&'static str, &'static str, f64, u64)>> = const { RefCell::new(Vec::new()) };
    static MATMULS: RefCell<Vec<(&'static str, MatmulShape, u64)>> = const { RefCell::new(Vec::new()) };
}

/// A matrix multiply as `core::nn::matmul_in` takes it: m, n, k, ta, tb, bf16.
pub type MatmulShape = (usize, usize, usize, bool, bool, bool);

/// Count one multiply of this shape against the current scope (`bench --profile`'s FLOPs and
/// its GEMM-bound limit: each shape is timed alone afterwards).
#[inline]
pub fn matmul(shape: MatmulShape) {
    if !ON.load(Ordering::Relaxed) {
        return;
    }
    let scope = SCOPE.with(|s| *s.borrow());
    MATMULS.with(|a| {
        let mut a = a.borrow_mut();
        match a.iter_mut().find(|e| e.0 == scope && e.1 == shape) {
            Some(e) => e.2 += 1,
            None => a.push((scope, shape, 1)),
        }
    });
}

/// (scope, shape, calls) of the multiplies recorded on this thread, and clear them.
pub fn take_matmuls() -> Vec<(&'static str, MatmulShape, u64)> {
    MATMULS.with(|a| std::mem::take(&mut *a.borrow_mut()))
}

/// Start or stop recording on this process (the totals stay until `take`).
pub fn enable(on: bool) {
    ON.store(on, Ordering::Relaxed);
}

fn add(scope: &'static str, op: &'static str, secs: f64) {
    ACC.with(|a| {
        let mut a = a.borrow_mut();
        match a.iter_mut().find(|e| e.0 == scope && e.1 == op) {
            Some(e) => {
                e.2 += secs;
                e.3 += 1;
            }
            None => a.push((scope, op, secs, 1)),
        }
    });
}

/// A timed network operation inside the current scope.
pub struct Op {
    name: &'static str,
    t0: Option<Instant>,
}

pub fn op(name: &'static str) -> Op {
    Op { name, t0: ON.load(Ordering::Relaxed).then(Instant::now) }
}

impl Drop for Op {
    fn drop(&mut self) {
        if let Some(t0) = self.t0 {
            add(SCOPE.with(|s| *s.borrow()), self.name, t0.elapsed().as_secs_f64());
        }
    }
}

/// A component of the step: operations inside it are charged to it, and its own total is kept
/// as the op `total`. Scopes nest; the inner one is charged until it ends.
pub struct Scope {
    name: &'static str,
    outer: &'static str,
    t0: Option<Instant>,
}

pub fn scope(name: &'static str) -> Scope {
    let on = ON.load(Ordering::Relaxed);
    let outer = if on { SCOPE.with(|s| std::mem::replace(&mut *s.borrow_mut(), name)) } else { "" };
    Scope { name, outer, t0: on.then(Instant::now) }
}

impl Drop for Scope {
    fn drop(&mut self) {
        if let Some(t0) = self.t0 {
            let secs = t0.elapsed().as_secs_f64();
            add(self.name, "total", secs);
            // The outer scope's own time excludes this one's.
            add(self.outer, "nested scopes", secs);
            SCOPE.with(|s| *s.borrow_mut() = self.outer);
        }
    }
}

/// (scope, operation, seconds, calls) recorded on this thread, and clear them.
pub fn take() -> Vec<(&'static str, &'static str, f64, u64)> {
    ACC.with(|a| std::mem::take(&mut *a.borrow_mut()))
}
