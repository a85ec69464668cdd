//! `gcnloc dataset info`: what a dataset gives for the ground truth — frames, skips, time
//! span, distance, place classes and view sequences — alone or as a query against a map.

use gcnloc_truth::dataset::Stepping;
use gcnloc_truth::places::{Label, PlaceClasses};
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal, TraversalError};
use serde::Serialize;

#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// The dataset: `nordland:<folder>[,spacing_m=<m>]`, `robotcar:<session>[,<class list>]`,
    /// `folder:<folder>[,<poses.csv>]`, or a folder whose layout is detected.
    pub dataset: String,
    /// Count classes and sequences as a query against this map dataset (map-only classes
    /// dropped, query-only classes kept). Without it, the dataset is its own map.
    #[arg(long)]
    pub map: Option<String>,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// List every skipped frame with its reason (default: the first 10).
    #[arg(long)]
    pub all_skipped: bool,
}

#[derive(Serialize, Debug, PartialEq)]
pub struct Spread {
    pub min: usize,
    pub median: usize,
    pub max: usize,
}

#[derive(Serialize, Debug)]
pub struct Info {
    pub dataset: String,
    pub map: Option<String>,
    /// Usable frames.
    pub frames: usize,
    /// Frames the dataset names but that could not be used (reasons in the log).
    pub skipped: usize,
    pub time_span_s: Option<f64>,
    /// Distance along the route from the first to the last frame.
    pub distance_m: Option<f64>,
    pub scheme: &'static str,
    pub classes: usize,
    /// Map images per class.
    pub frames_per_class: Option<Spread>,
    pub classes_too_few_map_images: usize,
    pub classes_map_only: usize,
    pub classes_query_only: usize,
    pub window: usize,
    pub stepping: String,
    /// Sequences that are scored: in a class, or in a query-only place.
    pub sequences: usize,
    pub sequences_query_only: usize,
    pub sequences_crossing: usize,
    pub sequences_incomplete: usize,
    pub sequences_not_scored: usize,
}

fn spread(mut counts: Vec<usize>) -> Option<Spread> {
    if counts.is_empty() {
        return None;
    }
    counts.sort_unstable();
    Some(Spread {
        min: counts[0],
        median: counts[counts.len() / 2],
        max: counts[counts.len() - 1],
    })
}

/// The figures for `args` (the skipped frames are printed to stderr).
pub fn info(args: &InfoArgs) -> Result<Info, TraversalError> {
    let gt = &args.ground_truth;
    let settings = gt.class_settings();
    let data = Traversal::open(&args.dataset, &settings)?;
    report_skipped(&data, args.all_skipped);
    let (classes, map_spec): (PlaceClasses, Option<String>) = match &args.map {
        Some(spec) => {
            let map = Traversal::open(spec, &settings)?;
            report_skipped(&map, args.all_skipped);
            (
                map.classes_for_query(&data, gt.min_map_images)?,
                Some(map.reader().describe()),
            )
        }
        None => (data.own_classes(gt.min_map_images), None),
    };
    let frames = data.frames();
    let stamps: Vec<u64> = frames.iter().filter_map(|f| f.stamp_ns).collect();
    let time_span_s = match (stamps.iter().min(), stamps.iter().max()) {
        (Some(a), Some(b)) => Some((b - a) as f64 * 1e-9),
        _ => None,
    };
    let odometry: Vec<f64> = frames
        .iter()
        .map(|f| f.odometry_m)
        .filter(|o| o.is_finite())
        .collect();
    let distance_m = match (odometry.first(), odometry.last()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let labels = data.labels(&classes);
    let mut query_only: Vec<_> = data
        .keys
        .iter()
        .zip(&labels)
        .filter(|(_, l)| **l == Label::QueryOnly)
        .map(|(k, _)| *k)
        .collect();
    query_only.sort();
    query_only.dedup();
    let seqs = data.sequences(gt.window, gt.spacing_m);
    let mut sequences_query_only = 0;
    let mut sequences_not_scored = 0;
    for s in &seqs.sequences {
        match classes.label(&s.key) {
            Label::Class(_) => {}
            Label::QueryOnly => sequences_query_only += 1,
            Label::TooFewMapImages | Label::MapOnly => sequences_not_scored += 1,
        }
    }
    Ok(Info {
        dataset: data.reader().describe(),
        map: map_spec,
        frames: frames.len(),
        skipped: data.reader().skipped().len(),
        time_span_s,
        distance_m,
        scheme: data.scheme.name(),
        classes: classes.len(),
        frames_per_class: spread(classes.classes().iter().map(|c| c.map_images).collect()),
        classes_too_few_map_images: classes.too_small(),
        classes_map_only: classes.map_only(),
        classes_query_only: query_only.len(),
        window: gt.window,
        stepping: match data.stepping(gt.spacing_m) {
            Stepping::Distance { spacing_m } => format!("distance {spacing_m} m"),
            Stepping::Consecutive => "consecutive frames".into(),
        },
        sequences: seqs.sequences.len() - sequences_not_scored,
        sequences_query_only,
        sequences_crossing: seqs.crossing,
        sequences_incomplete: seqs.incomplete,
        sequences_not_scored,
    })
}

fn report_skipped(data: &Traversal, all: bool) {
    let skipped = data.reader().skipped();
    if skipped.is_empty() {
        return;
    }
    eprintln!(
        "{}: {} frames skipped:",
        data.reader().describe(),
        skipped.len()
    );
    let shown = if all {
        skipped.len()
    } else {
        skipped.len().min(10)
    };
    for s in &skipped[..shown] {
        eprintln!("  {}: {}", s.what, s.reason);
    }
    if shown < skipped.len() {
        eprintln!(
            "  … and {} more (--all-skipped lists them)",
            skipped.len() - shown
        );
    }
}

/// The table `gcnloc dataset info` prints.
pub fn render(info: &Info) -> String {
    let opt = |v: Option<f64>, unit: &str| match v {
        Some(v) => format!("{v:.1} {unit}"),
        None => "unknown".into(),
    };
    let mut out = format!("dataset            {}\n", info.dataset);
    if let Some(map) = &info.map {
        out += &format!("map                {map}\n");
    }
    out += &format!(
        "frames             {} usable, {} skipped\n\
         time span          {}\n\
         distance           {}\n\
         place classes      {} ({} scheme)",
        info.frames,
        info.skipped,
        opt(info.time_span_s, "s"),
        opt(info.distance_m, "m"),
        info.classes,
        info.scheme,
    );
    if let Some(s) = &info.frames_per_class {
        out += &format!(
            ", map images per class min {} / median {} / max {}",
            s.min, s.median, s.max
        );
    }
    out += &format!(
        "\n  left out         {} with too few map images, {} map-only\n\
         \x20 query-only       {}\n\
         view sequences     {} scored ({} in query-only places), W = {}, {}\n\
         \x20 dropped          {} cross a class boundary, {} run off the end, {} in left-out classes\n",
        info.classes_too_few_map_images,
        info.classes_map_only,
        info.classes_query_only,
        info.sequences,
        info.sequences_query_only,
        info.window,
        info.stepping,
        info.sequences_crossing,
        info.sequences_incomplete,
        info.sequences_not_scored,
    );
    out
}
