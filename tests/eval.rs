//! `gcnloc eval` on 60 bundled frames per season, and SeqSLAM on the bundled frames against
//! a reference written here with plain loops.

use gcnloc_teacher::seqslam::{best_starts, difference_matrix, enhance, SeqSlam};
use gcnloc_teacher::Teacher;
use gcnloc_tests::*;
use std::process::Command;

const METHODS: [&str; 14] = [
    "teacher-nn/hog",
    "teacher-vote/hog",
    "seqslam/hog",
    "seqslam",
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
    assert_eq!(rows.len(), 13, "{names:?}");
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
    let acc = |v: &serde_json::Value| -> Vec<(String, f64)> {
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
    };
    let (a, b) = (acc(&a), acc(&b));
    assert_eq!(b.len(), 8, "{b:?}");
    for row in &b {
        assert!(a.contains(row), "{row:?} differs from the first run: {a:?}");
    }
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
            let (w, h, px) = gcnloc_shared::dataset::read_rgb(p).unwrap();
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
