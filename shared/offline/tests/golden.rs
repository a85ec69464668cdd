//! Golden descriptors: every step that makes a cached descriptor — a teacher, an attribute
//! filter, a change of the map frames — has a version in the cache key, and this test ties
//! each version to what the step makes, on three bundled Nordland frames. When a step's output
//! moves and its version did not, the test fails (a cache would hand out stale descriptors);
//! when a version was raised, the golden file must be recorded again:
//!
//! ```text
//! GCNLOC_GOLDEN=record cargo test -p gcnloc-offline --test golden
//! ```
//!
//! A descriptor is kept as 32 random projections per frame (a fixed seed), compared by their
//! relative L2 distance: float noise from another CPU's SIMD path (1e-6) passes, a changed
//! step (1e-2 and up) does not.

use gcnloc_contract::attributes::AttributeSettings;
use gcnloc_contract::messages::Attribute;
use gcnloc_offline::augment::{self, Augment};
use gcnloc_offline::describe::{AttributeMaker, Describer, View};
use gcnloc_truth::dataset::decode_all;
use gcnloc_truth::rng::Rng;
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};
use serde_json::{json, Value};

/// Frames of the bundled summer traversal: a field, a station, a forest.
const FRAMES: [usize; 3] = [250, 330, 420];
const PROJECTIONS: usize = 32;
/// Largest relative L2 distance of the projections that counts as the same output.
const TOLERANCE: f64 = 1e-3;
const GOLDEN: &str = "tests/golden-descriptors.json";

/// One describing step: its name, its version (everything version-like its cache key holds),
/// and how to describe with it.
struct Step {
    name: String,
    version: String,
    teacher: &'static str,
    view: View,
    augment: Option<Augment>,
}

fn traversal() -> Traversal {
    let gt = GroundTruthArgs::default();
    Traversal::open("nordland:../../data/nordland/summer", &gt.class_settings()).unwrap()
}

fn steps() -> Vec<Step> {
    let settings = AttributeSettings::default();
    let maker = AttributeMaker::new(&Attribute::ALL, &settings).unwrap();
    let teacher = |spec: &str| gcnloc_teacher::create(spec).unwrap().version();
    let mut steps = Vec::new();
    for spec in ["hog", "thumbnail", "netvlad"] {
        steps.push(Step {
            name: format!("teacher {spec}"),
            version: teacher(spec),
            teacher: spec,
            view: View::Whole(Attribute::Rgb),
            augment: None,
        });
    }
    for a in [Attribute::Canny, Attribute::Segment, Attribute::Depth] {
        steps.push(Step {
            name: format!("attribute {}", a.name()),
            version: maker.settings(a).unwrap(),
            teacher: "hog",
            view: View::Whole(a),
            augment: None,
        });
    }
    for a in Augment::ALL.into_iter().chain([Augment::Mix(1)]) {
        steps.push(Step {
            name: format!("change {}", a.name()),
            version: format!("augment/{}", augment::VERSION),
            teacher: "hog",
            view: View::Whole(Attribute::Rgb),
            augment: Some(a),
        });
    }
    steps
}

/// The step's descriptors of [`FRAMES`], projected.
fn fingerprint(map: &Traversal, step: &Step) -> Vec<f64> {
    let settings = AttributeSettings::default();
    let mut t = gcnloc_teacher::create(step.teacher).unwrap();
    if t.needs_fit() {
        // A learning teacher learns from the three frames themselves.
        let mut maker = AttributeMaker::new(&[step.view.attribute()], &settings).unwrap();
        let images: Vec<(Vec<u8>, u32, u32)> = FRAMES
            .iter()
            .map(|&k| {
                let (w, h, rgb) =
                    decode_all(map.reader().image(&map.frames()[k]).unwrap()).unwrap();
                (
                    maker.image(step.view.attribute(), &rgb, w, h).unwrap(),
                    w,
                    h,
                )
            })
            .collect();
        t.fit(&images).unwrap();
    }
    let (views, states) = ([step.view], [t.state()]);
    let described = Describer {
        traversal: map,
        teacher: step.teacher,
        views: &views,
        states: &states,
        settings: &settings,
        augment: step.augment,
        cache: None,
        workers: 1,
    }
    .describe(&FRAMES, &step.name)
    .unwrap();
    let mut out = Vec::new();
    for (_, d) in described {
        let d = &d[0];
        let mut rng = Rng::new(0x601D);
        for _ in 0..PROJECTIONS {
            let r = rng.uniform(d.len());
            out.push(r.iter().zip(d).map(|(a, b)| *a as f64 * *b as f64).sum());
        }
    }
    out
}

fn relative_distance(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let n: f64 = b.iter().map(|y| y * y).sum();
    (d / n.max(1e-30)).sqrt()
}

#[test]
fn each_step_that_changes_its_output_changes_its_version() {
    let map = traversal();
    let now: Vec<(Step, Vec<f64>)> = steps()
        .into_iter()
        .map(|s| {
            let f = fingerprint(&map, &s);
            (s, f)
        })
        .collect();
    if std::env::var("GCNLOC_GOLDEN").as_deref() == Ok("record") {
        let steps: serde_json::Map<String, Value> = now
            .iter()
            .map(|(s, f)| {
                (
                    s.name.clone(),
                    json!({"version": s.version, "fingerprint": f}),
                )
            })
            .collect();
        let file = json!({
            "about": "shared/offline/tests/golden.rs: each describing step's version and its output on three bundled frames",
            "frames": FRAMES,
            "steps": steps,
        });
        std::fs::write(GOLDEN, serde_json::to_string_pretty(&file).unwrap() + "\n").unwrap();
        eprintln!("recorded {GOLDEN}");
        return;
    }
    let golden: Value = serde_json::from_str(&std::fs::read_to_string(GOLDEN).unwrap()).unwrap();
    let record = "GCNLOC_GOLDEN=record cargo test -p gcnloc-offline --test golden";
    let mut wrong = Vec::new();
    for (step, f) in &now {
        let Some(g) = golden["steps"].get(&step.name) else {
            wrong.push(format!(
                "{}: not in {GOLDEN}; record it: {record}",
                step.name
            ));
            continue;
        };
        let gv = g["version"].as_str().unwrap_or("");
        let gf: Vec<f64> = g["fingerprint"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let moved = relative_distance(f, &gf);
        if gv != step.version {
            wrong.push(format!(
                "{}: version {:?}, the golden file has {gv:?}: record it again ({record})",
                step.name, step.version
            ));
        } else if moved > TOLERANCE {
            wrong.push(format!(
                "{}: its output moved by {moved:.2e} (relative) but its version {gv:?} did not: \
                 raise the step's VERSION so the descriptor cache stops reusing old \
                 descriptors, then record the golden file again ({record})",
                step.name
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
