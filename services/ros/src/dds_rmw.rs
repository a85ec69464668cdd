//! Joining a ROS 2 graph over DDS (RTPS), as a stock Humble or Jazzy robot speaks it
//! (rmw_fastrtps, rmw_cyclonedds), through RustDDS: a participant in `ROS_DOMAIN_ID`'s domain,
//! ROS 2's topic and type names (`rt/<topic>`, `pkg::msg::dds_::Type_`), messages as CDR
//! (XCDR1, little-endian: what ROS 2's middlewares write by default).
//!
//! Reach ([`Range`]): on this host only unless asked — the participant advertises loopback
//! locators only, joins multicast on no other interface, binds its sockets to loopback
//! ([`crate::reach`]), and finds its peers by unicast to the well-known discovery ports on
//! 127.0.0.1 (what `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`
//! means to ROS 2); `subnet`, the user's choice, is DDS's own multicast discovery.

use crate::names::{self, Reliability};
use crate::{Received, RosCamera, RosPublisher};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::ros2::msg::MsgType;
use rustdds::no_key::{
    DataReader, DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter,
};
use rustdds::policy::{Durability, History, Reliability as DdsReliability};
use rustdds::{
    mio1, DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};
use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

/// How far DDS discovery and traffic reach.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    /// This host only (loopback).
    Localhost,
    /// The local networks: DDS's multicast discovery on every interface.
    Subnet,
}

/// One CDR message as it travels: its encapsulation header and body (shared, not copied,
/// between gcnloc's encoder and RustDDS's writer).
pub struct RawCdr(rustdds::bytes::Bytes);

impl std::fmt::Debug for RawCdr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} bytes of CDR", self.0.len())
    }
}

/// The message's bytes as they are, no serde: gcnloc's encoders write the CDR, its
/// decoders read it (`gcnloc_contract::ros2`).
pub struct RawAdapter;

#[derive(Debug)]
pub struct NoError;

impl std::fmt::Display for NoError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("never")
    }
}

impl std::error::Error for NoError {}

impl SerializerAdapter<RawCdr> for RawAdapter {
    type Error = NoError;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    /// The body: RustDDS writes the encapsulation header itself (little-endian CDR, as the
    /// header gcnloc's writer put there says).
    fn to_bytes(value: &RawCdr) -> Result<rustdds::bytes::Bytes, NoError> {
        Ok(value.0.slice(value.0.len().min(4)..))
    }
}

#[derive(Clone)]
pub struct RawDecoder;

impl<'de> Decode<'de, RawCdr> for RawDecoder {
    type Error = NoError;

    /// The body with its encapsulation header again in front, as gcnloc's reader takes it.
    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, NoError> {
        let little = encoding == RepresentationIdentifier::CDR_LE;
        let mut cdr = Vec::with_capacity(input.len() + 4);
        cdr.extend_from_slice(&[0, u8::from(little), 0, 0]);
        cdr.extend_from_slice(input);
        Ok(RawCdr(cdr.into()))
    }
}

impl DeserializerAdapter<RawCdr> for RawAdapter {
    type Error = NoError;
    type Decoded = RawCdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }

    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl DefaultDecoder<RawCdr> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

pub struct DdsNode {
    participant: DomainParticipant,
    publisher: rustdds::Publisher,
    subscriber: rustdds::Subscriber,
}

/// ROS 2's QoS as DDS policies: reliable (a pose) or best effort (sensor data), volatile,
/// keep last `depth`.
fn qos(r: Reliability, depth: u32) -> QosPolicies {
    let reliability = match r {
        Reliability::Reliable => DdsReliability::Reliable {
            max_blocking_time: rustdds::Duration::from_millis(100),
        },
        Reliability::BestEffort => DdsReliability::BestEffort,
    };
    QosPolicyBuilder::new()
        .reliability(reliability)
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: depth as i32,
        })
        .build()
}

/// ROS 2's DDS topic name: `rt/` and the topic in the root namespace without its `/`.
pub fn dds_topic(topic: &str) -> String {
    format!("rt{}", names::qualified(topic))
}

fn failed(what: &str) -> impl Fn(&dyn std::fmt::Debug) -> Failure + '_ {
    move |e| Failure::failed(format!("DDS {what}: {e:?}"))
}

impl DdsNode {
    /// A participant in `domain`, reaching `range`.
    pub fn open(domain: u32, range: Range) -> Result<Self, Failure> {
        let domain = u16::try_from(domain).map_err(|_| Failure::bad_input("--domain-id"))?;
        let mut builder = DomainParticipantBuilder::new(domain).same_host_loopback(true);
        if range == Range::Localhost {
            builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
            crate::reach::loopback_only();
        }
        let participant = builder
            .build()
            .map_err(|e| Failure::failed(format!("DDS participant in domain {domain}: {e:?}")))?;
        let publisher = participant
            .create_publisher(&qos(Reliability::Reliable, names::PUBLISHER_DEPTH))
            .map_err(|e| failed("publisher")(&e))?;
        let subscriber = participant
            .create_subscriber(&qos(Reliability::BestEffort, names::CAMERA_DEPTH))
            .map_err(|e| failed("subscriber")(&e))?;
        Ok(Self {
            participant,
            publisher,
            subscriber,
        })
    }

    fn topic(&self, topic: &str, ty: &MsgType, q: &QosPolicies) -> Result<rustdds::Topic, Failure> {
        self.participant
            .create_topic(
                dds_topic(topic),
                names::dds_type_name(ty.name),
                q,
                TopicKind::NoKey,
            )
            .map_err(|e| failed("topic")(&e))
    }

    /// A publisher of `ty` on `topic`.
    pub fn publisher(
        &mut self,
        topic: &str,
        ty: &'static MsgType,
        r: Reliability,
    ) -> Result<Box<dyn RosPublisher>, Failure> {
        let q = qos(r, names::PUBLISHER_DEPTH);
        let t = self.topic(topic, ty, &q)?;
        let writer = self
            .publisher
            .create_datawriter_no_key::<RawCdr, RawAdapter>(&t, Some(q))
            .map_err(|e| failed("writer")(&e))?;
        Ok(Box::new(DdsPublisher {
            writer,
            participant: self.participant.clone(),
            topic: dds_topic(topic),
        }))
    }

    /// A best-effort reader of `ty` on `topic` (sensor data).
    pub fn subscribe(&mut self, topic: &str, ty: &MsgType) -> Result<Box<dyn RosCamera>, Failure> {
        let q = qos(Reliability::BestEffort, names::CAMERA_DEPTH);
        let t = self.topic(topic, ty, &q)?;
        let mut reader = self
            .subscriber
            .create_datareader_no_key::<RawCdr, RawAdapter>(&t, Some(q))
            .map_err(|e| failed("reader")(&e))?;
        // Woken when a sample arrives, not polled.
        let poll = mio1::Poll::new().map_err(|e| failed("poll")(&e))?;
        poll.registry()
            .register(&mut reader, mio1::Token(0), mio1::Interest::READABLE)
            .map_err(|e| failed("poll")(&e))?;
        Ok(Box::new(DdsCamera {
            reader,
            poll,
            events: mio1::Events::with_capacity(4),
            ros_type: ty.name.to_string(),
        }))
    }
}

struct DdsPublisher {
    writer: DataWriter<RawCdr, RawAdapter>,
    participant: DomainParticipant,
    topic: String,
}

impl RosPublisher for DdsPublisher {
    fn publish(&mut self, cdr: Vec<u8>) -> Result<(), Failure> {
        // A reader that is slow to acknowledge does not hold the robot back: after
        // max_blocking_time the write fails and the message is dropped (said, not fatal).
        if let Err(e) = self.writer.write(RawCdr(cdr.into()), None) {
            eprintln!("gcnloc-ros: a message not sent on {}: {e:?}", self.topic);
        }
        Ok(())
    }

    fn has_subscriber(&self) -> bool {
        self.participant
            .discovered_readers()
            .iter()
            .any(|r| r.subscription_topic_data.topic_name == self.topic)
    }
}

struct DdsCamera {
    reader: DataReader<RawCdr, RawAdapter>,
    poll: mio1::Poll,
    events: mio1::Events,
    /// DDS tells no type per message: the topic's.
    ros_type: String,
}

impl RosCamera for DdsCamera {
    fn next(&mut self, wait: Duration) -> Option<Received> {
        let deadline = Instant::now() + wait;
        loop {
            match self.reader.take_next_sample() {
                Ok(Some(sample)) => {
                    let id = sample.sample_info().sample_identity();
                    let source = (
                        id.writer_guid.to_bytes().to_vec(),
                        i64::from(id.sequence_number),
                    );
                    return Some(Received {
                        ros_type: self.ros_type.clone(),
                        cdr: sample.into_value().0.into(),
                        source: Some(source),
                    });
                }
                Ok(None) => {}
                Err(e) => eprintln!("gcnloc-ros: DDS read: {e:?}"),
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return None;
            }
            // Until a sample arrives (or the wait is over); an interrupted wait is tried again.
            if let Err(e) = self.poll.poll(&mut self.events, Some(left)) {
                if e.kind() != std::io::ErrorKind::Interrupted {
                    eprintln!("gcnloc-ros: DDS wait: {e}");
                    return None;
                }
            }
        }
    }
}
