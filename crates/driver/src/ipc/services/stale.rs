//! Remains of a process killed while iceoryx2 was *creating* something, which
//! iceoryx2 0.10's own cleanup cannot see.
//!
//! iceoryx2 writes every static storage (a service's static config, a node's
//! service and port tags) as a file created with mode `0600` ("locked"),
//! filled, synced, then made `0400`. A file still at `0600` is taken to be
//! "being created": opening the service waits and then fails with
//! `HangsInCreation`, and listing a node's tags skips it. A process killed
//! -9 inside that window (it lasts as long as an `fsync`, milliseconds on a
//! disk-backed `/tmp`) leaves such a file for ever:
//!
//! * a locked static config blocks every later open of the service
//!   ([`remove_stale_static_config`]); `Node::force_remove_service` does not
//!   help, it reads the config first and treats a locked one as absent;
//! * a locked tag in a dead node's directory survives that node's cleanup,
//!   whose last step (removing the directory) then fails with `InternalError`
//!   for ever ([`remove_locked_node_files`]);
//! * a node killed while its details were written, or just after (before
//!   its monitor token was created), has no monitor token, so iceoryx2 never
//!   lists it and its directory stays ([`remove_orphan_node_dirs`]).
//!
//! Both functions remove only files named by iceoryx2's own naming scheme
//! (through `iceoryx2-cal`'s storage configuration, built the way iceoryx2
//! builds it from the [`pinned_config`](super::pinned_config)), only while
//! they are still locked, only if this user owns them, and only when no
//! living process can be the one creating them.

use std::os::unix::fs::MetadataExt;
use std::time::{Duration, SystemTime};

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::{NodeDetails, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2::service::static_config::StaticConfig;
use iceoryx2_cal::monitoring::{MonitoringBuilder, MonitoringMonitor, State};
use iceoryx2_cal::named_concept::{
    NamedConceptBuilder, NamedConceptConfiguration, NamedConceptMgmt,
};
use iceoryx2_cal::serialize::Serialize;

use super::topics::IpcService;

/// iceoryx2's file-backed static storage.
type StaticStorage = <IpcService as Service>::StaticStorage;
/// Where and under which names such storages live.
type StorageConfig = <StaticStorage as NamedConceptMgmt>::Configuration;

/// The mode of a static storage that is still being created
/// (`INIT_PERMISSIONS` in iceoryx2-cal's `static_storage/file.rs`).
const LOCKED_MODE: u32 = 0o600;
/// The mode of a static storage iceoryx2 finished writing
/// (`FINAL_PERMISSIONS` in the same file).
const FINISHED_MODE: u32 = 0o400;

/// What [`remove_stale_static_config`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum StaleConfig {
    /// The locked static config was stale and has been removed.
    Removed,
    /// No locked static config of this service exists (any more).
    NotLocked,
    /// The lock may still be held by a living creator (a living or
    /// undeterminable node holds a service tag, the file is younger than the
    /// creation wait, or it belongs to another user): left alone.
    MaybeLive,
}

/// The configuration iceoryx2 uses for the static configs of services
/// (`config_scheme::static_config_storage_config` in iceoryx2 0.10).
fn static_config_storage(config: &Config) -> Option<StorageConfig> {
    let mut dir = *config.global.root_path();
    dir.add_path_entry(&config.global.service.directory).ok()?;
    Some(
        StorageConfig::default()
            .prefix(&config.global.prefix)
            .suffix(&config.global.service.static_config_storage_suffix)
            .path_hint(&dir),
    )
}

/// The directory of node `id` (`config_scheme::node_details_path`).
fn node_dir(config: &Config, id: &UniqueNodeId) -> Option<Path> {
    let mut dir = config.global.node_dir();
    let entry = FileName::new(id.value().to_string().as_bytes()).ok()?;
    dir.add_path_entry(&entry.into()).ok()?;
    Some(dir)
}

/// The storages iceoryx2 keeps in a node's directory: service tags, port
/// tags and the node details (`config_scheme::{service_tag_config,
/// port_tag_config, node_details_config}`).
fn node_storages(config: &Config, id: &UniqueNodeId) -> Option<[StorageConfig; 3]> {
    let dir = node_dir(config, id)?;
    let at = |suffix: &FileName| {
        StorageConfig::default()
            .prefix(&config.global.prefix)
            .suffix(suffix)
            .path_hint(&dir)
    };
    let n = &config.global.node;
    Some([
        at(&n.service_tag_suffix),
        at(&n.port_tag_suffix),
        at(&n.static_config_suffix),
    ])
}

/// `(inode, mtime, mode, length)` of `path` if it is a regular file of this
/// user.
fn own_file(path: &std::path::Path) -> Option<(u64, SystemTime, u32, u64)> {
    let m = std::fs::symlink_metadata(path).ok()?;
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    (m.file_type().is_file() && m.uid() == me)
        .then(|| Some((m.ino(), m.modified().ok()?, m.mode() & 0o7777, m.len())))
        .flatten()
}

/// `(inode, mtime)` of `path` if it is a regular file of this user whose
/// mode is one of `modes`.
fn own_file_in_mode(path: &std::path::Path, modes: &[u32]) -> Option<(u64, SystemTime)> {
    own_file(path)
        .filter(|(_, _, mode, _)| modes.contains(mode))
        .map(|(ino, written, ..)| (ino, written))
}

/// `(inode, mtime)` of `path` if it is a regular file of this user still in
/// the locked mode.
fn locked_file(path: &std::path::Path) -> Option<(u64, SystemTime)> {
    own_file_in_mode(path, &[LOCKED_MODE])
}

/// Whether node `id` may be creating or using service `tag` (it holds its
/// service tag, in any state, or that cannot be told).
fn holds_tag(config: &Config, id: &UniqueNodeId, tag: &FileName) -> bool {
    let Some([service_tags, ..]) = node_storages(config, id) else {
        return true;
    };
    !matches!(StaticStorage::does_exist_cfg(tag, &service_tags), Ok(false))
}

/// Whether a living node (or one whose state cannot be told) holds the
/// service tag `tag` (a service hash), or the nodes cannot be listed.
fn service_may_be_in_use(config: &Config, tag: &FileName) -> bool {
    let mut in_use = false;
    let listed = Node::<IpcService>::list(config, |state| {
        in_use = match &state {
            NodeState::Alive(view) => holds_tag(config, view.id(), tag),
            NodeState::Inaccessible(id) | NodeState::Undefined(id) => holds_tag(config, id, tag),
            NodeState::Dead(_) => false,
        };
        if in_use {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    listed.is_err() || in_use
}

/// Where POSIX shared memory lives on Linux.
const SHARED_MEMORY_DIR: &str = "/dev/shm";

/// Removes the dynamic configs (shared memory) of services that a process
/// killed while creating them left empty: iceoryx2 makes the segment, then
/// sizes it, and a kill between the two leaves a zero-length segment that
/// iceoryx2 0.10 waits on for ever (opening it retries while the mapping
/// size is zero, with no timeout). Every later start then hangs in its
/// dead-node cleanup, before it prints anything.
///
/// A segment is taken only if it is this user's, still empty, named after a
/// service whose static config (finished, this user's) gives its unique id,
/// and no living node holds a tag of that service. No age is asked for: a
/// creator writes its service tag before the static config and the segment,
/// so a living creator is always seen, and the next start after a kill must
/// not wait (iceoryx2 itself would wait for ever). iceoryx2 then finds the
/// service without a dynamic config and removes it as corrupted. Returns how
/// many segments were removed.
pub(super) fn remove_empty_dynamic_configs(config: &Config) -> usize {
    let Some(storage) = static_config_storage(config) else {
        return 0;
    };
    let Ok(services) = std::fs::read_dir(storage.get_path_hint().to_string()) else {
        return 0;
    };
    let Ok(segments) = std::fs::read_dir(SHARED_MEMORY_DIR) else {
        return 0;
    };
    let prefix = config.global.prefix.to_string();
    let suffix = config
        .global
        .service
        .dynamic_config_storage_suffix
        .to_string();
    // The dynamic configs of every user's services, by the unique id their
    // name ends with (`PREFIX<type hash>_<id>SUFFIX`).
    let mut empty: Vec<(u128, std::path::PathBuf)> = segments
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let id = name
                .strip_prefix(&prefix)?
                .strip_suffix(&suffix)?
                .rsplit_once('_')?
                .1
                .parse::<u128>()
                .ok()?;
            Some((id, e.path()))
        })
        .filter(|(_, path)| own_file(path).is_some_and(|(.., len)| len == 0))
        .collect();
    if empty.is_empty() {
        return 0;
    }
    let mut removed = 0;
    for entry in services.flatten() {
        let Ok(file) = FileName::new(entry.file_name().as_encoded_bytes()) else {
            continue;
        };
        let Some(hash) = storage.extract_name_from_file(&file) else {
            continue;
        };
        if own_file_in_mode(&entry.path(), &[FINISHED_MODE]).is_none() {
            continue;
        }
        let Some(service) = std::fs::read(entry.path()).ok().and_then(|bytes| {
            <<IpcService as Service>::ConfigSerializer as Serialize>::deserialize::<StaticConfig>(
                &bytes,
            )
            .ok()
        }) else {
            continue;
        };
        let id = service.unique_service_id().value();
        let Some(at) = empty.iter().position(|(e, _)| *e == id) else {
            continue;
        };
        let (_, segment) = empty.swap_remove(at);
        if service_may_be_in_use(config, &hash) {
            continue;
        }
        // Still empty after the check: nobody sized it meanwhile.
        if own_file(&segment).is_none_or(|(.., len)| len != 0) {
            continue;
        }
        match std::fs::remove_file(&segment) {
            Ok(()) => {
                removed += 1;
                tracing::warn!(service = %service.name(), file = %segment.display(), "removed the empty dynamic config a process killed while creating the service left behind");
            }
            Err(e) => {
                tracing::warn!(service = %service.name(), file = %segment.display(), error = %e, "cannot remove an empty dynamic config a killed process left behind");
            }
        }
    }
    removed
}

/// Removes the static config of service `name` (messaging `pattern`) if it
/// is stale: still locked, at least `min_age` old, owned by this user, and no
/// living node (nor one whose state cannot be told) holds a service tag of
/// it. iceoryx2 creates the tag before the static config, so a process
/// creating the service right now always holds one.
pub(super) fn remove_stale_static_config(
    config: &Config,
    name: &ServiceName,
    pattern: MessagingPattern,
    min_age: Duration,
) -> StaleConfig {
    let hash = ServiceHash::new::<<IpcService as Service>::ServiceNameHasher>(name, pattern);
    let (Ok(file), Some(storage)) = (
        FileName::new(hash.as_str().as_bytes()),
        static_config_storage(config),
    ) else {
        return StaleConfig::MaybeLive;
    };
    let path = storage.path_for(&file).to_string();
    let path = std::path::Path::new(&path);
    let Some(seen) = locked_file(path) else {
        return if path.exists() {
            StaleConfig::MaybeLive
        } else {
            StaleConfig::NotLocked
        };
    };
    let old_enough = seen.1.elapsed().map(|age| age >= min_age).unwrap_or(false);
    if !old_enough {
        return StaleConfig::MaybeLive;
    }
    if service_may_be_in_use(config, &file) {
        return StaleConfig::MaybeLive;
    }
    // The same file, still locked: nobody finished or replaced it meanwhile.
    if locked_file(path) != Some(seen) {
        return StaleConfig::MaybeLive;
    }
    // SAFETY: no living process holds a tag of the service, so none is
    // creating or using it; the file is the service's locked static config.
    match unsafe { StaticStorage::remove_cfg(&file, &storage) } {
        Ok(_) => {
            tracing::warn!(service = %name, file = %path.display(), "removed the half-created static config a killed process left behind");
            StaleConfig::Removed
        }
        Err(e) => {
            tracing::warn!(service = %name, file = %path.display(), error = ?e, "cannot remove a stale half-created static config");
            StaleConfig::MaybeLive
        }
    }
}

/// Removes the locked (half-created) storages in the directory of the dead
/// node `id`: tags or details its process was killed while writing. iceoryx2
/// lists only finished storages, so its cleanup leaves these and then cannot
/// remove the directory. The caller must have seen `id` as dead (its monitor
/// token is gone: the process no longer exists). Returns how many were
/// removed.
pub(super) fn remove_locked_node_files(config: &Config, id: &UniqueNodeId) -> usize {
    let (Some(dir), Some(storages)) = (node_dir(config, id), node_storages(config, id)) else {
        return 0;
    };
    let Ok(entries) = std::fs::read_dir(dir.to_string()) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        if locked_file(&entry.path()).is_none() {
            continue;
        }
        let Ok(file) = FileName::new(entry.file_name().as_encoded_bytes()) else {
            continue;
        };
        for storage in &storages {
            if let Some(name) = storage.extract_name_from_file(&file) {
                // SAFETY: the node is dead; the file is one of its storages,
                // never finished.
                if let Ok(true) = unsafe { StaticStorage::remove_cfg(&name, storage) } {
                    removed += 1;
                }
                break;
            }
        }
    }
    removed
}

/// How old a half-created node directory whose writer's process id cannot be
/// read must be before [`remove_orphan_node_dirs`] takes it as stale.
const UNREADABLE_ORPHAN_AGE: Duration = Duration::from_secs(10);

/// Whether process `pid` exists (or cannot be told).
fn process_may_live(pid: i32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    pid <= 0
        || unsafe { libc::kill(pid, 0) } == 0
        || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// Removes the directories of nodes whose process was killed before their
/// monitor token was made: while iceoryx2 wrote their details, after it
/// finished them (`0400`), or while it created the token (a token whose
/// monitor reports no process is removed with the directory). iceoryx2 lists
/// nodes by their tokens, so nothing else ever sees these. A directory is
/// taken only if it holds nothing but this user's details file (locked or
/// finished), no token of that node exists, the file is older than
/// `min_age`, and the process it names no longer exists (or, when a
/// half-written file cannot be read, it is older than
/// [`UNREADABLE_ORPHAN_AGE`]). Returns how many were removed.
pub(super) fn remove_orphan_node_dirs(config: &Config, min_age: Duration) -> usize {
    type Monitoring = <IpcService as Service>::Monitoring;
    type MonitoringConfig = <Monitoring as NamedConceptMgmt>::Configuration;
    let nodes = config.global.node_dir();
    let monitors = MonitoringConfig::default()
        .prefix(&config.global.prefix)
        .suffix(&config.global.node.monitor_suffix)
        .path_hint(&nodes);
    let Ok(entries) = std::fs::read_dir(nodes.to_string()) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let (Ok(kind), Ok(id)) = (
            entry.file_type(),
            FileName::new(entry.file_name().as_encoded_bytes()),
        ) else {
            continue;
        };
        if !kind.is_dir() || entry.file_name().to_string_lossy().parse::<u128>().is_err() {
            continue;
        }
        // No token, or one a kill left half-made (its monitor does not say
        // alive); a live token's node is iceoryx2's to clean.
        let token = match Monitoring::does_exist_cfg(&id, &monitors) {
            Ok(false) => false,
            Ok(true) => {
                let state = <Monitoring as iceoryx2_cal::monitoring::Monitoring>::Builder::new(&id)
                    .config(&monitors)
                    .monitor()
                    .ok()
                    .and_then(|m| m.state().ok());
                if !matches!(state, Some(State::DoesNotExist)) {
                    continue;
                }
                true
            }
            Err(_) => continue,
        };
        let mut dir = nodes;
        if dir.add_path_entry(&id.into()).is_err() {
            continue;
        }
        let details = StorageConfig::default()
            .prefix(&config.global.prefix)
            .suffix(&config.global.node.static_config_suffix)
            .path_hint(&dir);
        let Ok(name) = FileName::new(b"node") else {
            continue;
        };
        let file = details.path_for(&name).to_string();
        let only_details = std::fs::read_dir(entry.path())
            .map(|d| {
                d.flatten()
                    .map(|e| e.path())
                    .eq([std::path::PathBuf::from(&file)])
            })
            .unwrap_or(false);
        let Some((_, written)) =
            own_file_in_mode(std::path::Path::new(&file), &[LOCKED_MODE, FINISHED_MODE])
                .filter(|_| only_details)
        else {
            continue;
        };
        let age = written.elapsed().unwrap_or(Duration::ZERO);
        let writer = std::fs::read(&file).ok().and_then(|bytes| {
            <<IpcService as Service>::ConfigSerializer as Serialize>::deserialize::<NodeDetails>(
                &bytes,
            )
            .ok()
        });
        let stale = match writer {
            Some(d) => age >= min_age && !process_may_live(d.process_id().value()),
            None => age >= UNREADABLE_ORPHAN_AGE,
        };
        if !stale {
            continue;
        }
        // SAFETY: no usable token, and the process that wrote the details
        // is gone.
        let gone = matches!(
            unsafe { StaticStorage::remove_cfg(&name, &details) },
            Ok(true)
        ) && StaticStorage::remove_path_hint(&dir).is_ok();
        if gone && token {
            // SAFETY: as above; the token never became a live one.
            let _ = unsafe { Monitoring::remove_cfg(&id, &monitors) };
        }
        if gone {
            removed += 1;
        }
    }
    removed
}
