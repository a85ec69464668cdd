//! Writing a rosbag2 bag as Jazzy's `ros2 bag record -s mcap` does: a folder holding
//! `metadata.yaml` (version 9) and `<folder name>_0.mcap` (profile `ros2`, each schema the
//! type's `.msg` text as `ros2msg`, each channel `cdr` with its offered QoS profiles and its
//! type hash, and a `rosbag2` metadata record holding the bag's metadata, as rosbag2's MCAP
//! storage writes it). [`BagInfo`] keeps what the metadata says — each topic's type, QoS and
//! message count, the first and last log time — as messages are written, or rebuilds it from
//! a bag's MCAP file ([`BagInfo::of_file`]).

use super::msg::{msg_type, MsgType};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The rosbag2 metadata version written (Jazzy's).
pub const VERSION: u32 = 9;

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagTopic {
    pub name: String,
    pub msg_type: &'static MsgType,
    /// Its publisher's reliability: reliable, or best effort (sensor data).
    pub reliable: bool,
    pub count: u64,
}

/// What a bag's metadata says, kept as it is written.
#[derive(Debug, Clone, PartialEq)]
pub struct BagInfo {
    /// The MCAP file's name, relative to the bag folder.
    pub file: String,
    pub topics: Vec<BagTopic>,
    /// The first and last log time, ns (`u64::MAX`, 0 while empty).
    pub start_ns: u64,
    pub end_ns: u64,
}

/// The MCAP file of the bag folder `folder`: `<folder name>_0.mcap`, as rosbag2 names it.
pub fn mcap_file(folder: &Path) -> PathBuf {
    let name = folder.file_name().unwrap_or_default().to_string_lossy();
    folder.join(format!("{name}_0.mcap"))
}

/// Whether `path` is a rosbag2 bag folder (it holds `metadata.yaml`, or is being written and
/// holds its MCAP file).
pub fn is_bag_folder(path: &Path) -> bool {
    path.is_dir() && (path.join("metadata.yaml").is_file() || mcap_file(path).is_file())
}

/// An infinite QoS duration, as rosbag2 writes it (`RMW_DURATION_INFINITE`).
const INFINITE: &str = "sec: 9223372036\n  nsec: 854775807";

/// The offered QoS profiles of a publisher as rosbag2 (version 9) writes them: a YAML list of
/// one profile, keep last 10, volatile, automatic liveliness, no deadline or lifespan.
pub fn qos_profiles_yaml(reliable: bool) -> String {
    let reliability = if reliable { "reliable" } else { "best_effort" };
    let infinite = INFINITE.replace("\n  ", "\n    ");
    format!(
        "- history: keep_last\n  depth: 10\n  reliability: {reliability}\n  durability: \
         volatile\n  deadline:\n    {infinite}\n  lifespan:\n    {infinite}\n  liveliness: \
         automatic\n  liveliness_lease_duration:\n    {infinite}\n  \
         avoid_ros_namespace_conventions: false"
    )
}

/// The user data of a topic's MCAP channel: its offered QoS profiles and its type hash.
pub fn channel_metadata(t: &BagTopic) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("offered_qos_profiles".into(), qos_profiles_yaml(t.reliable)),
        ("topic_type_hash".into(), t.msg_type.hash.into()),
    ])
}

/// `text`'s lines indented by `n` spaces (the first one too).
fn indent(text: &str, n: usize) -> String {
    let pad = " ".repeat(n);
    text.lines()
        .map(|l| format!("{pad}{l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

impl BagInfo {
    pub fn new(file: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            topics: Vec::new(),
            start_ns: u64::MAX,
            end_ns: 0,
        }
    }

    /// Adds a topic; its index.
    pub fn add_topic(&mut self, name: &str, msg_type: &'static MsgType, reliable: bool) -> usize {
        self.topics.push(BagTopic {
            name: name.into(),
            msg_type,
            reliable,
            count: 0,
        });
        self.topics.len() - 1
    }

    /// Counts a message of topic `index` logged at `log_ns`.
    pub fn count(&mut self, index: usize, log_ns: u64) {
        self.topics[index].count += 1;
        self.start_ns = self.start_ns.min(log_ns);
        self.end_ns = self.end_ns.max(log_ns);
    }

    pub fn messages(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }

    /// The bag's metadata as rosbag2 serialises `BagMetadata` (the mapping under
    /// `rosbag2_bagfile_information`): what the MCAP file's `rosbag2` record holds.
    pub fn metadata(&self) -> String {
        let (start, duration) = match self.messages() {
            0 => (0, 0),
            _ => (self.start_ns, self.end_ns - self.start_ns),
        };
        let count = self.messages();
        let mut y = format!(
            "version: {VERSION}\nstorage_identifier: mcap\nduration:\n  nanoseconds: \
             {duration}\nstarting_time:\n  nanoseconds_since_epoch: {start}\nmessage_count: \
             {count}\ntopics_with_message_count:\n"
        );
        for t in &self.topics {
            let qos = indent(&qos_profiles_yaml(t.reliable), 8);
            let _ = write!(
                y,
                "  - topic_metadata:\n      name: {}\n      type: {}\n      \
                 serialization_format: cdr\n      offered_qos_profiles:\n{qos}\n      \
                 type_description_hash: {}\n    message_count: {}\n",
                t.name, t.msg_type.name, t.msg_type.hash, t.count
            );
        }
        if self.topics.is_empty() {
            y = y.replace(
                "topics_with_message_count:\n",
                "topics_with_message_count: []\n",
            );
        }
        let _ = write!(
            y,
            "compression_format: \"\"\ncompression_mode: \"\"\nrelative_file_paths:\n  - \
             {file}\nfiles:\n  - path: {file}\n    starting_time:\n      \
             nanoseconds_since_epoch: {start}\n    duration:\n      nanoseconds: {duration}\n    \
             message_count: {count}\ncustom_data: ~\nros_distro: jazzy",
            file = self.file
        );
        y
    }

    /// The MCAP metadata record rosbag2's storage writes: `rosbag2` with the bag's metadata.
    pub fn record(&self) -> mcap::records::Metadata {
        mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: BTreeMap::from([("serialized_metadata".into(), self.metadata())]),
        }
    }

    /// Writes `folder/metadata.yaml` (through a file beside it renamed over it: a reader
    /// never sees half of one).
    pub fn write_metadata(&self, folder: &Path) -> std::io::Result<()> {
        let text = format!(
            "rosbag2_bagfile_information:\n{}\n",
            indent(&self.metadata(), 2)
        );
        let tmp = folder.join(".metadata.yaml.tmp");
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, folder.join("metadata.yaml"))
    }

    /// Adds a topic for an MCAP channel of a bag: its type from the channel's schema name, its
    /// reliability from its QoS; `None` for a type gcnloc does not write.
    pub fn add_channel(&mut self, channel: &mcap::Channel<'_>) -> Option<usize> {
        let t = msg_type(&channel.schema.as_ref()?.name)?;
        let qos = channel.metadata.get("offered_qos_profiles");
        let reliable = qos.is_none_or(|q| !q.contains("best_effort"));
        Some(self.add_topic(&channel.topic, t, reliable))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::msg::{IMAGE, POSE_WITH_COVARIANCE_STAMPED};

    #[test]
    fn metadata_counts_each_topic_and_spans_the_log_times() {
        let mut b = BagInfo::new("run_0.mcap");
        let img = b.add_topic("/gcnloc/frame/rgb", msg_type(IMAGE).unwrap(), true);
        let pose = b.add_topic(
            "/gcnloc/pose",
            msg_type(POSE_WITH_COVARIANCE_STAMPED).unwrap(),
            true,
        );
        b.count(img, 5_000);
        b.count(img, 7_000);
        b.count(pose, 6_000);
        let y = b.metadata();
        assert!(y.contains("message_count: 3\n"), "{y}");
        assert!(y.contains("duration:\n  nanoseconds: 2000\n"), "{y}");
        assert!(y.contains("nanoseconds_since_epoch: 5000\n"), "{y}");
        assert!(
            y.contains("name: /gcnloc/frame/rgb\n      type: sensor_msgs/msg/Image\n"),
            "{y}"
        );
        assert!(y.contains("    message_count: 2\n"), "{y}");
        assert!(y.contains("relative_file_paths:\n  - run_0.mcap\n"), "{y}");
        assert_eq!(
            mcap_file(Path::new("/x/run")),
            Path::new("/x/run/run_0.mcap")
        );
    }
}
