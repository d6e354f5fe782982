//! Opening: one owner per published service, foreign settings, invalid
//! names and buffers, dead-node cleanup.

use std::process::{Command, Stdio};

use super::*;
use crate::ipc::SetupError;

/// Environment variable that arms [`dead_node_helper`] in a child process.
const HELPER_ENV: &str = "POINTWISE_IPC_DEAD_NODE_HELPER";

#[test]
fn second_controller_fails_with_torque_service_owned() {
    // Empty prefix, unique robot: checks the production name format.
    let tag = unique_tag("owned");
    let names = ServiceNames::new("", &tag);
    {
        let mut plant = PlantPorts::open(&names, &format!("{tag}_plant"), 2).expect("plant");
        let mut first =
            ControllerPorts::open(&names, &format!("{tag}_ctrl1"), 2).expect("first controller");

        let err = ControllerPorts::open(&names, &format!("{tag}_ctrl2"), 2)
            .err()
            .expect("second controller must fail");
        assert!(
            matches!(&err, SetupError::TorqueServiceOwned { service } if **service == names.torque_cmd),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            format!("another controller already owns pointwise/{tag}/torque_cmd")
        );

        // The first controller still works in both directions.
        let s = state(1);
        plant.publish_state(&s).expect("publish state");
        assert_eq!(first.latest_state().expect("state"), Some(s));
        let c = command(1, &s);
        first.publish_torque(&c).expect("publish torque");
        assert_eq!(plant.latest_torque().expect("torque"), Some(c));
    }
    let nodes = nodes_named(&tag);
    assert!(nodes.is_empty(), "leftover nodes: {nodes:?}");
    let mut services = Vec::new();
    IpcService::list(pinned_config(), |d| {
        if d.static_details.name().as_str().contains(&tag) {
            services.push(d.static_details.name().as_str().to_owned());
        }
        CallbackProgression::Continue
    })
    .expect("list services");
    assert!(services.is_empty(), "leftover services: {services:?}");
}

#[test]
fn second_plant_fails_with_state_service_owned() {
    let fx = Fixture::new("plant_owned");
    {
        let mut first = fx.plant();
        let err = PlantPorts::open(&fx.names, &fx.node("plant2"), 2)
            .err()
            .expect("second plant must fail");
        assert!(
            matches!(err, SetupError::StateServiceOwned { .. }),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            format!("another plant already owns {}", fx.names.joint_state)
        );
        first
            .publish_state(&state(1))
            .expect("first plant still publishes");
    }
    fx.assert_no_leftovers();
}

#[test]
fn service_with_foreign_settings_is_refused() {
    let fx = Fixture::new("settings");
    {
        // A foreign tool creates the torque service like this build does but
        // allowing two publishers: iceoryx2 alone would accept it.
        let s = torque_settings();
        let node = NodeBuilder::new()
            .name(&NodeName::new(&fx.node("foreign")).expect("node name"))
            .create::<IpcService>()
            .expect("node");
        let _service = node
            .service_builder(&ServiceName::new(&fx.names.torque_cmd).expect("service name"))
            .publish_subscribe::<TorqueCommand>()
            .max_publishers(2)
            .max_subscribers(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
            .subscriber_max_borrowed_samples(s.subscriber_max_borrowed_samples)
            .history_size(s.history_size)
            .enable_safe_overflow(s.enable_safe_overflow)
            .open_or_create()
            .expect("foreign service");
        let err = ControllerPorts::open(&fx.names, &fx.node("controller"), 2)
            .err()
            .expect("foreign settings must be refused");
        assert!(
            matches!(&err, SetupError::SettingsMismatch { service, .. } if **service == fx.names.torque_cmd),
            "{err:?}"
        );
        assert!(!err.to_string().contains('\n'), "{err}");
    }
    fx.assert_no_leftovers();
}

#[test]
fn observer_buffer_is_validated() {
    let fx = Fixture::new("buffer");
    {
        for bad in [0, MAX_OBSERVER_BUFFER + 1] {
            let err = TorqueObserver::open(&fx.names, &fx.node("observer"), bad)
                .err()
                .expect("invalid buffer must fail");
            assert!(
                matches!(err, SetupError::InvalidBufferSize { requested, max: MAX_OBSERVER_BUFFER, .. } if requested == bad),
                "{err:?}"
            );
        }
        TorqueObserver::open(&fx.names, &fx.node("observer"), MAX_OBSERVER_BUFFER)
            .expect("max buffer is fine");
    }
    fx.assert_no_leftovers();
}

#[test]
fn invalid_names_are_typed_errors() {
    let long = "x".repeat(300);
    let fx = Fixture::new("names");
    let err = PlantPorts::open(&ServiceNames::new(&fx.prefix, &long), &fx.node("plant"), 2)
        .err()
        .expect("too long service name");
    assert!(
        matches!(err, SetupError::InvalidServiceName { .. }),
        "{err:?}"
    );
    assert!(!err.to_string().contains('\n'));
    fx.assert_no_leftovers();
}

#[test]
fn dead_node_cleanup_runs() {
    let report = cleanup_dead_nodes().expect("cleanup");
    assert_eq!(report.dead, report.cleaned + report.skipped + report.failed);
}

/// Child-process half of [`dead_node_cleanup_removes_crashed_plant`]: opens a
/// plant and exits without dropping it. Does nothing unless armed by
/// [`HELPER_ENV`], so running ignored tests is harmless.
#[test]
#[ignore = "helper, run in a child process by dead_node_cleanup_removes_crashed_plant"]
fn dead_node_helper() {
    let Ok(tag) = std::env::var(HELPER_ENV) else {
        return;
    };
    let names = ServiceNames::new(&format!("{tag}/"), "arm");
    let mut plant = PlantPorts::open(&names, &format!("{tag}_plant"), 2).expect("plant");
    plant.publish_state(&state(1)).expect("publish");
    // Die without running destructors: the node and its services go stale.
    std::process::exit(0);
}

#[test]
fn dead_node_cleanup_removes_crashed_plant() {
    let fx = Fixture::new("dead_node");
    let module = module_path!();
    let module = module.split_once("::").map_or(module, |(_, rest)| rest);
    let helper = format!("{module}::dead_node_helper");
    let status = Command::new(std::env::current_exe().expect("test binary"))
        .args([helper.as_str(), "--exact", "--ignored", "--test-threads=1"])
        .env(HELPER_ENV, &fx.tag)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("run helper");
    assert!(status.success(), "helper failed: {status}");

    // The helper's node is dead now (unless a concurrent node creation in
    // another test already cleaned it up, which iceoryx2 does by default).
    let before = nodes_named(&fx.tag);
    assert!(before.iter().all(|(_, dead)| *dead), "{before:?}");

    let report = cleanup_dead_nodes().expect("cleanup");
    assert!(report.failed == 0, "{report:?}");
    let after = nodes_named(&fx.tag);
    assert!(after.is_empty(), "dead node survived cleanup: {after:?}");

    // The state service is free again for a new plant.
    {
        let mut plant = fx.plant();
        plant.publish_state(&state(2)).expect("publish");
    }
    fx.assert_no_leftovers();
}
