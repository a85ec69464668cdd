//! `gcnloc bench filters`: what each attribute filter costs on 1080×800 frames, and how
//! many frames per second the services deliver between real processes, with N instances.
//!
//! Method. The input is a real street image (the Cityscapes frame of tests/fixtures, or
//! `--image`) resized to 1080×800. *In process*: the library call each service makes per
//! frame (Canny; segmentation at each working size, with the rendering at 1080×800; depth,
//! with its normalisation and resize back; stereo depth by block matching at half size, on
//! the frame and a shifted copy), `--frames` times after one warm-up call; the median is
//! reported. *Pipeline*: N instances of the service binary are started, this
//! process publishes frames on `frame/rgb` back to back (blocking: nothing is lost) from one
//! thread and counts the service's outputs on another; frames/s is measured from the N-th
//! output (each instance's first frame warms it up) to the last.

use super::{find_image, median, wait_ready, Services};
use gcnloc_canny::{CannyFilter, CannyParams};
use gcnloc_contract::messages::FrameHeader;
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_depth::{MonoDepth, StereoDepth, StereoSettings};
use gcnloc_segment::{render, Segmenter, WorkSize};
use gcnloc_transport::runtime::{create_node, ReleaseOnDrop, StatsReader};
use gcnloc_transport::transport::{Backpressure, FrameInput, FrameOutput, Wake};
use gcnloc_vision::resize_rgb;
use opencv::core::Mat;
use opencv::prelude::*;
use serde::Serialize;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::BoxError;

use gcnloc_contract::messages::{CAMERA_HEIGHT as H, CAMERA_WIDTH as W};

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Frames timed per measurement (after the warm-up).
    #[arg(long, default_value_t = 10)]
    frames: usize,
    /// Segmentation working sizes to time, comma separated (WxH, multiples of 8).
    #[arg(long, default_value = "256x128,512x256,768x384,1024x512")]
    sizes: String,
    /// Segmentation working size of the pipeline runs.
    #[arg(long, default_value = "512x256")]
    pipeline_size: String,
    /// Instance counts of the pipeline runs, comma separated.
    #[arg(long, default_value = "1,2")]
    instances: String,
    /// The input image (default: the Cityscapes frame in tests/fixtures of this checkout).
    #[arg(long)]
    image: Option<PathBuf>,
    /// Only the in-process timings.
    #[arg(long)]
    no_pipeline: bool,
    /// Folder of the service binaries (default: the folder of this gcnloc binary).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Print one JSON array of rows instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize, Debug)]
struct Row {
    service: &'static str,
    /// Working size of the model (`-` for Canny, which works at the frame's size).
    size: String,
    /// `in-process` (the library call) or `pipeline` (real processes, end to end).
    mode: &'static str,
    instances: u32,
    ms_per_frame: f64,
    fps: f64,
    frames: usize,
}

/// Calls `f` once to warm up, then `frames` times; the median in ms.
fn time_ms(frames: usize, mut f: impl FnMut() -> Result<(), BoxError>) -> Result<f64, BoxError> {
    f()?;
    let mut times = Vec::with_capacity(frames);
    for _ in 0..frames {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Ok(median(times))
}

fn row(
    service: &'static str,
    size: String,
    mode: &'static str,
    instances: u32,
    ms: f64,
    frames: usize,
) -> Row {
    Row {
        service,
        size,
        mode,
        instances,
        ms_per_frame: ms,
        fps: 1e3 / ms,
        frames,
    }
}

fn in_process(a: &BenchArgs, rgb: &[u8], sizes: &[WorkSize]) -> Result<Vec<Row>, BoxError> {
    let mut rows = Vec::new();
    let say = |s: &str| {
        if !a.json {
            eprintln!("bench filters: {s} ...");
        }
    };
    say("canny in process");
    let mut canny = CannyFilter::new(CannyParams::default());
    let mut edges = vec![0u8; (W * H) as usize];
    let ms = time_ms(a.frames * 5, || Ok(canny.apply(rgb, W, H, &mut edges)?))?;
    rows.push(row("canny", "-".into(), "in-process", 1, ms, a.frames * 5));

    let mut colour = vec![0u8; (W * H * 3) as usize];
    let mut ids_full = vec![0u8; (W * H) as usize];
    for &size in sizes {
        say(&format!("segment at {size} in process"));
        let mut seg = Segmenter::load(None, size)?;
        let ms = time_ms(a.frames, || {
            let ids = seg.class_ids(rgb, W, H)?;
            render(ids, size, W, H, Some(&mut colour), Some(&mut ids_full));
            Ok(())
        })?;
        rows.push(row(
            "segment",
            size.to_string(),
            "in-process",
            1,
            ms,
            a.frames,
        ));
    }

    say("depth in process");
    let mut depth = MonoDepth::load(None, Default::default())?;
    let mut out = vec![0u8; (W * H) as usize];
    let ms = time_ms(a.frames, || Ok(depth.depth_image(rgb, W, H, &mut out)?))?;
    rows.push(row(
        "depth",
        "640x448".into(),
        "in-process",
        1,
        ms,
        a.frames,
    ));

    if !gcnloc_depth::HAS_STEREO {
        say(gcnloc_depth::NO_STEREO);
        return Ok(rows);
    }
    say("stereo depth in process");
    // Cost only: the frame and a copy shifted by 8 px stand in for a rectified pair.
    let shifted: Vec<u8> = (0..(W * H) as usize)
        .flat_map(|i| {
            let (x, y) = (i % W as usize, i / W as usize);
            let sx = (x + 8).min(W as usize - 1);
            rgb[(y * W as usize + sx) * 3..][..3].to_vec()
        })
        .collect();
    let settings = StereoSettings::default();
    let mut stereo = StereoDepth::new(settings, Default::default())?;
    let ms = time_ms(a.frames, || {
        Ok(stereo.depth_image(rgb, &shifted, W, H, &mut out)?)
    })?;
    let size = format!(
        "{}x{}",
        (W as f64 * settings.scale) as u32,
        (H as f64 * settings.scale) as u32
    );
    rows.push(row("depth-stereo", size, "in-process", 1, ms, a.frames));
    Ok(rows)
}

fn pipeline(
    a: &BenchArgs,
    rgb: &[u8],
    service: &'static str,
    extra: &[&str],
    output: Topic,
    instances: u32,
    run_no: usize,
) -> Result<Row, BoxError> {
    let ns = Namespace::new(&format!("benchf{}r{run_no}", std::process::id()))?;
    let _release = ReleaseOnDrop(ns.clone());
    let node = create_node("bench-filters", &ns)?;
    let stats = StatsReader::open(&node, &ns)?;
    let mut input = FrameInput::open(&node, &ns, output, Wake::DEFAULT)?;
    let bin_dir = a
        .bin_dir
        .clone()
        .unwrap_or_else(gcnloc_transport::host::bin_dir);
    let mut children = Services(Vec::new());
    for i in 0..instances {
        let mut cmd = Command::new(bin_dir.join(format!("gcnloc-{service}")));
        cmd.args(["--namespace", ns.as_str()])
            .args([
                "--instance",
                &i.to_string(),
                "--instances",
                &instances.to_string(),
            ])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        if service != "canny" && instances > 1 {
            // Each instance on its own core.
            cmd.args(["--threads", "1"]);
        }
        children.0.push(cmd.spawn().map_err(|e| {
            format!(
                "cannot start gcnloc-{service} in {}: {e}",
                bin_dir.display()
            )
        })?);
    }
    wait_ready(&stats, service, instances as usize)?;
    let warmup = instances as usize;
    let total = a.frames * instances as usize + warmup;
    let pixels = rgb.to_vec();
    let ns2 = ns.clone();
    let publisher = std::thread::spawn(move || -> Result<(), String> {
        let node = create_node("bench-filters-pub", &ns2).map_err(|e| e.to_string())?;
        let out = FrameOutput::open(
            &node,
            &ns2,
            Topic::FrameRgb,
            pixels.len(),
            Backpressure::Block,
            Wake::DEFAULT,
        )
        .map_err(|e| e.to_string())?;
        for id in 0..total as u64 {
            let header = FrameHeader {
                frame_id: id,
                ..FrameHeader::rgb_frame(W, H)
            };
            let mut loan = out.loan(header).map_err(|e| e.to_string())?;
            loan.pixels_mut().copy_from_slice(&pixels);
            loan.send().map_err(|e| e.to_string())?;
        }
        Ok(())
    });
    let mut received = 0usize;
    let mut first = None;
    let mut last = Instant::now();
    let mut idle = Instant::now();
    while received < total && idle.elapsed() < Duration::from_secs(30) {
        if input.next(Duration::from_millis(50))?.is_some() {
            received += 1;
            idle = Instant::now();
            last = Instant::now();
            if received == warmup {
                first = Some(last);
            }
        }
    }
    publisher
        .join()
        .map_err(|_| "publisher thread panicked")??;
    if received < total {
        return Err(
            format!("{service} x{instances}: {received} of {total} frames came back").into(),
        );
    }
    let timed = received - warmup;
    let secs = last.duration_since(first.ok_or("no frames")?).as_secs_f64();
    let size = if service == "segment" {
        a.pipeline_size.clone()
    } else if service == "depth" {
        "640x448".into()
    } else {
        "-".into()
    };
    Ok(row(
        service,
        size,
        "pipeline",
        instances,
        secs * 1e3 / timed as f64,
        timed,
    ))
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    if a.frames == 0 {
        return Err("--frames must be at least 1".into());
    }
    let sizes: Vec<WorkSize> = a
        .sizes
        .split(',')
        .map(|s| WorkSize::parse(s.trim()))
        .collect::<Result<_, _>>()?;
    WorkSize::parse(&a.pipeline_size)?;
    let counts: Vec<u32> = a
        .instances
        .split(',')
        .map(|s| s.trim().parse::<u32>().ok().filter(|n| (1..=8).contains(n)))
        .collect::<Option<_>>()
        .ok_or_else(|| {
            format!(
                "--instances {:?}: numbers from 1 to 8, comma separated",
                a.instances
            )
        })?;
    let path = find_image(a.image.as_deref())?;
    let (w, h, px) = gcnloc_truth::dataset::read_rgb(&path)?;
    let mut resized = Mat::default();
    resize_rgb(&px, w, h, W, H, &mut resized)?;
    let rgb = resized.data_bytes()?.to_vec();

    let mut rows = in_process(a, &rgb, &sizes)?;
    if !a.no_pipeline {
        let mut run_no = 0;
        let runs: [(&'static str, Vec<&str>, Topic); 3] = [
            ("canny", vec![], Topic::FrameCanny),
            (
                "segment",
                vec!["--size", &a.pipeline_size],
                Topic::FrameSegment,
            ),
            ("depth", vec![], Topic::FrameDepth),
        ];
        for (service, extra, topic) in &runs {
            for &n in &counts {
                run_no += 1;
                if !a.json {
                    eprintln!("bench filters: {service} x{n} between processes ...");
                }
                rows.push(pipeline(a, &rgb, service, extra, *topic, n, run_no)?);
            }
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "machine: {}; input {} resized to {W}x{H}",
            gcnloc_transport::host::machine(),
            path.display()
        );
        println!(
            "{:<12} {:<9} {:<10} {:>9} {:>12} {:>8}",
            "service", "size", "mode", "instances", "ms/frame", "fps"
        );
        for r in &rows {
            println!(
                "{:<12} {:<9} {:<10} {:>9} {:>12.1} {:>8.1}",
                r.service, r.size, r.mode, r.instances, r.ms_per_frame, r.fps
            );
        }
    }
    Ok(())
}
