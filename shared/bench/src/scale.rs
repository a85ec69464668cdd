//! `gcnloc bench scale`: the teacher at RobotCar scale on one machine, on a synthetic map it
//! generates itself.
//!
//! Method.
//! 1. **Frames**: the bundled Nordland frames (both seasons) cycled to `--map-frames`, each
//!    copy changed (a brightness offset of up to ±24, a sideways shift of 0–3 px, pixel noise
//!    of up to ±6) and written as one Nordland season (`images-NNNNN.png`) in a temporary
//!    folder; place classes are runs of `--frames-per-class` frames (100 classes at 50,000,
//!    as the paper's RobotCar maps' 82–86).
//! 2. **build-map**: the real `gcnloc build-map` on that folder with `--teacher`, `--storage`
//!    and the attributes rgb and canny, timed end to end (listing, decoding, Canny, the
//!    teacher's fit and every description, two workers, no descriptor cache):
//!    `build_map_frames_per_s`. The
//!    segmentation is left out of it and timed apart (`segment_ms_per_frame`: ESPNet at the
//!    default working size, in this process, one thread). K = 3 still: the bundle's
//!    `segment` database is a copy of its canny one, so the teacher holds and ranks three
//!    databases of the real size.
//! 3. **Loading**: `bundle_load_s` — the bundle read, checked and turned into its three
//!    databases, as the teacher service does at start (median of 3, the file in the page
//!    cache); `teacher_rss_mb` — gcnloc-teacher started on the bundle, its resident memory
//!    once it says Ready.
//! 4. **Ranking**: `--queries` other changed copies of map frames, described by the bundle's
//!    teacher; each frame's K attributes ranked as the teacher service ranks for the default
//!    student (every image distance, the 10 nearest images, the class vector), one thread:
//!    `rank_us_per_query` = the median frame's time / K.
//! 5. **SeqSLAM**: the streaming search (`seqslam::Streaming`: memory n × ds) over 64 × 32
//!    thumbnails, one query frame at a time: `seqslam_ms_per_query`, median.
//!
//! 6. **eval** (only with `--eval-queries Q`, long: it describes and ranks the whole map for
//!    every student): a second traversal of Q frames — other changed copies of the map's
//!    first Q frames, `images-NNNNN.png` numbered as theirs, so the ground truth is the map's
//!    class at the same number — and the real `gcnloc eval` of it against the synthetic
//!    season (`--no-depth --no-ablations --no-cache`, classes as the map's, segmentation at
//!    `--eval-segment-size`: the bench measures memory, and ESPNet at its default size would
//!    take hours over 50,000 frames here): `eval_peak_rss_mb`, the eval process's peak
//!    resident memory (its `ru_maxrss`), and `eval_s`. Without it both are null.

use crate::BoxError;
use gcnloc_contract::map::{MapBundle, Storage};
use gcnloc_contract::messages::{Attribute, VectorKind};
use gcnloc_contract::topics::Namespace;
use gcnloc_offline::seqslam::{SeqSlam, Streaming};
use gcnloc_teacher::ranker::{bundle_teacher, Ranker};
use gcnloc_transport::runtime::{create_node, ReleaseOnDrop, StatsReader};
use gcnloc_truth::rng::Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Map images of the synthetic map.
    #[arg(long, default_value_t = 50_000)]
    map_frames: usize,
    /// The teacher (default: build-map's, `auto`: by the map's size).
    #[arg(long, default_value = gcnloc_teacher::DEFAULT_TEACHER)]
    teacher: String,
    /// How the descriptors are stored (default: build-map's, `auto`: by the map's size).
    #[arg(long, default_value = Storage::DEFAULT)]
    storage: String,
    /// Frames per place class.
    #[arg(long, default_value_t = 500)]
    frames_per_class: usize,
    /// Query frames ranked and searched.
    #[arg(long, default_value_t = 100)]
    queries: usize,
    /// Also run `gcnloc eval` of a second traversal of this many frames against the map and
    /// report its peak memory (0: not run; the eval takes tens of minutes at 50,000).
    #[arg(long, default_value_t = 0)]
    eval_queries: usize,
    /// The eval's segmentation working size (`gcnloc eval --segment-size`).
    /// (At 64x32 the segmentation images of the synthetic season span fewer than the
    /// projection's 256 directions and the eval refuses them; 128x64 is the smallest that
    /// worked.)
    #[arg(long, default_value = "128x64")]
    eval_segment_size: String,
    /// Keep the synthetic season and its bundle in this folder (default: a temporary one,
    /// removed at the end).
    #[arg(long)]
    keep: Option<PathBuf>,
    /// Where gcnloc-teacher is (default: next to this binary).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Report {
    map_frames: usize,
    classes: usize,
    teacher: String,
    storage: &'static str,
    /// Values per descriptor after the projection.
    dim: usize,
    attributes: usize,
    rank_us_per_query: f64,
    rank_p99_us_per_query: f64,
    teacher_rss_mb: f64,
    bundle_mb: f64,
    bundle_load_s: f64,
    build_map_frames_per_s: f64,
    build_map_s: f64,
    segment_ms_per_frame: f64,
    seqslam_ms_per_query: f64,
    /// The streaming search's columns and map thumbnails.
    seqslam_memory_mb: f64,
    eval_peak_rss_mb: Option<f64>,
    eval_s: Option<f64>,
    eval_queries: usize,
    machine: String,
    method: &'static str,
}

const METHOD: &str = "bundled Nordland frames cycled with changes into one synthetic season; \
    gcnloc build-map (rgb, canny; segment = a copy of canny's database, segmentation timed \
    apart); load and RSS of the bundle as the teacher holds it; K = 3 attributes ranked per \
    query frame as for the default student, per attribute; streaming SeqSLAM on thumbnails";

/// A changed copy of a 64 × 32 RGB frame: brightness, a sideways shift, noise.
fn changed(rgb: &[u8], w: usize, h: usize, rng: &mut Rng) -> Vec<u8> {
    let offset = (rng.below(49) as i32) - 24;
    let shift = rng.below(4);
    let mut out = vec![0u8; rgb.len()];
    for y in 0..h {
        for x in 0..w {
            let sx = x.saturating_sub(shift);
            let noise = (rng.below(13) as i32) - 6;
            for c in 0..3 {
                let v = rgb[(y * w + sx) * 3 + c] as i32 + offset + noise;
                out[(y * w + x) * 3 + c] = v.clamp(0, 255) as u8;
            }
        }
    }
    out
}

/// The bundled frames of both seasons (RGB, their size).
fn bundled_frames() -> Result<(Vec<Vec<u8>>, u32, u32), BoxError> {
    let data = super::find_above("data/nordland")?;
    let mut files = Vec::new();
    for season in ["summer", "winter"] {
        for e in std::fs::read_dir(data.join(season))? {
            files.push(e?.path());
        }
    }
    files.sort();
    let mut frames = Vec::new();
    let mut size = (0, 0);
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
    {
        let (w, h, px) = gcnloc_truth::dataset::read_rgb(f)?;
        if size == (0, 0) {
            size = (w, h);
        }
        if (w, h) == size {
            frames.push(px);
        }
    }
    if frames.is_empty() {
        return Err(format!("no frames in {}", data.display()).into());
    }
    Ok((frames, size.0, size.1))
}

fn median_and_p99(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let p99 = v[((v.len() as f64 * 0.99) as usize).min(v.len() - 1)];
    (v[v.len() / 2], p99)
}

/// Resident memory of a process, MB (VmRSS).
fn rss_mb(pid: u32) -> Result<f64, BoxError> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .ok_or("no VmRSS in /proc/PID/status")?;
    Ok(kb / 1024.0)
}

/// The teacher service's memory once it is ready on `bundle`.
fn teacher_rss(bin_dir: &Path, bundle: &Path) -> Result<f64, BoxError> {
    let ns = Namespace::new(&format!("benchs{}", std::process::id()))?;
    let _release = ReleaseOnDrop(ns.clone());
    let node = create_node("bench-scale", &ns)?;
    let stats = StatsReader::open(&node, &ns)?;
    let teacher = bin_dir.join("gcnloc-teacher");
    let child = Command::new(&teacher)
        .args(["--namespace", ns.as_str(), "--map"])
        .arg(bundle)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", teacher.display()))?;
    let children = super::Services(vec![child]);
    super::wait_ready(&stats, "teacher", 1)?;
    let rss = rss_mb(children.0[0].id())?;
    drop(children);
    Ok(rss)
}

/// Runs `command` to its end; returns its peak resident memory in MB (`ru_maxrss` of that
/// process alone, from `wait4`) and its wall time, or its standard error when it fails.
fn peak_rss_of(mut command: Command, log: &Path) -> Result<(f64, f64), BoxError> {
    let started = Instant::now();
    let child = command
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log)?)
        .spawn()?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: plain zero bytes are a valid rusage; wait4 writes it and the status.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `pid` is our own child, not yet waited for (std's Child is never waited on:
    // dropping it does not wait).
    let got = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if got != pid {
        return Err(format!("wait4: {}", std::io::Error::last_os_error()).into());
    }
    let seconds = started.elapsed().as_secs_f64();
    if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(5).collect();
        return Err(format!(
            "{:?} failed (status {status}): {}",
            command.get_program(),
            tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
        )
        .into());
    }
    // Linux reports ru_maxrss in KiB.
    Ok((usage.ru_maxrss as f64 / 1024.0, seconds))
}

/// Writes `count` changed copies of `base` frames (frame i from `base[i % len]`) as one
/// Nordland season into `folder`; calls `each` with every frame's pixels.
fn write_season(
    folder: &Path,
    base: &[Vec<u8>],
    (w, h): (u32, u32),
    count: usize,
    seed: u64,
    mut each: impl FnMut(usize, &[u8]) -> Result<(), BoxError>,
) -> Result<(), BoxError> {
    std::fs::create_dir_all(folder)?;
    let mut rng = Rng::new(seed);
    for i in 0..count {
        let px = changed(&base[i % base.len()], w as usize, h as usize, &mut rng);
        each(i, &px)?;
        image::RgbImage::from_raw(w, h, px)
            .ok_or("frame size")?
            .save(folder.join(format!("images-{i:05}.png")))?;
    }
    Ok(())
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    gcnloc_contract::map::parse_storage_option(&a.storage)?;
    if a.map_frames < 2 * a.frames_per_class.max(1) || a.queries == 0 {
        return Err("--map-frames must hold two classes or more, --queries at least 1".into());
    }
    let say = |m: &str| {
        if !a.json {
            eprintln!("bench scale: {m}");
        }
    };
    let temp = std::env::temp_dir().join(format!("gcnloc-bench-scale-{}", std::process::id()));
    let dir = a.keep.clone().unwrap_or(temp.clone());
    let season = dir.join("season");
    let (base, w, h) = bundled_frames()?;
    say(&format!(
        "writing {} changed copies of {} bundled frames to {}",
        a.map_frames,
        base.len(),
        season.display()
    ));
    let mut thumb = gcnloc_teacher::create("thumbnail")?;
    let tdim = thumb.dim();
    let mut map_thumbs = vec![0f32; a.map_frames * tdim];
    write_season(&season, &base, (w, h), a.map_frames, 1, |i, px| {
        Ok(thumb.describe(px, w, h, &mut map_thumbs[i * tdim..(i + 1) * tdim])?)
    })?;
    let bundle_path = dir.join("map.gcnloc");
    say(&format!(
        "build-map --teacher {} --storage {} ...",
        a.teacher, a.storage
    ));
    let started = Instant::now();
    let out = Command::new(std::env::current_exe()?)
        .arg("build-map")
        .arg(format!("nordland:{}", season.display()))
        .args(["--teacher", &a.teacher, "--storage", &a.storage])
        .args(["--attributes", "rgb,canny", "--classes", "runs"])
        .args(["--run-length", &a.frames_per_class.to_string()])
        // Describe everything: a cached descriptor would not be a measurement.
        .arg("--no-cache")
        .arg("--out")
        .arg(&bundle_path)
        .stdout(Stdio::null())
        .output()?;
    if !out.status.success() {
        return Err(format!("build-map: {}", String::from_utf8_lossy(&out.stderr)).into());
    }
    let build_map_s = started.elapsed().as_secs_f64();
    // K = 3: segment's database is canny's (the segmentation is timed apart).
    let mut bundle = MapBundle::read(&bundle_path)?;
    let mut segment = bundle.attribute(Attribute::Canny)?.clone();
    segment.attribute = Attribute::Segment.name().into();
    bundle.attributes.push(segment);
    bundle.write(&bundle_path)?;
    let bundle_mb = std::fs::metadata(&bundle_path)?.len() as f64 / 1e6;
    let attributes = [Attribute::Rgb, Attribute::Canny, Attribute::Segment];

    say("loading the bundle ...");
    let mut loads = Vec::new();
    for _ in 0..3 {
        let s = Instant::now();
        let b = MapBundle::read(&bundle_path)?;
        let rankers = attributes
            .iter()
            .map(|&at| Ranker::new(&b, at, VectorKind::ReciprocalRank))
            .collect::<Result<Vec<_>, _>>()?;
        std::hint::black_box(&rankers);
        loads.push(s.elapsed().as_secs_f64());
    }
    let bundle_load_s = super::median(loads);
    let bin_dir = a
        .bin_dir
        .clone()
        .unwrap_or_else(gcnloc_transport::host::bin_dir);
    say("starting gcnloc-teacher on it ...");
    let teacher_rss_mb = teacher_rss(&bin_dir, &bundle_path)?;

    say(&format!("ranking {} query frames ...", a.queries));
    let rankers = attributes
        .iter()
        .map(|&at| Ranker::new(&bundle, at, VectorKind::ReciprocalRank))
        .collect::<Result<Vec<_>, _>>()?;
    let mut rgb_teacher = bundle_teacher(&bundle, Attribute::Rgb)?;
    let mut canny_teacher = bundle_teacher(&bundle, Attribute::Canny)?;
    let mut canny = gcnloc_canny::CannyFilter::new(bundle.attribute_settings.canny);
    let dim = rgb_teacher.dim();
    let mut qrng = Rng::new(2);
    let (mut times, mut seq_times) = (Vec::new(), Vec::new());
    let mut stream = Streaming::new(SeqSlam::default(), map_thumbs, tdim);
    let mut qthumb = vec![0f32; tdim];
    let (mut edges, mut d_rgb, mut d_canny) = (
        vec![0u8; (w * h) as usize],
        vec![0f32; dim],
        vec![0f32; dim],
    );
    let first = a.map_frames / 3;
    for q in 0..a.queries + SeqSlam::default().ds {
        let frame = changed(
            &base[(first + q) % base.len()],
            w as usize,
            h as usize,
            &mut qrng,
        );
        thumb.describe(&frame, w, h, &mut qthumb)?;
        let s = Instant::now();
        let answer = stream.push(&qthumb);
        if answer.is_some() {
            seq_times.push(s.elapsed().as_secs_f64() * 1e3);
        }
        std::hint::black_box(answer);
        if q >= a.queries {
            continue;
        }
        canny.apply(&frame, w, h, &mut edges)?;
        rgb_teacher.describe(&frame, w, h, &mut d_rgb)?;
        let grey = gcnloc_teacher::grey_to_rgb(&edges);
        canny_teacher.describe(&grey, w, h, &mut d_canny)?;
        let s = Instant::now();
        for (ranker, d) in rankers.iter().zip([&d_rgb, &d_canny, &d_canny]) {
            std::hint::black_box(ranker.nearest(d, 10)?);
        }
        times.push(s.elapsed().as_secs_f64() * 1e6 / attributes.len() as f64);
    }
    let (rank_us, rank_p99) = median_and_p99(times);
    let (seqslam_ms, _) = median_and_p99(seq_times);
    let seqslam_memory_mb =
        ((a.map_frames * tdim) + a.map_frames * SeqSlam::default().ds) as f64 * 4.0 / 1e6;

    say("segmenting (timed apart) ...");
    let mut seg = gcnloc_segment::Segmenter::load(
        None,
        gcnloc_segment::WorkSize::parse(&bundle.attribute_settings.segment_size)?,
    )?;
    let mut colour = vec![0u8; (w * h * 3) as usize];
    let mut seg_times = Vec::new();
    for f in base.iter().take(6) {
        let s = Instant::now();
        seg.segment_into(f, w, h, Some(&mut colour), None)?;
        seg_times.push(s.elapsed().as_secs_f64() * 1e3);
    }
    seg_times.remove(0);

    let (mut eval_peak_rss_mb, mut eval_s, mut eval_failed) = (None, None, None);
    if a.eval_queries > 0 {
        let query = dir.join("query");
        say(&format!(
            "writing a second traversal of {} frames to {}",
            a.eval_queries,
            query.display()
        ));
        write_season(&query, &base, (w, h), a.eval_queries, 3, |_, _| Ok(()))?;
        say("gcnloc eval of it against the map (peak memory) ...");
        let mut eval = Command::new(std::env::current_exe()?);
        eval.arg("eval")
            .arg("--dataset")
            .arg(format!("nordland:{}", season.display()))
            .arg("--query")
            .arg(format!("nordland:{}", query.display()))
            .args(["--no-depth", "--no-ablations", "--no-cache"])
            .args(["--teachers", &a.teacher, "--storage", &a.storage])
            .args(["--segment-size", &a.eval_segment_size])
            .args(["--classes", "runs", "--run-length"])
            .arg(a.frames_per_class.to_string())
            .arg("--json")
            .arg(dir.join("eval.json"));
        match peak_rss_of(eval, &dir.join("eval.log")) {
            Ok((rss, seconds)) => (eval_peak_rss_mb, eval_s) = (Some(rss), Some(seconds)),
            // The other figures took long to make: reported all the same, the run still fails.
            Err(e) => eval_failed = Some(e),
        }
    }
    let report = Report {
        map_frames: a.map_frames,
        classes: bundle.classes.len(),
        teacher: bundle.teacher.clone(),
        storage: bundle
            .attribute(Attribute::Rgb)?
            .descriptors
            .storage()
            .name(),
        dim,
        attributes: attributes.len(),
        rank_us_per_query: rank_us,
        rank_p99_us_per_query: rank_p99,
        teacher_rss_mb,
        bundle_mb,
        bundle_load_s,
        build_map_frames_per_s: a.map_frames as f64 / build_map_s,
        build_map_s,
        segment_ms_per_frame: super::median(seg_times),
        seqslam_ms_per_query: seqslam_ms,
        seqslam_memory_mb,
        eval_peak_rss_mb,
        eval_s,
        eval_queries: a.eval_queries,
        machine: gcnloc_transport::host::machine(),
        method: METHOD,
    };
    if a.keep.is_none() {
        let _ = std::fs::remove_dir_all(&temp);
    }
    match a.json {
        true => println!("{}", serde_json::to_string_pretty(&report)?),
        false => {
            let v = serde_json::to_value(&report)?;
            for (k, v) in v.as_object().into_iter().flatten() {
                println!("{k:<26} {v}");
            }
        }
    }
    match eval_failed {
        Some(e) => Err(format!("the eval failed (eval_peak_rss_mb is null): {e}").into()),
        None => Ok(()),
    }
}
