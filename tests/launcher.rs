//! `gcnloc run` with real processes: a killed service is restarted and its losses reported,
//! two namespaces stay apart, and bad input gives messages that name the file.

use gcnloc_contract::topics::Namespace;
use gcnloc_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn write_pipeline(dir: &Path, ns: &str, source_args: &[&str]) -> PathBuf {
    let args: Vec<String> = source_args.iter().map(|a| format!("{a:?}")).collect();
    let text = format!(
        "namespace = {ns:?}\n\n[[service]]\nname = \"canny\"\n\n[[service]]\nname = \"source\"\nargs = [{}]\n",
        args.join(", ")
    );
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn gcnloc_run(pipeline: &Path, summary: &Path) -> Proc {
    Proc::spawn(Command::new(bin("gcnloc")).args([
        "run",
        pipeline.to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ]))
}

fn read_summary(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// The entry of `summary[list]` whose `key` is `name` (a service or a topic).
fn entry<'a>(summary: &'a Value, list: &str, key: &str, name: &str) -> &'a Value {
    summary[list]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s[key] == name)
        .unwrap_or_else(|| panic!("no {name} in {summary}"))
}

fn service<'a>(summary: &'a Value, name: &str) -> &'a Value {
    entry(summary, "services", "service", name)
}

fn topic<'a>(summary: &'a Value, name: &str) -> &'a Value {
    entry(summary, "topics", "topic", name)
}

#[test]
fn a_killed_canny_is_restarted_and_the_lost_frames_are_counted() {
    let ns = unique_namespace("kill");
    let dir = temp_dir("kill");
    let frames = 240;
    // Blocking backpressure: while canny is dead its full buffer stalls the source until the
    // launcher removes the dead process's resources.
    let pipeline = write_pipeline(
        &dir,
        ns.as_str(),
        &[
            "--dataset",
            &format!("nordland:{}", nordland("summer").display()),
            "--rate",
            "40",
            "--backpressure",
            "block",
            "--end",
            &frames.to_string(),
        ],
    );
    let summary_path = dir.join("summary.json");
    let watch = StatsWatch::open(&ns);
    let run = gcnloc_run(&pipeline, &summary_path);

    let first = watch.wait_for("canny to process 40 frames", Duration::from_secs(30), |m| {
        m.service_name() == "canny" && m.processed >= 40
    });
    let before = shm_files(&ns);
    // SAFETY: kill(2) with SIGKILL on the canny process of our own pipeline.
    assert_eq!(
        unsafe { libc::kill(first.pid as libc::pid_t, libc::SIGKILL) },
        0
    );
    let restarted = watch.wait_for(
        "a restarted canny processing frames",
        Duration::from_secs(30),
        |m| m.service_name() == "canny" && m.pid != first.pid && m.processed >= 20,
    );
    let during = shm_files(&ns);
    drop(watch);

    let out = run.finish(Duration::from_secs(90));
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(
        out.status.code(),
        Some(3),
        "a finished run with a restart and lost frames is degraded:\n{stderr}"
    );
    assert!(
        stderr.contains(&format!(
            "canny#0 (pid {}) was killed by signal 9",
            first.pid
        )),
        "the crash is reported:\n{stderr}"
    );
    assert!(stderr.contains("restarting canny#0"), "{stderr}");

    let s = read_summary(&summary_path);
    let canny = service(&s, "canny");
    assert_eq!(canny["restarts"], 1);
    assert_eq!(canny["pids"].as_array().unwrap().len(), 2);
    assert_eq!(canny["pids"][1], restarted.pid);
    let t = topic(&s, "frame/canny");
    let (expected, received, lost) = (
        t["expected"].as_u64().unwrap(),
        t["received"].as_u64().unwrap(),
        t["lost"].as_u64().unwrap(),
    );
    assert_eq!(expected, frames, "the source published every frame");
    assert!(
        lost > 0,
        "frames published while canny was down are lost: {t}"
    );
    assert_eq!(
        received + lost,
        expected,
        "every frame is either received or counted lost: {t}"
    );
    assert!(
        received > 60 + 20,
        "the stream went on after the restart: {t}"
    );
    assert!(
        stdout.contains("frame/canny"),
        "final table lists the topic:\n{stdout}"
    );

    // The dead process's shared memory was removed: the restarted pipeline holds as many
    // files as before the kill, and some of the old ones are gone (the new process has new
    // ones); after the run nothing is left, not even iceoryx2's management file.
    assert_eq!(
        during.len(),
        before.len(),
        "before {before:#?}\nduring {during:#?}"
    );
    assert!(
        before.iter().any(|f| !during.contains(f)),
        "no file of the dead canny was removed"
    );
    let left = shm_files(&ns);
    assert!(left.is_empty(), "files left in /dev/shm: {left:#?}");
    assert_eq!(s["outcome"], "degraded");
}

#[test]
fn two_pipelines_with_different_namespaces_do_not_see_each_other() {
    let frames = 60;
    let runs: Vec<(PathBuf, Proc)> = ["summer", "winter"]
        .iter()
        .map(|season| {
            let ns = unique_namespace(&format!("two{season}"));
            let dir = temp_dir(&format!("two-{season}"));
            let pipeline = write_pipeline(
                &dir,
                ns.as_str(),
                &[
                    "--dataset",
                    &format!("nordland:{}", nordland(season).display()),
                    "--rate",
                    "60",
                    "--backpressure",
                    "block",
                    "--end",
                    &frames.to_string(),
                ],
            );
            let summary = dir.join("summary.json");
            let run = gcnloc_run(&pipeline, &summary);
            (summary, run)
        })
        .collect();
    for (summary, run) in runs {
        let out = run.finish(Duration::from_secs(90));
        assert!(out.status.success(), "{}", text(&out.stderr));
        let s = read_summary(&summary);
        let t = topic(&s, "frame/canny");
        // Had the pipelines shared topics, each monitor would count the other's frames too.
        assert_eq!(t["received"], frames, "{t}");
        assert_eq!(t["duplicates"], 0, "{t}");
        assert_eq!(t["lost"], 0, "{t}");
        assert_eq!(service(&s, "canny")["processed"], frames);
        assert_eq!(service(&s, "source")["published"], frames);
    }
}

#[test]
fn a_corrupt_png_in_the_middle_is_skipped_counted_and_named() {
    let ns = unique_namespace("corrupt");
    let dir = temp_dir("corrupt");
    let data = dir.join("frames");
    std::fs::create_dir_all(&data).unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(nordland("winter"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in &files[..30] {
        std::fs::copy(f, data.join(f.file_name().unwrap())).unwrap();
    }
    // One file cut short after a valid PNG header, one that is not a PNG at all.
    let truncated = data.join(files[10].file_name().unwrap());
    let bytes = std::fs::read(&truncated).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    let garbage = data.join(files[20].file_name().unwrap());
    std::fs::write(&garbage, b"this is not an image").unwrap();

    let pipeline = write_pipeline(
        &dir,
        ns.as_str(),
        &["--dataset", &format!("nordland:{}", data.display())],
    );
    let summary_path = dir.join("summary.json");
    let out = gcnloc_run(&pipeline, &summary_path).finish(Duration::from_secs(60));
    let stderr = text(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    for bad in [&truncated, &garbage] {
        assert!(
            stderr.contains(bad.to_str().unwrap()),
            "{} not named:\n{stderr}",
            bad.display()
        );
    }
    let s = read_summary(&summary_path);
    let source = service(&s, "source");
    assert_eq!(source["skipped"], 2, "{source}");
    assert_eq!(source["published"], 28, "{source}");
    assert_eq!(topic(&s, "frame/canny")["received"], 28);
}

#[test]
fn bad_pipeline_files_and_datasets_give_messages_that_name_the_file() {
    let dir = temp_dir("badfiles");
    let cases: [(&str, String, Vec<&str>); 4] = [
        (
            "unknown.toml",
            "[[service]]\nname = \"sorce\"\nargs = []\n".into(),
            vec!["unknown service \"sorce\"", "canny"],
        ),
        (
            "syntax.toml",
            "[[service]\nname = \"source\"\n".into(),
            vec!["is not valid", "line 2"],
        ),
        (
            "missing-data.toml",
            "[[service]]\nname = \"source\"\nargs = [\"--dataset\", \"nordland:/no/such/folder\"]\n".into(),
            // Refused before anything starts: the source answers the launcher's --ports
            // with its own message.
            vec![
                "the arguments of service \"source\" are refused",
                "/no/such/folder",
                "does not exist",
            ],
        ),
        (
            "missing-file.toml",
            String::new(),
            vec!["cannot read pipeline file"],
        ),
    ];
    for (name, content, expect) in cases {
        let path = dir.join(name);
        if !content.is_empty() {
            std::fs::write(
                &path,
                format!("namespace = \"t{}bad\"\n{content}", std::process::id()),
            )
            .unwrap();
        }
        let out = Proc::spawn(Command::new(bin("gcnloc")).args(["run", path.to_str().unwrap()]))
            .finish(Duration::from_secs(60));
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(path.to_str().unwrap()),
            "{name} not named: {err}"
        );
        for e in expect {
            assert!(err.contains(e), "{name}: expected {e:?} in:\n{err}");
        }
    }
}

/// A pipeline of canny and the source, replaying the first `frames` bundled winter frames.
fn canny_pipeline(ns: &gcnloc_contract::topics::Namespace, frames: usize) -> String {
    format!(
        "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--end\", \"{frames}\"]\n",
        ns.as_str(),
        format!("nordland:{}", nordland("winter").display())
    )
}

/// `gcnloc run --record FILE` records the whole run: the recorder starts before the source,
/// is in the table, and the file has every frame the table counts.
#[test]
fn gcnloc_run_record_records_the_whole_run() {
    let dir = temp_dir("run-record");
    let ns = unique_namespace("runrec");
    let file = dir.join("run.mcap");
    let (v, _) = run_pipeline(
        &dir,
        &canny_pipeline(&ns, 40),
        &["--record", file.to_str().unwrap()],
    );
    let row = summary_row(&v, "services", "service", "record");
    assert_eq!(row["restarts"], 0, "{v}");
    let got = read_mcap(&file);
    for topic in ["frame/rgb", "frame/canny"] {
        let received = &summary_row(&v, "topics", "topic", topic)["received"];
        assert_eq!(received, 40, "{v}");
        assert_eq!(&got["counts"][topic], received, "{topic}: {got}");
    }
    assert_eq!(got["images_bad"], 0, "{got}");
    assert_no_shm_left(&ns);
}

/// Issue 18, point 1: `gcnloc record` writes a live run to MCAP, and the registry's `mcap`
/// package (which gcnloc did not write) reads it back: every topic with the count of the
/// run's table, every image decodable to its size, the schemas valid JSON schemas.
#[test]
fn a_run_recorded_to_mcap_reads_back_with_the_mcap_package() {
    let dir = temp_dir("record");
    let ns = unique_namespace("record");
    let file = dir.join("run.mcap");
    let watch = StatsWatch::open(&ns);
    let recorder = Proc::spawn(Command::new(bin("gcnloc")).args([
        "record",
        "--namespace",
        ns.as_str(),
        "--out",
        file.to_str().unwrap(),
    ]));
    watch.wait_for("the recorder", Duration::from_secs(30), |m| {
        m.service_name() == "record"
    });
    let (v, _) = run_pipeline(&dir, &canny_pipeline(&ns, 60), &[]);
    let out = recorder.terminate(Duration::from_secs(30));
    assert!(out.status.success(), "{}", text(&out.stderr));
    drop(watch);
    let got = read_mcap(&file);
    for topic in ["frame/rgb", "frame/canny"] {
        let received = summary_row(&v, "topics", "topic", topic)["received"].clone();
        assert_eq!(got["counts"][topic], received, "{topic}: {got}");
        assert_eq!(got["summary_counts"][topic], received, "{topic}: {got}");
    }
    assert_eq!(
        (got["images_ok"].as_u64(), got["images_bad"].as_u64()),
        (Some(120), Some(0))
    );
    // Issue 29, point 6: images in binary, Foxglove's RawImage in protobuf, which
    // Foxglove's own published classes read (tests/python/read_mcap.py); the small messages
    // stay JSON.
    let raw = &got["schemas"]["foxglove.RawImage"];
    assert_eq!(
        (raw["encoding"].as_str(), raw["message_encoding"].as_str()),
        (Some("protobuf"), Some("protobuf")),
        "{got}"
    );
    assert_eq!(got["schema_matches_foxglove"], true, "{got}");
    assert_no_shm_left(&ns);
}

/// A recorder on its own, beside a pipeline.
fn recorder(ns: &gcnloc_contract::topics::Namespace, out: &Path) -> Proc {
    Proc::spawn(
        Command::new(bin("gcnloc"))
            .args(["record", "--namespace", ns.as_str(), "--out"])
            .arg(out),
    )
}

fn paced_canny_pipeline(ns: &gcnloc_contract::topics::Namespace, frames: usize) -> String {
    canny_pipeline(ns, frames).replace("\"--end\"", "\"--rate\", \"10\", \"--end\"")
}

/// `gcnloc record --recover DAMAGED --out FIXED`, asserted to succeed; its output.
fn recover(damaged: &Path, fixed: &Path) -> std::process::Output {
    let out = Command::new(bin("gcnloc"))
        .args(["record", "--recover"])
        .arg(damaged)
        .arg("--out")
        .arg(fixed)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    out
}

/// Issue 28, point 4: a recording keeps what it got. A recorder killed (SIGKILL) 3.5 s into
/// a run at 10 frames/s has finished a chunk every second: `gcnloc record --recover` makes a
/// complete file of every message of its complete chunks (which the registry's `mcap` package
/// reads), and `gcnloc replay` reads the damaged file itself, saying what it recovered. A
/// second recorder given the same --out writes `run.1.mcap` and leaves the first untouched.
#[test]
fn a_killed_recorder_keeps_all_but_its_last_second_and_nothing_is_truncated() {
    let dir = temp_dir("killed-recorder");
    let ns = unique_namespace("killrec");
    let file = dir.join("run.mcap");
    let watch = StatsWatch::open(&ns);
    let rec = recorder(&ns, &file);
    watch.wait_for("the recorder", Duration::from_secs(30), |m| {
        m.service_name() == "record"
    });
    let pipeline = dir.join("paced.toml");
    std::fs::write(&pipeline, paced_canny_pipeline(&ns, 60)).unwrap();
    let run = launch(&pipeline, &[]);
    std::thread::sleep(Duration::from_millis(3500));
    unsafe {
        libc::kill(rec.pid() as i32, libc::SIGKILL);
    }
    let out = rec.finish(Duration::from_secs(10));
    assert_eq!(out.status.code(), None, "killed: {}", text(&out.stderr));
    run.finish(Duration::from_secs(60));
    drop(watch);
    let kept = std::fs::read(&file).unwrap();
    // What the killed recorder left: read by the replay, which says so.
    let replay = Command::new(bin("gcnloc"))
        .args(["replay", "--namespace", ns.as_str(), "--ports"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", text(&replay.stderr));
    assert!(
        text(&replay.stderr).contains("its recorder stopped before it finished the file"),
        "{}",
        text(&replay.stderr)
    );
    let fixed = dir.join("fixed.mcap");
    let out = recover(&file, &fixed);
    let got = read_mcap(&fixed);
    let (rgb, canny) = (
        got["counts"]["frame/rgb"].as_u64().unwrap_or(0),
        got["counts"]["frame/canny"].as_u64().unwrap_or(0),
    );
    // 3.5 s at 10 frames/s, less at most the last second and the start: at least 15 frames.
    assert!((15..=40).contains(&rgb), "{got}");
    assert!(canny > 0, "{got}");
    assert!(
        text(&out.stderr).contains(&format!("recovered {} messages", rgb + canny)),
        "{}",
        text(&out.stderr)
    );
    // A second recorder with the same --out: a new file beside it, the first untouched.
    let second = Command::new(bin("gcnloc"))
        .args([
            "record",
            "--namespace",
            ns.as_str(),
            "--seconds",
            "0.3",
            "--out",
        ])
        .arg(&file)
        .output()
        .unwrap();
    assert!(second.status.success(), "{}", text(&second.stderr));
    assert!(
        text(&second.stderr).contains("run.1.mcap"),
        "{}",
        text(&second.stderr)
    );
    assert!(dir.join("run.1.mcap").is_file());
    assert_eq!(std::fs::read(&file).unwrap(), kept, "run.mcap was changed");
    assert_no_shm_left(&ns);
}

/// Issue 28, point 4: a run's recorder killed (SIGKILL) mid-run under `gcnloc run --record`
/// is restarted by the launcher into `run.1.mcap` beside the first file, which keeps every
/// frame but at most its last second; after the table the launcher says what each file
/// holds, and the summary's `recordings` has the counts the registry's `mcap` package reads
/// in the files (the killed one through `gcnloc record --recover`); no frame is in both.
#[test]
fn a_run_whose_recorder_is_killed_goes_on_in_a_second_file_and_counts_each() {
    let dir = temp_dir("restarted-recorder");
    let ns = unique_namespace("rerec");
    let file = dir.join("run.mcap");
    let pipeline = dir.join("paced.toml");
    std::fs::write(&pipeline, paced_canny_pipeline(&ns, 60)).unwrap();
    let watch = StatsWatch::open(&ns);
    let run = launch(&pipeline, &["--record", file.to_str().unwrap()]);
    // About 2.5 s in (10 frames/s, a frame/rgb and a frame/canny message each).
    let before = watch.wait_for(
        "the recorder at 50 messages",
        Duration::from_secs(60),
        |m| m.service_name() == "record" && m.processed >= 50,
    );
    unsafe {
        libc::kill(before.pid as i32, libc::SIGKILL);
    }
    drop(watch);
    let out = run.finish(Duration::from_secs(120));
    let said = out_text(&out);
    assert_eq!(
        out.status.code(),
        Some(3),
        "a restart degrades the run: {said}"
    );
    let second = dir.join("run.1.mcap");
    let summary = read_summary(&pipeline.with_extension("json"));
    let recordings = summary["recordings"]
        .as_array()
        .unwrap_or_else(|| panic!("{summary}"));
    assert_eq!(recordings.len(), 2, "{summary}");
    // The killed recorder's file was made whole in place after the run (issue 39, point 8):
    // the `mcap` package's default reader (make_reader(f).iter_messages()) reads it all.
    let mut ids = Vec::new();
    for (held, path, read) in [
        (&recordings[0], &file, read_mcap(&file)),
        (&recordings[1], &second, read_mcap(&second)),
    ] {
        assert_eq!(held["file"], path.to_str().unwrap(), "{summary}");
        assert_eq!(held["frames"], read["counts"]["frame/rgb"], "{held} {read}");
        let messages: u64 = read["counts"]
            .as_object()
            .unwrap()
            .values()
            .map(|n| n.as_u64().unwrap())
            .sum();
        assert_eq!(held["messages"], messages, "{held} {read}");
        assert!(
            said.contains(&format!(
                "recording {}: {} messages, {} frames",
                path.display(),
                messages,
                held["frames"]
            )),
            "{said}"
        );
        ids.extend(
            read["rgb_headers"]
                .as_array()
                .unwrap()
                .iter()
                .map(|h| h[0].as_u64().unwrap()),
        );
    }
    assert!(
        recordings[0]["damage"].is_string(),
        "the killed one: {summary}"
    );
    assert!(recordings[1]["damage"].is_null(), "{summary}");
    assert_eq!(
        (&recordings[0]["ended"], &recordings[1]["ended"]),
        (&Value::from("killed"), &Value::from("finished")),
        "{summary}"
    );
    let recovered = recordings[0]["recovered"].as_str().unwrap_or_default();
    assert!(
        recovered.starts_with("rewritten in place as a complete file of its"),
        "{summary}"
    );
    assert!(said.contains("its recorder was killed"), "{said}");
    assert!(recordings[1]["recovered"].is_null(), "{summary}");
    // The killed recorder had 50 messages (25 frames): all but its last second (10 frames)
    // reached the disk.
    assert!(recordings[0]["frames"].as_u64().unwrap() >= 15, "{summary}");
    assert!(recordings[1]["frames"].as_u64().unwrap() > 0, "{summary}");
    let n = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), n, "a frame in both files: {ids:?}");
    assert_no_shm_left(&ns);
}

/// Issue 28, point 4: a recorder that runs out of room (here its file-size limit,
/// RLIMIT_FSIZE through util-linux's `prlimit`, as a full disk would) says "no space left on
/// <file>", exits 2 and is not restarted into the same failure; the pipeline goes on without
/// it and the run ends degraded (exit 3) naming it, every frame delivered.
#[test]
fn a_recorder_out_of_room_gives_up_and_the_run_goes_on_degraded() {
    let dir = temp_dir("full-recorder");
    let ns = unique_namespace("fullrec");
    let file = dir.join("run.mcap");
    // Room for its shared-memory segments (the stats publisher's is 105 KiB), not for the
    // recording (~1 MB).
    let limit: u64 = 256 * 1024;
    let recorder = format!(
        "[[service]]\nname = \"small-disk-recorder\"\ncommand = [\"prlimit\", \"--fsize={limit}\", {:?}, \"record\", \"--out\", {:?}]\ninputs = [\"frame/rgb\", \"frame/canny\"]\n",
        bin("gcnloc").to_str().unwrap(),
        file.to_str().unwrap()
    );
    let pipeline = dir.join("paced.toml");
    std::fs::write(&pipeline, canny_pipeline(&ns, 200) + &recorder).unwrap();
    let summary = dir.join("summary.json");
    let out = Proc::spawn(
        Command::new(bin("gcnloc"))
            .arg("run")
            .arg(&pipeline)
            .arg("--summary-json")
            .arg(&summary),
    )
    .finish(Duration::from_secs(120));
    let all = format!("{}{}", text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(3), "{all}");
    let v = read_json(&summary);
    let row = summary_row(&v, "services", "service", "small-disk-recorder");
    assert_eq!(row["restarts"], 0, "{v}");
    let why = row["gave_up"].as_str().unwrap_or_default();
    assert!(
        why.contains(&format!("no space left on {}", file.display())),
        "{v}"
    );
    assert!(
        array(&v, "degraded").iter().any(|d| d
            .as_str()
            .unwrap_or("")
            .contains("small-disk-recorder#0 gave up")),
        "{v}"
    );
    assert!(std::fs::metadata(&file).unwrap().len() <= limit);
    for topic in ["frame/rgb", "frame/canny"] {
        assert_eq!(
            summary_row(&v, "topics", "topic", topic)["received"],
            200,
            "{v}"
        );
    }
    assert_no_shm_left(&ns);
}

/// Issue 18, point 2: a recording replays into any service. A live run (source, canny,
/// teacher, graph, student) is recorded; then teacher, graph and student run against the
/// recording's frame/rgb and frame/canny (a `replay` entry as the source): they give the same
/// localizations as the live run, graph for graph.
#[test]
fn services_against_a_replayed_recording_answer_as_the_live_run() {
    let live = live_run();
    let dir = temp_dir("replay");
    let ns = unique_namespace("replay");
    let again = dir.join("again.mcap");
    let (v, _) = run_pipeline(
        &dir,
        &live.replaying(&ns, &live.recording),
        &["--record", again.to_str().unwrap()],
    );
    for v in [&live.summary, &v] {
        assert_eq!(
            summary_row(v, "topics", "topic", "frame/rgb")["received"],
            60,
            "{v}"
        );
    }
    assert_eq!(
        live.read["localizations"],
        read_mcap(&again)["localizations"]
    );
    assert_no_shm_left(&ns);
}

/// Issue 18, point 4, and issue 28, point 2: two hosts, here two launchers over loopback,
/// linked as the shipped pipelines link them (pipelines/host-a.toml's bridge out and
/// host-b.toml's bridge in, with their arguments: QUIC with mutual TLS) and with the certificates that
/// docs/deployment.md's own commands make. Host A (source, canny, bridge out) sends
/// frame/rgb and frame/canny to host B (bridge in, teacher, graph, student). Both runs are
/// exact; host B receives every frame with its header as the source made it (id, dataset
/// index, class, position), its teacher scores what the one-host run's teacher scored, and
/// its student gives the one-host run's localizations. All along, two strangers with their
/// own sources try to send frames through host A's port: one that knows the authority's
/// certificate (it is public) but has no certificate of it, and one that shows a certificate
/// of another authority. Neither gets in: host B counts exactly host A's frames, none twice.
#[test]
fn two_hosts_over_a_mutual_tls_bridge_localize_as_one_and_strangers_get_nothing_in() {
    let live = live_run();
    let dir = temp_dir("bridge");
    std::os::unix::fs::symlink(repo().join("scripts"), dir.join("scripts")).unwrap();
    let commands = doc_block("docs/deployment.md", "sh", "scripts/make-certs.sh");
    let made = Command::new("bash")
        .args(["-euc", &commands])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(made.status.success(), "{commands}\n{}", text(&made.stderr));
    let certs = dir.join("certs");
    let other = make_certs(&dir.join("other"), &["stranger"]);
    let port = free_tcp_port();
    let endpoint = format!("quic/127.0.0.1:{port}");
    // The shipped entries' arguments, with this test's port and certificates.
    let link_args = |pipeline: &str, entry: &str| {
        let args: Vec<String> = shipped_args(pipeline, entry)
            .into_iter()
            .map(|a| match a.strip_prefix("../certs/") {
                Some(file) => certs.join(file).to_str().unwrap().to_string(),
                None if a.starts_with("quic/") => endpoint.clone(),
                None => a,
            })
            .collect();
        assert!(args.contains(&endpoint), "{pipeline}: {args:?}");
        serde_json::to_string(&args).unwrap()
    };
    let (na, nb) = (unique_namespace("hosta"), unique_namespace("hostb"));
    let (dir_a, dir_b) = (dir.join("a"), dir.join("b"));
    for d in [&dir_a, &dir_b] {
        std::fs::create_dir_all(d).unwrap();
    }
    let source = format!(
        "[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}]\n",
        live.winter, live.summer
    );
    let host_a = format!(
        "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"bridge-out\"\nargs = {}\n{source}",
        na.as_str(),
        link_args("pipelines/host-a.toml", "bridge-out"),
    );
    let host_b = format!(
        "namespace = {:?}\n{}[[service]]\nname = \"bridge-in\"\nargs = {}\n",
        nb.as_str(),
        live.services,
        link_args("pipelines/host-b.toml", "bridge-in"),
    );
    // The strangers: a source and a bridge out connecting to host A's port.
    let quoted = |p: PathBuf| serde_json::to_string(p.to_str().unwrap()).unwrap();
    let strangers: Vec<(Namespace, Proc, StatsWatch)> = [
        format!("root_ca_certificate: {}", quoted(certs.join("ca.pem"))),
        format!(
            "root_ca_certificate: {}, connect_certificate: {}, connect_private_key: {}, \
             enable_mtls: true",
            quoted(certs.join("ca.pem")),
            quoted(other.join("stranger.pem")),
            quoted(other.join("stranger.key"))
        ),
    ]
    .into_iter()
    .enumerate()
    .map(|(n, tls)| {
        let ns = unique_namespace(&format!("rogue{n}"));
        let d = dir.join(format!("rogue{n}"));
        std::fs::create_dir_all(&d).unwrap();
        let config = d.join("zenoh.json5");
        std::fs::write(
            &config,
            format!(
                "{{connect: {{endpoints: [{endpoint:?}]}}, transport: {{link: {{tls: {{{tls}}}}}}}}}"
            ),
        )
        .unwrap();
        let p = d.join("p.toml");
        std::fs::write(
            &p,
            format!(
                "namespace = {:?}\n[[service]]\nname = \"bridge-out\"\nargs = [\"--zenoh-config\", {:?}, \"--topics\", \"frame/rgb\"]\n{source}",
                ns.as_str(),
                config.to_str().unwrap()
            ),
        )
        .unwrap();
        let watch = StatsWatch::open(&ns);
        let proc = launch(&p, &[]);
        watch.wait_for("a stranger's bridge out", Duration::from_secs(60), |m| {
            m.service_name() == "bridge-out"
        });
        (ns, proc, watch)
    })
    .collect();
    let far = dir.join("b.mcap");
    let far_arg = far.to_str().unwrap().to_string();
    // Host B first, as a user would start it; either order works (the bridge out waits).
    let b = std::thread::spawn(move || run_pipeline(&dir_b, &host_b, &["--record", &far_arg]));
    let (va, err_a) = run_pipeline(&dir_a, &host_a, &[]);
    let (vb, err_b) = b.join().unwrap();
    for (v, err) in [(&va, &err_a), (&vb, &err_b)] {
        assert_eq!(v["outcome"], "exact", "{v}\n{err}");
    }
    assert!(
        err_a.contains("120 messages sent, all arrived"),
        "host A:\n{err_a}\nhost B:\n{err_b}"
    );
    for topic in ["frame/rgb", "frame/canny"] {
        let row = summary_row(&vb, "topics", "topic", topic);
        assert_eq!(
            (
                &row["expected"],
                &row["received"],
                &row["lost"],
                &row["duplicates"]
            ),
            (&60.into(), &60.into(), &0.into(), &0.into()),
            "{vb}"
        );
    }
    let got = read_mcap(&far);
    assert_eq!(got["rgb_headers"], live.read["rgb_headers"]);
    for topic in ["rank/rgb", "rank/canny"] {
        assert_eq!(
            summary_row(&vb, "topics", "topic", topic)["top1"],
            summary_row(&live.summary, "topics", "topic", topic)["top1"],
            "{topic}"
        );
    }
    assert_eq!(got["localizations"], live.read["localizations"]);
    for (ns, proc, watch) in strangers {
        drop(watch);
        let out = proc.terminate(Duration::from_secs(60));
        let said = out_text(&out);
        assert!(said.contains("waiting for a bridge in"), "{said}");
        assert!(!said.contains("a bridge in listens; forwarding"), "{said}");
        assert_no_shm_left(&ns);
    }
    assert_no_shm_left(&na);
    assert_no_shm_left(&nb);
}

/// Issue 28, point 2: Zenoh's user/password authentication, from a `--zenoh-config`, is
/// applied (it used to be accepted and ignored). Host A's bridge out listens on loopback with
/// a dictionary of who may connect; host B's bridge in logs in and gets every frame; a
/// stranger's bridge out with host B's user name and a wrong password, with frames of its
/// own, gets nothing in: host B counts exactly host A's frames, none twice.
#[test]
fn a_peer_with_a_wrong_password_is_refused_and_the_right_one_is_served() {
    let dir = temp_dir("usrpwd");
    let port = free_tcp_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let dictionary = dir.join("users.txt");
    std::fs::write(&dictionary, "host-b:rightpassword\n").unwrap();
    let config = |name: &str, body: String| {
        let path = dir.join(name);
        std::fs::write(&path, body).unwrap();
        path.to_str().unwrap().to_string()
    };
    let host_a_config = config(
        "a.json5",
        format!(
            "{{listen: {{endpoints: [{endpoint:?}]}}, transport: {{auth: {{usrpwd: {{dictionary_file: {:?}}}}}}}}}",
            dictionary.to_str().unwrap()
        ),
    );
    let login = |name: &str, password: &str| {
        config(
            name,
            format!(
                "{{connect: {{endpoints: [{endpoint:?}]}}, transport: {{auth: {{usrpwd: {{user: \"host-b\", password: {password:?}}}}}}}}}"
            ),
        )
    };
    let (host_b_config, stranger_config) = (
        login("b.json5", "rightpassword"),
        login("s.json5", "wrongpassword"),
    );
    let source = |end: usize| {
        format!(
            "[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--end\", \"{end}\"]\n",
            format!("nordland:{}", nordland("winter").display())
        )
    };
    let bridge = |ns: &Namespace, mode: &str, config: &str| {
        let topics = match mode {
            "out" => "\"--topics\", \"frame/rgb\", ",
            _ => "",
        };
        format!(
            "namespace = {:?}\n[[service]]\nname = \"bridge-{mode}\"\nargs = [{topics}\"--zenoh-config\", {config:?}]\n",
            ns.as_str()
        )
    };
    let (na, nb, ns) = (
        unique_namespace("pwa"),
        unique_namespace("pwb"),
        unique_namespace("pws"),
    );
    let stranger_dir = dir.join("s");
    std::fs::create_dir_all(&stranger_dir).unwrap();
    let stranger_file = stranger_dir.join("p.toml");
    std::fs::write(
        &stranger_file,
        format!("{}{}", bridge(&ns, "out", &stranger_config), source(40)),
    )
    .unwrap();
    let watch = StatsWatch::open(&ns);
    let stranger = launch(&stranger_file, &[]);
    watch.wait_for("the stranger's bridge out", Duration::from_secs(60), |m| {
        m.service_name() == "bridge-out"
    });
    let (dir_a, dir_b) = (dir.join("a"), dir.join("b"));
    for d in [&dir_a, &dir_b] {
        std::fs::create_dir_all(d).unwrap();
    }
    let host_b = bridge(&nb, "in", &host_b_config);
    let b = std::thread::spawn(move || run_pipeline(&dir_b, &host_b, &[]));
    let (va, err_a) = run_pipeline(
        &dir_a,
        &format!("{}{}", bridge(&na, "out", &host_a_config), source(30)),
        &[],
    );
    let (vb, err_b) = b.join().unwrap();
    for (v, err) in [(&va, &err_a), (&vb, &err_b)] {
        assert_eq!(v["outcome"], "exact", "{v}\n{err}");
    }
    assert!(err_a.contains("30 messages sent, all arrived"), "{err_a}");
    let row = summary_row(&vb, "topics", "topic", "frame/rgb");
    assert_eq!(
        (
            &row["expected"],
            &row["received"],
            &row["lost"],
            &row["duplicates"]
        ),
        (&30.into(), &30.into(), &0.into(), &0.into()),
        "{vb}"
    );
    drop(watch);
    let said = out_text(&stranger.terminate(Duration::from_secs(60)));
    assert!(said.contains("waiting for a bridge in"), "{said}");
    assert!(!said.contains("a bridge in listens; forwarding"), "{said}");
    for n in [&na, &nb, &ns] {
        assert_no_shm_left(n);
    }
}

/// What `gcnloc view` says it took of `topic` and what its writers skipped (its last status
/// line: `gcnloc view: frame/rgb 40 taken, 20 skipped; …`).
fn viewer_count(said: &str, topic: &str) -> (u64, u64) {
    let line = said
        .lines()
        .rev()
        .find(|l| l.starts_with("gcnloc view: ") && l.contains(" taken, "))
        .unwrap_or_else(|| panic!("no status line: {said}"));
    let part = line
        .split([':', ';'])
        .map(str::trim)
        .find(|p| p.starts_with(&format!("{topic} ")))
        .unwrap_or_else(|| panic!("no {topic} in {line}"));
    let n: Vec<u64> = part
        .split(' ')
        .filter_map(|w| w.trim_end_matches(',').parse().ok())
        .collect();
    (n[0], n[1])
}

/// Issue 18, point 3: `gcnloc view` serves a running pipeline over Foxglove's WebSocket
/// protocol. A client of that protocol written with the registry's `websockets` package (not
/// by gcnloc) gets serverInfo and the advertised channels, subscribes, and receives every
/// frame the viewer took, each decodable; the viewer's own count says what it skipped.
#[test]
fn the_live_view_speaks_foxglove_websocket_to_an_outside_client() {
    use std::io::BufRead;
    let python = venv_python();
    let dir = temp_dir("view");
    let ns = unique_namespace("view");
    let port = free_tcp_port();
    let watch = StatsWatch::open(&ns);
    let view = Proc::spawn(Command::new(bin("gcnloc")).args([
        "view",
        "--namespace",
        ns.as_str(),
        "--listen",
        &format!("127.0.0.1:{port}"),
    ]));
    watch.wait_for("the view", Duration::from_secs(30), |m| {
        m.service_name() == "view"
    });
    let mut client = Proc::spawn(
        Command::new(&python)
            .arg(repo().join("tests/python/foxglove_client.py"))
            .args([&port.to_string(), "60", "90"]),
    );
    let err = client.0.as_mut().unwrap().stderr.take().unwrap();
    let mut line = String::new();
    std::io::BufReader::new(err).read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "subscribed");
    let (v, _) = run_pipeline(&dir, &canny_pipeline(&ns, 60), &[]);
    let out = client.finish(Duration::from_secs(90));
    assert!(out.status.success(), "{}", text(&out.stdout));
    let got: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got["server"], "gcnloc");
    assert_eq!(got["subprotocol"], "foxglove.websocket.v1");
    assert_eq!(got["op"], serde_json::json!(["serverInfo", "advertise"]));
    assert_eq!(got["bad"], 0, "{got}");
    let out = view.terminate(Duration::from_secs(30));
    let said = text(&out.stderr);
    assert!(out.status.success(), "{said}");
    // The viewer is lossy (issue 25): the run is exact whatever it took; what it took and
    // the gaps it saw between them are at most what the run published, topic by topic (the
    // frames skipped after the last one it took leave no gap it could see); the client got
    // every message the viewer took.
    assert_eq!(v["outcome"], "exact", "{v}");
    for topic in ["frame/rgb", "frame/canny"] {
        let received = summary_row(&v, "topics", "topic", topic)["received"]
            .as_u64()
            .unwrap();
        let (taken, skipped) = viewer_count(&said, topic);
        assert!(taken > 0 && taken + skipped <= received, "{topic}: {said}");
        assert_eq!(got["counts"][topic], taken, "{topic}: {got}\n{said}");
    }
    drop(watch);
    assert_no_shm_left(&ns);
}

/// Issue 41, point 6: the viewer counts what it missed of the topics carried once per view
/// sequence by the dataflow's expectation (their ids have gaps by design). Given the map
/// the graph service reads (`--map`), it expects a graph, a localization and a pose for every
/// sequence the graph service's rule makes of the frames it took: beside a live run (source
/// at 20 frames/s, canny, teacher, graph, student) that it never falls behind, it took every
/// message the run published on each, and calls none skipped (a rule other than the graph
/// service's, or a miscount, would call graphs skipped that were never made, or miss some).
/// The counting itself, frames and sequences missed, is the unit tests' of `view::gaps`.
#[test]
fn the_viewer_expects_every_graph_localization_and_pose_the_run_makes() {
    let live = live_run();
    let dir = temp_dir("view-graphs");
    let ns = unique_namespace("viewgr");
    let watch = StatsWatch::open(&ns);
    let view = Proc::spawn(
        Command::new(bin("gcnloc"))
            .args(["view", "--namespace", ns.as_str(), "--map"])
            .arg(&live.map)
            .args(["--listen", &format!("127.0.0.1:{}", free_tcp_port())]),
    );
    watch.wait_for("the view", Duration::from_secs(30), |m| {
        m.service_name() == "view"
    });
    drop(watch);
    let toml = format!(
        "namespace = {:?}\n{}[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}, \"--rate\", \"20\"]\n",
        ns.as_str(),
        live.services,
        live.winter,
        live.summer
    );
    let (v, _) = run_pipeline(&dir, &toml, &[]);
    let out = view.terminate(Duration::from_secs(30));
    let said = text(&out.stderr);
    assert!(out.status.success(), "{said}");
    assert_eq!(v["outcome"], "exact", "{v}");
    for topic in ["frame/rgb", "graph", "localization", "pose"] {
        let received = u64_of(summary_row(&v, "topics", "topic", topic), "received");
        assert!(received > 0, "{topic}: {v}");
        assert_eq!(
            viewer_count(&said, topic),
            (received, 0),
            "{topic}: {said}\n{v}"
        );
    }
    assert_no_shm_left(&ns);
}

/// Issue 28, points 1 and 2: nothing listens unasked, and nothing asked for is ignored. A
/// bridge or viewer told to listen beyond this host without authentication (plain TCP, or TLS
/// that does not check its peers) and without `--insecure`, a bridge given no link at all,
/// TLS options half given or naming a file that holds no certificate, and a Zenoh
/// configuration asking for what this build cannot apply (public-key authentication, QUIC,
/// TLS settings with no TLS endpoint, a TCP endpoint beside TLS) are refused with exit 2,
/// saying why and what to do.
#[test]
fn listeners_beyond_the_host_and_settings_the_build_cannot_apply_are_refused() {
    let ns = unique_namespace("insecure");
    let dir = temp_dir("insecure");
    let certs = make_certs(&dir.join("certs"), &["host-a"]);
    let (ca, cert, key) = (
        certs.join("ca.pem"),
        certs.join("host-a.pem"),
        certs.join("host-a.key"),
    );
    let tls: Vec<&str> = vec![
        "--tls-ca",
        ca.to_str().unwrap(),
        "--tls-cert",
        cert.to_str().unwrap(),
        "--tls-key",
        key.to_str().unwrap(),
    ];
    let bridge = |args: &[&str]| {
        Command::new(bin("gcnloc-bridge"))
            .args(args)
            .args(["--namespace", ns.as_str()])
            .output()
            .unwrap()
    };
    let refused = |out: std::process::Output, what: &str| {
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(what), "{what}: {err}");
    };
    refused(
        bridge(&["out", "--topics", "frame/rgb", "--listen", "tcp/0.0.0.0:0"]),
        "--insecure",
    );
    refused(bridge(&["in", "--listen", "tcp/[::]:0"]), "--insecure");
    refused(bridge(&["in"]), "give the link");
    refused(
        bridge(&[&["in", "--listen", "tcp/0.0.0.0:0"], &tls[..]].concat()),
        "the endpoint tcp/0.0.0.0:0: with TLS configured every link is QUIC",
    );
    refused(
        bridge(&["in", "--connect", "quic/127.0.0.1:1", "--tls-ca", tls[1]]),
        "--tls-cert",
    );
    refused(
        bridge(&[
            "in",
            "--connect",
            "quic/127.0.0.1:1",
            "--tls-ca",
            tls[5],
            "--tls-cert",
            tls[3],
            "--tls-key",
            tls[5],
        ]),
        &format!("--tls-ca {}: no PEM CERTIFICATE in it", tls[5]),
    );
    let quoted = |p: &Path| serde_json::to_string(p.to_str().unwrap()).unwrap();
    for (body, what) in [
        (
            r#"{connect: {endpoints: ["tcp/127.0.0.1:1"]}, transport: {auth: {pubkey: {public_key_file: "k.pem"}}}}"#.to_string(),
            "transport/auth/pubkey/public_key_file".to_string(),
        ),
        (
            r#"{listen: {endpoints: ["quic/127.0.0.1:0"]}}"#.to_string(),
            "the endpoint quic/127.0.0.1:0".to_string(),
        ),
        (
            r#"{listen: {endpoints: ["quic/127.0.0.1:0"]}}"#.to_string(),
            "the endpoint quic/127.0.0.1:0: listening on QUIC needs".to_string(),
        ),
        // Zenoh's TLS-over-TCP link is unsound in 1.10 and left out.
        (
            r#"{listen: {endpoints: ["tls/127.0.0.1:0"]}}"#.to_string(),
            "eclipse-zenoh/zenoh#2557".to_string(),
        ),
        (
            format!(
                r#"{{connect: {{endpoints: ["tcp/127.0.0.1:1"]}}, transport: {{link: {{tls: {{root_ca_certificate: {}}}}}}}}}"#,
                quoted(&ca)
            ),
            "transport/link/tls/root_ca_certificate: TLS is configured but no endpoint is QUIC"
                .to_string(),
        ),
        // TLS that shows a certificate but asks none of its peers: encrypted, not
        // authenticated, so not beyond loopback.
        (
            format!(
                r#"{{listen: {{endpoints: ["quic/0.0.0.0:0"]}}, transport: {{link: {{tls: {{listen_certificate: {}, listen_private_key: {}}}}}}}}}"#,
                quoted(&cert),
                quoted(&key)
            ),
            "over QUIC (TLS) but without authenticating its peers".to_string(),
        ),
    ] {
        let config = dir.join("zenoh.json5");
        std::fs::write(&config, &body).unwrap();
        refused(
            bridge(&["in", "--zenoh-config", config.to_str().unwrap()]),
            &what,
        );
    }
    let view = Command::new(bin("gcnloc"))
        .args(["view", "--namespace", ns.as_str(), "--listen", "0.0.0.0:0"])
        .output()
        .unwrap();
    refused(view, "--insecure");
    assert_no_shm_left(&ns);
}

/// Waits for `child` and returns its exit code and its peak resident memory (the kernel's
/// `ru_maxrss`, which wait4 reports for exactly this child), in bytes.
fn wait_with_peak_memory(child: std::process::Child) -> (Option<i32>, u64) {
    let (mut status, mut usage) = (0i32, unsafe { std::mem::zeroed::<libc::rusage>() });
    // SAFETY: the child is ours and not yet waited for; status and usage are valid for writes.
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as i32, "wait4");
    std::mem::forget(child);
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    (code, usage.ru_maxrss as u64 * 1024)
}

/// Issue 29, point 6: replay streams a recording. A recording of 150 camera-sized frames
/// (1080×800, 389 MB, written by the `mcap` package in the schema and header layout of a
/// recording gcnloc made: tests/python/grow_mcap.py) replays to a canny service, every frame
/// delivered, in less than a quarter of the file's size of memory (a replay that read the file
/// whole, as before, needs more than the file).
#[test]
fn a_recording_four_times_the_memory_budget_replays_within_it() {
    const FRAMES: u64 = 150;
    const BUDGET: u64 = 80 << 20;
    let dir = temp_dir("big-replay");
    let ns = unique_namespace("bigrep");
    let (small, big) = (dir.join("small.mcap"), dir.join("big.mcap"));
    run_pipeline(
        &dir,
        &canny_pipeline(&ns, 3),
        &["--record", small.to_str().unwrap()],
    );
    let grow = Command::new(venv_python())
        .arg(repo().join("tests/python/grow_mcap.py"))
        .args([&small, &big])
        .args([FRAMES.to_string(), "1080".into(), "800".into()])
        .output()
        .unwrap();
    assert!(grow.status.success(), "{}", text(&grow.stderr));
    let size = std::fs::metadata(&big).unwrap().len();
    assert!(size > 4 * BUDGET, "{size} bytes");
    let watch = StatsWatch::open(&ns);
    let canny = Proc::spawn(Command::new(bin("gcnloc-canny")).args(["--namespace", ns.as_str()]));
    watch.wait_for("canny", Duration::from_secs(30), |m| {
        m.service_name() == "canny"
    });
    let replay = Command::new(bin("gcnloc"))
        .args(["replay", "--namespace", ns.as_str()])
        .arg(&big)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let (code, peak) = wait_with_peak_memory(replay);
    assert_eq!(code, Some(0));
    watch.wait_for("canny's last frame", Duration::from_secs(30), |m| {
        m.service_name() == "canny" && m.processed == FRAMES
    });
    let out = canny.terminate(Duration::from_secs(30));
    assert!(out.status.success(), "{}", text(&out.stderr));
    drop(watch);
    assert!(
        peak < BUDGET,
        "replay's peak memory {peak} bytes, budget {BUDGET}"
    );
    std::fs::remove_file(&big).unwrap();
    assert_no_shm_left(&ns);
}
