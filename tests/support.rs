//! Helpers for the multi-process tests: where the binaries are, unique namespaces, the
//! pipeline's files in /dev/shm, and children that are killed when a test fails.

use gcnloc_contract::messages::{FrameHeader, StatsMessage};
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_transport::runtime::{create_node, StatsReader};
use gcnloc_transport::transport::{file_prefix, Backpressure, FrameOutput, Wake};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A workspace binary (`gcnloc`, `gcnloc-source`, ...), built by `cargo build --workspace`
/// into the same target folder as this test.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe.parent().and_then(Path::parent).expect("target folder");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: run `cargo build --workspace` before the tests (scripts/test.sh does)",
        path.display()
    );
    path
}

/// Runs `gcnloc args…` and asserts that it succeeded (its stderr in the failure message).
pub fn gcnloc(args: &[&str]) -> Output {
    let out = Command::new(bin("gcnloc"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run gcnloc {args:?}: {e}"));
    assert!(
        out.status.success(),
        "gcnloc {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `cmd` to its end and returns its output, or a failure naming the program that could
/// not be started.
pub fn output_of(cmd: &mut Command) -> Output {
    cmd.output()
        .unwrap_or_else(|e| panic!("cannot run {:?}: {e}", cmd.get_program()))
}

/// The text of a file (a test's own, the repository's, /proc's), or a failure naming it.
pub fn read_text(path: impl AsRef<Path>) -> String {
    let path = path.as_ref();
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// A test's file's bytes, or a failure that names it.
pub fn read_bytes(path: impl AsRef<Path>) -> Vec<u8> {
    let path = path.as_ref();
    std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// Writes a test's file, or fails naming it.
pub fn write_text(path: impl AsRef<Path>, text: impl AsRef<[u8]>) {
    let path = path.as_ref();
    std::fs::write(path, text).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
}

/// Writes at `path` a pipeline of namespace `ns`: canny, and a source of the bundled summer
/// frames with `source_args` beside the dataset (`--rate`, `--end`, `--loop`, …).
pub fn canny_on_summer(path: &Path, ns: &Namespace, source_args: &[&str]) {
    let summer = format!("nordland:{}", nordland("summer").display());
    let args: Vec<String> = ["--dataset", summer.as_str()]
        .iter()
        .chain(source_args)
        .map(|a| format!("{a:?}"))
        .collect();
    write_text(
        path,
        format!(
            "namespace = {:?}\n[[service]]\nname = \"canny\"\n[[service]]\nname = \"source\"\nargs = [{}]\n",
            ns.as_str(),
            args.join(", ")
        ),
    );
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The bundled Nordland season folder.
pub fn nordland(season: &str) -> PathBuf {
    repo().join("data/nordland").join(season)
}

/// A namespace no other test (or test run) uses.
pub fn unique_namespace(tag: &str) -> Namespace {
    let n = format!("t{}{}", std::process::id(), tag);
    Namespace::new(&n).expect("valid test namespace")
}

/// A fresh temporary folder for one test, `gcnloc-test-<pid>-<tag>` in the system's temporary
/// folder. It is left when the test ends (a failed test's files are there to look at) until
/// the next test process starts: the first call in a test process removes the folders of test
/// processes that are gone ([`remove_dead_runs_folders`]), so /tmp keeps the folders of the
/// last test binary that made any, not every run's (two runs had left 988 MB). Run one test
/// binary alone to keep its folders.
pub fn temp_dir(tag: &str) -> PathBuf {
    static SWEPT: std::sync::Once = std::sync::Once::new();
    SWEPT.call_once(|| remove_dead_runs_folders(&std::env::temp_dir()));
    let d = std::env::temp_dir().join(format!("gcnloc-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create temp dir");
    d
}

/// Removes the `gcnloc-test-<pid>-…` folders in `tmp` whose process is no longer running
/// (no `/proc/<pid>`); those of running test processes (another suite at the same time) stay.
pub fn remove_dead_runs_folders(tmp: &Path) {
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix("gcnloc-test-"))
            .and_then(|rest| rest.split('-').next())
            .and_then(|pid| pid.parse::<u32>().ok())
        else {
            continue;
        };
        let alive = Path::new("/proc").join(pid.to_string()).exists();
        if !alive && e.path().is_dir() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Names of the pipeline's files in /dev/shm.
pub fn shm_files(ns: &Namespace) -> Vec<String> {
    let prefix = file_prefix(ns);
    let mut v: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Asserts that the pipeline left nothing in /dev/shm (its last process removes even
/// iceoryx2's management file).
pub fn assert_no_shm_left(ns: &Namespace) {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let left = shm_files(ns);
        if left.is_empty() {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "files left in /dev/shm: {left:#?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A child process that is killed when dropped (a failing test leaves nothing running).
pub struct Proc(pub Option<Child>);

impl Proc {
    pub fn spawn(cmd: &mut Command) -> Self {
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn child process");
        Self(Some(child))
    }

    pub fn pid(&self) -> u32 {
        self.0.as_ref().map_or(0, |c| c.id())
    }

    /// Waits for the process to exit (killing it after `timeout`) and returns its output.
    pub fn finish(mut self, timeout: Duration) -> Output {
        let mut child = self.0.take().expect("child");
        let deadline = Instant::now() + timeout;
        while child.try_wait().expect("try_wait").is_none() {
            if Instant::now() > deadline {
                let _ = child.kill();
                let out = child.wait_with_output().expect("output");
                panic!(
                    "process did not exit within {timeout:?}; stderr:\n{}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        child.wait_with_output().expect("output")
    }

    /// Sends SIGTERM and waits for the exit.
    pub fn terminate(self, timeout: Duration) -> Output {
        // SAFETY: kill(2) on our own child.
        unsafe {
            libc::kill(self.pid() as libc::pid_t, libc::SIGTERM);
        }
        self.finish(timeout)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The test's own node in a pipeline: when it goes, it releases the namespace if nothing
/// else of the pipeline is alive (the test is then its last process).
pub struct TestNode {
    node: Option<iceoryx2::node::Node<iceoryx2::service::ipc::Service>>,
    ns: Namespace,
}

impl std::ops::Deref for TestNode {
    type Target = iceoryx2::node::Node<iceoryx2::service::ipc::Service>;
    fn deref(&self) -> &Self::Target {
        self.node.as_ref().expect("node")
    }
}

impl Drop for TestNode {
    fn drop(&mut self) {
        drop(self.node.take());
        gcnloc_transport::runtime::release_namespace(&self.ns);
    }
}

pub fn test_node(name: &str, ns: &Namespace) -> TestNode {
    TestNode {
        node: Some(create_node(name, ns).expect("node")),
        ns: ns.clone(),
    }
}

/// Reads the stats topic of a pipeline from the test process.
pub struct StatsWatch {
    reader: Option<StatsReader>,
    node: Option<iceoryx2::node::Node<iceoryx2::service::ipc::Service>>,
    ns: Namespace,
}

impl Drop for StatsWatch {
    fn drop(&mut self) {
        drop(self.reader.take());
        drop(self.node.take());
        gcnloc_transport::runtime::release_namespace(&self.ns);
    }
}

impl StatsWatch {
    pub fn open(ns: &Namespace) -> Self {
        let node = create_node("test-stats", ns).expect("node");
        let reader = StatsReader::open(&node, ns).expect("stats reader");
        Self {
            reader: Some(reader),
            node: Some(node),
            ns: ns.clone(),
        }
    }

    /// Waits until a stats message satisfies `pred` and returns it.
    pub fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&StatsMessage) -> bool,
    ) -> StatsMessage {
        let deadline = Instant::now() + timeout;
        loop {
            let reader = self.reader.as_ref().expect("stats reader");
            for m in reader.drain().expect("stats") {
                if pred(&m) {
                    return m;
                }
            }
            assert!(Instant::now() < deadline, "timed out waiting for {what}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Writes `toml` to `dir/p.toml`, runs `gcnloc run` on it with `--summary-json` and `extra`,
/// asserts that it succeeded, and returns the summary and the launcher's stderr.
pub fn run_pipeline(dir: &Path, toml: &str, extra: &[&str]) -> (serde_json::Value, String) {
    let (pipeline, summary) = (dir.join("p.toml"), dir.join("summary.json"));
    std::fs::write(&pipeline, toml).unwrap();
    let out = Proc::spawn(
        Command::new(bin("gcnloc"))
            .arg("run")
            .arg(&pipeline)
            .arg("--summary-json")
            .arg(&summary)
            .args(extra),
    )
    .finish(Duration::from_secs(180));
    let err = text(&out.stderr);
    assert!(out.status.success(), "{err}\n{}", text(&out.stdout));
    let v = read_json(&summary);
    (v, err)
}

/// Starts `gcnloc run PIPELINE --summary-json P.json EXTRA…` (the summary beside the file,
/// [`launch_summary`] reads it).
pub fn launch(pipeline: &Path, extra: &[&str]) -> Proc {
    let summary = pipeline.with_extension("json");
    let _ = std::fs::remove_file(&summary);
    Proc::spawn(
        Command::new(bin("gcnloc"))
            .arg("run")
            .arg(pipeline)
            .arg("--summary-json")
            .arg(&summary)
            .args(extra),
    )
}

/// The summary a [`launch`]ed run wrote.
pub fn launch_summary(pipeline: &Path) -> serde_json::Value {
    read_json(&pipeline.with_extension("json"))
}

/// JSON that a command printed or wrote (`what` names it), or a failure that shows it.
pub fn parse_json(what: &str, bytes: &[u8]) -> serde_json::Value {
    serde_json::from_slice(bytes).unwrap_or_else(|e| {
        panic!(
            "{what} is not JSON ({e}): {}",
            String::from_utf8_lossy(bytes)
        )
    })
}

/// The JSON file at `path` (a `--summary-json`, say).
pub fn read_json(path: &Path) -> serde_json::Value {
    let bytes =
        std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    parse_json(&path.display().to_string(), &bytes)
}

/// The array `key` of a JSON object, or a failure that shows the object.
pub fn array<'a>(v: &'a serde_json::Value, key: &str) -> &'a [serde_json::Value] {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("no array {key:?} in {v}"))
}

/// `v[key]` as a whole number, or a failure that shows `v` (JSON another program wrote).
pub fn u64_of(v: &serde_json::Value, key: impl serde_json::value::Index + std::fmt::Debug) -> u64 {
    let what = format!("{key:?}");
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("no whole number {what} in {v}"))
}

/// `v[key]` as a number, or a failure that shows `v`.
pub fn f64_of(v: &serde_json::Value, key: impl serde_json::value::Index + std::fmt::Debug) -> f64 {
    let what = format!("{key:?}");
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number {what} in {v}"))
}

/// `v[key]` as a string, or a failure that shows `v`.
pub fn str_of(v: &serde_json::Value, key: impl serde_json::value::Index + std::fmt::Debug) -> &str {
    let what = format!("{key:?}");
    match v[key].as_str() {
        Some(s) => s,
        None => panic!("no string {what} in {v}"),
    }
}

/// The row of a summary's `list` (`topics`, `services`) whose `key` is `name`.
pub fn summary_row<'a>(
    v: &'a serde_json::Value,
    list: &str,
    key: &str,
    name: &str,
) -> &'a serde_json::Value {
    v[list]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r[key] == name)
        .unwrap_or_else(|| panic!("no {name} in {list}: {v}"))
}

/// Asserts that a process exited 2 (bad input) saying `what`; returns its stderr.
pub fn refused_with(out: &Output, what: &str) -> String {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(what), "expected {what:?} in: {err}");
    err
}

/// Output as text, for assertions and failure messages.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A publisher of test frames on its own thread (blocking backpressure: the service may
/// wait for this test to read its outputs before it takes the next frame). It is opened
/// before the service starts, as the launcher starts readers before the source, with its
/// segment sized for the frames, and it lives until [`Feeder::finish`]: iceoryx2 loses a
/// sample whose publisher grew its segment and went away before the reader mapped it.
pub struct Feeder {
    frames: std::sync::mpsc::Sender<Vec<(FrameHeader, Vec<u8>)>>,
    thread: std::thread::JoinHandle<()>,
}

impl Feeder {
    pub fn open(ns: &Namespace, topic: Topic, frame_bytes: usize) -> Self {
        let ns = ns.clone();
        let (opened_tx, opened) = std::sync::mpsc::channel();
        let (frames, frames_rx) = std::sync::mpsc::channel::<Vec<(FrameHeader, Vec<u8>)>>();
        let thread = std::thread::spawn(move || {
            let node = create_node("test-feeder", &ns).unwrap();
            let out = FrameOutput::open(
                &node,
                &ns,
                topic,
                frame_bytes,
                Backpressure::Block,
                Wake::Park,
            )
            .unwrap();
            opened_tx.send(()).unwrap();
            while let Ok(batch) = frames_rx.recv() {
                for (h, pixels) in batch {
                    let mut loan = out.loan_bytes(h, pixels.len()).unwrap();
                    loan.pixels_mut().copy_from_slice(&pixels);
                    loan.send().unwrap();
                }
            }
            drop(out);
            drop(node);
            gcnloc_transport::runtime::release_namespace(&ns);
        });
        opened.recv().unwrap();
        Self { frames, thread }
    }

    pub fn feed(&self, frames: Vec<(FrameHeader, Vec<u8>)>) {
        self.frames.send(frames).unwrap();
    }

    /// Closes the publisher (after the test has read what it needs).
    pub fn finish(self) {
        drop(self.frames);
        self.thread.join().unwrap();
    }
}

/// The first 60 frames of a bundled season, in a Nordland folder of their own.
pub fn first_60(season: &str, tag: &str) -> std::path::PathBuf {
    let dir = temp_dir(&format!("{season}-{tag}"));
    let mut files: Vec<_> = std::fs::read_dir(nordland(season))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in &files[..60] {
        std::fs::copy(f, dir.join(f.file_name().unwrap())).unwrap();
    }
    dir
}

/// A TCP port of 127.0.0.1 free a moment ago (for a bridge's endpoint).
pub fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The Python of the environment scripts/setup.sh makes (`.venv`: the registry's iceoryx2,
/// mcap and websockets packages), which must be there.
pub fn venv_python() -> PathBuf {
    let python = repo().join(".venv/bin/python");
    assert!(
        python.is_file(),
        "{} is missing: run scripts/setup.sh (it makes the Python environment of the tests)",
        python.display()
    );
    python
}

/// What the registry's `mcap` package reads in an MCAP file (tests/python/read_mcap.py, in
/// the environment scripts/setup.sh makes), with Foxglove's classes where it has them.
pub fn read_mcap(file: &Path) -> serde_json::Value {
    let read = Command::new(venv_python())
        .arg(repo().join("tests/python/read_mcap.py"))
        .arg(file)
        .output()
        .unwrap();
    assert!(read.status.success(), "{}", text(&read.stderr));
    parse_json("read_mcap.py's output", &read.stdout)
}

/// The text of the first fenced block of `lang` in the repository's `doc` that contains
/// `needle` (a doc's example is the test's input, so the doc cannot drift).
pub fn doc_block(doc: &str, lang: &str, needle: &str) -> String {
    let text = std::fs::read_to_string(repo().join(doc)).unwrap();
    let fence = format!("```{lang}\n");
    text.split(&fence)
        .skip(1)
        .map(|rest| &rest[..rest.find("```").expect("a closed block")])
        .find(|block| block.contains(needle))
        .unwrap_or_else(|| panic!("{doc} has no {lang} block with {needle:?}"))
        .to_string()
}

/// `bash -euc script` in `dir` with the binaries under test first on the PATH: a doc's own
/// commands (`gcnloc …`, `gcnloc-teacher …`) run as a user would type them.
pub fn doc_script(script: &str, dir: &Path) -> Command {
    let path = format!(
        "{}:{}",
        bin("gcnloc").parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut c = Command::new("bash");
    c.args(["-euc", script]).current_dir(dir).env("PATH", path);
    c
}

/// Makes a test authority and certificates for `hosts` in `dir` with
/// scripts/make-certs.sh, and returns `dir`.
pub fn make_certs(dir: &Path, hosts: &[&str]) -> PathBuf {
    let out = Command::new(repo().join("scripts/make-certs.sh"))
        .arg(dir)
        .args(hosts)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    dir.to_path_buf()
}

/// The `args` of the entry `name` in a shipped pipeline file (pipelines/…), as a list (a
/// TOML array of plain strings reads as JSON).
pub fn shipped_args(pipeline: &str, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(repo().join(pipeline)).unwrap();
    let entry = &text[text
        .find(&format!("name = {name:?}"))
        .unwrap_or_else(|| panic!("{pipeline} has no entry {name:?}"))..];
    let line = entry
        .lines()
        .find(|l| l.starts_with("args = "))
        .unwrap_or_else(|| panic!("{pipeline}: {name} has no args"));
    serde_json::from_str(&line["args = ".len()..]).unwrap()
}

/// A finished process's stdout and stderr, labelled (for assertion messages and searches).
pub fn out_text(out: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        text(&out.stdout),
        text(&out.stderr)
    )
}

/// A one-host run the replay and bridge tests compare with: a map of the first 60 bundled
/// summer frames (rgb, canny) with its student, and a recording of a live run of the first 60
/// winter frames (source, canny, teacher, graph, student). Made once per test binary.
pub struct LiveRun {
    /// The map bundle (rgb, canny) with its trained student.
    pub map: PathBuf,
    pub summer: String,
    pub winter: String,
    /// The teacher, graph and student entries of a pipeline file.
    pub services: String,
    pub summary: serde_json::Value,
    pub recording: PathBuf,
    pub read: serde_json::Value,
}

impl LiveRun {
    /// A pipeline of namespace `ns`: the live run's teacher, graph and student against a
    /// `replay` of `recording`'s frame/rgb and frame/canny.
    pub fn replaying(&self, ns: &Namespace, recording: &Path) -> String {
        format!(
            "namespace = {:?}\n{}[[service]]\nname = \"replay\"\nargs = [{:?}, \"--topics\", \"frame/rgb,frame/canny\"]\n",
            ns.as_str(),
            self.services,
            recording.display().to_string()
        )
    }
}

pub fn live_run() -> &'static LiveRun {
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
        let answers = array(&read, "localizations");
        assert!(!answers.is_empty(), "{read}");
        assert_eq!(
            summary_row(&summary, "topics", "topic", "localization")["received"],
            answers.len(),
            "{summary}"
        );
        assert_no_shm_left(&ns);
        LiveRun {
            map: map.clone(),
            summer: s,
            winter: w,
            services,
            summary,
            recording,
            read,
        }
    })
}

/// The bundled season's frames in file order.
pub fn season_files(season: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(nordland(season))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
}

/// The first `frames` bundled frames of `season` as a `folder:` dataset in `dir/season`, frame
/// i at `position(i)` (latitude, longitude as they are written in its poses CSV): its spec.
pub fn placed_folder(
    dir: &Path,
    season: &str,
    frames: usize,
    position: impl Fn(usize) -> (String, String),
) -> String {
    let folder = dir.join(season);
    std::fs::create_dir_all(&folder)
        .unwrap_or_else(|e| panic!("cannot make {}: {e}", folder.display()));
    let mut csv = String::from("name,latitude,longitude\n");
    for (i, f) in season_files(season).iter().take(frames).enumerate() {
        let name = f
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_else(|| panic!("{}: not a UTF-8 file name", f.display()));
        std::fs::copy(f, folder.join(name))
            .unwrap_or_else(|e| panic!("cannot copy {}: {e}", f.display()));
        let (lat, lon) = position(i);
        csv += &format!("{name},{lat},{lon}\n");
    }
    write_text(folder.join("poses.csv"), csv);
    format!("folder:{},poses.csv", folder.display())
}

/// `gcnloc eval` of `query` against `map` (no depth, no ablations, seed 1, no descriptor
/// cache; extracted frames cached under `cache`), its JSON written to `out`: each row's
/// method and top-1.
pub fn eval_top1(map: &str, query: &str, out: &Path, cache: &Path) -> Vec<(String, f64)> {
    let args = [
        "eval",
        "--dataset",
        map,
        "--query",
        query,
        "--no-depth",
        "--no-ablations",
        "--seed",
        "1",
        "--no-cache",
        "--json",
    ];
    let ran = output_of(
        Command::new(bin("gcnloc"))
            .args(args)
            .arg(out)
            .env("XDG_CACHE_HOME", cache),
    );
    assert!(ran.status.success(), "{args:?}: {}", out_text(&ran));
    array(&read_json(out), "results")
        .iter()
        .map(|r| (str_of(r, "method").to_string(), f64_of(r, "top1")))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_folders_of_gone_test_processes_are_removed_and_no_other() {
        let tmp = temp_dir("sweep");
        // A process that has ended: its pid names no running process (until reused).
        let mut gone = Command::new("true").spawn().expect("spawn true");
        let gone_pid = gone.id();
        gone.wait().expect("wait true");
        let own = std::process::id();
        let names = [
            format!("gcnloc-test-{gone_pid}-old"),
            format!("gcnloc-test-{own}-mine"),
            "gcnloc-test-notapid-x".to_string(),
            "something-else".to_string(),
        ];
        for n in &names {
            std::fs::create_dir_all(tmp.join(n).join("inner")).unwrap();
        }
        remove_dead_runs_folders(&tmp);
        let left: Vec<bool> = names.iter().map(|n| tmp.join(n).exists()).collect();
        assert_eq!(left, [false, true, true, true], "{names:?}");
        let _ = std::fs::remove_dir_all(&tmp);
    }
}
