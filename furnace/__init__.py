"""furnace: the command line and the Python API (``furnace.validate``), the top layer, wiring
settings, the harness and the reports.

    import furnace
    v = furnace.validate(render, scenes=["closed-furnace-0.9", "sphere-light-plane"])
    assert v.passed
"""

__all__ = ["validate", "Validation", "FurnaceError", "Batch"]


def __getattr__(name):
    """``furnace.validate`` and friends load the suite on first use (the command line's start,
    and a worker process that only renders, never import it)."""
    if name in ("validate", "Validation"):
        from . import api
        return getattr(api, name)
    if name in ("FurnaceError", "Batch"):
        import harness
        return getattr(harness, name)
    raise AttributeError(f"module 'furnace' has no attribute {name!r}")
