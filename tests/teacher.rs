//! The teacher's offline path: `gcnloc build-map` on bundled Nordland frames, the bundle it
//! writes, and the teacher's ranking of map images against that map.

use gcnloc_contract::attributes::AttributeSize;
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use gcnloc_teacher::database::{Exclude, MapDatabase};
use gcnloc_teacher::ranking::ranks;
use gcnloc_tests::*;
use std::path::Path;
use std::process::Command;

/// The first 60 summer frames (routes 18..77: runs 0..3, run 0 has 2 frames and is
/// dropped, runs 1 and 2 have 20, run 3 has 18).
fn small_season(tag: &str) -> std::path::PathBuf {
    first_60("summer", tag)
}

/// `gcnloc build-map` of a Nordland folder, which must succeed.
fn build_map(season: &std::path::Path, teacher: &str, attributes: &str, out: &std::path::Path) {
    let run = Command::new(bin("gcnloc"))
        .args(["build-map", &format!("nordland:{}", season.display())])
        .args(["--teacher", teacher, "--attributes", attributes])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(run.status.success(), "{teacher}: {}", text(&run.stderr));
}

/// The teacher service on `map` (with `extra` options) in a namespace of its own, once it
/// has said it is ready, and the stats reader that saw it (dropped after the service).
fn teacher_ready(tag: &str, map: &std::path::Path, extra: &[&str]) -> (Proc, StatsWatch) {
    let ns = unique_namespace(tag);
    let watch = StatsWatch::open(&ns);
    let svc = Proc::spawn(
        Command::new(bin("gcnloc-teacher"))
            .args(["--namespace", ns.as_str(), "--map", map.to_str().unwrap()])
            .args(extra),
    );
    watch.wait_for("teacher ready", std::time::Duration::from_secs(30), |m| {
        m.service_name() == "teacher"
    });
    (svc, watch)
}

/// `gcnloc map info --json` of a bundle.
fn map_info(map: &std::path::Path) -> serde_json::Value {
    let out = gcnloc(&["map", "info", map.to_str().unwrap(), "--json"]);
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Issue 26: `gcnloc map images` writes each map frame and its attribute images as the live
/// pipeline makes them, in the bundle's frame order: the RGB file is the frame as decoded,
/// the Canny file is gcnloc-canny's edges of it with the bundle's settings. An unknown
/// attribute is bad input (exit 2) naming it.
#[test]
fn map_images_writes_the_maps_frames_and_attribute_images_in_frame_order() {
    let season = small_season("images");
    let dir = temp_dir("images");
    let map = dir.join("m.gcnloc");
    build_map(&season, "thumbnail", "rgb,canny", &map);
    let out_dir = dir.join("images");
    let out = gcnloc(&[
        "map",
        "images",
        map.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let info = map_info(&map);
    assert_eq!(v["map_id"], info["map_id"], "{v}");
    let frames = info["frames"].as_array().unwrap();
    let files = |a: &str| v["attributes"][a].as_array().unwrap().clone();
    assert_eq!(files("rgb").len(), frames.len(), "{v}");
    assert_eq!(files("canny").len(), frames.len(), "{v}");
    let bundle = MapBundle::read(&map).unwrap();
    let mut canny = gcnloc_canny::CannyFilter::new(bundle.attribute_settings.canny);
    for i in [0, frames.len() / 2, frames.len() - 1] {
        let source = image::open(frames[i]["path"].as_str().unwrap())
            .unwrap()
            .to_rgb8();
        let rgb = image::open(files("rgb")[i].as_str().unwrap())
            .unwrap()
            .to_rgb8();
        assert_eq!(rgb.as_raw(), source.as_raw(), "map frame {i}");
        let (w, h) = source.dimensions();
        let mut edges = vec![0u8; (w * h) as usize];
        canny.apply(source.as_raw(), w, h, &mut edges).unwrap();
        let written = image::open(files("canny")[i].as_str().unwrap()).unwrap();
        assert_eq!(written.color(), image::ColorType::L8);
        assert_eq!(written.to_luma8().as_raw(), &edges, "map frame {i}'s canny");
    }
    let out = Command::new(bin("gcnloc"))
        .args(["map", "images", map.to_str().unwrap(), "--out"])
        .arg(&out_dir)
        .args(["--attributes", "rgb,sonar"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("\"sonar\""),
        "{}",
        text(&out.stderr)
    );
}

/// Issue 14: `gcnloc map info` says what an outside client needs: the map id, the class count,
/// the teacher and attributes, the settings, and every map frame with its file and class.
#[test]
fn map_info_lists_the_maps_frames_files_and_classes() {
    let season = small_season("info");
    let map = temp_dir("info").join("m.gcnloc");
    build_map(&season, "thumbnail", "rgb,canny", &map);
    let v = map_info(&map);
    // Runs 1, 2, 3 of the first 60 frames (run 0 has 2 frames and is dropped).
    assert_eq!(v["classes"], 3, "{v}");
    let names: Vec<&str> = v["attributes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["attribute"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["rgb", "canny"]);
    assert!(v["teacher"].as_str().unwrap().starts_with("thumbnail"));
    assert_eq!(v["settings"]["canny"]["high"], 200.0);
    assert_eq!(v["settings"]["segment_size"], "512x256");
    assert!(v["student"].is_null());
    assert_eq!(v["map_id"].as_str().unwrap().len(), 8);
    // Every frame: the season's files 3..60 in order, 20 per class from route 20 on.
    let mut files: Vec<_> = std::fs::read_dir(&season)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 58);
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(
            std::path::Path::new(f["path"].as_str().unwrap()),
            files[k + 2],
            "{f}"
        );
        assert_eq!(f["class"].as_u64(), Some(((k + 20) / 20 - 1) as u64), "{f}");
    }
    // The summary for people names the same id.
    let out = gcnloc(&["map", "info", map.to_str().unwrap()]);
    assert!(text(&out.stdout).contains(v["map_id"].as_str().unwrap()));
    // Not a bundle: exit 2, naming the file.
    let bad = temp_dir("info").join("bad.gcnloc");
    std::fs::write(&bad, b"not a bundle").unwrap();
    let out = Command::new(bin("gcnloc"))
        .args(["map", "info", bad.to_str().unwrap()])
        .output()
        .unwrap();
    refused_with(&out, "bad.gcnloc");
}

#[test]
fn build_map_writes_a_bundle_whose_map_images_rank_their_own_class_first() {
    let season = small_season("t1");
    let out = temp_dir("bundle").join("map.gcnloc");
    for teacher in ["thumbnail", "hog"] {
        build_map(&season, teacher, "rgb,canny", &out);
        let bundle = MapBundle::read(&out).unwrap();
        assert!(bundle.teacher.starts_with(teacher));
        assert_eq!(bundle.classes.len(), 3);
        assert_eq!(
            bundle.frames.len(),
            58,
            "60 frames less the 2 of the dropped run"
        );
        assert_eq!(bundle.attribute_names(), ["rgb", "canny"]);
        for attribute in [Attribute::Rgb, Attribute::Canny] {
            let db = MapDatabase::from_bundle(&bundle, attribute).unwrap();
            // Each map image with itself left out (against itself it is at distance 0 by
            // construction): its neighbours along the route put its class first for more
            // than 40 % of them, where chance is a third (3 classes).
            let mut first = 0;
            for (j, f) in bundle.frames.iter().enumerate() {
                let d = db
                    .class_distances(&db.descriptor(j), Exclude::Range(j..j + 1))
                    .unwrap();
                first += (ranks(&d)[f.class as usize] == 0) as usize;
            }
            assert!(
                first * 5 > bundle.frames.len() * 2,
                "{teacher} {attribute:?}: own class first for only {first} of {}",
                bundle.frames.len()
            );
        }
    }
    // A damaged bundle is refused with the reason and the file.
    let mut bytes = std::fs::read(&out).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 1;
    std::fs::write(&out, &bytes).unwrap();
    let e = MapBundle::read(&out).unwrap_err().to_string();
    assert!(e.contains("map.gcnloc") && e.contains("damaged"), "{e}");
}

/// Issue 16, point 3: build-map keeps each descriptor in the cache as it makes it, so a
/// second run (or one after an interruption) describes nothing it already described — with
/// a fitted projection too, whose state is the same for the same map — and writes the same
/// bundle.
#[test]
fn build_map_run_again_reuses_every_cached_descriptor() {
    let season = small_season("resume");
    let dir = temp_dir("resume");
    let cache = dir.join("cache");
    let build = |out: &std::path::Path| {
        let run = Command::new(bin("gcnloc"))
            .args(["build-map", &format!("nordland:{}", season.display())])
            .args([
                "--teacher",
                "hog+pca=16",
                "--storage",
                "i8",
                "--attributes",
                "rgb,canny",
            ])
            .args([
                "--cache",
                cache.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", text(&run.stderr));
        text(&run.stderr)
    };
    let (a, b) = (dir.join("a.gcnloc"), dir.join("b.gcnloc"));
    let first = build(&a);
    assert!(first.contains("0 hits, 116 misses"), "{first}");
    let second = build(&b);
    assert!(second.contains("116 hits, 0 misses"), "{second}");
    assert_eq!(MapBundle::read(&a).unwrap(), MapBundle::read(&b).unwrap());
}

/// Issue 30: the cache only saves time. A cache folder that cannot be made, or an entry that
/// cannot be written (here the teacher's folder is a file, as a full disk refuses a write),
/// is a warning and the same map; the cache keeps to its size cap (least recently used
/// entries removed first), and `gcnloc cache info` / `prune` say and trim what it holds.
#[test]
fn a_cache_that_cannot_be_written_is_a_warning_and_keeps_to_its_cap() {
    let season = small_season("cachecap");
    let dir = temp_dir("cachecap");
    let build = |out: &std::path::Path, cache: &[&str]| {
        let run = Command::new(bin("gcnloc"))
            .args(["build-map", &format!("nordland:{}", season.display())])
            .args(["--attributes", "rgb,canny", "--out", out.to_str().unwrap()])
            .args(cache)
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", text(&run.stderr));
        text(&run.stderr)
    };
    let plain = dir.join("plain.gcnloc");
    build(&plain, &["--no-cache"]);
    // A file where the cache folder should be.
    let not_a_folder = dir.join("file");
    std::fs::write(&not_a_folder, b"x").unwrap();
    let a = dir.join("a.gcnloc");
    let said = build(&a, &["--cache", not_a_folder.to_str().unwrap()]);
    assert!(
        said.contains("warning: describing without a cache"),
        "{said}"
    );
    // A file where the teacher's folder of entries should be.
    let cache = dir.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    std::fs::write(cache.join("hog"), b"x").unwrap();
    let b = dir.join("b.gcnloc");
    let said = build(&b, &["--cache", cache.to_str().unwrap()]);
    assert_eq!(
        said.matches("cache: warning: cannot write").count(),
        1,
        "{said}"
    );
    for m in [&a, &b] {
        assert_eq!(
            MapBundle::read(m).unwrap(),
            MapBundle::read(&plain).unwrap()
        );
    }
    // A working cache with a cap of a few entries: trimmed when build-map ends.
    std::fs::remove_file(cache.join("hog")).unwrap();
    let c = dir.join("c.gcnloc");
    let said = build(
        &c,
        &[
            "--cache",
            cache.to_str().unwrap(),
            "--cache-max-size",
            "40K",
        ],
    );
    assert!(said.contains("least recently used entries"), "{said}");
    let info = Command::new(bin("gcnloc"))
        .args([
            "cache",
            "info",
            "--json",
            "--cache",
            cache.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(info.status.success(), "{}", text(&info.stderr));
    let info = parse_json("cache info", &info.stdout);
    let bytes = info["bytes"].as_u64().unwrap();
    assert!(bytes <= 40 << 10 && bytes > 0, "{info}");
    assert_eq!(info["groups"][0][0], "hog", "{info}");
    let pruned = Command::new(bin("gcnloc"))
        .args([
            "cache",
            "prune",
            "--max-size",
            "0",
            "--cache",
            cache.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(pruned.status.success(), "{}", text(&pruned.stderr));
    assert!(
        text(&pruned.stdout).contains("0 entries (0 kB) left"),
        "{}",
        text(&pruned.stdout)
    );
    let missing = Command::new(bin("gcnloc"))
        .args([
            "cache",
            "info",
            "--cache",
            dir.join("nowhere").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(
        text(&missing.stderr).contains("nowhere: no cache folder there"),
        "{}",
        text(&missing.stderr)
    );
}

/// Issue 26: a bundle's frame paths work from any folder. build-map given a dataset spec
/// relative to where it runs stores every frame's path absolute, so `gcnloc map info` (and an
/// outside teacher reading it, docs/clients.md) finds the files from anywhere else.
#[test]
fn a_bundle_built_from_a_relative_spec_names_its_frames_absolute() {
    let season = small_season("relpath");
    let (parent, name) = (season.parent().unwrap(), season.file_name().unwrap());
    let map = temp_dir("relpath").join("map.gcnloc");
    let run = Command::new(bin("gcnloc"))
        .current_dir(parent)
        .args(["build-map", &format!("nordland:{}", name.to_string_lossy())])
        .args([
            "--attributes",
            "rgb",
            "--no-cache",
            "--out",
            map.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run.stderr));
    let info = Command::new(bin("gcnloc"))
        .current_dir("/")
        .args(["map", "info", "--json", map.to_str().unwrap()])
        .output()
        .unwrap();
    let v = parse_json("map info", &info.stdout);
    let frames = array(&v, "frames");
    assert_eq!(frames.len(), 58, "{v}");
    for f in frames {
        let path = std::path::Path::new(f["path"].as_str().unwrap());
        assert!(path.is_absolute() && path.is_file(), "{f}");
        assert!(path.starts_with(&season), "{f}");
    }
}

#[test]
fn build_map_refuses_unknown_teachers_and_attributes() {
    let season = small_season("t2");
    for (flag, value, want) in [
        ("--teacher", "netvlad2", "netvlad2"),
        ("--attributes", "rgb,colour", "colour"),
    ] {
        let run = Command::new(bin("gcnloc"))
            .args([
                "build-map",
                &format!("nordland:{}", season.display()),
                flag,
                value,
                "--out",
                "/tmp/x.gcnloc",
            ])
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(2));
        assert!(text(&run.stderr).contains(want), "{}", text(&run.stderr));
    }
    // An --out whose folder is not there is refused before anything is described (it used
    // to be said after the whole build), and eval's --json likewise.
    let missing = temp_dir("t2out").join("no-such-folder");
    for (command, flag) in [("build-map", "--out"), ("eval", "--json")] {
        let file = missing.join("x");
        let data = format!("nordland:{}", season.display());
        let mut args = vec![command, "--dataset", &data, "--query", &data];
        if command == "build-map" {
            args = vec![command, &data];
        }
        let run = Command::new(bin("gcnloc"))
            .args(&args)
            .args([flag, file.to_str().unwrap(), "--no-cache"])
            .output()
            .unwrap();
        let err = text(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{command}: {err}");
        let said = format!(
            "{flag} {}: the folder {} does not exist",
            file.display(),
            missing.display()
        );
        assert!(err.contains(&said), "{command}: {err}");
        assert!(
            !err.contains("frames in"),
            "{command} described before refusing: {err}"
        );
    }
}

/// Frames 100..106 of the winter season, as RGB, with their Canny images (the canny
/// service's library, as the canny service would publish them).
fn winter_frames() -> Vec<(u32, u32, Vec<u8>, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(nordland("winter"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut canny = gcnloc_canny::CannyFilter::new(Default::default());
    files[100..106]
        .iter()
        .map(|f| {
            let (w, h, rgb) = gcnloc_truth::dataset::read_rgb(f).unwrap();
            let mut edges = vec![0u8; (w * h) as usize];
            canny.apply(&rgb, w, h, &mut edges).unwrap();
            (w, h, rgb, edges)
        })
        .collect()
}

#[test]
fn the_teacher_service_publishes_what_the_library_computes_bit_for_bit() {
    service_matches_library("hog", "f32", "t3");
}

/// Issue 16: the same with the compact map — HOG PCA-whitened to 32 values fitted on the map
/// (`+pca=32`) and stored as i8: the service restores the projection from the bundle and
/// ranks against the stored values exactly as the library does.
#[test]
fn a_projected_i8_map_is_served_as_the_library_ranks_it() {
    service_matches_library("hog+pca=32", "i8", "t3pca");
}

fn service_matches_library(teacher_spec: &str, storage: &str, tag: &str) {
    use gcnloc_contract::messages::{FrameHeader, PixelFormat};
    use gcnloc_contract::topics::Topic;
    use gcnloc_teacher::ranking::reciprocal_ranks;
    use gcnloc_transport::transport::{FrameInput, Wake};
    use std::time::{Duration, Instant};

    let season = small_season(tag);
    let map = temp_dir(tag).join("map.gcnloc");
    let run = Command::new(bin("gcnloc"))
        .args(["build-map", &format!("nordland:{}", season.display())])
        .args(["--teacher", teacher_spec, "--storage", storage])
        .args(["--attributes", "rgb,canny", "--out", map.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{teacher_spec}: {}",
        text(&run.stderr)
    );
    let bundle = MapBundle::read(&map).unwrap();

    let frames = winter_frames();
    let (w, h) = (frames[0].0, frames[0].1);
    let ns = unique_namespace(tag);
    let rgb_feed = Feeder::open(&ns, Topic::FrameRgb, (w * h * 3) as usize);
    let canny_feed = Feeder::open(&ns, Topic::FrameCanny, (w * h) as usize);
    let watch = StatsWatch::open(&ns);
    let teacher = Proc::spawn(Command::new(bin("gcnloc-teacher")).args([
        "--namespace",
        ns.as_str(),
        "--map",
        map.to_str().unwrap(),
    ]));
    watch.wait_for("teacher ready", Duration::from_secs(30), |m| {
        m.service_name() == "teacher"
    });
    let node = test_node("test", &ns);
    let mut outs = [
        FrameInput::open(&node, &ns, Topic::Rank(Attribute::Rgb), Wake::Park).unwrap(),
        FrameInput::open(&node, &ns, Topic::Rank(Attribute::Canny), Wake::Park).unwrap(),
    ];
    let header = |id: u64, format: PixelFormat, attribute: Attribute| FrameHeader {
        frame_id: id,
        stamp_ns: 5000 + id,
        width: w,
        height: h,
        pixel_format: format as u32,
        attribute: attribute as u32,
        class_id: 7,
        ..Default::default()
    };
    // Every frame's image of one attribute, with its header.
    type Pixels = fn(&(u32, u32, Vec<u8>, Vec<u8>)) -> Vec<u8>;
    let images = |format: PixelFormat, attribute: Attribute, pixels: Pixels| {
        let header = &header;
        frames
            .iter()
            .enumerate()
            .map(|(i, f)| (header(i as u64, format, attribute), pixels(f)))
            .collect()
    };
    rgb_feed.feed(images(PixelFormat::Rgb8, Attribute::Rgb, |f| f.2.clone()));
    canny_feed.feed(images(PixelFormat::Gray8, Attribute::Canny, |f| {
        f.3.clone()
    }));
    let mut got: Vec<Vec<(FrameHeader, Vec<f32>)>> = vec![Vec::new(), Vec::new()];
    let deadline = Instant::now() + Duration::from_secs(60);
    while got.iter().any(|g| g.len() < frames.len()) && Instant::now() < deadline {
        for (input, g) in outs.iter_mut().zip(&mut got) {
            if let Some(f) = input.next(Duration::from_millis(5)).unwrap() {
                let v = f
                    .pixels()
                    .unwrap()
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                g.push((*f.header(), v));
            }
        }
    }
    rgb_feed.finish();
    canny_feed.finish();
    drop(teacher);

    // The same in process: the teacher library and the bundle's databases.
    let info = map_info(&map);
    for a in info["attributes"].as_array().unwrap() {
        assert_eq!(a["storage"], storage, "{info}");
    }
    for (lane, attribute) in [Attribute::Rgb, Attribute::Canny].into_iter().enumerate() {
        let mut t = gcnloc_teacher::ranker::bundle_teacher(&bundle, attribute).unwrap();
        let db = MapDatabase::from_bundle(&bundle, attribute).unwrap();
        assert_eq!(got[lane].len(), frames.len(), "{attribute:?} vectors");
        for (hd, v) in &got[lane] {
            let f = &frames[hd.frame_id as usize];
            let image = match attribute {
                Attribute::Rgb => f.2.clone(),
                _ => gcnloc_teacher::grey_to_rgb(&f.3),
            };
            let mut d = vec![0f32; t.dim()];
            t.describe(&image, w, h, &mut d).unwrap();
            let want = reciprocal_ranks(&db.class_distances(&d, Exclude::None).unwrap());
            assert_eq!(v.len(), bundle.classes.len());
            assert!(
                v.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                "{attribute:?} frame {}",
                hd.frame_id
            );
            assert_eq!(
                (hd.stamp_ns, hd.class_id, hd.producer_id),
                (5000 + hd.frame_id, 7, bundle.map_id())
            );
            // What `gcnloc map info` tells an outside client to expect.
            assert_eq!(info["map_id"], format!("{:08x}", hd.producer_id));
            assert_eq!(info["classes"].as_u64(), Some(v.len() as u64));
            assert_eq!(
                (hd.width, hd.height, hd.pixel_format()),
                (3, 1, Ok(PixelFormat::F32))
            );
        }
    }
}

#[test]
fn the_teacher_refuses_a_bundle_of_another_teacher_or_without_the_attribute() {
    let season = small_season("t4");
    let map = temp_dir("refuse").join("map.gcnloc");
    build_map(&season, "thumbnail", "rgb", &map);
    let out = Command::new(bin("gcnloc-teacher"))
        .args([
            "--namespace",
            unique_namespace("ref").as_str(),
            "--map",
            map.to_str().unwrap(),
            "--attributes",
            "rgb,segment",
        ])
        .output()
        .unwrap();
    refused_with(&out, "segment");
    // Another teacher's bundle: the id in the file no longer matches.
    let mut b = MapBundle::read(&map).unwrap();
    b.teacher = "thumbnail:32x16,patch=4".into();
    b.write(&map).unwrap();
    let out = Command::new(bin("gcnloc-teacher"))
        .args([
            "--namespace",
            unique_namespace("ref2").as_str(),
            "--map",
            map.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    refused_with(&out, "rebuild the map");
}

/// Protocol-buffer encoding, just enough to write an ONNX model by hand.
mod pb {
    pub fn varint(mut v: u64, out: &mut Vec<u8>) {
        while v >= 0x80 {
            out.push(v as u8 | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }
    pub fn int(field: u64, v: u64, out: &mut Vec<u8>) {
        varint(field << 3, out);
        varint(v, out);
    }
    pub fn bytes(field: u64, b: &[u8], out: &mut Vec<u8>) {
        varint(field << 3 | 2, out);
        varint(b.len() as u64, out);
        out.extend_from_slice(b);
    }
    /// ValueInfoProto: a float tensor of shape `dims`.
    pub fn value_info(name: &str, dims: &[u64]) -> Vec<u8> {
        let mut shape = Vec::new();
        for &d in dims {
            let mut dim = Vec::new();
            int(1, d, &mut dim);
            bytes(1, &dim, &mut shape);
        }
        let mut tensor = Vec::new();
        int(1, 1, &mut tensor); // FLOAT
        bytes(2, &shape, &mut tensor);
        let mut ty = Vec::new();
        bytes(1, &tensor, &mut ty);
        let mut vi = Vec::new();
        bytes(1, name.as_bytes(), &mut vi);
        bytes(2, &ty, &mut vi);
        vi
    }
    pub fn node(op: &str, input: &str, output: &str, attribute: Option<(&str, u64)>) -> Vec<u8> {
        let mut n = Vec::new();
        bytes(1, input.as_bytes(), &mut n);
        bytes(2, output.as_bytes(), &mut n);
        bytes(3, output.as_bytes(), &mut n);
        bytes(4, op.as_bytes(), &mut n);
        if let Some((name, i)) = attribute {
            let mut a = Vec::new();
            bytes(1, name.as_bytes(), &mut a);
            int(3, i, &mut a);
            int(20, 2, &mut a); // INT
            bytes(5, &a, &mut n);
        }
        n
    }
}

/// An ONNX model, written here: image [1, 3, 32, 64] → GlobalAveragePool → Flatten → [1, 3],
/// the mean of each channel.
fn tiny_onnx(path: &std::path::Path) {
    let mut graph = Vec::new();
    pb::bytes(
        1,
        &pb::node("GlobalAveragePool", "image", "pooled", None),
        &mut graph,
    );
    pb::bytes(
        1,
        &pb::node("Flatten", "pooled", "vector", Some(("axis", 1))),
        &mut graph,
    );
    pb::bytes(2, b"tiny", &mut graph);
    pb::bytes(11, &pb::value_info("image", &[1, 3, 32, 64]), &mut graph);
    pb::bytes(12, &pb::value_info("vector", &[1, 3]), &mut graph);
    let mut model = Vec::new();
    pb::int(1, 7, &mut model);
    pb::bytes(2, b"gcnloc-tests", &mut model);
    pb::bytes(7, &graph, &mut model);
    let mut opset = Vec::new();
    pb::int(2, 13, &mut opset);
    pb::bytes(8, &opset, &mut model);
    std::fs::write(path, model).unwrap();
}

#[test]
fn an_onnx_teacher_written_by_the_test_describes_builds_a_map_and_serves() {
    let dir = temp_dir("onnx");
    let model = dir.join("tiny.onnx");
    tiny_onnx(&model);
    let spec = format!("onnx:{},size=64x32", model.display());
    let mut t = gcnloc_teacher::create(&spec).unwrap();
    assert_eq!(t.dim(), 3);
    assert!(
        t.id().contains("tiny.onnx") && t.id().contains("crc="),
        "{}",
        t.id()
    );
    // At the model's own size the resize is the identity: the descriptor is each channel's
    // mean of v / 255.
    let (w, h) = (64u32, 32u32);
    let rgb: Vec<u8> = (0..(w * h) as usize)
        .flat_map(|i| [(i % 200) as u8, 100, (i % 7) as u8 * 30])
        .collect();
    let mut d = vec![0f32; 3];
    t.describe(&rgb, w, h, &mut d).unwrap();
    for (c, &got) in d.iter().enumerate() {
        let mean = rgb
            .iter()
            .skip(c)
            .step_by(3)
            .map(|&v| v as f64 / 255.0)
            .sum::<f64>()
            / (w * h) as f64;
        assert!(
            (got as f64 - mean).abs() < 1e-5,
            "channel {c}: {got} vs {mean}"
        );
    }
    // The same teacher builds a map and serves it.
    let season = small_season("onnx");
    let map = dir.join("map.gcnloc");
    build_map(&season, &spec, "rgb", &map);
    let bundle = MapBundle::read(&map).unwrap();
    assert_eq!(bundle.attributes[0].dim, 3);
    drop(teacher_ready("onx", &map, &["--teacher", &spec]));
    // A broken model file is refused, naming it.
    std::fs::write(&model, b"\x0a\x03not a model").unwrap();
    let e = gcnloc_teacher::create(&spec).err().unwrap().to_string();
    assert!(e.contains("tiny.onnx"), "{e}");
}

/// The first 60 winter frames (aligned with `small_season`).
fn small_winter(tag: &str) -> std::path::PathBuf {
    first_60("winter", tag)
}

#[test]
fn gcnloc_run_swaps_teachers_and_reports_their_live_accuracy() {
    let summer = small_season("run");
    let winter = small_winter("run");
    let dir = temp_dir("run");
    for teacher in ["thumbnail", "hog", "netvlad:k=4"] {
        let map = dir.join(format!("{}.gcnloc", &teacher[..3]));
        build_map(&summer, teacher, "rgb", &map);
        let ns = unique_namespace(&format!("run{}", &teacher[..3]));
        let pipeline = dir.join(format!("{}.toml", &teacher[..3]));
        std::fs::write(
            &pipeline,
            format!(
                "namespace = {:?}\n\n[[service]]\nname = \"teacher\"\nargs = [\"--map\", {:?}]\n\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}]\n",
                ns.as_str(),
                map.to_str().unwrap(),
                format!("nordland:{}", winter.display()),
                format!("nordland:{}", summer.display()),
            ),
        )
        .unwrap();
        let summary = dir.join(format!("{}.json", &teacher[..3]));
        let out = Proc::spawn(Command::new(bin("gcnloc")).args([
            "run",
            pipeline.to_str().unwrap(),
            "--summary-json",
            summary.to_str().unwrap(),
        ]))
        .finish(std::time::Duration::from_secs(120));
        assert!(out.status.success(), "{teacher}: {}", text(&out.stderr));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
        let topics = v["topics"].as_array().unwrap();
        // Of the teacher's topics only the map's attribute is in the table (rank/canny etc.
        // were never published), beside the source's frame/rgb.
        let names: Vec<&str> = topics
            .iter()
            .map(|t| t["topic"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["rank/rgb", "frame/rgb"], "{v}");
        let rgb = &topics[0];
        assert_eq!(
            (rgb["received"].as_u64(), rgb["lost"].as_u64()),
            (Some(60), Some(0))
        );

        // The live accuracy is the library's on the same frames: 58 of the 60 winter frames
        // are in the map's classes (the first two are in the dropped run).
        let bundle = MapBundle::read(&map).unwrap();
        let db = MapDatabase::from_bundle(&bundle, Attribute::Rgb).unwrap();
        let mut t = gcnloc_teacher::create(teacher).unwrap();
        t.restore(&bundle.attributes[0].teacher_state).unwrap();
        let mut files: Vec<_> = std::fs::read_dir(&winter)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        let mut correct = 0;
        for (k, f) in files.iter().enumerate().skip(2) {
            let (w, h, px) = gcnloc_truth::dataset::read_rgb(f).unwrap();
            let mut d = vec![0f32; t.dim()];
            t.describe(&px, w, h, &mut d).unwrap();
            let r = ranks(&db.class_distances(&d, Exclude::None).unwrap());
            // Route positions 20.. : class (route / 20) − 1.
            let truth = (k + 18) / 20 - 1;
            correct += (r[truth] == 0) as usize;
        }
        assert_eq!(rgb["scored"].as_u64(), Some(58));
        let top1 = rgb["top1"].as_f64().unwrap();
        assert!(
            (top1 - correct as f64 / 58.0).abs() < 1e-9,
            "{teacher}: live {top1}, library {correct}/58"
        );
    }
}

#[test]
fn netvlad_is_fitted_on_the_map_and_served_from_the_bundle() {
    let season = small_season("netvlad");
    // Plain, and PCA-whitened to 8 dimensions (fitted on the 58 map images).
    for (spec, dim, state) in [
        ("netvlad:k=4,size=256x128", 4 * 256, 1 + 4 * 256),
        (
            "netvlad:k=4,size=256x128,pca=8",
            8,
            1 + 4 * 256 + 9 * 4 * 256,
        ),
    ] {
        netvlad_map_checks(&season, spec, dim, state);
    }
}

/// `spec` fitted by build-map: descriptor size, state size (α, centres, PCA), normalised
/// descriptors that find their own class, a restored teacher that reproduces them, and the
/// service takes the bundle.
fn netvlad_map_checks(season: &std::path::Path, spec: &str, dim: usize, state: usize) {
    let map = temp_dir("netvlad").join(format!("{}.gcnloc", spec.len()));
    build_map(season, spec, "rgb", &map);
    let bundle = MapBundle::read(&map).unwrap();
    assert_eq!(bundle.teacher, spec);
    let rgb = &bundle.attributes[0];
    assert_eq!(rgb.dim, dim);
    assert_eq!(
        rgb.teacher_state.len(),
        state,
        "{spec}: α, the centres (and the PCA)"
    );
    // Every descriptor is L2-normalised, and each map image, itself left out, finds its own
    // class first (more than half, where chance is a third: its neighbours along the route).
    let db = MapDatabase::from_bundle(&bundle, Attribute::Rgb).unwrap();
    let mut first = 0;
    for (j, f) in bundle.frames.iter().enumerate() {
        let v = db.descriptor(j);
        let n: f32 = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((n - 1.0).abs() < 1e-4, "frame {j}: norm {n}");
        let d = db.class_distances(&v, Exclude::Range(j..j + 1)).unwrap();
        first += (ranks(&d)[f.class as usize] == 0) as usize;
    }
    assert!(
        first * 2 > bundle.frames.len(),
        "{spec}: own class first for only {first} of {}",
        bundle.frames.len()
    );
    // The state restores a teacher that describes the map's frames as the map has them.
    let mut t = gcnloc_teacher::create(spec).unwrap();
    t.restore(&rgb.teacher_state).unwrap();
    let mut files: Vec<_> = std::fs::read_dir(season)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let (w, h, px) = gcnloc_truth::dataset::read_rgb(&files[2]).unwrap();
    let mut d = vec![0f32; t.dim()];
    t.describe(&px, w, h, &mut d).unwrap();
    assert!(
        d.iter()
            .zip(db.descriptor(0).iter())
            .all(|(a, b)| (a - b).abs() < 1e-5),
        "{spec}: frame 2 is map image 0"
    );
    // Not fitted: a clear error, not a descriptor.
    let mut unfitted = gcnloc_teacher::create(spec).unwrap();
    let e = unfitted
        .describe(&px, w, h, &mut d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not fitted"), "{e}");
    // The service takes it.
    drop(teacher_ready("nvl", &map, &[]));
}

/// `gcnloc run` in `dir` of a filter entry (its name and its `args` as TOML list items), a
/// teacher on `map` and a source of the first `frames` frames of `season`; its output.
fn run_filter_against(
    dir: &std::path::Path,
    ns: &gcnloc_contract::topics::Namespace,
    (filter, args): (&str, &str),
    map: &std::path::Path,
    season: &std::path::Path,
    frames: usize,
) -> std::process::Output {
    let p = dir.join("p.toml");
    std::fs::write(
        &p,
        format!(
            "namespace = {:?}\n\n[[service]]\nname = {filter:?}\nargs = [{args}]\n\n[[service]]\nname = \"teacher\"\nargs = [\"--map\", {:?}]\n\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--end\", \"{frames}\"]\n",
            ns.as_str(),
            map.to_str().unwrap(),
            format!("nordland:{}", season.display()),
        ),
    )
    .unwrap();
    Proc::spawn(Command::new(bin("gcnloc")).args(["run", p.to_str().unwrap()]))
        .finish(std::time::Duration::from_secs(120))
}

/// Issue 13: the map records how its attribute images were made, and a pipeline whose
/// filters would make the live ones otherwise is refused before anything starts, with both
/// settings named (the teacher would otherwise compare edges of other thresholds, silently).
#[test]
fn a_pipeline_whose_filters_differ_from_the_maps_settings_is_refused_naming_both() {
    let summer = small_season("settings");
    let dir = temp_dir("settings");
    let map = dir.join("m.gcnloc");
    let run = Command::new(bin("gcnloc"))
        .args(["build-map", &format!("nordland:{}", summer.display())])
        .args(["--teacher", "thumbnail", "--attributes", "rgb,canny"])
        .args(["--canny-high", "150", "--out", map.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run.stderr));
    let bundle = MapBundle::read(&map).unwrap();
    assert_eq!(bundle.attribute_settings.canny.high, 150.0);
    assert_eq!(bundle.attribute_settings.canny.low, 100.0);
    let ns = unique_namespace("settings");
    let pipeline =
        |canny_args: &str| run_filter_against(&dir, &ns, ("canny", canny_args), &map, &summer, 60);
    // canny at its defaults (100/200) against a map made at 100/150; then an explicit 120.
    for args in ["", "\"--high\", \"150\", \"--low=120\""] {
        let out = pipeline(args);
        let e = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args}: {e}");
        assert!(e.contains("Canny 100/150"), "{args}: {e}");
        let live = if args.is_empty() {
            "Canny 100/200"
        } else {
            "Canny 120/150"
        };
        assert!(e.contains(live) && e.contains("canny"), "{args}: {e}");
        assert!(e.contains(map.to_str().unwrap()), "{args}: {e}");
        // Refused before anything started (no replay of 60 frames happened).
        assert!(!e.contains("replay finished"), "{e}");
    }
    // Issue 29, point 3: the map records the size its Canny images were made at (its frames',
    // by default); a canny told another size is refused naming both, and one told none is
    // started at the map's (whatever the camera's size).
    let mut pngs: Vec<_> = std::fs::read_dir(&summer)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    pngs.sort();
    let (w, h) = image::image_dimensions(&pngs[0]).unwrap();
    assert_eq!(
        bundle.attribute_settings.attribute_size,
        AttributeSize::At(w, h)
    );
    let out = pipeline("\"--high\", \"150\", \"--attribute-size\", \"32x16\"");
    let e = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(
        e.contains(&format!("at {w}x{h}")) && e.contains("at 32x16"),
        "{e}"
    );
    let out = pipeline("\"--high\", \"150\"");
    let e = text(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{e}");
    assert!(e.contains(&format!("(--attribute-size {w}x{h})")), "{e}");
    assert_no_shm_left(&ns);
}

/// The 60 winter frames' vectors all arrived, the 58 in the map's classes scored.
fn assert_all_60_arrived_58_scored(rank: &serde_json::Value, summary: &serde_json::Value) {
    let counts = ["received", "lost", "scored"].map(|k| rank[k].as_u64());
    assert_eq!(counts, [Some(60), Some(0), Some(58)], "{summary}");
}

/// Issue 14, point 1: any program runs under the launcher as a pipeline entry with `command`,
/// `inputs` and `outputs`. Here the program is gcnloc's own teacher binary started by path
/// under another name, so it reports no stats under the entry's name: the launcher takes it
/// as ready when its output has a publisher, counts it from what arrives, scores its
/// `rank/rgb`, and does not find it stalled.
#[test]
fn an_outside_program_runs_under_the_launcher() {
    let summer = small_season("outside");
    let winter = small_winter("outside");
    let dir = temp_dir("outside");
    let map = dir.join("m.gcnloc");
    build_map(&summer, "thumbnail", "rgb", &map);
    let ns = unique_namespace("outside");
    let (v, err) = run_pipeline(
        &dir,
        &format!(
            "namespace = {:?}\n\n[[service]]\nname = \"my-teacher\"\ncommand = [{:?}, \"--map\", {:?}]\ninputs = [\"frame/rgb\"]\noutputs = [\"rank/rgb\"]\n\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}]\n",
            ns.as_str(),
            bin("gcnloc-teacher").to_str().unwrap(),
            map.to_str().unwrap(),
            format!("nordland:{}", winter.display()),
            format!("nordland:{}", summer.display()),
        ),
        &["--stall-after", "2"],
    );
    assert!(!err.contains("stalled"), "{err}");
    let rank = summary_row(&v, "topics", "topic", "rank/rgb");
    assert_all_60_arrived_58_scored(rank, &v);
    assert!(rank["top1"].as_f64().is_some(), "{v}");
    let row = summary_row(&v, "services", "service", "my-teacher");
    // Counted from what arrived on its output: 60 vectors.
    assert_eq!(row["published"].as_u64(), Some(60), "{v}");
    assert_no_shm_left(&ns);
}

/// Issue 14, points 4 and 5: the Python client (clients/python, on the official iceoryx2
/// binding) runs an outside teacher written in Python under `gcnloc run`, with gcnloc's graph
/// and a student of its own after it (trained by `gcnloc train --paper --map-vectors` on the
/// Python teacher's vectors of the map's frames): its rank vectors are accepted (the map id
/// from `gcnloc map info`), its live top-1 and the student's are in the final table. The
/// Python environment is the one scripts/setup.sh makes (.venv).
#[test]
fn a_python_teacher_runs_under_the_launcher_with_the_student() {
    let python = venv_python();
    let summer = small_season("python");
    let winter = small_winter("python");
    let dir = temp_dir("python");
    let map = dir.join("m.gcnloc");
    build_map(&summer, "thumbnail", "rgb", &map);
    let s = format!("nordland:{}", summer.display());
    let m = map.to_str().unwrap();
    let script = repo().join("clients/python/examples/thumbnail_teacher.py");
    // The Python teacher's vectors of the map's frames, and the student trained on them.
    let vectors = dir.join("map-vectors.json");
    let out = Command::new(&python)
        .arg(&script)
        .args(["--map", m, "--gcnloc", bin("gcnloc").to_str().unwrap()])
        .args(["--map-vectors", vectors.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let train = |extra: &[&str]| {
        Command::new(bin("gcnloc"))
            .args(["train", &s, "--map", m, "--paper", "--no-cache"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = train(&["--map-vectors", vectors.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("the map's vectors from"),
        "{}",
        text(&out.stderr)
    );
    // Vectors of another map are refused, naming both ids.
    let wrong = dir.join("wrong.json");
    let body = std::fs::read_to_string(&vectors).unwrap();
    let id = map_info(&map)["map_id"].as_str().unwrap().to_string();
    std::fs::write(&wrong, body.replacen(&id, "00000000", 1)).unwrap();
    let err = refused_with(
        &train(&["--map-vectors", wrong.to_str().unwrap()]),
        "map 00000000",
    );
    assert!(err.contains(&id), "{err}");
    let ns = unique_namespace("python");
    let (v, _) = run_pipeline(
        &dir,
        &format!(
            "namespace = {:?}\n\n[[service]]\nname = \"py-teacher\"\ncommand = [{:?}, {:?}, \"--map\", {m:?}, \"--gcnloc\", {:?}]\ninputs = [\"frame/rgb\"]\noutputs = [\"rank/rgb\"]\n\n[[service]]\nname = \"graph\"\nargs = [\"--map\", {m:?}]\n\n[[service]]\nname = \"gcn\"\nargs = [\"--map\", {m:?}]\n\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {s:?}]\n",
            ns.as_str(),
            python.to_str().unwrap(),
            script.to_str().unwrap(),
            bin("gcnloc").to_str().unwrap(),
            format!("nordland:{}", winter.display()),
        ),
        &[],
    );
    let topic = |name: &str| summary_row(&v, "topics", "topic", name).clone();
    let rank = topic("rank/rgb");
    assert_all_60_arrived_58_scored(&rank, &v);
    // The Python teacher's thumbnails place frames: well above chance (1 in 3 classes).
    let teacher_top1 = rank["top1"].as_f64().unwrap();
    assert!(teacher_top1 > 0.4, "{v}");
    // The student answers every graph, none refused (same map id, same feature).
    let graphs = topic("graph");
    let answers = topic("localization");
    assert!(graphs["received"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(answers["received"], graphs["received"], "{v}");
    assert!(answers["top1"].as_f64().is_some(), "{v}");
    let graph_row = summary_row(&v, "services", "service", "graph");
    assert_eq!(graph_row["skipped"].as_u64(), Some(0), "{v}");
    assert_no_shm_left(&ns);
}

/// Issue 29, points 3 and 4: a segment entry not told its working size runs at its map's
/// (a map built with `--segment-size 256x128`, the size that keeps up with a 16 Hz camera),
/// and at the map's frame size; one told another working size is refused naming both.
#[test]
fn a_segment_entry_follows_its_maps_working_size_and_frame_size() {
    let summer = small_season("segsize");
    let dir = temp_dir("segsize");
    let map = dir.join("m.gcnloc");
    let run = Command::new(bin("gcnloc"))
        .args(["build-map", &format!("nordland:{}", summer.display())])
        .args(["--teacher", "thumbnail", "--attributes", "rgb,segment"])
        .args(["--segment-size", "256x128", "--out", map.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert_eq!(
        MapBundle::read(&map)
            .unwrap()
            .attribute_settings
            .segment_size,
        "256x128"
    );
    let ns = unique_namespace("segsize");
    let pipeline = |args: &str| run_filter_against(&dir, &ns, ("segment", args), &map, &summer, 8);
    let out = pipeline("\"--size\", \"512x256\"");
    let e = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(
        e.contains("segment size 256x128") && e.contains("segment size 512x256"),
        "{e}"
    );
    let out = pipeline("\"--threads\", \"1\"");
    let e = text(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{e}");
    assert!(
        e.contains("segment makes its images as the map's were made (--size 256x128)"),
        "{e}"
    );
    assert!(e.contains("(--attribute-size 64x32)"), "{e}");
    assert_no_shm_left(&ns);
}

/// The learned teachers in models/ (scripts/train_teacher.py) through gcnloc's `onnx:`
/// teacher (OpenCV's dnn) give, for the bundled frame their provenance names, the
/// descriptor that the `onnx` package's reference evaluator computed from the same file when
/// it was trained; each file is the one its provenance's SHA-256 names, listed in
/// models/SHA256SUMS, and at most 5 MB.
#[test]
fn the_learned_teachers_describe_as_the_onnx_reference_evaluator_does() {
    let models = repo().join("models");
    let read =
        |p: &std::path::Path| std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let sums = String::from_utf8(read(&models.join("SHA256SUMS"))).expect("SHA256SUMS: UTF-8");
    let mut checked = 0;
    for k in ["", "-fold0", "-fold1", "-fold2", "-fold3"] {
        let model = models.join(format!("nordland-cnn{k}.onnx"));
        let provenance = std::path::PathBuf::from(format!("{}.json", model.display()));
        let meta: serde_json::Value = serde_json::from_slice(&read(&provenance))
            .unwrap_or_else(|e| panic!("{}: {e}", provenance.display()));
        // A field of the provenance, named with the file when it is missing.
        let field = |v: &serde_json::Value, key: &str| -> serde_json::Value {
            v.get(key)
                .cloned()
                .unwrap_or_else(|| panic!("{}: no {key:?}", provenance.display()))
        };
        let bytes = read(&model);
        assert!(
            bytes.len() <= 5_000_000,
            "{}: {} bytes",
            model.display(),
            bytes.len()
        );
        let sha = field(&meta, "sha256");
        let line = format!("{}  nordland-cnn{k}.onnx", sha.as_str().unwrap_or_default());
        assert!(sums.lines().any(|l| l == line), "SHA256SUMS lacks {line:?}");
        let reference = field(&meta, "reference");
        let frame = repo().join(field(&reference, "frame").as_str().unwrap_or_default());
        let want: Vec<f32> = field(&reference, "descriptor")
            .as_array()
            .unwrap_or_else(|| panic!("{}: reference.descriptor is no list", provenance.display()))
            .iter()
            .map(|v| v.as_f64().expect("reference.descriptor: numbers") as f32)
            .collect();
        let (w, h, rgb) = gcnloc_truth::dataset::read_rgb(&frame)
            .unwrap_or_else(|e| panic!("{}: {e}", frame.display()));
        assert_eq!((w, h), (64, 32), "{}", frame.display());
        let spec = format!("onnx:{},size=64x32", model.display());
        let mut teacher = gcnloc_teacher::create(&spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
        assert_eq!(teacher.dim(), want.len(), "{spec}");
        let mut got = vec![0f32; teacher.dim()];
        teacher
            .describe(&rgb, w, h, &mut got)
            .unwrap_or_else(|e| panic!("{spec} on {}: {e}", frame.display()));
        let scale = want.iter().fold(0f32, |m, v| m.max(v.abs()));
        let worst = got
            .iter()
            .zip(&want)
            .map(|(g, w)| (g - w).abs())
            .fold(0f32, f32::max);
        assert!(scale > 0.0, "{spec}: a zero reference");
        assert!(
            worst <= 1e-4 * scale,
            "{spec}: off by {worst} (largest value {scale})"
        );
        checked += 1;
    }
    assert_eq!(checked, 5);
}

/// A map built with an `onnx:` teacher records the spec it was built with, the model's file
/// as an absolute path: `gcnloc train` on it needs no `--teacher` while the model is there.
/// Once the model moved, its id names the file but not where it is: train says to give the
/// spec (--teacher), refuses a spec of another teacher naming both, and with the map's own
/// spec at the model's new place trains the default student into it.
#[test]
fn train_takes_the_onnx_spec_a_map_was_built_with() {
    let summer = first_60("summer", "train-onnx");
    let s = format!("nordland:{}", summer.display());
    let dir = temp_dir("train-onnx");
    let map = dir.join("cnn.gcnloc");
    let model = dir.join("nordland-cnn.onnx");
    std::fs::copy(repo().join("models/nordland-cnn.onnx"), &model).unwrap();
    let spec_at = |model: &Path| format!("onnx:{},size=64x32,l2", model.display());
    let spec = spec_at(&model);
    let m = map.to_str().unwrap();
    gcnloc(&[
        "build-map",
        &s,
        "--teacher",
        &spec,
        "--attributes",
        "rgb,canny",
        "--out",
        m,
    ]);
    let train = |extra: &[&str]| {
        Command::new(bin("gcnloc"))
            .args(["train", &s, "--map", m, "--no-cache"])
            .args(extra)
            .output()
            .unwrap()
    };
    let remembered = train(&[]);
    assert!(remembered.status.success(), "{}", text(&remembered.stderr));
    let moved = dir.join("moved");
    std::fs::create_dir_all(&moved).unwrap();
    std::fs::rename(&model, moved.join("nordland-cnn.onnx")).unwrap();
    let spec = spec_at(&moved.join("nordland-cnn.onnx"));
    let bare = train(&[]);
    assert!(!bare.status.success());
    assert!(
        text(&bare.stderr).contains("--teacher onnx:"),
        "{}",
        text(&bare.stderr)
    );
    let other = train(&["--teacher", "hog"]);
    assert!(!other.status.success());
    let says = text(&other.stderr);
    assert!(
        says.contains("nordland-cnn.onnx") && says.contains("hog"),
        "{says}"
    );
    let right = train(&["--teacher", &spec]);
    assert!(right.status.success(), "{}", text(&right.stderr));
    assert!(map_info(&map)["student"].is_object(), "{}", map_info(&map));
}

/// docs/teachers.md's example of the learned teacher, its own text: a map of the bundled
/// summer frames built with it, the default student trained into it (given the spec), and
/// the teacher service started on it with the spec, until it says it is ready.
#[test]
fn the_learned_teachers_example_in_the_docs_runs() {
    let block = doc_block("docs/teachers.md", "sh", "nordland-cnn.onnx");
    let lines: Vec<&str> = block.lines().filter(|l| !l.trim().is_empty()).collect();
    let (service, offline): (Vec<&str>, Vec<&str>) =
        lines.iter().partition(|l| l.starts_with("gcnloc-teacher "));
    assert_eq!(service.len(), 1, "{block}");
    assert!(
        offline.iter().any(|l| l.starts_with("gcnloc train ")),
        "{block}"
    );
    let dir = temp_dir("learned-doc");
    for link in ["data", "models"] {
        std::os::unix::fs::symlink(repo().join(link), dir.join(link)).unwrap();
    }
    // The test's own descriptor cache, not the user's.
    let ran = doc_script(&offline.join("\n"), &dir)
        .env("XDG_CACHE_HOME", dir.join("cache"))
        .output()
        .unwrap();
    assert!(ran.status.success(), "{block}\n{}", text(&ran.stderr));
    let map = dir.join("summer-cnn.gcnloc");
    assert!(map_info(&map)["student"].is_object());
    let ns = unique_namespace("learneddoc");
    let watch = StatsWatch::open(&ns);
    let assign: Vec<&str> = offline
        .iter()
        .copied()
        .filter(|l| l.starts_with("T="))
        .collect();
    let start = format!(
        "{}\nexec {} --namespace {}",
        assign.join("\n"),
        service[0],
        ns.as_str()
    );
    let _svc = Proc::spawn(&mut doc_script(&start, &dir));
    watch.wait_for("teacher ready", std::time::Duration::from_secs(60), |m| {
        m.service_name() == "teacher"
    });
}
