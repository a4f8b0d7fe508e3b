"""Errors the CLI turns into one-line messages, and the one table of exit codes."""

EXIT_CODES = {"pass": 0, "fail": 1, "usage": 2, "inconclusive": 3, "interrupted": 130, "terminated": 143}
"""Exit status of every command and of ``Validation.exit_code``: 0 every check passed (and could
have seen the target bias), 1 a check failed (or a renderer did), 2 bad usage or input, 3 nothing
failed but some check was inconclusive or nothing was verified, 130 interrupted (Ctrl-C), 143
terminated (SIGTERM)."""


class FurnaceError(Exception):
    """A user-facing error: one line, exit code ``code`` (2 = bad usage/input)."""

    def __init__(self, message: str, code: int = EXIT_CODES["usage"]):
        super().__init__(message)
        self.code = code


class Terminated(KeyboardInterrupt):
    """SIGTERM (``timeout``, CI cancellation, a container stop), raised in the main process so that
    a run ends as it does on Ctrl-C: workers stopped, the run marked interrupted, exit 143."""

    code = EXIT_CODES["terminated"]


def interrupt_code(e: KeyboardInterrupt) -> int:
    """The exit code of an interrupt: 143 for SIGTERM, 130 for Ctrl-C."""
    return EXIT_CODES["terminated"] if isinstance(e, Terminated) else EXIT_CODES["interrupted"]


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
