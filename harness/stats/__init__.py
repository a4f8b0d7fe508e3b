"""Statistics core: distributions, accumulators, checks, multiple comparisons, power."""
from . import distributions, checks, multiple, power, gof, calibration
from .accumulators import Welford
from .result import CheckResult

__all__ = ["distributions", "checks", "multiple", "power", "gof", "calibration", "Welford", "CheckResult"]
