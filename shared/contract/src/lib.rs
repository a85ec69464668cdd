//! The data contract between gcnloc's processes, and with a stranger's: the message layouts
//! ([`messages`], [`graph`], [`pose`]), topic names ([`topics`]) and their limits
//! ([`limits`]), the dataflow rules (what each service reads and writes, what a pipeline may
//! expect: [`dataflow`]), the protocol a client in another language reads ([`protocol`]),
//! the map bundle ([`map`], [`bundle`]), the attribute settings ([`attributes`]) and ROS 2's
//! face of them ([`ros2`]). Plain data: the shared-memory ports that carry it are
//! gcnloc-transport's.

pub mod attributes;
pub mod bundle;
pub mod dataflow;
pub mod fail;
pub mod graph;
pub mod limits;
pub mod map;
pub mod messages;
pub mod pose;
pub mod protocol;
pub mod ros2;
pub mod topics;

/// Exit code of a service whose input or arguments are wrong (missing dataset, bad option):
/// the launcher does not restart such a service, it reports the message and stops
/// ([`fail::Kind::BadInput`]).
pub const EXIT_BAD_INPUT: i32 = 2;
