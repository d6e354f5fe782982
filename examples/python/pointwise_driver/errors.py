"""The one error type of the kit."""


class DriverError(Exception):
    """A problem with the scenario, the arm or the services, reported as one line."""
