//! `gcnloc bench live`: the whole live pipeline at a camera's size and rate, under the
//! launcher, as a robot would run it.
//!
//! Method: a map and its default student are built from the bundled summer frames for the
//! attributes asked (`gcnloc build-map`, `gcnloc train`; kept under the bench's folder and
//! reused); the bundled winter frames are resized to --size and written once as PNG
//! (looped by name up to --frames: frame i is winter frame i mod 500); `gcnloc run` runs the
//! source at --rate (discard backpressure, as a camera: what the readers cannot take is
//! dropped and counted), canny (and segment) per attribute, the teacher, the graphs and the
//! student, with `--record` a recorder too. This process reads `localization` as a lossy
//! observer: latency = arrival − the capture stamp of the sequence's last frame (one clock).
//! CPU: each service's and the launcher's utime + stime from /proc, sampled every 100 ms;
//! `cpu_cores` is the CPU they used between the first frame and the last localization over
//! that wall time.

use crate::BoxError;
use gcnloc_contract::dataflow::Policy;
use gcnloc_contract::messages::{Attribute, AttributeList};
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_transport::runtime::{create_node, ReleaseOnDrop, StatsReader};
use gcnloc_transport::stats::Histogram;
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::{FrameInput, Wake};
use gcnloc_truth::dataset::nordland_number;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// The camera's frame size, WxH.
    #[arg(long, default_value = "1080x800", value_parser = gcnloc_contract::attributes::parse_wxh)]
    size: (u32, u32),
    /// The camera's frames per second.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// Frames the camera sends.
    #[arg(long, default_value_t = 600)]
    frames: usize,
    /// The attributes the teacher ranks (default: the shipped pipeline's, rgb, as
    /// pipelines/localize.toml; rgb,canny was the default before two teachers,
    /// rgb,canny,segment is the paper's K = 3).
    #[arg(long, default_value = "rgb")]
    attributes: AttributeList,
    /// The map's teachers (`gcnloc build-map --teacher`, given again for each; default: the
    /// shipped map's, `--teacher hog --teacher onnx:models/nordland-cnn.onnx,size=64x32,l2`,
    /// the model found above this binary): two make a map whose student reads both
    /// teachers' nearest images, the teacher service ranking every frame with both.
    #[arg(long)]
    teacher: Vec<String>,
    /// The attributes the map's student reads (`gcnloc train --student-attributes`; default:
    /// the shipped student's, rgb).
    #[arg(long, default_value = "rgb")]
    student_attributes: AttributeList,
    /// The size the map's attribute images are made at (`gcnloc build-map --attribute-size`):
    /// `map`, the map frames' 64x32, which the live filters then follow; `frame`, each frame's
    /// own (what gcnloc did before: Canny of the 1080x800 frame, another image than the map's).
    #[arg(long, default_value = "map")]
    attribute_size: String,
    /// The segmentation's working size (`build-map --segment-size`, `gcnloc-segment --size`).
    #[arg(long, default_value = gcnloc_contract::attributes::DEFAULT_SEGMENT_SIZE)]
    segment_size: String,
    /// Segmentation instances when the attributes have segment.
    #[arg(long, default_value_t = 2)]
    segment_instances: u32,
    /// Record the run too (`gcnloc run --record`): the file's bytes and the recorder's drops.
    #[arg(long)]
    record: bool,
    /// Feed the pipeline from a video instead of the PNG frames: the same frames written once
    /// by ffmpeg as `mjpg` (an AVI, `-q:v 3`) or `h264` (an MP4, libx264's defaults), played
    /// by `gcnloc-source --camera` at its own rate (`--rate native`, the video's rate being
    /// --rate): what a camera's decode costs per frame.
    #[arg(long, value_parser = ["mjpg", "h264"])]
    video: Option<String>,
    /// Feed the localizer through ROS 2 (`ros`): the camera's frames go out of one
    /// pipeline (the source and `gcnloc-ros --frames-out`) as `sensor_msgs/msg/Image` over
    /// DDS on loopback, and into the localizer's (`gcnloc-ros --image-topic`, its source),
    /// whose poses go out as ROS 2 messages too: the latency and losses of a robot's camera
    /// driver to gcnloc's pose, against the same run without it. No ground truth crosses ROS:
    /// no top-1.
    #[arg(long, value_parser = ["ros"])]
    via: Option<String>,
    /// Where the map, the resized frames and the runs are kept (reused between runs).
    #[arg(long, default_value_os_t = std::env::temp_dir().join("gcnloc-bench-live"))]
    dir: PathBuf,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct ServiceRow {
    service: String,
    processed: u64,
    dropped: u64,
    p50_us: f64,
    cpu_s: f64,
}

#[derive(Debug, Serialize)]
struct Output {
    method: &'static str,
    /// What fed the pipeline: the PNG frames (`dataset`), or a video (`video mjpg`, `video h264`).
    source: String,
    /// The source's processing time per frame (a video's: grab and decode, conversion to RGB
    /// into the loaned sample, send), µs, from its stats.
    source_p50_us: f64,
    source_p99_us: f64,
    size: String,
    rate_hz: f64,
    frames: usize,
    attributes: String,
    record: bool,
    /// The run's outcome and exit code (`gcnloc run`).
    outcome: String,
    /// Messages lost on every topic of the run (its table's `lost`, summed).
    lost: u64,
    /// Frames the camera could not send to a full reader (the source's `dropped`).
    camera_dropped: u64,
    /// Frames per second the camera sent, between the first and the last.
    fps: f64,
    localizations: usize,
    /// Top-1 against the frames' ground truth (the map's place classes): the localizations',
    /// and each attribute's nearest map image's (`images/<attribute>`, read lossy: of the
    /// messages this observer took).
    top1: BTreeMap<String, f64>,
    latency_ms_p50: f64,
    latency_ms_p99: f64,
    cpu_cores: f64,
    services: Vec<ServiceRow>,
    #[serde(skip_serializing_if = "Option::is_none")]
    recording_bytes: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    recorder_dropped: Option<u64>,
    /// The frame/rgb messages the recording holds, as `gcnloc run` counted them reading the
    /// file back (every frame the camera sent, for a complete recording).
    #[serde(skip_serializing_if = "Option::is_none")]
    recording_frames: Option<u64>,
    machine: String,
}

/// Right answers of those with a ground truth.
#[derive(Debug, Default)]
pub(super) struct Top1 {
    right: u64,
    of: u64,
}

impl Top1 {
    pub(super) fn count(&mut self, truth: Option<u32>, answer: u32) {
        if let Some(t) = truth {
            self.of += 1;
            self.right += u64::from(t == answer);
        }
    }

    pub(super) fn value(&self) -> f64 {
        self.right as f64 / self.of.max(1) as f64
    }
}

/// What a live bench runs: the camera's size, the frames, the attributes and the map's
/// settings, and where the map, frames and runs are kept.
pub(super) struct Scene {
    pub dir: PathBuf,
    pub size: (u32, u32),
    pub frames: usize,
    pub attributes: AttributeList,
    /// The map's teachers, the first first, and what its student reads.
    pub teachers: Vec<String>,
    pub student_attributes: AttributeList,
    pub attribute_size: String,
    pub segment_size: String,
    pub segment_instances: u32,
}

/// The shipped map's teachers (scripts/demo.sh, pipelines/localize.toml): HOG and the
/// learned CNN, `models/nordland-cnn.onnx` found above this binary.
pub(super) fn shipped_teachers() -> Result<Vec<String>, BoxError> {
    let cnn = super::find_above("models/nordland-cnn.onnx")?;
    Ok(vec![
        "hog".into(),
        format!("onnx:{},size=64x32,l2", cnn.display()),
    ])
}

impl Scene {
    fn of(a: &BenchArgs) -> Result<Self, BoxError> {
        Ok(Self {
            dir: a.dir.clone(),
            size: a.size,
            frames: a.frames,
            attributes: a.attributes.clone(),
            teachers: match a.teacher.as_slice() {
                [] => shipped_teachers()?,
                given => given.to_vec(),
            },
            student_attributes: a.student_attributes.clone(),
            attribute_size: a.attribute_size.clone(),
            segment_size: a.segment_size.clone(),
            segment_instances: a.segment_instances,
        })
    }

    /// Refuses attributes the live benches do not run.
    pub fn check(&self) -> Result<(), BoxError> {
        let x = &self.attributes.0;
        if !x.contains(&Attribute::Rgb) || x.contains(&Attribute::Depth) {
            return Err(
                "--attributes: rgb and any of canny, segment (depth is not benched)".into(),
            );
        }
        Ok(())
    }

    /// The pipeline file's text: the attribute filters, teacher, graph and gcn over `map`,
    /// and the source with `feed` (its arguments, TOML-quoted) and the summer frames' truth.
    pub fn pipeline(
        &self,
        ns: &Namespace,
        map: &Path,
        feed: &str,
        summer: &Path,
    ) -> Result<String, BoxError> {
        let source = format!(
            "[[service]]\nname = \"source\"\nargs = [{feed}, \"--map\", \"nordland:{}\"]\n",
            summer.display()
        );
        self.pipeline_from(ns, map, &source)
    }

    /// The same pipeline with `source` (its `[[service]]` entry) feeding it.
    pub fn pipeline_from(
        &self,
        ns: &Namespace,
        map: &Path,
        source: &str,
    ) -> Result<String, BoxError> {
        let has = |x: Attribute| self.attributes.0.contains(&x);
        let m = serde_json::to_string(&map.display().to_string())?;
        let mut toml = format!("namespace = {:?}\n", ns.as_str());
        if has(Attribute::Canny) {
            toml.push_str("[[service]]\nname = \"canny\"\n");
        }
        if has(Attribute::Segment) {
            toml.push_str(&format!(
                "[[service]]\nname = \"segment\"\ninstances = {}\nargs = [\"--size\", \"{}\", \"--threads\", \"1\"]\n",
                self.segment_instances, self.segment_size
            ));
        }
        toml.push_str(&format!(
            "[[service]]\nname = \"teacher\"\nargs = [\"--map\", {m}, \"--attributes\", \"{}\"]\n\
             [[service]]\nname = \"graph\"\nargs = [\"--map\", {m}]\n\
             [[service]]\nname = \"gcn\"\nargs = [\"--map\", {m}]\n{source}",
            self.attributes,
        ));
        Ok(toml)
    }
}

/// A `gcnloc run` of a scene's pipeline, started by [`Scene::launch`].
pub(super) struct Launched {
    pub launcher: std::process::Child,
    /// The launcher's stderr, read to its end.
    pub said: std::thread::JoinHandle<String>,
    pub dir: PathBuf,
    pub summary: PathBuf,
}

impl Scene {
    /// Writes the pipeline (see [`Scene::pipeline`]) into `dir/<tag>-<pid>/p.toml` and starts
    /// `gcnloc run` of it with `--summary-json` beside it and `extra` arguments.
    #[allow(clippy::too_many_arguments)]
    pub fn launch(
        &self,
        gcnloc: &Path,
        ns: &Namespace,
        map: &Path,
        feed: &str,
        summer: &Path,
        tag: &str,
        extra: &[std::ffi::OsString],
    ) -> Result<Launched, BoxError> {
        let toml = self.pipeline(ns, map, feed, summer)?;
        self.launch_text(gcnloc, &toml, tag, extra)
    }

    /// Starts `gcnloc run` of the pipeline `toml`, written into `dir/<tag>-<pid>/p.toml`.
    pub fn launch_text(
        &self,
        gcnloc: &Path,
        toml: &str,
        tag: &str,
        extra: &[std::ffi::OsString],
    ) -> Result<Launched, BoxError> {
        let dir = self.dir.join(format!("{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let (pipeline, summary) = (dir.join("p.toml"), dir.join("summary.json"));
        std::fs::write(&pipeline, toml)?;
        let mut launcher = Command::new(gcnloc)
            .arg("run")
            .arg(&pipeline)
            .arg("--summary-json")
            .arg(&summary)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()?;
        let err = launcher.stderr.take().ok_or("the launcher's stderr")?;
        let said = std::thread::spawn(move || std::io::read_to_string(err).unwrap_or_default());
        Ok(Launched {
            launcher,
            said,
            dir,
            summary,
        })
    }
}

/// utime + stime of a process, seconds (None once it is gone).
pub(super) fn cpu_seconds(pid: u32) -> Option<f64> {
    // utime and stime: fields 14 and 15 of proc(5).
    let f = gcnloc_transport::writers::stat_fields(pid)?;
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    Some(ticks / hz)
}

/// The processes of a summary's service row.
pub(super) fn rows_pids(r: &serde_json::Value) -> Vec<u32> {
    r["pids"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|p| p.as_u64())
                .map(|p| p as u32)
                .collect()
        })
        .unwrap_or_default()
}

/// The bench's map and student for `attributes`, built once.
pub(super) fn map_for(a: &Scene, gcnloc: &Path, summer: &Path) -> Result<PathBuf, BoxError> {
    let names: Vec<String> = a
        .attributes
        .0
        .iter()
        .map(|x| x.name().to_string())
        .collect();
    let mut sized = match a.attribute_size.as_str() {
        "map" => String::new(),
        other => format!("-attributes-at-{other}"),
    };
    if a.attributes.0.contains(&Attribute::Segment) {
        sized.push_str(&format!("-segment-{}", a.segment_size));
    }
    // A map per student and set of teachers (its file's name says which).
    let student = Attribute::list_name(&a.student_attributes.0);
    sized.push_str(&format!("-student-{}", student.replace(',', "-")));
    let tag: String = a
        .teachers
        .iter()
        .map(|t| {
            let stem = std::path::Path::new(t.split(',').next().unwrap_or(t))
                .file_stem()
                .map_or(t.clone(), |s| s.to_string_lossy().into_owned());
            format!("-{}", stem.trim_start_matches("onnx:"))
        })
        .collect();
    sized.push_str(&format!("-teachers{tag}"));
    let map = a.dir.join(format!("map-{}{sized}.gcnloc", names.join("-")));
    if map.is_file() {
        return Ok(map);
    }
    let spec = format!("nordland:{}", summer.display());
    let list = names.join(",");
    let partial = map.with_extension("partial");
    let mut build = vec![
        "build-map",
        &spec,
        "--attributes",
        &list,
        "--attribute-size",
        &a.attribute_size,
        "--segment-size",
        &a.segment_size,
    ];
    for t in &a.teachers {
        build.extend(["--teacher", t]);
    }
    build.push("--out");
    for args in [
        build,
        vec!["train", &spec, "--student-attributes", &student, "--map"],
    ] {
        let out = Command::new(gcnloc)
            .args(&args)
            .arg(&partial)
            .stdout(Stdio::null())
            .output()?;
        if !out.status.success() {
            return Err(format!(
                "gcnloc {}: {}",
                args[0],
                String::from_utf8_lossy(&out.stderr)
            )
            .into());
        }
    }
    std::fs::rename(&partial, &map)?;
    Ok(map)
}

/// The frames of `dir` (`frames_for`'s, in file order) as a video of `codec` at --rate,
/// written once by the `ffmpeg` program (this process links no video encoder).
fn video_for(a: &BenchArgs, dir: &Path, codec: &str) -> Result<PathBuf, BoxError> {
    let (w, h) = a.size;
    let (file, options): (_, &[&str]) = match codec {
        "mjpg" => (
            format!("video-{w}x{h}-{}-{}.avi", a.frames, a.rate),
            &["-c:v", "mjpeg", "-q:v", "3"],
        ),
        _ => (
            format!("video-{w}x{h}-{}-{}.mp4", a.frames, a.rate),
            &["-c:v", "libx264", "-pix_fmt", "yuv420p"],
        ),
    };
    let out = a.dir.join(file);
    if out.is_file() {
        return Ok(out);
    }
    let partial = out.with_extension(format!(
        "partial.{}",
        out.extension().and_then(|e| e.to_str()).unwrap_or("avi")
    ));
    // The frames' names sort in their order (images-NNNNN, a loop's 100,000 numbers on).
    let ran = Command::new("ffmpeg")
        .args([
            "-loglevel",
            "error",
            "-y",
            "-framerate",
            &a.rate.to_string(),
        ])
        .args(["-pattern_type", "glob", "-i"])
        .arg(dir.join("images-*.png"))
        .args(options)
        .arg(&partial)
        .output()
        .map_err(|e| format!("bench live --video runs ffmpeg, which could not be started: {e}"))?;
    if !ran.status.success() {
        return Err(format!(
            "ffmpeg could not write {}: {}",
            partial.display(),
            String::from_utf8_lossy(&ran.stderr)
        )
        .into());
    }
    std::fs::rename(&partial, &out)?;
    Ok(out)
}

/// The winter frames at `size`, `frames` of them (looping over the 500), written once.
pub(super) fn frames_for(a: &Scene, winter: &Path) -> Result<PathBuf, BoxError> {
    let (w, h) = a.size;
    let dir = a.dir.join(format!("winter-{w}x{h}-{}-placed", a.frames));
    let done = dir.join(".complete");
    if done.is_file() {
        return Ok(dir);
    }
    std::fs::create_dir_all(&dir)?;
    let mut sources: Vec<PathBuf> = std::fs::read_dir(winter)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    sources.sort();
    if sources.is_empty() {
        return Err(format!("no PNG frames in {}", winter.display()).into());
    }
    let unique = sources.len().min(a.frames);
    for (i, src) in sources.iter().take(unique).enumerate() {
        let img = image::open(src).map_err(|e| format!("{}: {e}", src.display()))?;
        let img = img
            .resize_exact(w, h, image::imageops::FilterType::Triangle)
            .to_rgb8();
        let file = std::fs::File::create(dir.join(format!("u{i:05}.png")))?;
        let encoder = image::codecs::png::PngEncoder::new_with_quality(
            std::io::BufWriter::new(file),
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Sub,
        );
        img.write_with_encoder(encoder)?;
    }
    // Named as the winter frame they are (its Nordland file number, which is its place: the
    // ground truth), each loop after the first 100,000 numbers on (places no map has: not
    // counted in top-1, localized all the same).
    for i in 0..a.frames {
        let number = nordland_number(&sources[i % unique]).ok_or_else(|| {
            format!(
                "{}: not a Nordland frame name",
                sources[i % unique].display()
            )
        })?;
        let number = number + 100_000 * (i / unique) as u64;
        let link = dir.join(format!("images-{number:05}.png"));
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(format!("u{:05}.png", i % unique), &link)?;
    }
    std::fs::write(&done, b"")?;
    Ok(dir)
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    if !(a.rate.is_finite() && a.rate > 0.0) || a.frames < 20 {
        return Err("--rate must be positive and --frames at least 20".into());
    }
    let scene = Scene::of(a)?;
    scene.check()?;
    std::fs::create_dir_all(&a.dir)?;
    let gcnloc = std::env::current_exe()?;
    let data = super::find_above("data/nordland")?;
    eprintln!("bench live: the map and student for {} ...", a.attributes);
    let map = map_for(&scene, &gcnloc, &data.join("summer"))?;
    eprintln!(
        "bench live: {} frames at {}x{} ...",
        a.frames, a.size.0, a.size.1
    );
    let frames = frames_for(&scene, &data.join("winter"))?;
    let video = match &a.video {
        Some(codec) => {
            eprintln!("bench live: the frames as a {codec} video ...");
            Some(video_for(a, &frames, codec)?)
        }
        None => None,
    };

    let ns = Namespace::new(&format!("benchlive{}", std::process::id()))?;
    let _release = ReleaseOnDrop(ns.clone());
    let node = create_node("bench-live", &ns)?;
    let stats = StatsReader::open(&node, &ns)?;
    // The pose is the last answer out (after its localization): latency is grab to pose.
    let mut answers = FrameInput::open_with(&node, &ns, Topic::Pose, Policy::Lossy, Wake::Park)?;
    let mut camera = FrameInput::open_with(&node, &ns, Topic::FrameRgb, Policy::Lossy, Wake::Park)?;
    // Each attribute's nearest map images (what the default student reads): the class of the
    // nearest against the frame's ground truth is the attribute's top-1.
    let map_classes: Vec<u32> = gcnloc_contract::map::MapBundle::read(&map)?
        .frames
        .iter()
        .map(|f| f.class)
        .collect();
    let mut nearest = Vec::new();
    for &x in &a.attributes.0 {
        let topic = Topic::Images(x, 0);
        let input = FrameInput::open_with(&node, &ns, topic, Policy::Lossy, Wake::Park)?;
        nearest.push((topic.name(), input, Top1::default()));
    }
    let mut answered = Top1::default();
    // The video's frame n is the frames folder's n-th: its ground truth.
    let feed = match &video {
        Some(v) => format!(
            "\"--camera\", {:?}, \"--truth\", \"nordland:{}\", \"--rate\", \"native\"",
            v.display().to_string(),
            frames.display()
        ),
        None => format!(
            "\"--dataset\", \"nordland:{}\", \"--rate\", \"{}\"",
            frames.display(),
            a.rate
        ),
    };
    let recording_in = |dir: &Path| dir.join("run.mcap");
    let extra: Vec<std::ffi::OsString> = match a.record {
        // The recording goes into the run's own folder (made by `launch`).
        true => vec![
            "--record".into(),
            recording_in(&a.dir.join(format!("run-{}", std::process::id()))).into(),
        ],
        false => Vec::new(),
    };
    // Through ROS 2: the camera in a pipeline of its own, its frames to the localizer's
    // `ros` entry over DDS on loopback, in a domain of this bench's.
    let domain = 100 + std::process::id() % 100;
    let ros_topic = "gcnloc_bench/image_raw";
    let mut cam_stats = None;
    let (toml, mut camera_run) = match a.via.as_deref() {
        Some(_) => {
            let entry = format!(
                "[[service]]\nname = \"ros\"\nargs = [\"--image-topic\", \"{ros_topic}\", \"--domain-id\", \"{domain}\"]\n"
            );
            let cam_ns = Namespace::new(&format!("benchlivecam{}", std::process::id()))?;
            // The camera pipeline's processes, for their CPU.
            let cam_node = create_node("bench-live", &cam_ns)?;
            let stats = StatsReader::open(&cam_node, &cam_ns)?;
            cam_stats = Some((stats, cam_node, ReleaseOnDrop(cam_ns.clone())));
            let cam = format!(
                "namespace = {:?}\n[[service]]\nname = \"source\"\nargs = [{feed}]\n\
                 [[service]]\nname = \"ros\"\nargs = [\"--frames-out\", \"{ros_topic}\", \"--domain-id\", \"{domain}\", \"--wait-subscriber\", \"30\"]\n",
                cam_ns.as_str()
            );
            (
                scene.pipeline_from(&ns, &map, &entry)?,
                Some((cam_ns, cam, None)),
            )
        }
        None => (
            scene.pipeline(&ns, &map, &feed, &data.join("summer"))?,
            None,
        ),
    };
    let Launched {
        mut launcher,
        said,
        dir: run_dir,
        summary,
    } = scene.launch_text(&gcnloc, &toml, "run", &extra)?;
    let recording = recording_in(&run_dir);
    eprintln!("bench live: running ...");
    let (mut sigterm_sent, mut camera_done) = (false, None);
    let mut pids: BTreeMap<u32, String> = BTreeMap::new();
    pids.insert(launcher.id(), "launcher".into());
    let mut cpu: BTreeMap<u32, f64> = BTreeMap::new();
    let mut latency = Histogram::default();
    let (mut first_frame, mut last_frame, mut last_answer) = (None, None, None);
    let (mut cpu_at_first, mut cpu_at_last_answer) = (0.0, 0.0);
    let mut localizations = 0;
    let mut sampled = Instant::now() - Duration::from_secs(1);
    let status = loop {
        while let Some(f) = camera.next(Duration::ZERO)? {
            let _ = f;
            last_frame = Some(Instant::now());
            if first_frame.is_none() {
                first_frame = last_frame;
                cpu_at_first = cpu.values().sum();
            }
        }
        while let Some(f) = answers.next(Duration::from_millis(2))? {
            if let Ok(p) = f
                .pixels()
                .map_err(|e| e.to_string())
                .and_then(|px| gcnloc_contract::pose::Pose::read(px).map_err(|e| e.to_string()))
            {
                latency.record_ns(now_ns().saturating_sub(p.stamp_ns));
                answered.count(f.header().class(), p.class);
                localizations += 1;
                last_answer = Some(Instant::now());
                cpu_at_last_answer = cpu.values().sum();
            }
        }
        for (_, input, top1) in nearest.iter_mut() {
            while let Some(f) = input.next(Duration::ZERO)? {
                let first = f.f32_values().ok().and_then(|v| v.first().copied());
                let class = first.and_then(|p| map_classes.get(p as usize).copied());
                if let Some(class) = class {
                    top1.count(f.header().class(), class);
                }
            }
        }
        for m in stats.drain()? {
            // The localizer's ROS 2 camera is up: the camera's pipeline starts.
            if let Some((_, cam, started @ None)) = &mut camera_run {
                if m.service_name() == "ros" {
                    let cam = scene.launch_text(&gcnloc, cam, "camera", &[])?;
                    pids.insert(cam.launcher.id(), "camera:launcher".into());
                    *started = Some(cam);
                }
            }
            pids.entry(m.pid)
                .or_insert_with(|| format!("{}#{}", m.service_name(), m.instance));
        }
        if let Some((cam_stats, _, _)) = &cam_stats {
            for m in cam_stats.drain()? {
                pids.entry(m.pid)
                    .or_insert_with(|| format!("camera:{}#{}", m.service_name(), m.instance));
            }
        }
        // The camera's replay is over: the localizer finishes what it was sent, then stops
        // as systemd stops it.
        if let Some((_, _, Some(cam))) = &mut camera_run {
            if camera_done.is_none() && cam.launcher.try_wait()?.is_some() {
                camera_done = Some(Instant::now());
            }
            let quiet = |t: Option<Instant>, s: u64| t.is_some_and(|t| t.elapsed().as_secs() >= s);
            let tail_done = quiet(last_answer, 3) || quiet(camera_done, 30);
            if !sigterm_sent && camera_done.is_some() && tail_done {
                // SAFETY: kill(2) on the launcher this process spawned and has not reaped.
                unsafe {
                    libc::kill(launcher.id() as libc::pid_t, libc::SIGTERM);
                }
                sigterm_sent = true;
            }
        }
        if sampled.elapsed() >= Duration::from_millis(100) {
            sampled = Instant::now();
            for &pid in pids.keys() {
                if let Some(s) = cpu_seconds(pid) {
                    cpu.insert(pid, s);
                }
            }
        }
        if let Some(status) = launcher.try_wait()? {
            break status;
        }
    };
    let said = said.join().unwrap_or_default();
    let read_summary = |summary: &Path, said: &str| -> Result<serde_json::Value, BoxError> {
        Ok(std::fs::read_to_string(summary)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| format!("gcnloc run wrote no summary (exit {status}): {said}"))?)
    };
    let s = read_summary(&summary, &said)?;
    let u = |v: &serde_json::Value| v.as_u64().unwrap_or(0);
    let rows = |k: &str| s[k].as_array().cloned().unwrap_or_default();
    let mut lost: u64 = rows("topics").iter().map(|t| u(&t["lost"])).sum();
    // Through ROS 2: the camera's pipeline's own losses, and the frames its source sent that
    // the localizer's ROS 2 camera did not get.
    let mut camera_rows = Vec::new();
    if let Some((_, _, cam)) = camera_run.take() {
        let cam =
            cam.ok_or("the localizer's ros entry never reported: the camera never started")?;
        let cam_said = cam.said.join().unwrap_or_default();
        let c = read_summary(&cam.summary, &cam_said)?;
        let c_rows = |k: &str| c[k].as_array().cloned().unwrap_or_default();
        lost += c_rows("topics").iter().map(|t| u(&t["lost"])).sum::<u64>();
        let published = |rows: &[serde_json::Value], service: &str| {
            rows.iter()
                .find(|r| r["service"] == service)
                .map_or(0, |r| u(&r["published"]))
        };
        let sent = published(&c_rows("services"), "source");
        let got = published(&rows("services"), "ros");
        lost += sent.saturating_sub(got);
        camera_rows = c_rows("services");
    }
    let mut services = Vec::new();
    let tagged = camera_rows
        .iter()
        .map(|r| ("camera:", r.clone()))
        .chain(rows("services").into_iter().map(|r| ("", r)));
    for (tag, r) in tagged {
        let label = format!(
            "{tag}{}#{}",
            r["service"].as_str().unwrap_or("?"),
            u(&r["instance"])
        );
        let cpu_s = rows_pids(&r).iter().filter_map(|p| cpu.get(p)).sum::<f64>() + 0.0;
        services.push(ServiceRow {
            service: label,
            processed: u(&r["processed"]),
            dropped: u(&r["dropped"]),
            p50_us: r["p50_us"].as_f64().unwrap_or(0.0),
            cpu_s,
        });
    }
    let camera_dropped = services
        .iter()
        .find(|r| r.service == "source#0" || r.service == "camera:source#0")
        .map_or(0, |r| r.dropped);
    let source_row = rows("services")
        .into_iter()
        .chain(camera_rows.iter().cloned())
        .find(|r| r["service"] == "source")
        .unwrap_or_default();
    let span = |a: Option<Instant>, b: Option<Instant>| match (a, b) {
        (Some(a), Some(b)) if b > a => (b - a).as_secs_f64(),
        _ => 0.0,
    };
    let (camera_s, busy_s) = (
        span(first_frame, last_frame),
        span(first_frame, last_answer),
    );
    let output = Output {
        method: "gcnloc run of source (--rate, discard; with --video a video of the same \
                 frames at its own rate, --camera), the attribute filters, teacher, graph \
                 and gcn on the bundled winter frames resized to --size (PNG), map and student \
                 from the bundled summer frames; with --via ros the source and gcnloc-ros \
                 --frames-out in a pipeline of their own, the localizer's source gcnloc-ros \
                 --image-topic, DDS on loopback between them, the localizer stopped by SIGTERM \
                 3 s after its last pose; latency = arrival of the pose at a lossy \
                 observer − the capture (grab) stamp of the sequence's last frame; CPU from \
                 /proc every 100 ms, cpu_cores = CPU of the services and the launchers between \
                 the first frame and the last pose / that wall time",
        source: match (&a.video, &a.via) {
            (Some(codec), _) => format!("video {codec}"),
            (None, Some(_)) => format!(
                "dataset (PNG), through ROS 2: gcnloc-ros --frames-out, DDS on loopback \
                 (domain {domain}), gcnloc-ros --image-topic"
            ),
            (None, None) => "dataset (PNG)".into(),
        },
        source_p50_us: source_row["p50_us"].as_f64().unwrap_or(0.0),
        source_p99_us: source_row["p99_us"].as_f64().unwrap_or(0.0),
        size: format!("{}x{}", a.size.0, a.size.1),
        rate_hz: a.rate,
        frames: a.frames,
        attributes: a.attributes.to_string(),
        record: a.record,
        outcome: format!(
            "{} (exit {})",
            s["outcome"].as_str().unwrap_or("?"),
            status.code().unwrap_or(-1)
        ),
        lost,
        camera_dropped,
        fps: match camera_s > 0.0 {
            true => {
                (u(&rows("topics")
                    .iter()
                    .find(|t| t["topic"] == "frame/rgb")
                    .cloned()
                    .unwrap_or_default()["received"]) as f64
                    - 1.0)
                    / camera_s
            }
            false => 0.0,
        },
        localizations,
        // No ground truth crosses ROS 2.
        top1: match a.via {
            Some(_) => BTreeMap::new(),
            None => std::iter::once(("localization".to_string(), answered.value()))
                .chain(nearest.iter().map(|(t, _, top1)| (t.clone(), top1.value())))
                .collect(),
        },
        latency_ms_p50: latency.quantile_us(0.5) / 1e3,
        latency_ms_p99: latency.quantile_us(0.99) / 1e3,
        cpu_cores: match busy_s > 0.0 {
            true => (cpu_at_last_answer - cpu_at_first) / busy_s,
            false => 0.0,
        },
        services,
        recording_bytes: a
            .record
            .then(|| std::fs::metadata(&recording).map_or(0, |m| m.len())),
        recorder_dropped: a.record.then(|| {
            rows("services")
                .iter()
                .find(|r| r["service"] == "record")
                .map_or(0, |r| u(&r["dropped"]))
        }),
        recording_frames: a
            .record
            .then(|| rows("recordings").iter().map(|r| u(&r["frames"])).sum()),
        machine: gcnloc_transport::host::machine(),
    };
    let _ = std::fs::remove_file(&recording);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&output)?);
        return Ok(());
    }
    println!(
        "{} at {} Hz, {} frames, {}{}, from {}: {}",
        output.size,
        output.rate_hz,
        output.frames,
        output.attributes,
        if a.record { ", recorded" } else { "" },
        output.source,
        output.outcome
    );
    println!(
        "source per frame (read{}, RGB into the sample, send): p50 {:.0} µs, p99 {:.0} µs",
        if a.video.is_some() {
            " and decode"
        } else {
            " the PNG"
        },
        output.source_p50_us,
        output.source_p99_us
    );
    println!(
        "lost {} (camera dropped {}), {:.1} frames/s, {} localizations, latency p50 {:.1} ms p99 {:.1} ms, {:.2} cores",
        output.lost,
        output.camera_dropped,
        output.fps,
        output.localizations,
        output.latency_ms_p50,
        output.latency_ms_p99,
        output.cpu_cores
    );
    let top1: Vec<String> = output
        .top1
        .iter()
        .map(|(k, v)| format!("{k} {v:.3}"))
        .collect();
    if !top1.is_empty() {
        println!("top-1: {}", top1.join(", "));
    }
    println!(
        "{:<16} {:>9} {:>8} {:>9} {:>7}",
        "service", "processed", "dropped", "p50 µs", "CPU s"
    );
    for r in &output.services {
        println!(
            "{:<16} {:>9} {:>8} {:>9.0} {:>7.2}",
            r.service, r.processed, r.dropped, r.p50_us, r.cpu_s
        );
    }
    if let (Some(b), Some(d), Some(f)) = (
        output.recording_bytes,
        output.recorder_dropped,
        output.recording_frames,
    ) {
        println!(
            "recording: {:.1} MB, {f} frames, the recorder dropped {d}",
            b as f64 / 1e6
        );
    }
    println!("{}", output.machine);
    Ok(())
}
