"""A Dask executor: batches render on a Dask cluster instead of this machine's process pool.

Batches are independent tasks seeded by ``SeedSequence.spawn`` (:func:`harness.runner.batch_seeds`),
so where a batch renders never changes it: the same run seed gives the same batches, and for a
renderer that plans from samples (ours) the same verdict, on either executor. Each finished batch
comes back to this process and is stored at once, as with the local pool.

``DaskExecutor()`` starts a ``LocalCluster`` (one single-threaded worker process per core, or
``workers``); ``DaskExecutor("tcp://host:8786")`` uses a running scheduler, whose workers must
have furnace (and the renderer under test) installed. Dask is an optional extra:
``pip install -e '.[dask]'``.
"""
from __future__ import annotations

import os

from .errors import FurnaceError
from .runner import render_task

__all__ = ["DaskExecutor", "available"]


def available() -> bool:
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _reachable(address: str, timeout: float) -> None:
    """Raise OSError at once where a tcp:// scheduler's port refuses or its host does not resolve
    (Dask's client retries a refused connection until its whole timeout, 30 s, has passed)."""
    import socket
    from urllib.parse import urlsplit
    u = urlsplit(address if "://" in address else f"tcp://{address}")
    if u.scheme != "tcp" or not u.hostname or u.port is None:
        return                               # (another protocol: Dask's own connect decides)
    with socket.create_connection((u.hostname, u.port), timeout=timeout):
        pass


class DaskExecutor:
    """``results(todo)`` like :class:`harness.runner.LocalPool`, on a Dask cluster. ``remote``:
    every task goes to the cluster, renderers handed to the API as Python objects too (pickled
    with the task, which ``cloudpickle`` does for closures and local classes)."""
    name = "dask"
    remote = True

    def __init__(self, scheduler: str | None = None, *, workers: int | None = None, timeout: float = 30.0):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise FurnaceError("--executor dask needs Dask: pip install -e '.[dask]' (or 'dask[distributed]')") \
                from None
        self.scheduler = scheduler
        self._cluster = None
        try:
            if scheduler:
                _reachable(scheduler, timeout)
                self.client = Client(scheduler, timeout=timeout)
            else:
                n = workers or os.cpu_count() or 1
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                             dashboard_address=None)
                self.client = Client(self._cluster, timeout=timeout)
        except OSError as e:
            self.close()
            raise FurnaceError(f"cannot reach the Dask scheduler {scheduler!r}: {e}") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    @property
    def description(self) -> str:
        where = self.scheduler or "a LocalCluster"
        return f"Dask ({where}, {self.workers} workers)"

    def results(self, todo: list):
        from dask.distributed import as_completed
        from .renderers import make_renderer
        own = {}
        for t in todo:
            if t.spec.handle and t.spec not in own:       # an API object: travels with its tasks
                own[t.spec] = make_renderer(t.spec)
        futures = {self.client.submit(render_task, t, own.get(t.spec), pure=False): t for t in todo}
        try:
            for f in as_completed(futures):
                try:
                    res = f.result()
                except Exception as e:  # noqa: BLE001 - a worker lost or a task that did not unpickle
                    res = f"{futures[f].spec.text} failed on the Dask cluster: {type(e).__name__}: {e}"
                yield futures[f], res
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        client, cluster = getattr(self, "client", None), self._cluster
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
