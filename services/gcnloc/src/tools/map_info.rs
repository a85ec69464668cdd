//! `gcnloc map info`: what a map bundle holds — its id (the `producer_id` its rank vectors
//! carry), classes, teacher, attributes and how their images were made, the student, and
//! every map frame with its file and class — for people, or as JSON for an outside client
//! (docs/protocol.md).

use crate::error::BoxError;
use gcnloc_contract::attributes::AttributeSettings;
use gcnloc_contract::graph::GraphSpec;
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::pose::PlacePose;
use gcnloc_offline::student_data;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct MapInfoArgs {
    /// The map bundle (`gcnloc build-map`).
    pub bundle: PathBuf,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize, Debug)]
pub struct AttributeInfo {
    pub attribute: String,
    /// Values per descriptor.
    pub dim: usize,
    /// How the descriptors are stored: f32 or i8 (`build-map --storage`).
    pub storage: &'static str,
    /// Bytes of the stored descriptors (the bulk of the teacher's memory).
    pub descriptor_bytes: usize,
    /// Values of what the teacher learned from this attribute's map images (0: none).
    pub teacher_state_values: usize,
}

#[derive(Serialize, Debug)]
pub struct TeacherInfo {
    pub teacher: String,
    pub attributes: Vec<AttributeInfo>,
}

fn attribute_infos(
    attributes: &[gcnloc_contract::map::AttributeDescriptors],
) -> Vec<AttributeInfo> {
    attributes
        .iter()
        .map(|x| AttributeInfo {
            attribute: x.attribute.clone(),
            dim: x.dim,
            storage: x.descriptors.storage().name(),
            descriptor_bytes: x.descriptors.bytes(),
            teacher_state_values: x.teacher_state.len(),
        })
        .collect()
}

#[derive(Serialize, Debug)]
pub struct StudentInfo {
    pub graph: GraphSpec,
    pub images_per_node: usize,
    pub node_values: usize,
    pub model_bytes: usize,
    /// CRC-32 of the model, the `producer_id` of the gcn service's localizations (8 hex
    /// digits).
    pub model_id: String,
    /// The default student's calibration: temperature, and the probability below which it
    /// answers "I don't know" (`abstain_below`, the live `localization`'s `unknown`), fitted on
    /// held-out map sequences. None for the paper's GCN (it never abstains).
    pub calibration: Option<student_data::Calibration>,
}

#[derive(Serialize, Debug)]
pub struct FrameInfo {
    pub dataset_index: u64,
    pub path: PathBuf,
    pub class: u32,
}

#[derive(Serialize, Debug)]
pub struct MapInfo {
    pub file: PathBuf,
    /// Bytes on disk.
    pub bytes: u64,
    pub format_version: u32,
    /// The id every rank vector of this map carries in `producer_id` (8 hex digits).
    pub map_id: String,
    pub dataset: String,
    pub teacher: String,
    pub class_settings: String,
    /// Place classes: the length of a class rank vector.
    pub classes: usize,
    pub attributes: Vec<AttributeInfo>,
    /// The further teachers of a map of several (`build-map --teacher A --teacher B`), each
    /// with its descriptors; empty for a map of one.
    pub more_teachers: Vec<TeacherInfo>,
    /// How the attribute images were made.
    pub settings: AttributeSettings,
    pub student: Option<StudentInfo>,
    /// The origin of the places' local frame (the first map frame's latitude, longitude); null
    /// when the map has no positions (its poses then give the distance along the route).
    pub origin: Option<(f64, f64)>,
    /// Where each class is, by class id (the `pose` of an answer; docs/protocol.md).
    pub places: Vec<PlacePose>,
    pub frames: Vec<FrameInfo>,
}

pub fn info(a: &MapInfoArgs) -> Result<MapInfo, BoxError> {
    let bundle = MapBundle::read(&a.bundle)?;
    let bytes = std::fs::metadata(&a.bundle)
        .map_err(|e| format!("{}: {e}", a.bundle.display()))?
        .len();
    Ok(MapInfo {
        file: a.bundle.clone(),
        bytes,
        format_version: gcnloc_contract::bundle::FORMAT_VERSION,
        map_id: format!("{:08x}", bundle.map_id()),
        dataset: bundle.dataset.clone(),
        teacher: bundle.teacher.clone(),
        class_settings: bundle.class_settings.clone(),
        classes: bundle.classes.len(),
        attributes: attribute_infos(&bundle.attributes),
        more_teachers: bundle
            .more_teachers
            .iter()
            .map(|t| TeacherInfo {
                teacher: t.teacher.clone(),
                attributes: attribute_infos(&t.attributes),
            })
            .collect(),
        settings: bundle.attribute_settings.clone(),
        student: match &bundle.student {
            Some(s) => Some(StudentInfo {
                graph: s.graph.clone(),
                images_per_node: s.images_per_node,
                node_values: s.node_values,
                model_bytes: s.model.len(),
                model_id: format!("{:08x}", crc32fast::hash(&s.model)),
                calibration: student_data::calibration(s)
                    .map_err(|e| format!("{}: {e}", a.bundle.display()))?,
            }),
            None => None,
        },
        origin: bundle.places.origin,
        places: bundle.places.places.clone(),
        frames: bundle
            .frames
            .iter()
            .map(|f| FrameInfo {
                dataset_index: f.dataset_index,
                path: f.path.clone(),
                class: f.class,
            })
            .collect(),
    })
}

/// The summary for people.
pub fn render(m: &MapInfo) -> String {
    let mut out = format!(
        "{} ({} bytes, format {})\n  map id     {}\n  dataset    {}\n  teacher    {}\n  classes    {} ({})\n  frames     {}\n",
        m.file.display(),
        m.bytes,
        m.format_version,
        m.map_id,
        m.dataset,
        m.teacher,
        m.classes,
        m.class_settings,
        m.frames.len()
    );
    let attribute_lines = |out: &mut String, attributes: &[AttributeInfo]| {
        for a in attributes {
            *out += &format!(
                "  attribute  {} ({} values per descriptor, {}, {} bytes{})\n",
                a.attribute,
                a.dim,
                a.storage,
                a.descriptor_bytes,
                match a.teacher_state_values {
                    0 => String::new(),
                    n => format!(", teacher state of {n} values"),
                }
            );
        }
    };
    attribute_lines(&mut out, &m.attributes);
    for (i, t) in m.more_teachers.iter().enumerate() {
        out += &format!("  teacher {}  {}\n", i + 2, t.teacher);
        attribute_lines(&mut out, &t.attributes);
    }
    let s = &m.settings;
    out += &format!(
        "  made with  {}, segment size {}, {}\n",
        s.canny, s.segment_size, s.depth
    );
    out += &match m.origin {
        Some((lat, lon)) => format!(
            "  places     centres, headings and extents in metres east and north of {lat:.7}, {lon:.7}\n"
        ),
        None => "  places     no positions: poses give the distance along the route\n".into(),
    };
    out += &match &m.student {
        Some(st) => format!(
            "  student    {} over {} (W {}, {} values per node, {} images per node), model {} ({} bytes)\n",
            st.graph.kind.name(),
            gcnloc_contract::messages::Attribute::list_name(&st.graph.attributes),
            st.graph.window,
            st.node_values,
            st.images_per_node,
            st.model_id,
            st.model_bytes
        ),
        None => "  student    none (gcnloc train)\n".to_string(),
    };
    if let Some(c) = m.student.as_ref().and_then(|s| s.calibration.as_ref()) {
        // Six decimals: calibrated probabilities near 1 differ in the fifth.
        out += &format!(
            "  calibrated temperature {:.4}, abstains below {:.6} (on {} held-out map sequences: \
             precision {:.3}, {:.1} % of the known places answered right)\n",
            c.temperature,
            c.abstain_below,
            c.held_out,
            c.precision,
            100.0 * c.answered
        );
    }
    out
}
