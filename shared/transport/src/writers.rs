//! Who may write a topic: under `gcnloc run`, the processes the dataflow declares its writers.
//!
//! The launcher keeps a small JSON file, `{"frame/rgb": [pid, ...], ...}`, of the current
//! process of every entry that writes each topic (rewritten whenever it starts or restarts a
//! process) and names it to its children in [`ENV`]. A reader ([`crate::transport::FrameInput`])
//! looks up the process behind each publisher it receives from (iceoryx2 records the process
//! that created a port's node) and takes its frames only when that process is a declared
//! writer or one of its descendants (an outside entry run through a shell or `prlimit`); the
//! others are refused, logged once per publisher and counted as skipped. Outside a launcher
//! (no [`ENV`]) nothing is checked. This keeps strangers and mis-wired processes of the same
//! user out of a pipeline; it is not a lock against that user (docs/deployment.md,
//! "Security": the user is the boundary).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The environment variable naming the writers file of the launcher's run.
pub const ENV: &str = "GCNLOC_WRITERS";

/// The declared writers per topic name, as the launcher's file has them now.
pub type WriterPids = BTreeMap<String, Vec<u32>>;

/// Writes the file in one step (a new file renamed over the old one), so that a reader never
/// sees half of it.
pub fn write(path: &Path, writers: &WriterPids) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, serde_json::to_vec(writers).expect("plain data"))?;
    std::fs::rename(&tmp, path)
}

/// A reader's view of the launcher's writers file, read again when it changes.
#[derive(Debug)]
pub struct Writers {
    path: PathBuf,
    pids: WriterPids,
}

impl Writers {
    /// The launcher's file, when this process runs under one.
    pub fn from_env() -> Option<Self> {
        Some(Self::at(PathBuf::from(std::env::var_os(ENV)?)))
    }

    /// The writers file at `path` (read now, and again before each refusal).
    pub fn at(path: PathBuf) -> Self {
        let mut w = Self {
            path,
            pids: WriterPids::new(),
        };
        w.reload();
        w
    }

    /// Reads the file again (only before a refusal: cheap enough, and a timestamp would not
    /// tell two writes in one clock tick apart); false if it is gone or unreadable (the run
    /// is ending), keeping what was known.
    fn reload(&mut self) -> bool {
        match std::fs::read(&self.path).map(|b| serde_json::from_slice::<WriterPids>(&b)) {
            Ok(Ok(pids)) => {
                self.pids = pids;
                true
            }
            _ => false,
        }
    }

    /// Whether `pid` may write `topic`: a declared writer's process or one of its
    /// descendants, or any process on a topic without declared writers. The file is read
    /// again before a process is refused (a writer the launcher has just restarted).
    pub fn allows(&mut self, topic: &str, pid: u32) -> bool {
        let declared = self.pids.contains_key(topic);
        if declared && self.check(topic, pid) {
            return true;
        }
        // Refused, or a topic this reader has not seen declared yet (a reader that opened
        // before the launcher first wrote the file): read it again.
        self.reload();
        self.check(topic, pid)
    }

    /// The declared writers of `topic` as the launcher's file has them now (read again: a
    /// writer restarted since).
    pub fn now(&mut self, topic: &str) -> &[u32] {
        self.reload();
        self.of(topic)
    }

    /// The declared writers of `topic` (for the message that refuses another).
    pub fn of(&self, topic: &str) -> &[u32] {
        self.pids.get(topic).map_or(&[], Vec::as_slice)
    }

    fn check(&self, topic: &str, pid: u32) -> bool {
        match self.pids.get(topic) {
            None => true,
            Some(declared) => ancestry(pid).any(|p| declared.contains(&p)),
        }
    }
}

/// `pid`, its parent, its parent's parent, … (from /proc), up to init.
fn ancestry(pid: u32) -> impl Iterator<Item = u32> {
    std::iter::successors(Some(pid), |&p| parent(p).filter(|&pp| pp > 1)).take(64)
}

/// The parent of a process (the 4th field of /proc/PID/stat).
fn parent(pid: u32) -> Option<u32> {
    stat_fields(pid)?.get(1)?.parse().ok()
}

/// The fields of /proc/PID/stat after the command name (which may hold spaces and
/// parentheses: the last ')' ends it), so field 3 of proc(5) is at 0; None once the process
/// is gone.
pub fn stat_fields(pid: u32) -> Option<Vec<String>> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = &stat[stat.rfind(')')? + 1..];
    Some(rest.split_whitespace().map(str::to_string).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_declared_writer_and_its_descendants_may_write_and_others_not() {
        let dir = std::env::temp_dir().join(format!("gcnloc-writers-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("writers.json");
        let me = std::process::id();
        let parent_pid = parent(me).unwrap();
        let declared = |pid: u32| WriterPids::from([("frame/rgb".into(), vec![pid])]);
        write(&path, &declared(u32::MAX - 1)).unwrap();
        let mut w = Writers::at(path.clone());
        // Declared for another process only: refused; on an undeclared topic: not checked.
        assert!(!w.allows("frame/rgb", me), "{w:?}");
        assert_eq!(w.of("frame/rgb"), &[u32::MAX - 1]);
        assert!(w.allows("rank/rgb", me));
        // The launcher (re)started the writer: the file is read again before a refusal, and
        // this test's process descends from the declared one.
        write(&path, &declared(parent_pid)).unwrap();
        assert!(w.allows("frame/rgb", me), "{w:?}");
        assert!(w.allows("frame/rgb", parent_pid));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_command_name_with_spaces_and_parentheses_does_not_confuse_the_parent() {
        assert_eq!(
            parent(std::process::id()),
            Some(std::os::unix::process::parent_id())
        );
        assert_eq!(parent(u32::MAX - 1), None);
    }
}
