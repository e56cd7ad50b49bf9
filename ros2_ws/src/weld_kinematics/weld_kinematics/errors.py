"""The exceptions of weld_kinematics: one base class, messages that say what was wrong."""


class KinematicsError(Exception):
    """Base class of every error raised by weld_kinematics."""


class PlanningError(KinematicsError):
    """A joint path cannot be turned into a trajectory; the text names the index and value."""


class JointPathError(PlanningError):
    """A joint path is refused: NaN, a jump, a point outside the limits, too few points.

    ``index`` is the offending point (or the point count when there are too few) and ``value``
    the offending value, when there is one.
    """

    def __init__(self, message: str, index: int | None = None, value: float | None = None):
        super().__init__(message)
        self.index = index
        self.value = value


class PlannerConfigError(KinematicsError):
    """A planner setting is out of its range or not a number (named in the text)."""
