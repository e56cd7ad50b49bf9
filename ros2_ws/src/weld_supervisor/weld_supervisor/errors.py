"""The exception hierarchy of weld_supervisor."""


class SupervisorError(Exception):
    """A run of the stack that cannot go on as asked; the text says what to change."""


class StackError(SupervisorError):
    """The stack cannot start as asked (a bad option or file, named); the run exits 2."""


class ReportError(SupervisorError):
    """Not enough was recorded to report on the weld; the text says what is missing."""
