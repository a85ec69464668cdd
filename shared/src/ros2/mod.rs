//! ROS 2 without a ROS install: CDR ([`cdr`]) and the standard messages gcnloc reads and
//! writes ([`msg`]), for ROS 2 bags as datasets (`crate::dataset`'s `rosbag2:`), recordings
//! ROS reads (`gcnloc record --format ros2`) and live topics (`gcnloc-ros`).

pub mod bag;
pub mod cdr;
pub mod msg;
pub mod topics;
