//! SIGINT/SIGTERM ask the bridge to stop (it finishes the step, writes its outputs and stats,
//! frees the FMU); SIGUSR1 asks for the stats. The handlers only set flags.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static STATS: AtomicBool = AtomicBool::new(false);
static GCS_STATS: AtomicBool = AtomicBool::new(false);

extern "C" fn on_stop(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

extern "C" fn on_stats(_: libc::c_int) {
    STATS.store(true, Ordering::SeqCst);
    GCS_STATS.store(true, Ordering::SeqCst);
}

/// Installs the handlers (once, at start-up).
pub fn install() {
    // SAFETY: the handlers are async-signal-safe (one atomic store each).
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_stop as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGTERM,
            on_stop as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGUSR1,
            on_stats as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Whether stats were asked for since the last call.
pub fn stats_requested() -> bool {
    STATS.swap(false, Ordering::SeqCst)
}

/// The same for the ground-station thread's counters.
pub fn gcs_stats_requested() -> bool {
    GCS_STATS.swap(false, Ordering::SeqCst)
}
