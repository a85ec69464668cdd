//! Issue 40, point 1: ROS 2 bags as datasets. Bags written by the `rosbags` package (an
//! implementation of rosbag2 independent of gcnloc) from the bundled frames, read by every
//! command that takes a dataset through `rosbag2:` specs.

use gcnloc_tests::*;
use std::path::Path;
use std::process::{Command, Output};

/// Writes a bag of `folder:` spec's frames and positions (tests/python/write_rosbag.py).
fn write_bag(bag: &Path, folder_spec: &str, extra: &[&str]) {
    let folder = folder_spec
        .trim_start_matches("folder:")
        .trim_end_matches(",poses.csv");
    let out = output_of(
        Command::new(venv_python())
            .arg(repo().join("tests/python/write_rosbag.py"))
            .arg(bag)
            .arg(folder)
            .args(extra),
    );
    assert!(out.status.success(), "write_rosbag.py: {}", out_text(&out));
}

/// `gcnloc ARGS` with its own cache of extracted frames under `dir`.
fn gcnloc_in(dir: &Path, args: &[&str]) -> Output {
    output_of(
        Command::new(bin("gcnloc"))
            .args(args)
            .env("XDG_CACHE_HOME", dir.join("cache")),
    )
}

/// Done when, point 1: the first 100 bundled summer and winter frames as bags — `Image`
/// (rgb8) and JPEG `CompressedImage` (Pillow, quality 95), with a `NavSatFix` at each frame
/// along a made-up straight road, 10 m apart — are datasets that `dataset info` and `gcnloc
/// eval` read as the `folder:` datasets of the same images and positions: every eval row bit
/// for bit, the `Image` bags against the bundled PNGs, the JPEG bags against the JPEG files
/// they carry; read twice, the second time from the cache. (Against the PNGs the JPEG bags'
/// rows differ by the JPEG's loss, measured 2026-12-24 for the HOG teacher's nearest
/// neighbour: on all 500 frames at Pillow's quality 100 without chroma subsampling, 0.663
/// against 0.632, 3 of 95 sequences; on these 100 at quality 95, 1 of 19 — more than the
/// issue's 1 point, so not asserted.)
#[test]
fn bags_written_by_rosbags_are_datasets_that_eval_as_their_folders() {
    let dir = temp_dir("ros2-bags");
    let frames = 100;
    let (north_per_deg, _) = gcnloc_shared::geo::metres_per_degree(63.0);
    let lat = |i: usize| format!("{:.9}", 63.0 + 10.0 * i as f64 / north_per_deg);
    let mut specs: Vec<[String; 4]> = Vec::new();
    for season in ["summer", "winter"] {
        let folder = placed_folder(&dir, season, frames, |i| (lat(i), "10.0".into()));
        let raw = dir.join(format!("{season}-raw"));
        write_bag(&raw, &folder, &[]);
        let jpeg = dir.join(format!("{season}-jpeg"));
        let jpegs = dir.join(format!("{season}-jpeg-files"));
        write_bag(
            &jpeg,
            &folder,
            &["--jpeg", "--keep-jpeg", jpegs.to_str().unwrap_or_default()],
        );
        // The raw bag by its folder, the JPEG one by its .mcap file.
        specs.push([
            folder,
            format!("folder:{},poses.csv", jpegs.display()),
            format!("rosbag2:{}", raw.display()),
            format!(
                "rosbag2:{},image=/camera/image_raw,gps=/gps/fix",
                jpeg.join(format!("{season}-jpeg.mcap")).display()
            ),
        ]);
    }
    let run = |args: &[&str]| {
        let out = gcnloc_in(&dir, args);
        assert!(out.status.success(), "{args:?}: {}", out_text(&out));
        out
    };
    for [folder, _, raw, jpeg] in &specs {
        let info = |spec: &str| {
            parse_json(
                "dataset info",
                &run(&["dataset", "info", spec, "--json"]).stdout,
            )
        };
        let f = info(folder);
        for bag in [raw, jpeg] {
            let b = info(bag);
            for key in ["frames", "classes", "sequences", "distance_m"] {
                assert_eq!(b[key], f[key], "{bag} {key}: {b} {f}");
            }
            // Again, from the cache of extracted frames.
            assert_eq!(info(bag)["frames"], f["frames"]);
        }
    }
    let eval = |map: &str, query: &str, name: &str| {
        let out = dir.join(name);
        run(&[
            "eval",
            "--dataset",
            map,
            "--query",
            query,
            "--no-depth",
            "--no-ablations",
            "--seed",
            "1",
            "--no-cache",
            "--json",
            out.to_str().unwrap_or_default(),
        ]);
        let v = read_json(&out);
        let rows: Vec<(String, f64)> = array(&v, "results")
            .iter()
            .map(|r| (str_of(r, "method").to_string(), f64_of(r, "top1")))
            .collect();
        rows
    };
    let by_folder = eval(&specs[0][0], &specs[1][0], "folder.json");
    assert!(by_folder.len() >= 5, "{by_folder:?}");
    let by_raw = eval(&specs[0][2], &specs[1][2], "raw.json");
    assert_eq!(by_raw, by_folder, "Image bags against their PNG folders");
    let by_jpeg_files = eval(&specs[0][1], &specs[1][1], "jpeg-files.json");
    let by_jpeg = eval(&specs[0][3], &specs[1][3], "jpeg.json");
    assert_eq!(
        by_jpeg, by_jpeg_files,
        "JPEG bags against their JPEG folders"
    );
}

/// Bad bags are refused before anything is made, exit 2, naming the bag and what is wrong:
/// two image topics and none named (listed with their types and counts; naming one works), a
/// topic that is not an image, a truncated MCAP (and nothing of it is left in the cache), a
/// `.db3` that is not sqlite, an unknown option. The same bag stored as sqlite3 reads as its
/// MCAP.
#[test]
fn bad_bags_are_refused_naming_what_is_wrong() {
    let dir = temp_dir("ros2-bad");
    let folder = placed_folder(&dir, "summer", 10, |i| {
        (format!("{:.6}", 63.0 + 0.0001 * i as f64), "10.0".into())
    });
    let two = dir.join("two");
    write_bag(&two, &folder, &["--second-image-topic"]);
    let info = |spec: &str| gcnloc_in(&dir, &["dataset", "info", spec, "--json"]);
    let spec = format!("rosbag2:{}", two.display());
    let err = refused_with(&info(&spec), &two.display().to_string());
    assert!(
        err.contains("2 image topics and none named")
            && err.contains("/camera/image_raw (sensor_msgs/msg/Image, 10 messages)")
            && err.contains("/camera/left/image_raw (sensor_msgs/msg/Image, 10 messages)"),
        "{err}"
    );
    let left = format!("{spec},image=/camera/left/image_raw");
    let out = info(&left);
    assert!(out.status.success(), "{}", out_text(&out));
    assert_eq!(parse_json("dataset info", &out.stdout)["frames"], 10);
    let err = refused_with(&info(&format!("{spec},image=/gps/fix")), "two");
    assert!(
        err.contains("/gps/fix is a sensor_msgs/msg/NavSatFix"),
        "{err}"
    );
    let err = refused_with(&info(&format!("{spec},image=/nope")), "two");
    assert!(err.contains("no topic /nope in the bag"), "{err}");
    let err = refused_with(&info(&format!("{spec},speed=3")), "speed=3");
    assert!(err.contains("unknown rosbag2 option"), "{err}");

    // Truncated: the first half of the file.
    let file = two.join("two.mcap");
    let bytes = read_bytes(&file);
    let cut = dir.join("cut.mcap");
    write_text(&cut, &bytes[..bytes.len() / 2]);
    let err = refused_with(&info(&format!("rosbag2:{}", cut.display())), "cut.mcap");
    assert!(err.contains("truncated or damaged"), "{err}");
    let cache = dir.join("cache/gcnloc/rosbag2");
    let left_over: Vec<_> = std::fs::read_dir(&cache)
        .map(|d| d.flatten().map(|e| e.file_name()).collect())
        .unwrap_or_default();
    assert!(
        left_over
            .iter()
            .all(|n| !n.to_string_lossy().starts_with("cut-")),
        "{left_over:?}"
    );

    // The same bag stored as sqlite3 reads as its MCAP; a .db3 that is not one is refused.
    let sqlite = dir.join("sqlite");
    write_bag(
        &sqlite,
        &folder,
        &["--storage", "sqlite3", "--second-image-topic"],
    );
    let json = |out: Output| {
        assert!(out.status.success(), "{}", out_text(&out));
        parse_json("dataset info", &out.stdout)
    };
    let (from_db3, from_mcap) = (
        json(info(&format!(
            "rosbag2:{},image=/camera/left/image_raw",
            sqlite.display()
        ))),
        json(info(&left)),
    );
    for key in [
        "frames",
        "classes",
        "sequences",
        "distance_m",
        "time_span_s",
    ] {
        assert_eq!(
            from_db3[key], from_mcap[key],
            "{key}: {from_db3} {from_mcap}"
        );
    }
    let not_db = dir.join("not.db3");
    write_text(&not_db, "not sqlite");
    let err = refused_with(&info(&format!("rosbag2:{}", not_db.display())), "not.db3");
    assert!(err.contains("not a readable rosbag2 sqlite3 file"), "{err}");
}

/// A bag played into a pipeline: `gcnloc-source --dataset rosbag2:…` feeds canny every frame
/// of the bag's image topic, in order, exact (the launcher's table: 30 of 30 on both topics).
#[test]
fn a_bag_feeds_a_pipeline_every_frame() {
    let dir = temp_dir("ros2-play");
    let folder = placed_folder(&dir, "winter", 30, |i| {
        (format!("{:.6}", 63.0 + 0.0001 * i as f64), "10.0".into())
    });
    let bag = dir.join("bag");
    write_bag(&bag, &folder, &[]);
    let ns = unique_namespace("rbplay");
    let p = dir.join("p.toml");
    let spec = format!("rosbag2:{}", bag.display());
    write_text(
        &p,
        format!(
            "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {spec:?}]\n",
            ns.as_str()
        ),
    );
    let summary = dir.join("summary.json");
    let out = Proc::spawn(
        Command::new(bin("gcnloc"))
            .arg("run")
            .arg(&p)
            .arg("--summary-json")
            .arg(&summary)
            .env("XDG_CACHE_HOME", dir.join("cache")),
    )
    .finish(std::time::Duration::from_secs(120));
    assert!(out.status.success(), "{}", out_text(&out));
    let v = read_json(&summary);
    assert_eq!(v["outcome"], "exact", "{v}");
    for topic in ["frame/rgb", "frame/canny"] {
        let row = summary_row(&v, "topics", "topic", topic);
        assert_eq!(
            (u64_of(row, "received"), u64_of(row, "lost")),
            (30, 0),
            "{row}"
        );
    }
    assert_no_shm_left(&ns);
}
