"""What a benchmark result must carry to be reproduced: the machine, the versions, the seeds."""
from __future__ import annotations

import os
import platform
import sys


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(mod: str) -> str | None:
    from importlib import metadata
    try:
        return metadata.version(mod)
    except metadata.PackageNotFoundError:
        return None


def machine() -> dict:
    """Cores (usable by this process and in all), CPU model, OS and the versions that decide speed."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:                            # pragma: no cover - not Linux
        usable = os.cpu_count() or 1
    return {"cpu": _cpu_model(), "cores": os.cpu_count(), "usable_cores": usable,
            "platform": platform.platform(), "python": sys.version.split()[0],
            "versions": {k: _version(k) for k in ("furnace", "numpy", "mitsuba", "drjit")},
            "drjit_libllvm_path": os.environ.get("DRJIT_LIBLLVM_PATH")}
