//! `gcnloc replay BAG`: the images of a ROS 2 bag (a rosbag2 folder, its `.mcap` with the
//! `ros2` profile, or its `.db3`; `sensor_msgs/msg/Image` or `CompressedImage`) published on
//! `frame/rgb` as a source publishes a camera's frames: RGB8, the n-th image of the topic
//! frame id n, its header's stamp (the log time when the camera set none), no position or
//! class. One image topic: `--image-topic`, or the bag's only one, or a gcnloc recording's
//! camera frames (`/gcnloc/frame/rgb`); a bag with several and none named is refused listing
//! them. An image that does not decode is skipped and counted (the
//! service's `skipped`), never the end of the replay.

use super::replay::ReplayArgs;
use gcnloc_contract::dataflow;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{FrameHeader, ServiceState};
use gcnloc_contract::ros2::msg::decode_image;
use gcnloc_contract::topics::Topic;
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::transport::expected_frame_bytes;
use gcnloc_truth::dataset::rosbag2::Bag;
use std::io::Read as _;
use std::path::Path;
use std::time::{Duration, Instant};

/// Whether `path` is a ROS 2 bag rather than a gcnloc recording: a folder, a `.db3`, or an
/// MCAP file whose header names the `ros2` profile.
pub fn is_ros2_bag(path: &Path) -> bool {
    if path.is_dir() || path.extension().is_some_and(|e| e == "db3") {
        return true;
    }
    // Magic (8 bytes), the header record's opcode (1) and length (8), the profile's length
    // (4) and the profile.
    let mut head = [0u8; 25];
    let read = std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head));
    read.is_ok() && head[..8] == *b"\x89MCAP0\r\n" && head[17..21] == 4u32.to_le_bytes() && {
        &head[21..25] == b"ros2"
    }
}

pub fn run(a: &ReplayArgs) -> Result<(), Failure> {
    let bad = |e: &dyn std::fmt::Display| Failure::bad_input(format!("{}: {e}", a.file.display()));
    if let Some(t) = a
        .topics
        .as_deref()
        .filter(|t| t.trim() != Topic::FrameRgb.name())
    {
        return Err(Failure::bad_input(format!(
            "--topics {t}: a ROS 2 bag is replayed as frame/rgb (its images; --image-topic \
             names which)"
        )));
    }
    if a.service.ports {
        let why = format!("the images of {}", a.file.display());
        let mut ports = dataflow::relay_in(
            &[Topic::FrameRgb],
            true,
            &why,
            dataflow::OnRestart::AfterFrame,
        );
        for p in &mut ports.ports {
            p.policy = a.service.output_policy();
        }
        ports.print();
        return Ok(());
    }
    let bag = Bag::open(&a.file).map_err(|e| Failure::bad_input(e.to_string()))?;
    let topic = bag
        .image_topic(a.image_topic.as_deref(), "--image-topic <topic>")
        .map_err(|e| Failure::bad_input(e.to_string()))?;
    let total = bag.topics.get(&topic).map_or(0, |t| t.1);
    // Frame ids are the images' numbers: a restarted replay goes on after the last one seen.
    let first = a.after_frame.map_or(0, |id| id + 1);
    if first > total {
        return Err(bad(&format!(
            "--after-frame {}: {topic} has {total} images",
            first - 1
        )));
    }
    let mut rt = ServiceRuntime::start("replay", a.service.instance, &a.service.namespace)?;
    let rgb = Topic::FrameRgb;
    let output = rt.frame_output(rgb, expected_frame_bytes(rgb), a.service.backpressure())?;
    eprintln!(
        "gcnloc replay: {} images of {topic} from the ROS 2 bag {}{}",
        total - first,
        a.file.display(),
        super::replay::pace(a.rate)
    );
    rt.ready()?;
    let (start, mut first_log) = (Instant::now(), None);
    let (mut number, mut done) = (0u64, 0u64);
    let mut failure: Option<Failure> = None;
    // Whether to go on: false at a stop request or a failure.
    let each = &mut |t: &str, type_name: &str, log_time: u64, cdr: &[u8]| {
        if t != topic {
            return Ok(true);
        }
        let id = number;
        number += 1;
        if id < first {
            return Ok(true);
        }
        if !rt.keep_running() {
            return Ok(false);
        }
        let img = match decode_image(type_name, cdr) {
            Ok(img) => img,
            Err(e) => {
                eprintln!("gcnloc replay: {topic}: skipping image {id}: {e}");
                rt.skipped();
                return Ok(true);
            }
        };
        if let Some(r) = a.rate {
            let first_log = *first_log.get_or_insert(log_time);
            let due = Duration::from_secs_f64(log_time.saturating_sub(first_log) as f64 / 1e9 / r);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let started = Instant::now();
        let (w, h) = img.rgb.dimensions();
        let header = FrameHeader {
            frame_id: id,
            stamp_ns: if img.stamp_ns == 0 {
                log_time
            } else {
                img.stamp_ns
            },
            dataset_index: id,
            id_stride: 1,
            ..FrameHeader::rgb_frame(w, h)
        };
        let sent = output
            .loan_bytes_overwrite(header, img.rgb.as_raw().len())
            .map_err(Failure::from)
            .and_then(|mut loan| {
                loan.pixels_mut().copy_from_slice(img.rgb.as_raw());
                loan.send().map_err(Failure::from)
            });
        if let Err(e) = sent {
            failure = Some(e);
            return Ok(false);
        }
        rt.processed(started, id);
        rt.published(id);
        done += 1;
        rt.set_progress(done, total - first);
        if let Err(e) = rt.tick(&[]) {
            failure = Some(e.into());
        }
        Ok(failure.is_none())
    };
    bag.each_message(each)
        .map_err(|e| Failure::bad_input(e.to_string()))?;
    if let Some(f) = failure {
        return Err(f);
    }
    let state = match rt.keep_running() {
        true => ServiceState::Finished,
        false => ServiceState::Stopping,
    };
    rt.finish(state, &[])?;
    Ok(())
}
