"""The exceptions of weld_anfis: one base class, messages that say what was wrong."""


class AnfisError(Exception):
    """Base class of every error raised by weld_anfis."""


class ModelFileError(AnfisError):
    """An ANFIS model file is missing, unreadable, of another format version or for another arm."""


class TrainingError(AnfisError):
    """Training data or training settings are unusable (the text names the value)."""
