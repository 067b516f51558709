//! Running Rust work with the GIL released: the work runs on a thread of its own (in a rayon
//! pool of `threads` workers when given), while the calling thread waits, checks for Ctrl-C
//! and calls the progress callback. Python is touched only by the calling thread, so Ctrl-C is
//! seen (signals are handled on the main thread) and a callback never runs inside the numerics.

use dem_runner::run::{Monitor, RunMonitor};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

/// Progress and the stop flag, shared between the work and the waiting thread.
#[derive(Default)]
pub(crate) struct Watch {
    done: AtomicUsize,
    total: AtomicUsize,
    stop: AtomicBool,
}

impl Watch {
    /// Records progress.
    pub(crate) fn report(&self, done: usize, total: usize) {
        self.total.store(total, Ordering::Relaxed);
        self.done.store(done, Ordering::Relaxed);
    }

    /// Whether the work should stop.
    pub(crate) fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

struct WatchMonitor(Arc<Watch>);

impl RunMonitor for WatchMonitor {
    fn progress(&self, step: usize, steps: usize) {
        self.0.report(step, steps);
    }
    fn cancelled(&self) -> bool {
        self.0.stopped()
    }
}

/// A run monitor that reports into `watch`.
pub(crate) fn monitor(watch: &Arc<Watch>) -> Monitor {
    Monitor(Arc::new(WatchMonitor(watch.clone())))
}

/// How often the waiting thread looks at Ctrl-C and progress.
const POLL: Duration = Duration::from_millis(50);

/// Runs `work` with the GIL released; see the module. Returns the work's own result, or the
/// Python error that stopped it (KeyboardInterrupt, or what the progress callback raised).
pub(crate) fn run_detached<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    progress: Option<&Bound<'_, PyAny>>,
    work: impl FnOnce(&Arc<Watch>) -> T + Send,
) -> PyResult<T> {
    let pool = match threads {
        Some(0) => return Err(PyValueError::new_err("threads must be at least 1 (None: all cores)")),
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| PyRuntimeError::new_err(format!("creating {n} worker threads: {e}")))?,
        ),
        None => None,
    };
    let watch = Arc::new(Watch::default());
    let finished = AtomicBool::new(false);
    let waiting = std::thread::current();
    let mut interrupted: Option<PyErr> = None;
    let mut reported = (usize::MAX, usize::MAX);
    let joined = std::thread::scope(|scope| {
        let (w, finished, waiting) = (watch.clone(), &finished, waiting.clone());
        let handle = scope.spawn(move || {
            // Set even when the work panics, so that the waiting thread stops waiting.
            struct Done<'a>(&'a AtomicBool, std::thread::Thread);
            impl Drop for Done<'_> {
                fn drop(&mut self) {
                    self.0.store(true, Ordering::Release);
                    self.1.unpark();
                }
            }
            let _done = Done(finished, waiting);
            match &pool {
                Some(p) => p.install(|| work(&w)),
                None => work(&w),
            }
        });
        loop {
            let finished = py.detach(|| {
                if !finished.load(Ordering::Acquire) {
                    std::thread::park_timeout(POLL);
                }
                finished.load(Ordering::Acquire)
            });
            if interrupted.is_none()
                && let Err(e) = py.check_signals()
            {
                interrupted = Some(e);
                watch.stop.store(true, Ordering::Relaxed);
            }
            if let (Some(cb), None) = (progress, &interrupted) {
                let now = (watch.done.load(Ordering::Relaxed), watch.total.load(Ordering::Relaxed));
                if now != reported && now.1 > 0 {
                    reported = now;
                    if let Err(e) = cb.call1(now) {
                        interrupted = Some(e);
                        watch.stop.store(true, Ordering::Relaxed);
                    }
                }
            }
            if finished {
                break;
            }
        }
        handle.join()
    });
    if let Some(e) = interrupted {
        return Err(e);
    }
    joined.map_err(|_| {
        PyRuntimeError::new_err("internal error: the bemdem worker panicked (please report this case)")
    })
}
