"""The run store: a SQLite index plus one ``.npz`` file per finished batch.

Every batch is written the moment it finishes, atomically (temporary file,
``os.replace``), and only then indexed, so an interrupted run loses at
most the batches that were still rendering. A batch is not forced to disk
(no fsync of its file, its index row committed with SQLite's ``synchronous =
OFF``): a killed process loses nothing the OS was handed, and what a power cut
could tear is caught by the batch's checksum and rendered again (its seed makes
it the same batch); forcing each one cost more than rendering it (a quick-suite
case: 12 ms a batch in commits and fsyncs against 8 ms of rendering). Run
records and results are forced to disk as before. An interrupt (Ctrl-C, SIGTERM) that
arrives while a batch is being committed is held until the file and its index
row are both written, then delivered: a commit is never cut in half (one cut
inside ``np.savez`` once turned Ctrl-C into a ``ValueError`` traceback). ``--resume`` reuses stored batches
by (run, case, purpose, index): nothing finished is computed twice.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import socket
import sqlite3
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .batch import Batch
from .errors import FurnaceError

__all__ = ["RunStore", "default_root", "RUN_ID", "check_run_id"]

CHECKSUM = "_sha256"
"""The key of a batch's checksum in its index row's meta (never handed on with the batch)."""

RUN_ID = re.compile(r"[0-9A-Za-z][0-9A-Za-z_.-]{0,79}")
"""What a run id is (the store makes ``YYYYMMDD-HHMMSS-PPPP[-k]``): letters, digits, '_', '.', '-',
no path separators, at most 80 characters. A run id read from the index or the command line is
checked against it before it names a file."""


def check_run_id(run_id, where: str = "run id") -> str:
    """``run_id`` if it is one (:data:`RUN_ID`, not '..'-like); else FurnaceError naming it."""
    if not isinstance(run_id, str) or not RUN_ID.fullmatch(run_id) or ".." in run_id:
        raise FurnaceError(f"{where} {run_id!r} is not a run id (letters, digits, '_', '.', '-'; no path): the store's "
                           "index may have been edited")
    return run_id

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

def _checksum(arrays: dict) -> str:
    """A digest of a batch's arrays (names, shapes, dtypes, bytes): an edited batch file is told apart."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:32]


def _process_start(pid: int) -> str | None:
    """The start time of a process (Linux: field 22 of /proc/PID/stat), or None where unknown:
    with the pid it names the process, whose number may be reused after it ends."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
        return text.rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _owner_alive(owner: dict | None) -> bool | None:
    """Whether the process that owns a running run is alive (None: not known)."""
    if not owner or owner.get("host") != socket.gethostname():
        return None
    pid = owner.get("pid")
    if not isinstance(pid, int):
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    start = _process_start(pid)
    return start is None or owner.get("start") in (None, start)


class RunStore:
    """A run store at ``root`` (default ``$FURNACE_HOME`` or ``.furnace``). ``create``: make it if it
    does not exist (commands that only read a store, ``runs`` and ``report``, pass False: a typo
    must not leave an empty store behind)."""

    def __init__(self, root: str | os.PathLike | None = None, *, create: bool = True, open_index: bool = True):
        self.root = Path(root) if root is not None else default_root()
        self.db_path = self.root / "index.sqlite"
        self._kept: dict = {}            # (pid, thread) -> ((device, inode) of the index, connection)
        if open_index and self.db_path.exists() and not self.db_path.is_file():
            raise FurnaceError(f"run store index {self.db_path} is not a file: move it aside and run 'furnace runs "
                               f"--store {self.root} --rebuild-index' (the index is rebuilt from the batch files)")
        if not create and not self.db_path.is_file():
            raise FurnaceError(f"no run store at {self.root} (no {self.db_path.name}): run 'furnace suite' or name "
                               "the store with --store")
        try:
            (self.root / "batches").mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise FurnaceError(f"cannot create the run store at {self.root}: {e.strerror}") from None
        if open_index:
            with self._db() as db:
                db.executescript(SCHEMA)

    @contextmanager
    def _db(self, forced: bool = True):
        """A connection to the index, committed on leaving; ``forced=False``: its commit is not
        forced to disk (a batch's row: see the module), on the connection this process and thread
        keep for that (:meth:`_kept_db`)."""
        kept = not forced
        try:
            db = self._kept_db() if kept else sqlite3.connect(self.db_path, timeout=30)
        except sqlite3.Error as e:
            raise FurnaceError(self._unreadable(e)) from None
        ok = False
        try:
            yield db
            db.commit()
            ok = True
        except sqlite3.DatabaseError as e:
            raise FurnaceError(self._unreadable(e)) from None
        finally:
            if not ok or not kept:
                db.close()              # (a kept one that failed is dropped: the next use opens anew)
                if kept:
                    self._kept.pop((os.getpid(), threading.get_ident()), None)

    def _kept_db(self) -> sqlite3.Connection:
        """The connection batch rows are indexed with (``synchronous = OFF``), kept open by this
        process and thread: opening one per batch was 0.3 ms of a 1.2 ms ``put``, and a run's
        ``get`` opened another. It is opened again where the index file is no longer the one it
        opened (moved aside, rebuilt): every batch row goes to the file at ``db_path``, as when each
        had a connection of its own."""
        key = (os.getpid(), threading.get_ident())
        try:
            st = os.stat(self.db_path)
            ident = (st.st_dev, st.st_ino)
        except OSError:
            ident = None
        have = self._kept.get(key)
        if have is not None:
            if ident is not None and have[0] == ident:
                return have[1]
            self._kept.pop(key)
            have[1].close()
        db = sqlite3.connect(self.db_path, timeout=30)
        try:
            db.execute("PRAGMA synchronous = OFF")
        except BaseException:
            db.close()
            raise
        try:
            st = os.stat(self.db_path)
            self._kept[key] = ((st.st_dev, st.st_ino), db)
        except OSError:
            self._kept[key] = (None, db)         # (never matched: the next use opens anew)
        return db

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_kept"] = {}              # (connections stay with the process that opened them)
        return state

    def _unreadable(self, e) -> str:
        if "readonly" in str(e) or "read-only" in str(e):
            return f"run store {self.root} is read-only ({e}): name a writable one with --store"
        return (f"run store index {self.db_path} is unreadable ({e}): move it aside and run 'furnace runs --store "
                f"{self.root} --rebuild-index' (the index is rebuilt from the batch files)")

    def check_writable(self) -> None:
        """Refuse, before a run renders anything, a store it could not write its batches to."""
        for d in (self.root, self.root / "batches"):
            if not os.access(d, os.W_OK):
                raise FurnaceError(f"run store {self.root} is not writable ({d}): name a writable one with --store")
        with self._db() as db:
            db.execute("BEGIN IMMEDIATE")          # takes the write lock: fails on a read-only database
            db.rollback()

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
        self._write_run_file(run_id, command, config)
        return run_id

    def _write_run_file(self, run_id: str, command: str, config: dict) -> None:
        """``runs/RUN.json``: the run's command and settings and the process that owns it, beside the
        index (the index can be rebuilt from these and the batch files; ``runs`` sees a run whose
        owner has gone as stale)."""
        path = self.inside("runs", f"{check_run_id(run_id)}.json")
        path.parent.mkdir(parents=True, exist_ok=True)
        owner = {"pid": os.getpid(), "host": socket.gethostname(), "start": _process_start(os.getpid())}
        path.write_text(json.dumps({"run_id": run_id, "command": command, "config": config, "created": time.time(),
                                    "owner": owner}, sort_keys=True))

    def owner(self, run_id: str) -> dict | None:
        try:
            return json.loads(self.inside("runs", f"{check_run_id(run_id)}.json").read_text()).get("owner")
        except (OSError, ValueError, AttributeError, FurnaceError):
            return None

    def claim(self, run_id: str) -> None:
        """This process takes up a stored run (``--resume``): it becomes the run's owner and the run
        is running again."""
        with self._db() as db:
            row = db.execute("SELECT command, config FROM runs WHERE run_id = ?", (run_id,)).fetchone()
            db.execute("UPDATE runs SET status = 'running' WHERE run_id = ?", (run_id,))
        if row is not None:
            self._write_run_file(run_id, row[0], json.loads(row[1]))

    def find_resumable(self, command: str, config: dict) -> str | None:
        with self._db() as db:
            row = db.execute("SELECT run_id FROM runs WHERE command = ? AND config = ? ORDER BY created DESC LIMIT 1",
                             (command, json.dumps(config, sort_keys=True))).fetchone()
        return check_run_id(row[0], "the stored run id") if row else None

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
        out = []
        for r in rows:
            status = r[3]
            if status == "running" and _owner_alive(self.owner(r[0])) is False:
                status = "stale"                  # its process ended without saying so (killed): --resume takes it
            try:
                verdict = json.loads(r[4]) if r[4] else None
            except ValueError:
                verdict = None
            out.append({"run_id": r[0], "created": r[1], "command": r[2], "status": status, "verdict": verdict,
                        "batches": r[5], "render_seconds": r[6]})
        return out

    def latest(self, commands) -> str | None:
        """The newest run of one of ``commands`` that stored a result."""
        for r in self.runs():
            if r["command"] in commands and self.result_path(r["run_id"]).exists():
                return r["run_id"]
        return None

    # --------------------------------------------------------- paths, all under the store
    def inside(self, *parts) -> Path:
        """A path under the store's root (FurnaceError for one that would leave it)."""
        path = self.root.joinpath(*parts)
        # the root resolved once per working directory (a relative root follows it, as before):
        # each resolve is a system call per component of the path
        here = None if self.root.is_absolute() else os.getcwd()
        cached = getattr(self, "_resolved_root", None)
        if cached is None or cached[0] != here:
            cached = self._resolved_root = (here, self.root.resolve(), {})
        root, dirs = cached[1], cached[2]
        # a plain name (no separator, not '.' or '..') that is not a symlink resolves to its
        # directory's resolution and itself: each directory is resolved once (a batch's file is
        # checked with one lstat, not one per component)
        name = path.name
        plain = name not in ("", ".", "..") and len(parts) > 0 and str(parts[-1]) == name
        if plain and not os.path.islink(path):
            parent = dirs.get(path.parent)
            if parent is None:
                parent = dirs[path.parent] = path.parent.resolve()
            real = parent / name
        else:
            real = path.resolve()
        if not real.is_relative_to(root):
            raise FurnaceError(f"{path} lies outside the run store {self.root}: the store's index may have been edited")
        return path

    def result_path(self, run_id: str) -> Path:
        return self.inside("results", f"{check_run_id(run_id)}.json")

    def diagnostics_dir(self, run_id: str) -> Path:
        """Where a run's z-maps and per-case EXRs go."""
        return self.inside("diagnostics", check_run_id(run_id))

    # --------------------------------------------------------- results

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
            result = json.loads(path.read_text())
        except FileNotFoundError:
            known = self.run_config(run_id) is not None
            raise FurnaceError(f"run {run_id!r} has no stored result" + ("" if known else " (no such run: see "
                               "'furnace runs')")) from None
        except (OSError, ValueError) as e:
            raise FurnaceError(f"stored result {path} is unreadable: {e}") from None
        if not isinstance(result, dict) or not str(result.get("format", "")).startswith(
                ("furnace-verdict", "furnace-bench", "furnace-compare")):
            raise FurnaceError(f"stored result {path} is not a furnace result (no 'format' of a verdict or a bench): "
                               "it was edited or written by something else")
        return result

    # --------------------------------------------------------- batches
    def has(self, run_id, case_id, purpose, idx) -> bool:
        with self._db() as db:
            return db.execute("SELECT 1 FROM batches WHERE run_id=? AND case_id=? AND purpose=? AND idx=?",
                              (run_id, case_id, purpose, idx)).fetchone() is not None

    def put(self, run_id: str, case_id: str, purpose: str, idx: int, batch: Batch) -> None:
        d = self.inside("batches", check_run_id(run_id))
        d.mkdir(parents=True, exist_ok=True)
        name = f"{case_id}-{purpose}-{idx:05d}.npz"
        self.inside("batches", run_id, name)
        arrays = {"mean": batch.mean}
        if batch.second_moment is not None:
            arrays["second_moment"] = batch.second_moment
        if batch.third_moment is not None:
            arrays["third_moment"] = batch.third_moment
        meta = json.dumps({**{k: v for k, v in batch.meta.items() if _plain(v)}, CHECKSUM: _checksum(arrays),
                           "_record": {"seed": int(batch.seed), "spp": int(batch.spp), "seconds": float(batch.seconds),
                                       "nonfinite": int(batch.nonfinite)}})
        arrays["record"] = np.array(meta)             # (the file describes itself: the index can be rebuilt)
        with uninterrupted():
            fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    np.savez(f, **arrays)
                os.replace(tmp, d / name)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
            self._index_batch(run_id, case_id, purpose, idx, batch.seed, batch.spp, batch.seconds, batch.nonfinite,
                              str(Path(run_id) / name), meta)

    def _index_batch(self, run_id, case_id, purpose, idx, seed, spp, seconds, nonfinite, path, meta) -> None:
        with self._db(forced=False) as db:
            db.execute("INSERT OR REPLACE INTO batches VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (run_id, case_id, purpose, idx, seed, spp, seconds, nonfinite, path, meta))

    def get(self, run_id, case_id, purpose, idx) -> Batch | None:
        with self._db(forced=False) as db:           # (a read: on the kept connection)
            row = db.execute("SELECT seed, spp, seconds, nonfinite, path, meta FROM batches "
                             "WHERE run_id=? AND case_id=? AND purpose=? AND idx=?",
                             (run_id, case_id, purpose, idx)).fetchone()
        if row is None:
            return None
        try:
            path = self.inside("batches", str(row[4]))
        except FurnaceError:
            return None                      # an index row pointing out of the store: recomputed
        try:
            with open(path, "rb") as fh, np.load(fh) as z:   # (np.load(path) leaks the file when it fails)
                arrays = {k: z[k] for k in z.files if k in ("mean", "second_moment", "third_moment")}
            meta = json.loads(row[5])
            want = meta.pop(CHECKSUM, None)
            meta.pop("_record", None)
            if want is not None and want != _checksum(arrays):
                return None                  # edited after it was written: recomputed, never trusted
            seed, spp, seconds, nonfinite = row[0], row[1], row[2], row[3]
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in (seed, spp, nonfinite)) or spp < 1:
                return None                  # an index row that is not a batch's
            return Batch(mean=arrays["mean"], spp=spp, seed=seed, seconds=float(seconds),
                         second_moment=arrays.get("second_moment"), third_moment=arrays.get("third_moment"),
                         nonfinite=nonfinite, meta=meta if isinstance(meta, dict) else {})
        except Exception:  # noqa: BLE001 - truncated (EOFError), not a zip (BadZipFile), garbled, wrong shape: damaged
            return None  # a damaged file is recomputed, never trusted

    # --------------------------------------------------------- rebuilding the index
    def rebuild_index(self) -> tuple[int, int]:
        """A new index from the run files (``runs/*.json``) and the batch files, which describe
        themselves; the old one, if any, is kept as ``index.sqlite.bad``. Returns (runs, batches)."""
        if self.db_path.exists() or self.db_path.is_symlink():
            bad = self.db_path.with_name("index.sqlite.bad")
            if bad.is_dir():
                shutil.rmtree(bad)
            elif bad.exists():
                bad.unlink()
            os.replace(self.db_path, bad)
        with self._db() as db:
            db.executescript(SCHEMA)
        runs = 0
        for f in sorted((self.root / "runs").glob("*.json")) if (self.root / "runs").is_dir() else []:
            try:
                d = json.loads(f.read_text())
                rid = check_run_id(d["run_id"])
            except (OSError, ValueError, KeyError, TypeError, FurnaceError):
                continue
            status = "finished" if self.result_path(rid).exists() else "interrupted"
            with self._db() as db:
                db.execute("INSERT OR IGNORE INTO runs VALUES (?, ?, ?, ?, ?, ?)",
                           (rid, float(d.get("created", 0.0)), str(d.get("command", "?")),
                            json.dumps(d.get("config"), sort_keys=True), status, None))
            runs += 1
        batches = 0
        for f in sorted((self.root / "batches").glob("*/*.npz")):
            try:
                rid = check_run_id(f.parent.name)
                case_id, purpose, idx = f.stem.rsplit("-", 2)
                with open(f, "rb") as fh, np.load(fh) as z:
                    meta = str(z["record"][()])
                rec = json.loads(meta)["_record"]
            except Exception:  # noqa: BLE001 - a file that does not describe itself is left out
                continue
            self._index_batch(rid, case_id, purpose, int(idx), rec["seed"], rec["spp"], rec["seconds"],
                              rec["nonfinite"], str(Path(rid) / f.name), meta)
            batches += 1
        return runs, batches
