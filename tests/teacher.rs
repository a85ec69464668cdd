//! The teacher's offline path: `gcnloc build-map` on bundled Nordland frames, the bundle it
//! writes, and the teacher's ranking of map images against that map.

use gcnloc_shared::messages::Attribute;
use gcnloc_teacher::database::Exclude;
use gcnloc_teacher::map::MapBundle;
use gcnloc_teacher::ranking::ranks;
use gcnloc_tests::*;
use std::process::Command;

/// The first 60 summer frames, in a Nordland folder of their own (routes 18..77: runs 0..3,
/// run 0 has 2 frames and is dropped, runs 1 and 2 have 20, run 3 has 18).
fn small_season() -> std::path::PathBuf {
    let dir = temp_dir("season");
    let mut files: Vec<_> = std::fs::read_dir(nordland("summer"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in &files[..60] {
        std::fs::copy(f, dir.join(f.file_name().unwrap())).unwrap();
    }
    dir
}

#[test]
fn build_map_writes_a_bundle_whose_map_images_rank_their_own_class_first() {
    let season = small_season();
    let out = temp_dir("bundle").join("map.gcnloc");
    for teacher in ["thumbnail", "hog"] {
        let run = Command::new(bin("gcnloc"))
            .args(["build-map", &format!("nordland:{}", season.display())])
            .args([
                "--teacher",
                teacher,
                "--attributes",
                "rgb,canny",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", text(&run.stderr));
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
            let db = bundle.database(attribute).unwrap();
            for (j, f) in bundle.frames.iter().enumerate() {
                let d = db.class_distances(db.descriptor(j), Exclude::None).unwrap();
                assert_eq!(
                    ranks(&d)[f.class as usize],
                    0,
                    "{teacher} {attribute:?} frame {j}"
                );
            }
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

#[test]
fn build_map_refuses_unknown_teachers_and_attributes() {
    let season = small_season();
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
}
