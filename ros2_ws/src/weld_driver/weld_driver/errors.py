"""The exceptions of weld_driver: one base class, messages that say what was wrong."""


class DriverError(Exception):
    """Base class of every error raised by weld_driver."""


class BusError(DriverError):
    """The servo bus cannot be opened or set up (wrong port, wrong model, no answer)."""


class TorchError(DriverError):
    """The torch backend cannot be opened or a set-point is out of range."""


class PlanError(DriverError):
    """A weld trajectory is not valid to execute; the text names the bad value."""
