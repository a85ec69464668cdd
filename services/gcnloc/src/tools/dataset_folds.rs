//! `gcnloc dataset folds`: the route fold of every frame of a dataset, as `gcnloc eval
//! --folds K` cuts the route (`gcnloc_offline::score::fold_of_class`), so that what is fitted
//! outside gcnloc — a learned teacher (scripts/train_teacher.py) — can leave out exactly the
//! frames of the fold it will be scored on.

use gcnloc_offline::score::fold_of_class;
use gcnloc_truth::places::Label;
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal, TraversalError};
use std::fmt::Write;

#[derive(clap::Args, Debug)]
pub struct FoldsArgs {
    /// The dataset whose frames are listed (a dataset spec, as `gcnloc dataset info`).
    pub dataset: String,
    /// The number of route folds (as `gcnloc eval --folds`), 2 to 50.
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..=50))]
    pub folds: u32,
    /// Cut by the place classes of this map (eval's map; the dataset then is its query).
    /// Without it, the dataset is its own map.
    #[arg(long)]
    pub map: Option<String>,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
}

/// One CSV line per frame, `index,route_index,file,class,fold`, after a header: `class` is the
/// map's class id (empty for a frame in no class: its fold is the one of the frame before it,
/// as eval gives a sequence of an unseen place, the first fold at the start).
pub fn list(args: &FoldsArgs) -> Result<String, TraversalError> {
    let gt = &args.ground_truth;
    let settings = gt.class_settings();
    let data = Traversal::open(&args.dataset, &settings)?;
    let classes = match &args.map {
        Some(spec) => {
            let map = Traversal::open(spec, &settings)?;
            // The refusal eval gives a map and a query that cut places differently.
            map.classes_for_query(&data, gt.min_map_images)?;
            map.own_classes(gt.min_map_images)
        }
        None => data.own_classes(gt.min_map_images),
    };
    let k = args.folds as usize;
    let mut out = String::from("index,route_index,file,class,fold\n");
    let mut fold = 0;
    for (frame, label) in data.frames().iter().zip(data.labels(&classes)) {
        let class = match label {
            Label::Class(c) => {
                fold = fold_of_class(c, classes.len(), k);
                c.to_string()
            }
            _ => String::new(),
        };
        let file = frame.path.to_string_lossy();
        let _ = writeln!(
            out,
            "{},{},{},{class},{fold}",
            frame.index,
            frame.route_index,
            gcnloc_truth::dataset::csv_field(&file)
        );
    }
    Ok(out)
}
