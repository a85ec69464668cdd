//! gcnloc-gcn: `graph` → `localization` and `pose`.

use clap::Parser;
use gcnloc_contract::dataflow;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::graph::GraphKind;
use gcnloc_contract::graph::{GraphMessage, Localization};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use gcnloc_contract::messages::{FrameHeader, PixelFormat};
use gcnloc_contract::pose::{MapPlaces, Pose};
use gcnloc_gcn::aligned::{Aligner, RankedSequence};
use gcnloc_gcn::student::{Classifier, Prediction, StoredStudent};
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{exit_with, ServiceArgs};
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::{Frame, FrameOutput};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Classifies every scene graph on `graph` with the student of the map bundle and publishes
/// on `localization`: the predicted place class, its probability, the five most probable
/// classes, the model's id, and the stamps of the graph's way through the pipeline (capture,
/// vectors joined, graph published, graph received here, result published); and on `pose`
/// the same answer as a position: the place's centre in metres of the map's local frame and
/// in latitude/longitude, the route's heading there and a covariance from the place's extent,
/// widened as the probability falls (a map without positions: the distance along the
/// route). A graph from
/// another map, or whose node vectors do not fit the student (another class count), is
/// refused with a message naming both, and counted as skipped.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// The map bundle with the trained student (`gcnloc train`).
    #[arg(long)]
    map: PathBuf,
}

fn main() -> ExitCode {
    exit_with("gcnloc-gcn", run(Args::parse()))
}

/// The bundle's student, ready to answer.
enum Answerer {
    /// The default student: node lists of map images, aligned along the map.
    Aligned(Box<Aligner>),
    /// The paper's GCN over class reciprocal-rank vectors (boxed: one per process, large).
    Gcn(Box<Classifier>),
}

impl Answerer {
    /// (graph kind, nodes, values per node) of the graphs it reads.
    fn reads(&self) -> (GraphKind, usize, usize) {
        match self {
            Answerer::Aligned(a) => (
                GraphKind::Mvil,
                a.student().spec.nodes(),
                a.student().spec.top_k,
            ),
            Answerer::Gcn(c) => (
                c.student.graph.kind,
                c.student.graph.nodes(),
                c.student.config.input,
            ),
        }
    }

    fn attributes(&self) -> &[Attribute] {
        match self {
            Answerer::Aligned(a) => &a.student().spec.attributes,
            Answerer::Gcn(c) => &c.student.graph.attributes,
        }
    }

    fn classes(&self) -> usize {
        match self {
            Answerer::Aligned(a) => a.classes(),
            Answerer::Gcn(c) => c.classes(),
        }
    }

    /// The answer, and whether the student abstains from it ("I don't know": only a
    /// calibrated student has a threshold).
    fn answer(&self, g: &gcnloc_contract::graph::SceneGraph) -> Result<(Prediction, bool), String> {
        match self {
            Answerer::Aligned(a) => {
                let spec = &a.student().spec;
                let q = RankedSequence::from_mvil_graph(g, spec.window, spec.slots())
                    .map_err(|e| e.to_string())?;
                let p = a.classify(&q).map_err(|e| e.to_string())?;
                let unknown = a.abstains(&p);
                Ok((p, unknown))
            }
            Answerer::Gcn(c) => Ok((
                c.classify(&[g]).map_err(|e| e.to_string())?.remove(0),
                false,
            )),
        }
    }
}

struct Model {
    answerer: Answerer,
    places: MapPlaces,
    map_id: u32,
    model_id: u32,
    map: String,
}

fn classify(frame: &Frame, m: &Model, received_ns: u64) -> Result<Localization, String> {
    let h = frame.header();
    if h.producer_id != m.map_id {
        return Err(format!(
            "its vectors come from map {:08x}, the student belongs to map {:08x} ({})",
            h.producer_id, m.map_id, m.map
        ));
    }
    let px = frame
        .pixels_as(PixelFormat::Bytes)
        .map_err(|e| e.to_string())?;
    let msg = GraphMessage::read(px, h.class()).map_err(|e| e.to_string())?;
    let (kind, nodes, dim) = m.answerer.reads();
    if msg.kind != kind || msg.graph.nodes != nodes {
        return Err(format!(
            "a {} graph of {} nodes; the student reads {} graphs of {nodes}",
            msg.kind.name(),
            msg.graph.nodes,
            kind.name(),
        ));
    }
    if msg.graph.dim != dim {
        return Err(format!(
            "{}-value node vectors; the student of {} takes {dim} ({} classes)",
            msg.graph.dim,
            m.map,
            m.answerer.classes()
        ));
    }
    let (p, unknown) = m.answerer.answer(&msg.graph)?;
    Ok(Localization {
        unknown,
        last_frame_id: msg.last_frame_id,
        class: p.class,
        probability: p.probability,
        top5: p.top5,
        stamps_ns: [h.stamp_ns, msg.joined_ns, msg.published_ns, received_ns, 0],
    })
}

fn run(args: Args) -> Result<(), Failure> {
    args.service.check()?;
    let bundle = MapBundle::read(&args.map).map_err(Failure::bad_input)?;
    let bundled = bundle
        .trained_student(&args.map)
        .map_err(Failure::bad_input)?;
    let ports = dataflow::gcn();
    if args.service.declared(&ports) {
        return Ok(());
    }
    let bad =
        |e: &dyn std::fmt::Display| Failure::bad_input(format!("{}: {e}", args.map.display()));
    let answerer = match StoredStudent::from_bundled(bundled).map_err(|e| bad(&e))? {
        StoredStudent::Aligned(a) => Answerer::Aligned(Box::new(
            Aligner::new(a, bundle.frame_classes(), bundle.classes.len()).map_err(|e| bad(&e))?,
        )),
        StoredStudent::Gcn(student) => {
            if student.config.classes != bundle.classes.len() {
                return Err(bad(&format!(
                    "the student answers {} classes, the map has {}: retrain it",
                    student.config.classes,
                    bundle.classes.len()
                )));
            }
            Answerer::Gcn(Box::new(Classifier::new(student).map_err(|e| bad(&e))?))
        }
    };
    let model = Model {
        places: bundle.places.clone(),
        model_id: crc32fast::hash(&bundled.model),
        map_id: bundle.map_id(),
        map: args.map.display().to_string(),
        answerer,
    };
    let mut rt = ServiceRuntime::start("gcn", args.service.instance, &args.service.namespace)?;
    let mut input = rt.frame_input(ports.input_topics()[0])?;
    let [localization, pose] = ports.output_topics()[..] else {
        unreachable!("the gcn service writes localization and pose")
    };
    let output: FrameOutput = rt.frame_output(
        localization,
        Localization::BYTES,
        args.service.backpressure(),
    )?;
    let pose_output: FrameOutput =
        rt.frame_output(pose, Pose::BYTES, args.service.backpressure())?;
    let (kind, nodes, _) = model.answerer.reads();
    eprintln!(
        "gcnloc-gcn: {} (map {:08x}), {} student {:08x}: {} graphs of {nodes} nodes ({}), {} classes",
        model.map,
        model.map_id,
        match model.answerer {
            Answerer::Aligned(_) => "default (aligned)",
            Answerer::Gcn(_) => "paper's GCN",
        },
        model.model_id,
        kind.name(),
        Attribute::list_name(model.answerer.attributes()),
        model.answerer.classes()
    );
    match model.places.origin {
        Some((lat, lon)) => eprintln!(
            "gcnloc-gcn: poses in metres east and north of {lat:.7}, {lon:.7} (the map's first frame)"
        ),
        None => eprintln!(
            "gcnloc-gcn: the map has no positions: poses give the distance along the route (x)"
        ),
    }
    rt.ready()?;
    let mut buf = Vec::with_capacity(Localization::BYTES);
    let mut pose_buf = Vec::with_capacity(Pose::BYTES);
    // Capture → joined, → graph published, → received here, → result, per graph (ms).
    let mut latencies: Vec<[f64; 4]> = Vec::new();
    while rt.keep_running() {
        if let Some(frame) = input.next(rt.poll_interval())? {
            let received = now_ns();
            let started = Instant::now();
            let h: FrameHeader = *frame.header();
            match classify(&frame, &model, received) {
                Ok(mut loc) => {
                    loc.stamps_ns[4] = now_ns();
                    latencies.push(loc.latencies_ms());
                    loc.write(&mut buf);
                    let header = FrameHeader {
                        producer_id: model.model_id,
                        ..h.with_bytes(buf.len())
                    };
                    let mut loan = output.loan(header)?;
                    loan.pixels_mut().copy_from_slice(&buf);
                    loan.send()?;
                    Pose {
                        last_frame_id: loc.last_frame_id,
                        class: loc.class,
                        probability: loc.probability,
                        unknown: loc.unknown,
                        estimate: model.places.pose(loc.class, loc.probability),
                        stamp_ns: h.stamp_ns,
                    }
                    .write(&mut pose_buf);
                    let mut loan = pose_output.loan(FrameHeader {
                        producer_id: model.model_id,
                        ..h.with_bytes(pose_buf.len())
                    })?;
                    loan.pixels_mut().copy_from_slice(&pose_buf);
                    loan.send()?;
                    rt.processed(started, h.frame_id);
                    rt.published(h.frame_id);
                }
                Err(e) => {
                    eprintln!("gcnloc-gcn: refusing graph {}: {e}", h.frame_id);
                    rt.skipped();
                }
            }
        }
        rt.tick(&[&input])?;
    }
    rt.finish(gcnloc_contract::messages::ServiceState::Stopping, &[&input])?;
    if !latencies.is_empty() {
        let median = |i: usize| {
            let mut v: Vec<f64> = latencies.iter().map(|l| l[i]).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        eprintln!(
            "gcnloc-gcn: {} graphs; median ms after capture: vectors joined {:.1}, graph \
             published {:.1}, received {:.1}, result {:.1}",
            latencies.len(),
            median(0),
            median(1),
            median(2),
            median(3)
        );
    }
    Ok(())
}
