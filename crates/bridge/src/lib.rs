//! The pointwise bridge: robots on many hosts over Zenoh.
//!
//! The control loop stays on its host, over iceoryx2 shared memory. One
//! bridge per host ([`forward`]) subscribes, as any passive observer does, to
//! each robot's joint states, torque commands and telemetry and puts them on
//! Zenoh under `pointwise/<host>/<robot>/<topic>` ([`frame`]), as their
//! shared-memory bytes with their type name attached; the receiving host
//! checks the name, the size and the layout version before it reads them.
//! The remote tools ([`remote`]) read those keys on another host: `status`
//! lists every robot of every host, `record` writes one robot to MCAP
//! through the recorder crate. [`link`] sets up the Zenoh session (peer
//! mode, explicit endpoints, no multicast scouting with them) and refuses
//! `--allow-control` without access control or TLS. [`bench`] measures the
//! bridge.
//!
//! Zenoh (and the tokio runtime under it) is linked only here: the
//! `pointwise` binary runs `pointwise-bridge` for `record --zenoh` and
//! `status --zenoh`, as it runs `pointwise-recorder` for `record`.

#![warn(missing_docs)]

pub mod bench;
pub mod forward;
pub mod frame;
pub mod link;
pub mod remote;

/// This host's name (`gethostname`), reduced to the characters a key chunk
/// may hold (others become `-`); `host` when it cannot be read.
pub fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname NUL-terminates
    // within it or truncates.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let name: String = String::from_utf8_lossy(&buf[..end])
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '-'
            }
        })
        .take(64)
        .collect();
    if rc != 0 || name.is_empty() {
        "host".into()
    } else {
        name
    }
}
