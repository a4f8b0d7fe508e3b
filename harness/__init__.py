"""furnace harness: statistics, checks, suite, renderer adapters, run store and lifecycle.

The Python API for renderer authors (``furnace.validate``) and the command line sit above it,
in :mod:`furnace`, beside the reports they write.
"""
from .batch import Batch, BatchStack, stack
from .errors import FurnaceError

__all__ = ["Batch", "BatchStack", "stack", "FurnaceError"]
