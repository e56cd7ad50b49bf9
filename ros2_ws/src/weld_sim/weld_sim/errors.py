"""The exception hierarchy of weld_sim, the simulated cell."""


class SimError(Exception):
    """A simulated camera, servo bus or welder that cannot do what was asked, and why."""


class SceneError(SimError):
    """A scene description that cannot be rendered (names the scene and the bad value)."""


class ProtocolError(SimError):
    """A Dynamixel Protocol 2.0 packet that cannot be built or parsed (names the bytes)."""
