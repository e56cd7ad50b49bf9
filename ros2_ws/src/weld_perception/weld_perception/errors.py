"""The exception base class of weld_perception; every error it raises derives from it."""


class PerceptionError(Exception):
    """Base class of every error raised by weld_perception (text names the bad value)."""


class ImageConversionError(PerceptionError):
    """An image message cannot be turned into an array: encoding, size or data is wrong."""


class CalibrationError(PerceptionError):
    """A calibration input (image, points, file) is unusable; the text says which and why."""
