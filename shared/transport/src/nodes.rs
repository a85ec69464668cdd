//! The iceoryx2 nodes of a pipeline: creating one with the pipeline's configuration, the
//! nodes alive in a namespace, and releasing a namespace when its last process goes.

use crate::transport::{iceoryx_config, TransportError};
use gcnloc_contract::topics::Namespace;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// Removes iceoryx2's management file of the pipeline `ns` from /dev/shm when no process of
/// it is alive any more (it outlives every node otherwise, world-writable). The last process
/// of a pipeline calls it as it ends: the launcher, or a service run on its own.
pub fn release_namespace(ns: &Namespace) {
    // What killed processes left behind goes first (as a new node would remove it). A dead
    // node whose details cannot be read (another process removing them this moment) is left:
    // iceoryx2 would clean it under its global configuration — the default file prefix, not
    // the pipeline's, and a "No config file was loaded" warning on the service's stderr.
    let _ = Node::<ipc::Service>::list(&iceoryx_config(ns), |state| {
        if let NodeState::Dead(view) = state {
            if view.details().is_some() {
                let _ = view.try_remove_stale_resources();
            }
        }
        CallbackProgression::Continue
    });
    if !alive_nodes(ns).is_ok_and(|n| n.is_empty()) {
        return;
    }
    let prefix = crate::transport::file_prefix(ns);
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with(&prefix) && name.ends_with(".global_mgmt") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Releases a namespace when dropped (see [`release_namespace`]): declare it before the
/// nodes of a tool that makes its own pipelines (a bench), so it runs after they are gone.
pub struct ReleaseOnDrop(pub Namespace);

impl Drop for ReleaseOnDrop {
    fn drop(&mut self) {
        release_namespace(&self.0);
    }
}

/// The namespace of this process's [`crate::runtime::ServiceRuntime`], released when the
/// service ends.
static SERVICE_NAMESPACE: std::sync::OnceLock<Namespace> = std::sync::OnceLock::new();

/// Releases the namespace this process's service ran in (see [`release_namespace`]); called
/// by [`crate::service::exit_with`] once the runtime and its node are gone.
pub fn release_service_namespace() {
    if let Some(ns) = SERVICE_NAMESPACE.get() {
        release_namespace(ns);
    }
}

/// A live process's node in a pipeline's namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AliveNode {
    pub name: String,
    pub pid: u32,
}

/// The nodes of the pipeline `ns` whose processes are alive (dead ones are left out).
pub fn alive_nodes(ns: &Namespace) -> Result<Vec<AliveNode>, TransportError> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(&iceoryx_config(ns), |state| {
        if let NodeState::Alive(view) = state {
            let name = view
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default();
            let pid = view
                .id()
                .pid::<ipc::Service>()
                .map_or(0, |p| p.value() as u32);
            out.push(AliveNode { name, pid });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::Node {
        node: format!("(list of {})", ns.as_str()),
        reason: format!("{e:?}"),
    })?;
    Ok(out)
}

/// Records the namespace this process's service runs in (the runtime does, at start).
pub fn set_service_namespace(ns: &Namespace) {
    let _ = SERVICE_NAMESPACE.set(ns.clone());
}

/// Creates an iceoryx2 node for the pipeline `ns`. Creating it removes the resources of
/// dead nodes of the same pipeline.
pub fn create_node(name: &str, ns: &Namespace) -> Result<Node<ipc::Service>, TransportError> {
    // iceoryx2 logs every missing config file at Info; the config is set in code.
    set_log_level(LogLevel::Warn);
    let node_err = |reason: String| TransportError::Node {
        node: name.to_string(),
        reason,
    };
    let node_name = NodeName::new(name).map_err(|e| node_err(format!("{e:?}")))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&iceoryx_config(ns))
        // We handle the signals ourselves (see install_signal_handler).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| node_err(format!("{e:?}")))?;
    owner_only_management_file(ns);
    Ok(node)
}

/// The pipeline's files in /dev/shm: `(path, mode)` of each `gcnloc_<namespace>_…` file.
pub fn shm_files(ns: &Namespace) -> Vec<(std::path::PathBuf, u32)> {
    use std::os::unix::fs::PermissionsExt as _;
    let prefix = crate::transport::file_prefix(ns);
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    rd.flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .filter_map(|e| Some((e.path(), e.metadata().ok()?.permissions().mode() & 0o7777)))
        .collect()
}

/// iceoryx2 0.10 makes its management file (`…node.0_10_0.global_mgmt`) readable and
/// writable by every user (`enable_global_access(true)` in its node code, no setting); a
/// pipeline's processes all run as one user (docs/deployment.md, "Security"), so it is made
/// the owner's only, as every other file of the pipeline is.
fn owner_only_management_file(ns: &Namespace) {
    use std::os::unix::fs::PermissionsExt as _;
    for (path, mode) in shm_files(ns) {
        let is_mgmt = path.to_string_lossy().ends_with(".global_mgmt");
        if is_mgmt && mode & 0o077 != 0 {
            let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// What `gcnloc run --clean` did: the files it removed, or the processes that still use the
/// namespace.
#[derive(Debug)]
pub enum Cleaned {
    Removed(Vec<std::path::PathBuf>),
    InUse(Vec<AliveNode>),
}

/// Removes what the pipeline `ns` left behind when its processes were killed (SIGKILL to a
/// whole process group leaves every file): dead nodes' resources through iceoryx2, then any
/// `gcnloc_<namespace>_…` file left in /dev/shm. Refused while a process of it is alive.
pub fn clean_namespace(ns: &Namespace) -> Result<Cleaned, TransportError> {
    let alive = alive_nodes(ns)?;
    if !alive.is_empty() {
        return Ok(Cleaned::InUse(alive));
    }
    let before: Vec<_> = shm_files(ns).into_iter().map(|(p, _)| p).collect();
    release_namespace(ns);
    for (path, _) in shm_files(ns) {
        let _ = std::fs::remove_file(path);
    }
    let left: Vec<_> = shm_files(ns).into_iter().map(|(p, _)| p).collect();
    Ok(Cleaned::Removed(
        before.into_iter().filter(|p| !left.contains(p)).collect(),
    ))
}
