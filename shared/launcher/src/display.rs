//! What `gcnloc run` shows while it runs: a progress bar per service on a terminal, a plain
//! line per service every 2 s otherwise.

use crate::instance::{Instance, Phase};
use crate::monitor::Monitor;
use gcnloc_contract::messages::{ServiceState, StatsMessage};
use indicatif::MultiProgress;
use std::time::{Duration, Instant};

/// Where output lines go: above the progress bars on a terminal, plain stderr otherwise.
#[derive(Clone)]
pub(crate) struct Console {
    pub(crate) bars: Option<MultiProgress>,
}

impl Console {
    pub(crate) fn line(&self, s: &str) {
        match &self.bars {
            Some(mp) => {
                let _ = mp.println(s);
            }
            None => eprintln!("{s}"),
        }
    }
}

/// Live progress: bars on a terminal, a plain line per service every 2 s otherwise. The
/// source's line also carries the live top-1 of every scored topic (the teacher's
/// `rank/*`, the student's `localization`) when the ground truth is known.
pub(crate) fn show(
    console: &Console,
    instances: &[Instance],
    monitors: &[Monitor],
    last_plain: &mut Instant,
) {
    let plain = console.bars.is_none() && last_plain.elapsed() >= Duration::from_secs(2);
    let accuracy: Vec<String> = monitors
        .iter()
        .filter_map(|m| {
            let (scored, correct) = m.read(|t| (t.scored, t.correct));
            (scored > 0)
                .then(|| format!("{} {:.3}", m.topic.name(), correct as f64 / scored as f64))
        })
        .collect();
    for inst in instances {
        let Some(s) = inst.current() else { continue };
        let mut line = status_line(inst, s);
        if inst.role().source && !accuracy.is_empty() {
            line.push_str(&format!("; live top-1: {}", accuracy.join(", ")));
        }
        if let Some(bar) = &inst.bar {
            if inst.role().source && s.progress_total > 0 {
                bar.set_length(s.progress_total);
                bar.set_position(s.progress_done);
            }
            bar.set_message(line);
        } else if plain {
            eprintln!("{:>10} {line}", inst.label);
        }
    }
    if plain {
        *last_plain = Instant::now();
    }
}

fn status_line(inst: &Instance, s: &StatsMessage) -> String {
    let quiet = inst
        .incarnations
        .last()
        .map_or(Duration::ZERO, |c| c.last_heard.elapsed());
    let state = match (inst.phase, s.state()) {
        (Phase::Backoff(_), _) => "restarting".to_string(),
        (Phase::Starting, _) => "starting".to_string(),
        (_, Some(ServiceState::Finished)) | (Phase::Finished, _) => "finished".to_string(),
        (_, Some(ServiceState::Waiting)) if quiet <= Duration::from_secs(3) => {
            "waiting for its peer".to_string()
        }
        // A report is due every second: say how long this one has been silent rather than
        // repeat its last rate.
        _ if quiet > Duration::from_secs(3) => {
            format!("no report for {:.0} s", quiet.as_secs_f64())
        }
        _ => "running".to_string(),
    };
    format!(
        "{state}: {} done, {:.1}/s, p50 {:.0} µs, p99 {:.0} µs, dropped {}, skipped {}, queue {}, restarts {}",
        s.processed, s.window_rate_hz, s.window_p50_us, s.window_p99_us,
        inst.reported(|m| m.dropped), inst.reported(|m| m.skipped), s.queue_depth, inst.restarts
    )
}
