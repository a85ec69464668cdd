//! The link between a `bridge out` and a `bridge in`: where it goes (Zenoh endpoints or a
//! configuration file), its keys, the bytes of a message on it (the 88 header bytes, then the
//! payload) and the tally both ends keep of what went over it.

use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::FrameHeader;
use gcnloc_contract::topics::Topic;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::PathBuf;
use zenoh::Wait;

/// Where the link goes: Zenoh endpoints, or a Zenoh configuration file; and how its ends know
/// each other (mutual TLS, or Zenoh's user/password authentication in the file).
#[derive(clap::Args, Debug)]
pub struct LinkArgs {
    /// A Zenoh endpoint to connect to, e.g. quic/192.168.1.20:7447 (with --tls-*) or
    /// tcp/127.0.0.1:7447 (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// A Zenoh endpoint to listen on, e.g. quic/0.0.0.0:7447 (with --tls-*) or
    /// tcp/127.0.0.1:7447 (repeatable). Beyond this host (not loopback) only over QUIC with the
    /// peer authenticated (--tls-*, or user/password in --zenoh-config), or with --insecure.
    #[arg(long)]
    pub listen: Vec<String>,
    /// The certificate authority (PEM) that signed both ends' certificates: with --tls-cert and
    /// --tls-key every link is QUIC (TLS 1.3) with both ends authenticated (mutual TLS), and a peer
    /// without a certificate of this authority is refused. scripts/make-certs.sh makes a
    /// test authority and host certificates (docs/deployment.md, "Security").
    #[arg(long, requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<PathBuf>,
    /// This host's certificate (PEM), signed by --tls-ca; it must name the address the other
    /// side connects to (the connecting side checks it).
    #[arg(long, requires_all = ["tls_ca", "tls_key"])]
    pub tls_cert: Option<PathBuf>,
    /// The private key (PEM, PKCS#8) of --tls-cert.
    #[arg(long, requires_all = ["tls_ca", "tls_cert"])]
    pub tls_key: Option<PathBuf>,
    /// Listen beyond this host without authentication or encryption (plain tcp/0.0.0.0:7447,
    /// a LAN address): anyone who reaches the port can put frames into the pipeline. Only for
    /// a network you trust, or a link carried otherwise (an SSH tunnel, a VPN).
    #[arg(long)]
    pub insecure: bool,
    /// A Zenoh configuration file (JSON5); --connect, --listen and --tls-* add to it. Its TLS
    /// (over QUIC) and user/password settings are applied; what this build cannot apply
    /// (transports other than TCP and QUIC, TLS over TCP, public-key authentication) is
    /// refused, not ignored.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// The first part of every Zenoh key, the same on both sides: two links on one Zenoh
    /// network stay apart with two keys.
    #[arg(long, default_value = "gcnloc")]
    pub key: String,
}

const TLS: &str = "transport/link/tls";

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
    let set = |config: &mut zenoh::Config, key: &str, value: String, option: &str| {
        config
            .insert_json5(key, &value)
            .map_err(|e| bad(&format!("{option} {value}"), &e))
    };
    for (list, key, option) in [
        (&link.connect, "connect/endpoints", "--connect"),
        (&link.listen, "listen/endpoints", "--listen"),
    ] {
        if !list.is_empty() {
            set(&mut config, key, json!(list).to_string(), option)?;
        }
    }
    const LEASE: &str = "transport/link/tx/lease";
    if config.get_json(LEASE).ok() == zenoh::Config::default().get_json(LEASE).ok() {
        set(
            &mut config,
            LEASE,
            LINK_LEASE_MS.to_string(),
            "the link lease",
        )?;
    }
    if let (Some(ca), Some(cert), Some(key)) = (&link.tls_ca, &link.tls_cert, &link.tls_key) {
        let files = crate::credentials::TlsFiles { ca, cert, key };
        let ca = pem_file(ca, "--tls-ca", "CERTIFICATE")?;
        let cert = pem_file(cert, "--tls-cert", "CERTIFICATE")?;
        let key = pem_file(key, "--tls-key", "PRIVATE KEY")?;
        files.check(rustls::pki_types::UnixTime::now())?;
        for (name, value) in [
            ("root_ca_certificate", &ca),
            ("listen_certificate", &cert),
            ("listen_private_key", &key),
            ("connect_certificate", &cert),
            ("connect_private_key", &key),
        ] {
            set(
                &mut config,
                &format!("{TLS}/{name}"),
                json!(value).to_string(),
                "--tls-*",
            )?;
        }
        for name in ["enable_mtls", "verify_name_on_connect"] {
            set(
                &mut config,
                &format!("{TLS}/{name}"),
                "true".into(),
                "--tls-*",
            )?;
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
            "give the link: --connect quic/HOST:PORT or --listen quic/ADDRESS:PORT with \
             --tls-ca, --tls-cert and --tls-key (or tcp/127.0.0.1:PORT on this host, or \
             --zenoh-config FILE); a bridge listens nowhere and answers no multicast \
             scouting unasked",
        ));
    }
    let security = Security::of(&config, &listen, &connect)?;
    if let Some(open) = listen
        .iter()
        .find(|e| !gcnloc_transport::net::stays_on_host(e))
    {
        let weakness = security.weakness(open);
        if let Some(weakness) = weakness {
            if !link.insecure {
                return Err(Failure::bad_input(format!(
                    "listening on {open} {weakness}, so anyone who reaches it could put frames \
                     into the pipeline: listen on quic/ADDRESS:PORT with --tls-ca, --tls-cert and \
                     --tls-key (scripts/make-certs.sh makes them), or on loopback \
                     (tcp/127.0.0.1:PORT) through an SSH tunnel or a VPN, or give --insecure on a \
                     network you trust (docs/deployment.md, \"Security\")"
                )));
            }
            eprintln!("gcnloc-bridge: listening on {open} {weakness} (--insecure)");
        }
    }
    // Nothing listens unasked: no listener but those given (a Zenoh peer otherwise listens
    // on every interface at a random port), no multicast scouting.
    if listen.is_empty() {
        set(&mut config, "listen/endpoints", "[]".into(), "listen")?;
    }
    set(
        &mut config,
        "scouting/multicast/enabled",
        "false".into(),
        "scouting",
    )?;
    zenoh::open(config).wait().map_err(|e| {
        bad(
            "cannot open the Zenoh session (--connect/--listen/--tls-*)",
            &e,
        )
    })
}

/// The absolute path of a PEM file holding a `what` block, or bad input naming the option.
fn pem_file(path: &std::path::Path, option: &str, what: &str) -> Result<String, Failure> {
    let bad = |why: String| Failure::bad_input(format!("{option} {}: {why}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    // A private key may be of any kind: "BEGIN EC PRIVATE KEY", "BEGIN RSA PRIVATE KEY", ….
    let found = text.contains(&format!("-----BEGIN {what}-----"))
        || (what == "PRIVATE KEY" && text.contains(" PRIVATE KEY-----"));
    if !found {
        return Err(bad(format!("no PEM {what} in it")));
    }
    let path = std::path::absolute(path).map_err(|e| bad(e.to_string()))?;
    Ok(path.to_string_lossy().into_owned())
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

/// How a session's links are protected, from its final configuration.
#[derive(Debug)]
struct Security {
    /// TLS links ask the peer for a certificate of the authority (mutual TLS).
    mutual_tls: bool,
    /// Incoming peers must log in (Zenoh's user/password, checked against a dictionary).
    passwords: bool,
}

impl Security {
    /// What the configuration asks for, once everything it asks for is known to be applied:
    /// a configuration asking for what this build does not have (QUIC or other transports,
    /// public-key authentication; TLS endpoints without certificates) is an error naming the
    /// setting, never a link silently weaker than asked.
    fn of(config: &zenoh::Config, listen: &[String], connect: &[String]) -> Result<Self, Failure> {
        let refuse = |what: String, why: &str| Failure::bad_input(format!("{what}: {why}"));
        let value = |key: &str| {
            config
                .get_json(key)
                .ok()
                .filter(|j| !matches!(j.trim(), "null" | "false" | "" | "[]" | "{}"))
        };
        for key in [
            "transport/auth/pubkey/public_key_pem",
            "transport/auth/pubkey/private_key_pem",
            "transport/auth/pubkey/public_key_file",
            "transport/auth/pubkey/private_key_file",
            "transport/auth/pubkey/known_keys_file",
        ] {
            if value(key).is_some() {
                return Err(refuse(
                    format!("the setting {key}"),
                    "this build of gcnloc-bridge has no public-key authentication and would \
                     not apply it; use mutual TLS (--tls-*) or user/password",
                ));
            }
        }
        let has = |name: &str| value(&format!("{TLS}/{name}")).is_some();
        // Zenoh's mutual TLS runs over QUIC here: its TLS-over-TCP link is not compiled in.
        let tls_endpoint = |e: &&String| e.starts_with("quic/");
        for e in listen.iter().chain(connect) {
            if e.starts_with("tls/") {
                return Err(refuse(
                    format!("the endpoint {e}"),
                    "Zenoh 1.10's TLS-over-TCP link reads and writes one TLS stream from two \
                     tasks at once, which is unsound (eclipse-zenoh/zenoh#2557; here it hung \
                     and crashed a bridge under its two-way traffic), so this build leaves it \
                     out: use quic/HOST:PORT, the same mutual TLS over QUIC",
                ));
            }
            if !e.starts_with("tcp/") && !e.starts_with("quic/") {
                return Err(refuse(
                    format!("the endpoint {e}"),
                    "this build of gcnloc-bridge has Zenoh's TCP and QUIC transports only",
                ));
            }
        }
        let tls_given = has("root_ca_certificate") && has("connect_certificate");
        if tls_given {
            if let Some(e) = listen.iter().chain(connect).find(|e| !tls_endpoint(e)) {
                return Err(refuse(
                    format!("the endpoint {e}"),
                    "with TLS configured every link is QUIC (quic/HOST:PORT): a tcp/ one would \
                     carry the frames unencrypted beside it",
                ));
            }
        }
        let tls_settings = [
            "root_ca_certificate",
            "listen_certificate",
            "listen_private_key",
            "connect_certificate",
            "connect_private_key",
            "enable_mtls",
        ];
        if let Some(name) = tls_settings.iter().find(|n| has(n)) {
            if !listen.iter().chain(connect).any(|e| tls_endpoint(&e)) {
                return Err(refuse(
                    format!("the setting {TLS}/{name}"),
                    "TLS is configured but no endpoint is QUIC (quic/HOST:PORT), so it would \
                     not be applied",
                ));
            }
        }
        if let Some(e) = listen.iter().find(tls_endpoint) {
            if !(has("listen_certificate") && has("listen_private_key")) {
                return Err(refuse(
                    format!("the endpoint {e}"),
                    "listening on QUIC needs this host's certificate and key (--tls-ca, \
                     --tls-cert, --tls-key)",
                ));
            }
        }
        if let Some(e) = connect.iter().find(tls_endpoint) {
            if !has("root_ca_certificate") {
                return Err(refuse(
                    format!("the endpoint {e}"),
                    "connecting over QUIC needs the authority that signed the far side's \
                     certificate (--tls-ca, --tls-cert, --tls-key)",
                ));
            }
        }
        Ok(Self {
            mutual_tls: has("enable_mtls") && has("root_ca_certificate"),
            passwords: value("transport/auth/usrpwd/dictionary_file").is_some(),
        })
    }

    /// What is missing on a listener for strangers to be kept out: None when its peers must
    /// authenticate over an encrypted link.
    fn weakness(&self, endpoint: &str) -> Option<&'static str> {
        match (
            endpoint.starts_with("quic/"),
            self.mutual_tls || self.passwords,
        ) {
            (true, true) => None,
            (true, false) => Some("over QUIC (TLS) but without authenticating its peers"),
            (false, true) => Some("with passwords but unencrypted (plain TCP)"),
            (false, false) => Some("without authentication or encryption (plain TCP)"),
        }
    }
}

/// Closes a bridge's Zenoh session, waiting for it at most `CLOSE_WAIT`, so that a bridge
/// that has finished exits: over QUIC a close can wait on a peer that is already gone (seen
/// under load: a bridge in that had said "end of stream … all arrived" was still there 10 s
/// later, and its launcher took it for stalled and killed it).
pub fn close_session(session: zenoh::Session) {
    let (done, closed) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = session.close().wait();
        let _ = done.send(());
    });
    if closed.recv_timeout(CLOSE_WAIT).is_err() {
        eprintln!(
            "gcnloc-bridge: the Zenoh session did not close within {CLOSE_WAIT:?}; leaving it"
        );
    }
}

const CLOSE_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

pub fn zenoh_failure(what: &str) -> impl Fn(zenoh::Error) -> Failure + '_ {
    move |e| Failure::failed(format!("zenoh {what}: {e}"))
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
    /// In a bridge out's end of stream: how its host's source ended (`None` from a bridge
    /// out that does not say, or in the answer).
    pub source: Option<SourceEnd>,
    /// In a bridge out's end of stream: its liveliness token ([`bridge_out_token`]), which
    /// names the far host in what the bridge in says.
    pub bridge_out: Option<String>,
}

/// How the source of a bridge out's host ended, by its last reports on `stats` when the
/// bridge out stopped: a replay that reached its end, or one stopped before it (its host
/// stopped by SIGINT or SIGTERM, a camera's host stopped) at a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SourceEnd {
    /// Every source of that host said it finished its input.
    pub finished: bool,
    /// Frames its sources had published (the newest id + 1).
    pub frames: u64,
    /// Frames its finite replay has (0: unbounded or unknown).
    pub total: u64,
}

impl SourceEnd {
    fn to_json(self) -> Value {
        json!({
            "ended": if self.finished { "finished" } else { "stopped" },
            "frames": self.frames,
            "total": self.total,
        })
    }

    fn from_json(v: &Value) -> Result<Self, String> {
        let finished = match v["ended"].as_str() {
            Some("finished") => true,
            Some("stopped") => false,
            other => {
                return Err(format!(
                    "source.ended: {other:?} is not finished or stopped"
                ))
            }
        };
        let count = |k: &str| v[k].as_u64().ok_or(format!("source.{k}: not a count"));
        Ok(Self {
            finished,
            frames: count("frames")?,
            total: count("total")?,
        })
    }
}

impl Tally {
    pub fn count(&mut self, topic: Topic, frame_id: u64) {
        *self.messages.entry(topic.name()).or_default() += 1;
        if topic == Topic::FrameRgb {
            self.frames = Some(self.frames.unwrap_or(0).max(frame_id + 1));
        }
    }

    pub fn to_json(&self) -> Value {
        let mut v = json!({"messages": self.messages, "frames": self.frames});
        if let Some(source) = self.source {
            v["source"] = source.to_json();
        }
        if let Some(token) = &self.bridge_out {
            v["bridge_out"] = json!(token);
        }
        v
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
            source: match &v["source"] {
                Value::Null => None,
                source => Some(SourceEnd::from_json(source)?),
            },
            bridge_out: v["bridge_out"].as_str().map(str::to_string),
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

/// The Zenoh liveliness token of a `bridge out` started at `start_ns`: a bridge in sees it
/// come and go (Zenoh removes it when the out's session closes, or after the link lease when
/// its host went silent), and so tells a restarted bridge out from a lost one.
pub fn bridge_out_token(key: &str, start_ns: u64) -> String {
    format!("{key}/bridge/out/{start_ns}")
}

/// The key of every bridge out's liveliness token ([`bridge_out_token`]).
pub fn bridge_out_tokens(key: &str) -> String {
    format!("{key}/bridge/out/*")
}

/// The key on which a `bridge in` acknowledges the messages it has published ([`Ack`]).
pub fn ack_key(key: &str) -> String {
    format!("{key}/bridge/ack")
}

/// An acknowledgement: the sequence number after the last message a bridge in took, and which
/// bridge in it is (its start time, ns: a restarted one is another), 16 bytes little-endian.
/// A bridge in says it even before it has taken anything (`next` 0), so that a bridge out
/// knows at once that a new one took over from one that went — over QUIC a killed peer's
/// session lingers for the lease, while its successor's subscriber already matches, and the
/// window full of what the dead one never acknowledged held the new one off forever. An
/// 8-byte payload (`next` alone, an older bridge in) is read as from an unknown one (0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ack {
    pub next: u64,
    pub bridge_in: u64,
}

impl Ack {
    pub fn to_bytes(self) -> [u8; 16] {
        let mut b = [0u8; 16];
        b[..8].copy_from_slice(&self.next.to_le_bytes());
        b[8..].copy_from_slice(&self.bridge_in.to_le_bytes());
        b
    }

    pub fn from_bytes(b: &[u8]) -> Option<Self> {
        let word = |i: usize| {
            <[u8; 8]>::try_from(b.get(i..i + 8)?)
                .ok()
                .map(u64::from_le_bytes)
        };
        match b.len() {
            8 => Some(Self {
                next: word(0)?,
                bridge_in: 0,
            }),
            16 => Some(Self {
                next: word(0)?,
                bridge_in: word(8)?,
            }),
            _ => None,
        }
    }
}

/// The link lease both ends announce, ms (Zenoh's default is 10 s, keep-alives every fourth
/// of it): a far end that goes silent — a host that lost power, a killed peer over QUIC,
/// where no connection reset tells — is let go of after it, so its bridge is told within
/// 5 s. A `--zenoh-config` that sets `transport/link/tx/lease` keeps its own.
pub const LINK_LEASE_MS: u64 = 3000;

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

    /// An end of stream says how the far source ended and which bridge out sends it; one
    /// without (an older bridge out) reads as before, one with a bad `source` is refused.
    #[test]
    fn an_end_of_stream_carries_how_the_far_source_ended() {
        let mut sent = Tally::default();
        sent.count(Topic::FrameRgb, 150);
        sent.source = Some(SourceEnd {
            finished: false,
            frames: 151,
            total: 500,
        });
        sent.bridge_out = Some(bridge_out_token("gcnloc", 7));
        let v = sent.to_json();
        assert_eq!(v["source"]["ended"], "stopped");
        assert_eq!(v["bridge_out"], "gcnloc/bridge/out/7");
        assert_eq!(Tally::from_json(&v).unwrap(), sent);
        let old = Tally::from_json(&json!({"messages": {}, "frames": 3})).unwrap();
        assert_eq!((old.source, old.bridge_out), (None, None));
        let e =
            Tally::from_json(&json!({"messages": {}, "source": {"ended": "gone"}})).unwrap_err();
        assert!(e.contains("source.ended: Some(\"gone\")"), "{e}");
    }
}
