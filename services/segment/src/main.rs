//! gcnloc-segment: `frame/rgb` → `frame/segment` (Cityscapes colours) and
//! `frame/segment-ids` (class ids), ESPNet through OpenCV dnn.

use clap::Parser;
use gcnloc_contract::attributes::AttributeSize;
use gcnloc_contract::dataflow::{self, Makes, Ports};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{Attribute, FrameHeader, PixelFormat};
use gcnloc_segment::{Segmenter, WorkSize, DEFAULT_SIZE};
use gcnloc_transport::runtime::{run_filter, ServiceRuntime};
use gcnloc_transport::service::{exit_with, FrameError, ServiceArgs};
use gcnloc_transport::transport::{Frame, FrameOutput, EXPECTED_FRAME_PIXELS};
use gcnloc_vision::AtSize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Reads RGB frames from `<namespace>/frame/rgb`, segments them with ESPNet (Cityscapes) at
/// the working size, and publishes, at the frame's size and with its id and stamp, the
/// Cityscapes colour image on `frame/segment` (what the teacher sees) and the class ids
/// (0..18, 19 = unlabelled) on `frame/segment-ids`. Scaled out to N instances, instance i
/// takes the frames whose id mod N is i.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// The ESPNet ONNX file (default: espnet_cityscapes.onnx from the models folder).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Working size WxH, multiples of 8. Cost grows with the pixel count; see
    /// docs/performance.md for what each size costs. Default: the map's (a map records the
    /// size its segmentation was made at, and `gcnloc run` passes it), 512x256 without one.
    #[arg(long, value_parser = parse_size)]
    size: Option<WorkSize>,
    /// OpenCV threads for the model (0: OpenCV's default, all cores). With several
    /// instances on one machine, 1 each avoids oversubscription.
    #[arg(long, default_value_t = 0)]
    threads: i32,
    /// Make the segmentation images at this size, WxH, whatever the camera's: each frame is
    /// resized to it first (then to the working size). A map records the size its attribute
    /// images were made at, and `gcnloc run` passes it when an entry does not (default: each
    /// frame at its own size).
    #[arg(long, value_parser = AttributeSize::parse_size)]
    attribute_size: Option<AttributeSize>,
}

fn parse_size(s: &str) -> Result<WorkSize, String> {
    WorkSize::parse(s).map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    exit_with("gcnloc-segment", run(Args::parse()))
}

fn run(args: Args) -> Result<(), Failure> {
    args.service.check()?;
    let size = args.attribute_size.unwrap_or(AttributeSize::Frame);
    let ports = Ports {
        makes: Some(Makes::Segment(args.size.map(|s| s.to_string()), size)),
        ..dataflow::segment()
    };
    if args.service.declared(&ports) {
        return Ok(());
    }
    let [rgb] = ports.input_topics()[..] else {
        unreachable!("segment reads one topic")
    };
    let [colour_topic, ids_topic] = ports.output_topics()[..] else {
        unreachable!("segment writes two topics")
    };
    if args.threads > 0 {
        opencv::core::set_num_threads(args.threads).map_err(Failure::failed)?;
    }
    let work = match args.size {
        Some(w) => w,
        None => parse_size(DEFAULT_SIZE).map_err(Failure::failed)?,
    };
    let mut seg = Segmenter::load(args.model.as_deref(), work).map_err(Failure::bad_input)?;
    let mut rt = ServiceRuntime::start("segment", args.service.instance, &args.service.namespace)?;
    let mut input = rt.frame_input(rgb)?;
    let stride = args.service.instances;
    let colour = rt
        .frame_output(
            colour_topic,
            EXPECTED_FRAME_PIXELS * 3,
            args.service.backpressure(),
        )?
        .with_id_stride(stride);
    let ids = rt
        .frame_output(
            ids_topic,
            EXPECTED_FRAME_PIXELS,
            args.service.backpressure(),
        )?
        .with_id_stride(stride);
    eprintln!(
        "gcnloc-segment: {} at {}",
        seg.model_path().display(),
        seg.work_size()
    );
    let mut at_size = AtSize::default();
    run_filter(
        &mut rt,
        &mut input,
        &args.service,
        "gcnloc-segment",
        |frame| segment(frame, &mut seg, &colour, &ids, (&mut at_size, size)),
    )?;
    Ok(())
}

fn segment(
    frame: &Frame,
    seg: &mut Segmenter,
    colour: &FrameOutput,
    ids: &FrameOutput,
    (at_size, size): (&mut AtSize, AttributeSize),
) -> Result<(), FrameError> {
    let h = frame.header();
    let rgb = frame.pixels_as(PixelFormat::Rgb8)?;
    let (w, ht) = size.of(h.width, h.height);
    let sized = |format| FrameHeader {
        width: w,
        height: ht,
        ..h.derived(Attribute::Segment, format)
    };
    let mut c = colour.loan_overwrite(sized(PixelFormat::Rgb8))?;
    let mut i = ids.loan_overwrite(sized(PixelFormat::ClassId8))?;
    let (c_px, i_px) = (Some(c.pixels_mut()), Some(i.pixels_mut()));
    let rgb = at_size.frame(rgb, (h.width, h.height), (w, ht))?;
    seg.segment_into(rgb, w, ht, c_px, i_px)?;
    c.send()?;
    i.send()?;
    Ok(())
}
