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


def interrupt_behind(e: BaseException | None) -> KeyboardInterrupt | None:
    """The interrupt ``e`` is, or was raised while handling (its ``__context__`` chain), if any:
    cleanup code that breaks while Ctrl-C or SIGTERM unwinds it is part of that interrupt."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__context__
    return None
