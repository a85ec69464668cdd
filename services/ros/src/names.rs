//! How rmw_zenoh (Jazzy ≥ 0.2.5, Kilted) names things on Zenoh, as pure functions: the key
//! expression a topic's messages travel on, the liveliness tokens by which `ros2 node list`
//! and `ros2 topic list` see a node and its endpoints, their QoS string, and the attachment
//! every message carries.
//!
//! - topic key: `<domain>/<topic without its leading />/<DDS type name>/<type hash>`, the
//!   DDS type name being `pkg::msg::dds_::Type_`;
//! - node token: `@ros2_lv/<domain>/<session id>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>`;
//! - endpoint token: `@ros2_lv/<domain>/<session id>/<node id>/<entity id>/<MP|MS>/<enclave>/
//!   <namespace>/<node>/<topic>/<DDS type name>/<type hash>/<QoS>`, names with `/` written
//!   `%` (an empty namespace or enclave is `%`);
//! - QoS: `<reliability>:<durability>:<history kind>,<depth>:<deadline>:<lifespan>:<liveliness>`,
//!   a field at its default (reliable, volatile, keep last, infinite) left empty;
//! - attachment (33 bytes): the message's sequence number (i64), its source time stamp (i64,
//!   ns), the length of the publisher's GID (1 byte, 16) and the GID.

/// The admin space of the liveliness tokens.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// `pkg/msg/Type` as DDS names it: `pkg::msg::dds_::Type_`.
pub fn dds_type_name(ros_type: &str) -> String {
    match ros_type.rsplit_once('/') {
        Some((package, name)) => format!("{}::dds_::{name}_", package.replace('/', "::")),
        None => ros_type.to_string(),
    }
}

/// `pkg::msg::dds_::Type_` back to `pkg/msg/Type` (`None` if it is not one).
pub fn ros_type_name(dds: &str) -> Option<String> {
    let (package, name) = dds.rsplit_once("::dds_::")?;
    Some(format!(
        "{}/{}",
        package.replace("::", "/"),
        name.strip_suffix('_')?
    ))
}

/// A topic name fully qualified in the root namespace: `camera/image_raw` → `/camera/image_raw`.
pub fn qualified(topic: &str) -> String {
    match topic.starts_with('/') {
        true => topic.to_string(),
        false => format!("/{topic}"),
    }
}

/// A name in a liveliness token: `/` written `%`, an empty one or `/` alone `%`.
pub fn mangle(name: &str) -> String {
    match name {
        "" | "/" => "%".into(),
        n => n.replace('/', "%"),
    }
}

/// The key expression of a topic's messages.
pub fn topic_key(domain: u32, topic: &str, ros_type: &str, hash: &str) -> String {
    let topic = qualified(topic);
    format!(
        "{domain}/{}/{}/{hash}",
        topic.trim_start_matches('/'),
        dds_type_name(ros_type)
    )
}

/// How many messages a publisher keeps (keep last), over either middleware.
pub const PUBLISHER_DEPTH: u32 = 10;
/// How many messages the camera's subscription keeps (sensor data).
pub const CAMERA_DEPTH: u32 = 5;

/// The reliability of an endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    Reliable,
    BestEffort,
}

/// The QoS string of an endpoint that keeps the last `depth` messages, volatile, no
/// deadline, lifespan or liveliness lease.
pub fn qos(reliability: Reliability, depth: u32) -> String {
    let r = match reliability {
        Reliability::Reliable => "",
        Reliability::BestEffort => "2",
    };
    format!("{r}::,{depth}:,:,:,,")
}

/// Who a token is of: the session, the node.
pub struct NodeId<'a> {
    pub domain: u32,
    pub session: &'a str,
    pub node: u32,
    pub name: &'a str,
}

/// The liveliness token of a node (in the root namespace, no enclave).
pub fn node_token(n: &NodeId<'_>) -> String {
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{}/NN/%/%/{}",
        n.domain,
        n.session,
        n.node,
        n.node,
        mangle(n.name)
    )
}

/// A publisher (`MP`) or a subscription (`MS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Publisher,
    Subscription,
}

/// The liveliness token of an endpoint `entity` of node `n` on `topic`.
pub fn endpoint_token(
    n: &NodeId<'_>,
    (entity, kind): (u32, Endpoint),
    (topic, ros_type, hash): (&str, &str, &str),
    qos: &str,
) -> String {
    let kind = match kind {
        Endpoint::Publisher => "MP",
        Endpoint::Subscription => "MS",
    };
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{entity}/{kind}/%/%/{}/{}/{}/{hash}/{qos}",
        n.domain,
        n.session,
        n.node,
        mangle(n.name),
        mangle(&qualified(topic)),
        dds_type_name(ros_type)
    )
}

/// The attachment of a message: its sequence number, source stamp and the publisher's GID.
pub fn attachment(sequence: i64, stamp_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut a = [0u8; 33];
    a[..8].copy_from_slice(&sequence.to_le_bytes());
    a[8..16].copy_from_slice(&stamp_ns.to_le_bytes());
    a[16] = 16;
    a[17..].copy_from_slice(gid);
    a
}

/// An attachment read back: sequence number, stamp, GID (`None` if it is not one).
pub fn read_attachment(a: &[u8]) -> Option<(i64, i64, &[u8])> {
    let seq = i64::from_le_bytes(a.get(..8)?.try_into().ok()?);
    let stamp = i64::from_le_bytes(a.get(8..16)?.try_into().ok()?);
    let n = *a.get(16)? as usize;
    Some((seq, stamp, a.get(17..17 + n)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_rmw_zenohs() {
        assert_eq!(
            dds_type_name("sensor_msgs/msg/Image"),
            "sensor_msgs::msg::dds_::Image_"
        );
        assert_eq!(
            ros_type_name("sensor_msgs::msg::dds_::Image_").as_deref(),
            Some("sensor_msgs/msg/Image")
        );
        assert_eq!(ros_type_name("Image"), None);
        assert_eq!(
            topic_key(0, "camera/image_raw", "sensor_msgs/msg/Image", "RIHS01_ab"),
            "0/camera/image_raw/sensor_msgs::msg::dds_::Image_/RIHS01_ab"
        );
        let n = NodeId {
            domain: 3,
            session: "a1b2",
            node: 0,
            name: "gcnloc",
        };
        assert_eq!(node_token(&n), "@ros2_lv/3/a1b2/0/0/NN/%/%/gcnloc");
        let t = endpoint_token(
            &n,
            (2, Endpoint::Publisher),
            (
                "/gcnloc/pose",
                "geometry_msgs/msg/PoseWithCovarianceStamped",
                "RIHS01_cd",
            ),
            &qos(Reliability::Reliable, 10),
        );
        assert_eq!(
            t,
            "@ros2_lv/3/a1b2/0/2/MP/%/%/gcnloc/%gcnloc%pose/\
             geometry_msgs::msg::dds_::PoseWithCovarianceStamped_/RIHS01_cd/::,10:,:,:,,"
        );
        assert_eq!(qos(Reliability::BestEffort, 5), "2::,5:,:,:,,");
    }

    #[test]
    fn an_attachment_is_33_bytes_and_reads_back() {
        let gid = [7u8; 16];
        let a = attachment(42, 1_000, &gid);
        assert_eq!(a.len(), 33);
        assert_eq!(read_attachment(&a), Some((42, 1_000, &gid[..])));
        assert_eq!(read_attachment(&a[..20]), None);
    }
}
