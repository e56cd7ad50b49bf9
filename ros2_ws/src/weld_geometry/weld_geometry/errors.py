"""The exception base of weld_geometry."""


class GeometryError(ValueError):
    """Bad geometric input (an empty or non-finite polyline, a bad spacing, a bad arm file)."""


class ArmFileError(GeometryError):
    """The arm description file is missing, unreadable, or has a bad value (named in the text)."""
