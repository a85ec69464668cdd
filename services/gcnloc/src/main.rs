//! The `gcnloc` command: a module per command over the libraries that do the work — `run`
//! and `pipeline check` here over gcnloc-launcher; `build_map`, `train`, `eval` over the
//! offline engine (gcnloc-offline); `tools` (record, replay, view, map info, dataset info,
//! protocol); `gcnloc bench …` over gcnloc-bench; and `error`, the one place where a
//! command's result becomes an exit code.

#[cfg(feature = "bench")]
mod bench;
mod build_map;
mod error;
mod eval;
mod tools;
mod train;

use error::{done, exit, Finished};
use gcnloc_contract::fail::Failure;
use tools::{dataset_folds, dataset_info, map_info, record, replay, view};

use clap::{Parser, Subcommand};
use gcnloc_launcher as launcher;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// gcnloc: visual self-localization on a known route, as a pipeline of processes that pass
/// frames through shared memory (iceoryx2).
#[derive(Parser, Debug)]
#[command(version, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Start every service of a pipeline file and supervise them until the source's replay
    /// has finished or Ctrl-C.
    ///
    /// The services are started readers first, then the source; each must report ready
    /// within --ready-timeout. While running it shows a progress bar for the replay and a
    /// line per service (rate, p50/p99 processing time, drops, queue, restarts). A service
    /// that crashes is restarted with backoff (0.2 s doubling to 5 s) and the shared memory
    /// of the dead process is removed (a restarted source goes on after the last frame the
    /// pipeline saw); a service that rejects its input or configuration (exit code 2) stops
    /// the run and is not restarted. A service that reports nothing for --stall-after seconds
    /// while the services reading it are fine is stalled: it is said, and killed to be
    /// restarted (--on-stall). At the end it prints a table per service and, for every topic,
    /// how many messages arrived, which were lost and how many came twice.
    ///
    /// Exit codes: 0 the replay finished and every frame arrived exactly once, nothing was
    /// restarted; 1 the run failed (a service kept crashing, did not become ready); 2 bad
    /// input (the pipeline file, a service's options or data, a namespace in use); 3 the
    /// replay finished but degraded (frames lost or duplicated, services restarted or
    /// stalled: the last line says which); 130 / 143 stopped by SIGINT / SIGTERM. SIGTERM to
    /// an unbounded run (every source a camera, a stream, --loop or a bridge in) stops its
    /// sources, lets the rest take what they sent and ends 0 or 3, counted up to the stop.
    #[command(verbatim_doc_comment)]
    Run {
        /// The pipeline file (TOML): `namespace`, and one [[service]] table per service
        /// with `name`, `args` and optional `instances`. See pipelines/backbone.toml.
        #[arg(required_unless_present = "clean")]
        pipeline: Option<PathBuf>,
        /// Start nothing: remove what a pipeline of this namespace left in /dev/shm when its
        /// processes were killed (a launcher SIGKILLed with its whole process group), and
        /// say what. Refused (exit 2, naming them) while a process of it is alive. The next
        /// run of the namespace removes the same on its own.
        #[arg(long, value_parser = parse_namespace, conflicts_with = "pipeline", value_name = "NAMESPACE")]
        clean: Option<gcnloc_contract::topics::Namespace>,
        /// Folder of the service binaries (default: the folder of this gcnloc binary).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Seconds a service may take to report ready.
        #[arg(long, default_value_t = 30)]
        ready_timeout: u64,
        /// Also write the summary as JSON to this file: at the end, and while the run goes
        /// on every --summary-every (rewritten in one step; `running` true, counts since the
        /// start and over the last minute).
        #[arg(long)]
        summary_json: Option<PathBuf>,
        /// Seconds between the reports of a run that goes on: the --summary-json rewritten
        /// and, when stderr is not a terminal (journald), a line of what the run did since
        /// the start and in the last minute. 0: at the end only.
        #[arg(long, default_value_t = 10.0)]
        summary_every: f64,
        /// Run under this namespace instead of the pipeline file's.
        #[arg(long, value_parser = parse_namespace)]
        namespace: Option<gcnloc_contract::topics::Namespace>,
        /// Seconds without a report after which a running service whose readers are fine is
        /// stalled; 0 turns the check off.
        #[arg(long, default_value_t = launcher::DEFAULT_STALL_AFTER.as_secs_f64())]
        stall_after: f64,
        /// What to do with a stalled service.
        #[arg(long, value_enum, default_value_t = launcher::OnStall::Restart)]
        on_stall: launcher::OnStall,
        /// Also record every topic of the run into this MCAP file (`gcnloc record`, started
        /// before the source; the file is complete when the run ends).
        #[arg(long)]
        record: Option<PathBuf>,
        /// What --record writes: gcnloc's MCAP (`foxglove`), or a ROS 2 bag folder (`ros2`:
        /// the images and the pose in standard messages, `gcnloc record --format`).
        #[arg(long, value_enum, default_value_t = record::Format::Foxglove, requires = "record")]
        format: record::Format,
    },
    /// Check a pipeline file's dataflow without starting it: every entry with the ports it
    /// declares (gcnloc's services answer `--ports` with their own argument parsers and the
    /// map bundle they are given; outside programs declare theirs in the file), and every
    /// edge, topic by topic, from writer to reader with the reader's policy (`block`: it
    /// holds the writer back when full; `lossy`: the writer skips it). The same check
    /// `gcnloc run` makes first.
    ///
    /// Exit codes: 0 the dataflow holds; 2 refused: an input an entry cannot run without that
    /// nobody produces (named, with who could produce it), two writers of one topic, a
    /// cycle, a topic over its limits, or a service refusing its arguments; 1 a binary
    /// missing.
    #[command(verbatim_doc_comment)]
    Pipeline {
        #[command(subcommand)]
        which: PipelineCmd,
    },
    /// Look at a dataset: frames, skips, distance, place classes and view sequences.
    Dataset {
        #[command(subcommand)]
        which: DatasetCmd,
    },
    /// The message protocol, generated from the code: every topic's iceoryx2 service name,
    /// type names, header and payload layouts (field, type, offset, size), limits, event ids
    /// and the file prefix. docs/protocol.md says the same for people; docs/clients.md says
    /// how to write a client from it.
    Protocol {
        /// One JSON object (the default is a summary).
        #[arg(long)]
        json: bool,
        /// Instead: one message of every kind (frames, rank vectors, image lists, a graph, a
        /// localization, a stats report) as gcnloc lays it out in shared memory, header and
        /// payload bytes in hex beside the values they were made from — to test a client's
        /// decoders against (JSON).
        #[arg(long, conflicts_with = "json")]
        samples: bool,
    },
    /// Record the topics of a running pipeline (namespace) into an MCAP file until SIGINT,
    /// SIGTERM or --seconds: images as Foxglove RawImage, vectors, graphs and localizations
    /// as JSON with JSON schemas, each with its gcnloc header; LZ4 chunks, streamed to disk,
    /// summary and index written at the end. Exit 2 on a file it cannot create. Lossless by
    /// default (a recording must be complete: a recorder that cannot keep up holds the
    /// pipeline back); with --lossy it never holds the pipeline back and counts what it
    /// missed itself.
    Record(record::RecordArgs),
    /// Publish a recording's messages (`gcnloc record`) back on their topics with their
    /// headers, as fast as the readers take them or at --rate times the recorded pace, so a
    /// service can run against a recording. As a pipeline entry (`name = "replay"`) it is the
    /// source.
    Replay(replay::ReplayArgs),
    /// Show a running pipeline live in Foxglove: a WebSocket server of Foxglove's protocol
    /// (foxglove.websocket.v1) with every topic as a channel — the frames and attribute images
    /// as RawImage, the localizations (predicted place, probability, top five, truth) and
    /// the teacher's vectors as JSON. See docs/clients.md. Its readers are lossy: writers skip
    /// the viewer while it is full, so it never holds the pipeline back, and its status line
    /// says, topic by topic, what it took and what it missed.
    View(view::ViewArgs),
    /// Look at a map bundle: its id, classes, teacher, attributes and settings, student, and
    /// every map frame with its file and class.
    Map {
        #[command(subcommand)]
        which: MapCmd,
    },
    /// Describe every frame of a map traversal with the teacher, for each attribute, and
    /// write the map bundle (classes, one database per attribute) with a progress bar.
    BuildMap(build_map::BuildMapArgs),
    /// Train the student on the map and write it into the map bundle. By default the
    /// default student: a learned alignment of the teacher's nearest map images along the
    /// map, trained on the map's view sequences and changed copies of its frames
    /// (docs/results.md), then calibrated on held-out map sequences (a temperature, and the
    /// probability below which it says "I don't know", both stored in the bundle and used
    /// live). With --paper, the paper's GCN on the map's own scene graphs, with a
    /// progress bar and a validation share. With --query, also score it beside the teacher
    /// (single view and vote) on a query traversal.
    Train(train::TrainArgs),
    /// Every method on the same query sequences of a (map, query) pair — or of every
    /// ordered pair of --seasons: the teacher single view (teacher-nn) and its vote over the
    /// W frames (teacher-vote), SeqSLAM on thumbnails (seqslam) and on the teacher's
    /// distances (seqslam/<teacher>), the aligned sum of image-level reciprocal ranks
    /// (aligned-rr/<teacher>), the default student (student), and the paper's students on
    /// SVSL and MVIL graphs with K = 2, 3, 4, with the node-feature and self-feature
    /// ablations. Prints a table per pair and the wall time per stage; --json writes both.
    /// Each row also says how far its answers can be trusted: AP, recall at 99 % and 100 %
    /// precision and ECE of its confidence (docs/results.md), and for the default student how
    /// often it says "I don't know" on places in the map and not; --plots adds the
    /// precision–recall curves and reliability diagrams. Descriptors are cached (--cache,
    /// --no-cache).
    Eval(eval::EvalArgs),
    /// The descriptor cache of build-map, train and eval: what it holds per teacher (info),
    /// and trimming it to a size, least recently used entries first (prune). Each of those
    /// commands trims it to --cache-max-size (2G) when it ends.
    Cache {
        #[command(subcommand)]
        which: CacheCmd,
    },
    /// Benchmarks (run by hand; see docs/performance.md).
    #[cfg(feature = "bench")]
    Bench {
        #[command(subcommand)]
        which: bench::BenchCmd,
    },
    /// Internal: one process of `gcnloc bench ipc`.
    #[cfg(feature = "bench")]
    #[command(hide = true)]
    BenchIpcPeer(gcnloc_bench::ipc::PeerArgs),
    /// Benchmarks: not in this build, which was made without the `bench` feature (as
    /// scripts/demo.sh builds it); `cargo build --release -p gcnloc` has them.
    #[cfg(not(feature = "bench"))]
    Bench {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        rest: Vec<String>,
    },
}

#[derive(Subcommand, Debug)]
enum DatasetCmd {
    /// Print the number of usable and skipped frames, the time span, the travelled distance,
    /// the place classes (with map images per class) and the view sequences for the chosen
    /// settings. Skipped frames are listed on stderr with their reasons. See docs/datasets.md.
    Info(dataset_info::InfoArgs),
    /// Print the route fold of every frame (CSV: index, route_index, file, class, fold) as
    /// `gcnloc eval --folds K` cuts the route into K stretches of place classes: for fitting
    /// something outside gcnloc (a learned teacher) without the frames of the fold it is
    /// scored on (scripts/train_teacher.py reads it).
    Folds(dataset_folds::FoldsArgs),
}

#[derive(Subcommand, Debug)]
enum PipelineCmd {
    /// The resolved dataflow as a table, JSON (--json) or a Graphviz digraph (--dot: `gcnloc
    /// pipeline check FILE --dot | dot -Tsvg -o dataflow.svg`).
    Check {
        /// The pipeline file.
        pipeline: PathBuf,
        /// Folder of the service binaries (default: the folder of this gcnloc binary).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// One JSON object: `nodes` (name, instances, source, ports), `edges` (topic, from,
        /// to, policy), `depends` (the ports a map or an option decides, and why).
        #[arg(long, conflicts_with = "dot")]
        json: bool,
        /// A Graphviz digraph: entries as boxes, topics as edges (dashed: a lossy reader).
        #[arg(long)]
        dot: bool,
        /// Also with `gcnloc run --record FILE`'s recorder.
        #[arg(long)]
        record: Option<PathBuf>,
        /// What --record writes (as `gcnloc run --format`).
        #[arg(long, value_enum, default_value_t = record::Format::Foxglove, requires = "record")]
        format: record::Format,
    },
}

#[derive(Subcommand, Debug)]
enum MapCmd {
    /// Print what the bundle holds; with --json one object with `map_id` (the `producer_id`
    /// its rank vectors carry, 8 hex digits), `classes` (the length of a rank vector),
    /// `teacher`, `attributes`, `settings` (how the attribute images were made), `student`
    /// and `frames` (every map frame: `dataset_index`, `path` — absolute, as build-map
    /// found it —, `class`). See
    /// docs/protocol.md.
    Info(map_info::MapInfoArgs),
    /// Write the map's frames and attribute images as PNG files (`<out>/<attribute>/<position>.png`,
    /// the position in `map info`'s `frames`), made as the live pipeline makes them: the
    /// frame as the source publishes it, the attribute images by the filters' code with the
    /// bundle's settings. An outside teacher describes these (docs/clients.md). Prints the
    /// files as JSON.
    Images(tools::map_images::MapImagesArgs),
}

#[derive(Subcommand, Debug)]
enum CacheCmd {
    /// Its folder, entries and size, in all and per teacher.
    Info(tools::cache::CacheDir),
    /// Remove the least recently used entries until it is at most --max-size.
    Prune(tools::cache::PruneArgs),
}

/// Keeps large buffers (the student's per-batch activations, about 1 MB each) in the heap
/// instead of a fresh mmap per allocation: measured, page faults and page zeroing took
/// 15 % of training time without this.
fn keep_large_allocations_in_the_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator thresholds; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
}

/// `gcnloc run --record FILE [--format F]`: where, and as what.
type Recording<'a> = Option<(&'a std::path::Path, record::Format)>;

/// A pipeline file, with `gcnloc run --record FILE`'s recorder when given.
fn load_pipeline(
    path: &std::path::Path,
    record: Recording<'_>,
) -> Result<launcher::pipeline::Pipeline, Failure> {
    let mut pipeline = launcher::pipeline::Pipeline::load(path).map_err(Failure::bad_input)?;
    if let Some((file, format)) = record {
        let args: &[&str] = match format {
            record::Format::Foxglove => &[],
            record::Format::Ros2 => &["--format", "ros2"],
        };
        pipeline.record_to(file, args).map_err(Failure::bad_input)?;
    }
    Ok(pipeline)
}

fn parse_namespace(s: &str) -> Result<gcnloc_contract::topics::Namespace, String> {
    gcnloc_contract::topics::Namespace::new(s).map_err(|e| e.to_string())
}

/// `gcnloc run --clean NAMESPACE`.
fn clean(ns: &gcnloc_contract::topics::Namespace) -> Finished {
    use gcnloc_transport::nodes::{clean_namespace, Cleaned};
    match clean_namespace(ns).map_err(Failure::failed)? {
        Cleaned::InUse(alive) => {
            let who: Vec<String> = alive
                .iter()
                .map(|n| format!("{} (pid {})", n.name, n.pid))
                .collect();
            Err(Failure::bad_input(format!(
                "namespace {} is in use by {}: stop them first",
                ns.as_str(),
                who.join(", ")
            )))
        }
        Cleaned::Removed(files) => {
            for f in &files {
                eprintln!("removed {}", f.display());
            }
            eprintln!(
                "namespace {}: {} file{} left by killed processes removed",
                ns.as_str(),
                files.len(),
                if files.len() == 1 { "" } else { "s" }
            );
            Ok(0)
        }
    }
}

/// `gcnloc run`.
fn run(
    file: &std::path::Path,
    bin_dir: Option<PathBuf>,
    ready_timeout: u64,
    (summary_json, summary_every): (Option<PathBuf>, f64),
    namespace: Option<gcnloc_contract::topics::Namespace>,
    (stall_after, on_stall): (f64, launcher::OnStall),
    record: Recording<'_>,
) -> Finished {
    let mut pipeline = load_pipeline(file, record)?;
    if let Some(ns) = namespace {
        pipeline.namespace = ns;
    }
    for (option, value) in [
        ("--stall-after", stall_after),
        ("--summary-every", summary_every),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(Failure::bad_input(format!(
                "{option} must be 0 or a positive number of seconds, not {value}"
            )));
        }
    }
    let opts = launcher::RunOptions {
        bin_dir: bin_dir.unwrap_or_else(gcnloc_transport::host::bin_dir),
        ready_timeout: Duration::from_secs(ready_timeout),
        summary_json: summary_json.clone(),
        stall_after: (stall_after > 0.0).then(|| Duration::from_secs_f64(stall_after)),
        on_stall,
        summary_every: (summary_every > 0.0).then(|| Duration::from_secs_f64(summary_every)),
    };
    // A second of slack: a file's time stamp comes from a coarser clock.
    let since = std::time::SystemTime::now() - Duration::from_secs(1);
    let summary = launcher::run(&pipeline, &opts)?;
    // The run's recorder, and the file it said it writes.
    let recorder = summary.services.iter().find(|s| s.writes.is_some());
    if let Some(out) = recorder.and_then(|s| s.writes.clone()) {
        let out_of_room = summary
            .services
            .iter()
            .filter(|s| s.writes.is_some())
            .any(|s| {
                s.gave_up
                    .as_deref()
                    .is_some_and(|g| g.contains("no space left"))
            });
        count_recordings(&out, since, summary_json.as_deref(), out_of_room)?;
    }
    Ok(summary.exit_code())
}

/// What each recording of the run holds, said after the table and added to the summary JSON
/// (`recordings`): a recorder the launcher restarted wrote on in a new file beside the first,
/// and the one it replaced kept what reached the disk, so the table's count of what the
/// recorder processed is not what the files hold. Each file says why its recorder stopped
/// (finished, killed, out of disk: `out_of_room`), and one it did not finish is made whole in
/// place (`record::recover_in_place`), so that every MCAP reader opens it.
fn count_recordings(
    out: &std::path::Path,
    since: std::time::SystemTime,
    summary_json: Option<&std::path::Path>,
    out_of_room: bool,
) -> Result<(), Failure> {
    let mut held = record::recordings_since(out, since);
    let n = held.len();
    for (i, h) in held.iter_mut().enumerate() {
        h.ended = h.ended(i + 1 == n, out_of_room);
        if h.damage.is_some() && h.messages > 0 {
            h.recovered = Some(match record::recover_in_place(&h.file) {
                Ok(kept) => format!("rewritten in place as a complete file of its {kept} messages"),
                Err(e) => format!("left as it is: it could not be rewritten ({e})"),
            });
        }
        eprintln!(
            "recording {}: {} messages, {} frames; its recorder {}{}{}",
            h.file.display(),
            h.messages,
            h.frames,
            match h.ended {
                "finished" => "finished it",
                "out of disk" => "ran out of disk",
                _ => "was killed",
            },
            h.damage
                .as_ref()
                .map(|d| format!(" ({d}: its complete chunks)"))
                .unwrap_or_default(),
            h.recovered
                .as_ref()
                .map(|r| format!("; {r}"))
                .unwrap_or_default()
        );
    }
    if held.len() > 1 {
        eprintln!(
            "recordings: {} files, {} messages, {} frames in all",
            held.len(),
            held.iter().map(|h| h.messages).sum::<usize>(),
            held.iter().map(|h| h.frames).sum::<usize>()
        );
    }
    let Some(path) = summary_json else {
        return Ok(());
    };
    let failed = |e: String| Failure::failed(format!("{}: {e}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| failed(e.to_string()))?;
    let mut v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| failed(e.to_string()))?;
    v["recordings"] = serde_json::to_value(&held).expect("plain data");
    let text = serde_json::to_string_pretty(&v).expect("plain data");
    std::fs::write(path, text).map_err(|e| failed(e.to_string()))
}

/// `gcnloc pipeline check`.
fn check(
    file: &std::path::Path,
    bin_dir: Option<PathBuf>,
    (json, dot): (bool, bool),
    record: Recording<'_>,
) -> Finished {
    let pipeline = load_pipeline(file, record)?;
    let plan = launcher::plan::resolve(
        &pipeline,
        &bin_dir.unwrap_or_else(gcnloc_transport::host::bin_dir),
    )?;
    match (json, dot) {
        (true, _) => tools::print_json(&plan.json()),
        (_, true) => print!("{}", plan.dot()),
        _ => print!("{}", plan.table()),
    }
    Ok(0)
}

/// What `gcnloc bench` says in a build without the `bench` feature.
#[cfg(not(feature = "bench"))]
const BENCH_NOT_BUILT: &str = "this gcnloc was built without its `bench` feature \
    (scripts/demo.sh builds it so, to build faster); `cargo build --release -p gcnloc` builds \
    it with the benchmarks";

/// The command's name in messages, and what it does.
fn dispatch(command: Cmd) -> (&'static str, Finished) {
    let offline = |r| done(r, error::offline);
    let service = |r| done(r, |f: Failure| f);
    let bad_input = |r: Result<(), String>| done(r, Failure::bad_input);
    match command {
        Cmd::Run {
            clean: Some(ns), ..
        } => ("run", clean(&ns)),
        Cmd::Run {
            pipeline,
            bin_dir,
            ready_timeout,
            summary_json,
            summary_every,
            namespace,
            stall_after,
            on_stall,
            record,
            format,
            clean: None,
        } => (
            "run",
            run(
                &pipeline.expect("clap requires it without --clean"),
                bin_dir,
                ready_timeout,
                (summary_json, summary_every),
                namespace,
                (stall_after, on_stall),
                record.as_deref().map(|r| (r, format)),
            ),
        ),
        Cmd::Pipeline {
            which:
                PipelineCmd::Check {
                    pipeline,
                    bin_dir,
                    json,
                    dot,
                    record,
                    format,
                },
        } => (
            "pipeline check",
            check(
                &pipeline,
                bin_dir,
                (json, dot),
                record.as_deref().map(|r| (r, format)),
            ),
        ),
        Cmd::Dataset {
            which: DatasetCmd::Info(args),
        } => (
            "dataset info",
            done(
                dataset_info::info(&args).map(|info| match args.json {
                    true => tools::print_json(&info),
                    false => print!("{}", dataset_info::render(&info)),
                }),
                Failure::bad_input,
            ),
        ),
        Cmd::Dataset {
            which: DatasetCmd::Folds(args),
        } => (
            "dataset folds",
            done(
                dataset_folds::list(&args).map(|csv| print!("{csv}")),
                Failure::bad_input,
            ),
        ),
        Cmd::Map {
            which: MapCmd::Images(args),
        } => (
            "map images",
            done(
                tools::map_images::run(&args).map(|m| tools::print_json(&m)),
                Failure::bad_input,
            ),
        ),
        Cmd::Map {
            which: MapCmd::Info(args),
        } => (
            "map info",
            done(
                map_info::info(&args).map(|m| match args.json {
                    true => tools::print_json(&m),
                    false => print!("{}", map_info::render(&m)),
                }),
                Failure::bad_input,
            ),
        ),
        Cmd::Protocol { json, samples } => {
            let p = gcnloc_contract::protocol::protocol();
            match (json, samples) {
                (_, true) => tools::print_json(&tools::protocol::samples()),
                (true, false) => tools::print_json(&p),
                (false, false) => print!("{}", tools::protocol::summary(&p)),
            }
            ("protocol", Ok(0))
        }
        Cmd::View(args) => ("view", service(view::run(&args))),
        Cmd::Replay(args) => ("replay", service(replay::run(&args))),
        Cmd::Record(args) => ("record", service(record::run(&args))),
        Cmd::BuildMap(args) => ("build-map", offline(build_map::run(&args))),
        Cmd::Train(args) => (
            "train",
            args.check()
                .map_err(Failure::bad_input)
                .and_then(|()| offline(train::run(&args))),
        ),
        Cmd::Eval(args) => ("eval", offline(eval::run(&args))),
        Cmd::Cache {
            which: CacheCmd::Info(args),
        } => ("cache info", bad_input(tools::cache::info(&args))),
        Cmd::Cache {
            which: CacheCmd::Prune(args),
        } => ("cache prune", bad_input(tools::cache::prune(&args))),
        #[cfg(feature = "bench")]
        Cmd::Bench { which } => bench::dispatch(which),
        #[cfg(feature = "bench")]
        Cmd::BenchIpcPeer(args) => bench::peer(&args),
        #[cfg(not(feature = "bench"))]
        Cmd::Bench { .. } => ("bench", Err(Failure::bad_input(BENCH_NOT_BUILT))),
    }
}

/// A reader that stopped reading (`gcnloc dataset info … | head`) ends any command quietly
/// with 0 instead of a panic's backtrace: std's print macros panic on a closed stdout, and
/// this hook turns exactly that panic, from whichever crate printed, into the exit. Every
/// other panic is reported as before.
fn quiet_on_a_closed_stdout() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or_default();
        if message.starts_with("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        report(info);
    }));
}

fn main() -> ExitCode {
    keep_large_allocations_in_the_heap();
    quiet_on_a_closed_stdout();
    // `video:` datasets (build-map, train, eval, dataset info/folds) are decoded by
    // gcnloc-source, so that OpenCV's video libraries stay out of this process.
    gcnloc_truth::dataset::install_decoder(Box::new(gcnloc_truth::dataset::SubprocessDecoder {
        program: gcnloc_transport::host::bin_dir().join("gcnloc-source"),
    }));
    let (command, result) = dispatch(Cli::parse().command);
    exit(command, result)
}
