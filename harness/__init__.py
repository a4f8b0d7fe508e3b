"""furnace harness: statistics, checks, suite, renderer adapters, CLI."""
from .batch import Batch, BatchStack, stack

__all__ = ["Batch", "BatchStack", "stack"]
