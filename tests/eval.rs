//! `gcnloc eval` on 60 bundled frames per season, and SeqSLAM on the bundled frames against
//! a reference written here with plain loops.

use gcnloc_offline::seqslam::{best_starts, difference_matrix, enhance, SeqSlam};
use gcnloc_teacher::Teacher;
use gcnloc_tests::*;
use std::process::Command;

const METHODS: [&str; 16] = [
    "teacher-nn/hog",
    "teacher-vote/hog",
    "seqslam/hog",
    "seqslam",
    "aligned-rr/hog",
    "student",
    "gcn-svsl",
    "gcn-svsl-noedges",
    "gcn-mvil-k2",
    "gcn-mvil-k3",
    "gcn-mvil-k4",
    "gcn-mvil-k3+feat=raw",
    "gcn-mvil-k3+feat=dist",
    "gcn-mvil-k3+feat=rank",
    "gcn-mvil-k3+self=out",
    "",
];

fn eval(
    summer: &std::path::Path,
    winter: &std::path::Path,
    out: &std::path::Path,
    extra: &[&str],
) -> serde_json::Value {
    let run = Command::new(bin("gcnloc"))
        .args([
            "eval",
            "--dataset",
            &format!("nordland:{}", summer.display()),
        ])
        .args(["--query", &format!("nordland:{}", winter.display())])
        .args(["--seed", "3", "--json", out.to_str().unwrap()])
        // Each test keeps its own cache, or none, never the user's.
        .args(if extra.iter().any(|a| a.starts_with("--cache")) {
            &[][..]
        } else {
            &["--no-cache"][..]
        })
        .args(extra)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run.stderr));
    serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap()
}

#[test]
fn eval_reports_every_method_on_the_same_sequences_reproducibly() {
    let summer = first_60("summer", "eval");
    let winter = first_60("winter", "eval");
    let dir = temp_dir("eval");
    let plots = dir.join("plots");
    let a = eval(
        &summer,
        &winter,
        &dir.join("a.json"),
        &["--plots", plots.to_str().unwrap()],
    );
    // The plots: written, PNG of the plot size, SVG non-empty.
    let per_class = format!(
        "per_class_{}_{}",
        summer.file_name().unwrap().to_str().unwrap(),
        winter.file_name().unwrap().to_str().unwrap()
    );
    for stem in ["fig_h", "fig_i", "ablation_features", per_class.as_str()] {
        let png = plots.join(format!("{stem}.png"));
        let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
        assert_eq!(
            (img.width(), img.height()),
            (1200, 600),
            "{}",
            png.display()
        );
        // Not a blank canvas: bars in several colours.
        let rgb = img.to_rgb8();
        let mut colours: Vec<[u8; 3]> = rgb.pixels().map(|p| p.0).collect();
        colours.sort_unstable();
        colours.dedup();
        assert!(
            colours.len() > 5,
            "{}: {} colours",
            png.display(),
            colours.len()
        );
        let svg = std::fs::read_to_string(plots.join(format!("{stem}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("<rect"),
            "{stem}.svg"
        );
    }
    let rows = a["results"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
    for m in METHODS.iter().filter(|m| !m.is_empty()) {
        assert!(names.contains(m), "no {m} row in {names:?}");
    }
    assert_eq!(rows.len(), 15, "{names:?}");
    // Every method on the same 31 sequences (9 + 11 + 11 of W = 10 in the three classes).
    for r in rows {
        assert_eq!(r["n"].as_u64(), Some(31), "{r}");
        for k in ["top1", "recall5"] {
            let v = r[k].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&v), "{r}");
        }
        assert!(r["recall5"].as_f64() >= r["top1"].as_f64(), "{r}");
        assert!(r["ms_per_query"].as_f64().unwrap() >= 0.0);
    }
    // Three classes: recall@5 covers them all.
    assert!(rows.iter().all(|r| r["recall5"].as_f64() == Some(1.0)));
    assert_eq!(a["protocol"]["seed"].as_u64(), Some(3));
    // The same seed, the same numbers (a shorter run: no depth, no ablations; every row it
    // has must equal the first run's).
    let b = eval(
        &summer,
        &winter,
        &dir.join("b.json"),
        &["--no-depth", "--no-ablations"],
    );
    let (a, b) = (top1s(&a), top1s(&b));
    assert_eq!(b.len(), 10, "{b:?}");
    // The wall time by stage, in the JSON too.
    let stages = a_stages(&dir.join("a.json"));
    for s in [
        "describe map",
        "describe query",
        "seqslam",
        "train student",
        "score",
    ] {
        assert!(
            stages.iter().any(|(n, _)| n == s),
            "no stage {s}: {stages:?}"
        );
    }
    for row in &b {
        assert!(a.contains(row), "{row:?} differs from the first run: {a:?}");
    }
}

fn a_stages(json: &std::path::Path) -> Vec<(String, f64)> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    v["stages_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_str().unwrap().to_string(), p[1].as_f64().unwrap()))
        .collect()
}

/// (hits, misses, bad) of an eval's cache, from its JSON.
fn cache_counts(v: &serde_json::Value) -> (u64, u64, u64) {
    let c = &v["protocol"]["cache"];
    let n = |k: &str| {
        c[k].as_u64()
            .unwrap_or_else(|| panic!("no cache.{k} in {c}"))
    };
    (n("hits"), n("misses"), n("bad"))
}

fn top1s(v: &serde_json::Value) -> Vec<(String, f64)> {
    v["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["method"].as_str().unwrap().to_string(),
                r["top1"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn the_eval_cache_is_reused_and_a_damaged_or_changed_entry_is_recomputed() {
    let summer = first_60("summer", "eval-cache");
    let winter = first_60("winter", "eval-cache");
    let dir = temp_dir("eval-cache");
    let cache = dir.join("cache");
    let flag = format!("--cache={}", cache.display());
    let fast = ["--no-depth", "--no-ablations", flag.as_str()];
    // Empty cache: everything is described and stored.
    let first = eval(&summer, &winter, &dir.join("1.json"), &fast);
    let (hits, misses, bad) = cache_counts(&first);
    assert!(misses > 0 && bad == 0, "{hits} {misses} {bad}");
    // Again: every descriptor comes from the cache, the numbers are the same.
    let second = eval(&summer, &winter, &dir.join("2.json"), &fast);
    assert_eq!(cache_counts(&second), (hits + misses, 0, 0));
    assert_eq!(top1s(&first), top1s(&second));
    // Damage one entry (a flipped bit) and put a foreign file under another's name: both are
    // found bad, recomputed, and the numbers stay the same.
    // Entries sit at <cache>/<teacher>/<2 hex digits>/<key>.desc.
    // (The attribute images' folder beside them is not the descriptors'.)
    let mut entries: Vec<std::path::PathBuf> = Vec::new();
    for teacher in std::fs::read_dir(&cache).unwrap() {
        let teacher = teacher.unwrap();
        if teacher.file_name() == "attribute-images" {
            continue;
        }
        for sub in std::fs::read_dir(teacher.path()).unwrap() {
            for e in std::fs::read_dir(sub.unwrap().path()).unwrap() {
                entries.push(e.unwrap().path());
            }
        }
    }
    entries.sort();
    // One file per descriptor (fewer if two frames are pixel for pixel the same).
    assert!(entries.len() as u64 <= misses && entries.len() > 2);
    let mut bytes = std::fs::read(&entries[0]).unwrap();
    bytes[40] ^= 0x10;
    std::fs::write(&entries[0], &bytes).unwrap();
    std::fs::copy(&entries[2], &entries[1]).unwrap();
    let third = eval(&summer, &winter, &dir.join("3.json"), &fast);
    assert_eq!(cache_counts(&third), (hits + misses - 2, 0, 2));
    assert_eq!(top1s(&first), top1s(&third));
    // A changed frame misses: its descriptors (every view of that frame) are made anew, the
    // others are reused.
    let mut frames: Vec<std::path::PathBuf> = std::fs::read_dir(&winter)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    frames.sort();
    // Frame 30: inside a scored sequence (frames 0 and 1 are in no class).
    let frame = frames[30].clone();
    let (w, h, mut px) = gcnloc_truth::dataset::read_rgb(&frame).unwrap();
    px.iter_mut().for_each(|p| *p = p.saturating_add(9));
    image::RgbImage::from_raw(w, h, px)
        .unwrap()
        .save(&frame)
        .unwrap();
    let fourth = eval(&summer, &winter, &dir.join("4.json"), &fast);
    let (h4, m4, b4) = cache_counts(&fourth);
    assert!(m4 > 0 && m4 < 10, "a changed frame: {m4} misses");
    assert_eq!((h4 + m4, b4), (hits + misses, 0));
    // Another teacher: its descriptors are not the cached ones, but the segmentation images
    // are the ones the first teacher made: every entry read (marked used), none rewritten
    // (a write renames a new file into place: a new inode).
    let images = || -> Vec<(std::path::PathBuf, u64, std::time::SystemTime)> {
        use std::os::unix::fs::MetadataExt;
        let mut out = Vec::new();
        for sub in std::fs::read_dir(cache.join("attribute-images")).unwrap() {
            for e in std::fs::read_dir(sub.unwrap().path()).unwrap() {
                let path = e.unwrap().path();
                let meta = std::fs::metadata(&path).unwrap();
                out.push((path, meta.ino(), meta.modified().unwrap()));
            }
        }
        out.sort();
        out
    };
    let long_ago = std::time::SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1 << 30);
    for (path, _, _) in images() {
        std::fs::File::options()
            .write(true)
            .open(&path)
            .and_then(|f| f.set_modified(long_ago))
            .unwrap();
    }
    let before = images();
    // One per frame of the map and of the query's scored sequences, and of the student's
    // changed map copies (fewer if two frames are pixel for pixel the same).
    assert!(before.len() > 60, "{} attribute images", before.len());
    let other = eval(
        &summer,
        &winter,
        &dir.join("5.json"),
        &[&fast[..], &["--teachers", "thumbnail"]].concat(),
    );
    let (_, m5, _) = cache_counts(&other);
    assert!(m5 > 100, "another teacher: {m5} misses");
    let after = images();
    assert_eq!(after.len(), before.len());
    for ((p, ino, _), (q, ino2, _)) in before.iter().zip(&after) {
        assert_eq!((p, ino), (q, ino2), "an attribute image was made again");
    }
    // Every one read but the changed frame's image from before its change.
    let unread: Vec<_> = after
        .iter()
        .filter(|(_, _, used)| *used <= long_ago)
        .collect();
    assert_eq!(unread.len(), 1, "{unread:?}");
}

/// SeqSLAM's difference matrix, enhancement and trajectory search on the bundled frames,
/// against loops written out here.
#[test]
fn seqslam_on_bundled_frames_matches_a_loop_reference() {
    let files = |season: &str| -> Vec<std::path::PathBuf> {
        let mut f: Vec<_> = std::fs::read_dir(nordland(season))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        f.sort();
        f
    };
    let mut t = gcnloc_teacher::create("thumbnail").unwrap();
    let dim = t.dim();
    let thumbs = |paths: &[std::path::PathBuf], t: &mut Box<dyn Teacher>| -> Vec<f32> {
        let mut out = vec![0f32; paths.len() * dim];
        for (p, o) in paths.iter().zip(out.chunks_exact_mut(dim)) {
            let (w, h, px) = gcnloc_truth::dataset::read_rgb(p).unwrap();
            t.describe(&px, w, h, o).unwrap();
        }
        out
    };
    let (map_files, query_files) = (files("summer"), files("winter"));
    let map = thumbs(&map_files[..80], &mut t);
    let query = thumbs(&query_files[30..50], &mut t);
    let (n, m) = (80, 20);
    let d = difference_matrix(&map, &query, dim);
    // Reference: mean absolute difference.
    for i in 0..n {
        for j in 0..m {
            let mut sad = 0f32;
            for x in 0..dim {
                sad += (map[i * dim + x] - query[j * dim + x]).abs();
            }
            assert_eq!(d[i * m + j], sad / dim as f32, "D[{i}][{j}]");
        }
    }
    let s = SeqSlam::default();
    let e = enhance(&d, n, m, 10);
    for i in 0..n {
        let (lo, hi) = (i.saturating_sub(5), (i + 6).min(n));
        for j in 0..m {
            let mut mean = 0f32;
            for r in lo..hi {
                mean += d[r * m + j];
            }
            mean /= (hi - lo) as f32;
            let mut var = 0f32;
            for r in lo..hi {
                var += (d[r * m + j] - mean) * (d[r * m + j] - mean);
            }
            let sd = (var / (hi - lo) as f32).sqrt();
            let want = (d[i * m + j] - mean) / sd;
            assert!((e[i * m + j] - want).abs() < 1e-5, "E[{i}][{j}]");
        }
    }
    // The trajectory search from query frames 0..10 of the window, by loops.
    let cols: Vec<usize> = (0..10).collect();
    let starts = best_starts(&s, &e, n, m, &cols);
    for (start, got) in starts.iter().enumerate() {
        let mut best = f32::INFINITY;
        for v in [0.8f32, 0.9, 1.0, 1.1, 1.2] {
            let mut score = 0f32;
            let mut inside = true;
            for k in 0..10 {
                let i = start + (v * k as f32).round() as usize;
                if i >= n {
                    inside = false;
                    break;
                }
                score += e[i * m + cols[k]];
            }
            if inside && score < best {
                best = score;
            }
        }
        assert!(
            got == &best || (got - best).abs() < 1e-4,
            "start {start}: {got} vs {best}"
        );
    }
    // Winter frames 30..40 are summer frames 30..40 (aligned by file number): the best
    // trajectory starts within a few frames of map image 30.
    let best = (0..n)
        .min_by(|&a, &b| starts[a].total_cmp(&starts[b]))
        .unwrap();
    assert!((27..=33).contains(&best), "best start {best}");
}

/// Issue 27, point 1: route folds. With `--folds 3` on three place classes every row is
/// scored per fold (3 values of top-1, AP and R@P99, and the sequences of each fold, which
/// together are all of them); the row's top-1 is its folds' top-1 weighted by their
/// sequences; the methods that fit nothing, and the paper's students (fitted on the whole
/// map, marked in-sample), score what they score without folds; the default student is
/// trained once per fold without the fold's place (held out). One fold, or more folds than
/// the map has places, is refused.
#[test]
fn route_folds_score_every_row_per_stretch_and_train_the_student_without_it() {
    let summer = first_60("summer", "folds");
    let winter = first_60("winter", "folds");
    let dir = temp_dir("folds");
    let short = ["--no-depth", "--no-ablations"];
    let answers = dir.join("answers.csv");
    let folded = eval(
        &summer,
        &winter,
        &dir.join("folds.json"),
        &[
            &short[..],
            &["--folds", "3", "--answers", answers.to_str().unwrap()],
        ]
        .concat(),
    );
    let plain = eval(&summer, &winter, &dir.join("plain.json"), &short);
    assert_eq!(folded["protocol"]["folds"].as_u64(), Some(3));
    let plain = top1s(&plain);
    let rows = folded["results"].as_array().unwrap();
    assert_eq!(rows.len(), 10);
    for r in rows {
        let f = &r["folds"];
        let values = |k: &str| -> Vec<f64> {
            let v: Vec<f64> = f[k]
                .as_array()
                .unwrap_or_else(|| panic!("{r}"))
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(v.len(), 3, "{k}: {r}");
            v
        };
        let (top1, n) = (values("top1"), values("n"));
        values("ap");
        values("recall_at_p99");
        assert_eq!(n.iter().sum::<f64>(), r["n"].as_f64().unwrap(), "{r}");
        assert!(n.iter().all(|&k| k > 0.0), "{r}");
        let weighted: f64 =
            top1.iter().zip(&n).map(|(t, k)| t * k).sum::<f64>() / n.iter().sum::<f64>();
        assert!((weighted - r["top1"].as_f64().unwrap()).abs() < 1e-9, "{r}");
        let method = r["method"].as_str().unwrap();
        let held_out = f["held_out"].as_bool().unwrap();
        assert_eq!(held_out, !method.starts_with("gcn-"), "{r}");
        if method != "student" {
            let before = plain.iter().find(|(m, _)| m == method).unwrap().1;
            assert_eq!(
                r["top1"].as_f64().unwrap(),
                before,
                "{method}: folds change nothing it fits"
            );
        }
    }
    answers_agree_with_the_rows(&answers, rows, &winter);
    for (folds, says) in [
        ("1", "route folds"),
        ("4", "the map has only 3 place classes"),
    ] {
        let out = Command::new(bin("gcnloc"))
            .args([
                "eval",
                "--no-cache",
                "--no-depth",
                "--no-ablations",
                "--folds",
                folds,
            ])
            .args(["--dataset", &format!("nordland:{}", summer.display())])
            .args(["--query", &format!("nordland:{}", winter.display())])
            .output()
            .unwrap();
        assert!(!out.status.success(), "--folds {folds}");
        assert!(
            text(&out.stderr).contains(says),
            "--folds {folds}: {}",
            text(&out.stderr)
        );
    }
}

/// `--answers`: one line per query sequence of each plotted method, whose right answers are,
/// fold by fold, the row's top-1 × n in the JSON; each method answers the same sequences (the
/// same first frames, truths and folds), the first frames are frames of the query, and a
/// sequence's fold is that of its true place (the folds cut the route in order).
fn answers_agree_with_the_rows(
    csv: &std::path::Path,
    rows: &[serde_json::Value],
    query: &std::path::Path,
) {
    let text = std::fs::read_to_string(csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("map,query,method,teacher,sequence,first_frame,fold,truth,answer,right,confidence")
    );
    let frames = std::fs::read_dir(query).unwrap().count();
    let mut by_method: std::collections::BTreeMap<String, Vec<Vec<String>>> = Default::default();
    for line in lines {
        let f: Vec<String> = line.split(',').map(String::from).collect();
        assert_eq!(f.len(), 11, "{line}");
        by_method.entry(f[2].clone()).or_default().push(f);
    }
    for m in [
        "teacher-nn/hog",
        "teacher-vote/hog",
        "seqslam/hog",
        "aligned-rr/hog",
        "student",
        "gcn-mvil-k3",
    ] {
        assert!(
            by_method.contains_key(m),
            "no answers of {m}: {:?}",
            by_method.keys()
        );
    }
    let key = |l: &Vec<String>| (l[4].clone(), l[5].clone(), l[6].clone(), l[7].clone());
    let first: Vec<_> = by_method.values().next().unwrap().iter().map(key).collect();
    for (method, lines) in &by_method {
        let row = rows
            .iter()
            .find(|r| r["method"] == method.as_str())
            .unwrap_or_else(|| panic!("answers of {method}, no row"));
        assert_eq!(lines.iter().map(key).collect::<Vec<_>>(), first, "{method}");
        let n = row["folds"]["n"].as_array().unwrap();
        let top1 = row["folds"]["top1"].as_array().unwrap();
        for (k, (n, t)) in n.iter().zip(top1).enumerate() {
            let of_fold: Vec<_> = lines.iter().filter(|l| l[6] == k.to_string()).collect();
            assert_eq!(
                of_fold.len() as u64,
                n.as_u64().unwrap(),
                "{method} fold {k}"
            );
            let right = of_fold.iter().filter(|l| l[9] == "1").count() as f64;
            assert!(
                (right - t.as_f64().unwrap() * n.as_f64().unwrap()).abs() < 1e-6,
                "{method} fold {k}"
            );
            for l in of_fold {
                assert_eq!(l[9] == "1", l[7] == l[8] && !l[7].is_empty(), "{l:?}");
                let c: f64 = l[10].parse().unwrap_or_else(|_| panic!("{l:?}"));
                assert!(c.is_finite(), "{l:?}");
            }
        }
    }
    let mut placed = Vec::new();
    for l in by_method.values().next().unwrap() {
        let frame: usize = l[5].parse().unwrap();
        assert!(frame < frames, "{l:?}: the query has {frames} frames");
        if let (Ok(truth), Ok(fold)) = (l[7].parse::<usize>(), l[6].parse::<usize>()) {
            placed.push((truth, fold));
        }
    }
    placed.sort();
    assert!(
        placed.windows(2).all(|w| w[0].1 <= w[1].1),
        "folds out of the route's order: {placed:?}"
    );
    assert!(placed.last().unwrap().1 > 0, "{placed:?}");
}

/// A teacher per route fold (`{fold}` in its spec) is run once per fold and each fold is
/// scored under its own model: with model A for fold 0 and model B for folds 1 and 2, every
/// row's fold 0 is A's fold 0 and its folds 1 and 2 are B's, its top-1 their folds weighted
/// by sequences; its rows are named by the spec (`onnx:m{fold}`). Without --folds such a spec is
/// refused before anything is described. A and B are the learned teacher trained on all the
/// shared halves and the one trained without their first fold (models/).
#[test]
fn a_teacher_per_route_fold_scores_each_fold_under_its_own_model() {
    let summer = first_60("summer", "fold-teachers");
    let winter = first_60("winter", "fold-teachers");
    let dir = temp_dir("fold-teachers");
    let (a, b) = (
        repo().join("models/nordland-cnn.onnx"),
        repo().join("models/nordland-cnn-fold0.onnx"),
    );
    for (k, model) in [&a, &b, &b].iter().enumerate() {
        std::fs::copy(model, dir.join(format!("m{k}.onnx")))
            .unwrap_or_else(|e| panic!("{}: {e}", model.display()));
    }
    let spec = |file: &std::path::Path| format!("onnx:{},size=64x32,l2", file.display());
    let teachers = [spec(&a), spec(&b), spec(&dir.join("m{fold}.onnx"))].join(",");
    let v = eval(
        &summer,
        &winter,
        &dir.join("f.json"),
        &[
            "--no-depth",
            "--no-ablations",
            "--folds",
            "3",
            "--teachers",
            &teachers,
        ],
    );
    let rows = v["results"].as_array().unwrap();
    let of = |teacher: &str, method: &str| -> &serde_json::Value {
        rows.iter()
            .find(|r| r["teacher"] == teacher && r["method"] == method)
            .unwrap_or_else(|| panic!("no {method} row of teacher {teacher}: {rows:?}"))
    };
    let top1s = |r: &serde_json::Value| -> Vec<f64> {
        let v = r["folds"]["top1"]
            .as_array()
            .unwrap_or_else(|| panic!("{r}"));
        v.iter().map(|x| x.as_f64().unwrap()).collect()
    };
    // Each fold's rows under the spec's own name; A's and B's under their files' names.
    // Nine methods a teacher (SeqSLAM on thumbnails comes only with the first).
    let (la, lb, lf) = (
        "onnx:nordland-cnn",
        "onnx:nordland-cnn-fold0",
        "onnx:m{fold}",
    );
    let stitched: Vec<&serde_json::Value> = rows.iter().filter(|r| r["teacher"] == lf).collect();
    assert_eq!(stitched.len(), 9, "{stitched:?}");
    let mut differ = (0, 0);
    for r in stitched {
        let method = r["method"].as_str().unwrap();
        let ra = of(la, &method.replace(lf, la));
        let rb = of(lb, &method.replace(lf, lb));
        let (fa, fb, f) = (top1s(ra), top1s(rb), top1s(r));
        assert_eq!(f, vec![fa[0], fb[1], fb[2]], "{method}");
        let n: Vec<f64> = r["folds"]["n"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let weighted = f.iter().zip(&n).map(|(t, k)| t * k).sum::<f64>() / n.iter().sum::<f64>();
        assert!((weighted - r["top1"].as_f64().unwrap()).abs() < 1e-9, "{r}");
        assert_eq!(r["n"], ra["n"], "{method}");
        assert_eq!(r["folds"]["held_out"], ra["folds"]["held_out"], "{method}");
        differ.0 += (fa[0] != fb[0]) as usize;
        differ.1 += (fa[1..] != fb[1..]) as usize;
    }
    // The two models score differently on the first fold and on the others somewhere, or
    // the test could not tell which model a fold was scored under.
    assert!(
        differ.0 > 0 && differ.1 > 0,
        "A and B score alike: {differ:?}"
    );
    assert!(of(lf, "teacher-vote/onnx:m{fold}")["n"].as_u64() > Some(0));
    let refused = Command::new(bin("gcnloc"))
        .args(["eval", "--no-cache", "--no-depth", "--no-ablations"])
        .args(["--dataset", &format!("nordland:{}", summer.display())])
        .args(["--query", &format!("nordland:{}", winter.display())])
        .args(["--teachers", &spec(&dir.join("m{fold}.onnx"))])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    let says = text(&refused.stderr);
    assert!(
        says.contains("{fold}") && says.contains("--folds"),
        "{says}"
    );
    assert!(!says.contains("building the map"), "{says}");
}

/// scripts/misses.py sorts each wrong answer of `gcnloc eval --answers` by what the images
/// show. Two made-up seasons of 80 frames, four places of 20 frames: place 1 black in the map,
/// places 2 and 3 one view (the vehicle standing still), the query's frame 0 black; one wrong
/// answer of each kind, written here, and one right one.
#[test]
fn misses_sorts_each_wrong_answer_by_what_the_images_show() {
    let dir = temp_dir("misses");
    let season = |name: &str, query: bool| {
        let folder = dir.join(name);
        std::fs::create_dir_all(&folder).unwrap();
        let mut state = if query { 7u32 } else { 1u32 };
        let mut noise = move || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 24) as u8
        };
        let still = image::GrayImage::from_fn(64, 32, |x, y| {
            image::Luma([((x * 3 + y * 5) % 200) as u8 + 40])
        });
        for i in 0..80u32 {
            let img = match i {
                0 if query => image::GrayImage::new(64, 32),
                20..=39 if !query => image::GrayImage::new(64, 32),
                40..=79 => still.clone(),
                _ => image::GrayImage::from_fn(64, 32, |_, _| image::Luma([noise()])),
            };
            img.save(folder.join(format!("images-{:05}.png", i)))
                .unwrap();
        }
        format!("nordland:{}", folder.display())
    };
    let (map, query) = (season("map", false), season("query", true));
    // sequence, first frame, truth, answer: query frame black; map place 1 black; places 2
    // and 3 one view; next place; other; a query-only place; right.
    let answers = [
        (0, 0, "0", "3"),
        (1, 21, "1", "0"),
        (2, 61, "3", "2"),
        (3, 5, "0", "1"),
        (4, 6, "0", "3"),
        (5, 7, "", "2"),
        (6, 8, "0", "0"),
    ];
    let mut csv = String::from(
        "map,query,method,teacher,sequence,first_frame,fold,truth,answer,right,confidence\n",
    );
    for (s, f, t, a) in answers {
        let right = (t == a) as u8;
        csv += &format!("{map},{query},student,hog,{s},{f},,{t},{a},{right},0.5\n");
    }
    let file = dir.join("answers.csv");
    std::fs::write(&file, csv).unwrap();
    let run = Command::new(venv_python())
        .arg(repo().join("scripts/misses.py"))
        .arg(&file)
        .args(["--gcnloc", bin("gcnloc").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run.stderr));
    let out = text(&run.stdout);
    assert!(out.contains("1 of 7 right, 6 wrong"), "{out}");
    for kind in [
        "query frame black",
        "map place black",
        "same view as the answer (standing still)",
        "next place",
        "query-only place",
        "other",
    ] {
        let line = out
            .lines()
            .find(|l| l.trim_start().starts_with(kind))
            .unwrap_or_else(|| panic!("no {kind:?}: {out}"));
        assert_eq!(line.split_whitespace().last(), Some("1"), "{line}");
    }
    // A file that is not an eval's answers is refused, naming it.
    std::fs::write(&file, "a,b\n1,2\n").unwrap();
    let bad = Command::new(venv_python())
        .arg(repo().join("scripts/misses.py"))
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2), "{}", text(&bad.stderr));
    assert!(
        text(&bad.stderr).contains("answers.csv"),
        "{}",
        text(&bad.stderr)
    );
}
