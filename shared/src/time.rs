//! Clocks. Stamps that cross process boundaries are nanoseconds of `CLOCK_REALTIME`
//! (the Unix epoch), so any process on the machine can compute a latency from them.

use std::time::{SystemTime, UNIX_EPOCH};

/// Now, in nanoseconds since the Unix epoch.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}
