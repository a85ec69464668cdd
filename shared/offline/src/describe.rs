//! Describing frames: each frame's attribute images, made in process by the same library code
//! the services run (Canny, segmentation rendered in Cityscapes colours at the frame's size,
//! depth), described by the teacher for each view, through the descriptor cache. A map built
//! from these matches what the live pipeline publishes. Frames are shared between worker
//! threads (frame k to worker k mod N), each with its own teacher and models.

use crate::augment::{Augment, VERSION};
use crate::cache::{DescriptorCache, Key};
use crate::BoxError;
use gcnloc_canny::CannyFilter;
use gcnloc_contract::attributes::{AttributeSettings, AttributeSize, CannyParams, Percentiles};
use gcnloc_contract::messages::Attribute;
use gcnloc_depth::MonoDepth;
use gcnloc_segment::{Segmenter, WorkSize};
pub use gcnloc_teacher::ranker::View;
use gcnloc_teacher::{grey_to_rgb, Teacher};
use gcnloc_truth::dataset::decode_all;
use gcnloc_truth::traversal::Traversal;
use gcnloc_vision::AtSize;
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

/// How the attribute images of a map are made (recorded in the bundle; the live filter
/// services must be started with the same settings, which the launcher checks).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct AttributeOptions {
    /// Working size of the segmentation (as `gcnloc-segment --size`).
    #[cfg_attr(feature = "cli", arg(long, default_value = gcnloc_contract::attributes::DEFAULT_SEGMENT_SIZE))]
    pub segment_size: String,
    /// Canny's lower hysteresis threshold (as `gcnloc-canny --low`).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = CannyParams::default().low))]
    pub canny_low: f64,
    /// Canny's upper hysteresis threshold (as `gcnloc-canny --high`).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = CannyParams::default().high))]
    pub canny_high: f64,
    /// The size the attribute images (Canny, segmentation, depth) are made at, every frame
    /// resized to it first: `map` (the map's first frame's size, recorded in the bundle; live,
    /// `gcnloc run` makes the attribute services follow it), `frame` (each frame at its own
    /// size) or WxH.
    #[cfg_attr(feature = "cli", arg(long, default_value = "map", value_parser = AttributeSize::parse))]
    pub attribute_size: AttributeSize,
    /// The depth percentile that becomes 0 (as `gcnloc-depth --low-percentile`).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = Percentiles::default().low))]
    pub depth_low_percentile: f32,
    /// The depth percentile that becomes 255 (as `gcnloc-depth --high-percentile`).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = Percentiles::default().high))]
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
            attribute_size: self.attribute_size,
            segment_size: self.segment_size.clone(),
            depth,
        })
    }
}

/// Makes the attribute images of a frame, with the services' library code.
pub struct AttributeMaker {
    canny: CannyFilter,
    attribute_size: AttributeSize,
    at_size: AtSize,
    segment: Option<Segmenter>,
    depth: Option<MonoDepth>,
}

impl AttributeMaker {
    /// A maker of `attributes` with `settings` (the map bundle's, for a query).
    pub fn new(attributes: &[Attribute], settings: &AttributeSettings) -> Result<Self, BoxError> {
        Ok(Self {
            canny: CannyFilter::new(settings.canny),
            attribute_size: settings.attribute_size,
            at_size: AtSize::default(),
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
    /// version of the code that makes it; the Canny settings; the segmentation's working size
    /// and model file; the depth model file and its percentiles.
    pub fn settings(&self, attribute: Attribute) -> Result<String, BoxError> {
        Ok(match attribute {
            Attribute::Rgb => String::new(),
            Attribute::Canny => {
                format!("canny/{} {:?}", gcnloc_canny::VERSION, self.canny.params())
            }
            Attribute::Segment => {
                let s = self.segment.as_ref().ok_or("segmentation not loaded")?;
                format!(
                    "segment/{} {:?} {}",
                    gcnloc_segment::VERSION,
                    s.work_size(),
                    crate::cache::file_hash(s.model_path())?
                )
            }
            Attribute::Depth => {
                let d = self.depth.as_ref().ok_or("depth not loaded")?;
                format!(
                    "depth/{} {:?} {}",
                    gcnloc_depth::VERSION,
                    d.percentiles(),
                    crate::cache::file_hash(d.model_path())?
                )
            }
        })
    }

    /// The size `attribute`'s image of a `w × h` frame is made at (the map's
    /// [`AttributeSize`]; RGB stays the frame, which the teacher describes at its own size).
    pub fn size_of(&self, attribute: Attribute, w: u32, h: u32) -> (u32, u32) {
        match attribute {
            Attribute::Rgb => (w, h),
            _ => self.attribute_size.of(w, h),
        }
    }

    /// The attribute image of an RGB8 frame, as RGB8 (grey images with R = G = B), at
    /// [`AttributeMaker::size_of`]: the frame is resized to it first.
    pub fn image(
        &mut self,
        attribute: Attribute,
        rgb: &[u8],
        w: u32,
        h: u32,
    ) -> Result<Vec<u8>, BoxError> {
        // The frame itself where it is the size already (RGB always is).
        let (w0, h0) = (w, h);
        let (w, h) = self.size_of(attribute, w, h);
        let rgb = self.at_size.frame(rgb, (w0, h0), (w, h))?;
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

/// How to describe frames of one traversal: the teacher (a spec, or a bundle's teacher id),
/// the views with the teacher's state for each (empty for training-free teachers), how the
/// attribute images are made, an optional change applied to every frame first (the default
/// student's training images), the cache and the worker threads.
#[derive(Clone, Copy)]
pub struct Describer<'a> {
    pub traversal: &'a Traversal,
    pub teacher: &'a str,
    pub views: &'a [View],
    pub states: &'a [Vec<f32>],
    pub settings: &'a AttributeSettings,
    pub augment: Option<Augment>,
    pub cache: Option<&'a DescriptorCache>,
    pub workers: usize,
}

impl Describer<'_> {
    /// Describes frames `frames` (indices into the traversal) for every view, on the worker
    /// threads, with a progress bar labelled `what`; results in `frames` order.
    pub fn describe(&self, frames: &[usize], what: &str) -> Result<Vec<Described>, BoxError> {
        let workers = self.workers.clamp(1, 16);
        if workers > 1 {
            opencv::core::set_num_threads(1)?;
        }
        let done = AtomicUsize::new(0);
        let bar = ProgressBar::new(frames.len() as u64);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what}, {{per_sec}}, eta {{eta}}"
            ))
            .expect("template"),
        );
        let parts = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..workers)
                .map(|w| {
                    let positions: Vec<usize> =
                        frames.iter().copied().skip(w).step_by(workers).collect();
                    let done = &done;
                    scope.spawn(move || self.work(positions, done))
                })
                .collect();
            while handles.iter().any(|h| !h.is_finished()) {
                bar.set_position(done.load(Ordering::Relaxed) as u64);
                std::thread::sleep(Duration::from_millis(200));
            }
            handles.into_iter().map(|h| h.join()).collect::<Vec<_>>()
        });
        bar.finish_and_clear();
        let mut results = Vec::with_capacity(frames.len());
        for part in parts {
            results.extend(part.map_err(|_| crate::failed("a describing worker panicked"))??);
        }
        let order: std::collections::HashMap<usize, usize> =
            frames.iter().enumerate().map(|(i, &k)| (k, i)).collect();
        results.sort_by_key(|(k, _)| order[k]);
        Ok(results)
    }

    /// One worker: describes frames `positions` (indices into the traversal) for every view.
    fn work(&self, positions: Vec<usize>, done: &AtomicUsize) -> Result<Vec<Described>, BoxError> {
        let (views, augment, cache) = (self.views, self.augment, self.cache);
        let data = self.traversal;
        // One teacher per view: a fitted teacher learned each attribute's map separately.
        let mut teachers: Vec<Box<dyn Teacher>> = Vec::new();
        for state in self.states {
            // A spec (build-map) or a bundle's teacher id (the offline paths).
            let mut t = gcnloc_teacher::create_from_id(self.teacher)?;
            t.restore(state)?;
            teachers.push(t);
        }
        let attributes: Vec<Attribute> = views.iter().map(|v| v.attribute()).collect();
        let mut maker = AttributeMaker::new(&attributes, self.settings)?;
        // The cache folder of this teacher's entries.
        let group = gcnloc_teacher::project::short_id(self.teacher);
        // Per view, what besides the frame goes into its cache key.
        let view_keys: Vec<String> = match cache {
            Some(_) => views
                .iter()
                .zip(&teachers)
                .zip(self.states)
                .map(|((&v, t), state)| {
                    let state: Vec<u8> = state.iter().flat_map(|x| x.to_le_bytes()).collect();
                    Ok(format!(
                        "{v:?}|{}|{}|{}|{}|{}",
                        t.id(),
                        t.version(),
                        Key::of(&[&state]).hex(),
                        maker.settings(v.attribute())?,
                        augment.map_or(String::new(), |a| a.name())
                    ))
                })
                .collect::<Result<_, BoxError>>()?,
            None => Vec::new(),
        };
        // The slow attribute images (segmentation, depth) are cached too, keyed by the
        // pixels they are made from and how they are made but not the teacher: every teacher
        // of an eval reads the images the first one made. Per view, how (None: not cached).
        let image_keys: Vec<Option<String>> = match cache {
            Some(_) => views
                .iter()
                .map(|&v| match v {
                    View::Whole(a @ (Attribute::Segment | Attribute::Depth)) => {
                        maker.settings(a).map(Some)
                    }
                    _ => Ok(None),
                })
                .collect::<Result<_, BoxError>>()?,
            None => vec![None; views.len()],
        };
        let mut out = Vec::with_capacity(positions.len());
        for k in positions {
            let record = &data.frames()[k];
            let (w, h, mut rgb) = decode_all(data.reader().image(record)?)?;
            // A changed copy depends on the frame's position too (its seed): two frames with
            // the same pixels (Nordland's black run-in) are changed differently.
            let seed = match augment {
                Some(_) => [(k as u64).to_le_bytes(), (VERSION as u64).to_le_bytes()].concat(),
                None => Vec::new(),
            };
            let keys: Vec<Key> = view_keys
                .iter()
                .zip(views)
                .map(|(vk, &v)| {
                    let mut size = [w.to_le_bytes(), h.to_le_bytes()].concat();
                    // A view made at another size than the frame's is another image.
                    if let View::Whole(a) = v {
                        let (aw, ah) = maker.size_of(a, w, h);
                        if (aw, ah) != (w, h) {
                            size.extend([aw.to_le_bytes(), ah.to_le_bytes()].concat());
                        }
                    }
                    Key::of(&[&size, &rgb, vk.as_bytes(), &seed])
                })
                .collect();
            let cached: Vec<Option<Vec<f32>>> = match cache {
                Some(c) => keys
                    .iter()
                    .zip(&teachers)
                    .map(|(key, t)| c.get(&group, key, t.dim()))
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
                let (image, (iw, ih)) = match v {
                    View::Whole(a) => {
                        let (iw, ih) = maker.size_of(a, w, h);
                        let image = match (cache, &image_keys[i]) {
                            (Some(c), Some(made)) => {
                                // The frame as it is now (changed, for a changed copy).
                                let size = [w, h, iw, ih].map(u32::to_le_bytes).concat();
                                let key = Key::of(&[&size, &rgb, made.as_bytes()]);
                                let len = iw as usize * ih as usize * 3;
                                match c.get_image(&key, len) {
                                    Some(image) => image,
                                    None => {
                                        let image = maker.image(a, &rgb, w, h)?;
                                        c.put_image(&key, &image);
                                        image
                                    }
                                }
                            }
                            _ => maker.image(a, &rgb, w, h)?,
                        };
                        (image, (iw, ih))
                    }
                    View::RgbBox(_) => (rgb.clone(), (w, h)),
                };
                v.describe(t.as_mut(), &image, iw, ih, &mut d)?;
                if let (Some(c), Some(key)) = (cache, keys.get(i)) {
                    c.put(&group, key, &d);
                }
                per_view.push(d);
            }
            out.push((k, per_view));
            done.fetch_add(1, Ordering::Relaxed);
        }
        Ok(out)
    }
}
