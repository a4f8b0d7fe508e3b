"""The runner: plans seeds, renders batches (a local process pool by
default), stores each finished batch at once, and tells an observer.

Batches are independent tasks: ``Task(case_id, purpose, idx, spec, scene,
spp, seed)``, ``spec`` a :class:`~harness.spec.RendererSpec`. Seeds come from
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
from .spec import RendererSpec
from .store import RunStore

__all__ = ["Task", "batch_seeds", "Runner", "case_key", "Observer"]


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


def _render_task(task: Task):
    """Runs in a worker: returns a Batch or an error string (never raises across the pool)."""
    try:
        r = _RENDERERS.get(task.spec)
        if r is None:
            r = _RENDERERS[task.spec] = make_renderer(task.spec)
        return r.render(task.scene, task.spp, task.seed)
    except (RendererError, FurnaceError) as e:
        return f"{e}"
    except MemoryError:
        return f"{task.spec.text} ran out of memory at {task.spp} spp"
    except Exception as e:  # a renderer bug must not kill the run
        return f"{task.spec.text} failed: {type(e).__name__}: {e}"


class Runner:
    """Renders tasks, storing every finished batch; reuses stored ones."""

    def __init__(self, store: RunStore, run_id: str, *, workers: int | None = None, observer: Observer | None = None):
        self.store, self.run_id = store, run_id
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        self.observer = observer or _Silent()
        self.errors: dict[str, str] = {}
        self.rendered = 0
        self.reused = 0

    def run(self, tasks: list[Task], label: str = "rendering") -> dict[tuple, Batch]:
        out: dict[tuple, Batch] = {}
        todo = []
        for t in tasks:
            b = self.store.get(self.run_id, t.case_id, t.purpose, t.idx)
            if b is not None and b.spp == t.spp and b.seed == t.seed:
                out[(t.case_id, t.purpose, t.idx)] = b
                self.reused += 1
            else:
                todo.append(t)
        if not todo:
            return out
        prog = self.observer
        prog.start(label, len(todo))
        try:
            serial = self.workers <= 1 or len(todo) == 1 or any(not t.spec.parallel for t in todo)
            if serial:
                for t in todo:
                    if t.case_id in self.errors:      # one failure per case is enough evidence
                        prog.advance(t)
                        continue
                    self._finish(t, _render_task(t), out, prog)
            else:
                with ProcessPoolExecutor(max_workers=self.workers) as ex:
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
                            self._finish(t, f.result(), out, prog)
                            nxt = next(it, None)
                            if nxt is not None:
                                pending[ex.submit(_render_task, nxt)] = nxt
        finally:
            prog.close()
        return out

    def _finish(self, t: Task, res, out, prog):
        if isinstance(res, str):
            self.errors.setdefault(t.case_id, res)
        else:
            self.store.put(self.run_id, t.case_id, t.purpose, t.idx, res)
            out[(t.case_id, t.purpose, t.idx)] = res
            self.rendered += 1
        prog.advance(t)
