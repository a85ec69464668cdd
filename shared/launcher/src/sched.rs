//! How an entry's processes are scheduled, from its pipeline entry: `cpus = [..]` (the CPUs
//! it may run on), `priority = N` (SCHED_FIFO at N, 1–99: it runs before every normal
//! process of the machine) and `lock_memory = true` (its memory is locked in RAM: no page of
//! it is swapped out or faulted in late). What a robot does to keep a localizer's latency
//! bounded beside its other processes. Checked when the file is read (`pipeline check`
//! says the same): a CPU this machine does not have, a priority out of range, or one this
//! user may not set (RLIMIT_RTPRIO without CAP_SYS_NICE), memory it may not lock
//! (RLIMIT_MEMLOCK without CAP_IPC_LOCK), each named. Affinity and policy are set in the
//! child before it runs the program (they survive exec); the lock is the program's own to
//! take (it does not survive exec): the launcher sets
//! [`gcnloc_transport::runtime::LOCK_MEMORY_ENV`] and the service's runtime locks before its
//! first frame.

use serde::Serialize;

/// An entry's scheduling settings.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Sched {
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cpus: Vec<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub priority: Option<i32>,
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub lock_memory: bool,
}

/// Whether this process has capability `bit` in effect (/proc/self/status `CapEff`).
fn has_capability(bit: u32) -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let hex = s
                .lines()
                .find_map(|l| l.strip_prefix("CapEff:"))?
                .trim()
                .to_string();
            u64::from_str_radix(&hex, 16).ok()
        })
        .is_some_and(|caps| caps & (1 << bit) != 0)
}

const CAP_IPC_LOCK: u32 = 14;
const CAP_SYS_NICE: u32 = 23;

fn soft_limit(resource: libc::__rlimit_resource_t) -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit(2) writes the struct it is given.
    let ok = unsafe { libc::getrlimit(resource, &mut r) } == 0;
    ok.then_some(r.rlim_cur)
}

impl std::fmt::Display for Sched {
    /// `CPUs [1], SCHED_FIFO 50, memory locked`, or `default` when nothing is asked.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        if !self.cpus.is_empty() {
            parts.push(format!("CPUs {:?}", self.cpus));
        }
        if let Some(p) = self.priority {
            parts.push(format!("SCHED_FIFO {p}"));
        }
        if self.lock_memory {
            parts.push("memory locked".to_string());
        }
        match parts.is_empty() {
            true => f.write_str("default"),
            false => f.write_str(&parts.join(", ")),
        }
    }
}

/// How process `pid` is scheduled now, read back from the kernel: the CPUs it may run on
/// (`Cpus_allowed_list` of /proc/PID/status), its policy and priority
/// (`sched_getscheduler`, `sched_getparam`); `None` once it is gone.
pub fn of_process(pid: u32) -> Option<String> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let cpus = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))?
        .trim()
        .to_string();
    let pid = pid as libc::pid_t;
    // SAFETY: sched_getscheduler(2) and sched_getparam(2) on a pid, the param written by the
    // kernel.
    let (policy, priority) = unsafe {
        let mut param = libc::sched_param { sched_priority: 0 };
        let policy = libc::sched_getscheduler(pid);
        if policy < 0 || libc::sched_getparam(pid, &mut param) != 0 {
            return None;
        }
        (policy, param.sched_priority)
    };
    let policy = match policy {
        libc::SCHED_FIFO => format!("SCHED_FIFO {priority}"),
        libc::SCHED_RR => format!("SCHED_RR {priority}"),
        libc::SCHED_OTHER => "SCHED_OTHER".to_string(),
        libc::SCHED_BATCH => "SCHED_BATCH".to_string(),
        libc::SCHED_IDLE => "SCHED_IDLE".to_string(),
        other => format!("policy {other}"),
    };
    Some(format!("CPUs {cpus}, {policy}"))
}

impl Sched {
    /// Whether anything is asked.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// What is wrong with the settings on this machine, for this user, if anything.
    pub fn check(&self) -> Result<(), String> {
        // SAFETY: sysconf(3) has no preconditions.
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize;
        if let Some(&cpu) = self.cpus.iter().find(|&&c| c >= online) {
            return Err(format!(
                "cpus = {:?}: this machine has CPUs 0 to {} (CPU {cpu} is not one)",
                self.cpus,
                online - 1
            ));
        }
        if let Some(p) = self.priority {
            // SAFETY: as above.
            let (lo, hi) = unsafe {
                (
                    libc::sched_get_priority_min(libc::SCHED_FIFO),
                    libc::sched_get_priority_max(libc::SCHED_FIFO),
                )
            };
            if !(lo..=hi).contains(&p) {
                return Err(format!(
                    "priority = {p}: SCHED_FIFO priorities are {lo} to {hi}"
                ));
            }
            let limit = soft_limit(libc::RLIMIT_RTPRIO).unwrap_or(0);
            if !has_capability(CAP_SYS_NICE) && (limit as i64) < i64::from(p) {
                return Err(format!(
                    "priority = {p}: this user may not run a process at a real-time priority \
                     above {limit} (RLIMIT_RTPRIO, `ulimit -r`; raise `rtprio` in \
                     /etc/security/limits.conf, or give CAP_SYS_NICE — systemd: \
                     LimitRTPRIO= or AmbientCapabilities=CAP_SYS_NICE)"
                ));
            }
        }
        if self.lock_memory && !has_capability(CAP_IPC_LOCK) {
            let limit = soft_limit(libc::RLIMIT_MEMLOCK).unwrap_or(0);
            if limit != libc::RLIM_INFINITY {
                return Err(format!(
                    "lock_memory = true: this user may lock {} KiB at most (RLIMIT_MEMLOCK, \
                     `ulimit -l`), less than a service holds; set it unlimited (`memlock` in \
                     /etc/security/limits.conf, systemd: LimitMEMLOCK=infinity) or give \
                     CAP_IPC_LOCK",
                    limit / 1024
                ));
            }
        }
        Ok(())
    }

    /// Applies affinity and policy to the calling process: in a child between fork and exec
    /// (async-signal-safe calls only).
    pub fn apply_in_child(&self) -> std::io::Result<()> {
        if !self.cpus.is_empty() {
            // SAFETY: a zeroed cpu_set_t is empty; CPU_SET writes within it for CPUs below
            // CPU_SETSIZE, which `check` keeps them to (they are online CPUs).
            unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                for &c in &self.cpus {
                    libc::CPU_SET(c, &mut set);
                }
                if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
        }
        if let Some(p) = self.priority {
            let param = libc::sched_param { sched_priority: p };
            // SAFETY: sched_setscheduler(2) on this process with a valid param.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(())
    }
}
