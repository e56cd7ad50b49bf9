"""The exceptions of weld_kinematics: one base class, messages that say what was wrong."""


class KinematicsError(Exception):
    """Base class of every error raised by weld_kinematics."""


class ArmFileError(KinematicsError):
    """The arm description file is missing, unreadable, or has a bad value (named in the text)."""


class PlanningError(KinematicsError):
    """A joint path cannot be turned into a trajectory; the text names the index and value."""
