//! Datasets end to end: a RobotCar-layout session made here (raw Bayer images of known
//! colours, stereo.timestamps, ins.csv), read by `gcnloc dataset info` and replayed by the
//! source over shared memory; and the figures of the bundled Nordland seasons.
//!
//! Every expected number below is worked out from the fixture's construction, in the
//! comments, not taken from the code's output.

use gcnloc_contract::messages::{PixelFormat, NO_CLASS};
use gcnloc_contract::topics::Topic;
use gcnloc_tests::*;
use gcnloc_transport::transport::{FrameInput, Wake};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// First INS row, µs.
const T0: u64 = 1_418_381_798_000_000;
const LAT: f64 = 51.7505;
/// Usable frames: images at T0 + 0.05 s + j × 0.1 s, j = 0..40.
const FRAMES: usize = 40;
/// Outside the crop window: left, right and bottom strips get colours the window never has.
const LEFT: [u8; 3] = [255, 0, 0];
const RIGHT: [u8; 3] = [0, 0, 255];
const BOTTOM: [u8; 3] = [0, 255, 0];

fn window_colour(j: usize) -> [u8; 3] {
    [10 + 5 * j as u8, 200 - 3 * j as u8, 60 + 2 * j as u8]
}

/// Longitude at `t_us`: the car drives east 0.0001° per 0.5 s (≈ 13.8 m/s).
fn longitude(t_us: u64) -> f64 {
    -1.26 + 0.0002 * (t_us - T0) as f64 * 1e-6
}

fn frame_stamp(j: usize) -> u64 {
    T0 + 50_000 + 100_000 * j as u64
}

/// A 1280×960 GBRG mosaic: the 1080×800 crop window in `inside`, the strips around it in
/// their own colours.
fn write_bayer(path: &Path, inside: [u8; 3]) {
    // Only four different rows: even/odd, above/below the crop's bottom edge.
    let row = |y: u32| -> Vec<u8> {
        (0..1280u32)
            .map(|x| {
                let rgb = if x < 100 {
                    LEFT
                } else if x >= 1180 {
                    RIGHT
                } else if y >= 800 {
                    BOTTOM
                } else {
                    inside
                };
                let channel = match (y % 2, x % 2) {
                    (0, 1) => 2, // B
                    (1, 0) => 0, // R
                    _ => 1,      // G
                };
                rgb[channel]
            })
            .collect()
    };
    let rows = [row(0), row(1), row(800), row(801)];
    let mut mosaic = Vec::with_capacity(1280 * 960);
    for y in 0..960u32 {
        mosaic.extend_from_slice(&rows[(y % 2 + if y >= 800 { 2 } else { 0 }) as usize]);
    }
    image::GrayImage::from_raw(1280, 960, mosaic)
        .unwrap()
        .save(path)
        .unwrap();
}

/// The session: 40 usable frames, and 3 that must be skipped — one before the INS starts,
/// one after it ends, one named in stereo.timestamps but not on disk. ins.csv has rows every
/// 0.5 s from T0 to T0 + 4 s and a last row cut short.
fn robotcar_session(tag: &str) -> PathBuf {
    let dir = temp_dir(tag);
    let centre = dir.join("stereo/centre");
    std::fs::create_dir_all(&centre).unwrap();
    std::fs::create_dir_all(dir.join("gps")).unwrap();
    let before = T0 - 100_000;
    let after = T0 + 4_200_000;
    let missing = frame_stamp(FRAMES - 1) + 10_000;
    let mut stamps: Vec<u64> = (0..FRAMES).map(frame_stamp).collect();
    stamps.extend([before, after, missing]);
    stamps.sort();
    let mut ts = String::new();
    for s in &stamps {
        ts += &format!("{s} 1\n");
    }
    std::fs::write(dir.join("stereo.timestamps"), ts).unwrap();
    for j in 0..FRAMES {
        write_bayer(
            &centre.join(format!("{}.png", frame_stamp(j))),
            window_colour(j),
        );
    }
    for s in [before, after] {
        write_bayer(&centre.join(format!("{s}.png")), [1, 2, 3]);
    }
    let mut ins = String::from("timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone,velocity_north,velocity_east,velocity_down,roll,pitch,yaw\n");
    for k in 0..=8u64 {
        let t = T0 + k * 500_000;
        ins += &format!(
            "{t},INS_SOLUTION_GOOD,{LAT},{:.6},110.5,5735000.0,620000.0,-110.5,30U,0.0,13.8,0.0,0.0,0.0,1.57\n",
            longitude(t)
        );
    }
    ins += &format!("{},INS_SOLUTION_GOOD,{LAT}", T0 + 4_500_000);
    std::fs::write(dir.join("gps/ins.csv"), ins).unwrap();
    dir
}

fn info_json(args: &[&str]) -> Value {
    let out = Command::new(bin("gcnloc"))
        .args(["dataset", "info", "--json"])
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "dataset info failed: {}",
        text(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn dataset_info_of_a_robotcar_session() {
    let dir = robotcar_session("info");
    let spec = format!("robotcar:{}", dir.display());
    // Cells of 0.0002° of longitude: lon/0.0002 = −6300 + 0.05 + 0.1 j, so frames 0–9,
    // 10–19, 20–29, 30–39 are four cells. Frames are 0.00002° ≈ 1.381 m apart, so a 2 m
    // spacing steps two frames; W = 4 spans frames i..i+6, inside a cell for i = 0..3 of
    // each: 16 sequences; starts 34..39 run off the end (6); the other 18 cross a boundary.
    let v = info_json(&[&spec, "--cell-deg", "0.0002", "--window", "4"]);
    assert_eq!(v["frames"], 40);
    assert_eq!(v["skipped"], 4, "3 frames and the cut INS row: {v}");
    assert_eq!(v["scheme"], "grid");
    assert_eq!(v["classes"], 4);
    assert_eq!(v["frames_per_class"]["min"], 10);
    assert_eq!(v["frames_per_class"]["max"], 10);
    assert_eq!(v["sequences"], 16);
    assert_eq!(v["sequences_incomplete"], 6);
    assert_eq!(v["sequences_crossing"], 18);
    // 39 steps of 0.00002° at 51.7505°N: 53.86615 m (geodesic, geographiclib).
    let d = v["distance_m"].as_f64().unwrap();
    assert!((d - 53.866_15).abs() < 0.01, "distance {d}");
    let span = v["time_span_s"].as_f64().unwrap();
    assert!((span - 3.9).abs() < 1e-9, "time span {span}");

    // The skipped frames are named, with their reasons, on stderr.
    let out = Command::new(bin("gcnloc"))
        .args(["dataset", "info", &spec])
        .output()
        .unwrap();
    let log = text(&out.stderr);
    assert!(
        log.contains(&format!("{}.png: no INS coverage", T0 - 100_000)),
        "{log}"
    );
    assert!(
        log.contains(&format!("{}.png: no INS coverage", T0 + 4_200_000)),
        "{log}"
    );
    assert!(log.contains("not on disk"), "{log}");
    assert!(log.contains("line 11"), "the cut ins.csv row: {log}");
    // With the paper's 0.001° cells, all 54 m lie in one cell (lon −1.26 .. −1.2592).
    let v = info_json(&[&spec]);
    assert_eq!(v["classes"], 1);
}

#[test]
fn a_class_list_selects_frames_and_gives_their_classes() {
    let dir = robotcar_session("list");
    // Frames 0–14 in the authors' class 7, 15–29 in class 3; one stamp the session lacks.
    let mut list = String::new();
    for j in 0..30 {
        list += &format!("{}.png {}\n", frame_stamp(j), if j < 15 { 7 } else { 3 });
    }
    list += "1418381790000000.png 3\n";
    std::fs::write(dir.join("classes.txt"), list).unwrap();
    let v = info_json(&[&format!("robotcar:{},classes.txt", dir.display())]);
    assert_eq!(v["scheme"], "listed");
    assert_eq!(v["frames"], 30);
    assert_eq!(
        v["skipped"], 2,
        "the unknown stamp and the cut INS row: {v}"
    );
    assert_eq!(v["classes"], 2);
    assert_eq!(v["frames_per_class"]["min"], 15);
    // W = 10 at 2 m (every 2nd frame) spans 19 frames: no sequence fits in 15.
    assert_eq!(v["sequences"], 0);

    std::fs::write(
        dir.join("bad.txt"),
        format!("{}.png 1\n{}.png\n", frame_stamp(0), frame_stamp(1)),
    )
    .unwrap();
    let out = Command::new(bin("gcnloc"))
        .args([
            "dataset",
            "info",
            &format!("robotcar:{},bad.txt", dir.display()),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = text(&out.stderr);
    assert!(e.contains("bad.txt, line 2"), "{e}");
}

#[test]
fn broken_session_files_are_clear_errors() {
    let dir = robotcar_session("broken");
    let spec = format!("robotcar:{}", dir.display());
    let ins = dir.join("gps/ins.csv");
    let good = std::fs::read_to_string(&ins).unwrap();
    let run = || {
        let out = Command::new(bin("gcnloc"))
            .args(["dataset", "info", &spec])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
        text(&out.stderr)
    };
    // A garbled row in the middle.
    let mut lines: Vec<&str> = good.lines().collect();
    lines[4] = "1418381799500000,INS_SOLUTION_GOOD,fifty-one,-1.26";
    std::fs::write(&ins, lines.join("\n") + "\n").unwrap();
    let e = run();
    assert!(e.contains("ins.csv, line 5"), "{e}");
    // Rows out of order.
    let mut lines: Vec<&str> = good.lines().collect();
    lines.swap(3, 4);
    std::fs::write(&ins, lines.join("\n") + "\n").unwrap();
    let e = run();
    assert!(
        e.contains("ins.csv, line 5") && e.contains("not after"),
        "{e}"
    );
    // No longitude column.
    std::fs::write(&ins, good.replacen("longitude", "lon", 1)).unwrap();
    assert!(run().contains("\"longitude\""));
    // No ins.csv at all.
    std::fs::remove_file(&ins).unwrap();
    let e = run();
    assert!(e.contains("gps/ins.csv") && e.contains("missing"), "{e}");
}

#[test]
fn the_source_replays_robotcar_demosaiced_cropped_and_located() {
    let dir = robotcar_session("source");
    let ns = unique_namespace("rc");
    let node = test_node("test-reader", &ns);
    let mut input = FrameInput::open(&node, &ns, Topic::FrameRgb, Wake::Park).unwrap();
    let source = Proc::spawn(Command::new(bin("gcnloc-source")).args([
        "--namespace",
        ns.as_str(),
        "--dataset",
        &format!("robotcar:{}", dir.display()),
        "--cell-deg",
        "0.0002",
    ]));
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while got.len() < FRAMES && Instant::now() < deadline {
        if let Some(f) = input.next(Duration::from_millis(5)).unwrap() {
            got.push((*f.header(), f.pixels().unwrap().to_vec()));
        }
    }
    let out = source.finish(Duration::from_secs(30));
    assert!(out.status.success(), "source failed: {}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("4 frames of the dataset left out"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(got.len(), FRAMES);
    let (w, h) = (1080usize, 800usize);
    for (j, (hd, px)) in got.iter().enumerate() {
        assert_eq!(hd.dataset_index, j as u64);
        assert_eq!((hd.width, hd.height), (w as u32, h as u32), "cropped size");
        assert_eq!(hd.pixel_format(), Ok(PixelFormat::Rgb8));
        // Position interpolated between the INS rows around T0 + 0.05 s + j × 0.1 s.
        assert!((hd.latitude - LAT).abs() < 1e-9);
        let lon = longitude(frame_stamp(j));
        assert!(
            (hd.longitude - lon).abs() < 1e-9,
            "frame {j}: {} vs {lon}",
            hd.longitude
        );
        // 1.3811834 m per frame (geodesic, geographiclib).
        assert!(
            (hd.odometry_m - 1.381_183_4 * j as f64).abs() < 1e-3,
            "frame {j}: {}",
            hd.odometry_m
        );
        // Dense ids in route order: cells of 10 frames.
        assert_ne!(hd.class_id, NO_CLASS);
        assert_eq!(hd.class_id, (j / 10) as u32);
        // Demosaiced colour inside; none of the cropped-off strips' colours anywhere.
        let want = window_colour(j);
        let row: Vec<u8> = want.repeat(w - 4);
        for y in 2..h - 2 {
            let start = (y * w + 2) * 3;
            assert!(px[start..start + row.len()] == row[..], "frame {j} row {y}");
        }
        for strip in [LEFT, RIGHT, BOTTOM] {
            assert!(
                !px.chunks_exact(3).any(|p| p == strip),
                "frame {j} has {strip:?}"
            );
        }
    }
}

#[test]
fn dataset_info_of_the_bundled_nordland_seasons() {
    // Files 00180..05170, step 10: route positions 18..517. Runs of 20: run 0 holds 18 and
    // 19 only (dropped, < 5), runs 1–24 hold 20 frames, run 25 holds 500..517 (18). W = 10
    // consecutive frames: 11 starts per full run, 9 in run 25: 24 × 11 + 9 = 273.
    let summer = format!("nordland:{}", nordland("summer").display());
    let winter = format!("nordland:{}", nordland("winter").display());
    for v in [
        info_json(&[&summer]),
        info_json(&[&winter, "--map", &summer]),
    ] {
        assert_eq!(v["frames"], 500);
        assert_eq!(v["skipped"], 0);
        assert_eq!(v["scheme"], "runs");
        assert_eq!(v["classes"], 25);
        assert_eq!(v["classes_too_few_map_images"], 1);
        assert_eq!(v["frames_per_class"]["min"], 18);
        assert_eq!(v["frames_per_class"]["median"], 20);
        assert_eq!(v["sequences"], 273);
        assert_eq!(v["sequences_incomplete"], 9);
        // (5170 − 180) file numbers × 20 m.
        assert_eq!(v["distance_m"], 99_800.0);
    }
}

/// `gcnloc dataset folds` cuts the bundled seasons as `gcnloc eval --folds 4` does. As in
/// the test above: positions 18..517, class c = run c + 1 (positions 20(c+1)..20(c+1)+19),
/// 25 classes; 4 folds of 25 classes are classes 0–6, 7–12, 13–18 and 19–24 (class c in fold
/// ⌊4c/25⌋), so positions 20..159, 160..279, 280..399 and 400..517; positions 18 and 19 are
/// in no class and take the first fold (nothing before them). 142 + 120 + 120 + 118 = 500.
#[test]
fn dataset_folds_lists_every_frame_with_its_route_fold() {
    let summer = format!("nordland:{}", nordland("summer").display());
    let winter = format!("nordland:{}", nordland("winter").display());
    for args in [
        vec![summer.as_str()],
        vec![winter.as_str(), "--map", &summer],
    ] {
        let out = Command::new(bin("gcnloc"))
            .args(["dataset", "folds", "--folds", "4"])
            .args(&args)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", text(&out.stderr));
        let csv = text(&out.stdout);
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("index,route_index,file,class,fold"));
        let mut per_fold = [0usize; 4];
        let mut count = 0;
        for (i, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 5, "{line}");
            let position: u64 = f[1]
                .parse()
                .unwrap_or_else(|e| panic!("route_index of {line:?}: {e}"));
            assert_eq!(f[0], i.to_string(), "{line}");
            assert_eq!(position, 18 + i as u64, "{line}");
            assert!(
                f[2].ends_with(&format!("images-{:05}.png", position * 10)),
                "{line}"
            );
            let (class, fold) = match position {
                18 | 19 => (String::new(), 0),
                p => (
                    (p / 20 - 1).to_string(),
                    [160, 280, 400, u64::MAX]
                        .iter()
                        .position(|&end| p < end)
                        .unwrap(),
                ),
            };
            assert_eq!(
                (f[3], f[4]),
                (class.as_str(), fold.to_string().as_str()),
                "{line}"
            );
            per_fold[fold] += 1;
            count += 1;
        }
        assert_eq!(count, 500);
        assert_eq!(per_fold, [142, 120, 120, 118]);
    }
    let one = Command::new(bin("gcnloc"))
        .args(["dataset", "folds", "--folds", "1", &summer])
        .output()
        .unwrap();
    assert_eq!(one.status.code(), Some(2), "{}", text(&one.stderr));
    let missing = Command::new(bin("gcnloc"))
        .args([
            "dataset",
            "folds",
            "--folds",
            "4",
            "nordland:/nonexistent/season",
        ])
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(
        text(&missing.stderr).contains("/nonexistent/season"),
        "{}",
        text(&missing.stderr)
    );
}

#[test]
fn the_source_labels_a_query_season_with_the_maps_classes() {
    let ns = unique_namespace("nq");
    let node = test_node("test-reader", &ns);
    let mut input = FrameInput::open(&node, &ns, Topic::FrameRgb, Wake::Park).unwrap();
    let source = Proc::spawn(Command::new(bin("gcnloc-source")).args([
        "--namespace",
        ns.as_str(),
        "--dataset",
        &format!("nordland:{}", nordland("winter").display()),
        "--map",
        &format!("nordland:{}", nordland("summer").display()),
        "--end",
        "45",
    ]));
    let mut classes = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while classes.len() < 45 && Instant::now() < deadline {
        if let Some(f) = input.next(Duration::from_millis(5)).unwrap() {
            classes.push(f.header().class_id);
        }
    }
    let out = source.finish(Duration::from_secs(30));
    assert!(out.status.success(), "{}", text(&out.stderr));
    // Frames 0, 1 are route positions 18, 19: run 0, dropped from the map (2 images).
    // Frames 2..21 are run 1, the map's first class (id 0); 22..41 run 2 (id 1); then id 2.
    let mut want = vec![NO_CLASS; 2];
    want.extend([0; 20]);
    want.extend([1; 20]);
    want.extend([2; 3]);
    assert_eq!(classes, want);
}

#[test]
fn the_source_publishes_robotcars_stereo_pair_with_the_frame() {
    let dir = robotcar_session("stereo");
    for side in ["left", "right"] {
        let d = dir.join("stereo").join(side);
        std::fs::create_dir_all(&d).unwrap();
        for j in 0..3 {
            let name = format!("{}.png", frame_stamp(j));
            std::fs::copy(dir.join("stereo/centre").join(&name), d.join(&name)).unwrap();
        }
    }
    let ns = unique_namespace("rcs");
    let node = test_node("test-reader", &ns);
    let mut inputs: Vec<FrameInput> = [
        Topic::FrameRgb,
        Topic::FrameStereoLeft,
        Topic::FrameStereoRight,
    ]
    .into_iter()
    .map(|t| FrameInput::open(&node, &ns, t, Wake::Park).unwrap())
    .collect();
    let source = Proc::spawn(Command::new(bin("gcnloc-source")).args([
        "--namespace",
        ns.as_str(),
        "--dataset",
        &format!("robotcar:{}", dir.display()),
        "--stereo",
        "--end",
        "3",
    ]));
    // Per topic: (frame id, width, height, pixels).
    type Got = Vec<(u64, u32, u32, Vec<u8>)>;
    let mut got: Vec<Got> = vec![Vec::new(); 3];
    let deadline = Instant::now() + Duration::from_secs(60);
    while got.iter().any(|g| g.len() < 3) && Instant::now() < deadline {
        for (input, g) in inputs.iter_mut().zip(&mut got) {
            if let Some(f) = input.next(Duration::from_millis(5)).unwrap() {
                let h = f.header();
                g.push((h.frame_id, h.width, h.height, f.pixels().unwrap().to_vec()));
            }
        }
    }
    let out = source.finish(Duration::from_secs(30));
    assert!(out.status.success(), "{}", text(&out.stderr));
    for g in &got {
        let ids: Vec<u64> = g.iter().map(|f| f.0).collect();
        assert_eq!(ids, [0, 1, 2]);
        assert!(g.iter().all(|f| (f.1, f.2) == (1080, 800)));
    }
    // The fixture's left and right images are copies of the centre one.
    for (j, centre) in got[0].iter().enumerate() {
        assert!(
            got[1][j].3 == centre.3 && got[2][j].3 == centre.3,
            "frame {j}"
        );
    }
    // A dataset without stereo pairs refuses --stereo at start.
    let out = Command::new(bin("gcnloc-source"))
        .args(["--namespace", unique_namespace("rcs2").as_str()])
        .args([
            "--dataset",
            &format!("nordland:{}", nordland("summer").display()),
            "--stereo",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("no stereo pairs"),
        "{}",
        text(&out.stderr)
    );
}
