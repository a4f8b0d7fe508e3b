"""A renderer that runs as a persistent worker process (Cycles, LuxCore): one line protocol, one
life cycle, written once.

The worker reads one JSON request per line on its stdin and answers each with one line that
starts with its ``marker``; everything else it prints on stdout (a renderer's own messages) is
ignored. It is started on first use and again after it exits, in its own process group that
dies with furnace (:mod:`.guard`), and stopped by closing its stdin (killed if it does not go).
Its scratch folder (the meshes, the images it writes) is removed with the adapter, and by the
guard if furnace is killed.
"""
from __future__ import annotations

import json
import queue
import shutil
import subprocess
import tempfile
import threading
import weakref

from .base import RendererError
from .guard import die_with_parent, guard

__all__ = ["WorkerProcess"]


class WorkerProcess:
    """``argv``: the worker's command line; ``marker``: the prefix of its reply lines;
    ``what``: its name in errors ("the LuxCore worker"); ``name``: the renderer's, which starts
    every error. ``folder``: a scratch folder of the adapter's (``prefix``), removed with it."""

    def __init__(self, argv: list, marker: str, what: str, name: str, prefix: str):
        self.argv, self.marker, self.what, self.name = list(argv), marker, what, name
        self.folder = tempfile.mkdtemp(prefix=prefix)
        weakref.finalize(self, shutil.rmtree, self.folder, ignore_errors=True)
        guard.folder(self.folder)
        self._box = [None]
        weakref.finalize(self, _stop, self._box)
        self._lines: queue.Queue = queue.Queue()
        self._mesh_scene, self._mesh_paths = None, []

    def _process(self) -> subprocess.Popen:
        p = self._box[0]
        if p is None or p.poll() is not None:
            p = subprocess.Popen(self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                 text=True, encoding="utf-8", errors="replace", bufsize=1, start_new_session=True,
                                 preexec_fn=die_with_parent)
            guard.group(p.pid)
            self._box[0] = p
            self._lines = queue.Queue()
            # a thread reads the worker's stdout and keeps the protocol's replies
            threading.Thread(target=_pump, args=(p.stdout, self._lines, self.marker), daemon=True).start()
        return p

    def request(self, req: dict, timeout: float, context: str) -> dict:
        """Sends ``req`` and returns the worker's reply (a dict); RendererError if it exits, times
        out (it is stopped then; ``context`` says which render) or answers with an error."""
        p = self._process()
        try:
            p.stdin.write(json.dumps(req) + "\n")
            p.stdin.flush()
        except BrokenPipeError:
            raise RendererError(f"{self.name}: {self.what} exited") from None
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            _stop([p])
            raise RendererError(f"{self.name}: timed out after {timeout:g} s ({context})") from None
        if line is None:
            raise RendererError(f"{self.name}: {self.what} exited (status {p.wait()})")
        reply = json.loads(line)
        if "error" in reply:
            raise RendererError(f"{self.name}: {reply['error']}")
        return reply

    def meshes(self, scene, segments: int) -> list:
        """Each object's triangles as a PLY in the scratch folder (:mod:`analytic_scenes.mesh`),
        written once per scene: the geometry the worker renders, and the one a second renderer is
        given."""
        from analytic_scenes.mesh import write_scene
        if self._mesh_scene != scene:
            self._mesh_paths, self._mesh_scene = write_scene(scene, self.folder, segments), scene
        return self._mesh_paths

    def stop(self) -> None:
        _stop(self._box)


def _pump(stream, lines: queue.Queue, marker: str) -> None:
    try:
        for line in stream:
            if line.startswith(marker):
                lines.put(line[len(marker):])
    except ValueError:                  # (closed under us when the adapter stops the worker)
        pass
    finally:
        lines.put(None)
        stream.close()


def _stop(box) -> None:
    """End the worker: its stdin closed (it exits at end of input), killed if it does not."""
    p = box[0]
    if p is None:
        return
    try:
        p.stdin.close()
    except Exception:  # noqa: BLE001 - already closed or broken
        pass
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=10)
