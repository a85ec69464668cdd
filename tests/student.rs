//! The students end to end: build-map + train on 60 summer frames (the default student, and
//! the paper's GCN with --paper), then the whole pipeline (source, canny, segment, teacher,
//! graph, gcn as processes) on 60 winter frames, against the offline path; the bundle's
//! student round trip; a bundle the gcn service must refuse.

use gcnloc_contract::graph::{GraphKind, Localization, NodeFeature, SceneGraph, SelfFeatures};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use gcnloc_contract::topics::Topic;
use gcnloc_gcn::model::{Config, Params};
use gcnloc_gcn::student::{Classifier, GraphSpec, StoredStudent, Student};
use gcnloc_tests::*;
use gcnloc_transport::transport::{FrameInput, Wake};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Builds the map of `summer` (`build_extra`: build-map options) and trains the student on
/// it (`extra`: train options), scoring it on `winter`; the offline predictions go to
/// `predictions`. Returns what train printed.
fn build_and_train(
    summer: &Path,
    winter: &Path,
    map: &Path,
    predictions: &Path,
    build_extra: &[&str],
    extra: &[&str],
) -> String {
    let s = format!("nordland:{}", summer.display());
    let w = format!("nordland:{}", winter.display());
    let m = map.to_str().unwrap();
    let mut build = vec!["build-map", &s, "--out", m];
    build.extend(build_extra);
    gcnloc(&build);
    let p = predictions.to_str().unwrap();
    let mut args = vec!["train", &s, "--map", m, "--query", &w, "--predictions", p];
    args.push("--no-cache");
    args.extend(extra);
    text(&gcnloc(&args).stdout)
}

/// A summer-60 map with a student trained on it (`extra`: train options), and the winter-60
/// folder; the offline predictions for winter are written to `predictions`; returns what
/// train printed too.
fn trained_map(
    tag: &str,
    predictions: &Path,
    extra: &[&str],
) -> (PathBuf, PathBuf, PathBuf, String) {
    let summer = first_60("summer", tag);
    let winter = first_60("winter", tag);
    let map = temp_dir(tag).join("map.gcnloc");
    let printed = build_and_train(&summer, &winter, &map, predictions, &[], extra);
    (summer, winter, map, printed)
}

/// The localize pipeline of the tests: canny, segment, teacher, graph, gcn and the source
/// replaying winter against the summer map.
fn localize_pipeline(dir: &Path, ns: &str, map: &Path, summer: &Path, winter: &Path) -> PathBuf {
    let pipeline = dir.join("localize.toml");
    let m = map.to_str().unwrap();
    std::fs::write(
        &pipeline,
        format!(
            "namespace = {ns:?}\n\
             [[service]]\nname = \"canny\"\n\
             [[service]]\nname = \"segment\"\nargs = [\"--threads\", \"2\"]\n\
             [[service]]\nname = \"teacher\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"graph\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"gcn\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}]\n",
            format!("nordland:{}", winter.display()),
            format!("nordland:{}", summer.display()),
        ),
    )
    .unwrap();
    pipeline
}

/// The launcher's `localization` row: every scored sequence arrived and its live top-1 is
/// `correct` of 31.
fn check_live_row(v: &serde_json::Value, correct: usize) {
    let loc = v["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["topic"] == "localization")
        .unwrap_or_else(|| panic!("no localization row: {v}"));
    assert_eq!(loc["scored"].as_u64(), Some(31), "{loc}");
    assert_eq!(loc["lost"].as_u64(), Some(0), "{loc}");
    let top1 = loc["top1"].as_f64().unwrap();
    assert!(
        (top1 - correct as f64 / 31.0).abs() < 1e-9,
        "{top1} vs {correct}/31"
    );
}

#[test]
fn live_default_student_equals_the_offline_student_row() {
    let dir = temp_dir("student-default");
    let predictions = dir.join("offline.json");
    let (summer, winter, map, printed) = trained_map("student-default", &predictions, &[]);
    let bundle = MapBundle::read(&map).unwrap();
    let bundled = bundle.student.as_ref().unwrap();
    let stored = StoredStudent::from_bundled(bundled).unwrap();
    let StoredStudent::Aligned(student) = stored else {
        panic!("the default student is not the aligned one: {stored:?}")
    };
    assert_eq!(student.spec.attributes, [Attribute::Rgb, Attribute::Canny]);
    assert_eq!(bundled.images_per_node, student.spec.top_k);
    assert!(student.trained_sequences > 0 && !student.epochs.is_empty());
    // `gcnloc map info` shows the abstention threshold the live student uses, in full in the
    // JSON and to six decimals for people (issue 26: 0.999973 and 0.999969 both printed as
    // 1.000).
    let info = gcnloc(&["map", "info", map.to_str().unwrap(), "--json"]);
    let info = parse_json("gcnloc map info --json", &info.stdout);
    let shown = info["student"]["calibration"]["abstain_below"]
        .as_f64()
        .unwrap();
    assert_eq!(shown as f32, student.calibration.abstain_below, "{info}");
    let text = gcnloc(&["map", "info", map.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&text.stdout).into_owned();
    assert!(
        text.contains(&format!(
            "abstains below {:.6}",
            student.calibration.abstain_below
        )),
        "{text}"
    );
    // What train printed as the student's top-1 is what the predictions file says.
    let line = printed
        .lines()
        .find(|l| l.starts_with("student "))
        .unwrap_or_else(|| panic!("{printed}"));
    let printed_top1: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(printed.contains("aligned-rr/"), "{printed}");

    let ns = unique_namespace("student-default");
    let pipeline = localize_pipeline(&dir, ns.as_str(), &map, &summer, &winter);
    let (live, v) = run_collecting(&ns, &pipeline, &dir.join("summary.json"));
    let (correct, n) = compare(&predictions, &live);
    assert_eq!(n, 31);
    assert!(
        (printed_top1 - correct as f64 / 31.0).abs() < 0.0006,
        "train printed {printed_top1}, live {correct}/31"
    );
    check_live_row(&v, correct);
    // Graph ids have gaps by design (a graph per frame that ends a sequence): the gcn
    // service counts none of them as dropped.
    let gcn = v["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["service"] == "gcn")
        .unwrap();
    assert_eq!(gcn["dropped"].as_u64(), Some(0), "{gcn}");
    // The launcher's table counts every "I don't know" the student said (`compare` checked
    // them against the offline answers frame by frame).
    let unknown = live.values().filter(|l| l.unknown).count() as u64;
    let loc = v["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["topic"] == "localization")
        .unwrap();
    assert_eq!(loc["abstained"].as_u64(), Some(unknown), "{loc}");
    // And the `student` row of `gcnloc eval` on the same frames (its own training, the same
    // defaults and seed) is that top-1 too.
    let json = dir.join("eval.json");
    gcnloc(&[
        "eval",
        "--dataset",
        &format!("nordland:{}", summer.display()),
        "--query",
        &format!("nordland:{}", winter.display()),
        "--no-depth",
        "--no-ablations",
        "--no-cache",
        "--json",
        json.to_str().unwrap(),
    ]);
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let row = e["results"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["method"] == "student")
        .unwrap_or_else(|| panic!("no student row: {e}"));
    assert_eq!(row["n"].as_u64(), Some(31), "{row}");
    let eval_top1 = row["top1"].as_f64().unwrap();
    assert!(
        (eval_top1 - correct as f64 / 31.0).abs() < 1e-9,
        "eval's student row {eval_top1}, live {correct}/31"
    );
    // Every row carries its confidence measures; the student its abstentions.
    for r in e["results"].as_array().unwrap() {
        for k in ["ap", "recall_at_p99", "recall_at_p100", "ece"] {
            let x = r[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {r}"));
            assert!((0.0..=1.0).contains(&x), "{k} {x}: {r}");
        }
    }
    let abstention = &row["abstention"];
    assert_eq!(
        (abstention["seen"].as_u64().unwrap() + abstention["unseen"].as_u64().unwrap()),
        31,
        "{row}"
    );
    // The teacher published the node lists, the graph service read them.
    let images = v["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["topic"] == "images/rgb")
        .unwrap_or_else(|| panic!("no images/rgb row: {v}"));
    assert_eq!(images["lost"].as_u64(), Some(0), "{images}");
}

#[test]
fn live_pipeline_and_offline_path_give_the_same_predictions() {
    let dir = temp_dir("student-live");
    let predictions = dir.join("offline.json");
    let (summer, winter, map, printed) = trained_map("student-live", &predictions, &["--paper"]);
    assert!(
        printed.contains("gcn-mvil") && printed.contains("teacher-vote/"),
        "{printed}"
    );
    let bundle = MapBundle::read(&map).unwrap();
    assert_eq!(bundle.student.as_ref().unwrap().images_per_node, 0);
    let gcn =
        |b: &MapBundle| match StoredStudent::from_bundled(b.student.as_ref().unwrap()).unwrap() {
            StoredStudent::Gcn(s) => s,
            other => panic!("--paper wrote {other:?}"),
        };
    let student = gcn(&bundle);
    assert_eq!(student.config.classes, 3);
    assert_eq!(student.graph.nodes(), 30);
    assert_eq!(student.epochs.len(), 5);

    let ns = unique_namespace("student");
    let pipeline = localize_pipeline(&dir, ns.as_str(), &map, &summer, &winter);
    let (live, v) = run_collecting(&ns, &pipeline, &dir.join("summary.json"));
    // 60 winter frames: runs of 18 (frames 2..19), 20, 20 → 9 + 11 + 11 sequences of W = 10.
    let (correct, n) = compare(&predictions, &live);
    assert_eq!(n, 31);
    // The launcher's live accuracy is the same: the two sequences starting in the dropped
    // first run (no class) are published but not scored.
    check_live_row(&v, correct);

    // Save → load of the bundle: bit-identical predictions.
    let copy = dir.join("copy.gcnloc");
    bundle.write(&copy).unwrap();
    let again = MapBundle::read(&copy).unwrap();
    let a = Classifier::new(student).unwrap();
    let b = Classifier::new(gcn(&again)).unwrap();
    let graphs: Vec<SceneGraph> = (0..8)
        .map(|i| SceneGraph {
            nodes: 30,
            dim: 3,
            features: (0..90)
                .map(|k| 1.0 / ((k * 7 + i) % 3 + 1) as f32)
                .collect(),
            edges: a.student.graph.edges(),
            label: None,
        })
        .collect();
    let refs: Vec<&SceneGraph> = graphs.iter().collect();
    let (pa, pb) = (a.classify(&refs).unwrap(), b.classify(&refs).unwrap());
    for (x, y) in pa.iter().zip(&pb) {
        assert_eq!(x.class, y.class);
        assert_eq!(x.probability.to_bits(), y.probability.to_bits());
    }
}

/// Runs `pipeline` under the launcher while the test reads `localization` itself
/// (subscribed before anything starts); returns the localizations by last frame id and the
/// launcher's summary.
fn run_collecting(
    ns: &gcnloc_contract::topics::Namespace,
    pipeline: &Path,
    summary: &Path,
) -> (HashMap<u64, Localization>, serde_json::Value) {
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let reader = {
        let (ns, stop) = (ns.clone(), stop.clone());
        std::thread::spawn(move || {
            let node = test_node("test-localization", &ns);
            let mut input = FrameInput::open(&node, &ns, Topic::Localization, Wake::Park).unwrap();
            ready_tx.send(()).unwrap();
            let mut got: HashMap<u64, Localization> = HashMap::new();
            while !stop.load(Ordering::Relaxed) {
                if let Some(f) = input.next(Duration::from_millis(50)).unwrap() {
                    let loc = Localization::read(f.payload()).unwrap();
                    assert!(
                        got.insert(loc.last_frame_id, loc).is_none(),
                        "one per graph"
                    );
                }
            }
            got
        })
    };
    ready_rx.recv().unwrap();
    let out = Proc::spawn(Command::new(bin("gcnloc")).args([
        "run",
        pipeline.to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ]))
    .finish(Duration::from_secs(180));
    std::thread::sleep(Duration::from_millis(200));
    stop.store(true, Ordering::Relaxed);
    let live = reader.join().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v = serde_json::from_str(&std::fs::read_to_string(summary).unwrap()).unwrap();
    (live, v)
}

/// Every offline prediction (`gcnloc train --predictions`) has a live localization at its
/// frame with the same class and probability; returns how many were right.
fn compare(offline: &Path, live: &HashMap<u64, Localization>) -> (usize, usize) {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(offline).unwrap()).unwrap();
    let rows = v.as_array().unwrap();
    let mut correct = 0;
    for r in rows {
        let last = r["last_frame"].as_u64().unwrap();
        let loc = live
            .get(&last)
            .unwrap_or_else(|| panic!("no live localization at frame {last}"));
        assert_eq!(
            loc.class as u64,
            r["class"].as_u64().unwrap(),
            "frame {last}"
        );
        let p = r["probability"].as_f64().unwrap();
        assert!(
            (loc.probability as f64 - p).abs() < 1e-6,
            "frame {last}: live {} offline {p}",
            loc.probability
        );
        assert!(
            loc.stamps_ns.windows(2).all(|s| s[0] <= s[1]),
            "{:?}",
            loc.stamps_ns
        );
        assert_eq!(
            Some(loc.unknown),
            r["unknown"].as_bool(),
            "frame {last}: the live \"I don't know\" is the offline one"
        );
        correct += (r["truth"].as_u64() == Some(loc.class as u64)) as usize;
    }
    (correct, rows.len())
}

#[test]
fn live_svsl_graphs_equal_the_offline_ones() {
    let dir = temp_dir("student-svsl");
    let summer = first_60("summer", "student-svsl");
    let winter = first_60("winter", "student-svsl");
    let map = dir.join("map.gcnloc");
    let (s, w) = (
        format!("nordland:{}", summer.display()),
        format!("nordland:{}", winter.display()),
    );
    gcnloc(&[
        "build-map",
        &s,
        "--attributes",
        "rgb",
        "--out",
        map.to_str().unwrap(),
    ]);
    let predictions = dir.join("offline.json");
    gcnloc(&[
        "train",
        &s,
        "--map",
        map.to_str().unwrap(),
        "--paper",
        "--no-cache",
        "--kind",
        "svsl",
        "--query",
        &w,
        "--predictions",
        predictions.to_str().unwrap(),
    ]);
    let ns = unique_namespace("svsl");
    let m = map.to_str().unwrap();
    let pipeline = dir.join("svsl.toml");
    std::fs::write(
        &pipeline,
        format!(
            "namespace = {:?}\n\
             [[service]]\nname = \"teacher\"\nargs = [\"--map\", {m:?}, \"--boxes\"]\n\
             [[service]]\nname = \"graph\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"gcn\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"source\"\nargs = [\"--dataset\", {w:?}, \"--map\", {s:?}]\n",
            ns.as_str()
        ),
    )
    .unwrap();
    let (live, summary) = run_collecting(&ns, &pipeline, &dir.join("summary.json"));
    // One SVSL graph per frame, all 60.
    assert_eq!(live.len(), 60, "{summary}");
    let (_, n) = compare(&predictions, &live);
    assert_eq!(n, 31);
}

#[test]
fn gcn_service_refuses_a_student_of_another_class_count() {
    let summer = first_60("summer", "student-bad");
    let map = temp_dir("student-bad").join("map.gcnloc");
    gcnloc(&[
        "build-map",
        &format!("nordland:{}", summer.display()),
        "--attributes",
        "rgb",
        "--out",
        map.to_str().unwrap(),
    ]);
    let mut bundle = MapBundle::read(&map).unwrap();
    assert_eq!(bundle.classes.len(), 3);
    // Training on a dataset that is not the map's: a clear error naming both.
    let part = temp_dir("student-bad-part");
    let mut files: Vec<_> = std::fs::read_dir(&summer)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in &files[..30] {
        std::fs::copy(f, part.join(f.file_name().unwrap())).unwrap();
    }
    let out = Command::new(bin("gcnloc"))
        .args(["train", &format!("nordland:{}", part.display())])
        .args(["--student-attributes", "rgb", "--no-cache"])
        .args(["--map", map.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = text(&out.stderr);
    assert!(
        e.contains("has no frame") && e.contains(part.to_str().unwrap()),
        "{e}"
    );
    // No student yet: refused.
    let ns = unique_namespace("gcnbad");
    let run = |m: &Path| {
        Command::new(bin("gcnloc-gcn"))
            .args(["--namespace", ns.as_str(), "--map", m.to_str().unwrap()])
            .output()
            .unwrap()
    };
    let out = run(&map);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("no trained student"),
        "{}",
        text(&out.stderr)
    );
    // A student of 5 classes in a bundle of 3.
    let cfg = Config {
        input: 5,
        hidden: 4,
        classes: 5,
        self_loops: true,
        bias: false,
        normalise: false,
    };
    let spec = GraphSpec {
        kind: GraphKind::Mvil,
        attributes: vec![Attribute::Rgb],
        window: 10,
        spacing_m: 2.0,
        feature: NodeFeature::ReciprocalRank,
        self_features: SelfFeatures::Kept,
    };
    let student = Student::new(cfg, spec, &Params::init(&cfg, 1), vec![], None, 0);
    bundle.student = Some(StoredStudent::Gcn(student).to_bundled().unwrap());
    bundle.write(&map).unwrap();
    let out = run(&map);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let e = text(&out.stderr);
    assert!(e.contains("answers 5 classes, the map has 3"), "{e}");
    assert!(e.contains(map.to_str().unwrap()), "{e}");
    // A corrupt student is refused too, naming the file.
    if let Some(s) = bundle.student.as_mut() {
        s.model = vec![1, 2, 3];
    }
    bundle.write(&map).unwrap();
    let out = run(&map);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains(map.to_str().unwrap()));
}

/// Issue 15: a map with part of the route removed. The default student, calibrated on the
/// map alone, says "I don't know" for the queries of the removed places far more often than
/// for the others: at least 80 % of them, and at least twice its rate on places the map has
/// (measured when this test was written: 100 % against 21 %).
#[test]
fn places_removed_from_the_map_are_answered_i_dont_know() {
    let tag = "unseen";
    let (map_dir, query_dir) = (
        temp_dir(&format!("{tag}-map")),
        temp_dir(&format!("{tag}-query")),
    );
    for (season, dir, keep) in [
        (
            "summer",
            &map_dir,
            (|i: usize| !(80..140).contains(&i)) as fn(usize) -> bool,
        ),
        ("winter", &query_dir, |_| true),
    ] {
        let mut files: Vec<_> = std::fs::read_dir(nordland(season))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        for (_, f) in files[..200].iter().enumerate().filter(|(i, _)| keep(*i)) {
            std::fs::copy(f, dir.join(f.file_name().unwrap())).unwrap();
        }
    }
    let map = temp_dir(tag).join("map.gcnloc");
    let predictions = temp_dir(&format!("{tag}-out")).join("predictions.json");
    let printed = build_and_train(
        &map_dir,
        &query_dir,
        &map,
        &predictions,
        &["--attributes", "rgb,canny"],
        &[],
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&predictions).unwrap()).unwrap();
    let (mut seen, mut seen_out, mut unseen, mut unseen_out) = (0, 0, 0, 0);
    for r in v.as_array().unwrap() {
        let out = r["unknown"]
            .as_bool()
            .expect("an unknown flag per prediction") as usize;
        if r["truth"].is_null() {
            (unseen, unseen_out) = (unseen + 1, unseen_out + out);
        } else {
            (seen, seen_out) = (seen + 1, seen_out + out);
        }
    }
    assert!(
        unseen >= 10 && seen >= 30,
        "{seen} seen, {unseen} unseen:\n{printed}"
    );
    let (rate_seen, rate_unseen) = (
        seen_out as f64 / seen as f64,
        unseen_out as f64 / unseen as f64,
    );
    assert!(
        rate_unseen >= 0.8 && rate_unseen >= 2.0 * rate_seen,
        "abstained on {unseen_out}/{unseen} unseen and {seen_out}/{seen} seen queries:\n{printed}"
    );
    assert!(printed.contains("student abstains below"), "{printed}");
}

/// Issue 42, points 1 to 3: a map of two teachers (`build-map --teacher hog --teacher
/// onnx:…`) holds each teacher's descriptors bit for bit as the map of that teacher alone
/// does, and `map info` lists both; `train` trains on it the default student of both
/// teachers' nearest images, whose top-1 on the winter frames is `gcnloc eval`'s for the
/// entry `hog&onnx:…` (one procedure); and the live pipeline (source, canny, the teacher
/// ranking with both on `images/<attribute>` and `images/<attribute>@2`, graph, gcn) gives
/// the offline student's answer for every sequence, class and probability.
#[test]
fn a_map_of_two_teachers_holds_each_ones_map_and_trains_the_students_eval_scores() {
    let dir = temp_dir("two-teachers");
    let (summer, winter) = (first_60("summer", "two"), first_60("winter", "two"));
    let (s, w) = (
        format!("nordland:{}", summer.display()),
        format!("nordland:{}", winter.display()),
    );
    let cnn = format!(
        "onnx:{},size=64x32,l2",
        repo().join("models/nordland-cnn.onnx").display()
    );
    let build = |out: &Path, teachers: &[&str]| {
        let mut args = vec!["build-map", &s, "--attributes", "rgb,canny", "--no-cache"];
        for t in teachers {
            args.extend(["--teacher", t]);
        }
        args.extend(["--out", out.to_str().unwrap()]);
        gcnloc(&args);
        MapBundle::read(out).unwrap()
    };
    let two_file = dir.join("two.gcnloc");
    let two = build(&two_file, &["hog", &cnn]);
    let hog = build(&dir.join("hog.gcnloc"), &["hog"]);
    let alone = build(&dir.join("cnn.gcnloc"), &[&cnn]);
    assert_eq!(
        two.teachers(),
        [hog.teacher.as_str(), alone.teacher.as_str()]
    );
    for (i, one) in [&hog, &alone].into_iter().enumerate() {
        let mine = two.of_teacher(i).unwrap();
        assert_eq!(mine.attributes, one.attributes, "teacher {}", one.teacher);
        assert_eq!(mine.map_id(), one.map_id());
    }
    let info = gcnloc(&["map", "info", two_file.to_str().unwrap(), "--json"]);
    let info = parse_json("gcnloc map info --json", &info.stdout);
    assert_eq!(info["teacher"], hog.teacher.as_str(), "{info}");
    assert_eq!(
        info["more_teachers"][0]["teacher"],
        alone.teacher.as_str(),
        "{info}"
    );
    assert_eq!(
        info["more_teachers"][0]["attributes"][1]["attribute"],
        "canny"
    );
    // The student of both, trained and scored on the winter frames.
    let m = two_file.to_str().unwrap();
    let predictions = dir.join("offline.json");
    let trained = gcnloc(&[
        "train",
        &s,
        "--map",
        m,
        "--teacher",
        &cnn,
        "--query",
        &w,
        "--no-cache",
        "--predictions",
        predictions.to_str().unwrap(),
    ]);
    let printed = text(&trained.stdout);
    let top1 = |line_start: &str| -> f64 {
        let line = printed
            .lines()
            .find(|l| l.starts_with(line_start))
            .unwrap_or_else(|| panic!("no {line_start:?} in {printed}"));
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    };
    let student_top1 = top1("student ");
    let summed = format!("aligned-rr/{}&{}", hog.teacher, alone.teacher);
    let summed_top1 = top1(&summed);
    let bundle = MapBundle::read(&two_file).unwrap();
    let bundled = bundle.student.as_ref().unwrap();
    assert_eq!(bundled.teachers, 2);
    let StoredStudent::Aligned(student) = StoredStudent::from_bundled(bundled).unwrap() else {
        panic!("not the default student")
    };
    assert_eq!(
        (student.spec.teachers, student.spec.slots()),
        (2, 4),
        "{:?}",
        student.spec
    );
    // eval's entry of the two teachers together: the same student, the same top-1s.
    let json = dir.join("eval.json");
    gcnloc(&[
        "eval",
        "--dataset",
        &s,
        "--query",
        &w,
        "--no-depth",
        "--no-ablations",
        "--no-cache",
        "--teachers",
        &format!("hog&{cnn}"),
        "--json",
        json.to_str().unwrap(),
    ]);
    let rows = read_json(&json);
    let row = |method: &str| -> f64 {
        array(&rows, "results")
            .iter()
            .find(|r| str_of(r, "method").starts_with(method))
            .unwrap_or_else(|| panic!("no {method} row: {rows}"))["top1"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(array(&rows, "results").len(), 2, "{rows}");
    assert!(
        (row("student") - student_top1).abs() < 5e-4,
        "{printed}\n{rows}"
    );
    assert!(
        (row("aligned-rr/") - summed_top1).abs() < 5e-4,
        "{printed}\n{rows}"
    );
    // Live: every offline answer, the same class and probability. The teacher service is
    // not given the CNN's spec: the map has the one it was built with.
    let ns = unique_namespace("twolive");
    let pipeline = dir.join("two.toml");
    std::fs::write(
        &pipeline,
        format!(
            "namespace = {:?}\n\
             [[service]]\nname = \"canny\"\n\
             [[service]]\nname = \"teacher\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"graph\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"gcn\"\nargs = [\"--map\", {m:?}]\n\
             [[service]]\nname = \"source\"\nargs = [\"--dataset\", {w:?}, \"--map\", {s:?}]\n",
            ns.as_str()
        ),
    )
    .unwrap();
    let checked = gcnloc(&["pipeline", "check", pipeline.to_str().unwrap(), "--json"]);
    let checked = text(&checked.stdout);
    assert!(
        checked.contains("images/rgb@2") && checked.contains("images/canny@2"),
        "{checked}"
    );
    let dot = gcnloc(&["pipeline", "check", pipeline.to_str().unwrap(), "--dot"]);
    assert!(
        text(&dot.stdout).contains("images/rgb@2"),
        "{}",
        text(&dot.stdout)
    );
    let (live, v) = run_collecting(&ns, &pipeline, &dir.join("summary.json"));
    let (correct, n) = compare(&predictions, &live);
    assert_eq!(n, 31);
    check_live_row(&v, correct);
    assert!(
        (correct as f64 / 31.0 - student_top1).abs() < 5e-4,
        "{correct}/31, {printed}"
    );
}

/// docs/teachers.md's "Two teachers in one map", its own text, in a tree laid out like the
/// repository (`models`, and `data/nordland/{summer,winter}` the first 60 frames of each, so
/// the block runs in seconds): the map of two teachers is built, `map info` names both, the
/// student of both RGB lists is trained, the teacher service declares both lists, and eval
/// scores the same student.
#[test]
fn the_two_teacher_commands_in_the_docs_run() {
    let block = doc_block("docs/teachers.md", "sh", "--teacher hog --teacher $T");
    let tree = temp_dir("doc-two-teachers");
    std::fs::create_dir_all(tree.join("data/nordland")).unwrap();
    for season in ["summer", "winter"] {
        let frames = first_60(season, "doc-two-teachers");
        std::os::unix::fs::symlink(&frames, tree.join("data/nordland").join(season)).unwrap();
    }
    std::os::unix::fs::symlink(repo().join("models"), tree.join("models")).unwrap();
    // The test's own descriptor cache, not the user's.
    let ran = Proc::spawn(doc_script(&block, &tree).env("XDG_CACHE_HOME", tree.join("cache")))
        .finish(Duration::from_secs(300));
    let out = out_text(&ran);
    assert!(ran.status.success(), "{block}\n{out}");
    // map info lists the second teacher; --ports declares both teachers' RGB lists.
    assert!(out.contains("teacher 2  onnx:nordland-cnn.onnx"), "{out}");
    for topic in ["\"images/rgb\"", "\"images/rgb@2\""] {
        assert!(
            out.contains(&format!("\"topic\":{topic}")),
            "{topic}: {out}"
        );
    }
    // eval's entry of both teachers scores the student and its aligned sum.
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| l.contains("hog&onnx:nordland-cnn"))
        .collect();
    assert!(
        rows.iter().any(|l| l.starts_with("student ")),
        "no student row: {out}"
    );
    assert!(
        rows.iter().any(|l| l.starts_with("aligned-rr/")),
        "no aligned sum row: {out}"
    );
    let bundle = MapBundle::read(&tree.join("two.gcnloc")).unwrap();
    assert_eq!(bundle.teachers().len(), 2);
}
