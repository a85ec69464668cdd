//! gcnloc-teacher: attribute images → class distances against the map → node-feature
//! vectors on `rank/<attribute>`.

use clap::Parser;
use gcnloc_contract::dataflow::{self, Ports};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::graph::{NodeFeature, SVSL_BOX_IDS};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::{Attribute, AttributeList, FrameHeader, PixelFormat, VectorKind};
use gcnloc_contract::topics::Topic;
use gcnloc_teacher::ranker::{bundle_teacher, settle_specs, Ranker, RankerError, View};
use gcnloc_teacher::{grey_to_rgb, Teacher};
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{exit_with, FrameError, ServiceArgs};
use gcnloc_transport::transport::{Frame, FrameInput, FrameOutput};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Reads the attribute images of every frame (`frame/rgb`, `frame/canny`, `frame/segment`,
/// `frame/depth` — those the map bundle has), describes each with the teacher that built the
/// map, finds the distance to the nearest map image of every place class, and publishes the
/// node-feature vector (C values; by default the reciprocal ranks) on `rank/<attribute>`
/// with the frame's id and stamp and the map's id. Refuses a bundle built by another
/// teacher or without the attributes asked for.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// The map bundle (`gcnloc build-map`).
    #[arg(long)]
    map: PathBuf,
    /// The teacher, as given to `gcnloc build-map` (default: the spec the bundle records, an
    /// `onnx:` model by the absolute path it had; give it here if the model moved). It must
    /// be one that built the map; once per such teacher of a map of several.
    #[arg(long)]
    teacher: Vec<String>,
    /// Attributes to rank, comma separated (default: every attribute of the bundle).
    #[arg(long)]
    attributes: Option<AttributeList>,
    /// The vector published: rr (reciprocal ranks, the paper's), rank, dist or raw.
    #[arg(long, default_value = "rr", value_parser = NodeFeature::parse_node_feature)]
    feature: NodeFeature,
    /// Also rank the CENTER, RIGHT and LEFT boxes of each RGB frame (docs/method.md §5) against
    /// the RGB map, on `rank/rgb-center`, `rank/rgb-right`, `rank/rgb-left`: the nodes of
    /// SVSL graphs.
    #[arg(long)]
    boxes: bool,
    /// Also publish each attribute image's K nearest map images on `images/<attribute>`
    /// (the default student's input), and under the map's second teacher on
    /// `images/<attribute>@2` when its student reads both. Default: as many as the bundle's
    /// student reads (none for the paper's GCN or no student); 0 turns it off.
    #[arg(long)]
    images: Option<usize>,
}

fn main() -> ExitCode {
    exit_with("gcnloc-teacher", run(Args::parse()))
}

/// What the service holds per attribute.
struct Lane {
    attribute: Attribute,
    /// The teacher with what it learned from this attribute's map images.
    teacher: Box<dyn Teacher>,
    ranker: Ranker,
    input: FrameInput,
    output: FrameOutput,
    /// With --boxes, on the RGB lane: the outputs of boxes 1, 2, 3.
    boxes: Vec<(View, FrameOutput)>,
    /// With --images K: the output of the K nearest map images.
    images: Option<(FrameOutput, usize)>,
    /// The map's further teachers whose nearest images the student reads: each with its
    /// ranker over its own descriptors and its `images/<attribute>@N` output.
    more: Vec<MoreTeacher>,
}

/// One more teacher of a lane ([`Lane::more`]).
struct MoreTeacher {
    teacher: Box<dyn Teacher>,
    ranker: Ranker,
    images: FrameOutput,
    descriptor: Vec<f32>,
}

fn run(args: Args) -> Result<(), Failure> {
    args.service.check()?;
    let mut bundle = MapBundle::read(&args.map).map_err(Failure::bad_input)?;
    let in_map = |e: RankerError| Failure::bad_input(format!("{}: {e}", args.map.display()));
    settle_specs(&mut bundle, &args.teacher).map_err(in_map)?;
    let wanted: Vec<Attribute> = match &args.attributes {
        Some(list) => list.0.clone(),
        None => bundle
            .attribute_names()
            .iter()
            .filter_map(|a| Attribute::parse(a))
            .collect(),
    };
    let map_id = bundle.map_id();
    let images = args
        .images
        .unwrap_or(bundle.student.as_ref().map_or(0, |s| s.images_per_node));
    // The teachers whose nearest images are published: the student's, checked to be the
    // map's (the first alone for --images without a student).
    let teachers = match (images, &bundle.student) {
        (0, _) | (_, None) => 1,
        (_, Some(_)) => {
            bundle
                .trained_student(&args.map)
                .map_err(Failure::bad_input)?
                .teachers
        }
    };
    // The further teachers' maps, each its own descriptors.
    let more_maps: Vec<MapBundle> = (1..teachers).filter_map(|i| bundle.of_teacher(i)).collect();
    for &a in &wanted {
        bundle
            .attribute(a)
            .map_err(|e| Failure::bad_input(format!("{}: {e}", args.map.display())))?;
    }
    let why = match &args.attributes {
        Some(_) => "--attributes".to_string(),
        None => format!("the map {} has it", args.map.display()),
    };
    let images_why = match (args.images, images) {
        (_, 0) => None,
        (Some(_), _) => Some("--images".to_string()),
        (None, k) => Some(format!(
            "the student of {} reads the {k} nearest map images",
            args.map.display()
        )),
    };
    // Nearest images of what reads them: with --images, every attribute ranked; for the map's
    // student, the attributes it reads (another attribute's lists, a further teacher's above
    // all, would be work for nobody).
    let imaged: Vec<Attribute> = match (&args.images, &bundle.student) {
        (None, Some(s)) => wanted
            .iter()
            .copied()
            .filter(|a| s.graph.attributes.contains(a))
            .collect(),
        _ => wanted.clone(),
    };
    let imaging = images_why.as_deref().map(|why| (why, &imaged[..]));
    let ports = Ports {
        map: Some(args.map.clone()),
        map_settings: Some(bundle.attribute_settings.clone()),
        ..dataflow::teacher(&wanted, imaging, teachers, args.boxes, &why)
    };
    if args.service.declared(&ports) {
        return Ok(());
    }
    let mut rt = ServiceRuntime::start("teacher", args.service.instance, &args.service.namespace)?;
    let output = |topic: Topic, values: usize| -> Result<FrameOutput, Failure> {
        Ok(rt
            .frame_output(topic, values * 4, args.service.backpressure())?
            .with_id_stride(args.service.instances))
    };
    let mut lanes = Vec::new();
    // One lane per declared input, an attribute's images each.
    for (&attribute, image) in wanted.iter().zip(ports.inputs()) {
        let declared = |t: Topic| ports.outputs().any(|p| p.topic == t);
        let teacher = bundle_teacher(&bundle, attribute).map_err(in_map)?;
        let ranker = Ranker::new(&bundle, attribute, args.feature).map_err(in_map)?;
        let len = ranker.vector_len();
        let boxes = match declared(Topic::RankBox(SVSL_BOX_IDS[0])) && attribute == Attribute::Rgb {
            true => SVSL_BOX_IDS
                .iter()
                .map(|&b| Ok((View::RgbBox(b), output(Topic::RankBox(b), len)?)))
                .collect::<Result<Vec<_>, Failure>>()?,
            false => Vec::new(),
        };
        let more = match declared(Topic::images(attribute, 1)) {
            false => Vec::new(),
            true => more_maps
                .iter()
                .enumerate()
                .map(|(i, map)| {
                    let teacher = bundle_teacher(map, attribute).map_err(in_map)?;
                    let ranker = Ranker::new(map, attribute, args.feature).map_err(in_map)?;
                    Ok(MoreTeacher {
                        descriptor: vec![0f32; teacher.dim()],
                        teacher,
                        ranker,
                        images: output(Topic::images(attribute, i + 1), images)?,
                    })
                })
                .collect::<Result<Vec<_>, Failure>>()?,
        };
        let images = match declared(Topic::images(attribute, 0)) {
            false => None,
            true => Some((output(Topic::images(attribute, 0), images)?, images)),
        };
        lanes.push(Lane {
            attribute,
            images,
            more,
            teacher,
            input: rt.input(image)?,
            output: output(Topic::Rank(attribute), len)?,
            boxes,
            ranker,
        });
    }
    eprintln!(
        "gcnloc-teacher: {} ({} classes, {} frames, map id {map_id:08x}), teacher {}, {} on {}",
        args.map.display(),
        bundle.classes.len(),
        bundle.frames.len(),
        bundle.teachers()[..teachers].join(" and "),
        args.feature.name(),
        lanes
            .iter()
            .map(|l| l.attribute.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    rt.ready()?;
    let mut descriptor = vec![0f32; lanes.first().map_or(0, |l| l.teacher.dim())];
    // Each input is polled in turn; a short wait each keeps every attribute moving.
    let slice = Duration::from_millis(5);
    while rt.keep_running() {
        for lane in &mut lanes {
            let Some(frame) = lane.input.next(slice)? else {
                continue;
            };
            let id = frame.header().frame_id;
            if !args.service.takes(id) {
                continue;
            }
            let started = Instant::now();
            match rank(&frame, lane, &mut descriptor, map_id) {
                Ok(()) => {
                    rt.processed(started, id);
                    rt.published(id);
                }
                Err(e) => {
                    eprintln!(
                        "gcnloc-teacher: skipping {} frame {id}: {e}",
                        lane.attribute.name()
                    );
                    rt.skipped();
                }
            }
        }
        let inputs: Vec<&FrameInput> = lanes.iter().map(|l| &l.input).collect();
        rt.tick(&inputs)?;
    }
    let inputs: Vec<&FrameInput> = lanes.iter().map(|l| &l.input).collect();
    rt.finish(gcnloc_contract::messages::ServiceState::Stopping, &inputs)?;
    Ok(())
}

/// Ranks one attribute image of a frame and publishes its vectors (and with --images its
/// nearest map images, with --boxes those of its boxes).
fn rank(
    frame: &Frame,
    lane: &mut Lane,
    descriptor: &mut [f32],
    map_id: u32,
) -> Result<(), FrameError> {
    let h = frame.header();
    let px = frame.pixels()?;
    let grey;
    let rgb = match h.pixel_format()? {
        PixelFormat::Rgb8 => px,
        PixelFormat::Gray8 => {
            grey = grey_to_rgb(px);
            &grey
        }
        other => return Err(format!("{other:?} pixels, expected Rgb8 or Gray8").into()),
    };
    let whole = View::Whole(lane.attribute);
    whole.describe(lane.teacher.as_mut(), rgb, h.width, h.height, descriptor)?;
    let mut header = h.derived(lane.attribute, PixelFormat::F32);
    header.height = 1;
    header.producer_id = map_id;
    let v = match &lane.images {
        Some((out, k)) => {
            let (ids, v) = lane.ranker.nearest(descriptor, *k)?;
            publish(out, nearest_images(header, *k), &ids)?;
            v
        }
        None => lane.ranker.rank(descriptor)?,
    };
    header.width = v.len() as u32;
    header.feature = lane.ranker.feature() as u32;
    publish(&lane.output, header, &v)?;
    for (view, out) in &lane.boxes {
        view.describe(lane.teacher.as_mut(), rgb, h.width, h.height, descriptor)?;
        publish(out, header, &lane.ranker.rank(descriptor)?)?;
    }
    // The same image's nearest map images under each further teacher.
    if let Some((_, k)) = &lane.images {
        for m in &mut lane.more {
            whole.describe(
                m.teacher.as_mut(),
                rgb,
                h.width,
                h.height,
                &mut m.descriptor,
            )?;
            let ids = m.ranker.nearest_only(&m.descriptor, *k)?;
            publish(&m.images, nearest_images(header, *k), &ids)?;
        }
    }
    Ok(())
}
/// The header of `k` nearest map images of the image `header` describes.
fn nearest_images(header: FrameHeader, k: usize) -> FrameHeader {
    FrameHeader {
        width: k as u32,
        feature: VectorKind::NearestImages as u32,
        ..header
    }
}

fn publish(output: &FrameOutput, header: FrameHeader, v: &[f32]) -> Result<(), FrameError> {
    let mut loan = output.loan(header)?;
    for (dst, x) in loan.pixels_mut().chunks_exact_mut(4).zip(v) {
        dst.copy_from_slice(&x.to_le_bytes());
    }
    loan.send()?;
    Ok(())
}
