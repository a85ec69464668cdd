//! `gcnloc bench bridge`: latency and throughput of `gcnloc-bridge` between two namespaces of
//! this host over loopback TCP, or mutual TLS with `--tls DIR` (two hosts' worth of software
//! on one machine).
//!
//! Method: for each message kind (camera frames of --width × --height × 3 bytes on frame/rgb;
//! reciprocal-rank vectors of --classes f32 on rank/rgb), this process publishes on namespace
//! A; `gcnloc-bridge out` (namespace A, `--listen tcp/127.0.0.1:PORT`) forwards over Zenoh to
//! `gcnloc-bridge in` (namespace B, `--connect`), which publishes on namespace B, where a
//! thread of this process reads them. Latency: --warmup then --frames messages at --rate, each
//! stamped just before send; receive time − stamp (one clock, one host). Throughput: --frames
//! messages back to back with blocking backpressure (nothing is lost); messages per second
//! between the first and the last received. Both include two shared-memory hops (into the
//! bridge out, out of the bridge in) around the Zenoh link.

use super::{wait_ready, Services};
use crate::BoxError;
use gcnloc_contract::messages::{Attribute, FrameHeader, PixelFormat, VectorKind};
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_transport::runtime::{create_node, ReleaseOnDrop, StatsReader};
use gcnloc_transport::stats::Histogram;
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::{Backpressure, FrameInput, FrameOutput, Wake};
use serde::Serialize;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Messages measured per run (latency and throughput each), after the warm-up.
    #[arg(long, default_value_t = 300)]
    frames: u64,
    /// Messages sent first and not measured (the link's start).
    #[arg(long, default_value_t = 20)]
    warmup: u64,
    /// Messages per second for the latency runs (a camera's rate).
    #[arg(long, default_value_t = 20.0)]
    rate: f64,
    #[arg(long, default_value_t = gcnloc_contract::messages::CAMERA_WIDTH)]
    width: u32,
    #[arg(long, default_value_t = gcnloc_contract::messages::CAMERA_HEIGHT)]
    height: u32,
    /// Values of the rank vectors (place classes).
    #[arg(long, default_value_t = 100)]
    classes: u32,
    /// Run the link over mutual TLS with the certificates in DIR (DIR/ca.pem, and
    /// host-a.pem/.key for the bridge out, host-b.pem/.key for the bridge in, as
    /// `scripts/make-certs.sh DIR host-a host-b` makes them) instead of plain TCP.
    #[arg(long, value_name = "DIR")]
    tls: Option<PathBuf>,
    /// Where gcnloc-bridge is (default: next to this binary).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Row {
    topic: String,
    message_bytes: usize,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    throughput_msgs_per_s: f64,
    throughput_mb_per_s: f64,
    /// Messages sent but not received (0 expected: blocking backpressure end to end).
    lost: u64,
}

#[derive(Debug, Serialize)]
struct Output {
    method: &'static str,
    /// The Zenoh transport: tcp, or quic (with mutual TLS, --tls).
    link: &'static str,
    frames: u64,
    rate_hz: f64,
    rows: Vec<Row>,
    machine: String,
}

/// What the reading thread saw: per message its id, latency and arrival.
struct Arrival {
    frame_id: u64,
    latency_ns: u64,
    at: Instant,
}

fn free_port() -> Result<u16, BoxError> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn run_case(
    a: &BenchArgs,
    topic: Topic,
    header: FrameHeader,
    run_no: usize,
) -> Result<Row, BoxError> {
    let id = format!("benchb{}r{run_no}", std::process::id());
    let (na, nb) = (
        Namespace::new(&format!("{id}a"))?,
        Namespace::new(&format!("{id}b"))?,
    );
    let (_release_a, _release_b) = (ReleaseOnDrop(na.clone()), ReleaseOnDrop(nb.clone()));
    let node = create_node("bench-bridge", &na)?;
    let node_b = create_node("bench-bridge", &nb)?;
    let (stats_a, stats_b) = (
        StatsReader::open(&node, &na)?,
        StatsReader::open(&node_b, &nb)?,
    );
    let bridge = a
        .bin_dir
        .clone()
        .unwrap_or_else(gcnloc_transport::host::bin_dir)
        .join("gcnloc-bridge");
    let port = free_port()?;
    let endpoint = match a.tls {
        Some(_) => format!("quic/127.0.0.1:{port}"),
        None => format!("tcp/127.0.0.1:{port}"),
    };
    let mut children = Services(Vec::new());
    for (mode, ns, link, host) in [
        ("out", &na, "--listen", "host-a"),
        ("in", &nb, "--connect", "host-b"),
    ] {
        let mut tls = Vec::new();
        if let Some(dir) = &a.tls {
            for (option, file) in [
                ("--tls-ca", "ca.pem".to_string()),
                ("--tls-cert", format!("{host}.pem")),
                ("--tls-key", format!("{host}.key")),
            ] {
                tls.push(option.into());
                tls.push(dir.join(file).into_os_string());
            }
        }
        let child = Command::new(&bridge)
            .args([mode, "--namespace", ns.as_str(), "--topics", &topic.name()])
            .args([link, &endpoint])
            .args(tls)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(
                std::env::temp_dir().join(format!("gcnloc-bench-bridge-{mode}.log")),
            )?)
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", bridge.display()))?;
        children.0.push(child);
        // The listener first, then the side that connects to it.
        if mode == "out" {
            wait_ready(&stats_a, "bridge-out", 1)?;
        }
    }
    wait_ready(&stats_b, "bridge-in", 1)?;
    let total = a.warmup + 2 * a.frames;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let nb2 = nb.clone();
    let reader = std::thread::spawn(move || -> Result<Vec<Arrival>, String> {
        let node = create_node("bench-bridge-sink", &nb2).map_err(|e| e.to_string())?;
        let mut input =
            FrameInput::open(&node, &nb2, topic, Wake::DEFAULT).map_err(|e| e.to_string())?;
        let _ = ready_tx.send(());
        let mut seen = Vec::new();
        let mut idle = Instant::now();
        while (seen.len() as u64) < total && idle.elapsed() < Duration::from_secs(20) {
            if let Some(f) = input
                .next(Duration::from_millis(50))
                .map_err(|e| e.to_string())?
            {
                let now = now_ns();
                idle = Instant::now();
                seen.push(Arrival {
                    frame_id: f.header().frame_id,
                    latency_ns: now.saturating_sub(f.header().stamp_ns),
                    at: Instant::now(),
                });
            }
        }
        Ok(seen)
    });
    ready_rx
        .recv_timeout(Duration::from_secs(30))
        .map_err(|_| "the reading thread did not start")?;
    let out = FrameOutput::open(
        &node,
        &na,
        topic,
        header.payload_bytes()?,
        Backpressure::Block,
        Wake::DEFAULT,
    )?;
    let period = Duration::from_secs_f64(1.0 / a.rate);
    let start = Instant::now();
    for i in 0..total {
        // The latency run is paced; the throughput run (the last --frames) is back to back.
        if i < a.warmup + a.frames {
            let due = start + period * i as u32;
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let mut loan = out.loan(FrameHeader {
            frame_id: i,
            ..header
        })?;
        loan.pixels_mut().fill(i as u8);
        loan.header_mut().stamp_ns = now_ns();
        loan.send()?;
    }
    let seen = reader.join().map_err(|_| "the reading thread panicked")??;
    drop(children);
    let mut latency = Histogram::default();
    for s in seen
        .iter()
        .filter(|s| (a.warmup..a.warmup + a.frames).contains(&s.frame_id))
    {
        latency.record_ns(s.latency_ns);
    }
    let burst: Vec<&Arrival> = seen
        .iter()
        .filter(|s| s.frame_id >= a.warmup + a.frames)
        .collect();
    let msgs_per_s = match (burst.first(), burst.last()) {
        (Some(f), Some(l)) if burst.len() > 1 => {
            (burst.len() - 1) as f64 / l.at.duration_since(f.at).as_secs_f64().max(1e-9)
        }
        _ => 0.0,
    };
    let bytes = FrameHeader::WIRE_BYTES + header.payload_bytes()?;
    Ok(Row {
        topic: topic.name(),
        message_bytes: bytes,
        p50_us: latency.quantile_us(0.5),
        p99_us: latency.quantile_us(0.99),
        max_us: latency.max_ns() as f64 / 1000.0,
        throughput_msgs_per_s: msgs_per_s,
        throughput_mb_per_s: msgs_per_s * bytes as f64 / 1e6,
        lost: total.saturating_sub(seen.len() as u64),
    })
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    if !(a.rate.is_finite() && a.rate > 0.0) || a.frames < 2 || a.width == 0 || a.height == 0 {
        return Err("--rate and --width/--height must be positive, --frames at least 2".into());
    }
    if a.classes == 0 {
        return Err("--classes must be positive".into());
    }
    if let Some(dir) = &a.tls {
        for file in [
            "ca.pem",
            "host-a.pem",
            "host-a.key",
            "host-b.pem",
            "host-b.key",
        ] {
            if !dir.join(file).is_file() {
                return Err(format!(
                    "--tls {}: no {file} (make them with scripts/make-certs.sh {} host-a host-b)",
                    dir.display(),
                    dir.display()
                )
                .into());
            }
        }
    }
    let frame = FrameHeader::rgb_frame(a.width, a.height);
    let vector = FrameHeader {
        width: a.classes,
        height: 1,
        pixel_format: PixelFormat::F32 as u32,
        attribute: Attribute::Rgb as u32,
        feature: VectorKind::ReciprocalRank as u32,
        ..FrameHeader::default()
    };
    let mut rows = Vec::new();
    for (n, (topic, header)) in [
        (Topic::FrameRgb, frame),
        (Topic::Rank(Attribute::Rgb), vector),
    ]
    .into_iter()
    .enumerate()
    {
        if !a.json {
            eprintln!("bench bridge: {} ...", topic.name());
        }
        rows.push(run_case(a, topic, header, n)?);
    }
    let output = Output {
        method: match a.tls {
            None => {
                "one process publishes on namespace A, gcnloc-bridge out → Zenoh over \
                 loopback TCP → gcnloc-bridge in publishes on namespace B, a thread of the \
                 same process reads; latency = receive − stamp at --rate, throughput back to \
                 back"
            }
            Some(_) => {
                "one process publishes on namespace A, gcnloc-bridge out → Zenoh over \
                 loopback QUIC with mutual TLS (--tls) → gcnloc-bridge in publishes on namespace B, a \
                 thread of the same process reads; latency = receive − stamp at --rate, \
                 throughput back to back"
            }
        },
        link: if a.tls.is_some() { "quic" } else { "tcp" },
        frames: a.frames,
        rate_hz: a.rate,
        rows,
        machine: gcnloc_transport::host::machine(),
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&output)?);
        return Ok(());
    }
    println!(
        "{:<12} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9} {:>5}",
        "topic", "bytes", "p50 µs", "p99 µs", "max µs", "msgs/s", "MB/s", "lost"
    );
    println!("link: {}", output.link);
    for r in &output.rows {
        println!(
            "{:<12} {:>10} {:>10.0} {:>10.0} {:>10.0} {:>10.1} {:>9.1} {:>5}",
            r.topic,
            r.message_bytes,
            r.p50_us,
            r.p99_us,
            r.max_us,
            r.throughput_msgs_per_s,
            r.throughput_mb_per_s,
            r.lost
        );
    }
    println!("{}", output.machine);
    Ok(())
}
