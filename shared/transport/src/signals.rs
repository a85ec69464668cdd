//! The stop request of a process: SIGINT and SIGTERM set a flag instead of killing it, so a
//! service can finish the frame in hand, publish its last stats and release its shared memory.
//! (Apart from the runtime, so that the transport's blocking send can see it too.)

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::Once;

static TERMINATE: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);
static INSTALL: Once = Once::new();

extern "C" fn on_signal(signal: libc::c_int) {
    let _ = SIGNAL.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
    TERMINATE.store(true, Ordering::SeqCst);
}

/// Installs the SIGINT/SIGTERM handler (once per process). After it, the first such signal
/// sets [`termination_requested`] instead of killing the process, so a service can finish
/// the frame in hand, publish its last stats and release its shared memory.
pub fn install_signal_handler() {
    INSTALL.call_once(|| {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            // No SA_RESTART: a blocking wait returns early so the loop sees the request.
            sa.sa_flags = 0;
            libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
            libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
        }
    });
}

/// True once SIGINT or SIGTERM has been received (after [`install_signal_handler`]).
pub fn termination_requested() -> bool {
    TERMINATE.load(Ordering::SeqCst)
}

/// The first stop signal received (SIGINT or SIGTERM), if any.
pub fn termination_signal() -> Option<i32> {
    Some(SIGNAL.load(Ordering::SeqCst)).filter(|&s| s != 0)
}
