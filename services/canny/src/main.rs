//! gcnloc-canny: `frame/rgb` → `frame/canny`, OpenCV Canny on the grey image.

use clap::Parser;
use gcnloc_canny::{CannyFilter, CannyParams};
use gcnloc_shared::messages::{Attribute, PixelFormat, ServiceState};
use gcnloc_shared::runtime::ServiceRuntime;
use gcnloc_shared::service::{exit_with, parse_backpressure, Failure, ServiceArgs};
use gcnloc_shared::topics::Topic;
use gcnloc_shared::transport::{Backpressure, Frame, FrameOutput};
use std::process::ExitCode;
use std::time::Instant;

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
    /// When a reader of frame/canny is full: `block` (wait, lose nothing) or `discard`
    /// (skip that reader, which counts the gap).
    #[arg(long, default_value = "block", value_parser = parse_backpressure)]
    backpressure: Backpressure,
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
    let mut rt = ServiceRuntime::start("canny", args.service.instance, &args.service.namespace)?;
    let mut input = rt.frame_input(Topic::FrameRgb)?;
    let output = rt
        .frame_output(Topic::FrameCanny, 1080 * 800, args.backpressure)?
        .with_id_stride(args.service.instances);
    let mut filter = CannyFilter::new(params);
    rt.ready()?;
    while rt.keep_running() {
        if let Some(frame) = input.next(rt.poll_interval())? {
            let started = Instant::now();
            let id = frame.header().frame_id;
            if !args.service.takes(id) {
                continue; // another instance's frame
            }
            match edges(&frame, &output, &mut filter) {
                Ok(()) => {
                    rt.processed(started, id);
                    rt.published(id);
                }
                Err(e) => {
                    eprintln!("gcnloc-canny: skipping frame {id}: {e}");
                    rt.skipped();
                }
            }
        }
        rt.tick(&[&input])?;
    }
    rt.finish(ServiceState::Stopping, &[&input])?;
    Ok(())
}

fn edges(
    frame: &Frame,
    output: &FrameOutput,
    filter: &mut CannyFilter,
) -> Result<(), Box<dyn std::error::Error>> {
    let h = frame.header();
    if h.pixel_format()? != PixelFormat::Rgb8 {
        return Err(format!("frame/rgb carries {:?}, not Rgb8", h.pixel_format()?).into());
    }
    let rgb = frame.pixels()?;
    let mut loan = output.loan(h.derived(Attribute::Canny, PixelFormat::Gray8))?;
    filter.apply(rgb, h.width, h.height, loan.pixels_mut())?;
    loan.send()?;
    Ok(())
}
