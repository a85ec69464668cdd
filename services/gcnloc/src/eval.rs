//! `gcnloc eval`: every method on exactly the same query sequences of a (map, query) pair
//! (docs/method.md), by the engine's driver ([`gcnloc_offline::eval`]): the options made
//! into its plan, the pairs (several seasons give every ordered pair), the table as each pair
//! is done, the plots and the JSON.

use gcnloc_offline::eval::{self, EvalPlan};
use gcnloc_offline::methods::Scoring;
use gcnloc_offline::score::{Detail, Row};
use gcnloc_offline::student_data::StudentArgs;
use gcnloc_offline::{BoxError, TrainOptions};
use gcnloc_truth::traversal::GroundTruthArgs;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The map season (a dataset spec).
    #[arg(long)]
    pub dataset: Option<String>,
    /// The query season.
    #[arg(long)]
    pub query: Option<String>,
    /// Instead of --dataset/--query: several seasons, comma separated; every ordered pair
    /// (map, query) of them is evaluated.
    #[arg(long)]
    pub seasons: Option<String>,
    /// Teachers, comma separated (each builds its own map; a spec's own options stay with
    /// it: `hog,onnx:m.onnx,size=64x32,l2`). With --folds, a spec with `{fold}` in it is a
    /// teacher per route fold: fold k is scored under the spec with k in its place (a model
    /// trained without fold k's frames, scripts/train_teacher.py). An `onnx:` teacher's rows
    /// are named by its model's file (`onnx:nordland-cnn-fold{fold}`). Teachers joined by
    /// `&` (`hog&onnx:m.onnx,size=64x32,l2`) are read together by one default student: that
    /// entry scores only it and its aligned sum (`student` and `aligned-rr/hog&onnx:m`),
    /// over every teacher's node lists side by side.
    #[arg(long, default_value = gcnloc_offline::DEFAULT_TEACHER)]
    pub teachers: String,
    /// How each map's descriptors are stored (see `gcnloc build-map --storage`).
    #[arg(long, default_value = gcnloc_contract::map::Storage::DEFAULT, value_parser = gcnloc_contract::map::parse_storage_option)]
    pub storage: gcnloc_contract::map::StorageChoice,
    /// Leave out depth (and so gcn-mvil-k4): depth is the slowest attribute to compute.
    #[arg(long)]
    pub no_depth: bool,
    /// Leave out the ablation rows (+feat=…, +self=…).
    #[arg(long)]
    pub no_ablations: bool,
    /// Student training: epochs and seed (the rest as `gcnloc train`'s defaults).
    #[arg(long, default_value_t = TrainOptions::default().epochs)]
    pub epochs: usize,
    #[arg(long, default_value_t = TrainOptions::default().seed)]
    pub seed: u64,
    /// How the attribute images are made, map and query alike.
    #[command(flatten)]
    pub attribute_options: gcnloc_offline::describe::AttributeOptions,
    /// Threads describing images (default: the machine's cores). The paper's students train
    /// on 2 threads whatever this is: a batch's gradient is summed in an order that depends
    /// on the thread count, so a fixed count gives every machine the same rows.
    #[arg(long, default_value_t = gcnloc_offline::workers())]
    pub workers: usize,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write every query sequence's answer here as CSV, for the methods the plots draw
    /// (teacher-nn, teacher-vote, SeqSLAM, the aligned sum, the student, gcn-mvil-k3): map,
    /// query, method, teacher, sequence, first_frame (its first query frame, as `dataset
    /// info` counts them), fold (with --folds), truth and answer (place class ids; truth
    /// empty for a place the map lacks), right (1 or 0), confidence. Which places a method
    /// misses, and whether another gets them.
    #[arg(long)]
    pub answers: Option<PathBuf>,
    #[command(flatten)]
    pub cache: gcnloc_offline::cache::CacheArgs,
    /// Write the plots (PNG and SVG) into this folder: fig_h (top-1 per season pair and
    /// method), fig_i (SVSL with and without edges), ablation_features (node features),
    /// per_class_<map>_<query> (top-1 per place class along the route).
    #[arg(long)]
    pub plots: Option<PathBuf>,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
    #[command(flatten)]
    pub student: StudentArgs,
    /// Route folds: cut the route into K contiguous stretches of place classes and score
    /// each row on each stretch (`folds` in the JSON; the table's fold min and mean), the
    /// default student trained and calibrated K times, each without its fold's places. The
    /// paper's students are fitted on the whole map (in-sample, marked so). 0: none.
    #[arg(long, default_value_t = 0, value_parser = parse_folds)]
    pub folds: usize,
}

fn parse_folds(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(k) if k != 1 && k <= 50 => Ok(k),
        _ => Err(format!(
            "{s:?}: a number of route folds from 2 to 50 (0 for none)"
        )),
    }
}

#[derive(Serialize)]
struct Report {
    protocol: serde_json::Value,
    results: Vec<Row>,
    /// Wall time per stage, summed over the pairs, in the order first met.
    stages_s: Vec<(String, f64)>,
    total_s: f64,
}

impl EvalArgs {
    /// The engine's plan of what to evaluate on each pair.
    fn plan(&self) -> Result<EvalPlan, BoxError> {
        Ok(EvalPlan {
            teachers: eval::split_teachers(&self.teachers),
            storage: self.storage.0,
            no_depth: self.no_depth,
            ablations: !self.no_ablations,
            epochs: self.epochs,
            seed: self.seed,
            settings: self.attribute_options.settings()?,
            workers: self.workers,
            ground_truth: self.ground_truth.clone(),
            student: self.student.clone(),
            folds: self.folds,
        })
    }
}

fn print_table(rows: &[Row], heading: bool) {
    let folds = rows.iter().any(|r| r.folds.is_some());
    // Columns as wide as their longest name (two teachers read together are long:
    // `aligned-rr/hog&onnx:nordland-cnn`).
    let width = |name: fn(&Row) -> &str, least: usize| {
        rows.iter().map(|r| name(r).len()).fold(least, usize::max)
    };
    let (mw, tw) = (width(|r| &r.method, 26), width(|r| &r.teacher, 10));
    if heading {
        println!(
            "{:<mw$} {:<tw$} {:>6} {:>9} {:>6} {:>7} {:>8} {:>6} {:>5} {:>11}{}",
            "method",
            "teacher",
            "top-1",
            "recall@5",
            "AP",
            "R@P99",
            "R@P100",
            "ECE",
            "n",
            "ms/query",
            if folds { "   fold min  mean" } else { "" }
        );
    }
    let mut last = None;
    for r in rows {
        let pair = (r.map.as_str(), r.query.as_str());
        if last != Some(pair) {
            println!("-- map {} → query {}", r.map, r.query);
            last = Some(pair);
        }
        let fold = r.folds.as_ref().map_or(String::new(), |f| {
            format!(
                "   {:>8.3} {:>5.3}{}",
                f.min_top1(),
                f.mean_top1(),
                if f.held_out { "" } else { " (in-sample)" }
            )
        });
        println!(
            "{:<mw$} {:<tw$} {:>6.3} {:>9.3} {:>6.3} {:>7.3} {:>8.3} {:>6.3} {:>5} {:>11.3}{fold}",
            r.method,
            r.teacher,
            r.top1,
            r.recall5,
            r.ap,
            r.recall_at_p99,
            r.recall_at_p100,
            r.ece,
            r.n,
            r.ms_per_query
        );
        if let Some(x) = &r.abstention {
            println!("  {}", x.line(&r.method));
        }
    }
}

pub fn run(a: &EvalArgs) -> Result<(), BoxError> {
    let pairs: Vec<(String, String)> = match (&a.seasons, &a.dataset, &a.query) {
        (Some(list), None, None) => {
            let s: Vec<String> = list.split(',').map(|x| x.trim().to_string()).collect();
            if s.len() < 2 {
                return Err("--seasons needs at least two datasets".into());
            }
            s.iter()
                .flat_map(|m| {
                    s.iter()
                        .filter(move |q| *q != m)
                        .map(move |q| (m.clone(), q.clone()))
                })
                .collect()
        }
        (None, Some(m), Some(q)) => vec![(m.clone(), q.clone())],
        _ => return Err("give --dataset and --query, or --seasons (not both)".into()),
    };
    let plan = a.plan()?;
    // A per-fold teacher spec without --folds is refused before anything is described, and
    // so is a --json file that could not be written at the end.
    plan.check()?;
    if let Some(path) = &a.json {
        crate::error::out_folder("--json", path)?;
    }
    if let Some(path) = &a.answers {
        crate::error::out_folder("--answers", path)?;
    }
    let started = Instant::now();
    let cache = a.cache.open();
    let mut out = Scoring::default();
    for (i, (m, q)) in pairs.iter().enumerate() {
        let first = out.rows.len();
        eval::evaluate_pair(&plan, (m, q), cache.as_ref(), &mut out)?;
        // Each pair's table as soon as it is done: a long eval shows its results as it goes.
        print_table(&out.rows[first..], i == 0);
    }
    let Scoring {
        rows,
        details,
        mut stages,
        ..
    } = out;
    if let Some(dir) = &a.plots {
        stages.time("plots", || {
            gcnloc_offline::plots::eval_plots(dir, &rows, &details).map_err(gcnloc_offline::failed)
        })?;
    }
    if let Some(path) = &a.answers {
        write_answers(path, &details)?;
    }
    let total_s = started.elapsed().as_secs_f64();
    stages.print(total_s);
    a.cache.finish(cache.as_ref(), "eval");
    eprintln!("eval: {} rows in {total_s:.1} s", rows.len());
    if let Some(path) = &a.json {
        let gt = &a.ground_truth;
        let report = Report {
            protocol: serde_json::json!({
                "pairs": pairs,
                "classes": format!("{:?}", gt.class_settings()),
                "window": gt.window,
                "spacing_m": gt.spacing_m,
                "min_map_images": gt.min_map_images,
                "single_view_scored_on": "the first frame of each sequence",
                "epochs": a.epochs,
                "seed": a.seed,
                "folds": a.folds,
                "teachers": a.teachers,
                "segment_size": a.attribute_options.segment_size,
                "cache": cache.as_ref().map(|c| c.report()),
                "student": format!("{:?}", a.student),
                "machine": gcnloc_transport::host::machine(),
            }),
            results: rows,
            stages_s: stages.0,
            total_s,
        };
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .map_err(|e| gcnloc_offline::failed(format!("{}: {e}", path.display())))?;
        eprintln!("eval: wrote {}", path.display());
    }
    Ok(())
}

/// `--answers`: every detailed method's answer per query sequence, as CSV.
fn write_answers(path: &std::path::Path, details: &[Detail]) -> Result<(), BoxError> {
    use std::io::Write;
    let failed = |e: std::io::Error| gcnloc_offline::failed(format!("{}: {e}", path.display()));
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(failed)?);
    writeln!(out, "{}", Detail::CSV_HEADER).map_err(failed)?;
    for d in details {
        d.write_csv(&mut out).map_err(failed)?;
    }
    out.flush().map_err(failed)?;
    eprintln!("eval: wrote {}", path.display());
    Ok(())
}
