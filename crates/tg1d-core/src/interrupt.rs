//! Cancellation of long runs: a hook the caller installs, polled by the time loops.
//!
//! A caller (the Python binding, for Ctrl-C) installs an [`Interrupt`] for the work it runs on
//! this thread with [`with_interrupt`]. Every time loop (the forward steps of `simulate`, of a
//! misfit, of a gradient's two sweeps, of the tangent) asks it, through a [`Ticker`], once per
//! chunk of about [`CHECK_NODE_STEPS`] node-steps (one decrement and one branch per step
//! otherwise), and stops with [`Tg1dError::Interrupted`] when it says so. The parallel work of
//! the core (the global scan, `estimate_batch`) hands the hook on to its workers and, through
//! [`parallel`], keeps the calling thread polling it while the workers run. Without a hook
//! nothing is ever interrupted and the checks cost a thread-local read per chunk.
//!
//! The hook is asked from every thread of the work; a hook that must run on the caller's thread
//! (Python's signal check) does that part only there and answers from a flag elsewhere.

use crate::error::{Result, Tg1dError};
use std::cell::RefCell;
use std::sync::Arc;
use std::time::Duration;

/// Asked by the running work whether it should stop.
pub trait Interrupt: Send + Sync {
    /// `true` when the work should stop (asked every few thousand node-steps, from any thread
    /// of the work: keep it cheap; once `true`, it should stay `true`).
    fn interrupted(&self) -> bool;
}

/// About this many node-steps run between two checks of the hook (a step of `n` nodes counts
/// `n`; at least one check per step).
pub const CHECK_NODE_STEPS: usize = 8192;

thread_local! {
    static HOOK: RefCell<Option<Arc<dyn Interrupt>>> = const { RefCell::new(None) };
}

/// Restores the previous hook of the thread when dropped (also on unwinding).
struct Restore(Option<Arc<dyn Interrupt>>);

impl Drop for Restore {
    fn drop(&mut self) {
        let prev = self.0.take();
        HOOK.with(|h| *h.borrow_mut() = prev);
    }
}

/// Run `work` on this thread with `hook` installed (None: no hook); the previous hook is
/// restored afterwards.
pub fn with_interrupt<T>(hook: Option<Arc<dyn Interrupt>>, work: impl FnOnce() -> T) -> T {
    let prev = HOOK.with(|h| std::mem::replace(&mut *h.borrow_mut(), hook));
    let _restore = Restore(prev);
    work()
}

/// The hook installed on this thread, to hand on to other threads of the same work.
pub fn current() -> Option<Arc<dyn Interrupt>> {
    HOOK.with(|h| h.borrow().clone())
}

/// `Err(Tg1dError::Interrupted)` when the installed hook says the work should stop.
pub fn check() -> Result<()> {
    let stop = HOOK.with(|h| h.borrow().as_ref().is_some_and(|h| h.interrupted()));
    if stop {
        Err(Tg1dError::Interrupted)
    } else {
        Ok(())
    }
}

/// Counts the steps of a time loop and checks the hook once per chunk of
/// [`CHECK_NODE_STEPS`] node-steps; the first [`Ticker::tick`] checks.
pub struct Ticker {
    every: usize,
    left: usize,
}

impl Ticker {
    /// For a loop whose steps advance `nodes` nodes each.
    pub fn new(nodes: usize) -> Ticker {
        Ticker {
            every: (CHECK_NODE_STEPS / nodes.max(1)).max(1),
            left: 1,
        }
    }

    /// One step: every `every`-th call checks the hook.
    #[inline]
    pub fn tick(&mut self) -> Result<()> {
        self.left -= 1;
        if self.left == 0 {
            self.left = self.every;
            check()
        } else {
            Ok(())
        }
    }
}

/// Run `work` (which runs on rayon's workers) with this thread's hook handed on: when a hook
/// is installed and this thread is no rayon worker, `work` runs on a helper thread while this
/// one asks the hook every 10 ms (a hook that polls something only this thread can poll, such
/// as Python's signals, keeps doing so while the workers run). Without a hook, or from a rayon
/// worker, `work` runs here.
pub fn parallel<T: Send>(work: impl FnOnce() -> T + Send) -> T {
    let hook = current();
    let Some(h) = hook.clone() else {
        return work();
    };
    if rayon::current_thread_index().is_some() {
        return work();
    }
    let me = std::thread::current();
    std::thread::scope(|s| {
        let helper = s.spawn(|| {
            let out = with_interrupt(hook, work);
            me.unpark();
            out
        });
        while !helper.is_finished() {
            std::thread::park_timeout(Duration::from_millis(10));
            // the answer reaches the workers through the hook itself
            let _ = h.interrupted();
        }
        match helper.join() {
            Ok(v) => v,
            Err(p) => std::panic::resume_unwind(p),
        }
    })
}

/// `f` with this thread's hook installed on the thread that runs it (for closures handed to
/// rayon's workers).
pub fn handed_on<'a, A, T>(
    hook: &'a Option<Arc<dyn Interrupt>>,
    f: impl Fn(A) -> T + Sync + Send + 'a,
) -> impl Fn(A) -> T + Sync + Send + 'a {
    move |a| with_interrupt(hook.clone(), || f(a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

    struct Flag(AtomicBool, AtomicUsize);

    impl Interrupt for Flag {
        fn interrupted(&self) -> bool {
            self.1.fetch_add(1, Ordering::Relaxed);
            self.0.load(Ordering::Relaxed)
        }
    }

    #[test]
    fn a_hook_is_asked_once_per_chunk_and_restored_after() {
        let f = Arc::new(Flag(AtomicBool::new(false), AtomicUsize::new(0)));
        assert!(check().is_ok());
        with_interrupt(Some(f.clone()), || {
            let mut t = Ticker::new(CHECK_NODE_STEPS / 4);
            for _ in 0..8 {
                t.tick().unwrap();
            }
            assert_eq!(f.1.load(Ordering::Relaxed), 2);
            f.0.store(true, Ordering::Relaxed);
            assert_eq!(check(), Err(Tg1dError::Interrupted));
        });
        assert!(current().is_none());
        assert!(check().is_ok());
    }

    #[test]
    fn parallel_work_sees_the_hook_and_the_caller_keeps_asking() {
        use rayon::prelude::*;
        let f = Arc::new(Flag(AtomicBool::new(false), AtomicUsize::new(0)));
        let out: Vec<Result<()>> = with_interrupt(Some(f.clone()), || {
            let hook = current();
            parallel(|| {
                (0..4)
                    .into_par_iter()
                    .map(handed_on(&hook, |_: i32| {
                        std::thread::sleep(Duration::from_millis(30));
                        f.0.store(true, Ordering::Relaxed);
                        check()
                    }))
                    .collect()
            })
        });
        assert!(out.iter().all(|r| *r == Err(Tg1dError::Interrupted)));
        // asked by the workers and by the waiting caller
        assert!(f.1.load(Ordering::Relaxed) >= 5);
    }
}
