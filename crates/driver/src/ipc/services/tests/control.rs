//! The control service's own rule: a request of another layout version is
//! answered with a refusal, not left unanswered.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use super::*;
use crate::ipc::messages::{read_text, ControlRequest, ControlResponse, LAYOUT_VERSION};
use crate::ipc::{outcome, request, Message};

#[test]
fn a_request_of_another_layout_version_is_refused_with_the_servers_version() {
    let fx = Fixture::new("control_layout");
    {
        let stop = Arc::new(AtomicBool::new(false));
        let serving = stop.clone();
        let server = ControlServer::spawn_serving(
            &fx.names,
            &fx.node("server"),
            "test-control",
            move |server| {
                server.serve_until(&serving, Duration::from_micros(200), "test", |_| {
                    ControlResponse::default()
                });
                server.refused_requests()
            },
        )
        .expect("serve");
        let mut client = ControlClient::open(&fx.names, &fx.node("client")).expect("client");
        let status = ControlRequest::new(request::STATUS, 0, "arm", "", "");
        let done = client
            .call(status, Duration::from_secs(2))
            .expect("an answer");
        assert_eq!(done.outcome, outcome::DONE);
        let old = ControlRequest {
            layout_version: 1,
            ..status
        };
        let err = client.call(old, Duration::from_secs(2)).unwrap_err();
        assert_eq!(
            err,
            ControlError::UnsupportedLayout {
                service: fx.names.control.clone(),
                server: LAYOUT_VERSION,
                request: 1,
            },
            "{err}"
        );
        let r = unsupported_layout(&old.check_layout().unwrap_err());
        assert_eq!(
            read_text(&r.text),
            Some("unsupported layout version 1: this server speaks 2")
        );
        drop(client);
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        assert_eq!(server.join().unwrap(), Some(1), "one request refused");
    }
    fx.assert_no_leftovers();
}
