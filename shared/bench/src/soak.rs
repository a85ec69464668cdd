//! `gcnloc bench soak`: the live pipeline for minutes or hours on looped frames, watched for
//! what grows.
//!
//! Method: the scene of `bench live` (a map and its default student from the bundled summer
//! frames, the 500 bundled winter frames resized to --size) with the source looping over the
//! frames (`--loop`, at --rate, discard backpressure as a camera) under `gcnloc run
//! --summary-every 1`, stopped with SIGTERM (systemd's stop) --minutes after its first pose.
//! Every second this process samples each process's resident memory (VmRSS of
//! /proc/PID/status), its open file descriptors (/proc/PID/fd) and the memory the namespace's
//! files hold in /dev/shm (allocated blocks, their sizes, and how many files: the shared
//! memory is flat when the files and their sizes stay and no file holds more than its size —
//! a pool's slot used for the first time touches pages it had reserved); the samples at the start
//! (the first pose), after the first minute (a third of a shorter run) and at the end are
//! reported, with each process's growth after the first minute. Per minute: poses, their
//! top-1 against each frame's ground truth, latency p50/p99 (the pose's arrival at this lossy
//! observer − the capture stamp of its sequence's last frame) and the messages lost on every
//! topic (the difference of the run's summary, rewritten every second, between minute marks).

use super::live::{cpu_seconds, frames_for, map_for, Launched, Scene, Top1};
use crate::BoxError;
use gcnloc_contract::dataflow::Policy;
use gcnloc_contract::messages::AttributeList;
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_transport::runtime::{create_node, ReleaseOnDrop, StatsReader};
use gcnloc_transport::stats::Histogram;
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::{FrameInput, Wake};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// How long the pipeline runs after its first pose, minutes (a fraction for a short
    /// check: 0.34 is about 20 s).
    #[arg(long, default_value_t = 30.0)]
    minutes: f64,
    /// The camera's frame size, WxH.
    #[arg(long, default_value = "1080x800", value_parser = gcnloc_contract::attributes::parse_wxh)]
    size: (u32, u32),
    /// The camera's frames per second.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// The attributes the teacher ranks and the student reads, over the shipped map's two
    /// teachers (the shipped pipeline's: rgb).
    #[arg(long, default_value = "rgb")]
    attributes: AttributeList,
    /// Where the map, the resized frames and the runs are kept (`bench live`'s, reused).
    #[arg(long, default_value_os_t = std::env::temp_dir().join("gcnloc-bench-live"))]
    dir: PathBuf,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    json: bool,
}

/// One look at the pipeline's processes and its shared memory.
#[derive(Debug, Clone, Default)]
struct Sample {
    /// Seconds since the first pose.
    at_s: f64,
    /// Per process (its service and instance, or `launcher`): pid, VmRSS kB, open fds.
    processes: BTreeMap<String, (u32, u64, u64)>,
    /// The namespace's files in /dev/shm: each one's size and the memory it holds (allocated
    /// blocks), bytes.
    shm: BTreeMap<PathBuf, (u64, u64)>,
}

impl Sample {
    /// Memory the namespace's files hold (allocated blocks), bytes.
    fn shm_bytes(&self) -> u64 {
        self.shm.values().map(|&(_, held)| held).sum()
    }

    /// The sizes of the namespace's files: what their segments reserve, bytes.
    fn shm_reserved(&self) -> u64 {
        self.shm.values().map(|&(size, _)| size).sum()
    }
}

#[derive(Debug, Serialize)]
struct ProcessRow {
    process: String,
    /// Its processes at the three marks (one pid, unless it was restarted).
    pids: Vec<u32>,
    /// VmRSS at the start, after the first minute and at the end, kB.
    rss_kb: [u64; 3],
    /// At the end against after the first minute, kB.
    rss_growth_after_first_minute_kb: i64,
    /// Open file descriptors at the three marks.
    fds: [u64; 3],
    /// CPU it used over the run (utime + stime), seconds.
    cpu_s: f64,
}

#[derive(Debug, Serialize)]
struct MinuteRow {
    minute: usize,
    seconds: f64,
    poses: u64,
    top1: f64,
    latency_ms_p50: f64,
    latency_ms_p99: f64,
    /// Messages lost on every topic in this minute.
    lost: u64,
}

#[derive(Debug, Serialize)]
struct Output {
    method: &'static str,
    size: String,
    rate_hz: f64,
    minutes: f64,
    attributes: String,
    /// The run's outcome and exit code (`gcnloc run`, stopped by SIGTERM).
    outcome: String,
    exit_code: i32,
    /// Messages lost on every topic over the whole run (its final table).
    lost: u64,
    /// Frames the camera sent (frame/rgb in the final table) and poses this observer took.
    frames: u64,
    poses: u64,
    /// Seconds after the first pose of the three marks: start, after the first minute, end.
    marks_s: [f64; 3],
    processes: Vec<ProcessRow>,
    /// Memory the namespace's files hold in /dev/shm (allocated blocks) at the marks, bytes;
    /// what they reserve (their sizes), bytes; and how many files.
    shm_bytes: [u64; 3],
    shm_reserved_bytes: [u64; 3],
    shm_files: [usize; 3],
    /// The files whose allocated blocks grew after the first minute: pages of a segment
    /// touched for the first time (a slot of a pool first used), within what it reserves.
    shm_touched: Vec<String>,
    /// The largest growth of a process's VmRSS after the first minute, kB.
    max_rss_growth_kb: i64,
    /// Every process's open fds the same after the first minute as at the end; the shared
    /// memory too: the same files of the same sizes, and never more held than they reserve.
    fds_flat: bool,
    shm_flat: bool,
    per_minute: Vec<MinuteRow>,
    machine: String,
}

/// VmRSS of a process, kB (None once it is gone).
fn rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Open file descriptors of a process (None once it is gone).
fn open_fds(pid: u32) -> Option<u64> {
    Some(std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64)
}

/// The namespace's files in /dev/shm: each one's size and the memory it holds (allocated
/// blocks).
fn shm_use(ns: &Namespace) -> BTreeMap<PathBuf, (u64, u64)> {
    use std::os::unix::fs::MetadataExt as _;
    gcnloc_transport::nodes::shm_files(ns)
        .into_iter()
        .filter_map(|(p, _)| {
            let m = std::fs::metadata(&p).ok()?;
            Some((p, (m.size(), m.blocks() * 512)))
        })
        .collect()
}

fn sample(pids: &BTreeMap<String, u32>, ns: &Namespace, at_s: f64) -> Sample {
    let processes = pids
        .iter()
        .filter_map(|(label, &pid)| Some((label.clone(), (pid, rss_kb(pid)?, open_fds(pid)?))))
        .collect();
    Sample {
        at_s,
        processes,
        shm: shm_use(ns),
    }
}

/// Messages lost on every topic, as the run's summary (rewritten while it runs) says now.
fn lost_so_far(summary: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(summary).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(
        v["topics"]
            .as_array()?
            .iter()
            .map(|t| t["lost"].as_u64().unwrap_or(0))
            .sum(),
    )
}

/// The poses of one minute.
#[derive(Default)]
struct Minute {
    poses: u64,
    top1: Top1,
    latency: Histogram,
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    if !(a.rate.is_finite() && a.rate > 0.0) {
        return Err(format!(
            "--rate must be a positive number of frames/s, not {}",
            a.rate
        )
        .into());
    }
    if !(a.minutes.is_finite() && a.minutes > 0.0) {
        return Err(format!("--minutes must be a positive number, not {}", a.minutes).into());
    }
    let scene = Scene {
        dir: a.dir.clone(),
        size: a.size,
        // The bundled winter frames once: the source loops over them.
        frames: 500,
        attributes: a.attributes.clone(),
        teachers: super::live::shipped_teachers()?,
        student_attributes: a.attributes.clone(),
        attribute_size: "map".into(),
        segment_size: gcnloc_contract::attributes::DEFAULT_SEGMENT_SIZE.into(),
        segment_instances: 2,
    };
    scene.check()?;
    std::fs::create_dir_all(&a.dir)?;
    let gcnloc = std::env::current_exe()?;
    let data = super::find_above("data/nordland")?;
    eprintln!("bench soak: the map and student for {} ...", a.attributes);
    let map = map_for(&scene, &gcnloc, &data.join("summer"))?;
    eprintln!("bench soak: the frames at {}x{} ...", a.size.0, a.size.1);
    let frames = frames_for(&scene, &data.join("winter"))?;

    let ns = Namespace::new(&format!("benchsoak{}", std::process::id()))?;
    let _release = ReleaseOnDrop(ns.clone());
    let node = create_node("bench-soak", &ns)?;
    let stats = StatsReader::open(&node, &ns)?;
    let mut answers = FrameInput::open_with(&node, &ns, Topic::Pose, Policy::Lossy, Wake::Park)?;
    let feed = format!(
        "\"--dataset\", \"nordland:{}\", \"--rate\", \"{}\", \"--loop\"",
        frames.display(),
        a.rate
    );
    let Launched {
        mut launcher,
        said,
        dir: run_dir,
        summary,
    } = scene.launch(
        &gcnloc,
        &ns,
        &map,
        &feed,
        &data.join("summer"),
        "soak",
        &["--summary-every".into(), "1".into()],
    )?;
    let total = Duration::from_secs_f64(a.minutes * 60.0);
    let warm = Duration::from_secs(60).min(total / 3);
    eprintln!(
        "bench soak: running {:.1} min at {}x{}, {} Hz ...",
        a.minutes, a.size.0, a.size.1, a.rate
    );
    let mut pids: BTreeMap<String, u32> = BTreeMap::from([("launcher".into(), launcher.id())]);
    let mut cpu: BTreeMap<u32, f64> = BTreeMap::new();
    let mut samples: Vec<Sample> = Vec::new();
    let mut marks: Vec<Sample> = Vec::new();
    let mut minutes: Vec<(f64, Minute, u64)> = Vec::new();
    let mut minute = Minute::default();
    let (mut first_pose, mut poses) = (None::<Instant>, 0u64);
    let (mut minute_start, mut lost_at_minute) = (0.0, 0u64);
    let mut sampled = Instant::now() - Duration::from_secs(1);
    let mut stopped = false;
    let status =
        loop {
            while let Some(f) = answers.next(Duration::from_millis(5))? {
                let Ok(p) = f.pixels().map_err(|e| e.to_string()).and_then(|px| {
                    gcnloc_contract::pose::Pose::read(px).map_err(|e| e.to_string())
                }) else {
                    continue;
                };
                if first_pose.is_none() {
                    first_pose = Some(Instant::now());
                }
                if !stopped {
                    poses += 1;
                    minute.poses += 1;
                    minute.top1.count(f.header().class(), p.class);
                    minute
                        .latency
                        .record_ns(now_ns().saturating_sub(p.stamp_ns));
                }
            }
            for m in stats.drain()? {
                let label = format!("{}#{}", m.service_name(), m.instance);
                pids.insert(label, m.pid);
            }
            if let Some(status) = launcher.try_wait()? {
                break status;
            }
            let Some(first) = first_pose else {
                continue;
            };
            let at = first.elapsed();
            if sampled.elapsed() >= Duration::from_secs(1) || marks.is_empty() {
                sampled = Instant::now();
                for &pid in pids.values() {
                    if let Some(s) = cpu_seconds(pid) {
                        cpu.insert(pid, s);
                    }
                }
                if stopped {
                    continue;
                }
                let s = sample(&pids, &ns, at.as_secs_f64());
                // The marks: the first look, the first after `warm`, the last before the stop.
                if marks.is_empty() || (marks.len() == 1 && at >= warm) {
                    marks.push(s.clone());
                }
                samples.push(s);
                let seconds = at.as_secs_f64() - minute_start;
                if seconds >= 60.0 || at >= total {
                    let lost_now = lost_so_far(&summary).unwrap_or(lost_at_minute);
                    let lost = lost_now.saturating_sub(lost_at_minute);
                    eprintln!(
                    "bench soak: minute {} ({:.0} s): {} poses, lost {lost}, latency p99 {:.1} \
                     ms, /dev/shm {:.1} MB",
                    minutes.len() + 1,
                    at.as_secs_f64(),
                    minute.poses,
                    minute.latency.quantile_us(0.99) / 1e3,
                    samples.last().map_or(0, Sample::shm_bytes) as f64 / 1e6
                );
                    minutes.push((seconds, std::mem::take(&mut minute), lost));
                    (minute_start, lost_at_minute) = (at.as_secs_f64(), lost_now);
                }
                if at >= total {
                    if let Some(last) = samples.last() {
                        marks.push(last.clone());
                    }
                    // systemd's stop: an unbounded run ends 0 when it lost nothing.
                    // SAFETY: kill(2) on the launcher this bench started.
                    unsafe { libc::kill(launcher.id() as libc::pid_t, libc::SIGTERM) };
                    stopped = true;
                }
            }
        };
    let said = said.join().unwrap_or_default();
    let s: serde_json::Value = std::fs::read_to_string(&summary)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| format!("gcnloc run wrote no summary (exit {status}): {said}"))?;
    if marks.len() < 3 {
        return Err(format!(
            "gcnloc run ended after {} of {:.0} s (exit {status}): {said}",
            first_pose.map_or(0.0, |t| t.elapsed().as_secs_f64()),
            total.as_secs_f64()
        )
        .into());
    }
    // What the last minute lost after the last mark (the final table, after the stop).
    let lost_total: u64 = s["topics"]
        .as_array()
        .map(|t| t.iter().map(|t| t["lost"].as_u64().unwrap_or(0)).sum())
        .unwrap_or(0);
    if let Some(last) = minutes.last_mut() {
        last.2 += lost_total.saturating_sub(lost_at_minute);
    }
    let processes: Vec<ProcessRow> = marks[0]
        .processes
        .keys()
        .filter_map(|label| {
            let at = |i: usize| marks[i].processes.get(label).copied();
            let (a, b, c) = (at(0)?, at(1)?, at(2)?);
            let mut pids = vec![a.0, b.0, c.0];
            pids.dedup();
            Some(ProcessRow {
                process: label.clone(),
                cpu_s: pids.iter().filter_map(|p| cpu.get(p)).sum(),
                pids,
                rss_kb: [a.1, b.1, c.1],
                rss_growth_after_first_minute_kb: c.1 as i64 - b.1 as i64,
                fds: [a.2, b.2, c.2],
            })
        })
        .collect();
    let frames_sent = s["topics"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["topic"] == "frame/rgb"))
        .and_then(|t| t["received"].as_u64())
        .unwrap_or(0);
    let output = Output {
        method: "gcnloc run of the live pipeline (source --loop over the 500 bundled winter \
                 frames resized to --size, at --rate, discard; the attribute filters, teacher, \
                 graph, gcn; map and student from the bundled summer frames), stopped by \
                 SIGTERM --minutes after the first pose; VmRSS, open fds and the namespace's \
                 /dev/shm (allocated blocks and sizes) sampled every second, reported at the first pose, after the \
                 first minute (a third of a shorter run) and at the end; latency = the pose's \
                 arrival at a lossy observer − the capture stamp of its sequence's last frame; \
                 lost per minute from the run's summary rewritten every second",
        size: format!("{}x{}", a.size.0, a.size.1),
        rate_hz: a.rate,
        minutes: a.minutes,
        attributes: a.attributes.to_string(),
        outcome: s["outcome"].as_str().unwrap_or("?").to_string(),
        exit_code: status.code().unwrap_or(-1),
        lost: lost_total,
        frames: frames_sent,
        poses,
        marks_s: [marks[0].at_s, marks[1].at_s, marks[2].at_s],
        max_rss_growth_kb: processes
            .iter()
            .map(|p| p.rss_growth_after_first_minute_kb)
            .max()
            .unwrap_or(0),
        fds_flat: processes.iter().all(|p| p.fds[1] == p.fds[2]),
        shm_flat: marks[1].shm.len() == marks[2].shm.len()
            && marks[1].shm_reserved() == marks[2].shm_reserved()
            && marks.iter().all(|m| m.shm_bytes() <= m.shm_reserved()),
        shm_touched: marks[2]
            .shm
            .iter()
            .filter(|(p, &(_, held))| marks[1].shm.get(*p).is_some_and(|&(_, was)| held > was))
            .map(|(p, _)| p.file_name().unwrap_or_default().to_string_lossy().into_owned())
            .collect(),
        processes,
        shm_bytes: [0, 1, 2].map(|i| marks[i].shm_bytes()),
        shm_reserved_bytes: [0, 1, 2].map(|i| marks[i].shm_reserved()),
        shm_files: [0, 1, 2].map(|i| marks[i].shm.len()),
        per_minute: minutes
            .iter()
            .enumerate()
            .map(|(i, (seconds, m, lost))| MinuteRow {
                minute: i + 1,
                seconds: *seconds,
                poses: m.poses,
                top1: m.top1.value(),
                latency_ms_p50: m.latency.quantile_us(0.5) / 1e3,
                latency_ms_p99: m.latency.quantile_us(0.99) / 1e3,
                lost: *lost,
            })
            .collect(),
        machine: gcnloc_transport::host::machine(),
    };
    let _ = std::fs::remove_dir_all(&run_dir);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&output)?);
        return Ok(());
    }
    print_tables(&output);
    Ok(())
}

fn print_tables(o: &Output) {
    println!(
        "{} at {} Hz for {:.1} min, {}: {} (exit {}), {} frames, {} poses, lost {}",
        o.size,
        o.rate_hz,
        o.minutes,
        o.attributes,
        o.outcome,
        o.exit_code,
        o.frames,
        o.poses,
        o.lost
    );
    println!(
        "marks at {:.0} s, {:.0} s, {:.0} s after the first pose",
        o.marks_s[0], o.marks_s[1], o.marks_s[2]
    );
    println!(
        "{:<12} {:>26} {:>10} {:>12} {:>7}",
        "process", "VmRSS kB (start/1 min/end)", "growth kB", "fds", "CPU s"
    );
    for p in &o.processes {
        println!(
            "{:<12} {:>26} {:>10} {:>12} {:>7.1}",
            p.process,
            format!("{}/{}/{}", p.rss_kb[0], p.rss_kb[1], p.rss_kb[2]),
            p.rss_growth_after_first_minute_kb,
            format!("{}/{}/{}", p.fds[0], p.fds[1], p.fds[2]),
            p.cpu_s
        );
    }
    println!(
        "/dev/shm: {:.2}/{:.2}/{:.2} MB held of {:.2}/{:.2}/{:.2} MB reserved in {}/{}/{} \
         files; fds flat: {}, shm flat: {}, largest RSS growth after the first minute: {} kB",
        o.shm_bytes[0] as f64 / 1e6,
        o.shm_bytes[1] as f64 / 1e6,
        o.shm_bytes[2] as f64 / 1e6,
        o.shm_reserved_bytes[0] as f64 / 1e6,
        o.shm_reserved_bytes[1] as f64 / 1e6,
        o.shm_reserved_bytes[2] as f64 / 1e6,
        o.shm_files[0],
        o.shm_files[1],
        o.shm_files[2],
        o.fds_flat,
        o.shm_flat,
        o.max_rss_growth_kb
    );
    if !o.shm_touched.is_empty() {
        println!(
            "pages touched for the first time after the first minute, within what their \
             segments reserve: {}",
            o.shm_touched.join(", ")
        );
    }
    println!(
        "{:>6} {:>7} {:>7} {:>7} {:>8} {:>8} {:>6}",
        "minute", "seconds", "poses", "top-1", "p50 ms", "p99 ms", "lost"
    );
    for m in &o.per_minute {
        println!(
            "{:>6} {:>7.0} {:>7} {:>7.3} {:>8.1} {:>8.1} {:>6}",
            m.minute, m.seconds, m.poses, m.top1, m.latency_ms_p50, m.latency_ms_p99, m.lost
        );
    }
    println!("{}", o.machine);
}
