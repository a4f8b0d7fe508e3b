"""One run's lifecycle, for every command that stores a run (suite, validate, stress, diagnose,
bench) and for the Python API: the store, the run id (new or resumed), its status, SIGTERM as an
interrupt, what an interrupt leaves and how to resume, and the exit code.

    life = RunLifecycle(store, "validate", settings.key())
    life.resume(opts.resume)                 # None, a run id or 'latest'; FurnaceError if unusable
    with life.running():                     # the run exists from here; an interrupt marks it interrupted
        verdict = run_suite(..., run_id=life.run_id)
    life.finish(result, verdict.exit_code, verdict.counts())

A run is ``running`` while it renders, then ``passed`` / ``failed`` / ``inconclusive`` (from
the exit code, :data:`STATUS_OF_EXIT`), ``interrupted`` (Ctrl-C or SIGTERM: its finished
batches are stored and ``--resume`` takes it up) or ``error`` (anything else that ended it).
Exit codes come from :data:`harness.errors.EXIT_CODES`.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from .errors import EXIT_CODES, FurnaceError, Terminated, interrupt_behind, interrupt_code
from .store import RunStore

__all__ = ["RunLifecycle", "STATUS_OF_EXIT", "EXIT_CODES", "sigterm_as_interrupt", "interrupt_message"]

STATUS_OF_EXIT = {EXIT_CODES["pass"]: "passed", EXIT_CODES["fail"]: "failed", EXIT_CODES["inconclusive"]: "inconclusive"}
"""The stored status of a finished run, by its exit code."""


def _terminate(signum, frame):
    raise Terminated()


@contextmanager
def sigterm_as_interrupt():
    """SIGTERM raises :class:`~harness.errors.Terminated` in the block (in the main thread), so a
    ``timeout``, a CI cancellation or a container stop ends a run as Ctrl-C does; the previous
    handler is put back after."""
    if threading.current_thread() is not threading.main_thread():
        yield                                        # (an embedding program's thread: no signals here)
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def interrupt_message(e: KeyboardInterrupt, run_id: str | None = None, resumable: bool = True) -> str:
    """What an interrupt left, in one line: the stored batches and the resume command."""
    what = "terminated" if isinstance(e, Terminated) else "interrupted"
    if not resumable:
        return f"{what}: the bench stores its result only when it finishes"
    if run_id is None:
        return f"{what} before a run was stored (nothing to resume)"
    return f"{what}; finished batches are stored: resume with --resume {run_id}"


class RunLifecycle:
    """A run in a store, from its id to its final status (see the module).

    ``resumable``: whether an interrupted run can be taken up again (a bench stores its result
    only at its end). ``convert``: an interrupt becomes a one-line :class:`FurnaceError` with the
    resume hint and exit 130 / 143 (the command line); otherwise it is re-raised as it came (the
    Python API)."""

    def __init__(self, store: RunStore, command: str, config: dict, *, resumable: bool = True, convert: bool = True):
        self.store, self.command, self.config = store, command, config
        self.resumable, self.convert = resumable, convert
        self.run_id: str | None = None

    def resume(self, which: str | None) -> str | None:
        """Take up a stored run: ``'latest'`` (the newest with the same settings) or a run id, which
        must have been made with the same settings. None: a new run. FurnaceError if unusable."""
        if not which:
            return None
        if which == "latest":
            rid = self.store.find_resumable(self.command, self.config)
            if rid is None:
                raise FurnaceError("--resume: no stored run with the same settings; run without --resume first")
        else:
            stored = self.store.run_config(which)
            if stored is None:
                raise FurnaceError(f"--resume: no stored run {which!r} (see 'furnace runs')")
            if stored != self.config:
                raise FurnaceError(f"--resume: run {which!r} was made with other settings")
            rid = which
        self.run_id = rid
        return rid

    @contextmanager
    def running(self):
        """The run exists (created here unless resumed) for the block; an interrupt marks it
        interrupted, any other error marks it ``error``."""
        self.store.check_writable()              # (a read-only store fails here, not after the rendering)
        if self.run_id is None:
            self.run_id = self.store.create_run(self.command, self.config)
        else:
            self.store.claim(self.run_id)        # this process owns the resumed run now
        try:
            yield self.run_id
        except BaseException as e:
            cause = interrupt_behind(e)
            self.store.finish_run(self.run_id, "interrupted" if cause is not None else "error")
            if cause is None or not self.convert:
                raise
            raise FurnaceError(interrupt_message(cause, self.run_id, self.resumable), interrupt_code(cause)) from None

    def finish(self, result: dict, exit_code: int, counts: dict | None = None) -> None:
        """Store the result, then the status that ``exit_code`` means."""
        self.store.save_result(self.run_id, result)
        self.store.finish_run(self.run_id, STATUS_OF_EXIT.get(exit_code, "failed"), counts)
