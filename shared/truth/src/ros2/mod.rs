//! ROS 2 as the ground truth reads it, without a ROS install: CDR ([`cdr`]) and the standard
//! messages of a bag as a dataset ([`msg`]: `crate::dataset`'s `rosbag2:`). What gcnloc
//! writes as ROS 2 (recordings, live topics) is the contract's `ros2` (gcnloc-contract).

pub mod cdr;
pub mod msg;

/// The camera's frames (`frame/rgb`) as a ROS 2 topic: what gcnloc's own bags hold, and the
/// topic a bag as a dataset is read from when it has no other camera.
pub const CAMERA_TOPIC: &str = "/gcnloc/frame/rgb";
