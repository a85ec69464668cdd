//! `gcnloc run` with real processes: a killed service is restarted and its losses reported,
//! two namespaces stay apart, and bad input gives messages that name the file.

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
fn canny_pipeline(ns: &gcnloc_shared::topics::Namespace, frames: usize) -> String {
    format!(
        "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--end\", \"{frames}\"]\n",
        ns.as_str(),
        format!("nordland:{}", nordland("winter").display())
    )
}

/// What the registry's `mcap` package reads in an MCAP file (tests/python/read_mcap.py, in
/// the environment scripts/setup.sh makes).
fn read_mcap(file: &Path) -> Value {
    let python = venv_python();
    let read = Command::new(&python)
        .arg(repo().join("tests/python/read_mcap.py"))
        .arg(file)
        .output()
        .unwrap();
    assert!(read.status.success(), "{}", text(&read.stderr));
    serde_json::from_slice(&read.stdout).unwrap()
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
    let raw = &got["schemas"]["foxglove.RawImage"];
    assert_eq!(
        (raw["encoding"].as_str(), raw["title"].as_str()),
        (Some("jsonschema"), Some("foxglove.RawImage"))
    );
    assert_no_shm_left(&ns);
}

/// A recorder on its own, beside a pipeline.
fn recorder(ns: &gcnloc_shared::topics::Namespace, out: &Path) -> Proc {
    Proc::spawn(
        Command::new(bin("gcnloc"))
            .args(["record", "--namespace", ns.as_str(), "--out"])
            .arg(out),
    )
}

fn paced_canny_pipeline(ns: &gcnloc_shared::topics::Namespace, frames: usize) -> String {
    canny_pipeline(ns, frames).replace(
        "\"--end\"",
        "\"--rate\", \"10\", \"--end\"",
    )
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
        text(&replay.stderr).contains("a recorder that was killed"),
        "{}",
        text(&replay.stderr)
    );
    let fixed = dir.join("fixed.mcap");
    let out = Command::new(bin("gcnloc"))
        .args(["record", "--recover"])
        .arg(&file)
        .arg("--out")
        .arg(&fixed)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let got = read_mcap(&fixed);
    let (rgb, canny) = (
        got["counts"]["frame/rgb"].as_u64().unwrap_or(0),
        got["counts"]["frame/canny"].as_u64().unwrap_or(0),
    );
    // 3.5 s at 10 frames/s, less at most the last second and the start: at least 15 frames.
    assert!(rgb >= 15 && rgb <= 40, "{got}");
    assert!(canny > 0, "{got}");
    assert!(
        text(&out.stderr).contains(&format!("recovered {} messages", rgb + canny)),
        "{}",
        text(&out.stderr)
    );
    // A second recorder with the same --out: a new file beside it, the first untouched.
    let second = Command::new(bin("gcnloc"))
        .args(["record", "--namespace", ns.as_str(), "--seconds", "0.3", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(second.status.success(), "{}", text(&second.stderr));
    assert!(text(&second.stderr).contains("run.1.mcap"), "{}", text(&second.stderr));
    assert!(dir.join("run.1.mcap").is_file());
    assert_eq!(std::fs::read(&file).unwrap(), kept, "run.mcap was changed");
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
    let limit: u64 = 64 * 1024;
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
    assert!(why.contains(&format!("no space left on {}", file.display())), "{v}");
    assert!(
        array(&v, "degraded")
            .iter()
            .any(|d| d.as_str().unwrap_or("").contains("small-disk-recorder#0 gave up")),
        "{v}"
    );
    assert!(std::fs::metadata(&file).unwrap().len() <= limit);
    for topic in ["frame/rgb", "frame/canny"] {
        assert_eq!(summary_row(&v, "topics", "topic", topic)["received"], 200, "{v}");
    }
    assert_no_shm_left(&ns);
}

/// A one-host run the replay and bridge tests compare with: a map of the first 60 bundled
/// summer frames (rgb, canny) with its student, and a recording of a live run of the first 60
/// winter frames (source, canny, teacher, graph, student). Made once per test binary.
struct LiveRun {
    summer: String,
    winter: String,
    /// The teacher, graph and student entries of a pipeline file.
    services: String,
    summary: Value,
    recording: PathBuf,
    read: Value,
}

fn live_run() -> &'static LiveRun {
    static RUN: std::sync::OnceLock<LiveRun> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let dir = temp_dir("live");
        let (summer, winter) = (first_60("summer", "live"), first_60("winter", "live"));
        let (s, w) = (
            format!("nordland:{}", summer.display()),
            format!("nordland:{}", winter.display()),
        );
        let map = dir.join("m.gcnloc");
        let m = map.to_str().unwrap();
        gcnloc(&["build-map", &s, "--attributes", "rgb,canny", "--out", m]);
        gcnloc(&["train", &s, "--map", m, "--no-cache"]);
        let ns = unique_namespace("live");
        let services = format!(
            "[[service]]\nname = \"teacher\"\nargs = [\"--map\", {m:?}]\n[[service]]\nname = \"graph\"\nargs = [\"--map\", {m:?}]\n[[service]]\nname = \"gcn\"\nargs = [\"--map\", {m:?}]\n"
        );
        let recording = dir.join("live.mcap");
        let (summary, _) = run_pipeline(
            &dir,
            &format!(
                "namespace = {:?}\n{services}[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {w:?}, \"--map\", {s:?}]\n",
                ns.as_str()
            ),
            &["--record", recording.to_str().unwrap()],
        );
        assert_eq!(summary["outcome"], "exact", "{summary}");
        let read = read_mcap(&recording);
        let answers = read["localizations"].as_array().unwrap();
        assert!(!answers.is_empty(), "{read}");
        assert_eq!(
            summary_row(&summary, "topics", "topic", "localization")["received"],
            answers.len(),
            "{summary}"
        );
        assert_no_shm_left(&ns);
        LiveRun {
            summer: s,
            winter: w,
            services,
            summary,
            recording,
            read,
        }
    })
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
        &format!(
            "namespace = {:?}\n{}[[service]]\nname = \"replay\"\nargs = [{:?}, \"--topics\", \"frame/rgb,frame/canny\"]\n",
            ns.as_str(),
            live.services,
            live.recording.to_str().unwrap()
        ),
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

/// Issue 18, point 4: two hosts, here two launchers over loopback TCP. Host A (source, canny,
/// bridge out) sends frame/rgb and frame/canny over Zenoh to host B (bridge in, teacher,
/// graph, student). Both runs are exact; host B receives every frame with its header as the
/// source made it (id, dataset index, class, position), its teacher scores what the one-host
/// run's teacher scored, and its student gives the one-host run's localizations.
#[test]
fn two_hosts_over_a_zenoh_bridge_localize_as_one() {
    let live = live_run();
    let dir = temp_dir("bridge");
    let port = free_tcp_port();
    let (na, nb) = (unique_namespace("hosta"), unique_namespace("hostb"));
    let (dir_a, dir_b) = (dir.join("a"), dir.join("b"));
    for d in [&dir_a, &dir_b] {
        std::fs::create_dir_all(d).unwrap();
    }
    let host_a = format!(
        "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"bridge-out\"\nargs = [\"--listen\", \"tcp/127.0.0.1:{port}\", \"--topics\", \"frame/rgb,frame/canny\"]\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}]\n",
        na.as_str(),
        live.winter,
        live.summer
    );
    let host_b = format!(
        "namespace = {:?}\n{}[[service]]\nname = \"bridge-in\"\nargs = [\"--connect\", \"tcp/127.0.0.1:{port}\"]\n",
        nb.as_str(),
        live.services
    );
    let far = dir.join("b.mcap");
    let far_arg = far.to_str().unwrap().to_string();
    // Host B first, as a user would start it; either order works (the bridge out waits).
    let b = std::thread::spawn(move || run_pipeline(&dir_b, &host_b, &["--record", &far_arg]));
    let (va, err_a) = run_pipeline(&dir_a, &host_a, &[]);
    let (vb, err_b) = b.join().unwrap();
    for (v, err) in [(&va, &err_a), (&vb, &err_b)] {
        assert_eq!(v["outcome"], "exact", "{v}\n{err}");
    }
    assert!(err_a.contains("120 messages sent, all arrived"), "{err_a}");
    for topic in ["frame/rgb", "frame/canny"] {
        let row = summary_row(&vb, "topics", "topic", topic);
        assert_eq!(
            (&row["expected"], &row["received"], &row["lost"]),
            (&60.into(), &60.into(), &0.into()),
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
    assert_no_shm_left(&na);
    assert_no_shm_left(&nb);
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

/// Issue 28, points 1 and 2: nothing listens unasked, and nothing asked for is ignored. A
/// bridge or viewer told to listen beyond this host without `--insecure`, a bridge given no
/// link at all, and a Zenoh configuration asking for what this build cannot apply
/// (user/password, TLS) are refused with exit 2, saying why and what to do.
#[test]
fn listeners_beyond_the_host_and_settings_the_build_cannot_apply_are_refused() {
    let ns = unique_namespace("insecure");
    let dir = temp_dir("insecure");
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
    for (body, what) in [
        (
            r#"{connect: {endpoints: ["tcp/127.0.0.1:1"]}, transport: {auth: {usrpwd: {user: "robot", password: "secret"}}}}"#,
            "transport/auth/usrpwd/user",
        ),
        (
            r#"{listen: {endpoints: ["tls/127.0.0.1:0"]}}"#,
            "the endpoint tls/127.0.0.1:0",
        ),
        (
            r#"{connect: {endpoints: ["tcp/127.0.0.1:1"]}, transport: {link: {tls: {root_ca_certificate: "ca.pem"}}}}"#,
            "transport/link/tls/root_ca_certificate",
        ),
    ] {
        let config = dir.join("zenoh.json5");
        std::fs::write(&config, body).unwrap();
        refused(
            bridge(&["in", "--zenoh-config", config.to_str().unwrap()]),
            what,
        );
    }
    let view = Command::new(bin("gcnloc"))
        .args(["view", "--namespace", ns.as_str(), "--listen", "0.0.0.0:0"])
        .output()
        .unwrap();
    refused(view, "--insecure");
    assert_no_shm_left(&ns);
}
