//! `gcnloc run` under faults, with real processes and real signals: every number the launcher
//! prints stays true through kill -9 of any service, a stalled service, two runs in one
//! namespace, bad pipeline files and bad input, and its exit code says how the run ended
//! (README: 0 exact, 1 failure, 2 bad input, 3 degraded, 130/143 signals). One test per case
//! of issue 12.

use gcnloc_contract::messages::{FrameHeader, ServiceState, StatsMessage};
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// One `[[service]]` entry: name, args, instances.
type Entry<'a> = (&'a str, Vec<String>, u32);

/// A pipeline file in `dir` from its entries.
fn pipeline(dir: &Path, ns: &Namespace, services: &[Entry]) -> PathBuf {
    let mut text = format!("namespace = {:?}\n", ns.as_str());
    for (name, args, instances) in services {
        let args: Vec<String> = args.iter().map(|a| format!("{a:?}")).collect();
        text.push_str(&format!(
            "\n[[service]]\nname = {name:?}\ninstances = {instances}\nargs = [{}]\n",
            args.join(", ")
        ));
    }
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

/// Source arguments: the bundled summer frames, `end` of them, at `rate` frames/s.
fn source(end: usize, rate: u32, backpressure: &str) -> Vec<String> {
    strings(&[
        "--dataset",
        &format!("nordland:{}", nordland("summer").display()),
        "--rate",
        &rate.to_string(),
        "--backpressure",
        backpressure,
        "--end",
        &end.to_string(),
    ])
}

fn row<'a>(s: &'a Value, list: &str, key: &str, name: &str) -> &'a Value {
    s[list]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r[key] == name)
        .unwrap_or_else(|| panic!("no {name} in {s}"))
}

fn topic<'a>(s: &'a Value, name: &str) -> &'a Value {
    row(s, "topics", "topic", name)
}

fn service<'a>(s: &'a Value, name: &str) -> &'a Value {
    row(s, "services", "service", name)
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a process of this test's own pipeline.
    assert_eq!(
        unsafe { libc::kill(pid as libc::pid_t, sig) },
        0,
        "kill {pid}"
    );
}

/// A canny + source pipeline (`tag` names its namespace and folder) started under the
/// launcher with `extra` options, once `who` has processed `at_least` frames: the namespace,
/// the pipeline file, the launcher, the stats watch and `who`'s report then.
fn canny_pipeline_running(
    tag: &str,
    source_args: Vec<String>,
    extra: &[&str],
    who: &str,
    at_least: u64,
) -> (Namespace, PathBuf, Proc, StatsWatch, StatsMessage) {
    let ns = unique_namespace(tag);
    let dir = temp_dir(tag);
    let p = pipeline(
        &dir,
        &ns,
        &[("canny", vec![], 1), ("source", source_args, 1)],
    );
    let watch = StatsWatch::open(&ns);
    let launcher = launch(&p, extra);
    let report = watch.wait_for(
        &format!("{who} to process {at_least} frames"),
        Duration::from_secs(60),
        |m| m.service_name() == who && m.processed >= at_least,
    );
    (ns, p, launcher, watch, report)
}

/// Case 1 and 3: a source killed with SIGKILL is restarted and goes on after the last frame
/// the pipeline saw: no frame twice, every frame once, and the source's count is what was
/// sent (the killed process's part counted by the launcher, not its last report).
#[test]
fn a_killed_source_resumes_where_it_stopped_and_nothing_is_counted_twice() {
    let frames = 150;
    let (ns, p, launcher, watch, first) =
        canny_pipeline_running("fsrc", source(frames, 40, "block"), &[], "source", 40);
    signal(first.pid, libc::SIGKILL);
    watch.wait_for("a restarted source", Duration::from_secs(30), |m| {
        m.service_name() == "source" && m.pid != first.pid
    });
    drop(watch);
    let out = launcher.finish(Duration::from_secs(120));
    let all = out_text(&out);
    assert_eq!(
        out.status.code(),
        Some(3),
        "a restart makes the run degraded:\n{all}"
    );
    assert!(all.contains("resuming after dataset index"), "{all}");
    let s = launch_summary(&p);
    for name in ["frame/rgb", "frame/canny"] {
        let t = topic(&s, name);
        assert_eq!(u(&t["expected"]), frames as u64, "{name}: {t}");
        assert_eq!(
            u(&t["duplicates"]),
            0,
            "{name}: a frame replayed twice: {t}"
        );
        assert_eq!(
            u(&t["received"]) + u(&t["lost"]),
            frames as u64,
            "{name}: {t}"
        );
    }
    let src = service(&s, "source");
    assert_eq!(u(&src["restarts"]), 1, "{src}");
    assert_eq!(u(&src["counted_by_launcher"]), 1, "{src}");
    assert_eq!(
        u(&src["published"]),
        u(&topic(&s, "frame/rgb")["received"]),
        "the source's count is what arrived: {src}"
    );
    assert_no_shm_left(&ns);
}

/// No process of either host was called stalled for what the link did, and no transport
/// warning flooded the logs (iceoryx2's "Lost chunk" dumps of several KB each).
fn no_stalls_nor_floods(outs: &[&std::process::Output]) {
    for out in outs {
        let all = out_text(out);
        assert!(!all.contains("stalled"), "{all}");
        assert!(!all.contains("Lost chunk"), "{all}");
    }
}

/// How two hosts' bridges are linked in a test.
#[derive(Clone, Copy, PartialEq)]
enum Link {
    /// Loopback TCP, no TLS.
    Tcp,
    /// QUIC with mutual TLS, as the shipped pipelines/host-a.toml and host-b.toml link them
    /// (certificates of scripts/make-certs.sh).
    Quic,
}

/// Two pipelines over loopback, in folders of their own: host A (a bridge out of frame/rgb
/// and the source, `frames` of them at `rate` frames/s) and host B (canny and a bridge in),
/// linked by `link`. Returns the namespaces and pipeline files of A and B.
fn two_hosts(
    tag: &str,
    frames: usize,
    rate: u32,
    link: Link,
) -> (Namespace, Namespace, PathBuf, PathBuf) {
    let (na, nb) = (
        unique_namespace(&format!("{tag}a")),
        unique_namespace(&format!("{tag}b")),
    );
    let dir = temp_dir(tag);
    let (dir_a, dir_b) = (dir.join("a"), dir.join("b"));
    for d in [&dir_a, &dir_b] {
        std::fs::create_dir_all(d).unwrap();
    }
    let port = free_tcp_port();
    let (endpoint, tls_a, tls_b) = match link {
        Link::Tcp => (format!("tcp/127.0.0.1:{port}"), vec![], vec![]),
        Link::Quic => {
            let certs = make_certs(&dir.join("certs"), &["host-a", "host-b"]);
            let tls = |host: &str| {
                let file = |name: String| certs.join(name).to_str().unwrap().to_string();
                vec![
                    "--tls-ca".to_string(),
                    file("ca.pem".into()),
                    "--tls-cert".into(),
                    file(format!("{host}.pem")),
                    "--tls-key".into(),
                    file(format!("{host}.key")),
                ]
            };
            (
                format!("quic/127.0.0.1:{port}"),
                tls("host-a"),
                tls("host-b"),
            )
        }
    };
    let mut out_args = strings(&["--listen", &endpoint, "--topics", "frame/rgb"]);
    out_args.extend(tls_a);
    let mut in_args = strings(&["--connect", &endpoint]);
    in_args.extend(tls_b);
    let pa = pipeline(
        &dir_a,
        &na,
        &[
            ("bridge-out", out_args, 1),
            ("source", source(frames, rate, "block"), 1),
        ],
    );
    let pb = pipeline(
        &dir_b,
        &nb,
        &[("canny", vec![], 1), ("bridge-in", in_args, 1)],
    );
    (na, nb, pa, pb)
}

/// Issue 18, point 4, under a fault: host B's bridge in is killed with SIGKILL mid-run (two
/// launchers over loopback TCP). Host B's launcher restarts it; host A's bridge out finds the
/// far side gone, waits for it and goes on. Host B still counts against host A's source:
/// every frame is received or counted lost, none twice, and the run says degraded (exit 3);
/// host A's own run is exact.
#[test]
fn a_killed_bridge_in_is_restarted_and_host_b_still_counts_against_host_as_source() {
    killed_bridge_in("br", Link::Tcp);
}

/// Issue 39, point 5: the same over the shipped link, QUIC with mutual TLS (it hung both
/// hosts: host A's bridge out never noticed its peer went, its launcher killed its source
/// and canny as stalled every 10 s, and the restarted bridge in got nothing).
#[test]
fn a_killed_bridge_in_over_quic_with_mutual_tls_is_survived_as_over_tcp() {
    killed_bridge_in("bq", Link::Quic);
}

/// Host B's bridge in SIGKILLed at frame 30 of 120 (40 frames/s) and restarted.
fn killed_bridge_in(tag: &str, link: Link) {
    let frames = 120;
    let (na, nb, pa, pb) = two_hosts(tag, frames, 40, link);
    let watch = StatsWatch::open(&nb);
    let host_b = launch(&pb, &[]);
    let host_a = launch(&pa, &[]);
    watch.wait_for("host B's canny at frame 30", Duration::from_secs(60), |m| {
        m.service_name() == "canny" && m.processed >= 30
    });
    let bridge = watch.wait_for("the bridge in", Duration::from_secs(10), |m| {
        m.service_name() == "bridge-in"
    });
    signal(bridge.pid, libc::SIGKILL);
    watch.wait_for("a restarted bridge in", Duration::from_secs(30), |m| {
        m.service_name() == "bridge-in" && m.pid != bridge.pid
    });
    drop(watch);
    let (out_a, out_b) = (
        host_a.finish(Duration::from_secs(120)),
        host_b.finish(Duration::from_secs(120)),
    );
    assert_eq!(out_a.status.code(), Some(0), "{}", out_text(&out_a));
    assert!(
        text(&out_a.stderr).contains("went away"),
        "{}",
        out_text(&out_a)
    );
    assert_eq!(out_b.status.code(), Some(3), "{}", out_text(&out_b));
    no_stalls_nor_floods(&[&out_a, &out_b]);
    let s = launch_summary(&pb);
    for name in ["frame/rgb", "frame/canny"] {
        let t = topic(&s, name);
        assert_eq!(u(&t["expected"]), frames as u64, "{name}: {t}");
        assert_eq!(u(&t["duplicates"]), 0, "{name}: {t}");
        assert_eq!(
            u(&t["received"]) + u(&t["lost"]),
            frames as u64,
            "{name}: {t}"
        );
    }
    assert_eq!(u(&service(&s, "bridge-in")["restarts"]), 1, "{s}");
    assert_eq!(launch_summary(&pa)["outcome"], "exact");
    assert_no_shm_left(&na);
    assert_no_shm_left(&nb);
}

/// Issue 25, point 3: host A's bridge out is killed with SIGKILL 20 frames before the end.
/// Host A restarts it (its source does not wait for the dead one, and publishes its last
/// frames before the new bridge out is up: exit 3, restarted), and the new bridge out is
/// told how many frames the source had published, so host B counts against all of host A's
/// frames: the ones that went by while no bridge out was there are lost on host B, none
/// twice, and host B's run is degraded (exit 3). It used to be exact on host B, counted
/// against the frames that had arrived.
#[test]
fn a_killed_bridge_out_leaves_host_b_counting_host_as_frames_lost() {
    killed_bridge_out("bo", Link::Tcp);
}

/// Issue 39, point 5: the same over the shipped link, QUIC with mutual TLS.
#[test]
fn a_killed_bridge_out_over_quic_with_mutual_tls_is_survived_as_over_tcp() {
    killed_bridge_out("bw", Link::Quic);
}

/// Host A's bridge out SIGKILLed 20 frames before the end of 300 (100 frames/s), restarted.
fn killed_bridge_out(tag: &str, link: Link) {
    use gcnloc_contract::dataflow::Policy;
    use gcnloc_contract::topics::Topic;
    use gcnloc_transport::transport::{FrameInput, Wake};
    let frames = 300;
    let (na, nb, pa, pb) = two_hosts(tag, frames, 100, link);
    let watch = StatsWatch::open(&na);
    let host_b = launch(&pb, &[]);
    let host_a = launch(&pa, &[]);
    let bridge = watch.wait_for("host A's bridge out", Duration::from_secs(60), |m| {
        m.service_name() == "bridge-out"
    });
    // The test's own lossy reader of host A's frames (it holds nobody back) says when the
    // source is near its end: the bridge out dies with 20 frames to go, which the source
    // publishes (0.2 s) before a new bridge out is up.
    let node = test_node("test-frames", &na);
    let mut seen =
        FrameInput::open_with(&node, &na, Topic::FrameRgb, Policy::Lossy, Wake::Park).unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while seen
        .next(Duration::from_millis(100))
        .unwrap()
        .is_none_or(|f| f.header().frame_id < frames as u64 - 20)
    {
        assert!(
            Instant::now() < deadline,
            "host A's source never got near its end"
        );
    }
    drop(seen);
    drop(node);
    signal(bridge.pid, libc::SIGKILL);
    watch.wait_for("a restarted bridge out", Duration::from_secs(30), |m| {
        m.service_name() == "bridge-out" && m.pid != bridge.pid
    });
    drop(watch);
    let (out_a, out_b) = (
        host_a.finish(Duration::from_secs(120)),
        host_b.finish(Duration::from_secs(120)),
    );
    assert_eq!(out_a.status.code(), Some(3), "{}", out_text(&out_a));
    assert_eq!(
        u(&service(&launch_summary(&pa), "bridge-out")["restarts"]),
        1
    );
    assert_eq!(out_b.status.code(), Some(3), "{}", out_text(&out_b));
    no_stalls_nor_floods(&[&out_a, &out_b]);
    // Host B said that host A's bridge out went, and that another came (back, or taking
    // over before the first one's going was known, as over QUIC).
    let said_b = text(&out_b.stderr);
    let said = |what: &str| said_b.contains(&format!("[bridge-in#0] gcnloc-bridge in: {what}"));
    assert!(
        said("the bridge out ") && said_b.contains("went away"),
        "{said_b}"
    );
    assert!(
        said("a bridge out on gcnloc/** is back")
            || said("another bridge out on gcnloc/** is there"),
        "{said_b}"
    );
    let s = launch_summary(&pb);
    let t = topic(&s, "frame/rgb");
    assert_eq!(u(&t["expected"]), frames as u64, "{t}");
    assert_eq!(u(&t["duplicates"]), 0, "{t}");
    assert!(u(&t["lost"]) > 0, "{t}");
    assert_eq!(u(&t["received"]) + u(&t["lost"]), frames as u64, "{t}");
    // Host A says the same frames never reached host B, on its bridge out's row.
    let sa = launch_summary(&pa);
    assert_eq!(
        u(&service(&sa, "bridge-out")["dropped"]),
        u(&t["lost"]),
        "{sa}"
    );
    assert_no_shm_left(&na);
    assert_no_shm_left(&nb);
}

/// Issue 25, point 5: a replay entry killed with SIGKILL mid-run is restarted after the
/// newest frame the pipeline saw (`--after-frame`), not from the beginning of the recording
/// (13–15 duplicates per topic before): no frame arrives twice, every recorded frame arrives
/// or is counted lost.
#[test]
fn a_restarted_replay_goes_on_after_the_last_frame_nothing_twice() {
    let frames = 80;
    let dir = temp_dir("replay-kill");
    let recording = dir.join("run.mcap");
    let ns = unique_namespace("replayrec");
    let p = pipeline(
        &dir,
        &ns,
        &[
            ("canny", vec![], 1),
            ("source", source(frames, 20, "block"), 1),
        ],
    );
    let out =
        launch(&p, &["--record", recording.to_str().unwrap()]).finish(Duration::from_secs(120));
    assert_eq!(out.status.code(), Some(0), "{}", out_text(&out));
    let ns = unique_namespace("replaykill");
    let replay_dir = dir.join("replay");
    std::fs::create_dir_all(&replay_dir).unwrap();
    let p = pipeline(
        &replay_dir,
        &ns,
        &[
            ("canny", vec![], 1),
            (
                "replay",
                strings(&[
                    recording.to_str().unwrap(),
                    "--topics",
                    "frame/rgb",
                    "--rate",
                    "1",
                ]),
                1,
            ),
        ],
    );
    let watch = StatsWatch::open(&ns);
    let launcher = launch(&p, &[]);
    let first = watch.wait_for("the replay at frame 20", Duration::from_secs(60), |m| {
        m.service_name() == "replay" && m.published >= 20
    });
    signal(first.pid, libc::SIGKILL);
    drop(watch);
    let out = launcher.finish(Duration::from_secs(120));
    assert_eq!(out.status.code(), Some(3), "{}", out_text(&out));
    let s = launch_summary(&p);
    assert_eq!(u(&service(&s, "replay")["restarts"]), 1, "{s}");
    for name in ["frame/rgb", "frame/canny"] {
        let t = topic(&s, name);
        assert_eq!(u(&t["duplicates"]), 0, "{name}: {t}");
        assert_eq!(u(&t["expected"]), frames as u64, "{name}: {t}");
        assert_eq!(
            u(&t["received"]) + u(&t["lost"]),
            frames as u64,
            "{name}: {t}"
        );
    }
    assert_no_shm_left(&ns);
}

/// Case 3 for a filter: the counters of a killed canny come from what the launcher received
/// from it, so its row adds up to the topic's.
#[test]
fn a_killed_filters_counters_are_what_arrived_from_it() {
    let (ns, p, launcher, watch, first) =
        canny_pipeline_running("fcan", source(120, 40, "block"), &[], "canny", 30);
    // Let it go on for a moment after its report: its last report is then stale.
    std::thread::sleep(Duration::from_millis(500));
    signal(first.pid, libc::SIGKILL);
    drop(watch);
    let out = launcher.finish(Duration::from_secs(120));
    assert_eq!(out.status.code(), Some(3), "{}", out_text(&out));
    let s = launch_summary(&p);
    let canny = service(&s, "canny");
    let t = topic(&s, "frame/canny");
    assert_eq!(u(&canny["counted_by_launcher"]), 1, "{canny}");
    assert_eq!(u(&canny["published"]), u(&t["received"]), "{canny}\n{t}");
    assert!(
        u(&canny["published"]) > u(&first.published.into()),
        "{canny}"
    );
    assert_no_shm_left(&ns);
}

/// Case 2: a graph service killed with SIGKILL and restarted: graphs are known by their
/// newest frame, so the new process's ids never repeat the old one's (no duplicates), and
/// the graphs it never made (its window of frames died with it) are lost, counted against
/// the sequences the graph service's rule makes of the frames (issue 25: they used to be
/// counted against what the graph service itself published, 71 of 71 where a clean run
/// makes 79); every localization is counted against the same sequences.
#[test]
fn a_killed_graph_services_missing_graphs_are_lost_none_twice() {
    let tag = "fgraph";
    let summer = first_60("summer", tag);
    let winter = first_60("winter", tag);
    let dir = temp_dir(tag);
    let map = dir.join("map.gcnloc");
    let s = format!("nordland:{}", summer.display());
    let w = format!("nordland:{}", winter.display());
    let m = map.to_str().unwrap();
    gcnloc(&["build-map", &s, "--attributes", "rgb,canny", "--out", m]);
    gcnloc(&["train", &s, "--map", m, "--no-cache"]);
    let ns = unique_namespace(tag);
    let m = m.to_string();
    let p = pipeline(
        &dir,
        &ns,
        &[
            ("canny", vec![], 1),
            ("teacher", strings(&["--map", &m]), 1),
            ("graph", strings(&["--map", &m]), 1),
            ("gcn", strings(&["--map", &m]), 1),
            (
                "source",
                strings(&[
                    "--dataset",
                    &w,
                    "--map",
                    &s,
                    "--rate",
                    "8",
                    "--backpressure",
                    "block",
                ]),
                1,
            ),
        ],
    );
    let watch = StatsWatch::open(&ns);
    let launcher = launch(&p, &[]);
    let first = watch.wait_for("graph to publish 10 graphs", Duration::from_secs(90), |m| {
        m.service_name() == "graph" && m.published >= 10
    });
    signal(first.pid, libc::SIGKILL);
    drop(watch);
    let out = launcher.finish(Duration::from_secs(180));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(3), "{all}");
    let v = launch_summary(&p);
    let graph = topic(&v, "graph");
    assert_eq!(u(&graph["duplicates"]), 0, "{graph}");
    assert!(u(&graph["lost"]) > 0, "the dead process's graphs: {graph}");
    assert_eq!(
        u(&graph["received"]) + u(&graph["lost"]),
        u(&graph["expected"]),
        "{graph}"
    );
    assert!(
        u(&graph["received"]) > u(&first.published.into()),
        "{graph}"
    );
    let loc = topic(&v, "localization");
    assert_eq!(u(&loc["duplicates"]), 0, "{loc}");
    assert_eq!(
        u(&loc["expected"]),
        u(&graph["expected"]),
        "one per sequence: {loc}"
    );
    assert_eq!(
        u(&loc["received"]) + u(&loc["lost"]),
        u(&loc["expected"]),
        "{loc}"
    );
    let row = service(&v, "graph");
    assert_eq!(u(&row["restarts"]), 1, "{row}");
    assert_no_shm_left(&ns);
}

/// Cases 4, 9 and 15: a second run of the same namespace is refused (exit 2, naming who
/// holds it) while `--namespace` runs it beside the first; SIGTERM and SIGINT of the launcher
/// exit 143 and 130.
#[test]
fn a_namespace_in_use_is_refused_and_signals_give_their_exit_codes() {
    let (ns, p, first, watch, _) =
        canny_pipeline_running("fns", source(400, 20, "discard"), &[], "source", 3);
    let second = Proc::spawn(Command::new(bin("gcnloc")).args(["run", p.to_str().unwrap()]))
        .finish(Duration::from_secs(30));
    let err = text(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("namespace {:?} is in use by", ns.as_str()))
            && err.contains("launcher (pid")
            && err.contains("--namespace"),
        "{err}"
    );
    // The same file under another namespace runs beside it; SIGINT stops it with 130.
    let other = unique_namespace("fns2");
    let beside = Proc::spawn(Command::new(bin("gcnloc")).args([
        "run",
        p.to_str().unwrap(),
        "--namespace",
        other.as_str(),
    ]));
    let other_watch = StatsWatch::open(&other);
    other_watch.wait_for(
        "the second namespace's source",
        Duration::from_secs(60),
        |m| m.service_name() == "source" && m.published > 2,
    );
    drop(other_watch);
    let pid = beside.pid();
    signal(pid, libc::SIGINT);
    let out = beside.finish(Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(130), "{}", out_text(&out));
    assert!(
        text(&out.stdout).contains("stopped before the end"),
        "{}",
        out_text(&out)
    );
    drop(watch);
    let out = first.terminate(Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(143), "{}", out_text(&out));
    assert_no_shm_left(&ns);
    assert_no_shm_left(&other);
}

/// Case 9: a SIGINT while the readers are still starting stops the run before the source is
/// started at all.
#[test]
fn a_sigint_during_start_up_starts_no_source() {
    let ns = unique_namespace("fint");
    let dir = temp_dir("fint");
    // The segment service takes a while to load its model before it is ready.
    let p = pipeline(
        &dir,
        &ns,
        &[
            ("segment", strings(&["--threads", "1"]), 1),
            ("source", source(50, 20, "discard"), 1),
        ],
    );
    let launcher = launch(&p, &[]);
    let pid = launcher.pid();
    let deadline = Instant::now() + Duration::from_secs(30);
    // Wait for the segment process (a child of the launcher) to exist, then interrupt.
    loop {
        let children =
            std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
        if !children.trim().is_empty() {
            break;
        }
        assert!(Instant::now() < deadline, "no service was started");
        std::thread::sleep(Duration::from_millis(10));
    }
    signal(pid, libc::SIGINT);
    let out = launcher.finish(Duration::from_secs(30));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(130), "{all}");
    assert!(
        !all.contains("[source#0]"),
        "the source was started:\n{all}"
    );
    assert_no_shm_left(&ns);
}

/// Cases 5 and 7: duplicate entries and instance counts beyond the topics' limits are
/// refused at once (exit 2, nothing started), with the entries and the limit named.
#[test]
fn pipeline_files_beyond_the_limits_are_refused_before_anything_starts() {
    let dir = temp_dir("flimits");
    let ns = unique_namespace("flimits");
    let src = source(10, 20, "discard");
    let cases: Vec<(Vec<Entry>, Vec<&str>)> = vec![
        (
            vec![
                ("canny", vec![], 1),
                ("canny", vec![], 1),
                ("source", src.clone(), 1),
            ],
            vec![
                "service \"canny\" appears twice",
                "entries 1 and 2",
                "instances = N",
            ],
        ),
        (
            vec![("source", src.clone(), 1), ("source", src.clone(), 1)],
            vec!["service \"source\" appears twice"],
        ),
        (
            vec![("canny", vec![], 10000), ("source", src.clone(), 1)],
            vec!["10001 processes in all", "at most 63"],
        ),
        (
            vec![("canny", vec![], 12), ("source", src.clone(), 1)],
            vec!["frame/rgb would have 13 readers", "the 8 a topic allows"],
        ),
    ];
    for (services, expect) in cases {
        let p = pipeline(&dir, &ns, &services);
        let started = Instant::now();
        let out = launch(&p, &[]).finish(Duration::from_secs(30));
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        for e in &expect {
            assert!(err.contains(e), "expected {e:?} in:\n{err}");
        }
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "refused only after {:?}",
            started.elapsed()
        );
    }
    assert!(
        shm_files(&ns).is_empty(),
        "something was started: {:?}",
        shm_files(&ns)
    );
}

/// Case 7: a configuration error a service meets at run time (one reader more than its
/// topic allows, the extra one held by this test) exits 2 and is not restarted.
#[test]
fn a_service_over_a_topics_reader_limit_is_bad_input_not_a_crash() {
    let ns = unique_namespace("fover");
    let dir = temp_dir("fover");
    // 7 canny instances and the launcher's monitor fill frame/rgb's 8 readers; this test
    // holds one more.
    let node = test_node("test-extra-reader", &ns);
    let extra = gcnloc_transport::transport::FrameInput::open(
        &node,
        &ns,
        gcnloc_contract::topics::Topic::FrameRgb,
        gcnloc_transport::transport::Wake::Park,
    )
    .unwrap();
    let p = pipeline(
        &dir,
        &ns,
        &[
            ("canny", vec![], 7),
            ("source", source(10, 20, "discard"), 1),
        ],
    );
    let out = launch(&p, &[]).finish(Duration::from_secs(60));
    let err = text(&out.stderr);
    drop(extra);
    drop(node);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("refused its input") && err.contains("ExceedsMaxSupportedSubscribers"),
        "{err}"
    );
    assert!(
        !err.contains("restarting"),
        "a configuration error was restarted:\n{err}"
    );
    assert_no_shm_left(&ns);
}

/// Case 6: a service stopped with SIGSTOP (its input fills, the source blocks behind it) is
/// found stalled, killed and restarted; the run ends, and the table says so.
#[test]
fn a_stalled_service_is_reported_and_restarted() {
    let (ns, p, launcher, watch, first) = canny_pipeline_running(
        "fstall",
        source(120, 40, "block"),
        &["--stall-after", "2"],
        "canny",
        20,
    );
    signal(first.pid, libc::SIGSTOP);
    drop(watch);
    let out = launcher.finish(Duration::from_secs(90));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(3), "{all}");
    assert!(
        all.contains(&format!("canny#0 (pid {}) is stalled", first.pid)),
        "{all}"
    );
    let s = launch_summary(&p);
    let canny = service(&s, "canny");
    assert_eq!(
        (u(&canny["stalls"]), u(&canny["restarts"])),
        (1, 1),
        "{canny}"
    );
    assert_eq!(
        u(&service(&s, "source")["stalls"]),
        0,
        "the source was only held back:\n{all}"
    );
    assert_eq!(u(&topic(&s, "frame/rgb")["expected"]), 120);
    assert!(s["degraded"].to_string().contains("canny#0 stalled"), "{s}");
    assert_no_shm_left(&ns);
}

/// Case 8: the launcher shows a failed service's whole error, not its last line (an unknown
/// argument is caught before anything starts, a bad model when the service loads it).
#[test]
fn a_failed_services_whole_error_is_shown() {
    let ns = unique_namespace("ferr");
    let dir = temp_dir("ferr");
    let empty = dir.join("empty.onnx");
    std::fs::write(&empty, b"").unwrap();
    let cases: Vec<(Vec<Entry>, Vec<String>)> = vec![
        (
            vec![
                ("segment", strings(&["--model", empty.to_str().unwrap()]), 1),
                ("source", source(10, 20, "discard"), 1),
            ],
            vec![
                "segment#0 refused its input".into(),
                empty.display().to_string(),
            ],
        ),
        (
            vec![
                ("canny", strings(&["--bogus"]), 1),
                ("source", source(10, 20, "discard"), 1),
            ],
            vec![
                "the arguments of service \"canny\" are refused".into(),
                "unexpected argument '--bogus'".into(),
                "Usage:".into(),
            ],
        ),
    ];
    for (services, expect) in cases {
        let p = pipeline(&dir, &ns, &services);
        let out = launch(&p, &[]).finish(Duration::from_secs(60));
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        let message = err
            .split("gcnloc run: ")
            .last()
            .unwrap_or_default()
            .to_string();
        for e in &expect {
            assert!(
                message.contains(e.as_str()),
                "expected {e:?} in the launcher's message:\n{message}"
            );
        }
    }
    assert_no_shm_left(&ns);
}

/// Case 10: a live replay (`--rate`, frames discarded when a reader is full) loses nothing
/// at start-up: frames 3–4 used to be lost on frame/canny every time. Exact run: exit 0.
#[test]
fn a_rate_run_loses_no_frame_at_start_up() {
    let ns = unique_namespace("frate");
    let dir = temp_dir("frate");
    let p = pipeline(
        &dir,
        &ns,
        &[
            ("canny", vec![], 1),
            ("source", source(30, 20, "discard"), 1),
        ],
    );
    let out = launch(&p, &[]).finish(Duration::from_secs(60));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let s = launch_summary(&p);
    let t = topic(&s, "frame/canny");
    assert_eq!((u(&t["expected"]), u(&t["lost"])), (30, 0), "{t}");
    assert_eq!(s["outcome"], "exact");
    assert!(
        text(&out.stdout).contains("every frame arrived once"),
        "{all}"
    );
    assert_no_shm_left(&ns);
}

/// Case 16: nothing git ignores is tracked (a demo run would leave the checkout dirty).
#[test]
fn no_ignored_file_is_tracked() {
    let out = Command::new("git")
        .args(["ls-files", "--cached", "--ignored", "--exclude-standard"])
        .current_dir(repo())
        .output()
        .expect("git");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let tracked = text(&out.stdout);
    assert!(tracked.trim().is_empty(), "tracked but ignored:\n{tracked}");
}

/// Case 12: `gcnloc train` refuses settings that would write a useless student (or be
/// silently changed) with exit 2, before any work, naming the flag.
#[test]
fn train_refuses_useless_settings_before_any_work() {
    let summer = format!("nordland:{}", nordland("summer").display());
    let map = temp_dir("ftrain").join("never-written.gcnloc");
    let cases: [(&[&str], &str); 11] = [
        (&["--paper", "--epochs", "0"], "--epochs must be at least 1"),
        (&["--paper", "--hidden", "0"], "--hidden must be at least 1"),
        (
            &["--paper", "--learning-rate=-1"],
            "--learning-rate must be a positive number, not -1",
        ),
        (
            &["--paper", "--learning-rate", "NaN"],
            "--learning-rate must be a positive number, not NaN",
        ),
        (
            &["--paper", "--validation", "2"],
            "--validation is the share",
        ),
        (
            &["--paper", "--validation=-0.1"],
            "--validation is the share",
        ),
        (
            &["--student-epochs", "0"],
            "--student-epochs must be at least 1",
        ),
        (
            &["--student-learning-rate", "inf"],
            "--student-learning-rate must be a positive",
        ),
        (&["--top-k", "0"], "--top-k must be at least 1"),
        (
            &["--map-vectors", "v.json"],
            "--map-vectors trains the paper's student (--paper)",
        ),
        (
            &[
                "--paper",
                "--map-vectors",
                "v.json",
                "--query",
                "nordland:x",
            ],
            "--query scores with gcnloc's teacher",
        ),
    ];
    for (extra, expect) in cases {
        let started = Instant::now();
        let out = Command::new(bin("gcnloc"))
            .args([
                "train",
                &summer,
                "--map",
                map.to_str().unwrap(),
                "--no-cache",
            ])
            .args(extra)
            .output()
            .unwrap();
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains(expect),
            "{extra:?}: expected {expect:?} in {err}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(5)
                && !err.lines().any(|l| l.starts_with("train: ")),
            "{extra:?}: refused only after some work: {err}"
        );
    }
    assert!(!map.exists());
}

/// Issue 13: build-map, train and eval exit 2 on bad input (they exited 1), naming what is
/// wrong: a dataset that is not there, a bundle of an older format version ("rebuild").
#[test]
fn offline_commands_exit_2_on_bad_input_and_name_it() {
    let dir = temp_dir("offline-bad");
    let missing = dir.join("no-such-season");
    let spec = format!("nordland:{}", missing.display());
    let summer = format!("nordland:{}", nordland("summer").display());
    // A bundle of format version 3 (the magic, the version, an empty payload).
    let old = dir.join("old.gcnloc");
    let mut bytes = b"GCNLOCMB".to_vec();
    bytes.extend_from_slice(&3u32.to_le_bytes());
    bytes.extend_from_slice(&0u64.to_le_bytes());
    bytes.extend_from_slice(&0u32.to_le_bytes());
    std::fs::write(&old, bytes).unwrap();
    let out_path = dir.join("m.gcnloc");
    let cases: [(Vec<&str>, String); 4] = [
        (
            vec!["build-map", &spec, "--out", out_path.to_str().unwrap()],
            missing.display().to_string(),
        ),
        (
            vec!["eval", "--dataset", &spec, "--query", &summer, "--no-cache"],
            missing.display().to_string(),
        ),
        (
            vec![
                "train",
                &summer,
                "--map",
                old.to_str().unwrap(),
                "--no-cache",
            ],
            "rebuild".to_string(),
        ),
        (
            vec![
                "train",
                &summer,
                "--map",
                out_path.to_str().unwrap(),
                "--no-cache",
            ],
            out_path.display().to_string(),
        ),
    ];
    for (args, expect) in cases {
        let out = Command::new(bin("gcnloc")).args(&args).output().unwrap();
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&expect),
            "{args:?}: expected {expect:?} in {err}"
        );
    }
    assert!(!out_path.exists());
}

/// Case 11: `dataset info` and the source read the same screened frame list: a zero-byte
/// PNG, a truncated one and one of another size are skipped, counted and named, and the
/// source publishes none of them.
#[test]
fn bad_and_odd_sized_images_are_skipped_counted_and_named_everywhere() {
    let ns = unique_namespace("fpng");
    let dir = temp_dir("fpng");
    let data = first_60("summer", "fpng");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let (empty, cut, small) = (&files[5], &files[17], &files[30]);
    std::fs::write(empty, b"").unwrap();
    let bytes = std::fs::read(cut).unwrap();
    std::fs::write(cut, &bytes[..bytes.len() - 100]).unwrap();
    let img = image::open(small).unwrap();
    img.resize_exact(64, 48, image::imageops::FilterType::Nearest)
        .save(small)
        .unwrap();

    let spec = format!("nordland:{}", data.display());
    let out = Command::new(bin("gcnloc"))
        .args(["dataset", "info", &spec])
        .output()
        .unwrap();
    let all = out_text(&out);
    assert!(out.status.success(), "{all}");
    assert!(all.contains("57 usable, 3 skipped"), "{all}");
    for (f, why) in [
        (empty, "empty file (0 bytes)"),
        (cut, "cut short"),
        (small, "64×48 pixels, but the dataset's first frame is"),
    ] {
        let line = all
            .lines()
            .find(|l| l.contains(f.to_str().unwrap()))
            .unwrap_or_else(|| panic!("{} not named:\n{all}", f.display()));
        assert!(line.contains(why), "{line}");
    }

    let p = pipeline(
        &dir,
        &ns,
        &[
            ("canny", vec![], 1),
            ("source", strings(&["--dataset", &spec]), 1),
        ],
    );
    let out = launch(&p, &[]).finish(Duration::from_secs(60));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let s = launch_summary(&p);
    let src = service(&s, "source");
    assert_eq!((u(&src["published"]), u(&src["skipped"])), (57, 3), "{src}");
    assert_eq!(u(&topic(&s, "frame/canny")["received"]), 57);
    for f in [empty, cut, small] {
        assert!(
            all.contains(f.to_str().unwrap()),
            "{} not named:\n{all}",
            f.display()
        );
    }
    assert_no_shm_left(&ns);
}

/// Case 13: a bit-flipped copy of a bundled model (beside the SHA256SUMS it was copied with)
/// is refused before it runs, naming the file and both sums; the launcher stops (exit 2).
#[test]
fn a_bit_flipped_model_is_refused_by_its_checksum() {
    let ns = unique_namespace("fsha");
    let dir = temp_dir("fsha");
    let models = repo().join("models");
    let copy = dir.join("models");
    std::fs::create_dir_all(&copy).unwrap();
    for f in ["pydnet_v1_448x640.onnx", "SHA256SUMS"] {
        std::fs::copy(models.join(f), copy.join(f)).unwrap();
    }
    let model = copy.join("pydnet_v1_448x640.onnx");
    let mut bytes = std::fs::read(&model).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x10;
    std::fs::write(&model, &bytes).unwrap();
    let p = pipeline(
        &dir,
        &ns,
        &[
            ("depth", strings(&["--model", model.to_str().unwrap()]), 1),
            ("source", source(10, 20, "discard"), 1),
        ],
    );
    let out = launch(&p, &[]).finish(Duration::from_secs(60));
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("depth#0 refused its input")
            && err.contains(model.to_str().unwrap())
            && err.contains(
                "expected 7f81a7b325dfa10ef95ffc6f39f375becb6129bfddb6110562f9e41446e2e85f"
            ),
        "{err}"
    );
    assert_no_shm_left(&ns);
}

/// Issue 14, point 6: the graph service takes only vectors of the feature its graphs are made
/// of and of one map; others are refused, named and counted as skipped (they were joined).
#[test]
fn the_graph_service_refuses_vectors_of_another_feature_or_map() {
    use gcnloc_contract::messages::{Attribute, FrameHeader, PixelFormat, VectorKind};
    use gcnloc_contract::topics::Topic;
    let ns = unique_namespace("gfeat");
    let feed = Feeder::open(&ns, Topic::Rank(Attribute::Rgb), 3 * 4);
    let watch = StatsWatch::open(&ns);
    let graph = Proc::spawn(Command::new(bin("gcnloc-graph")).args([
        "--namespace",
        ns.as_str(),
        "--attributes",
        "rgb",
        "--window",
        "1",
        "--dim",
        "3",
    ]));
    watch.wait_for("graph ready", Duration::from_secs(30), |m| {
        m.service_name() == "graph"
    });
    let vector = |id: u64, feature: VectorKind, map: u32| {
        let h = FrameHeader {
            frame_id: id,
            width: 3,
            height: 1,
            pixel_format: PixelFormat::F32 as u32,
            attribute: Attribute::Rgb as u32,
            producer_id: map,
            feature: feature as u32,
            odometry_m: f64::NAN,
            class_id: u32::MAX,
            id_stride: 1,
            ..Default::default()
        };
        let v: Vec<u8> = [1.0f32, 0.5, 0.25]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        (h, v)
    };
    feed.feed(vec![
        vector(0, VectorKind::ReciprocalRank, 0xAB),
        vector(1, VectorKind::Rank, 0xAB),
        vector(2, VectorKind::ReciprocalRank, 0xCD),
        vector(3, VectorKind::ReciprocalRank, 0xAB),
    ]);
    let m = watch.wait_for("two skips", Duration::from_secs(30), |m| {
        m.service_name() == "graph" && m.skipped >= 2 && m.published >= 2
    });
    assert_eq!((m.skipped, m.published), (2, 2));
    feed.finish();
    let out = graph.terminate(Duration::from_secs(10));
    let err = text(&out.stderr);
    assert!(
        err.contains("feature 3 (rank); the graphs are made of feature 4 (rr)"),
        "{err}"
    );
    assert!(
        err.contains("map 000000cd, the graphs are of map 000000ab"),
        "{err}"
    );
    drop(watch);
    assert_no_shm_left(&ns);
}

/// Issue 14, point 6: a topic that another program created first with iceoryx2's default
/// limits makes a gcnloc service exit 2 (bad input: a restart cannot mend it) with a message
/// that says so, not 1.
#[test]
fn a_topic_created_elsewhere_with_other_limits_is_bad_input() {
    use gcnloc_contract::messages::{Attribute, FrameHeader};
    use gcnloc_contract::topics::Topic;
    use iceoryx2::prelude::*;
    let ns = unique_namespace("fforeign");
    let node = test_node("foreign-client", &ns);
    let name = ns.service_name(Topic::Rank(Attribute::Rgb));
    let service = node
        .service_builder(&ServiceName::new(&name).unwrap())
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .create()
        .unwrap();
    let out = Command::new(bin("gcnloc-graph"))
        .args([
            "--namespace",
            ns.as_str(),
            "--attributes",
            "rgb",
            "--dim",
            "3",
        ])
        .output()
        .unwrap();
    let err = refused_with(&out, "other types or limits than gcnloc's");
    assert!(err.contains("rank/rgb"), "{err}");
    drop(service);
    drop(node);
    assert_no_shm_left(&ns);
}

/// Issue 28, point 3: a process of the same user that is not a topic's declared writer (this
/// test, not a child of the launcher) publishes frames into a running pipeline, as a probe did
/// with the iceoryx2 binding and the names of docs/protocol.md. Canny and the launcher's own
/// monitor refuse them, say so naming the process, and canny counts them as skipped; the
/// run's counts are its own source's, none twice, and the run is exact.
#[test]
fn frames_from_a_process_that_is_not_the_declared_writer_are_refused_and_counted() {
    let frames = 60;
    let (ns, p, launcher, watch, _) =
        canny_pipeline_running("fforeign", source(frames, 20, "block"), &[], "canny", 5);
    let (w, h) = (64u32, 32u32);
    let feeder = Feeder::open(&ns, Topic::FrameRgb, (w * h * 3) as usize);
    let foreign: Vec<_> = (0..14u64)
        .map(|i| {
            let mut header = FrameHeader::rgb_frame(w, h);
            header.frame_id = 1000 + i;
            (header, vec![128u8; (w * h * 3) as usize])
        })
        .collect();
    feeder.feed(foreign);
    drop(watch);
    let out = launcher.finish(Duration::from_secs(120));
    feeder.finish();
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let me = std::process::id();
    let refusal = format!("refusing frames on frame/rgb from process {me}");
    // Canny's (its output, prefixed by the launcher) and the monitor's own.
    assert!(all.contains(&format!("[canny#0] {refusal}")), "{all}");
    assert!(
        all.lines().any(|l| l.starts_with(&refusal)),
        "the launcher's monitor: {all}"
    );
    let s = launch_summary(&p);
    assert_eq!(u(&service(&s, "canny")["skipped"]), 14, "{s}");
    for name in ["frame/rgb", "frame/canny"] {
        let t = topic(&s, name);
        assert_eq!(
            (u(&t["received"]), u(&t["lost"]), u(&t["duplicates"])),
            (frames as u64, 0, 0),
            "{name}: {t}"
        );
    }
    assert_no_shm_left(&ns);
}

/// Issue 38, point 3: a host that dies for good is noticed. Host A (source, bridge out) is
/// SIGKILLed with its whole process group mid-run, as a power cut would, over the shipped
/// QUIC + mutual TLS link (no connection reset tells host B): host B's bridge in says within
/// the link lease that host A's bridge out went, and after `--peer-timeout` (5 s here) ends
/// without its end of stream; host B's run ends degraded (exit 3), naming the far host, well
/// within 40 s of the cut. With `--peer-lost wait` it says it waits instead, and takes host
/// A's frames again once a new host A runs.
#[test]
fn a_host_that_dies_for_good_is_noticed_and_named_by_the_other() {
    use std::os::unix::process::CommandExt as _;
    for policy in ["fail", "wait"] {
        let (na, nb, pa, pb) = two_hosts(&format!("pl{policy}"), 2000, 40, Link::Quic);
        let text_b = read_text(&pb).replace(
            "\"--connect\"",
            &format!("\"--peer-lost\", \"{policy}\", \"--peer-timeout\", \"5\", \"--connect\""),
        );
        write_text(&pb, text_b);
        let host_a = |pa: &Path| {
            Proc::spawn(
                Command::new(bin("gcnloc"))
                    .arg("run")
                    .arg(pa)
                    .process_group(0),
            )
        };
        let watch = StatsWatch::open(&nb);
        let host_b = launch(&pb, &[]);
        let a = host_a(&pa);
        watch.wait_for("host B's canny at frame 40", Duration::from_secs(60), |m| {
            m.service_name() == "canny" && m.processed >= 40
        });
        // SAFETY: kill(2) of the test's own host A's process group.
        assert_eq!(
            unsafe { libc::kill(-(a.pid() as libc::pid_t), libc::SIGKILL) },
            0
        );
        let _ = a.finish(Duration::from_secs(30));
        let cut = Instant::now();
        if policy == "fail" {
            drop(watch);
            let out_b = host_b.finish(Duration::from_secs(60));
            let said = out_text(&out_b);
            assert!(cut.elapsed() < Duration::from_secs(40), "{said}");
            assert_eq!(out_b.status.code(), Some(3), "{said}");
            assert!(said.contains("went away"), "{said}");
            assert!(
                said.contains("gcnloc-bridge in: the far host (bridge out gcnloc/bridge/out/")
                    && said.contains("gone since"),
                "{said}"
            );
            let s = launch_summary(&pb);
            assert!(
                array(&s, "degraded")
                    .iter()
                    .any(|d| d.as_str().unwrap_or("").contains("bridge-in#0 gave up: ")),
                "{s}"
            );
        } else {
            // Gone for longer than the time-out: still waiting, and saying so.
            std::thread::sleep(Duration::from_secs(10));
            let before = watch.wait_for("host B's canny", Duration::from_secs(5), |m| {
                m.service_name() == "canny"
            });
            // Host A again (its source from its first frame).
            let _ = Command::new(bin("gcnloc"))
                .args(["run", "--clean", na.as_str()])
                .output();
            let a = host_a(&pa);
            watch.wait_for(
                "host B's canny on host A's frames again",
                Duration::from_secs(60),
                |m| m.service_name() == "canny" && m.processed >= before.processed + 20,
            );
            drop(watch);
            // SAFETY: as above.
            assert_eq!(
                unsafe { libc::kill(-(a.pid() as libc::pid_t), libc::SIGKILL) },
                0
            );
            let _ = a.finish(Duration::from_secs(30));
            let out_b = host_b.terminate(Duration::from_secs(60));
            let said = out_text(&out_b);
            assert!(
                said.contains("gone since") && said.contains("waiting for it"),
                "{said}"
            );
            assert!(
                said.contains("gcnloc-bridge in: a bridge out on gcnloc/** is back"),
                "{said}"
            );
        }
        let _ = Command::new(bin("gcnloc"))
            .args(["run", "--clean", na.as_str()])
            .output();
        assert_no_shm_left(&na);
        assert_no_shm_left(&nb);
    }
}

/// Issue 38, point 3: host A stopped by SIGINT at frame 150 of 500 is not a host A that
/// finished. Its bridge out's end of stream says how its source ended (its last reports on
/// `stats`), and host B says at which frame host A's source stopped — the last frame host A's
/// own table counted — and ends degraded (exit 3) naming it; it used to say "replay finished",
/// exit 0, counted against the frames that were sent.
#[test]
fn a_host_stopped_mid_run_is_told_apart_from_one_that_finished() {
    let frames = 500;
    let (na, nb, pa, pb) = two_hosts("hs", frames, 40, Link::Tcp);
    let watch = StatsWatch::open(&na);
    let host_b = launch(&pb, &[]);
    let host_a = launch(&pa, &[]);
    watch.wait_for(
        "host A's source at frame 150",
        Duration::from_secs(60),
        |m| m.service_name() == "source" && m.published >= 150,
    );
    drop(watch);
    signal(host_a.pid(), libc::SIGINT);
    let out_a = host_a.finish(Duration::from_secs(60));
    let out_b = host_b.finish(Duration::from_secs(60));
    assert_eq!(out_a.status.code(), Some(130), "{}", out_text(&out_a));
    let said = out_text(&out_b);
    assert_eq!(out_b.status.code(), Some(3), "{said}");
    assert!(!said.contains("replay finished"), "{said}");
    let sent = u(&topic(&launch_summary(&pa), "frame/rgb")["received"]);
    assert!((150..frames as u64).contains(&sent), "{sent}");
    let stopped = format!("stopped its source at frame {} of {frames}", sent - 1);
    assert!(
        said.contains("the far host (bridge out gcnloc/bridge/out/") && said.contains(&stopped),
        "{stopped}: {said}"
    );
    let s = launch_summary(&pb);
    assert!(
        array(&s, "degraded").iter().any(|d| {
            let d = d.as_str().unwrap_or("");
            d.contains("bridge-in#0 gave up: ") && d.contains(&stopped)
        }),
        "{s}"
    );
    // Host B counts against what host A's source published, and took it all.
    let rgb = topic(&s, "frame/rgb");
    assert_eq!((u(&rgb["expected"]), u(&rgb["lost"])), (sent, 0), "{rgb}");
    assert_no_shm_left(&na);
    assert_no_shm_left(&nb);
}

/// Issue 38, point 3: host A started 30 s before host B. Its bridge out says it waits for a
/// bridge in (its reports say `waiting`), so the source it holds back is waiting too, not
/// stalled: nothing of host A is killed or restarted, every frame is forwarded once host B
/// joins, and both runs are exact. Host A's source and canny used to be killed as stalled
/// after 10 s, 3 frames lost, exit 3.
#[test]
fn a_host_started_first_waits_for_the_other_and_nothing_is_killed() {
    let frames = 100;
    let (na, nb, pa, pb) = two_hosts("hw", frames, 40, Link::Tcp);
    let watch = StatsWatch::open(&na);
    let host_a = launch(&pa, &[]);
    let waiting = watch.wait_for(
        "host A's bridge out waiting",
        Duration::from_secs(60),
        |m| m.service_name() == "bridge-out" && m.state() == Some(ServiceState::Waiting),
    );
    drop(watch);
    std::thread::sleep(Duration::from_secs(30));
    let host_b = launch(&pb, &[]);
    let out_a = host_a.finish(Duration::from_secs(120));
    let out_b = host_b.finish(Duration::from_secs(120));
    for out in [&out_a, &out_b] {
        assert_eq!(out.status.code(), Some(0), "{}", out_text(out));
    }
    no_stalls_nor_floods(&[&out_a, &out_b]);
    let said = out_text(&out_a);
    assert_eq!(said.matches("waiting for a bridge in").count(), 1, "{said}");
    let (sa, sb) = (launch_summary(&pa), launch_summary(&pb));
    for name in ["source", "bridge-out"] {
        assert_eq!(u(&service(&sa, name)["restarts"]), 0, "{sa}");
    }
    // The bridge out that waited forwarded them all: the same process from the start.
    assert!(!said.contains("killing"), "{said}");
    let pids = &service(&sa, "bridge-out")["pids"];
    assert_eq!(pids, &serde_json::json!([waiting.pid]), "{sa}");
    assert_eq!(sa["outcome"], "exact", "{sa}");
    assert_eq!(sb["outcome"], "exact", "{sb}");
    let rgb = topic(&sb, "frame/rgb");
    assert_eq!(
        (u(&rgb["received"]), u(&rgb["lost"])),
        (frames as u64, 0),
        "{rgb}"
    );
    assert_no_shm_left(&na);
    assert_no_shm_left(&nb);
}
