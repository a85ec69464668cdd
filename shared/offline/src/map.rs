//! A map bundle made in process: the map traversal's frames that are in a place class,
//! the teacher fitted on them if it learns, every frame described for each attribute, and
//! the classes and frames written beside the descriptors.

use crate::cache::DescriptorCache;
use crate::describe::{AttributeMaker, Describer, View};
use crate::BoxError;
use gcnloc_contract::attributes::{AttributeSettings, AttributeSize};
use gcnloc_contract::map::{
    AttributeDescriptors, Descriptors, MapBundle, MapClass, MapFrame, Storage,
};
use gcnloc_contract::messages::Attribute;
use gcnloc_contract::pose::{MapFramePosition, MapPlaces};
use gcnloc_teacher::create;
use gcnloc_truth::dataset::decode_all;
use gcnloc_truth::places::Label;
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};

/// What a map bundle is made from, beside the map traversal: the teacher, the attributes and how
/// their images are made.
#[derive(Debug, Clone)]
pub struct MapRecipe {
    pub teacher: String,
    pub attributes: Vec<Attribute>,
    pub settings: AttributeSettings,
    pub workers: usize,
    /// `None`: by the map's size (`Storage::for_map`).
    pub storage: Option<Storage>,
    pub ground_truth: GroundTruthArgs,
}

impl MapRecipe {
    /// Refuses a teacher spec no teacher answers to (`auto`, chosen by the map, aside)
    /// before anything is read.
    pub fn check_teacher(&self) -> Result<(), BoxError> {
        if self.teacher != "auto" {
            create(&self.teacher)?;
        }
        Ok(())
    }
}

/// `spec` with an `onnx:` model's file as an absolute path (what a bundle records as the spec
/// it was built with, so that a reader in another folder finds the model).
pub fn absolute_spec(spec: &str) -> String {
    let Some(rest) = spec.strip_prefix("onnx:") else {
        return spec.to_string();
    };
    let end = rest.find([',', '+']).unwrap_or(rest.len());
    let (file, options) = rest.split_at(end);
    match std::path::absolute(file) {
        Ok(abs) => format!("onnx:{}{options}", abs.display()),
        Err(_) => spec.to_string(),
    }
}

/// Fits the teacher on each attribute's map images if it learns (NetVLAD); the states, one
/// per attribute (empty for training-free teachers).
fn fit_teacher(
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
            let (iw, ih) = maker.size_of(attr, w, h);
            images.push((maker.image(attr, &rgb, w, h)?, iw, ih));
        }
        let mut t = create(teacher)?;
        t.fit(&images)?;
        states.push(t.state());
    }
    Ok(states)
}

/// The map bundle of traversal `map` by recipe `a` and every teacher of `more` after the
/// recipe's own, each describing the same map images with the same attribute images (a
/// bundle of several teachers, for a student that reads them all).
pub fn build_bundle_of_teachers(
    map: &Traversal,
    a: &MapRecipe,
    more: &[String],
    cache: Option<&DescriptorCache>,
) -> Result<MapBundle, BoxError> {
    let first = build_bundle(map, a, cache)?;
    let others = more
        .iter()
        .map(|t| {
            let recipe = MapRecipe {
                teacher: t.clone(),
                ..a.clone()
            };
            build_bundle(map, &recipe, cache)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(first.with_teachers(others)?)
}

/// The map bundle of traversal `map` by recipe `a` (without a student), made in process.
pub fn build_bundle(
    map: &Traversal,
    a: &MapRecipe,
    cache: Option<&DescriptorCache>,
) -> Result<MapBundle, BoxError> {
    let attributes = &a.attributes;
    let gt = &a.ground_truth;
    let classes = map.own_classes(gt.min_map_images);
    let frames: Vec<usize> = (0..map.frames().len())
        .filter(|&k| matches!(classes.label(&map.keys[k]), Label::Class(_)))
        .collect();
    if frames.is_empty() {
        return Err(format!(
            "{}: no frame is in a class with {} or more map images",
            map.reader().describe(),
            gt.min_map_images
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
    // `--attribute-size map`: the size of the map's first frame, recorded in the bundle.
    let mut settings = a.settings.clone();
    if settings.attribute_size == AttributeSize::Map {
        let (w, h, _) = decode_all(map.reader().image(&map.frames()[frames[0]])?)?;
        settings.attribute_size = AttributeSize::At(w, h);
    }
    let states = fit_teacher(map, &frames, teacher, attributes, &settings)?;
    let views: Vec<View> = attributes.iter().map(|&a| View::Whole(a)).collect();
    let results = Describer {
        traversal: map,
        teacher,
        views: &views,
        states: &states,
        settings: &settings,
        augment: None,
        cache,
        workers,
    }
    .describe(&frames, "frames")?;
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
        attribute_settings: settings,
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
                // Absolute, so that a reader of the bundle (`gcnloc map info`, an outside
                // teacher) finds the frames from any folder.
                path: std::path::absolute(&map.frames()[*k].path)
                    .unwrap_or_else(|_| map.frames()[*k].path.clone()),
                class: classes.id(&map.keys[*k]).expect("kept frames have a class"),
            })
            .collect(),
        places: MapPlaces::from_frames(
            &results
                .iter()
                .map(|(k, _)| MapFramePosition {
                    class: classes.id(&map.keys[*k]).expect("kept frames have a class"),
                    position: map.frames()[*k].position,
                    odometry_m: map.frames()[*k].odometry_m,
                })
                .collect::<Vec<_>>(),
            classes.len(),
        ),
        attributes: attrs,
        more_teachers: Vec::new(),
        student: None,
        built_with: Some(absolute_spec(teacher)),
    };
    Ok(bundle)
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_onnx_models_file_is_recorded_as_an_absolute_path() {
        let abs = super::absolute_spec("onnx:models/m.onnx,size=64x32,l2");
        let cwd = std::env::current_dir().unwrap();
        assert_eq!(
            abs,
            format!("onnx:{},size=64x32,l2", cwd.join("models/m.onnx").display())
        );
        assert_eq!(
            super::absolute_spec("onnx:/a/m.onnx+pca=8"),
            "onnx:/a/m.onnx+pca=8"
        );
        assert_eq!(super::absolute_spec("hog+pca=256"), "hog+pca=256");
    }
}
