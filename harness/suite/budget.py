"""What a ``--budget`` run decided, kept in its diagnostics folder (``budget.json``) so that its
resumption decides the same: which cases it verifies (``_Run.fit_budget``) and which precision
round, if any, the wall clock cut. A resumed run's reused batches take no time, so its own clock
would fit more; replaying the run's decisions gives it the run's verdict."""
from __future__ import annotations

import json
from pathlib import Path

__all__ = ["BudgetRecord"]


class BudgetRecord:
    """The stored choice of one budget: ``data`` (None until chosen) with ``budget``, ``spent``,
    ``overhead``, ``kept``, and after the precision rounds ``precision_cut`` (the round the
    clock cut) or ``precision_done`` (every round fitted); ``path`` None keeps it in memory."""

    def __init__(self, path: Path | None, budget: float):
        self.path, self.data = path, _read(path, budget)

    def choose(self, budget: float, spent: float, overhead: float, kept) -> None:
        self.data = {"budget": budget, "spent": spent, "overhead": overhead, "kept": sorted(kept)}
        self._save()

    def cut(self, k: int, over_budget) -> bool:
        """Whether precision round ``k`` (0-based) is cut: as stored, else as ``over_budget()`` (the
        wall clock) says, which is then stored."""
        d = self.data or {}
        if isinstance(d.get("precision_cut"), int) or d.get("precision_done"):
            return d.get("precision_cut") == k
        cut = bool(over_budget())
        if cut and self.data is not None:
            self.data["precision_cut"] = k
            self._save()
        return cut

    def rounds_done(self) -> None:
        """The precision rounds ended without a cut: a resumption cuts none either."""
        d = self.data
        if d is not None and "precision_cut" not in d and not d.get("precision_done"):
            d["precision_done"] = True
            self._save()

    def _save(self) -> None:
        if self.path is not None and self.data is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(json.dumps(self.data))


def _read(path: Path | None, budget: float) -> dict | None:
    """A stored budget choice for the same budget, else None."""
    try:
        d = json.loads(path.read_text()) if path is not None and path.is_file() else None
    except (OSError, ValueError):
        return None
    ok = isinstance(d, dict) and d.get("budget") == budget and isinstance(d.get("kept"), list) and all(
        isinstance(d.get(k), (int, float)) for k in ("spent", "overhead"))
    return d if ok else None
