"""The suite: cases planned from a pilot, decided together with Holm at the run's alpha.

* :mod:`.settings` -- ``Settings``, the run's input and resume key;
* :mod:`.cases` -- ``Case``, ``Pair``, profiles, and ``build_cases``, the one builder of a
  run's cases for ``furnace suite`` and ``furnace validate``;
* :mod:`.applicability` -- what theory and the renderer make testable (checks, skips, the
  closed form a case must match);
* :mod:`.plan` -- sample sizes from the pilot, convergence levels;
* :mod:`.verdict` -- rows, Holm, diagnostics;
* :mod:`.run` -- ``run_suite``.
"""
from .applicability import exact_by_theory, reference_for
from .cases import PROFILES, Case, Cases, Pair, Profile, build_cases
from .run import plan_suite, run_suite
from .settings import Settings
from .verdict import Row, Verdict

__all__ = ["Settings", "Case", "Cases", "Pair", "Profile", "PROFILES", "build_cases", "run_suite", "plan_suite", "Verdict", "Row",
           "exact_by_theory", "reference_for"]
