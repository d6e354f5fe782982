"""The driver's iceoryx2 ports: joint-state publisher and notifier, torque
subscriber and listener, on services opened with the contract's exact
settings (docs/driver.md, "Service settings"), read back and compared.
"""

from __future__ import annotations

import iceoryx2 as iox2

from .control import CONTROL_SETTINGS
from .errors import DriverError
from .messages import LAYOUT_VERSION, JointState, TorqueCommand

#: Settings of both data services except `history_size` (docs/driver.md).
PUBSUB_SETTINGS = {
    "max_publishers": 1,
    "max_subscribers": 4,
    "max_nodes": 16,
    "subscriber_max_buffer_size": 4096,
    "subscriber_max_borrowed_samples": 2,
}
#: History of joint_state (a late controller gets the latest state) and torque_cmd (none).
HISTORY = {"joint_state": 1, "torque_cmd": 0}
#: Settings of both event services.
EVENT_SETTINGS = {"max_notifiers": 2, "max_listeners": 8, "max_nodes": 16, "event_id_max_value": 15}
#: Buffer of the driver's torque subscriber.
PORT_BUFFER = 4


def check_settings(wire: dict) -> None:
    """Refuses a `pointwise` binary whose service settings differ from these."""
    for key in ("joint_state", "torque_cmd"):
        want = dict(PUBSUB_SETTINGS, history_size=HISTORY[key], enable_safe_overflow=True)
        if wire["pubsub"][key] != want:
            raise DriverError(f"service {key}: the pointwise binary has {wire['pubsub'][key]}, this kit {want}")
    if wire["event"] != EVENT_SETTINGS:
        raise DriverError(f"event services: the pointwise binary has {wire['event']}, this kit {EVENT_SETTINGS}")
    if wire["request_response"] != CONTROL_SETTINGS:
        raise DriverError(
            f"control services: the pointwise binary has {wire['request_response']}, this kit {CONTROL_SETTINGS}"
        )


def _open_pubsub(node, name: str, payload, history: int):
    s = PUBSUB_SETTINGS
    service = (
        node.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(payload)
        .max_publishers(s["max_publishers"])
        .max_subscribers(s["max_subscribers"])
        .max_nodes(s["max_nodes"])
        .subscriber_max_buffer_size(s["subscriber_max_buffer_size"])
        .subscriber_max_borrowed_samples(s["subscriber_max_borrowed_samples"])
        .history_size(history)
        .enable_safe_overflow(True)
        .open_or_create()
    )
    c = service.static_config
    found = (
        c.max_publishers,
        c.max_subscribers,
        c.max_nodes,
        c.subscriber_max_buffer_size,
        c.subscriber_max_borrowed_samples,
        c.history_size,
        c.has_safe_overflow,
    )
    want = tuple(s.values()) + (history, True)
    if found != want:
        raise DriverError(f"service {name} exists with settings {found}, the contract needs {want}")
    return service


def _open_event(node, name: str):
    s = EVENT_SETTINGS
    service = (
        node.service_builder(iox2.ServiceName.new(name))
        .event()
        .max_notifiers(s["max_notifiers"])
        .max_listeners(s["max_listeners"])
        .max_nodes(s["max_nodes"])
        .event_id_max_value(s["event_id_max_value"])
        .disable_deadline()
        .disable_notifier_created_event()
        .disable_notifier_dropped_event()
        .disable_notifier_dead_event()
        .open_or_create()
    )
    c = service.static_config
    found = (c.max_notifiers, c.max_listeners, c.max_nodes, c.event_id_max_value)
    extras = (c.deadline, c.notifier_created_event, c.notifier_dropped_event, c.notifier_dead_event)
    if found != tuple(s.values()) or any(x is not None for x in extras):
        raise DriverError(f"event service {name} exists with other settings")
    return service


class DriverPorts:
    """The four ports of one driver, on the scenario's service names."""

    def __init__(self, services: dict, node_name: str):
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(node_name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        state_name = services["joint_state"]
        state_service = _open_pubsub(self.node, state_name, JointState, HISTORY["joint_state"])
        try:
            self.state_pub = (
                state_service.publisher_builder()
                .max_loaned_samples(2)
                .backpressure_strategy(iox2.BackpressureStrategy.DiscardData)
                .create()
            )
        except iox2.PublisherCreateError as e:
            raise DriverError(f"another plant already owns {state_name} ({e})") from e
        self.state_notifier = _open_event(self.node, services["joint_state_event"]).notifier_builder().create()
        torque_service = _open_pubsub(self.node, services["torque_cmd"], TorqueCommand, HISTORY["torque_cmd"])
        self.torque_sub = torque_service.subscriber_builder().buffer_size(PORT_BUFFER).history_request(0).create()
        self.torque_listener = _open_event(self.node, services["torque_cmd_event"]).listener_builder().create()
        #: Commands dropped for another layout version.
        self.refused = 0

    def publish_state(self, msg: JointState) -> None:
        """Publishes a state and notifies joint_state/event."""
        self.state_pub.send_copy(msg)
        self.state_notifier.notify()

    def drain_torque(self) -> list[TorqueCommand]:
        """Every queued command (this kit's layout only), oldest first."""
        self.torque_listener.try_wait()
        out = []
        while True:
            sample = self.torque_sub.receive()
            if sample is None:
                return out
            cmd = TorqueCommand.from_buffer_copy(sample.payload().contents)
            sample.delete()
            if cmd.layout_version == LAYOUT_VERSION:
                # The joint count is the runner's check (it knows the arm).
                out.append(cmd)
            else:
                self.refused += 1

    def wait_torque(self, timeout_s: float) -> list[TorqueCommand]:
        """The queued commands, waiting on torque_cmd/event up to `timeout_s` when
        there are none. The listener's timed wait is coarse (whole scheduler
        ticks); use it only for waits without a deadline."""
        cmds = self.drain_torque()
        if cmds or timeout_s <= 0:
            return cmds
        self.torque_listener.timed_wait(iox2.Duration.from_secs_f64(timeout_s))
        return self.drain_torque()
