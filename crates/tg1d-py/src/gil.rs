//! The one way the binding runs numerical work: the GIL released, Ctrl-C polled.
//!
//! [`detached`] installs an [`Interrupt`] as the core's cancellation hook
//! (`tg1d_core::interrupt`) for the work. The core asks it every few thousand node-steps, from
//! every thread of the work (the scan's and the batch's workers too); on the thread that called
//! (when it is Python's main thread, the only one Python delivers signals to) it takes the GIL
//! at most every [`POLL_INTERVAL`] and runs Python's signal handlers (`PyErr_CheckSignals`). A
//! `KeyboardInterrupt` (or any exception a handler raises) is kept, every thread of the work
//! then stops at its next check (`Tg1dError::Interrupted`), and the exception is raised when the
//! work returns. Other threads never take the GIL for this (no signal reaches them).

use crate::errors::Result;
use pyo3::marker::Ungil;
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::ThreadId;
use std::time::{Duration, Instant};

/// The longest time between two signal checks on the calling thread (about the latency of
/// Ctrl-C, plus one chunk of steps).
pub const POLL_INTERVAL: Duration = Duration::from_millis(20);

struct Inner {
    /// set once the work should stop (a signal handler raised, or a callback failed)
    stop: AtomicBool,
    /// the exception to raise after the work returns (the first one wins)
    failure: Mutex<Option<PyErr>>,
    /// the thread that polls Python's signals: the caller, when it is Python's main thread
    poller: Option<ThreadId>,
    /// the start, and the time of the last signal check in nanoseconds since then
    t0: Instant,
    last: AtomicU64,
}

/// What the work sees of Python while the GIL is released: a poll for Ctrl-C (and a place for
/// an exception raised by Python code it calls back, such as an estimation callback), raised
/// when the work returns.
#[derive(Clone)]
pub struct Interrupt {
    inner: Arc<Inner>,
}

impl Interrupt {
    fn new(poller: Option<ThreadId>) -> Interrupt {
        Interrupt {
            inner: Arc::new(Inner {
                stop: AtomicBool::new(false),
                failure: Mutex::new(None),
                poller,
                t0: Instant::now(),
                last: AtomicU64::new(0),
            }),
        }
    }

    /// Take the GIL for a moment and check for Ctrl-C (and other signals): `false` when the
    /// work should stop (the exception is kept and raised after the work returns).
    pub fn poll(&self) -> bool {
        if self.inner.stop.load(Ordering::Relaxed) {
            return false;
        }
        !self.inner.check_signals()
    }

    /// Keep `e` (the first one wins) to be raised after the work returns; the work stops.
    pub fn fail(&self, e: PyErr) {
        self.inner.fail(e);
    }

    fn take(&self) -> Option<PyErr> {
        self.inner.failure.lock().ok().and_then(|mut f| f.take())
    }
}

impl Inner {
    fn fail(&self, e: PyErr) {
        if let Ok(mut f) = self.failure.lock() {
            f.get_or_insert(e);
        }
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Run Python's signal handlers (on the main thread; elsewhere Python does nothing):
    /// `true` when one raised.
    fn check_signals(&self) -> bool {
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => false,
            Err(e) => {
                self.fail(e);
                true
            }
        }
    }
}

impl tg1d_core::interrupt::Interrupt for Inner {
    fn interrupted(&self) -> bool {
        if self.stop.load(Ordering::Relaxed) {
            return true;
        }
        if self.poller != Some(std::thread::current().id()) {
            return false;
        }
        let now = self.t0.elapsed().as_nanos() as u64;
        if now.saturating_sub(self.last.load(Ordering::Relaxed)) < POLL_INTERVAL.as_nanos() as u64 {
            return false;
        }
        self.last.store(now, Ordering::Relaxed);
        self.check_signals()
    }
}

/// Is the calling thread Python's main thread (the one signal handlers run on)?
fn on_main_thread(py: Python<'_>) -> bool {
    let Ok(threading) = py.import("threading") else {
        return false;
    };
    let ident = |f: &str| -> Option<u64> {
        let t = threading.getattr(f).ok()?.call0().ok()?;
        t.getattr("ident").ok()?.extract().ok()
    };
    matches!((ident("main_thread"), ident("current_thread")), (Some(a), Some(b)) if a == b)
}

/// Run `work` with the GIL released and the core's interrupt hook installed (see the module
/// documentation). `work` gets the [`Interrupt`] too (for callbacks into Python); an exception
/// it kept (Ctrl-C, a callback's) is raised when it returns, before its result is looked at; a
/// Ctrl-C pressed during work too short to reach a check is raised right after it.
pub fn detached<T, F>(py: Python<'_>, work: F) -> Result<T>
where
    F: Ungil + Send + FnOnce(&Interrupt) -> tg1d_core::Result<T>,
    T: Ungil + Send,
{
    let poller = on_main_thread(py).then(|| std::thread::current().id());
    let interrupt = Interrupt::new(poller);
    let hook: Arc<dyn tg1d_core::interrupt::Interrupt> = interrupt.inner.clone();
    let out = py.detach(|| tg1d_core::interrupt::with_interrupt(Some(hook), || work(&interrupt)));
    if let Some(e) = interrupt.take() {
        return Err(e.into());
    }
    py.check_signals()?;
    Ok(out?)
}
