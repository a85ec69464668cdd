//! Issue 38: runs that never end — an unbounded run stopped the way systemd stops a service,
//! its summary while it runs, systemd's readiness and watchdog — with real processes.

use gcnloc_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `dir/p.toml`: canny and the bundled summer frames at `rate` frames/s, the source lossless
/// (`--backpressure block`), with `extra` source arguments (`--loop`, `--end N`).
fn paced(
    ns: &gcnloc_contract::topics::Namespace,
    dir: &Path,
    rate: u32,
    extra: &[&str],
) -> PathBuf {
    let rate = rate.to_string();
    let mut args = vec!["--rate", rate.as_str(), "--backpressure", "block"];
    args.extend(extra);
    let p = dir.join("p.toml");
    canny_on_summer(&p, ns, &args);
    p
}

fn topic_row<'a>(s: &'a Value, name: &str) -> &'a Value {
    summary_row(s, "topics", "topic", name)
}

/// Point 3: SIGTERM is an unbounded run's normal stop. A looping run stopped with SIGTERM
/// after 60 frames stops its source first, lets canny take what it sent, and ends exit 0
/// with the final table and summary (`stopped_by`: SIGTERM, exact: every frame up to the
/// stop arrived once); a finite replay stopped the same way mid-way keeps the README's code
/// for a stopped run, 143.
#[test]
fn sigterm_ends_an_unbounded_run_that_lost_nothing_with_exit_0() {
    for (tag, extra, code) in [
        ("ysigloop", &["--loop", "--end", "40"][..], 0),
        ("ysigfinite", &["--end", "400"][..], 143),
    ] {
        let ns = unique_namespace(tag);
        let dir = temp_dir(tag);
        let p = paced(&ns, &dir, 20, extra);
        let watch = StatsWatch::open(&ns);
        let launcher = launch(&p, &[]);
        watch.wait_for("canny's 60th frame", Duration::from_secs(60), |m| {
            m.service_name() == "canny" && m.processed >= 60
        });
        drop(watch);
        let out = launcher.terminate(Duration::from_secs(60));
        let all = out_text(&out);
        assert_eq!(out.status.code(), Some(code), "{tag}: {all}");
        let s = launch_summary(&p);
        let rgb = topic_row(&s, "frame/rgb");
        if code == 0 {
            assert_eq!(s["outcome"], "exact", "{s}");
            assert_eq!(s["stopped_by"], "SIGTERM", "{s}");
            assert!(u64_of(rgb, "received") >= 60, "{s}");
            assert!(
                all.contains("stopped by SIGTERM, the sources first: every frame arrived once"),
                "{all}"
            );
            for t in ["frame/rgb", "frame/canny"] {
                let row = topic_row(&s, t);
                assert_eq!(
                    (u64_of(row, "lost"), u64_of(row, "duplicates")),
                    (0, 0),
                    "{t}: {s}"
                );
                assert_eq!(u64_of(row, "received"), u64_of(rgb, "received"), "{s}");
            }
        } else {
            assert_eq!(s["outcome"], "stopped", "{s}");
            assert!(s.get("stopped_by").is_none(), "{s}");
        }
        assert_no_shm_left(&ns);
    }
}

/// Point 1: systemd's notifications arrive in order on the test's own notify socket
/// (`NOTIFY_SOCKET` a datagram socket it reads, `WATCHDOG_USEC` 1 s): READY=1 once every
/// entry is ready, WATCHDOG=1 again and again while localizations come, none while a stopped
/// teacher (SIGSTOP) holds the pipeline, again once it goes on (SIGCONT), and STOPPING=1 at
/// the end (a SIGTERM).
#[test]
fn systemd_hears_ready_then_watchdog_while_answers_come_and_stopping() {
    use std::os::unix::net::UnixDatagram;
    use std::sync::{Arc, Mutex};
    use std::time::Instant;
    let live = live_run();
    let ns = unique_namespace("ynotify");
    let dir = temp_dir("ynotify");
    let socket_path = dir.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path)
        .unwrap_or_else(|e| panic!("cannot bind {}: {e}", socket_path.display()));
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap_or_else(|e| panic!("{}: {e}", socket_path.display()));
    // (message, when) as they arrive, read on a thread of their own.
    let heard: Arc<Mutex<Vec<(String, Instant)>>> = Arc::default();
    let reader = {
        let heard = heard.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 512];
            let until = Instant::now() + Duration::from_secs(120);
            while Instant::now() < until {
                if let Ok(n) = socket.recv(&mut buf) {
                    let m = String::from_utf8_lossy(&buf[..n]).into_owned();
                    let done = m == "STOPPING=1";
                    heard.lock().unwrap().push((m, Instant::now()));
                    if done {
                        break;
                    }
                }
            }
        })
    };
    let p = dir.join("p.toml");
    let services = &live.services;
    write_text(
        &p,
        format!(
            "namespace = {:?}\n{services}[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}, \"--loop\", \"--rate\", \"20\", \"--backpressure\", \"block\"]\n",
            ns.as_str(),
            live.winter,
            live.summer
        ),
    );
    let watch = StatsWatch::open(&ns);
    let launcher = Proc::spawn(
        std::process::Command::new(bin("gcnloc"))
            .arg("run")
            .arg(&p)
            .arg("--summary-json")
            .arg(p.with_extension("json"))
            .env("NOTIFY_SOCKET", &socket_path)
            .env("WATCHDOG_USEC", "1000000"),
    );
    watch.wait_for("the student's 10th answer", Duration::from_secs(90), |m| {
        m.service_name() == "gcn" && m.published >= 10
    });
    let teacher = watch
        .wait_for("the teacher", Duration::from_secs(10), |m| {
            m.service_name() == "teacher"
        })
        .pid;
    std::thread::sleep(Duration::from_secs(2));
    let pings = |from: Instant, to: Instant| {
        heard
            .lock()
            .unwrap()
            .iter()
            .filter(|(m, at)| m == "WATCHDOG=1" && *at >= from && *at < to)
            .count()
    };
    let before_stop = Instant::now();
    let signal = |sig| {
        // SAFETY: kill(2) of a process of this test's own pipeline.
        assert_eq!(unsafe { libc::kill(teacher as libc::pid_t, sig) }, 0);
    };
    signal(libc::SIGSTOP);
    // What was past the teacher when it stopped reaches the student within a second.
    std::thread::sleep(Duration::from_secs(1));
    let held = Instant::now();
    std::thread::sleep(Duration::from_secs(3));
    let held_until = Instant::now();
    signal(libc::SIGCONT);
    std::thread::sleep(Duration::from_secs(3));
    let again = Instant::now();
    drop(watch);
    let out = launcher.terminate(Duration::from_secs(60));
    reader.join().unwrap();
    let all = out_text(&out);
    let heard = heard.lock().unwrap().clone();
    let said: Vec<&str> = heard.iter().map(|(m, _)| m.as_str()).collect();
    assert_eq!(said.first(), Some(&"READY=1"), "{said:?}");
    assert_eq!(said.last(), Some(&"STOPPING=1"), "{said:?}\n{all}");
    assert!(
        pings(heard[0].1, before_stop) >= 3,
        "while answers came: {said:?}"
    );
    assert_eq!(
        pings(held, held_until),
        0,
        "while the teacher was stopped: {said:?}"
    );
    assert!(pings(held_until, again) >= 2, "once it went on: {said:?}");
    assert!(
        said.iter().any(|m| m.starts_with("STATUS=running: ")),
        "{said:?}"
    );
    // Point 1: top-1 over the last minute where a ground truth exists. The run was shorter
    // than a minute and its first report came as it was ready: the window is (nearly) the
    // whole run, so its top-1 is the whole run's.
    let v = launch_summary(&p);
    let last = array(&v["last_minute"], "topics");
    let ranked: Vec<&Value> = array(&v, "topics")
        .iter()
        .filter(|t| t["scored"].as_u64().unwrap_or(0) > 0)
        .collect();
    assert!(!ranked.is_empty(), "no topic scored: {v}");
    for t in ranked {
        let name = str_of(t, "topic");
        let w = last
            .iter()
            .find(|w| w["topic"] == name)
            .unwrap_or_else(|| panic!("{name} not in the last minute: {v}"));
        let (all, recent) = (u64_of(t, "scored"), u64_of(w, "scored"));
        assert!(
            recent > 0 && recent <= all && all - recent <= 5,
            "{name}: {t} {w}"
        );
        let (top1, last_top1) = (f64_of(t, "top1"), f64_of(w, "top1"));
        assert!((top1 - last_top1).abs() <= 0.05, "{name}: {t} {w}");
    }
    assert_no_shm_left(&ns);
}

/// Point 1: the shipped unit (deploy/gcnloc.service) is a notify service whose stop is the
/// launcher's SIGTERM, and runs the shipped robot pipeline (deploy/robot.toml), which
/// `gcnloc pipeline check` accepts with a real map in the place of the robot's; the docs
/// install both under the names the unit uses.
#[test]
fn the_shipped_unit_runs_the_shipped_robot_pipeline() {
    let unit = read_text(repo().join("deploy/gcnloc.service"));
    let setting = |key: &str| {
        unit.lines()
            .find_map(|l| l.strip_prefix(&format!("{key}=")))
            .unwrap_or_else(|| panic!("no {key}= in deploy/gcnloc.service"))
            .to_string()
    };
    assert_eq!(setting("Type"), "notify");
    assert_eq!(setting("KillMode"), "mixed");
    assert_eq!(setting("Restart"), "on-failure");
    assert!(setting("WatchdogSec").parse::<u64>().is_ok());
    let exec = setting("ExecStart");
    let args: Vec<&str> = exec.split_whitespace().collect();
    assert_eq!(
        &args[..3],
        ["/usr/local/bin/gcnloc", "run", "/etc/gcnloc/robot.toml"],
        "{exec}"
    );
    let docs = read_text(repo().join("docs/deployment.md"));
    for installed in [
        "/etc/gcnloc/robot.toml",
        "/etc/systemd/system/gcnloc.service",
        "/var/lib/gcnloc/map.gcnloc",
    ] {
        assert!(
            docs.contains(installed),
            "docs/deployment.md does not install {installed}"
        );
    }
    let live = live_run();
    let robot = read_text(repo().join("deploy/robot.toml"))
        .replace("/var/lib/gcnloc/map.gcnloc", live.map.to_str().unwrap());
    let dir = temp_dir("yunit");
    let p = dir.join("robot.toml");
    write_text(&p, robot);
    let out = gcnloc(&["pipeline", "check", p.to_str().unwrap()]);
    assert!(out.status.success(), "{}", out_text(&out));
}

/// Point 1: an unbounded run (`--loop`) with `--summary-json` and `--summary-every 1` is read
/// while it runs: every read parses (the file is replaced in one step), says `running`, its
/// counts only grow, and the last minute's window moves; without a terminal a log line goes
/// out per report; SIGTERM ends it exit 0 with the final summary (no longer running).
#[test]
fn a_run_that_never_ends_reports_while_it_runs() {
    let ns = unique_namespace("yreport");
    let dir = temp_dir("yreport");
    let p = paced(&ns, &dir, 20, &["--loop", "--end", "30"]);
    let summary = p.with_extension("json");
    let launcher = Proc::spawn(
        std::process::Command::new(bin("gcnloc"))
            .arg("run")
            .arg(&p)
            .arg("--summary-json")
            .arg(&summary)
            .args(["--summary-every", "1"]),
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let (mut reads, mut last_count, mut windows) = (0, 0u64, Vec::new());
    while reads < 40 {
        assert!(
            std::time::Instant::now() < deadline,
            "{reads} reads of {}",
            summary.display()
        );
        std::thread::sleep(Duration::from_millis(150));
        let Ok(text) = std::fs::read_to_string(&summary) else {
            continue;
        };
        let v: Value =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("read {reads}: {e}: {text}"));
        reads += 1;
        assert_eq!(v["running"], true, "{v}");
        let received = u64_of(topic_row(&v, "frame/canny"), "received");
        assert!(
            received >= last_count,
            "counts went back: {received} < {last_count}"
        );
        last_count = received;
        assert_eq!(u64_of(topic_row(&v, "frame/canny"), "lost"), 0, "{v}");
        windows.push(f64_of(&v, "elapsed_s"));
    }
    windows.dedup();
    assert!(windows.len() >= 3, "the reports did not move: {windows:?}");
    assert!(last_count > 40, "{last_count}");
    let out = launcher.terminate(Duration::from_secs(60));
    let all = out_text(&out);
    assert_eq!(out.status.code(), Some(0), "{all}");
    let v = read_json(&summary);
    assert!(v.get("running").is_none(), "{v}");
    assert_eq!(v["outcome"], "exact", "{v}");
    let last = &v["last_minute"];
    let canny = array(last, "topics")
        .iter()
        .find(|t| t["topic"] == "frame/canny")
        .unwrap_or_else(|| panic!("{last}"));
    assert!(u64_of(canny, "received") > 0, "{last}");
    assert!(
        all.contains("gcnloc run: ") && all.contains(" s, exact so far: frame/"),
        "{all}"
    );
    assert_no_shm_left(&ns);
}

/// The reports while a run goes on do not call a topic silent before its first message could
/// have come: the graph of a W = 10 view sequence waits for ten frames (two seconds at
/// 5 frames/s), and until the stall window (10 s) has passed a topic that carried nothing yet
/// is on its way, not lost. Every report of a run that ends exact says "exact so far", those
/// made before the first graph too (there is at least one: frames without a graph).
#[test]
fn reports_before_the_first_graph_do_not_call_the_run_degraded() {
    let live = live_run();
    let ns = unique_namespace("ysettle");
    let dir = temp_dir("ysettle");
    let services = &live.services;
    let (v, err) = run_pipeline(
        &dir,
        &format!(
            "namespace = {:?}\n{services}[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--map\", {:?}, \"--rate\", \"5\", \"--end\", \"30\"]\n",
            ns.as_str(),
            live.winter,
            live.summer
        ),
        &["--summary-every", "0.5"],
    );
    assert_eq!(v["outcome"], "exact", "{v}\n{err}");
    // `gcnloc run: 1 s, exact so far: frame/canny 5 (0 lost; …); …; graph 0 (0 lost; …)`
    let count = |line: &str, topic: &str| -> Option<u64> {
        let at = line.find(&format!(" {topic} "))? + topic.len() + 2;
        line[at..].split(' ').next()?.parse().ok()
    };
    let reports: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("gcnloc run: ") && l.contains(" s, "))
        .collect();
    let before_graphs = reports
        .iter()
        .filter(|l| count(l, "frame/rgb").is_some_and(|n| n > 0) && count(l, "graph") == Some(0))
        .count();
    assert!(
        before_graphs > 0,
        "no report between the first frame and the first graph:\n{err}"
    );
    for l in &reports {
        assert!(l.contains(" s, exact so far: "), "{l}\n{err}");
    }
    assert_no_shm_left(&ns);
}

/// Whether this process may set SCHED_FIFO at `priority` (CAP_SYS_NICE, or RLIMIT_RTPRIO).
fn may_run_real_time(priority: u64) -> bool {
    let status = read_text("/proc/self/status");
    let caps = status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
        .unwrap_or(0);
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit(2) writes the struct it is given.
    unsafe { libc::getrlimit(libc::RLIMIT_RTPRIO, &mut r) };
    caps & (1 << 23) != 0 || r.rlim_cur >= priority
}

/// Point 4: an entry with `cpus`, `priority` and `lock_memory` runs with that affinity, that
/// policy and its memory locked (read back from /proc and sched_getscheduler); a priority the
/// user may not give (CAP_SYS_NICE dropped with util-linux's `setpriv`, RLIMIT_RTPRIO 0) and
/// a CPU the machine does not have are refused before anything starts, exit 2, naming the
/// limit.
#[test]
fn an_entry_runs_on_its_cpus_at_its_priority_and_what_may_not_be_is_refused() {
    let ns = unique_namespace("ysched");
    let dir = temp_dir("ysched");
    let p = paced(&ns, &dir, 20, &["--end", "120"]);
    let text = read_text(&p).replace(
        "name = \"canny\"\n",
        "name = \"canny\"\ncpus = [0]\npriority = 10\nlock_memory = true\n",
    );
    write_text(&p, &text);
    if may_run_real_time(10) {
        let watch = StatsWatch::open(&ns);
        let launcher = launch(&p, &[]);
        let canny = watch
            .wait_for("canny", Duration::from_secs(60), |m| {
                m.service_name() == "canny" && m.processed > 0
            })
            .pid;
        let status = read_text(format!("/proc/{canny}/status"));
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(&format!("{name}:")))
                .unwrap_or_else(|| panic!("no {name} in {status}"))
                .trim()
                .to_string()
        };
        assert_eq!(field("Cpus_allowed_list"), "0", "{status}");
        let locked = field("VmLck");
        let locked: u64 = locked
            .trim_end_matches(" kB")
            .trim()
            .parse()
            .unwrap_or_else(|e| panic!("VmLck {locked:?} of process {canny}: {e}"));
        assert!(locked > 0, "{status}");
        let pid = canny as libc::pid_t;
        // SAFETY: sched_getscheduler(2) and sched_getparam(2) read a live process's policy.
        let (policy, priority) = unsafe {
            let mut param: libc::sched_param = std::mem::zeroed();
            libc::sched_getparam(pid, &mut param);
            (libc::sched_getscheduler(pid), param.sched_priority)
        };
        assert_eq!((policy, priority), (libc::SCHED_FIFO, 10));
        drop(watch);
        let out = launcher.finish(Duration::from_secs(60));
        let said = out_text(&out);
        assert_eq!(out.status.code(), Some(0), "{said}");
        // The launcher says how it runs, as the kernel has it.
        assert!(
            said.contains(&format!(
                "canny#0 (pid {canny}) runs on CPUs 0, SCHED_FIFO 10, its memory locked as it \
                 starts (asked: CPUs [0], SCHED_FIFO 10, memory locked)"
            )),
            "{said}"
        );
        // And `pipeline check` shows what the file asks, in its table and its JSON.
        let check = |extra: &[&str]| {
            let out = output_of(
                std::process::Command::new(bin("gcnloc"))
                    .args(["pipeline", "check"])
                    .arg(&p)
                    .args(extra),
            );
            assert!(out.status.success(), "{}", out_text(&out));
            gcnloc_tests::text(&out.stdout)
        };
        let table = check(&[]);
        assert!(
            table.contains("scheduling:\n  canny: CPUs [0], SCHED_FIFO 10, memory locked\n"),
            "{table}"
        );
        let json = parse_json("pipeline check --json", check(&["--json"]).as_bytes());
        let canny = array(&json, "nodes")
            .iter()
            .find(|n| n["name"] == "canny")
            .unwrap_or_else(|| panic!("no canny in {json}"));
        assert_eq!(
            canny["sched"],
            serde_json::json!({"cpus": [0], "priority": 10, "lock_memory": true}),
            "{json}"
        );
    }
    // Without CAP_SYS_NICE and with RLIMIT_RTPRIO 0: refused, naming the limit.
    let out = output_of(
        std::process::Command::new("setpriv")
            .args([
                "--inh-caps=-sys_nice",
                "--bounding-set=-sys_nice",
                "prlimit",
                "--rtprio=0",
            ])
            .arg(bin("gcnloc"))
            .arg("run")
            .arg(&p),
    );
    let said = out_text(&out);
    assert_eq!(out.status.code(), Some(2), "{said}");
    assert!(
        said.contains("priority = 10") && said.contains("RLIMIT_RTPRIO"),
        "{said}"
    );
    // A CPU this machine does not have, in `pipeline check` as in `run`.
    write_text(&p, text.replace("cpus = [0]", "cpus = [4096]"));
    let out = output_of(
        std::process::Command::new(bin("gcnloc"))
            .args(["pipeline", "check"])
            .arg(&p),
    );
    let said = out_text(&out);
    assert_eq!(out.status.code(), Some(2), "{said}");
    assert!(
        said.contains("cpus = [4096]: this machine has CPUs 0 to"),
        "{said}"
    );
    assert_no_shm_left(&ns);
}

/// Point 2, the suite's short version of `gcnloc bench soak --minutes 30`: 20 s of the live
/// pipeline (map and default student from the bundled summer frames, the winter frames looped
/// at 10 Hz, their own 64x32) stopped by SIGTERM. Every process of the pipeline is sampled at
/// the three marks, the run ends exact with exit 0, every minute row has poses, and nothing
/// leaks that must not: each process's open fds and the namespace's /dev/shm files and their
/// sizes are the same at the end as after the warm-up, and no file holds more than its size
/// (memory growth is the bench's to report, not a test's).
#[test]
fn a_short_soak_stops_exact_and_its_fds_and_shared_memory_stay_flat() {
    let dir = temp_dir("soak");
    let out = gcnloc(&[
        "bench",
        "soak",
        "--minutes",
        "0.34",
        "--size",
        "64x32",
        "--rate",
        "10",
        "--json",
        "--dir",
        dir.to_str().unwrap_or_default(),
    ]);
    assert!(out.status.success(), "{}", out_text(&out));
    let v = parse_json("bench soak --json", &out.stdout);
    assert_eq!(
        (str_of(&v, "outcome"), v["exit_code"].as_i64()),
        ("exact", Some(0)),
        "{v}"
    );
    assert_eq!(u64_of(&v, "lost"), 0, "{v}");
    assert!(
        u64_of(&v, "frames") >= 150 && u64_of(&v, "poses") > 0,
        "{v}"
    );
    let marks: Vec<f64> = array(&v, "marks_s")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert!(
        marks.len() == 3 && marks[0] < marks[1] && marks[1] < marks[2],
        "{v}"
    );
    assert!(marks[2] >= 20.0, "{v}");
    let processes: Vec<&str> = array(&v, "processes")
        .iter()
        .map(|p| str_of(p, "process"))
        .collect();
    // The shipped pipeline's processes (pipelines/localize.toml: the student reads HOG's and
    // the CNN's RGB lists, so no canny runs).
    for p in ["launcher", "source#0", "teacher#0", "graph#0", "gcn#0"] {
        assert!(processes.contains(&p), "{p} not sampled: {v}");
    }
    assert!(!processes.contains(&"canny#0"), "{v}");
    for p in array(&v, "processes") {
        let rss: Vec<u64> = array(p, "rss_kb")
            .iter()
            .filter_map(Value::as_u64)
            .collect();
        assert!(rss.len() == 3 && rss.iter().all(|&kb| kb > 1000), "{p}");
        let fds = array(p, "fds");
        assert_eq!(fds[1], fds[2], "{p}");
    }
    assert_eq!(v["fds_flat"], true, "{v}");
    let shm: Vec<u64> = array(&v, "shm_bytes")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    let reserved: Vec<u64> = array(&v, "shm_reserved_bytes")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    let files: Vec<u64> = array(&v, "shm_files")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    // Flat: no segment made or grown after the warm-up, and none holding more than it
    // reserves (a pool's slot used for the first time may touch pages it had reserved).
    assert!(shm[0] > 0 && files[1] == files[2], "{v}");
    assert!(reserved[1] == reserved[2], "{v}");
    assert!(shm.iter().zip(&reserved).all(|(held, r)| held <= r), "{v}");
    assert_eq!(v["shm_flat"], true, "{v}");
    let minutes = array(&v, "per_minute");
    assert!(!minutes.is_empty(), "{v}");
    assert!(minutes.iter().all(|m| u64_of(m, "poses") > 0), "{v}");
}
