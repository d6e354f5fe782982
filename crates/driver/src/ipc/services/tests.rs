//! Tests on real iceoryx2 shared memory. Every test uses its own unique
//! service prefix (process id + counter + test name) so tests run in parallel,
//! and checks at the end that none of its services or nodes are left behind.

use std::sync::atomic::{AtomicU32, Ordering};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use super::*;
use crate::ipc::messages::{mode, monotonic_ns, status, JointState, TorqueCommand};
use pointwise_core::law::BoundedTorque;

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A unique tag for one test, usable in service and node names.
fn unique_tag(test: &str) -> String {
    format!(
        "pwtest_{}_{}_{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed),
        test
    )
}

struct Fixture {
    tag: String,
    prefix: String,
    names: ServiceNames,
}

impl Fixture {
    fn new(test: &str) -> Self {
        let tag = unique_tag(test);
        let prefix = format!("{tag}/");
        let names = ServiceNames::new(&prefix, "arm");
        Self { tag, prefix, names }
    }

    fn node(&self, role: &str) -> String {
        format!("{}_{role}", self.tag)
    }

    fn plant(&self) -> PlantPorts {
        PlantPorts::open(&self.names, &self.node("plant"), 2).expect("open plant ports")
    }

    fn controller(&self) -> ControllerPorts {
        ControllerPorts::open(&self.names, &self.node("controller"), 2)
            .expect("open controller ports")
    }

    /// Asserts that no service under this prefix and no node of this test exist.
    fn assert_no_leftovers(&self) {
        let mut services = Vec::new();
        IpcService::list(pinned_config(), |details| {
            let name = details.static_details.name().as_str();
            if name.starts_with(&self.prefix) {
                services.push(name.to_owned());
            }
            CallbackProgression::Continue
        })
        .expect("list services");
        assert!(services.is_empty(), "leftover services: {services:?}");
        let nodes = nodes_named(&self.tag);
        assert!(nodes.is_empty(), "leftover nodes: {nodes:?}");
    }
}

/// Nodes (alive or dead) whose name starts with `prefix`: (name, is_dead).
fn nodes_named(prefix: &str) -> Vec<(String, bool)> {
    let mut found = Vec::new();
    Node::<IpcService>::list(pinned_config(), |state| {
        let (details, dead) = match &state {
            NodeState::Alive(v) => (v.details().clone(), false),
            NodeState::Dead(v) => (v.details().clone(), true),
            _ => (None, false),
        };
        if let Some(d) = details {
            if d.name().as_str().starts_with(prefix) {
                found.push((d.name().as_str().to_owned(), dead));
            }
        }
        CallbackProgression::Continue
    })
    .expect("list nodes");
    found
}

fn state(seq: u64) -> JointState {
    let mut s = JointState::new(
        seq,
        seq * 1_000_000,
        [0.25 * seq as f64, -1.5],
        [3.0, -0.125 * seq as f64],
    );
    s.status_flags = status::LOCKSTEP;
    s.publish_time_ns = monotonic_ns();
    s
}

fn command(seq: u64, answering: &JointState) -> TorqueCommand {
    let mut c = TorqueCommand::scara(seq, mode::ACTIVE, answering, BoundedTorque::ZERO);
    c.tau_nm = crate::ipc::messages::padded([seq as f64, -(seq as f64)]);
    c.publish_time_ns = monotonic_ns();
    c
}

mod control;
mod endpoint;
mod setup;
mod topics;
