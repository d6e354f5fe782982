"""A client of a robot's control services (docs/driver.md, "The control
service"): the controller's `control` and the driver runner's
`plant_control`, request-response services opened (never created) with the
contract's settings, read back and compared.
"""

from __future__ import annotations

import time

import iceoryx2 as iox2

from .errors import DriverError
from .messages import OUTCOME_UNSUPPORTED_LAYOUT, ControlRequest, ControlResponse
from .runner import monotonic_ns

#: Settings of both control services (docs/driver.md, "Service settings").
CONTROL_SETTINGS = {
    "max_servers": 1,
    "max_clients": 8,
    "max_nodes": 16,
    "max_active_requests_per_client": 2,
    "max_loaned_requests": 2,
    "max_response_buffer_size": 2,
    "max_borrowed_responses_per_pending_response": 2,
    "enable_safe_overflow_for_requests": True,
    "enable_safe_overflow_for_responses": True,
    "enable_fire_and_forget_requests": False,
}


class ControlClient:
    """One client of the control service `service` (a name from
    `Scenario.services`, e.g. `services["control"]`)."""

    def __init__(self, service: str, node_name: str):
        s = CONTROL_SETTINGS
        self.service = service
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(node_name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        builder = self.node.service_builder(iox2.ServiceName.new(service)).request_response(
            ControlRequest, ControlResponse
        )
        for key, value in s.items():
            builder = getattr(builder, key)(value)
        try:
            factory = builder.open()
        except iox2.RequestResponseOpenError as e:
            raise DriverError(f"no server on {service} ({e})") from e
        c = factory.static_config
        found = {
            "max_servers": c.max_servers,
            "max_clients": c.max_clients,
            "max_nodes": c.max_nodes,
            "max_active_requests_per_client": c.max_active_requests_per_client,
            "max_loaned_requests": c.max_loaned_requests,
            "max_response_buffer_size": c.max_response_buffer_size,
            "max_borrowed_responses_per_pending_response": c.max_borrowed_responses_per_pending_response,
            "enable_safe_overflow_for_requests": c.has_safe_overflow_for_requests,
            "enable_safe_overflow_for_responses": c.has_safe_overflow_for_responses,
            "enable_fire_and_forget_requests": c.does_support_fire_and_forget_requests,
        }
        if found != s:
            raise DriverError(f"service {service} exists with settings {found}, the contract needs {s}")
        self.client = factory.client_builder().create()
        self.sequence = 0

    def call(self, request: ControlRequest, timeout_s: float = 2.0) -> ControlResponse:
        """Sends `request` (numbered and stamped here) and returns its response
        (done or refused); a DriverError when none comes within `timeout_s` or
        the server does not speak the request's layout version."""
        self.sequence += 1
        request.sequence = self.sequence
        request.send_time_ns = monotonic_ns()
        pending = self.client.send_copy(request)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            response = pending.receive()
            if response is not None:
                r = ControlResponse.from_buffer_copy(response.payload().contents)
                response.delete()
                if r.outcome == OUTCOME_UNSUPPORTED_LAYOUT:
                    raise DriverError(
                        f"{self.service} speaks layout version {r.layout_version}: {r.text.decode(errors='replace')}"
                    )
                return r
            time.sleep(50e-6)
        raise DriverError(f"no answer on {self.service} within {timeout_s} s")
