//! The link between a `bridge out` and a `bridge in`: where it goes (Zenoh endpoints or a
//! configuration file), its keys, the bytes of a message on it (the 88 header bytes, then the
//! payload) and the tally both ends keep of what went over it.

use gcnloc_shared::messages::FrameHeader;
use gcnloc_shared::service::Failure;
use gcnloc_shared::topics::Topic;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::PathBuf;
use zenoh::Wait;

/// Where the link goes: Zenoh endpoints, or a Zenoh configuration file.
#[derive(clap::Args, Debug)]
pub struct LinkArgs {
    /// A Zenoh endpoint to connect to, e.g. tcp/192.168.1.20:7447 (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// A Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable). Only on this
    /// host (loopback) unless --insecure: this build authenticates no peer.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Listen beyond this host (tcp/0.0.0.0:7447, a LAN address) although this build has no
    /// authentication or encryption (Zenoh's TCP transport only): anyone who reaches the port
    /// can put frames into the pipeline. For a trusted network, or a link tunnelled
    /// otherwise (an SSH tunnel, a VPN); docs/deployment.md, "Security".
    #[arg(long)]
    pub insecure: bool,
    /// A Zenoh configuration file (JSON5); --connect and --listen add to it. Settings this
    /// build cannot apply (TLS, QUIC or other transports, user/password or public-key
    /// authentication) are refused, not ignored.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// The first part of every Zenoh key, the same on both sides: two links on one Zenoh
    /// network stay apart with two keys.
    #[arg(long, default_value = "gcnloc")]
    pub key: String,
}

/// A Zenoh session on the link's endpoints; a configuration Zenoh refuses is bad input.
pub fn open_session(link: &LinkArgs) -> Result<zenoh::Session, Failure> {
    let bad = |what: &str, e: &dyn std::fmt::Display| Failure::bad_input(format!("{what}: {e}"));
    zenoh::key_expr::KeyExpr::try_from(format!("{}/x", link.key))
        .map_err(|e| bad(&format!("--key {:?}", link.key), &e))?;
    let mut config = match &link.zenoh_config {
        Some(path) => {
            zenoh::Config::from_file(path).map_err(|e| bad(&path.display().to_string(), &e))?
        }
        None => zenoh::Config::default(),
    };
    let mut set = |key: &str, value: String, option: &str| {
        config
            .insert_json5(key, &value)
            .map_err(|e| bad(&format!("{option} {value}"), &e))
    };
    for (list, key, option) in [
        (&link.connect, "connect/endpoints", "--connect"),
        (&link.listen, "listen/endpoints", "--listen"),
    ] {
        if !list.is_empty() {
            set(key, json!(list).to_string(), option)?;
        }
    }
    let endpoints = |key: &str| -> Vec<String> {
        config
            .get_json(key)
            .ok()
            .and_then(|j| serde_json::from_str::<Value>(&j).ok())
            .map(|v| endpoint_strings(&v))
            .unwrap_or_default()
    };
    // Zenoh's default (a peer listens on tcp/[::]:0, every interface) is not a listener
    // anybody asked for: it is replaced by none below.
    let defaults = zenoh::Config::default();
    let given = |key: &str| config.get_json(key).ok() != defaults.get_json(key).ok();
    let listen = match given("listen/endpoints") {
        true => endpoints("listen/endpoints"),
        false => Vec::new(),
    };
    let connect = endpoints("connect/endpoints");
    if link.zenoh_config.is_none() && link.listen.is_empty() && link.connect.is_empty() {
        return Err(Failure::bad_input(
            "give the link: --connect tcp/HOST:PORT or --listen tcp/127.0.0.1:PORT (or \
             --zenoh-config FILE); a bridge no longer listens on every interface and answers \
             multicast scouting unasked",
        ));
    }
    refuse_what_this_build_cannot_apply(&config, &listen, &connect)?;
    if let Some(open) = listen.iter().find(|e| !gcnloc_shared::net::stays_on_host(e)) {
        if !link.insecure {
            return Err(Failure::bad_input(format!(
                "listening on {open} would let anyone who reaches it put frames into the \
                 pipeline, and this build authenticates no peer (Zenoh's TCP transport only): \
                 listen on loopback (tcp/127.0.0.1:PORT) and reach it through an SSH tunnel or \
                 a VPN, or give --insecure on a network you trust (docs/deployment.md, \
                 \"Security\")"
            )));
        }
        eprintln!("gcnloc-bridge: listening on {open} without authentication (--insecure)");
    }
    // Nothing listens unasked: no listener but those given (a Zenoh peer otherwise listens
    // on every interface at a random port), no multicast scouting.
    let mut set = |key: &str, value: String, option: &str| {
        config
            .insert_json5(key, &value)
            .map_err(|e| bad(&format!("{option} {value}"), &e))
    };
    if listen.is_empty() {
        set("listen/endpoints", "[]".into(), "listen")?;
    }
    set("scouting/multicast/enabled", "false".into(), "scouting")?;
    zenoh::open(config)
        .wait()
        .map_err(|e| bad("cannot open the Zenoh session (--connect/--listen)", &e))
}

/// The endpoint strings of a Zenoh `endpoints` setting: a list, or a map of lists per mode.
fn endpoint_strings(v: &Value) -> Vec<String> {
    match v {
        Value::String(s) => vec![s.clone()],
        Value::Array(a) => a.iter().flat_map(endpoint_strings).collect(),
        Value::Object(o) => o.values().flat_map(endpoint_strings).collect(),
        _ => Vec::new(),
    }
}

/// A configuration asking for what this build does not have is an error naming the setting,
/// never a link silently weaker than asked: this build has Zenoh's TCP transport only, no TLS,
/// QUIC or other links, no user/password or public-key authentication.
fn refuse_what_this_build_cannot_apply(
    config: &zenoh::Config,
    listen: &[String],
    connect: &[String],
) -> Result<(), Failure> {
    let refuse = |what: String| {
        Failure::bad_input(format!(
            "{what}: this build of gcnloc-bridge has Zenoh's TCP transport only, without TLS \
             or authentication, and would not apply it (docs/deployment.md, \"Security\")"
        ))
    };
    for e in listen.iter().chain(connect) {
        if !e.starts_with("tcp/") {
            return Err(refuse(format!("the endpoint {e}")));
        }
    }
    for key in [
        "transport/auth/usrpwd/user",
        "transport/auth/usrpwd/password",
        "transport/auth/usrpwd/dictionary_file",
        "transport/auth/pubkey/public_key_pem",
        "transport/auth/pubkey/private_key_pem",
        "transport/auth/pubkey/public_key_file",
        "transport/auth/pubkey/private_key_file",
        "transport/link/tls/root_ca_certificate",
        "transport/link/tls/listen_private_key",
        "transport/link/tls/listen_certificate",
        "transport/link/tls/connect_private_key",
        "transport/link/tls/connect_certificate",
        "transport/link/tls/enable_mtls",
    ] {
        let set = config
            .get_json(key)
            .is_ok_and(|j| !matches!(j.trim(), "null" | "false" | ""));
        if set {
            return Err(refuse(format!("the setting {key}")));
        }
    }
    Ok(())
}

pub fn zenoh_failure(what: &str) -> impl Fn(zenoh::Error) -> Failure + '_ {
    move |e| Failure::fatal(format!("zenoh {what}: {e}"))
}

/// The Zenoh key of a topic on the link.
pub fn topic_key(key: &str, topic: Topic) -> String {
    format!("{key}/{}", topic.name())
}

/// The key on which a `bridge out` says it has sent everything (a query: the answer is
/// what arrived).
pub fn end_key(key: &str) -> String {
    format!("{key}/bridge/end")
}

/// One message on the link: the header's wire bytes, then the payload.
pub fn encode(header: &FrameHeader, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(FrameHeader::WIRE_BYTES + payload.len());
    out.extend_from_slice(&header.to_wire());
    out.extend_from_slice(payload);
    out
}

pub fn decode(bytes: &[u8]) -> Result<(FrameHeader, &[u8]), String> {
    let header = FrameHeader::from_wire(bytes).ok_or_else(|| {
        format!(
            "{} bytes, shorter than a {}-byte header",
            bytes.len(),
            FrameHeader::WIRE_BYTES
        )
    })?;
    Ok((header, &bytes[FrameHeader::WIRE_BYTES..]))
}

/// What a `bridge out` sent on each topic, and what a `bridge in` received: the end of a run.
#[derive(Debug, Default, PartialEq)]
pub struct Tally {
    /// Messages per topic name.
    pub messages: BTreeMap<String, u64>,
    /// Frames of the far source: the newest `frame/rgb` id + 1 (when frame/rgb is bridged).
    pub frames: Option<u64>,
}

impl Tally {
    pub fn count(&mut self, topic: Topic, frame_id: u64) {
        *self.messages.entry(topic.name()).or_default() += 1;
        if topic == Topic::FrameRgb {
            self.frames = Some(self.frames.unwrap_or(0).max(frame_id + 1));
        }
    }

    pub fn to_json(&self) -> Value {
        json!({"messages": self.messages, "frames": self.frames})
    }

    pub fn from_json(v: &Value) -> Result<Self, String> {
        let messages = v["messages"]
            .as_object()
            .ok_or("no `messages` object")?
            .iter()
            .map(|(k, n)| Ok((k.clone(), n.as_u64().ok_or(format!("{k}: not a count"))?)))
            .collect::<Result<_, String>>()?;
        Ok(Self {
            messages,
            frames: v["frames"].as_u64(),
        })
    }

    /// Messages `self` (sent) has that `arrived` has not, per topic.
    pub fn missing_from(&self, arrived: &Tally) -> BTreeMap<String, u64> {
        self.messages
            .iter()
            .map(|(t, &n)| {
                (
                    t.clone(),
                    n.saturating_sub(*arrived.messages.get(t).unwrap_or(&0)),
                )
            })
            .filter(|(_, n)| *n > 0)
            .collect()
    }

    pub fn total(&self) -> u64 {
        self.messages.values().sum()
    }
}

/// The key on which a `bridge in` acknowledges the messages it has published (a count, u64
/// little-endian).
pub fn ack_key(key: &str) -> String {
    format!("{key}/bridge/ack")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_on_the_link_is_the_header_then_the_payload() {
        let h = FrameHeader {
            frame_id: 7,
            id_stride: 2,
            width: 3,
            height: 1,
            ..FrameHeader::default()
        };
        let bytes = encode(&h, &[1, 2, 3]);
        assert_eq!(bytes.len(), FrameHeader::WIRE_BYTES + 3);
        let (back, payload) = decode(&bytes).unwrap();
        assert_eq!((back, payload), (h, &[1u8, 2, 3][..]));
        let e = decode(&bytes[..10]).unwrap_err();
        assert!(e.contains("10 bytes, shorter than a 88-byte header"), "{e}");
    }

    #[test]
    fn what_never_arrived_is_counted_per_topic_and_frames_by_the_newest_id() {
        let (mut sent, mut arrived) = (Tally::default(), Tally::default());
        for id in 0..5 {
            sent.count(Topic::FrameRgb, id);
            sent.count(Topic::FrameCanny, id);
            if id != 2 {
                arrived.count(Topic::FrameRgb, id);
            }
            if id < 3 {
                arrived.count(Topic::FrameCanny, id);
            }
        }
        assert_eq!(sent.frames, Some(5));
        assert_eq!(sent.total(), 10);
        let missing = sent.missing_from(&arrived);
        assert_eq!(
            missing,
            BTreeMap::from([("frame/canny".to_string(), 2), ("frame/rgb".to_string(), 1)])
        );
        assert!(arrived.missing_from(&sent).is_empty());
        assert_eq!(Tally::from_json(&sent.to_json()).unwrap(), sent);
        let e = Tally::from_json(&json!({"messages": {"frame/rgb": "x"}})).unwrap_err();
        assert!(e.contains("frame/rgb: not a count"), "{e}");
    }
}
