//! gcnloc-depth: `frame/rgb` → `frame/depth`, monocular PyDNet through OpenCV dnn.

use clap::Parser;
use gcnloc_contract::attributes::AttributeSize;
use gcnloc_contract::dataflow::{self, Makes, Ports};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{Attribute, PixelFormat};
use gcnloc_depth::{MonoDepth, Percentiles, StereoDepth, StereoSettings};
use gcnloc_transport::runtime::{run_filter, run_pair_filter, ServiceRuntime};
use gcnloc_transport::service::{exit_with, FrameError, ServiceArgs};
use gcnloc_transport::transport::{Frame, FrameOutput, EXPECTED_FRAME_PIXELS};
use gcnloc_vision::AtSize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Reads RGB frames from `<namespace>/frame/rgb`, estimates their depth with PyDNet (at its
/// fixed 640×448) and publishes an 8-bit depth image at the frame's size on `frame/depth`
/// (Gray8, 0 near .. 255 far, stretched between two percentiles), with the frame's id and
/// stamp. With --stereo, depth comes instead from the stereo pair on `frame/stereo-left` and
/// `frame/stereo-right` (OpenCV's semi-global block matching; the pair must be rectified).
/// Scaled out to N instances, instance i takes the frames whose id mod N is i.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// The PyDNet ONNX file (default: pydnet_v1_448x640.onnx from the models folder).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Depth percentile that becomes 0.
    #[arg(long, default_value_t = Percentiles::default().low)]
    low_percentile: f32,
    /// Depth percentile that becomes 255.
    #[arg(long, default_value_t = Percentiles::default().high)]
    high_percentile: f32,
    /// Depth from the stereo pair (`gcnloc-source --stereo`) instead of the monocular model.
    #[arg(long)]
    stereo: bool,
    /// Stereo: disparity search range at the matching resolution (a multiple of 16).
    #[arg(long, default_value_t = StereoSettings::default().num_disparities)]
    disparities: i32,
    /// Stereo: matching block size (odd).
    #[arg(long, default_value_t = StereoSettings::default().block_size)]
    block_size: i32,
    /// Stereo: matching resolution relative to the frame (0.5 = half width and height).
    #[arg(long, default_value_t = StereoSettings::default().scale)]
    stereo_scale: f64,
    /// OpenCV threads for the model (0: OpenCV's default, all cores).
    #[arg(long, default_value_t = 0)]
    threads: i32,
    /// Make the depth images at this size, WxH, whatever the camera's: each frame is resized
    /// to it first (then to the model's input). A map records the size its attribute images
    /// were made at, and `gcnloc run` passes it when an entry does not (default: each frame at
    /// its own size). Monocular depth only.
    #[arg(long, value_parser = AttributeSize::parse_size)]
    attribute_size: Option<AttributeSize>,
}

fn main() -> ExitCode {
    exit_with("gcnloc-depth", run(Args::parse()))
}

fn run(args: Args) -> Result<(), Failure> {
    args.service.check()?;
    let size = args.attribute_size.unwrap_or(AttributeSize::Frame);
    if args.stereo && args.attribute_size.is_some() {
        return Err(Failure::bad_input(
            "--attribute-size is for monocular depth (a map's attribute), not --stereo",
        ));
    }
    let pct = Percentiles {
        low: args.low_percentile,
        high: args.high_percentile,
    };
    let ports = Ports {
        // Stereo depth is another method than the map's: no settings to check.
        makes: (!args.stereo).then_some(Makes::Depth(pct, size)),
        ..dataflow::depth(args.stereo)
    };
    if args.service.declared(&ports) {
        return Ok(());
    }
    if args.threads > 0 {
        opencv::core::set_num_threads(args.threads).map_err(Failure::failed)?;
    }
    if args.stereo {
        return run_stereo(&args, &ports, pct);
    }
    let mut depth = MonoDepth::load(args.model.as_deref(), pct).map_err(Failure::bad_input)?;
    let mut rt = ServiceRuntime::start("depth", args.service.instance, &args.service.namespace)?;
    let [rgb] = ports.input_topics()[..] else {
        unreachable!("depth reads one topic")
    };
    let mut input = rt.frame_input(rgb)?;
    let output = depth_output(&rt, &args, &ports)?;
    eprintln!("gcnloc-depth: {}", depth.model_path().display());
    let mut at_size = AtSize::default();
    run_filter(
        &mut rt,
        &mut input,
        &args.service,
        "gcnloc-depth",
        |frame| estimate(frame, &mut depth, &output, (&mut at_size, size)),
    )?;
    Ok(())
}

fn estimate(
    frame: &Frame,
    depth: &mut MonoDepth,
    output: &FrameOutput,
    (at_size, size): (&mut AtSize, AttributeSize),
) -> Result<(), FrameError> {
    let h = frame.header();
    let rgb = frame.pixels_as(PixelFormat::Rgb8)?;
    let mut out = h.derived(Attribute::Depth, PixelFormat::Gray8);
    (out.width, out.height) = size.of(h.width, h.height);
    let mut loan = output.loan_overwrite(out)?;
    let rgb = at_size.frame(rgb, (h.width, h.height), (out.width, out.height))?;
    depth.depth_image(rgb, out.width, out.height, loan.pixels_mut())?;
    loan.send()?;
    Ok(())
}

/// `frame/depth`, this instance's share of the frames.
fn depth_output(rt: &ServiceRuntime, args: &Args, ports: &Ports) -> Result<FrameOutput, Failure> {
    let [depth] = ports.output_topics()[..] else {
        unreachable!("depth writes one topic")
    };
    Ok(rt
        .frame_output(depth, EXPECTED_FRAME_PIXELS, args.service.backpressure())?
        .with_id_stride(args.service.instances))
}

fn run_stereo(args: &Args, ports: &Ports, pct: Percentiles) -> Result<(), Failure> {
    let settings = StereoSettings {
        num_disparities: args.disparities,
        block_size: args.block_size,
        scale: args.stereo_scale,
    };
    let mut stereo = StereoDepth::new(settings, pct).map_err(Failure::bad_input)?;
    let mut rt = ServiceRuntime::start("depth", args.service.instance, &args.service.namespace)?;
    let [l, r] = ports.input_topics()[..] else {
        unreachable!("stereo reads a pair")
    };
    let mut left = rt.frame_input(l)?;
    let mut right = rt.frame_input(r)?;
    let output = depth_output(&rt, args, ports)?;
    eprintln!("gcnloc-depth: stereo, {settings:?}");
    run_pair_filter(
        &mut rt,
        &mut left,
        &mut right,
        &args.service,
        "gcnloc-depth",
        |l, r| {
            let h = l.header();
            let (lp, rp) = (
                l.pixels_as(PixelFormat::Rgb8)?,
                r.pixels_as(PixelFormat::Rgb8)?,
            );
            if (r.header().width, r.header().height) != (h.width, h.height) {
                return Err("the stereo images differ in size".into());
            }
            let mut loan =
                output.loan_overwrite(h.derived(Attribute::Depth, PixelFormat::Gray8))?;
            stereo.depth_image(lp, rp, h.width, h.height, loan.pixels_mut())?;
            loan.send()?;
            Ok(())
        },
    )?;
    Ok(())
}
