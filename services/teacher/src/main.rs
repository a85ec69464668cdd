//! gcnloc-teacher: attribute images → class distances against the map → node-feature
//! vectors on `rank/<attribute>`.

use clap::Parser;
use gcnloc_shared::messages::VectorKind;
use gcnloc_shared::messages::{Attribute, PixelFormat};
use gcnloc_shared::runtime::ServiceRuntime;
use gcnloc_shared::service::{exit_with, Failure, ServiceArgs};
use gcnloc_shared::topics::Topic;
use gcnloc_shared::transport::{Frame, FrameInput, FrameOutput};
use gcnloc_teacher::database::{Exclude, MapDatabase};
use gcnloc_teacher::map::MapBundle;
use gcnloc_teacher::ranking::{nearest_images, node_feature, NodeFeature};
use gcnloc_teacher::{create, create_from_id, grey_to_rgb, Teacher};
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
    /// The teacher, as given to `gcnloc build-map` (default: the bundle's, by name; an
    /// `onnx:` teacher needs its file here). It must be the one that built the map.
    #[arg(long)]
    teacher: Option<String>,
    /// Attributes to rank, comma separated (default: every attribute of the bundle).
    #[arg(long)]
    attributes: Option<String>,
    /// The vector published: rr (reciprocal ranks, the paper's), rank, dist or raw.
    #[arg(long, default_value = "rr", value_parser = parse_feature)]
    feature: NodeFeature,
    /// Also rank the CENTER, RIGHT and LEFT boxes of each RGB frame (docs/method.md §5) against
    /// the RGB map, on `rank/rgb-center`, `rank/rgb-right`, `rank/rgb-left`: the nodes of
    /// SVSL graphs.
    #[arg(long)]
    boxes: bool,
    /// Also publish each attribute image's K nearest map images on `images/<attribute>`
    /// (the default student's input). Default: as many as the bundle's student reads (none
    /// for the paper's GCN or no student); 0 turns it off.
    #[arg(long)]
    images: Option<usize>,
}

fn parse_feature(s: &str) -> Result<NodeFeature, String> {
    NodeFeature::parse(s).ok_or_else(|| format!("unknown feature {s:?} (rr, rank, dist, raw)"))
}

fn main() -> ExitCode {
    exit_with("gcnloc-teacher", run(Args::parse()))
}

/// What the service holds per attribute.
struct Lane {
    attribute: Attribute,
    /// The teacher with what it learned from this attribute's map images.
    teacher: Box<dyn Teacher>,
    db: MapDatabase,
    input: FrameInput,
    output: FrameOutput,
    /// With --boxes, on the RGB lane: the outputs of boxes 1, 2, 3.
    boxes: Vec<FrameOutput>,
    /// With --images K: the output of the K nearest map images.
    images: Option<(FrameOutput, usize)>,
}

fn run(args: Args) -> Result<(), Failure> {
    args.service.check()?;
    let bundle = MapBundle::read(&args.map).map_err(Failure::bad_input)?;
    let teacher = match &args.teacher {
        Some(spec) => create(spec).map_err(Failure::bad_input)?,
        None => create_from_id(&bundle.teacher)
            .map_err(|e| Failure::bad_input(format!("{}: {e}", args.map.display())))?,
    };
    if teacher.id() != bundle.teacher {
        return Err(Failure::bad_input(format!(
            "{} was built by teacher {:?}; --teacher gives {:?}: rebuild the map",
            args.map.display(),
            bundle.teacher,
            teacher.id()
        )));
    }
    let wanted: Vec<Attribute> = match &args.attributes {
        Some(list) => list
            .split(',')
            .map(|a| {
                Attribute::parse(a.trim())
                    .ok_or_else(|| Failure::bad_input(format!("unknown attribute {a:?}")))
            })
            .collect::<Result<_, _>>()?,
        None => bundle
            .attribute_names()
            .iter()
            .filter_map(|a| Attribute::parse(a))
            .collect(),
    };
    let map_id = bundle.map_id();
    let images = args.images.unwrap_or(bundle.student_images);
    let mut rt = ServiceRuntime::start("teacher", args.service.instance, &args.service.namespace)?;
    let mut lanes = Vec::new();
    for attribute in wanted {
        let db = bundle.database(attribute).map_err(Failure::bad_input)?;
        let mut lane_teacher = match &args.teacher {
            Some(spec) => create(spec),
            None => create_from_id(&bundle.teacher),
        }
        .map_err(Failure::bad_input)?;
        let state = bundle
            .attributes
            .iter()
            .find(|a| a.attribute == attribute.name())
            .map(|a| a.teacher_state.as_slice())
            .unwrap_or_default();
        lane_teacher.restore(state).map_err(Failure::bad_input)?;
        if db.dim() != teacher.dim() {
            return Err(Failure::bad_input(format!(
                "{}: {} descriptors have {} values, the teacher gives {}",
                args.map.display(),
                attribute.name(),
                db.dim(),
                teacher.dim()
            )));
        }
        let topic = match attribute {
            Attribute::Rgb => Topic::FrameRgb,
            Attribute::Canny => Topic::FrameCanny,
            Attribute::Depth => Topic::FrameDepth,
            Attribute::Segment => Topic::FrameSegment,
        };
        let len = if args.feature == NodeFeature::Raw {
            db.dim()
        } else {
            db.class_count()
        };
        let boxes = if args.boxes && attribute == Attribute::Rgb {
            (1..=3u8)
                .map(|b| {
                    Ok(rt
                        .frame_output(Topic::RankBox(b), len * 4, args.service.backpressure())?
                        .with_id_stride(args.service.instances))
                })
                .collect::<Result<Vec<_>, Failure>>()?
        } else {
            Vec::new()
        };
        let images = match images {
            0 => None,
            k => Some((
                rt.frame_output(Topic::Images(attribute), k * 4, args.service.backpressure())?
                    .with_id_stride(args.service.instances),
                k,
            )),
        };
        lanes.push(Lane {
            attribute,
            images,
            teacher: lane_teacher,
            input: rt.frame_input(topic)?,
            output: rt
                .frame_output(Topic::Rank(attribute), len * 4, args.service.backpressure())?
                .with_id_stride(args.service.instances),
            boxes,
            db,
        });
    }
    eprintln!(
        "gcnloc-teacher: {} ({} classes, {} frames, map id {map_id:08x}), teacher {}, {} on {}",
        args.map.display(),
        bundle.classes.len(),
        bundle.frames.len(),
        bundle.teacher,
        args.feature.name(),
        lanes
            .iter()
            .map(|l| l.attribute.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    rt.ready()?;
    let mut descriptor = vec![0f32; teacher.dim()];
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
            match rank(&frame, lane, &mut descriptor, args.feature, map_id) {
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
    rt.finish(gcnloc_shared::messages::ServiceState::Stopping, &inputs)?;
    Ok(())
}

fn rank(
    frame: &Frame,
    lane: &mut Lane,
    descriptor: &mut [f32],
    feature: NodeFeature,
    map_id: u32,
) -> Result<(), Box<dyn std::error::Error>> {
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
    lane.teacher.describe(rgb, h.width, h.height, descriptor)?;
    let mut header = h.derived(lane.attribute, PixelFormat::F32);
    header.height = 1;
    header.producer_id = map_id;
    let d = match &lane.images {
        Some((out, k)) => {
            let all = lane.db.image_distances(descriptor, &Exclude::None)?;
            let mut ids: Vec<f32> = nearest_images(&all, *k)
                .into_iter()
                .map(|j| j as f32)
                .collect();
            ids.resize(*k, -1.0);
            let mut h = header;
            h.width = *k as u32;
            h.feature = VectorKind::NearestImages as u32;
            publish(out, h, &ids)?;
            lane.db.class_distances_of_images(&all)
        }
        None => lane.db.class_distances(descriptor, Exclude::None)?,
    };
    let v = node_feature(feature, descriptor, &d);
    header.width = v.len() as u32;
    header.feature = feature.vector_kind() as u32;
    publish(&lane.output, header, &v)?;
    for (i, out) in lane.boxes.iter().enumerate() {
        let (x, y, w, bh) = gcnloc_shared::graph::svsl_box(i + 1, h.width, h.height);
        let crop = gcnloc_teacher::crop_rgb(rgb, h.width, (x, y, w, bh));
        lane.teacher.describe(&crop, w, bh, descriptor)?;
        let d = lane.db.class_distances(descriptor, Exclude::None)?;
        publish(out, header, &node_feature(feature, descriptor, &d))?;
    }
    Ok(())
}

fn publish(
    output: &FrameOutput,
    header: gcnloc_shared::messages::FrameHeader,
    v: &[f32],
) -> Result<(), Box<dyn std::error::Error>> {
    let mut loan = output.loan(header)?;
    for (dst, x) in loan.pixels_mut().chunks_exact_mut(4).zip(v) {
        dst.copy_from_slice(&x.to_le_bytes());
    }
    loan.send()?;
    Ok(())
}
