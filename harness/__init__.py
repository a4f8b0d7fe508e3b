"""furnace harness: statistics, checks, suite, renderer adapters, CLI."""
from .batch import Batch, BatchStack, stack

__all__ = ["Batch", "BatchStack", "stack", "validate", "Validation", "FurnaceError"]

from .errors import FurnaceError  # noqa: E402


def __getattr__(name):
    """``harness.validate`` and ``harness.Validation`` load the suite on first use (a worker
    process that only renders never imports it)."""
    if name in ("validate", "Validation"):
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module 'harness' has no attribute {name!r}")
