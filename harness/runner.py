"""The runner: plans seeds, renders batches (a local process pool by
default), stores each finished batch at once, and tells an observer.

Batches are independent tasks: ``Task(case_id, purpose, idx, spec, scene,
spp, seed)``, ``spec`` a :class:`~harness.renderers.spec.RendererSpec`. Seeds come from
``SeedSequence(run_seed).spawn`` per case and purpose, so any batch can be
recomputed alone, in any order, on any machine. Progress goes to an
:class:`Observer` (the CLI shows it with rich; the API passes none).
"""
from __future__ import annotations

import hashlib
import os
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .batch import Batch
from .errors import FurnaceError
from .renderers import RendererError, make_renderer
from .renderers.spec import RendererSpec
from .store import RunStore

__all__ = ["Task", "batch_seeds", "Runner", "LocalPool", "case_key", "Observer", "render_task"]


@dataclass(frozen=True)
class Task:
    case_id: str
    purpose: str
    idx: int
    spec: RendererSpec
    scene: object
    spp: int
    seed: int

    @property
    def paths(self) -> int:
        return self.spp * self.scene.camera.width * self.scene.camera.height


class Observer(Protocol):
    """What the runner tells about its progress: a phase starts (with its number of
    batches to render), a batch is done, the phase ends."""

    def start(self, label: str, total: int) -> None: ...

    def advance(self, task: Task) -> None: ...

    def close(self) -> None: ...


class _Silent:
    def start(self, label, total):
        pass

    def advance(self, task):
        pass

    def close(self):
        pass


def case_key(*parts) -> str:
    return hashlib.sha1("|".join(str(p) for p in parts).encode()).hexdigest()[:12]


def batch_seeds(run_seed: int, case_id: str, purpose: str, n: int) -> list[int]:
    """n independent 63-bit seeds for one case and purpose, reproducible from run_seed."""
    key = int(hashlib.sha1(f"{case_id}/{purpose}".encode()).hexdigest()[:8], 16)
    ss = np.random.SeedSequence([int(run_seed), key])
    return [int(c.generate_state(2, np.uint64)[0] >> np.uint64(1)) for c in ss.spawn(n)]


_RENDERERS: dict = {}


def _render_task(task: Task, renderer=None):
    """Runs in a worker: returns a Batch or an error string (never raises across the pool).
    ``renderer``: the adapter itself, for one that lives in the caller's process (an API object
    sent to a Dask worker)."""
    try:
        r = renderer if renderer is not None else _RENDERERS.get(task.spec)
        if r is None:
            r = _RENDERERS[task.spec] = make_renderer(task.spec)
        return r.render(task.scene, task.spp, task.seed)
    except (RendererError, FurnaceError) as e:
        return f"{e}"
    except MemoryError:
        return f"{task.spec.text} ran out of memory at {task.spp} spp"
    except (Exception, SystemExit) as e:  # a renderer bug (or its sys.exit) must not kill the run
        return f"{task.spec.text} failed: {type(e).__name__}: {e}"


def default_signals() -> None:
    """A worker's initializer: SIGTERM back to its default (a worker forked from the CLI would
    inherit the handler that turns SIGTERM into an exception, and live on), and the worker dies
    with the process that started it (killed with SIGKILL, that process could not end it). It
    also keeps freed arrays for reuse, as the ``furnace`` command does
    (:func:`estimators.memory.keep_freed_memory`: a worker is a process of furnace's own)."""
    import signal
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    from .renderers.guard import die_with_parent
    die_with_parent()
    from estimators.memory import keep_freed_memory
    keep_freed_memory()


def kill_pool(ex: ProcessPoolExecutor) -> None:
    """Stop a pool now: queued tasks cancelled, its worker processes killed (a worker forked
    from a process that handles SIGTERM would only raise in its task and go on), and its
    manager thread ended (:func:`_end_manager_thread`)."""
    procs = list(getattr(ex, "_processes", {}).values())   # the pool keeps its processes here
    manager = getattr(ex, "_executor_manager_thread", None)
    results = getattr(ex, "_result_queue", None)           # (shutdown forgets it)
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.kill()
    for p in procs:
        p.join(timeout=5)
    _end_manager_thread(manager, getattr(results, "_writer", None))


def _end_manager_thread(manager, writer, seconds: float = 10.0) -> None:
    """A worker killed while it sends its result leaves part of a message in the result pipe (a
    batch's message is larger than the 16 KiB multiprocessing writes at once, so a send is several
    writes). The pool's manager thread then waits for the rest forever, and the interpreter's exit
    waits for that thread: a run hung after "terminated" (the CI run of afb2442). This process
    holds the pipe's write end too, so zeros complete the message; it does not unpickle, the
    manager thread marks the pool broken and ends. A thread that ends by itself gets no zeros."""
    if manager is None:
        return
    import time
    deadline = time.monotonic() + seconds
    manager.join(timeout=0.2)
    if not manager.is_alive() or writer is None:
        return
    try:
        fd = writer.fileno()
        os.set_blocking(fd, False)            # (never wait on a full pipe: the thread reads it)
    except (OSError, ValueError):
        return
    while manager.is_alive() and time.monotonic() < deadline:
        try:
            os.write(fd, bytes(1 << 16))
        except OSError:
            pass
        manager.join(timeout=0.05)


class LocalPool:
    """The default executor: this machine's processes (``workers`` of them), at most two tasks a
    worker in flight, results as they finish. One pool serves every phase of a run (pilots,
    looks, precision rounds), so its workers keep their renderers and compiled scenes between
    phases; ``close()`` ends it."""
    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        self._ex: ProcessPoolExecutor | None = None

    def results(self, todo: list):
        """(task, Batch or error string) for every task of ``todo``, in the order they finish. A
        consumer that stops early (an interrupt, an error) kills the pool's workers (the next
        phase starts a new pool)."""
        if self._ex is None:
            self._ex = ProcessPoolExecutor(max_workers=self.workers, initializer=default_signals)
        ex = self._ex
        try:
            pending: dict[Future, Task] = {}
            it = iter(todo)
            for t in it:
                pending[ex.submit(_render_task, t)] = t
                if len(pending) >= 2 * self.workers:
                    break
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    t = pending.pop(f)
                    yield t, f.result()
                    nxt = next(it, None)
                    if nxt is not None:
                        pending[ex.submit(_render_task, nxt)] = nxt
        except BaseException:
            self._ex = None
            kill_pool(ex)
            raise

    def close(self) -> None:
        if self._ex is not None:
            ex, self._ex = self._ex, None
            ex.shutdown(wait=True, cancel_futures=True)


class Runner:
    """Renders tasks, storing every finished batch; reuses stored ones. ``executor``: where
    batches render (default :class:`LocalPool` with ``workers``; :mod:`harness.dask` for a Dask
    cluster); a batch's result depends on its task alone, so the executor never changes one."""

    def __init__(self, store: RunStore, run_id: str, *, workers: int | None = None, observer: Observer | None = None,
                 executor=None):
        self.store, self.run_id = store, run_id
        self.executor = executor if executor is not None else LocalPool(workers)
        self._own = executor is None
        self.workers = getattr(self.executor, "workers", 1)
        self.observer = observer or _Silent()
        self.errors: dict[str, str] = {}
        self.rendered = 0
        self.reused = 0

    def run(self, tasks: list[Task], label: str = "rendering") -> dict[tuple, Batch]:
        out: dict[tuple, Batch] = {}
        todo = []
        for t in tasks:
            b = self.store.get(self.run_id, t.case_id, t.purpose, t.idx)
            cam = t.scene.camera
            if b is not None and b.spp == t.spp and b.seed == t.seed and b.mean.shape == (cam.height, cam.width, 3):
                out[(t.case_id, t.purpose, t.idx)] = b
                self.reused += 1
            else:
                todo.append(t)
        if not todo:
            return out
        prog = self.observer
        prog.start(label, len(todo))
        try:
            remote = getattr(self.executor, "remote", False)   # a cluster takes every task it can pickle
            serial = (not remote and (self.workers <= 1 or len(todo) == 1 or any(not t.spec.parallel for t in todo)))
            if serial:
                for t in todo:
                    if t.case_id in self.errors:      # one failure per case is enough evidence
                        prog.advance(t)
                        continue
                    self._finish(t, _render_task(t), out, prog)
            else:
                results = self.executor.results(todo)
                try:
                    for t, res in results:
                        self._finish(t, res, out, prog)
                finally:
                    results.close()           # (an interrupt here, not in its wait: the pool ends now too)
        finally:
            prog.close()
        return out

    def close(self) -> None:
        """End the processes of a pool this runner made (an executor handed in is its caller's)."""
        if self._own:
            self.executor.close()

    def _finish(self, t: Task, res, out, prog):
        if isinstance(res, str):
            self.errors.setdefault(t.case_id, res)
        else:
            self.store.put(self.run_id, t.case_id, t.purpose, t.idx, res)
            out[(t.case_id, t.purpose, t.idx)] = res
            self.rendered += 1
        prog.advance(t)


render_task = _render_task


def probe_reproducibility(spec: RendererSpec, scene, spp: int, seed: int, stored: np.ndarray,
                          renders: int = 2) -> dict:
    """Whether a renderer gives the same image for the same seed: one of the run's own batches
    (``stored``: its mean, rendered at ``spp`` with ``seed``) rendered again by ``renders`` fresh
    adapters, each image compared bit for bit with the run's -- what a resumed run does when it
    renders a missing batch again. Our tracer is reproducible by construction; another renderer
    may not be (threads, JIT), and then a repeated or resumed run cannot reproduce its verdict bit
    for bit. Returns {bit_identical, pixels_differing, max_relative_difference (largest pixel
    difference over the image's mean), renders (the run's image counted), spp, seed}."""
    first = np.asarray(stored, dtype=np.float64)
    imgs = [first] + [make_renderer(spec).render(scene, spp, seed).mean for _ in range(renders)]
    same = all(np.array_equal(first, x, equal_nan=True) for x in imgs[1:])
    fin = np.isfinite(first)
    scale = float(np.mean(np.abs(first[fin]))) if fin.any() else 1.0
    diffs = [np.abs(x - first)[fin & np.isfinite(x)] for x in imgs[1:]]
    diff = max((float(d.max()) for d in diffs if d.size), default=0.0)
    scale = scale or 1.0
    npix = max((int(np.any((x != first) & ~(np.isnan(x) & np.isnan(first)), axis=-1).sum()) for x in imgs[1:]),
               default=0)
    return {"bit_identical": bool(same), "pixels_differing": npix, "max_relative_difference": diff / scale,
            "renders": len(imgs), "spp": spp, "seed": seed}
