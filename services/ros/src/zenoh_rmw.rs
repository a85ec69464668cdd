//! Joining a ROS 2 graph over rmw_zenoh ([`crate::names`] has the wire format): a Zenoh
//! session in client mode to a router (`--router`, loopback by default, as rmw_zenoh's
//! `ros2 run rmw_zenoh_cpp rmw_zenohd`), with no listener and no multicast scouting; the
//! node's liveliness token, and one per publisher and subscription, so that ROS 2's tools see
//! them; messages as CDR with rmw_zenoh's attachment.

use crate::names::{self, Endpoint, NodeId, Reliability};
use crate::{Received, RosCamera, RosPublisher};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::ros2::msg::MsgType;
use std::time::Duration;
use zenoh::Wait;

pub struct ZenohNode {
    session: zenoh::Session,
    tokens: Vec<zenoh::liveliness::LivelinessToken>,
    domain: u32,
    zid: String,
    name: String,
    next_entity: u32,
}

fn failed(what: &str) -> impl Fn(zenoh::Error) -> Failure + '_ {
    move |e| Failure::failed(format!("rmw_zenoh {what}: {e}"))
}

/// A random GID for an endpoint (rmw_zenoh's are random too).
fn gid() -> [u8; 16] {
    let mut g = [0u8; 16];
    let seed = gcnloc_transport::time::now_ns() ^ (u64::from(std::process::id()) << 32);
    let mut rng = gcnloc_truth::rng::Rng::new(seed);
    for b in &mut g {
        *b = (rng.next_u64() & 0xff) as u8;
    }
    g
}

impl ZenohNode {
    /// A session to `router` and the node `name`'s token.
    pub fn open(router: &str, domain: u32, name: &str) -> Result<Self, Failure> {
        let bad = |e: &dyn std::fmt::Display| Failure::bad_input(format!("--router {router}: {e}"));
        let mut config = zenoh::Config::default();
        for (key, value) in [
            ("mode", "\"client\"".to_string()),
            ("connect/endpoints", format!("[{router:?}]")),
            ("listen/endpoints", "[]".into()),
            ("scouting/multicast/enabled", "false".into()),
        ] {
            config.insert_json5(key, &value).map_err(|e| bad(&e))?;
        }
        let session = zenoh::open(config).wait().map_err(|e| {
            Failure::bad_input(format!(
                "cannot reach the Zenoh router at {router} ({e}): start one (rmw_zenoh's \
                 `ros2 run rmw_zenoh_cpp rmw_zenohd`, or `zenohd`) or give --router"
            ))
        })?;
        let zid = session.zid().to_string();
        let mut node = Self {
            session,
            tokens: Vec::new(),
            domain,
            zid,
            name: name.to_string(),
            next_entity: 1,
        };
        let token = names::node_token(&node.id());
        node.declare(&token)?;
        Ok(node)
    }

    fn id(&self) -> NodeId<'_> {
        NodeId {
            domain: self.domain,
            session: &self.zid,
            node: 0,
            name: &self.name,
        }
    }

    fn declare(&mut self, token: &str) -> Result<(), Failure> {
        let t = self
            .session
            .liveliness()
            .declare_token(token.to_string())
            .wait()
            .map_err(failed("liveliness token"))?;
        self.tokens.push(t);
        Ok(())
    }

    fn endpoint(
        &mut self,
        kind: Endpoint,
        topic: &str,
        ty: &MsgType,
        r: Reliability,
    ) -> Result<(), Failure> {
        let entity = self.next_entity;
        self.next_entity += 1;
        // As over DDS (docs/ros2.md): a publisher keeps the last 10, the camera's reader 5.
        let depth = match kind {
            Endpoint::Publisher => names::PUBLISHER_DEPTH,
            Endpoint::Subscription => names::CAMERA_DEPTH,
        };
        let token = names::endpoint_token(
            &self.id(),
            (entity, kind),
            (topic, ty.name, ty.hash),
            &names::qos(r, depth),
        );
        self.declare(&token)
    }

    /// A publisher of `ty` on `topic`.
    pub fn publisher(
        &mut self,
        topic: &str,
        ty: &'static MsgType,
        r: Reliability,
    ) -> Result<Box<dyn RosPublisher>, Failure> {
        let key = names::topic_key(self.domain, topic, ty.name, ty.hash);
        let publisher = self
            .session
            .declare_publisher(key)
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .wait()
            .map_err(failed("publisher"))?;
        self.endpoint(Endpoint::Publisher, topic, ty, r)?;
        Ok(Box::new(ZenohPublisher {
            publisher,
            gid: gid(),
            sequence: 0,
        }))
    }

    /// The messages of `topic` of any type (the key's type segment says which), declared as a
    /// subscription of `ty` (best effort: sensor data).
    pub fn subscribe(&mut self, topic: &str, ty: &MsgType) -> Result<ZenohCamera, Failure> {
        let key = format!(
            "{}/{}/*/*",
            self.domain,
            names::qualified(topic).trim_start_matches('/')
        );
        let subscriber = self
            .session
            .declare_subscriber(key)
            .with(zenoh::handlers::FifoChannel::new(8))
            .wait()
            .map_err(failed("subscriber"))?;
        self.endpoint(Endpoint::Subscription, topic, ty, Reliability::BestEffort)?;
        Ok(ZenohCamera { subscriber })
    }

    pub fn close(self) {
        drop(self.tokens);
        let _ = self.session.close().wait();
    }
}

struct ZenohPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
}

impl RosPublisher for ZenohPublisher {
    fn publish(&mut self, cdr: Vec<u8>) -> Result<(), Failure> {
        self.sequence += 1;
        let now = gcnloc_transport::time::now_ns() as i64;
        let attachment = names::attachment(self.sequence, now, &self.gid);
        self.publisher
            .put(cdr)
            .attachment(attachment.to_vec())
            .wait()
            .map_err(failed("put"))
    }

    fn has_subscriber(&self) -> bool {
        self.publisher
            .matching_status()
            .wait()
            .is_ok_and(|m| m.matching())
    }
}

pub struct ZenohCamera {
    subscriber:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
}

impl RosCamera for ZenohCamera {
    fn next(&mut self, wait: Duration) -> Option<Received> {
        let sample = self.subscriber.recv_timeout(wait).ok().flatten()?;
        let key = sample.key_expr().as_str();
        // `<domain>/<topic…>/<DDS type>/<hash>`: the type is the last but one segment.
        let dds = key.rsplit('/').nth(1).unwrap_or_default();
        let attachment = sample.attachment().map(|a| a.to_bytes().into_owned());
        let source = attachment
            .as_deref()
            .and_then(names::read_attachment)
            .map(|(seq, _, gid)| (gid.to_vec(), seq));
        Some(Received {
            ros_type: names::ros_type_name(dds).unwrap_or_else(|| dds.to_string()),
            cdr: sample.payload().to_bytes().into_owned(),
            source,
        })
    }
}
