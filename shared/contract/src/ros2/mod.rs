//! ROS 2 as gcnloc writes it, without a ROS install: the standard messages of its answers
//! ([`msg`], with the ground truth's decoders), its topics as ROS 2 topics ([`topics`]) and
//! rosbag2's metadata ([`bag`]), for recordings ROS reads (`gcnloc record --format ros2`) and
//! live topics (`gcnloc-ros`). CDR itself is the ground truth's ([`cdr`]).

pub use gcnloc_truth::ros2::cdr;

pub mod bag;
pub mod msg;
pub mod topics;
