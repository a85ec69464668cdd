//! gcnloc-bridge: a pipeline's topics from one host to another over Zenoh (the transport of
//! ROS 2's rmw_zenoh and dora-rs), headers intact.
//!
//! - `gcnloc-bridge out` reads the chosen topics of its namespace and puts every message on
//!   the Zenoh key `<key>/<topic>` (`gcnloc/frame/rgb`): the 88 header bytes of
//!   docs/protocol.md, then the payload, with its sequence number (u64 little-endian) as the
//!   Zenoh attachment. It forwards nothing until a `bridge in` subscribes (nothing is sent
//!   into the void while the far side starts), keeps at most `--window` messages the far side
//!   has not taken (so a slow far pipeline holds this one back instead of filling buffers),
//!   and when it is stopped it forwards what still waits, then asks the far side (a query on
//!   `<key>/bridge/end` carrying what it sent) and says what the answer says arrived.
//! - `gcnloc-bridge in` publishes what arrives on the same topics of its namespace, with the
//!   headers as they were: frame ids, stamps, classes, and the id stride of each instance of
//!   a scaled-out stage (one publisher per stage instance, so readers count gaps exactly). It
//!   acknowledges on `<key>/bridge/ack` the sequence number after the last message it took.
//!   In a pipeline it is the source: it ends, Finished, when the far side says it has sent
//!   everything, and reports as dropped the far source's frames that never arrived (so the
//!   launcher expects them and counts them lost).
//!
//! Both take Zenoh endpoints (`--listen tcp/0.0.0.0:7447` on one host, `--connect
//! tcp/HOST:7447` on the other; either side may listen) or a Zenoh configuration file. With
//! endpoints given, multicast scouting is off: the bridge talks to the hosts it is told.
//! docs/deployment.md shows two hosts; docs/protocol.md has the link's keys and bytes.

//!
//! The library holds the two ends (`out`, `inbound`) and the link between them (`link`); the
//! binary is its command line.

pub mod credentials;
pub mod inbound;
pub mod link;
pub mod out;
