//! `gcnloc build-map`: describes every map frame with the teacher, for each attribute, and
//! writes the map bundle.
//!
//! The attribute images are made in process by the same library code the services run
//! (Canny, segmentation rendered in Cityscapes colours at the frame's size, depth), so a
//! map built here matches what the live pipeline publishes. Frames are shared between
//! worker threads (frame k to worker k mod N), each with its own teacher and models.

use crate::offline::augment::{Augment, VERSION};
use gcnloc_canny::CannyFilter;
use gcnloc_depth::MonoDepth;
use gcnloc_segment::{Segmenter, WorkSize};
use gcnloc_shared::attributes::{
    AttributeSettings, CannyParams, Percentiles, DEFAULT_SEGMENT_SIZE,
};
use gcnloc_shared::dataset::decode_all;
use gcnloc_shared::map::{
    parse_storage_option, AttributeDescriptors, Descriptors, MapBundle, MapClass, MapFrame,
    Storage, StorageChoice,
};
use gcnloc_shared::messages::{Attribute, AttributeList};
use gcnloc_shared::places::Label;
use gcnloc_shared::traversal::{GroundTruthArgs, Traversal};
pub use gcnloc_teacher::ranker::View;
use gcnloc_teacher::{create, grey_to_rgb, Teacher};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::BoxError;

#[derive(clap::Args, Debug)]
pub struct BuildMapArgs {
    /// The map traversal (a dataset spec, see `gcnloc dataset info --help`).
    pub dataset: String,
    /// The teacher: hog, thumbnail, netvlad[:k=K,size=WxH] or onnx:<file>[,options], any of
    /// them +pca=D (docs/teachers.md), or auto: hog, and hog+pca=256 for a map of 10,000
    /// images or more. A teacher that learns (netvlad, +pca) is fitted on the map first.
    #[arg(long, default_value = gcnloc_teacher::DEFAULT_TEACHER)]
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
    #[arg(long, default_value_t = super::WORKERS)]
    pub workers: usize,
    /// How the descriptors are stored: f32, i8 (a quarter of the memory and of the bytes a
    /// query reads, the values rounded; docs/performance.md), or auto: i8 for a map of
    /// 10,000 images or more, f32 below.
    #[arg(long, default_value = Storage::DEFAULT, value_parser = parse_storage_option)]
    pub storage: StorageChoice,
    /// The descriptor cache: a build-map that was interrupted, run again, describes only
    /// the frames it had not reached.
    #[command(flatten)]
    pub cache: super::cache::CacheArgs,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
}

impl BuildMapArgs {
    pub fn recipe(&self) -> Result<MapRecipe, BoxError> {
        Ok(MapRecipe {
            dataset: self.dataset.clone(),
            teacher: self.teacher.clone(),
            attributes: self.attributes.0.clone(),
            settings: self.attribute_options.settings()?,
            workers: self.workers,
            storage: self.storage.0,
            ground_truth: self.ground_truth.clone(),
        })
    }
}

/// How the attribute images of a map are made (recorded in the bundle; the live filter
/// services must be started with the same settings, which the launcher checks).
#[derive(clap::Args, Debug, Clone)]
pub struct AttributeOptions {
    /// Working size of the segmentation (as `gcnloc-segment --size`).
    #[arg(long, default_value = DEFAULT_SEGMENT_SIZE)]
    pub segment_size: String,
    /// Canny's lower hysteresis threshold (as `gcnloc-canny --low`).
    #[arg(long, default_value_t = CannyParams::default().low)]
    pub canny_low: f64,
    /// Canny's upper hysteresis threshold (as `gcnloc-canny --high`).
    #[arg(long, default_value_t = CannyParams::default().high)]
    pub canny_high: f64,
    /// The depth percentile that becomes 0 (as `gcnloc-depth --low-percentile`).
    #[arg(long, default_value_t = Percentiles::default().low)]
    pub depth_low_percentile: f32,
    /// The depth percentile that becomes 255 (as `gcnloc-depth --high-percentile`).
    #[arg(long, default_value_t = Percentiles::default().high)]
    pub depth_high_percentile: f32,
}

impl AttributeOptions {
    /// The settings, checked.
    pub fn settings(&self) -> Result<AttributeSettings, BoxError> {
        WorkSize::parse(&self.segment_size).map_err(|e| format!("--segment-size: {e}"))?;
        let depth = Percentiles {
            low: self.depth_low_percentile,
            high: self.depth_high_percentile,
        }
        .check()?;
        Ok(AttributeSettings {
            canny: CannyParams {
                low: self.canny_low,
                high: self.canny_high,
                ..CannyParams::default()
            },
            segment_size: self.segment_size.clone(),
            depth,
        })
    }
}

/// What a map bundle is made from: the map traversal, the teacher, the attributes and how
/// their images are made.
#[derive(Debug, Clone)]
pub struct MapRecipe {
    pub dataset: String,
    pub teacher: String,
    pub attributes: Vec<Attribute>,
    pub settings: AttributeSettings,
    pub workers: usize,
    /// `None`: by the map's size (`Storage::for_map`).
    pub storage: Option<Storage>,
    pub ground_truth: GroundTruthArgs,
}

/// Makes the attribute images of a frame, with the services' library code.
pub struct AttributeMaker {
    canny: CannyFilter,
    segment: Option<Segmenter>,
    depth: Option<MonoDepth>,
}

impl AttributeMaker {
    /// A maker of `attributes` with `settings` (the map bundle's, for a query).
    pub fn new(attributes: &[Attribute], settings: &AttributeSettings) -> Result<Self, BoxError> {
        Ok(Self {
            canny: CannyFilter::new(settings.canny),
            segment: match attributes.contains(&Attribute::Segment) {
                true => Some(Segmenter::load(
                    None,
                    WorkSize::parse(&settings.segment_size)?,
                )?),
                false => None,
            },
            depth: match attributes.contains(&Attribute::Depth) {
                true => Some(MonoDepth::load(None, settings.depth)?),
                false => None,
            },
        })
    }

    /// What besides the frame changes `attribute`'s image (the descriptor cache's key): the
    /// Canny settings; the segmentation's working size and model file; the depth model file
    /// and its percentiles.
    pub fn settings(&self, attribute: Attribute) -> Result<String, BoxError> {
        Ok(match attribute {
            Attribute::Rgb => String::new(),
            Attribute::Canny => format!("{:?}", self.canny.params()),
            Attribute::Segment => {
                let s = self.segment.as_ref().ok_or("segmentation not loaded")?;
                format!(
                    "{:?} {}",
                    s.work_size(),
                    crate::offline::cache::file_hash(s.model_path())?
                )
            }
            Attribute::Depth => {
                let d = self.depth.as_ref().ok_or("depth not loaded")?;
                format!(
                    "{:?} {}",
                    d.percentiles(),
                    crate::offline::cache::file_hash(d.model_path())?
                )
            }
        })
    }

    /// The attribute image of an RGB8 frame, as RGB8 (grey images with R = G = B).
    pub fn image(
        &mut self,
        attribute: Attribute,
        rgb: &[u8],
        w: u32,
        h: u32,
    ) -> Result<Vec<u8>, BoxError> {
        let n = w as usize * h as usize;
        Ok(match attribute {
            Attribute::Rgb => rgb.to_vec(),
            Attribute::Canny => {
                let mut edges = vec![0u8; n];
                self.canny.apply(rgb, w, h, &mut edges)?;
                grey_to_rgb(&edges)
            }
            Attribute::Segment => {
                let seg = self.segment.as_mut().ok_or("segmentation not loaded")?;
                let mut colour = vec![0u8; n * 3];
                seg.segment_into(rgb, w, h, Some(&mut colour), None)?;
                colour
            }
            Attribute::Depth => {
                let mut depth = vec![0u8; n];
                self.depth
                    .as_mut()
                    .ok_or("depth not loaded")?
                    .depth_image(rgb, w, h, &mut depth)?;
                grey_to_rgb(&depth)
            }
        })
    }
}

/// A frame's position in the traversal and its descriptor for each view.
pub type Described = (usize, Vec<Vec<f32>>);

/// What every worker needs to describe its share of the frames.
#[derive(Clone)]
struct Job {
    spec: String,
    gt: GroundTruthArgs,
    teacher: String,
    views: Vec<View>,
    /// The teacher's state per view (empty for training-free teachers).
    states: Vec<Vec<f32>>,
    settings: AttributeSettings,
    /// A change applied to every frame before its attribute images are made.
    augment: Option<Augment>,
}

/// One worker: describes frames `positions` (indices into the traversal) for every view.
fn work(
    job: Job,
    positions: Vec<usize>,
    done: Arc<AtomicUsize>,
) -> Result<Vec<Described>, BoxError> {
    let Job {
        spec,
        gt,
        teacher,
        views,
        states,
        settings,
        augment,
    } = job;
    let data = Traversal::open(&spec, &gt.class_settings())?;
    // One teacher per view: a fitted teacher learned each attribute's map separately.
    let mut teachers: Vec<Box<dyn Teacher>> = Vec::new();
    for state in &states {
        // A spec (build-map) or a bundle's teacher id (the offline paths).
        let mut t = gcnloc_teacher::create_from_id(&teacher)?;
        t.restore(state)?;
        teachers.push(t);
    }
    let attributes: Vec<Attribute> = views.iter().map(|v| v.attribute()).collect();
    let mut maker = AttributeMaker::new(&attributes, &settings)?;
    let cache = crate::offline::cache::get();
    // Per view, what besides the frame goes into its cache key.
    let view_keys: Vec<String> = match cache {
        Some(_) => views
            .iter()
            .zip(&teachers)
            .zip(&states)
            .map(|((&v, t), state)| {
                let state: Vec<u8> = state.iter().flat_map(|x| x.to_le_bytes()).collect();
                Ok(format!(
                    "{v:?}|{}|{}|{}|{}",
                    t.id(),
                    crate::offline::cache::Key::of(&[&state]).hex(),
                    maker.settings(v.attribute())?,
                    augment.map_or(String::new(), |a| a.name())
                ))
            })
            .collect::<Result<_, BoxError>>()?,
        None => Vec::new(),
    };
    let mut out = Vec::with_capacity(positions.len());
    for k in positions {
        let record = &data.frames()[k];
        let (w, h, mut rgb) = decode_all(data.reader().image(record)?)?;
        // A changed copy depends on the frame's position too (its seed): two frames with the
        // same pixels (Nordland's black run-in) are changed differently.
        let seed = match augment {
            Some(_) => [(k as u64).to_le_bytes(), (VERSION as u64).to_le_bytes()].concat(),
            None => Vec::new(),
        };
        let keys: Vec<crate::offline::cache::Key> = view_keys
            .iter()
            .map(|vk| {
                let size = [w.to_le_bytes(), h.to_le_bytes()].concat();
                crate::offline::cache::Key::of(&[&size, &rgb, vk.as_bytes(), &seed])
            })
            .collect();
        let cached: Vec<Option<Vec<f32>>> = match cache {
            Some(c) => keys
                .iter()
                .zip(&teachers)
                .map(|(key, t)| c.get(key, t.dim()))
                .collect(),
            None => vec![None; views.len()],
        };
        if cached.iter().all(Option::is_some) {
            out.push((k, cached.into_iter().flatten().collect()));
            done.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        if let Some(a) = augment {
            rgb = a.apply(&rgb, w, h, k as u64);
        }
        let mut per_view = Vec::with_capacity(views.len());
        for (i, (&v, t)) in views.iter().zip(&mut teachers).enumerate() {
            if let Some(d) = &cached[i] {
                per_view.push(d.clone());
                continue;
            }
            let mut d = vec![0f32; t.dim()];
            let image = match v {
                View::Whole(a) => maker.image(a, &rgb, w, h)?,
                View::RgbBox(_) => rgb.clone(),
            };
            v.describe(t.as_mut(), &image, w, h, &mut d)?;
            if let (Some(c), Some(key)) = (cache, keys.get(i)) {
                c.put(key, &d);
            }
            per_view.push(d);
        }
        out.push((k, per_view));
        done.fetch_add(1, Ordering::Relaxed);
    }
    Ok(out)
}

/// Describes frames `frames` (indices into the traversal `spec`) for every view, on
/// `workers` threads, with a progress bar labelled `what`; results in `frames` order. With
/// `augment`, each frame is changed first (the default student's training images).
#[allow(clippy::too_many_arguments)]
pub fn describe(
    spec: &str,
    gt: &GroundTruthArgs,
    teacher: &str,
    views: &[View],
    states: &[Vec<f32>],
    settings: &AttributeSettings,
    augment: Option<Augment>,
    frames: &[usize],
    workers: usize,
    what: &str,
) -> Result<Vec<Described>, BoxError> {
    let workers = workers.clamp(1, 16);
    if workers > 1 {
        opencv::core::set_num_threads(1)?;
    }
    let job = Job {
        spec: spec.to_string(),
        gt: gt.clone(),
        teacher: teacher.to_string(),
        views: views.to_vec(),
        states: states.to_vec(),
        settings: settings.clone(),
        augment,
    };
    let done = Arc::new(AtomicUsize::new(0));
    let handles: Vec<_> = (0..workers)
        .map(|w| {
            let positions: Vec<usize> = frames.iter().copied().skip(w).step_by(workers).collect();
            let (job, done) = (job.clone(), done.clone());
            std::thread::spawn(move || work(job, positions, done))
        })
        .collect();
    let bar = ProgressBar::new(frames.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what}, {{per_sec}}, eta {{eta}}"
        ))
        .expect("template"),
    );
    while handles.iter().any(|h| !h.is_finished()) {
        bar.set_position(done.load(Ordering::Relaxed) as u64);
        std::thread::sleep(Duration::from_millis(200));
    }
    bar.finish_and_clear();
    let mut results = Vec::with_capacity(frames.len());
    for h in handles {
        results.extend(
            h.join()
                .map_err(|_| super::failed("a describing worker panicked"))??,
        );
    }
    let order: std::collections::HashMap<usize, usize> =
        frames.iter().enumerate().map(|(i, &k)| (k, i)).collect();
    results.sort_by_key(|(k, _)| order[k]);
    Ok(results)
}

/// Fits the teacher on each attribute's map images if it learns (NetVLAD); the states, one
/// per attribute (empty for training-free teachers).
fn fit(
    map: &Traversal,
    frames: &[usize],
    teacher: &str,
    attributes: &[Attribute],
    settings: &AttributeSettings,
) -> Result<Vec<Vec<f32>>, BoxError> {
    let probe = create(teacher)?;
    if !probe.needs_fit() {
        return Ok(vec![Vec::new(); attributes.len()]);
    }
    let step = frames.len().div_ceil(probe.fit_images().max(1)).max(1);
    let picked: Vec<usize> = frames.iter().copied().step_by(step).collect();
    eprintln!(
        "build-map: fitting {teacher} on {} map images per attribute ...",
        picked.len()
    );
    let mut maker = AttributeMaker::new(attributes, settings)?;
    let mut states = Vec::new();
    for &attr in attributes {
        let mut images = Vec::new();
        for &k in &picked {
            let (w, h, rgb) = decode_all(map.reader().image(&map.frames()[k])?)?;
            images.push((maker.image(attr, &rgb, w, h)?, w, h));
        }
        let mut t = create(teacher)?;
        t.fit(&images)?;
        states.push(t.state());
    }
    Ok(states)
}

pub fn run(a: &BuildMapArgs) -> Result<(), BoxError> {
    let started = Instant::now();
    a.cache.configure()?;
    let bundle = build_bundle(&a.recipe()?)?;
    if let Some(c) = super::cache::get() {
        eprintln!("build-map: cache: {}", c.summary());
    }
    bundle.write(&a.out).map_err(super::failed)?;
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

/// The map bundle of recipe `a` (without a student), made in process.
pub fn build_bundle(a: &MapRecipe) -> Result<MapBundle, BoxError> {
    let attributes = &a.attributes;
    // An unknown teacher is refused before the dataset is read.
    if a.teacher != "auto" {
        create(&a.teacher)?;
    }
    let gt = a.ground_truth.clone();
    let map = Traversal::open(&a.dataset, &gt.class_settings())?;
    let classes = map.own_classes(gt.min_map_images);
    let frames: Vec<usize> = (0..map.frames().len())
        .filter(|&k| matches!(classes.label(&map.keys[k]), Label::Class(_)))
        .collect();
    if frames.is_empty() {
        return Err(format!(
            "{}: no frame is in a class with {} or more map images",
            a.dataset, gt.min_map_images
        )
        .into());
    }
    let teacher = gcnloc_teacher::for_map(&a.teacher, frames.len());
    let storage = a.storage.unwrap_or(Storage::for_map(frames.len()));
    let probe = create(teacher)?;
    let workers = a.workers.clamp(1, 16);
    eprintln!(
        "build-map: {} — {} frames in {} classes, teacher {}, attributes {}, {} storage, \
         {workers} workers",
        map.reader().describe(),
        frames.len(),
        classes.len(),
        probe.id(),
        Attribute::list_name(attributes),
        storage.name()
    );
    let states = fit(&map, &frames, teacher, attributes, &a.settings)?;
    let views: Vec<View> = attributes.iter().map(|&a| View::Whole(a)).collect();
    let results = describe(
        &a.dataset,
        &gt,
        teacher,
        &views,
        &states,
        &a.settings,
        None,
        &frames,
        workers,
        "frames",
    )?;
    let dim = probe.dim();
    let attrs = attributes
        .iter()
        .enumerate()
        .map(|(i, attr)| AttributeDescriptors {
            attribute: attr.name().to_string(),
            dim,
            descriptors: Descriptors::store(
                results
                    .iter()
                    .flat_map(|(_, d)| d[i].iter().copied())
                    .collect(),
                dim,
                storage,
            ),
            teacher_state: states[i].clone(),
        })
        .collect();
    let bundle = MapBundle {
        dataset: map.reader().describe(),
        teacher: probe.id(),
        attribute_settings: a.settings.clone(),
        class_settings: format!(
            "{:?} cell {}° runs {} min {}",
            map.scheme, gt.cell_deg, gt.run_length, gt.min_map_images
        ),
        classes: classes
            .classes()
            .iter()
            .map(|c| MapClass {
                key: c.key,
                map_images: c.map_images,
            })
            .collect(),
        frames: results
            .iter()
            .map(|(k, _)| MapFrame {
                dataset_index: map.frames()[*k].index,
                path: map.frames()[*k].path.clone(),
                class: classes.id(&map.keys[*k]).expect("kept frames have a class"),
            })
            .collect(),
        attributes: attrs,
        student: None,
    };
    Ok(bundle)
}
