//! `gcnloc build-map`: describes every map frame with the teacher, for each attribute, and
//! writes the map bundle ([`gcnloc_offline::map`]).

use gcnloc_contract::map::{parse_storage_option, Storage, StorageChoice};
use gcnloc_contract::messages::{Attribute, AttributeList};
use gcnloc_offline::cache::CacheArgs;
use gcnloc_offline::describe::AttributeOptions;
use gcnloc_offline::map::{build_bundle, MapRecipe};
use gcnloc_offline::{failed, BoxError};
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct BuildMapArgs {
    /// The map traversal (a dataset spec, see `gcnloc dataset info --help`).
    pub dataset: String,
    /// The teacher: hog, thumbnail, netvlad[:k=K,size=WxH] or onnx:<file>[,options], any of
    /// them +pca=D (docs/teachers.md), or auto: hog, and hog+pca=256 for a map of 10,000
    /// images or more. A teacher that learns (netvlad, +pca) is fitted on the map first.
    #[arg(long, default_value = gcnloc_offline::DEFAULT_TEACHER)]
    pub teacher: String,
    /// Attribute images to describe, comma separated: rgb, canny, segment, depth.
    #[arg(long, default_value = Attribute::DEFAULT_LIST)]
    pub attributes: AttributeList,
    /// Where to write the bundle.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub attribute_options: AttributeOptions,
    /// Worker threads (each with its own models; OpenCV then uses one thread each).
    #[arg(long, default_value_t = gcnloc_offline::workers())]
    pub workers: usize,
    /// How the descriptors are stored: f32, i8 (a quarter of the memory and of the bytes a
    /// query reads, the values rounded; docs/performance.md), or auto: i8 for a map of
    /// 10,000 images or more, f32 below.
    #[arg(long, default_value = Storage::DEFAULT, value_parser = parse_storage_option)]
    pub storage: StorageChoice,
    /// The descriptor cache: a build-map that was interrupted, run again, describes only
    /// the frames it had not reached.
    #[command(flatten)]
    pub cache: CacheArgs,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
}

impl BuildMapArgs {
    pub fn recipe(&self) -> Result<MapRecipe, BoxError> {
        Ok(MapRecipe {
            teacher: self.teacher.clone(),
            attributes: self.attributes.0.clone(),
            settings: self.attribute_options.settings()?,
            workers: self.workers,
            storage: self.storage.0,
            ground_truth: self.ground_truth.clone(),
        })
    }
}

pub fn run(a: &BuildMapArgs) -> Result<(), BoxError> {
    let started = Instant::now();
    let cache = a.cache.open();
    let recipe = a.recipe()?;
    // An unknown teacher is refused before the dataset is read.
    recipe.check_teacher()?;
    let gt = &a.ground_truth;
    let map = Traversal::open(&a.dataset, &gt.class_settings())?;
    let bundle = build_bundle(&map, &recipe, cache.as_ref())?;
    a.cache.finish(cache.as_ref(), "build-map");
    bundle.write(&a.out).map_err(failed)?;
    eprintln!(
        "build-map: wrote {} ({} frames × {} attributes × {} values) in {:.1} s; map id {:08x}",
        a.out.display(),
        bundle.frames.len(),
        bundle.attributes.len(),
        bundle.attributes.first().map_or(0, |x| x.dim),
        started.elapsed().as_secs_f64(),
        bundle.map_id()
    );
    Ok(())
}
