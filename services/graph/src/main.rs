//! gcnloc-graph: `rank/<attr>` → `graph`.

use clap::Parser;
use gcnloc_contract::dataflow;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::graph::{GraphKind, GraphMessage, GraphSpec, SceneGraph};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::{Attribute, AttributeList, FrameHeader, VectorKind, NO_CLASS};
use gcnloc_graph::{Assembled, Assembler, RankVector};
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{exit_with, ServiceArgs};
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::{Frame, FrameInput, FrameOutput};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Joins the teacher's vectors of each frame (`rank/<attr>` for every attribute of the
/// graph) by frame id, keeps the sliding window of view sequences, and publishes an MVIL
/// scene graph on `graph` for every view sequence of W frames as soon as its last frame is
/// complete: W RGB nodes with time edges, each joined to its attribute nodes. For a student
/// of SVSL graphs: one graph per frame from `rank/rgb` and the box topics `rank/rgb-center`,
/// `-right`, `-left` (the teacher with --boxes). A vector of another node feature than the
/// graphs' (rr without --map) or of another map than the first vector's (the bundle's with
/// --map) is refused, named and counted as skipped. A frame whose attributes do not all
/// arrive within --timeout-ms is dropped and counted; a sequence that
/// crosses a class boundary (when the source knows the classes) is dropped and counted.
/// With --map, the graph settings are the trained student's (kind, attributes, W, spacing):
/// for the default student, the node lists of `images/<attr>` (the teacher's nearest map
/// images) instead of the class vectors of `rank/<attr>`.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// A map bundle with a trained student: its graph settings are used.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Without --map: node attributes, RGB first.
    #[arg(long, default_value = Attribute::DEFAULT_LIST)]
    attributes: AttributeList,
    /// Without --map: frames per sequence (W).
    #[arg(long, default_value_t = gcnloc_truth::sequences::WINDOW)]
    window: usize,
    /// Without --map: metres between the frames of a sequence (datasets with odometry).
    #[arg(long, default_value_t = gcnloc_truth::sequences::SPACING_M)]
    spacing_m: f64,
    /// Without --map: values per node vector (the map's class count for rank vectors).
    #[arg(long)]
    dim: Option<usize>,
    /// A frame still missing an attribute this long after its first vector is dropped.
    #[arg(long, default_value_t = 2000)]
    timeout_ms: u64,
}

fn main() -> ExitCode {
    exit_with("gcnloc-graph", run(Args::parse()))
}

/// What the graphs are made of: the graph settings, the node-vector size, the map's id,
/// and how many teachers' vectors each attribute has (the student of several teachers reads
/// each one's nearest images).
struct Settings {
    spec: GraphSpec,
    dim: usize,
    map_id: Option<u32>,
    teachers: usize,
}

/// The graph settings: the bundle's student's with --map, else the paper's MVIL graphs of
/// the options'.
fn settings(args: &Args) -> Result<Settings, Failure> {
    if let Some(path) = &args.map {
        let bundle = MapBundle::read(path).map_err(Failure::bad_input)?;
        let student = bundle.trained_student(path).map_err(Failure::bad_input)?;
        return Ok(Settings {
            spec: student.graph.clone(),
            dim: student.node_values,
            map_id: Some(bundle.map_id()),
            teachers: student.teachers,
        });
    }
    let dim = args
        .dim
        .ok_or_else(|| Failure::bad_input("give --map (a bundle with a student) or --dim"))?;
    let spec = GraphSpec {
        window: args.window,
        spacing_m: args.spacing_m,
        ..GraphSpec::mvil(args.attributes.0.clone())
    };
    Ok(Settings {
        spec,
        dim,
        map_id: None,
        teachers: 1,
    })
}

/// What every vector must carry: the node feature the graphs are made of, and one map's id
/// (the bundle's with --map; without it, the first vector's).
struct Expected {
    feature: VectorKind,
    map_id: Option<u32>,
}

/// A rank message as the assembler takes it, once its size, feature and map are checked.
fn rank_vector(frame: &Frame, dim: usize, expected: &mut Expected) -> Result<RankVector, String> {
    let h = frame.header();
    let values = frame.f32_values().map_err(|e| e.to_string())?;
    if values.len() != dim {
        return Err(format!("{} values, the graph takes {dim}", values.len()));
    }
    if h.feature != expected.feature as u32 {
        let given = VectorKind::from_u32(h.feature).map_or("unknown", |k| k.name());
        return Err(format!(
            "feature {} ({given}); the graphs are made of feature {} ({})",
            h.feature,
            expected.feature as u32,
            expected.feature.name()
        ));
    }
    match expected.map_id {
        Some(id) if id != h.producer_id => {
            return Err(format!(
                "its vectors come from map {:08x}, the graphs are of map {id:08x}",
                h.producer_id
            ))
        }
        Some(_) => {}
        None => expected.map_id = Some(h.producer_id),
    }
    let attribute = h.attribute().map_err(|e| e.to_string())?;
    Ok(RankVector {
        frame_id: h.frame_id,
        stamp_ns: h.stamp_ns,
        odometry_m: h.odometry_m,
        class: h.class(),
        attribute,
        values,
    })
}

fn run(args: Args) -> Result<(), Failure> {
    args.service.check()?;
    let Settings {
        spec: read,
        dim,
        map_id,
        teachers,
    } = settings(&args)?;
    let mut expected = Expected {
        feature: read.feature,
        map_id,
    };
    if read.attributes.first() != Some(&Attribute::Rgb) {
        return Err(Failure::bad_input(
            "the graph's attributes must start with rgb",
        ));
    }
    // A frame's node slots: every attribute under the first teacher, then under the next.
    let attributes = read.attributes.repeat(teachers);
    let spec = GraphSpec {
        attributes: attributes.clone(),
        ..read.clone()
    };
    let edges = spec.edges().len();
    let bytes = GraphMessage::PREFIX + SceneGraph::byte_len(spec.nodes(), dim, edges);
    let why = match &args.map {
        Some(map) => format!("the student of {} reads it", map.display()),
        None => "--attributes".to_string(),
    };
    let ports = dataflow::graph(&read, teachers, &why);
    if args.service.declared(&ports) {
        return Ok(());
    }
    let mut rt = ServiceRuntime::start("graph", args.service.instance, &args.service.namespace)?;
    // One input per node slot of a frame.
    let topics = ports.input_topics();
    let mut inputs: Vec<FrameInput> = topics
        .iter()
        .map(|&t| rt.frame_input(t))
        .collect::<Result<_, _>>()?;
    let output: FrameOutput = rt
        .frame_output(ports.output_topics()[0], bytes, args.service.backpressure())?
        .with_sparse_ids();
    let timeout_ns = args.timeout_ms.saturating_mul(1_000_000);
    let mut assembler = match spec.kind {
        GraphKind::Mvil => {
            Assembler::new(attributes.clone(), spec.window, spec.spacing_m, timeout_ns)
        }
        kind => Assembler::svsl(kind == GraphKind::Svsl, timeout_ns),
    };
    eprintln!(
        "gcnloc-graph: {}, W = {}, inputs {}, {dim}-value nodes, timeout {} ms",
        spec.kind.name(),
        spec.window,
        topics
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(","),
        args.timeout_ms
    );
    rt.ready()?;
    let mut buf = Vec::new();
    let slice = Duration::from_millis(2);
    while rt.keep_running() {
        let mut ready: Vec<Assembled> = Vec::new();
        for (slot, input) in inputs.iter_mut().enumerate() {
            let Some(frame) = input.next(slice)? else {
                continue;
            };
            match rank_vector(&frame, dim, &mut expected) {
                Ok(v) => ready.extend(assembler.push_slot(Some(slot), v, now_ns())),
                Err(e) => {
                    eprintln!(
                        "gcnloc-graph: skipping a {} vector of frame {}: {e}",
                        input.topic(),
                        frame.header().frame_id
                    );
                    rt.skipped();
                }
            }
        }
        ready.extend(assembler.expire(now_ns()));
        for a in ready {
            let started = Instant::now();
            let msg = GraphMessage {
                kind: spec.kind,
                first_frame_id: a.first_frame_id,
                last_frame_id: a.last_frame_id,
                joined_ns: a.joined_ns,
                published_ns: now_ns(),
                graph: a.graph,
            };
            msg.write(&mut buf);
            // A graph is known by its newest frame (one graph per frame at most), so ids stay
            // the same across a restart of this service and its readers can join on them.
            let graph_id = a.last_frame_id;
            let header = FrameHeader {
                class_id: msg.graph.label.unwrap_or(NO_CLASS),
                producer_id: expected.map_id.unwrap_or(0),
                feature: expected.feature as u32,
                ..FrameHeader::bytes(graph_id, a.stamp_ns, buf.len())
            };
            let mut loan = output.loan(header)?;
            loan.pixels_mut().copy_from_slice(&buf);
            loan.send()?;
            rt.processed(started, graph_id);
            rt.published(graph_id);
        }
        let refs: Vec<&FrameInput> = inputs.iter().collect();
        rt.tick(&refs)?;
    }
    let c = assembler.counts;
    eprintln!(
        "gcnloc-graph: {} vectors ({} refused), {} frames joined, {} dropped incomplete, \
         {} graphs, {} sequences dropped at class boundaries, {} new passes (odometry went \
         back)",
        c.vectors,
        c.vectors_refused,
        c.frames_joined,
        c.frames_dropped,
        c.graphs,
        c.crossing,
        c.passes
    );
    let refs: Vec<&FrameInput> = inputs.iter().collect();
    rt.finish(gcnloc_contract::messages::ServiceState::Stopping, &refs)?;
    Ok(())
}
