"""The exception hierarchy of weld_bags: every error a bag file or a message type can cause."""


class BagError(Exception):
    """A bag that cannot be read, written or played, with what was wrong and where."""


class MessageTypeError(BagError):
    """A message type name or definition that cannot be resolved."""
