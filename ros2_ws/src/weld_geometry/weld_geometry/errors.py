"""The exception base of weld_geometry."""


class GeometryError(ValueError):
    """Bad geometric input (an empty or non-finite polyline, a bad spacing, a bad arm file)."""
