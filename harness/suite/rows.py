"""A verdict's rows and what the checks of one case read.

Here, below both the check registry (:mod:`.registry`, whose run functions make rows)
and the verdict (:mod:`.verdict`, which decides them).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from ..stats.result import CheckResult

__all__ = ["STATUSES", "Row", "CaseData", "skip_row"]

STATUSES = ("PASS", "FAIL", "INCONCLUSIVE", "SKIP")


@dataclass(frozen=True)
class Row:
    """One verdict row. ``detectable``: for a bias test, the smallest relative bias it detects with
    99% power at Holm's strictest threshold, from the final data; ``needs_spp``: the spp per batch
    (at the same number of batches) with which it would reach the target; ``spp``, ``batches``:
    what the case rendered; ``reason``: why a row is INCONCLUSIVE."""
    case: str
    check: CheckResult
    adjusted_p: float | None = None
    status: str = "PASS"          # PASS / FAIL / INCONCLUSIVE / SKIP
    diagnostics: str = ""
    detectable: float | None = None
    needs_spp: int | None = None
    spp: int | None = None
    batches: int | None = None
    reason: str = ""
    key: str = ""                 # the case's key (a case's rows are found by it at the interim looks)
    over_limit: float | None = None   # a bias test's samples over the information limit n* (verdict._promise)
    threshold: float | None = None    # the level its promise was judged at (Holm's strictest, that look's)
    withheld: bool = False            # a t test's rejection held back: its batch means too far from normal

    @property
    def promises_bias(self) -> bool:
        """A test of the mean bias in relative units, which the run's target applies to."""
        c = self.check
        return c.bias_unit == "relative" and c.se is not None and self.status != "SKIP" and c.alpha > 0


class CaseData(NamedTuple):
    """What the checks of one case read: the case, its main batches stacked, the catalogue
    entry, the reference, the scene, the pilot stack, and every rendered batch of the run
    (keyed (case, purpose, index): the convergence levels are there)."""
    case: object
    st: object
    entry: object
    ref: object
    scene: object
    pilot: object
    batches: dict
    spread_batches: int | None = None   # the image-mean test's spread from the first this many (Stein's test)


def skip_row(name: str, check: str, reason: str, alpha: float) -> Row:
    return Row(name, CheckResult.skip(check, reason, alpha), status="SKIP")
