"""The run store: a SQLite index plus one ``.npz`` file per finished batch.

Every batch is written the moment it finishes, atomically (temporary file,
fsync, ``os.replace``), and only then indexed, so an interrupted run loses at
most the batches that were still rendering. An interrupt (Ctrl-C, SIGTERM) that
arrives while a batch is being committed is held until the file and its index
row are both written, then delivered: a commit is never cut in half (one cut
inside ``np.savez`` once turned Ctrl-C into a ``ValueError`` traceback). ``--resume`` reuses stored batches
by (run, case, purpose, index): nothing finished is computed twice.
"""
from __future__ import annotations

import json
import os
import signal
import sqlite3
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .batch import Batch
from .errors import FurnaceError

__all__ = ["RunStore", "default_root"]

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY, created REAL, command TEXT, config TEXT, status TEXT, verdict TEXT
);
CREATE TABLE IF NOT EXISTS batches (
    run_id TEXT, case_id TEXT, purpose TEXT, idx INTEGER, seed INTEGER, spp INTEGER,
    seconds REAL, nonfinite INTEGER, path TEXT, meta TEXT,
    PRIMARY KEY (run_id, case_id, purpose, idx)
);
"""


_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def uninterrupted():
    """Hold SIGINT and SIGTERM for the block, then deliver them to the handlers that were in place
    (so Ctrl-C still raises KeyboardInterrupt, the CLI's SIGTERM still raises Terminated), right
    after the block. Outside the main thread (where Python delivers no signals) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[tuple[int, object]] = []
    # (a handler installed outside Python reads as None and could not be put back: left alone)
    previous = {s: signal.signal(s, lambda signum, frame: held.append((signum, frame)))
                for s in _HELD_SIGNALS if signal.getsignal(s) is not None}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for signum, frame in held[:1]:           # one interrupt ends the run; a second adds nothing
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def default_root() -> Path:
    return Path(os.environ.get("FURNACE_HOME", ".furnace"))



def _plain(v) -> bool:
    """Whether a batch meta value is kept in the store: scalars, and lists / dicts of them
    (the sample audit), as JSON writes them."""
    if isinstance(v, (int, float, str, bool, type(None))):
        return True
    if isinstance(v, (list, tuple)):
        return all(_plain(x) for x in v)
    if isinstance(v, dict):
        return all(isinstance(k, str) and _plain(x) for k, x in v.items())
    return False

class RunStore:
    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root) if root is not None else default_root()
        try:
            (self.root / "batches").mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise FurnaceError(f"cannot create the run store at {self.root}: {e.strerror}") from None
        self.db_path = self.root / "index.sqlite"
        with self._db() as db:
            db.executescript(SCHEMA)

    @contextmanager
    def _db(self):
        db = sqlite3.connect(self.db_path, timeout=30)
        try:
            yield db
            db.commit()
        except sqlite3.DatabaseError as e:
            raise FurnaceError(f"run store {self.db_path} is unreadable: {e}") from None
        finally:
            db.close()

    # ------------------------------------------------------------ runs
    def create_run(self, command: str, config: dict, run_id: str | None = None) -> str:
        """A new run's id: the given one (kept if it exists), else time and process id, with a
        suffix when a run of the same second and process exists (two runs never share an id)."""
        with self._db() as db:
            if run_id is None:
                base = time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid() % 10000:04d}"
                run_id, k = base, 1
                while db.execute("SELECT 1 FROM runs WHERE run_id = ?", (run_id,)).fetchone():
                    k += 1
                    run_id = f"{base}-{k}"
            db.execute("INSERT OR IGNORE INTO runs VALUES (?, ?, ?, ?, ?, ?)",
                       (run_id, time.time(), command, json.dumps(config, sort_keys=True), "running", None))
        return run_id

    def find_resumable(self, command: str, config: dict) -> str | None:
        with self._db() as db:
            row = db.execute("SELECT run_id FROM runs WHERE command = ? AND config = ? ORDER BY created DESC LIMIT 1",
                             (command, json.dumps(config, sort_keys=True))).fetchone()
        return row[0] if row else None

    def run_config(self, run_id: str) -> dict | None:
        with self._db() as db:
            row = db.execute("SELECT config FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        return json.loads(row[0]) if row else None

    def finish_run(self, run_id: str, status: str, verdict: dict | None = None):
        with self._db() as db:
            db.execute("UPDATE runs SET status = ?, verdict = ? WHERE run_id = ?",
                       (status, json.dumps(verdict) if verdict is not None else None, run_id))

    def runs(self) -> list[dict]:
        with self._db() as db:
            rows = db.execute("SELECT r.run_id, r.created, r.command, r.status, r.verdict, "
                              "(SELECT COUNT(*) FROM batches b WHERE b.run_id = r.run_id), "
                              "(SELECT COALESCE(SUM(seconds), 0) FROM batches b WHERE b.run_id = r.run_id) "
                              "FROM runs r ORDER BY r.created DESC").fetchall()
        return [{"run_id": r[0], "created": r[1], "command": r[2], "status": r[3],
                 "verdict": json.loads(r[4]) if r[4] else None, "batches": r[5], "render_seconds": r[6]}
                for r in rows]

    def latest(self, commands) -> str | None:
        """The newest run of one of ``commands`` that stored a result."""
        for r in self.runs():
            if r["command"] in commands and self.result_path(r["run_id"]).exists():
                return r["run_id"]
        return None

    # --------------------------------------------------------- results
    def result_path(self, run_id: str) -> Path:
        return self.root / "results" / f"{run_id}.json"

    def save_result(self, run_id: str, result: dict) -> Path:
        """A finished run's result (the verdict or the bench's numbers) as JSON, written atomically."""
        path = self.result_path(run_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        with uninterrupted():
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            try:
                with os.fdopen(fd, "w") as f:
                    json.dump(result, f, indent=1, default=_jsonable)
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, path)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
        return path

    def load_result(self, run_id: str) -> dict:
        path = self.result_path(run_id)
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            known = self.run_config(run_id) is not None
            raise FurnaceError(f"run {run_id!r} has no stored result" + ("" if known else " (no such run: see "
                               "'furnace runs')")) from None
        except (OSError, ValueError) as e:
            raise FurnaceError(f"stored result {path} is unreadable: {e}") from None

    # --------------------------------------------------------- batches
    def has(self, run_id, case_id, purpose, idx) -> bool:
        with self._db() as db:
            return db.execute("SELECT 1 FROM batches WHERE run_id=? AND case_id=? AND purpose=? AND idx=?",
                              (run_id, case_id, purpose, idx)).fetchone() is not None

    def put(self, run_id: str, case_id: str, purpose: str, idx: int, batch: Batch) -> None:
        d = self.root / "batches" / run_id
        d.mkdir(parents=True, exist_ok=True)
        name = f"{case_id}-{purpose}-{idx:05d}.npz"
        arrays = {"mean": batch.mean}
        if batch.second_moment is not None:
            arrays["second_moment"] = batch.second_moment
        if batch.third_moment is not None:
            arrays["third_moment"] = batch.third_moment
        meta = json.dumps({k: v for k, v in batch.meta.items() if _plain(v)})
        with uninterrupted():
            fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    np.savez(f, **arrays)
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, d / name)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
            with self._db() as db:
                db.execute("INSERT OR REPLACE INTO batches VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                           (run_id, case_id, purpose, idx, batch.seed, batch.spp, batch.seconds, batch.nonfinite,
                            str(Path(run_id) / name), meta))

    def get(self, run_id, case_id, purpose, idx) -> Batch | None:
        with self._db() as db:
            row = db.execute("SELECT seed, spp, seconds, nonfinite, path, meta FROM batches "
                             "WHERE run_id=? AND case_id=? AND purpose=? AND idx=?",
                             (run_id, case_id, purpose, idx)).fetchone()
        if row is None:
            return None
        path = self.root / "batches" / row[4]
        try:
            with open(path, "rb") as fh, np.load(fh) as z:   # (np.load(path) leaks the file when it fails)
                mean = z["mean"]
                sm = z["second_moment"] if "second_moment" in z.files else None
                tm = z["third_moment"] if "third_moment" in z.files else None
        except Exception:  # noqa: BLE001 - truncated (EOFError), not a zip (BadZipFile), garbled: all damaged
            return None  # a damaged file is recomputed, never trusted
        return Batch(mean=mean, spp=row[1], seed=row[0], seconds=row[2], second_moment=sm, third_moment=tm,
                     nonfinite=row[3], meta=json.loads(row[5]))
