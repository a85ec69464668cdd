//! `gcnloc build-map`: describes every map frame with the teacher, for each attribute, and
//! writes the map bundle ([`gcnloc_offline::map`]).

use gcnloc_contract::map::{parse_storage_option, Storage, StorageChoice};
use gcnloc_contract::messages::{Attribute, AttributeList};
use gcnloc_offline::cache::CacheArgs;
use gcnloc_offline::describe::AttributeOptions;
use gcnloc_offline::map::{build_bundle_of_teachers, MapRecipe};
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
    /// Given again (`--teacher hog --teacher onnx:models/nordland-cnn.onnx,size=64x32,l2`),
    /// every teacher describes the map images and the bundle keeps each one's descriptors,
    /// for a default student that reads all their nearest images (`gcnloc train`).
    #[arg(long, default_value = gcnloc_offline::DEFAULT_TEACHER)]
    pub teacher: Vec<String>,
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
    /// The teachers after the first, each given once (the same teacher twice would be the
    /// same lists twice).
    pub fn more_teachers(&self) -> Result<Vec<String>, BoxError> {
        for (i, t) in self.teacher.iter().enumerate() {
            if self.teacher[..i].contains(t) {
                return Err(format!("--teacher {t} is given twice").into());
            }
        }
        Ok(self.teacher.iter().skip(1).cloned().collect())
    }

    /// The recipe of the first teacher (the others are [`BuildMapArgs::more_teachers`]).
    pub fn recipe(&self) -> Result<MapRecipe, BoxError> {
        Ok(MapRecipe {
            teacher: self.teacher.first().cloned().unwrap_or_default(),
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
    crate::error::out_folder("--out", &a.out)?;
    let cache = a.cache.open();
    let recipe = a.recipe()?;
    let more = a.more_teachers()?;
    // An unknown teacher is refused before the dataset is read.
    for teacher in &a.teacher {
        MapRecipe {
            teacher: teacher.clone(),
            ..recipe.clone()
        }
        .check_teacher()?;
    }
    let gt = &a.ground_truth;
    let map = Traversal::open(&a.dataset, &gt.class_settings())?;
    let bundle = build_bundle_of_teachers(&map, &recipe, &more, cache.as_ref())?;
    a.cache.finish(cache.as_ref(), "build-map");
    bundle.write(&a.out).map_err(failed)?;
    let teachers = match bundle.more_teachers.len() {
        0 => String::new(),
        n => format!(", {} teachers", n + 1),
    };
    eprintln!(
        "build-map: wrote {} ({} frames × {} attributes × {} values{teachers}) in {:.1} s; map id {:08x}",
        a.out.display(),
        bundle.frames.len(),
        bundle.attributes.len(),
        bundle.attributes.first().map_or(0, |x| x.dim),
        started.elapsed().as_secs_f64(),
        bundle.map_id()
    );
    Ok(())
}
