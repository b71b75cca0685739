//! The end of the global scan of [`super::estimate`] (its step 3), for progress reports: a
//! hook scoped to the calling thread, as the interrupt hook is ([`crate::interrupt`]).

use std::cell::RefCell;

/// What the global scan of an estimation did.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanReport {
    /// forward runs of the scan's grid (points per component, to the power of the components)
    pub points: u64,
    /// of which failed (an unstable state, a CFL violation...): dropped from the choice
    pub failed: u64,
    /// the objective at the start (NaN when the start's run failed)
    pub start: f64,
    /// the lowest objective of the start and the grid: where the local search starts
    pub best: f64,
    /// wall time of the scan, seconds
    pub seconds: f64,
}

type Hook = Box<dyn FnMut(&ScanReport)>;

thread_local! {
    static HOOK: RefCell<Option<Hook>> = const { RefCell::new(None) };
}

/// Run `f` with `hook` called at the end of every global scan that `f` runs on this thread
/// (the estimations of a batch run on other threads: they do not call it). The previous hook
/// of the thread is back afterwards, also when `f` panics.
pub fn with_scan_hook<R>(hook: impl FnMut(&ScanReport) + 'static, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Hook>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let prev = self.0.take();
            HOOK.with(|h| *h.borrow_mut() = prev);
        }
    }
    let prev = HOOK.with(|h| h.borrow_mut().replace(Box::new(hook)));
    let _restore = Restore(prev);
    f()
}

/// Call this thread's hook, if any, with `r`.
pub(crate) fn report(r: &ScanReport) {
    HOOK.with(|h| {
        // (taken out while it runs: a hook that starts an estimation does not re-enter itself)
        let taken = h.borrow_mut().take();
        if let Some(mut hook) = taken {
            hook(r);
            let mut slot = h.borrow_mut();
            if slot.is_none() {
                *slot = Some(hook);
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[test]
    fn the_hook_sees_the_reports_of_its_scope_only() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let r = ScanReport {
            points: 4,
            failed: 1,
            start: 2.0,
            best: 1.0,
            seconds: 0.5,
        };
        report(&r); // no hook: nothing
        let s = seen.clone();
        let out = with_scan_hook(
            move |r: &ScanReport| s.lock().unwrap().push(r.clone()),
            || {
                report(&r);
                // another thread: not this hook
                std::thread::scope(|sc| {
                    sc.spawn(|| report(&r));
                });
                7
            },
        );
        assert_eq!(out, 7);
        report(&r); // after the scope: nothing
        assert_eq!(*seen.lock().unwrap(), vec![r]);
    }
}
