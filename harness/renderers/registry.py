"""The renderer kinds furnace knows: kind -> its adapter's declaration.

Adding a renderer is one module in this folder (its renderer and its ``ADAPTER``, an
:class:`~harness.renderers.base.Adapter`), its line here, and its tests. The order is
the order in which messages list the kinds.
"""
from __future__ import annotations

from . import callable, command, cycles, luxcore, mitsuba, reference

__all__ = ["ADAPTERS"]

ADAPTERS = {a.kind: a for a in (reference.ADAPTER, mitsuba.ADAPTER, cycles.ADAPTER, luxcore.ADAPTER, command.ADAPTER,
                                 callable.ADAPTER)}
"""Every adapter by its spec's kind."""
