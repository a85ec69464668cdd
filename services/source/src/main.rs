//! gcnloc-source: a camera, a video, a stream, or a dataset folder replayed as a live
//! camera, on `frame/rgb`.

mod live;

use clap::Parser;
use gcnloc_contract::dataflow::{self, Policy};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{FrameHeader, ServiceState, NO_CLASS};
use gcnloc_source::{period, FrameFacts, Pacer, Replay};
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{exit_with, FrameError, ServiceArgs};
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::{Backpressure, FrameOutput, EXPECTED_FRAME_PIXELS};
use gcnloc_truth::dataset::{FrameReader, FrameRecord, ImageError, PendingImage};
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Publishes the frames of a camera, video file or stream (`--camera`), or of a dataset
/// (`--dataset`), on `<namespace>/frame/rgb` (RGB8), in order, with frame id, capture stamp,
/// position, odometry and ground-truth place class (when known). A frame that cannot be read
/// is skipped, logged and counted; the replay goes on. A camera or stream that stops giving
/// frames is reopened with back-off, each loss and reopening logged and counted.
#[derive(Parser, Debug)]
#[command(version)]
pub(crate) struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// The dataset: `nordland:<folder>[,spacing_m=<m>]`, `robotcar:<session>[,<class list>]`,
    /// `folder:<folder>[,<poses.csv>]`, or a folder whose layout is detected.
    #[arg(long, required_unless_present_any = ["camera", "decode_video"], conflicts_with = "camera")]
    dataset: Option<String>,
    /// Decode the video FILE and write its frames to stdout for another process (what the
    /// `gcnloc` command reads `video:` datasets with), then exit: frame number, time in the
    /// file (ms, NaN when unknown), width, height, RGB bytes (docs/sensors.md).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["dataset", "camera"])]
    decode_video: Option<std::path::PathBuf>,
    /// A camera, video or stream instead of a dataset: a V4L2 device (`/dev/video0`), a video
    /// file (`drive.mp4`, `.avi`, `.mkv`: read with FFmpeg), a stream (`rtsp://…`,
    /// `http://…`) or a GStreamer pipeline ending in appsink (`gst:videotestsrc ! appsink`).
    /// Frames are stamped when grabbed. A file's end ends the run; a camera or stream that
    /// stops is reopened.
    #[arg(long)]
    camera: Option<String>,
    /// The size asked of a V4L2 device, WxH (the size it gives is logged and used).
    #[arg(long, value_parser = gcnloc_contract::attributes::parse_wxh, requires = "camera")]
    camera_size: Option<(u32, u32)>,
    /// The frame rate asked of a V4L2 device (the rate it gives is logged).
    #[arg(long, requires = "camera")]
    camera_fps: Option<f64>,
    /// Seconds a camera or stream may take to open or to give a frame before it counts as
    /// not there (at start: exit 2) or lost (during the run: reopened).
    #[arg(long, default_value_t = 3.0, requires = "camera")]
    camera_timeout: f64,
    /// The camera's ground truth, by frame number: a CSV of `frame,latitude,longitude`, or a
    /// dataset whose n-th frame the camera's frame n is (a video made from its frames).
    /// Without it frames go out with no position and no class.
    #[arg(long, requires = "camera")]
    truth: Option<String>,
    /// The camera's ground truth by time: a GPS track (GPX, NMEA RMC sentences, or a CSV of
    /// `time,latitude,longitude`, time ISO 8601 or seconds since the epoch). A video file's
    /// frame is placed at the file's start (--track-start, else an MP4's creation time) plus
    /// its time in the file; a live camera's at its grab stamp. With --map (a dataset with
    /// positions) frames get the map's grid classes; frames outside the track get nothing
    /// and are counted.
    #[arg(long, requires = "camera", conflicts_with = "truth")]
    track: Option<std::path::PathBuf>,
    /// When a video file's first frame was taken, ISO 8601 (`2026-06-01T10:00:00Z`), for
    /// --track: what an MP4's creation time says otherwise.
    #[arg(long, requires = "track")]
    track_start: Option<String>,
    /// The map traversal whose place classes the ground truth uses (the dataset a map
    /// bundle was built from). Without it the dataset is its own map. Frames in places the
    /// map lacks go out with no class.
    #[arg(long)]
    map: Option<String>,
    #[command(flatten)]
    ground_truth: GroundTruthArgs,
    /// Frames per second, like a camera, or `native`: a video file at its own rate. Without
    /// it, a dataset or a file goes out as fast as the slowest reader takes frames (a camera
    /// or stream always at its own rate).
    #[arg(long, value_parser = parse_rate)]
    rate: Option<Rate>,
    /// First frame to replay (position in the dataset's order, from 0).
    #[arg(long, default_value_t = 0)]
    start: usize,
    /// Stop before this frame (exclusive). Default: the last frame.
    #[arg(long)]
    end: Option<usize>,
    /// Start again from --start after the last frame, until stopped.
    #[arg(long = "loop")]
    looping: bool,
    /// Id of the first frame published (the launcher sets it when it restarts a source, so
    /// the ids go on from the last frame the pipeline saw).
    #[arg(long, default_value_t = 0)]
    first_id: u64,
    /// Go on after this dataset index (the last frame published before a restart) instead of
    /// starting at --start.
    #[arg(long)]
    resume_after: Option<usize>,
    /// Also publish each frame's stereo pair on `frame/stereo-left` and `frame/stereo-right`
    /// (datasets that have one: RobotCar's wide left/right cameras), for `gcnloc-depth
    /// --stereo`. Same frame id and stamp as the frame.
    #[arg(long)]
    stereo: bool,
}

/// `--rate`: frames per second, or a video file's own rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Rate {
    Hz(f64),
    Native,
}

fn parse_rate(s: &str) -> Result<Rate, String> {
    match s {
        "native" => Ok(Rate::Native),
        _ => match s.parse::<f64>() {
            Ok(r) if r.is_finite() && r > 0.0 => Ok(Rate::Hz(r)),
            _ => Err(format!(
                "{s:?}: a positive number of frames per second, or native"
            )),
        },
    }
}

fn main() -> ExitCode {
    // `--dataset video:…` decodes with OpenCV.
    gcnloc_vision::video::install();
    exit_with("gcnloc-source", run(Args::parse()))
}

fn run(args: Args) -> Result<(), Failure> {
    if args.service.instances != 1 {
        return Err(Failure::bad_input(
            "the source runs as one instance (it numbers the frames)",
        ));
    }
    if let Some(video) = &args.decode_video {
        return decode_video(video);
    }
    let dataset = match (&args.dataset, &args.camera) {
        (_, Some(camera)) => return live::run(&args, camera),
        (Some(dataset), None) => dataset,
        (None, None) => unreachable!("clap requires --dataset, --camera or --decode-video"),
    };
    let rate = match args.rate {
        Some(Rate::Native) => return Err(Failure::bad_input(
            "--rate native is a video file's own rate; a dataset's is given in frames per second",
        )),
        Some(Rate::Hz(r)) => Some(r),
        None => None,
    };
    let settings = args.ground_truth.class_settings();
    let data = Traversal::open(dataset, &settings).map_err(Failure::bad_input)?;
    let classes = match &args.map {
        Some(spec) => Traversal::open(spec, &settings)
            .map_err(Failure::bad_input)?
            .own_classes(args.ground_truth.min_map_images),
        None => data.own_classes(args.ground_truth.min_map_images),
    };
    let class_ids: Vec<u32> = data
        .keys
        .iter()
        .map(|k| classes.id(k).unwrap_or(NO_CLASS))
        .collect();
    let reader = data.reader();
    let frames = reader.frames();
    let replay = Replay::new(frames.len(), args.start, args.end, args.looping)
        .map_err(Failure::bad_input)?;
    let backpressure = args.service.backpressure.unwrap_or(match rate {
        Some(_) => Backpressure::Discard,
        None => Backpressure::Block,
    });
    if args.stereo && reader.stereo_images(&frames[args.start]).is_none() {
        return Err(Failure::bad_input(format!(
            "--stereo: {} has no stereo pairs (RobotCar sessions with stereo/left and stereo/right do)",
            reader.describe()
        )));
    }
    let policy = match backpressure {
        Backpressure::Block => Policy::Block,
        Backpressure::Discard => Policy::Lossy,
    };
    let ports = dataflow::source(args.stereo, policy);
    if args.service.declared(&ports) {
        return Ok(());
    }
    let topics = ports.output_topics();
    let mut rt = ServiceRuntime::start("source", args.service.instance, &args.service.namespace)?;
    let bytes = reader
        .image(&frames[args.start])
        .map_or(EXPECTED_FRAME_PIXELS * 3, |i| i.rgb_bytes());
    let outputs = Outputs {
        rgb: rt.frame_output(topics[0], bytes, backpressure)?,
        stereo: match topics[1..] {
            [left, right] => Some((
                rt.frame_output(left, bytes, backpressure)?,
                rt.frame_output(right, bytes, backpressure)?,
            )),
            _ => None,
        },
    };
    report_skipped(reader, &mut rt);
    eprintln!(
        "gcnloc-source: {} ({} frames, {} place classes), {}",
        reader.describe(),
        frames.len(),
        classes.len(),
        match rate {
            Some(r) => format!("{r} frames/s, {backpressure:?}"),
            None => "as fast as readers allow".into(),
        }
    );
    rt.ready()?;

    let total = replay.total().unwrap_or(0);
    let mut pacer = Pacer::new(period(rate));
    let (indices, mut done) = match args.resume_after {
        Some(after) => {
            let (rest, done) = replay.resume_after(after);
            eprintln!(
                "gcnloc-source: resuming after dataset index {after} with frame id {}",
                args.first_id
            );
            (rest, done)
        }
        None => (replay.indices(), 0),
    };
    for index in indices {
        if !sleep_until_due(&mut pacer, &rt) {
            break;
        }
        let started = Instant::now();
        let frame_id = args.first_id + outputs.rgb.published();
        let sent = publish(&outputs, reader, &frames[index], class_ids[index], frame_id);
        count(&mut rt, &mut pacer, started, frame_id, sent, || {
            format!("frame {index}")
        });
        done += 1;
        rt.set_progress(done, total);
        rt.tick(&[])?;
    }
    finish(&mut rt, &pacer, "reading")
}

/// `--decode-video`: every frame of `video` to stdout ([`gcnloc_truth::dataset::write_frame`]).
fn decode_video(video: &std::path::Path) -> Result<(), Failure> {
    use gcnloc_truth::dataset::{write_frame, VideoDecoder};
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    gcnloc_vision::video::OpenCvVideo
        .decode(video, &mut |f| {
            // A reader that has what it wants closes the pipe: stop, no error.
            Ok(write_frame(&mut out, &f).is_ok())
        })
        .map_err(|e| Failure::bad_input(format!("{}: {e}", video.display())))?;
    use std::io::Write as _;
    let _ = out.flush();
    Ok(())
}

/// Counts one frame: sent (the pacer's schedule, processed since `started`, published) or
/// skipped, saying why.
pub(crate) fn count(
    rt: &mut ServiceRuntime,
    pacer: &mut Pacer,
    started: Instant,
    frame_id: u64,
    sent: Result<(), FrameError>,
    which: impl FnOnce() -> String,
) {
    match sent {
        Ok(()) => {
            pacer.sent(Instant::now());
            rt.processed(started, frame_id);
            rt.published(frame_id);
        }
        Err(e) => {
            eprintln!("gcnloc-source: skipping {}: {e}", which());
            rt.skipped();
        }
    }
}

/// The last report: finished when the input ended, stopping when asked to; the frames that
/// came late said (`doing`: what made them late).
pub(crate) fn finish(rt: &mut ServiceRuntime, pacer: &Pacer, doing: &str) -> Result<(), Failure> {
    let state = if rt.keep_running() {
        ServiceState::Finished
    } else {
        ServiceState::Stopping
    };
    if pacer.late() > 0 {
        eprintln!(
            "gcnloc-source: {} frames were late by more than a period ({doing} them was slower than the rate)",
            pacer.late()
        );
    }
    rt.finish(state, &[])?;
    Ok(())
}

/// Waits for the pacer, in slices short enough to notice a stop request. False when stopping.
pub(crate) fn sleep_until_due(pacer: &mut Pacer, rt: &ServiceRuntime) -> bool {
    loop {
        if !rt.keep_running() {
            return false;
        }
        let wait = pacer.wait(Instant::now());
        if wait.is_zero() {
            return true;
        }
        std::thread::sleep(wait.min(Duration::from_millis(50)));
    }
}

/// The dataset's own skips (files that are not whole images or not the dataset's size,
/// frames its index names but that cannot be used), named once at start and counted as
/// skipped.
fn report_skipped(reader: &dyn FrameReader, rt: &mut ServiceRuntime) {
    const NAMED: usize = 20;
    let skipped = reader.skipped();
    if !skipped.is_empty() {
        eprintln!(
            "gcnloc-source: {} frames of the dataset left out:",
            skipped.len()
        );
    }
    for s in skipped.iter().take(NAMED) {
        eprintln!("gcnloc-source:   {}: {}", s.what, s.reason);
    }
    if skipped.len() > NAMED {
        eprintln!(
            "gcnloc-source: … and {} more left out; `gcnloc dataset info` lists them",
            skipped.len() - NAMED
        );
    }
    for _ in skipped {
        rt.skipped();
    }
}

/// Where a frame goes: `frame/rgb`, and with `--stereo` the stereo pair's topics.
struct Outputs {
    rgb: FrameOutput,
    stereo: Option<(FrameOutput, FrameOutput)>,
}

/// Reads one frame (and its stereo pair) straight into loaned samples and sends them. A
/// stereo pair that cannot be read is logged; the frame itself still goes out.
fn publish(
    outputs: &Outputs,
    reader: &dyn FrameReader,
    record: &FrameRecord,
    class_id: u32,
    frame_id: u64,
) -> Result<(), FrameError> {
    let image = reader.image(record)?;
    let header = FrameFacts {
        frame_id,
        stamp_ns: now_ns(),
        dataset_index: record.index,
        position: record.position,
        odometry_m: record.odometry_m,
        class_id,
    }
    .header(image.width, image.height);
    send(&outputs.rgb, image, header)?;
    if let Some((left_out, right_out)) = &outputs.stereo {
        let pair = reader.stereo_images(record).unwrap_or_else(|| {
            Err(ImageError {
                path: record.path.clone(),
                reason: "no stereo pair".into(),
            })
        });
        match pair {
            Ok((left, right)) => {
                send(left_out, left, header)?;
                send(right_out, right, header)?;
            }
            Err(e) => eprintln!(
                "gcnloc-source: frame {} goes out without its stereo pair: {e}",
                record.index
            ),
        }
    }
    Ok(())
}

/// Decodes `image` into a loaned sample with `header` (its size set from the image).
fn send(output: &FrameOutput, image: PendingImage, header: FrameHeader) -> Result<(), FrameError> {
    let mut loan = output.loan_overwrite(FrameHeader {
        width: image.width,
        height: image.height,
        ..header
    })?;
    // On a decode error the loan is dropped unsent: readers never see a half-written frame.
    image.decode_rgb_into(loan.pixels_mut())?;
    loan.send()?;
    Ok(())
}
