"""Errors the CLI turns into one-line messages and exit codes."""


class FurnaceError(Exception):
    """A user-facing error: one line, exit code ``code`` (2 = bad usage/input)."""

    def __init__(self, message: str, code: int = 2):
        super().__init__(message)
        self.code = code
