"""Errors the CLI turns into one-line messages and exit codes."""


class FurnaceError(Exception):
    """A user-facing error: one line, exit code ``code`` (2 = bad usage/input)."""

    def __init__(self, message: str, code: int = 2):
        super().__init__(message)
        self.code = code


class Terminated(KeyboardInterrupt):
    """SIGTERM (``timeout``, CI cancellation, a container stop), raised in the main process so that
    a run ends as it does on Ctrl-C: workers stopped, the run marked interrupted, exit 143."""

    code = 143
