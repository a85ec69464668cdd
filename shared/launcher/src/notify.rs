//! systemd's service notifications (sd_notify(3)), spoken by `gcnloc run` when systemd (or
//! anything else) names a notify socket in `NOTIFY_SOCKET`: `READY=1` once every entry is
//! ready, `WATCHDOG=1` every half `WATCHDOG_USEC` while the pipeline's answers keep coming
//! (none while it is stuck, so systemd's `WatchdogSec` restarts a stuck localizer),
//! `STATUS=…` with what the run has done, and `STOPPING=1` when it stops. A datagram per
//! message, to a socket path or, for a name starting with `@`, an abstract socket.

use crate::monitor::Monitor;
use gcnloc_contract::topics::Topic;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::{Duration, Instant};

pub(crate) struct Notifier {
    socket: UnixDatagram,
    to: SocketAddr,
    /// Half the watchdog time systemd gave (`WATCHDOG_USEC` for this process), if any.
    ping_every: Option<Duration>,
    last_ping: Option<Instant>,
    /// When READY=1 went: the first answers may take a while (a sequence of W frames).
    ready_at: Option<Instant>,
    /// The watched topic's count at the last ping.
    pinged_at_count: u64,
    last_status: Option<Instant>,
}

/// How often STATUS= is sent.
const STATUS_EVERY: Duration = Duration::from_secs(5);

impl Notifier {
    /// The notifier of this process, when `NOTIFY_SOCKET` names one.
    pub(crate) fn from_env() -> Option<Self> {
        let name = std::env::var_os("NOTIFY_SOCKET")?;
        let name = name.to_string_lossy().into_owned();
        let to = match name.strip_prefix('@') {
            Some(abstract_name) => {
                use std::os::linux::net::SocketAddrExt as _;
                SocketAddr::from_abstract_name(abstract_name.as_bytes()).ok()?
            }
            None => SocketAddr::from_pathname(&name).ok()?,
        };
        // The watchdog is this process's only when WATCHDOG_PID is unset or names it.
        let ours = std::env::var("WATCHDOG_PID")
            .map_or(true, |p| p.trim() == std::process::id().to_string());
        let ping_every = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|u| u.trim().parse::<u64>().ok())
            .filter(|&u| u > 0 && ours)
            .map(|u| Duration::from_micros(u) / 2);
        Some(Self {
            socket: UnixDatagram::unbound().ok()?,
            to,
            ping_every,
            last_ping: None,
            ready_at: None,
            pinged_at_count: 0,
            last_status: None,
        })
    }

    fn send(&self, message: &str) {
        // Best effort, as sd_notify: a supervisor that went away does not stop the run.
        let _ = self.socket.send_to_addr(message.as_bytes(), &self.to);
    }

    pub(crate) fn ready(&mut self) {
        self.send("READY=1");
        self.ready_at = Some(Instant::now());
    }

    pub(crate) fn stopping(&self) {
        self.send("STOPPING=1");
    }

    /// Called every turn of the launcher's loop: a watchdog ping when one is due and the
    /// pipeline's answers (`localization`, or without one every topic's messages) moved since
    /// the last (or the run became ready less than a watchdog time ago), and the status.
    pub(crate) fn tick(&mut self, monitors: &[Monitor]) {
        let Some(ready_at) = self.ready_at else {
            return;
        };
        let answers = monitors.iter().any(|m| m.topic == Topic::Localization);
        let count: u64 = monitors
            .iter()
            .filter(|m| !answers || m.topic == Topic::Localization)
            .map(|m| m.read(|t| t.received))
            .sum();
        if let Some(every) = self.ping_every {
            let due = self.last_ping.is_none_or(|t| t.elapsed() >= every);
            let starting = ready_at.elapsed() < every * 2;
            if due && (count > self.pinged_at_count || starting) {
                self.send("WATCHDOG=1");
                self.last_ping = Some(Instant::now());
                self.pinged_at_count = count;
            }
        }
        if self.last_status.is_none_or(|t| t.elapsed() >= STATUS_EVERY) {
            let what = if answers { "localizations" } else { "messages" };
            self.send(&format!("STATUS=running: {count} {what}"));
            self.last_status = Some(Instant::now());
        }
    }
}
