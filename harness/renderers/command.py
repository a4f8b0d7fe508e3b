"""An external renderer run as a command that writes an EXR.

The template may use ``{scene}`` (path of the exported scene: Mitsuba XML or
furnace JSON, by ``scene_format``), ``{spp}``, ``{seed}``, ``{width}``,
``{height}`` and ``{output}`` (the EXR the command must write). ``{seed}`` is
in [0, 2^31 - 1] (:func:`command_seed`: it fits the 32-bit signed integer many
renderers parse), and the exported scene file carries the same number. Exit status,
time limit, the EXR's existence, size and channels are checked, each with a
one-line diagnosis. The command runs without a shell (``shlex.split``).

``ADAPTER`` declares what such a renderer is to furnace: images only, pixels independent only
if declared (``--independent-pixels``), one batch at a time, reproducibility probed, any pixel
filter (declared; handed over in a Mitsuba XML scene file), the scenes its scene format cannot
express, and the diagnose axes its template takes as fields (:data:`VARIATION_FIELDS`).
"""
from __future__ import annotations

import os
import shlex
import signal
import shutil
import subprocess
import tempfile
import time
import weakref
from pathlib import Path

from ..errors import FurnaceError
from ..io.exr import read_exr
from .guard import die_with_parent, guard
from .base import VARIATION_DEFAULTS, VARIATION_FIELDS, Adapter, Capabilities, RendererError, batch_from_image, \
    vary_by_fields

__all__ = ["CommandRenderer", "ADAPTER", "command_seed", "FIELDS", "SEED_RANGE"]


SEED_RANGE = 2**31


def command_seed(seed: int) -> int:
    """The seed a command (and its scene file) sees: the batch's 64-bit seed modulo 2^31. Batch
    seeds come from ``SeedSequence`` (uniform bits), so the low 31 are as good as the 64; two
    batches of a run collide with probability ~B^2 / 2^32, and the seed check would see it."""
    return int(seed) % SEED_RANGE


def _kill_group(p: subprocess.Popen) -> None:
    """SIGKILL to the command's whole process group, then reap it."""
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass


def _text(f, limit: int = 1 << 20) -> str:
    """The last ``limit`` bytes a command wrote to the file ``f``, as UTF-8 with replacement."""
    f.seek(0, os.SEEK_END)
    n = f.tell()
    f.seek(max(0, n - limit))
    return f.read().decode("utf-8", errors="replace")


class CommandRenderer:
    """Built from a ``cmd:`` spec: its template, scene format and time limit (the template
    was checked when the spec was parsed)."""

    def __init__(self, spec):
        self.template = spec.name
        self.name = spec.text
        self.scene_format = spec.scene_format
        self.timeout = spec.timeout
        self.pixel_filter = spec.pixel_filter
        # (typed as the template check tries them: max_depth an int, the others strings)
        self.variation = {k: int(v) if k == "max_depth" else v for k, v in {**VARIATION_DEFAULTS, **dict(spec.variation)}.items()}
        self._dir = tempfile.mkdtemp(prefix="furnace-cmd-")
        self._scene_files: dict = {}
        # the scene files go with the adapter (they were left behind in the system's temp dir), and
        # with this process if it is killed (the guard)
        weakref.finalize(self, shutil.rmtree, self._dir, ignore_errors=True)
        guard.folder(self._dir)

    def _scene_file(self, scene, spp, seed) -> str:
        from analytic_scenes import export as X
        if self.scene_format == "json":
            key = hash(scene)
            if key not in self._scene_files:
                p = Path(self._dir) / f"scene-{len(self._scene_files)}.json"
                p.write_text(X.to_json(scene))
                self._scene_files[key] = str(p)
            return self._scene_files[key]
        p = Path(self._dir) / f"scene-{abs(hash(scene))}-{spp}-{seed}.xml"
        try:
            p.write_text(X.to_mitsuba_xml(scene, spp=spp, seed=command_seed(seed), pixel_filter=self.pixel_filter))
        except X.UnsupportedExport as e:
            raise RendererError(f"{self.name}: {e}") from None
        return str(p)

    def accepts(self, field: str) -> bool:
        """Whether the template takes a diagnosis field (furnace diagnose varies only those)."""
        return "{" + field + "}" in self.template

    def render(self, scene, spp: int, seed: int):
        cam = scene.camera
        out = Path(self._dir) / f"out-{os.getpid()}-{seed}.exr"
        if out.exists():
            out.unlink()
        args = [a.format(scene=self._scene_file(scene, spp, seed), spp=spp, seed=command_seed(seed), width=cam.width,
                         height=cam.height, output=str(out), **self.variation) for a in shlex.split(self.template)]
        t0 = time.perf_counter()
        # its output goes to files, not pipes: a background child that keeps a pipe open would make
        # a command that has exited look hung; read back as UTF-8 with replacement (a renderer may
        # print any bytes)
        logs = [tempfile.TemporaryFile(dir=self._dir) for _ in range(2)]
        try:
            try:
                # its own process group: a timeout or an interrupt ends what the command started too
                # (a wrapper script's renderer), not only the command
                p = subprocess.Popen(args, stdout=logs[0], stderr=logs[1], stdin=subprocess.DEVNULL,
                                     start_new_session=True, preexec_fn=die_with_parent)
                guard.group(p.pid)
            except FileNotFoundError:
                raise RendererError(f"{self.name}: command not found: {args[0]}") from None
            except PermissionError:
                raise RendererError(f"{self.name}: not executable: {args[0]}") from None
            except OSError as e:
                raise RendererError(f"{self.name}: cannot start {args[0]}: {e.strerror}") from None
            try:
                p.wait(timeout=self.timeout)
            except subprocess.TimeoutExpired:
                _kill_group(p)
                raise RendererError(f"{self.name}: timed out after {self.timeout:g} s (spp {spp}, seed "
                                    f"{command_seed(seed)})") from None
            except BaseException:
                _kill_group(p)
                raise
            _kill_group(p)                       # what it left running in its group ends with it
            guard.ended(p.pid)
            dt = time.perf_counter() - t0
            stderr = _text(logs[1])
        finally:
            for f in logs:
                f.close()
        if p.returncode != 0:
            tail = (stderr.strip().splitlines() or [""])[-1][:200]
            raise RendererError(f"{self.name}: exit status {p.returncode}" + (f": {tail}" if tail else ""))
        if not out.exists():
            raise RendererError(f"{self.name}: exited 0 but wrote no EXR at {{output}}")
        try:
            img = read_exr(out, native=True)
        except Exception as e:
            raise RendererError(f"{self.name}: output is not a readable EXR with RGB channels: {e}") from None
        finally:
            try:
                out.unlink()
            except OSError:
                pass
        return batch_from_image(img, scene, spp, seed, dt, self.name)


FIELDS = ("scene", "spp", "seed", "width", "height", "output") + VARIATION_FIELDS
"""A template's fields."""


_SAMPLE = {"scene": "/tmp/scene.xml", "spp": 16, "seed": 1234, "width": 12, "height": 12, "output": "/tmp/out.exr",
           "max_depth": -1, "technique": "default", "light_pick": "default", "roulette": "default"}
"""A value of each field's type, to try the template's format specs on."""


def check_template(template: str) -> None:
    """A template's fields are :data:`FIELDS`, with format specs (``{seed:08d}``) but no attribute
    or index access (``{spp.real}``, ``{spp[0]}``); it must name ``{output}``."""
    import string
    if not template.strip():
        raise FurnaceError("cmd: renderer needs a command template, e.g. 'cmd:myrender {scene} -o {output}'")
    try:
        words = shlex.split(template)
    except ValueError as e:
        raise FurnaceError(f"bad cmd template {template!r}: {e}") from None
    for w in words:
        try:
            parts = list(string.Formatter().parse(w))
        except ValueError as e:
            raise FurnaceError(f"bad cmd template {template!r}: {e}") from None
        for _, field, spec, conv in parts:
            if field is None:
                continue
            if field not in FIELDS:
                raise FurnaceError(f"bad cmd template {template!r}: field {{{field}}} is not one of "
                                   f"{', '.join(FIELDS)} (no attribute or index access)")
            try:
                format(str(_SAMPLE[field]) if conv == "s" else repr(_SAMPLE[field]) if conv == "r" else _SAMPLE[field],
                       spec or "")
            except (ValueError, TypeError) as e:
                raise FurnaceError(f"bad cmd template {template!r}: {{{field}:{spec}}}: {e}") from None
    if "{output}" not in template and not any(f == "output" for w in words for _, f, _, _ in string.Formatter().parse(w)):
        raise FurnaceError("cmd template must contain {output}: the EXR path the command writes")


class CommandAdapter(Adapter):
    kind = "cmd"
    title = "the command"
    written = "cmd:<template>"
    usage = "cmd:"
    raw = True
    capabilities = Capabilities(moments=False, audit=False, independent_pixels=None, parallel=False,
                                reproducible="probed", pixel_filters="any", cost="measured", options=False,
                                variation=True)
    run_options = ("timeout", "scene_format")

    def check_name(self, name: str, text: str) -> None:
        check_template(name)

    def display(self, spec) -> str:
        words = shlex.split(spec.name)
        prog = next((os.path.basename(w) for w in words if not w.startswith("-")), "cmd")
        return f"cmd:{prog}"

    def make(self, spec):
        return CommandRenderer(spec)

    def expressible(self, scene, spec) -> str:
        if spec.scene_format != "mitsuba-xml":
            return ""
        from analytic_scenes import export as X
        try:
            X.to_mitsuba_xml(scene, pixel_filter=spec.pixel_filter)
        except X.UnsupportedExport as e:
            return f"not expressible for this renderer: {e}"
        return ""

    def vary(self, axis: str, spec, ctx):
        return vary_by_fields(axis, spec, ctx, self.make(spec).accepts)


ADAPTER = CommandAdapter()
