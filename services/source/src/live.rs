//! The source's camera loop (`--camera`): grab, stamp, convert into a loaned sample, send;
//! a file's end ends the run, a live source's is a loss, reopened with back-off.

use crate::{count, finish, sleep_until_due, Args, Rate};
use gcnloc_contract::dataflow::{self, Policy};
use gcnloc_contract::fail::Failure;
use gcnloc_source::camera::{Ask, Backoff, Camera, CameraSpec, Grabbed};
use gcnloc_source::truth::{CameraTruth, Known, TrackTruth};
use gcnloc_source::{period, FrameFacts, Pacer};
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::FrameError;
use gcnloc_transport::transport::{Backpressure, FrameOutput};
use gcnloc_truth::track::{mp4_creation_ns, parse_iso8601_ns};
use std::time::{Duration, Instant};

/// The first wait before reopening a lost camera, and the longest.
const REOPEN_FIRST: Duration = Duration::from_millis(100);
const REOPEN_MOST: Duration = Duration::from_secs(5);

pub(crate) fn run(args: &Args, camera: &str) -> Result<(), Failure> {
    let spec = CameraSpec::parse(camera).map_err(Failure::bad_input)?;
    refuse_dataset_options(args)?;
    if !(args.camera_timeout.is_finite() && args.camera_timeout > 0.0) {
        return Err(Failure::bad_input(format!(
            "--camera-timeout must be a positive number of seconds, not {}",
            args.camera_timeout
        )));
    }
    if args.map.is_some() && args.truth.is_none() && args.track.is_none() {
        return Err(Failure::bad_input(
            "--map labels the camera's frames with a map's classes: it needs --truth or --track",
        ));
    }
    let mut truth = match (&args.truth, &args.track) {
        (Some(t), _) => Truth::ByFrame(
            CameraTruth::open(t, args.map.as_deref(), &args.ground_truth)
                .map_err(Failure::bad_input)?,
        ),
        (None, Some(track)) => {
            let start_ns = match (&args.track_start, spec.is_live()) {
                (Some(_), true) => {
                    return Err(Failure::bad_input(
                        "--track-start is a video file's start; a live camera's frames are placed by their grab stamps",
                    ))
                }
                (Some(iso), false) => Some(
                    parse_iso8601_ns(iso)
                        .map_err(|e| Failure::bad_input(format!("--track-start: {e}")))?,
                ),
                (None, false) => Some(mp4_creation_ns(std::path::Path::new(camera)).ok_or_else(
                    || {
                        Failure::bad_input(format!(
                            "--track: {spec} says no creation time (an MP4's moov/mvhd): give \
                             --track-start with when its first frame was taken"
                        ))
                    },
                )?),
                (None, true) => None,
            };
            Truth::ByTime(Box::new(
                TrackTruth::open(track, start_ns, args.map.as_deref(), &args.ground_truth)
                    .map_err(Failure::bad_input)?,
            ))
        }
        (None, None) => Truth::Nothing,
    };
    // A camera or stream gives frames at its own pace and cannot wait for a reader: a slow
    // reader loses frames (counted). A file can wait, and does unless it is paced.
    let paced = spec.is_live() || args.rate.is_some();
    let backpressure = args.service.backpressure.unwrap_or(match paced {
        true => Backpressure::Discard,
        false => Backpressure::Block,
    });
    let policy = match backpressure {
        Backpressure::Block => Policy::Block,
        Backpressure::Discard => Policy::Lossy,
    };
    let ports = dataflow::source(false, policy);
    if args.service.declared(&ports) {
        return Ok(());
    }
    let ask = Ask {
        size: args.camera_size,
        fps: args.camera_fps,
        timeout: Duration::from_secs_f64(args.camera_timeout),
    };
    eprintln!(
        "gcnloc-source: OpenCV's video backends: {}",
        gcnloc_source::camera::backends()
    );
    let mut cam = Camera::open(&spec, &ask).map_err(Failure::bad_input)?;
    let rate_hz = match args.rate {
        Some(Rate::Hz(r)) => Some(r),
        Some(Rate::Native) if spec.is_live() => None,
        Some(Rate::Native) => Some(cam.fps.ok_or_else(|| {
            Failure::bad_input(format!(
                "--rate native: {spec} does not say its frame rate; give one in frames per second"
            ))
        })?),
        None => None,
    };
    eprintln!(
        "gcnloc-source: {spec} ({}, OpenCV {}): {}, {}",
        spec.kind().name(),
        cam.backend,
        gave(&cam, &ask),
        match (rate_hz, spec.is_live()) {
            (Some(r), _) => format!("{r} frames/s, {backpressure:?}"),
            (None, true) => format!("at its own rate, {backpressure:?}"),
            (None, false) => "as fast as readers allow".into(),
        }
    );
    if let (Truth::ByTime(t), Some(frames), Some(fps)) = (&truth, cam.frame_count(), cam.fps) {
        if !t.overlaps(frames as f64 / fps * 1e3) {
            return Err(Failure::bad_input(format!(
                "--track {}: its fixes do not overlap {spec} ({frames} frames at {fps} frames/s from {})",
                t.describe(),
                t.start_ns().map_or("?".into(), |s| format!("{:.3} s after the epoch", s as f64 / 1e9))
            )));
        }
    }
    match &truth {
        Truth::ByFrame(t) => eprintln!("gcnloc-source: ground truth {}", t.describe()),
        Truth::ByTime(t) => eprintln!("gcnloc-source: ground truth by time, track {}", t.describe()),
        Truth::Nothing => eprintln!(
            "gcnloc-source: no ground truth (--truth, --track): frames go out with no position and no class"
        ),
    }
    let mut rt = ServiceRuntime::start("source", args.service.instance, &args.service.namespace)?;
    let output = rt.frame_output(ports.output_topics()[0], cam.rgb_bytes(), backpressure)?;
    rt.ready()?;

    // Frame n of the file or stream (the truth's key, the header's dataset index).
    let mut number = 0u64;
    if let Some(after) = args.resume_after {
        number = after as u64 + 1;
        if spec.is_live() {
            eprintln!(
                "gcnloc-source: restarted on a live {}: going on with frame id {}",
                spec.kind().name(),
                args.first_id
            );
        } else {
            cam.seek(number).map_err(Failure::failed)?;
            eprintln!(
                "gcnloc-source: resuming after frame {after} of {spec} with frame id {}",
                args.first_id
            );
        }
    }
    let total = match (spec.is_live() || args.looping, cam.frame_count()) {
        (false, Some(n)) => n,
        _ => 0,
    };
    let mut pacer = Pacer::new(period(rate_hz));
    let mut reopened = 0u32;
    loop {
        if !sleep_until_due(&mut pacer, &rt) {
            break;
        }
        let grabbed = cam.grab().map_err(Failure::failed)?;
        let Some(grabbed) = grabbed else {
            if !spec.is_live() {
                if args.looping && number > 0 {
                    cam.seek_start().map_err(Failure::failed)?;
                    number = 0;
                    continue;
                }
                break;
            }
            let Some(again) = reopen(&spec, &ask, &mut rt, &mut reopened, number)? else {
                break;
            };
            cam = again;
            continue;
        };
        // Processing time: a file's decode, conversion and send; a live source's without the
        // wait for its next frame.
        let started = grabbed.started;
        let frame_id = args.first_id + output.published();
        let known = match &mut truth {
            Truth::ByFrame(t) => t.get(number),
            Truth::ByTime(t) => t.get(grabbed.stamp_ns, grabbed.media_ms),
            Truth::Nothing => Known::NOTHING,
        };
        let sent = publish(&output, &cam, grabbed, known, number, frame_id);
        count(&mut rt, &mut pacer, started, frame_id, sent, || {
            format!("frame {number} of {spec}")
        });
        number += 1;
        rt.set_progress(number, total);
        rt.tick(&[])?;
    }
    if let Truth::ByTime(t) = &truth {
        if t.outside > 0 {
            eprintln!(
                "gcnloc-source: {} frames were outside the track's time span: no position, no class",
                t.outside
            );
        }
    }
    if reopened > 0 {
        eprintln!("gcnloc-source: {spec} was lost and reopened {reopened} times");
    }
    finish(&mut rt, &pacer, "grabbing")
}

/// What is known of the camera's frames.
enum Truth {
    ByFrame(CameraTruth),
    // Boxed: a track and its place classes are large, and there is one per process.
    ByTime(Box<TrackTruth>),
    Nothing,
}

/// The options that only mean something for a dataset, refused with a camera.
fn refuse_dataset_options(args: &Args) -> Result<(), Failure> {
    let given = [
        ("--stereo", args.stereo),
        ("--start", args.start != 0),
        ("--end", args.end.is_some()),
    ];
    match given.iter().find(|(_, on)| *on) {
        Some((name, _)) => Err(Failure::bad_input(format!(
            "{name} is an option of a dataset replay, not of --camera"
        ))),
        None => Ok(()),
    }
}

/// "W×H at F frames/s (asked …)": what the device or file actually gives.
fn gave(cam: &Camera, ask: &Ask) -> String {
    let fps = cam
        .fps
        .map_or("an unknown rate".into(), |f| format!("{f:.3} frames/s"));
    let asked: Vec<String> = ask
        .size
        .map(|(w, h)| format!("{w}×{h}"))
        .into_iter()
        .chain(ask.fps.map(|f| format!("{f} frames/s")))
        .collect();
    let asked = match asked.is_empty() {
        true => String::new(),
        false => format!(" (asked {})", asked.join(" at ")),
    };
    format!("{}×{} at {fps}{asked}", cam.width, cam.height)
}

/// Reopens a lost live source, waiting longer after each failed try, until it gives a frame
/// again or the service is asked to stop (`None`). Each loss and reopening is logged and
/// counted (`reopened`, in the service's stats).
fn reopen(
    spec: &CameraSpec,
    ask: &Ask,
    rt: &mut ServiceRuntime,
    reopened: &mut u32,
    number: u64,
) -> Result<Option<Camera>, Failure> {
    let lost_at = Instant::now();
    eprintln!(
        "gcnloc-source: camera lost at {} (after frame {number} of {spec}); reopening",
        utc_now()
    );
    let mut backoff = Backoff::new(REOPEN_FIRST, REOPEN_MOST);
    let mut tries = 0u32;
    loop {
        let until = Instant::now() + backoff.next_wait();
        while Instant::now() < until {
            if !rt.keep_running() {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(20));
            rt.tick(&[])?;
        }
        tries += 1;
        match Camera::open(spec, ask) {
            Ok(cam) => {
                *reopened += 1;
                rt.set_reopened(*reopened);
                eprintln!(
                    "gcnloc-source: camera lost at frame {number}, reopened after {:.1} s ({tries} tries): {}×{}",
                    lost_at.elapsed().as_secs_f64(),
                    cam.width,
                    cam.height
                );
                return Ok(Some(cam));
            }
            // Said once, then every tenth try: a camera that stays away is not a log flood.
            Err(e) if tries == 1 || tries.is_multiple_of(10) => {
                eprintln!("gcnloc-source: reopening, try {tries}: {e}")
            }
            Err(_) => {}
        }
    }
}

/// Now in UTC, `YYYY-MM-DDTHH:MM:SS.mmmZ`.
fn utc_now() -> String {
    gcnloc_transport::time::utc(gcnloc_transport::time::now_ns())
}

/// Converts the grabbed frame into a loaned sample and sends it.
fn publish(
    output: &FrameOutput,
    cam: &Camera,
    grabbed: Grabbed,
    known: Known,
    number: u64,
    frame_id: u64,
) -> Result<(), FrameError> {
    let header = FrameFacts {
        frame_id,
        stamp_ns: grabbed.stamp_ns,
        dataset_index: number,
        position: known.position,
        odometry_m: known.odometry_m,
        class_id: known.class_id,
    }
    .header(cam.width, cam.height);
    let mut loan = output.loan_overwrite(header)?;
    // On an error the loan is dropped unsent: readers never see a half-written frame.
    cam.write_rgb(loan.pixels_mut())?;
    loan.send()?;
    Ok(())
}
