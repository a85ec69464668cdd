//! `gcnloc bench ipc`: one-way latency and throughput of camera-sized frames over iceoryx2,
//! between real processes, compared with a memcpy of the same frame.
//!
//! Method: this process publishes `--frames` frames (after `--warmup` frames that are not
//! counted) at `--rate`, writing every byte of each frame in shared memory, and stamps each
//! frame just before `send()`. Readers are separate processes (`gcnloc bench-ipc-peer`):
//! a sink computes `receive time − stamp` per frame; in the chain, a relay copies each frame
//! into a new sample on the next topic (what a filter does) and re-stamps it. Each reader also
//! reports the CPU time it used, to show what the wake-up strategy costs while idle.
//! Throughput is measured with `--rate 0`-style back-to-back publishing (blocking
//! backpressure, nothing lost).

use gcnloc_contract::messages::FrameHeader;
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_transport::runtime::{create_node, ReleaseOnDrop};
use gcnloc_transport::stats::Histogram;
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::{Backpressure, FrameInput, FrameOutput, Wake};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Frames measured per run (after the warm-up).
    #[arg(long, default_value_t = 1000)]
    frames: u64,
    /// Frames sent first and not measured.
    #[arg(long, default_value_t = 50)]
    warmup: u64,
    /// Frames per second for the latency runs (a camera's rate: readers are idle in between).
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    #[arg(long, default_value_t = gcnloc_contract::messages::CAMERA_WIDTH)]
    width: u32,
    #[arg(long, default_value_t = gcnloc_contract::messages::CAMERA_HEIGHT)]
    height: u32,
    /// Wake-up strategies to measure, comma separated: park, hybrid (or hybrid:<µs>), spin.
    #[arg(long, default_value = "park,hybrid,spin")]
    wake: String,
    /// Pin the publisher (this process) to CPU 0 and every reader to CPU 1, as `cpus = [..]`
    /// does for a pipeline entry.
    #[arg(long)]
    pin: bool,
    /// Run the publisher and the readers under SCHED_FIFO at this priority, as `priority = N`
    /// does for a pipeline entry (refused, naming the limit, when this user may not).
    #[arg(long)]
    priority: Option<i32>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

impl BenchArgs {
    /// How the publisher and the readers are scheduled (`--pin`, `--priority`).
    fn sched(&self, cpu: usize) -> Sched {
        Sched {
            cpus: match self.pin {
                true => vec![cpu],
                false => Vec::new(),
            },
            priority: self.priority,
            lock_memory: false,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct PeerArgs {
    #[arg(long)]
    namespace: String,
    /// Topic number to read (bench/hop<N>).
    #[arg(long)]
    input: u8,
    /// Topic number to relay to; without it the peer is a sink.
    #[arg(long)]
    output: Option<u8>,
    /// Frames to receive before reporting (warm-up included).
    #[arg(long)]
    frames: u64,
    #[arg(long)]
    warmup: u64,
    #[arg(long)]
    wake: String,
}

/// What a peer reports on its stdout, as one JSON line.
#[derive(Debug, Serialize, Deserialize)]
struct PeerReport {
    received: u64,
    hop: Stat,
    /// From the first publisher's send to this receive (chain sink only).
    end_to_end: Stat,
    cpu_s: f64,
    wall_s: f64,
    /// Measured frames per second between first and last measured frame.
    fps: f64,
    /// Frames picked up by spinning after an announcement (hybrid), warm-up included.
    spin_wakeups: u64,
    /// Where the hop's time went, over all measured frames and over the slowest 1 %.
    account: Account,
    tail: Account,
}

/// How a reader came by its frames: already waiting when it asked (it was busy), picked up
/// while it spun after waking on the announcement (woken before the send), or woken after
/// the send; for the last, how long after the send it woke (the kernel's and the
/// hypervisor's wake-up) and how long it then took to have the frame.
#[derive(Debug, Serialize, Deserialize, Clone, Copy, Default)]
struct Account {
    frames: u64,
    there: u64,
    spun: u64,
    woken: u64,
    /// Of the frames woken after the send: send → wake-up, and wake-up → frame, p50 µs.
    wake_after_send_us: f64,
    after_wake_us: f64,
}

/// One measured frame: its hop (ns), and when the reader woke relative to the send (ns;
/// None: it did not wait).
#[derive(Clone, Copy)]
struct Hop {
    ns: u64,
    woke_after_send_ns: Option<i64>,
}

impl Account {
    fn of(hops: &[Hop]) -> Self {
        let median = |v: Vec<f64>| match v.is_empty() {
            true => 0.0,
            false => super::median(v),
        };
        let woken: Vec<(i64, u64)> = hops
            .iter()
            .filter_map(|h| h.woke_after_send_ns.filter(|&w| w >= 0).map(|w| (w, h.ns)))
            .collect();
        Self {
            frames: hops.len() as u64,
            there: hops
                .iter()
                .filter(|h| h.woke_after_send_ns.is_none())
                .count() as u64,
            spun: hops
                .iter()
                .filter(|h| h.woke_after_send_ns.is_some_and(|w| w < 0))
                .count() as u64,
            woken: woken.len() as u64,
            wake_after_send_us: median(woken.iter().map(|&(w, _)| w as f64 / 1e3).collect()),
            after_wake_us: median(
                woken
                    .iter()
                    .map(|&(w, ns)| (ns as i64 - w) as f64 / 1e3)
                    .collect(),
            ),
        }
    }

    /// The slowest 1 % of `hops` (at least one).
    fn tail_of(hops: &[Hop]) -> Self {
        let mut sorted = hops.to_vec();
        sorted.sort_by_key(|h| std::cmp::Reverse(h.ns));
        let n = (hops.len() / 100).max(1).min(hops.len());
        Self::of(&sorted[..n])
    }
}

#[derive(Debug, Serialize, Deserialize, Clone, Copy)]
struct Stat {
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
}

impl Stat {
    fn of(h: &Histogram) -> Self {
        Self {
            p50_us: h.quantile_us(0.5),
            p99_us: h.quantile_us(0.99),
            max_us: h.max_ns() as f64 / 1000.0,
        }
    }
}

#[derive(Debug, Serialize)]
struct HopResult {
    wake: String,
    path: &'static str,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    /// CPU used by the reading process over the run, % of one core.
    reader_cpu_percent: f64,
    /// Share of frames the reader spun for after an announcement (hybrid only).
    spin_share: f64,
    /// Where the time went, over all frames and over the slowest 1 % ([`Account`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    account: Option<Account>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tail: Option<Account>,
    /// The publisher's `send()` (stamp to return: the sample made visible and the readers
    /// notified), one hop only.
    #[serde(skip_serializing_if = "Option::is_none")]
    send: Option<Stat>,
}

#[derive(Debug, Serialize)]
struct Output {
    frame_bytes: usize,
    frames: u64,
    rate_hz: f64,
    /// Wake mode of the headline `p50_us`/`p99_us`/`max_us` (one hop).
    wake: String,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    memcpy_us: f64,
    /// A sleeping thread's wake-up lateness ([`timer_wake`]), µs.
    timer_wake: Stat,
    /// How the publisher and the readers were scheduled (`--pin`, `--priority`).
    scheduling: String,
    hops: Vec<HopResult>,
    throughput_one_hop_fps: f64,
    throughput_chain_fps: f64,
    machine: String,
}

use crate::BoxError;
use gcnloc_launcher::sched::Sched;

fn cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct we pass.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 / 1e6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// A reader process of the bench.
pub fn peer(args: &PeerArgs) -> Result<(), BoxError> {
    let ns = Namespace::new(&args.namespace)?;
    let wake: Wake = args.wake.parse()?;
    let node = create_node("bench-peer", &ns)?;
    let mut input = FrameInput::open(&node, &ns, Topic::Bench(args.input), wake)?;
    let output = match args.output {
        Some(t) => Some(FrameOutput::open(
            &node,
            &ns,
            Topic::Bench(t),
            1,
            Backpressure::Block,
            wake,
        )?),
        None => None,
    };
    println!("ready");
    let (cpu0, wall0) = (cpu_seconds(), Instant::now());
    let (mut hop, mut e2e) = (Histogram::default(), Histogram::default());
    let mut hops: Vec<Hop> = Vec::new();
    let mut received = 0;
    let (mut first, mut last) = (None, Instant::now());
    let mut idle_since = Instant::now();
    while received < args.frames && idle_since.elapsed() < Duration::from_secs(10) {
        let Some(frame) = input.next(Duration::from_millis(100))? else {
            continue;
        };
        let now = now_ns();
        let since_wake = input.woke_at().map(|w| w.elapsed().as_nanos() as i64);
        idle_since = Instant::now();
        let h = *frame.header();
        received += 1;
        if received > args.warmup {
            let ns = now.saturating_sub(h.stamp_ns);
            hops.push(Hop {
                ns,
                woke_after_send_ns: since_wake.map(|s| ns as i64 - s),
            });
            hop.record_ns(ns);
            e2e.record_ns(now.saturating_sub(h.dataset_index));
            first.get_or_insert_with(Instant::now);
            last = Instant::now();
        }
        if let Some(out) = &output {
            let mut loan = out.loan_bytes_overwrite(h, frame.payload().len())?;
            loan.pixels_mut().copy_from_slice(frame.payload());
            drop(frame);
            loan.header_mut().stamp_ns = now_ns();
            loan.send()?;
        }
    }
    let measured = received.saturating_sub(args.warmup + 1) as f64;
    let report = PeerReport {
        received,
        hop: Stat::of(&hop),
        end_to_end: Stat::of(&e2e),
        cpu_s: cpu_seconds() - cpu0,
        wall_s: wall0.elapsed().as_secs_f64(),
        fps: first.map_or(0.0, |f| {
            measured / last.duration_since(f).as_secs_f64().max(1e-9)
        }),
        spin_wakeups: input.spin_wakeups(),
        account: Account::of(&hops),
        tail: Account::tail_of(&hops),
    };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

struct Peer {
    child: Child,
    lines: std::io::Lines<BufReader<std::process::ChildStdout>>,
}

impl Peer {
    fn spawn(
        ns: &str,
        (input, output): (u8, Option<u8>),
        total: u64,
        warmup: u64,
        wake: &str,
        sched: &Sched,
    ) -> Result<Self, BoxError> {
        use std::os::unix::process::CommandExt as _;
        let mut cmd = Command::new(std::env::current_exe()?);
        let sched = sched.clone();
        // SAFETY: the closure only makes the async-signal-safe calls of `apply_in_child`.
        unsafe {
            cmd.pre_exec(move || sched.apply_in_child());
        }
        cmd.arg("bench-ipc-peer")
            .args(["--namespace", ns, "--input", &input.to_string()])
            .args([
                "--frames",
                &total.to_string(),
                "--warmup",
                &warmup.to_string(),
                "--wake",
                wake,
            ])
            .stdout(Stdio::piped());
        if let Some(o) = output {
            cmd.args(["--output", &o.to_string()]);
        }
        let mut child = cmd.spawn()?;
        let stdout = child.stdout.take().ok_or("peer has no stdout")?;
        let mut lines = BufReader::new(stdout).lines();
        match lines.next() {
            Some(Ok(l)) if l == "ready" => Ok(Self { child, lines }),
            other => Err(format!("bench peer did not start: {other:?}").into()),
        }
    }

    fn report(mut self) -> Result<PeerReport, BoxError> {
        let line = self
            .lines
            .next()
            .ok_or("bench peer ended without a report")??;
        let _ = self.child.wait();
        Ok(serde_json::from_str(&line)?)
    }
}

/// What the publisher measured: its loan-to-send time (writing the frame), p50 µs, and its
/// `send()`.
struct Published {
    write_p50_us: f64,
    send: Stat,
}

/// Publishes `total` frames on bench/hop1 at `rate` (0 = back to back).
fn publish(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    ns: &Namespace,
    a: &BenchArgs,
    wake: Wake,
    rate: f64,
    total: u64,
) -> Result<Published, BoxError> {
    let (mut write, mut send) = (Histogram::default(), Histogram::default());
    let out = FrameOutput::open(
        node,
        ns,
        Topic::Bench(1),
        a.width as usize * a.height as usize * 3,
        Backpressure::Block,
        wake,
    )?;
    let header = FrameHeader::rgb_frame(a.width, a.height);
    let period = (rate > 0.0).then(|| Duration::from_secs_f64(1.0 / rate));
    let start = Instant::now();
    for i in 0..total {
        if let Some(p) = period {
            let due = start + p * i as u32;
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        let loaned = Instant::now();
        let mut loan = out.loan(FrameHeader {
            frame_id: i,
            ..header
        })?;
        loan.pixels_mut().fill(i as u8);
        if i >= a.warmup {
            write.record(loaned.elapsed());
        }
        let t = now_ns();
        let h = loan.header_mut();
        h.stamp_ns = t;
        h.dataset_index = t; // origin stamp, carried through the chain
        loan.send()?;
        if i >= a.warmup {
            send.record_ns(now_ns().saturating_sub(t));
        }
    }
    Ok(Published {
        write_p50_us: write.quantile_us(0.5),
        send: Stat::of(&send),
    })
}

/// How late a sleeping thread of this process wakes on this machine: 500 sleeps of 1 ms,
/// the overshoot of each (the kernel's timer and scheduler, and the hypervisor's, with
/// nothing of iceoryx2 in between).
fn timer_wake() -> Stat {
    let mut late = Histogram::default();
    for _ in 0..500 {
        let t = Instant::now();
        std::thread::sleep(Duration::from_millis(1));
        late.record(t.elapsed().saturating_sub(Duration::from_millis(1)));
    }
    Stat::of(&late)
}

fn memcpy_us(bytes: usize) -> f64 {
    let src = vec![7u8; bytes];
    let mut dst = vec![0u8; bytes];
    let mut h = Histogram::default();
    for i in 0..200 {
        let t = Instant::now();
        dst.copy_from_slice(&src);
        std::hint::black_box(&mut dst);
        if i >= 20 {
            h.record(t.elapsed());
        }
    }
    h.quantile_us(0.5)
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    if a.rate.is_nan() || a.rate <= 0.0 || a.frames == 0 || a.width == 0 || a.height == 0 {
        return Err("--rate, --frames, --width and --height must be positive".into());
    }
    let frame_bytes = a.width as usize * a.height as usize * 3;
    let total = a.frames + a.warmup;
    // The publisher's scheduling is this process's, the readers' their own.
    let (publisher, readers) = (a.sched(0), a.sched(1));
    publisher.check()?;
    readers.check()?;
    publisher.apply_in_child()?;
    let modes: Vec<(String, Wake)> = a
        .wake
        .split(',')
        .map(|m| m.trim().parse::<Wake>().map(|w| (m.trim().to_string(), w)))
        .collect::<Result<_, _>>()?;
    let mut hops = Vec::new();
    let mut run_no = 0;
    let mut next_ns = || {
        run_no += 1;
        Namespace::new(&format!("bench{}r{run_no}", std::process::id()))
    };
    for (name, wake) in &modes {
        if !a.json {
            eprintln!(
                "bench ipc: {name}: one hop, {total} frames at {} Hz ...",
                a.rate
            );
        }
        let ns = next_ns()?;
        let _release = ReleaseOnDrop(ns.clone());
        let node = create_node("bench", &ns)?;
        let sink = Peer::spawn(ns.as_str(), (1, None), total, a.warmup, name, &readers)?;
        let published = publish(&node, &ns, a, *wake, a.rate, total)?;
        if !a.json {
            eprintln!(
                "bench ipc: {name}: publisher wrote each frame in {:.0} µs (p50, loan to \
                 send); send() p50 {:.1} µs, p99 {:.1} µs",
                published.write_p50_us, published.send.p50_us, published.send.p99_us
            );
        }
        let r = sink.report()?;
        hops.push(HopResult {
            wake: name.clone(),
            path: "one-hop",
            p50_us: r.hop.p50_us,
            p99_us: r.hop.p99_us,
            max_us: r.hop.max_us,
            reader_cpu_percent: 100.0 * r.cpu_s / r.wall_s,
            spin_share: r.spin_wakeups as f64 / r.received.max(1) as f64,
            account: Some(r.account),
            tail: Some(r.tail),
            send: Some(published.send),
        });

        if !a.json {
            eprintln!("bench ipc: {name}: chain of three processes ...");
        }
        let ns = next_ns()?;
        let _release = ReleaseOnDrop(ns.clone());
        let node = create_node("bench", &ns)?;
        let sink = Peer::spawn(ns.as_str(), (2, None), total, a.warmup, name, &readers)?;
        let relay = Peer::spawn(ns.as_str(), (1, Some(2)), total, a.warmup, name, &readers)?;
        publish(&node, &ns, a, *wake, a.rate, total)?;
        let (rr, rs) = (relay.report()?, sink.report()?);
        let share = |r: &PeerReport| r.spin_wakeups as f64 / r.received.max(1) as f64;
        for (path, s, cpu, spin_share) in [
            (
                "chain-hop1",
                rr.hop,
                100.0 * rr.cpu_s / rr.wall_s,
                share(&rr),
            ),
            (
                "chain-hop2",
                rs.hop,
                100.0 * rs.cpu_s / rs.wall_s,
                share(&rs),
            ),
            ("chain-end-to-end", rs.end_to_end, f64::NAN, f64::NAN),
        ] {
            hops.push(HopResult {
                wake: name.clone(),
                path,
                p50_us: s.p50_us,
                p99_us: s.p99_us,
                max_us: s.max_us,
                reader_cpu_percent: cpu,
                spin_share,
                account: None,
                tail: None,
                send: None,
            });
        }
    }
    // Throughput: back to back, blocking backpressure, default wake mode.
    let wake = Wake::DEFAULT;
    let ns = next_ns()?;
    let _release = ReleaseOnDrop(ns.clone());
    let node = create_node("bench", &ns)?;
    let sink = Peer::spawn(ns.as_str(), (1, None), total, a.warmup, "hybrid", &readers)?;
    publish(&node, &ns, a, wake, 0.0, total)?;
    let one_hop_fps = sink.report()?.fps;
    let ns = next_ns()?;
    let _release = ReleaseOnDrop(ns.clone());
    let node = create_node("bench", &ns)?;
    let sink = Peer::spawn(ns.as_str(), (2, None), total, a.warmup, "hybrid", &readers)?;
    let relay = Peer::spawn(
        ns.as_str(),
        (1, Some(2)),
        total,
        a.warmup,
        "hybrid",
        &readers,
    )?;
    publish(&node, &ns, a, wake, 0.0, total)?;
    let _ = relay.report()?;
    let chain_fps = sink.report()?.fps;

    let headline = hops
        .iter()
        .find(|h| h.path == "one-hop" && h.wake.starts_with("hybrid"))
        .or_else(|| hops.iter().find(|h| h.path == "one-hop"))
        .ok_or("no one-hop result")?;
    let out = Output {
        frame_bytes,
        frames: a.frames,
        rate_hz: a.rate,
        wake: headline.wake.clone(),
        p50_us: headline.p50_us,
        p99_us: headline.p99_us,
        max_us: headline.max_us,
        memcpy_us: memcpy_us(frame_bytes),
        timer_wake: timer_wake(),
        scheduling: format!("publisher {publisher}, readers {readers}"),
        throughput_one_hop_fps: one_hop_fps,
        throughput_chain_fps: chain_fps,
        machine: gcnloc_transport::host::machine(),
        hops,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "frame {} bytes ({}x{}x3), {} frames at {} Hz, {}; {}",
        out.frame_bytes, a.width, a.height, a.frames, a.rate, out.machine, out.scheduling
    );
    println!(
        "{:<12} {:<18} {:>9} {:>9} {:>9} {:>11} {:>11}",
        "wake", "path", "p50 µs", "p99 µs", "max µs", "reader cpu", "spun for"
    );
    let pct = |v: f64| {
        if v.is_nan() {
            "-".to_string()
        } else {
            format!("{v:.1} %")
        }
    };
    for h in &out.hops {
        println!(
            "{:<12} {:<18} {:>9.1} {:>9.1} {:>9.1} {:>11} {:>11}",
            h.wake,
            h.path,
            h.p50_us,
            h.p99_us,
            h.max_us,
            pct(h.reader_cpu_percent),
            pct(100.0 * h.spin_share)
        );
    }
    println!(
        "throughput (back to back, hybrid): one hop {:.0} frames/s, chain {:.0} frames/s",
        out.throughput_one_hop_fps, out.throughput_chain_fps
    );
    println!("memcpy of one frame: {:.1} µs (p50)", out.memcpy_us);
    println!(
        "a sleeping thread wakes late by p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs (1 ms sleeps)",
        out.timer_wake.p50_us, out.timer_wake.p99_us, out.timer_wake.max_us
    );
    println!("\nwhere one hop's time goes (all frames / the slowest 1 %):");
    for h in out.hops.iter().filter(|h| h.path == "one-hop") {
        let (Some(all), Some(tail), Some(send)) = (h.account, h.tail, h.send) else {
            continue;
        };
        for (what, a) in [("all", all), ("slowest 1 %", tail)] {
            println!(
                "{:<12} {:<12} {:>5} frames: {} already there, {} caught spinning, {} woken \
                 after the send (send → wake p50 {:.1} µs, wake → frame p50 {:.1} µs)",
                h.wake,
                what,
                a.frames,
                a.there,
                a.spun,
                a.woken,
                a.wake_after_send_us,
                a.after_wake_us
            );
        }
        println!(
            "{:<12} send() p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            h.wake, send.p50_us, send.p99_us, send.max_us
        );
    }
    Ok(())
}
