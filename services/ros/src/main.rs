//! gcnloc-ros: gcnloc in a ROS 2 graph, with no ROS installed (docs/ros2.md). A camera topic
//! in (`--image-topic`: `sensor_msgs/msg/Image` or `CompressedImage`) becomes `frame/rgb`, and
//! each `pose` goes out as `/gcnloc/pose` (`geometry_msgs/msg/PoseWithCovarianceStamped`,
//! frame `map`), `/gcnloc/fix` (`sensor_msgs/msg/NavSatFix`, a map with positions) and
//! `/diagnostics` (`diagnostic_msgs/msg/DiagnosticArray`: class, probability, unknown, lost
//! frames); with `--frames-out`, `frame/rgb` goes out as an `Image` — over DDS (the default,
//! [`dds_rmw`]) or rmw_zenoh (`--rmw zenoh`, [`zenoh_rmw`]).

mod dds_rmw;
mod names;
mod reach;
mod zenoh_rmw;

use clap::Parser;
use gcnloc_contract::dataflow;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{FrameHeader, ServiceState, NO_CLASS};
use gcnloc_contract::ros2::msg::{decode_image, msg_type, COMPRESSED_IMAGE, IMAGE};
use gcnloc_contract::ros2::topics::{ros_messages, ros_topics};
use gcnloc_contract::topics::Topic;
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{exit_with, ServiceArgs};
use gcnloc_transport::transport::{expected_frame_bytes, Backpressure, FrameInput, FrameOutput};
use names::Reliability;
use std::collections::HashMap;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Joins a ROS 2 graph: a camera topic in as `frame/rgb` (with --image-topic; the pipeline's
/// source then), the pipeline's poses out as standard ROS 2 messages. Only standard types:
/// no package to build on the robot. Not supported: SROS2 security enclaves (refused),
/// TRANSIENT_LOCAL durability, services, parameters.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// The ROS 2 middleware to speak: `dds` (RTPS, what Humble and Jazzy speak by default:
    /// rmw_fastrtps, rmw_cyclonedds) or `zenoh` (rmw_zenoh: Jazzy ≥ 0.2.5 and Kilted's wire
    /// format, through a Zenoh router).
    #[arg(long, value_enum, default_value_t = Rmw::Dds)]
    rmw: Rmw,
    /// DDS: how far discovery and traffic reach — `localhost` (this host, over loopback) or
    /// `subnet` (DDS multicast discovery on the local networks) [default: as
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE` says (LOCALHOST, SUBNET), else localhost].
    #[arg(long, value_enum)]
    discovery_range: Option<dds_rmw::Range>,
    /// The camera topic to take frames from (`sensor_msgs/msg/Image`: rgb8, bgr8, rgba8,
    /// bgra8, mono8, bayer_*8; or `CompressedImage`: JPEG, PNG), each becoming `frame/rgb`
    /// stamped with its header's stamp. Without it, only the poses go out.
    #[arg(long)]
    image_topic: Option<String>,
    /// The camera topic's type: `image` (`sensor_msgs/msg/Image`), `compressed`
    /// (`CompressedImage`), or `auto`: compressed for a topic ending in `/compressed` (as
    /// image_transport names it), else image. Over DDS a topic has one type, so this is the
    /// one subscribed to; over rmw_zenoh each message says its own and both are read.
    #[arg(long, value_enum, default_value_t = ImageType::Auto)]
    image_type: ImageType,
    /// Publish the pipeline's `frame/rgb` as `sensor_msgs/msg/Image` (rgb8, best effort) on
    /// this topic: the camera seen in rviz or Foxglove, or another host's localizer fed over
    /// ROS 2 (`gcnloc bench live --via ros`). Not with --image-topic.
    #[arg(long, conflicts_with = "image_topic")]
    frames_out: Option<String>,
    /// With --frames-out: be ready only once the topic has a subscriber, waiting at most
    /// this many seconds (then said, and ready all the same), so that a camera's first
    /// frames are not sent before anyone listens.
    #[arg(long, requires = "frames_out", value_name = "SECONDS")]
    wait_subscriber: Option<f64>,
    /// The node's name in the ROS 2 graph.
    #[arg(long, default_value = "gcnloc")]
    node_name: String,
    /// The ROS 2 domain, 0–232 [default: `ROS_DOMAIN_ID`, else 0].
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=MAX_DOMAIN))]
    domain_id: Option<u32>,
    /// rmw_zenoh: the Zenoh router to connect to, in client mode (rmw_zenoh's default
    /// router is on this host; another host's is your explicit choice).
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    router: String,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum ImageType {
    Auto,
    Image,
    Compressed,
}

impl ImageType {
    /// The ROS type of camera topic `topic`.
    fn of(self, topic: &str) -> &'static str {
        match self {
            ImageType::Image => IMAGE,
            ImageType::Compressed => COMPRESSED_IMAGE,
            ImageType::Auto if topic.trim_end_matches('/').ends_with("/compressed") => {
                COMPRESSED_IMAGE
            }
            ImageType::Auto => IMAGE,
        }
    }
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Rmw {
    Dds,
    Zenoh,
}

/// One message from a subscription: its ROS type, its CDR, and its publisher's GID and
/// sequence number when the middleware says them.
pub struct Received {
    pub ros_type: String,
    pub cdr: Vec<u8>,
    pub source: Option<(Vec<u8>, i64)>,
}

/// A publisher on a ROS 2 topic.
pub trait RosPublisher {
    fn publish(&mut self, cdr: Vec<u8>) -> Result<(), Failure>;
    /// Whether a subscriber of the topic is known.
    fn has_subscriber(&self) -> bool;
}

/// A subscription to a camera topic.
pub trait RosCamera {
    /// The next message, waiting at most `wait`.
    fn next(&mut self, wait: Duration) -> Option<Received>;
}

/// The node in the ROS 2 graph, over either middleware.
enum Node {
    Dds(dds_rmw::DdsNode),
    Zenoh(zenoh_rmw::ZenohNode),
}

impl Node {
    fn publisher(
        &mut self,
        topic: &str,
        ty: &'static gcnloc_contract::ros2::msg::MsgType,
        r: Reliability,
    ) -> Result<Box<dyn RosPublisher>, Failure> {
        match self {
            Node::Dds(n) => n.publisher(topic, ty, r),
            Node::Zenoh(n) => n.publisher(topic, ty, r),
        }
    }

    fn subscribe(
        &mut self,
        topic: &str,
        ty: &'static gcnloc_contract::ros2::msg::MsgType,
    ) -> Result<Box<dyn RosCamera>, Failure> {
        match self {
            Node::Dds(n) => n.subscribe(topic, ty),
            Node::Zenoh(n) => Ok(Box::new(n.subscribe(topic, ty)?)),
        }
    }

    fn close(self) {
        match self {
            Node::Dds(n) => drop(n),
            Node::Zenoh(n) => n.close(),
        }
    }
}

/// `--discovery-range`, else `ROS_AUTOMATIC_DISCOVERY_RANGE` (or `ROS_LOCALHOST_ONLY=1`, as
/// Humble reads it), else this host only.
fn discovery_range(given: Option<dds_rmw::Range>) -> Result<dds_rmw::Range, Failure> {
    use dds_rmw::Range;
    if std::env::var("ROS_STATIC_PEERS").is_ok_and(|v| !v.trim().is_empty()) {
        return Err(Failure::bad_input(
            "ROS_STATIC_PEERS: static DDS peers are not supported by gcnloc-ros \
             (docs/ros2.md): unset it for this process",
        ));
    }
    if let Some(r) = given {
        return Ok(r);
    }
    if std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v.trim() == "1") {
        return Ok(Range::Localhost);
    }
    match std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE") {
        Ok(v) => match v.trim().to_ascii_uppercase().as_str() {
            "" | "LOCALHOST" | "SYSTEM_DEFAULT" => Ok(Range::Localhost),
            "SUBNET" => Ok(Range::Subnet),
            _ => Err(Failure::bad_input(format!(
                "ROS_AUTOMATIC_DISCOVERY_RANGE={v:?}: gcnloc-ros does LOCALHOST and SUBNET \
                 (OFF and static peers are not supported; docs/ros2.md)"
            ))),
        },
        Err(_) => Ok(Range::Localhost),
    }
}

fn main() -> ExitCode {
    exit_with("gcnloc-ros", run(Args::parse()))
}

/// The highest ROS 2 domain id (DDS's port arithmetic leaves room for 232 on Linux).
const MAX_DOMAIN: i64 = 232;

/// `--domain-id`, else `ROS_DOMAIN_ID` (as ROS 2 reads it), else 0.
fn domain_id(given: Option<u32>) -> Result<u32, Failure> {
    if let Some(d) = given {
        return Ok(d);
    }
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.trim().is_empty() => match v.trim().parse::<u32>() {
            Ok(d) if i64::from(d) <= MAX_DOMAIN => Ok(d),
            _ => Err(Failure::bad_input(format!(
                "ROS_DOMAIN_ID={v:?}: a ROS 2 domain is a number from 0 to {MAX_DOMAIN}"
            ))),
        },
        _ => Ok(0),
    }
}

/// Refuses what ROS 2's environment asks for that gcnloc-ros does not do.
fn check_environment() -> Result<(), Failure> {
    let on = |v: &str| std::env::var(v).is_ok_and(|s| s.eq_ignore_ascii_case("true"));
    if on("ROS_SECURITY_ENABLE") || std::env::var_os("ROS_SECURITY_ENCLAVE_OVERRIDE").is_some() {
        return Err(Failure::bad_input(
            "ROS_SECURITY_ENABLE: SROS2 security enclaves are not supported by gcnloc-ros \
             (docs/ros2.md): unset it for this process, or keep gcnloc's graph apart from \
             the secured one",
        ));
    }
    Ok(())
}

/// Per publisher (its GID), the last sequence number seen: the gaps between them are frames
/// lost on the way.
#[derive(Default)]
struct Gaps {
    last: HashMap<Vec<u8>, i64>,
    lost: u64,
}

impl Gaps {
    /// Counts `seq` of `gid`; how many were skipped before it.
    fn see(&mut self, gid: &[u8], seq: i64) -> u64 {
        let gap = match self.last.insert(gid.to_vec(), seq) {
            Some(last) if seq > last + 1 => (seq - last - 1) as u64,
            _ => 0,
        };
        self.lost += gap;
        gap
    }
}

fn run(args: Args) -> Result<(), Failure> {
    args.service.check()?;
    check_environment()?;
    let backpressure = args.service.backpressure.unwrap_or(Backpressure::Discard);
    let policy = match backpressure {
        Backpressure::Block => dataflow::Policy::Block,
        Backpressure::Discard => dataflow::Policy::Lossy,
    };
    let ports = dataflow::ros(
        args.image_topic.is_some(),
        args.frames_out.is_some(),
        policy,
    );
    if args.service.declared(&ports) {
        return Ok(());
    }
    let domain = domain_id(args.domain_id)?;
    let (mut node, how) = match args.rmw {
        Rmw::Dds => {
            let range = discovery_range(args.discovery_range)?;
            (
                Node::Dds(dds_rmw::DdsNode::open(domain, range)?),
                format!("DDS ({range:?} discovery range)").to_lowercase(),
            )
        }
        Rmw::Zenoh => (
            Node::Zenoh(zenoh_rmw::ZenohNode::open(
                &args.router,
                domain,
                &args.node_name,
            )?),
            format!("rmw_zenoh via {}", args.router),
        ),
    };
    let mut rt = ServiceRuntime::start("ros", args.service.instance, &args.service.namespace)?;
    let known = |name: &str| {
        msg_type(name)
            .ok_or_else(|| Failure::failed(format!("{name}: not among gcnloc's ROS 2 types")))
    };
    let image_type = known(IMAGE)?;
    let mut camera = match &args.image_topic {
        Some(topic) => Some(Camera {
            topic: topic.clone(),
            sub: node.subscribe(topic, known(args.image_type.of(topic))?)?,
            output: rt.frame_output(
                Topic::FrameRgb,
                expected_frame_bytes(Topic::FrameRgb),
                backpressure,
            )?,
            next_id: 0,
            gaps: Gaps::default(),
            wrong_types: HashMap::new(),
        }),
        None => None,
    };
    let mut frames_out = match &args.frames_out {
        Some(topic) => Some((
            rt.frame_input(Topic::FrameRgb)?,
            node.publisher(topic, image_type, Reliability::BestEffort)?,
        )),
        None => None,
    };
    let pose_topics = ros_topics(Topic::Pose)
        .ok_or_else(|| Failure::failed("the pose has no ROS 2 topics".to_string()))?;
    let mut publishers = Vec::new();
    for (name, ty) in &pose_topics {
        publishers.push(node.publisher(name, ty, Reliability::Reliable)?);
    }
    let mut poses: FrameInput = rt.frame_input(Topic::Pose)?;
    let mut said = format!(
        "gcnloc-ros: node /{} on {how} (domain {domain})",
        args.node_name
    );
    if let Some(t) = &args.image_topic {
        said += &format!(", camera {t} ({}) as frame/rgb", args.image_type.of(t));
    }
    if let Some(t) = &args.frames_out {
        said += &format!(", frame/rgb on {t}");
    }
    let names: Vec<&str> = pose_topics.iter().map(|(n, _)| n.as_str()).collect();
    eprintln!("{said}; the pose on {}", names.join(", "));
    if let (Some(seconds), Some((_, publisher))) = (args.wait_subscriber, &frames_out) {
        let started = Instant::now();
        while !publisher.has_subscriber() && started.elapsed().as_secs_f64() < seconds {
            std::thread::sleep(Duration::from_millis(50));
        }
        match publisher.has_subscriber() {
            // Discovery is done; the match a moment after it.
            true => std::thread::sleep(Duration::from_millis(500)),
            false => eprintln!(
                "gcnloc-ros: no subscriber of {} after {seconds} s: ready all the same",
                args.frames_out.as_deref().unwrap_or_default()
            ),
        }
    }
    rt.ready()?;
    while rt.keep_running() {
        let wait = Duration::from_millis(5);
        match (&mut camera, &mut frames_out) {
            (Some(cam), _) => cam.take(&mut rt, wait)?,
            (None, Some((frames, publisher))) => {
                while let Some(f) = frames.next(wait)? {
                    let started = Instant::now();
                    let h = *f.header();
                    let pixels = f.pixels().map_err(|e| Failure::failed(e.to_string()))?;
                    match ros_messages(Topic::FrameRgb, &h, pixels, &[]) {
                        Ok(mut m) => {
                            if let Some(image) = m.pop().flatten() {
                                publisher.publish(image)?;
                            }
                            rt.processed(started, h.frame_id);
                            rt.published(h.frame_id);
                        }
                        Err(e) => {
                            eprintln!("gcnloc-ros: skipping frame {}: {e}", h.frame_id);
                            rt.skipped();
                        }
                    }
                }
            }
            (None, None) => std::thread::sleep(wait),
        }
        let lost = camera.as_ref().map_or(0, |c| c.gaps.lost);
        while let Some(pose) = poses.next(Duration::ZERO)? {
            let extra = [("lost_frames", lost.to_string())];
            let h = *pose.header();
            let payload = pose.pixels().map_err(|e| Failure::failed(e.to_string()))?;
            match ros_messages(Topic::Pose, &h, payload, &extra) {
                Ok(messages) => {
                    for (p, m) in publishers.iter_mut().zip(messages) {
                        if let Some(m) = m {
                            p.publish(m)?;
                        }
                    }
                }
                Err(e) => {
                    eprintln!("gcnloc-ros: skipping a pose: {e}");
                    rt.skipped();
                }
            }
        }
        match &frames_out {
            Some((frames, _)) => rt.tick(&[&poses, frames])?,
            None => rt.tick(&[&poses])?,
        }
    }
    match &frames_out {
        Some((frames, _)) => rt.finish(ServiceState::Stopping, &[&poses, frames])?,
        None => rt.finish(ServiceState::Stopping, &[&poses])?,
    }
    node.close();
    Ok(())
}

/// The camera topic in: each image as `frame/rgb`, counted as a source counts its frames.
struct Camera {
    topic: String,
    sub: Box<dyn RosCamera>,
    output: FrameOutput,
    next_id: u64,
    gaps: Gaps,
    /// Messages of other types on the topic, by type (rmw_zenoh says each one's).
    wrong_types: HashMap<String, u64>,
}

impl Camera {
    /// Every message that came, waiting at most `wait` for the first.
    fn take(&mut self, rt: &mut ServiceRuntime, wait: Duration) -> Result<(), Failure> {
        while let Some(m) = self.sub.next(wait) {
            let started = Instant::now();
            if let Some((gid, seq)) = &m.source {
                let gap = self.gaps.see(gid, *seq);
                if gap > 0 {
                    eprintln!("gcnloc-ros: {gap} camera messages lost before sequence {seq}");
                    rt.dropped(gap);
                }
            }
            if m.ros_type != IMAGE && m.ros_type != COMPRESSED_IMAGE {
                let n = self.wrong_types.entry(m.ros_type.clone()).or_default();
                *n += 1;
                if *n == 1 {
                    eprintln!(
                        "gcnloc-ros: a {} on {}, not an {IMAGE} or {COMPRESSED_IMAGE}: \
                         skipped (and every other one, counted)",
                        m.ros_type, self.topic
                    );
                }
                rt.skipped();
                continue;
            }
            let img = match decode_image(&m.ros_type, &m.cdr) {
                Ok(img) => img,
                Err(e) => {
                    eprintln!("gcnloc-ros: skipping a camera message: {e}");
                    rt.skipped();
                    continue;
                }
            };
            let (w, h) = img.rgb.dimensions();
            let id = self.next_id;
            self.next_id += 1;
            // A camera's frame: where it was and its place are what gcnloc finds out.
            // Stamped as the image is (latencies are counted from it: a camera on another
            // clock, or sim time, shows in them), or now when it is not.
            let header = FrameHeader {
                frame_id: id,
                stamp_ns: match img.stamp_ns {
                    0 => gcnloc_transport::time::now_ns(),
                    s => s,
                },
                dataset_index: id,
                latitude: f64::NAN,
                longitude: f64::NAN,
                odometry_m: f64::NAN,
                class_id: NO_CLASS,
                id_stride: 1,
                ..FrameHeader::rgb_frame(w, h)
            };
            let mut loan = self
                .output
                .loan_bytes_overwrite(header, img.rgb.as_raw().len())?;
            loan.pixels_mut().copy_from_slice(img.rgb.as_raw());
            loan.send()?;
            rt.processed(started, id);
            rt.published(id);
            rt.set_progress(self.next_id, 0);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_counted_per_publisher() {
        let mut g = Gaps::default();
        assert_eq!(g.see(b"a", 1), 0);
        assert_eq!(g.see(b"a", 2), 0);
        assert_eq!(g.see(b"b", 9), 0, "another publisher starts where it is");
        assert_eq!(g.see(b"a", 5), 2);
        assert_eq!(g.lost, 2);
    }
}
