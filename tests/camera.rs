//! Issue 37: real sensors in, a position out. Videos of the bundled winter frames (H.264 MP4
//! written by ffmpeg, MJPG AVI by OpenCV's VideoWriter) as `--camera`, localized by the
//! demo's map under `gcnloc run`; cameras and streams that cannot be opened; a GStreamer
//! stream that ends and is reopened; the `pose` of every localization, on a map with
//! positions and on one without, read from `gcnloc record`'s MCAP with Foxglove's classes.

use gcnloc_tests::*;
use gcnloc_truth::dataset::nordland_number;
use gcnloc_truth::geo::{offset_m, LatLon};
use opencv::core::Size;
use opencv::prelude::*;
use opencv::{imgcodecs, videoio};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The demo's map (`gcnloc build-map` of the bundled summer frames, RGB and Canny, with its
/// default student), and the folder run of the winter frames against it, recorded.
struct Demo {
    dir: PathBuf,
    map: PathBuf,
    summer: String,
    winter: String,
    folder: Value,
    folder_summary: Value,
}

fn localize_pipeline(ns: &str, map: &Path, source: &[&str]) -> String {
    let m = map.to_str().unwrap();
    let args: Vec<String> = source.iter().map(|a| format!("{a:?}")).collect();
    format!(
        "namespace = {ns:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"teacher\"\nargs = [\"--map\", {m:?}, \"--attributes\", \"rgb,canny\"]\n[[service]]\nname = \"graph\"\nargs = [\"--map\", {m:?}]\n[[service]]\nname = \"gcn\"\nargs = [\"--map\", {m:?}]\n[[service]]\nname = \"source\"\nargs = [{}]\n",
        args.join(", ")
    )
}

fn demo() -> &'static Demo {
    static DEMO: OnceLock<Demo> = OnceLock::new();
    DEMO.get_or_init(|| {
        let dir = temp_dir("camera-demo");
        let map = dir.join("summer.gcnloc");
        let m = map.to_str().unwrap();
        let summer = format!("nordland:{}", nordland("summer").display());
        let winter = format!("nordland:{}", nordland("winter").display());
        gcnloc(&[
            "build-map",
            &summer,
            "--attributes",
            "rgb,canny",
            "--out",
            m,
        ]);
        gcnloc(&["train", &summer, "--map", m, "--no-cache"]);
        let ns = unique_namespace("camfold");
        let run_dir = dir.join("folder");
        std::fs::create_dir_all(&run_dir).unwrap();
        let recording = run_dir.join("run.mcap");
        let (summary, _) = run_pipeline(
            &run_dir,
            &localize_pipeline(ns.as_str(), &map, &["--dataset", &winter, "--map", &summer]),
            &["--record", recording.to_str().unwrap()],
        );
        assert_eq!(summary["outcome"], "exact", "{summary}");
        assert_no_shm_left(&ns);
        Demo {
            folder: read_mcap(&recording),
            folder_summary: summary,
            dir,
            map,
            summer,
            winter,
        }
    })
}

/// Runs ffmpeg on the PNG frames `glob` at 10 frames/s with `args` (codec, options) into `out`.
fn ffmpeg(glob: &Path, args: &[&str], out: &Path) {
    let status = Command::new("ffmpeg")
        .args([
            "-loglevel",
            "error",
            "-y",
            "-framerate",
            "10",
            "-pattern_type",
            "glob",
        ])
        .arg("-i")
        .arg(glob)
        .args(args)
        .arg(out)
        .status()
        .expect("ffmpeg (scripts/setup.sh installs it)");
    assert!(status.success(), "ffmpeg {args:?} {} failed", out.display());
}

/// The bundled winter frames as an H.264 MP4 at 10 frames/s, written by ffmpeg.
fn mp4_of_winter(dir: &Path) -> PathBuf {
    let out = dir.join("winter.mp4");
    ffmpeg(&nordland("winter").join("*.png"), H264, &out);
    out
}

/// ffmpeg's options for a lossy H.264 that any player reads.
const H264: &[&str] = &["-c:v", "libx264", "-crf", "10", "-pix_fmt", "yuv420p"];

/// The bundled winter frames as an MJPG AVI at 10 frames/s, written by OpenCV's VideoWriter
/// (its own MJPEG writer, which takes a quality) at JPEG quality 100: at the default, 95, 14
/// of 275 answers differed from the folder run's (0.949, measured), at 100 10 (0.964).
fn avi_of_winter(dir: &Path) -> PathBuf {
    let out = dir.join("winter.avi");
    let files = season_files("winter");
    let first = imgcodecs::imread(files[0].to_str().unwrap(), imgcodecs::IMREAD_COLOR).unwrap();
    let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let size = Size::new(first.cols(), first.rows());
    let quality = opencv::core::Vector::from_slice(&[videoio::VIDEOWRITER_PROP_QUALITY, 100]);
    let mut writer = videoio::VideoWriter::new_with_backend_params(
        out.to_str().unwrap(),
        videoio::CAP_OPENCV_MJPEG,
        fourcc,
        10.0,
        size,
        &quality,
    )
    .unwrap();
    assert!(writer.is_opened().unwrap(), "OpenCV cannot write MJPG AVI");
    for f in &files {
        let bgr = imgcodecs::imread(f.to_str().unwrap(), imgcodecs::IMREAD_COLOR).unwrap();
        writer.write(&bgr).unwrap();
    }
    writer.release().unwrap();
    out
}

/// `localizations` of a read recording: last frame id → class.
fn classes_by_frame(read: &Value) -> HashMap<u64, u64> {
    array(read, "localizations")
        .iter()
        .map(|l| (u64_of(l, 0), u64_of(l, 1)))
        .collect()
}

/// Done when, point 1: a video made from the bundled winter frames, given as `--camera` with
/// a frame-index ground truth (the winter dataset: video frame n is its n-th frame), localizes
/// under `gcnloc run` with the demo's map: every frame counted (an exact run, as many frames
/// and localizations as the folder run), its frames labelled as the folder run's, and at
/// least 95 % of its localizations the folder run's class — for an H.264 MP4 and an MJPG AVI.
#[test]
fn videos_of_the_winter_frames_localize_as_the_folder_does() {
    let d = demo();
    let dir = d.dir.join("videos");
    std::fs::create_dir_all(&dir).unwrap();
    let folder = classes_by_frame(&d.folder);
    let frames = summary_row(&d.folder_summary, "topics", "topic", "frame/rgb")["received"].clone();
    assert_eq!(frames, 500, "{}", d.folder_summary);
    for (tag, video) in [("mp4", mp4_of_winter(&dir)), ("avi", avi_of_winter(&dir))] {
        let ns = unique_namespace(&format!("cam{tag}"));
        let run_dir = dir.join(tag);
        std::fs::create_dir_all(&run_dir).unwrap();
        let recording = run_dir.join("run.mcap");
        let (summary, err) = run_pipeline(
            &run_dir,
            &localize_pipeline(
                ns.as_str(),
                &d.map,
                &[
                    "--camera",
                    video.to_str().unwrap(),
                    "--truth",
                    &d.winter,
                    "--map",
                    &d.summer,
                ],
            ),
            &["--record", recording.to_str().unwrap()],
        );
        assert_eq!(summary["outcome"], "exact", "{tag}: {summary}");
        assert!(err.contains("video file, OpenCV FFMPEG"), "{tag}: {err}");
        for topic in ["frame/rgb", "localization", "pose"] {
            assert_eq!(
                summary_row(&summary, "topics", "topic", topic)["received"],
                summary_row(&d.folder_summary, "topics", "topic", topic)["received"],
                "{tag} {topic}: {summary}"
            );
        }
        let read = read_mcap(&recording);
        // The frames carry the folder run's truth: dataset index = frame number, its class.
        let headers = |r: &Value| -> Vec<(u64, u64)> {
            array(r, "rgb_headers")
                .iter()
                .map(|h| (u64_of(h, 1), u64_of(h, 2)))
                .collect()
        };
        assert_eq!(headers(&read), headers(&d.folder), "{tag}");
        let video_classes = classes_by_frame(&read);
        assert_eq!(video_classes.len(), folder.len(), "{tag}");
        let same = folder
            .iter()
            .filter(|(id, class)| video_classes.get(id) == Some(class))
            .count();
        let share = same as f64 / folder.len() as f64;
        eprintln!(
            "{tag}: {same} of {} localizations the folder run's class ({share:.3})",
            folder.len()
        );
        assert!(share >= 0.95, "{tag}: {same} of {} the same", folder.len());
        assert_no_shm_left(&ns);
    }
}

/// Done when, point 2: a camera or stream that cannot be opened is exit 2 in under 5 s,
/// naming it and what was tried: a missing file, a file that is no video, a V4L2 device that
/// is not there, a GStreamer pipeline with an element that does not exist, and an RTSP
/// server that accepts the connection and never answers (the open time-out).
#[test]
fn a_camera_that_cannot_be_opened_is_exit_2_in_under_5_s_naming_it() {
    let silent = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = silent.local_addr().unwrap().port();
    // Accepts and holds every connection, saying nothing.
    std::thread::spawn(move || {
        let mut held = Vec::new();
        for s in silent.incoming() {
            held.push(s);
        }
    });
    let readme = repo().join("README.md");
    let rtsp = format!("rtsp://127.0.0.1:{port}/live");
    let cases = [
        ("/tmp/gcnloc-no-such-video.mp4", "no such file"),
        (readme.to_str().unwrap(), "FFMPEG"),
        ("/dev/video99", "V4L2"),
        ("gst:nosuchelement ! appsink", "GSTREAMER"),
        (rtsp.as_str(), "FFMPEG backend, 3 s to answer"),
    ];
    for (spec, tried) in cases {
        let ns = unique_namespace("camfail");
        let started = Instant::now();
        let out = Command::new(bin("gcnloc-source"))
            .args(["--camera", spec, "--namespace", ns.as_str()])
            .output()
            .unwrap();
        let took = started.elapsed();
        let err = refused_with(&out, spec);
        assert!(err.contains(tried), "{spec}: {err}");
        assert!(took < Duration::from_secs(5), "{spec}: {took:?}");
        assert_no_shm_left(&ns);
    }
}

/// Done when, point 2: a stream that stops mid-run — a GStreamer pipeline that ends after 8
/// frames — is reopened with back-off, each loss and reopening logged and counted in the
/// source's stats (`reopened`), and its frames go on with the next ids.
#[test]
fn a_gstreamer_stream_that_ends_is_reopened_and_counted() {
    let ns = unique_namespace("camgst");
    let watch = StatsWatch::open(&ns);
    let source = Proc::spawn(Command::new(bin("gcnloc-source")).args([
        "--camera",
        "gst:videotestsrc num-buffers=8 ! video/x-raw,width=64,height=32,framerate=40/1 ! videoconvert ! appsink",
        "--namespace",
        ns.as_str(),
    ]));
    let seen = watch.wait_for("the stream reopened twice", Duration::from_secs(30), |m| {
        m.service_name() == "source" && m.reopened >= 2
    });
    // Two losses after 8 frames each: 16 frames published before the second reopening.
    assert!(seen.published >= 16, "{seen:?}");
    let out = source.terminate(Duration::from_secs(10));
    let err = text(&out.stderr);
    assert!(
        err.contains("GStreamer pipeline, OpenCV GSTREAMER"),
        "{err}"
    );
    assert!(
        err.contains("camera lost at ") && err.contains("(after frame 8 of gst:"),
        "{err}"
    );
    assert!(
        err.contains("camera lost at frame 16, reopened after "),
        "{err}"
    );
    drop(watch);
    assert_no_shm_left(&ns);
}

/// The file name of a `map info` frame.
fn file_name_of(frame: &Value) -> &str {
    let path = str_of(frame, "path");
    Path::new(path)
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_else(|| panic!("map info frame {frame}: no file name"))
}

/// A frame's class on a read recording's poses: last frame id → pose.
fn poses(read: &Value) -> Vec<Value> {
    array(read, "poses").to_vec()
}

/// Done when, point 3 (a map without positions): the demo's Nordland map has no GPS, so every
/// pose says it is not a position and gives the predicted place's distance along the route —
/// the mean of its map frames' odometry, file number × 20 m, worked out here from `gcnloc map
/// info`'s frames — and no fix goes on `pose/fix`.
#[test]
fn a_map_without_positions_publishes_the_distance_along_the_route() {
    let d = demo();
    let info = parse_json(
        "map info",
        &gcnloc(&["map", "info", d.map.to_str().unwrap(), "--json"]).stdout,
    );
    assert!(info["origin"].is_null(), "{}", info["origin"]);
    let mut odometry: HashMap<u64, Vec<f64>> = HashMap::new();
    for f in array(&info, "frames") {
        let name = str_of(f, "path");
        let number = nordland_number(Path::new(name))
            .unwrap_or_else(|| panic!("map info names {name}, not a Nordland frame"))
            as f64;
        odometry
            .entry(u64_of(f, "class"))
            .or_default()
            .push(number * 20.0);
    }
    let poses = poses(&d.folder);
    assert_eq!(poses.len(), classes_by_frame(&d.folder).len());
    assert!(array(&d.folder, "fixes").is_empty());
    for p in &poses {
        let along = &odometry[&u64_of(p, "class")];
        let want = along.iter().sum::<f64>() / along.len() as f64;
        assert_eq!(p["positioned"], false, "{p}");
        assert!((f64_of(p, "x") - want).abs() < 1e-6, "{p}: {want}");
        assert!((f64_of(p, "route_m") - want).abs() < 1e-6, "{p}");
        assert!(p["latitude"].is_null() && p["y"] == 0.0, "{p}");
    }
}

/// Done when, point 3 (a map with positions): frames of known positions — the bundled summer
/// and winter frames laid on a made-up curved road (a quarter circle of 400 m radius, 10 m
/// between frames, as `folder:` datasets with their poses) — localized live: every pose is its
/// predicted place's centre, the mean of its map frames' positions (to 1e-9°; in metres east
/// and north of the first map frame, to 1e-6 m), heading along the road from the place's
/// first frame to its last (to 1e-3 rad), in the frame `map` as Foxglove reads a
/// `PoseInFrame`, with its `LocationFix` beside it.
#[test]
fn every_pose_is_its_places_centre_and_heading() {
    let dir = temp_dir("camera-poses");
    let frames = 150;
    // 10 m steps along a circle of 400 m about (63.0, 10.0) + 400 m north: from due east, bending north.
    let (lat0, lon0, r) = (63.0, 10.0, 400.0);
    let (north_per_deg, east_per_deg) = gcnloc_truth::geo::metres_per_degree(lat0);
    // As the CSV holds them (10 decimals), which is what the dataset reads.
    let position = |i: usize| {
        let a = i as f64 * 10.0 / r;
        let (east, north) = (r * a.sin(), r * (1.0 - a.cos()));
        let round = |v: f64| format!("{v:.10}").parse::<f64>().unwrap();
        LatLon::new(
            round(lat0 + north / north_per_deg),
            round(lon0 + east / east_per_deg),
        )
    };
    let written = |i: usize| {
        let p = position(i);
        (
            format!("{:.10}", p.latitude),
            format!("{:.10}", p.longitude),
        )
    };
    let specs: Vec<String> = ["summer", "winter"]
        .iter()
        .map(|season| placed_folder(&dir, season, frames, written))
        .collect();
    let (summer, winter) = (&specs[0], &specs[1]);
    let map = dir.join("curve.gcnloc");
    let m = map.to_str().unwrap();
    let cells = ["--cell-deg", "0.002"];
    let mut build = vec!["build-map", summer, "--attributes", "rgb,canny", "--out", m];
    build.extend(cells);
    gcnloc(&build);
    let mut train = vec!["train", summer, "--map", m, "--no-cache"];
    train.extend(cells);
    gcnloc(&train);
    let ns = unique_namespace("campose");
    let recording = dir.join("run.mcap");
    let mut source = vec!["--dataset", winter, "--map", summer];
    source.extend(cells);
    let (summary, _) = run_pipeline(
        &dir,
        &localize_pipeline(ns.as_str(), &map, &source),
        &["--record", recording.to_str().unwrap()],
    );
    assert_eq!(summary["outcome"], "exact", "{summary}");
    assert_no_shm_left(&ns);

    // Each class's map frames, from map info, placed by the positions written above.
    let info = parse_json("map info", &gcnloc(&["map", "info", m, "--json"]).stdout);
    let positions: HashMap<String, LatLon> = season_files("summer")
        .iter()
        .take(frames)
        .enumerate()
        .map(|(i, f)| {
            (
                f.file_name().unwrap().to_str().unwrap().to_string(),
                position(i),
            )
        })
        .collect();
    let mut members: HashMap<u64, Vec<LatLon>> = HashMap::new();
    for f in array(&info, "frames") {
        members
            .entry(u64_of(f, "class"))
            .or_default()
            .push(positions[file_name_of(f)]);
    }
    let origin = positions[file_name_of(&array(&info, "frames")[0])];
    assert_eq!(
        (info["origin"][0].as_f64(), info["origin"][1].as_f64()),
        (Some(origin.latitude), Some(origin.longitude)),
        "{}",
        info["origin"]
    );
    let read = read_mcap(&recording);
    let poses = poses(&read);
    assert_eq!(
        poses.len() as u64,
        u64_of(
            summary_row(&summary, "topics", "topic", "localization"),
            "received"
        )
    );
    assert!(poses.len() >= 20, "{} poses", poses.len());
    let mut headings = Vec::new();
    for p in &poses {
        let place = &members[&u64_of(p, "class")];
        let n = place.len() as f64;
        let lat = place.iter().map(|q| q.latitude).sum::<f64>() / n;
        let lon = place.iter().map(|q| q.longitude).sum::<f64>() / n;
        let xy: Vec<(f64, f64)> = place.iter().map(|&q| offset_m(origin, q)).collect();
        let x = xy.iter().map(|q| q.0).sum::<f64>() / n;
        let y = xy.iter().map(|q| q.1).sum::<f64>() / n;
        let (a, b) = (xy[0], xy[xy.len() - 1]);
        let heading = (b.1 - a.1).atan2(b.0 - a.0);
        assert_eq!(
            (&p["positioned"], &p["frame"]),
            (&Value::Bool(true), &Value::from("map"))
        );
        assert!((f64_of(p, "latitude") - lat).abs() < 1e-9, "{p}: {lat}");
        assert!((f64_of(p, "longitude") - lon).abs() < 1e-9, "{p}: {lon}");
        assert!((f64_of(p, "x") - x).abs() < 1e-6, "{p}: x {x}");
        assert!((f64_of(p, "y") - y).abs() < 1e-6, "{p}: y {y}");
        assert!(
            (f64_of(p, "heading") - heading).abs() < 1e-3,
            "{p}: {heading}"
        );
        headings.push(heading);
    }
    // The road bends: the places do not all face one way (a constant would pass otherwise).
    let spread = headings.iter().cloned().fold(f64::MIN, f64::max)
        - headings.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.5, "headings {headings:?}");
    // Foxglove's Map panel gets the same centre as a LocationFix, stamped as its pose.
    let fixes = array(&read, "fixes");
    assert_eq!(fixes.len(), poses.len());
    let by_stamp: HashMap<String, &Value> =
        fixes.iter().map(|f| (f["stamp"].to_string(), f)).collect();
    for p in &poses {
        let f = by_stamp[&p["stamp"].to_string()];
        assert_eq!(f["latitude"], p["latitude"], "{f} {p}");
        assert_eq!(f["longitude"], p["longitude"], "{f} {p}");
        let c = array(p, "covariance");
        assert_eq!(f["covariance"][0], c[0]);
        assert_eq!(f["covariance"][4], c[4]);
    }
}

/// docs/sensors.md's example, its own text, in a tree laid out like the repository (`data`,
/// `pipelines`, and the demo's map as `maps/summer.gcnloc`: the summer frames' RGB described
/// by HOG and the shipped CNN, the default student reading both): ffmpeg makes the video,
/// and the shipped pipelines/localize-video.toml localizes it, exactly (the run's summary is
/// asked for, under the test's own namespace).
#[test]
fn the_video_example_in_the_docs_runs() {
    let d = demo();
    let block = doc_block("docs/sensors.md", "sh", "localize-video.toml");
    let tree = d.dir.join("doc-tree");
    std::fs::create_dir_all(tree.join("maps")).unwrap();
    std::fs::create_dir_all(tree.join("pipelines")).unwrap();
    std::os::unix::fs::symlink(repo().join("data"), tree.join("data")).unwrap();
    // Copied, not linked: a pipeline's paths are from its own folder.
    std::fs::copy(
        repo().join("pipelines/localize-video.toml"),
        tree.join("pipelines/localize-video.toml"),
    )
    .unwrap();
    let map = tree.join("maps/summer.gcnloc");
    let m = map.to_str().unwrap();
    let cnn = format!(
        "onnx:{},size=64x32,l2",
        repo().join("models/nordland-cnn.onnx").display()
    );
    let summer = d.summer.as_str();
    let teachers = ["--teacher", "hog", "--teacher", &cnn];
    gcnloc(
        &[
            &["build-map", summer, "--attributes", "rgb", "--out", m],
            &teachers[..],
        ]
        .concat(),
    );
    gcnloc(&[
        "train",
        summer,
        "--map",
        m,
        "--student-attributes",
        "rgb",
        "--no-cache",
    ]);
    let ns = unique_namespace("camdoc");
    let summary = tree.join("summary.json");
    let script: Vec<String> = block
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| match l.starts_with("gcnloc run ") {
            true => format!(
                "{l} --namespace {} --summary-json {}",
                ns.as_str(),
                summary.display()
            ),
            false => l.to_string(),
        })
        .collect();
    assert!(script.iter().any(|l| l.starts_with("ffmpeg ")), "{block}");
    let ran =
        Proc::spawn(&mut doc_script(&script.join("\n"), &tree)).finish(Duration::from_secs(180));
    assert!(ran.status.success(), "{block}\n{}", out_text(&ran));
    let v = read_json(&summary);
    assert_eq!(v["outcome"], "exact", "{v}");
    assert_eq!(
        summary_row(&v, "topics", "topic", "frame/rgb")["received"],
        500,
        "{v}"
    );
    assert_eq!(
        summary_row(&v, "topics", "topic", "pose")["received"],
        summary_row(&v, "topics", "topic", "localization")["received"],
        "{v}"
    );
    assert_no_shm_left(&ns);
}

/// `frame/rgb` headers of a read recording: (dataset index, class, latitude).
fn rgb_truth(read: &Value) -> Vec<(u64, u64, Option<f64>)> {
    array(read, "rgb_headers")
        .iter()
        .map(|h| (u64_of(h, 1), u64_of(h, 2), h[3].as_f64()))
        .collect()
}

/// A source and canny under `gcnloc run`, recorded: the frames' headers as a reader sees them.
fn record_source(dir: &Path, tag: &str, source: &[&str]) -> Value {
    let ns = unique_namespace(tag);
    let args: Vec<String> = source.iter().map(|a| format!("{a:?}")).collect();
    let run = dir.join(tag);
    std::fs::create_dir_all(&run).unwrap();
    let recording = run.join("run.mcap");
    let (summary, _) = run_pipeline(
        &run,
        &format!(
            "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [{}]\n",
            ns.as_str(),
            args.join(", ")
        ),
        &["--record", recording.to_str().unwrap()],
    );
    assert_eq!(summary["outcome"], "exact", "{tag}: {summary}");
    assert_no_shm_left(&ns);
    read_mcap(&recording)
}

/// Point 1's ground truth by time: a video of 150 winter frames (an MP4 whose creation time
/// ffmpeg writes) and a GPX track of a made-up straight road north, one fix per frame, 10 m
/// and 0.1 s apart; `--camera … --track drive.gpx --map <summer frames with the same
/// positions>` gives every frame the position, travelled distance and grid class that the
/// folder run of the same frames with those positions gives. A track of another day is exit
/// 2 naming both; a video that says no start and no --track-start is exit 2 saying so.
#[test]
fn a_video_with_a_gps_track_is_placed_by_time() {
    let dir = temp_dir("camera-track");
    let frames = 150;
    let (north_per_deg, _) = gcnloc_truth::geo::metres_per_degree(63.0);
    let lat = |i: usize| format!("{:.9}", 63.0 + 10.0 * i as f64 / north_per_deg);
    let on_road = |i: usize| (lat(i), "10.0".to_string());
    let specs: Vec<String> = ["summer", "winter"]
        .iter()
        .map(|season| placed_folder(&dir, season, frames, on_road))
        .collect();
    let video = dir.join("winter.mp4");
    let created = [H264, &["-metadata", "creation_time=2026-06-01T10:00:00Z"]].concat();
    ffmpeg(&dir.join("winter/*.png"), &created, &video);
    let gpx = |day: &str| {
        let mut g = String::from("<?xml version=\"1.0\"?>\n<gpx version=\"1.1\"><trk><trkseg>\n");
        for i in 0..frames {
            g += &format!(
                "<trkpt lat=\"{}\" lon=\"10.0\"><time>{day}T10:00:{:02}.{}Z</time></trkpt>\n",
                lat(i),
                i / 10,
                i % 10
            );
        }
        g + "</trkseg></trk></gpx>\n"
    };
    let track = dir.join("drive.gpx");
    std::fs::write(&track, gpx("2026-06-01")).unwrap();
    let v = video.to_str().unwrap();
    let t = track.to_str().unwrap();
    let folder = record_source(
        &dir,
        "trackfold",
        &["--dataset", &specs[1], "--map", &specs[0]],
    );
    let timed = record_source(
        &dir,
        "tracktime",
        &["--camera", v, "--track", t, "--map", &specs[0]],
    );
    let (want, got) = (rgb_truth(&folder), rgb_truth(&timed));
    assert_eq!(got.len(), frames);
    for (w, g) in want.iter().zip(&got) {
        assert_eq!((w.0, w.1), (g.0, g.1), "dataset index, class: {w:?} {g:?}");
        let (Some(a), Some(b)) = (w.2, g.2) else {
            panic!("a frame without a latitude: {w:?} {g:?}");
        };
        assert!((a - b).abs() < 1e-7, "{w:?} {g:?}");
    }
    assert!(
        got.iter().any(|g| g.1 != got[0].1),
        "one class only: {got:?}"
    );

    let other_day = dir.join("other-day.gpx");
    std::fs::write(&other_day, gpx("2026-06-02")).unwrap();
    let source = |args: &[&str]| {
        let ns = unique_namespace("trackbad");
        Command::new(bin("gcnloc-source"))
            .args(args)
            .args(["--namespace", ns.as_str()])
            .output()
            .unwrap()
    };
    let out = source(&["--camera", v, "--track", other_day.to_str().unwrap()]);
    let err = refused_with(&out, "do not overlap");
    assert!(
        err.contains("other-day.gpx") && err.contains("winter.mp4"),
        "{err}"
    );
    let avi = avi_of_winter(&dir);
    let out = source(&["--camera", avi.to_str().unwrap(), "--track", t]);
    refused_with(&out, "--track-start");
}

/// Point 3, your own drive as a map: the first 150 bundled summer and winter frames as videos
/// of twice the frame rate (each frame shown twice: 20 frames/s, lossless RGB H.264 — the
/// summer one an MP4 whose creation time ffmpeg writes, the winter one a Matroska file given
/// `start=`) and GPX tracks of a made-up straight road, a fix every 10 m and 0.1 s. The
/// `video:` datasets sampled `every=10` metres keep one frame of each pair, placed at the
/// fixes; `dataset info` says so, and `gcnloc eval` on them gives every row of the `folder:`
/// datasets of the same frames with the same positions, within 1 point.
#[test]
fn videos_with_gps_tracks_are_datasets_that_eval_as_their_folders() {
    let dir = temp_dir("camera-videoset");
    let frames = 150;
    let (north_per_deg, _) = gcnloc_truth::geo::metres_per_degree(63.0);
    let lat = |i: usize| format!("{:.9}", 63.0 + 10.0 * i as f64 / north_per_deg);
    let (mut folders, mut videos) = (Vec::new(), Vec::new());
    for (season, container, start) in [
        ("summer", "mp4", "2026-06-01T10:00:00Z"),
        ("winter", "mkv", "2026-12-01T09:00:00Z"),
    ] {
        let folder = dir.join(season);
        folders.push(placed_folder(&dir, season, frames, |i| {
            (lat(i), "10.0".into())
        }));
        let mut gpx = String::from("<?xml version=\"1.0\"?>\n<gpx version=\"1.1\"><trk><trkseg>\n");
        let day = &start[..10];
        for i in 0..frames {
            let (s, hour) = (i / 10, &start[11..13]);
            gpx += &format!(
                "<trkpt lat=\"{}\" lon=\"10.0\"><time>{day}T{hour}:00:{s:02}.{}Z</time></trkpt>\n",
                lat(i),
                i % 10
            );
        }
        let track = dir.join(format!("{season}.gpx"));
        std::fs::write(&track, gpx + "</trkseg></trk></gpx>\n").unwrap();
        let video = dir.join(format!("{season}.{container}"));
        // Each frame twice, losslessly (RGB H.264).
        let mut args = vec!["-r", "20", "-c:v", "libx264rgb", "-qp", "0"];
        let mut spec = format!(
            "video:{},track={},every=10",
            video.display(),
            track.display()
        );
        let created = format!("creation_time={start}");
        match container {
            "mp4" => args.extend(["-metadata", created.as_str()]),
            _ => spec += &format!(",start={start}"),
        }
        ffmpeg(&folder.join("*.png"), &args, &video);
        videos.push(spec);
    }
    // Each test keeps its own cache of video frames.
    let cache = dir.join("cache");
    let run = |args: &[&str]| {
        let out = Command::new(bin("gcnloc"))
            .args(args)
            .env("XDG_CACHE_HOME", &cache)
            .output()
            .unwrap();
        assert!(out.status.success(), "{args:?}: {}", out_text(&out));
        out
    };
    for (video, folder) in videos.iter().zip(&folders) {
        let info = |spec: &str| {
            parse_json(
                "dataset info",
                &run(&["dataset", "info", spec, "--json"]).stdout,
            )
        };
        let (v, f) = (info(video), info(folder));
        for key in ["frames", "classes", "sequences", "distance_m"] {
            assert_eq!(v[key], f[key], "{key}: {v} {f}");
        }
        // A second reading comes from the cache of extracted frames, the same.
        assert_eq!(info(video)["frames"], v["frames"]);
    }
    let a = eval_top1(&videos[0], &videos[1], &dir.join("video.json"), &cache);
    let b = eval_top1(&folders[0], &folders[1], &dir.join("folder.json"), &cache);
    assert_eq!(a.len(), b.len(), "{a:?} {b:?}");
    assert!(a.len() >= 5, "{a:?}");
    for ((m1, t1), (m2, t2)) in a.iter().zip(&b) {
        assert_eq!(m1, m2);
        assert!((t1 - t2).abs() <= 0.01, "{m1}: video {t1}, folder {t2}");
    }

    // A track of another day, and a video that cannot be decoded: exit 2 naming them.
    let info_of = |spec: &str| {
        Command::new(bin("gcnloc"))
            .args(["dataset", "info", spec])
            .env("XDG_CACHE_HOME", &cache)
            .output()
            .unwrap()
    };
    let far = videos[1].replace("2026-12-01", "2027-12-01");
    let err = refused_with(&info_of(&far), "winter.mkv");
    assert!(err.contains("overlap"), "{err}");
    let not_video = format!("video:{},step=2", repo().join("README.md").display());
    let err = refused_with(&info_of(&not_video), "README.md");
    assert!(err.contains("cannot decode"), "{err}");
}

/// Done when, the last point: `pose` is in `gcnloc view` — advertised as Foxglove's
/// `PoseInFrame` with its `LocationFix` on `pose/fix` — and a pose published on the topic
/// reaches an outside Foxglove WebSocket client as Foxglove's classes read it: x, y, the
/// heading as a rotation about z, latitude and longitude.
#[test]
fn the_live_view_shows_poses_as_foxglove_reads_them() {
    use gcnloc_contract::messages::FrameHeader;
    use gcnloc_contract::pose::{Pose, PoseEstimate};
    use gcnloc_contract::topics::Topic;
    use std::io::BufRead;
    let ns = unique_namespace("camview");
    let port = free_tcp_port();
    let feeder = Feeder::open(&ns, Topic::Pose, Pose::BYTES);
    let watch = StatsWatch::open(&ns);
    let view = Proc::spawn(Command::new(bin("gcnloc")).args([
        "view",
        "--namespace",
        ns.as_str(),
        "--topics",
        "pose",
        "--listen",
        &format!("127.0.0.1:{port}"),
    ]));
    watch.wait_for("the view", Duration::from_secs(30), |m| {
        m.service_name() == "view"
    });
    let mut client = Proc::spawn(
        Command::new(venv_python())
            .arg(repo().join("tests/python/foxglove_client.py"))
            .args([&port.to_string(), "3", "60", "pose,pose/fix"]),
    );
    let err = client.0.as_mut().unwrap().stderr.take().unwrap();
    let mut line = String::new();
    std::io::BufReader::new(err).read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "subscribed");
    let messages: Vec<(FrameHeader, Vec<u8>)> = (0..3u64)
        .map(|i| {
            let pose = Pose {
                last_frame_id: 10 + i,
                class: i as u32,
                probability: 0.9,
                unknown: false,
                estimate: PoseEstimate {
                    positioned: true,
                    x_m: 100.0 + i as f64,
                    y_m: -20.5,
                    heading_rad: 0.25 * i as f64,
                    covariance: [4.0, 0.5, 0.0, 0.5, 2.0, 0.0, 0.0, 0.0, 0.01],
                    latitude: 63.001 + 0.001 * i as f64,
                    longitude: 10.5,
                    route_m: 12.0,
                },
                stamp_ns: 1_700_000_000_000_000_000 + i,
            };
            let mut payload = Vec::new();
            pose.write(&mut payload);
            let header = FrameHeader::bytes(10 + i, pose.stamp_ns, payload.len());
            (header, payload)
        })
        .collect();
    // One at a time: the viewer is lossy (a burst past its buffer of 2 is skipped, counted).
    for m in messages {
        feeder.feed(vec![m]);
        std::thread::sleep(Duration::from_millis(300));
    }
    let out = client.finish(Duration::from_secs(60));
    assert!(out.status.success(), "{}", out_text(&out));
    let got = parse_json("foxglove_client.py", &out.stdout);
    assert_eq!(got["schemas"]["pose"], "foxglove.PoseInFrame", "{got}");
    assert_eq!(got["schemas"]["pose/fix"], "foxglove.LocationFix", "{got}");
    let poses = array(&got, "poses");
    let fixes = array(&got, "fixes");
    assert_eq!((poses.len(), fixes.len()), (3, 3), "{got}");
    for (i, (p, f)) in poses.iter().zip(fixes).enumerate() {
        assert_eq!(p["frame"], "map");
        assert_eq!(p["x"].as_f64(), Some(100.0 + i as f64), "{p}");
        assert_eq!(p["y"].as_f64(), Some(-20.5), "{p}");
        assert!((f64_of(p, "heading") - 0.25 * i as f64).abs() < 1e-9, "{p}");
        assert_eq!(
            f["latitude"].as_f64(),
            Some(63.001 + 0.001 * i as f64),
            "{f}"
        );
        assert_eq!(f["covariance"][0].as_f64(), Some(4.0), "{f}");
    }
    let _ = view.terminate(Duration::from_secs(30));
    feeder.finish();
    drop(watch);
    assert_no_shm_left(&ns);
}

/// A live camera under `gcnloc run`: a GStreamer pipeline that ends after 8 frames, reopened
/// again and again until the run is stopped (SIGTERM, a live source's normal stop): the run's
/// summary counts the reopenings on the source's row and calls the run degraded for them.
#[test]
fn a_camera_lost_under_gcnloc_run_is_in_the_summary() {
    let dir = temp_dir("camera-run-lost");
    let ns = unique_namespace("camrunlost");
    let pipeline = dir.join("p.toml");
    std::fs::write(
        &pipeline,
        format!(
            "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--camera\", \"gst:videotestsrc num-buffers=8 ! video/x-raw,width=64,height=32,framerate=40/1 ! videoconvert ! appsink\"]\n",
            ns.as_str()
        ),
    )
    .unwrap();
    let watch = StatsWatch::open(&ns);
    let run = launch(&pipeline, &[]);
    watch.wait_for("the camera reopened twice", Duration::from_secs(60), |m| {
        m.service_name() == "source" && m.reopened >= 2
    });
    let out = run.terminate(Duration::from_secs(30));
    // SIGTERM is a live camera's normal stop (issue 38): the run is counted up to it, and
    // degraded by the reopenings (exit 3).
    assert_eq!(out.status.code(), Some(3), "{}", out_text(&out));
    let v = launch_summary(&pipeline);
    assert_eq!(v["stopped_by"], "SIGTERM", "{v}");
    let source = summary_row(&v, "services", "service", "source");
    assert!(u64_of(source, "reopened") >= 2, "{v}");
    let said = v["degraded"].to_string();
    assert!(
        said.contains("source#0 lost its camera and reopened it"),
        "{v}"
    );
    drop(watch);
    assert_no_shm_left(&ns);
}
