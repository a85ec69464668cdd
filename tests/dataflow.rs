//! The dataflow is data (issue 25): every process declares its ports, the launcher plans the
//! pipeline from them, refuses a mis-wired one before anything starts, and an observer never
//! holds the pipeline back. Real processes, the bundled frames, a map built and trained here.

use gcnloc_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

/// A folder laid out like the repository for the shipped pipeline files (`pipelines/`,
/// `maps/`, `data`, `clients`, `.venv`), with maps of the first 60 summer frames (RGB and
/// Canny) and their default students: `maps/summer.gcnloc` described by HOG and the shipped
/// CNN, its student reading each one's RGB lists (what `scripts/demo.sh` makes, smaller),
/// and `maps/summer-hog.gcnloc` by HOG alone, its student reading RGB and Canny (the outside
/// teacher's of docs/clients.md).
fn demo_tree() -> &'static PathBuf {
    static TREE: OnceLock<PathBuf> = OnceLock::new();
    TREE.get_or_init(|| {
        let root = temp_dir("dataflow-tree");
        let summer = first_60("summer", "dataflow");
        let s = format!("nordland:{}", summer.display());
        std::fs::create_dir_all(root.join("maps")).unwrap();
        std::fs::create_dir_all(root.join("pipelines")).unwrap();
        let map = root.join("maps/summer.gcnloc");
        let m = map.to_str().unwrap();
        let cnn = format!(
            "onnx:{},size=64x32,l2",
            repo().join("models/nordland-cnn.onnx").display()
        );
        gcnloc(&[
            "build-map",
            &s,
            "--attributes",
            "rgb,canny",
            "--teacher",
            "hog",
            "--teacher",
            &cnn,
            "--out",
            m,
        ]);
        gcnloc(&[
            "train",
            &s,
            "--map",
            m,
            "--student-attributes",
            "rgb",
            "--no-cache",
        ]);
        let hog = root.join("maps/summer-hog.gcnloc");
        let h = hog.to_str().unwrap();
        gcnloc(&["build-map", &s, "--attributes", "rgb,canny", "--out", h]);
        gcnloc(&["train", &s, "--map", h, "--no-cache"]);
        // pipelines/ros.toml's map, a drive's bag's (docs/ros2.md), built by HOG alone.
        std::os::unix::fs::symlink(&hog, root.join("maps/route.gcnloc")).unwrap();
        for link in ["data", "clients", ".venv"] {
            std::os::unix::fs::symlink(repo().join(link), root.join(link)).unwrap();
        }
        for entry in std::fs::read_dir(repo().join("pipelines")).unwrap() {
            let path = entry.unwrap().path();
            std::fs::copy(
                &path,
                root.join("pipelines").join(path.file_name().unwrap()),
            )
            .unwrap();
        }
        root
    })
}

fn check(pipeline: &Path, how: &[&str]) -> std::process::Output {
    Command::new(bin("gcnloc"))
        .args(["pipeline", "check"])
        .arg(pipeline)
        .args(how)
        .output()
        .unwrap()
}

/// Every shipped pipeline checks; its JSON lists the edges, each from the entry that
/// declares the topic as an output to one that declares it as an input; its `--dot`
/// renders with Graphviz.
#[test]
fn every_shipped_pipeline_checks_lists_its_edges_and_draws() {
    let tree = demo_tree();
    let mut checked = Vec::new();
    for entry in std::fs::read_dir(tree.join("pipelines")).unwrap() {
        let file = entry.unwrap().path();
        let out = check(&file, &["--json"]);
        assert!(
            out.status.success(),
            "{}: {}",
            file.display(),
            text(&out.stderr)
        );
        let plan = parse_json(
            &format!("pipeline check {} --json", file.display()),
            &out.stdout,
        );
        let nodes = array(&plan, "nodes");
        let declares = |name: &Value, topic: &Value, direction: &str| {
            nodes.iter().any(|n| {
                n["name"] == *name
                    && array(n, "ports")
                        .iter()
                        .any(|p| p["topic"] == *topic && p["direction"] == direction)
            })
        };
        let edges = array(&plan, "edges");
        assert!(!edges.is_empty(), "{}: {plan}", file.display());
        for e in edges {
            assert!(declares(&e["from"], &e["topic"], "output"), "{e}");
            assert!(declares(&e["to"], &e["topic"], "input"), "{e}");
        }
        let dot = check(&file, &["--dot"]);
        assert!(dot.status.success(), "{}", text(&dot.stderr));
        let mut render = Command::new("dot")
            .arg("-Tsvg")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("Graphviz dot (scripts/setup.sh installs it)");
        use std::io::Write as _;
        render.stdin.take().unwrap().write_all(&dot.stdout).unwrap();
        let svg = render.wait_with_output().unwrap();
        assert!(svg.status.success(), "{}", text(&svg.stderr));
        assert!(text(&svg.stdout).contains("<svg"), "{}", file.display());
        checked.push((
            file.file_name().unwrap().to_string_lossy().into_owned(),
            plan,
        ));
    }
    // The localizer: the map's default student reads the teacher's nearest images.
    let (_, localize) = checked
        .iter()
        .find(|(n, _)| n == "localize.toml")
        .expect("pipelines/localize.toml among the shipped pipelines");
    let edge = |topic: &str, from: &str, to: &str| {
        array(localize, "edges")
            .iter()
            .any(|e| e["topic"] == topic && e["from"] == from && e["to"] == to)
    };
    // One teacher process publishes both teachers' RGB lists, which the student reads.
    assert!(edge("images/rgb", "teacher", "graph"), "{localize}");
    assert!(edge("images/rgb@2", "teacher", "graph"), "{localize}");
    assert!(edge("graph", "graph", "gcn"), "{localize}");
    // It runs only what the default student reads (issue 29): nothing needless, no Canny,
    // no segment.
    assert_eq!(localize["needless"], serde_json::json!([]), "{localize}");
    assert!(!edge("images/canny", "teacher", "graph"), "{localize}");
    assert!(!edge("frame/segment", "segment", "teacher"), "{localize}");
    // The K = 3 localizer's canny and segment entries feed nothing the default student
    // reads: said.
    let (_, k3) = checked
        .iter()
        .find(|(n, _)| n == "localize-k3.toml")
        .expect("pipelines/localize-k3.toml among the shipped pipelines");
    assert_eq!(
        k3["needless"],
        serde_json::json!(["canny", "segment"]),
        "{k3}"
    );
    // Its teacher ranks Canny (the tree's map has no segmentation) for the table, and
    // publishes the nearest map images of what the student reads only: RGB, under each
    // teacher.
    let teacher = array(k3, "nodes")
        .iter()
        .find(|n| n["name"] == "teacher")
        .expect("a teacher node");
    let outputs: Vec<&str> = array(teacher, "ports")
        .iter()
        .filter(|p| p["direction"] == "output")
        .filter_map(|p| p["topic"].as_str())
        .collect();
    for topic in ["rank/rgb", "rank/canny", "images/rgb", "images/rgb@2"] {
        assert!(outputs.contains(&topic), "{topic}: {outputs:?}");
    }
    for topic in ["images/canny", "images/canny@2"] {
        assert!(!outputs.contains(&topic), "{topic}: {outputs:?}");
    }
    assert!(
        checked.len() >= 6,
        "{:?}",
        checked.iter().map(|c| &c.0).collect::<Vec<_>>()
    );
}

/// docs/clients.md's outside teacher (the pipeline block, read from the doc's own text) checks
/// against a map like the demo's: it publishes what the default student reads. The same entry
/// publishing only `rank/rgb` is refused before anything starts, naming images/rgb (the
/// default student reads it) and who could produce it.
#[test]
fn the_documented_outside_teacher_checks_and_one_without_image_lists_is_refused() {
    let tree = demo_tree();
    let doc = std::fs::read_to_string(repo().join("docs/clients.md")).unwrap();
    let start = doc
        .find("```toml\n[[service]]\nname = \"py-teacher\"")
        .expect("the outside teacher's pipeline in docs/clients.md");
    let block = &doc[start + "```toml\n".len()..];
    let block = &block[..block
        .find("```")
        .expect("the end of the toml block in docs/clients.md")];
    // The doc's pipeline is the one shipped.
    let shipped = std::fs::read_to_string(repo().join("pipelines/outside-teacher.toml")).unwrap();
    assert!(
        shipped.contains(block),
        "docs/clients.md's outside teacher is not pipelines/outside-teacher.toml's"
    );
    let ns = unique_namespace("docteacher");
    let file = tree.join("pipelines/outside-teacher.toml");
    std::fs::write(&file, format!("namespace = {:?}\n{block}", ns.as_str())).unwrap();
    let out = check(&file, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let outputs = "outputs = [\"rank/rgb\", \"rank/canny\", \"images/rgb\", \"images/canny\"]";
    assert!(block.contains(outputs), "{block}");
    let only_ranks = block.replace(outputs, "outputs = [\"rank/rgb\"]").replace(
        "inputs = [\"frame/rgb\", \"frame/canny\"]",
        "inputs = [\"frame/rgb\"]",
    );
    let file = tree.join("pipelines/ranks-only-teacher.toml");
    std::fs::write(
        &file,
        format!("namespace = {:?}\n{only_ranks}", ns.as_str()),
    )
    .unwrap();
    let out = Proc::spawn(Command::new(bin("gcnloc")).arg("run").arg(&file))
        .finish(Duration::from_secs(60));
    let err = refused_with(&out, "service \"graph\" reads images/rgb");
    assert!(
        err.contains("reads it") && err.contains("the teacher with --images K"),
        "{err}"
    );
    // Nothing was started: no process of the pipeline left anything behind.
    assert_no_shm_left(&ns);
}

/// A pipeline whose producers publish nothing the readers need is refused at start, naming
/// the entry, the topic and who could produce it: a teacher with `--images 0` under the
/// default student, a graph of rank/depth nobody ranks.
#[test]
fn inputs_nobody_produces_are_refused_before_anything_starts() {
    let tree = demo_tree();
    let m = tree.join("maps/summer.gcnloc");
    let m = m.to_str().unwrap();
    let winter = format!("nordland:{}", nordland("winter").display());
    let cases = [
        (
            format!("[[service]]\nname = \"teacher\"\nargs = [\"--map\", {m:?}, \"--images\", \"0\"]\n[[service]]\nname = \"graph\"\nargs = [\"--map\", {m:?}]\n[[service]]\nname = \"gcn\"\nargs = [\"--map\", {m:?}]\n"),
            "service \"graph\" reads images/rgb",
        ),
        (
            format!("[[service]]\nname = \"teacher\"\nargs = [\"--map\", {m:?}]\n[[service]]\nname = \"graph\"\nargs = [\"--attributes\", \"rgb,depth\", \"--dim\", \"8\"]\n"),
            "service \"graph\" reads rank/depth (--attributes)",
        ),
    ];
    for (i, (services, expect)) in cases.iter().enumerate() {
        let ns = unique_namespace(&format!("noproducer{i}"));
        let file = tree.join(format!("pipelines/noproducer{i}.toml"));
        std::fs::write(
            &file,
            format!(
                "namespace = {:?}\n{services}[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {winter:?}, \"--end\", \"10\"]\n",
                ns.as_str()
            ),
        )
        .unwrap();
        let out = Proc::spawn(Command::new(bin("gcnloc")).arg("run").arg(&file))
            .finish(Duration::from_secs(60));
        refused_with(&out, expect);
        assert_no_shm_left(&ns);
    }
}

/// An observer entry, an outside program with inputs and no outputs (here gcnloc's own
/// recorder started as a `command`, reading lossy), runs under the launcher beside the
/// pipeline: the run is exact and the observer saw the frames.
#[test]
fn an_observer_entry_with_no_outputs_runs() {
    let dir = temp_dir("observer");
    let ns = unique_namespace("observer");
    let file = dir.join("seen.mcap");
    let toml = format!(
        "namespace = {:?}\n[[service]]\nname = \"logger\"\ncommand = [{:?}, \"record\", \"--out\", {:?}, \"--topics\", \"frame/canny\", \"--lossy\"]\ninputs = [{{ topic = \"frame/canny\", policy = \"lossy\", required = false }}]\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {:?}, \"--end\", \"20\"]\n",
        ns.as_str(),
        bin("gcnloc"),
        file,
        format!("nordland:{}", nordland("summer").display())
    );
    let (summary, _) = run_pipeline(&dir, &toml, &[]);
    assert_eq!(summary["outcome"], "exact", "{summary}");
    assert_eq!(
        summary_row(&summary, "topics", "topic", "frame/canny")["received"],
        20,
        "{summary}"
    );
    let size = std::fs::metadata(&file).map_or(0, |m| m.len());
    assert!(size > 1000, "the observer recorded {size} bytes");
    assert_no_shm_left(&ns);
}

/// Starts `gcnloc run` on canny and the source (the first `frames` bundled summer frames at 40
/// frames/s, blocking: a full blocking reader holds the source back) with `--stall-after 2`;
/// returns the launcher and its pipeline file ([`launch_summary`] reads its summary).
fn paced_canny_run(
    dir: &Path,
    ns: &gcnloc_contract::topics::Namespace,
    frames: usize,
) -> (Proc, PathBuf) {
    let dataset = format!("nordland:{}", nordland("summer").display());
    let toml = format!(
        "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [\"--dataset\", {dataset:?}, \"--end\", \"{frames}\", \"--rate\", \"40\", \"--backpressure\", \"block\"]\n",
        ns.as_str()
    );
    let pipeline = dir.join("p.toml");
    std::fs::write(&pipeline, toml).unwrap();
    (launch(&pipeline, &["--stall-after", "2"]), pipeline)
}

/// A viewer that stops (SIGSTOP) for 2 s while the pipeline runs, its buffers full: writers
/// skip it, the run is exact and exits 0, and what the viewer missed is its own count (a
/// blocking reader stopped so would hold its writers back and miss nothing: `--stall-after
/// 2` would call the source stalled and the run degraded).
#[test]
fn a_stopped_viewer_never_holds_the_pipeline_back() {
    let dir = temp_dir("viewer");
    let ns = unique_namespace("viewer");
    let port = free_tcp_port();
    let viewer = Proc::spawn(
        Command::new(bin("gcnloc"))
            .args([
                "view",
                "--namespace",
                ns.as_str(),
                "--topics",
                "frame/rgb,frame/canny",
            ])
            .args(["--listen", &format!("127.0.0.1:{port}")]),
    );
    std::thread::sleep(Duration::from_millis(500));
    let (run, pipeline) = paced_canny_run(&dir, &ns, 200);
    // The viewer takes the first frames (so it is attached to both writers), then stops for
    // 2 s with its buffers full (80 frames at 40 frames/s), then goes on: the frames after the
    // pause tell it how many it missed.
    std::thread::sleep(Duration::from_millis(2500));
    // SAFETY: signals to a child this test started.
    unsafe { libc::kill(viewer.pid() as i32, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(2000));
    unsafe { libc::kill(viewer.pid() as i32, libc::SIGCONT) };
    let out = run.finish(Duration::from_secs(120));
    let seen = viewer.terminate(Duration::from_secs(10));
    let summary = launch_summary(&pipeline);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{summary}\n{}",
        text(&out.stderr)
    );
    assert_eq!(summary["outcome"], "exact", "{summary}");
    for topic in ["frame/rgb", "frame/canny"] {
        assert_eq!(
            summary_row(&summary, "topics", "topic", topic)["lost"],
            0,
            "{summary}"
        );
    }
    let said = text(&seen.stderr);
    let line = said
        .lines()
        .rev()
        .find(|l| l.starts_with("gcnloc view: ") && l.contains(" taken, "))
        .unwrap_or_else(|| panic!("no status line: {said}"));
    // `frame/rgb 40 taken, 20 skipped; frame/canny …`: the skipped counts.
    let skipped: u64 = line
        .split(" skipped")
        .filter_map(|part| part.rsplit(' ').next()?.parse::<u64>().ok())
        .sum();
    assert!(skipped > 0, "{said}");
    assert_no_shm_left(&ns);
}

/// Refused before anything starts, each naming what is wrong: a `--summary-json` into a
/// folder that does not exist (it used to fail after the whole run), an outside entry that
/// declares the source's `frame/rgb` as its output (a second writer), and outside entries
/// that read each other in a cycle (it used to time out waiting for readiness, the cycle
/// never named).
#[test]
fn a_missing_summary_folder_a_second_writer_and_a_cycle_are_refused_at_start() {
    let dir = temp_dir("refused");
    let dataset = format!("nordland:{}", nordland("summer").display());
    let source = format!(
        "[[service]]\nname = \"source\"\nargs = [\"--dataset\", {dataset:?}, \"--end\", \"5\"]\n"
    );
    let run = |name: &str, toml: String, extra: &[&str]| {
        let ns = unique_namespace(name);
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, format!("namespace = {:?}\n{toml}", ns.as_str())).unwrap();
        let out = Proc::spawn(
            Command::new(bin("gcnloc"))
                .arg("run")
                .arg(&file)
                .args(extra),
        )
        .finish(Duration::from_secs(60));
        assert_no_shm_left(&ns);
        out
    };
    let missing = dir.join("no/such/folder/summary.json");
    let out = run(
        "summary",
        source.clone(),
        &["--summary-json", missing.to_str().unwrap()],
    );
    refused_with(&out, "the folder");
    assert!(
        text(&out.stderr).contains("no/such/folder"),
        "{}",
        text(&out.stderr)
    );
    let out = run(
        "writer",
        format!("{source}[[service]]\nname = \"fake-camera\"\ncommand = [\"sleep\", \"30\"]\noutputs = [\"frame/rgb\"]\n"),
        &[],
    );
    refused_with(
        &out,
        "frame/rgb would have two writers, \"source\" and \"fake-camera\"",
    );
    let out = run(
        "cycle",
        format!(
            "{source}[[service]]\nname = \"a\"\ncommand = [\"sleep\", \"30\"]\ninputs = [\"frame/rgb\", \"graph\"]\noutputs = [\"rank/rgb\"]\n\
             [[service]]\nname = \"b\"\ncommand = [\"sleep\", \"30\"]\ninputs = [\"rank/rgb\"]\noutputs = [\"graph\"]\n"
        ),
        &[],
    );
    refused_with(&out, "in a cycle: a → (rank/rgb) → b → (graph) → a");
}

/// A blocking reader outside the pipeline (`gcnloc record` started by hand) that stops
/// (SIGSTOP) holds the pipeline back: the launcher says which reader it waits for and does
/// not kill the healthy writer; once the recorder goes on, the run ends exact. A recorder
/// killed with SIGKILL instead is released within a second (its ports cleaned up), and the
/// run goes on, exact, no writer restarted.
#[test]
fn an_outside_reader_that_stops_or_dies_never_gets_a_healthy_writer_killed() {
    for (case, sig) in [("stop", libc::SIGSTOP), ("kill", libc::SIGKILL)] {
        let dir = temp_dir(&format!("outside-{case}"));
        let ns = unique_namespace(&format!("outside{case}"));
        let recorder = Proc::spawn(
            Command::new(bin("gcnloc"))
                .args([
                    "record",
                    "--namespace",
                    ns.as_str(),
                    "--topics",
                    "frame/rgb",
                ])
                .arg("--out")
                .arg(dir.join("r.mcap")),
        );
        std::thread::sleep(Duration::from_millis(500));
        let (run, pipeline) = paced_canny_run(&dir, &ns, 120);
        std::thread::sleep(Duration::from_millis(1500));
        // SAFETY: signals to a child this test started.
        unsafe { libc::kill(recorder.pid() as i32, sig) };
        if sig == libc::SIGSTOP {
            // Longer than --stall-after: the launcher has had the time to judge the source.
            std::thread::sleep(Duration::from_secs(5));
            unsafe { libc::kill(recorder.pid() as i32, libc::SIGCONT) };
        }
        let out = run.finish(Duration::from_secs(120));
        let err = text(&out.stderr);
        let v = launch_summary(&pipeline);
        assert_eq!(out.status.code(), Some(0), "{case}: {v}\n{err}");
        assert_eq!(v["outcome"], "exact", "{case}: {v}");
        if sig == libc::SIGSTOP {
            assert!(
                err.contains("for a reader outside the pipeline: frame/rgb")
                    && err.contains("record-0 (pid"),
                "{err}"
            );
        }
        let _ = recorder.terminate(Duration::from_secs(10));
        assert_no_shm_left(&ns);
    }
}
