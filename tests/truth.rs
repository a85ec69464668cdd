//! Issue 39: nothing from outside or over time makes a number lie. Strangers' frames sent by
//! a publisher that is gone before they are read, a far-future frame id from a declared
//! writer, a looping source, observers that join a run, a bridge whose peer goes, bad
//! credentials, the files left in /dev/shm and a killed recorder's file — each with real
//! processes, the official iceoryx2 Python binding as the stranger and the registry's `mcap`
//! package as the reader.

use gcnloc_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// Runs tests/python/`script` in the suite's venv with `args`; its stdout as JSON when it
/// printed any.
fn python(script: &str, args: &[&str]) -> Value {
    let out = output_of(
        Command::new(venv_python())
            .arg(repo().join("tests/python").join(script))
            .args(args),
    );
    assert!(out.status.success(), "{script}: {}", text(&out.stderr));
    if out.stdout.is_empty() {
        return Value::Null;
    }
    parse_json(script, &out.stdout)
}

/// `dir/p.toml`: the live run's teacher, graph and student beside canny and a source of
/// `source_args`.
fn localizer_file(
    dir: &Path,
    ns: &gcnloc_contract::topics::Namespace,
    source_args: &[&str],
) -> PathBuf {
    let p = dir.join("p.toml");
    write_text(&p, localizer(ns, source_args));
    p
}

/// The live run's teacher, graph and student beside canny and a source of `source_args`.
fn localizer(ns: &gcnloc_contract::topics::Namespace, source_args: &[&str]) -> String {
    let args: Vec<String> = source_args.iter().map(|a| format!("{a:?}")).collect();
    format!(
        "namespace = {:?}\n{}[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [{}]\n",
        ns.as_str(),
        live_run().services,
        args.join(", ")
    )
}

/// (last frame id, class) of every localization a recording holds.
fn answers(read: &Value) -> Vec<(u64, u64)> {
    array(read, "localizations")
        .iter()
        .map(|l| (u64_of(l, 0), u64_of(l, 1)))
        .collect()
}

fn topic_row<'a>(s: &'a Value, name: &str) -> &'a Value {
    summary_row(s, "topics", "topic", name)
}

/// Point 1: a stranger on the official binding makes a publisher, sends 2 frames with ids
/// near 10⁹ and deletes the publisher before any reader woke, 3 times, during a run. Every
/// frame a reader got is refused and counted (its publisher is gone: its process cannot be
/// checked), nothing reaches canny, the teacher or the student, and the run's localizations
/// are a clean run's.
#[test]
fn frames_of_a_publisher_gone_before_they_are_read_are_refused_and_counted() {
    let live = live_run();
    let ns = unique_namespace("xgone");
    let dir = temp_dir("xgone");
    let p = localizer_file(
        &dir,
        &ns,
        &[
            "--dataset",
            &live.winter,
            "--map",
            &live.summer,
            "--rate",
            "10",
            "--backpressure",
            "block",
        ],
    );
    let rec = dir.join("run.mcap");
    let watch = StatsWatch::open(&ns);
    let launcher = launch(&p, &["--record", rec.to_str().unwrap()]);
    watch.wait_for("canny to process 5 frames", Duration::from_secs(60), |m| {
        m.service_name() == "canny" && m.processed >= 5
    });
    let sent = python("stranger.py", &[ns.as_str(), "3", "2", "64", "32"]);
    drop(watch);
    let out = launcher.finish(Duration::from_secs(120));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let delivered: u64 = sent
        .as_array()
        .unwrap_or_else(|| panic!("stranger.py printed {sent}"))
        .iter()
        .map(|s| u64_of(s, "readers"))
        .sum();
    assert!(
        delivered > 0,
        "the stranger's samples reached no reader: {sent}"
    );
    let s = launch_summary(&p);
    // Every reader of frame/rgb refused and counted what it got of the stranger's, and said
    // so (a reader takes a sample only while it can map its writer's memory: iceoryx2 loses
    // one whose writer went first, so not every reader gets all six, or any).
    let mut refused = 0;
    for reader in ["canny", "teacher", "record"] {
        let skipped = u64_of(summary_row(&s, "services", "service", reader), "skipped");
        assert!(skipped <= 6, "{reader} skipped {skipped}: {s}");
        if skipped > 0 {
            assert!(
                all.contains(&format!("[{reader}#0] refusing frames on frame/rgb from")),
                "{reader}: {all}"
            );
        }
        refused += skipped;
    }
    eprintln!("the stranger's frames refused by canny, the teacher and the recorder: {refused}");
    for name in ["frame/rgb", "frame/canny", "localization"] {
        let t = topic_row(&s, name);
        assert_eq!(u64_of(t, "lost"), 0, "{name}: {t}");
        assert_eq!(u64_of(t, "duplicates"), 0, "{name}: {t}");
    }
    assert_eq!(u64_of(topic_row(&s, "frame/rgb"), "expected"), 60, "{s}");
    let read = read_mcap(&rec);
    assert_eq!(answers(&read), answers(&live.read));
    assert_no_shm_left(&ns);
}

/// Point 2: a recording with one frame/rgb message of a far-future id (10⁹, inserted after
/// frame 30 by the `mcap` package) replays into the teacher, graph and student: that message
/// is skipped, named and counted, and the run is the live run's, localization for
/// localization, with the frames expected what they were (not 10⁹).
#[test]
fn a_far_future_frame_id_in_a_replayed_recording_is_skipped_and_counted() {
    let live = live_run();
    let dir = temp_dir("xfar");
    let ns = unique_namespace("xfar");
    let bad = dir.join("bad.mcap");
    python(
        "bad_id_mcap.py",
        &[
            live.recording.to_str().unwrap(),
            bad.to_str().unwrap(),
            "30",
            "1000000000",
        ],
    );
    let again = dir.join("again.mcap");
    let (s, err) = run_pipeline(
        &dir,
        &live.replaying(&ns, &bad),
        &["--record", again.to_str().unwrap()],
    );
    assert!(
        err.contains("skipping a frame/rgb message: frame 1000000000: 999999970 frames ahead"),
        "{err}"
    );
    assert_eq!(
        u64_of(summary_row(&s, "services", "service", "replay"), "skipped"),
        1,
        "{s}"
    );
    let rgb = topic_row(&s, "frame/rgb");
    assert_eq!(
        (
            u64_of(rgb, "expected"),
            u64_of(rgb, "received"),
            u64_of(rgb, "lost")
        ),
        (60, 60, 0),
        "{s}"
    );
    assert_eq!(s["outcome"], "exact", "{s}");
    assert_eq!(answers(&read_mcap(&again)), answers(&live.read));
    assert_no_shm_left(&ns);
}

/// Point 3: a looping source (the live run's 60 frames, `--loop`) localizes on every pass:
/// three passes give three times one pass's localizations, of the same frames (by their
/// place in the pass) and the same classes. The launcher's table expects what the graph rule
/// makes of every pass, so a run stopped after them has lost nothing it expected.
#[test]
fn a_looping_source_localizes_on_every_pass() {
    let live = live_run();
    let one_pass = answers(&live.read);
    let ns = unique_namespace("xloop");
    let dir = temp_dir("xloop");
    let p = localizer_file(
        &dir,
        &ns,
        &["--dataset", &live.winter, "--map", &live.summer, "--loop"],
    );
    let rec = dir.join("run.mcap");
    let watch = StatsWatch::open(&ns);
    let launcher = launch(&p, &["--record", rec.to_str().unwrap()]);
    let want = 3 * one_pass.len() as u64;
    watch.wait_for(
        &format!("the student to answer {want} graphs"),
        Duration::from_secs(150),
        |m| m.service_name() == "gcn" && m.published >= want,
    );
    drop(watch);
    let out = launcher.terminate(Duration::from_secs(60));
    let all = out_text(&out);
    let read = read_mcap(&rec);
    let mut passes = vec![Vec::new(); 3];
    for (id, class) in answers(&read) {
        if let Some(pass) = passes.get_mut((id / 60) as usize) {
            pass.push((id % 60, class));
        }
    }
    for (n, pass) in passes.iter().enumerate() {
        assert_eq!(pass, &one_pass, "pass {n}: {all}");
    }
    let s = launch_summary(&p);
    let graphs = topic_row(&s, "graph");
    assert!(u64_of(graphs, "expected") >= want, "{s}");
    assert!(all.contains("new passes (odometry went back)"), "{all}");
    assert_no_shm_left(&ns);
}

/// Point 4: a viewer and a recorder that join a paced run (`--rate 20`, the source lossy)
/// 5 s in cost it nothing: the run is exact, exit 0; the recorder has every frame/rgb from
/// the first it took to the run's end, none missing between, and frame/canny from its own
/// join (a frame or two later at most) on.
#[test]
fn a_viewer_and_a_recorder_joining_a_paced_run_cost_it_nothing() {
    let ns = unique_namespace("xjoin");
    let dir = temp_dir("xjoin");
    let p = dir.join("p.toml");
    canny_on_summer(&p, &ns, &["--rate", "20", "--end", "200"]);
    let watch = StatsWatch::open(&ns);
    let launcher = launch(&p, &[]);
    watch.wait_for("5 s of frames", Duration::from_secs(60), |m| {
        m.service_name() == "canny" && m.processed >= 100
    });
    let view = Proc::spawn(Command::new(bin("gcnloc")).args([
        "view",
        "--namespace",
        ns.as_str(),
        "--listen",
        &format!("127.0.0.1:{}", free_tcp_port()),
    ]));
    let rec = dir.join("late.mcap");
    let recorder = Proc::spawn(
        Command::new(bin("gcnloc"))
            .args(["record", "--namespace", ns.as_str(), "--out"])
            .arg(&rec),
    );
    drop(watch);
    let out = launcher.finish(Duration::from_secs(60));
    let all = out_text(&out);
    let (view, recorder) = (
        view.terminate(Duration::from_secs(30)),
        recorder.terminate(Duration::from_secs(30)),
    );
    assert_eq!(out.status.code(), Some(0), "{all}\n{}", out_text(&view));
    let s = launch_summary(&p);
    for name in ["frame/rgb", "frame/canny"] {
        let t = topic_row(&s, name);
        assert_eq!(
            (u64_of(t, "received"), u64_of(t, "lost")),
            (200, 0),
            "{name}: {t}"
        );
    }
    assert!(recorder.status.success(), "{}", out_text(&recorder));
    let read = read_mcap(&rec);
    let ids: Vec<u64> = array(&read, "rgb_headers")
        .iter()
        .map(|h| u64_of(h, 0))
        .collect();
    let first = *ids
        .first()
        .unwrap_or_else(|| panic!("nothing recorded: {read}"));
    assert!(first >= 100, "joined at {first}");
    assert_eq!(
        ids,
        (first..200).collect::<Vec<_>>(),
        "{}",
        out_text(&recorder)
    );
    // frame/canny from its own join on: its subscriber is made a moment after frame/rgb's
    // (one after the other), so it may begin a frame or two later, never with a gap after.
    let canny = u64_of(&read["counts"], "frame/canny");
    let rgb = ids.len() as u64;
    assert!(canny <= rgb && canny + 2 >= rgb, "{canny} of {rgb}: {read}");
    assert_no_shm_left(&ns);
}

/// Point 6: bad credentials are refused at start on both ends of a link: a key that is not
/// the certificate's, a certificate of another authority and an expired certificate make
/// `gcnloc-bridge in` (which used to retry in silence) and `gcnloc-bridge out` exit 2 naming
/// the file and saying what is wrong with it, before any link is tried.
#[test]
fn a_bridge_with_bad_credentials_is_refused_at_start_naming_the_file() {
    let dir = temp_dir("xcreds");
    let certs = make_certs(&dir.join("certs"), &["host-a", "host-b"]);
    let other = make_certs(&dir.join("other"), &["host-b"]);
    // Signed by the right authority, valid for no time at all: expired a second later.
    let expired = certs.join("expired.pem");
    let csr = certs.join("expired.csr");
    let ext = certs.join("expired.ext");
    write_text(
        &ext,
        "basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=DNS:localhost,IP:127.0.0.1\n",
    );
    let openssl = |args: &[&std::ffi::OsStr]| {
        let out = output_of(Command::new("openssl").args(args));
        assert!(
            out.status.success(),
            "openssl {args:?}: {}",
            text(&out.stderr)
        );
    };
    let p = |path: &Path| path.as_os_str().to_owned();
    openssl(&[
        "req".as_ref(),
        "-new".as_ref(),
        "-key".as_ref(),
        &p(&certs.join("host-b.key")),
        "-subj".as_ref(),
        "/CN=host-b".as_ref(),
        "-out".as_ref(),
        &p(&csr),
    ]);
    openssl(&[
        "x509".as_ref(),
        "-req".as_ref(),
        "-in".as_ref(),
        &p(&csr),
        "-CA".as_ref(),
        &p(&certs.join("ca.pem")),
        "-CAkey".as_ref(),
        &p(&certs.join("ca.key")),
        "-CAcreateserial".as_ref(),
        "-days".as_ref(),
        "0".as_ref(),
        "-sha256".as_ref(),
        "-extfile".as_ref(),
        &p(&ext),
        "-out".as_ref(),
        &p(&expired),
    ]);
    std::thread::sleep(Duration::from_millis(1100));
    let ca = certs.join("ca.pem");
    let cases = [
        (
            certs.join("host-b.pem"),
            certs.join("host-a.key"),
            "--tls-key",
            "host-a.key: not the key of the certificate",
        ),
        (
            other.join("host-b.pem"),
            other.join("host-b.key"),
            "--tls-cert",
            "not signed by the authority --tls-ca",
        ),
        (
            expired.clone(),
            certs.join("host-b.key"),
            "--tls-cert",
            "expired.pem: expired",
        ),
    ];
    let port = free_tcp_port().to_string();
    let endpoint = format!("quic/127.0.0.1:{port}");
    for side in ["in", "out"] {
        let ns = unique_namespace("xcreds");
        for (cert, key, option, why) in &cases {
            let (way, topics): (&str, &[&str]) = match side {
                "in" => ("--connect", &[]),
                _ => ("--listen", &["--topics", "frame/rgb"]),
            };
            let started = std::time::Instant::now();
            let out = Proc::spawn(
                Command::new(bin("gcnloc-bridge"))
                    .args([side, "--namespace", ns.as_str(), way, &endpoint])
                    .args(topics)
                    .arg("--tls-ca")
                    .arg(&ca)
                    .arg("--tls-cert")
                    .arg(cert)
                    .arg("--tls-key")
                    .arg(key),
            )
            .finish(Duration::from_secs(20));
            let said = out_text(&out);
            eprintln!(
                "bridge {side}, {why}: exit {:?} after {:.2} s",
                out.status.code(),
                started.elapsed().as_secs_f64()
            );
            assert_eq!(out.status.code(), Some(2), "{side}, {why}: {said}");
            assert!(
                said.contains(option) && said.contains(why),
                "{side}: {said}"
            );
        }
        assert_no_shm_left(&ns);
    }
}

/// The modes of the namespace's files in /dev/shm, as `stat` prints them.
fn shm_modes(ns: &gcnloc_contract::topics::Namespace) -> Vec<(String, String)> {
    let files = shm_files(ns);
    if files.is_empty() {
        return Vec::new();
    }
    let out = output_of(
        Command::new("stat")
            .args(["-c", "%a %n"])
            .args(files.iter().map(|f| format!("/dev/shm/{f}"))),
    );
    text(&out.stdout)
        .lines()
        .filter_map(|l| l.split_once(' '))
        .map(|(mode, name)| (mode.to_string(), name.to_string()))
        .collect()
}

/// Starts a paced canny pipeline of `ns` in a process group of its own, and waits until
/// canny has processed 20 frames.
fn paced_run_in_its_own_group(ns: &gcnloc_contract::topics::Namespace, p: &Path) -> Proc {
    use std::os::unix::process::CommandExt as _;
    canny_on_summer(p, ns, &["--rate", "20", "--end", "400"]);
    let watch = StatsWatch::open(ns);
    let launcher = Proc::spawn(
        Command::new(bin("gcnloc"))
            .arg("run")
            .arg(p)
            .process_group(0),
    );
    watch.wait_for("canny's 20th frame", Duration::from_secs(60), |m| {
        m.service_name() == "canny" && m.processed >= 20
    });
    launcher
}

/// Point 7: every file a pipeline makes in /dev/shm is its user's only (0600, iceoryx2's
/// world-writable management file included) while it runs; a launcher SIGKILLed with its
/// whole process group leaves its files, which `gcnloc run --clean NAMESPACE` removes (and
/// refuses to while the pipeline is alive), and so does the next run of the namespace.
#[test]
fn shared_memory_files_are_the_users_only_and_none_outlives_a_killed_pipeline() {
    let ns = unique_namespace("xshm");
    let dir = temp_dir("xshm");
    let p = dir.join("p.toml");
    let clean = || output_of(Command::new(bin("gcnloc")).args(["run", "--clean", ns.as_str()]));
    for next in ["--clean", "the next run"] {
        let launcher = paced_run_in_its_own_group(&ns, &p);
        let modes = shm_modes(&ns);
        assert!(
            modes.iter().any(|(_, f)| f.ends_with(".global_mgmt")),
            "{modes:?}"
        );
        let open: Vec<_> = modes.iter().filter(|(m, _)| m != "600").collect();
        assert!(open.is_empty(), "not 0600: {open:?}");
        let refused = clean();
        assert_eq!(refused.status.code(), Some(2), "{}", text(&refused.stderr));
        assert!(
            text(&refused.stderr).contains("is in use by"),
            "{}",
            text(&refused.stderr)
        );
        // SAFETY: kill(2) of the test's own launcher's process group.
        assert_eq!(
            unsafe { libc::kill(-(launcher.pid() as libc::pid_t), libc::SIGKILL) },
            0
        );
        let _ = launcher.finish(Duration::from_secs(30));
        std::thread::sleep(Duration::from_millis(500));
        assert!(
            !shm_files(&ns).is_empty(),
            "a killed pipeline left nothing to clean"
        );
        if next == "--clean" {
            let out = clean();
            assert!(out.status.success(), "{}", text(&out.stderr));
            assert!(text(&out.stderr).contains("left by killed processes removed"));
        } else {
            canny_on_summer(&p, &ns, &["--end", "20"]);
            let (s, _) = run_pipeline(&dir, &read_text(&p), &[]);
            assert_eq!(s["outcome"], "exact", "{s}");
        }
        assert_eq!(
            shm_modes(&ns),
            Vec::<(String, String)>::new(),
            "after {next}"
        );
    }
}

/// Point 3: a graph service that stays up and reports but makes nothing of the frames that
/// flow (here every vector is refused: it is told the vectors have 1000 values) is a loss in
/// the table, not an exact run: the graphs the rule expects of the frames and their
/// localizations are missing, and the run is degraded (exit 3).
#[test]
fn a_graph_service_that_stops_producing_while_frames_flow_is_a_loss() {
    let live = live_run();
    let ns = unique_namespace("xnograph");
    let dir = temp_dir("xnograph");
    let toml = localizer(&ns, &["--dataset", &live.winter, "--map", &live.summer])
        .split("[[service]]")
        .map(|entry| match entry.starts_with("\nname = \"graph\"") {
            true => "\nname = \"graph\"\nargs = [\"--attributes\", \"rgb,canny\", \"--dim\", \"1000\"]\n",
            false => entry,
        })
        .collect::<Vec<_>>()
        .join("[[service]]");
    let p = dir.join("p.toml");
    write_text(&p, &toml);
    let out = launch(&p, &[]).finish(Duration::from_secs(120));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(3), "{toml}\n{all}");
    let s = launch_summary(&p);
    let (graphs, answers) = (topic_row(&s, "graph"), topic_row(&s, "localization"));
    let one_pass = array(&live.read, "localizations").len() as u64;
    for t in [graphs, answers] {
        assert_eq!(
            (
                u64_of(t, "expected"),
                u64_of(t, "received"),
                u64_of(t, "lost")
            ),
            (one_pass, 0, one_pass),
            "{s}"
        );
    }
    assert_no_shm_left(&ns);
}
