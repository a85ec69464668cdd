//! `gcnloc record`: every message of a pipeline's topics into an MCAP file (the format of
//! ROS 2 bags and Foxglove), streamed to disk in LZ4-compressed chunks, with the summary
//! and index written when it stops (SIGINT, SIGTERM or --seconds).
//!
//! A recording keeps what it got: a chunk reaches the disk at least once a second (a
//! recorder killed loses at most its last second, and `gcnloc replay` reads every complete
//! chunk of a file without a summary); an existing file is never truncated — a recorder
//! restarted with the same `--out` (or run twice) writes `run.1.mcap`, `run.2.mcap`, …
//! beside it; a full disk (or file-size limit) stops the recording with "no space left on
//! <file>", the summary written when it fits, exit 2 (not restarted into the same failure).
//! `--recover FILE` rewrites what a killed recorder left as a complete file.
//!
//! Encodings, each with its schema in the file, so any MCAP reader decodes them: images as
//! Foxglove's `foxglove.RawImage` in protobuf ([`gcnloc_recording::raw_image`], which Foxglove shows),
//! the small messages (rank vectors, graphs, localizations) as JSON with a JSON schema
//! ([`gcnloc_recording::foxglove`]).
//!
//! Log time is the capture stamp (`stamp_ns`), publish time when the recorder received it.
//!
//! `--format ros2` writes a rosbag2 bag instead, as Jazzy's `ros2 bag record -s mcap` does
//! (`gcnloc_contract::ros2::bag`): `--out` is the bag's folder, holding `metadata.yaml`
//! (rewritten at each flush, so a killed recorder's bag opens too) and `<folder>_0.mcap`
//! with the `ros2` profile; the images as `sensor_msgs/msg/Image`, the pose as
//! `geometry_msgs/msg/PoseWithCovarianceStamped`, `sensor_msgs/msg/NavSatFix` and
//! `diagnostic_msgs/msg/DiagnosticArray` (`gcnloc_contract::ros2::topics`); the topics without
//! a standard ROS 2 type are left out.

use gcnloc_contract::dataflow;
use gcnloc_recording::foxglove::{channels, image_encoding, messages, schema, schema_of};
use gcnloc_recording::raw_image;

use gcnloc_contract::fail::Failure;
use gcnloc_contract::ros2::bag::{self, BagInfo};
use gcnloc_contract::ros2::topics::{ros_messages, ros_topics, with_ros_types};
use gcnloc_contract::topics::Topic;
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{topics_option, ServiceArgs};
use gcnloc_transport::time::now_ns;
use gcnloc_transport::transport::FrameInput;

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// The MCAP file to write (with `--format ros2`: the bag folder, made).
    #[arg(long)]
    pub out: PathBuf,
    /// `foxglove`: gcnloc's MCAP, every topic (images as Foxglove's RawImage, the rest
    /// JSON), which Foxglove shows and `gcnloc replay` plays. `ros2`: a rosbag2 bag (folder
    /// with metadata.yaml and an MCAP file, CDR) that `ros2 bag play` and ROS 2's tools read:
    /// the images and the pose in standard messages (docs/ros2.md).
    #[arg(long, value_enum, default_value_t = Format::Foxglove)]
    pub format: Format,
    /// Topics to record, comma separated (default: every topic of a pipeline but `stats`;
    /// with `--format ros2`, every image topic and `pose`).
    #[arg(long)]
    pub topics: Option<String>,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Never hold the pipeline back: writers skip the recorder while it is full, and the
    /// frames it missed are its own count (`dropped`), not the pipeline's loss. Without it a
    /// recording is complete, and a recorder that cannot keep up slows the pipeline down.
    #[arg(long)]
    pub lossy: bool,
    /// Instead of recording: read FILE, a recording whose recorder was killed (no summary,
    /// an unfinished last chunk), and write every message of its complete chunks to --out as
    /// a complete recording (summary and index), saying how many it recovered.
    #[arg(long, value_name = "FILE")]
    pub recover: Option<PathBuf>,
}

/// What a recording is written as.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Foxglove,
    Ros2,
}

/// How often the chunk being written is finished and flushed to the disk.
const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// `path` (n = 0), or the n-th name beside it that a restarted recorder writes:
/// `<stem>.<n>.<ext>`.
fn numbered(path: &Path, n: usize) -> PathBuf {
    if n == 0 {
        return path.to_path_buf();
    }
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    path.with_file_name(match path.extension() {
        Some(ext) => format!("{stem}.{n}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{n}"),
    })
}

/// `path`, or the first of `<stem>.1.<ext>`, `<stem>.2.<ext>`, … that does not exist when
/// `path` does: a recording is never truncated.
pub fn free_path(path: &Path) -> PathBuf {
    (0..)
        .map(|n| numbered(path, n))
        .find(|p| !p.exists())
        .expect("a free name")
}

/// What one recording of a run holds (`gcnloc run` counts it after the run).
#[derive(Debug, serde::Serialize)]
pub struct Held {
    pub file: PathBuf,
    pub messages: usize,
    /// Its frame/rgb messages.
    pub frames: usize,
    /// What was wrong with its end (a recorder killed before it finished the file), if
    /// anything: its complete chunks are counted.
    pub damage: Option<String>,
    /// Why its recorder stopped writing it: "finished", "killed" (or restarted), "out of
    /// disk" ([`Held::ended`]).
    pub ended: &'static str,
    /// What `gcnloc run` did about a damaged file ([`recover_in_place`]).
    pub recovered: Option<String>,
}

impl Held {
    /// Why the recorder of this file stopped, from the file and from whether its recorder
    /// gave up for want of room (`out_of_room`: the run's last file only).
    pub fn ended(&self, last: bool, out_of_room: bool) -> &'static str {
        match (last && out_of_room, &self.damage) {
            (true, _) => "out of disk",
            (false, None) => "finished",
            (false, Some(_)) => "killed",
        }
    }
}

/// The recordings of a recorder told to write `out` that were written since `since`: `out`
/// and the files that restarted recorders continued in beside it (`run.1.mcap`, …), each with
/// what it holds as `gcnloc replay` would read it.
pub fn recordings_since(out: &Path, since: std::time::SystemTime) -> Vec<Held> {
    // free_path gives the first free name: the files of a run are the first ones that exist.
    (0..)
        .map(|n| numbered(out, n))
        .map_while(|file| Some((std::fs::metadata(&file).ok()?, file)))
        .filter(|(meta, _)| meta.modified().is_ok_and(|m| m >= since))
        .map(|(_, file)| {
            let rgb = Topic::FrameRgb.name();
            let ros_rgb = gcnloc_contract::ros2::topics::CAMERA_TOPIC;
            let (mut messages, mut frames, mut damage) = (0, 0, None);
            match gcnloc_recording::messages(&recording_file(&file)) {
                Ok(mut read) => {
                    for m in &mut read {
                        match m {
                            Ok(m) => {
                                messages += 1;
                                let t = &m.channel.topic;
                                frames += usize::from(*t == rgb || *t == ros_rgb);
                            }
                            Err(e) => damage = Some(format!("no message can be read: {e}")),
                        }
                    }
                    damage = damage.or(read.damage().map(str::to_string));
                }
                Err(e) => damage = Some(format!("cannot read it: {e}")),
            }
            Held {
                file,
                messages,
                frames,
                damage,
                ended: "finished",
                recovered: None,
            }
        })
        .collect()
}

/// The write error `e` of `file` as a recorder says it: "no space left on <file>" for a full
/// disk or the process's file-size limit (which is bad input: restarting cannot help), else
/// the error itself (fatal: the launcher restarts the recorder, into a new file).
fn write_failure(file: &Path, e: &mcap::McapError) -> Failure {
    if let mcap::McapError::Io(io) = e {
        if matches!(io.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EFBIG)) {
            return Failure::bad_input(format!(
                "no space left on {} ({io}): recording stopped",
                file.display()
            ));
        }
    }
    Failure::failed(format!("{}: {e}", file.display()))
}

/// The topics a recorder of `format` records: `--topics`, or its default.
fn recorded_topics(a: &RecordArgs) -> Result<Vec<Topic>, Failure> {
    let named = topics_option(a.topics.as_deref())?;
    let all = gcnloc_contract::topics::MESSAGE_TOPICS;
    Ok(match (a.format, named) {
        (Format::Foxglove, named) => named.unwrap_or_else(|| all.to_vec()),
        (Format::Ros2, Some(named)) => {
            with_ros_types(&named).map_err(|e| Failure::bad_input(format!("--topics: {e}")))?
        }
        (Format::Ros2, None) => all
            .iter()
            .copied()
            .filter(|t| ros_topics(*t).is_some())
            .collect(),
    })
}

/// An I/O error of `file` as a write failure ([`write_failure`]).
fn io_failure(file: &Path, e: std::io::Error) -> Failure {
    write_failure(file, &mcap::McapError::Io(e))
}

pub fn run(a: &RecordArgs) -> Result<(), Failure> {
    a.service.check()?;
    let topics = recorded_topics(a)?;
    let ports = dataflow::Ports {
        // Where the launcher finds the recording after the run (the recorder runs in the
        // pipeline's folder).
        writes: Some(std::path::absolute(&a.out).unwrap_or_else(|_| a.out.clone())),
        ..dataflow::record(&topics, a.lossy)
    };
    if a.service.ports {
        // The file is made only when the run starts; its folder must be there now.
        let folder = a.out.parent().filter(|p| !p.as_os_str().is_empty());
        if folder.is_some_and(|f| !f.is_dir()) {
            return Err(Failure::bad_input(format!(
                "--out {}: the folder {} does not exist",
                a.out.display(),
                folder.map_or(String::new(), |f| f.display().to_string())
            )));
        }
        ports.print();
        return Ok(());
    }
    if let Some(damaged) = &a.recover {
        return recover(damaged, &a.out);
    }
    // A file-size limit makes a write fail with EFBIG instead of killing the process.
    // SAFETY: setting a signal's disposition to "ignore" has no preconditions.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let out = free_path(&a.out);
    if out != a.out {
        eprintln!(
            "gcnloc record: {} exists: recording into {} (a recording is never truncated)",
            a.out.display(),
            out.display()
        );
    }
    // A ROS 2 bag is a folder: its MCAP file inside, what its metadata says kept beside.
    let (file_path, mut bag) = match a.format {
        Format::Foxglove => (out.clone(), None),
        Format::Ros2 => {
            std::fs::create_dir(&out)
                .map_err(|e| Failure::bad_input(format!("{}: {e}", out.display())))?;
            let file = bag::mcap_file(&out);
            let name = file.file_name().unwrap_or_default().to_string_lossy();
            let info = BagInfo::new(name);
            (file, Some(info))
        }
    };
    let file = std::fs::File::create(&file_path)
        .map_err(|e| Failure::bad_input(format!("{}: {e}", file_path.display())))?;
    let failed = |e: &mcap::McapError| write_failure(&file_path, e);
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile(if bag.is_some() { "ros2" } else { "" })
        .create(BufWriter::new(file))
        .map_err(|e| failed(&e))?;
    let mut rt = ServiceRuntime::start("record", a.service.instance, &a.service.namespace)?;
    // Each input's channels (one per topic; `pose` has its fix beside it), and in a bag the
    // bag topic of each channel.
    let mut channel_ids: Vec<(Topic, Vec<u16>)> = Vec::new();
    let mut bag_topic: BTreeMap<u16, usize> = BTreeMap::new();
    let mut schemas: BTreeMap<&'static str, u16> = BTreeMap::new();
    for port in &ports.ports {
        let t = port.topic;
        let mut ids = Vec::new();
        if let Some(bag) = &mut bag {
            for (name, ty) in ros_topics(t).unwrap_or_default() {
                let schema_id = match schemas.get(ty.name) {
                    Some(&id) => id,
                    None => {
                        let definition = ty.definition.as_bytes();
                        let id = writer
                            .add_schema(ty.name, "ros2msg", definition)
                            .map_err(|e| failed(&e))?;
                        schemas.insert(ty.name, id);
                        id
                    }
                };
                let ix = bag.add_topic(&name, ty, true);
                let metadata = bag::channel_metadata(&bag.topics[ix]);
                let id = writer
                    .add_channel(schema_id, &name, "cdr", &metadata)
                    .map_err(|e| failed(&e))?;
                bag_topic.insert(id, ix);
                ids.push(id);
            }
            channel_ids.push((t, ids));
            continue;
        }
        for (name, kind) in channels(t) {
            let binary = kind == raw_image::SCHEMA_NAME;
            let schema_id = match schemas.get(kind) {
                Some(&id) => id,
                None => {
                    let id = match binary {
                        true => writer.add_schema(
                            kind,
                            raw_image::SCHEMA_ENCODING,
                            &raw_image::schema(),
                        ),
                        false => {
                            let data = serde_json::to_vec(&schema(kind)).expect("plain data");
                            writer.add_schema(kind, "jsonschema", &data)
                        }
                    }
                    .map_err(|e| failed(&e))?;
                    schemas.insert(kind, id);
                    id
                }
            };
            let encoding = match binary {
                true => raw_image::MESSAGE_ENCODING,
                false => "json",
            };
            ids.push(
                writer
                    .add_channel(schema_id, &name, encoding, &BTreeMap::new())
                    .map_err(|e| failed(&e))?,
            );
        }
        channel_ids.push((t, ids));
    }
    if let Some(bag) = &bag {
        bag.write_metadata(&out).map_err(|e| io_failure(&out, e))?;
    }
    let mut sink = Sink {
        writer,
        format: a.format,
        sequence: 0,
        bag,
        bag_topic,
        unflushed: false,
    };
    // Every channel is made before any topic is opened, every topic's services before any
    // reader, and what the readers made so far hold is taken before the next is made: a
    // recorder that joins a running pipeline loses none of a topic's first frames while it
    // makes the others' readers (a reader holds two; with twenty topics on a loaded 2-core
    // machine, frame/rgb lost its third).
    let services = rt.input_services(&ports.ports)?;
    let mut inputs: Vec<(Topic, FrameInput, Vec<u16>)> = Vec::with_capacity(services.len());
    for ((t, ids), topic) in channel_ids.into_iter().zip(services) {
        inputs.push((t, topic.reader()?, ids));
        if let Err(stop) = sink.drain(&mut inputs, &mut rt) {
            return Err(sink.stop(stop, &file_path, &out, &mut rt, &inputs));
        }
    }
    eprintln!(
        "gcnloc record: {} topics of namespace {} into {}{}",
        inputs.len(),
        a.service.namespace.as_str(),
        out.display(),
        if sink.bag.is_some() {
            " (a ROS 2 bag)"
        } else {
            ""
        }
    );
    rt.ready()?;
    let until = a
        .seconds
        .map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut last_flush = Instant::now();
    // After a stop request, what still waits on the topics is written too: passes over the
    // inputs go on until one finds them all empty.
    let mut draining = false;
    loop {
        draining |= !rt.keep_running() || until.is_some_and(|u| Instant::now() >= u);
        let idle = match sink.pass(&mut inputs, &mut rt) {
            Ok(idle) => idle,
            Err(stop) => return Err(sink.stop(stop, &file_path, &out, &mut rt, &inputs)),
        };
        if draining && idle {
            break;
        }
        if sink.unflushed && last_flush.elapsed() >= FLUSH_EVERY {
            if let Err(stop) = sink.flush(&out) {
                return Err(sink.stop(stop, &file_path, &out, &mut rt, &inputs));
            }
            last_flush = Instant::now();
        }
        if idle {
            std::thread::sleep(Duration::from_millis(1));
        }
        let refs: Vec<&FrameInput> = inputs.iter().map(|(_, i, _)| i).collect();
        rt.tick(&refs)?;
    }
    let finished = match &sink.bag {
        Some(b) => sink
            .writer
            .write_metadata(&b.record())
            .and_then(|_| sink.writer.finish()),
        None => sink.writer.finish(),
    };
    if let Err(e) = finished {
        return Err(sink.stop(Stop::Write(e), &file_path, &out, &mut rt, &inputs));
    }
    if let Some(bag) = &sink.bag {
        bag.write_metadata(&out).map_err(|e| io_failure(&out, e))?;
    }
    eprintln!(
        "gcnloc record: wrote {} messages to {}",
        sink.sequence,
        out.display()
    );
    let refs: Vec<&FrameInput> = inputs.iter().map(|(_, i, _)| i).collect();
    rt.finish(gcnloc_contract::messages::ServiceState::Stopping, &refs)?;
    Ok(())
}

/// Why a recording stops before it is asked to.
enum Stop {
    /// A topic could not be read.
    Read(gcnloc_transport::transport::TransportError),
    /// The file could not be written (a full disk, a file-size limit).
    Write(mcap::McapError),
}

/// What a recording writes into: the MCAP writer, and a bag's topics and counts.
struct Sink {
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    format: Format,
    /// The next message's sequence number, and so the count of messages written.
    sequence: u32,
    bag: Option<BagInfo>,
    /// The bag topic of each channel.
    bag_topic: BTreeMap<u16, usize>,
    /// Whether messages were written since the last flush.
    unflushed: bool,
}

impl Sink {
    /// One pass over `inputs` (topic, reader, its channels), each one's next message, if it
    /// has one, written: whether all were empty. No wait per topic: a pass over 20 topics
    /// each waiting 1 ms took up to 20 ms, and a blocking recorder that slow held a
    /// 10 frames/s camera's canny back (8 of 40 frames lost); an idle caller sleeps instead.
    fn pass(
        &mut self,
        inputs: &mut [(Topic, FrameInput, Vec<u16>)],
        rt: &mut ServiceRuntime,
    ) -> Result<bool, Stop> {
        let mut idle = true;
        for (topic, input, ids) in inputs.iter_mut() {
            let Some(frame) = input.next(Duration::ZERO).map_err(Stop::Read)? else {
                continue;
            };
            idle = false;
            let started = Instant::now();
            let h = *frame.header();
            let data = match encode(*topic, &frame, self.format) {
                Ok(data) => data,
                Err(e) => {
                    let t = topic.name();
                    eprintln!("gcnloc record: skipping a {t} message {}: {e}", h.frame_id);
                    rt.skipped();
                    continue;
                }
            };
            for (&channel_id, data) in ids.iter().zip(data) {
                let Some(data) = data else { continue };
                let header = mcap::records::MessageHeader {
                    channel_id,
                    sequence: self.sequence,
                    log_time: h.stamp_ns,
                    publish_time: now_ns(),
                };
                self.writer
                    .write_to_known_channel(&header, &data)
                    .map_err(Stop::Write)?;
                if let (Some(bag), Some(&ix)) = (&mut self.bag, self.bag_topic.get(&channel_id)) {
                    bag.count(ix, h.stamp_ns);
                }
                self.sequence = self.sequence.wrapping_add(1);
            }
            self.unflushed = true;
            rt.processed(started, h.frame_id);
            rt.published(h.frame_id);
        }
        Ok(idle)
    }

    /// Passes over `inputs` until one finds them all empty.
    fn drain(
        &mut self,
        inputs: &mut [(Topic, FrameInput, Vec<u16>)],
        rt: &mut ServiceRuntime,
    ) -> Result<(), Stop> {
        while !self.pass(inputs, rt)? {}
        Ok(())
    }

    /// Writes the chunk so far to the disk, and a bag's metadata to say what its flushed
    /// chunks hold (`out`: the bag's folder).
    fn flush(&mut self, out: &Path) -> Result<(), Stop> {
        self.writer.flush().map_err(Stop::Write)?;
        if let Some(bag) = &self.bag {
            bag.write_metadata(out)
                .map_err(|e| Stop::Write(mcap::McapError::Io(e)))?;
        }
        self.unflushed = false;
        Ok(())
    }

    /// The recording stopped by `stop`: a write failure ends the file as [`stop_on`] does;
    /// a read failure ends it so too, and is returned as itself.
    fn stop(
        mut self,
        stop: Stop,
        file: &Path,
        out: &Path,
        rt: &mut ServiceRuntime,
        inputs: &[(Topic, FrameInput, Vec<u16>)],
    ) -> Failure {
        let bag = self.bag.as_ref().map(|b| (b, out));
        match stop {
            Stop::Write(e) => stop_on(self.writer, file, &e, rt, inputs, bag),
            Stop::Read(e) => {
                let _ = self.writer.finish();
                if let Some((bag, folder)) = bag {
                    let _ = bag.write_metadata(folder);
                }
                e.into()
            }
        }
    }
}

/// One message as a recording holds it, on each of its topic's channels (`None`: nothing on
/// that one): an image as `foxglove.RawImage` in protobuf, the rest as JSON; in a ROS 2 bag,
/// CDR.
fn encode(
    topic: Topic,
    frame: &gcnloc_transport::transport::Frame,
    format: Format,
) -> Result<Vec<Option<Vec<u8>>>, String> {
    if format == Format::Ros2 {
        let pixels = frame.pixels().map_err(|e| e.to_string())?;
        return ros_messages(topic, frame.header(), pixels, &[]);
    }
    if schema_of(topic) != raw_image::SCHEMA_NAME {
        let json = |v: serde_json::Value| serde_json::to_vec(&v).expect("plain data");
        return Ok(messages(topic, frame)?
            .into_iter()
            .map(|v| v.map(json))
            .collect());
    }
    let h = frame.header();
    let (encoding, bpp) = image_encoding(h)?;
    let pixels = frame.pixels().map_err(|e| e.to_string())?;
    Ok(vec![Some(raw_image::encode(
        &topic.name(),
        h,
        encoding,
        bpp,
        pixels,
    ))])
}

/// A write failed: the summary is written if it still fits (what was written stays readable
/// either way: `gcnloc replay` reads the complete chunks), a bag's metadata too, the last
/// report sent, and the failure returned.
fn stop_on(
    mut writer: mcap::Writer<BufWriter<std::fs::File>>,
    out: &Path,
    e: &mcap::McapError,
    rt: &mut ServiceRuntime,
    inputs: &[(Topic, FrameInput, Vec<u16>)],
    bag: Option<(&BagInfo, &Path)>,
) -> Failure {
    let failure = write_failure(out, e);
    let summary = match writer.finish() {
        Ok(_) => "its summary and index written",
        Err(_) => "no room for its summary: gcnloc replay reads its complete chunks",
    };
    if let Some((bag, folder)) = bag {
        let _ = bag.write_metadata(folder);
    }
    eprintln!("gcnloc record: {failure}; {} ({summary})", out.display());
    let refs: Vec<&FrameInput> = inputs.iter().map(|(_, i, _)| i).collect();
    let _ = rt.finish(gcnloc_contract::messages::ServiceState::Stopping, &refs);
    failure
}

/// The MCAP file of a recording: the file, or a ROS 2 bag folder's.
pub fn recording_file(path: &Path) -> PathBuf {
    match path.is_dir() {
        true => bag::mcap_file(path),
        false => path.to_path_buf(),
    }
}

/// `gcnloc record --recover`: the messages of `damaged`'s complete chunks, with their
/// schemas and channels, into a complete recording at `out` (never over an existing file);
/// a ROS 2 bag's folder into a bag folder at `out`, its metadata rebuilt.
fn recover(damaged: &Path, out: &Path) -> Result<(), Failure> {
    let out = free_path(out);
    let ros2 = damaged.is_dir();
    if ros2 {
        std::fs::create_dir(&out)
            .map_err(|e| Failure::bad_input(format!("{}: {e}", out.display())))?;
    }
    let (into, from) = (recording_file(&out), recording_file(damaged));
    let name = into.file_name().unwrap_or_default().to_string_lossy();
    let (recovered, damage, info) = copy_complete(&from, &into, ros2.then_some(&*name))?;
    if let Some(info) = info {
        info.write_metadata(&out).map_err(|e| io_failure(&out, e))?;
    }
    eprintln!(
        "gcnloc record: recovered {} messages of {} into {}{}",
        recovered,
        damaged.display(),
        out.display(),
        damage.map_or(String::new(), |d| format!(" ({d})"))
    );
    Ok(())
}

/// What [`copy_complete`] copied: how many messages, what was wrong with the end, and in a
/// ROS 2 bag what its metadata says.
type Copied = (usize, Option<String>, Option<BagInfo>);

/// Writes the messages of `damaged`'s complete chunks, with their schemas and channels, into
/// a complete recording at `out` (made at the first message read: nothing is written for a
/// file that is not a recording at all); how many, and what was wrong with the end. With
/// `bag` (the MCAP file's name in its bag folder), a ROS 2 bag's file: the `ros2` profile,
/// and the bag's metadata rebuilt from what is copied (returned, and as its `rosbag2`
/// record).
fn copy_complete(damaged: &Path, out: &Path, bag: Option<&str>) -> Result<Copied, Failure> {
    let failed = |e: &mcap::McapError| write_failure(out, e);
    let create = || -> Result<mcap::Writer<BufWriter<std::fs::File>>, Failure> {
        let file = std::fs::File::create(out)
            .map_err(|e| Failure::bad_input(format!("{}: {e}", out.display())))?;
        mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile(if bag.is_some() { "ros2" } else { "" })
            .create(BufWriter::new(file))
            .map_err(|e| failed(&e))
    };
    let bad = |e: String| Failure::bad_input(format!("{}: {e}", damaged.display()));
    let mut read = gcnloc_recording::messages(damaged).map_err(bad)?;
    let (mut writer, mut recovered) = (None, 0usize);
    let mut info = bag.map(BagInfo::new);
    let mut topic_of: BTreeMap<u16, Option<usize>> = BTreeMap::new();
    for m in &mut read {
        let m = m.map_err(bad)?;
        let w = match &mut writer {
            Some(w) => w,
            None => writer.insert(create()?),
        };
        w.write(&m).map_err(|e| failed(&e))?;
        if let Some(info) = &mut info {
            let ix = *topic_of
                .entry(m.channel.id)
                .or_insert_with(|| info.add_channel(&m.channel));
            if let Some(ix) = ix {
                info.count(ix, m.log_time);
            }
        }
        recovered += 1;
    }
    let damage = read.damage().map(str::to_string);
    let mut writer = match writer {
        Some(w) => w,
        None => create()?,
    };
    if let Some(info) = &info {
        writer
            .write_metadata(&info.record())
            .map_err(|e| failed(&e))?;
    }
    writer.finish().map_err(|e| failed(&e))?;
    Ok((recovered, damage, info))
}

/// Makes a recording whose recorder stopped before finishing it (killed) a complete file in
/// place: its complete chunks' messages rewritten beside it, then moved over it, so that any
/// MCAP reader opens it (the registry's `mcap` reader reads none of an unfinished file's
/// messages by default). The messages it keeps are what `gcnloc replay` and `gcnloc record
/// --recover` read of the original. A ROS 2 bag's folder: its MCAP file so, and its
/// metadata.yaml rewritten to say what the file now holds. Returns how many.
pub fn recover_in_place(path: &Path) -> Result<usize, Failure> {
    let file = recording_file(path);
    let name = file.file_name().unwrap_or_default().to_string_lossy();
    let tmp = file.with_file_name(format!(".{name}.recovering"));
    let copied = copy_complete(&file, &tmp, path.is_dir().then_some(&*name));
    let renamed = copied.and_then(|(n, _, info)| {
        std::fs::rename(&tmp, &file)
            .map(|_| (n, info))
            .map_err(|e| Failure::failed(format!("{}: {e}", file.display())))
    });
    if renamed.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    let (n, info) = renamed?;
    if let Some(info) = info {
        info.write_metadata(path).map_err(|e| io_failure(path, e))?;
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 39, point 8: why a run's recorder stopped writing each file — a whole file is
    /// finished, a damaged one killed, and the last one of a recorder that gave up for want
    /// of room is out of disk, whole or not (its summary may have fitted).
    #[test]
    fn a_recordings_end_is_named_by_the_file_and_the_recorders_fate() {
        let held = |damage: Option<&str>| Held {
            file: PathBuf::from("run.mcap"),
            messages: 1,
            frames: 1,
            damage: damage.map(str::to_string),
            ended: "finished",
            recovered: None,
        };
        let (whole, cut) = (held(None), held(Some("it ends after 1 complete messages")));
        assert_eq!(whole.ended(true, false), "finished");
        assert_eq!(cut.ended(true, false), "killed");
        assert_eq!(
            cut.ended(false, true),
            "killed",
            "an earlier file of a restarted one"
        );
        assert_eq!(cut.ended(true, true), "out of disk");
        assert_eq!(whole.ended(true, true), "out of disk");
    }
}
