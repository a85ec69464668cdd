//! `gcnloc view`: a running pipeline live in Foxglove, over Foxglove's WebSocket protocol
//! (`foxglove.websocket.v1`). Every topic is a channel with the encodings of `gcnloc record`
//! (frames as `foxglove.RawImage`, the attribute images among them; localizations with the
//! predicted place, its probability, the top five and the truth in the header's `class_id`);
//! Foxglove's Image panel shows the frames, a Plot of `localization.class` against
//! `localization.header.frame_id` the trajectory of predictions along the route.
//!
//! Each client gets `serverInfo` and `advertise` when it connects and then the messages of
//! the channels it subscribes to: binary frames of opcode 1, the subscription id (u32), the
//! log time (u64, the capture stamp) and the JSON message.
//!
//! What the viewer could not take is its own count: gaps in frame ids on the topics carried
//! once per frame, and on those carried once per view sequence what the dataflow expected
//! and it did not get ([`gcnloc_launcher::gaps`]).

use gcnloc_contract::dataflow::{self, SequenceRule};
use gcnloc_contract::fail::Failure;
use gcnloc_contract::graph::GraphSpec;
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::topics::Topic;
use gcnloc_launcher::gaps::Gaps;
use gcnloc_recording::foxglove::{channels, messages, schema};
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{topics_option, ServiceArgs};
use gcnloc_transport::transport::FrameInput;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tungstenite::handshake::server::{Request, Response};
use tungstenite::Message;

const SUBPROTOCOL: &str = "foxglove.websocket.v1";

#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Where Foxglove connects (`ws://ADDRESS` in its "Foxglove WebSocket" connection). Only
    /// on this host (loopback) unless --insecure.
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub listen: String,
    /// Listen beyond this host (0.0.0.0, a LAN address) although the server has no
    /// authentication or TLS: anyone who reaches the port sees every topic.
    #[arg(long)]
    pub insecure: bool,
    /// Topics to show, comma separated (default: every topic of a pipeline but `stats`).
    #[arg(long)]
    pub topics: Option<String>,
    /// The map bundle the graph service reads (`gcnloc-graph --map`): with its student's
    /// sequence rule the viewer expects a graph for every view sequence of the frames it
    /// took, and counts the graphs it missed. Without it (or --window), graphs, localizations
    /// and poses are counted against each other only (each sequence has all three).
    #[arg(long, conflicts_with = "window")]
    pub map: Option<PathBuf>,
    /// Without --map: the graph service's frames per sequence (`gcnloc-graph --window`), for
    /// the same count.
    #[arg(long)]
    pub window: Option<usize>,
    /// With --window: the graph service's metres between the frames of a sequence
    /// (`gcnloc-graph --spacing-m`).
    #[arg(long, requires = "window", default_value_t = gcnloc_truth::sequences::SPACING_M)]
    pub spacing_m: f64,
}

impl ViewArgs {
    /// The graph service's sequence rule, as --map or --window gives it.
    fn sequence_rule(&self) -> Result<Option<SequenceRule>, Failure> {
        let spec = match (&self.map, self.window) {
            (Some(path), _) => {
                let bundle = MapBundle::read(path).map_err(Failure::bad_input)?;
                let student = bundle.trained_student(path).map_err(Failure::bad_input)?;
                student.graph.clone()
            }
            (None, Some(0)) => return Err(Failure::bad_input("--window 0: a sequence has frames")),
            (None, Some(window)) => GraphSpec {
                window,
                spacing_m: self.spacing_m,
                ..GraphSpec::mvil(gcnloc_contract::messages::Attribute::DEFAULT.to_vec())
            },
            (None, None) => return Ok(None),
        };
        Ok(dataflow::graph(&spec, 1, "").sequences)
    }
}

/// A message for the clients: channel id, log time, JSON bytes.
type Out = (u32, u64, Arc<Vec<u8>>);

/// Serves one client until it goes: the handshake, the channel list, then its subscriptions.
fn serve(stream: TcpStream, advertise: String, messages: Receiver<Out>) {
    let chosen = |req: &Request, mut resp: Response| {
        let offered = req
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        if offered.split(',').any(|p| p.trim() == SUBPROTOCOL) {
            resp.headers_mut().insert(
                "Sec-WebSocket-Protocol",
                SUBPROTOCOL.parse().expect("a header value"),
            );
        }
        Ok(resp)
    };
    let Ok(mut ws) = tungstenite::accept_hdr(stream, chosen) else {
        return;
    };
    let info = json!({"op": "serverInfo", "name": "gcnloc", "capabilities": [],
        "supportedEncodings": [], "metadata": {}, "sessionId": std::process::id().to_string()});
    if ws.send(Message::text(info.to_string())).is_err()
        || ws.send(Message::text(advertise)).is_err()
    {
        return;
    }
    let _ = ws
        .get_ref()
        .set_read_timeout(Some(Duration::from_millis(5)));
    // channel id → subscription id
    let mut subscribed: HashMap<u32, u32> = HashMap::new();
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let Ok(v) = serde_json::from_str::<Value>(&t) else {
                    continue;
                };
                match v["op"].as_str() {
                    Some("subscribe") => {
                        for s in v["subscriptions"].as_array().into_iter().flatten() {
                            if let (Some(id), Some(ch)) =
                                (s["id"].as_u64(), s["channelId"].as_u64())
                            {
                                subscribed.insert(ch as u32, id as u32);
                            }
                        }
                    }
                    Some("unsubscribe") => {
                        let gone: Vec<u64> = v["subscriptionIds"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .filter_map(|x| x.as_u64())
                            .collect();
                        subscribed.retain(|_, s| !gone.contains(&(*s as u64)));
                    }
                    _ => {}
                }
            }
            Ok(Message::Close(_)) => return,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return,
        }
        loop {
            match messages.try_recv() {
                Ok((ch, time, data)) => {
                    let Some(&sub) = subscribed.get(&ch) else {
                        continue;
                    };
                    let mut frame = Vec::with_capacity(13 + data.len());
                    frame.push(1u8);
                    frame.extend_from_slice(&sub.to_le_bytes());
                    frame.extend_from_slice(&time.to_le_bytes());
                    frame.extend_from_slice(&data);
                    if ws.send(Message::binary(frame)).is_err() {
                        return;
                    }
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => return,
            }
        }
    }
}

/// How often the viewer says what it missed, when it missed more.
const STATUS_PERIOD: Duration = Duration::from_secs(5);

/// The viewer's own count, topic by topic: what it took, and what its writers skipped while
/// it was full (`gcnloc view: frame/rgb 40 taken, 20 skipped; …`). A viewer never holds the
/// pipeline back: what it skipped is the viewer's loss, not the pipeline's.
fn status(inputs: &[(u32, Topic, FrameInput)], gaps: &Gaps) -> String {
    let parts: Vec<String> = inputs
        .iter()
        .map(|(_, t, i)| (t, i.received(), gaps.skipped(*t).unwrap_or(i.dropped())))
        .filter(|(_, taken, skipped)| taken + skipped > 0)
        .map(|(t, taken, skipped)| format!("{} {taken} taken, {skipped} skipped", t.name()))
        .collect();
    match parts.is_empty() {
        true => "gcnloc view: nothing taken yet".into(),
        false => format!("gcnloc view: {}", parts.join("; ")),
    }
}

/// Sends one message to every connected client (converted only when one is connected).
fn show(
    frame: &gcnloc_transport::transport::Frame,
    id: u32,
    topic: Topic,
    clients: &Mutex<Vec<Sender<Out>>>,
    rt: &mut ServiceRuntime,
) {
    let started = Instant::now();
    let h = *frame.header();
    if clients.lock().is_ok_and(|c| c.is_empty()) {
        rt.processed(started, h.frame_id);
        return;
    }
    match messages(topic, frame) {
        Ok(on_channels) => {
            // The topic's channels have the ids from `id` on.
            for (channel, v) in (id..).zip(on_channels) {
                let Some(v) = v else { continue };
                let data = Arc::new(serde_json::to_vec(&v).expect("plain data"));
                if let Ok(mut c) = clients.lock() {
                    c.retain(|tx| tx.send((channel, h.stamp_ns, data.clone())).is_ok());
                }
            }
            rt.processed(started, h.frame_id);
        }
        Err(e) => {
            let t = topic.name();
            eprintln!("gcnloc view: skipping a {t} message {}: {e}", h.frame_id);
            rt.skipped();
        }
    }
}

pub fn run(a: &ViewArgs) -> Result<(), Failure> {
    a.service.check()?;
    let topics: Vec<Topic> = topics_option(a.topics.as_deref())?
        .unwrap_or_else(|| gcnloc_contract::topics::MESSAGE_TOPICS.to_vec());
    let ports = dataflow::view(&topics);
    if a.service.declared(&ports) {
        return Ok(());
    }
    let mut gaps = Gaps::new(&topics, a.sequence_rule()?);
    if !gcnloc_transport::net::stays_on_host(&a.listen) && !a.insecure {
        return Err(Failure::bad_input(format!(
            "--listen {}: the viewer would serve every topic to anyone who reaches it, without \
             authentication or TLS: listen on 127.0.0.1 and reach it through an SSH tunnel \
             (ssh -L 8765:127.0.0.1:8765 robot), or give --insecure on a network you trust",
            a.listen
        )));
    }
    let listener = TcpListener::bind(&a.listen)
        .map_err(|e| Failure::bad_input(format!("--listen {}: {e}", a.listen)))?;
    listener.set_nonblocking(true).map_err(Failure::failed)?;
    // Channel ids from 1, in topic order; a topic's channels (`pose` and its fix) in a row.
    let mut advertised: Vec<Value> = Vec::new();
    let mut first_ids: Vec<u32> = Vec::new();
    for &t in &topics {
        first_ids.push(advertised.len() as u32 + 1);
        for (name, kind) in channels(t) {
            advertised.push(json!({"id": advertised.len() as u32 + 1, "topic": name,
                "encoding": "json", "schemaName": kind, "schema": schema(kind).to_string(),
                "schemaEncoding": "jsonschema"}));
        }
    }
    let channels = advertised;
    let advertise = json!({"op": "advertise", "channels": channels}).to_string();
    let mut rt = ServiceRuntime::start("view", a.service.instance, &a.service.namespace)?;
    // Its subscribers made one after the other (FrameInput::open_many): a viewer joining a
    // running pipeline takes its topics' frames from the first on.
    let mut inputs: Vec<(u32, Topic, FrameInput)> = rt
        .inputs(&ports.ports)?
        .into_iter()
        .zip(&ports.ports)
        .enumerate()
        .map(|(i, (input, port))| (first_ids[i], port.topic, input))
        .collect();
    let clients: Arc<Mutex<Vec<Sender<Out>>>> = Arc::default();
    eprintln!(
        "gcnloc view: {} topics of namespace {} on ws://{} (Foxglove: open a Foxglove WebSocket connection to it)",
        inputs.len(),
        a.service.namespace.as_str(),
        a.listen
    );
    let waitset = FrameInput::waitset()?;
    rt.ready()?;
    let mut said = Instant::now();
    let mut missed_said = 0;
    while rt.keep_running() {
        if let Ok((stream, _)) = listener.accept() {
            let _ = stream.set_nonblocking(false);
            let (tx, rx) = channel();
            if let Ok(mut c) = clients.lock() {
                c.push(tx);
            }
            let advertise = advertise.clone();
            std::thread::spawn(move || serve(stream, advertise, rx));
        }
        // Sleep on every topic's events at once (short, for new clients), then take all that
        // waits on each: the viewer's ports are lossy, so a writer never waits for it, and
        // what it could not take is its own count.
        let refs: Vec<&FrameInput> = inputs.iter().map(|(_, _, i)| i).collect();
        FrameInput::wait_any(&waitset, &refs, Duration::from_millis(50))?;
        for (id, topic, input) in inputs.iter_mut() {
            while let Some(frame) = input.next(Duration::ZERO)? {
                gaps.take(*topic, frame.header());
                show(&frame, *id, *topic, &clients, &mut rt);
            }
        }
        let refs: Vec<&FrameInput> = inputs.iter().map(|(_, _, i)| i).collect();
        rt.tick(&refs)?;
        let missed: u64 = refs.iter().map(|i| i.dropped()).sum::<u64>() + gaps.total_skipped();
        if missed > missed_said && said.elapsed() > STATUS_PERIOD {
            eprintln!("{}", status(&inputs, &gaps));
            (said, missed_said) = (Instant::now(), missed);
        }
    }
    eprintln!("{}", status(&inputs, &gaps));
    let refs: Vec<&FrameInput> = inputs.iter().map(|(_, _, i)| i).collect();
    rt.finish(gcnloc_contract::messages::ServiceState::Stopping, &refs)?;
    Ok(())
}
