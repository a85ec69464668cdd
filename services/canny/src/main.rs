//! gcnloc-canny: `frame/rgb` → `frame/canny`, OpenCV Canny on the grey image.

use clap::Parser;
use gcnloc_canny::{CannyFilter, CannyParams};
use gcnloc_contract::attributes::AttributeSize;
use gcnloc_contract::dataflow::{self, Makes, Ports};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{Attribute, PixelFormat};
use gcnloc_transport::runtime::{run_filter, ServiceRuntime};
use gcnloc_transport::service::{exit_with, FrameError, ServiceArgs};
use gcnloc_transport::transport::{Frame, FrameOutput, EXPECTED_FRAME_PIXELS};
use gcnloc_vision::AtSize;
use std::process::ExitCode;

/// Reads RGB frames from `<namespace>/frame/rgb`, publishes their Canny edge images (one byte
/// per pixel, 0 or 255) on `<namespace>/frame/canny` with the same frame id and stamp.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// Lower hysteresis threshold.
    #[arg(long, default_value_t = CannyParams::default().low)]
    low: f64,
    /// Upper hysteresis threshold.
    #[arg(long, default_value_t = CannyParams::default().high)]
    high: f64,
    /// Sobel aperture size (3, 5 or 7).
    #[arg(long, default_value_t = CannyParams::default().aperture)]
    aperture: i32,
    /// Use the L2 norm of the gradient instead of L1.
    #[arg(long)]
    l2_gradient: bool,
    /// Make the edge images at this size, WxH, whatever the camera's: each frame is resized
    /// to it first. A map records the size its attribute images were made at, and `gcnloc run`
    /// passes it when an entry does not (default: each frame at its own size).
    #[arg(long, value_parser = AttributeSize::parse_size)]
    attribute_size: Option<AttributeSize>,
}

fn main() -> ExitCode {
    exit_with("gcnloc-canny", run(Args::parse()))
}

fn run(args: Args) -> Result<(), Failure> {
    let params = CannyParams {
        low: args.low,
        high: args.high,
        aperture: args.aperture,
        l2_gradient: args.l2_gradient,
    };
    if ![3, 5, 7].contains(&params.aperture) {
        return Err(Failure::bad_input(format!(
            "--aperture must be 3, 5 or 7, not {}",
            params.aperture
        )));
    }
    args.service.check()?;
    let size = args.attribute_size.unwrap_or(AttributeSize::Frame);
    let ports = dataflow::canny();
    let ports = Ports {
        makes: Some(Makes::Canny(params, size)),
        ..ports
    };
    if args.service.declared(&ports) {
        return Ok(());
    }
    let [rgb] = ports.input_topics()[..] else {
        unreachable!("canny reads one topic")
    };
    let [canny] = ports.output_topics()[..] else {
        unreachable!("canny writes one topic")
    };
    let mut rt = ServiceRuntime::start("canny", args.service.instance, &args.service.namespace)?;
    let mut input = rt.frame_input(rgb)?;
    let output = rt
        .frame_output(canny, EXPECTED_FRAME_PIXELS, args.service.backpressure())?
        .with_id_stride(args.service.instances);
    let mut filter = CannyFilter::new(params);
    let mut at_size = AtSize::default();
    run_filter(
        &mut rt,
        &mut input,
        &args.service,
        "gcnloc-canny",
        |frame| edges(frame, &output, &mut filter, &mut at_size, size),
    )?;
    Ok(())
}

fn edges(
    frame: &Frame,
    output: &FrameOutput,
    filter: &mut CannyFilter,
    at_size: &mut AtSize,
    size: AttributeSize,
) -> Result<(), FrameError> {
    let h = frame.header();
    let rgb = frame.pixels_as(PixelFormat::Rgb8)?;
    let mut out = h.derived(Attribute::Canny, PixelFormat::Gray8);
    (out.width, out.height) = size.of(h.width, h.height);
    let mut loan = output.loan_overwrite(out)?;
    let rgb = at_size.frame(rgb, (h.width, h.height), (out.width, out.height))?;
    filter.apply(rgb, out.width, out.height, loan.pixels_mut())?;
    loan.send()?;
    Ok(())
}
